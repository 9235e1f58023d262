//! Branch switching at a period doubling: from an orbit of period P forcing periods with a
//! Floquet multiplier -1 to the branch of period 2P that bifurcates there.
//!
//! Seen as an orbit of period 2P, the period-P orbit has the multiplier (-1)^2 = +1: the doubled
//! shooting problem has a branch point at the period doubling, and the new branch leaves it
//! along v, the eigenvector of the period-P monodromy for the multiplier -1 (a state that
//! changes sign after P periods and returns after 2P). One bordered Newton solve puts a point on
//! the new branch a distance `ds` along v:
//!   R_2P(x, Omega) = 0,   v . (x - x_pd) = ds,
//! whose Jacobian [dR/dx, dR/dOmega; v^T, 0] is singular at the period doubling itself (there
//! [dR/dx, dR/dOmega] has two null directions, the old branch's tangent and (v, 0)) and regular
//! on the new branch for ds != 0, its conditioning growing like 1/ds: ds of about 1e-2 of the
//! state's size serves. A converged point is checked to be off the period-P orbit (a point of
//! the old branch also meets the constraint). From that point the doubled branch is an ordinary
//! branch for continuation.

use faer::Mat;

use super::{
    integrate_to, Layout, ShootingError, ShootingOptions, ShootingProblem, ShootingSolver,
    SwitchFailure,
};
use crate::branch::{bordered_newton, switch_cascade, trace_away, BranchRequest, Unswitched};
use crate::continuation::Problem;
use crate::linalg::DenseLu;
use crate::model::ForcedSystem;
use crate::response::{ResponseBranch, ResponseEvent};

/// How far from -1 the multiplier of the flip vector may be (a located period doubling has it
/// within about 1e-9; a state far from one is refused).
const FLIP_TOLERANCE: f64 = 1e-3;

/// The state x and its period-`opts.cycle` monodromy, with the options checked.
fn monodromy<S: ForcedSystem + ?Sized>(
    model: &S,
    x: &[f64],
    omega: f64,
    opts: &ShootingOptions,
) -> Result<Mat<f64>, ShootingError> {
    opts.validate()?;
    let d = x.len();
    if d != 2 * model.dofs() {
        return Err(ShootingError::Switch {
            omega,
            reason: SwitchFailure::StateSize {
                len: d,
                expected: 2 * model.dofs(),
            },
        });
    }
    let (end, _, _) = integrate_to(model, x, omega, opts, None, opts.period())?;
    let end = end.ok_or(ShootingError::Switch {
        omega,
        reason: SwitchFailure::NoMonodromy,
    })?;
    let l = Layout { n: d / 2 };
    Ok(Mat::from_fn(d, d, |i, j| end[l.phi(i, j)]))
}

/// The unit eigenvector of the monodromy at the state `x` (period `opts.cycle`) for a real
/// multiplier at -1, by inverse iteration on M + I until it settles; refused unless
/// |M v + v| <= 1e-3 (no multiplier at -1 there).
pub fn flip_vector<S: ForcedSystem + ?Sized>(
    model: &S,
    x: &[f64],
    omega: f64,
    opts: &ShootingOptions,
) -> Result<Vec<f64>, ShootingError> {
    let mono = monodromy(model, x, omega, opts)?;
    let d = x.len();
    let fail = |reason| ShootingError::Switch { omega, reason };
    let mut lu = DenseLu::new(d);
    // A shift just off -1 keeps M + I factorable when the period doubling is located exactly.
    let shift = 1.0 + 1e-9;
    let a = lu.matrix_mut();
    for i in 0..d {
        for j in 0..d {
            a[(i, j)] = mono[(i, j)] + if i == j { shift } else { 0.0 };
        }
    }
    if !lu.factor() {
        // Only a multiplier at exactly -(1 + 1e-9) makes the shifted matrix singular.
        return Err(fail(SwitchFailure::Singular));
    }
    let mut v: Vec<f64> = (0..d).map(|i| 1.0 + 0.1 * i as f64).collect();
    let mut settled = false;
    for _ in 0..50 {
        let old = v.clone();
        lu.solve_in_place(&mut v);
        let norm = v.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(fail(SwitchFailure::NoFlipVector));
        }
        v.iter_mut().for_each(|c| *c /= norm);
        let change = v
            .iter()
            .zip(&old)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        let flipped = v
            .iter()
            .zip(&old)
            .map(|(p, q)| (p + q).abs())
            .fold(0.0, f64::max);
        if change.min(flipped) < 1e-13 {
            settled = true;
            break;
        }
    }
    // |M v + v|: zero for the eigenvector of the multiplier -1.
    let defect = (0..d)
        .map(|i| ((0..d).map(|j| mono[(i, j)] * v[j]).sum::<f64>() + v[i]).abs())
        .fold(0.0, f64::max);
    if !settled || defect > FLIP_TOLERANCE {
        return Err(fail(SwitchFailure::NoMultiplierAtMinusOne { defect }));
    }
    Ok(v)
}

/// A point (x, Omega) on the branch of period 2P that bifurcates at the period doubling
/// (x_pd, omega_pd) of a branch of period P = `opts.cycle`, a distance `ds` along the flip
/// vector (about 1e-2 of the state's size); `margin` as in [`ShootingProblem::new`]. The
/// options returned are `opts` with `cycle` doubled.
pub fn period_doubled_start<S: ForcedSystem + ?Sized>(
    model: &S,
    margin: f64,
    opts: &ShootingOptions,
    (x_pd, omega_pd): (&[f64], f64),
    ds: f64,
) -> Result<(Vec<f64>, f64, ShootingOptions), ShootingError> {
    let v = flip_vector(model, x_pd, omega_pd, opts)?;
    let doubled = ShootingOptions {
        cycle: 2 * opts.cycle,
        ..opts.clone()
    };
    doubled.validate()?;
    let fail = |reason| ShootingError::Switch {
        omega: omega_pd,
        reason,
    };
    let mut problem = ShootingProblem::new(model, margin, doubled.clone());
    let c = &doubled.continuation;
    let limits = (c.residual_tol, c.max_iterations);
    let (x, omega) = bordered_newton(&mut problem, (x_pd, omega_pd), &v, ds, limits)?.ok_or(
        fail(SwitchFailure::NotConverged {
            period: doubled.cycle,
            ds,
        }),
    )?;
    // A point of the old branch meets the constraint too: it must not be period-P.
    let mut single = ShootingProblem::new(model, margin, opts.clone());
    let mut r = vec![0.0; x.len()];
    single.residual(&x, omega, &mut r)?;
    let off = r.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if off < 1e-3 * ds.abs() {
        return Err(fail(SwitchFailure::BackOnTheOrbit {
            period: opts.cycle,
            residual: off,
        }));
    }
    Ok((x, omega, doubled))
}

/// The branches that start at the located period doublings of `branches` (each of its own
/// `cycle`), each traced away from its period doubling until it comes back onto the orbit it
/// doubled (its first branch point), reaches the range's end or a limit, or fails; and theirs
/// in turn, for `depth` doublings (a period of at most 8 forcing periods). A period doubling
/// that cannot be switched is returned with its error and the period it was to double to,
/// beside the branches found: nothing is dropped silently.
/// A period doubling where a family already traced ends by rejoining (the same family from its
/// other end) is not switched again.
pub fn switch_period_doublings<S: ForcedSystem + ?Sized>(
    model: &S,
    request: &BranchRequest,
    opts: &ShootingOptions,
    branches: &[ResponseBranch],
    depth: usize,
) -> (Vec<ResponseBranch>, Vec<Unswitched<ShootingError>>) {
    switch_cascade(
        branches,
        depth,
        opts.continuation.max_step,
        &|x, e| relative_distance(x, &e.point.state),
        &mut |cycle, e| doubled_branch(model, request, opts, cycle, e),
    )
}

/// |x - y| / |y|.
fn relative_distance(x: &[f64], y: &[f64]) -> f64 {
    let d: f64 = x.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum();
    let n: f64 = y.iter().map(|b| b * b).sum();
    (d / n.max(f64::MIN_POSITIVE)).sqrt()
}

/// The doubled branch of one period doubling, traced away from it.
fn doubled_branch<S: ForcedSystem + ?Sized>(
    model: &S,
    request: &BranchRequest,
    opts: &ShootingOptions,
    cycle: usize,
    e: &ResponseEvent,
) -> Result<ResponseBranch, ShootingError> {
    let at = ShootingOptions {
        cycle,
        ..opts.clone()
    };
    let x = &e.point.state;
    let size = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let ds = 1e-2 * size.max(1e-3);
    let (x1, omega1, mut doubled) =
        period_doubled_start(model, request.margin, &at, (x, e.omega), ds)?;
    doubled.continuation.stop_at_branch_point = true;
    let solver = ShootingSolver::new(model, doubled.clone())?;
    trace_away(&solver, (x1, omega1), e.omega, doubled.cycle, request)
}
