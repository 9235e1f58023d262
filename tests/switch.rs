//! Branch switching at a period doubling, against the independent Python shooting code of
//! `tests/reference/` (REFERENCES.md, section 2): the Duffing oscillator
//! y'' + 0.2 y' + y + y^3 = 20 cos(Omega tau) has a supercritical period doubling at
//! Omega = 1.423300205200 on its asymmetric period-1 branch; the stable period-2 branch that
//! starts there runs down to the reverse period doubling at 1.209264422941, where it shrinks
//! back onto the period-1 orbit.

use crank_inerter::branch::{BranchRequest, BranchSolver, Start};
use crank_inerter::continuation;
use crank_inerter::model::Duffing;
use crank_inerter::response::{EndReason, EventKind, ResponseEvent};
use crank_inerter::shooting::switch::period_doubled_start;
use crank_inerter::shooting::{ShootingOptions, ShootingProblem, ShootingSolver};

const PD: f64 = 1.423300205200;
const REVERSE_PD: f64 = 1.209264422941;

fn duffing() -> Duffing {
    Duffing {
        xi: 0.1,
        alpha: 1.0,
        forcing: 20.0,
    }
}

/// The period doubling of the asymmetric period-1 branch through the orbit that a run from
/// rest reaches at Omega = 1.5 (x0 = (2.9945780624, -0.7592049939) in y and dy/dtau).
fn period_doubling() -> ResponseEvent {
    let model = duffing();
    let solver = ShootingSolver::new(&model, ShootingOptions::default()).expect("valid options");
    // x = (y(0), dy/dtheta(0)) with theta = Omega tau.
    let start = Start::Guess {
        omega: 1.5,
        amplitude: 2.9945780624,
        sine: -0.7592049939 / 1.5,
    };
    let request = BranchRequest {
        omega_min: 1.3,
        omega_max: 1.6,
        margin: 0.01,
        max_points: None,
    };
    let branch = solver.branch(&start, -1.0, &request).expect("traces");
    branch
        .events
        .iter()
        .find(|e| e.kind == EventKind::PeriodDoubling && (e.omega - PD).abs() < 1e-3)
        .cloned()
        .expect("the period doubling near 1.4233")
}

#[test]
fn the_period_two_branch_from_a_period_doubling_matches_the_independent_shooting_code() {
    let pd = period_doubling();
    assert!(
        (pd.omega - PD).abs() < 1e-10,
        "period doubling at {} (reference {PD})",
        pd.omega
    );
    let model = duffing();
    let opts = ShootingOptions::default();
    let (x1, omega1, doubled) =
        period_doubled_start(&model, 0.01, &opts, (&pd.point.state, pd.omega), 1e-2)
            .expect("a point on the period-2 branch");
    assert_eq!(doubled.cycle, 2);
    // Supercritical: the period-2 branch leaves towards lower Omega.
    assert!(omega1 < pd.omega, "start at {omega1}");
    // Traced on through the rejoin (stop_at_branch_point off, as period_doubled_start leaves
    // it), the bubble is a closed curve (the period-2 orbit, then its copy shifted by one
    // forcing period): the branch must end by coming back through its start (it went round
    // four times in 400 points, 40 s, before it did), well within this point limit.
    let mut traced = doubled.clone();
    traced.continuation.max_points = 300;
    let solver = ShootingSolver::new(&model, traced).expect("valid options");
    let request = BranchRequest {
        omega_min: 1.15,
        omega_max: 1.5,
        margin: 0.01,
        max_points: None,
    };
    let start = Start::State {
        omega: omega1,
        state: x1,
    };
    let branch = solver.branch(&start, -1.0, &request).expect("traces");
    assert_eq!(
        branch.end_reason,
        EndReason::Closed,
        "{}",
        branch.end_message
    );
    // It rejoins the period-1 orbit at the reverse period doubling: a branch point of the
    // doubled problem, bracketed by continuation (the event is the first point past it)...
    let rejoin = branch
        .events
        .iter()
        .filter(|e| e.kind == EventKind::BranchPoint)
        .min_by(|a, b| {
            (a.omega - REVERSE_PD)
                .abs()
                .total_cmp(&(b.omega - REVERSE_PD).abs())
        })
        .expect("a branch point where the period-2 branch rejoins");
    let back = rejoin.omega;
    assert!(
        (back - REVERSE_PD).abs() < 1e-4,
        "rejoins at {back} (reference {REVERSE_PD})"
    );
    // ... and located as the period doubling of the period-1 orbit it rejoins: a period-1
    // branch from the rejoining state.
    let period_one = ShootingSolver::new(&model, opts.clone()).expect("valid options");
    let near_rejoin = BranchRequest {
        omega_min: back - 0.02,
        omega_max: back + 0.02,
        margin: 0.01,
        max_points: None,
    };
    let rejoin_start = Start::State {
        omega: back,
        state: rejoin.point.state.clone(),
    };
    let located = [-1.0, 1.0]
        .into_iter()
        .filter_map(|dir| period_one.branch(&rejoin_start, dir, &near_rejoin).ok())
        .flat_map(|b| b.events)
        .filter(|e| e.kind == EventKind::PeriodDoubling)
        .map(|e| e.omega)
        .min_by(|a, b| (a - REVERSE_PD).abs().total_cmp(&(b - REVERSE_PD).abs()))
        .expect("the period-1 orbit's period doubling near the rejoin");
    assert!(
        (located - REVERSE_PD).abs() < 1e-10,
        "reverse period doubling at {located} (reference {REVERSE_PD})"
    );
    // Stable in between, as the reference finds (supercritical on both sides).
    let inside: Vec<_> = branch
        .points
        .iter()
        .filter(|p| p.omega > REVERSE_PD + 0.01 && p.omega < PD - 0.01)
        .collect();
    assert!(inside.len() > 10);
    assert!(
        inside.iter().all(|p| p.stable),
        "the period-2 bubble is stable"
    );
    // One row of the reference table, solved at its Omega from the nearest point.
    let (omega, y_max, y_min) = (1.3519549444, 3.4753318619, -4.1709520319);
    let near = inside
        .iter()
        .min_by(|a, b| (a.omega - omega).abs().total_cmp(&(b.omega - omega).abs()))
        .expect("a point near the reference row");
    let mut problem = ShootingProblem::new(&model, 0.01, doubled.clone());
    let mut x = near.state.clone();
    continuation::newton(&mut problem, &mut x, omega, &doubled.continuation).expect("converges");
    let p = problem.outputs(&x, omega).expect("outputs");
    let (a, b) = (p.y_max(), p.y_min());
    let mirror = (-b, -a); // the mirror orbit has y_max <-> -y_min
    let close = |(u, v): (f64, f64)| (u - y_max).abs() < 1e-8 && (v - y_min).abs() < 1e-8;
    eprintln!(
        "PD {:.12} (ref {PD}); switched to Omega {omega1:.9}; rejoins at {back:.12}, located \
         {located:.12} (ref {REVERSE_PD}); {} points, {} inside the bubble; y in [{b:.10}, \
         {a:.10}] at {omega}",
        pd.omega,
        branch.points.len(),
        inside.len()
    );
    assert!(
        close((a, b)) || close(mirror),
        "y in [{b}, {a}] at {omega}; reference [{y_min}, {y_max}]"
    );
}

#[test]
fn a_doubled_cycle_outside_one_to_eight_is_refused_naming_the_option() {
    let opts = ShootingOptions {
        cycle: 16,
        ..ShootingOptions::default()
    };
    let e = opts.validate().unwrap_err().to_string();
    assert!(e.contains("cycle") && e.contains("[1, 8]"), "{e}");
}

#[test]
fn switching_where_there_is_no_period_doubling_is_refused_with_the_reason() {
    use crank_inerter::shooting::switch::flip_vector;
    use crank_inerter::shooting::{ShootingError, SwitchFailure};
    // At rest the damped linearisation's multipliers are a complex pair inside the circle.
    let model = duffing();
    let opts = ShootingOptions::default();
    let e = flip_vector(&model, &[0.0, 0.0], 1.0, &opts).unwrap_err();
    assert!(
        matches!(
            e,
            ShootingError::Switch {
                reason: SwitchFailure::NoMultiplierAtMinusOne { .. },
                ..
            }
        ),
        "{e}"
    );
    // A state that is not the model's shooting state (q, dq/dtheta) is refused by its size.
    let e = period_doubled_start(&model, 0.01, &opts, (&[0.0, 0.0, 0.0], 1.0), 1e-2).unwrap_err();
    assert!(
        matches!(
            e,
            ShootingError::Switch {
                reason: SwitchFailure::StateSize {
                    len: 3,
                    expected: 2
                },
                ..
            }
        ),
        "{e}"
    );
}
