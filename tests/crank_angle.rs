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
