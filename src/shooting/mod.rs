//! Single shooting over one forcing period for a [`ForcedSystem`] of N degrees of freedom, with
//! Floquet stability from the monodromy matrix.
//!
//! The independent variable is the phase theta = Omega tau, so the period is always 2 pi. With
//! w = dq/dtheta the state z = (q, w) obeys z' = (w, a(q, Omega w, theta) / Omega^2), a the
//! accelerations of the system in tau. Integrated with it: the variational matrix Phi
//! (2N x 2N, Phi' = J Phi, the monodromy at 2 pi) and the sensitivity s = dz/dOmega. The
//! shooting residual is z(2 pi; x, Omega) - x with Jacobians Phi(2 pi) - I and s(2 pi),
//! continued in Omega by the generic [`crate::continuation`] code.
//!
//! Integrator: ode_solvers' Dopri5 with Sparse output (its last point is exactly at 2 pi) on a
//! dynamic vector of 2N + 4N^2 + 2N entries. Dop853 is avoided (wrong nodes for non-autonomous
//! systems in ode_solvers 0.6.2), and so is the Dense output's final point; a test with a forced
//! linear oscillator, whose steady state is known exactly, would catch either problem.
//!
//! ```
//! use crank_inerter::model::Linear;
//! use crank_inerter::periodic::{shooting, FrcRequest};
//! use crank_inerter::shooting::ShootingOptions;
//!
//! // Shooting's monodromy of a damped linear oscillator: |mu| = exp(-2 pi xi / Omega).
//! let model = Linear { xi: 0.05, forcing: 1.0 };
//! let req = FrcRequest { omega_min: 0.9, omega_max: 1.1, ..FrcRequest::default() };
//! let resp = shooting(&model, &req, &ShootingOptions::default()).unwrap();
//! let p = &resp.branches[0].points[0];
//! assert_eq!(p.multipliers.len(), 2);
//! let expected = (-2.0 * std::f64::consts::PI * 0.05 / p.omega).exp();
//! for &(re, im) in &p.multipliers {
//!     assert!((re.hypot(im) - expected).abs() < 1e-6);
//! }
//! ```

pub mod crank_angle;
pub mod switch;

use std::cell::{Cell, RefCell};
use std::f64::consts::TAU;

use faer::Mat;
use nalgebra::{allocator::Allocator, Const, DefaultAllocator, Dim, OVector};
use ode_solvers::{DVector, Dopri5, OutputType, System};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use crate::branch::SwitchFailure;
use crate::branch::{self, BranchRequest, BranchSolver, Names, RequestError, Start};
use crate::continuation::{self, ContinuationError, ContinuationOptions, MonitorSpec, Problem};
use crate::floquet;
use crate::linalg::multipliers;
use crate::model::{
    AccelerationWork, ForcedSystem, Forcing, LimitSpec, LinearPart, NonlinearTerms, OutputSpec,
    Statistic,
};
use crate::numeric::{periodic_max, IntegrationFailure};
use crate::response::{ResponseBranch, ResponsePoint};

/// Errors of the shooting layer.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ShootingError {
    /// An option is out of range.
    #[error("shooting option `{field}` = {} is outside the allowed range {allowed}", crate::numeric::Num(*.value))]
    InvalidOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
    /// The trajectory reached a dead point during the period.
    #[error("at Omega = {} the trajectory reaches a dead point (phase {theta:.4} of 2 pi)", crate::numeric::Num(*.omega))]
    BeyondDeadPoint {
        /// Frequency.
        omega: f64,
        /// Phase at which it happened.
        theta: f64,
    },
    /// The integrator failed.
    #[error("the integration failed at Omega = {}: {failure}", crate::numeric::Num(*.omega))]
    Integration {
        /// Frequency.
        omega: f64,
        /// What stopped it.
        failure: IntegrationFailure,
    },
    /// Continuation could not start.
    #[error(transparent)]
    Continuation(Box<ContinuationError<ShootingError>>),
    /// The request is invalid.
    #[error(transparent)]
    Request(#[from] RequestError),
    /// Branch switching at a period doubling failed.
    #[error("branch switching at the period doubling at Omega = {}: {reason}", crate::numeric::Num(*.omega))]
    Switch {
        /// The period doubling's frequency.
        omega: f64,
        /// What failed.
        reason: SwitchFailure,
    },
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
    /// Forcing periods per response period: 1 (default), or 2 to 8 for subharmonic responses
    /// (the branches that period doublings start; see [`switch`]).
    #[serde(default = "one")]
    pub cycle: usize,
}

fn one() -> usize {
    1
}

impl Default for ShootingOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-11,
            atol: 1e-12,
            samples: 4096,
            continuation: ContinuationOptions::default(),
            cycle: 1,
        }
    }
}

impl ShootingOptions {
    /// The response period in the phase theta: 2 pi times `cycle`.
    pub fn period(&self) -> f64 {
        TAU * self.cycle as f64
    }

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
        if !(1..=8).contains(&self.cycle) {
            return bad("cycle", self.cycle as f64, "[1, 8]");
        }
        self.continuation.validate()?;
        Ok(())
    }
}

/// The integrated vector: state z = (q, w) (2N), then the variational matrix Phi column by
/// column (4N^2), then the Omega-sensitivity s (2N).
pub(crate) type Full = DVector<f64>;

/// Offsets in a [`Full`] vector for N degrees of freedom.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layout {
    /// Degrees of freedom.
    pub n: usize,
}

impl Layout {
    /// State dimension 2N.
    pub fn dim(self) -> usize {
        2 * self.n
    }
    /// Phi[r][c] (row r, column c of the 2N x 2N variational matrix).
    pub fn phi(self, r: usize, c: usize) -> usize {
        self.dim() + c * self.dim() + r
    }
    /// s[r].
    pub fn sens(self, r: usize) -> usize {
        self.dim() + self.dim() * self.dim() + r
    }
    /// Length of the whole vector.
    pub fn len(self) -> usize {
        self.dim() * (self.dim() + 2)
    }
}

/// The state equations in the phase, with the variational and sensitivity parts.
struct Flow<'a, S: ForcedSystem + ?Sized> {
    model: &'a S,
    omega: f64,
    n: usize,
    linear: LinearPart,
    bounds: Vec<LimitSpec>,
    work: RefCell<FlowWork>,
    out_of_domain: &'a Cell<Option<f64>>,
}

/// Scratch space of one flow evaluation.
struct FlowWork {
    acc: AccelerationWork,
    terms: NonlinearTerms,
    slope: Forcing,
    q: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    /// M_e^-1 (K + dg/dq), M_e^-1 (C + dg/dq') (row-major) and M_e^-1 df/dOmega.
    kt: Vec<f64>,
    ct: Vec<f64>,
    ft: Vec<f64>,
    /// M_e (row-major) and the 2 N + 1 right-hand sides solved against it, for N > 1.
    me: Vec<f64>,
    cols: Vec<f64>,
}

impl<'a, S: ForcedSystem + ?Sized> Flow<'a, S> {
    fn new(model: &'a S, omega: f64, flag: &'a Cell<Option<f64>>) -> Self {
        let n = model.dofs();
        Self {
            model,
            omega,
            n,
            linear: model.linear(),
            bounds: model.limits(),
            work: RefCell::new(FlowWork {
                acc: AccelerationWork::new(n),
                terms: NonlinearTerms::new(n),
                slope: Forcing::zeros(n),
                q: vec![0.0; n],
                v: vec![0.0; n],
                a: vec![0.0; n],
                kt: vec![0.0; n * n],
                ct: vec![0.0; n * n],
                ft: vec![0.0; n],
                me: vec![0.0; n * n],
                cols: vec![0.0; (2 * n + 1) * n],
            }),
            out_of_domain: flag,
        }
    }
}

/// The accelerations at (q, v) and phase theta, and the linearisation of a about them:
/// M_e da = -(K + g_q) dq - (C + g_v) dv + f_Omega dOmega, M_e = M + g_a.
fn linearised<S: ForcedSystem + ?Sized>(
    model: &S,
    lin: &LinearPart,
    theta: f64,
    omega: f64,
    w: &mut FlowWork,
) -> bool {
    let n = lin.n;
    if !model.acceleration(&w.q, &w.v, theta, omega, &mut w.acc, &mut w.a) {
        return false;
    }
    model.nonlinear(&w.q, &w.v, &w.a, &mut w.terms);
    model.forcing_slope(omega, &mut w.slope);
    let (s, c) = theta.sin_cos();
    let t = &w.terms;
    if n == 1 {
        let m = lin.mass[0] + t.da[0];
        w.kt[0] = (lin.stiffness[0] + t.dq[0]) / m;
        w.ct[0] = (lin.damping[0] + t.dv[0]) / m;
        w.ft[0] = (w.slope.cos[0] * c + w.slope.sin[0] * s) / m;
        return m != 0.0;
    }
    // The columns of [K + g_q | C + g_v | f_Omega], solved together against M_e.
    let (me, cols) = (&mut w.me, &mut w.cols);
    for e in 0..n * n {
        me[e] = lin.mass[e] + t.da[e];
    }
    crate::model::system::pack_columns(lin, t, cols);
    for r in 0..n {
        cols[2 * n * n + r] = w.slope.cos[r] * c + w.slope.sin[r] * s;
    }
    if !crate::model::system::solve_dense_columns(n, me, cols) {
        return false;
    }
    crate::model::system::unpack_columns(n, cols, &mut w.kt, &mut w.ct);
    w.ft.copy_from_slice(&cols[2 * n * n..]);
    true
}

impl<S: ForcedSystem + ?Sized, D: Dim> System<f64, OVector<f64, D>> for Flow<'_, S>
where
    DefaultAllocator: Allocator<D>,
{
    fn system(&self, theta: f64, z: &OVector<f64, D>, dz: &mut OVector<f64, D>) {
        let (n, w, w2) = (self.n, self.omega, self.omega * self.omega);
        let l = Layout { n };
        let d = l.dim();
        let mut wk = self.work.borrow_mut();
        for i in 0..n {
            wk.q[i] = z[i];
            wk.v[i] = w * z[n + i];
        }
        if !linearised(self.model, &self.linear, theta, w, &mut wk) {
            for i in 0..dz.len() {
                dz[i] = f64::NAN;
            }
            return;
        }
        for i in 0..n {
            dz[i] = z[n + i];
            dz[n + i] = wk.a[i] / w2;
        }
        // J = [[0, I], [-K~ / W^2, -C~ / W]] applied to each column of Phi and to s.
        let jac = |col: &dyn Fn(usize) -> f64, out: &mut dyn FnMut(usize, f64)| {
            for i in 0..n {
                out(i, col(n + i));
                let mut acc = 0.0;
                for j in 0..n {
                    acc -= wk.kt[i * n + j] * col(j) / w2 + wk.ct[i * n + j] * col(n + j) / w;
                }
                out(n + i, acc);
            }
        };
        for c in 0..d {
            jac(&|r| z[l.phi(r, c)], &mut |r, v| dz[l.phi(r, c)] = v);
        }
        // s' = J s + df/dW, df/dW = (0, (a_v w + a_W) / W^2 - 2 a / W^3).
        jac(&|r| z[l.sens(r)], &mut |r, v| dz[l.sens(r)] = v);
        for i in 0..n {
            let mut av_w = 0.0;
            for j in 0..n {
                av_w -= wk.ct[i * n + j] * z[n + j];
            }
            dz[l.sens(n + i)] += (av_w + wk.ft[i]) / w2 - 2.0 * wk.a[i] / (w2 * w);
        }
    }

    fn solout(&mut self, theta: f64, z: &OVector<f64, D>, _dz: &OVector<f64, D>) -> bool {
        let outside = self.bounds.iter().any(|b| {
            let s: f64 = b.signal.q.iter().map(|(j, c)| c * z[*j]).sum();
            !(s > b.lower && s < b.upper)
        });
        if outside {
            self.out_of_domain.set(Some(theta));
        }
        outside
    }
}

/// The periodicity residual r = z(2 pi) - x - (shift, 0, ...) of a shot whose end vector `e`
/// carries the variational matrix and the Omega-sensitivity after the state, and (if asked) its
/// Jacobian in x and Omega.
pub(crate) fn periodicity(
    e: &Full,
    x: &[f64],
    shift: f64,
    r: &mut [f64],
    jacobian: Option<(&mut Mat<f64>, &mut [f64])>,
) {
    let d = x.len();
    let l = Layout { n: d / 2 };
    for i in 0..d {
        r[i] = e[i] - x[i];
    }
    r[0] -= shift;
    if let Some((jx, jp)) = jacobian {
        for row in 0..d {
            for c in 0..d {
                jx[(row, c)] = e[l.phi(row, c)] - if row == c { 1.0 } else { 0.0 };
            }
            jp[row] = e[l.sens(row)];
        }
    }
}

/// A flow's end vector (None with dense output), output phases and vectors.
pub(crate) type FlowRun = (Option<Full>, Vec<f64>, Vec<Full>);

/// Integrates a phase-form flow with its variational and Omega-sensitivity parts from
/// (x, identity, 0) over [0, end_phase] by Dopri5; `check` runs right after the integration
/// (a domain flag). Returns the end vector (None with dense output, whose last point may be
/// off) and the outputs.
pub(crate) fn run_flow<F: System<f64, Full> + System<f64, OneDof>>(
    flow: F,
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
            failure: IntegrationFailure::NonFiniteStart,
        });
    }
    let l = Layout { n: x.len() / 2 };
    let mut z0 = Full::zeros(l.len());
    for (i, v) in x.iter().enumerate() {
        z0[i] = *v;
        z0[l.phi(i, i)] = 1.0;
    }
    let (ts, zs, res) = if l.n == 1 {
        let z0 = OneDof::from_column_slice(z0.as_slice());
        let (ts, zs, res) = dopri5(flow, z0, opts, dense, end_phase);
        let zs = zs
            .iter()
            .map(|z| Full::from_column_slice(z.as_slice()))
            .collect();
        (ts, zs, res)
    } else {
        dopri5(flow, z0, opts, dense, end_phase)
    };
    check()?;
    res.map_err(|e| ShootingError::Integration {
        omega,
        failure: e.into(),
    })?;
    if dense.is_some() {
        return Ok((None, ts, zs));
    }
    let short = || ShootingError::Integration {
        omega,
        failure: IntegrationFailure::ShortOfEnd {
            reached: reached(&ts, &zs),
            end: end_phase,
        },
    };
    let end = zs.last().cloned().ok_or_else(short)?;
    if (ts.last().copied().unwrap_or(0.0) - end_phase).abs() > 1e-9
        || end.iter().any(|v| !v.is_finite())
    {
        return Err(short());
    }
    Ok((Some(end), ts, zs))
}

/// The [`Full`] vector of one degree of freedom (length 8) as a fixed-size vector: Dopri5's
/// stage arithmetic on a dynamic vector allocates at every operation.
pub(crate) type OneDof = OVector<f64, Const<8>>;

/// The last phase of an integration's output with a finite state (0 if none).
fn reached(ts: &[f64], zs: &[Full]) -> f64 {
    ts.iter()
        .zip(zs)
        .rev()
        .find(|(_, z)| z.iter().all(|v| v.is_finite()))
        .map_or(0.0, |(t, _)| *t)
}

/// One Dopri5 run of `flow` from z0 over [0, end_phase] with the shooting's tolerances and
/// step controls; its output phases, vectors and outcome.
#[allow(clippy::type_complexity)]
fn dopri5<F: System<f64, OVector<f64, D>>, D: Dim>(
    flow: F,
    z0: OVector<f64, D>,
    opts: &ShootingOptions,
    dense: Option<usize>,
    end_phase: f64,
) -> (
    Vec<f64>,
    Vec<OVector<f64, D>>,
    Result<ode_solvers::dop_shared::Stats, ode_solvers::dop_shared::IntegrationError>,
)
where
    DefaultAllocator: Allocator<D>,
    OVector<f64, D>: std::ops::Mul<f64, Output = OVector<f64, D>>,
{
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
    (solver.x_out().clone(), solver.y_out().clone(), res)
}

/// Integrates state, variational matrix and Omega-sensitivity from phase 0 to `end_phase`.
fn integrate_to<S: ForcedSystem + ?Sized>(
    model: &S,
    x: &[f64],
    omega: f64,
    opts: &ShootingOptions,
    dense: Option<usize>,
    end_phase: f64,
) -> Result<FlowRun, ShootingError> {
    let flag = Cell::new(None);
    let flow = Flow::new(model, omega, &flag);
    run_flow(flow, x, omega, opts, dense, end_phase, || {
        match flag.get() {
            Some(theta) => Err(ShootingError::BeyondDeadPoint { omega, theta }),
            None => Ok(()),
        }
    })
}

/// The monodromy (the variational matrix at the end) and its multipliers.
fn end_multipliers(e: &Full, d: usize) -> Vec<(f64, f64)> {
    let l = Layout { n: d / 2 };
    let mono = Mat::from_fn(d, d, |i, j| e[l.phi(i, j)]);
    multipliers(&mono)
        .unwrap_or_default()
        .iter()
        .map(|z| (z.re, z.im))
        .collect()
}

/// The statistic of an output from its samples over the period (parabola-refined peak, or the
/// first harmonic by a discrete Fourier sum).
fn sampled_output(spec: &OutputSpec, values: &[f64], phases: &[f64]) -> f64 {
    let v = match spec.statistic {
        Statistic::PeakAbs => {
            let abs: Vec<f64> = values.iter().map(|x| x.abs()).collect();
            periodic_max(&abs)
        }
        Statistic::FirstHarmonic => {
            let (re, im) = values
                .iter()
                .zip(phases)
                .fold((0.0, 0.0), |(re, im), (f, t)| {
                    (re + f * t.cos(), im + f * t.sin())
                });
            2.0 * re.hypot(im) / values.len() as f64
        }
    };
    v * spec.scale.abs()
}

/// Single shooting as a continuation problem in Omega; each point is a [`ResponsePoint`].
pub struct ShootingProblem<'m, S: ForcedSystem + ?Sized> {
    model: &'m S,
    margins: Vec<f64>,
    outputs: Vec<OutputSpec>,
    limits: Vec<LimitSpec>,
    opts: ShootingOptions,
}

impl<'m, S: ForcedSystem + ?Sized> ShootingProblem<'m, S> {
    /// A problem; `margin` is the share of each limit's half-width that stops a branch.
    pub fn new(model: &'m S, margin: f64, opts: ShootingOptions) -> Self {
        let limits = model.limits();
        let req = BranchRequest {
            omega_min: 1.0,
            omega_max: 2.0,
            margin,
            max_points: None,
        };
        Self {
            model,
            margins: req.margins(&limits),
            outputs: model.outputs(),
            limits,
            opts,
        }
    }

    /// Monodromy multipliers at a periodic solution (initial state x).
    pub fn multipliers(&self, x: &[f64], omega: f64) -> Result<Vec<(f64, f64)>, ShootingError> {
        let (end, _, _) = integrate_to(self.model, x, omega, &self.opts, None, self.opts.period())?;
        Ok(end
            .map(|e| end_multipliers(&e, x.len()))
            .unwrap_or_default())
    }

    /// Phases and states at the m phases theta_i = P i / m (P the response period) of the
    /// trajectory from x.
    fn samples(
        &self,
        x: &[f64],
        omega: f64,
        m: usize,
    ) -> Result<(Vec<f64>, Vec<Full>), ShootingError> {
        let (_, mut ts, mut zs) = integrate_to(
            self.model,
            x,
            omega,
            &self.opts,
            Some(m),
            self.opts.period(),
        )?;
        if ts.len() < m {
            return Err(ShootingError::Integration {
                omega,
                failure: IntegrationFailure::MissingSamples {
                    got: ts.len(),
                    wanted: m,
                },
            });
        }
        // The Dense output's last point (at the end of the response period) is not used.
        ts.truncate(m);
        zs.truncate(m);
        Ok((ts, zs))
    }

    /// The first degree of freedom at the m phases theta_i = 2 pi i / m of the trajectory.
    pub fn trajectory(&self, x: &[f64], omega: f64, m: usize) -> Result<Vec<f64>, ShootingError> {
        Ok(self.samples(x, omega, m)?.1.iter().map(|z| z[0]).collect())
    }

    /// Outputs of the periodic solution starting at x: extremes, declared outputs, limits,
    /// stability.
    pub fn outputs(&self, x: &[f64], omega: f64) -> Result<ResponsePoint, ShootingError> {
        let n = x.len() / 2;
        // The same sampling density per forcing period for any response period.
        let m = self.opts.samples * self.opts.cycle;
        let (ts, zs) = self.samples(x, omega, m)?;
        let mut work = AccelerationWork::new(n);
        let (mut q, mut v, mut a) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut series = vec![vec![0.0; m]; n];
        let mut values = vec![vec![0.0; m]; self.outputs.len()];
        let mut lim = vec![vec![0.0; m]; self.limits.len()];
        for i in 0..m {
            let (theta, z) = (ts[i], &zs[i]);
            for j in 0..n {
                (q[j], v[j]) = (z[j], omega * z[n + j]);
                series[j][i] = z[j];
            }
            self.model
                .acceleration(&q, &v, theta, omega, &mut work, &mut a);
            for (k, spec) in self.outputs.iter().enumerate() {
                values[k][i] = spec.signal.value(self.model, &q, &v, &a, theta);
            }
            for (k, l) in self.limits.iter().enumerate() {
                lim[k][i] = l.signal.q.iter().map(|(j, c)| c * q[*j]).sum();
            }
        }
        let max = |s: &[f64]| periodic_max(s);
        let min = |s: &[f64]| -periodic_max(&s.iter().map(|x| -x).collect::<Vec<_>>());
        let mu = self.multipliers(x, omega)?;
        Ok(ResponsePoint {
            omega,
            q_max: series.iter().map(|s| max(s)).collect(),
            q_min: series.iter().map(|s| min(s)).collect(),
            outputs: self
                .outputs
                .iter()
                .zip(&values)
                .map(|(spec, vals)| sampled_output(spec, vals, &ts))
                .collect(),
            limits: self
                .limits
                .iter()
                .zip(&lim)
                .map(|(l, s)| (l.upper - max(s), min(s) - l.lower))
                .collect(),
            stable: floquet::stable(&mu),
            multipliers: mu,
            harmonics: None,
            tail_share: None,
            motion: None,
            state: x.to_vec(),
        })
    }
}

impl<S: ForcedSystem + ?Sized> Problem for ShootingProblem<'_, S> {
    fn parameter_name(&self) -> &'static str {
        "Omega"
    }
    type Error = ShootingError;
    type Info = ResponsePoint;

    fn dim(&self) -> usize {
        2 * self.model.dofs()
    }

    fn residual(&mut self, x: &[f64], p: f64, r: &mut [f64]) -> Result<(), ShootingError> {
        let (end, _, _) = integrate_to(self.model, x, p, &self.opts, None, self.opts.period())?;
        let e = end.unwrap_or_else(|| Full::zeros(Layout { n: x.len() / 2 }.len()));
        periodicity(&e, x, 0.0, r, None);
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
        let (end, _, _) = integrate_to(self.model, x, p, &self.opts, None, self.opts.period())?;
        let e = end.unwrap_or_else(|| Full::zeros(Layout { n: x.len() / 2 }.len()));
        periodicity(&e, x, 0.0, r, Some((jx, jp)));
        Ok(())
    }

    fn monitors(&self) -> &[MonitorSpec] {
        &branch::MONITORS
    }

    fn inspect(
        &mut self,
        x: &[f64],
        p: f64,
        out: &mut [f64],
    ) -> Result<ResponsePoint, ShootingError> {
        let pt = self.outputs(x, p)?;
        branch::fill_monitors(&pt, &self.margins, true, out);
        Ok(pt)
    }
}

/// The free undamped isolator: eq 32 with xi = 0 and F_e = 0 (for backbones).
struct Free<'a>(&'a crate::model::NondimIsolator);

impl crate::model::ForcedOscillator for Free<'_> {
    fn xi(&self) -> f64 {
        0.0
    }
    fn forcing(&self) -> f64 {
        0.0
    }
    fn nonlinear(&self, y: f64, v: f64, a: f64) -> crate::model::Partials {
        crate::model::ForcedOscillator::nonlinear(self.0, y, v, a)
    }
    fn limits(&self) -> Vec<LimitSpec> {
        crate::model::ForcedOscillator::limits(self.0)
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
        let (end, _, _) = integrate_to(
            &self.model,
            &[a, 0.0],
            omega,
            &self.opts,
            None,
            std::f64::consts::PI,
        )?;
        end.ok_or(ShootingError::Integration {
            omega,
            failure: IntegrationFailure::ShortOfEnd {
                reached: 0.0,
                end: std::f64::consts::PI,
            },
        })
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
        let l = Layout { n: 1 };
        r[0] = e[1];
        jx[(0, 0)] = e[l.sens(1)]; // d(dy/dtheta)/dOmega
        jp[0] = e[l.phi(1, 0)]; // d(dy/dtheta)/dy(0)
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

/// The frequency response of a [`ForcedSystem`] by shooting, as the driver calls it.
pub struct ShootingSolver<'m, S: ForcedSystem + ?Sized> {
    model: &'m S,
    opts: ShootingOptions,
}

impl<'m, S: ForcedSystem + ?Sized> ShootingSolver<'m, S> {
    /// The solver for a model with its options (checked here).
    pub fn new(model: &'m S, opts: ShootingOptions) -> Result<Self, ShootingError> {
        opts.validate()?;
        Ok(Self { model, opts })
    }
}

impl<S: ForcedSystem + ?Sized> BranchSolver for ShootingSolver<'_, S> {
    type Error = ShootingError;

    fn method(&self) -> String {
        "shooting".into()
    }

    fn names(&self) -> Names {
        Names {
            dofs: self.model.dof_names(),
            outputs: self.model.outputs().into_iter().map(|o| o.name).collect(),
            limits: self.model.limits().into_iter().map(|l| l.name).collect(),
        }
    }

    fn branch(
        &self,
        start: &Start,
        direction: f64,
        req: &BranchRequest,
    ) -> Result<ResponseBranch, ShootingError> {
        req.validate()?;
        let n = self.model.dofs();
        let mut problem = ShootingProblem::new(self.model, req.margin, self.opts.clone());
        let copts = req.continuation_options(&self.opts.continuation);
        // x = (q(0), dq/dtheta(0)) of the first guess q = a cos(theta) + b sin(theta).
        let mut x0 = vec![0.0; 2 * n];
        match start {
            Start::Linear { omega } => {
                for (j, (a, b)) in crate::model::system::linear_response(self.model, *omega)
                    .into_iter()
                    .enumerate()
                {
                    (x0[j], x0[n + j]) = (a, b);
                }
            }
            Start::Guess {
                amplitude, sine, ..
            } => (x0[0], x0[n]) = (*amplitude, *sine),
            Start::State { state, .. } | Start::Switch { state, .. } => {
                if state.len() < 2 * n {
                    return Err(ShootingError::Switch {
                        omega: start.omega(),
                        reason: SwitchFailure::StateSize {
                            len: state.len(),
                            expected: 2 * n,
                        },
                    });
                }
                x0.copy_from_slice(&state[..2 * n])
            }
        }
        let b = branch::trace_start(&mut problem, start, &x0, direction, &copts)?;
        let mut out = branch::convert(&b, None);
        // A response of P forcing periods: its multipliers are per P periods.
        out.cycle = self.opts.cycle;
        for e in &mut out.events {
            e.frequency_ratio = e.frequency_ratio.map(|r| r / self.opts.cycle as f64);
        }
        Ok(out)
    }
}
