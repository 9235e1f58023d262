//! Frequency responses as plain data, the same for every method and every model: branches of
//! periodic responses, their points, their events and how each ended. A point reports what
//! every response has (each degree of freedom's extremes, the stability) and the outputs and
//! limit distances its model declares, named once per response.
//!
//! ```
//! use crank_inerter::model::Linear;
//! use crank_inerter::prelude::*;
//!
//! // A linear oscillator's response: the outputs it declares, and the highest transmissibility
//! // among the branch's points.
//! let xi = 0.05;
//! let model = Linear { xi, forcing: 1.0 };
//! let req = FrcRequest { omega_min: 0.5, omega_max: 1.5, ..FrcRequest::default() };
//! let resp = harmonic_balance(&model, &req, &HbOptions::default()).unwrap();
//! assert_eq!(resp.outputs, ["tr_peak", "tr_h1"]);
//! let peak = resp.branches[0].peak().unwrap();
//! // The exact peak: TR^2 = (1 + (2 xi W)^2) / ((1 - W^2)^2 + (2 xi W)^2) is largest at
//! // W^2 = (sqrt(1 + 8 xi^2) - 1) / (4 xi^2); the points straddle it.
//! let w2 = ((1.0 + 8.0 * xi * xi).sqrt() - 1.0) / (4.0 * xi * xi);
//! let d2 = 4.0 * xi * xi * w2;
//! let exact = ((1.0 + d2) / ((1.0 - w2).powi(2) + d2)).sqrt();
//! assert!(peak.tr <= exact * (1.0 + 1e-12) && peak.tr > exact * (1.0 - 1e-4));
//! assert!((peak.omega - w2.sqrt()).abs() < 1e-2);
//! ```

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// How a rotating coordinate moves over a period (the crank angle: a crank swings, goes over a
/// dead point, or turns).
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

impl CrankMotion {
    /// The name used in files ("swinging", "over_dead_point", "turning").
    pub fn name(self) -> &'static str {
        match self {
            CrankMotion::Swinging => "swinging",
            CrankMotion::OverDeadPoint => "over_dead_point",
            CrankMotion::Turning => "turning",
        }
    }
}

/// One periodic response at one frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponsePoint {
    /// Forcing frequency Omega.
    pub omega: f64,
    /// Per degree of freedom, the largest displacement over the period.
    pub q_max: Vec<f64>,
    /// Per degree of freedom, the smallest displacement over the period.
    pub q_min: Vec<f64>,
    /// The model's declared outputs, in the order of [`FrequencyResponse::outputs`].
    pub outputs: Vec<f64>,
    /// Per declared limit: (upper end - the signal's maximum, the signal's minimum - lower end).
    pub limits: Vec<(f64, f64)>,
    /// True if every Floquet multiplier lies inside the unit circle.
    pub stable: bool,
    /// Floquet multipliers (re, im) by decreasing modulus.
    pub multipliers: Vec<(f64, f64)>,
    /// Harmonics used (HB); none for time-domain methods.
    pub harmonics: Option<usize>,
    /// HB only: share of the amplitude in the upper half of the harmonics (convergence check).
    pub tail_share: Option<f64>,
    /// Crank-angle solvers only: how the crank moves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<CrankMotion>,
    /// The solver's unknowns at this point (HB coefficients, one block of [c0, a1, b1, ...] per
    /// degree of freedom, or the shooting initial state [q(0), dq/dtheta(0)]), to restart or
    /// re-solve from it.
    pub state: Vec<f64>,
}

impl ResponsePoint {
    /// The largest displacement of the first degree of freedom (y for one).
    pub fn y_max(&self) -> f64 {
        self.q_max.first().copied().unwrap_or(f64::NAN)
    }

    /// The smallest displacement of the first degree of freedom.
    pub fn y_min(&self) -> f64 {
        self.q_min.first().copied().unwrap_or(f64::NAN)
    }

    /// The largest |q| of degree of freedom `dof` over the period.
    pub fn amplitude(&self, dof: usize) -> f64 {
        self.q_max[dof].abs().max(self.q_min[dof].abs())
    }

    /// Output k (see [`FrequencyResponse::outputs`]); NaN if the model declares fewer.
    pub fn output(&self, k: usize) -> f64 {
        self.outputs.get(k).copied().unwrap_or(f64::NAN)
    }

    /// The smallest distance to an end of any limit (infinite without limits).
    pub fn limit_distance(&self) -> f64 {
        self.limits
            .iter()
            .map(|(u, l)| u.min(*l))
            .fold(f64::INFINITY, f64::min)
    }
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
    /// The response reached the margin of a model limit (a crank's dead point): the branch
    /// stops here.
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
    /// Stability of the branch just after the event (in arclength order).
    pub stable_after: bool,
    /// False if the location did not reach its tolerance.
    pub located: bool,
    /// Why the location failed, if it did (the event then sits at the first point past it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub location_failure: Option<String>,
    /// Index of the branch point just before the event.
    pub after: usize,
    /// Neimark-Sacker points: arg(mu) / (2 pi) of the critical complex pair, the ratio of the
    /// new frequency to the forcing's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_ratio: Option<f64>,
    /// The response at the event.
    pub point: ResponsePoint,
    /// At a located branch point, the unit direction a switch to the other branch starts along
    /// ([`crate::branch::Start::Switch`]), in the solver's unknowns (the point's `state`) and
    /// Omega: the null vector of the Jacobian orthogonal to this branch's tangent (the other
    /// branch's tangent where they cross at right angles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<Vec<f64>>,
}

/// How a branch ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// It reached an end of the Omega range.
    Range,
    /// The motion came within the margin of a model limit (a dead point).
    DeadPoint,
    /// The solver failed (see the message); points before it are kept.
    Failure,
    /// A branch started at a period doubling came back onto the orbit it doubled (a branch
    /// point of the doubled problem).
    Rejoins,
    /// The branch came back through its first point: a closed curve, traced once round.
    Closed,
}

impl std::fmt::Display for EndReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EndReason::Range => "the end of the range",
            EndReason::DeadPoint => "the dead-point margin",
            EndReason::Failure => "a solver failure",
            EndReason::Rejoins => "the orbit it doubled",
            EndReason::Closed => "its own start (a closed curve)",
        })
    }
}

/// A (frequency, value) pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// Frequency.
    pub omega: f64,
    /// The value (for the first output of the isolators, TR).
    pub tr: f64,
}

/// One branch of periodic responses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseBranch {
    /// How it ended.
    pub end_reason: EndReason,
    /// Why, in words (where and what for a failure or a dead point).
    pub end_message: String,
    /// Harmonics used (the largest where HB changed H along it); none for time-domain methods.
    pub harmonics: Option<usize>,
    /// Points in arclength order.
    pub points: Vec<ResponsePoint>,
    /// Events in arclength order.
    pub events: Vec<ResponseEvent>,
    /// Forcing periods per response period: 1, or 2, 4, ... on a branch started at a period
    /// doubling (written only when not 1).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub cycle: usize,
}

fn one() -> usize {
    1
}

fn is_one(c: &usize) -> bool {
    *c == 1
}

/// Two points within this in Omega are at the same frequency (for recognising a branch traced
/// twice).
pub const SAME_OMEGA: f64 = 1e-9;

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

    /// The first and last points.
    pub(crate) fn end_points(&self) -> Vec<&ResponsePoint> {
        [self.points.first(), self.points.last()]
            .into_iter()
            .flatten()
            .collect()
    }

    /// True if the two branches share an end point (the same frequency and displacement
    /// extremes): continuation is deterministic, so they are the same branch traced from
    /// different starts.
    pub fn shares_end_with(&self, other: &ResponseBranch) -> bool {
        other.end_points().iter().any(|b| self.has_end(b))
    }

    /// True if one of the branch's ends is the point `b` (the same frequency and displacement
    /// extremes).
    pub fn has_end(&self, b: &ResponsePoint) -> bool {
        let close = |x: &[f64], y: &[f64]| {
            x.len() == y.len()
                && x.iter()
                    .zip(y)
                    .all(|(p, q)| (p - q).abs() < 1e-6 * (1.0 + p.abs()))
        };
        self.end_points().iter().any(|a| {
            (a.omega - b.omega).abs() < SAME_OMEGA
                && close(&a.q_max, &b.q_max)
                && close(&a.q_min, &b.q_min)
        })
    }

    /// The highest output k among stable responses: stable points, and the bifurcations that
    /// bound a stable part (where the stable response ends, its value is a supremum).
    pub fn peak_of(&self, k: usize) -> Option<Peak> {
        let points = self
            .points
            .iter()
            .filter(|p| p.stable)
            .map(|p| (p.omega, p.output(k)));
        let bounds = self
            .stability_bounds()
            .map(|e| (e.omega, e.point.output(k)));
        points
            .chain(bounds)
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(omega, tr)| Peak { omega, tr })
    }

    /// [`ResponseBranch::peak_of`] the first output (TR for the isolators).
    pub fn peak(&self) -> Option<Peak> {
        self.peak_of(0)
    }

    /// The largest |q| of degree of freedom `dof` over stable responses (points and the
    /// bifurcations bounding them).
    pub fn amplitude_stable(&self, dof: usize) -> f64 {
        let points = self.points.iter().filter(|p| p.stable);
        let bounds = self.stability_bounds().map(|e| &e.point);
        points
            .chain(bounds)
            .map(|p| p.amplitude(dof))
            .fold(0.0, f64::max)
    }

    /// [`ResponseBranch::amplitude_stable`] of the first degree of freedom.
    pub fn y_max_stable(&self) -> f64 {
        self.amplitude_stable(0)
    }

    /// Events where a stable part of the branch ends (fold, period doubling, Neimark-Sacker).
    pub fn stability_bounds(&self) -> impl Iterator<Item = &ResponseEvent> + Clone {
        self.events.iter().filter(|e| {
            matches!(
                e.kind,
                EventKind::Fold | EventKind::PeriodDoubling | EventKind::NeimarkSacker
            )
        })
    }

    /// The (first, last) point indices of each run of stable points.
    pub fn stable_runs(&self) -> Vec<(usize, usize)> {
        self.runs_where(|p| p.stable)
    }

    /// The (first, last) point indices of each run of points for which `keep` holds.
    pub fn runs_where(&self, keep: impl Fn(&ResponsePoint) -> bool) -> Vec<(usize, usize)> {
        let pts = &self.points;
        let mut runs = Vec::new();
        let mut i = 0;
        while i < pts.len() {
            if !keep(&pts[i]) {
                i += 1;
                continue;
            }
            let mut j = i;
            while j + 1 < pts.len() && keep(&pts[j + 1]) {
                j += 1;
            }
            runs.push((i, j));
            i = j + 1;
        }
        runs
    }

    /// The Omega intervals (lo, hi) of the stable parts, each bounded by the located event
    /// where its stability changes (or by its end point).
    pub fn stable_ranges(&self) -> Vec<(f64, f64)> {
        self.ranges_of(&self.stable_runs())
    }

    /// The Omega intervals (lo, hi) of runs of points, each bounded by the located event after
    /// the point before it and after its last point (or by its end points).
    pub fn ranges_of(&self, runs: &[(usize, usize)]) -> Vec<(f64, f64)> {
        let pts = &self.points;
        let ev_at = |after: usize| {
            self.events
                .iter()
                .find(|e| e.after == after && e.kind != EventKind::DeadPoint)
                .map(|e| e.omega)
        };
        let mut ranges = Vec::new();
        for &(i, j) in runs {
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
            // A run is monotonic in Omega between its events; the extent of its points keeps
            // it whole if it is not.
            let run = pts[i..=j].iter().map(|p| p.omega);
            let lo = run.clone().fold(a.min(c), f64::min);
            let hi = run.fold(a.max(c), f64::max);
            ranges.push((lo, hi));
        }
        ranges
    }

    /// The highest output k among all points.
    pub fn peak_all_of(&self, k: usize) -> Option<Peak> {
        self.points
            .iter()
            .filter(|p| p.output(k).is_finite())
            .max_by(|a, b| a.output(k).total_cmp(&b.output(k)))
            .map(|p| Peak {
                omega: p.omega,
                tr: p.output(k),
            })
    }

    /// The largest |q| of degree of freedom 0 on the branch.
    pub fn y_max(&self) -> f64 {
        self.points
            .iter()
            .map(|p| p.amplitude(0))
            .fold(0.0, f64::max)
    }
}

/// A whole frequency response: every branch found over the range, with the names of what its
/// points report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrequencyResponse {
    /// "hb", "shooting", ...
    pub method: String,
    /// Lower end of the Omega range.
    pub omega_min: f64,
    /// Upper end of the Omega range.
    pub omega_max: f64,
    /// Limit margin, as a share of each limit's half-width (for a crank inerter, of the crank
    /// radius: the dead-point margin, the name it is serialised under).
    #[serde(rename = "dead_point_margin")]
    pub limit_margin: f64,
    /// Names of the degrees of freedom, in the order of the points' `q_max` and `q_min`.
    pub dofs: Vec<String>,
    /// Names of the declared outputs, in the order of the points' `outputs`.
    pub outputs: Vec<String>,
    /// Names of the declared limits, in the order of the points' `limits`.
    pub limits: Vec<String>,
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
    /// Harmonics used; none for time-domain methods.
    pub harmonics: Option<usize>,
    /// Forcing periods per response period (written only when not 1).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub cycle: usize,
    /// Largest |q| of the first degree of freedom over the branch (the points' `y_max` and
    /// `y_min` are signed).
    pub abs_y_max: f64,
    /// Highest first output (TR) among stable points.
    pub peak: Option<Peak>,
    /// Highest first output among all points.
    pub peak_all: Option<Peak>,
    /// The events, each with its frequency and the values there.
    pub events: Vec<EventSummary>,
}

/// An event in a summary: kind, frequency, stability after, and every value of the response
/// there by name (the outputs, `<dof>_max` and `<dof>_min`, and for the isolators `tr` and
/// `y_max`, `y_min`).
#[derive(Debug, Clone, Serialize)]
pub struct EventSummary {
    /// The kind.
    pub kind: EventKind,
    /// Frequency.
    pub omega: f64,
    /// Stability just after the event.
    pub stable_after: bool,
    /// False if the location did not reach its tolerance.
    pub located: bool,
    /// Why the location failed, if it did (the event then sits at the first point past it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub location_failure: Option<String>,
    /// Index of the branch point just before it.
    pub after: usize,
    /// Neimark-Sacker points: the frequency ratio arg(mu) / (2 pi).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frequency_ratio: Option<f64>,
    /// The values by name.
    #[serde(flatten)]
    pub values: BTreeMap<String, f64>,
}

impl FrequencyResponse {
    /// The values of a point by name: each output, `<dof>_max` and `<dof>_min` for each degree
    /// of freedom, and `tr` for the first output.
    pub fn named_values(&self, p: &ResponsePoint) -> BTreeMap<String, f64> {
        let mut v = BTreeMap::new();
        for (name, x) in self.outputs.iter().zip(&p.outputs) {
            v.insert(name.clone(), *x);
        }
        if let Some(first) = p.outputs.first() {
            v.insert("tr".into(), *first);
        }
        for (i, d) in self.dofs.iter().enumerate() {
            v.insert(format!("{d}_max"), p.q_max[i]);
            v.insert(format!("{d}_min"), p.q_min[i]);
        }
        v
    }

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
                    cycle: b.cycle,
                    abs_y_max: b.y_max(),
                    peak: b.peak(),
                    peak_all: b.peak_all_of(0),
                    events: b
                        .events
                        .iter()
                        .map(|e| EventSummary {
                            kind: e.kind,
                            omega: e.omega,
                            stable_after: e.stable_after,
                            located: e.located,
                            location_failure: e.location_failure.clone(),
                            after: e.after,
                            frequency_ratio: e.frequency_ratio,
                            values: self.named_values(&e.point),
                        })
                        .collect(),
                })
                .collect(),
        }
    }

    /// The index of a declared output by name.
    pub fn output_index(&self, name: &str) -> Option<usize> {
        self.outputs.iter().position(|o| o == name)
    }
}
