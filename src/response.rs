//! Frequency responses as plain data, the same for every method (harmonic balance, shooting):
//! branches of periodic responses, their points, their events and how each ended.

use serde::{Deserialize, Serialize};

/// How TR is defined for a non-sinusoidal response.
///
/// `tr_peak` = max over a period of |F_T| / F_e (the figure's and the summary's TR);
/// `tr_h1` = amplitude of the first harmonic of F_T over F_e.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponsePoint {
    /// Forcing frequency Omega.
    pub omega: f64,
    /// Peak transmissibility max |F_T| / F_e (eqs 33-34).
    pub tr_peak: f64,
    /// First-harmonic transmissibility |F_T,1| / F_e.
    pub tr_h1: f64,
    /// Largest displacement over the period.
    pub y_max: f64,
    /// Smallest displacement over the period.
    pub y_min: f64,
    /// Distance from y_max to the upper dead point (None without a stroke limit).
    pub upper_dead_point_distance: Option<f64>,
    /// Distance from y_min to the lower dead point (None without a stroke limit).
    pub lower_dead_point_distance: Option<f64>,
    /// Peak of |F_I| over the period, the inerter force (non-dimensional, eq 33's inertia part).
    pub inerter_force_peak: f64,
    /// True if every Floquet multiplier lies inside the unit circle.
    pub stable: bool,
    /// Floquet multipliers (re, im) by decreasing modulus.
    pub multipliers: Vec<(f64, f64)>,
    /// Harmonics used (HB) or 0 (time-domain methods).
    pub harmonics: usize,
    /// HB only: share of the amplitude in the upper half of the harmonics (convergence check).
    pub tail_share: Option<f64>,
    /// Crank-angle solvers only: how the crank moves (None for the slider coordinate Y, where
    /// the crank always swings on one side of the dead points).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<CrankMotion>,
    /// The solver's unknowns at this point (HB coefficients [c0, a1, b1, ...] or the shooting
    /// initial state [y(0), dy/dtheta(0)]), to restart or re-solve from it.
    pub state: Vec<f64>,
}

/// How the crank moves over a period of a periodic response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrankMotion {
    /// It swings back and forth on one side of the dead points (what Y describes).
    Swinging,
    /// It swings back over a dead point: the slider reaches the end of its stroke and reverses
    /// while the crank goes on, then comes back.
    OverDeadPoint,
    /// It turns whole turns per period: the slider reverses twice per turn.
    Turning,
}

/// The kinds of events on a branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// Saddle-node fold: a real multiplier through +1.
    Fold,
    /// Period doubling: a real multiplier through -1.
    PeriodDoubling,
    /// Neimark-Sacker: a complex pair leaves the unit circle.
    NeimarkSacker,
    /// Simple branch point.
    BranchPoint,
    /// The response reached the dead-point margin: the branch stops here.
    DeadPoint,
    /// Stability changed between two points with no bifurcation located there.
    StabilityChange,
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EventKind::Fold => "fold",
            EventKind::PeriodDoubling => "period doubling",
            EventKind::NeimarkSacker => "Neimark-Sacker",
            EventKind::BranchPoint => "branch point",
            EventKind::DeadPoint => "dead-point margin",
            EventKind::StabilityChange => "stability change",
        })
    }
}

/// An event on a branch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseEvent {
    /// The kind.
    pub kind: EventKind,
    /// Frequency.
    pub omega: f64,
    /// Peak transmissibility there.
    pub tr: f64,
    /// Largest displacement there.
    pub y_max: f64,
    /// Smallest displacement there.
    pub y_min: f64,
    /// Stability of the branch just after the event (in arclength order).
    pub stable_after: bool,
    /// False if the location did not reach its tolerance.
    pub located: bool,
    /// Index of the branch point just before the event.
    pub after: usize,
    /// The solver's unknowns at the event (as [`ResponsePoint::state`]); not serialised.
    #[serde(skip)]
    pub state: Vec<f64>,
}

/// How a branch ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// It reached an end of the Omega range.
    Range,
    /// The motion came within the margin of a dead point.
    DeadPoint,
    /// The solver failed (see the message); points before it are kept.
    Failure,
}

impl std::fmt::Display for EndReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EndReason::Range => "the end of the range",
            EndReason::DeadPoint => "the dead-point margin",
            EndReason::Failure => "a solver failure",
        })
    }
}

/// A (frequency, TR) pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// Frequency.
    pub omega: f64,
    /// Transmissibility (tr_peak).
    pub tr: f64,
}

/// One branch of periodic responses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseBranch {
    /// How it ended.
    pub end_reason: EndReason,
    /// Why, in words (where and what for a failure or a dead point).
    pub end_message: String,
    /// Harmonics used (0 for time-domain methods).
    pub harmonics: usize,
    /// Points in arclength order.
    pub points: Vec<ResponsePoint>,
    /// Events in arclength order.
    pub events: Vec<ResponseEvent>,
}

impl ResponseBranch {
    /// The same branch in the opposite order (events re-indexed, stability after re-read).
    pub fn reversed(mut self) -> Self {
        let n = self.points.len();
        self.points.reverse();
        self.events.reverse();
        for e in &mut self.events {
            e.after = (n.saturating_sub(2)).saturating_sub(e.after);
            if e.kind != EventKind::DeadPoint {
                if let Some(p) = self.points.get(e.after + 1) {
                    e.stable_after = p.stable;
                }
            }
        }
        self
    }

    /// The (Omega, TR) of the first and last points.
    pub fn ends(&self) -> Vec<(f64, f64)> {
        [self.points.first(), self.points.last()]
            .into_iter()
            .flatten()
            .map(|p| (p.omega, p.tr_peak))
            .collect()
    }

    /// True if the two branches share an end point: continuation is deterministic, so they are
    /// the same branch (traced from different starts).
    pub fn shares_end_with(&self, other: &ResponseBranch) -> bool {
        self.ends().iter().any(|a| {
            other
                .ends()
                .iter()
                .any(|b| (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-6 * (1.0 + a.1.abs()))
        })
    }

    /// The highest tr_peak among stable responses: stable points, and the bifurcations that
    /// bound a stable part (where the stable response ends, its TR is a supremum).
    pub fn peak(&self) -> Option<Peak> {
        let points = self
            .points
            .iter()
            .filter(|p| p.stable)
            .map(|p| (p.omega, p.tr_peak));
        let bounds = self.stability_bounds().map(|e| (e.omega, e.tr));
        points
            .chain(bounds)
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(omega, tr)| Peak { omega, tr })
    }

    /// The largest |y| over stable responses (points and the bifurcations bounding them).
    pub fn y_max_stable(&self) -> f64 {
        let points = self
            .points
            .iter()
            .filter(|p| p.stable)
            .map(|p| (p.y_max, p.y_min));
        let bounds = self.stability_bounds().map(|e| (e.y_max, e.y_min));
        points
            .chain(bounds)
            .map(|(a, b)| a.abs().max(b.abs()))
            .fold(0.0, f64::max)
    }

    /// Events where a stable part of the branch ends (fold, period doubling, Neimark-Sacker).
    fn stability_bounds(&self) -> impl Iterator<Item = &ResponseEvent> + Clone {
        self.events.iter().filter(|e| {
            matches!(
                e.kind,
                EventKind::Fold | EventKind::PeriodDoubling | EventKind::NeimarkSacker
            )
        })
    }

    /// The Omega intervals (lo, hi) of the stable parts, each bounded by the located event
    /// where its stability changes (or by its end point).
    pub fn stable_ranges(&self) -> Vec<(f64, f64)> {
        let pts = &self.points;
        let ev_at = |after: usize| {
            self.events
                .iter()
                .find(|e| e.after == after && e.kind != EventKind::DeadPoint)
                .map(|e| e.omega)
        };
        let mut ranges = Vec::new();
        let mut i = 0;
        while i < pts.len() {
            if !pts[i].stable {
                i += 1;
                continue;
            }
            let mut j = i;
            while j + 1 < pts.len() && pts[j + 1].stable {
                j += 1;
            }
            let a = if i > 0 {
                ev_at(i - 1).unwrap_or(pts[i].omega)
            } else {
                pts[i].omega
            };
            let c = if j + 1 < pts.len() {
                ev_at(j).unwrap_or(pts[j].omega)
            } else {
                pts[j].omega
            };
            ranges.push((a.min(c), a.max(c)));
            i = j + 1;
        }
        ranges
    }

    /// The highest tr_peak among all points.
    pub fn peak_all(&self) -> Option<Peak> {
        peak(self.points.iter())
    }

    /// The largest |y| on the branch.
    pub fn y_max(&self) -> f64 {
        self.points
            .iter()
            .map(|p| p.y_max.abs().max(p.y_min.abs()))
            .fold(0.0, f64::max)
    }
}

fn peak<'a>(points: impl Iterator<Item = &'a ResponsePoint>) -> Option<Peak> {
    points
        .max_by(|a, b| a.tr_peak.total_cmp(&b.tr_peak))
        .map(|p| Peak {
            omega: p.omega,
            tr: p.tr_peak,
        })
}

/// A whole frequency response: every branch found over the range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrequencyResponse {
    /// "hb" or "shooting".
    pub method: String,
    /// Lower end of the Omega range.
    pub omega_min: f64,
    /// Upper end of the Omega range.
    pub omega_max: f64,
    /// Dead-point margin, as a fraction of the crank radius (the one-sided stroke).
    pub dead_point_margin: f64,
    /// The branches.
    pub branches: Vec<ResponseBranch>,
}

/// The JSON summary of a frequency response (`crank frc --json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// One entry per branch.
    pub branches: Vec<BranchSummary>,
}

/// The summary of one branch.
#[derive(Debug, Clone, Serialize)]
pub struct BranchSummary {
    /// "range", "dead_point" or "failure".
    pub end_reason: EndReason,
    /// Why it ended, in words.
    pub end_message: String,
    /// Number of points.
    pub points: usize,
    /// Harmonics used.
    pub harmonics: usize,
    /// Largest |y| over the branch (the points' `y_max` and `y_min` are signed).
    pub abs_y_max: f64,
    /// Highest TR among stable points.
    pub peak: Option<Peak>,
    /// Highest TR among all points.
    pub peak_all: Option<Peak>,
    /// The events.
    pub events: Vec<ResponseEvent>,
}

impl FrequencyResponse {
    /// The summary printed by `--json`.
    pub fn summary(&self) -> Summary {
        Summary {
            branches: self
                .branches
                .iter()
                .map(|b| BranchSummary {
                    end_reason: b.end_reason,
                    end_message: b.end_message.clone(),
                    points: b.points.len(),
                    harmonics: b.harmonics,
                    abs_y_max: b.y_max(),
                    peak: b.peak(),
                    peak_all: b.peak_all(),
                    events: b.events.clone(),
                })
                .collect(),
        }
    }
}
