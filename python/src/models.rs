//! Models from Python: an oscillator or an N-degree-of-freedom system whose nonlinear force and
//! partials are Python callables (the core's `ForcedOscillator` / `ForcedSystem` implemented
//! here, each call made with the GIL attached: slow but exact), and the core's built-in Duffing
//! and linear oscillators for reference.

use core_::model::{
    Duffing as CoreDuffing, ForcedOscillator, ForcedSystem, Forcing, Linear as CoreLinear,
    LinearPart, NonlinearTerms, Partials,
};
use numpy::{AllowTypeChange, PyArray1, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::runner::Control;

/// y'' + 2 xi y' + y + g(y, y', y'') = F cos(theta), g given by `nonlinear(y, v, a)` returning
/// (g, dg/dy, dg/dv, dg/da); its outputs are the force transmissibility (`tr_peak`, `tr_h1`),
/// as the built-in oscillators'.
#[pyclass(frozen, module = "crank_inerter")]
pub struct Oscillator {
    #[pyo3(get)]
    xi: f64,
    #[pyo3(get)]
    forcing: f64,
    #[pyo3(get)]
    nonlinear: Py<PyAny>,
}

#[pymethods]
impl Oscillator {
    #[new]
    #[pyo3(signature = (nonlinear, *, xi, forcing))]
    fn new(nonlinear: Bound<'_, PyAny>, xi: f64, forcing: f64) -> PyResult<Self> {
        if !nonlinear.is_callable() {
            return Err(PyTypeError::new_err(
                "`nonlinear` must be callable: (y, v, a) -> (g, dg_dy, dg_dv, dg_da)",
            ));
        }
        check_finite("xi", xi, xi >= 0.0, ">= 0")?;
        check_finite("forcing", forcing, true, "a finite number")?;
        Ok(Self {
            xi,
            forcing,
            nonlinear: nonlinear.unbind(),
        })
    }

    fn __repr__(&self) -> String {
        format!("Oscillator(xi={}, forcing={})", self.xi, self.forcing)
    }
}

/// M q'' + C q' + K q + g(q, q', q'') = f_c cos(theta) + f_s sin(theta) with N degrees of
/// freedom; `nonlinear(q, v, a)` (arrays of N) returns (g, dg/dq, dg/dv, dg/da): g of N and the
/// partials N x N (row i: dg_i/d..._j).
#[pyclass(frozen, module = "crank_inerter")]
pub struct System {
    linear: LinearPart,
    forcing_cos: Vec<f64>,
    forcing_sin: Vec<f64>,
    nonlinear: Py<PyAny>,
    names: Option<Vec<String>>,
}

#[pymethods]
impl System {
    #[new]
    #[pyo3(signature = (mass, damping, stiffness, nonlinear, *, forcing_cos, forcing_sin=None, dof_names=None))]
    fn new(
        mass: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        damping: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        stiffness: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        nonlinear: Bound<'_, PyAny>,
        forcing_cos: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        forcing_sin: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
        dof_names: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let fc = flat("forcing_cos", &forcing_cos, None)?;
        let n = fc.len();
        if n == 0 {
            return Err(PyValueError::new_err(
                "`forcing_cos` must have one entry per degree of freedom (N >= 1)",
            ));
        }
        let fs = match &forcing_sin {
            Some(a) => flat("forcing_sin", a, Some(n))?,
            None => vec![0.0; n],
        };
        let linear = LinearPart {
            n,
            mass: flat("mass", &mass, Some(n * n))?,
            damping: flat("damping", &damping, Some(n * n))?,
            stiffness: flat("stiffness", &stiffness, Some(n * n))?,
        };
        if !nonlinear.is_callable() {
            return Err(PyTypeError::new_err(
                "`nonlinear` must be callable: (q, v, a) -> (g, dg_dq, dg_dv, dg_da)",
            ));
        }
        if let Some(names) = &dof_names {
            if names.len() != n {
                return Err(PyValueError::new_err(format!(
                    "`dof_names` has {} names for {n} degrees of freedom",
                    names.len()
                )));
            }
        }
        Ok(Self {
            linear,
            forcing_cos: fc,
            forcing_sin: fs,
            nonlinear: nonlinear.unbind(),
            names: dof_names,
        })
    }

    /// Number of degrees of freedom.
    #[getter]
    fn dofs(&self) -> usize {
        self.linear.n
    }

    fn __repr__(&self) -> String {
        format!("System(N={})", self.linear.n)
    }
}

/// The built-in Duffing oscillator y'' + 2 xi y' + y + alpha y^3 = F cos(theta).
#[pyclass(frozen, module = "crank_inerter")]
pub struct Duffing(CoreDuffing);

#[pymethods]
impl Duffing {
    #[new]
    #[pyo3(signature = (*, xi, alpha, forcing))]
    fn new(xi: f64, alpha: f64, forcing: f64) -> PyResult<Self> {
        check_finite("xi", xi, xi >= 0.0, ">= 0")?;
        check_finite("alpha", alpha, true, "a finite number")?;
        check_finite("forcing", forcing, true, "a finite number")?;
        Ok(Self(CoreDuffing { xi, alpha, forcing }))
    }

    /// Single-harmonic frequencies at which amplitude `amp` is a solution.
    fn single_harmonic_frequencies(&self, amp: f64) -> Vec<f64> {
        self.0.single_harmonic_frequencies(amp)
    }

    fn __repr__(&self) -> String {
        let d = &self.0;
        format!(
            "Duffing(xi={}, alpha={}, forcing={})",
            d.xi, d.alpha, d.forcing
        )
    }
}

/// The built-in linear oscillator y'' + 2 xi y' + y = F cos(theta).
#[pyclass(frozen, module = "crank_inerter")]
pub struct Linear(CoreLinear);

#[pymethods]
impl Linear {
    #[new]
    #[pyo3(signature = (*, xi, forcing))]
    fn new(xi: f64, forcing: f64) -> PyResult<Self> {
        check_finite("xi", xi, xi >= 0.0, ">= 0")?;
        check_finite("forcing", forcing, true, "a finite number")?;
        Ok(Self(CoreLinear { xi, forcing }))
    }

    /// Exact steady state (a, b) of y = a cos(theta) + b sin(theta) at `omega`.
    fn steady_state(&self, omega: f64) -> (f64, f64) {
        self.0.steady_state(omega)
    }
}

fn check_finite(key: &str, v: f64, ok: bool, allowed: &str) -> PyResult<()> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "`{key}` = {v} is outside the allowed range: {allowed}"
        )))
    }
}

/// An array's entries in row-major order, `len` of them if given.
fn flat(
    key: &str,
    a: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    len: Option<usize>,
) -> PyResult<Vec<f64>> {
    let v: Vec<f64> = a.as_array().iter().copied().collect();
    if let Some(n) = len {
        if v.len() != n {
            return Err(PyValueError::new_err(format!(
                "`{key}` has {} entries (shape {:?}); expected {n}",
                v.len(),
                a.shape()
            )));
        }
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "`{key}` holds {x}; expected finite numbers"
        )));
    }
    Ok(v)
}

/// A model a frequency response can be computed for, taken from Python.
pub enum Model {
    /// A Python oscillator.
    Oscillator { xi: f64, forcing: f64, f: Py<PyAny> },
    /// A Python system.
    System {
        linear: LinearPart,
        cos: Vec<f64>,
        sin: Vec<f64>,
        f: Py<PyAny>,
        names: Option<Vec<String>>,
    },
    /// The built-in Duffing oscillator.
    Duffing(CoreDuffing),
    /// The built-in linear oscillator.
    Linear(CoreLinear),
}

impl Model {
    /// The model of a Python object (an `Oscillator`, `System`, `Duffing` or `Linear`).
    pub fn extract(obj: &Bound<'_, PyAny>) -> PyResult<Self> {
        let py = obj.py();
        if let Ok(o) = obj.cast::<Oscillator>() {
            let o = o.get();
            return Ok(Model::Oscillator {
                xi: o.xi,
                forcing: o.forcing,
                f: o.nonlinear.clone_ref(py),
            });
        }
        if let Ok(s) = obj.cast::<System>() {
            let s = s.get();
            return Ok(Model::System {
                linear: s.linear.clone(),
                cos: s.forcing_cos.clone(),
                sin: s.forcing_sin.clone(),
                f: s.nonlinear.clone_ref(py),
                names: s.names.clone(),
            });
        }
        if let Ok(d) = obj.cast::<Duffing>() {
            return Ok(Model::Duffing(d.get().0));
        }
        if let Ok(l) = obj.cast::<Linear>() {
            return Ok(Model::Linear(l.get().0));
        }
        Err(PyTypeError::new_err(
            "`model` must be a crank_inerter.Oscillator, System, Duffing or Linear",
        ))
    }

    /// True if the model calls Python (and so checks for an interrupt at every call).
    pub fn calls_python(&self) -> bool {
        matches!(self, Model::Oscillator { .. } | Model::System { .. })
    }
}

/// A Python oscillator during one run.
pub struct OscillatorRun<'a> {
    pub xi: f64,
    pub forcing: f64,
    pub f: &'a Py<PyAny>,
    pub control: &'a Control,
}

impl ForcedOscillator for OscillatorRun<'_> {
    fn xi(&self) -> f64 {
        self.xi
    }

    fn forcing(&self) -> f64 {
        self.forcing
    }

    fn nonlinear(&self, y: f64, v: f64, a: f64) -> Partials {
        self.control.stop_if_cancelled();
        Python::attach(|py| {
            let r = self
                .f
                .call1(py, (y, v, a))
                .and_then(|r| r.extract::<(f64, f64, f64, f64)>(py));
            match r {
                Ok((g, dy, dv, da)) => Partials { g, dy, dv, da },
                Err(e) => self.control.fail(wrap(py, e, "Oscillator.nonlinear")),
            }
        })
    }
}

/// An exception of a callable, its message saying which.
fn wrap(py: Python<'_>, e: PyErr, which: &str) -> PyErr {
    let new = PyValueError::new_err(format!("{which} raised {}", e.value(py)));
    if e.is_instance_of::<PyValueError>(py) || e.is_instance_of::<PyTypeError>(py) {
        new.set_cause(py, Some(e));
        new
    } else {
        e
    }
}

/// A Python system during one run.
pub struct SystemRun<'a> {
    pub linear: &'a LinearPart,
    pub cos: &'a [f64],
    pub sin: &'a [f64],
    pub f: &'a Py<PyAny>,
    pub names: Option<&'a [String]>,
    pub control: &'a Control,
}

impl SystemRun<'_> {
    fn call(
        &self,
        py: Python<'_>,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        out: &mut NonlinearTerms,
    ) -> PyResult<()> {
        let n = self.linear.n;
        let args = (
            PyArray1::from_slice(py, q),
            PyArray1::from_slice(py, v),
            PyArray1::from_slice(py, a),
        );
        let r = self.f.call1(py, args)?;
        let (g, dq, dv, da): (Bound<PyAny>, Bound<PyAny>, Bound<PyAny>, Bound<PyAny>) =
            r.extract(py)?;
        for (key, obj, dst, len) in [
            ("g", &g, &mut out.g, n),
            ("dg_dq", &dq, &mut out.dq, n * n),
            ("dg_dv", &dv, &mut out.dv, n * n),
            ("dg_da", &da, &mut out.da, n * n),
        ] {
            let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj.extract()?;
            let vals = flat(key, &arr, Some(len))?;
            dst.copy_from_slice(&vals);
        }
        Ok(())
    }
}

impl ForcedSystem for SystemRun<'_> {
    fn dofs(&self) -> usize {
        self.linear.n
    }

    fn linear(&self) -> LinearPart {
        self.linear.clone()
    }

    fn nonlinear(&self, q: &[f64], v: &[f64], a: &[f64], out: &mut NonlinearTerms) {
        self.control.stop_if_cancelled();
        Python::attach(|py| {
            if let Err(e) = self.call(py, q, v, a, out) {
                self.control.fail(wrap(py, e, "System.nonlinear"));
            }
        })
    }

    fn forcing(&self, _omega: f64, out: &mut Forcing) {
        out.cos.copy_from_slice(self.cos);
        out.sin.copy_from_slice(self.sin);
    }

    fn dof_names(&self) -> Vec<String> {
        match self.names {
            Some(n) => n.to_vec(),
            None => match self.linear.n {
                1 => vec!["y".into()],
                n => (1..=n).map(|i| format!("q{i}")).collect(),
            },
        }
    }
}
