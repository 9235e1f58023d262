//! The Python module `crank_inerter._core`: the crank-inerter toolkit's studies, frequency
//! responses, sweeps, design and identification, called with the keys of its study files.
//! The Python package `crank_inerter` wraps it (keyword arguments, docstrings, stubs).

mod convert;
mod errors;
mod frc;
mod models;
mod runner;
mod studies;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SolverError", m.py().get_type::<errors::SolverError>())?;
    m.add_function(wrap_pyfunction!(frc::frequency_response, m)?)?;
    m.add_function(wrap_pyfunction!(frc::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(frc::defaults, m)?)?;
    m.add_function(wrap_pyfunction!(frc::_bench_frc, m)?)?;
    m.add_function(wrap_pyfunction!(studies::study, m)?)?;
    m.add_function(wrap_pyfunction!(studies::optimise, m)?)?;
    m.add_function(wrap_pyfunction!(studies::loops, m)?)?;
    m.add_function(wrap_pyfunction!(studies::identify, m)?)?;
    m.add_function(wrap_pyfunction!(studies::design_space_cells, m)?)?;
    m.add_function(wrap_pyfunction!(studies::evaluate_cell, m)?)?;
    m.add_function(wrap_pyfunction!(studies::design_space_map, m)?)?;
    m.add_class::<models::Oscillator>()?;
    m.add_class::<models::System>()?;
    m.add_class::<models::Duffing>()?;
    m.add_class::<models::Linear>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
