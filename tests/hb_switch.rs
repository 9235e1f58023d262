//! Branch switching at a period doubling by harmonic balance, against shooting, time-integration
//! sweeps and the independent Python references (tests/reference/REFERENCES.md, sections 1-2).

use crank_inerter::branch::{BranchRequest, BranchSolver, Start};
use crank_inerter::continuation;
use crank_inerter::hb::switch::{doubled_options, switch_period_doublings};
use crank_inerter::hb::{
    series, BalanceProblem, HbOptions, HbSolver, StabilityMethod, SystemBalance,
};
use crank_inerter::model::{Duffing, ForcedSystem, NondimIsolator};
use crank_inerter::periodic::{harmonic_balance, shooting, FrcRequest};
use crank_inerter::response::{EndReason, EventKind, ResponseBranch, ResponsePoint};
use crank_inerter::shooting::{ShootingOptions, ShootingProblem};
use crank_inerter::sweep::{sweep, Direction, Integrator, SweepOptions};

/// Fig. 15's period doubling and the end of its period-2 branch at the margin |y| = 0.99.
const FIG15_PD: f64 = 0.569723929385;
const FIG15_END: f64 = 0.570407998744;

fn fig15() -> NondimIsolator {
    NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap()
}

fn fig15_request() -> FrcRequest {
    FrcRequest {
        omega_min: 0.5,
        omega_max: 0.85,
        limit_margin: 0.01,
        starts: Vec::new(),
    }
}

/// The HB point of a period-`cycle` balance solved at omega from the state of a nearby point.
fn hb_at<S: ForcedSystem>(
    model: &S,
    near: &ResponsePoint,
    cycle: usize,
    omega: f64,
) -> ResponsePoint {
    let h = near.harmonics.expect("an HB point");
    let balance = SystemBalance::with_cycle(model, h, 0, cycle).expect("a balance");
    let mut problem = BalanceProblem::from_balance(balance, 0.01, StabilityMethod::Hill);
    let mut x = near.state.clone();
    let opts = HbOptions::default();
    continuation::newton(&mut problem, &mut x, omega, &opts.continuation).expect("converges");
    problem.outputs(&x, omega)
}

/// The shooting point of period `cycle` solved at omega from the state of a nearby point.
fn shooting_at<S: ForcedSystem>(
    model: &S,
    near: &ResponsePoint,
    cycle: usize,
    omega: f64,
) -> ResponsePoint {
    let opts = ShootingOptions {
        cycle,
        ..ShootingOptions::default()
    };
    let mut problem = ShootingProblem::new(model, 0.01, opts.clone());
    let mut x = near.state.clone();
    continuation::newton(&mut problem, &mut x, omega, &opts.continuation).expect("converges");
    problem.outputs(&x, omega).expect("outputs")
}

fn nearest(branch: &ResponseBranch, omega: f64) -> &ResponsePoint {
    branch
        .points
        .iter()
        .min_by(|a, b| (a.omega - omega).abs().total_cmp(&(b.omega - omega).abs()))
        .expect("a point")
}

/// The one branch of period 2 switched from the period-1 branches.
fn only_doubled(found: Vec<ResponseBranch>) -> ResponseBranch {
    let two: Vec<_> = found.into_iter().filter(|b| b.cycle == 2).collect();
    assert_eq!(two.len(), 1, "one period-2 branch");
    two.into_iter().next().unwrap()
}

#[test]
fn the_period_two_branch_of_fig15_by_hb_agrees_with_shooting_and_the_reference() {
    let model = fig15();
    let req = fig15_request();
    let hb_opts = HbOptions::default();
    let hb = harmonic_balance(&model, &req, &hb_opts).expect("HB response");
    let (found, failed) =
        switch_period_doublings(&model, &req.branch_request(), &hb_opts, &hb.branches, 2);
    assert!(failed.is_empty(), "{failed:?}");
    let by_hb = only_doubled(found);
    let s_opts = ShootingOptions::default();
    let sh = shooting(&model, &req, &s_opts).expect("shooting response");
    let (found, failed) = crank_inerter::shooting::switch::switch_period_doublings(
        &model,
        &req.branch_request(),
        &s_opts,
        &sh.branches,
        2,
    );
    assert!(failed.is_empty(), "{failed:?}");
    let by_shooting = only_doubled(found);
    // Both end at the dead-point margin where the reference does, with no event on the way.
    for (name, b) in [("hb", &by_hb), ("shooting", &by_shooting)] {
        assert_eq!(
            b.end_reason,
            EndReason::DeadPoint,
            "{name}: {}",
            b.end_message
        );
        let end = b.points.last().unwrap().omega;
        assert!(
            (end - FIG15_END).abs() < 1e-8,
            "{name} ends at {end:.12} (reference {FIG15_END})"
        );
        assert!(
            b.points.iter().all(|p| !p.stable),
            "{name}: unstable all along"
        );
        assert!(b.points.iter().all(|p| p.omega >= FIG15_PD - 1e-9));
    }
    eprintln!(
        "Fig. 15: period-2 branch by HB ({} points, H = {:?}) to the margin at {:.12}, by \
         shooting ({} points) at {:.12}; reference {FIG15_END}",
        by_hb.points.len(),
        by_hb.points.last().unwrap().harmonics,
        by_hb.points.last().unwrap().omega,
        by_shooting.points.len(),
        by_shooting.points.last().unwrap().omega
    );
    // Point by point: shooting solved at each HB point's Omega.
    let mut worst = 0.0f64;
    for p in &by_hb.points {
        let q = shooting_at(&model, nearest(&by_shooting, p.omega), 2, p.omega);
        let (a, b) = (p.output(0), q.output(0));
        assert!(
            (a - b).abs() < 1e-6 * b,
            "Omega {}: TR {a} by HB, {b} by shooting",
            p.omega
        );
        worst = worst.max((a - b).abs() / b);
        assert_eq!(p.stable, q.stable, "Omega {}", p.omega);
    }
    eprintln!(
        "  TR by HB and by shooting at the HB points: largest relative difference {worst:.1e}"
    );
    // The reference table's rows, solved by HB at their Omega.
    let rows = [
        (
            0.5699291502,
            10.86991615,
            0.9882509376,
            -0.9816631977,
            1.10867833,
        ),
        (
            0.5701343710,
            10.87382957,
            0.9891313498,
            -0.9816168056,
            1.19406403,
        ),
        (
            0.5703395918,
            10.87558110,
            0.9898021083,
            -0.9815082549,
            1.26980528,
        ),
    ];
    for (omega, tr, y_max, y_min, mu) in rows {
        let p = hb_at(&model, nearest(&by_hb, omega), 2, omega);
        assert!(
            (p.output(0) - tr).abs() < 1e-6 * tr,
            "TR {} at {omega}",
            p.output(0)
        );
        assert!(
            (p.y_max() - y_max).abs() < 1e-8,
            "y_max {} at {omega}",
            p.y_max()
        );
        assert!(
            (p.y_min() - y_min).abs() < 1e-8,
            "y_min {} at {omega}",
            p.y_min()
        );
        let largest = p
            .multipliers
            .iter()
            .map(|m| m.0.hypot(m.1))
            .fold(0.0, f64::max);
        eprintln!(
            "  Omega {omega}: TR {:.8} (ref {tr}), y in [{:.10}, {:.10}], largest multiplier {largest:.8} (ref {mu})",
            p.output(0),
            p.y_min(),
            p.y_max()
        );
        assert!(
            (largest - mu).abs() < 1e-5,
            "multiplier {largest} at {omega}"
        );
    }
}

fn duffing() -> Duffing {
    Duffing {
        xi: 0.1,
        alpha: 1.0,
        forcing: 20.0,
    }
}

/// The Duffing reference (section 2): the asymmetric branch's period doubling and the reverse
/// one where the period-2 bubble rejoins it.
const DUFFING_PD: f64 = 1.423300205200;
const DUFFING_REVERSE_PD: f64 = 1.209264422941;

/// HB coefficients (H harmonics) of the steady motion reached from rest at omega, by RK4 and a
/// discrete Fourier transform of one period: a start on the asymmetric branch that the linear
/// guess would not find.
fn settled_coefficients(model: &Duffing, omega: f64, h: usize) -> Vec<f64> {
    let (n, periods) = (512usize, 300usize);
    let dt = std::f64::consts::TAU / omega / n as f64;
    let f = |t: f64, y: f64, v: f64| {
        model.forcing * (omega * t).cos() - 2.0 * model.xi * v - y - model.alpha * y * y * y
    };
    let (mut y, mut v, mut t) = (0.0, 0.0, 0.0);
    let mut samples = Vec::with_capacity(n);
    for step in 0..n * periods {
        if step >= n * (periods - 1) {
            samples.push(y);
        }
        let (k1y, k1v) = (v, f(t, y, v));
        let (k2y, k2v) = (
            v + 0.5 * dt * k1v,
            f(t + 0.5 * dt, y + 0.5 * dt * k1y, v + 0.5 * dt * k1v),
        );
        let (k3y, k3v) = (
            v + 0.5 * dt * k2v,
            f(t + 0.5 * dt, y + 0.5 * dt * k2y, v + 0.5 * dt * k2v),
        );
        let (k4y, k4v) = (v + dt * k3v, f(t + dt, y + dt * k3y, v + dt * k3v));
        y += dt / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
        v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        t += dt;
    }
    // The last period starts at t = (periods - 1) T: phase theta = 2 pi i / n.
    let mut x = vec![0.0; 2 * h + 1];
    x[0] = samples.iter().sum::<f64>() / n as f64;
    for k in 1..=h {
        for (i, s) in samples.iter().enumerate() {
            let th = std::f64::consts::TAU * (k * i) as f64 / n as f64;
            x[2 * k - 1] += 2.0 * s * th.cos() / n as f64;
            x[2 * k] += 2.0 * s * th.sin() / n as f64;
        }
    }
    x
}

/// The request over [omega_min, 1.6] (margin 0.01) and the start on the asymmetric orbit that
/// the motion from rest settles on at Omega = 1.5 (H = 8).
fn from_the_asymmetric_orbit(model: &Duffing, omega_min: f64) -> (BranchRequest, Start) {
    let request = BranchRequest {
        omega_min,
        omega_max: 1.6,
        margin: 0.01,
        max_points: None,
    };
    let start = Start::State {
        omega: 1.5,
        state: settled_coefficients(model, 1.5, 8),
    };
    (request, start)
}

#[test]
fn the_duffing_period_doubling_route_by_hb_agrees_with_the_reference_and_a_sweep() {
    let model = duffing();
    let opts = HbOptions::default();
    let (request, start) = from_the_asymmetric_orbit(&model, 1.15);
    let solver = HbSolver::new(&model, opts.clone()).expect("valid options");
    let branch = solver.branch(&start, -1.0, &request).expect("traces");
    let pd = branch
        .events
        .iter()
        .find(|e| e.kind == EventKind::PeriodDoubling && e.located)
        .expect("the period doubling near 1.4233");
    assert!(
        (pd.omega - DUFFING_PD).abs() < 1e-8,
        "period doubling at {:.12} (reference {DUFFING_PD})",
        pd.omega
    );
    let reverse = branch
        .events
        .iter()
        .filter(|e| e.kind == EventKind::PeriodDoubling)
        .map(|e| e.omega)
        .min_by(|a, b| {
            (a - DUFFING_REVERSE_PD)
                .abs()
                .total_cmp(&(b - DUFFING_REVERSE_PD).abs())
        })
        .expect("the reverse period doubling");
    assert!(
        (reverse - DUFFING_REVERSE_PD).abs() < 1e-8,
        "reverse PD at {reverse}"
    );
    let (found, failed) =
        switch_period_doublings(&model, &request, &opts, std::slice::from_ref(&branch), 2);
    assert!(failed.is_empty(), "{failed:?}");
    // The branch from 1.5 turns at the symmetry-breaking branch point and comes back as the
    // mirror orbit: two bubbles (mirror images), each traced once from its period doubling.
    let two: Vec<_> = found.into_iter().filter(|b| b.cycle == 2).collect();
    assert_eq!(two.len(), 2, "the bubble and its mirror image");
    let bubble = two
        .into_iter()
        .find(|b| (b.points[0].omega - DUFFING_PD).abs() < 0.01)
        .expect("a bubble from the period doubling near 1.4233");
    // The bubble is stable and rejoins at the reverse period doubling (bracketed).
    assert_eq!(
        bubble.end_reason,
        EndReason::Rejoins,
        "{}",
        bubble.end_message
    );
    let back = bubble.points.last().unwrap().omega;
    assert!(
        (back - DUFFING_REVERSE_PD).abs() < 2e-4,
        "rejoins at {back} (reference {DUFFING_REVERSE_PD})"
    );
    let inside: Vec<_> = bubble
        .points
        .iter()
        .filter(|p| p.omega > DUFFING_REVERSE_PD + 0.01 && p.omega < DUFFING_PD - 0.01)
        .collect();
    assert!(inside.len() > 10 && inside.iter().all(|p| p.stable));
    // A downward sweep from the asymmetric orbit settles on the same period-2 motion.
    let sweep_opts = SweepOptions {
        omega_min: 1.25,
        omega_max: 1.5,
        omega_step: 0.05,
        direction: Direction::Down,
        integrator: Integrator::Adaptive { rtol: 1e-11 },
        ..SweepOptions::default()
    };
    let swept = sweep(&model, &sweep_opts).expect("sweeps");
    let mut period_two = 0;
    for s in &swept.points {
        let (cycle, near) = if s.omega < DUFFING_PD {
            (2, nearest(&bubble, s.omega))
        } else {
            (1, nearest(&branch, s.omega))
        };
        assert_eq!(s.period, cycle, "Omega {}", s.omega);
        let p = hb_at(&model, near, cycle, s.omega);
        // The sweep's state at forcing phase 0 is one of the cycle's points of the HB orbit
        // (theta = 2 pi k), or of its mirror image -y(theta + pi).
        let pf = cycle as f64;
        let on_orbit = (0..2 * cycle).any(|k| {
            let psi = std::f64::consts::PI * k as f64 / pf;
            let d = series(&p.state, psi);
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            (sign * d[0] - s.q0).abs() < 1e-6 && (sign * d[1] / pf - s.dq0).abs() < 1e-6
        });
        assert!(
            on_orbit,
            "Omega {}: the sweep's state ({}, {}) is on no point of the HB orbit",
            s.omega, s.q0, s.dq0
        );
        period_two += usize::from(cycle == 2);
    }
    assert!(period_two >= 3, "{period_two} sweep points on the bubble");
    eprintln!(
        "Duffing: PD {:.12} (ref {DUFFING_PD}), reverse PD {reverse:.12} (ref \
         {DUFFING_REVERSE_PD}); the bubble ({} points, stable) rejoins at {back:.9}; {} sweep \
         points ({period_two} of period 2) on the HB orbits to 1e-6",
        pd.omega,
        bubble.points.len(),
        swept.points.len()
    );
    // The doubled options double the harmonics and the cycle.
    let d = doubled_options(&opts, 1, 16);
    assert_eq!(d.cycle, 2);
}

/// The Duffing branch traced down from the asymmetric orbit at 1.5 turns at a
/// symmetry-breaking branch point near Omega = 1.155, where it meets the symmetric orbit (odd
/// harmonics only, y(theta + pi) = -y(theta)). Along the symmetric orbit that point is a simple
/// branch point: HB and shooting locate it at the same Omega (1e-8), and the switch there by HB
/// lands on the asymmetric orbit, which shooting solves at each of its points to the same peak
/// (1e-8, relative) and stability; shooting's own switch lands on the orbit HB solves.
#[test]
fn the_duffing_symmetry_breaking_branch_point_is_located_and_switched_by_hb_and_shooting() {
    use crank_inerter::branch::trace_through;
    use crank_inerter::response::ResponseEvent;
    use crank_inerter::shooting::ShootingSolver;
    let model = duffing();
    let (request, start) = from_the_asymmetric_orbit(&model, 1.1);
    let hb = HbSolver::new(&model, HbOptions::default()).expect("valid options");
    let asymmetric = hb.branch(&start, -1.0, &request).expect("traces");
    let turn = asymmetric
        .events
        .iter()
        .find(|e| e.kind == EventKind::BranchPoint)
        .expect("the asymmetric orbit meets the symmetric one");
    // The symmetric orbit there: the turning point's even harmonics dropped, solved again.
    let odd: Vec<f64> = turn
        .point
        .state
        .iter()
        .enumerate()
        .map(|(k, v)| if k.div_ceil(2) % 2 == 1 { *v } else { 0.0 })
        .collect();
    let near = BranchRequest {
        omega_min: turn.omega - 0.03,
        omega_max: turn.omega + 0.03,
        ..request
    };
    let on_symmetric = Start::State {
        omega: turn.omega + 0.01,
        state: odd,
    };
    let symmetric = trace_through(&hb, &on_symmetric, &near).expect("traces");
    assert!(symmetric.points.iter().all(|q| even_share(&q.state) < 1e-9));
    let located = |b: &ResponseBranch| -> Option<ResponseEvent> {
        b.events
            .iter()
            .find(|e| e.kind == EventKind::BranchPoint && e.located && e.direction.is_some())
            .cloned()
    };
    let bp = located(&symmetric).unwrap_or_else(|| {
        panic!(
            "HB locates the branch point: {} points {:?} .. {:?}, {:?}",
            symmetric.points.len(),
            symmetric.points.first().map(|q| q.omega),
            symmetric.points.last().map(|q| q.omega),
            symmetric
                .events
                .iter()
                .map(|e| (e.kind, e.omega, e.located, e.direction.is_some()))
                .collect::<Vec<_>>()
        )
    });
    assert!(
        (bp.omega - turn.omega).abs() < 1e-2,
        "at {} and {}",
        bp.omega,
        turn.omega
    );
    // Shooting along the symmetric orbit, from HB's state at phase 0.
    let phase_zero = |q: &ResponsePoint| {
        let d = series(&q.state, 0.0);
        vec![d[0], d[1]]
    };
    let shooter = ShootingSolver::new(&model, ShootingOptions::default()).expect("options");
    let from = Start::State {
        omega: symmetric.points[0].omega,
        state: phase_zero(&symmetric.points[0]),
    };
    let shot = trace_through(&shooter, &from, &near).expect("shoots");
    let shot_bp = located(&shot).expect("shooting locates the branch point");
    assert!(
        (shot_bp.omega - bp.omega).abs() < 1e-8,
        "HB {:.12} vs shooting {:.12}",
        bp.omega,
        shot_bp.omega
    );
    let switch = |e: &ResponseEvent| Start::Switch {
        omega: e.omega,
        state: e.point.state.clone(),
        direction: e.direction.clone().expect("a direction"),
    };
    let short = BranchRequest {
        max_points: Some(12),
        ..near
    };
    for sign in [1.0, -1.0] {
        let by_hb = hb.branch(&switch(&bp), sign, &short).expect("HB switches");
        let away: Vec<_> = by_hb
            .points
            .iter()
            .filter(|q| even_share(&q.state) > 1e-3)
            .collect();
        assert!(
            away.len() >= 3,
            "HB's switch {sign} leaves the symmetric orbit"
        );
        for q in away {
            let at = ResponsePoint {
                state: phase_zero(q),
                ..q.clone()
            };
            let s = shooting_at(&model, &at, 1, q.omega);
            let (a, b) = (q.outputs[0], s.outputs[0]);
            assert!(
                (a - b).abs() < 1e-8 * a.abs().max(1.0),
                "at {}: {a} vs {b}",
                q.omega
            );
            assert_eq!(q.stable, s.stable, "stability at {}", q.omega);
        }
        let by_shooting = shooter
            .branch(&switch(&shot_bp), sign, &short)
            .expect("switches");
        let mut compared = 0;
        for s in &by_shooting.points[1..] {
            let h = hb_at(&model, nearest(&by_hb, s.omega), 1, s.omega);
            if even_share(&h.state) < 1e-3 {
                continue; // HB from the nearest point fell back onto the symmetric orbit
            }
            let (a, b) = (s.outputs[0], h.outputs[0]);
            assert!(
                (a - b).abs() < 1e-8 * a.abs().max(1.0),
                "at {}: {a} vs {b}",
                s.omega
            );
            compared += 1;
        }
        assert!(
            compared >= 3,
            "{compared} points of shooting's switch compared"
        );
    }
}

/// The driver's switch at branch points (`periodic::switch_at_branch_points`) on the Duffing
/// oscillator: from the response HB traces over [1, 1.6] (the symmetric orbit, from the range's
/// end) it traces one branch, the asymmetric orbit, passing the branch point; shooting's switch
/// from its own symmetric orbit lands on the orbit HB solves at each of its points (TR 1e-8,
/// stability); given both branches, nothing is left to switch to.
#[test]
fn the_drivers_switch_at_branch_points_traces_the_asymmetric_duffing_orbit_once_by_hb_and_shooting()
{
    use crank_inerter::branch::trace_through;
    use crank_inerter::periodic::switch_at_branch_points;
    use crank_inerter::shooting::ShootingSolver;
    let model = duffing();
    let req = FrcRequest {
        omega_min: 1.0,
        omega_max: 1.6,
        ..FrcRequest::default()
    };
    let hb = HbSolver::new(&model, HbOptions::default()).expect("valid options");
    let (resp, _) = crank_inerter::periodic::frequency_response_of_each(&hb, &req).expect("traces");
    let is_bp = |e: &&crank_inerter::response::ResponseEvent| e.kind == EventKind::BranchPoint;
    let bp = resp
        .branches
        .iter()
        .flat_map(|b| b.events.iter().filter(is_bp))
        .find(|e| e.located)
        .expect("the symmetric orbit's branch point")
        .clone();
    assert!((bp.omega - 1.15566707797).abs() < 1e-9, "at {}", bp.omega);
    let switched = switch_at_branch_points(&hb, &resp.branches, &req.branch_request(), 8);
    assert!(switched.failed.is_empty(), "{:?}", switched.failed);
    assert!(switched.unlocated.is_empty(), "{:?}", switched.unlocated);
    let found = switched.branches;
    assert_eq!(found.len(), 1, "one branch switched onto");
    let asymmetric = &found[0];
    assert!(asymmetric
        .events
        .iter()
        .filter(is_bp)
        .any(|e| e.omega == bp.omega));
    assert!(asymmetric
        .points
        .iter()
        .all(|q| even_share(&q.state) > 1e-3));
    let known: Vec<ResponseBranch> = resp.branches.iter().chain(&found).cloned().collect();
    let again = switch_at_branch_points(&hb, &known, &req.branch_request(), 8);
    assert!(
        again.branches.is_empty(),
        "both branches known: nothing to switch to"
    );
    // Shooting: its symmetric orbit about the branch point, from HB's state near it.
    let near = BranchRequest {
        omega_min: bp.omega - 0.03,
        omega_max: bp.omega + 0.03,
        margin: 0.01,
        max_points: None,
    };
    let symmetric = resp
        .branches
        .iter()
        .find(|b| b.events.iter().any(|e| e.omega == bp.omega))
        .expect("the symmetric orbit");
    // (The orbit is S-shaped: its point just before the branch point, on that sheet.)
    let before = &symmetric.points[bp.after];
    let d = series(&before.state, 0.0);
    let from = Start::State {
        omega: before.omega,
        state: vec![d[0], d[1]],
    };
    let shooter = ShootingSolver::new(&model, ShootingOptions::default()).expect("options");
    let shot = trace_through(&shooter, &from, &near).expect("shoots");
    let shot_bp = shot
        .events
        .iter()
        .find(|e| e.kind == EventKind::BranchPoint && e.located)
        .expect("shooting locates the branch point");
    assert!(
        (shot_bp.omega - bp.omega).abs() < 1e-8,
        "HB {:.12} vs shooting {:.12}",
        bp.omega,
        shot_bp.omega
    );
    let by_shooting = switch_at_branch_points(&shooter, &[shot], &near, 8);
    assert!(by_shooting.failed.is_empty(), "{:?}", by_shooting.failed);
    let by_shooting = by_shooting.branches;
    assert_eq!(by_shooting.len(), 1, "one branch switched onto by shooting");
    let mut compared = 0;
    for s in &by_shooting[0].points {
        let h = hb_at(&model, nearest(asymmetric, s.omega), 1, s.omega);
        if even_share(&h.state) < 1e-3 || (s.omega - bp.omega).abs() < 5e-3 {
            continue; // near the branch point HB from the nearest point may land on either orbit
        }
        let (a, b) = (s.outputs[0], h.outputs[0]);
        assert!(
            (a - b).abs() < 1e-8 * a.abs().max(1.0),
            "at {}: {a} vs {b}",
            s.omega
        );
        assert_eq!(s.stable, h.stable, "stability at {}", s.omega);
        compared += 1;
    }
    assert!(
        compared >= 5,
        "{compared} points of shooting's switch compared"
    );
}

/// The share of even harmonics (the mean included) in HB coefficients [c0, a1, b1, ...]: zero
/// for an orbit with y(theta + pi) = -y(theta).
fn even_share(x: &[f64]) -> f64 {
    let total: f64 = x.iter().map(|v| v * v).sum();
    let even: f64 = x
        .iter()
        .enumerate()
        .filter(|(k, _)| *k == 0 || k.div_ceil(2) % 2 == 0)
        .map(|(_, v)| v * v)
        .sum();
    (even / total.max(1e-300)).sqrt()
}
