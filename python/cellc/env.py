"""The shielded cell as a Gymnasium environment (the seed paper's Fig. 1: a controller
that hands the agent the safe actions and their evaluations).

- Actions: a fixed ``Discrete(n)`` space over every action of the cell: ``advance``
  (let time pass to the next event), ``home(r)``, ``recover(r)`` and ``assign(r, t)``
  for each task ``t`` robot ``r`` reaches. ``Cell.action_names`` names them.
- The mask is the shield: :meth:`CellEnv.action_masks` (what sb3-contrib's
  ``MaskablePPO`` calls) and ``info["action_mask"]`` (for RLlib-style masking) are
  ``True`` exactly for the actions the shield allows in the current state.
- Observations: ``int32`` arrays; per robot its phase (0 idle, 1 moving, 2 working,
  3 broken, 4 returning, 5 repairing), location (0 home, then its reach set), target
  (0 none, else 1 + location) and the ticks left in its phase; then one done bit per
  task.
- Reward: minus the seconds the step let pass, so the return of an episode is minus
  its cycle time. ``terminated`` when the cycle completes (or, in a cell that can
  deadlock, when no action is allowed); ``truncated`` after ``max_steps`` actions.
- ``info``: ``action_mask``, ``elapsed_s``, ``violations`` (the independent monitor's
  count), ``replaced`` and, with ``evaluations=True``, ``evaluations``: for each
  allowed action the controller's estimate of the remaining cycle time after it
  (``lower_bound_s``, admissible; ``rollout_s``, a greedy rollout).
- An action outside the mask raises :class:`cellc.UnsafeActionError`; with
  ``on_unsafe="replace"`` it is replaced by the controller's best allowed action and
  counted (``info["replaced"]``, :attr:`CellEnv.replaced`). Nothing unsafe is ever
  applied.
- ``reset(seed=s)`` is deterministic: episode ``k`` after it draws its interruptions
  from stream ``k`` of ``s``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, List, Optional, Tuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _native

if TYPE_CHECKING:  # pragma: no cover
    from . import Cell

__all__ = ["CellEnv", "CellVectorEnv"]


def _spaces(cell: "Cell") -> Tuple[spaces.Box, spaces.Discrete]:
    high = np.asarray(cell.native.obs_high(), dtype=np.int32)
    obs = spaces.Box(low=np.zeros_like(high), high=high, dtype=np.int32)
    return obs, spaces.Discrete(len(cell.action_names))


class CellEnv(gym.Env):
    """One cell as a ``gymnasium.Env`` with the shield as action mask.

    Options: ``max_steps`` (actions before ``truncated``), ``on_unsafe``
    (``"raise"`` or ``"replace"``), ``evaluations`` (put the controller's evaluations
    in ``info``; they cost a greedy rollout per allowed action, so turn them off for
    fast training), ``monitor`` (run the invariant monitor on every step).
    """

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        cell: "Cell",
        *,
        max_steps: int = 10_000,
        on_unsafe: str = "raise",
        evaluations: bool = True,
        monitor: bool = True,
    ):
        if on_unsafe not in ("raise", "replace"):
            raise ValueError(f"on_unsafe must be 'raise' or 'replace', not {on_unsafe!r}")
        if max_steps < 1:
            raise ValueError("max_steps must be at least 1")
        self.cell = cell
        self.on_unsafe = on_unsafe
        self.with_evaluations = evaluations
        self._core = cell.native.env_core(max_steps=max_steps, monitor=monitor)
        self.observation_space, self.action_space = _spaces(cell)
        self._names = cell.action_names
        self._mask = np.zeros(self.action_space.n, dtype=bool)
        self.replaced = 0
        self._started = False

    # -- Gymnasium API ----------------------------------------------------------
    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            if seed < 0:
                raise ValueError("seed must be >= 0")
            self._core.seed(seed)
        obs, mask = self._core.reset()
        self._started = True
        self._mask = np.frombuffer(mask, dtype=np.bool_)
        return np.frombuffer(obs, dtype=np.int32), self._info(0)

    def step(self, action: Any) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = int(action)
        replaced = 0
        if not (0 <= a < len(self._mask)):
            raise ValueError(f"action {a} is not an action of this cell (0..{len(self._mask) - 1})")
        if not self._mask[a]:
            if self.on_unsafe == "replace":
                if not self._mask.any():
                    raise RuntimeError("the episode has ended: call reset() first")
                a = self._core.best_allowed()
                replaced = 1
                self.replaced += 1
            else:
                allowed = ", ".join(self._names[i] for i in np.flatnonzero(self._mask))
                raise _native.UnsafeActionError(
                    f"action {int(action)} `{self._names[int(action)]}` is not allowed by the "
                    f"shield here; allowed: {allowed or 'none (the episode has ended)'}"
                )
        obs, reward, terminated, truncated, deadlock, mask = self._core.step(a)
        self._mask = np.frombuffer(mask, dtype=np.bool_)
        info = self._info(replaced)
        if deadlock:
            info["deadlock"] = True
        return np.frombuffer(obs, dtype=np.int32), reward, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """The shield's mask over the action ids in the current state (a bool array)."""
        return self._mask.copy()

    # -- extras -------------------------------------------------------------
    @property
    def violations(self) -> int:
        """Invariant violations the monitor has seen since the environment was made."""
        return self._core.violations

    @property
    def first_violation(self) -> Optional[str]:
        return self._core.first_violation

    @property
    def elapsed_s(self) -> float:
        """Seconds since the episode began (minus the return so far)."""
        return self._core.elapsed_s

    def best_allowed(self) -> int:
        """The allowed action the controller rates best (its greedy evaluation)."""
        return self._core.best_allowed()

    def evaluations(self) -> List[Dict[str, Any]]:
        """The controller's evaluation of each allowed action."""
        return [
            {"action": i, "name": self._names[i], "lower_bound_s": lb, "rollout_s": ro}
            for i, lb, ro in self._core.evaluations()
        ]

    def rust_step_seconds(self, n: int = 100_000, seed: int = 0) -> float:
        """Seconds per step of the Rust core alone (random allowed actions, the
        observation written each step, no monitor), measured on a new environment."""
        return self._core.bench_steps(n, seed)

    def _info(self, replaced: int) -> Dict[str, Any]:
        info: Dict[str, Any] = {
            "action_mask": self._mask.copy(),
            "elapsed_s": self._core.elapsed_s,
            "violations": self._core.violations,
            "replaced": replaced,
        }
        if self.with_evaluations and self._mask.any():
            info["evaluations"] = self.evaluations()
        return info


class CellVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of a cell stepped together by one Rust call per step.

    Environment ``k`` of ``reset(seed=s)`` is seeded with ``s + k``. A finished
    environment is reset within the same step (Gymnasium's same-step autoreset):
    its last observation is in ``infos["final_obs"]`` (marked by
    ``infos["_final_obs"]``), and the returned observation and mask are those of its
    next episode's first state. ``action_masks()`` is the ``(num_envs, n)`` mask.
    Unsafe actions raise :class:`cellc.UnsafeActionError` naming the environment.
    """

    metadata: Dict[str, Any] = {"render_modes": [], "autoreset_mode": None}

    def __init__(self, cell: "Cell", num_envs: int, *, max_steps: int = 10_000, monitor: bool = False):
        if num_envs < 1:
            raise ValueError("num_envs must be at least 1")
        try:
            from gymnasium.vector import AutoresetMode

            self.metadata = {**self.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        except ImportError:  # pragma: no cover - older Gymnasium
            pass
        self.cell = cell
        self.num_envs = num_envs
        self._core = cell.native.vec_env_core(num_envs, max_steps=max_steps, monitor=monitor)
        self.single_observation_space, self.single_action_space = _spaces(cell)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._n = int(self.single_action_space.n)
        self._d = int(self.single_observation_space.shape[0])
        self._masks = np.zeros((num_envs, self._n), dtype=bool)

    def reset(
        self, *, seed: Optional[Any] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        if seed is not None:
            s = int(seed if np.isscalar(seed) else seed[0])
            if s < 0:
                raise ValueError("seed must be >= 0")
            self._core.seed(s)
            self._np_random, _ = gym.utils.seeding.np_random(s)
        obs, masks = self._core.reset()
        self._masks = np.frombuffer(masks, dtype=np.bool_).reshape(self.num_envs, self._n)
        return np.frombuffer(obs, dtype=np.int32).reshape(self.num_envs, self._d), {
            "action_mask": self._masks.copy()
        }

    def step(self, actions: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        acts = np.ascontiguousarray(actions, dtype=np.uint32).reshape(self.num_envs)
        obs, masks, rew, term, trunc, fin = self._core.step(acts.tobytes())
        n, d = self.num_envs, self._d
        self._masks = np.frombuffer(masks, dtype=np.bool_).reshape(n, self._n)
        term = np.frombuffer(term, dtype=np.bool_)
        trunc = np.frombuffer(trunc, dtype=np.bool_)
        done = term | trunc
        infos: Dict[str, Any] = {"action_mask": self._masks.copy()}
        if done.any():
            infos["final_obs"] = np.frombuffer(fin, dtype=np.int32).reshape(n, d)
            infos["_final_obs"] = done
        return (
            np.frombuffer(obs, dtype=np.int32).reshape(n, d),
            np.frombuffer(rew, dtype=np.float64),
            term,
            trunc,
            infos,
        )

    def action_masks(self) -> np.ndarray:
        """The shield's masks, one row per environment."""
        return self._masks.copy()

    @property
    def violations(self) -> int:
        """Invariant violations seen by the monitors of all environments."""
        return self._core.violations
