"""cellc from Python: compile, verify and run multi-robot production cells.

The heavy lifting is the Rust compiler and runtime (the same code as the ``cellc``
command line), reached through the extension module ``cellc._native``; long calls
release the GIL, so Python threads (and Ray workers) run them in parallel.

>>> import cellc
>>> cell = cellc.compile("examples/small_glue.cell")
>>> cell.robots
['G1', 'G2']
>>> report = cell.verify(width=0.05, seed=1)      # the JSON of `cellc verify --json`
>>> env = cell.env()                              # a gymnasium.Env, masked by the shield
"""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Tuple, Union

from . import _native
from ._native import UnsafeActionError

__all__ = [
    "Cell",
    "CellError",
    "UnsafeActionError",
    "compile",
    "__version__",
]

__version__: str = _native.__version__

PathLike = Union[str, "os.PathLike[str]"]


class CellError(Exception):
    """A cell that does not compile (or cannot run).

    ``str(err)`` is the rendered diagnostics, as ``cellc check`` prints them;
    ``err.diagnostics`` is the structured list (the objects of ``cellc check --json``:
    code, severity, message, file, line, column, labels, notes).
    """

    def __init__(self, rendered: str, diagnostics: Optional[List[Dict[str, Any]]] = None):
        super().__init__(rendered)
        self.rendered = rendered
        self.diagnostics: List[Dict[str, Any]] = list(diagnostics or [])


def _native_compile(**kwargs: Any) -> "_native.Cell":
    try:
        return _native.compile(**kwargs)
    except _native.CompileError as e:
        rendered, listing = e.args if len(e.args) == 2 else (str(e), "[]")
        raise CellError(rendered, json.loads(listing)) from None


def compile(
    path: Optional[PathLike] = None,
    *,
    text: Optional[str] = None,
    interrupt: Optional[float] = None,
    repair_s: Optional[float] = None,
    speed: Optional[float] = None,
) -> "Cell":
    """Compile a cell from a ``.cell`` file, or from ``text`` (``path`` then only names
    it in messages and anchors relative imports and the model files it names: URDF
    robots, mesh obstacles).

    Parameter overrides (for sweeps) change the lowered cell: ``interrupt`` the
    interruption probability of every robot (as ``--interrupt``), ``repair_s`` every
    robot's repair time in seconds, ``speed`` a factor on every move speed (move times
    divided by it, rounded up to whole ticks).

    Raises :class:`CellError` with the rendered diagnostics and the structured list.
    """
    p = os.fspath(path) if path is not None else None
    if p is None and text is None:
        raise TypeError("compile() needs a path or text=")
    return Cell(
        _native_compile(path=p, text=text, interrupt=interrupt, repair_s=repair_s, speed=speed)
    )


class Cell:
    """A compiled cell: the checked model, the runtime automaton and its shield.

    Cells pickle (they are compiled again from their text on unpickling), so they can
    be shipped to other processes, e.g. Ray workers.
    """

    __slots__ = ("_c",)

    def __init__(self, native: "_native.Cell"):
        self._c = native

    # -- what the cell is -------------------------------------------------------
    @property
    def name(self) -> str:
        """The cell's name."""
        return self._c.name

    @property
    def path(self) -> Optional[str]:
        """The file it was compiled from (``None`` for text)."""
        p = self._c.path
        return None if p is None else os.fspath(p)

    @property
    def text(self) -> str:
        """The cell's source text."""
        return self._c.text

    @property
    def robots(self) -> List[str]:
        """The robots' names, in declaration order."""
        return self._c.robots

    @property
    def tasks(self) -> List[str]:
        """The tasks' names, in declaration order."""
        return self._c.tasks

    @property
    def properties(self) -> List[Tuple[str, str]]:
        """``(name, query)`` of each declared property."""
        return self._c.properties

    @property
    def tick_s(self) -> float:
        """Seconds per tick of the cell's clock."""
        return self._c.tick_s

    @property
    def warnings(self) -> str:
        """The rendered warnings of the compilation ('' when there are none)."""
        return self._c.warnings

    @property
    def overrides(self) -> Dict[str, Optional[float]]:
        """The parameter overrides this cell was compiled with."""
        i, r, s = self._c.overrides
        return {"interrupt": i, "repair_s": r, "speed": s}

    @property
    def action_names(self) -> List[str]:
        """The name of each action id of the environment's ``Discrete`` space."""
        return self._c.action_names

    def with_overrides(
        self,
        *,
        interrupt: Optional[float] = None,
        repair_s: Optional[float] = None,
        speed: Optional[float] = None,
    ) -> "Cell":
        """The same cell compiled with other parameters (unset ones are kept)."""
        try:
            return Cell(self._c.with_overrides(interrupt=interrupt, repair_s=repair_s, speed=speed))
        except _native.CompileError as e:
            raise CellError(e.args[0], json.loads(e.args[1])) from None

    # -- back ends ----------------------------------------------------------------
    def prism(self, model: str = "mdp") -> Tuple[str, str]:
        """The PRISM model (``"mdp"`` with the shield's guards, or ``"dtmc"``) and its
        properties file, as ``cellc prism`` writes them."""
        return self._c.prism(model)

    def verify(
        self,
        *,
        method: Optional[str] = None,
        alpha: float = 0.01,
        beta: float = 0.01,
        delta: float = 0.01,
        confidence: float = 0.99,
        width: float = 0.01,
        max_path: int = 10_000,
        seed: int = 0,
        check: bool = False,
        scheduler: str = "random",
        episodes: Optional[int] = None,
    ) -> Dict[str, Any]:
        """Statistical model checking of every property: the dict of
        ``cellc verify --json`` (``cell``, ``seed``, ``scheduler``, ``train_s``,
        ``properties``: one report per
        property with ``name``, ``query``, ``method``, ``result``, ``confidence``,
        ``iterations``, ``path_length``, ``seconds``, ``interval``, ``cut_off``,
        ``error``, ``violations``). Path ``i`` uses stream ``i`` of ``seed``. Paths
        are sampled under ``scheduler`` (``random``, ``greedy``, ``mcts``, ``ql``,
        ``ql-paper``, ``optimal``; a learned one is trained first, for ``episodes``).
        """
        return json.loads(
            self._c.verify(
                method=method,
                alpha=alpha,
                beta=beta,
                delta=delta,
                confidence=confidence,
                width=width,
                max_path=max_path,
                seed=seed,
                check=check,
                scheduler=scheduler,
                episodes=episodes,
            )
        )

    def explore(self, *, max_states: int = 10_000_000) -> Dict[str, Any]:
        """Exact analysis: the dict of ``cellc explore --json`` (states, transitions,
        choices, deadlocks, optimal and random expected cycle time, maximum collision
        probability, timings, model bytes)."""
        return json.loads(self._c.explore(max_states=max_states))

    def optimal(self, *, budget_s: float = 10.0, seed: int = 0) -> Dict[str, Any]:
        """The fastest schedule and the proven bounds: the dict of
        ``cellc optimal --json``."""
        return json.loads(self._c.optimal(budget_s=budget_s, seed=seed))

    def simulate(
        self,
        *,
        scheduler: str = "greedy",
        cycles: int = 100,
        seed: int = 0,
        train_episodes: Optional[int] = None,
        check: bool = False,
    ) -> Dict[str, Any]:
        """Run ``cycles`` cycles under a scheduler (``random``, ``greedy``, ``mcts``,
        ``ql``, ``ql-paper``, ``optimal``): the dict of ``cellc run --json`` (cycle
        times, violations, decisions, the best cycle's schedule)."""
        return json.loads(
            self._c.simulate(
                scheduler=scheduler,
                cycles=cycles,
                seed=seed,
                train_episodes=train_episodes,
                check=check,
            )
        )

    # -- reinforcement learning ------------------------------------------------------
    def env(self, **kwargs: Any) -> "CellEnv":
        """The cell as a ``gymnasium.Env`` whose action mask is the shield; see
        :class:`cellc.env.CellEnv` for the options."""
        from .env import CellEnv

        return CellEnv(self, **kwargs)

    def vector_env(self, num_envs: int, **kwargs: Any) -> "CellVectorEnv":
        """``num_envs`` environments stepped by one Rust call; see
        :class:`cellc.env.CellVectorEnv`."""
        from .env import CellVectorEnv

        return CellVectorEnv(self, num_envs, **kwargs)

    # -- plumbing -------------------------------------------------------------
    @property
    def native(self) -> "_native.Cell":
        """The extension module's cell object."""
        return self._c

    def __getstate__(self) -> Any:
        return self._c

    def __setstate__(self, state: Any) -> None:
        self._c = state

    def __repr__(self) -> str:
        return repr(self._c)


if TYPE_CHECKING:  # pragma: no cover
    from .env import CellEnv, CellVectorEnv
