//! The families of steady motions and the rig test's check against them: a family traced by
//! shooting in the crank angle from a motion the Monte Carlo reached passes through it (a second
//! method: continuation of a periodic orbit against time integration to a steady state), the
//! matching of attractors to families (every stable part at a frequency, between points where
//! TR bends), and the stable ranges of a branch that turns back.

use crank_inerter::model::{CrankAngleIsolator, NondimIsolator};
use crank_inerter::response::{CrankMotion, EndReason, ResponseBranch, ResponsePoint};
use crank_inerter::study::families::{lists, seeded, Family, Scale, Seed};
use crank_inerter::study::rig::{rig_test, RigAttractor, RigLimits, RigSpec};

fn point(omega: f64, stable: bool) -> ResponsePoint {
    ResponsePoint {
        omega,
        q_max: vec![1.0],
        q_min: vec![-1.0],
        outputs: vec![1.0, 1.0, 1.0],
        limits: vec![],
        stable,
        multipliers: vec![],
        harmonics: None,
        tail_share: None,
        motion: None,
        state: vec![],
    }
}

#[test]
fn a_stable_run_that_turns_back_keeps_its_whole_extent() {
    let b = ResponseBranch {
        end_reason: EndReason::Range,
        end_message: String::new(),
        harmonics: None,
        points: [1.0, 1.2, 1.1, 0.9]
            .iter()
            .map(|&w| point(w, true))
            .chain([point(0.8, false)])
            .collect(),
        events: vec![],
        cycle: 1,
    };
    assert_eq!(b.stable_ranges(), vec![(0.9, 1.2)]);
}

fn family(motion: CrankMotion, period: usize, turns: i32) -> Family {
    Family {
        motion,
        period,
        turns,
        method: String::new(),
        stable_hz: vec![(1.0, 2.0)],
        peak_tr: Some((4.0, 2.0)),
        stroke: None,
        clearance: None,
        force: None,
        ends: vec![],
        curve: vec![vec![(1.0, 2.0, true), (2.0, 4.0, true), (3.0, 8.0, false)]],
    }
}

fn attractor(motion: CrankMotion, period: usize, turns: i32, tr: f64) -> RigAttractor {
    RigAttractor {
        motion: Some(motion),
        period,
        turns,
        tr,
        stroke: 0.0,
        clearance: 0.0,
        force: 0.0,
        count: 1,
        share: 1.0,
        interval: (0.0, 1.0),
        breaks: vec![],
        state: vec![0.0, 0.0],
    }
}

#[test]
fn an_attractor_is_listed_only_by_a_stable_family_of_its_kind_with_its_tr() {
    use CrankMotion::*;
    let fams = [family(Swinging, 1, 0), family(Turning, 1, 1)];
    // TR 3.0 at 1.5 Hz lies on the swinging family's stable part (interpolated 3.0).
    assert!(lists(&fams, 1.5, &attractor(Swinging, 1, 0, 3.0)));
    assert!(!lists(&fams, 1.5, &attractor(Swinging, 1, 0, 3.5)));
    assert!(!lists(&fams, 1.5, &attractor(Swinging, 2, 0, 3.0)));
    assert!(!lists(&fams, 1.5, &attractor(OverDeadPoint, 1, 0, 3.0)));
    // The unstable part lists nothing; the mirror image of a turning family is listed.
    assert!(!lists(&fams, 2.5, &attractor(Swinging, 1, 0, 6.0)));
    assert!(lists(&fams, 1.5, &attractor(Turning, 1, -1, 3.0)));
}

#[test]
fn the_family_traced_from_a_reached_turning_motion_passes_through_it() {
    let iso = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let model = CrankAngleIsolator::new(&iso).unwrap();
    let limits = RigLimits::unbounded();
    let spec = RigSpec {
        frequencies_hz: vec![0.75],
        states: 32,
        speed_max: 6.0,
        ..RigSpec::default()
    };
    let rig = rig_test(&model, limits, &spec, (0.2, 20.0)).unwrap();
    let turning = rig.points[0]
        .attractors
        .iter()
        .find(|a| a.motion == Some(CrankMotion::Turning))
        .expect("a turning motion at Omega 0.75")
        .clone();
    let seed = Seed {
        hz: 0.75,
        motion: CrankMotion::Turning,
        period: 1,
        turns: turning.turns,
        tr: turning.tr,
        state: turning.state.clone(),
    };
    let scale = Scale {
        r: 1.0,
        k: 1.0,
        hz: 1.0,
    };
    let (found, failed) = seeded(&model, &[seed.clone(), seed], &[], (0.6, 0.9), scale, 4);
    assert!(failed.is_empty(), "{failed:?}");
    // The second seed lies on the family of the first: one family is traced.
    assert_eq!(found.len(), 1);
    let f = &found[0];
    assert_eq!(
        (f.motion, f.period, f.turns),
        (CrankMotion::Turning, 1, turning.turns)
    );
    assert!(lists(&found, 0.75, &turning));
    // At the seed's frequency the branch has a point: TR by shooting against the settled cycle.
    let at = f
        .curve
        .iter()
        .flatten()
        .find(|p| (p.0 - 0.75).abs() < 1e-12)
        .expect("the start point");
    assert!(at.2, "stable where the Monte Carlo settled");
    assert!(
        (at.1 - turning.tr).abs() < 1e-6 * turning.tr,
        "{} vs {}",
        at.1,
        turning.tr
    );
}

#[test]
fn the_verdict_takes_the_worst_family_for_each_limit() {
    use crank_inerter::study::families::verdict;
    use crank_inerter::study::rig::RigLimit;
    let mut swing = family(CrankMotion::Swinging, 1, 0);
    (swing.stroke, swing.clearance, swing.force) = (Some(0.005), Some(0.0004), Some(119.0));
    let mut over = family(CrankMotion::OverDeadPoint, 2, 0);
    over.peak_tr = Some((3.9, 1.06));
    (over.stroke, over.clearance, over.force) = (Some(0.009), Some(0.0), Some(159.0));
    let limits = RigLimits {
        r: 0.008,
        k: 1.0,
        f0_hz: 2.0,
        stroke_max: 0.018,
        dead_point_margin: 0.0003,
        force_max: 200.0,
        peak_tr: 4.0,
    };
    let v = verdict(&[swing.clone(), over.clone()], &limits);
    assert_eq!(v.peak_tr, Some((4.0, 2.0, 0)));
    assert_eq!(v.stroke, Some((0.009, 1)));
    assert_eq!(v.clearance, Some((0.0, 1)));
    assert_eq!(v.force, Some((159.0, 1)));
    assert_eq!(v.broken, vec![RigLimit::DeadPoint]);
    let v = verdict(&[swing], &limits);
    assert!(v.broken.is_empty());
}

#[test]
fn a_family_lists_every_stable_part_that_coexists_at_a_frequency() {
    // A response that bends over: the low stable part up to a fold at 1.2 Hz, the unstable
    // middle back to 0.8 Hz, the high stable part from there on.
    let families = [Family {
        stable_hz: vec![(0.5, 1.2), (0.8, 2.0)],
        curve: vec![vec![
            (0.5, 1.0, true),
            (1.2, 3.0, true),
            (0.8, 2.0, false),
            (0.8, 0.5, true),
            (2.0, 0.2, true),
        ]],
        ..family(CrankMotion::Swinging, 1, 0)
    }];
    let swing = |tr| attractor(CrankMotion::Swinging, 1, 0, tr);
    // At 1 Hz the low part has TR 2.43, the high one 0.45; the unstable middle lists none.
    assert!(lists(&families, 1.0, &swing(1.0 + 2.0 * 0.5 / 0.7)));
    assert!(lists(&families, 1.0, &swing(0.5 - 0.3 * 0.2 / 1.2)));
    assert!(!lists(&families, 1.0, &swing(2.5)));
    assert!(!lists(&families, 2.5, &swing(0.2)));
}

#[test]
fn a_family_lists_an_attractor_where_its_tr_bends_between_two_points() {
    // TR = 1 + 10 (hz - 1)^2 sampled every 0.1 Hz: at 1.05 Hz the chord says 1.05, the curve
    // 1.025; a quadratic through a third point is exact.
    let curve = (0..=10)
        .map(|k| {
            let hz = 0.8 + 0.1 * k as f64;
            (hz, 1.0 + 10.0 * (hz - 1.0).powi(2), true)
        })
        .collect();
    let families = [Family {
        stable_hz: vec![(0.8, 1.8)],
        curve: vec![curve],
        ..family(CrankMotion::Swinging, 1, 0)
    }];
    let swing = |tr| attractor(CrankMotion::Swinging, 1, 0, tr);
    assert!(lists(&families, 1.05, &swing(1.025)));
    assert!(!lists(&families, 1.05, &swing(1.08)));
}
