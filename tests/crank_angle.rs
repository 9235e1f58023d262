//! The crank-angle form of the isolator: it inverts the slider-crank geometry, it is Y_phi times
//! eq 32 wherever Y_phi != 0, and it carries the motion through a dead point with the energy
//! conserved.

use crank_inerter::model::{CrankAngleIsolator, CrankGeometry, NondimIsolator};

fn iso(xi: f64, fe: f64) -> (NondimIsolator, CrankAngleIsolator) {
    let nd = NondimIsolator::crank(0.5, xi, 10.0, 9.7, fe).unwrap();
    let ca = CrankAngleIsolator::new(&nd).unwrap();
    (nd, ca)
}

#[test]
fn crank_angle_position_inverts_the_geometry() {
    let (_, ca) = iso(0.02, 0.05);
    let g = CrankGeometry::nondimensional(10.0, 9.7).unwrap();
    let (lo, hi) = g.stroke();
    for k in 1..200 {
        let y = lo + (hi - lo) * k as f64 / 200.0;
        let p = ca.position(g.phi(y));
        assert!((p.y - y).abs() < 1e-12, "Y = {y}: {}", p.y);
        // dY/dphi = 1 / (dphi/dY): A(Y) = 1 / Y_phi^2 (eq 30).
        assert!((p.y_phi * g.dphi_dx(y) - 1.0).abs() < 1e-10);
    }
}

#[test]
fn crank_angle_equation_is_y_phi_times_eq32() {
    let (nd, ca) = iso(0.02, 0.05);
    let mut worst = 0.0f64;
    for i in 0..40 {
        // Angles away from the dead points 0 and pi, on both half-turns.
        let phi = 0.05
            + (std::f64::consts::PI - 0.1) * i as f64 / 39.0
            + if i % 2 == 0 {
                0.0
            } else {
                std::f64::consts::PI
            };
        for (w, a, theta) in [(0.3, -0.2, 0.4), (-1.1, 0.7, 2.0), (0.05, 1.5, 5.0)] {
            let (y, v, acc) = ca.slider(phi, w, a);
            let r_phi = ca.residual(phi, w, a, theta);
            let r_y = nd.residual(y, v, acc, theta);
            let p = ca.position(phi);
            let scale = 1.0 + r_phi.abs() + (p.y_phi * r_y).abs();
            worst = worst.max((r_phi - p.y_phi * r_y).abs() / scale);
        }
    }
    // Near the dead points A(Y) = 1 / Y_phi^2 is large and the terms of eq 32 cancel, so the
    // comparison is at rounding level times that amplification.
    assert!(worst < 1e-10, "worst relative difference {worst:e}");
}

#[test]
fn energy_is_conserved_through_a_dead_point() {
    let (_, mut ca) = iso(0.0, 0.05);
    ca.f_e = 0.0; // free motion: E is conserved
                  // Start below the upper dead point (phi = pi) fast enough to go over it.
    let (mut phi, mut w) = (std::f64::consts::PI - 0.6, 1.2);
    let e0 = ca.energy(phi, w);
    let h = 1e-3;
    let f = |p: f64, v: f64| (v, ca.acceleration(p, v, 0.0));
    let mut crossed = false;
    let mut y_before = ca.position(phi).y;
    let mut reversed = false;
    for _ in 0..2000 {
        let k1 = f(phi, w);
        let k2 = f(phi + 0.5 * h * k1.0, w + 0.5 * h * k1.1);
        let k3 = f(phi + 0.5 * h * k2.0, w + 0.5 * h * k2.1);
        let k4 = f(phi + h * k3.0, w + h * k3.1);
        phi += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        w += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        crossed |= phi > std::f64::consts::PI;
        let y = ca.position(phi).y;
        reversed |= crossed && y < y_before;
        y_before = y;
    }
    assert!(crossed, "the crank went over the dead point (phi = {phi})");
    assert!(
        reversed,
        "the slider reversed there while the crank turned on"
    );
    let drift = (ca.energy(phi, w) - e0).abs() / e0;
    assert!(drift < 1e-9, "energy drift {drift:e}");
}

#[test]
fn crank_angle_needs_a_crank_with_inertia() {
    let classic = NondimIsolator::classic(0.5, 0.02, 0.05).unwrap();
    assert!(CrankAngleIsolator::new(&classic).is_err());
    let no_flywheel = NondimIsolator::crank(0.0, 0.02, 10.0, 10.0, 0.05).unwrap();
    let e = CrankAngleIsolator::new(&no_flywheel)
        .unwrap_err()
        .to_string();
    assert!(e.contains("mu_in"), "{e}");
}

use crank_inerter::continuation::{newton, ContinuationOptions};
use crank_inerter::hb::{FrcRequest, Harmonics, HbOptions};
use crank_inerter::periodic::harmonic_balance as frequency_response;
use crank_inerter::periodic::StartPoint;
use crank_inerter::response::EventKind;
use crank_inerter::shooting::crank_angle::PhiShooting;
use crank_inerter::shooting::ShootingOptions;

fn fig15() -> (NondimIsolator, CrankAngleIsolator) {
    let nd = NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05).unwrap();
    let ca = CrankAngleIsolator::new(&nd).unwrap();
    (nd, ca)
}

#[test]
fn phi_and_y_formulations_agree_away_from_the_dead_points() {
    // Fig. 15's low branch by HB in Y, each point re-solved by shooting in phi.
    let (nd, ca) = fig15();
    let req = FrcRequest {
        omega_min: 0.1,
        omega_max: 0.7,
        limit_margin: 0.01,
        starts: vec![],
    };
    let hb = frequency_response(
        &nd,
        &req,
        &HbOptions {
            harmonics: Harmonics::Fixed(32),
            ..HbOptions::default()
        },
    )
    .unwrap();
    let b = &hb.branches[0];
    let g = CrankGeometry::nondimensional(10.0, 10.0).unwrap();
    let mut checked = 0;
    for p in b.points.iter().filter(|p| p.y_max() < 0.8) {
        let x = &p.state;
        let h = (x.len() - 1) / 2;
        let y0 = x[0] + (1..=h).map(|k| x[2 * k - 1]).sum::<f64>();
        let v0 = (1..=h).map(|k| k as f64 * x[2 * k]).sum::<f64>();
        let phi0 = g.phi(y0);
        let mut s = vec![phi0, v0 / ca.position(phi0).y_phi];
        let mut sh = PhiShooting::new(&ca, 0, ShootingOptions::default());
        newton(&mut sh, &mut s, p.omega, &ContinuationOptions::default()).unwrap();
        let q = sh.outputs(&s, p.omega).unwrap();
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
        assert_eq!(q.stable, p.stable);
        checked += 1;
    }
    assert!(checked >= 8, "{checked}");
}

#[test]
fn a_turning_crank_is_a_stable_periodic_response_of_fig15() {
    // phi(theta + 2 pi) = phi(theta) + 2 pi: the flywheel turns once per forcing period.
    let (_, ca) = fig15();
    // From 0.65: below about 0.64 the unstable leg back from the fold creeps (600 points with
    // Omega within 0.634 to 0.639), which is not what this test is about.
    let req = FrcRequest {
        omega_min: 0.65,
        omega_max: 1.4,
        limit_margin: 0.01,
        starts: vec![StartPoint {
            omega: 0.7,
            amplitude: 2.6214,
            sine: 0.974,
        }],
    };
    let opts = ShootingOptions {
        samples: 1024,
        ..ShootingOptions::default()
    };
    let r = crank_inerter::periodic::phi_shooting(&ca, &req, &opts, 1, 1).unwrap();
    let b = &r.branches[0];
    let fold = b
        .events
        .iter()
        .find(|e| e.kind == EventKind::Fold)
        .expect("the turning branch folds");
    assert!((fold.omega - 1.2762).abs() < 1e-3, "fold at {}", fold.omega);
    assert!(
        fold.point
            .output(crank_inerter::model::isolator_outputs::TR_PEAK)
            > 40.0,
        "TR at the fold {}",
        fold.point
            .output(crank_inerter::model::isolator_outputs::TR_PEAK)
    );
    // Stable turning responses over a band containing 0.7 to 1.2, with TR above 10.
    let stable: Vec<_> = b.points.iter().filter(|p| p.stable).collect();
    assert!(stable.iter().any(|p| p.omega < 0.7) && stable.iter().any(|p| p.omega > 1.2));
    assert!(stable
        .iter()
        .all(|p| p.output(crank_inerter::model::isolator_outputs::TR_PEAK) > 10.0));
    // A turning crank without a start is refused with a message.
    let mut none = req.clone();
    none.starts.clear();
    let e = crank_inerter::periodic::phi_shooting(&ca, &none, &opts, 1, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("starts"), "{e}");
}
