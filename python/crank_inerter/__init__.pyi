"""Type stubs of crank_inerter: every key with its name and default, for completion.

The defaults are the core's (``FrcSpec::default()``, ``SweepSpec::default()``); a test
checks them against ``defaults("frc")`` and ``defaults("sweep")``.
"""

import os
from typing import Any, Callable, Dict, Iterable, List, Literal, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, os.PathLike[str]]
Progress = Optional[Callable[[int, int], Any]]
Start = Union[Mapping[str, float], Tuple[float, float], Tuple[float, float, float]]
Model = Union["Oscillator", "System", "Duffing", "Linear"]

class SolverError(RuntimeError):
    """A solver or numerical failure of the core."""

class Oscillator:
    """y'' + 2 xi y' + y + g(y, y', y'') = F cos(theta); ``nonlinear(y, v, a)`` returns
    ``(g, dg_dy, dg_dv, dg_da)`` (g affine in a). Outputs: ``tr_peak``, ``tr_h1``."""

    xi: float
    forcing: float
    nonlinear: Callable[[float, float, float], Tuple[float, float, float, float]]
    def __init__(
        self,
        nonlinear: Callable[[float, float, float], Tuple[float, float, float, float]],
        *,
        xi: float,
        forcing: float,
    ) -> None: ...

class System:
    """M q'' + C q' + K q + g(q, q', q'') = f_c cos(theta) + f_s sin(theta), N degrees of
    freedom; ``nonlinear(q, v, a)`` (float64 arrays of N) returns ``(g, dg_dq, dg_dv, dg_da)``:
    g of N, the partials N x N (row i holds dg_i/d..._j)."""

    dofs: int
    def __init__(
        self,
        mass: npt.ArrayLike,
        damping: npt.ArrayLike,
        stiffness: npt.ArrayLike,
        nonlinear: Callable[[np.ndarray, np.ndarray, np.ndarray], Tuple[Any, Any, Any, Any]],
        *,
        forcing_cos: npt.ArrayLike,
        forcing_sin: Optional[npt.ArrayLike] = None,
        dof_names: Optional[Sequence[str]] = None,
    ) -> None: ...

class Duffing:
    """The core's Duffing oscillator y'' + 2 xi y' + y + alpha y^3 = F cos(theta)."""

    def __init__(self, *, xi: float, alpha: float, forcing: float) -> None: ...
    def single_harmonic_frequencies(self, amp: float) -> List[float]: ...

class Linear:
    """The core's linear oscillator y'' + 2 xi y' + y = F cos(theta)."""

    def __init__(self, *, xi: float, forcing: float) -> None: ...
    def steady_state(self, omega: float) -> Tuple[float, float]: ...

def defaults(kind: Literal["frc", "sweep"]) -> Dict[str, Any]: ...
def frequency_response(
    *,
    model: Optional[Model] = None,
    progress: Progress = None,
    label: str = "",
    inerter: Literal["crank", "classic", "none"] = "crank",
    mu_in: float = 0.5,
    xi: float = 0.02,
    l_ratio: float = 10.0,
    xb0_ratio: float = 10.0,
    fe: float = 0.05,
    excitation: Literal["force", "base"] = "force",
    coordinate: Literal["y", "phi"] = "y",
    turns: int = 0,
    cycle: int = 1,
    omega_min: float = 0.1,
    omega_max: float = 10.0,
    method: Literal["hb", "shooting"] = "hb",
    harmonics: Union[int, Literal["auto"]] = "auto",
    stability: Literal["hill", "monodromy", "none"] = "hill",
    harmonics_tol: float = 1e-6,
    dead_point_margin: float = 0.01,
    max_step: float = 0.2,
    starts: Sequence[Start] = [],
    switch: bool = False,
    system: Union[PathLike, Mapping[str, Any], None] = None,
    parameters: Mapping[str, float] = {},
    add: Mapping[str, Any] = {"parameters": {}, "nodes": [], "elements": [], "outputs": []},
) -> Dict[str, Any]:
    """Every branch of a frequency response (``crank frc``); see the module's docs for the
    result's keys and the columns' shapes and dtypes."""

def sweep(
    *,
    progress: Progress = None,
    label: str = "",
    coordinate: Literal["y", "phi"] = "y",
    direction: Literal["up", "down"] = "up",
    start: Literal["continue", "rest"] = "continue",
    omega_min: float = 0.1,
    omega_max: float = 10.0,
    omega_step: float = 0.001,
    integrator: Literal["rk4", "adaptive"] = "rk4",
    steps_per_period: Optional[int] = None,
    rtol: Optional[float] = None,
    system: Union[PathLike, Mapping[str, Any], None] = None,
    inerter: Literal["crank", "classic", "none"] = "crank",
    mu_in: float = 0.5,
    xi: float = 0.02,
    l_ratio: float = 10.0,
    xb0_ratio: float = 10.0,
    fe: float = 0.05,
    excitation: Literal["force", "base"] = "force",
    dead_point_margin: float = 0.01,
    parameters: Mapping[str, float] = {},
    add: Mapping[str, Any] = {"parameters": {}, "nodes": [], "elements": [], "outputs": []},
) -> Dict[str, Any]:
    """A frequency sweep by time integration (``crank sweep``)."""

def study(
    path: PathLike,
    out: PathLike = "figures",
    *,
    shard: Union[str, Sequence[int], None] = None,
    merge: bool = False,
    progress: Progress = None,
) -> List[str]:
    """Runs a study file (``crank study``); returns the files written."""

def optimise(
    spec: Union[PathLike, Mapping[str, Any]],
    out: PathLike = "figures/design",
    *,
    progress: Progress = None,
) -> Dict[str, Any]:
    """Optimises a crank inerter (``crank optimise``); returns summary.json's keys and ``written``."""

def loops(
    spec: Union[PathLike, Mapping[str, Any]] = "studies/loops.toml",
    out: PathLike = "figures",
    *,
    progress: Progress = None,
) -> List[str]:
    """The simulated device tests (``crank loops``); returns the files written."""

def identify(
    t: npt.ArrayLike,
    x: npt.ArrayLike,
    f: npt.ArrayLike,
    a: Optional[npt.ArrayLike] = None,
    *,
    r: float,
    l: float,
    flywheel_mass: float,
    flywheel_radius: float,
    x_b0_guess: Optional[float] = None,
    half_window: Optional[int] = None,
) -> Dict[str, Any]:
    """x_B0, I_m0 and f_c from a device test (``crank identify``)."""

def design_space_cells(path: PathLike) -> List[int]:
    """The cells (indices) of a design-space study."""

def evaluate_cell(path: PathLike, cell: int) -> Dict[str, Any]:
    """One cell of a design-space study, evaluated on its own."""

def design_space_map(
    path: PathLike, cells: Iterable[Mapping[str, Any]], out: PathLike = "figures"
) -> List[str]:
    """The map of a design-space study drawn from its cells; returns the files written."""

def to_dataframe(result: Mapping[str, Any]) -> Any:
    """A response or sweep as a pandas DataFrame (needs pandas)."""
