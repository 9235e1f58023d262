//! `frequency_response` and `sweep`: the keys of the core's `FrcSpec` and `SweepSpec` (the
//! study files' and `crank frc` / `crank sweep`'s), checked by the specs' own `validate`, run by
//! their own `run`; or a frequency response of a model given from Python.

use core_::model::ForcedSystem;
use core_::response::FrequencyResponse;
use core_::study::frc::FrcSpec;
use core_::study::sweep::SweepSpec;
use core_::study::StudyError;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors::study_error;
use crate::models::{Model, OscillatorRun, SystemRun};
use crate::runner::{self, Control, Stops};

/// The keys that apply to a model given from Python (the others describe the isolator or
/// system the core builds).
const MODEL_KEYS: [&str; 11] = [
    "label",
    "omega_min",
    "omega_max",
    "dead_point_margin",
    "method",
    "harmonics",
    "harmonics_tol",
    "stability",
    "max_step",
    "starts",
    "switch",
];

/// The frequency response of the spec's isolator or system, or of `model`.
#[pyfunction]
#[pyo3(signature = (spec, model=None, progress=None))]
pub fn frequency_response<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyDict>,
    model: Option<&Bound<'py, PyAny>>,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let frc: FrcSpec = convert::spec_from(spec.as_any())?;
    let resp = match model {
        None => {
            frc.validate().map_err(|e| study_error(&e))?;
            runner::run(py, progress, 0, Stops::Never, move |_| {
                frc.run().map_err(|e| study_error(&e))
            })?
        }
        Some(m) => {
            for key in spec.keys() {
                let key: String = key.extract()?;
                if !MODEL_KEYS.contains(&key.as_str()) {
                    return Err(PyValueError::new_err(format!(
                        "`{key}` does not apply with `model` (it describes the built-in isolator or system); the keys that do: {MODEL_KEYS:?}"
                    )));
                }
            }
            frc.validate().map_err(|e| study_error(&e))?;
            let model = Model::extract(m)?;
            let stops = if model.calls_python() {
                Stops::Checks
            } else {
                Stops::Never
            };
            runner::run(py, progress, 0, stops, move |c| {
                solve_model(&frc, &model, c).map_err(|e| study_error(&e))
            })?
        }
    };
    convert::response(py, &resp)
}

/// Runs the spec's method on a model from Python.
fn solve_model(
    spec: &FrcSpec,
    model: &Model,
    control: &Control,
) -> Result<FrequencyResponse, StudyError> {
    match model {
        Model::Oscillator { xi, forcing, f } => {
            let run = OscillatorRun {
                xi: *xi,
                forcing: *forcing,
                f,
                control,
            };
            solve(spec, &run)
        }
        Model::System {
            linear,
            cos,
            sin,
            f,
            names,
        } => {
            let run = SystemRun {
                linear,
                cos,
                sin,
                f,
                names: names.as_deref(),
                control,
            };
            solve(spec, &run)
        }
        Model::Duffing(d) => solve(spec, d),
        Model::Linear(l) => solve(spec, l),
    }
}

/// The spec's method and options on any model.
fn solve<S: ForcedSystem>(spec: &FrcSpec, model: &S) -> Result<FrequencyResponse, StudyError> {
    spec.run_on(model)
}

/// A sweep by time integration: `sweep` holds the `SweepSpec` keys, `model` the `FrcSpec` keys
/// of the isolator or system swept (split in Python).
#[pyfunction]
#[pyo3(signature = (sweep, model, progress=None))]
pub fn sweep<'py>(
    py: Python<'py>,
    sweep: &Bound<'py, PyDict>,
    model: &Bound<'py, PyDict>,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let s: SweepSpec = convert::spec_from(sweep.as_any())?;
    let m: FrcSpec = convert::spec_from(model.as_any())?;
    s.validate(&m).map_err(|e| study_error(&e))?;
    let res = runner::run(py, progress, 0, Stops::Never, move |_| {
        s.run(&m).map_err(|e| study_error(&e))
    })?;
    convert::sweep(py, &res)
}

/// For BENCHMARKS.md: `repeat` times, the seconds of the spec's `validate` and `run` alone, in
/// Rust on this thread (the core's own time), and of converting the result to Python.
#[pyfunction]
pub fn _bench_frc(
    py: Python<'_>,
    spec: &Bound<'_, PyDict>,
    repeat: usize,
) -> PyResult<Vec<(f64, f64)>> {
    let frc: FrcSpec = convert::spec_from(spec.as_any())?;
    let mut out = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t = std::time::Instant::now();
        let resp = py
            .detach(|| frc.validate().and_then(|_| frc.run()))
            .map_err(|e| study_error(&e))?;
        let run = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        convert::response(py, &resp)?;
        out.push((run, t.elapsed().as_secs_f64()));
    }
    Ok(out)
}

/// The default values of a spec's keys ("frc" or "sweep").
#[pyfunction]
pub fn defaults<'py>(py: Python<'py>, kind: &str) -> PyResult<Bound<'py, PyAny>> {
    match kind {
        "frc" => convert::to_py(py, &FrcSpec::default()),
        "sweep" => convert::to_py(py, &SweepSpec::default()),
        other => Err(PyValueError::new_err(format!(
            "`kind` = {other:?} is outside the allowed range: \"frc\" or \"sweep\""
        ))),
    }
}
