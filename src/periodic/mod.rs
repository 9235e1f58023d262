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

mod branch_points;

pub use branch_points::{switch_at_branch_points, Switched};

use crate::branch::join;
pub use crate::branch::{BranchRequest, BranchSolver, FrcRequest, RequestError, Start, StartPoint};
use crate::model::{CrankAngleIsolator, ForcedSystem};
use crate::response::{EndReason, FrequencyResponse, ResponseBranch};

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

/// How the driver traces its starts. The response is the same either way (continuation is
/// deterministic, and the starts' branches are kept or skipped in their order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StartOrder {
    /// One after the other: a start whose branch an earlier start reached is not traced.
    #[default]
    InTurn,
    /// At once, on rayon's threads, when there are several starts, more than one thread and
    /// the caller is not itself a parallel task (a study's curves or an optimiser's starts
    /// already keep the threads busy); otherwise in turn. For one response someone waits for
    /// (`crank frc`): Fig. 15's two branches take about the time of the longer one. A start
    /// whose branch an earlier one reaches (the upper end of a response whose lower branch runs
    /// through the range) is then traced for nothing, on the other thread.
    AtOnce,
}

/// As [`frequency_response`], but a start that fails does not stop the others: the branches of
/// the starts that traced, and each failed start with its error. An error only if the request
/// is invalid or no start traced anything.
pub fn frequency_response_of_each<S: BranchSolver>(
    solver: &S,
    req: &FrcRequest,
) -> Result<EachResponse<S::Error>, S::Error> {
    frequency_response_of_each_ordered(solver, req, StartOrder::InTurn)
}

/// As [`frequency_response_of_each`], the starts traced in the given order.
pub fn frequency_response_of_each_ordered<S: BranchSolver>(
    solver: &S,
    req: &FrcRequest,
    order: StartOrder,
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
    // Each start's branch, traced at once where that can pay; then kept or skipped in the
    // starts' order exactly as one after the other would.
    let mut traced = trace_starts(solver, &starts, &br, order).into_iter();
    let mut branches: Vec<ResponseBranch> = Vec::new();
    let mut failed = Vec::new();
    for (start, directions) in &starts {
        let outcome = traced.next().expect("one outcome per start");
        if already_traced(solver, start, directions, &br, &branches) {
            continue;
        }
        let outcome = match outcome {
            Some(o) => o,
            None => trace_both_ways(solver, start, directions, &br),
        };
        match outcome {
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

/// With [`StartOrder::AtOnce`] (where it applies), each start's branches traced in parallel;
/// otherwise None for each, and the driver traces a start only once it knows that no earlier
/// branch covers it.
fn trace_starts<S: BranchSolver>(
    solver: &S,
    starts: &[(Start, &[f64])],
    br: &BranchRequest,
    order: StartOrder,
) -> Vec<Option<Result<Vec<ResponseBranch>, S::Error>>> {
    use rayon::prelude::*;
    let parallel = order == StartOrder::AtOnce
        && starts.len() > 1
        && rayon::current_num_threads() > 1
        && rayon::current_thread_index().is_none();
    if !parallel {
        return starts.iter().map(|_| None).collect();
    }
    starts
        .par_iter()
        .map(|(start, directions)| Some(trace_both_ways(solver, start, directions, br)))
        .collect()
}

/// The branch from `start` in each of `directions`, but not the second where the first came
/// back through the start (a closed curve, traced whole).
fn trace_both_ways<S: BranchSolver>(
    solver: &S,
    start: &Start,
    directions: &[f64],
    br: &BranchRequest,
) -> Result<Vec<ResponseBranch>, S::Error> {
    let mut parts = Vec::with_capacity(directions.len());
    for d in directions {
        let b = solver.branch(start, *d, br)?;
        let closed = b.end_reason == EndReason::Closed;
        parts.push(b);
        if closed {
            break;
        }
    }
    Ok(parts)
}

/// True if the branch from a one-way start would begin at an end of a branch already traced:
/// continuation is deterministic, so it would be that branch again (the start at the upper end
/// of a response whose branch from the lower end reached it). Its first point tells.
fn already_traced<S: BranchSolver>(
    solver: &S,
    start: &Start,
    directions: &[f64],
    br: &BranchRequest,
    branches: &[ResponseBranch],
) -> bool {
    let [direction] = directions else {
        return false;
    };
    // Only a branch that ends at the start's frequency can end at its first point.
    let omega = start.omega();
    let ends_there = |b: &ResponseBranch| {
        b.end_points()
            .iter()
            .any(|p| (p.omega - omega).abs() < crate::response::SAME_OMEGA)
    };
    if !branches.iter().any(ends_there) {
        return false;
    }
    // The shortest branch the continuation traces: the start and one step.
    let first = BranchRequest {
        max_points: Some(2),
        ..*br
    };
    let Ok(probe) = solver.branch(start, *direction, &first) else {
        return false;
    };
    probe
        .points
        .first()
        .is_some_and(|p| branches.iter().any(|b| b.has_end(p)))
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

/// Every branch over the request's range of the isolator in the crank angle by harmonic balance
/// ([`crate::hb::phi::PhiSolver`]), with `turns` whole turns per response period of `cycle`
/// forcing periods. Starts are (omega, amplitude = phi(0), sine = dphi/dtheta(0)), as for
/// shooting in phi; a turning crank or a subharmonic response (cycle > 1) is traced from the
/// request's starts only (states on the response, e.g. a sweep's q0, dq0, from which the first
/// guess is integrated). The request's dead-point margin is not used: the crank angle goes over
/// the dead points.
pub fn phi_harmonic_balance(
    model: &CrankAngleIsolator,
    req: &FrcRequest,
    opts: &crate::hb::HbOptions,
    turns: i32,
    cycle: usize,
) -> Result<FrequencyResponse, crate::hb::HbError> {
    let solver = crate::hb::phi::PhiSolver::new(model, turns, cycle, opts.clone())?;
    let mut r = frequency_response(&solver, req)?;
    r.limit_margin = 0.0;
    Ok(r)
}

/// As [`phi_harmonic_balance`] by shooting in the crank angle
/// ([`crate::shooting::crank_angle::PhiShootingSolver`]). Starts without a guess (cycle 1): a
/// crank swinging about its rest angle with the linear response's amplitude (turns = 0), or
/// turning at the forcing frequency from phi = 0 (turns != 0).
pub fn phi_shooting(
    model: &CrankAngleIsolator,
    req: &FrcRequest,
    opts: &crate::shooting::ShootingOptions,
    turns: i32,
    cycle: usize,
) -> Result<FrequencyResponse, crate::shooting::ShootingError> {
    let solver =
        crate::shooting::crank_angle::PhiShootingSolver::new(model, turns, cycle, opts.clone())?;
    let mut r = frequency_response(&solver, req)?;
    r.limit_margin = 0.0;
    Ok(r)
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
