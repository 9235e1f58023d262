//! What the frequency-response driver ([`crate::periodic`]) asks of a periodic solver: one
//! trait, [`BranchSolver`] (a branch from a start, one way, over a range), and what solvers
//! share to answer it: the request's range and margin, the standard monitors (a model limit's
//! margin, period doubling, Neimark-Sacker) and the conversion of a continuation branch into a
//! [`ResponseBranch`] with classified events.
//!
//! ```
//! use crank_inerter::hb::{HbOptions, HbSolver};
//! use crank_inerter::model::Linear;
//! use crank_inerter::periodic::{frequency_response, FrcRequest};
//!
//! // Any solver behind the trait serves the driver; here harmonic balance on a linear oscillator.
//! let model = Linear { xi: 0.05, forcing: 1.0 };
//! let solver = HbSolver::new(&model, HbOptions::default()).unwrap();
//! let request = FrcRequest { omega_min: 0.5, omega_max: 1.5, ..FrcRequest::default() };
//! let response = frequency_response(&solver, &request).unwrap();
//! assert_eq!(response.branches.len(), 1);
//! ```

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::continuation::{self, EndReason as CEnd, EventKind as CEvent, MonitorSpec};
use crate::floquet;
use crate::model::{ForcedSystem, LimitSpec};
use crate::response::{EndReason, EventKind, ResponseBranch, ResponseEvent, ResponsePoint};

/// An invalid frequency-response request.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RequestError {
    /// A field is out of range.
    #[error("option `{field}` = {} is outside the allowed range {allowed}", crate::numeric::Num(*.value))]
    InvalidOption {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
}

/// Where a branch starts.
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// The response of the system linearised about rest, at omega.
    Linear {
        /// Frequency.
        omega: f64,
    },
    /// A first guess q_0 = amplitude cos(theta) + sine sin(theta) for the first degree of
    /// freedom (crank-angle solvers: phi(0) = amplitude, dphi/dtheta(0) = sine), at omega.
    Guess {
        /// Frequency.
        omega: f64,
        /// Cos amplitude (or phi(0)).
        amplitude: f64,
        /// Sin amplitude (or dphi/dtheta(0)).
        sine: f64,
    },
    /// The solver's own unknowns at omega (an earlier point's `state`; HB coefficients are
    /// padded or cut to the solver's H).
    State {
        /// Frequency.
        omega: f64,
        /// The unknowns.
        state: Vec<f64>,
    },
    /// The other branch through a located branch point (`state`, omega), along `direction`
    /// (the event's [`ResponseEvent::direction`], in the solver's unknowns and Omega; the
    /// opposite way for `direction < 0` in [`BranchSolver::branch`]): a first step of the
    /// continuation's initial step, corrected on the hyperplane orthogonal to it.
    Switch {
        /// Frequency of the branch point.
        omega: f64,
        /// The solver's unknowns at the branch point.
        state: Vec<f64>,
        /// The unit direction the switch starts along, in (unknowns, Omega).
        direction: Vec<f64>,
    },
}

impl Start {
    /// The start's frequency.
    pub fn omega(&self) -> f64 {
        match self {
            Start::Linear { omega }
            | Start::Guess { omega, .. }
            | Start::State { omega, .. }
            | Start::Switch { omega, .. } => *omega,
        }
    }
}

/// The range and margin of a branch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BranchRequest {
    /// Lower end of the Omega range (> 0).
    pub omega_min: f64,
    /// Upper end (> omega_min).
    pub omega_max: f64,
    /// A branch stops when a model limit's signal comes within this share of the limit's
    /// half-width of either end (a crank inerter: this fraction of the crank radius from a
    /// dead point).
    pub margin: f64,
    /// At most this many points (None: as many as the solver's continuation options allow);
    /// the driver traces one point to see whether a start lies on a branch already traced.
    #[serde(default)]
    pub max_points: Option<usize>,
}

impl BranchRequest {
    /// Checks the request.
    pub fn validate(&self) -> Result<(), RequestError> {
        let bad = |field, value, allowed| {
            Err(RequestError::InvalidOption {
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
        if !(self.margin >= 0.0 && self.margin < 1.0) {
            return bad("dead_point_margin", self.margin, "[0, 1)");
        }
        if let Some(m) = self.max_points.filter(|m| *m < 2) {
            return bad(
                "max_points",
                m as f64,
                "at least 2 (the start and one step)",
            );
        }
        Ok(())
    }

    /// A solver's continuation options `base` for this request: its range, and its point limit
    /// if it sets a lower one.
    pub fn continuation_options(
        &self,
        base: &continuation::ContinuationOptions,
    ) -> continuation::ContinuationOptions {
        let mut c = base.clone();
        c.p_min = self.omega_min;
        c.p_max = self.omega_max;
        if let Some(m) = self.max_points {
            c.max_points = c.max_points.min(m);
        }
        c
    }

    /// Each limit's margin in its own units (a share of its half-width).
    pub fn margins(&self, limits: &[LimitSpec]) -> Vec<f64> {
        limits
            .iter()
            .map(|l| self.margin * 0.5 * (l.upper - l.lower))
            .collect()
    }
}

/// Names of what a solver's points report: degrees of freedom, outputs, limits.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Names {
    /// Degrees of freedom.
    pub dofs: Vec<String>,
    /// Declared outputs.
    pub outputs: Vec<String>,
    /// Declared limits.
    pub limits: Vec<String>,
}

/// A periodic solver as the driver sees it.
pub trait BranchSolver: Sync {
    /// The solver's failure to start a branch.
    type Error: std::error::Error + From<RequestError> + Send;

    /// The method's name in results ("hb", "shooting", ...).
    fn method(&self) -> String;

    /// What the points report.
    fn names(&self) -> Names;

    /// True if the ends of the range have a small-amplitude start (false for responses that
    /// need a start of their own, as a turning crank or a subharmonic response).
    fn starts_at_range_ends(&self) -> bool {
        true
    }

    /// One branch from `start`, towards increasing Omega if `direction > 0`.
    fn branch(
        &self,
        start: &Start,
        direction: f64,
        request: &BranchRequest,
    ) -> Result<ResponseBranch, Self::Error>;
}

/// The longest first step a switch tries, in initial steps ([`trace_start`]).
const SWITCH_LONGEST_STEP: f64 = 8.0;

/// Traces the continuation branch of a solver's `start`: Newton from `x0` (the start's guess
/// in the solver's unknowns) at the start's Omega, then one way (`direction`); for a
/// [`Start::Switch`], a step along its direction (the opposite one if `direction < 0`) of the
/// options' initial step, or up to eight times that where a shorter one does not converge.
pub fn trace_start<P: continuation::Problem>(
    problem: &mut P,
    start: &Start,
    x0: &[f64],
    direction: f64,
    opts: &continuation::ContinuationOptions,
) -> continuation::Traced<P> {
    match start {
        Start::Switch {
            omega,
            state,
            direction: d,
        } => {
            let u: Vec<f64> = state.iter().copied().chain([*omega]).collect();
            let along: Vec<f64> = d.iter().map(|v| v * direction.signum()).collect();
            // Near the branch point the corrector is nearly singular: a first step that does
            // not converge is tried again at two, four and eight times the length.
            let mut step = opts.initial_step;
            loop {
                let begin = continuation::Begin::Along {
                    u: &u,
                    along: &along,
                    step,
                };
                let traced = continuation::trace_from(problem, begin, opts);
                let failed = matches!(traced, Err(continuation::ContinuationError::Start { .. }));
                if !failed || step >= SWITCH_LONGEST_STEP * opts.initial_step {
                    return traced;
                }
                step *= 2.0;
            }
        }
        _ => continuation::trace(problem, x0, start.omega(), direction, opts),
    }
}

/// Index of the limit monitor (terminal): the smallest distance of any limit's signal to the
/// margin of an end.
pub const LIMIT: usize = 0;
/// Index of the period-doubling monitor.
pub const PERIOD_DOUBLING: usize = 1;
/// Index of the Neimark-Sacker monitor.
pub const NEIMARK_SACKER: usize = 2;

/// The standard monitors of a periodic response.
pub const MONITORS: [MonitorSpec; 3] = [
    MonitorSpec {
        name: "limit",
        terminal: true,
        locate: true,
    },
    MonitorSpec {
        name: "period_doubling",
        terminal: false,
        locate: true,
    },
    MonitorSpec {
        name: "neimark_sacker",
        terminal: false,
        locate: true,
    },
];

/// Fills the standard monitors from a point's outputs; `margins` per limit (see
/// [`BranchRequest::margins`]).
pub fn fill_monitors(pt: &ResponsePoint, margins: &[f64], stability: bool, out: &mut [f64]) {
    out[LIMIT] = limit_monitor(&pt.limits, margins);
    if stability {
        out[PERIOD_DOUBLING] = floquet::period_doubling_test(&pt.multipliers);
        out[NEIMARK_SACKER] = floquet::neimark_sacker_test(&pt.multipliers);
    } else {
        out[PERIOD_DOUBLING] = 1.0;
        out[NEIMARK_SACKER] = -1.0;
    }
}

/// The limit monitor: the smallest distance of any limit's signal (`limits`, as in
/// [`ResponsePoint::limits`]) to its margin; 1 without limits.
pub fn limit_monitor(limits: &[(f64, f64)], margins: &[f64]) -> f64 {
    let closest = limits
        .iter()
        .zip(margins)
        .map(|((up, lo), m)| (up - m).min(lo - m))
        .fold(f64::INFINITY, f64::min);
    if closest.is_finite() {
        closest
    } else {
        1.0
    }
}

/// What a user can change when a branch fails for `cause`.
fn advice<E: std::error::Error>(cause: &continuation::StepFailure<E>) -> &'static str {
    use continuation::StepFailure as F;
    match cause {
        F::Diverged { .. } | F::TurnedTooSharply | F::Singular | F::NoTangent => {
            "try a smaller `max_step` (or `min_step`), or more harmonics for HB"
        }
        F::NoiseFloor { .. } => {
            "the residual cannot be made smaller here (single shooting of a strongly unstable \
             orbit amplifies the integration error: HB solves it; or raise `noise_residual_tol`)"
        }
        F::NotFinite => "try a smaller `max_step`; the response may have left the model's range",
        F::Problem(_) => "the model's range ends here; a start beyond it may trace the rest",
    }
}

/// The response event of a continuation event, or None if it is no bifurcation (a
/// parameter bound, a solver's own monitor, a neutral saddle of real multipliers).
fn classify<E: std::error::Error>(
    e: &continuation::Event<ResponsePoint, E>,
    points: &[ResponsePoint],
) -> Option<ResponseEvent> {
    let kind = match e.kind {
        CEvent::Fold => EventKind::Fold,
        CEvent::BranchPoint => EventKind::BranchPoint,
        CEvent::Monitor(LIMIT) => EventKind::DeadPoint,
        CEvent::Monitor(PERIOD_DOUBLING) => EventKind::PeriodDoubling,
        CEvent::Monitor(NEIMARK_SACKER) => {
            if !floquet::has_complex_pair(&e.point.info.multipliers) {
                return None; // a neutral saddle (real multipliers with product 1)
            }
            EventKind::NeimarkSacker
        }
        CEvent::Monitor(_) | CEvent::ParameterBound => return None,
    };
    let out = &e.point.info;
    let next = points.get(e.after + 1).unwrap_or(out);
    Some(ResponseEvent {
        kind,
        omega: e.point.p,
        stable_after: if kind == EventKind::DeadPoint {
            out.stable
        } else {
            next.stable
        },
        located: e.converged,
        location_failure: e.failure.as_ref().map(|f| format!("{f}")),
        after: e.after,
        frequency_ratio: (kind == EventKind::NeimarkSacker)
            .then(|| floquet::frequency_ratio(&out.multipliers))
            .flatten(),
        point: out.clone(),
        direction: e.direction.clone(),
    })
}

/// Every change of stability between points that no located bifurcation explains.
fn unexplained_changes<E: std::error::Error>(
    branch: &continuation::Branch<ResponsePoint, E>,
    points: &[ResponsePoint],
) -> Vec<ResponseEvent> {
    let mut out = Vec::new();
    for i in 1..points.len() {
        if points[i].stable == points[i - 1].stable {
            continue;
        }
        let explained = branch.events.iter().any(|e| {
            e.after == i - 1
                && matches!(
                    e.kind,
                    CEvent::Fold
                        | CEvent::Monitor(PERIOD_DOUBLING)
                        | CEvent::Monitor(NEIMARK_SACKER)
                )
        });
        let terminal_end = i == points.len() - 1 && matches!(branch.end, CEnd::Terminal { .. });
        if !explained && !terminal_end {
            out.push(ResponseEvent {
                kind: EventKind::StabilityChange,
                omega: points[i].omega,
                stable_after: points[i].stable,
                located: false,
                location_failure: None,
                after: i - 1,
                frequency_ratio: None,
                point: points[i].clone(),
                direction: None,
            });
        }
    }
    out
}

/// Turns a continuation branch into a response branch with classified events (a solver's own
/// monitors beyond the standard three are not events).
pub fn convert<E: std::error::Error>(
    branch: &continuation::Branch<ResponsePoint, E>,
    harmonics: Option<usize>,
) -> ResponseBranch {
    let points: Vec<ResponsePoint> = branch.points.iter().map(|p| p.info.clone()).collect();
    let mut events: Vec<ResponseEvent> = branch
        .events
        .iter()
        .filter_map(|e| classify(e, &points))
        .collect();
    events.extend(unexplained_changes(branch, &points));
    events.sort_by_key(|e| e.after);
    let (end_reason, end_message) = match &branch.end {
        CEnd::ParameterBound => (
            EndReason::Range,
            "reached the end of the Omega range".to_owned(),
        ),
        CEnd::Terminal { .. } => {
            let last = points.last();
            (
                EndReason::DeadPoint,
                format!(
                    "the motion reached the dead-point margin at Omega = {:.6} (y in [{:.6}, {:.6}])",
                    last.map_or(f64::NAN, |p| p.omega),
                    last.map_or(f64::NAN, |p| p.y_min()),
                    last.map_or(f64::NAN, |p| p.y_max()),
                ),
            )
        }
        CEnd::BranchPoint => (
            EndReason::Rejoins,
            format!(
                "came back onto the orbit it doubled: a branch point near Omega = {:.6}",
                points.last().map_or(f64::NAN, |p| p.omega)
            ),
        ),
        CEnd::Closed => (
            EndReason::Closed,
            format!(
                "came back through its first point (Omega = {:.6}): a closed curve, traced once round",
                points.first().map_or(f64::NAN, |p| p.omega)
            ),
        ),
        CEnd::MaxPoints => (
            EndReason::Failure,
            "the maximum number of points was reached".to_owned(),
        ),
        CEnd::Failure { p, step, cause } => {
            // A noise floor ends the branch at the step it was met at, not a shrunk one.
            let shrunk = match cause {
                continuation::StepFailure::NoiseFloor { .. } => String::new(),
                _ => format!(", with the step down to {step:.1e}"),
            };
            (
                EndReason::Failure,
                format!(
                    "the solver stopped at Omega = {}: {cause}{shrunk}; {}",
                    crate::numeric::Num(*p),
                    advice(cause)
                ),
            )
        }
    };
    ResponseBranch {
        end_reason,
        end_message,
        harmonics,
        points,
        events,
        cycle: 1,
    }
}

/// Appends `next`, which restarted from `a`'s last point with another discretisation (other
/// harmonics), to `a`: that point as `next` solved it replaces `a`'s, events re-indexed,
/// `next`'s end.
pub fn append_restarted(mut a: ResponseBranch, next: ResponseBranch) -> ResponseBranch {
    if !next.points.is_empty() {
        a.points.pop();
    }
    let offset = a.points.len();
    a.points.extend(next.points);
    a.events.extend(next.events.into_iter().map(|mut e| {
        e.after += offset;
        e
    }));
    a.harmonics = a.harmonics.max(next.harmonics);
    a.end_reason = next.end_reason;
    a.end_message = next.end_message;
    a
}

/// The branch through one start, traced down in Omega and then up and joined ([`join`]);
/// the first half alone if it came back through the start (a closed curve, traced whole).
/// What the driver does for a start point, without the range-end starts a solver may add.
pub fn trace_through<S: BranchSolver>(
    solver: &S,
    start: &Start,
    request: &BranchRequest,
) -> Result<ResponseBranch, S::Error> {
    let back = solver.branch(start, -1.0, request)?;
    if back.end_reason == EndReason::Closed {
        return Ok(back);
    }
    let fwd = solver.branch(start, 1.0, request)?;
    // The two halves of a switch start a step either side of the branch point.
    let shared = usize::from(!matches!(start, Start::Switch { .. }));
    Ok(join_halves(back, fwd, shared))
}

/// The other branch through the located branch point `e` (a branch point with its direction,
/// as continuation reports it) by `solver`: both halves of the [`Start::Switch`] there, joined,
/// with `e` itself between them (without a direction: the branch it leaves is known), so that
/// the branch says it passes there. None if `e` has no direction.
pub fn trace_switch<S: BranchSolver>(
    solver: &S,
    e: &ResponseEvent,
    request: &BranchRequest,
) -> Option<Result<ResponseBranch, S::Error>> {
    let start = Start::Switch {
        omega: e.omega,
        state: e.point.state.clone(),
        direction: e.direction.clone()?,
    };
    let halves = || -> Result<ResponseBranch, S::Error> {
        let back = solver.branch(&start, -1.0, request)?;
        let mut passed = ResponseEvent {
            direction: None,
            ..e.clone()
        };
        if back.end_reason == EndReason::Closed {
            return Ok(with_event(back, passed, 0));
        }
        let fwd = solver.branch(&start, 1.0, request)?;
        let (n, k) = (back.points.len(), back.events.len());
        passed.after = n.saturating_sub(1);
        let mut b = join_halves(back, fwd, 0);
        passed.stable_after = b.points.get(n).is_some_and(|p| p.stable);
        b.events.insert(k, passed);
        Ok(b)
    };
    Some(halves())
}

/// `b` with `e` as its first event, between its first two points.
fn with_event(mut b: ResponseBranch, mut e: ResponseEvent, after: usize) -> ResponseBranch {
    e.after = after;
    e.stable_after = b.points.get(after + 1).is_some_and(|p| p.stable);
    b.events.insert(0, e);
    b
}

/// Joins the two halves traced from one start point: the backward half reversed, then the
/// forward half. Reports the more serious of the two ends.
pub fn join(back: ResponseBranch, fwd: ResponseBranch) -> ResponseBranch {
    join_halves(back, fwd, 1)
}

/// [`join`], the halves sharing their first `shared` points (1 from one start point, 0 for the
/// halves of a switch, which start either side of the branch point).
fn join_halves(back: ResponseBranch, fwd: ResponseBranch, shared: usize) -> ResponseBranch {
    let rank = |e: EndReason| match e {
        EndReason::Range | EndReason::Rejoins | EndReason::Closed => 0,
        EndReason::DeadPoint => 1,
        EndReason::Failure => 2,
    };
    let (end_reason, first) = if rank(back.end_reason) > rank(fwd.end_reason) {
        (back.end_reason, &back.end_message)
    } else {
        (fwd.end_reason, &fwd.end_message)
    };
    let end_message = format!(
        "{first} (one end: {}; other end: {})",
        back.end_message, fwd.end_message
    );
    let mut b = back.clone().reversed();
    let offset = b.points.len().saturating_sub(shared);
    b.points.extend(fwd.points.into_iter().skip(shared));
    b.events.extend(fwd.events.into_iter().map(|mut e| {
        e.after += offset;
        e
    }));
    b.harmonics = b.harmonics.max(fwd.harmonics);
    b.end_reason = end_reason;
    b.end_message = end_message;
    b
}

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
            max_points: None,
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

/// A period doubling or branch point at which branch switching failed: the period of the branch
/// it was to trace, where, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Unswitched<E> {
    /// The event switched at ([`EventKind::PeriodDoubling`] or [`EventKind::BranchPoint`]).
    pub kind: EventKind,
    /// The period (forcing periods) of the branch that was not traced.
    pub period: usize,
    /// The event's Omega.
    pub omega: f64,
    /// Why.
    pub error: E,
}

/// True if one of `found` (branches of period `cycle`) ended where it rejoins the orbit at the
/// period doubling `e`: its last point within `omega_tol` of e's Omega and `distance(its
/// state)` (relative to e's orbit) below 2e-2. That family was traced from its other end, and
/// switching at `e` would trace it again.
fn rejoined_at(
    found: &[ResponseBranch],
    cycle: usize,
    e: &ResponseEvent,
    omega_tol: f64,
    distance: impl Fn(&[f64]) -> f64,
) -> bool {
    found.iter().any(|b| {
        b.cycle == cycle
            && b.end_reason == EndReason::Rejoins
            && b.points.last().is_some_and(|p| {
                (p.omega - e.omega).abs() <= omega_tol && distance(&p.state) < 2e-2
            })
    })
}

/// True if the event is a located period doubling with its state, of a branch of period
/// `cycle` that can double (to at most 8 forcing periods).
fn doubles(e: &ResponseEvent, cycle: usize) -> bool {
    e.kind == EventKind::PeriodDoubling && e.located && !e.point.state.is_empty() && 2 * cycle <= 8
}

/// The branches switched onto at the located period doublings of `branches` (each of its own
/// `cycle`), and at theirs in turn, for `depth` doublings (a period of at most 8 forcing
/// periods), by any solver: `trace(cycle, e)` traces the doubled branch from the period
/// doubling `e` of a branch of period `cycle`, and `distance(state, e)` says how far a state of
/// a doubled branch is from e's orbit (relative), so that a period doubling where a family
/// already traced ends by rejoining (within `omega_tol` in Omega) is not switched again. A
/// period doubling that cannot be switched is returned with its error beside the branches.
pub fn switch_cascade<E>(
    branches: &[ResponseBranch],
    depth: usize,
    omega_tol: f64,
    distance: &dyn Fn(&[f64], &ResponseEvent) -> f64,
    trace: &mut dyn FnMut(usize, &ResponseEvent) -> Result<ResponseBranch, E>,
) -> (Vec<ResponseBranch>, Vec<Unswitched<E>>) {
    let (mut found, mut failed) = (Vec::new(), Vec::new());
    let mut parents: Vec<ResponseBranch> = branches.to_vec();
    for _ in 0..depth {
        let mut next: Vec<ResponseBranch> = Vec::new();
        for b in &parents {
            for e in b.events.iter().filter(|e| doubles(e, b.cycle)) {
                let seen = |x: &[f64]| distance(x, e);
                let period = 2 * b.cycle;
                if rejoined_at(&found, period, e, omega_tol, seen)
                    || rejoined_at(&next, period, e, omega_tol, seen)
                {
                    continue;
                }
                match trace(b.cycle, e) {
                    Ok(d) => next.push(d),
                    Err(error) => failed.push(Unswitched {
                        kind: EventKind::PeriodDoubling,
                        period,
                        omega: e.omega,
                        error,
                    }),
                }
            }
        }
        found.extend(next.iter().cloned());
        parents = next;
    }
    (found, failed)
}

/// The doubled branch of period `cycle` traced by `solver` from its first point (x1, omega1),
/// away from the period doubling at `omega_pd` it was switched at.
pub fn trace_away<S: BranchSolver>(
    solver: &S,
    (x1, omega1): (Vec<f64>, f64),
    omega_pd: f64,
    cycle: usize,
    request: &BranchRequest,
) -> Result<ResponseBranch, S::Error> {
    let direction = if omega1 < omega_pd { -1.0 } else { 1.0 };
    let start = Start::State {
        omega: omega1,
        state: x1,
    };
    let mut branch = solver.branch(&start, direction, request)?;
    branch.cycle = cycle;
    Ok(branch)
}

/// Newton on [R(x, Omega) = 0; v . (x - x0) = ds] from (x0 + ds v, omega0): the first point of
/// the branch that leaves (x0, omega0) along v (branch switching). The bordered matrix
/// [R_x, R_Omega; v^T, 0] is singular at the branch point itself and regular on the new branch
/// for ds != 0. None if it does not converge below `tol` within `iterations` (at least 8).
pub fn bordered_newton<P: continuation::Problem>(
    problem: &mut P,
    (x0, omega0): (&[f64], f64),
    v: &[f64],
    ds: f64,
    (tol, iterations): (f64, usize),
) -> Result<Option<(Vec<f64>, f64)>, P::Error> {
    let d = x0.len();
    let mut x: Vec<f64> = x0.iter().zip(v).map(|(a, b)| a + ds * b).collect();
    let mut omega = omega0;
    let (mut r, mut jp) = (vec![0.0; d], vec![0.0; d]);
    let mut jx = faer::Mat::zeros(d, d);
    let mut lu = crate::linalg::DenseLu::new(d + 1);
    for _ in 0..=iterations.max(8) {
        problem.jacobian(&x, omega, &mut r, &mut jx, &mut jp)?;
        let along: f64 = v
            .iter()
            .zip(x.iter().zip(x0))
            .map(|(v, (a, b))| v * (a - b))
            .sum();
        let mut rhs: Vec<f64> = r.iter().map(|c| -c).collect();
        rhs.push(ds - along);
        if rhs.iter().fold(0.0f64, |m, c| m.max(c.abs())) < tol {
            return Ok(Some((x, omega)));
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
            return Ok(None);
        }
        lu.solve_in_place(&mut rhs);
        for (xi, dx) in x.iter_mut().zip(&rhs) {
            *xi += dx;
        }
        omega += rhs[d];
    }
    Ok(None)
}

/// Why branch switching at a period doubling failed (by shooting or by harmonic balance).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SwitchFailure {
    /// The state is not one of the solver's states of the model (a shooting state
    /// (q, dq/dtheta), or the HB coefficients of N degrees of freedom).
    #[error("the state has {len} entries, the solver's state of the model {expected}")]
    StateSize {
        /// Entries given.
        len: usize,
        /// 2 N for N degrees of freedom.
        expected: usize,
    },
    /// The integration gave no end state, so no monodromy.
    #[error("no monodromy (the integration gave no end state)")]
    NoMonodromy,
    /// M + I, shifted by 1e-9, could not be factored: a multiplier sits exactly at the shift.
    #[error("M + I cannot be factored")]
    Singular,
    /// Inverse iteration on M + I gave a vector that is not finite.
    #[error("inverse iteration on M + I gave a vector that is not finite")]
    NoFlipVector,
    /// The monodromy has no real multiplier at -1 here (not a period doubling).
    #[error("no real multiplier at -1 here: |M v + v| = {defect:.1e} for the best vector")]
    NoMultiplierAtMinusOne {
        /// max |M v + v| of the inverse iteration's vector.
        defect: f64,
    },
    /// The doubled harmonic balance's Jacobian has no null vector in the odd harmonics here
    /// (not a period doubling of the balance).
    #[error("the doubled balance's Jacobian has no null vector here: |J v| / |J| = {defect:.1e}")]
    NoNullVector {
        /// |J v| / max |J_ij| for the inverse iteration's unit vector.
        defect: f64,
    },
    /// The bordered Newton solve for the first point of the doubled branch did not converge.
    #[error(
        "the bordered Newton solve for the period-{period} branch did not converge at ds = {ds}"
    )]
    NotConverged {
        /// The doubled branch's period (forcing periods).
        period: usize,
        /// The distance along the flip vector.
        ds: f64,
    },
    /// The solve converged onto the orbit being doubled, not onto the new branch.
    #[error("the solve came back onto the period-{period} orbit (its residual {residual:.1e})")]
    BackOnTheOrbit {
        /// The period of the orbit being doubled.
        period: usize,
        /// Its period-P residual at the converged point.
        residual: f64,
    },
}
