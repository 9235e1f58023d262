//! Subharmonic responses in the crank angle, on the design optimum of `studies/design.toml`
//! (whose slider sits off-centre, X_B0 < L, so the upper dead point is a saddle between two
//! mirror rest positions of the crank): a sweep recognises a period-two motion over the dead
//! point, shooting over two periods confirms it and traces its family.

use std::f64::consts::PI;

use crank_inerter::continuation::{newton, ContinuationOptions, Problem};
use crank_inerter::hb::FrcRequest;
use crank_inerter::model::{CrankAngleIsolator, NondimIsolator};
use crank_inerter::periodic::StartPoint;
use crank_inerter::response::{CrankMotion, EventKind};
use crank_inerter::shooting::crank_angle::{subharmonic_response, PhiShooting};
use crank_inerter::shooting::ShootingOptions;
use crank_inerter::study::crank_check;
use crank_inerter::sweep::{self, Direction, Integrator, SweepOptions, SweepPoint};

/// The optimum of `studies/design.toml` (figures/design/summary.json), non-dimensional.
fn optimum() -> CrankAngleIsolator {
    let nd = NondimIsolator::crank(
        2.8520514908350894,
        0.02,
        17.772923664413998,
        17.457082622800066,
        0.09374999947120435,
    )
    .unwrap();
    CrankAngleIsolator::new(&nd).unwrap()
}

/// The steady response at omega from the state z (Dopri5, rtol 1e-12).
fn settle(ca: &CrankAngleIsolator, omega: f64, z: [f64; 2]) -> SweepPoint {
    let opts = SweepOptions {
        integrator: Integrator::Adaptive { rtol: 1e-12 },
        ..SweepOptions::default()
    };
    sweep::settle(ca, omega, z, &opts).unwrap().unwrap()
}

#[test]
fn sweep_recognises_a_period_two_motion_over_the_dead_point() {
    let ca = optimum();
    // From the dead point, the crank settles on a motion that swings over it and back, repeating
    // every two forcing periods; from the other side it settles on the small swing.
    let over = settle(&ca, 0.5, [PI, 0.3]);
    assert!(over.steady);
    assert_eq!(over.period, 2, "{over:?}");
    assert_eq!(
        (over.motion, over.turns),
        (Some(CrankMotion::OverDeadPoint), 0)
    );
    assert!(over.dead_point_crossings > 100);
    let swing = settle(&ca, 0.5, [3.6, -0.5]);
    assert_eq!(swing.period, 1, "{swing:?}");
    assert_eq!(swing.motion, Some(CrankMotion::Swinging));
    // The over-dead-point motion transmits six times more force.
    assert!(over.tr > 5.0 * swing.tr, "{} vs {}", over.tr, swing.tr);
}

#[test]
fn shooting_over_two_periods_confirms_the_sweeps_orbit() {
    let ca = optimum();
    let p = settle(&ca, 0.5, [PI, 0.3]);
    let mut sh = PhiShooting::new(&ca, 0, ShootingOptions::default()).with_cycle(2);
    let mut x = p.state().to_vec();
    newton(&mut sh, &mut x, 0.5, &ContinuationOptions::default()).unwrap();
    assert!(
        (x[0] - p.q0).abs() < 1e-7 && (x[1] - p.dq0).abs() < 1e-7,
        "{x:?} vs {:?}",
        p.state()
    );
    let q = sh.outputs(&x, 0.5).unwrap();
    assert!(
        (q.tr_peak - p.tr).abs() < 1e-4 * p.tr,
        "{} vs {}",
        q.tr_peak,
        p.tr
    );
    assert!(q.stable, "{:?}", q.multipliers);
    assert_eq!(q.motion, Some(CrankMotion::OverDeadPoint));
    // It is not a period-one response: one period does not bring the state back.
    let mut one = PhiShooting::new(&ca, 0, ShootingOptions::default());
    let mut r = [0.0; 2];
    one.residual(&x, 0.5, &mut r).unwrap();
    assert!(r[0].hypot(r[1]) > 0.1, "{r:?}");
}

#[test]
fn the_period_two_family_is_stable_from_a_branch_point_to_a_fold() {
    let ca = optimum();
    let p = settle(&ca, 0.5, [PI, 0.3]);
    let req = FrcRequest {
        omega_min: 0.3,
        omega_max: 0.6,
        dead_point_margin: 0.01,
        starts: vec![StartPoint {
            omega: 0.5,
            amplitude: p.q0,
            sine: p.dq0,
        }],
    };
    let mut opts = ShootingOptions {
        samples: 1024,
        ..ShootingOptions::default()
    };
    opts.continuation.max_step = 0.05;
    let r = subharmonic_response(&ca, &req, &opts, 0, 2).unwrap();
    let b = &r.branches[0];
    let at = |kind| b.events.iter().find(|e| e.kind == kind).unwrap();
    let (bp, fold) = (at(EventKind::BranchPoint), at(EventKind::Fold));
    assert!(
        (bp.omega - 0.38525).abs() < 1e-4,
        "branch point at {}",
        bp.omega
    );
    assert!(
        (fold.omega - 0.52370).abs() < 1e-4,
        "fold at {}",
        fold.omega
    );
    let stable: Vec<_> = b.points.iter().filter(|p| p.stable).collect();
    assert!(stable
        .iter()
        .all(|p| p.omega > bp.omega - 1e-6 && p.omega < fold.omega + 1e-6));
    assert!(stable
        .iter()
        .all(|p| p.motion == Some(CrankMotion::OverDeadPoint)));
    // Its highest stable TR, twice the optimiser's peak (1.928, a swinging response).
    let peak = stable.iter().map(|p| p.tr_peak).fold(0.0, f64::max);
    assert!(peak > 4.0, "{peak}");
    // Without a start a subharmonic family is refused with a message.
    let none = FrcRequest {
        starts: vec![],
        ..req
    };
    let e = subharmonic_response(&ca, &none, &opts, 0, 2)
        .unwrap_err()
        .to_string();
    assert!(e.contains("starts"), "{e}");
}

#[test]
fn the_crank_angle_check_finds_what_the_y_evaluation_cannot() {
    // Around the optimum's resonance (its peak TR 1.928 is a fold at Omega = 0.40547).
    let ca = optimum();
    let c = crank_check::check(&ca, (0.38, 0.55), 0.005, (0.38, 0.55), 1.0).unwrap();
    // Sweeping up, after the jump at the fold the crank goes over the dead point (both
    // integrators), with more than twice the optimiser's peak TR.
    for s in c.sweeps.iter().filter(|s| s.direction == Direction::Up) {
        let over = s
            .motions
            .iter()
            .find(|m| m.motion == Some(CrankMotion::OverDeadPoint) && m.period == 2)
            .unwrap_or_else(|| panic!("{}: {:?}", s.integrator, s.motions));
        // Within one sweep step (0.005) of the fold.
        assert!((over.from_hz - 0.40547).abs() <= 0.005, "{over:?}");
        assert!(over.max_tr > 3.5, "{over:?}");
    }
    // The census finds the period-two motion over the dead point beside the small swing.
    let both = c.census.iter().filter(|p| {
        p.attractors
            .iter()
            .any(|a| a.motion == Some(CrankMotion::OverDeadPoint) && a.period == 2)
            && p.attractors
                .iter()
                .any(|a| a.motion == Some(CrankMotion::Swinging) && a.period == 1)
    });
    assert!(both.count() >= 3);
    let worst = c.worst.as_ref().unwrap();
    assert!(
        worst.1.tr > 2.0 * c.max_tr_swinging,
        "{worst:?} vs {}",
        c.max_tr_swinging
    );
    assert!(c.max_tr_swinging < 1.95, "{}", c.max_tr_swinging);
}
