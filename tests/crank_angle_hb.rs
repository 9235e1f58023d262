//! Harmonic balance in the crank angle: exact partials and Jacobian, agreement with shooting in
//! phi and with harmonic balance in Y, the turning crank, and the swinging branches that go on
//! towards the separatrix (the dead point as a saddle) where the Y formulation has to stop.

use std::f64::consts::{PI, TAU};

use crank_inerter::continuation::{newton, ContinuationOptions, Problem};
use crank_inerter::hb::phi::{self, PhiBalance, PhiHbProblem};
use crank_inerter::hb::{self, FrcRequest, Harmonics, HbOptions};
use crank_inerter::model::{CrankAngleIsolator, CrankGeometry, NondimIsolator};
use crank_inerter::periodic::StartPoint;
use crank_inerter::response::{CrankMotion, EventKind, FrequencyResponse};
use crank_inerter::shooting::crank_angle::PhiShooting;
use crank_inerter::shooting::ShootingOptions;
use faer::Mat;

fn fig15() -> (NondimIsolator, CrankAngleIsolator) {
    let nd = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let ca = CrankAngleIsolator::new(&nd).unwrap();
    (nd, ca)
}

fn request(lo: f64, hi: f64, starts: Vec<StartPoint>) -> FrcRequest {
    FrcRequest {
        omega_min: lo,
        omega_max: hi,
        limit_margin: 0.01,
        starts,
    }
}

fn hb_phi(ca: &CrankAngleIsolator, req: &FrcRequest, turns: i32) -> FrequencyResponse {
    crank_inerter::periodic::phi_harmonic_balance(ca, req, &HbOptions::default(), turns, 1).unwrap()
}

/// Fig. 15's turning crank over Omega in [0.3, 2], by HB in phi from a turn at Omega 0.7.
fn turning_crank(ca: &CrankAngleIsolator) -> FrequencyResponse {
    let start = StartPoint {
        omega: 0.7,
        amplitude: 2.6214,
        sine: 0.974,
    };
    hb_phi(ca, &request(0.3, 2.0, vec![start]), 1)
}

#[test]
fn phi_partials_are_derivatives_of_the_residual() {
    let (_, ca) = fig15();
    let mut worst = 0.0f64;
    for i in 0..24 {
        let phi = -3.0 + 0.27 * i as f64;
        let (v, a, th) = (
            0.8 - 0.07 * i as f64,
            0.3 * (i as f64).sin(),
            0.4 * i as f64,
        );
        let p = ca.partials(phi, v, a, th);
        assert!((p.r - ca.residual(phi, v, a, th)).abs() < 1e-13);
        let h = 1e-6;
        let fd = |f: &dyn Fn(f64) -> f64, x: f64| (f(x + h) - f(x - h)) / (2.0 * h);
        let d_phi = fd(&|x| ca.residual(x, v, a, th), phi);
        let d_v = fd(&|x| ca.residual(phi, x, a, th), v);
        let d_a = fd(&|x| ca.residual(phi, v, x, th), a);
        let y3 = fd(&|x| ca.position(x).y_phiphi, phi);
        for (exact, approx) in [
            (p.d_phi, d_phi),
            (p.d_v, d_v),
            (p.d_a, d_a),
            (ca.position(phi).y_phiphiphi, y3),
        ] {
            worst = worst.max((exact - approx).abs() / (1.0 + exact.abs()));
        }
    }
    assert!(worst < 1e-8, "worst relative difference {worst:e}");
}

#[test]
fn phi_acceleration_partials_are_its_derivatives() {
    // The acceleration that shooting in phi integrates, and its partials in phi and phi' (the
    // variational equations), without and with the device's smoothed friction: the
    // acceleration solves the residual, and the partials equal central differences of it.
    let (_, mut ca) = fig15();
    for friction in [0.0, 0.05] {
        ca.friction = crank_inerter::model::Friction::new(friction, 0.3).unwrap();
        let mut worst = 0.0f64;
        for i in 0..24 {
            let phi = -3.0 + 0.27 * i as f64;
            let (v, th) = (0.8 - 0.07 * i as f64, 0.4 * i as f64);
            let (a, a_phi, a_v) = ca.acceleration_with_partials(phi, v, th);
            assert!((a - ca.acceleration(phi, v, th)).abs() < 1e-12 * (1.0 + a.abs()));
            assert!(ca.residual(phi, v, a, th).abs() < 1e-12 * (1.0 + a.abs()));
            let h = 1e-6;
            let fd = |f: &dyn Fn(f64) -> f64, x: f64| (f(x + h) - f(x - h)) / (2.0 * h);
            let d_phi = fd(&|x| ca.acceleration(x, v, th), phi);
            let d_v = fd(&|x| ca.acceleration(phi, x, th), v);
            for (exact, approx) in [(a_phi, d_phi), (a_v, d_v)] {
                worst = worst.max((exact - approx).abs() / (1.0 + exact.abs()));
            }
        }
        assert!(
            worst < 1e-8,
            "friction {friction}: worst relative difference {worst:e}"
        );
    }
}

#[test]
fn phi_hb_jacobian_is_the_derivative_of_its_residual() {
    let (_, ca) = fig15();
    for turns in [0, 1] {
        let mut hb = PhiBalance::new(&ca, turns, 6).unwrap();
        let n = hb.dim();
        let x: Vec<f64> = (0..n)
            .map(|i| if i == 0 { 1.4 } else { 0.3 / (i * i) as f64 })
            .collect();
        let omega = 0.73;
        let (mut r, mut jw) = (vec![0.0; n], vec![0.0; n]);
        let mut jx = Mat::<f64>::zeros(n, n);
        hb.jacobian(&x, omega, &mut r, &mut jx, &mut jw).unwrap();
        let h = 1e-7;
        let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
        let mut worst = 0.0f64;
        for j in 0..=n {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            let (mut wp, mut wm) = (omega, omega);
            if j < n {
                xp[j] += h;
                xm[j] -= h;
            } else {
                wp += h;
                wm -= h;
            }
            hb.residual(&xp, wp, &mut rp).unwrap();
            hb.residual(&xm, wm, &mut rm).unwrap();
            for i in 0..n {
                let fd = (rp[i] - rm[i]) / (2.0 * h);
                let exact = if j < n { jx[(i, j)] } else { jw[i] };
                worst = worst.max((fd - exact).abs());
            }
        }
        assert!(worst < 1e-7, "turns {turns}: worst difference {worst:e}");
    }
}

#[test]
fn phi_hb_and_phi_shooting_agree_on_the_swinging_branches() {
    let (_, ca) = fig15();
    let r = hb_phi(&ca, &request(0.3, 1.25, vec![]), 0);
    assert_eq!(r.branches.len(), 2);
    // The events of Fig. 15 (HB and shooting in Y agree on them to 1e-9, tests/shooting.rs).
    let event = |kind| {
        r.branches
            .iter()
            .flat_map(|b| &b.events)
            .find(|e| e.kind == kind)
            .map(|e| e.omega)
            .unwrap()
    };
    assert!((event(EventKind::Fold) - 0.7585186564).abs() < 1e-8);
    assert!((event(EventKind::PeriodDoubling) - 0.5697239294).abs() < 1e-8);
    // Every tenth point with Omega >= 0.55 re-solved by shooting in phi from its initial state.
    let mut checked = 0;
    for b in &r.branches {
        for p in b.points.iter().step_by(10).filter(|p| p.omega >= 0.55) {
            let mut s = phi::phase_zero_state(&p.state, 0, 1).to_vec();
            let mut sh = PhiShooting::new(&ca, 0, ShootingOptions::default());
            newton(&mut sh, &mut s, p.omega, &ContinuationOptions::default()).unwrap();
            let q = sh.outputs(&s, p.omega).unwrap();
            assert!(
                (q.output(crank_inerter::model::isolator_outputs::TR_PEAK)
                    - p.output(crank_inerter::model::isolator_outputs::TR_PEAK))
                .abs()
                    < 1e-7 * p.output(crank_inerter::model::isolator_outputs::TR_PEAK),
                "Omega {}: shooting {} vs HB {}",
                p.omega,
                q.output(crank_inerter::model::isolator_outputs::TR_PEAK),
                p.output(crank_inerter::model::isolator_outputs::TR_PEAK)
            );
            assert_eq!(q.stable, p.stable, "Omega {}", p.omega);
            assert_eq!(p.motion, Some(CrankMotion::Swinging));
            checked += 1;
        }
    }
    assert!(checked >= 6, "{checked}");
}

#[test]
fn phi_hb_agrees_with_y_hb_away_from_the_dead_points() {
    let (nd, ca) = fig15();
    let y = crank_inerter::periodic::harmonic_balance(
        &nd,
        &request(0.1, 0.7, vec![]),
        &HbOptions {
            harmonics: Harmonics::Fixed(32),
            ..HbOptions::default()
        },
    )
    .unwrap();
    let g = CrankGeometry::nondimensional(10.0, 10.0).unwrap();
    let h = 32;
    let mut problem = PhiHbProblem::new(&ca, 0, h).unwrap();
    let mut checked = 0;
    for p in y.branches[0].points.iter().filter(|p| p.y_max() < 0.8) {
        // The crank angle phi(Y(theta)) on a grid, projected on H harmonics: the first guess.
        let m = 256;
        let mut x = vec![0.0; 2 * h + 1];
        let (ys, _, _) = hb::series_grid(&p.state, m);
        for (i, yi) in ys.iter().enumerate() {
            let t = TAU * i as f64 / m as f64;
            let ph = g.phi(*yi);
            x[0] += ph / m as f64;
            for k in 1..=h {
                let (s, c) = (k as f64 * t).sin_cos();
                x[2 * k - 1] += 2.0 * ph * c / m as f64;
                x[2 * k] += 2.0 * ph * s / m as f64;
            }
        }
        newton(
            &mut problem,
            &mut x,
            p.omega,
            &ContinuationOptions::default(),
        )
        .unwrap();
        let q = problem.outputs(&x, p.omega);
        assert!(
            (q.output(crank_inerter::model::isolator_outputs::TR_PEAK)
                - p.output(crank_inerter::model::isolator_outputs::TR_PEAK))
            .abs()
                < 1e-8 * p.output(crank_inerter::model::isolator_outputs::TR_PEAK),
            "Omega {}: phi {} vs Y {}",
            p.omega,
            q.output(crank_inerter::model::isolator_outputs::TR_PEAK),
            p.output(crank_inerter::model::isolator_outputs::TR_PEAK)
        );
        assert!((q.y_max() - p.y_max()).abs() < 1e-9);
        assert_eq!(q.stable, p.stable);
        checked += 1;
        if checked == 8 {
            break;
        }
    }
    assert_eq!(checked, 8);
}

#[test]
fn phi_hb_and_phi_shooting_find_the_same_turning_crank() {
    let (_, ca) = fig15();
    let r = turning_crank(&ca);
    let b = &r.branches[0];
    assert!(b
        .points
        .iter()
        .all(|p| p.motion == Some(CrankMotion::Turning)));
    let fold = b.events.iter().find(|e| e.kind == EventKind::Fold).unwrap();
    let pd = b
        .events
        .iter()
        .find(|e| e.kind == EventKind::PeriodDoubling)
        .unwrap();
    // Each event integrated over one period from its HB initial state: periodic to 1e-8 (the
    // shooting residual; Newton at fixed Omega is singular at a fold) and the same TR.
    for e in [fold, pd] {
        let s = phi::phase_zero_state(&e.point.state, 1, 1);
        let mut sh = PhiShooting::new(&ca, 1, ShootingOptions::default());
        let mut res = [0.0; 2];
        sh.residual(&s, e.omega, &mut res).unwrap();
        assert!(
            res[0].hypot(res[1]) < 1e-8,
            "{:?}: periodicity {res:?}",
            e.kind
        );
        let q = sh.outputs(&s, e.omega).unwrap();
        assert!(
            (q.output(crank_inerter::model::isolator_outputs::TR_PEAK)
                - e.point
                    .output(crank_inerter::model::isolator_outputs::TR_PEAK))
            .abs()
                < 1e-7
                    * e.point
                        .output(crank_inerter::model::isolator_outputs::TR_PEAK),
            "{:?} at {}: shooting {} vs HB {}",
            e.kind,
            e.omega,
            q.output(crank_inerter::model::isolator_outputs::TR_PEAK),
            e.point
                .output(crank_inerter::model::isolator_outputs::TR_PEAK)
        );
    }
    // Where shooting in phi puts them (tests/crank_angle.rs): fold 1.2762, TR above 40.
    assert!(
        (fold.omega - 1.2762).abs() < 1e-3
            && fold
                .point
                .output(crank_inerter::model::isolator_outputs::TR_PEAK)
                > 40.0
    );
    assert!((pd.omega - 0.5806).abs() < 1e-3, "PD at {}", pd.omega);
}

#[test]
fn swinging_branches_approach_the_separatrix_where_y_stops() {
    // Below the period doubling the resonant branch goes on, unstable, towards the saddle at the
    // upper dead point phi = pi: the crank lingers ever longer there without going over it.
    let (_, ca) = fig15();
    let r = hb_phi(&ca, &request(0.3, 1.25, vec![]), 0);
    let b = r
        .branches
        .iter()
        .find(|b| b.events.iter().any(|e| e.kind == EventKind::PeriodDoubling))
        .unwrap();
    let low = b
        .points
        .iter()
        .min_by(|p, q| p.omega.total_cmp(&q.omega))
        .unwrap();
    assert!(low.omega < 0.301, "{}", low.omega);
    assert!(
        low.y_max() > 0.99999 && low.y_max() < 1.0,
        "{}",
        low.y_max()
    );
    assert_eq!(low.motion, Some(CrankMotion::Swinging));
    assert!(!low.stable);
    // The instability is the saddle's: the largest multiplier is huge, which is why shooting
    // (whose Newton error grows with it) stops near Omega = 0.52 and HB does not.
    let mu = low.multipliers[0].0.hypot(low.multipliers[0].1);
    assert!(mu > 1e6, "largest multiplier {mu:e}");
    // The point is converged in H: twice the harmonics give the same TR.
    let h = low.harmonics.unwrap();
    let mut x = vec![0.0; 4 * h + 1];
    x[..low.state.len()].copy_from_slice(&low.state);
    let mut p2 = PhiHbProblem::new(&ca, 0, 2 * h).unwrap();
    newton(&mut p2, &mut x, low.omega, &ContinuationOptions::default()).unwrap();
    let q = p2.outputs(&x, low.omega);
    assert!(
        (q.output(crank_inerter::model::isolator_outputs::TR_PEAK)
            - low.output(crank_inerter::model::isolator_outputs::TR_PEAK))
        .abs()
            < 1e-8 * low.output(crank_inerter::model::isolator_outputs::TR_PEAK)
    );
    // phi stays below pi: the crank never reaches the dead point.
    let max_phi = hb::series_grid(&x, 4096)
        .0
        .into_iter()
        .fold(f64::MIN, f64::max);
    assert!(max_phi < PI, "{max_phi}");
}

/// The largest value of `signal` over the period by brute force: 20000 samples, then 2000
/// across the best one's two cells (a spacing of 3e-7: the sampling misses the maximum by
/// about f'' 1e-14 / 8).
fn brute_force_max(signal: impl Fn(f64) -> f64) -> f64 {
    let n = 20_000;
    let dt = TAU / n as f64;
    let (i, _) = (0..n)
        .map(|i| signal(i as f64 * dt))
        .enumerate()
        .fold((0, f64::MIN), |b, (i, v)| if v > b.1 { (i, v) } else { b });
    let t0 = (i as f64 - 1.0) * dt;
    (0..=2000)
        .map(|j| signal(t0 + 2.0 * dt * j as f64 / 2000.0))
        .fold(f64::MIN, f64::max)
}

#[test]
fn phi_extremes_and_peaks_are_the_maxima_of_a_fine_sampling() {
    // The swinging branches and the turning crank (over both dead points every period, TR
    // above 40 near its fold): the slider's extremes and the peaks of TR and of the inerter
    // force, read off the grid and refined, equal brute-force maxima of the same series to
    // 1e-10 relative, and are never below them.
    use crank_inerter::model::isolator_outputs::{INERTER_FORCE, TR_PEAK};
    let (_, ca) = fig15();
    let turning = StartPoint {
        omega: 0.7,
        amplitude: 2.6214,
        sine: 0.974,
    };
    let swinging = hb_phi(&ca, &request(0.3, 1.25, vec![]), 0);
    let turning = hb_phi(&ca, &request(0.3, 2.0, vec![turning]), 1);
    let mut compared = 0;
    for (r, turns) in [(swinging, 0.0), (turning, 1.0)] {
        for p in r.branches.iter().flat_map(|b| b.points.iter().step_by(7)) {
            let w = p.omega;
            let slider = |t: f64| {
                let d = hb::series(&p.state, t);
                ca.slider(turns * t + d[0], w * (turns + d[1]), w * w * d[2])
            };
            let transmitted = |t: f64| ca.f_e * t.cos() - slider(t).2;
            let inerter = |t: f64| {
                let (y, v, _) = slider(t);
                transmitted(t) - 2.0 * ca.xi * v - y
            };
            let pairs = [
                (p.q_max[0], brute_force_max(|t| slider(t).0)),
                (-p.q_min[0], brute_force_max(|t| -slider(t).0)),
                (
                    p.output(TR_PEAK),
                    brute_force_max(|t| transmitted(t).abs()) / ca.f_e,
                ),
                (
                    p.output(INERTER_FORCE),
                    brute_force_max(|t| inerter(t).abs()),
                ),
            ];
            for (k, (found, brute)) in pairs.iter().enumerate() {
                let scale = brute.abs().max(1.0);
                assert!(
                    *found >= brute - 1e-13 * scale && found - brute < 1e-10 * scale,
                    "quantity {k} at Omega {w} ({turns} turns): refined {found}, brute force {brute}"
                );
            }
            compared += 1;
        }
    }
    assert!(compared > 20, "compared {compared} points");
}

/// The work the force does over one period of a crank-angle HB solution x (`turns` turns per
/// period) at omega, the damper's dissipation, and the first harmonic amplitude Y1 of the
/// slider's motion: sums over 4096 phases of F_e cos(theta) Y', 2 xi Y'^2 and Y e^{-i theta}.
fn work_dissipation_and_y1(ca: &CrankAngleIsolator, x: &[f64], omega: f64, turns: i32) -> [f64; 3] {
    let n = 4096;
    let (q, qt, _) = hb::series_grid(x, n);
    let (mut work, mut dissipated, mut re, mut im) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..n {
        let theta = TAU * i as f64 / n as f64;
        let p = ca.position(turns as f64 * theta + q[i]);
        let v = p.y_phi * omega * (turns as f64 + qt[i]);
        work += ca.f_e * theta.cos() * v;
        dissipated += 2.0 * ca.xi * v * v;
        re += p.y * theta.cos();
        im += p.y * theta.sin();
    }
    let dt = TAU / n as f64;
    [work * dt, dissipated * dt, 2.0 * re.hypot(im) / n as f64]
}

/// Over one period of any periodic motion (no friction) the force's work equals the damper's
/// dissipation (the spring, the mass and the flywheel only store energy); the work is at most
/// pi F_e Y1 and the dissipation at least pi 2 xi Omega Y1^2, so 2 xi Omega Y1 <= F_e. A
/// uniform turn has Y1 = r exactly (the rod's part of Y has only even harmonics), so the
/// turning family ends near Omega = F_e / (2 xi r) (r = 1 in these units), the estimate the
/// design's turning seeds are placed by (docs/design.md). Checked on Fig. 15's turning crank
/// and swings, both by HB in the crank angle.
#[test]
fn crank_angle_motions_balance_work_and_dissipation_and_keep_the_frequency_bound() {
    let (_, ca) = fig15();
    let families = [
        (turning_crank(&ca), 1),
        (hb_phi(&ca, &request(0.3, 2.0, Vec::new()), 0), 0),
    ];
    let bound = ca.f_e / (2.0 * ca.xi);
    let mut checked = 0;
    for (r, turns) in &families {
        for p in r.branches.iter().flat_map(|b| b.points.iter()) {
            let [work, dissipated, y1] = work_dissipation_and_y1(&ca, &p.state, p.omega, *turns);
            // Exact for the discrete balance but for the Newton tolerance and the AFT's
            // aliasing (8e-13 at worst here).
            assert!(
                (work - dissipated).abs() < 1e-9 * dissipated,
                "turns {turns}, Omega {}: work {work} against dissipation {dissipated}",
                p.omega
            );
            assert!(
                p.omega * y1 <= bound * (1.0 + 1e-12),
                "turns {turns}, Omega {}: Omega Y1 = {} above F_e / (2 xi) = {bound}",
                p.omega,
                p.omega * y1
            );
            checked += 1;
        }
    }
    assert!(checked > 100, "checked {checked} points");
    // The turning family ends at its fold, within 5 % of the uniform turn's estimate.
    let fold = families[0].0.branches[0]
        .events
        .iter()
        .find(|e| e.kind == EventKind::Fold)
        .expect("the turning family's fold");
    assert!(
        (fold.omega / bound - 1.0).abs() < 0.05,
        "fold at {} against F_e / (2 xi r) = {bound}",
        fold.omega
    );
}
