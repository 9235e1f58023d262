//! The device's friction (eq 24, smoothed as f_c tanh(v / eps)) in the isolator, against
//! independent truth: central differences of its partials in Y and in the crank angle, the
//! crank-angle equation as Y_phi times eq 32, the work balance of a periodic orbit (input work =
//! viscous + friction dissipation; the inerter does no net work), and HB against shooting point
//! by point.

use crate::common;

use crank_inerter::continuation::{self, ContinuationOptions};
use crank_inerter::hb::{FrcRequest, Harmonics, HbOptions};
use crank_inerter::model::isolator_outputs::TR_PEAK;
use crank_inerter::model::{
    CrankAngleIsolator, ForcedOscillator, Friction, Inerter, NondimIsolator,
};
use crank_inerter::response::FrequencyResponse;
use crank_inerter::shooting::{ShootingOptions, ShootingProblem};

/// Fig. 15's isolator with friction of 20 % of the forcing, smoothed over a velocity of 0.1
/// (about a sixth of the largest velocity on the branches). The friction force's harmonics decay
/// like exp(-pi h eps / (2 v_max)): at this eps H = 64 resolves them to about 1e-9, at eps = 0.02
/// the peak TR by HB (from y'', which weights harmonic h by h^2) is off by 2e-5 at H = 64.
fn fig15_with_friction() -> NondimIsolator {
    NondimIsolator::crank(0.5, 0.02, 10.0, 10.0, 0.05)
        .unwrap()
        .with_friction(Friction::new(0.01, 0.1).unwrap())
}

#[test]
fn friction_is_checked_where_it_is_built() {
    assert!(Friction::new(-1.0, 0.1).is_err());
    assert!(Friction::new(f64::NAN, 0.1).is_err());
    assert!(Friction::new(0.1, 0.0).is_err());
    // Without friction the smoothing is not used.
    assert_eq!(
        Friction::new(0.0, 0.0).unwrap().force_and_slope(0.3),
        (0.0, 0.0)
    );
}

#[test]
fn friction_partials_match_central_differences_in_y_and_in_phi() {
    let iso = fig15_with_friction();
    let h = 1e-6;
    for &(y, v, a) in &[(0.3, 0.01, -0.2), (-0.6, -0.05, 0.4), (0.1, 0.3, 1.0)] {
        let p = ForcedOscillator::nonlinear(&iso, y, v, a);
        let g = |y: f64, v: f64, a: f64| ForcedOscillator::nonlinear(&iso, y, v, a).g;
        let dv = (g(y, v + h, a) - g(y, v - h, a)) / (2.0 * h);
        let dy = (g(y + h, v, a) - g(y - h, v, a)) / (2.0 * h);
        assert!(
            (p.dv - dv).abs() < 1e-6 * (1.0 + dv.abs()),
            "dv {} vs {dv}",
            p.dv
        );
        assert!(
            (p.dy - dy).abs() < 1e-6 * (1.0 + dy.abs()),
            "dy {} vs {dy}",
            p.dy
        );
        // The friction is in g: it is the only part odd in v at v's sign change.
        let f = iso.friction.force_and_slope(v).0;
        let inertia = iso.inerter.force(y, v, a);
        assert!((p.g - inertia - f).abs() < 1e-15);
    }
    let phi = CrankAngleIsolator::new(&iso).unwrap();
    for &(q, w, acc, t) in &[
        (2.0, 0.1, -0.3, 0.4),
        (0.05, -0.7, 0.2, 2.0),
        (3.1, 0.4, 1.0, 5.0),
    ] {
        let p = phi.partials(q, w, acc, t);
        let r = |q: f64, w: f64| phi.residual(q, w, acc, t);
        let d_phi = (r(q + h, w) - r(q - h, w)) / (2.0 * h);
        let d_v = (r(q, w + h) - r(q, w - h)) / (2.0 * h);
        assert!((p.r - r(q, w)).abs() < 1e-13);
        assert!(
            (p.d_phi - d_phi).abs() < 1e-6 * (1.0 + d_phi.abs()),
            "{} vs {d_phi}",
            p.d_phi
        );
        assert!(
            (p.d_v - d_v).abs() < 1e-6 * (1.0 + d_v.abs()),
            "{} vs {d_v}",
            p.d_v
        );
        // The acceleration solves the residual.
        let a0 = phi.acceleration(q, w, t);
        assert!(phi.residual(q, w, a0, t).abs() < 1e-12);
    }
}

#[test]
fn crank_angle_equation_is_y_phi_times_eq_32_with_friction() {
    let iso = fig15_with_friction();
    let phi = CrankAngleIsolator::new(&iso).unwrap();
    for &(q, w, acc, t) in &[
        (2.0, 0.1, -0.3, 0.4),
        (1.0, -0.7, 0.2, 2.0),
        (2.6, 0.4, 1.0, 5.0),
    ] {
        let (y, v, a) = phi.slider(q, w, acc);
        let y_phi = phi.position(q).y_phi;
        let lhs = phi.residual(q, w, acc, t);
        let rhs = y_phi * iso.residual(y, v, a, t);
        assert!(
            (lhs - rhs).abs() < 1e-12 * (1.0 + lhs.abs()),
            "{lhs} vs {rhs}"
        );
    }
}

fn request(lo: f64, hi: f64) -> FrcRequest {
    FrcRequest {
        omega_min: lo,
        omega_max: hi,
        limit_margin: 0.01,
        starts: Vec::new(),
    }
}

fn hb_response(iso: &NondimIsolator) -> FrequencyResponse {
    let opts = HbOptions {
        harmonics: Harmonics::Fixed(64),
        ..HbOptions::default()
    };
    crank_inerter::periodic::harmonic_balance(iso, &request(0.2, 2.0), &opts).unwrap()
}

/// y, dy/dtheta and d2y/dtheta2 of a HB series [c0, a1, b1, ...] at phase theta.
fn series(c: &[f64], theta: f64) -> (f64, f64, f64) {
    let (mut y, mut d, mut dd) = (c[0], 0.0, 0.0);
    for h in 1..=(c.len() - 1) / 2 {
        let k = h as f64;
        let (s, co) = (k * theta).sin_cos();
        let (a, b) = (c[2 * h - 1], c[2 * h]);
        y += a * co + b * s;
        d += k * (b * co - a * s);
        dd -= k * k * (a * co + b * s);
    }
    (y, d, dd)
}

#[test]
fn a_periodic_orbit_with_friction_dissipates_the_input_work() {
    let iso = fig15_with_friction();
    let r = hb_response(&iso);
    let n = 4096;
    let mut checked = 0;
    for p in r.branches.iter().flat_map(|b| b.points.iter().step_by(7)) {
        let w = p.omega;
        let (mut input, mut viscous, mut friction, mut inertia) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            let (y, d, dd) = series(&p.state, t);
            let (v, a) = (w * d, w * w * dd);
            input += iso.f_e * t.cos() * v;
            viscous += 2.0 * iso.xi * v * v;
            friction += iso.friction.force_and_slope(v).0 * v;
            inertia += iso.inerter.force(y, v, a) * v;
        }
        let scale = input.abs().max(1e-300);
        assert!(friction > 0.0, "friction dissipates at Omega {w}");
        assert!(
            inertia.abs() < 1e-8 * scale,
            "inerter work {inertia} vs {input}"
        );
        assert!(
            (input - viscous - friction).abs() < 1e-7 * scale,
            "Omega {w}: input {input}, viscous {viscous}, friction {friction}"
        );
        checked += 1;
    }
    assert!(checked > 10, "checked {checked} points");
}

#[test]
fn hb_and_shooting_agree_point_by_point_with_friction() {
    let iso = fig15_with_friction();
    let r = hb_response(&iso);
    let mut sp = ShootingProblem::new(&iso, 0.0, ShootingOptions::default());
    let copts = ContinuationOptions::default();
    let (mut compared, mut worst) = (0, 0.0f64);
    for p in r.branches.iter().flat_map(|b| b.points.iter().step_by(3)) {
        let (y0, d0, _) = series(&p.state, 0.0);
        let mut x = [y0, d0];
        continuation::newton(&mut sp, &mut x, p.omega, &copts).unwrap();
        assert!(
            (x[0] - y0).abs() < 1e-7 && (x[1] - d0).abs() < 1e-7,
            "state at {}",
            p.omega
        );
        let q = sp.outputs(&x, p.omega).unwrap();
        let (ts, th) = (q.output(TR_PEAK), p.output(TR_PEAK));
        assert!(
            (ts - th).abs() < 1e-6 * th,
            "Omega {}: TR {ts} vs {th}",
            p.omega
        );
        worst = worst.max((ts - th).abs() / th);
        if common::unit_circle_margin(&q.multipliers) > 1e-6 {
            assert_eq!(q.stable, p.stable, "stability at Omega {}", p.omega);
        }
        compared += 1;
    }
    assert!(compared > 20, "compared {compared} points");
    eprintln!("{compared} points, TR by HB and shooting within {worst:.1e} relative");
}
