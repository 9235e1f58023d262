//! The frequency-response driver, above the solvers: every branch of a response over a range,
//! traced by any [`BranchSolver`] from both ends of the range and from given starts, one copy of
//! each branch kept. Data flows down (the request) and results up (branches); the driver calls
//! the solver through its trait and nothing calls back.
//!
//! ```
//! use crank_inerter::model::Duffing;
//! use crank_inerter::periodic::{harmonic_balance, shooting, FrcRequest};
//! use crank_inerter::prelude::{HbOptions, ShootingOptions};
//!
//! use crank_inerter::response::{EventKind, FrequencyResponse};
//!
//! // One request, two solvers: a hardening Duffing oscillator's folds by harmonic balance and by
//! // shooting agree (1.2130789 and 1.1520065).
//! let duffing = Duffing { xi: 0.05, alpha: 0.1, forcing: 0.3 };
//! let req = FrcRequest { omega_min: 0.8, omega_max: 1.6, ..FrcRequest::default() };
//! let hb = harmonic_balance(&duffing, &req, &HbOptions::default()).unwrap();
//! let sh = shooting(&duffing, &req, &ShootingOptions::default()).unwrap();
//! let folds = |r: &FrequencyResponse| -> Vec<f64> {
//!     r.branches.iter().flat_map(|b| &b.events)
//!         .filter(|e| e.kind == EventKind::Fold).map(|e| e.omega).collect()
//! };
//! let (a, b) = (folds(&hb), folds(&sh));
//! assert_eq!((a.len(), b.len()), (2, 2));
//! assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-8));
//! ```

use serde::{Deserialize, Serialize};

use crate::branch::join;
pub use crate::branch::{BranchRequest, BranchSolver, RequestError, Start};
use crate::model::ForcedSystem;
use crate::response::{FrequencyResponse, ResponseBranch};

/// What frequency response to compute.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrcRequest {
    /// Lower end of the Omega range (> 0).
    pub omega_min: f64,
    /// Upper end of the Omega range (> omega_min).
    pub omega_max: f64,
    /// A branch stops when the motion comes within this share of a model limit's half-width of
    /// an end: for a crank inerter, this fraction of the crank radius r from a dead point (0.01
    /// stops at |Y| = 0.99 when X_B0 = L). Serialised as `dead_point_margin`, the study key.
    #[serde(rename = "dead_point_margin")]
    pub limit_margin: f64,
    /// Further starting points (Omega, first-harmonic amplitude a_1 of the guess), each traced
    /// both ways; a branch already found is not repeated.
    pub starts: Vec<StartPoint>,
}

impl Default for FrcRequest {
    /// Fig. 15's range [0.1, 10] with the 1 % dead-point margin and no extra starts.
    fn default() -> Self {
        Self {
            omega_min: 0.1,
            omega_max: 10.0,
            limit_margin: 0.01,
            starts: Vec::new(),
        }
    }
}

/// A starting guess for continuation: y = amplitude cos(Omega tau) + sine sin(Omega tau) (for
/// crank-angle solvers, phi(0) = amplitude and dphi/dtheta(0) = sine).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartPoint {
    /// Frequency.
    pub omega: f64,
    /// Amplitude of the cos term of the first guess.
    pub amplitude: f64,
    /// Amplitude of the sin term of the first guess (default 0).
    #[serde(default)]
    pub sine: f64,
}

impl FrcRequest {
    /// The range and margin each branch is traced over.
    pub fn branch_request(&self) -> BranchRequest {
        BranchRequest {
            omega_min: self.omega_min,
            omega_max: self.omega_max,
            margin: self.limit_margin,
        }
    }

    /// The usable interval of a model's first limit under this request's margin (for a crank
    /// isolator, the stroke between the dead points less the margin), if it has one.
    pub fn limits<S: ForcedSystem + ?Sized>(&self, model: &S) -> Option<(f64, f64)> {
        model.limits().first().map(|l| l.usable(self.limit_margin))
    }

    /// Checks the request, its starts included.
    pub fn validate(&self) -> Result<(), RequestError> {
        self.branch_request().validate()?;
        for s in &self.starts {
            let inside = s.omega > self.omega_min && s.omega < self.omega_max;
            if !(inside && s.amplitude.is_finite() && s.sine.is_finite()) {
                return Err(RequestError::InvalidOption {
                    field: "start",
                    value: s.omega,
                    allowed: "Omega inside (omega_min, omega_max) and a finite amplitude and sine",
                });
            }
        }
        Ok(())
    }
}

/// Every branch over the request's range by `solver`: traced from both ends (if the solver has
/// small-amplitude starts there) and both ways from each start point, keeping one copy of each
/// branch. The first start that fails is the error ([`frequency_response_of_each`] keeps the
/// others' branches instead).
pub fn frequency_response<S: BranchSolver>(
    solver: &S,
    req: &FrcRequest,
) -> Result<FrequencyResponse, S::Error> {
    let (resp, failed) = frequency_response_of_each(solver, req)?;
    match failed.into_iter().next() {
        Some(f) => Err(f.error),
        None => Ok(resp),
    }
}

/// A start from which no branch could be traced, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct FailedStart<E> {
    /// The start's Omega (a range end, or a start point's).
    pub omega: f64,
    /// Why.
    pub error: E,
}

/// The branches traced and the starts that failed.
pub type EachResponse<E> = (FrequencyResponse, Vec<FailedStart<E>>);

/// As [`frequency_response`], but a start that fails does not stop the others: the branches of
/// the starts that traced, and each failed start with its error. An error only if the request
/// is invalid or no start traced anything.
pub fn frequency_response_of_each<S: BranchSolver>(
    solver: &S,
    req: &FrcRequest,
) -> Result<EachResponse<S::Error>, S::Error> {
    req.validate()?;
    let br = req.branch_request();
    let mut starts: Vec<(Start, &[f64])> = Vec::new();
    if solver.starts_at_range_ends() {
        starts.push((
            Start::Linear {
                omega: req.omega_min,
            },
            &[1.0],
        ));
        starts.push((
            Start::Linear {
                omega: req.omega_max,
            },
            &[-1.0],
        ));
    } else if req.starts.is_empty() {
        return Err(RequestError::InvalidOption {
            field: "starts",
            value: 0.0,
            allowed: "at least one start (omega, amplitude = phi(0), sine = dphi/dtheta(0)) for a turning crank or a subharmonic response",
        }
        .into());
    }
    for s in &req.starts {
        let start = Start::Guess {
            omega: s.omega,
            amplitude: s.amplitude,
            sine: s.sine,
        };
        starts.push((start, &[-1.0, 1.0]));
    }
    let mut branches: Vec<ResponseBranch> = Vec::new();
    let mut failed = Vec::new();
    for (start, directions) in &starts {
        let traced: Result<Vec<ResponseBranch>, S::Error> = directions
            .iter()
            .map(|d| solver.branch(start, *d, &br))
            .collect();
        match traced {
            Ok(mut parts) => {
                let b = match parts.len() {
                    2 => {
                        let up = parts.pop().expect("two parts");
                        join(parts.pop().expect("two parts"), up)
                    }
                    _ => parts.pop().expect("one part"),
                };
                if !branches.iter().any(|x| x.shares_end_with(&b)) {
                    branches.push(b);
                }
            }
            Err(error) => failed.push(FailedStart {
                omega: start.omega(),
                error,
            }),
        }
    }
    if branches.is_empty() {
        if let Some(f) = failed.into_iter().next() {
            return Err(f.error);
        }
        return Ok((response(solver, req, branches), Vec::new()));
    }
    Ok((response(solver, req, branches), failed))
}

/// The response of the branches found, with the solver's names.
fn response<S: BranchSolver>(
    solver: &S,
    req: &FrcRequest,
    branches: Vec<ResponseBranch>,
) -> FrequencyResponse {
    let names = solver.names();
    FrequencyResponse {
        method: solver.method(),
        omega_min: req.omega_min,
        omega_max: req.omega_max,
        limit_margin: req.limit_margin,
        dofs: names.dofs,
        outputs: names.outputs,
        limits: names.limits,
        branches,
    }
}

/// The frequency response of a system by harmonic balance ([`crate::hb::HbSolver`]).
pub fn harmonic_balance<S: ForcedSystem + ?Sized>(
    model: &S,
    req: &FrcRequest,
    opts: &crate::hb::HbOptions,
) -> Result<FrequencyResponse, crate::hb::HbError> {
    frequency_response(&crate::hb::HbSolver::new(model, opts.clone())?, req)
}

/// The frequency response of a system by shooting ([`crate::shooting::ShootingSolver`]).
pub fn shooting<S: ForcedSystem + ?Sized>(
    model: &S,
    req: &FrcRequest,
    opts: &crate::shooting::ShootingOptions,
) -> Result<FrequencyResponse, crate::shooting::ShootingError> {
    frequency_response(
        &crate::shooting::ShootingSolver::new(model, opts.clone())?,
        req,
    )
}
