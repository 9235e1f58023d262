//! The families of steady motions of a crank isolator design, each with what the design's
//! limits care about: its stable bands, peak TR, stroke, dead-point clearance and inerter
//! force. Swinging families of period one and their period-2 and period-4 branches come from
//! shooting in Y with branch switching at the period doublings; every other family (over a
//! dead point, turning, a subharmonic swing on no switched branch) from shooting in the crank
//! angle, seeded by a steady motion that a census or the rig test reached and no family yet
//! lists. The rig test's attractors are matched against them: an attractor no family lists is
//! one the design evaluation does not see.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::rig::{RigAttractor, RigLimit, RigLimits, RigTest};
use crate::model::isolator_outputs::{INERTER_FORCE, TR_PEAK};
use crate::model::CrankAngleIsolator;
use crate::numeric::Num;
use crate::periodic::phi_shooting;
use crate::periodic::{FrcRequest, StartPoint};
use crate::response::{CrankMotion, ResponseBranch};
use crate::shooting::{ShootingError, ShootingOptions};

/// One family of steady motions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Family {
    /// How the crank moves on it.
    pub motion: CrankMotion,
    /// Forcing periods per cycle.
    pub period: usize,
    /// Whole turns per cycle (0 unless turning).
    pub turns: i32,
    /// How it was traced.
    pub method: String,
    /// The frequency ranges over which it is stable (Hz).
    pub stable_hz: Vec<(f64, f64)>,
    /// Highest TR over its stable points, and where (Hz); None if no point is stable.
    pub peak_tr: Option<(f64, f64)>,
    /// Largest |y| over its stable points (m).
    pub stroke: Option<f64>,
    /// Smallest dead-point distance over its stable points (m; 0 for a turning crank).
    pub clearance: Option<f64>,
    /// Largest inerter force over its stable points (N).
    pub force: Option<f64>,
    /// How each of its branches ended.
    pub ends: Vec<String>,
    /// The family as (Hz, TR, stable) points, branch after branch.
    pub curve: Vec<Vec<(f64, f64, bool)>>,
}

/// Units of the report: the crank radius (m), the spring (N/m) and Hz per unit of Omega.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// Crank radius r (m).
    pub r: f64,
    /// Stiffness k (N/m).
    pub k: f64,
    /// Hz per unit of Omega.
    pub hz: f64,
}

/// The swinging families of a response traced in Y (by shooting, with the switched branches
/// of period 2 and 4), one per period.
pub fn swinging(branches: &[ResponseBranch], s: Scale, method: &str) -> Vec<Family> {
    let mut periods: Vec<usize> = branches.iter().map(|b| b.cycle).collect();
    periods.sort_unstable();
    periods.dedup();
    periods
        .into_iter()
        .map(|period| {
            let of: Vec<&ResponseBranch> = branches.iter().filter(|b| b.cycle == period).collect();
            from_branches(&of, (CrankMotion::Swinging, period, 0), s, method)
        })
        .collect()
}

/// The family of the given kind (motion, period, turns) made of these branches, its measures
/// over their stable points.
pub fn from_branches(
    of: &[&ResponseBranch],
    (motion, period, turns): (CrankMotion, usize, i32),
    s: Scale,
    method: &str,
) -> Family {
    let stable = || of.iter().flat_map(|b| &b.points).filter(|p| p.stable);
    let some = |v: f64| v.is_finite().then_some(v);
    let peak_tr = stable()
        .max_by(|a, b| a.output(TR_PEAK).total_cmp(&b.output(TR_PEAK)))
        .map(|p| (p.output(TR_PEAK), p.omega * s.hz));
    let stroke = stable()
        .map(|p| s.r * p.y_max().abs().max(p.y_min().abs()))
        .fold(f64::NEG_INFINITY, f64::max);
    let clearance = stable()
        .filter_map(|p| p.limits.first().map(|l| s.r * l.0.min(l.1).max(0.0)))
        .fold(f64::INFINITY, f64::min);
    let force = stable()
        .map(|p| s.k * s.r * p.output(INERTER_FORCE))
        .fold(f64::NEG_INFINITY, f64::max);
    Family {
        motion,
        period,
        turns,
        method: method.to_owned(),
        stable_hz: of
            .iter()
            .flat_map(|b| b.stable_ranges())
            .map(|(a, b)| (a * s.hz, b * s.hz))
            .collect(),
        peak_tr,
        stroke: some(stroke),
        clearance: some(clearance),
        force: some(force),
        ends: of.iter().map(|b| b.end_message.clone()).collect(),
        curve: of
            .iter()
            .map(|b| {
                b.points
                    .iter()
                    .map(|p| (p.omega * s.hz, p.output(TR_PEAK), p.stable))
                    .collect()
            })
            .collect(),
    }
}

/// The TR of each of a family's stable parts at `hz`: more than one where stable parts coexist
/// (on either side of a fold, or on two branches), none where it is not stable or not traced.
/// Each part gives its linear interpolant between the stable points either side of `hz` and the
/// quadratic ones through a third stable neighbour on either side, whose spread is the
/// interpolation's own error (near an anti-resonance TR bends sharply between points).
fn stable_trs_at(f: &Family, hz: f64) -> impl Iterator<Item = f64> + '_ {
    f.curve.iter().flat_map(move |c| {
        let between = move |i: &usize| {
            let ((a, _, sa), (b, _, sb)) = (c[*i], c[*i + 1]);
            (a - hz) * (b - hz) <= 0.0 && sa && sb
        };
        (0..c.len().saturating_sub(1))
            .filter(between)
            .flat_map(move |i| {
                let ((a, ta, _), (b, tb, _)) = (c[i], c[i + 1]);
                let linear = match b == a {
                    true => ta,
                    false => ta + (tb - ta) * (hz - a) / (b - a),
                };
                let third = |k: Option<usize>| {
                    let (x, t, stable) = c[k.filter(|&k| k < c.len())?];
                    stable
                        .then(|| quadratic([(x, t), (a, ta), (b, tb)], hz))
                        .flatten()
                };
                let quadratics = [third(i.checked_sub(1)), third(Some(i + 2))];
                let values = std::iter::once(Some(linear)).chain(quadratics);
                values.flatten()
            })
    })
}

/// The quadratic through three points at x (None if two share their abscissa).
fn quadratic(p: [(f64, f64); 3], x: f64) -> Option<f64> {
    let [(x0, y0), (x1, y1), (x2, y2)] = p;
    if x0 == x1 || x1 == x2 || x0 == x2 {
        return None;
    }
    let d01 = (y1 - y0) / (x1 - x0);
    let d12 = (y2 - y1) / (x2 - x1);
    let d012 = (d12 - d01) / (x2 - x0);
    Some(y0 + d01 * (x - x0) + d012 * (x - x0) * (x - x1))
}

/// True if a family of the same kind is stable at `hz` with the attractor's TR there (to 2 % of
/// one of its interpolants between continuation points).
pub fn lists(families: &[Family], hz: f64, a: &RigAttractor) -> bool {
    a.motion
        .is_some_and(|m| listed_kind(families, hz, (m, a.period, a.turns), a.tr))
}

fn listed_kind(
    families: &[Family],
    hz: f64,
    (motion, period, turns): (CrankMotion, usize, i32),
    tr: f64,
) -> bool {
    families.iter().any(|f| {
        motion == f.motion
            && period == f.period
            // Y(phi) is even: a turning family lists its mirror image too.
            && turns.abs() == f.turns.abs()
            && stable_trs_at(f, hz).any(|t| (t - tr).abs() <= 0.02 * tr)
    })
}

/// One attractor of the rig test that no family lists.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Unlisted {
    /// Frequency (Hz).
    pub hz: f64,
    /// The attractor.
    pub attractor: RigAttractor,
}

/// The rig test's attractors that no family lists.
pub fn unlisted(families: &[Family], rig: &RigTest) -> Vec<Unlisted> {
    rig.points
        .iter()
        .flat_map(|p| {
            p.attractors
                .iter()
                .filter(|a| !lists(families, p.hz, a))
                .map(|a| Unlisted {
                    hz: p.hz,
                    attractor: a.clone(),
                })
        })
        .collect()
}

/// A family that could not be traced: from where, to what period, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceFailure {
    /// Where it was to start (Hz): the seed's or the period doubling's frequency.
    pub hz: Option<f64>,
    /// The period it was to have.
    pub period: usize,
    /// Why it could not be traced.
    pub reason: String,
}

/// Families traced and those that could not be.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Traced {
    /// The families.
    pub families: Vec<Family>,
    /// What could not be traced.
    pub failures: Vec<TraceFailure>,
}

/// A steady motion to seed a family from: where it was reached (Hz) and the attractor.
#[derive(Debug, Clone, PartialEq)]
pub struct Seed {
    /// Frequency (Hz).
    pub hz: f64,
    /// How the crank moves.
    pub motion: CrankMotion,
    /// Forcing periods per cycle.
    pub period: usize,
    /// Whole turns per cycle.
    pub turns: i32,
    /// TR there.
    pub tr: f64,
    /// The state (phi, dphi/dtheta) at phase 0.
    pub state: Vec<f64>,
}

/// Shooting options for the seeded families: a report of stable bands and limits, so 1e-9
/// tolerances (integration and Newton), 1024 samples a period and at most 800 points a branch
/// (the defaults are for events to 1e-10).
fn seeded_options() -> ShootingOptions {
    let mut opts = ShootingOptions {
        rtol: 1e-9,
        atol: 1e-10,
        samples: 1024,
        ..ShootingOptions::default()
    };
    opts.continuation.max_points = 800;
    opts.continuation.residual_tol = 1e-9;
    opts
}

/// Traces by shooting in the crank angle, over `band` (non-dimensional), the family through
/// each seed that no family of `known` (nor one traced before it) lists, at most `limit` of
/// them; returns the families traced and the seeds whose tracing failed, with why. Works in
/// rounds: each traces, in parallel, one unlisted seed of each kind (motion, period, turns up
/// to sign), then drops the seeds the new families list.
pub fn seeded(
    model: &CrankAngleIsolator,
    seeds: &[Seed],
    known: &[Family],
    band: (f64, f64),
    s: Scale,
    limit: usize,
) -> (Vec<Family>, Vec<(Seed, String)>) {
    let in_band = |x: &&Seed| {
        let omega = x.hz / s.hz;
        omega > band.0 && omega < band.1
    };
    let mut open: Vec<Seed> = seeds.iter().filter(in_band).cloned().collect();
    let (mut traced, mut failed): (Vec<Family>, Vec<(Seed, String)>) = (Vec::new(), Vec::new());
    loop {
        let all: Vec<Family> = known.iter().chain(&traced).cloned().collect();
        open.retain(|x| !listed_kind(&all, x.hz, (x.motion, x.period, x.turns), x.tr));
        let mut round: Vec<Seed> = Vec::new();
        for x in &open {
            let kind = |y: &Seed| (y.motion, y.period, y.turns.abs());
            if !round.iter().any(|y| kind(y) == kind(x)) && traced.len() + round.len() < limit {
                round.push(x.clone());
            }
        }
        if round.is_empty() {
            break;
        }
        open.retain(|x| !round.contains(x));
        let results: Vec<(Seed, Result<Option<Family>, ShootingError>)> = round
            .into_par_iter()
            .map(|x| {
                let r = trace_seed(model, &x, band, s);
                (x, r)
            })
            .collect();
        for (x, r) in results {
            match r {
                Ok(Some(f)) => traced.push(f),
                Ok(None) => failed.push((x, "no branch through the seed".into())),
                Err(e) => failed.push((x, e.to_string())),
            }
        }
    }
    (traced, failed)
}

/// The family through one seed by shooting in the crank angle over `band` (None if the
/// continuation found no branch through it).
fn trace_seed(
    model: &CrankAngleIsolator,
    seed: &Seed,
    band: (f64, f64),
    s: Scale,
) -> Result<Option<Family>, ShootingError> {
    let req = FrcRequest {
        omega_min: band.0,
        omega_max: band.1,
        limit_margin: 0.0,
        starts: vec![StartPoint {
            omega: seed.hz / s.hz,
            amplitude: seed.state[0],
            sine: seed.state[1],
        }],
    };
    let r = phi_shooting(model, &req, &seeded_options(), seed.turns, seed.period)?;
    if r.branches.is_empty() {
        return Ok(None);
    }
    let of: Vec<&ResponseBranch> = r.branches.iter().collect();
    let method = format!(
        "shooting in the crank angle from a steady motion at {} Hz",
        Num(seed.hz)
    );
    Ok(Some(from_branches(
        &of,
        (seed.motion, seed.period, seed.turns),
        s,
        &method,
    )))
}

/// What the design's limits say when every family counts: the worst of each measure over all
/// families' stable points, which family gives it, and the limits broken.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// Highest stable TR over all families, where (Hz), and the family's index.
    pub peak_tr: Option<(f64, f64, usize)>,
    /// Largest stroke (m) and its family.
    pub stroke: Option<(f64, usize)>,
    /// Smallest clearance (m) and its family.
    pub clearance: Option<(f64, usize)>,
    /// Largest inerter force (N) and its family.
    pub force: Option<(f64, usize)>,
    /// The limits broken (peak_tr: above the period-one peak the optimiser reports).
    pub broken: Vec<RigLimit>,
}

/// The verdict over `families` against the limits (and the reported peak) of `limits`.
pub fn verdict(families: &[Family], limits: &RigLimits) -> Verdict {
    let best = |key: &dyn Fn(&Family) -> Option<f64>, larger: bool| {
        families
            .iter()
            .enumerate()
            .filter_map(|(i, f)| key(f).map(|v| (v, i)))
            .max_by(|a, b| match larger {
                true => a.0.total_cmp(&b.0),
                false => b.0.total_cmp(&a.0),
            })
    };
    let peak = best(&|f| f.peak_tr.map(|p| p.0), true);
    let peak_tr = peak.and_then(|(v, i)| families[i].peak_tr.map(|p| (v, p.1, i)));
    let stroke = best(&|f| f.stroke, true);
    let clearance = best(&|f| f.clearance, false);
    let force = best(&|f| f.force, true);
    let mut broken = Vec::new();
    if stroke.is_some_and(|s| s.0 > limits.stroke_max) {
        broken.push(RigLimit::Stroke);
    }
    if clearance.is_some_and(|c| c.0 < limits.dead_point_margin) {
        broken.push(RigLimit::DeadPoint);
    }
    if force.is_some_and(|f| f.0 > limits.force_max) {
        broken.push(RigLimit::Force);
    }
    if peak_tr.is_some_and(|p| p.0 > limits.peak_tr * (1.0 + 1e-6)) {
        broken.push(RigLimit::PeakTr);
    }
    Verdict {
        peak_tr,
        stroke,
        clearance,
        force,
        broken,
    }
}
