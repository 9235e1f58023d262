//! The frequency-response driver shared by every periodic solver (harmonic balance, shooting):
//! the request, the standard monitors, continuation from both ends of the range and from given
//! points, merging of branches that are one, and the conversion of continuation branches into
//! [`ResponseBranch`]es with classified events.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::continuation::{self, EndReason as CEnd, EventKind as CEvent, MonitorSpec};
use crate::hb::floquet::Floquet;
use crate::model::ForcedOscillator;
use crate::response::{EndReason, EventKind, ResponseBranch, ResponseEvent, ResponsePoint};

/// An invalid frequency-response request.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PeriodicError {
    /// A field is out of range.
    #[error("option `{field}` = {value} is outside the allowed range {allowed}")]
    InvalidOption {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
}

/// What frequency response to compute.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrcRequest {
    /// Lower end of the Omega range (> 0).
    pub omega_min: f64,
    /// Upper end of the Omega range (> omega_min).
    pub omega_max: f64,
    /// A branch stops when the motion comes within this fraction of the crank radius r (the
    /// one-sided stroke) of a dead point: 0.01 stops at |Y| = 0.99 when X_B0 = L.
    pub dead_point_margin: f64,
    /// Further starting points (Omega, first-harmonic amplitude a_1 of the guess), each traced
    /// both ways; a branch already found is not repeated.
    pub starts: Vec<StartPoint>,
}

/// A starting guess for continuation: y = amplitude cos(Omega tau) + sine sin(Omega tau).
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

/// Checks a frequency range: 0 < omega_min < omega_max, both finite. On failure returns the
/// offending field, its value and the allowed range.
pub fn check_range(
    omega_min: f64,
    omega_max: f64,
) -> Result<(), (&'static str, f64, &'static str)> {
    if !(omega_min.is_finite() && omega_min > 0.0) {
        return Err(("omega_min", omega_min, "> 0"));
    }
    if !(omega_max.is_finite() && omega_max > omega_min) {
        return Err(("omega_max", omega_max, "> omega_min"));
    }
    Ok(())
}

impl FrcRequest {
    /// Checks the request.
    pub fn validate(&self) -> Result<(), PeriodicError> {
        let bad = |field, value, allowed| {
            Err(PeriodicError::InvalidOption {
                field,
                value,
                allowed,
            })
        };
        if let Err((field, value, allowed)) = check_range(self.omega_min, self.omega_max) {
            return bad(field, value, allowed);
        }
        if !(self.dead_point_margin >= 0.0 && self.dead_point_margin < 1.0) {
            return bad("dead_point_margin", self.dead_point_margin, "[0, 1)");
        }
        Ok(())
    }

    /// The usable stroke (lo, hi) of a model under this request's margin.
    pub fn limits<O: ForcedOscillator>(&self, model: &O) -> Option<(f64, f64)> {
        model.stroke().map(|(lo, hi)| {
            let m = self.dead_point_margin * 0.5 * (hi - lo);
            (lo + m, hi - m)
        })
    }
}

/// Index of the upper dead-point monitor (the standard monitors of a periodic response).
pub const DEAD_UPPER: usize = 0;
/// Index of the lower dead-point monitor.
pub const DEAD_LOWER: usize = 1;
/// Index of the period-doubling monitor.
pub const PERIOD_DOUBLING: usize = 2;
/// Index of the Neimark-Sacker monitor.
pub const NEIMARK_SACKER: usize = 3;

/// The standard monitors: two dead-point margins (terminal), period doubling, Neimark-Sacker.
pub const MONITORS: [MonitorSpec; 4] = [
    MonitorSpec {
        name: "dead_point_upper",
        terminal: true,
    },
    MonitorSpec {
        name: "dead_point_lower",
        terminal: true,
    },
    MonitorSpec {
        name: "period_doubling",
        terminal: false,
    },
    MonitorSpec {
        name: "neimark_sacker",
        terminal: false,
    },
];

/// Fills the standard monitors from a point's outputs.
pub fn fill_monitors(
    pt: &ResponsePoint,
    limits: Option<(f64, f64)>,
    stability: bool,
    out: &mut [f64],
) {
    let (lo, hi) = limits.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
    out[DEAD_UPPER] = if hi.is_finite() { hi - pt.y_max } else { 1.0 };
    out[DEAD_LOWER] = if lo.is_finite() { pt.y_min - lo } else { 1.0 };
    if stability {
        out[PERIOD_DOUBLING] = Floquet::multipliers_period_doubling_test(&pt.multipliers);
        out[NEIMARK_SACKER] = Floquet::multipliers_neimark_sacker_test(&pt.multipliers);
    } else {
        out[PERIOD_DOUBLING] = 1.0;
        out[NEIMARK_SACKER] = -1.0;
    }
}

/// Turns a continuation branch into a response branch with outputs and classified events.
pub fn convert<E: std::error::Error>(
    branch: &continuation::Branch<ResponsePoint, E>,
    harmonics: usize,
    limits: Option<(f64, f64)>,
) -> ResponseBranch {
    let points: Vec<ResponsePoint> = branch.points.iter().map(|p| p.info.clone()).collect();
    let mut events = Vec::new();
    for e in &branch.events {
        let kind = match e.kind {
            CEvent::Fold => EventKind::Fold,
            CEvent::BranchPoint => EventKind::BranchPoint,
            CEvent::Monitor(DEAD_UPPER) | CEvent::Monitor(DEAD_LOWER) => EventKind::DeadPoint,
            CEvent::Monitor(PERIOD_DOUBLING) => EventKind::PeriodDoubling,
            CEvent::Monitor(NEIMARK_SACKER) => {
                if !e.point.info.multipliers.iter().any(|m| m.1.abs() > 1e-12) {
                    continue; // a neutral saddle (real multipliers with product 1), no bifurcation
                }
                EventKind::NeimarkSacker
            }
            CEvent::Monitor(_) | CEvent::ParameterBound => continue,
        };
        let out = &e.point.info;
        let next = points.get(e.after + 1).unwrap_or(out);
        events.push(ResponseEvent {
            kind,
            omega: e.point.p,
            tr: out.tr_peak,
            y_max: out.y_max,
            y_min: out.y_min,
            stable_after: if kind == EventKind::DeadPoint {
                out.stable
            } else {
                next.stable
            },
            located: e.converged,
            after: e.after,
            state: out.state.clone(),
        });
    }
    // Every change of stability must sit at a located bifurcation; report any that does not.
    for i in 1..points.len() {
        if points[i].stable != points[i - 1].stable {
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
                events.push(ResponseEvent {
                    kind: EventKind::StabilityChange,
                    omega: points[i].omega,
                    tr: points[i].tr_peak,
                    y_max: points[i].y_max,
                    y_min: points[i].y_min,
                    stable_after: points[i].stable,
                    located: false,
                    after: i - 1,
                    state: points[i].state.clone(),
                });
            }
        }
    }
    let (end_reason, end_message) = match &branch.end {
        CEnd::ParameterBound => (
            EndReason::Range,
            "reached the end of the Omega range".to_owned(),
        ),
        CEnd::Terminal { .. } => {
            let last = points.last();
            let (lo, hi) = limits.unwrap_or((f64::NAN, f64::NAN));
            (
                EndReason::DeadPoint,
                format!(
                    "the motion reached the dead-point margin at Omega = {:.6} (y in [{:.6}, {:.6}], usable stroke [{lo:.4}, {hi:.4}])",
                    last.map_or(f64::NAN, |p| p.omega),
                    last.map_or(f64::NAN, |p| p.y_min),
                    last.map_or(f64::NAN, |p| p.y_max),
                ),
            )
        }
        CEnd::MaxPoints => (
            EndReason::Failure,
            "the maximum number of points was reached".to_owned(),
        ),
        CEnd::Failure { p, step, cause } => (
            EndReason::Failure,
            format!(
                "the solver stopped at Omega = {}: {cause}, with the step down to {step:.1e}; {}",
                crate::numeric::Num(*p),
                advice(cause)
            ),
        ),
    };
    ResponseBranch {
        end_reason,
        end_message,
        harmonics,
        points,
        events,
    }
}

/// What a user can change when a branch fails for `cause`.
fn advice<E: std::error::Error>(cause: &continuation::StepFailure<E>) -> &'static str {
    use continuation::StepFailure as F;
    match cause {
        F::Diverged { .. } | F::TurnedTooSharply | F::Singular | F::NoTangent => {
            "try a smaller `max_step` (or `min_step`), or more harmonics for HB"
        }
        F::NotFinite => "try a smaller `max_step`; the response may have left the model's range",
        F::Problem(_) => "the model's range ends here; a start beyond it may trace the rest",
    }
}

/// Joins the two halves traced from one start point: the backward half reversed, then the
/// forward half. Reports the more serious of the two ends.
pub(crate) fn join(back: ResponseBranch, fwd: ResponseBranch) -> ResponseBranch {
    let rank = |e: EndReason| match e {
        EndReason::Range => 0,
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
    let offset = b.points.len().saturating_sub(1);
    b.points.extend(fwd.points.into_iter().skip(1));
    b.events.extend(fwd.events.into_iter().map(|mut e| {
        e.after += offset;
        e
    }));
    b.end_reason = end_reason;
    b.end_message = end_message;
    b
}

/// A start must lie inside the range, with a finite guess.
fn check_start(req: &FrcRequest, s: &StartPoint) -> Result<(), PeriodicError> {
    if s.omega > req.omega_min
        && s.omega < req.omega_max
        && s.amplitude.is_finite()
        && s.sine.is_finite()
    {
        return Ok(());
    }
    Err(PeriodicError::InvalidOption {
        field: "start",
        value: s.omega,
        allowed: "Omega inside (omega_min, omega_max) and a finite amplitude and sine",
    })
}

/// Every branch over the request's range: traced from both ends and from each start point by
/// `run(omega0, amplitude, direction)`, keeping one copy of each branch.
pub fn assemble<E: From<PeriodicError>>(
    req: &FrcRequest,
    run: impl Fn(f64, Option<(f64, f64)>, f64) -> Result<ResponseBranch, E>,
) -> Result<Vec<ResponseBranch>, E> {
    let mut branches = vec![run(req.omega_min, None, 1.0)?];
    let down = run(req.omega_max, None, -1.0)?;
    if !branches[0].shares_end_with(&down) {
        branches.push(down);
    }
    for s in &req.starts {
        check_start(req, s)?;
        let b = join(
            run(s.omega, Some((s.amplitude, s.sine)), -1.0)?,
            run(s.omega, Some((s.amplitude, s.sine)), 1.0)?,
        );
        if !branches.iter().any(|x| x.shares_end_with(&b)) {
            branches.push(b);
        }
    }
    Ok(branches)
}

/// The branches of a crank-angle problem: as [`assemble`] for a swinging crank; with
/// `from_starts_only` (a turning crank or a subharmonic response, which have no small-amplitude
/// guess at the ends of the range) from the given starts only.
pub fn assemble_turning<E: From<PeriodicError>>(
    req: &FrcRequest,
    from_starts_only: bool,
    run: impl Fn(f64, Option<(f64, f64)>, f64) -> Result<ResponseBranch, E>,
) -> Result<Vec<ResponseBranch>, E> {
    if !from_starts_only {
        return assemble(req, run);
    }
    if req.starts.is_empty() {
        return Err(PeriodicError::InvalidOption {
            field: "starts",
            value: 0.0,
            allowed: "at least one start (omega, amplitude = phi(0), sine = dphi/dtheta(0)) for a turning crank or a subharmonic response",
        }
        .into());
    }
    let mut out: Vec<ResponseBranch> = Vec::new();
    for s in &req.starts {
        check_start(req, s)?;
        let g = Some((s.amplitude, s.sine));
        let b = join(run(s.omega, g, -1.0)?, run(s.omega, g, 1.0)?);
        if !out.iter().any(|x| x.shares_end_with(&b)) {
            out.push(b);
        }
    }
    Ok(out)
}

/// A first guess at Omega: the response of the oscillator linearised about y = 0,
/// as (a_1, b_1) of y = a_1 cos(theta) + b_1 sin(theta).
pub fn linear_guess<O: ForcedOscillator>(model: &O, omega: f64) -> (f64, f64) {
    let p = model.nonlinear(0.0, 0.0, 0.0);
    let mass = 1.0 + p.da;
    let stiff = 1.0 + p.dy;
    let damp = 2.0 * model.xi() + p.dv;
    let (re, im) = (stiff - mass * omega * omega, damp * omega);
    let d = re * re + im * im;
    let f = model.forcing_at(omega);
    (f * re / d, f * im / d)
}
