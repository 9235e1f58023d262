//! Branch switching at a period doubling: from an orbit of period P forcing periods with a
//! Floquet multiplier -1 to the branch of period 2P that bifurcates there.
//!
//! Seen as an orbit of period 2P, the period-P orbit has the multiplier (-1)^2 = +1: the doubled
//! shooting problem has a branch point at the period doubling, and the new branch leaves it
//! along v, the eigenvector of the period-P monodromy for the multiplier -1 (a state that
//! changes sign after P periods and returns after 2P). One bordered Newton solve puts a point on
//! the new branch a distance `ds` along v:
//!   R_2P(x, Omega) = 0,   v . (x - x_pd) = ds,
//! whose Jacobian [dR/dx, dR/dOmega; v^T, 0] is regular at a simple period doubling. From that
//! point the doubled branch is an ordinary branch for continuation.

use faer::Mat;

use super::{integrate_to, Layout, ShootingError, ShootingOptions, ShootingProblem, SwitchFailure};
use crate::continuation::Problem;
use crate::linalg::DenseLu;
use crate::model::ForcedSystem;

/// The unit eigenvector of the monodromy at the state `x` (period `opts.cycle`) for its
/// multiplier nearest -1, by inverse iteration on M + I.
pub fn flip_vector<S: ForcedSystem + ?Sized>(
    model: &S,
    x: &[f64],
    omega: f64,
    opts: &ShootingOptions,
) -> Result<Vec<f64>, ShootingError> {
    let d = x.len();
    let (end, _, _) = integrate_to(model, x, omega, opts, None, opts.period())?;
    let fail = |reason| ShootingError::Switch { omega, reason };
    let end = end.ok_or(fail(SwitchFailure::NoMonodromy))?;
    let l = Layout { n: d / 2 };
    let mono = Mat::from_fn(d, d, |i, j| end[l.phi(i, j)]);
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
        return Err(fail(SwitchFailure::Singular));
    }
    let mut v: Vec<f64> = (0..d).map(|i| 1.0 + 0.1 * i as f64).collect();
    for _ in 0..4 {
        lu.solve_in_place(&mut v);
        let norm = v.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(fail(SwitchFailure::NoFlipVector));
        }
        v.iter_mut().for_each(|c| *c /= norm);
    }
    Ok(v)
}

/// A point (x, Omega) on the branch of period 2P that bifurcates at the period doubling
/// (x_pd, omega_pd) of a branch of period P = `opts.cycle`, a distance `ds` along the flip
/// vector; `margin` as in [`ShootingProblem::new`]. The options of the returned problem have
/// `cycle` doubled.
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
    let mut problem = ShootingProblem::new(model, margin, doubled.clone());
    let d = x_pd.len();
    let mut x: Vec<f64> = x_pd.iter().zip(&v).map(|(a, b)| a + ds * b).collect();
    let mut omega = omega_pd;
    let (mut r, mut jp) = (vec![0.0; d], vec![0.0; d]);
    let mut jx = Mat::zeros(d, d);
    let mut lu = DenseLu::new(d + 1);
    let tol = doubled.continuation.residual_tol;
    for _ in 0..doubled.continuation.max_iterations.max(8) {
        problem.jacobian(&x, omega, &mut r, &mut jx, &mut jp)?;
        let along: f64 = v
            .iter()
            .zip(x.iter().zip(x_pd))
            .map(|(v, (a, b))| v * (a - b))
            .sum();
        let mut rhs: Vec<f64> = r.iter().map(|c| -c).collect();
        rhs.push(ds - along);
        let size = rhs.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        if size < tol {
            return Ok((x, omega, doubled));
        }
        let a = lu.matrix_mut();
        for i in 0..d {
            for j in 0..d {
                a[(i, j)] = jx[(i, j)];
            }
            a[(i, d)] = jp[i];
            a[(d, i)] = v[i];
        }
        a[(d, d)] = 0.0;
        if !lu.factor() {
            break;
        }
        lu.solve_in_place(&mut rhs);
        for (xi, dx) in x.iter_mut().zip(&rhs) {
            *xi += dx;
        }
        omega += rhs[d];
    }
    Err(ShootingError::Switch {
        omega: omega_pd,
        reason: SwitchFailure::NotConverged {
            period: 2 * opts.cycle,
            ds,
        },
    })
}
