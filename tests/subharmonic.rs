//! Subharmonic responses in the crank angle, on the design optimum of `studies/design.toml`
//! (whose slider sits off-centre, X_B0 < L, so the upper dead point is a saddle between two
//! mirror rest positions of the crank): a sweep recognises a period-two motion over the dead
//! point, shooting over two periods confirms it, and harmonic balance over two periods traces
//! the same family.

use std::f64::consts::PI;

use crank_inerter::continuation::{newton, ContinuationOptions, Problem};
use crank_inerter::hb::{phi, FrcRequest, HbOptions};
use crank_inerter::model::{CrankAngleIsolator, NondimIsolator};
use crank_inerter::periodic::phi_shooting;
use crank_inerter::periodic::StartPoint;
use crank_inerter::response::{CrankMotion, EventKind, ResponseBranch};
use crank_inerter::shooting::crank_angle::PhiShooting;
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
    sweep::settle(ca, omega, &z, &opts).unwrap().unwrap()
}

#[test]
fn sweep_recognises_a_period_two_motion_over_the_dead_point() {
    let ca = optimum();
    // From the dead point, the crank settles on a motion that swings over it and back, repeating
    // every two forcing periods; from the other side it settles on the small swing.
    let over = settle(&ca, 0.5, [PI, 0.3]);
    assert!(over.steady());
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
        (q.output(crank_inerter::model::isolator_outputs::TR_PEAK) - p.tr).abs() < 1e-4 * p.tr,
        "{} vs {}",
        q.output(crank_inerter::model::isolator_outputs::TR_PEAK),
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

/// The neighbouring points between which a traced branch becomes stable below 0.45 (as an
/// Omega interval), and its fold (Omega, TR).
fn stable_range(b: &ResponseBranch) -> ((f64, f64), f64, f64) {
    let change = b
        .points
        .windows(2)
        .find(|w| w[0].stable != w[1].stable && w[0].omega < 0.45)
        .map(|w| (w[0].omega.min(w[1].omega), w[0].omega.max(w[1].omega)))
        .unwrap();
    let fold = b.events.iter().find(|e| e.kind == EventKind::Fold).unwrap();
    (
        change,
        fold.omega,
        fold.point
            .output(crank_inerter::model::isolator_outputs::TR_PEAK),
    )
}

#[test]
fn hb_and_shooting_trace_the_same_period_two_family() {
    let ca = optimum();
    let p = settle(&ca, 0.5, [PI, 0.3]);
    let req = FrcRequest {
        omega_min: 0.3,
        omega_max: 0.6,
        limit_margin: 0.01,
        starts: vec![StartPoint {
            omega: 0.5,
            amplitude: p.q0,
            sine: p.dq0,
        }],
    };
    let mut hopts = HbOptions::default();
    hopts.continuation.max_step = 0.01;
    let hb = crank_inerter::periodic::phi_harmonic_balance(&ca, &req, &hopts, 0, 2).unwrap();
    let mut sopts = ShootingOptions {
        samples: 1024,
        ..ShootingOptions::default()
    };
    sopts.continuation.max_step = 0.05;
    // Shooting from 0.37, just below the branch point, and 40 points a direction: enough for the
    // fold and the stable part. Below 0.333, and on the unstable leg back from the fold near
    // 0.436, the multipliers grow so large that single shooting's residual stalls at the
    // integration error (4.7e-12 against the tolerance 1e-12) and the steps shrink to nothing
    // over some 200 points (a minute), where HB goes on.
    sopts.continuation.max_points = 40;
    let sh_req = FrcRequest {
        omega_min: 0.37,
        ..req.clone()
    };
    let sh = phi_shooting(&ca, &sh_req, &sopts, 0, 2).unwrap();
    let (hb, sh) = (&hb.branches[0], &sh.branches[0]);
    // The fold that ends the stable part, located by both to 1e-8 in Omega; TR to 1e-7 (shooting
    // takes it from 1024 samples per forcing period, as everywhere in these tests).
    let ((hb_lo, hb_fold, hb_tr), (sh_lo, sh_fold, sh_tr)) = (stable_range(hb), stable_range(sh));
    assert!((hb_fold - 0.5237044).abs() < 1e-6, "{hb_fold}");
    assert!((hb_fold - sh_fold).abs() < 1e-8, "{hb_fold} vs {sh_fold}");
    assert!((hb_tr - sh_tr).abs() < 1e-7 * hb_tr, "{hb_tr} vs {sh_tr}");
    // Below, a real multiplier passes +1 (a symmetry-breaking branch point, not located): HB's
    // finer steps bracket it within shooting's, near 0.387.
    assert!(hb_lo.1 - hb_lo.0 < 0.005, "{hb_lo:?}");
    assert!(
        hb_lo.0 >= sh_lo.0 - 1e-9 && hb_lo.1 <= sh_lo.1 + 1e-9,
        "{hb_lo:?} in {sh_lo:?}"
    );
    assert!(hb_lo.0 > 0.38 && hb_lo.1 < 0.395, "{hb_lo:?}");
    // Every fifth HB point re-solved by shooting over two periods: TR to 1e-7, same stability
    // away from where it changes, and where single shooting can reach its tolerance (largest
    // multiplier below 10: the integration error is amplified by it).
    let mut checked = 0;
    for q in hb.points.iter().step_by(5) {
        let mu = q.multipliers[0].0.hypot(q.multipliers[0].1);
        if (q.omega - 0.387).abs() < 0.005 || (q.omega - hb_fold).abs() < 0.003 || mu > 10.0 {
            continue;
        }
        let mut s = phi::phase_zero_state(&q.state, 0, 2).to_vec();
        let mut two = PhiShooting::new(&ca, 0, ShootingOptions::default()).with_cycle(2);
        newton(&mut two, &mut s, q.omega, &ContinuationOptions::default()).unwrap();
        let o = two.outputs(&s, q.omega).unwrap();
        assert!(
            (o.output(crank_inerter::model::isolator_outputs::TR_PEAK)
                - q.output(crank_inerter::model::isolator_outputs::TR_PEAK))
            .abs()
                < 1e-7 * q.output(crank_inerter::model::isolator_outputs::TR_PEAK),
            "Omega {}: shooting {} vs HB {}",
            q.omega,
            o.output(crank_inerter::model::isolator_outputs::TR_PEAK),
            q.output(crank_inerter::model::isolator_outputs::TR_PEAK)
        );
        assert_eq!(o.stable, q.stable, "Omega {}", q.omega);
        assert_eq!(q.motion, Some(CrankMotion::OverDeadPoint));
        checked += 1;
    }
    assert!(checked >= 10, "{checked}");
    // Its highest stable TR, twice the optimiser's peak (1.928, a swinging response).
    let peak = hb
        .points
        .iter()
        .filter(|p| p.stable)
        .map(|p| p.output(crank_inerter::model::isolator_outputs::TR_PEAK))
        .fold(0.0, f64::max);
    assert!(peak > 4.0, "{peak}");
    // Without a start a subharmonic family is refused with a message.
    let none = FrcRequest {
        starts: vec![],
        ..req
    };
    let e = phi_shooting(&ca, &none, &sopts, 0, 2)
        .unwrap_err()
        .to_string();
    assert!(e.contains("starts"), "{e}");
}

#[test]
fn the_crank_angle_check_finds_what_the_y_evaluation_cannot() {
    // Around the optimum's resonance (its peak TR 1.928 is a fold at Omega = 0.40547).
    let ca = optimum();
    // Nine census frequencies (a third of the time of 33; both motions are found at six).
    let c = crank_check::check(&ca, (0.38, 0.55), 0.005, ((0.38, 0.55), 9), 1.0).unwrap();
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
