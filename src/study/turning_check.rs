//! The shooting check of a turning crank (with `motions = "all"`): the evaluation's turning
//! family traced again by shooting in the crank angle, from a stable point of the HB's, and
//! the HB's interior critical points solved again by shooting at their frequencies. The
//! stable ranges are reported as their union (sorted, those that meet or overlap joined, from
//! any branch: a closed curve's are split where its trace began).

use super::design::Worst;
use super::StudyError;
use crate::continuation::{self, ContinuationOptions};
use crate::hb::phi::phase_zero_state;
use crate::model::{CrankAngleIsolator, NondimIsolator};
use crate::optimise::evaluate::CriticalKind;
use crate::optimise::Evaluation;
use crate::periodic::{FrcRequest, StartPoint};
use crate::response::{EventKind, FrequencyResponse};
use crate::shooting::crank_angle::PhiShooting;
use crate::shooting::ShootingOptions;

/// Takes the turning family by shooting into `worst` (TR, stroke and force; a turning crank's
/// clearance is no limit of it) and returns the union of its stable ranges (Omega), from a
/// stable point of each HB branch that has one (none: no ranges, nothing shot).
pub(super) fn shoot_turning(
    e: &Evaluation,
    turning: &FrequencyResponse,
    (model, req, opts): (&NondimIsolator, &FrcRequest, &ShootingOptions),
    worst: &mut Worst,
) -> Result<Vec<(f64, f64)>, StudyError> {
    let phi = CrankAngleIsolator::new(model).map_err(|er| StudyError::solver("turning", er))?;
    // The inerter force of a turn peaks sharply where the crank passes a dead point: four
    // times the samples, so the sampled peak (parabola-refined) is good to 1e-7.
    let opts = &ShootingOptions {
        samples: 4 * opts.samples,
        ..opts.clone()
    };
    let starts: Vec<StartPoint> = turning
        .branches
        .iter()
        .filter_map(|b| {
            let stable: Vec<_> = b.points.iter().filter(|p| p.stable).collect();
            let p = stable.get(stable.len() / 2)?;
            let [phi0, rate] = phase_zero_state(&p.state, 1, b.cycle.max(1));
            Some(StartPoint {
                omega: p.omega,
                amplitude: phi0,
                sine: rate,
            })
        })
        .collect();
    // No stable turning point, nothing the evaluation counted: nothing to confirm.
    if starts.is_empty() {
        return Ok(Vec::new());
    }
    let seeded = FrcRequest {
        limit_margin: 0.0,
        starts,
        ..req.clone()
    };
    let shot = crate::periodic::phi_shooting(&phi, &seeded, opts, 1, 1)
        .map_err(|er| StudyError::solver("shooting the turning crank", er))?;
    let mut ranges = Vec::new();
    for b in &shot.branches {
        for p in b.points.iter().filter(|p| p.stable) {
            worst.take_turning(p);
        }
        let bounding = b.events.iter().filter(|ev| {
            matches!(
                ev.kind,
                EventKind::Fold | EventKind::PeriodDoubling | EventKind::NeimarkSacker
            ) && !ev.point.state.is_empty()
        });
        for ev in bounding {
            worst.take_turning(&ev.point);
        }
        ranges.extend(b.stable_ranges());
    }
    shoot_interior(e, &phi, opts, worst);
    Ok(joined(ranges))
}

/// Shooting solutions at the HB's interior critical points of the turning crank, each from the
/// HB orbit's state at phase 0 (between continuation points the shooting branch is sampled).
fn shoot_interior(
    e: &Evaluation,
    phi: &CrankAngleIsolator,
    opts: &ShootingOptions,
    worst: &mut Worst,
) {
    let copts = ContinuationOptions {
        max_iterations: 20,
        ..Default::default()
    };
    let interior = e
        .candidates
        .iter()
        .filter(|c| c.turns != 0 && c.kind == CriticalKind::Interior);
    for c in interior {
        let n = c.z.len() - 1;
        let mut s = phase_zero_state(&c.z[..n], c.turns, c.cycle).to_vec();
        let mut ps = PhiShooting::new(phi, c.turns, opts.clone()).with_cycle(c.cycle);
        if continuation::newton(&mut ps, &mut s, c.omega, &copts).is_ok() {
            if let Ok(p) = ps.outputs(&s, c.omega) {
                if p.stable {
                    worst.take_turning(&p);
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
