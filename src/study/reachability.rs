//! Reachability of a design's families: which steady motions the device settles on when it is
//! disturbed from rest by at most a stated crank angle and flywheel speed. A Monte Carlo of
//! crank-angle integrations (the rig test's, with states drawn about rest within the stated
//! disturbance, deterministic seeds, in parallel); a family counts only if some drawn state
//! reaches it, and the limits are judged over the families that count. A family reached by none
//! of n states at a frequency has a basin share there below the upper end of the Wilson
//! interval of 0 in n, which the report states: absence is bounded, never assumed.

use serde::{Deserialize, Serialize};

use super::families::{lists, verdict, Family, Verdict};
use super::rig::{CensusIntegrator, RigSpec, RigTest};
use super::StudyError;
use crate::basins::wilson;

/// The 95 % normal quantile of the shares' intervals (as the rig test's).
const Z95: f64 = 1.96;

/// The stated disturbance (the `[reachability]` table of a design study). The angle and the
/// speed have no defaults: the disturbance a device must survive is the user's to state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachabilitySpec {
    /// Largest initial crank angle away from rest (rad, in [0, pi]).
    pub angle_max: f64,
    /// Largest initial flywheel speed (rad/s, in [0, 1e4]): a velocity impulse of the mass at
    /// rest, reported also as the mass's velocity.
    pub speed_max: f64,
    /// Frequencies (Hz); empty (the default) for `count` log-spaced over the design's band and
    /// the geometric middle of every stable range of every family (so that each family is
    /// tried where it exists, however narrow its range).
    #[serde(default)]
    pub frequencies_hz: Vec<f64>,
    /// Log-spaced frequencies when none are listed (default 24).
    #[serde(default = "default_count")]
    pub count: usize,
    /// Drawn states per frequency (default 48).
    #[serde(default = "default_states")]
    pub states: usize,
    /// Seed of the draws (default 2, not the rig test's 1: independent draws).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// How each state is integrated (default `auto`, as the rig test's).
    #[serde(default)]
    pub integrator: CensusIntegrator,
}

fn default_count() -> usize {
    24
}
fn default_states() -> usize {
    48
}
fn default_seed() -> u64 {
    2
}

impl ReachabilitySpec {
    /// The rig test that draws the disturbed states.
    pub fn rig(&self) -> RigSpec {
        RigSpec {
            frequencies_hz: self.frequencies_hz.clone(),
            count: self.count,
            states: self.states,
            angle_max: self.angle_max,
            speed_max: self.speed_max,
            seed: self.seed,
            integrator: self.integrator,
        }
    }

    /// The rig test of the disturbed states at the listed frequencies, or at `count` over the
    /// band and the middle of each stable range of `families`.
    pub fn rig_for(&self, families: &[Family], band_hz: [f64; 2]) -> RigSpec {
        let mut rig = self.rig();
        if rig.frequencies_hz.is_empty() {
            let mut hz = rig.frequencies((band_hz[0], band_hz[1]));
            hz.extend(
                families
                    .iter()
                    .flat_map(|f| f.stable_hz.iter().map(|(a, b)| (a * b).sqrt()))
                    .filter(|f| (band_hz[0]..=band_hz[1]).contains(f)),
            );
            hz.sort_by(f64::total_cmp);
            hz.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs());
            rig.frequencies_hz = hz;
        }
        rig
    }

    /// Refuses a spec that cannot give an answer, naming the key.
    pub fn validate(&self, band_hz: (f64, f64)) -> Result<(), StudyError> {
        self.rig().validate_as("reachability", band_hz)
    }
}

/// One family and whether the disturbed states reach it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FamilyReach {
    /// Index into the summary's `families`.
    pub family: usize,
    /// True if some drawn state settles on it at some tested frequency.
    pub reached: bool,
    /// Where it is reached: (Hz, share of the states, its 95 % Wilson interval).
    pub shares: Vec<(f64, f64, (f64, f64))>,
}

/// The reachability of a design's families from the stated disturbance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reachability {
    /// The disturbance and the draws.
    pub spec: ReachabilitySpec,
    /// The mass's velocity (m/s) at rest that `speed_max` corresponds to.
    pub velocity_max: f64,
    /// The Monte Carlo of the disturbed states (every attractor, its share and interval).
    pub rig: RigTest,
    /// Each family, reached or not.
    pub families: Vec<FamilyReach>,
    /// The upper end of the 95 % interval of the share of a family no state reached (the same
    /// at every frequency: 0 of `states`).
    pub unreached_share_bound: f64,
    /// The limits over the reached families only.
    pub verdict: Verdict,
    /// Attractors reached that no family lists (each one's frequency and TR); the verdict does
    /// not count them, so this must be empty for it to be the whole answer.
    pub unlisted: Vec<(f64, f64)>,
}

/// Which of `families` the states of `rig` reach, and the limits over those.
pub fn reachability(
    spec: &ReachabilitySpec,
    velocity_max: f64,
    rig: RigTest,
    families: &[Family],
) -> Reachability {
    let reach: Vec<FamilyReach> = families
        .iter()
        .enumerate()
        .map(|(i, f)| family_reach(i, f, &rig))
        .collect();
    let reached: Vec<usize> = reach
        .iter()
        .filter(|r| r.reached)
        .map(|r| r.family)
        .collect();
    let counted: Vec<Family> = reached.iter().map(|&i| families[i].clone()).collect();
    let unlisted = rig
        .points
        .iter()
        .flat_map(|p| {
            p.attractors
                .iter()
                .filter(|a| !lists(families, p.hz, a))
                .map(|a| (p.hz, a.tr))
        })
        .collect();
    Reachability {
        spec: spec.clone(),
        velocity_max,
        verdict: renumbered(verdict(&counted, &rig.limits), &reached),
        unreached_share_bound: wilson(0, spec.states, Z95).1,
        rig,
        families: reach,
        unlisted,
    }
}

/// Where the attractors of `rig` lie on family `f`.
fn family_reach(index: usize, f: &Family, rig: &RigTest) -> FamilyReach {
    let one = std::slice::from_ref(f);
    let shares: Vec<(f64, f64, (f64, f64))> = rig
        .points
        .iter()
        .flat_map(|p| {
            p.attractors
                .iter()
                .filter(|a| lists(one, p.hz, a))
                .map(|a| (p.hz, a.share, a.interval))
        })
        .collect();
    FamilyReach {
        family: index,
        reached: !shares.is_empty(),
        shares,
    }
}

/// A verdict over a subset of the families, its family indices mapped back through `index`.
fn renumbered(v: Verdict, index: &[usize]) -> Verdict {
    Verdict {
        peak_tr: v.peak_tr.map(|(t, hz, i)| (t, hz, index[i])),
        stroke: v.stroke.map(|(x, i)| (x, index[i])),
        clearance: v.clearance.map(|(x, i)| (x, index[i])),
        force: v.force.map(|(x, i)| (x, index[i])),
        broken: v.broken,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::response::CrankMotion;
    use crate::study::rig::{RigAttractor, RigLimit, RigLimits, RigPoint};

    fn family(motion: CrankMotion, period: usize, tr: f64, clearance: f64) -> Family {
        Family {
            motion,
            period,
            turns: 0,
            method: "synthetic".into(),
            stable_hz: vec![(1.0, 2.0)],
            peak_tr: Some((tr, 1.5)),
            stroke: Some(0.005),
            clearance: Some(clearance),
            force: Some(100.0 * tr),
            ends: Vec::new(),
            curve: vec![vec![(1.0, tr, true), (2.0, tr, true)]],
        }
    }

    fn attractor(motion: CrankMotion, period: usize, tr: f64, count: usize) -> RigAttractor {
        RigAttractor {
            motion: Some(motion),
            period,
            turns: 0,
            tr,
            stroke: 0.005,
            clearance: 0.0,
            force: 100.0 * tr,
            count,
            share: count as f64 / 10.0,
            interval: wilson(count, 10, Z95),
            breaks: Vec::new(),
            state: vec![0.0, 0.0],
        }
    }

    fn spec() -> ReachabilitySpec {
        ReachabilitySpec {
            angle_max: 0.1,
            speed_max: 1.0,
            frequencies_hz: vec![1.5],
            count: 1,
            states: 10,
            seed: 2,
            integrator: CensusIntegrator::Auto,
        }
    }

    /// Families 0 (period-one swing, TR 1.2) and 2 (over a dead point, TR 3) are reached and
    /// family 1 (a period-2 swing, TR 5, closest to its dead point) is not: the verdict is over
    /// 0 and 2 and names them by their index among all families, not among the reached.
    #[test]
    fn verdict_counts_only_reached_families_and_keeps_their_indices() {
        let families = [
            family(CrankMotion::Swinging, 1, 1.2, 4e-4),
            family(CrankMotion::Swinging, 2, 5.0, 1e-4),
            family(CrankMotion::OverDeadPoint, 2, 3.0, 0.0),
        ];
        let limits = RigLimits {
            peak_tr: 1.2,
            dead_point_margin: 3e-4,
            ..RigLimits::unbounded()
        };
        let point = RigPoint {
            hz: 1.5,
            attractors: vec![
                attractor(CrankMotion::Swinging, 1, 1.2, 7),
                attractor(CrankMotion::OverDeadPoint, 2, 3.0, 2),
                // On no family: a TR 50 % off the period-one swing's.
                attractor(CrankMotion::Swinging, 1, 1.8, 1),
            ],
            unsettled: 0,
            unsettled_interval: (0.0, 0.3),
            failed: 0,
            first_failure: None,
            retried: 0,
        };
        let rig = RigTest {
            spec: spec().rig(),
            limits,
            points: vec![point],
            breaking: 0,
            unresolved: 0,
            passed: true,
        };
        let r = reachability(&spec(), 0.01, rig, &families);
        let reached: Vec<bool> = r.families.iter().map(|f| f.reached).collect();
        assert_eq!(reached, [true, false, true]);
        assert_eq!(r.families[0].shares, [(1.5, 0.7, wilson(7, 10, Z95))]);
        assert_eq!(r.verdict.peak_tr, Some((3.0, 1.5, 2)));
        assert_eq!(r.verdict.clearance, Some((0.0, 2)));
        assert_eq!(r.verdict.broken, [RigLimit::DeadPoint, RigLimit::PeakTr]);
        assert_eq!(r.unlisted, [(1.5, 1.8)]);
        assert_eq!(r.unreached_share_bound, wilson(0, 10, Z95).1);
    }

    /// Without listed frequencies the draws cover the log-spaced grid and the middle of every
    /// stable range, each once.
    #[test]
    fn default_frequencies_include_every_stable_range() {
        let mut s = spec();
        s.frequencies_hz.clear();
        s.count = 3;
        let mut narrow = family(CrankMotion::Swinging, 2, 1.0, 1e-3);
        narrow.stable_hz = vec![(0.798, 0.799), (4.0, 9.0)];
        let hz = s.rig_for(&[narrow], [0.2, 20.0]).frequencies_hz;
        let expected = [0.2, (0.798f64 * 0.799).sqrt(), 2.0, 6.0, 20.0];
        assert_eq!(hz.len(), expected.len());
        for (a, b) in hz.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{hz:?}");
        }
    }
}
