//! Properties of the constitutive model checked against independent truth: finite differences,
//! the crank angle itself, conservation (eq 20) and the friction work.

use crank_inerter::model::device::{simulate_test, work};
use crank_inerter::model::{
    CrankDevice, CrankGeometry, FrictionLaw, HarmonicMotion, Inerter, ModelError, NondimIsolator,
};
use proptest::prelude::*;

/// Fourth-order (Richardson) central difference of f at x with step h.
fn derivative(f: impl Fn(f64) -> f64, x: f64, h: f64) -> f64 {
    let d = |h: f64| (f(x + h) - f(x - h)) / (2.0 * h);
    (4.0 * d(h / 2.0) - d(h)) / 3.0
}

/// A random valid geometry and a displacement on 98 % of its stroke (1 % margin each side).
fn geometry_and_x() -> impl Strategy<Value = (CrankGeometry, f64)> {
    (0.001f64..1.0, 1.05f64..20.0, -0.999f64..0.999, 0.0f64..1.0).prop_map(|(r, lr, s, t)| {
        let l = lr * r;
        let g = CrankGeometry::new(r, l, l + s * r).expect("valid by construction");
        let (lo, hi) = g.stroke();
        let m = 0.01 * (hi - lo);
        (g, lo + m + t * (hi - lo - 2.0 * m))
    })
}

fn step(g: &CrankGeometry, x: f64) -> f64 {
    let (lo, hi) = g.stroke();
    1e-3 * (x - lo).min(hi - x)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn b_is_half_derivative_of_a((g, x) in geometry_and_x()) {
        let h = step(&g, x);
        let fd = 0.5 * derivative(|x| g.a(x), x, h);
        let b = g.b(x);
        // Where b crosses zero the difference is rounding alone: each quotient carries about
        // eps a / h, Richardson's 4/3 and 1/3 of the two make it 3 eps a / h; ten times that.
        let rounding = 10.0 * 3.0 * f64::EPSILON * g.a(x) / h;
        prop_assert!((b - fd).abs() <= (1e-7 * b.abs()).max(rounding), "b={b} fd={fd}");
    }

    #[test]
    fn a_is_square_of_crank_angle_rate((g, x) in geometry_and_x()) {
        let dphi = derivative(|x| g.phi(x), x, step(&g, x));
        let a = g.a(x);
        prop_assert!((a - dphi * dphi).abs() <= 1e-7 * a, "a={a} dphi^2={}", dphi * dphi);
        prop_assert!((g.dphi_dx(x) - dphi).abs() <= 1e-7 * dphi.abs());
    }

    #[test]
    fn slope_of_b_matches_finite_difference((g, x) in geometry_and_x()) {
        let c = g.coefficients(x);
        let fd = derivative(|x| g.b(x), x, step(&g, x));
        let scale = c.db.abs().max(c.a / (g.r() * g.r()) * 1e-6);
        prop_assert!((c.db - fd).abs() <= 1e-6 * scale, "db={} fd={fd}", c.db);
        prop_assert!((c.da - 2.0 * c.b).abs() <= 1e-12 * c.da.abs().max(1e-300));
    }

    #[test]
    fn inertia_force_does_no_work_over_a_cycle(
        (amp, xb0) in (0.1f64..0.9, -0.5f64..0.5)
    ) {
        let g = CrankGeometry::new(0.015, 0.1, 0.1 + xb0 * 0.015).unwrap();
        let d = CrankDevice::new(g, 1.787, 0.13, 0.0, 30.0).unwrap();
        let (lo, hi) = g.stroke();
        let motion = HarmonicMotion::new(amp * hi.min(-lo), 2.0, &d).unwrap();
        let rec = simulate_test(&d, &motion, 1, 4096, FrictionLaw::Coulomb);
        let peak = rec.force.iter().map(|f| f.inertia.abs()).fold(0.0, f64::max);
        let scale = peak * motion.amplitude * 4.0;
        let w_i1 = work(&rec, |f| f.f_i1);
        let w_i2 = work(&rec, |f| f.f_i2);
        prop_assert!((w_i1 + w_i2).abs() <= 1e-9 * scale, "W_I = {}", w_i1 + w_i2);
        prop_assert!(w_i1.abs() <= 1e-9 * scale && w_i2.abs() <= 1e-9 * scale);
    }
}

#[test]
fn friction_work_is_four_fc_x() {
    let g = CrankGeometry::new(0.015, 0.1, 0.0995).unwrap();
    let d = CrankDevice::new(g, 1.787, 0.13, 0.0, 24.2).unwrap();
    let motion = HarmonicMotion::new(0.012, 2.0, &d).unwrap();
    // Sample so that the velocity's zero crossings fall on samples (sgn(0) = 0 there).
    let rec = simulate_test(&d, &motion, 3, 4000, FrictionLaw::Coulomb);
    let w = work(&rec, |f| f.friction);
    let exact = 3.0 * 4.0 * 24.2 * 0.012;
    assert!((w - exact).abs() < 1e-6 * exact, "{w} vs {exact}");
}

#[test]
fn regularised_friction_tends_to_coulomb() {
    let law = FrictionLaw::Regularised {
        velocity_scale: 1e-3,
    };
    assert!((law.sign(2.65e-3) - 1.0).abs() < 0.01);
    assert_eq!(FrictionLaw::Coulomb.sign(0.0), 0.0);
    assert_eq!(FrictionLaw::Coulomb.sign(-3.0), -1.0);
}

#[test]
fn nondimensional_a_at_centre_is_39601_over_39900() {
    let iso = NondimIsolator::crank(1.0, 0.02, 10.0, 10.0, 0.05).unwrap();
    let t = iso.inerter.terms(0.0);
    assert!((t.inertance - 39601.0 / 39900.0).abs() < 1e-15);
}

#[test]
fn invalid_inputs_name_their_field() {
    let field = |e: ModelError| match e {
        ModelError::NotFinite { field, .. } | ModelError::OutOfRange { field, .. } => field,
        ModelError::BeyondDeadPoint { .. } => "dead point",
        ModelError::NeedsCrank { .. } => "inerter",
        ModelError::System { .. } | ModelError::SingularMass { .. } => "system",
    };
    let g = CrankGeometry::new(0.015, 0.1, 0.1).unwrap();
    let cases: Vec<(Result<(), ModelError>, &str)> = vec![
        (CrankGeometry::new(0.0, 0.1, 0.1).map(|_| ()), "r"),
        (CrankGeometry::new(0.015, 0.015, 0.015).map(|_| ()), "l"),
        (
            CrankGeometry::new(0.015, f64::INFINITY, 0.1).map(|_| ()),
            "l",
        ),
        (CrankGeometry::new(0.015, 0.1, 0.085).map(|_| ()), "x_b0"),
        (CrankGeometry::new(0.015, 0.1, f64::NAN).map(|_| ()), "x_b0"),
        (
            CrankDevice::new(g, -1.0, 0.13, 0.0, 0.0).map(|_| ()),
            "flywheel_mass",
        ),
        (
            CrankDevice::new(g, 1.0, 0.0, 0.0, 0.0).map(|_| ()),
            "flywheel_radius",
        ),
        (
            CrankDevice::new(g, 1.0, 0.13, -1.0, 0.0).map(|_| ()),
            "crankshaft_inertia",
        ),
        (
            CrankDevice::new(g, 1.0, 0.13, 0.0, f64::NAN).map(|_| ()),
            "friction",
        ),
        (
            NondimIsolator::crank(0.5, -0.1, 10.0, 10.0, 0.05).map(|_| ()),
            "xi",
        ),
        (
            NondimIsolator::crank(0.5, 0.02, 1.0, 1.0, 0.05).map(|_| ()),
            "l_ratio",
        ),
        (
            NondimIsolator::crank(0.5, 0.02, 10.0, 11.0, 0.05).map(|_| ()),
            "xb0_ratio",
        ),
        (
            NondimIsolator::crank(-0.5, 0.02, 10.0, 10.0, 0.05).map(|_| ()),
            "mu_in",
        ),
        (
            NondimIsolator::classic(0.5, 0.02, f64::NAN).map(|_| ()),
            "fe",
        ),
    ];
    for (result, expected) in cases {
        let err = result.expect_err(expected);
        assert!(err.to_string().contains(expected), "{err}");
        assert_eq!(field(err), expected);
    }
    let d = CrankDevice::new(g, 1.0, 0.13, 0.0, 0.0).unwrap();
    let err = HarmonicMotion::new(0.015, 2.0, &d).unwrap_err();
    assert_eq!(field(err), "amplitude");
}
