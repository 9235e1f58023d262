//! Two-parameter continuation of folds of HB solutions: the curve of saddle-nodes in (Omega, q)
//! for a second parameter q (the forcing F_e, or mu_in), by the generic continuation code.
//!
//! Unknowns u = (x, phi, Omega) with the extended system
//!   R(x, Omega; q) = 0,   R_x(x, Omega; q) phi = 0,   phi . phi = 1
//! (phi the unit null vector of the HB Jacobian). Its Jacobian needs the
//! second derivatives of R along phi; they are central differences of the exact HB Jacobian:
//! d(R_x phi)/dx = (R_x(x + h phi) - R_x(x - h phi)) / 2h (second derivatives are symmetric),
//! d(R_x phi)/dOmega and d(R, R_x phi)/dq likewise. A fold of this curve in q is a cusp, where two
//! folds of the frequency response meet and the jump disappears.

use faer::Mat;
use serde::{Deserialize, Serialize};

use super::aft::HarmonicBalance;
use super::HbError;
use crate::continuation::{self, Branch, ContinuationOptions, MonitorSpec, Problem};
use crate::linalg::DenseLu;
use crate::model::NondimIsolator;

/// Relative step of the second-derivative differences.
const STEP: f64 = 1e-6;

/// One point of a fold curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldPoint {
    /// The second parameter q.
    pub q: f64,
    /// Frequency Omega of the fold.
    pub omega: f64,
    /// Largest displacement there.
    pub y_max: f64,
    /// Smallest displacement there.
    pub y_min: f64,
}

/// The fold system for models `make(q)`.
pub struct FoldProblem<F: Fn(f64) -> Result<NondimIsolator, HbError>> {
    make: F,
    h: usize,
    limits: Option<(f64, f64)>,
}

fn hb_at(model: &NondimIsolator, h: usize) -> Result<HarmonicBalance<'_, NondimIsolator>, HbError> {
    HarmonicBalance::new(model, h)
}

/// R, R_x and R_Omega.
type Linearisation = (Vec<f64>, Mat<f64>, Vec<f64>);

/// R, R_x and R_Omega at (x, Omega) for model m.
fn jac(m: &NondimIsolator, h: usize, x: &[f64], omega: f64) -> Result<Linearisation, HbError> {
    let n = 2 * h + 1;
    let mut hb = hb_at(m, h)?;
    let (mut r, mut jx, mut jw) = (vec![0.0; n], Mat::zeros(n, n), vec![0.0; n]);
    hb.jacobian(x, omega, &mut r, &mut jx, &mut jw)?;
    Ok((r, jx, jw))
}

fn mat_vec(a: &Mat<f64>, v: &[f64]) -> Vec<f64> {
    (0..a.nrows())
        .map(|i| (0..a.ncols()).map(|j| a[(i, j)] * v[j]).sum())
        .collect()
}

impl<F: Fn(f64) -> Result<NondimIsolator, HbError>> FoldProblem<F> {
    /// The fold problem with H harmonics and the usable stroke for a dead-point monitor.
    pub fn new(make: F, harmonics: usize, limits: Option<(f64, f64)>) -> Self {
        Self {
            make,
            h: harmonics,
            limits,
        }
    }

    fn n(&self) -> usize {
        2 * self.h + 1
    }
}

/// The dead-point monitor of a fold curve (terminal).
const FOLD_MONITORS: [MonitorSpec; 1] = [MonitorSpec {
    name: "dead_point",
    terminal: true,
    locate: true,
}];

impl<F: Fn(f64) -> Result<NondimIsolator, HbError>> Problem for FoldProblem<F> {
    type Error = HbError;
    type Info = FoldPoint;

    fn dim(&self) -> usize {
        2 * self.n() + 1
    }

    fn residual(&mut self, u: &[f64], q: f64, r: &mut [f64]) -> Result<(), HbError> {
        let n = self.n();
        let (x, phi, omega) = (&u[..n], &u[n..2 * n], u[2 * n]);
        let m = (self.make)(q)?;
        let (res, jx, _) = jac(&m, self.h, x, omega)?;
        r[..n].copy_from_slice(&res);
        r[n..2 * n].copy_from_slice(&mat_vec(&jx, phi));
        r[2 * n] = phi.iter().map(|a| a * a).sum::<f64>() - 1.0;
        Ok(())
    }

    fn jacobian(
        &mut self,
        u: &[f64],
        q: f64,
        r: &mut [f64],
        ju: &mut Mat<f64>,
        jq: &mut [f64],
    ) -> Result<(), HbError> {
        let n = self.n();
        let (x, phi, omega) = (&u[..n], &u[n..2 * n], u[2 * n]);
        let m = (self.make)(q)?;
        let (res, jx, jw) = jac(&m, self.h, x, omega)?;
        r[..n].copy_from_slice(&res);
        let jphi = mat_vec(&jx, phi);
        r[n..2 * n].copy_from_slice(&jphi);
        r[2 * n] = phi.iter().map(|a| a * a).sum::<f64>() - 1.0;
        // Second derivatives by central differences of the exact Jacobian.
        let norm = phi.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-300);
        let hx = STEP * (1.0 + x.iter().map(|v| v.abs()).fold(0.0, f64::max)) / norm;
        let xp: Vec<f64> = x.iter().zip(phi).map(|(a, b)| a + hx * b).collect();
        let xm: Vec<f64> = x.iter().zip(phi).map(|(a, b)| a - hx * b).collect();
        let (_, jxp, _) = jac(&m, self.h, &xp, omega)?;
        let (_, jxm, _) = jac(&m, self.h, &xm, omega)?;
        let hw = STEP * (1.0 + omega.abs());
        let (_, jwp, _) = jac(&m, self.h, x, omega + hw)?;
        let (_, jwm, _) = jac(&m, self.h, x, omega - hw)?;
        let hq = STEP * (1.0 + q.abs());
        let (mp, mm) = ((self.make)(q + hq)?, (self.make)(q - hq)?);
        let (rqp, jqp, _) = jac(&mp, self.h, x, omega)?;
        let (rqm, jqm, _) = jac(&mm, self.h, x, omega)?;
        for v in ju.col_iter_mut() {
            for a in v.iter_mut() {
                *a = 0.0;
            }
        }
        for i in 0..n {
            for j in 0..n {
                ju[(i, j)] = jx[(i, j)];
                ju[(n + i, j)] = (jxp[(i, j)] - jxm[(i, j)]) / (2.0 * hx);
                ju[(n + i, n + j)] = jx[(i, j)];
            }
            ju[(i, 2 * n)] = jw[i];
        }
        let dw: Vec<f64> = {
            let (a, b) = (mat_vec(&jwp, phi), mat_vec(&jwm, phi));
            a.iter()
                .zip(&b)
                .map(|(p, m)| (p - m) / (2.0 * hw))
                .collect()
        };
        let dq: Vec<f64> = {
            let (a, b) = (mat_vec(&jqp, phi), mat_vec(&jqm, phi));
            a.iter()
                .zip(&b)
                .map(|(p, m)| (p - m) / (2.0 * hq))
                .collect()
        };
        for i in 0..n {
            ju[(n + i, 2 * n)] = dw[i];
            jq[i] = (rqp[i] - rqm[i]) / (2.0 * hq);
            jq[n + i] = dq[i];
            ju[(2 * n, n + i)] = 2.0 * phi[i];
        }
        jq[2 * n] = 0.0;
        Ok(())
    }

    fn monitors(&self) -> &[MonitorSpec] {
        &FOLD_MONITORS
    }

    fn inspect(&mut self, u: &[f64], q: f64, out: &mut [f64]) -> Result<FoldPoint, HbError> {
        let n = self.n();
        let (y, _, _) = super::series_grid(&u[..n], 1024);
        let y_max = y.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let y_min = y.iter().copied().fold(f64::INFINITY, f64::min);
        out[0] = match self.limits {
            Some((lo, hi)) => (hi - y_max).min(y_min - lo),
            None => 1.0,
        };
        Ok(FoldPoint {
            q,
            omega: u[2 * n],
            y_max,
            y_min,
        })
    }
}

/// The null vector of R_x at a fold (x, Omega) of model m, normalised.
pub fn null_vector(
    m: &NondimIsolator,
    h: usize,
    x: &[f64],
    omega: f64,
) -> Result<Vec<f64>, HbError> {
    let n = 2 * h + 1;
    let (_, jx, _) = jac(m, h, x, omega)?;
    // Inverse iteration: R_x is (nearly) singular, so solving R_x v = e amplifies the null
    // direction; two steps suffice.
    let mut lu = DenseLu::new(n);
    let a = lu.matrix_mut();
    for i in 0..n {
        for j in 0..n {
            a[(i, j)] = jx[(i, j)];
        }
    }
    let mut v = vec![1.0; n];
    if lu.factor() {
        for _ in 0..3 {
            lu.solve_in_place(&mut v);
            let s = v.iter().map(|a| a * a).sum::<f64>().sqrt();
            v.iter_mut().for_each(|a| *a /= s);
        }
    }
    Ok(v)
}

/// Traces the fold curve from a fold (x, Omega) at q0 of models `make(q)`, in direction `dir`
/// of q, within [q_min, q_max].
#[allow(clippy::too_many_arguments)]
pub fn fold_curve<F: Fn(f64) -> Result<NondimIsolator, HbError>>(
    make: F,
    harmonics: usize,
    x: &[f64],
    omega: f64,
    q0: f64,
    direction: f64,
    (q_min, q_max): (f64, f64),
    limits: Option<(f64, f64)>,
    opts: &ContinuationOptions,
) -> Result<Branch<FoldPoint, HbError>, HbError> {
    let m0 = make(q0)?;
    let phi = null_vector(&m0, harmonics, x, omega)?;
    let mut u = x.to_vec();
    u.extend_from_slice(&phi);
    u.push(omega);
    let mut problem = FoldProblem::new(make, harmonics, limits);
    let mut copts = opts.clone();
    copts.p_min = q_min;
    copts.p_max = q_max;
    Ok(continuation::trace(
        &mut problem,
        &u,
        q0,
        direction,
        &copts,
    )?)
}
