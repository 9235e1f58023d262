//! Branch switching at a period doubling by harmonic balance: from a balance of period P
//! forcing periods (H harmonics of Omega / P) with a Floquet multiplier -1 to the branch of
//! period 2P (2H harmonics of Omega / 2P) that bifurcates there.
//!
//! Written in the doubled series, the period-P solution has only even harmonics. The doubled
//! balance's Jacobian keeps even and odd harmonics apart at such a point (a product of an
//! even-harmonic coefficient with an odd-harmonic perturbation has odd harmonics only), its
//! even block is the period-P Jacobian and its odd block is singular where the multiplier is
//! -1: the null vector v of that block (odd harmonics only) is the direction of the new branch,
//! as the flip vector of the monodromy is in shooting. One bordered Newton solve puts a point on
//! the new branch a distance `ds` along v:
//!   R_2P(x, Omega) = 0,   v . (x - x_pd) = ds;
//! a converged point must carry odd harmonics (a point of the old branch meets the constraint
//! too). From there the doubled branch is an ordinary branch for continuation.

use faer::Mat;

use super::{
    Balance, BalanceProblem, Harmonics, HbError, HbOptions, HbSolver, StabilityMethod,
    SystemBalance,
};
use crate::branch::{
    bordered_newton, switch_cascade, trace_away, BranchRequest, SwitchFailure, Unswitched,
};
use crate::linalg::DenseLu;
use crate::model::ForcedSystem;
use crate::response::{ResponseBranch, ResponseEvent};

/// Largest |J v| / max |J_ij| accepted for the null vector (a located period doubling has it
/// near 1e-10; a point far from one is refused).
const NULL_TOLERANCE: f64 = 1e-6;

/// The period-P coefficients x (H harmonics per degree of freedom) written as a series of
/// period 2P: harmonic k becomes harmonic 2k of 2H.
pub fn doubled_series(x: &[f64], dofs: usize) -> Vec<f64> {
    let m = x.len() / dofs.max(1);
    let h = (m - 1) / 2;
    let m2 = 4 * h + 1;
    let mut out = vec![0.0; dofs * m2];
    for j in 0..dofs {
        let (b, o) = (&x[j * m..(j + 1) * m], &mut out[j * m2..(j + 1) * m2]);
        o[0] = b[0];
        for k in 1..=h {
            o[4 * k - 1] = b[2 * k - 1];
            o[4 * k] = b[2 * k];
        }
    }
    out
}

/// |even part of x2 - doubled series of x| / |doubled series of x|: how far a doubled
/// series x2 is from the period-P orbit x.
fn even_distance(x2: &[f64], x: &[f64], dofs: usize) -> f64 {
    let d = doubled_series(x, dofs);
    let m2 = x2.len() / dofs.max(1);
    let m = d.len() / dofs.max(1);
    let (mut diff, mut size) = (0.0, 0.0);
    for j in 0..dofs {
        let (a, b) = (&x2[j * m2..(j + 1) * m2], &d[j * m..(j + 1) * m]);
        for c in 0..m.max(m2) {
            let odd = c > 0 && c.div_ceil(2) % 2 == 1;
            let (u, v) = (
                a.get(c).copied().unwrap_or(0.0),
                b.get(c).copied().unwrap_or(0.0),
            );
            if !odd {
                diff += (u - v).powi(2);
            }
            size += v * v;
        }
    }
    (diff / size.max(f64::MIN_POSITIVE)).sqrt()
}

/// The share of odd harmonics in a doubled series (zero on the period-P orbit).
pub fn odd_share(x: &[f64], dofs: usize) -> f64 {
    let m = x.len() / dofs.max(1);
    let h = (m - 1) / 2;
    let (mut odd, mut all) = (0.0, 0.0);
    for j in 0..dofs {
        let b = &x[j * m..(j + 1) * m];
        for k in 1..=h {
            let a2 = b[2 * k - 1].powi(2) + b[2 * k].powi(2);
            all += a2;
            if k % 2 == 1 {
                odd += a2;
            }
        }
    }
    if all > 0.0 {
        (odd / all).sqrt()
    } else {
        0.0
    }
}

/// The unit null vector, odd harmonics only, of the doubled balance's Jacobian at the doubled
/// series `x2` of a period doubling, by inverse iteration; refused unless |J v| / max |J_ij|
/// <= 1e-6.
pub fn null_vector<B: Balance>(
    balance: &mut B,
    x2: &[f64],
    omega: f64,
) -> Result<Vec<f64>, HbError> {
    let d = balance.dim();
    let fail = |reason| HbError::Switch { omega, reason };
    if x2.len() != d {
        return Err(fail(SwitchFailure::StateSize {
            len: x2.len(),
            expected: d,
        }));
    }
    let (mut r, mut jw) = (vec![0.0; d], vec![0.0; d]);
    let mut jx = Mat::zeros(d, d);
    balance.jacobian(x2, omega, &mut r, &mut jx, &mut jw)?;
    let scale = (0..d)
        .flat_map(|i| (0..d).map(move |j| (i, j)))
        .fold(0.0f64, |m, (i, j)| m.max(jx[(i, j)].abs()));
    let mut lu = DenseLu::new(d);
    lu.matrix_mut().copy_from(&jx);
    // A shift far below the scale keeps J factorable where the doubling is located exactly.
    for i in 0..d {
        lu.matrix_mut()[(i, i)] += 1e-12 * scale;
    }
    if !lu.factor() {
        return Err(fail(SwitchFailure::Singular));
    }
    let (dofs, m) = (balance.dofs(), 2 * balance.harmonics() + 1);
    let odd = |i: usize| {
        let c = i % m;
        c > 0 && c.div_ceil(2) % 2 == 1
    };
    let mut v: Vec<f64> = (0..d)
        .map(|i| {
            if odd(i) {
                1.0 + 0.1 * (i % m) as f64
            } else {
                0.0
            }
        })
        .collect();
    debug_assert_eq!(d, dofs * m);
    for _ in 0..8 {
        lu.solve_in_place(&mut v);
        // The even block is regular: keep the iterate in the odd harmonics.
        v.iter_mut()
            .enumerate()
            .filter(|(i, _)| !odd(*i))
            .for_each(|(_, c)| *c = 0.0);
        let norm = v.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(fail(SwitchFailure::NoFlipVector));
        }
        v.iter_mut().for_each(|c| *c /= norm);
    }
    let defect = (0..d)
        .map(|i| (0..d).map(|j| jx[(i, j)] * v[j]).sum::<f64>().abs())
        .fold(0.0, f64::max)
        / scale.max(f64::MIN_POSITIVE);
    if defect > NULL_TOLERANCE {
        return Err(fail(SwitchFailure::NoNullVector { defect }));
    }
    Ok(v)
}

/// A point (x, Omega) on the branch of period 2P that bifurcates at the period doubling
/// (x_pd, omega_pd) of an HB branch of `cycle` P, a distance `ds` along the null vector (about
/// 1e-2 of the coefficients' size); the doubled series has twice x_pd's harmonics.
pub fn period_doubled_start<S: ForcedSystem + ?Sized>(
    model: &S,
    cycle: usize,
    (x_pd, omega_pd): (&[f64], f64),
    ds: f64,
    opts: &HbOptions,
) -> Result<(Vec<f64>, f64), HbError> {
    let dofs = model.dofs();
    let fail = |reason| HbError::Switch {
        omega: omega_pd,
        reason,
    };
    if dofs == 0 || x_pd.len() % dofs != 0 || (x_pd.len() / dofs).is_multiple_of(2) {
        return Err(fail(SwitchFailure::StateSize {
            len: x_pd.len(),
            expected: dofs * (2 * (x_pd.len() / dofs.max(1) / 2) + 1),
        }));
    }
    let x2 = doubled_series(x_pd, dofs);
    let h2 = (x2.len() / dofs - 1) / 2;
    let balance = SystemBalance::with_cycle(model, h2, opts.stability_steps, 2 * cycle)?;
    let mut problem = BalanceProblem::from_balance(balance, 0.0, StabilityMethod::None);
    let v = null_vector(problem.hb(), &x2, omega_pd)?;
    let c = &opts.continuation;
    let limits = (c.residual_tol, c.max_iterations);
    let (x, omega) = bordered_newton(&mut problem, (&x2, omega_pd), &v, ds, limits)?.ok_or(
        fail(SwitchFailure::NotConverged {
            period: 2 * cycle,
            ds,
        }),
    )?;
    let share = odd_share(&x, dofs);
    let size = x.iter().map(|c| c * c).sum::<f64>().sqrt();
    if share * size < 1e-3 * ds.abs() {
        return Err(fail(SwitchFailure::BackOnTheOrbit {
            period: cycle,
            residual: share,
        }));
    }
    Ok((x, omega))
}

/// The branches that start at the located period doublings of HB `branches` (each of its own
/// `cycle`), each traced away from its period doubling until it rejoins the orbit it doubled
/// (its first branch point), reaches the range's end or a limit, or fails; and theirs in turn,
/// for `depth` doublings (a period of at most 8 forcing periods). A period doubling that cannot
/// be switched is returned with its error and the period it was to double to.
/// A period doubling where a family already traced ends by rejoining (the same family from its
/// other end) is not switched again.
pub fn switch_period_doublings<S: ForcedSystem + ?Sized>(
    model: &S,
    request: &BranchRequest,
    opts: &HbOptions,
    branches: &[ResponseBranch],
    depth: usize,
) -> (Vec<ResponseBranch>, Vec<Unswitched<HbError>>) {
    let dofs = model.dofs();
    switch_cascade(
        branches,
        depth,
        opts.continuation.max_step,
        &|x, e| even_distance(x, &e.point.state, dofs),
        &mut |cycle, e| doubled_branch(model, request, opts, cycle, e),
    )
}

/// The options of the doubled branch: cycle 2P and twice the period doubling's harmonics
/// (the same resolution of the motion), automatic from there if `opts` is automatic.
pub fn doubled_options(opts: &HbOptions, cycle: usize, h_pd: usize) -> HbOptions {
    let harmonics = match opts.harmonics {
        Harmonics::Fixed(_) => Harmonics::Fixed((2 * h_pd).min(1024)),
        Harmonics::Auto { tol, max, .. } => {
            let start = (2 * h_pd).min(1024);
            Harmonics::Auto {
                tol,
                start,
                max: max.max(start),
            }
        }
    };
    let mut doubled = HbOptions {
        harmonics,
        cycle: 2 * cycle,
        ..opts.clone()
    };
    doubled.continuation.stop_at_branch_point = true;
    doubled
}

/// The doubled branch of one period doubling, traced away from it.
fn doubled_branch<S: ForcedSystem + ?Sized>(
    model: &S,
    request: &BranchRequest,
    opts: &HbOptions,
    cycle: usize,
    e: &ResponseEvent,
) -> Result<ResponseBranch, HbError> {
    let x = &e.point.state;
    let dofs = model.dofs().max(1);
    let h_pd = (x.len() / dofs).saturating_sub(1) / 2;
    let doubled = doubled_options(opts, cycle, h_pd);
    let size = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let ds = 1e-2 * size.max(1e-3);
    let (x1, omega1) = period_doubled_start(model, cycle, (x, e.omega), ds, &doubled)?;
    let solver = HbSolver::new(model, doubled.clone())?;
    trace_away(&solver, (x1, omega1), e.omega, doubled.cycle, request)
}
