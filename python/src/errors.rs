//! The core's errors as Python exceptions, with the core's messages (the whole cause chain, as
//! `crank` prints it): bad input is `ValueError` (its message names the key), a solver or
//! numerical failure is `SolverError` (a `RuntimeError`), reading or writing files is `OSError`.

use core_::study::{StudyError, StudyError as E};
use pyo3::exceptions::{
    PyFileNotFoundError, PyOSError, PyPermissionError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;

pyo3::create_exception!(
    crank_inerter,
    SolverError,
    PyRuntimeError,
    "A solver or numerical failure of the core (the message says which computation and why)."
);

/// The Python exception for a study error (message: the error and every cause after it).
pub fn study_error(e: &StudyError) -> PyErr {
    let message = e.chain();
    match innermost(e) {
        E::Read { source, .. } | E::Io { source, .. } => os_error(source.kind(), message),
        E::Solver { .. } => SolverError::new_err(message),
        E::Encode { .. } | E::Plot(_) => PyRuntimeError::new_err(message),
        E::Spec { .. }
        | E::Invalid { .. }
        | E::Model { .. }
        | E::OutsideOutput { .. }
        | E::DuplicateOutput { .. }
        | E::NonFinite { .. }
        | E::InFile { .. }
        | E::KeyFile { .. } => PyValueError::new_err(message),
    }
}

/// The error an `InFile` or a `KeyFile` wraps (which says what kind of error it is).
fn innermost(e: &StudyError) -> &StudyError {
    match e {
        E::InFile { source, .. } | E::KeyFile { source, .. } => innermost(source),
        e => e,
    }
}

/// An `OSError` of the subclass Python gives the I/O error's kind.
pub fn os_error(kind: std::io::ErrorKind, message: String) -> PyErr {
    match kind {
        std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
        std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(message),
        _ => PyOSError::new_err(message),
    }
}

/// A solver error outside a study (the core's own message chain).
pub fn solver_error(context: &str, e: &dyn std::error::Error) -> PyErr {
    SolverError::new_err(format!("{context}: {}", core_::study::error_chain(e)))
}
