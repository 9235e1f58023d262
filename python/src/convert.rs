//! Python values to the core's specs (serde, through pythonize) and the core's results back to
//! Python: the same structure and key names as `crank frc --json` and `crank sweep --json`, with
//! every per-point column a numpy array.

use core_::response::{FrequencyResponse, ResponseBranch, ResponsePoint};
use core_::sweep::{SweepPoint, SweepResult};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// A spec from a Python value (a dict of TOML keys): a wrong key or type is a `ValueError`
/// naming the key by its path (`bounds.r`, `starts[0].omega`).
pub fn spec_from<T: DeserializeOwned>(value: &Bound<'_, PyAny>) -> PyResult<T> {
    let mut de = pythonize::Depythonizer::from_object(value);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if path.is_empty() || path == "." {
            PyValueError::new_err(inner.to_string())
        } else {
            PyValueError::new_err(format!("`{path}`: {inner}"))
        }
    })
}

/// Any serialisable value as Python (dicts, lists, floats, strings).
pub fn to_py<'py, T: Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, value).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

fn dict_of<'py, T: Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyDict>> {
    Ok(to_py(py, value)?.cast_into::<PyDict>()?)
}

/// A float64 column of the points.
fn column<'py, P>(
    py: Python<'py>,
    points: &[P],
    f: impl Fn(&P) -> f64,
) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, points.iter().map(f).collect())
}

/// An int64 column of the points.
fn int_column<'py, P>(
    py: Python<'py>,
    points: &[P],
    f: impl Fn(&P) -> i64,
) -> Bound<'py, PyArray1<i64>> {
    PyArray1::from_vec(py, points.iter().map(f).collect())
}

/// Rows of pairs as an (n, m, 2) float64 array, rows shorter than the longest padded with NaN.
fn pairs<'py>(py: Python<'py>, rows: &[&[(f64, f64)]]) -> PyResult<Bound<'py, PyAny>> {
    let m = rows.iter().map(|r| r.len()).max().unwrap_or(0);
    let mut flat = Vec::with_capacity(rows.len() * m * 2);
    for r in rows {
        for k in 0..m {
            let (a, b) = r.get(k).copied().unwrap_or((f64::NAN, f64::NAN));
            flat.extend([a, b]);
        }
    }
    Ok(PyArray1::from_vec(py, flat)
        .reshape([rows.len(), m, 2])?
        .into_any())
}

/// Sets `key` unless the dict has it already (then `point_<key>`: a model's output named like a
/// summary key keeps both).
fn set_column<'py>(
    d: &Bound<'py, PyDict>,
    key: &str,
    value: impl IntoPyObject<'py>,
) -> PyResult<()> {
    if d.contains(key)? {
        d.set_item(format!("point_{key}"), value)
    } else {
        d.set_item(key, value)
    }
}

/// A frequency response: `crank frc --json`'s summary (branches with their events) with the
/// response's names (`method`, `dofs`, `outputs`, `limits`, the range) and each branch's
/// per-point columns.
pub fn response<'py>(py: Python<'py>, resp: &FrequencyResponse) -> PyResult<Bound<'py, PyDict>> {
    let d = dict_of(py, &resp.summary())?;
    d.set_item("method", &resp.method)?;
    d.set_item("omega_min", resp.omega_min)?;
    d.set_item("omega_max", resp.omega_max)?;
    d.set_item("dead_point_margin", resp.limit_margin)?;
    d.set_item("dofs", &resp.dofs)?;
    d.set_item("outputs", &resp.outputs)?;
    d.set_item("limits", &resp.limits)?;
    let branches = d
        .get_item("branches")?
        .ok_or_else(|| PyRuntimeError::new_err("a summary without branches"))?
        .cast_into::<PyList>()?;
    for (b, summary) in resp.branches.iter().zip(branches.iter()) {
        branch_columns(py, resp, b, &summary.cast_into::<PyDict>()?)?;
    }
    Ok(d)
}

/// Adds a branch's per-point columns to its summary dict.
fn branch_columns(
    py: Python<'_>,
    resp: &FrequencyResponse,
    b: &ResponseBranch,
    d: &Bound<'_, PyDict>,
) -> PyResult<()> {
    let p = &b.points;
    set_column(d, "omega", column(py, p, |q| q.omega))?;
    for (k, name) in resp.outputs.iter().enumerate() {
        set_column(d, name, column(py, p, |q| q.output(k)))?;
    }
    if !resp.outputs.is_empty() {
        set_column(d, "tr", column(py, p, |q| q.output(0)))?;
    }
    for (i, dof) in resp.dofs.iter().enumerate() {
        let at = |v: &[f64]| v.get(i).copied().unwrap_or(f64::NAN);
        set_column(d, &format!("{dof}_max"), column(py, p, |q| at(&q.q_max)))?;
        set_column(d, &format!("{dof}_min"), column(py, p, |q| at(&q.q_min)))?;
    }
    let stable: Vec<bool> = p.iter().map(|q| q.stable).collect();
    set_column(d, "stable", PyArray1::from_vec(py, stable))?;
    let rows: Vec<&[(f64, f64)]> = p.iter().map(|q| q.multipliers.as_slice()).collect();
    set_column(d, "multipliers", pairs(py, &rows)?)?;
    let rows: Vec<&[(f64, f64)]> = p.iter().map(|q| q.limits.as_slice()).collect();
    set_column(d, "limit_gaps", pairs(py, &rows)?)?;
    set_column(
        d,
        "point_harmonics",
        column(py, p, |q| q.harmonics.map_or(f64::NAN, |h| h as f64)),
    )?;
    set_column(
        d,
        "tail_share",
        column(py, p, |q| q.tail_share.unwrap_or(f64::NAN)),
    )?;
    if p.iter().any(|q| q.motion.is_some()) {
        let motion: Vec<_> = p.iter().map(|q| q.motion).collect();
        set_column(d, "motion", to_py(py, &motion)?)?;
    }
    let states: Vec<_> = p
        .iter()
        .map(|q: &ResponsePoint| PyArray1::from_slice(py, &q.state))
        .collect();
    set_column(d, "state", PyList::new(py, states)?)?;
    Ok(())
}

/// A sweep: `crank sweep --json`'s result with `points` a dict of per-point columns.
pub fn sweep<'py>(py: Python<'py>, res: &SweepResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("points", sweep_columns(py, &res.points)?)?;
    d.set_item("jumps", to_py(py, &res.jumps)?)?;
    d.set_item("end", to_py(py, &res.end)?)?;
    Ok(d)
}

/// The columns of a sweep's points (the keys of `crank sweep --json`'s points).
fn sweep_columns<'py>(py: Python<'py>, p: &[SweepPoint]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("omega", column(py, p, |q| q.omega))?;
    d.set_item("tr", column(py, p, |q| q.tr))?;
    d.set_item("y_max", column(py, p, |q| q.y_max))?;
    d.set_item("y_min", column(py, p, |q| q.y_min))?;
    d.set_item("periods", int_column(py, p, |q| q.periods as i64))?;
    d.set_item("period", int_column(py, p, |q| q.period as i64))?;
    let motion: Vec<_> = p.iter().map(|q| q.motion).collect();
    d.set_item("motion", to_py(py, &motion)?)?;
    d.set_item("turns", int_column(py, p, |q| i64::from(q.turns)))?;
    d.set_item("q0", column(py, p, |q| q.q0))?;
    d.set_item("dq0", column(py, p, |q| q.dq0))?;
    let width = p.iter().map(|q| q.full_state.len()).max().unwrap_or(0);
    if width > 0 {
        let flat: Vec<f64> = p
            .iter()
            .flat_map(|q| (0..width).map(|k| q.full_state.get(k).copied().unwrap_or(f64::NAN)))
            .collect();
        d.set_item(
            "full_state",
            PyArray1::from_vec(py, flat).reshape([p.len(), width])?,
        )?;
    }
    let crossings = int_column(py, p, |q| q.dead_point_crossings as i64);
    d.set_item("dead_point_crossings", crossings)?;
    Ok(d)
}
