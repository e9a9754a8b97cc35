"""Type stubs of the extension module `cellc._native` (the Rust half of `cellc`).

Most users want the wrappers in `cellc` and `cellc.env`, which turn the JSON texts and
byte buffers below into dicts and numpy arrays.
"""

from os import PathLike
from typing import List, Optional, Tuple, Union

__version__: str

class CompileError(Exception):
    """`args` = (rendered diagnostics, JSON list of the diagnostics)."""

class UnsafeActionError(ValueError):
    """An action the shield does not allow in the current state."""

def compile(
    path: Optional[Union[str, PathLike[str]]] = None,
    text: Optional[str] = None,
    interrupt: Optional[float] = None,
    repair_s: Optional[float] = None,
    speed: Optional[float] = None,
) -> Cell: ...
def merge_parts(parts: List[str]) -> str:
    """Merge parts (JSON texts of `cellc verify --paths`): JSON with `cell`, `seed`,
    `properties` (a report, or null for an SPRT that needs more paths) and `more`
    (`index`, `from`, `suggested` of each such SPRT)."""

class Cell:
    name: str
    path: Optional[str]
    text: str
    overrides: Tuple[Optional[float], Optional[float], Optional[float]]
    robots: List[str]
    tasks: List[str]
    tick_s: float
    warnings: str
    properties: List[Tuple[str, str]]
    action_names: List[str]
    def with_overrides(
        self,
        interrupt: Optional[float] = None,
        repair_s: Optional[float] = None,
        speed: Optional[float] = None,
    ) -> Cell: ...
    def prism(self, model: str = "mdp") -> Tuple[str, str]: ...
    def verify(
        self,
        method: Optional[str] = None,
        alpha: float = 0.01,
        beta: float = 0.01,
        delta: float = 0.01,
        confidence: float = 0.99,
        width: float = 0.01,
        max_path: int = 10000,
        seed: int = 0,
        check: bool = False,
        scheduler: str = "random",
        episodes: Optional[int] = None,
    ) -> str: ...
    def part(
        self,
        start: int,
        end: int,
        only: Optional[List[int]] = None,
        method: Optional[str] = None,
        alpha: float = 0.01,
        beta: float = 0.01,
        delta: float = 0.01,
        confidence: float = 0.99,
        width: float = 0.01,
        max_path: int = 10000,
        seed: int = 0,
        check: bool = False,
        scheduler: str = "random",
        episodes: Optional[int] = None,
    ) -> str: ...
    def explore(self, max_states: int = 10000000) -> str: ...
    def simulate(
        self,
        scheduler: str = "greedy",
        cycles: int = 100,
        seed: int = 0,
        train_episodes: Optional[int] = None,
        check: bool = False,
    ) -> str: ...
    def optimal(self, budget_s: float = 10.0, seed: int = 0) -> str: ...
    def env_core(self, max_steps: int = 10000, monitor: bool = True) -> Env: ...
    def vec_env_core(self, n: int, max_steps: int = 10000, monitor: bool = False) -> VecEnv: ...
    def obs_high(self) -> List[int]: ...

class Env:
    n_actions: int
    obs_len: int
    elapsed_s: float
    steps: int
    violations: int
    first_violation: Optional[str]
    def seed(self, seed: int) -> None: ...
    def reset(self) -> Tuple[bytearray, bytearray]: ...
    def step(self, id: int) -> Tuple[bytearray, float, bool, bool, bool, bytearray]: ...
    def best_allowed(self) -> int: ...
    def evaluations(self) -> List[Tuple[int, float, Optional[float]]]: ...
    def bench_steps(self, n: int, seed: int) -> float: ...

class VecEnv:
    num_envs: int
    violations: int
    def seed(self, seed: int) -> None: ...
    def reset(self) -> Tuple[bytearray, bytearray]: ...
    def step(
        self, actions: bytes
    ) -> Tuple[bytearray, bytearray, bytes, bytearray, bytearray, bytearray]: ...
