"""Nonlinear dynamics of crank-inerter vibration isolators, from Python.

The functions take the keys of the study files (and of the ``crank`` command's flags) as
keyword arguments, with the same names and defaults, and return what ``crank ... --json``
prints, with every per-point column a numpy array:

=========================  =====================================================================
``frequency_response``     ``crank frc``: every branch of a response by HB or shooting
``sweep``                  ``crank sweep``: a frequency sweep by time integration
``study``                  ``crank study``: a study file (``--shard k/n`` and ``--merge`` too)
``optimise``               ``crank optimise``: the design of a crank inerter
``identify``               ``crank identify``: x_B0, I_m0 and f_c from a device test (arrays)
``loops``                  ``crank loops``: the simulated device tests
``design_space_cells``     the cells of a design-space study, ...
``evaluate_cell``          ... each evaluated on its own (map them over Dask), ...
``design_space_map``       ... and the map drawn from them, as ``crank study`` draws it
``to_dataframe``           a response or sweep as a pandas DataFrame (if pandas is installed)
``Oscillator``, ``System`` a model of your own: the nonlinear force as a Python callable
``Duffing``, ``Linear``    the core's built-in oscillators
=========================  =====================================================================

Errors: bad input raises ``ValueError`` (its message names the key), a solver failure
``SolverError`` (a ``RuntimeError``), a file that cannot be read or written ``OSError``.
Long runs release the GIL; Ctrl-C raises ``KeyboardInterrupt`` (see ``README.md`` for what
stops at once and what finishes in the background).
"""

from __future__ import annotations

import os
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence

import numpy as np

from . import _core
from ._core import Duffing, Linear, Oscillator, SolverError, System

__version__ = _core.__version__

__all__ = [
    "frequency_response",
    "sweep",
    "study",
    "optimise",
    "identify",
    "loops",
    "design_space_cells",
    "evaluate_cell",
    "design_space_map",
    "to_dataframe",
    "defaults",
    "Oscillator",
    "System",
    "Duffing",
    "Linear",
    "SolverError",
]

Progress = Optional[Callable[[int, int], Any]]

# Keys of the model swept (FrcSpec) that a sweep takes; the others are continuation's.
_SWEEP_MODEL_KEYS = (
    "system",
    "inerter",
    "mu_in",
    "xi",
    "l_ratio",
    "xb0_ratio",
    "fe",
    "excitation",
    "dead_point_margin",
    "parameters",
    "add",
)


def defaults(kind: str) -> Dict[str, Any]:
    """The core's default value of every key of ``kind``: ``"frc"`` (``FrcSpec``, the keys of
    ``frequency_response``) or ``"sweep"`` (``SweepSpec``)."""
    return _core.defaults(kind)


def _plain(value: Any) -> Any:
    """Python values as serde reads them: numpy scalars and arrays to numbers and lists,
    path-like objects to strings, tuples to lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _start(s: Any) -> Any:
    """A start as a table; ``(omega, amplitude[, sine])`` is accepted too."""
    if isinstance(s, (tuple, list)) and 2 <= len(s) <= 3:
        keys = ("omega", "amplitude", "sine")
        return dict(zip(keys, s))
    return s


def _spec(kwargs: Mapping[str, Any]) -> Dict[str, Any]:
    spec = {k: _plain(v) for k, v in kwargs.items()}
    if "starts" in spec and isinstance(spec["starts"], list):
        spec["starts"] = [_start(s) for s in spec["starts"]]
    return spec


def frequency_response(
    *, model: Any = None, progress: Progress = None, **kwargs: Any
) -> Dict[str, Any]:
    """Every branch of a frequency response (``crank frc``).

    Keyword arguments are the keys of a study file's curve (the core's ``FrcSpec``), with
    its defaults (Fig. 15's isolator): ``inerter``, ``mu_in``, ``xi``, ``l_ratio``,
    ``xb0_ratio``, ``fe``, ``excitation`` ("force" or "base"), ``coordinate`` ("y" or "phi"),
    ``turns``, ``cycle``, ``omega_min``, ``omega_max``, ``method`` ("hb" or "shooting"),
    ``harmonics`` (a number or "auto"), ``stability``, ``harmonics_tol``,
    ``dead_point_margin``, ``max_step``, ``starts`` (tables ``{omega, amplitude, sine}`` or
    tuples), ``switch`` (switch at branch points, in y and phi, and start the period-2
    and period-4 branches at period doublings, in y; by HB or shooting; doubled branches carry
    ``cycle``), ``system`` (a system file's path, or an inline table, for an N-DOF network) and
    ``parameters`` (the system's named numbers), ``add`` (nodes, elements and outputs added to
    the system). See ``defaults("frc")``.

    ``model``: an ``Oscillator``, ``System``, ``Duffing`` or ``Linear`` instead of the
    isolator; only the solver's keys then apply (range, method, harmonics, stability,
    harmonics_tol, dead_point_margin, max_step, starts, switch, label).

    Returns ``crank frc --json``'s summary, a dict with ``branches`` (each with
    ``end_reason``, ``end_message``, ``points`` (the count), ``harmonics``, ``abs_y_max``,
    ``peak``, ``peak_all`` and ``events``: dicts with ``kind``, ``omega``, ``stable_after``,
    ``located``, ``after`` and the values there by name), plus the response's ``method``,
    ``omega_min``, ``omega_max``, ``dead_point_margin``, ``dofs``, ``outputs``, ``limits``, and
    per branch the per-point columns, each a numpy array of the branch's n points:
    ``omega`` (n,) float64; one (n,) float64 per output (``tr_peak``, ``tr_h1``,
    ``inerter_force_peak`` for the isolators) and ``tr`` (the first output); ``<dof>_max``,
    ``<dof>_min`` (n,) float64 (``y_max``, ``y_min`` for one degree of freedom); ``stable``
    (n,) bool; ``multipliers`` (n, m, 2) float64 (Floquet multipliers, re and im, by
    decreasing modulus); ``limit_gaps`` (n, L, 2) float64; ``point_harmonics`` (n,) float64 (NaN for shooting);
    ``tail_share`` (n,) float64 (NaN where not HB); ``state``, a list of n float64 arrays (the
    solver's unknowns); ``motion`` (crank-angle responses) a list of n strings.

    Raises ``ValueError`` naming the key for bad input, ``SolverError`` if the solver
    cannot start, ``OSError`` if a system file cannot be read.
    """
    return _core.frequency_response(_spec(kwargs), model, progress)


def sweep(*, progress: Progress = None, **kwargs: Any) -> Dict[str, Any]:
    """A frequency sweep by time integration (``crank sweep``).

    Keyword arguments: the sweep's keys (the core's ``SweepSpec``: ``label``, ``coordinate``,
    ``direction`` ("up"/"down"), ``start`` ("continue"/"rest"), ``omega_min``, ``omega_max``,
    ``omega_step``, ``integrator`` ("rk4"/"adaptive"), ``steps_per_period``, ``rtol``; see
    ``defaults("sweep")``) and the swept isolator's (``system``, ``inerter``, ``mu_in``,
    ``xi``, ``l_ratio``, ``xb0_ratio``, ``fe``, ``excitation``, ``dead_point_margin``,
    ``parameters``), as ``crank sweep`` takes them.

    Returns ``crank sweep --json``'s result: ``points`` a dict of columns over the n
    frequencies, each a numpy array (``omega``, ``tr``, ``y_max``, ``y_min``, ``q0``, ``dq0``
    (n,) float64; ``periods``, ``period``, ``turns``, ``dead_point_crossings`` (n,) int64;
    ``full_state`` (n, 2N) float64 for N > 1; ``motion`` a list), ``jumps`` (a list of dicts
    ``omega_from``, ``omega_to``, ``tr_from``, ``tr_to``) and ``end`` (``{"reason": ...}``).
    """
    sweep_keys = set(_core.defaults("sweep"))
    frc_keys = set(_core.defaults("frc"))
    sweep_spec: Dict[str, Any] = {}
    model: Dict[str, Any] = {}
    for key, value in _spec(kwargs).items():
        if key in ("omega_min", "omega_max", "label"):
            sweep_spec[key] = value
            model[key] = value
        elif key in _SWEEP_MODEL_KEYS:
            model[key] = value
        elif key in frc_keys and key not in sweep_keys:
            raise ValueError(
                f"`{key}` does not apply to a sweep (it is a frequency response's key); "
                f"the sweep's keys: {sorted(sweep_keys)}, the isolator's: {list(_SWEEP_MODEL_KEYS)}"
            )
        else:
            sweep_spec[key] = value
    return _core.sweep(sweep_spec, model, progress)


def study(
    path: "str | os.PathLike[str]",
    out: "str | os.PathLike[str]" = "figures",
    *,
    shard: "str | Sequence[int] | None" = None,
    merge: bool = False,
    progress: Progress = None,
) -> List[str]:
    """Runs a study file (``crank study PATH --out OUT``); returns the files written.

    Design-space studies: ``shard="k/n"`` (or ``(k, n)``) computes shard k of n into
    ``OUT/<name>_shards/``, ``merge=True`` merges the shards and draws the map. ``progress``
    is called as ``progress(done, total)`` where the study reports work (design studies).
    """
    if shard is not None and not isinstance(shard, str):
        k, n = shard
        shard = f"{int(k)}/{int(n)}"
    return _core.study(os.fspath(path), os.fspath(out), shard=shard, merge=merge, progress=progress)


def optimise(
    spec: "str | os.PathLike[str] | Mapping[str, Any]",
    out: "str | os.PathLike[str]" = "figures/design",
    *,
    progress: Progress = None,
) -> Dict[str, Any]:
    """Optimises a crank inerter (``crank optimise SPEC --out OUT``): ``spec`` is a design
    study's path or a dict of its keys (``isolator``, ``bounds``, ``limits``, ``baseline``,
    ``optimiser``, ...). Returns ``summary.json``'s contents, with ``written``: the files
    written into ``out``. ``progress(done, total)`` counts SQP iterations. A problem no start
    can meet is an outcome, not an error: ``feasible`` is then False and ``design`` the
    least-violating design found, with every file written."""
    if isinstance(spec, Mapping):
        return _core.optimise(_plain(spec), os.fspath(out), progress=progress)
    return _core.optimise(os.fspath(spec), os.fspath(out), progress=progress)


def loops(
    spec: "str | os.PathLike[str] | Mapping[str, Any]" = "studies/loops.toml",
    out: "str | os.PathLike[str]" = "figures",
    *,
    progress: Progress = None,
) -> List[str]:
    """The simulated device tests (``crank loops --spec SPEC --out OUT``): a loops study's path
    or a dict of its keys; returns the files written."""
    arg = _plain(spec) if isinstance(spec, Mapping) else os.fspath(spec)
    return _core.loops(arg, os.fspath(out), progress=progress)


def identify(
    t: Any,
    x: Any,
    f: Any,
    a: Any = None,
    *,
    r: float,
    l: float,
    flywheel_mass: float,
    flywheel_radius: float,
    x_b0_guess: Optional[float] = None,
    half_window: Optional[int] = None,
) -> Dict[str, Any]:
    """Identifies x_B0, the crankshaft inertia I_m0 and the friction f_c from a device test
    (``crank identify``): time ``t`` [s], displacement ``x`` [m], force ``f`` [N] and
    optionally acceleration ``a`` [m/s^2], 1-D arrays of one length (at least 20 samples,
    ``t`` increasing). Returns ``crank identify --json``'s keys (``x_b0``, ``x_b0_se``,
    ``crankshaft_inertia``, ``friction``, their standard errors, ``rms``, ...)."""

    def column(v: Any) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(v, dtype=np.float64).reshape(-1))

    return _core.identify(
        column(t),
        column(x),
        column(f),
        None if a is None else column(a),
        r=float(r),
        l=float(l),
        flywheel_mass=float(flywheel_mass),
        flywheel_radius=float(flywheel_radius),
        x_b0_guess=None if x_b0_guess is None else float(x_b0_guess),
        half_window=None if half_window is None else int(half_window),
    )


def design_space_cells(path: "str | os.PathLike[str]") -> List[int]:
    """The cells of a design-space study, as indices j * nx + i, for ``evaluate_cell``."""
    return _core.design_space_cells(os.fspath(path))


def evaluate_cell(path: "str | os.PathLike[str]", cell: int) -> Dict[str, Any]:
    """Evaluates one cell of a design-space study: a dict of the keys ``crank study --shard``
    writes per cell (``index``, ``i``, ``j``, ``x``, ``y``, ``peak_tr``, ``violations``,
    ``feasible``, ``error``). Independent of every other cell: map it over Dask, a process
    pool or a cluster."""
    return _core.evaluate_cell(os.fspath(path), int(cell))


def design_space_map(
    path: "str | os.PathLike[str]",
    cells: Iterable[Mapping[str, Any]],
    out: "str | os.PathLike[str]" = "figures",
) -> List[str]:
    """Draws a design-space study's map from its evaluated cells (every cell once), writing
    what ``crank study`` writes (``<name>_cells.csv``, ``<name>_summary.json``, the figure)
    into ``out``, by way of one shard file merged as ``crank study --merge`` does. Returns
    the files written."""
    return _core.design_space_map(os.fspath(path), [_plain(c) for c in cells], os.fspath(out))


def _frame_columns(columns: Mapping[str, Any], n: int) -> Dict[str, Any]:
    """The 1-D columns of length n (arrays and lists), others left out."""
    out: Dict[str, Any] = {}
    for key, v in columns.items():
        if isinstance(v, np.ndarray) and v.ndim == 1 and len(v) == n:
            out[key] = v
        elif isinstance(v, list) and len(v) == n and all(
            x is None or isinstance(x, str) for x in v
        ):
            out[key] = v
    return out


def to_dataframe(result: Mapping[str, Any]) -> Any:
    """A frequency response (one row per point, with its ``branch``) or a sweep (one row per
    frequency) as a pandas DataFrame; the 1-D columns only (``multipliers`` and ``state``
    stay in the result). Needs pandas (``pip install pandas``)."""
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("to_dataframe needs pandas: pip install pandas") from e
    if "branches" in result:
        frames = []
        for k, b in enumerate(result["branches"]):
            n = len(b["omega"])
            cols = _frame_columns(b, n)
            cols.pop("points", None)
            frame = pd.DataFrame(cols)
            frame.insert(0, "branch", k)
            frames.append(frame)
        if not frames:
            return pd.DataFrame()
        return pd.concat(frames, ignore_index=True)
    if "points" in result:
        pts = result["points"]
        return pd.DataFrame(_frame_columns(pts, len(pts["omega"])))
    raise ValueError("to_dataframe takes a frequency response or a sweep (a dict with `branches` or `points`)")
