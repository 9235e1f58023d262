//! Two-parameter continuation of HB solutions that satisfy one scalar condition: a period
//! doubling (det(M + I) = 0, M the HB monodromy) or the response reaching a stroke level
//! (y_max = level or y_min = -level). Unknowns u = (x, Omega), parameter q (F_e, mu_in, ...);
//! the equations are R(x, Omega; q) = 0 and tau(x, Omega; q) = 0. The HB part of the Jacobian
//! is exact; the tau row and the q column are central differences (tau is a smooth function of
//! the monodromy or of the series, so they are accurate to about 1e-8).

use faer::Mat;
use serde::{Deserialize, Serialize};

use super::aft::HarmonicBalance;
use super::{point_outputs, samples_for, HbError, Samples, StabilityMethod};
use crate::continuation::{self, Branch, ContinuationOptions, MonitorSpec, Problem};
use crate::floquet;
use crate::model::NondimIsolator;

/// The condition a curve follows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// A real Floquet multiplier at -1.
    PeriodDoubling,
    /// The largest displacement at `level` (upper side) or the smallest at -`level`.
    Stroke {
        /// |y| reached (units of r).
        level: f64,
        /// True for y_max = level, false for y_min = -level.
        upper: bool,
    },
}

/// One point of a curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// The second parameter.
    pub q: f64,
    /// Frequency.
    pub omega: f64,
    /// Largest displacement.
    pub y_max: f64,
    /// Smallest displacement.
    pub y_min: f64,
    /// Whether the response there is stable (for a stroke curve).
    pub stable: bool,
}

/// R(x, Omega; q) = 0 with tau(x, Omega; q) = 0 for models `make(q)`.
pub struct AugmentedProblem<F: Fn(f64) -> Result<NondimIsolator, HbError>> {
    make: F,
    h: usize,
    condition: Condition,
    limits: Option<(f64, f64)>,
    samples: Samples,
}

const STEP: f64 = 1e-7;

impl<F: Fn(f64) -> Result<NondimIsolator, HbError>> AugmentedProblem<F> {
    /// A problem with H harmonics; `limits` is the usable stroke for the dead-point monitor.
    pub fn new(
        make: F,
        harmonics: usize,
        condition: Condition,
        limits: Option<(f64, f64)>,
    ) -> Self {
        Self {
            make,
            h: harmonics,
            condition,
            limits,
            samples: samples_for(1, harmonics),
        }
    }

    fn tau(&mut self, m: &NondimIsolator, x: &[f64], omega: f64) -> f64 {
        // The monodromy's det(M + I) is smooth where two real multipliers meet.
        let stability = match self.condition {
            Condition::PeriodDoubling => StabilityMethod::Monodromy,
            Condition::Stroke { .. } => StabilityMethod::None,
        };
        let Ok(pt) = point_outputs(m, x, omega, &mut self.samples, stability) else {
            return f64::NAN;
        };
        match self.condition {
            Condition::PeriodDoubling => floquet::period_doubling_test(&pt.multipliers),
            Condition::Stroke { level, upper } => {
                if upper {
                    pt.y_max() - level
                } else {
                    -pt.y_min() - level
                }
            }
        }
    }
}

/// Index of the dead-point monitor (terminal).
pub const DEAD_POINT: usize = 0;
/// Index of the monitor whose zero is a fold of the response (a real multiplier at +1): the
/// curve's point leaves or joins the stable responses there.
pub const FOLD: usize = 1;
/// Index of the monitor whose zero is a period doubling of the response.
pub const PERIOD_DOUBLING: usize = 2;

const MONITORS: [MonitorSpec; 3] = [
    MonitorSpec {
        name: "dead_point",
        terminal: true,
        locate: true,
    },
    MonitorSpec {
        name: "fold",
        terminal: false,
        locate: true,
    },
    MonitorSpec {
        name: "period_doubling",
        terminal: false,
        locate: true,
    },
];

impl<F: Fn(f64) -> Result<NondimIsolator, HbError>> Problem for AugmentedProblem<F> {
    type Error = HbError;
    type Info = CurvePoint;

    fn dim(&self) -> usize {
        2 * self.h + 2
    }

    fn residual(&mut self, u: &[f64], q: f64, r: &mut [f64]) -> Result<(), HbError> {
        let n = 2 * self.h + 1;
        let m = (self.make)(q)?;
        let mut hb = HarmonicBalance::new(&m, self.h)?;
        hb.residual(&u[..n], u[n], &mut r[..n])?;
        r[n] = self.tau(&m, &u[..n], u[n]);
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
        let n = 2 * self.h + 1;
        let m = (self.make)(q)?;
        let mut hb = HarmonicBalance::new(&m, self.h)?;
        let mut jx = Mat::zeros(n, n);
        let mut jw = vec![0.0; n];
        hb.jacobian(&u[..n], u[n], &mut r[..n], &mut jx, &mut jw)?;
        r[n] = self.tau(&m, &u[..n], u[n]);
        for i in 0..n {
            for j in 0..n {
                ju[(i, j)] = jx[(i, j)];
            }
            ju[(i, n)] = jw[i];
        }
        // The tau row by central differences in each unknown.
        let mut v = u.to_vec();
        for j in 0..=n {
            let h = STEP * (1.0 + u[j].abs());
            v[j] = u[j] + h;
            let tp = self.tau(&m, &v[..n], v[n]);
            v[j] = u[j] - h;
            let tm = self.tau(&m, &v[..n], v[n]);
            v[j] = u[j];
            ju[(n, j)] = (tp - tm) / (2.0 * h);
        }
        // The q column.
        let hq = STEP * (1.0 + q.abs());
        let (mp, mm) = ((self.make)(q + hq)?, (self.make)(q - hq)?);
        let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
        HarmonicBalance::new(&mp, self.h)?.residual(&u[..n], u[n], &mut rp)?;
        HarmonicBalance::new(&mm, self.h)?.residual(&u[..n], u[n], &mut rm)?;
        for i in 0..n {
            jq[i] = (rp[i] - rm[i]) / (2.0 * hq);
        }
        let (tp, tm) = (self.tau(&mp, &u[..n], u[n]), self.tau(&mm, &u[..n], u[n]));
        jq[n] = (tp - tm) / (2.0 * hq);
        Ok(())
    }

    fn monitors(&self) -> &[MonitorSpec] {
        &MONITORS
    }

    fn inspect(&mut self, u: &[f64], q: f64, out: &mut [f64]) -> Result<CurvePoint, HbError> {
        let n = 2 * self.h + 1;
        let m = (self.make)(q)?;
        let pt = point_outputs(&m, &u[..n], u[n], &mut self.samples, StabilityMethod::Hill)?;
        out[DEAD_POINT] = match self.limits {
            Some((lo, hi)) => (hi - pt.y_max()).min(pt.y_min() - lo),
            None => 1.0,
        };
        out[FOLD] = floquet::fold_test(&pt.multipliers);
        out[PERIOD_DOUBLING] = floquet::period_doubling_test(&pt.multipliers);
        Ok(CurvePoint {
            q,
            omega: u[n],
            y_max: pt.y_max(),
            y_min: pt.y_min(),
            stable: pt.stable,
        })
    }
}

/// Solves the condition at q0 from (x, Omega) and traces the curve in direction `dir` of q
/// within `bounds`.
#[allow(clippy::too_many_arguments)]
pub fn condition_curve<F: Fn(f64) -> Result<NondimIsolator, HbError>>(
    make: F,
    harmonics: usize,
    condition: Condition,
    x: &[f64],
    omega: f64,
    q0: f64,
    direction: f64,
    (q_min, q_max): (f64, f64),
    limits: Option<(f64, f64)>,
    opts: &ContinuationOptions,
) -> Result<Branch<CurvePoint, HbError>, HbError> {
    let mut problem = AugmentedProblem::new(make, harmonics, condition, limits);
    let mut u = x.to_vec();
    u.push(omega);
    continuation::newton(&mut problem, &mut u, q0, opts)?;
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
