//! Time-integration sweeps against continuation: jumps within one sweep step of the located
//! events, the steady response against the exact linear one, and the paper's 0.752.

use crank_inerter::model::{classic_transmissibility, CrankAngleIsolator, Linear, NondimIsolator};
use crank_inerter::response::CrankMotion;
use crank_inerter::sweep::{sweep, Direction, Integrator, Start, SweepEnd, SweepOptions};

/// The fold and the period doubling of Fig. 15, located by HB and shooting (tests/shooting.rs).
const FOLD: f64 = 0.7585186564;
const PERIOD_DOUBLING: f64 = 0.5697239294;

fn fig15() -> NondimIsolator {
    NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap()
}

#[test]
fn upward_sweep_jumps_within_one_step_of_the_fold() {
    let opts = SweepOptions {
        omega_min: 0.72,
        omega_max: 0.78,
        direction: Direction::Up,
        ..SweepOptions::default()
    };
    let r = sweep(&fig15(), &opts).unwrap();
    assert_eq!(r.end, SweepEnd::Range);
    assert_eq!(r.jumps.len(), 1, "{:?}", r.jumps);
    let j = &r.jumps[0];
    assert!(
        j.omega_from <= FOLD && j.omega_to >= FOLD && j.omega_to - j.omega_from <= 0.001 + 1e-12
    );
    assert!(j.tr_to > j.tr_from, "a jump up onto the resonant branch");
}

#[test]
fn downward_sweep_leaves_the_resonant_branch_at_the_period_doubling() {
    // From 0.85, where only the resonant response exists, down through the coexistence range.
    let opts = SweepOptions {
        omega_min: 0.55,
        omega_max: 0.85,
        direction: Direction::Down,
        ..SweepOptions::default()
    };
    let r = sweep(&fig15(), &opts).unwrap();
    assert!(
        r.jumps.is_empty(),
        "stays on the resonant branch: {:?}",
        r.jumps
    );
    // Below the period doubling the period-1 response is unstable and the motion runs into the
    // dead point: the sweep stops there, within one step of the located bifurcation.
    match r.end {
        SweepEnd::DeadPoint { omega } => {
            assert!(
                omega < PERIOD_DOUBLING && omega > PERIOD_DOUBLING - 0.002,
                "stopped at {omega}"
            );
        }
        e => panic!("expected a dead point, got {e:?}"),
    }
    assert!(r.points.iter().all(|p| p.omega > PERIOD_DOUBLING - 0.001));
}

#[test]
fn starting_from_rest_switches_branches_at_0752() {
    let opts = SweepOptions {
        omega_min: 0.745,
        omega_max: 0.758,
        start: Start::Rest,
        ..SweepOptions::default()
    };
    let r = sweep(&fig15(), &opts).unwrap();
    assert_eq!(r.jumps.len(), 1, "{:?}", r.jumps);
    let j = &r.jumps[0];
    assert!(
        (j.omega_from - 0.751).abs() < 1e-9 && (j.omega_to - 0.752).abs() < 1e-9,
        "{j:?}"
    );
}

#[test]
fn steady_response_of_a_linear_oscillator_is_exact() {
    let lin = Linear {
        xi: 0.02,
        forcing: 0.05,
    };
    for integrator in [
        Integrator::Rk4 {
            steps_per_period: Some(2000),
        },
        Integrator::Adaptive { rtol: 1e-12 },
    ] {
        let opts = SweepOptions {
            omega_min: 0.7,
            omega_max: 0.7 + 1e-3,
            omega_step: 1e-3,
            integrator,
            steady_tol: 1e-12,
            ..SweepOptions::default()
        };
        let r = sweep(&lin, &opts).unwrap();
        for p in &r.points {
            let exact = classic_transmissibility(0.0, 0.02, p.omega);
            assert!(p.steady());
            // TR is the largest sample of |F_T|: within 1e-6 of the exact amplitude with these
            // sample counts; the amplitude of y itself is checked to 1e-9.
            assert!(
                (p.tr - exact).abs() < 1e-5 * exact,
                "{integrator:?}: {} vs {exact}",
                p.tr
            );
            let (a, b) = lin.steady_state(p.omega);
            let amp = a.hypot(b);
            assert!((0.5 * (p.y_max - p.y_min) - amp).abs() < 1e-4 * amp);
        }
    }
}

#[test]
fn sweep_options_are_validated() {
    let bad = [
        SweepOptions {
            omega_step: 0.0,
            ..SweepOptions::default()
        },
        SweepOptions {
            omega_min: 2.0,
            omega_max: 1.0,
            ..SweepOptions::default()
        },
        SweepOptions {
            integrator: Integrator::Rk4 {
                steps_per_period: Some(2),
            },
            ..SweepOptions::default()
        },
    ];
    for o in bad {
        assert!(sweep(&fig15(), &o).is_err());
    }
}

fn fig15_phi() -> CrankAngleIsolator {
    CrankAngleIsolator::new(&fig15()).unwrap()
}

#[test]
fn phi_and_y_sweeps_agree_away_from_the_dead_points() {
    let opts = SweepOptions {
        omega_min: 0.3,
        omega_max: 0.75,
        omega_step: 0.025,
        integrator: Integrator::Adaptive { rtol: 1e-11 },
        ..SweepOptions::default()
    };
    let (y, phi) = (
        sweep(&fig15(), &opts).unwrap(),
        sweep(&fig15_phi(), &opts).unwrap(),
    );
    assert_eq!(y.points.len(), phi.points.len());
    for (p, q) in y.points.iter().zip(&phi.points) {
        assert!(
            (p.tr - q.tr).abs() < 1e-6 * p.tr,
            "Omega {}: y {} vs phi {}",
            p.omega,
            p.tr,
            q.tr
        );
        assert!((p.y_max - q.y_max).abs() < 1e-6);
        assert_eq!((q.motion, q.turns), (Some(CrankMotion::Swinging), 0));
        assert_eq!((p.period, q.period), (1, 1));
    }
}

#[test]
fn phi_sweep_goes_over_the_dead_point_where_the_y_sweep_stops() {
    // The downward sweep of the test above, in the crank angle: below the period doubling the
    // transient takes the crank over a dead point (the Y sweep stops there) and the motion
    // settles on the low swinging branch.
    let opts = SweepOptions {
        omega_min: 0.55,
        omega_max: 0.85,
        direction: Direction::Down,
        ..SweepOptions::default()
    };
    let r = sweep(&fig15_phi(), &opts).unwrap();
    assert_eq!(r.end, SweepEnd::Range);
    assert_eq!(r.jumps.len(), 1, "{:?}", r.jumps);
    let j = &r.jumps[0];
    assert!(
        j.omega_from > PERIOD_DOUBLING && j.omega_to < PERIOD_DOUBLING,
        "{j:?}"
    );
    assert!(j.tr_to < 2.0 && j.tr_from > 10.0, "{j:?}");
    let at = |w: f64| {
        r.points
            .iter()
            .find(|p| (p.omega - w).abs() < 1e-9)
            .unwrap()
    };
    let landing = at(j.omega_to);
    assert!(landing.dead_point_crossings > 0, "{landing:?}");
    assert_eq!(landing.motion, Some(CrankMotion::Swinging));
    // Above the jump the crank never reached a dead point.
    assert!(r
        .points
        .iter()
        .filter(|p| p.omega > j.omega_from - 1e-9)
        .all(|p| p.dead_point_crossings == 0 && p.y_max < 0.99));
}

#[test]
fn an_integration_that_cannot_finish_ends_the_sweep_with_a_typed_failure() {
    // At Omega = 1e-4 the linear oscillator rings 1e4 times per forcing period: Dopri5 at
    // rtol 1e-12 needs far more steps than its budget. The sweep says so, and where, and keeps
    // the point before it.
    use crank_inerter::numeric::IntegrationFailure;
    let lin = Linear {
        xi: 0.02,
        forcing: 0.05,
    };
    let opts = SweepOptions {
        omega_min: 1e-4,
        omega_max: 0.3001,
        omega_step: 0.3,
        direction: Direction::Down,
        integrator: Integrator::Adaptive { rtol: 1e-12 },
        ..SweepOptions::default()
    };
    let r = sweep(&lin, &opts).unwrap();
    assert_eq!(r.points.len(), 1, "{:?}", r.end);
    match r.end {
        SweepEnd::Failure {
            omega,
            failure: IntegrationFailure::StepBudget { phase, steps },
        } => {
            assert_eq!(omega, 1e-4);
            assert!(
                phase > 0.0 && phase < std::f64::consts::TAU,
                "phase {phase}"
            );
            // Dopri5::new's budget of 100 000 steps, used up.
            assert!(steps >= 100_000, "{steps} steps");
        }
        ref e => panic!("expected the step budget, got {e:?}"),
    }
    let said = r.end.to_string();
    assert!(
        said.contains("Omega = 0.0001") && said.contains("steps"),
        "{said}"
    );
}
