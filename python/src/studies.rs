//! Study files (`crank study`, `crank optimise`, `crank loops`), identification from arrays
//! (`crank identify`) and the design-space map one cell at a time (for Dask and the like).

use std::path::{Path, PathBuf};

use core_::identify::{IdentifyError, IdentifyOptions, TestData};
use core_::study::design::DesignSpec;
use core_::study::design_space::{self, DesignSpaceSpec, SpaceMode};
use core_::study::loops::LoopsSpec;
use core_::study::{self as core_study, StudyError, StudyFile};
use numpy::PyReadonlyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors::{solver_error, study_error};
use crate::runner::{self, Stops};

fn paths(written: Vec<PathBuf>) -> Vec<String> {
    written
        .into_iter()
        .map(|p| p.display().to_string())
        .collect()
}

fn study_err(e: StudyError) -> PyErr {
    study_error(&e)
}

/// Runs a study file into `out` (every kind `crank study` runs); returns the files written.
/// Design-space studies take `shard` ("k/n") or `merge` as `crank study --shard/--merge` does.
#[pyfunction]
#[pyo3(signature = (path, out="figures".into(), *, shard=None, merge=false, progress=None))]
pub fn study(
    py: Python<'_>,
    path: PathBuf,
    out: PathBuf,
    shard: Option<String>,
    merge: bool,
    progress: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<String>> {
    let s = StudyFile::read(&path).map_err(study_err)?;
    let mode = match (shard.as_deref(), merge) {
        (Some(_), true) => {
            return Err(PyValueError::new_err(
                "`shard` and `merge` exclude each other",
            ))
        }
        (Some(text), false) => {
            let (k, n) = design_space::parse_shard(text).map_err(study_err)?;
            Some(SpaceMode::Shard(k, n))
        }
        (None, true) => Some(SpaceMode::Merge),
        (None, false) => None,
    };
    if mode.is_some() && !matches!(s, StudyFile::DesignSpace(..)) {
        return Err(PyValueError::new_err(
            "`shard` and `merge` apply to design-space studies only",
        ));
    }
    let total = if mode == Some(SpaceMode::Merge) {
        0
    } else {
        s.work()
    };
    let stops = if total > 0 {
        Stops::Checks
    } else {
        Stops::Never
    };
    let written = runner::run(py, progress, total, stops, move |c| {
        let tick = || c.tick();
        let r = match (&s, mode) {
            (StudyFile::DesignSpace(d, p), Some(m)) => {
                design_space::run_design_space(d, p, &out, m, &tick)
            }
            _ => s.run(&out, &tick),
        };
        r.map_err(study_err)
    })?;
    Ok(paths(written))
}

/// A design study from a path (read as `crank optimise` reads it) or a dict of its keys.
fn design_spec(spec: &Bound<'_, PyAny>) -> PyResult<DesignSpec> {
    if spec.is_instance_of::<PyDict>() {
        let d: DesignSpec = convert::spec_from(spec)?;
        d.validate().map_err(study_err)?;
        return Ok(d);
    }
    let path: PathBuf = spec.extract()?;
    StudyFile::read_design(&path).map_err(study_err)
}

/// Optimises a crank inerter (`crank optimise`): the summary (`summary.json`'s keys) with
/// `written`, the files written into `out`.
#[pyfunction]
#[pyo3(signature = (spec, out="figures/design".into(), *, progress=None))]
pub fn optimise<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyAny>,
    out: PathBuf,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let s = design_spec(spec)?;
    let total = (s.optimiser.starts * s.optimiser.sqp.max_iterations) as u64;
    let (summary, written) = runner::run(py, progress, total, Stops::Checks, move |c| {
        core_study::design::run_design(&s, &out, &|| c.tick()).map_err(study_err)
    })?;
    let d = convert::to_py(py, &summary)?;
    d.set_item("written", paths(written))?;
    Ok(d)
}

/// The simulated device tests (`crank loops`): a study file's path or a dict of its keys.
#[pyfunction]
#[pyo3(signature = (spec=None, out="figures".into(), *, progress=None))]
pub fn loops(
    py: Python<'_>,
    spec: Option<&Bound<'_, PyAny>>,
    out: PathBuf,
    progress: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<String>> {
    let (s, file): (LoopsSpec, Option<PathBuf>) = match spec {
        Some(d) if d.is_instance_of::<PyDict>() => (convert::spec_from(d)?, None),
        other => {
            let p: PathBuf = match other {
                Some(p) => p.extract()?,
                None => "studies/loops.toml".into(),
            };
            (core_study::read_spec(&p).map_err(study_err)?, Some(p))
        }
    };
    let in_file = move |e: StudyError| match &file {
        Some(p) => e.in_file(p),
        None => e,
    };
    s.validate().map_err(|e| study_err(in_file.clone()(e)))?;
    let written = runner::run(py, progress, 0, Stops::Never, move |_| {
        core_::study::loops::run(&s, &out).map_err(|e| study_err(in_file(e)))
    })?;
    Ok(paths(written))
}

/// Checks one column of test data: `n` finite samples.
fn samples(key: &str, a: PyReadonlyArray1<'_, f64>, n: Option<usize>) -> PyResult<Vec<f64>> {
    let v = a.as_array().to_vec();
    if let Some(n) = n {
        if v.len() != n {
            return Err(PyValueError::new_err(format!(
                "`{key}` has {} samples, `t` has {n}",
                v.len()
            )));
        }
    }
    if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "`{key}`[{i}] = {x} is not a finite number"
        )));
    }
    Ok(v)
}

/// Identifies x_B0, I_m0 and f_c from a device test (`crank identify`) given as arrays.
#[pyfunction]
#[pyo3(signature = (t, x, f, a=None, *, r, l, flywheel_mass, flywheel_radius, x_b0_guess=None, half_window=None))]
#[allow(clippy::too_many_arguments)]
pub fn identify<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    x: PyReadonlyArray1<'py, f64>,
    f: PyReadonlyArray1<'py, f64>,
    a: Option<PyReadonlyArray1<'py, f64>>,
    r: f64,
    l: f64,
    flywheel_mass: f64,
    flywheel_radius: f64,
    x_b0_guess: Option<f64>,
    half_window: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let t = samples("t", t, None)?;
    let n = Some(t.len());
    if let Some(i) = (1..t.len()).find(|&i| t[i] <= t[i - 1]) {
        return Err(PyValueError::new_err(format!(
            "`t`[{i}] = {} does not increase (previous {})",
            t[i],
            t[i - 1]
        )));
    }
    let data = TestData {
        x: samples("x", x, n)?,
        f: samples("f", f, n)?,
        a: a.map(|a| samples("a", a, n)).transpose()?,
        t,
    };
    let opts = IdentifyOptions {
        r,
        l,
        flywheel_mass,
        flywheel_radius,
        x_b0_guess,
        half_window,
    };
    let fit = py
        .detach(|| core_::identify::identify(&data, &opts))
        .map_err(identify_error)?;
    convert::to_py(py, &fit)
}

fn identify_error(e: IdentifyError) -> PyErr {
    match e {
        IdentifyError::Unphysical { .. } | IdentifyError::NotConverged { .. } => {
            solver_error("identification", &e)
        }
        e => PyValueError::new_err(core_study::error_chain(&e)),
    }
}

/// A design-space study read from its file.
fn space_study(path: &Path) -> PyResult<DesignSpaceSpec> {
    match StudyFile::read(path).map_err(study_err)? {
        StudyFile::DesignSpace(s, _) => Ok(s),
        _ => Err(PyValueError::new_err(format!(
            "{}: `kind` is not \"design_space\" (cells are a design-space study's)",
            path.display()
        ))),
    }
}

/// The cells of a design-space study: their indices, each evaluated on its own by
/// `evaluate_cell`.
#[pyfunction]
pub fn design_space_cells(path: PathBuf) -> PyResult<Vec<usize>> {
    let s = space_study(&path)?;
    Ok((0..s.x.cells * s.y.cells).collect())
}

/// Evaluates one cell of a design-space study (a dict with `crank study --shard`'s cell keys).
#[pyfunction]
pub fn evaluate_cell<'py>(
    py: Python<'py>,
    path: PathBuf,
    cell: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let s = space_study(&path)?;
    let total = s.x.cells * s.y.cells;
    if cell >= total {
        return Err(PyValueError::new_err(format!(
            "`cell` = {cell} is outside the allowed range: [0, {total}) (the study has {total} cells)"
        )));
    }
    let c = runner::run(py, None, 0, Stops::Never, move |_| {
        let resolved = s.resolve(&path).map_err(study_err)?;
        Ok(design_space::evaluate_cell(&s, &resolved, cell))
    })?;
    convert::to_py(py, &c)
}

/// Draws the map of a design-space study from its evaluated cells (as `crank study` does:
/// cells CSV, summary JSON, figure), written into `out`; returns the files written.
#[pyfunction]
#[pyo3(signature = (path, cells, out="figures".into()))]
pub fn design_space_map(
    py: Python<'_>,
    path: PathBuf,
    cells: &Bound<'_, PyAny>,
    out: PathBuf,
) -> PyResult<Vec<String>> {
    let s = space_study(&path)?;
    let cells: Vec<design_space::Cell> = convert::spec_from(cells)?;
    let written = runner::run(py, None, 0, Stops::Never, move |_| {
        let resolved = s.resolve(&path).map_err(study_err)?;
        design_space::map_cells(&s, &resolved, cells, &out).map_err(study_err)
    })?;
    Ok(paths(written))
}
