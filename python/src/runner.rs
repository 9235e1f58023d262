//! Long runs without the GIL, interruptible by Ctrl-C, with an optional progress callable.
//!
//! The work runs on a thread of its own; the calling thread waits for it with the GIL released
//! and, every [`POLL`], takes the GIL to check for signals (`KeyboardInterrupt`) and to report
//! progress. On an interrupt the work is told to stop ([`Control::cancelled`]): work that checks
//! (design studies through the core's `tick`, models made of Python callables at every call)
//! unwinds at its next check and the interrupt is raised once it has; work that cannot be
//! stopped part-way (the core's frequency responses and sweeps take no callback) is left to
//! finish on its own thread, its result dropped, and the interrupt is raised at once.

use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

/// How often the waiting thread checks for signals and reports progress.
const POLL: Duration = Duration::from_millis(50);

/// Shared between the waiting thread and the work.
#[derive(Default)]
pub struct Control {
    cancel: AtomicBool,
    done: AtomicU64,
    /// An exception raised by a Python callable inside the work (a user's model).
    error: Mutex<Option<PyErr>>,
}

/// The unwinding payload of work stopped on request.
pub struct Cancelled;

/// The unwinding payload of work stopped by a Python exception (kept in [`Control`]).
pub struct CallbackFailed;

impl Control {
    /// True once the run was interrupted.
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// One unit of work done; unwinds if the run was interrupted (the core's `tick`).
    pub fn tick(&self) {
        self.done.fetch_add(1, Ordering::Relaxed);
        self.stop_if_cancelled();
    }

    /// Unwinds out of the core if the run was interrupted.
    pub fn stop_if_cancelled(&self) {
        if self.cancelled() {
            std::panic::resume_unwind(Box::new(Cancelled));
        }
    }

    /// Keeps a Python exception raised inside the work and unwinds out of the core.
    pub fn fail(&self, e: PyErr) -> ! {
        if let Ok(mut slot) = self.error.lock() {
            slot.get_or_insert(e);
        }
        std::panic::resume_unwind(Box::new(CallbackFailed))
    }
}

/// Whether the work stops when told to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stops {
    /// It checks [`Control`] (ticks or callables): wait for it to unwind.
    Checks,
    /// It runs to its end: leave it and raise at once.
    Never,
}

type Outcome<T> = std::thread::Result<PyResult<T>>;

/// Runs `work` on its own thread while this one waits without the GIL; `total` units of work
/// are reported to `progress(done, total)` (0: the work reports none).
pub fn run<T, F>(
    py: Python<'_>,
    progress: Option<&Bound<'_, PyAny>>,
    total: u64,
    stops: Stops,
    work: F,
) -> PyResult<T>
where
    T: Send + 'static,
    F: FnOnce(&Control) -> PyResult<T> + Send + 'static,
{
    let control = Arc::new(Control::default());
    let (tx, rx) = mpsc::channel::<Outcome<T>>();
    let inner = Arc::clone(&control);
    std::thread::Builder::new()
        .name("crank-inerter".into())
        .spawn(move || {
            let outcome = catch_unwind(AssertUnwindSafe(|| work(&inner)));
            let _ = tx.send(outcome);
        })
        .map_err(|e| PyRuntimeError::new_err(format!("starting the computation: {e}")))?;
    // The receiver is used from the detached closure, which must be Send.
    let rx = Mutex::new(rx);
    let recv = |timeout: Option<Duration>| {
        let rx = rx
            .lock()
            .map_err(|_| mpsc::RecvTimeoutError::Disconnected)?;
        match timeout {
            Some(t) => rx.recv_timeout(t),
            None => rx.recv().map_err(|_| mpsc::RecvTimeoutError::Disconnected),
        }
    };
    let mut reported = u64::MAX;
    loop {
        match py.detach(|| recv(Some(POLL))) {
            Ok(outcome) => {
                report(progress, &control, total, &mut reported)?;
                return settle(outcome, &control);
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(PyRuntimeError::new_err(
                    "the computation ended without a result",
                ))
            }
        }
        let checked = py
            .check_signals()
            .and_then(|_| report(progress, &control, total, &mut reported));
        if let Err(e) = checked {
            control.cancel.store(true, Ordering::Relaxed);
            if stops == Stops::Checks {
                // Let the work unwind (its result, whatever it is, is dropped).
                let _ = py.detach(|| recv(None));
            }
            return Err(e);
        }
    }
}

/// Calls `progress(done, total)` if the count moved since the last call.
fn report(
    progress: Option<&Bound<'_, PyAny>>,
    control: &Control,
    total: u64,
    reported: &mut u64,
) -> PyResult<()> {
    let Some(f) = progress else { return Ok(()) };
    let done = control.done.load(Ordering::Relaxed);
    if done == *reported {
        return Ok(());
    }
    *reported = done;
    f.call1((done, total)).map(|_| ())
}

/// The work's result, or the exception for how it ended.
fn settle<T>(outcome: Outcome<T>, control: &Control) -> PyResult<T> {
    match outcome {
        Ok(result) => result,
        Err(payload) => Err(unwound(payload, control)),
    }
}

/// The exception for work that unwound.
fn unwound(payload: Box<dyn Any + Send>, control: &Control) -> PyErr {
    if payload.is::<CallbackFailed>() {
        if let Some(e) = control.error.lock().ok().and_then(|mut s| s.take()) {
            return e;
        }
    }
    if payload.is::<Cancelled>() {
        return pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted");
    }
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into());
    PyRuntimeError::new_err(format!(
        "internal error: the computation panicked ({what}); please report it"
    ))
}
