//! Backbone of the undamped, unforced isolator (xi = 0, F_e = 0) by energy quadrature.
//!
//! With the linear spring and the inerter's kinetic energy, E = (1 + m(Y)) Y'^2 / 2 + Y^2 / 2 is
//! conserved (eq 32 with xi = F_e = 0 is Lagrange's equation of this energy), so the free motion
//! of amplitude a turns at Y = +-a, symmetric although m(Y) is not, and its period is
//!   T(a) = 2 * integral over [-pi/2, pi/2] of sqrt(1 + m(a sin(t))) dt     (Y = a sin t).
//! The backbone frequency is Omega(a) = 2 pi / T(a).

use super::inerter::Inerter;
use super::isolator::NondimIsolator;

/// Adaptive Simpson quadrature of f on [a, b] to absolute tolerance `tol`.
fn simpson(f: &dyn Fn(f64) -> f64, a: f64, b: f64, tol: f64) -> f64 {
    #[allow(clippy::too_many_arguments)]
    fn step(
        f: &dyn Fn(f64) -> f64,
        a: f64,
        b: f64,
        fa: f64,
        fm: f64,
        fb: f64,
        whole: f64,
        tol: f64,
        depth: u32,
    ) -> f64 {
        let m = 0.5 * (a + b);
        let (lm, rm) = (0.5 * (a + m), 0.5 * (m + b));
        let (flm, frm) = (f(lm), f(rm));
        let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
        let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
        let err = left + right - whole;
        if depth == 0 || err.abs() <= 15.0 * tol {
            left + right + err / 15.0
        } else {
            step(f, a, m, fa, flm, fm, left, 0.5 * tol, depth - 1)
                + step(f, m, b, fm, frm, fb, right, 0.5 * tol, depth - 1)
        }
    }
    let (fa, fb, fm) = (f(a), f(b), f(0.5 * (a + b)));
    let whole = (b - a) / 6.0 * (fa + 4.0 * fm + fb);
    step(f, a, b, fa, fm, fb, whole, tol, 40)
}

/// The free-oscillation frequency Omega(a) of amplitude `amplitude` (None if the motion would
/// reach a dead point or the amplitude is not positive).
pub fn backbone_frequency(iso: &NondimIsolator, amplitude: f64) -> Option<f64> {
    if !(amplitude > 0.0 && amplitude.is_finite()) {
        return None;
    }
    if let Some((lo, hi)) = iso.inerter.stroke() {
        if !(amplitude < hi && -amplitude > lo) {
            return None;
        }
    }
    let f = |t: f64| (1.0 + iso.inerter.terms(amplitude * t.sin()).inertance).sqrt();
    let half = std::f64::consts::FRAC_PI_2;
    let period = 2.0 * simpson(&f, -half, half, 1e-13);
    period
        .is_finite()
        .then(|| 2.0 * std::f64::consts::PI / period)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_backbone_is_the_linear_natural_frequency() {
        let iso = NondimIsolator::classic(0.5, 0.0, 0.05).unwrap();
        for a in [0.1, 1.0, 5.0] {
            let w = backbone_frequency(&iso, a).unwrap();
            assert!((w - 1.0 / 1.5f64.sqrt()).abs() < 1e-12);
        }
    }

    #[test]
    fn crank_backbone_starts_at_the_small_amplitude_frequency_and_softens() {
        let iso = NondimIsolator::crank(0.5, 0.0, 10.0, 10.0, 0.05).unwrap();
        let a0 = iso.inerter.terms(0.0).inertance;
        let w0 = 1.0 / (1.0 + a0).sqrt();
        let w = backbone_frequency(&iso, 1e-4).unwrap();
        assert!((w - w0).abs() < 1e-8, "{w} vs {w0}");
        let (w5, w9) = (
            backbone_frequency(&iso, 0.5).unwrap(),
            backbone_frequency(&iso, 0.9).unwrap(),
        );
        assert!(w5 < w && w9 < w5, "softening: {w} > {w5} > {w9}");
        assert!(backbone_frequency(&iso, 1.0).is_none());
        // Independent values: scipy's adaptive quad of the same integral (README, Fig. 15).
        for (a, w) in [
            (0.5, 0.7971394667),
            (0.9, 0.6905209266),
            (0.99, 0.5302922165),
        ] {
            let ours = backbone_frequency(&iso, a).unwrap();
            assert!((ours - w).abs() < 1e-9, "a = {a}: {ours} vs {w}");
        }
    }
}
