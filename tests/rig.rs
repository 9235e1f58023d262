//! The Monte Carlo rig test against independent truth: the attractors it reaches by time
//! integration in the crank angle are the stable harmonic-balance solutions in Y at the same
//! frequency, a turning motion and its mirror image have the same TR, and the same seed gives
//! the same census on any number of threads.

use crank_inerter::basins::{census, BasinOptions};
use crank_inerter::model::isolator_outputs::TR_PEAK;
use crank_inerter::model::{CrankAngleIsolator, NondimIsolator};
use crank_inerter::prelude::*;
use crank_inerter::response::CrankMotion;
use crank_inerter::study::rig::{cycle_measures, rig_test, RigLimits, RigSpec, RigTest};

/// Fig. 15's crank isolator (mu_in 0.5, xi 0.02, L = X_B0 = 10, F_e 0.05).
fn fig15() -> NondimIsolator {
    NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap()
}

fn run(frequencies: Vec<f64>, states: usize, speed_max: f64) -> RigTest {
    let model = CrankAngleIsolator::new(&fig15()).unwrap();
    let spec = RigSpec {
        frequencies_hz: frequencies,
        states,
        speed_max,
        ..RigSpec::default()
    };
    rig_test(&model, RigLimits::unbounded(), &spec, (0.2, 20.0)).unwrap()
}

/// The stable HB points (TR, max |y|) at exactly omega: the ends of the responses traced over
/// [0.2, omega] and [omega, 3].
fn hb_stable_at(omega: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for (lo, hi) in [(0.2, omega), (omega, 3.0)] {
        let req = FrcRequest {
            omega_min: lo,
            omega_max: hi,
            ..FrcRequest::default()
        };
        let r = harmonic_balance(&fig15(), &req, &HbOptions::default()).unwrap();
        for p in r.branches.iter().flat_map(|b| &b.points) {
            let at = (p.omega - omega).abs() < 1e-12;
            let known = |v: f64| out.iter().any(|o: &(f64, f64)| (o.0 - v).abs() < 1e-6 * v);
            if at && p.stable && !known(p.output(TR_PEAK)) {
                out.push((p.output(TR_PEAK), p.y_max().abs().max(p.y_min().abs())));
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

#[test]
fn the_swinging_attractors_reached_are_the_stable_hb_solutions_at_the_same_frequency() {
    // Omega 0.65 lies between the period doubling at 0.5697 and the fold at 0.7585: a small
    // and a large stable swing coexist.
    let rig = run(vec![0.65], 32, 1.0);
    let p = &rig.points[0];
    assert_eq!((p.unsettled, p.failed), (0, 0));
    let swings: Vec<_> = p
        .attractors
        .iter()
        .filter(|a| a.motion == Some(CrankMotion::Swinging) && a.period == 1)
        .collect();
    let hb = hb_stable_at(0.65);
    assert_eq!(hb.len(), 2, "HB: {hb:?}");
    assert_eq!(swings.len(), 2, "rig: {:?}", p.attractors);
    for (a, (tr, stroke)) in swings.iter().zip(&hb) {
        assert!((a.tr - tr).abs() < 1e-6 * tr, "TR {} vs HB {tr}", a.tr);
        assert!(
            (a.stroke - stroke).abs() < 1e-6 * stroke,
            "stroke {} vs HB {stroke}",
            a.stroke
        );
        // Swinging inside the dead points Y = -1 and 1 (L = X_B0): the clearance is what the
        // stroke leaves on the nearer side.
        assert!(a.clearance > 0.0 && a.clearance < 1.0 - a.stroke + 1e-9);
    }
    let counted: usize = p.attractors.iter().map(|a| a.count).sum();
    assert_eq!(counted, 32);
    assert!(rig.passed);
}

#[test]
fn a_turning_motion_and_its_mirror_image_transmit_the_same_force() {
    // Y(phi) is even, so phi -> -phi maps a turning motion onto one turning the other way:
    // settled from the mirrored state, the census finds it, with the same TR.
    let rig = run(vec![0.75], 32, 6.0);
    let turning = rig.points[0]
        .attractors
        .iter()
        .find(|a| a.motion == Some(CrankMotion::Turning))
        .expect("a turning motion at Omega 0.75 from spinning starts");
    let model = CrankAngleIsolator::new(&fig15()).unwrap();
    let mirrored = vec![-turning.state[0], -turning.state[1]];
    let c = census(&model, 0.75, &[mirrored], &BasinOptions::default()).unwrap();
    let m = &c.basins[0].point;
    assert_eq!(m.motion, Some(CrankMotion::Turning));
    assert_eq!(m.turns, -turning.turns);
    let (_, _, _, tr) = cycle_measures(&model, 0.75, &m.state(), 1).unwrap();
    assert!(
        (tr - turning.tr).abs() < 1e-8 * tr,
        "{tr} vs {}",
        turning.tr
    );
    // A turning crank passes both dead points: its stroke is the whole crank, its clearance 0.
    assert!(turning.clearance == 0.0 && (turning.stroke - 1.0).abs() < 1e-6);
}

#[test]
fn the_same_seed_gives_the_same_census_and_another_seed_other_states() {
    let a = run(vec![0.75, 1.2], 12, 1.0);
    let b = run(vec![0.75, 1.2], 12, 1.0);
    assert_eq!(a, b);
    let model = CrankAngleIsolator::new(&fig15()).unwrap();
    let spec = RigSpec {
        frequencies_hz: vec![0.75],
        states: 12,
        speed_max: 1.0,
        seed: 2,
        ..RigSpec::default()
    };
    let c = rig_test(&model, RigLimits::unbounded(), &spec, (0.2, 20.0)).unwrap();
    assert_ne!(c.points[0].attractors, a.points[0].attractors);
}

#[test]
fn an_attractor_above_the_reported_peak_fails_the_rig_test_and_says_which_limit() {
    let model = CrankAngleIsolator::new(&fig15()).unwrap();
    let limits = RigLimits {
        peak_tr: 5.0,
        stroke_max: 0.9,
        ..RigLimits::unbounded()
    };
    let spec = RigSpec {
        frequencies_hz: vec![0.65],
        states: 16,
        speed_max: 1.0,
        ..RigSpec::default()
    };
    let rig = rig_test(&model, limits, &spec, (0.2, 20.0)).unwrap();
    use crank_inerter::study::rig::RigLimit;
    let big = rig.points[0].attractors.last().unwrap();
    assert!(big.tr > 10.0);
    assert_eq!(big.breaks, vec![RigLimit::Stroke, RigLimit::PeakTr]);
    assert!(rig.points[0].attractors[0].breaks.is_empty());
    assert_eq!(rig.breaking, 1);
    assert!(!rig.passed);
}

#[test]
fn states_that_reach_a_known_attractor_are_counted_as_settling_fully_counts_them() {
    // Fig. 15 in the crank angle, 48 states drawn as the rig draws them (any angle, up to
    // 25 rad/s) at Omega 0.35, 0.65 and 0.9 (one to three attractors): with states stopped
    // where they come near an attractor found before (capture_tol 1e-4), the census finds the
    // same attractors with the same counts as settling every state to steady_tol, in fewer
    // periods, in batches of eight states or of one, and the same census on one thread and on
    // three as on the default pool.
    let model = CrankAngleIsolator::new(&fig15()).unwrap();
    let spec = RigSpec::default();
    let full = BasinOptions {
        capture_tol: 0.0,
        ..BasinOptions::default()
    };
    let (mut with, mut without) = (0, 0);
    for (i, omega) in [0.35, 0.65, 0.9].into_iter().enumerate() {
        let states: Vec<Vec<f64>> = spec.draw(i, omega, model.rest_angle())[..48].to_vec();
        let fast = census(&model, omega, &states, &BasinOptions::default()).unwrap();
        let slow = census(&model, omega, &states, &full).unwrap();
        let counts = |c: &crank_inerter::basins::BasinCensus| {
            c.basins
                .iter()
                .map(|b| {
                    (
                        b.point.motion,
                        b.point.period,
                        b.point.turns,
                        b.count,
                        b.first_state,
                    )
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(counts(&fast), counts(&slow), "Omega {omega}");
        assert_eq!((fast.unsettled, fast.failed), (slow.unsettled, slow.failed));
        for (f, s) in fast.basins.iter().zip(&slow.basins) {
            assert_eq!(
                f.point, s.point,
                "Omega {omega}: the first occurrence is settled fully"
            );
        }
        // Batches of one state (each against every state before it) capture no differently.
        let single = BasinOptions {
            batch: 1,
            ..BasinOptions::default()
        };
        let one_by_one = census(&model, omega, &states, &single).unwrap();
        assert_eq!(counts(&one_by_one), counts(&slow), "Omega {omega}, batch 1");
        assert_eq!(
            (one_by_one.unsettled, one_by_one.failed),
            (slow.unsettled, slow.failed)
        );
        // Each state sees every attractor settled before it, a batch of eight's states only
        // those of the batches before theirs: it stops no later.
        assert!(one_by_one.periods <= fast.periods, "Omega {omega}, batch 1");
        for threads in [1, 3] {
            let other = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| census(&model, omega, &states, &BasinOptions::default()).unwrap());
            assert_eq!(other, fast, "Omega {omega}: {threads} threads");
        }
        (with, without) = (with + fast.periods, without + slow.periods);
    }
    assert!(
        (with as f64) < 0.8 * without as f64,
        "{with} periods with capture, {without} without"
    );
}

#[test]
fn above_twice_the_natural_frequency_dopri5_reaches_what_rk4_reaches() {
    // The rig's default integrator (Dopri5 at Omega >= 2, RK4 below) against RK4 at 800 steps
    // a period (four times the rig's, its error 256 times smaller): at Omega 2.5 and 4, 16
    // states drawn as the rig draws them settle on the same attractors in the same numbers by
    // either, and the measures the rig reports (TR, stroke, clearance, inerter force on a cycle
    // recorded from the steady state, peaks refined) agree to 1e-9. (The census's own TR is the
    // largest of the integrator's samples and differs by up to 1.2e-4 between them: it only
    // tells attractors apart. At the rig's 200 steps RK4's strokes are 1e-9 off.)
    use crank_inerter::study::rig::CensusIntegrator;
    use crank_inerter::sweep::Integrator;
    let model = CrankAngleIsolator::new(&fig15()).unwrap();
    let spec = RigSpec::default();
    assert!(matches!(
        CensusIntegrator::Auto.at(1.99),
        Integrator::Rk4 { .. }
    ));
    for (i, omega) in [2.5, 4.0].into_iter().enumerate() {
        assert!(matches!(
            CensusIntegrator::Auto.at(omega),
            Integrator::Adaptive { .. }
        ));
        let states = spec.draw(i, omega, model.rest_angle())[..16].to_vec();
        let opts = CensusIntegrator::Auto.basin_options(omega);
        let auto = census(&model, omega, &states, &opts).unwrap();
        let mut fine = BasinOptions::default();
        fine.settle.integrator = Integrator::Rk4 {
            steps_per_period: Some(800),
        };
        let rk4 = census(&model, omega, &states, &fine).unwrap();
        assert_eq!(auto.basins.len(), rk4.basins.len(), "Omega {omega}");
        assert_eq!((auto.unsettled, auto.failed), (0, 0), "Omega {omega}");
        for (a, b) in auto.basins.iter().zip(&rk4.basins) {
            let kind = |p: &crank_inerter::sweep::SweepPoint| (p.motion, p.period, p.turns);
            assert_eq!((kind(&a.point), a.count), (kind(&b.point), b.count));
            let measures = |p: &crank_inerter::sweep::SweepPoint| {
                let m = cycle_measures(&model, omega, &p.state(), p.period).unwrap();
                [m.0, m.1, m.2, m.3]
            };
            for (x, y) in measures(&a.point).into_iter().zip(measures(&b.point)) {
                assert!(
                    (x - y).abs() <= 1e-9 * y.abs(),
                    "Omega {omega}: {x} against {y}"
                );
            }
        }
    }
}

#[test]
fn the_rig_integrator_is_a_key_that_names_its_choices() {
    use crank_inerter::study::rig::CensusIntegrator;
    let spec: RigSpec = toml::from_str("integrator = \"dopri5\"").unwrap();
    assert_eq!(spec.integrator, CensusIntegrator::Dopri5);
    assert_eq!(RigSpec::default().integrator, CensusIntegrator::Auto);
    let e = toml::from_str::<RigSpec>("integrator = \"euler\"")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("integrator") && e.contains("auto") && e.contains("dopri5"),
        "{e}"
    );
}

/// The least-violating design of `motions = "all"` (r 30, l 90, R 50 mm, m0 0.5 kg, x_B0
/// 92.48 mm; figures/design_all): a light flywheel (mu_in 0.0052), so near a dead point, where
/// the slider's share of the inertia vanishes, a fast spin is far faster than the motion near
/// rest that sets RK4's step.
fn light_flywheel() -> CrankAngleIsolator {
    let nd = NondimIsolator::crank(0.00517, 0.02, 3.0, 3.0827, 0.025).unwrap();
    CrankAngleIsolator::new(&nd).unwrap()
}

/// Initial states about rest spinning at up to dphi/dtheta 20 either way (25 rad/s at 0.2 Hz).
fn fast_spins(model: &CrankAngleIsolator) -> Vec<Vec<f64>> {
    let rest = model.rest_angle();
    (0..16)
        .map(|i| {
            let speed = 20.0 * (i as f64 - 7.5) / 7.5;
            vec![rest + 0.1 * (i % 4) as f64, speed]
        })
        .collect()
}

#[test]
fn a_state_whose_rk4_integration_diverges_is_settled_by_dopri5_where_dopri5_alone_settles_it() {
    let model = light_flywheel();
    let states = fast_spins(&model);
    let omega = 0.1;
    let rk4 = |retry| BasinOptions {
        retry,
        ..crank_inerter::study::rig::CensusIntegrator::Rk4.basin_options(omega)
    };
    let bare = census(&model, omega, &states, &rk4(None)).unwrap();
    assert!(bare.failed > 0, "RK4 alone settles every state: {bare:?}");
    let retried = census(&model, omega, &states, &rk4(BasinOptions::default().retry)).unwrap();
    assert_eq!(retried.retried, bare.failed);
    assert_eq!(retried.failed, 0, "{retried:?}");
    // The same attractors as Dopri5 for every state (the basins' kinds, counts and TR).
    let dopri5 = crank_inerter::study::rig::CensusIntegrator::Dopri5.basin_options(omega);
    let truth = census(&model, omega, &states, &dopri5).unwrap();
    assert_eq!(truth.failed, 0);
    let kinds = |c: &crank_inerter::basins::BasinCensus| -> Vec<_> {
        c.basins
            .iter()
            .map(|b| (b.point.motion, b.point.period, b.point.turns, b.count))
            .collect()
    };
    assert_eq!(kinds(&retried), kinds(&truth));
    for (a, b) in retried.basins.iter().zip(&truth.basins) {
        assert!(
            (a.point.tr - b.point.tr).abs() < 1e-6 * b.point.tr,
            "TR {} against Dopri5's {}",
            a.point.tr,
            b.point.tr
        );
    }
}
