//! The shooting check of the families an evaluation traced in the crank angle (with
//! `motions = "all"`: the turning crank, the motions over a dead point): each HB branch with a
//! counted point traced again by shooting in the crank angle from it, and the HB's interior
//! critical points solved again by shooting at their frequencies. The stable ranges are
//! reported as their union (sorted, those that meet or overlap joined, from any branch: a
//! closed curve's are split where its trace began).

use super::design::Worst;
use super::StudyError;
use crate::branch::{trace_through, BranchRequest, Start};
use crate::continuation::{self, ContinuationOptions};
use crate::hb::phi::phase_zero_state;
use crate::model::{CrankAngleIsolator, NondimIsolator};
use crate::optimise::evaluate::{counted_runs, CriticalKind, Family};
use crate::optimise::Evaluation;
use crate::periodic::FrcRequest;
use crate::response::{EventKind, ResponseBranch};
use crate::shooting::crank_angle::{PhiShooting, PhiShootingSolver};
use crate::shooting::ShootingOptions;

/// The share of a stable range by which a motion over a dead point is shot beyond it on either
/// side: enough for the fold or stability change that ends it, without tracing the family
/// where its multipliers grow so large that single shooting stalls (tests/subharmonic.rs).
const BEYOND_STABLE: f64 = 0.05;

/// Takes the family's stable motions by shooting into `worst` (TR, stroke and force: a motion
/// in the crank angle goes over a dead point, so its clearance is no limit of it) and returns
/// what shooting found of the family: the union of its stable ranges (Omega), from a counted
/// point ([`counted_runs`]) of each HB branch of `branches` that has one (none: no ranges,
/// nothing shot), and its highest stable TR. A turning crank is traced over the band; a motion over a dead point
/// over its stable range and [`BEYOND_STABLE`] beyond.
pub(super) fn shoot_family(
    e: &Evaluation,
    (family, branches): (Family, &[ResponseBranch]),
    (model, req, opts): (&NondimIsolator, &FrcRequest, &ShootingOptions),
    worst: &mut Worst,
) -> Result<Shot, StudyError> {
    let phi = CrankAngleIsolator::new(model).map_err(|er| StudyError::solver("crank angle", er))?;
    // The inerter force peaks sharply where the crank passes a dead point: four times the
    // samples, so the sampled peak (parabola-refined) is good to 1e-7.
    let opts = &ShootingOptions {
        samples: 4 * opts.samples,
        ..opts.clone()
    };
    let turns = family.turns();
    let mut ranges = Vec::new();
    let mut taken = Taken { worst, peak: None };
    let mut unconfirmed = Vec::new();
    for b in branches {
        let range = match family {
            Family::OverDeadPoint => shot_range(b, req),
            _ => (req.omega_min, req.omega_max),
        };
        let shape = (turns, b.cycle.max(1));
        match shoot_branch(&phi, (family, b), shape, (range, opts)) {
            Ok(Some(b)) => {
                let runs = counted_runs(&b, family);
                take_stable(&b, &runs, &mut taken);
                ranges.extend(b.ranges_of(&runs));
            }
            Ok(None) => {}
            Err(omega) => unconfirmed.push(omega),
        }
    }
    shoot_interior(e, family, &phi, opts, &mut taken);
    Ok(Shot {
        stable: joined(ranges),
        peak_tr: taken.peak,
        unconfirmed,
    })
}

/// The branch `b` of `family` traced again by shooting in the crank angle (with `turns` and
/// `cycle`) over `range`, from the first of its counted points ([`counted_runs`]) that shooting
/// converges from: the middle one, then those a quarter and three quarters along. None if it
/// has no counted point; the middle one's Omega if shooting converges from none.
fn shoot_branch(
    phi: &CrankAngleIsolator,
    (family, b): (Family, &ResponseBranch),
    (turns, cycle): (i32, usize),
    ((omega_min, omega_max), opts): ((f64, f64), &ShootingOptions),
) -> Result<Option<ResponseBranch>, f64> {
    let stable: Vec<_> = counted_runs(b, family)
        .into_iter()
        .flat_map(|(i, j)| &b.points[i..=j])
        .collect();
    let Some(middle) = stable.get(stable.len() / 2) else {
        return Ok(None);
    };
    let n = stable.len();
    let request = BranchRequest {
        omega_min,
        omega_max,
        margin: 0.0,
        max_points: None,
    };
    let solver =
        PhiShootingSolver::new(phi, turns, cycle, opts.clone()).map_err(|_| middle.omega)?;
    for p in [n / 2, n / 4, 3 * n / 4].map(|i| stable[i]) {
        let [phi0, rate] = phase_zero_state(&p.state, turns, cycle);
        let start = Start::Guess {
            omega: p.omega,
            amplitude: phi0,
            sine: rate,
        };
        // The start's branch alone (the driver would also start swings at the range's ends).
        if let Ok(shot) = trace_through(&solver, &start, &request) {
            return Ok(Some(shot));
        }
    }
    Err(middle.omega)
}

/// What shooting found of one family: its stable ranges (Omega), highest stable TR (None if
/// nothing was shot) and the branches it could not shoot.
pub(super) struct Shot {
    pub stable: Vec<(f64, f64)>,
    pub peak_tr: Option<f64>,
    /// The Omega of each HB branch with a stable point from which shooting converged at none
    /// of the points tried.
    pub unconfirmed: Vec<f64>,
}

/// The study's worst values, and the family's own peak TR.
struct Taken<'a> {
    worst: &'a mut Worst,
    peak: Option<f64>,
}

impl Taken<'_> {
    fn take(&mut self, p: &crate::response::ResponsePoint) {
        self.worst.take_in_crank_angle(p);
        let tr = p.output(crate::model::isolator_outputs::TR_PEAK);
        self.peak = Some(self.peak.map_or(tr, |v| v.max(tr)));
    }
}

/// The Omega range over which a motion over a dead point is shot: its HB branch's stable
/// ranges, widened by [`BEYOND_STABLE`] of their span on either side, inside the request's.
fn shot_range(b: &ResponseBranch, req: &FrcRequest) -> (f64, f64) {
    let stable = b.ranges_of(&counted_runs(b, Family::OverDeadPoint));
    if stable.is_empty() {
        return (req.omega_min, req.omega_max);
    }
    let lo = stable.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
    let hi = stable.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max);
    let pad = BEYOND_STABLE * (hi - lo).max(1e-3 * hi);
    ((lo - pad).max(req.omega_min), (hi + pad).min(req.omega_max))
}

/// Takes the points of a shooting branch's counted runs and the bifurcations that end them.
fn take_stable(b: &ResponseBranch, runs: &[(usize, usize)], taken: &mut Taken) {
    for &(i, j) in runs {
        for p in &b.points[i..=j] {
            taken.take(p);
        }
    }
    let ends = |after: usize| runs.iter().any(|&(i, j)| after + 1 == i || after == j);
    let bounding = b.events.iter().filter(|ev| {
        matches!(
            ev.kind,
            EventKind::Fold | EventKind::PeriodDoubling | EventKind::NeimarkSacker
        ) && !ev.point.state.is_empty()
            && ends(ev.after)
    });
    for ev in bounding {
        taken.take(&ev.point);
    }
}

/// Shooting solutions at the HB's interior critical points of the family, each from the HB
/// orbit's state at phase 0 (between continuation points the shooting branch is sampled).
fn shoot_interior(
    e: &Evaluation,
    family: Family,
    phi: &CrankAngleIsolator,
    opts: &ShootingOptions,
    taken: &mut Taken,
) {
    let copts = ContinuationOptions {
        max_iterations: 20,
        ..Default::default()
    };
    let interior = e
        .candidates
        .iter()
        .filter(|c| c.family == family && c.kind == CriticalKind::Interior);
    for c in interior {
        let n = c.z.len() - 1;
        let mut s = phase_zero_state(&c.z[..n], c.turns, c.cycle).to_vec();
        let mut ps = PhiShooting::new(phi, c.turns, opts.clone()).with_cycle(c.cycle);
        if continuation::newton(&mut ps, &mut s, c.omega, &copts).is_ok() {
            if let Ok(p) = ps.outputs(&s, c.omega) {
                if p.stable {
                    taken.take(&p);
                }
            }
        }
    }
}

/// The ranges sorted, those that meet or overlap joined.
fn joined(mut ranges: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    ranges.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (a, b) in ranges {
        match out.last_mut() {
            Some(last) if a <= last.1 => last.1 = last.1.max(b),
            _ => out.push((a, b)),
        }
    }
    out
}
