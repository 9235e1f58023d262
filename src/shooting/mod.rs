//! Single shooting over one forcing period, with Floquet stability from the monodromy matrix.
//!
//! The independent variable is the phase theta = Omega tau, so the period is always 2 pi. With
//! w = dy/dtheta the state z = (y, w) obeys z' = (w, a(y, Omega w, theta) / Omega^2), a the
//! acceleration of the oscillator in tau. Integrated with it: the variational matrix Phi
//! (Phi' = J Phi, the monodromy at 2 pi) and the sensitivity s = dz/dOmega. The shooting residual
//! is z(2 pi; x, Omega) - x with Jacobians Phi(2 pi) - I and s(2 pi), continued in Omega by the
//! generic [`crate::continuation`] code.
//!
//! Integrator: ode_solvers' Dopri5 with Sparse output (its last point is exactly at 2 pi).
//! Dop853 is avoided (wrong nodes for non-autonomous systems in ode_solvers 0.6.2), and so is the
//! Dense output's final point; a test with a forced linear oscillator, whose steady state is
//! known exactly, would catch either problem.

pub mod crank_angle;

use std::cell::Cell;
use std::f64::consts::TAU;

use faer::Mat;
use ode_solvers::{Dopri5, OutputType, SVector, System};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::continuation::{self, ContinuationError, ContinuationOptions, MonitorSpec, Problem};
use crate::linalg::multipliers;
use crate::model::ForcedOscillator;
use crate::periodic::{self, FrcRequest, PeriodicError};
use crate::response::{FrequencyResponse, ResponseBranch, ResponsePoint};

/// Errors of the shooting layer.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ShootingError {
    /// An option is out of range.
    #[error("shooting option `{field}` = {value} is outside the allowed range {allowed}")]
    InvalidOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
    /// The trajectory reached a dead point during the period.
    #[error("at Omega = {omega} the trajectory reaches a dead point (phase {theta:.4} of 2 pi)")]
    BeyondDeadPoint {
        /// Frequency.
        omega: f64,
        /// Phase at which it happened.
        theta: f64,
    },
    /// The integrator failed.
    #[error("integration failed at Omega = {omega}: {message}")]
    Integration {
        /// Frequency.
        omega: f64,
        /// What the integrator said.
        message: String,
    },
    /// Continuation could not start.
    #[error(transparent)]
    Continuation(Box<ContinuationError<ShootingError>>),
    /// The request is invalid.
    #[error(transparent)]
    Request(#[from] PeriodicError),
}

impl From<ContinuationError<ShootingError>> for ShootingError {
    fn from(e: ContinuationError<ShootingError>) -> Self {
        ShootingError::Continuation(Box::new(e))
    }
}

/// Options of shooting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShootingOptions {
    /// Relative tolerance of Dopri5 (default 1e-11).
    pub rtol: f64,
    /// Absolute tolerance of Dopri5 (default 1e-12).
    pub atol: f64,
    /// Samples per period for the outputs (TR, extremes), refined by parabolas (default 4096).
    pub samples: usize,
    /// Continuation options (bounds are set from the Omega range).
    pub continuation: ContinuationOptions,
}

impl Default for ShootingOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-11,
            atol: 1e-12,
            samples: 4096,
            continuation: ContinuationOptions::default(),
        }
    }
}

impl ShootingOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<(), ShootingError> {
        let bad = |field, value, allowed| {
            Err(ShootingError::InvalidOption {
                field,
                value,
                allowed,
            })
        };
        if !(self.rtol > 0.0 && self.rtol < 1e-2) {
            return bad("rtol", self.rtol, "(0, 1e-2)");
        }
        if !(self.atol > 0.0 && self.atol < 1e-2) {
            return bad("atol", self.atol, "(0, 1e-2)");
        }
        if self.samples < 64 {
            return bad("samples", self.samples as f64, ">= 64");
        }
        self.continuation.validate()?;
        Ok(())
    }
}

/// The state equations in the phase, with optional variational and sensitivity parts.
struct Flow<'a, O: ForcedOscillator> {
    model: &'a O,
    omega: f64,
    stroke: Option<(f64, f64)>,
    out_of_stroke: &'a Cell<Option<f64>>,
}

impl<O: ForcedOscillator> Flow<'_, O> {
    /// Acceleration in tau and its partials da/dy, da/dv.
    /// Acceleration in tau, its partials da/dy, da/dv, and its explicit omega-derivative
    /// through the forcing amplitude.
    fn accel(&self, y: f64, v: f64, theta: f64) -> (f64, f64, f64, f64) {
        let a = self.model.acceleration(y, v, theta, self.omega);
        let p = self.model.nonlinear(y, v, a);
        let mass = 1.0 + p.da;
        (
            a,
            -(1.0 + p.dy) / mass,
            -(2.0 * self.model.xi() + p.dv) / mass,
            self.model.forcing_slope(self.omega) * theta.cos() / mass,
        )
    }
}

pub(crate) type Full = SVector<f64, 8>;

impl<O: ForcedOscillator> System<f64, Full> for Flow<'_, O> {
    fn system(&self, theta: f64, z: &Full, dz: &mut Full) {
        let (w2, w) = (self.omega * self.omega, self.omega);
        let (a, ay, av, aw) = self.accel(z[0], w * z[1], theta);
        dz[0] = z[1];
        dz[1] = a / w2;
        // J = [[0, 1], [a_y / W^2, a_v / W]]
        let (j10, j11) = (ay / w2, av / w);
        // Phi stored column-major: (z2, z3) first column, (z4, z5) second.
        dz[2] = z[3];
        dz[3] = j10 * z[2] + j11 * z[3];
        dz[4] = z[5];
        dz[5] = j10 * z[4] + j11 * z[5];
        // s' = J s + df/dW, df/dW = (0, (a_v w + a_W) / W^2 - 2 a / W^3), a_W the forcing's
        dz[6] = z[7];
        dz[7] = j10 * z[6] + j11 * z[7] + (av * z[1] + aw) / w2 - 2.0 * a / (w2 * w);
    }

    fn solout(&mut self, theta: f64, z: &Full, _dz: &Full) -> bool {
        match self.stroke {
            Some((lo, hi)) if !(z[0] > lo && z[0] < hi) => {
                self.out_of_stroke.set(Some(theta));
                true
            }
            _ => false,
        }
    }
}

/// The periodicity residual r = z(2 pi) - x - (shift, 0) of a shot whose end state `e` carries
/// the variational matrix and the Omega-sensitivity after the state, and (if asked) its
/// Jacobian in x and Omega.
pub(crate) fn periodicity(
    e: &Full,
    x: &[f64],
    shift: f64,
    r: &mut [f64],
    jacobian: Option<(&mut Mat<f64>, &mut [f64])>,
) {
    r[0] = e[0] - x[0] - shift;
    r[1] = e[1] - x[1];
    if let Some((jx, jp)) = jacobian {
        jx[(0, 0)] = e[2] - 1.0;
        jx[(1, 0)] = e[3];
        jx[(0, 1)] = e[4];
        jx[(1, 1)] = e[5] - 1.0;
        jp[0] = e[6];
        jp[1] = e[7];
    }
}

/// Result of one shooting integration.
struct Shot {
    end: Full,
}

fn integrate<O: ForcedOscillator>(
    model: &O,
    x: &[f64],
    omega: f64,
    opts: &ShootingOptions,
    dense: Option<usize>,
) -> Result<(Shot, Vec<f64>, Vec<Full>), ShootingError> {
    integrate_to(model, x, omega, opts, dense, TAU)
}

/// Integrates state, variational matrix and Omega-sensitivity from phase 0 to `end`.
fn integrate_to<O: ForcedOscillator>(
    model: &O,
    x: &[f64],
    omega: f64,
    opts: &ShootingOptions,
    dense: Option<usize>,
    end_phase: f64,
) -> Result<(Shot, Vec<f64>, Vec<Full>), ShootingError> {
    let flag = Cell::new(None);
    let flow = Flow {
        model,
        omega,
        stroke: model.stroke(),
        out_of_stroke: &flag,
    };
    let (end, ts, zs) = run_flow(flow, x, omega, opts, dense, end_phase, || {
        match flag.get() {
            Some(theta) => Err(ShootingError::BeyondDeadPoint { omega, theta }),
            None => Ok(()),
        }
    })?;
    Ok((
        Shot {
            end: end.unwrap_or_else(Full::zeros),
        },
        ts,
        zs,
    ))
}

/// A flow's end state (None with dense output), output phases and states.
pub(crate) type FlowRun = (Option<Full>, Vec<f64>, Vec<Full>);

/// Integrates a phase-form flow with its variational and Omega-sensitivity state, from
/// (x, identity, 0) over [0, end_phase], by Dopri5; `check` runs right after the integration
/// (the Y flow's dead-point flag). Returns the end state (None with dense output, whose last
/// point may be off) and the outputs.
pub(crate) fn run_flow<S: System<f64, Full>>(
    flow: S,
    x: &[f64],
    omega: f64,
    opts: &ShootingOptions,
    dense: Option<usize>,
    end_phase: f64,
    check: impl FnOnce() -> Result<(), ShootingError>,
) -> Result<FlowRun, ShootingError> {
    if !(omega.is_finite() && omega > 0.0) || x.iter().any(|v| !v.is_finite()) {
        return Err(ShootingError::Integration {
            omega,
            message: "non-finite state or frequency".into(),
        });
    }
    let z0 = Full::from_column_slice(&[x[0], x[1], 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let dx = dense.map_or(end_phase, |m| end_phase / m as f64);
    let mut solver = Dopri5::from_param(
        flow,
        0.0,
        end_phase,
        dx,
        z0,
        opts.rtol,
        opts.atol,
        0.9,
        0.04,
        0.2,
        10.0,
        TAU / 8.0,
        0.0,
        1_000_000,
        1000,
        if dense.is_some() {
            OutputType::Dense
        } else {
            OutputType::Sparse
        },
    );
    let res = solver.integrate();
    check()?;
    res.map_err(|e| ShootingError::Integration {
        omega,
        message: e.to_string(),
    })?;
    let (ts, zs) = (solver.x_out().clone(), solver.y_out().clone());
    if dense.is_some() {
        return Ok((None, ts, zs));
    }
    let end = *zs.last().ok_or_else(|| ShootingError::Integration {
        omega,
        message: "no output".into(),
    })?;
    if (ts.last().copied().unwrap_or(0.0) - end_phase).abs() > 1e-9
        || end.iter().any(|v| !v.is_finite())
    {
        return Err(ShootingError::Integration {
            omega,
            message: "the integration did not reach the end of the period".into(),
        });
    }
    Ok((Some(end), ts, zs))
}

/// Single shooting as a continuation problem in Omega; each point is a [`ResponsePoint`].
pub struct ShootingProblem<'m, O: ForcedOscillator> {
    model: &'m O,
    limits: Option<(f64, f64)>,
    opts: ShootingOptions,
}

impl<'m, O: ForcedOscillator> ShootingProblem<'m, O> {
    /// A problem; `limits` is the usable stroke for the dead-point monitors.
    pub fn new(model: &'m O, limits: Option<(f64, f64)>, opts: ShootingOptions) -> Self {
        Self {
            model,
            limits,
            opts,
        }
    }

    /// Monodromy matrix at a periodic solution (initial state x).
    pub fn monodromy(&self, x: &[f64], omega: f64) -> Result<[[f64; 2]; 2], ShootingError> {
        let (shot, _, _) = integrate(self.model, x, omega, &self.opts, None)?;
        let e = shot.end;
        Ok([[e[2], e[4]], [e[3], e[5]]])
    }

    /// Phases and states at the m phases theta_i = 2 pi i / m of the trajectory starting at x.
    fn samples(
        &self,
        x: &[f64],
        omega: f64,
        m: usize,
    ) -> Result<(Vec<f64>, Vec<Full>), ShootingError> {
        let (_, mut ts, mut zs) = integrate(self.model, x, omega, &self.opts, Some(m))?;
        if ts.len() < m {
            return Err(ShootingError::Integration {
                omega,
                message: format!("dense output has {} of {m} samples", ts.len()),
            });
        }
        // The Dense output's last point (at 2 pi) is not used.
        ts.truncate(m);
        zs.truncate(m);
        Ok((ts, zs))
    }

    /// y at the m phases theta_i = 2 pi i / m of the trajectory starting at x.
    pub fn trajectory(&self, x: &[f64], omega: f64, m: usize) -> Result<Vec<f64>, ShootingError> {
        Ok(self.samples(x, omega, m)?.1.iter().map(|z| z[0]).collect())
    }

    /// Outputs of the periodic solution starting at x: TR, extremes, force peak, stability.
    pub fn outputs(&self, x: &[f64], omega: f64) -> Result<ResponsePoint, ShootingError> {
        let m = self.opts.samples;
        let (ts, zs) = self.samples(x, omega, m)?;
        let mut ft = Vec::with_capacity(m);
        let mut norm = 1.0;
        let mut ys = Vec::with_capacity(m);
        let mut force_peak = 0.0f64;
        for i in 0..m {
            let (theta, z) = (ts[i], &zs[i]);
            let (y, v) = (z[0], omega * z[1]);
            let a = self.model.acceleration(y, v, theta, omega);
            force_peak = force_peak.max(self.model.nonlinear(y, v, a).g.abs());
            // F_T = F cos(theta) - y'' (eq 33 with eq 32), or the absolute displacement.
            let (q, n) = self.model.transmissibility_sample(y, a, theta, omega);
            norm = n;
            ft.push(q);
            ys.push(y);
        }
        let (re, im) = ft.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, f)| {
            let t = TAU * i as f64 / m as f64;
            (re + f * t.cos(), im + f * t.sin())
        });
        let tr_h1 = 2.0 * re.hypot(im) / m as f64 / norm;
        let abs: Vec<f64> = ft.iter().map(|f| f.abs()).collect();
        let neg: Vec<f64> = ys.iter().map(|y| -y).collect();
        let tr_peak = periodic_max(&abs) / norm;
        let y_max = periodic_max(&ys);
        let y_min = -periodic_max(&neg);
        let mono = self.monodromy(x, omega)?;
        let mat = Mat::from_fn(2, 2, |i, j| mono[i][j]);
        let mu: Vec<(f64, f64)> = multipliers(&mat)
            .unwrap_or_default()
            .iter()
            .map(|z| (z.re, z.im))
            .collect();
        let stroke = self.model.stroke();
        Ok(ResponsePoint {
            omega,
            tr_peak,
            tr_h1,
            y_max,
            y_min,
            upper_dead_point_distance: stroke.map(|(_, hi)| hi - y_max),
            lower_dead_point_distance: stroke.map(|(lo, _)| y_min - lo),
            inerter_force_peak: force_peak,
            stable: !mu.is_empty() && mu.iter().all(|&(r, i)| r.hypot(i) < 1.0),
            multipliers: mu,
            harmonics: 0,
            tail_share: None,
            motion: None,
            state: x.to_vec(),
        })
    }
}

/// The maximum of a periodic sampled signal, refined by a parabola through the top three samples.
pub(crate) fn periodic_max(v: &[f64]) -> f64 {
    let m = v.len();
    let (i, &top) = v
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap_or((0, &f64::NAN));
    let (a, b) = (v[(i + m - 1) % m], v[(i + 1) % m]);
    let den = a - 2.0 * top + b;
    if den < 0.0 {
        let d = 0.5 * (a - b) / den;
        top - 0.25 * (a - b) * d
    } else {
        top
    }
}

impl<O: ForcedOscillator> Problem for ShootingProblem<'_, O> {
    type Error = ShootingError;
    type Info = ResponsePoint;

    fn dim(&self) -> usize {
        2
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), ShootingError> {
        let (shot, _, _) = integrate(self.model, x, p, &self.opts, None)?;
        periodicity(&shot.end, x, 0.0, r, None);
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), ShootingError> {
        let (shot, _, _) = integrate(self.model, x, p, &self.opts, None)?;
        periodicity(&shot.end, x, 0.0, r, Some((jx, jp)));
        Ok(())
    }

    fn monitors(&self) -> &[MonitorSpec] {
        &periodic::MONITORS
    }

    fn inspect(
        &mut self,
        x: &[f64],
        p: f64,
        out: &mut [f64],
    ) -> Result<ResponsePoint, ShootingError> {
        let pt = self.outputs(x, p)?;
        periodic::fill_monitors(&pt, self.limits, true, out);
        Ok(pt)
    }
}

/// The free undamped isolator: eq 32 with xi = 0 and F_e = 0 (for backbones).
struct Free<'a>(&'a crate::model::NondimIsolator);

impl ForcedOscillator for Free<'_> {
    fn xi(&self) -> f64 {
        0.0
    }
    fn forcing(&self) -> f64 {
        0.0
    }
    fn nonlinear(&self, y: f64, v: f64, a: f64) -> crate::model::Partials {
        self.0.nonlinear(y, v, a)
    }
    fn stroke(&self) -> Option<(f64, f64)> {
        self.0.stroke()
    }
    fn acceleration(&self, y: f64, v: f64, _theta: f64, _omega: f64) -> f64 {
        let t = crate::model::Inerter::terms(&self.0.inerter, y);
        (-t.velocity * v * v - y) / (1.0 + t.inertance)
    }
}

/// The free-orbit problem for shooting: start at a turning point y(0) = a, y'(0) = 0 (which
/// fixes the phase; the motion is reversible), unknown Omega, equation dy/dtheta(pi) = 0 (the
/// next turning point half a period later). The parameter is a.
struct FreeShooting<'a> {
    model: Free<'a>,
    opts: ShootingOptions,
}

impl FreeShooting<'_> {
    /// State, variational matrix and sensitivity half a period after the turning point y = a.
    fn half_period(&self, omega: f64, a: f64) -> Result<Full, ShootingError> {
        let (shot, _, _) = integrate_to(
            &self.model,
            &[a, 0.0],
            omega,
            &self.opts,
            None,
            std::f64::consts::PI,
        )?;
        Ok(shot.end)
    }
}

impl Problem for FreeShooting<'_> {
    type Error = ShootingError;
    type Info = (f64, f64);

    fn dim(&self) -> usize {
        1
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), ShootingError> {
        r[0] = self.half_period(x[0], p)?[1];
        Ok(())
    }

    fn jacobian(
        &mut self,
        x: &[f64],
        p: f64,
        r: &mut [f64],
        jx: &mut Mat<f64>,
        jp: &mut [f64],
    ) -> Result<(), ShootingError> {
        let e = self.half_period(x[0], p)?;
        r[0] = e[1];
        jx[(0, 0)] = e[7]; // d(dy/dtheta)/dOmega
        jp[0] = e[3]; // d(dy/dtheta)/dy(0): Phi[1][0]
        Ok(())
    }

    fn inspect(&mut self, x: &[f64], p: f64, _m: &mut [f64]) -> Result<(f64, f64), ShootingError> {
        Ok((p, x[0]))
    }
}

/// The backbone by shooting: (amplitude, Omega) from amplitude `a_min` to `a_max` (or until the
/// motion reaches a dead point).
pub fn backbone(
    iso: &crate::model::NondimIsolator,
    a_min: f64,
    a_max: f64,
) -> Result<Vec<(f64, f64)>, ShootingError> {
    let m0 = crate::model::Inerter::terms(&iso.inerter, 0.0).inertance;
    let mut problem = FreeShooting {
        model: Free(iso),
        opts: ShootingOptions::default(),
    };
    let opts = ContinuationOptions {
        p_min: 0.0,
        p_max: a_max,
        max_step: 0.02,
        ..ContinuationOptions::default()
    };
    let b = continuation::trace(&mut problem, &[1.0 / (1.0 + m0).sqrt()], a_min, 1.0, &opts)?;
    Ok(b.points.into_iter().map(|p| p.info).collect())
}

/// Every branch over the range by shooting, in the same form as [`crate::hb::frequency_response`].
pub fn frequency_response<O: ForcedOscillator>(
    model: &O,
    req: &FrcRequest,
    opts: &ShootingOptions,
) -> Result<FrequencyResponse, ShootingError> {
    req.validate()?;
    opts.validate()?;
    let limits = req.limits(model);
    let run =
        |omega0: f64, amp: Option<(f64, f64)>, dir: f64| -> Result<ResponseBranch, ShootingError> {
            let mut problem = ShootingProblem::new(model, limits, opts.clone());
            let mut copts = opts.continuation.clone();
            copts.p_min = req.omega_min;
            copts.p_max = req.omega_max;
            // x = (y(0), dy/dtheta(0)) of the first guess y = a cos(theta) + b sin(theta).
            let x0 = match amp {
                Some((a, b)) => vec![a, b],
                None => {
                    let (a, b) = periodic::linear_guess(model, omega0);
                    vec![a, b]
                }
            };
            let branch = continuation::trace(&mut problem, &x0, omega0, dir, &copts)?;
            Ok(periodic::convert(&branch, 0, limits))
        };
    Ok(FrequencyResponse {
        method: "shooting".into(),
        omega_min: req.omega_min,
        omega_max: req.omega_max,
        dead_point_margin: req.dead_point_margin,
        branches: periodic::assemble(req, run)?,
    })
}
