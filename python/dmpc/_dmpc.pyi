"""Type stubs of the extension module dmpc._dmpc (the Rust library)."""

from os import PathLike
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
Array = npt.NDArray[np.float64]
ScenarioLike = Union["Scenario", str, PathLike[str]]

CONTAINS_TOL: float
__version__: str

class DmpcError(Exception): ...
class ScenarioError(DmpcError): ...
class DesignError(DmpcError): ...
class SetError(DmpcError): ...
class SolverError(DmpcError): ...

class Scenario:
    """A scenario file (TOML), validated when loaded."""

    @staticmethod
    def load(path: Union[str, PathLike[str]]) -> "Scenario":
        """Loads and validates a scenario file; raises ScenarioError naming the field."""
    @staticmethod
    def from_toml(text: str, name: str = "<string>") -> "Scenario":
        """Validates scenario text; `name` stands for the file in messages."""
    @property
    def name(self) -> str: ...
    @property
    def path(self) -> Path: ...
    @property
    def kind(self) -> str:
        """'single', 'team', 'uav-team', 'variable-horizon' or 'predict'."""
    @property
    def text(self) -> str: ...

class Polytope:
    """{x : P x <= q, E x = f}. `-` Pontryagin difference, `+` Minkowski sum,
    `&` intersection, `M @ p` image, `x in p` membership."""

    def __init__(
        self,
        P: ArrayLike,
        q: ArrayLike,
        E: Optional[ArrayLike] = None,
        f: Optional[ArrayLike] = None,
    ) -> None: ...
    @staticmethod
    def box(upper: ArrayLike, lower: Optional[ArrayLike] = None) -> "Polytope":
        """lower <= x <= upper (lower = -upper when omitted)."""
    @property
    def P(self) -> Array: ...
    @property
    def q(self) -> Array: ...
    @property
    def E(self) -> Array: ...
    @property
    def f(self) -> Array: ...
    @property
    def dim(self) -> int: ...
    def pdiff(self, other: "Polytope") -> "Polytope":
        """Pontryagin difference self ~ other (eq. 2.10)."""
    def minkowski(self, other: "Polytope") -> "Polytope": ...
    def intersect(self, other: "Polytope") -> "Polytope": ...
    def image(self, M: ArrayLike) -> "Polytope": ...
    def project(self, keep: Sequence[int]) -> "Polytope": ...
    def minimal(self) -> "Polytope": ...
    def contains(self, other: Union[ArrayLike, "Polytope"], tol: float = ...) -> bool: ...
    def volume(self) -> float: ...
    def vertices(self) -> Array:
        """Vertices as rows, shape (nv, dim)."""
    def is_empty(self) -> bool: ...
    def is_bounded(self) -> bool: ...
    def chebyshev_center(self) -> Optional[tuple[Array, float]]: ...
    def support(self, c: ArrayLike) -> float: ...
    def __sub__(self, other: "Polytope") -> "Polytope": ...
    def __add__(self, other: "Polytope") -> "Polytope": ...
    def __and__(self, other: "Polytope") -> "Polytope": ...
    def __rmatmul__(self, M: ArrayLike) -> "Polytope": ...
    def __contains__(self, x: ArrayLike) -> bool: ...

class Design:
    """A robust design (Section 2.3)."""

    @property
    def horizon(self) -> int: ...
    @property
    def dims(self) -> tuple[int, int, int]:
        """(nx, nu, ny)."""
    @property
    def robust(self) -> bool: ...
    @property
    def A(self) -> Array: ...
    @property
    def B(self) -> Array: ...
    @property
    def C(self) -> Array: ...
    @property
    def D(self) -> Array: ...
    @property
    def K(self) -> list[Array]:
        """Candidate-policy gains K(j), j = 0..N-1 (eq. 2.9)."""
    @property
    def L(self) -> list[Array]:
        """State transitions L(j), j = 0..N."""
    @property
    def Y_rows(self) -> Array:
        """P of Y(j) = {y : P y <= q(j)} (eq. 2.8)."""
    @property
    def Y_offsets(self) -> Array:
        """q(j), one row per j = 0..N."""
    @property
    def cone_radii(self) -> list[list[float]]: ...
    def Y(self, j: int) -> Polytope: ...
    @property
    def terminal(self) -> Polytope: ...
    @property
    def W(self) -> Polytope: ...
    @property
    def delta_max(self) -> float: ...
    @property
    def alpha(self) -> Optional[float]: ...
    @property
    def beta(self) -> Optional[float]: ...
    @property
    def beta_exact(self) -> Optional[bool]: ...
    @property
    def convergence_guaranteed(self) -> Optional[bool]: ...
    @property
    def convergence_note(self) -> Optional[str]: ...
    @property
    def scenario(self) -> Scenario: ...

class Controller:
    """Algorithm 2.1 online, with the candidate fallback of Remark 2.4."""

    def __init__(
        self,
        source: Union[Design, ScenarioLike],
        *,
        nominal: bool = False,
        solver: Optional[str] = None,
    ) -> None: ...
    def step(
        self, x: ArrayLike
    ) -> tuple[Optional[Array], Optional[dict[str, Any]], dict[str, Any]]:
        """(u, plan, info) at measured state x."""
    def reset(self) -> None: ...
    @property
    def solver(self) -> str: ...

def design(
    scenario: ScenarioLike, *, nominal: bool = False, solver: Optional[str] = None
) -> Design: ...
def simulate(
    scenario: ScenarioLike,
    *,
    runs: Optional[int] = None,
    steps: Optional[int] = None,
    seed: Optional[int] = None,
    nominal: bool = False,
    vertices: bool = False,
    solver: Optional[str] = None,
    records: bool = False,
) -> dict[str, Any]: ...
def simulate_team(
    scenario: ScenarioLike,
    *,
    method: Optional[str] = None,
    runs: Optional[int] = None,
    steps: Optional[int] = None,
    seed: Optional[int] = None,
    vertices: bool = False,
    solver: Optional[str] = None,
) -> dict[str, Any]: ...
def run(
    scenario: ScenarioLike,
    *,
    out: Optional[Union[str, PathLike[str]]] = None,
    vehicles: Optional[int] = None,
    steps: Optional[int] = None,
    seed: Optional[int] = None,
    clock: Optional[str] = None,
    deadline_ms: Optional[float] = None,
    time_scale: Optional[float] = None,
    solver: Optional[str] = None,
    extra_args: Sequence[str] = (),
    bin_dir: Optional[Union[str, PathLike[str]]] = None,
    timeout: Optional[float] = None,
) -> dict[str, Any]: ...
def sets(scenario: ScenarioLike, *, max_iterations: int = 200) -> dict[str, Any]: ...
def predict(
    scenario: ScenarioLike, *, wa: Optional[float] = None, wp: Optional[float] = None
) -> dict[str, Any]: ...
def bound(
    z: float, *, n: int, m: int, lam: float, sigma_min: float, sigma_max: float
) -> float: ...
def mrci(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    Y: Polytope,
    W: Polytope,
    max_iterations: int = 200,
) -> tuple[Polytope, int]: ...
def mroa(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    K: ArrayLike,
    Y: Polytope,
    W: Polytope,
    max_iterations: int = 200,
) -> tuple[Polytope, int]: ...
