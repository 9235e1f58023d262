//! Frequency sweeps by time integration, as the paper computed Fig. 15 and as a practitioner
//! without continuation would: step Omega up or down, integrate to a steady state at each
//! frequency, record the response, and report every jump.
//!
//! Steady state: the state is sampled once per forcing period (a Poincare section at phase 0);
//! after `min_periods`, the response is steady when the samples repeat with some cycle of k
//! periods (k = 1, or up to 4 for a subharmonic response): each of the last 3k equal to the one k
//! before to `steady_tol` (relative to the state's size). A frequency that does not settle within
//! `max_periods` is kept and flagged `period = 0` (a longer cycle, chaos, a quasi-periodic
//! motion or a slow transient).
//!
//! Integration is in the phase theta = Omega tau (period 2 pi), so carrying the state over from
//! one frequency to the next keeps the forcing phase continuous. The state is (q, dq/dtheta) of
//! the model's N coordinates.
//!
//! ```
//! use crank_inerter::model::Duffing;
//! use crank_inerter::sweep::{sweep, Direction, SweepOptions};
//!
//! // A hardening Duffing oscillator swept up through its fold: the response jumps down.
//! let duffing = Duffing { xi: 0.1, alpha: 1.0, forcing: 0.3 };
//! let opts = SweepOptions { omega_min: 1.0, omega_max: 2.0, omega_step: 0.02,
//!                           direction: Direction::Up, ..SweepOptions::default() };
//! let result = sweep(&duffing, &opts).unwrap();
//! assert_eq!(result.jumps.len(), 1);
//! assert!(result.jumps[0].tr_to < result.jumps[0].tr_from);
//! ```

use std::f64::consts::TAU;

use nalgebra::{allocator::Allocator, Const, DefaultAllocator, Dim, OVector};
use ode_solvers::{DVector, Dopri5, OutputType, System};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::model::{AccelerationWork, CrankAngleIsolator, ForcedSystem, LimitSpec, OutputSpec};
use crate::numeric::IntegrationFailure;
use crate::response::CrankMotion;

/// What a sweep observes of the motion at one instant: the first coordinate's displacement (the
/// slider's for the crank angle) and the first declared output's signal, scaled (TR for the
/// isolators).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Displacement.
    pub y: f64,
    /// The output's value (its peak over a period is the sweep's `tr`).
    pub value: f64,
}

/// What a sweep needs from a model: its equation of motion in its own coordinates q (the
/// displacements, or the crank angle phi), and what is observed of the motion.
pub trait SweepModel: Sync {
    /// Number of coordinates N.
    fn dofs(&self) -> usize;
    /// Scratch space for [`SweepModel::accel`].
    fn work(&self) -> AccelerationWork {
        AccelerationWork::new(self.dofs())
    }
    /// q'' at (q, q'), phase theta and frequency omega into `a`; false if it cannot be solved.
    fn accel(
        &self,
        q: &[f64],
        v: &[f64],
        theta: f64,
        omega: f64,
        work: &mut AccelerationWork,
        a: &mut [f64],
    ) -> bool;
    /// What is observed at (q, q', q'').
    fn observe(&self, q: &[f64], v: &[f64], a: &[f64], theta: f64, omega: f64) -> Observation;
    /// True if q lies inside every limit kept `margin` (a share of each half-width) from its
    /// ends.
    fn inside(&self, q: &[f64], margin: f64) -> bool;
    /// The size beyond which a state has blown up (infinite if unbounded).
    fn blow_up(&self) -> f64 {
        f64::INFINITY
    }
    /// The state (q, dq/dtheta) at rest.
    fn rest(&self) -> Vec<f64> {
        vec![0.0; 2 * self.dofs()]
    }
    /// True if q is an angle: states a whole turn apart are the same, and the crank's motion is
    /// classified.
    fn angular(&self) -> bool {
        false
    }
    /// The fastest rate (rad per unit of tau) of the linearised motion near rest, which bounds
    /// the fixed RK4 step for stability (default 1, the natural frequency of eq 32's spring).
    fn natural_rate(&self) -> f64 {
        1.0
    }
}

/// The limits and first output of a system, read once.
fn limit_inside(limits: &[LimitSpec], q: &[f64], margin: f64) -> bool {
    limits.iter().all(|l| {
        let (lo, hi) = l.usable(margin);
        let s: f64 = l.signal.q.iter().map(|(j, c)| c * q[*j]).sum();
        s > lo && s < hi
    })
}

impl<S: ForcedSystem> SweepModel for S {
    fn dofs(&self) -> usize {
        ForcedSystem::dofs(self)
    }
    fn accel(
        &self,
        q: &[f64],
        v: &[f64],
        theta: f64,
        omega: f64,
        work: &mut AccelerationWork,
        a: &mut [f64],
    ) -> bool {
        self.acceleration(q, v, theta, omega, work, a)
    }
    fn observe(&self, q: &[f64], v: &[f64], a: &[f64], theta: f64, _omega: f64) -> Observation {
        let first: Option<OutputSpec> = self.outputs().into_iter().next();
        let value = match &first {
            Some(o) => o.signal.value(self, q, v, a, theta) * o.scale.abs(),
            None => q[0],
        };
        Observation { y: q[0], value }
    }
    fn inside(&self, q: &[f64], margin: f64) -> bool {
        limit_inside(&self.limits(), q, margin)
    }
    fn blow_up(&self) -> f64 {
        self.limits()
            .iter()
            .map(|l| 10.0 * (l.upper - l.lower).abs())
            .fold(f64::INFINITY, f64::min)
    }
    fn natural_rate(&self) -> f64 {
        // The fastest rate |lambda| of m lambda^2 + c lambda + k = 0 on each diagonal entry of
        // the linearisation at rest (sqrt(k / m) unless overdamped), and at least the spring's 1.
        let n = ForcedSystem::dofs(self);
        let lin = self.linear();
        let mut t = crate::model::NonlinearTerms::new(n);
        let zero = vec![0.0; n];
        self.nonlinear(&zero, &zero, &zero, &mut t);
        (0..n)
            .map(|i| {
                let e = i * n + i;
                let m = (lin.mass[e] + t.da[e]).abs();
                let c = (lin.damping[e] + t.dv[e]).abs();
                let k = (lin.stiffness[e] + t.dq[e]).abs();
                let d = c * c - 4.0 * m * k;
                if d > 0.0 {
                    (c + d.sqrt()) / (2.0 * m)
                } else {
                    (k / m).sqrt()
                }
            })
            .filter(|r| r.is_finite())
            .fold(1.0, f64::max)
    }
}

/// The crank angle goes over the dead points: no limits.
impl SweepModel for CrankAngleIsolator {
    fn dofs(&self) -> usize {
        1
    }
    fn accel(
        &self,
        q: &[f64],
        v: &[f64],
        theta: f64,
        _omega: f64,
        _work: &mut AccelerationWork,
        a: &mut [f64],
    ) -> bool {
        a[0] = self.acceleration(q[0], v[0], theta);
        a[0].is_finite()
    }
    fn observe(&self, q: &[f64], v: &[f64], a: &[f64], theta: f64, _omega: f64) -> Observation {
        let (y, _, ya) = self.slider(q[0], v[0], a[0]);
        Observation {
            y,
            value: (self.f_e * theta.cos() - ya) / self.f_e,
        }
    }
    fn inside(&self, _q: &[f64], _margin: f64) -> bool {
        true
    }
    fn rest(&self) -> Vec<f64> {
        vec![self.rest_angle(), 0.0]
    }
    fn angular(&self) -> bool {
        true
    }
    fn natural_rate(&self) -> f64 {
        // The crank angle's mass Y_phi^2 + mu_in is smallest at the dead points; its damping
        // 2 xi Y_phi^2 over that mass is at most 2 xi.
        (1.0 / self.mu_in).sqrt().max(2.0 * self.xi).max(1.0)
    }
}

/// The RK4 steps per forcing period that keep the step h within 0.5 / rate at frequency omega
/// (RK4 is unstable for h rate above about 2.8; 0.5 keeps it accurate as well).
pub fn rk4_steps_needed<O: SweepModel>(model: &O, omega: f64) -> usize {
    (TAU * model.natural_rate() / (0.5 * omega)).ceil() as usize
}

/// RK4 steps per period chosen when none are given: the paper's 200, or more where the step
/// would not be stable.
pub const DEFAULT_RK4_STEPS: usize = 200;

/// The angle a - b wrapped into [-pi, pi).
fn wrapped(d: f64) -> f64 {
    (d + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI
}

/// Errors that stop a sweep before it starts.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SweepError {
    /// An option is out of range.
    #[error("sweep option `{field}` = {} is outside the allowed range {allowed}", crate::numeric::Num(*.value))]
    InvalidOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
    /// The rest position (where a sweep starts) lies within the dead-point margin.
    #[error("the rest position lies within the dead-point margin: move x_b0 away from the dead points or lower dead_point_margin")]
    RestInsideMargin,
    /// The fixed RK4 step given is not stable at the lowest frequency of the sweep.
    #[error("sweep option `steps_per_period` = {steps} is outside the allowed range: RK4 needs at least {needed} steps per period at Omega = {} to be stable (omit it to choose automatically)", crate::numeric::Num(*.omega))]
    TooFewSteps {
        /// Steps given.
        steps: usize,
        /// Steps needed.
        needed: usize,
        /// The lowest frequency of the sweep.
        omega: f64,
    },
    /// The model is too stiff (or the frequency too low) for fixed-step RK4 at any count we
    /// would take.
    #[error("RK4 would need {needed} steps per period at Omega = {} (at most {max}): the model's fastest rate is {} times the forcing frequency; use the adaptive integrator or raise omega_min", crate::numeric::Num(*.omega), crate::numeric::Num(*.rate / *.omega))]
    TooStiff {
        /// Steps needed at the lowest frequency.
        needed: f64,
        /// Most steps per period taken.
        max: usize,
        /// The lowest frequency of the sweep.
        omega: f64,
        /// The model's fastest rate.
        rate: f64,
    },
}

/// Which way the frequency is stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// From omega_min to omega_max.
    Up,
    /// From omega_max to omega_min.
    Down,
}

/// Where each frequency starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// From the state reached at the previous frequency (a real sweep).
    Continue,
    /// From the initial state (rest unless `initial_state` is given), as a naive simulation at
    /// each frequency does.
    Rest,
}

/// The time integrator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Classic fixed-step RK4 (the paper's).
    Rk4 {
        /// Steps per forcing period; None chooses the paper's 200, or more at each frequency
        /// where 200 would not be stable ([`rk4_steps_needed`]).
        steps_per_period: Option<usize>,
    },
    /// Adaptive Dopri5 with this relative tolerance (absolute tolerance rtol / 10).
    Adaptive {
        /// Relative tolerance.
        rtol: f64,
    },
}

/// Options of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepOptions {
    /// Lower end of the range.
    pub omega_min: f64,
    /// Upper end of the range.
    pub omega_max: f64,
    /// Frequency step (default 0.001: a jump is placed to within 0.001).
    pub omega_step: f64,
    /// Sweep direction.
    pub direction: Direction,
    /// Start of each frequency.
    pub start: Start,
    /// Integrator (default RK4, 200 steps per period).
    pub integrator: Integrator,
    /// Periods always integrated at each frequency before testing for steadiness (default 10).
    pub min_periods: usize,
    /// Most periods at one frequency (default 3000).
    pub max_periods: usize,
    /// Steadiness tolerance on the once-per-period samples (default 1e-9).
    pub steady_tol: f64,
    /// A relative change of TR above this between neighbouring frequencies is a jump (default 0.2).
    pub jump_threshold: f64,
    /// The sweep stops when |y| comes within this fraction of r of a dead point (default 0.01).
    pub dead_point_margin: f64,
    /// The state (q, dq/dtheta) the first frequency starts from (default: rest). With
    /// `start = rest` every frequency starts from it.
    #[serde(default)]
    pub initial_state: Option<Vec<f64>>,
}

impl Default for SweepOptions {
    fn default() -> Self {
        Self {
            omega_min: 0.1,
            omega_max: 10.0,
            omega_step: 0.001,
            direction: Direction::Up,
            start: Start::Continue,
            integrator: Integrator::Rk4 {
                steps_per_period: None,
            },
            min_periods: 10,
            max_periods: 3000,
            steady_tol: 1e-9,
            jump_threshold: 0.2,
            dead_point_margin: 0.01,
            initial_state: None,
        }
    }
}

impl SweepOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<(), SweepError> {
        let bad = |field, value, allowed| {
            Err(SweepError::InvalidOption {
                field,
                value,
                allowed,
            })
        };
        if !(self.omega_min.is_finite() && self.omega_min > 0.0) {
            return bad("omega_min", self.omega_min, "> 0");
        }
        if !(self.omega_max.is_finite() && self.omega_max > self.omega_min) {
            return bad("omega_max", self.omega_max, "> omega_min");
        }
        let span = self.omega_max - self.omega_min;
        if !(self.omega_step > 0.0 && self.omega_step <= span * (1.0 + 1e-12)) {
            return bad("omega_step", self.omega_step, "(0, omega_max - omega_min]");
        }
        if span / self.omega_step > 1e6 {
            return bad("omega_step", self.omega_step, "at most 1e6 frequencies");
        }
        match self.integrator {
            Integrator::Rk4 {
                steps_per_period: Some(n),
            } if !(8..=1_000_000).contains(&n) => {
                return bad("steps_per_period", n as f64, "[8, 1e6]")
            }
            Integrator::Adaptive { rtol } if !(rtol > 1e-14 && rtol < 1e-2) => {
                return bad("rtol", rtol, "(1e-14, 1e-2)")
            }
            _ => {}
        }
        if self.max_periods > 1_000_000 {
            return bad("max_periods", self.max_periods as f64, "at most 1e6");
        }
        if self.max_periods < self.min_periods.max(3) {
            return bad(
                "max_periods",
                self.max_periods as f64,
                ">= min_periods and >= 3",
            );
        }
        if self.steady_tol.is_nan() || self.steady_tol <= 0.0 {
            return bad("steady_tol", self.steady_tol, "> 0");
        }
        if self.jump_threshold.is_nan() || self.jump_threshold <= 0.0 {
            return bad("jump_threshold", self.jump_threshold, "> 0");
        }
        if !(self.dead_point_margin >= 0.0 && self.dead_point_margin < 1.0) {
            return bad("dead_point_margin", self.dead_point_margin, "[0, 1)");
        }
        if let Some(z) = &self.initial_state {
            if let Some(v) = z.iter().find(|v| !v.is_finite()) {
                return bad("initial_state", *v, "finite numbers");
            }
        }
        Ok(())
    }
}

/// The steady response at one frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// Frequency.
    pub omega: f64,
    /// max |F_T| / F_e over the last period.
    pub tr: f64,
    /// Largest y over the last period.
    pub y_max: f64,
    /// Smallest y over the last period.
    pub y_min: f64,
    /// Periods integrated at this frequency.
    pub periods: usize,
    /// Forcing periods after which the steady response repeats: 1, or 2 to 4 for a subharmonic
    /// response (after a period doubling); 0 if not steady. TR, extremes, motion and turns are
    /// over that whole cycle.
    pub period: usize,
    /// Crank-angle sweeps: how the crank moves over the last period (empty for y).
    pub motion: Option<CrankMotion>,
    /// Crank-angle sweeps: whole crank turns over the recorded cycle (0 for y).
    pub turns: i32,
    /// The first coordinate q (y or phi) at phase 0 at the start of the recorded cycle: with
    /// `dq0`, a start for continuation (shooting takes it as it is, see [`SweepPoint::state`]).
    pub q0: f64,
    /// dq/dtheta there.
    pub dq0: f64,
    /// The whole state (q, dq/dtheta) there for more than one coordinate (empty for one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub full_state: Vec<f64>,
    /// Crank-angle sweeps: times the crank went over a dead point while settling at this
    /// frequency, the last (recorded) period excluded (0 for y, which cannot).
    pub dead_point_crossings: usize,
}

impl SweepPoint {
    /// True if the steadiness test was met within max_periods (some cycle was found).
    pub fn steady(&self) -> bool {
        self.period > 0
    }

    /// The state (q, dq/dtheta) at phase 0 at the start of the recorded cycle.
    pub fn state(&self) -> Vec<f64> {
        if self.full_state.is_empty() {
            vec![self.q0, self.dq0]
        } else {
            self.full_state.clone()
        }
    }
}

/// A jump between neighbouring frequencies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Jump {
    /// Frequency before the jump.
    pub omega_from: f64,
    /// Frequency after it.
    pub omega_to: f64,
    /// TR before.
    pub tr_from: f64,
    /// TR after.
    pub tr_to: f64,
}

/// How a sweep ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum SweepEnd {
    /// It covered the whole range.
    Range,
    /// The motion reached the dead-point margin at this frequency; points before are kept.
    DeadPoint {
        /// Frequency at which it happened.
        omega: f64,
    },
    /// The integration blew up (the state became non-finite or jumped far beyond the stroke in
    /// one step): a numerical failure, not a dead point; points before are kept.
    Diverged {
        /// Frequency at which it happened.
        omega: f64,
        /// RK4 steps per period used there (0 for the adaptive integrator).
        steps_per_period: usize,
    },
    /// The integrator failed.
    Failure {
        /// Frequency at which it happened.
        omega: f64,
        /// What stopped it.
        failure: IntegrationFailure,
    },
}

/// A whole sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepResult {
    /// The steady responses, in sweep order.
    pub points: Vec<SweepPoint>,
    /// Every jump.
    pub jumps: Vec<Jump>,
    /// How it ended.
    pub end: SweepEnd,
}

/// Samples (theta, state) over one period.
type Samples = Vec<(f64, Vec<f64>)>;

/// Why one period could not be integrated.
enum PeriodError {
    DeadPoint,
    Diverged,
    Failure(IntegrationFailure),
}

impl PeriodError {
    /// How a sweep at omega with this integrator ends on the failure.
    fn ended(self, omega: f64, integrator: Integrator) -> SweepEnd {
        match self {
            PeriodError::DeadPoint => SweepEnd::DeadPoint { omega },
            PeriodError::Diverged => SweepEnd::Diverged {
                omega,
                steps_per_period: match integrator {
                    Integrator::Rk4 { steps_per_period } => steps_per_period.unwrap_or(0),
                    Integrator::Adaptive { .. } => 0,
                },
            },
            PeriodError::Failure(failure) => SweepEnd::Failure { omega, failure },
        }
    }
}

impl std::fmt::Display for SweepEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use crate::numeric::Num;
        match self {
            SweepEnd::Range => write!(f, "covered the whole range"),
            SweepEnd::DeadPoint { omega } => {
                write!(f, "the motion reached the dead-point margin at Omega = {}", Num(*omega))
            }
            SweepEnd::Diverged {
                omega,
                steps_per_period,
            } => write!(
                f,
                "the integration blew up at Omega = {} ({}): a numerical failure; try more steps per period or the adaptive integrator",
                Num(*omega),
                if *steps_per_period > 0 {
                    format!("RK4 with {steps_per_period} steps per period")
                } else {
                    "adaptive integrator".to_owned()
                }
            ),
            SweepEnd::Failure { omega, failure } => {
                write!(f, "the integrator failed at Omega = {}: {failure}", Num(*omega))
            }
        }
    }
}

/// The phase-form right-hand side z' = (w, a / Omega^2) of z = (q, w = dq/dtheta), with its
/// scratch space.
struct Rhs<'a, O: SweepModel> {
    model: &'a O,
    omega: f64,
    n: usize,
    work: AccelerationWork,
    v: Vec<f64>,
    a: Vec<f64>,
}

impl<'a, O: SweepModel> Rhs<'a, O> {
    fn new(model: &'a O, omega: f64) -> Self {
        let n = model.dofs();
        Self {
            model,
            omega,
            n,
            work: model.work(),
            v: vec![0.0; n],
            a: vec![0.0; n],
        }
    }

    fn eval(&mut self, theta: f64, z: &[f64], dz: &mut [f64]) {
        let (n, w) = (self.n, self.omega);
        for i in 0..n {
            self.v[i] = w * z[n + i];
        }
        let ok = self
            .model
            .accel(&z[..n], &self.v, theta, w, &mut self.work, &mut self.a);
        for i in 0..n {
            dz[i] = z[n + i];
            dz[n + i] = if ok { self.a[i] / (w * w) } else { f64::NAN };
        }
    }
}

struct PhaseFlow<'a, O: SweepModel> {
    rhs: std::cell::RefCell<Rhs<'a, O>>,
}

impl<O: SweepModel, D: Dim> System<f64, OVector<f64, D>> for PhaseFlow<'_, O>
where
    DefaultAllocator: Allocator<D>,
{
    fn system(&self, theta: f64, z: &OVector<f64, D>, dz: &mut OVector<f64, D>) {
        self.rhs
            .borrow_mut()
            .eval(theta, z.as_slice(), dz.as_mut_slice());
    }
}

/// What one period's integration observes of the state: blow-up, the limits, and (for an
/// angle) crossings of the dead points at whole multiples of pi.
struct Watch<'a, O: SweepModel> {
    model: &'a O,
    margin: f64,
    span: f64,
}

impl<O: SweepModel> Watch<'_, O> {
    fn check(&self, z: &[f64]) -> Result<(), PeriodError> {
        if z.iter().any(|v| !v.is_finite()) || z[..z.len() / 2].iter().any(|q| q.abs() > self.span)
        {
            return Err(PeriodError::Diverged);
        }
        if !self.model.inside(&z[..z.len() / 2], self.margin) {
            return Err(PeriodError::DeadPoint);
        }
        Ok(())
    }

    fn side(q: f64) -> f64 {
        (q / std::f64::consts::PI).floor()
    }
}

/// Integrates one period from z; returns the end state, the samples (theta, z) if asked, and
/// the crossings of the first coordinate over multiples of pi.
fn period<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &[f64],
    integ: Integrator,
    margin: f64,
    samples: Option<usize>,
) -> Result<(Vec<f64>, Samples, usize), PeriodError> {
    let watch = Watch {
        model,
        margin,
        span: model.blow_up(),
    };
    match integ {
        Integrator::Rk4 { steps_per_period } => {
            let n = steps_per_period.unwrap_or_else(|| rk4_steps(model, omega, None));
            rk4_period(model, omega, z, n, &watch, samples.is_some())
        }
        Integrator::Adaptive { rtol } => adaptive_period(model, omega, z, rtol, &watch, samples),
    }
}

/// One period of classic RK4 with n steps.
fn rk4_period<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &[f64],
    n: usize,
    watch: &Watch<'_, O>,
    sample: bool,
) -> Result<(Vec<f64>, Samples, usize), PeriodError> {
    let h = TAU / n as f64;
    let d = z.len();
    let mut rhs = Rhs::new(model, omega);
    let mut z = z.to_vec();
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (
        vec![0.0; d],
        vec![0.0; d],
        vec![0.0; d],
        vec![0.0; d],
        vec![0.0; d],
    );
    let mut out = Vec::new();
    let mut crossings = 0;
    let mut last_side = Watch::<O>::side(z[0]);
    for i in 0..n {
        let t = i as f64 * h;
        if sample {
            out.push((t, z.clone()));
        }
        rhs.eval(t, &z, &mut k1);
        for j in 0..d {
            tmp[j] = z[j] + 0.5 * h * k1[j];
        }
        rhs.eval(t + 0.5 * h, &tmp, &mut k2);
        for j in 0..d {
            tmp[j] = z[j] + 0.5 * h * k2[j];
        }
        rhs.eval(t + 0.5 * h, &tmp, &mut k3);
        for j in 0..d {
            tmp[j] = z[j] + h * k3[j];
        }
        rhs.eval(t + h, &tmp, &mut k4);
        for j in 0..d {
            z[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
        watch.check(&z)?;
        let now = Watch::<O>::side(z[0]);
        crossings += usize::from(now != last_side);
        last_side = now;
    }
    Ok((z, out, crossings))
}

/// One period of adaptive Dopri5 (rtol, atol = rtol / 10). A single degree of freedom's
/// state is a fixed-size vector: Dopri5's stage arithmetic on a dynamic one allocates at every
/// operation, most of a one-DOF sweep's time.
fn adaptive_period<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &[f64],
    rtol: f64,
    watch: &Watch<'_, O>,
    samples: Option<usize>,
) -> Result<(Vec<f64>, Samples, usize), PeriodError> {
    match z.len() {
        2 => {
            let z0 = OVector::<f64, Const<2>>::from_column_slice(z);
            adaptive_period_in(model, omega, z0, rtol, watch, samples)
        }
        _ => {
            let z0 = DVector::from_column_slice(z);
            adaptive_period_in(model, omega, z0, rtol, watch, samples)
        }
    }
}

/// [`adaptive_period`] from the state z0 of dimension D.
fn adaptive_period_in<O: SweepModel, D: Dim>(
    model: &O,
    omega: f64,
    z0: OVector<f64, D>,
    rtol: f64,
    watch: &Watch<'_, O>,
    samples: Option<usize>,
) -> Result<(Vec<f64>, Samples, usize), PeriodError>
where
    DefaultAllocator: Allocator<D>,
    OVector<f64, D>: std::ops::Mul<f64, Output = OVector<f64, D>>,
{
    let flow = || PhaseFlow {
        rhs: std::cell::RefCell::new(Rhs::new(model, omega)),
    };
    let mut s = Dopri5::new(flow(), 0.0, TAU, TAU, z0.clone(), rtol, rtol * 0.1);
    s.set_output(OutputType::Sparse);
    s.integrate().map_err(|e| PeriodError::Failure(e.into()))?;
    let zs = s.y_out();
    for v in zs {
        watch.check(v.as_slice())?;
    }
    let crossings = zs
        .windows(2)
        .filter(|w| Watch::<O>::side(w[0][0]) != Watch::<O>::side(w[1][0]))
        .count();
    let end = zs
        .last()
        .map(|v| v.as_slice().to_vec())
        .ok_or(PeriodError::Failure(IntegrationFailure::ShortOfEnd {
            reached: 0.0,
            end: TAU,
        }))?;
    let mut out = Vec::new();
    if let Some(m) = samples {
        // Uniform samples for the outputs: a second, dense pass (its interior points are
        // reliable; the end state comes from the Sparse pass above).
        let mut d = Dopri5::new(flow(), 0.0, TAU, TAU / m as f64, z0, rtol, rtol * 0.1);
        d.integrate().map_err(|e| PeriodError::Failure(e.into()))?;
        out = d
            .x_out()
            .iter()
            .zip(d.y_out())
            .take(m)
            .map(|(t, v)| (*t, v.as_slice().to_vec()))
            .collect();
    }
    Ok((end, out, crossings))
}

/// Integrates until the Poincare samples repeat (or max_periods), or until the state has reached
/// one of the `known` motions; z ends as the last state (wrapped for an angle).
fn settle_cycle<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &mut Vec<f64>,
    integrator: Integrator,
    opts: &SweepOptions,
    known: Known<'_>,
) -> Result<Cycle, PeriodError> {
    let angular = model.angular();
    let mut history: Vec<Vec<f64>> = vec![z.clone()];
    let (mut cycle, mut periods, mut crossings) = (0, 0, 0);
    let mut near = None;
    while periods < opts.max_periods {
        let (mut next, _, c) = period(model, omega, z, integrator, opts.dead_point_margin, None)?;
        if angular {
            // An angle is kept in [-pi, pi): a whole turn is the same state.
            next[0] = wrapped(next[0]);
            crossings += c;
        }
        *z = next;
        periods += 1;
        // Within the tolerance of a known motion twice running, at the next state of its cycle
        // and nearer: it has reached it.
        let now = known.nearest(z, angular);
        if let (Some(a), Some(b)) = (near, now) {
            if known.follows(a, b) {
                return Ok(Cycle::Reached {
                    motion: b.motion,
                    periods,
                });
            }
        }
        near = now;
        history.push(z.clone());
        if periods >= opts.min_periods {
            cycle = repeats(&history, angular, opts.steady_tol);
            if cycle > 0 {
                break;
            }
        }
    }
    Ok(Cycle::Steady {
        periods,
        cycle,
        crossings,
    })
}

/// How settling ended, before the cycle is recorded.
enum Cycle {
    /// Steady with `cycle` periods (0: not within the periods allowed).
    Steady {
        periods: usize,
        cycle: usize,
        crossings: usize,
    },
    /// Reached a known motion.
    Reached { motion: usize, periods: usize },
}

/// Steady motions already known at the frequency (each the states at phase 0 along its cycle),
/// and how near a settling state must come to one of them to have reached it (twice running,
/// at consecutive states of the cycle, the second time nearer).
#[derive(Clone, Copy)]
struct Known<'a> {
    cycles: &'a [Vec<Vec<f64>>],
    tol: f64,
}

impl Known<'_> {
    const NONE: Known<'static> = Known {
        cycles: &[],
        tol: 0.0,
    };

    /// The first known motion one of whose states is within the tolerance of z, that state and
    /// its distance.
    fn nearest(&self, z: &[f64], angular: bool) -> Option<Near> {
        self.cycles.iter().enumerate().find_map(|(motion, c)| {
            c.iter().enumerate().find_map(|(state, s)| {
                let d = distance(z, s, angular);
                (s.len() == z.len() && d < self.tol).then_some(Near {
                    motion,
                    state,
                    distance: d,
                })
            })
        })
    }

    /// True if b, one period after a, is near the same motion at the next state of its cycle,
    /// and nearer than a was.
    fn follows(&self, a: Near, b: Near) -> bool {
        let k = self.cycles[a.motion].len();
        a.motion == b.motion && b.state == (a.state + 1) % k && b.distance < a.distance
    }
}

/// A state near one of a known motion's states.
#[derive(Clone, Copy)]
struct Near {
    motion: usize,
    state: usize,
    distance: f64,
}

/// How settling from a state ended ([`settle_or_reach`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Settled {
    /// Steady on its own (or not within the periods allowed: `period == 0`), with the states at
    /// phase 0 along its recorded cycle.
    Steady {
        /// The steady response.
        point: SweepPoint,
        /// The state at the start of each period of the cycle.
        cycle: Vec<Vec<f64>>,
    },
    /// Came within the tolerance of a known motion in two consecutive periods, at consecutive
    /// states of its cycle, the second time nearer.
    Reached {
        /// Its index among the known motions.
        motion: usize,
        /// Periods integrated.
        periods: usize,
    },
}

/// The steady response at one frequency from the state z (the state at phase 0 is updated to
/// the start of the recorded cycle), or how the integration ended.
fn settle_at<O: SweepModel>(
    model: &O,
    omega: f64,
    state: &mut Vec<f64>,
    opts: &SweepOptions,
) -> Result<SweepPoint, SweepEnd> {
    match settle_towards(model, omega, state, opts, Known::NONE)? {
        Settled::Steady { point, .. } => Ok(point),
        Settled::Reached { .. } => unreachable!("no motion is known"),
    }
}

/// Settles from `state` (updated to the start of the recorded cycle) unless it first reaches
/// one of the `known` motions; a steady cycle is then recorded and observed.
fn settle_towards<O: SweepModel>(
    model: &O,
    omega: f64,
    state: &mut Vec<f64>,
    opts: &SweepOptions,
    known: Known<'_>,
) -> Result<Settled, SweepEnd> {
    let (samples, integrator) = match opts.integrator {
        Integrator::Rk4 { steps_per_period } => {
            let n = rk4_steps(model, omega, steps_per_period);
            (
                n,
                Integrator::Rk4 {
                    steps_per_period: Some(n),
                },
            )
        }
        Integrator::Adaptive { .. } => (1024, opts.integrator),
    };
    let ended = |e: PeriodError| e.ended(omega, integrator);
    let mut z = state.clone();
    let (periods, cycle, crossings) =
        match settle_cycle(model, omega, &mut z, integrator, opts, known).map_err(ended)? {
            Cycle::Reached { motion, periods } => return Ok(Settled::Reached { motion, periods }),
            Cycle::Steady {
                periods,
                cycle,
                crossings,
            } => (periods, cycle, crossings),
        };
    // The recorded cycle: one period, or the whole cycle of a subharmonic response.
    let record = cycle.max(1);
    let mut trace = Vec::with_capacity(record * samples);
    let mut starts = Vec::with_capacity(record);
    let mut turns = 0;
    let mut zc = z.clone();
    for _ in 0..record {
        let (next, t, _) = period(
            model,
            omega,
            &zc,
            integrator,
            opts.dead_point_margin,
            Some(samples),
        )
        .map_err(ended)?;
        turns += ((next[0] - zc[0]) / TAU).round() as i32;
        trace.extend(t);
        let mut start = std::mem::replace(&mut zc, next);
        if model.angular() {
            start[0] = wrapped(start[0]);
        }
        starts.push(start);
    }
    let point = observe_cycle(model, omega, &trace, &z, (periods, cycle, crossings, turns));
    *state = z;
    Ok(Settled::Steady {
        point,
        cycle: starts,
    })
}

/// The sweep point of a recorded cycle `trace` that starts at the state z.
fn observe_cycle<O: SweepModel>(
    model: &O,
    omega: f64,
    trace: &Samples,
    z: &[f64],
    (periods, cycle, crossings, turns): (usize, usize, usize, i32),
) -> SweepPoint {
    let n = model.dofs();
    let mut work = model.work();
    let (mut v, mut a) = (vec![0.0; n], vec![0.0; n]);
    let mut tr = 0.0f64;
    let (mut y_max, mut y_min) = (f64::NEG_INFINITY, f64::INFINITY);
    for (theta, s) in trace {
        for i in 0..n {
            v[i] = omega * s[n + i];
        }
        model.accel(&s[..n], &v, *theta, omega, &mut work, &mut a);
        let o = model.observe(&s[..n], &v, &a, *theta, omega);
        tr = tr.max(o.value.abs());
        y_max = y_max.max(o.y);
        y_min = y_min.min(o.y);
    }
    let angular = model.angular();
    let (motion, turns) = if angular {
        let phis: Vec<f64> = trace.iter().map(|(_, s)| s[0]).collect();
        (Some(CrankAngleIsolator::motion(&phis, turns)), turns)
    } else {
        (None, 0)
    };
    SweepPoint {
        omega,
        tr,
        y_max,
        y_min,
        periods,
        period: cycle,
        motion,
        turns,
        dead_point_crossings: crossings,
        q0: z[0],
        dq0: z[n],
        full_state: if n > 1 { z.to_vec() } else { Vec::new() },
    }
}

/// The RK4 steps per period at omega: the given count, or the default raised where it would not
/// be stable.
fn rk4_steps<O: SweepModel>(model: &O, omega: f64, given: Option<usize>) -> usize {
    given.unwrap_or_else(|| DEFAULT_RK4_STEPS.max(rk4_steps_needed(model, omega)))
}

/// Most RK4 steps per forcing period a sweep takes.
pub const MAX_RK4_STEPS: usize = 1 << 20;

/// RK4 must be stable at the lowest frequency with at most [`MAX_RK4_STEPS`]; a given step
/// count must be enough.
fn check_steps<O: SweepModel>(model: &O, opts: &SweepOptions) -> Result<(), SweepError> {
    let Integrator::Rk4 { steps_per_period } = opts.integrator else {
        return Ok(());
    };
    let rate = model.natural_rate();
    let needed = (TAU * rate / (0.5 * opts.omega_min)).ceil();
    if needed.is_nan() || needed > MAX_RK4_STEPS as f64 {
        return Err(SweepError::TooStiff {
            needed,
            max: MAX_RK4_STEPS,
            omega: opts.omega_min,
            rate,
        });
    }
    if let Some(n) = steps_per_period {
        let needed = rk4_steps_needed(model, opts.omega_min);
        if n < needed {
            return Err(SweepError::TooFewSteps {
                steps: n,
                needed,
                omega: opts.omega_min,
            });
        }
    }
    Ok(())
}

/// The longest subharmonic cycle the steadiness test looks for.
pub const MAX_CYCLE: usize = 4;

/// The distance of two states in the steadiness test's measure: the largest difference
/// (an angle's modulo a whole turn) over the size of a, at least 1.
fn distance(a: &[f64], b: &[f64], angular: bool) -> f64 {
    let scale = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let d = a.iter().zip(b).enumerate().fold(0.0f64, |m, (i, (x, y))| {
        let dq = if angular && i == 0 {
            wrapped(x - y)
        } else {
            x - y
        };
        m.max(dq.abs())
    });
    d / scale
}

/// The shortest cycle k <= [`MAX_CYCLE`] with which the once-per-period samples repeat: the last
/// 3k samples each equal to the one k before (to `tol` relative to the state's size), and, for
/// k > 1, the k samples of the cycle distinct (by more than sqrt(tol)). The second condition
/// keeps a decaying transient whose Poincare multipliers are near a k-th root of unity (it
/// nearly repeats every k periods) from passing for a subharmonic response. 0 if none.
fn repeats(history: &[Vec<f64>], angular: bool, tol: f64) -> usize {
    let n = history.len();
    let dist = |a: &[f64], b: &[f64]| distance(a, b, angular);
    (1..=MAX_CYCLE)
        .find(|&k| {
            n > 4 * k
                && (1..=3 * k).all(|d| dist(&history[n - d], &history[n - d - k]) < tol)
                && (1..=k).all(|i| {
                    (i + 1..=k).all(|j| dist(&history[n - i], &history[n - j]) > tol.sqrt())
                })
        })
        .unwrap_or(0)
}

/// The state the first frequency starts from: the options' initial state or rest, which must lie
/// inside the limits.
fn start_state<O: SweepModel>(model: &O, opts: &SweepOptions) -> Result<Vec<f64>, SweepError> {
    let z = opts.initial_state.clone().unwrap_or_else(|| model.rest());
    let n = model.dofs();
    if z.len() != 2 * n {
        return Err(SweepError::InvalidOption {
            field: "initial_state",
            value: z.len() as f64,
            allowed: "2 N numbers (q and dq/dtheta of each coordinate)",
        });
    }
    if model.inside(&z[..n], opts.dead_point_margin) {
        Ok(z)
    } else if opts.initial_state.is_none() {
        Err(SweepError::RestInsideMargin)
    } else {
        Err(SweepError::InvalidOption {
            field: "initial_state",
            value: z[0],
            allowed: "inside the stroke, clear of the dead-point margin",
        })
    }
}

/// Checks the options against a model before any integration: the options themselves, a
/// stable RK4 step, and a starting state inside the limits.
pub fn check<O: SweepModel>(model: &O, opts: &SweepOptions) -> Result<(), SweepError> {
    opts.validate()?;
    check_steps(model, opts)?;
    start_state(model, opts).map(|_| ())
}

/// The steady response of `model` at one frequency omega from the state z (q, dq/dtheta) at
/// phase 0, with the integrator and steadiness test of `opts` (its range is not used).
pub fn settle<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &[f64],
    opts: &SweepOptions,
) -> Result<Result<SweepPoint, SweepEnd>, SweepError> {
    Ok(
        settle_or_reach(model, omega, z, opts, (&[], 0.0))?.map(|s| match s {
            Settled::Steady { point, .. } => point,
            Settled::Reached { .. } => unreachable!("no motion is known"),
        }),
    )
}

/// Like [`settle`], but a state that comes within `tol` (in the steadiness test's measure) of
/// one of the `known` motions' states in two consecutive periods (at consecutive states of its
/// cycle, the second time nearer) has reached that motion and is not integrated further. `known` holds, for each motion, the states at phase 0 along its
/// cycle ([`Settled::Steady`] gives them). For basins of attraction: a state inside a stable
/// motion's neighbourhood converges to it, and proving so takes a fraction of the periods that
/// settling to `steady_tol` does.
pub fn settle_or_reach<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &[f64],
    opts: &SweepOptions,
    (known, tol): (&[Vec<Vec<f64>>], f64),
) -> Result<Result<Settled, SweepEnd>, SweepError> {
    if !(0.0..1.0).contains(&tol) {
        return Err(SweepError::InvalidOption {
            field: "capture_tol",
            value: tol,
            allowed: "[0, 1) (0: settle every state to steady_tol)",
        });
    }
    let o = SweepOptions {
        omega_min: omega,
        omega_max: 2.0 * omega,
        omega_step: omega,
        initial_state: Some(z.to_vec()),
        ..opts.clone()
    };
    check(model, &o)?;
    let mut state = start_state(model, &o)?;
    let known = Known { cycles: known, tol };
    Ok(settle_towards(model, omega, &mut state, &o, known))
}

/// The samples (theta, state) of `cycle` forcing periods from z (q, dq/dtheta at phase 0) at
/// frequency omega by classic RK4 with `steps_per_period` steps, theta running on over the
/// cycle: the whole orbit of a settled motion, for measures a sweep point does not keep.
pub fn record_cycle<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &[f64],
    cycle: usize,
    steps_per_period: usize,
) -> Result<Vec<(f64, Vec<f64>)>, SweepEnd> {
    let integrator = Integrator::Rk4 {
        steps_per_period: Some(steps_per_period),
    };
    let watch = Watch {
        model,
        margin: 0.0,
        span: model.blow_up(),
    };
    let mut out = Vec::with_capacity(cycle * steps_per_period);
    let mut zc = z.to_vec();
    for k in 0..cycle {
        let (next, t, _) = rk4_period(model, omega, &zc, steps_per_period, &watch, true)
            .map_err(|e| e.ended(omega, integrator))?;
        out.extend(t.into_iter().map(|(th, s)| (th + TAU * k as f64, s)));
        zc = next;
    }
    Ok(out)
}

/// The state one forcing period after z (q, dq/dtheta at phase 0) at frequency omega, with the
/// integrator and limits of `opts` (its range is not used): one step of the Poincare map, for
/// following quasi-periodic or subharmonic motions period by period.
pub fn advance<O: SweepModel>(
    model: &O,
    omega: f64,
    z: &[f64],
    opts: &SweepOptions,
) -> Result<Result<Vec<f64>, SweepEnd>, SweepError> {
    let o = SweepOptions {
        omega_min: omega,
        omega_max: 2.0 * omega,
        omega_step: omega,
        initial_state: Some(z.to_vec()),
        ..opts.clone()
    };
    check(model, &o)?;
    let integrator = match opts.integrator {
        Integrator::Rk4 { steps_per_period } => Integrator::Rk4 {
            steps_per_period: Some(rk4_steps(model, omega, steps_per_period)),
        },
        adaptive => adaptive,
    };
    Ok(
        period(model, omega, z, integrator, opts.dead_point_margin, None)
            .map(|(mut end, _, _)| {
                if model.angular() {
                    end[0] = wrapped(end[0]);
                }
                end
            })
            .map_err(|e| e.ended(omega, integrator)),
    )
}

/// Runs a frequency sweep of `model` (any [`ForcedSystem`], or the crank angle: a
/// [`CrankAngleIsolator`], which goes over the dead points and may turn whole turns).
pub fn sweep<O: SweepModel>(model: &O, opts: &SweepOptions) -> Result<SweepResult, SweepError> {
    check(model, opts)?;
    let n = ((opts.omega_max - opts.omega_min) / opts.omega_step).round() as usize;
    let omegas: Vec<f64> = (0..=n)
        .map(|i| {
            let k = match opts.direction {
                Direction::Up => i,
                Direction::Down => n - i,
            };
            (opts.omega_min + k as f64 * opts.omega_step).min(opts.omega_max)
        })
        .collect();
    let mut points: Vec<SweepPoint> = Vec::new();
    let mut jumps = Vec::new();
    let start = start_state(model, opts)?;
    let mut z = start.clone();
    for &omega in &omegas {
        if opts.start == Start::Rest {
            z = start.clone();
        }
        let p = match settle_at(model, omega, &mut z, opts) {
            Ok(p) => p,
            Err(end) => return Ok(SweepResult { points, jumps, end }),
        };
        if let Some(prev) = points.last() {
            if (p.tr - prev.tr).abs() > opts.jump_threshold * prev.tr.min(p.tr) {
                jumps.push(Jump {
                    omega_from: prev.omega,
                    omega_to: p.omega,
                    tr_from: prev.tr,
                    tr_to: p.tr,
                });
            }
        }
        points.push(p);
    }
    Ok(SweepResult {
        points,
        jumps,
        end: SweepEnd::Range,
    })
}
