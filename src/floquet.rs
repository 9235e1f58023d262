//! Floquet multipliers of periodic solutions, shared by every solver and by the driver that
//! classifies their events: stability, the test functions whose sign changes locate folds,
//! period doublings and Neimark-Sacker points, and the monodromy of a linear periodic system
//! by RK4 on a grid where its coefficients are known.
//!
//! ```
//! use crank_inerter::floquet::{monodromy, stable};
//!
//! // q'' + 2 xi q' + q = 0 (one DOF, constant coefficients on a 400-phase grid, K and C one
//! // 1 x 1 matrix per phase): its multipliers are exp(lambda 2 pi / omega) with
//! // lambda = -xi +- i sqrt(1 - xi^2), so |mu| = exp(-2 pi xi).
//! let (xi, omega) = (0.05, 1.0);
//! let k = vec![1.0; 400];
//! let c = vec![2.0 * xi; 400];
//! let f = monodromy(1, &k, &c, omega).unwrap();
//! assert!(f.stable() && stable(&f.multipliers));
//! let modulus = f.multipliers[0].0.hypot(f.multipliers[0].1);
//! assert!((modulus - (-2.0 * std::f64::consts::PI * xi).exp()).abs() < 1e-6);
//! ```

use faer::{c64, Mat};

use crate::linalg::multipliers;

/// Floquet multipliers (re, im).
pub type Multipliers = Vec<(f64, f64)>;

/// True if every multiplier lies strictly inside the unit circle (and there is at least one).
pub fn stable(mu: &[(f64, f64)]) -> bool {
    !mu.is_empty() && mu.iter().all(|&(re, im)| re.hypot(im) < 1.0)
}

/// Re prod(mu_i + s): det(M + s I) for the multipliers of M.
fn shifted_product(mu: &[(f64, f64)], s: f64) -> f64 {
    let mut z = (1.0, 0.0);
    for &(re, im) in mu {
        z = (z.0 * (re + s) - z.1 * im, z.0 * im + z.1 * (re + s));
    }
    z.0
}

/// det(I + M) from the multipliers: changes sign where a real multiplier crosses -1 (period
/// doubling).
pub fn period_doubling_test(mu: &[(f64, f64)]) -> f64 {
    shifted_product(mu, 1.0)
}

/// (-1)^n det(I - M), i.e. prod(mu_i - 1): changes sign where a real multiplier crosses +1.
pub fn fold_test(mu: &[(f64, f64)]) -> f64 {
    shifted_product(mu, -1.0)
}

/// The Neimark-Sacker test: |mu|^2 - 1 of the complex pair of largest modulus, or -1 when no
/// complex pair is near the unit circle. Its sign changes where a complex pair crosses
/// |mu| = 1. For two multipliers this is det(M) - 1 whenever they are complex.
pub fn neimark_sacker_test(mu: &[(f64, f64)]) -> f64 {
    if mu.len() == 2 {
        // det(M) - 1, smooth through the meeting of two real multipliers.
        let (a, b) = (mu[0], mu[1]);
        return a.0 * b.0 - a.1 * b.1 - 1.0;
    }
    mu.iter()
        .filter(|m| m.1 > 1e-12)
        .map(|m| m.0 * m.0 + m.1 * m.1 - 1.0)
        .fold(-1.0, f64::max)
}

/// True if any multiplier has a non-zero imaginary part.
pub fn has_complex_pair(mu: &[(f64, f64)]) -> bool {
    mu.iter().any(|&(_, im)| im.abs() > 1e-12)
}

/// The angle arg(mu) / (2 pi) of the complex pair nearest the unit circle: at a Neimark-Sacker
/// point, the ratio of the new frequency to the forcing's.
pub fn frequency_ratio(mu: &[(f64, f64)]) -> Option<f64> {
    mu.iter()
        .filter(|m| m.1 > 1e-12)
        .min_by(|a, b| {
            let d = |m: &&(f64, f64)| (m.0.hypot(m.1) - 1.0).abs();
            d(a).total_cmp(&d(b))
        })
        .map(|m| m.1.atan2(m.0) / std::f64::consts::TAU)
}

/// The monodromy matrix (2N x 2N, row-major, state (d, d')) and its multipliers.
#[derive(Debug, Clone, PartialEq)]
pub struct Floquet {
    /// Row-major monodromy.
    pub monodromy: Vec<f64>,
    /// Multipliers by decreasing modulus.
    pub multipliers: Multipliers,
}

impl Floquet {
    /// True if every multiplier lies strictly inside the unit circle.
    pub fn stable(&self) -> bool {
        stable(&self.multipliers)
    }
}

/// The monodromy of d'' + C(theta) d' + K(theta) d = 0 (N degrees of freedom) over one period
/// 2 pi / omega, from K and C (each N x N, row-major, one after another) at m equally spaced
/// phases: m / 2 RK4 steps, the midpoints on the odd phases. For N = 1 the arithmetic is that
/// of the scalar equation d'' + c d' + k d = 0.
pub fn monodromy(n: usize, k: &[f64], c: &[f64], omega: f64) -> Option<Floquet> {
    let nn = n * n;
    let m = k.len() / nn.max(1);
    let period = std::f64::consts::TAU / omega;
    let h = period / (m / 2) as f64;
    let dim = 2 * n;
    // z = (d, d'); z' = (d', -K d - C d').
    let f = |i: usize, z: &[f64], out: &mut [f64]| {
        let at = (i % m) * nn;
        let (kk, cc) = (&k[at..at + nn], &c[at..at + nn]);
        for r in 0..n {
            out[r] = z[n + r];
            let mut acc = 0.0;
            for j in 0..n {
                acc -= kk[r * n + j] * z[j] + cc[r * n + j] * z[n + j];
            }
            out[n + r] = acc;
        }
    };
    let mono = if n == 1 {
        scalar_monodromy(k, c, h)
    } else {
        let mut mono = vec![0.0; dim * dim];
        integrate_columns(n, m, h, &f, &mut mono);
        mono
    };
    if mono.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mat = Mat::from_fn(dim, dim, |i, j| mono[i * dim + j]);
    let mut mu: Vec<c64> = multipliers(&mat)?;
    if n == 1 {
        let mean_c = c.iter().sum::<f64>() / m as f64;
        liouville_pair(&mut mu, (-mean_c * period).exp());
    }
    Some(Floquet {
        monodromy: mono,
        multipliers: mu.iter().map(|z| (z.re, z.im)).collect(),
    })
}

/// The monodromy's columns by m / 2 RK4 steps of length h of z' = f(phase index, z).
fn integrate_columns(
    n: usize,
    m: usize,
    h: f64,
    f: &impl Fn(usize, &[f64], &mut [f64]),
    mono: &mut [f64],
) {
    let dim = 2 * n;
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (
        vec![0.0; dim],
        vec![0.0; dim],
        vec![0.0; dim],
        vec![0.0; dim],
        vec![0.0; dim],
    );
    for col in 0..dim {
        let mut z = vec![0.0; dim];
        z[col] = 1.0;
        for s in 0..m / 2 {
            let (i0, i1, i2) = (2 * s, 2 * s + 1, 2 * s + 2);
            f(i0, &z, &mut k1);
            axpy(&z, 0.5 * h, &k1, &mut tmp);
            f(i1, &tmp, &mut k2);
            axpy(&z, 0.5 * h, &k2, &mut tmp);
            f(i1, &tmp, &mut k3);
            axpy(&z, h, &k3, &mut tmp);
            f(i2, &tmp, &mut k4);
            for j in 0..dim {
                z[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
        }
        for r in 0..dim {
            mono[r * dim + col] = z[r];
        }
    }
}

/// The 2 x 2 monodromy (row-major) of d'' + c d' + k d = 0 by the RK4 steps of
/// [`integrate_columns`], both columns at once: the same arithmetic, without the N x N loops.
fn scalar_monodromy(k: &[f64], c: &[f64], h: f64) -> Vec<f64> {
    let m = k.len();
    let f = |i: usize, z: [f64; 2]| {
        let i = i % m;
        [z[1], 0.0 - (k[i] * z[0] + c[i] * z[1])]
    };
    let step = |z: [f64; 2], a: f64, d: [f64; 2]| [z[0] + a * d[0], z[1] + a * d[1]];
    let mut cols = [[1.0, 0.0], [0.0, 1.0]];
    for s in 0..m / 2 {
        let (i0, i1, i2) = (2 * s, 2 * s + 1, 2 * s + 2);
        for z in cols.iter_mut() {
            let k1 = f(i0, *z);
            let k2 = f(i1, step(*z, 0.5 * h, k1));
            let k3 = f(i1, step(*z, 0.5 * h, k2));
            let k4 = f(i2, step(*z, h, k3));
            for j in 0..2 {
                z[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
        }
    }
    vec![cols[0][0], cols[1][0], cols[0][1], cols[1][1]]
}

/// Makes a pair of multipliers (by decreasing modulus) meet Liouville's formula mu_1 mu_2 = det,
/// det = exp(-integral of c) computed from the coefficients: a real pair keeps the dominant
/// multiplier and takes det / mu_1 for the other, which the integrated monodromy loses to
/// rounding when |mu_1| is large (1e20 on the orbits over a dead point, where the sign of
/// mu_2 + 1 decides a period doubling); a complex pair keeps its angle and takes modulus
/// sqrt(det).
fn liouville_pair(mu: &mut [c64], det: f64) {
    if mu.len() != 2 || !(det.is_finite() && det > 0.0) {
        return;
    }
    let real = |z: &c64| z.im.abs() <= 1e-12 * z.norm();
    if real(&mu[0]) && real(&mu[1]) {
        if mu[0].re != 0.0 {
            mu[1] = c64::new(det / mu[0].re, 0.0);
        }
    } else {
        for z in mu.iter_mut() {
            let r = z.norm();
            if r > 0.0 {
                *z *= det.sqrt() / r;
            }
        }
    }
}

/// out = z + a * d.
fn axpy(z: &[f64], a: f64, d: &[f64], out: &mut [f64]) {
    for j in 0..z.len() {
        out[j] = z[j] + a * d[j];
    }
}

/// The local rate |c| + sqrt|k| bound of d'' + C d' + K d = 0 from its coefficients: the RK4
/// step over this rate must stay small for the monodromy to be accurate.
pub fn fastest_rate(n: usize, k: &[f64], c: &[f64]) -> f64 {
    let norm = |a: &[f64]| -> f64 {
        (0..n)
            .map(|r| (0..n).map(|j| a[r * n + j].abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    let nn = (n * n).max(1);
    k.chunks_exact(nn)
        .zip(c.chunks_exact(nn))
        .map(|(kk, cc)| norm(cc) + norm(kk).sqrt())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saddles_small_multiplier_comes_from_liouvilles_formula() {
        // d'' + c d' - k d = 0: real exponents (-c +- sqrt(c^2 + 4k)) / 2, here 0.951 and
        // -1.051, over T = 48.3, so mu_1 = exp(46) ~ 1e20 and mu_2 ~ 1e-22: the integrated
        // monodromy alone carries mu_2 at a rounding error of 1e20 * 1e-16.
        let (c0, k0, omega, m) = (0.1, 1.0, 0.13, 8192);
        let k = vec![-k0; m];
        let c = vec![c0; m];
        let f = monodromy(1, &k, &c, omega).unwrap();
        let t = std::f64::consts::TAU / omega;
        let root = (c0 * c0 + 4.0 * k0).sqrt();
        let (l1, l2) = ((-c0 + root) / 2.0, (-c0 - root) / 2.0);
        let (mu1, mu2) = (f.multipliers[0], f.multipliers[1]);
        assert!(mu1.1 == 0.0 && mu2.1 == 0.0);
        assert!((mu1.0 / (l1 * t).exp() - 1.0).abs() < 1e-6, "{mu1:?}");
        assert!((mu2.0 / (l2 * t).exp() - 1.0).abs() < 1e-6, "{mu2:?}");
        // The period-doubling test keeps its sign: (mu_1 + 1)(mu_2 + 1) > 0.
        assert!(period_doubling_test(&f.multipliers) > 0.0);
    }

    #[test]
    fn the_damped_linear_oscillator_has_multipliers_exp_of_its_exponents() {
        // d'' + 2 xi d' + d = 0: exponents -xi +- i sqrt(1 - xi^2).
        let (xi, omega, m) = (0.05, 0.7, 4096);
        let k = vec![1.0; m];
        let c = vec![2.0 * xi; m];
        let f = monodromy(1, &k, &c, omega).unwrap();
        let t = std::f64::consts::TAU / omega;
        let modulus = (-xi * t).exp();
        for &(re, im) in &f.multipliers {
            assert!((re.hypot(im) - modulus).abs() < 1e-9);
        }
        let arg = (1.0 - xi * xi).sqrt() * t;
        let got = f.multipliers[0].1.atan2(f.multipliers[0].0).abs();
        let want = (arg.sin()).atan2(arg.cos()).abs();
        assert!((got - want).abs() < 1e-8, "{got} {want}");
    }

    #[test]
    fn the_tests_change_sign_at_their_crossings() {
        assert!(period_doubling_test(&[(-0.9, 0.0), (0.1, 0.0)]) > 0.0);
        assert!(period_doubling_test(&[(-1.1, 0.0), (0.1, 0.0)]) < 0.0);
        assert!(fold_test(&[(0.9, 0.0), (0.1, 0.0)]) > 0.0);
        assert!(fold_test(&[(1.1, 0.0), (0.1, 0.0)]) < 0.0);
        let pair = |r: f64| [(r * 0.6, r * 0.8), (r * 0.6, -r * 0.8)];
        assert!(neimark_sacker_test(&pair(0.99)) < 0.0 && neimark_sacker_test(&pair(1.01)) > 0.0);
        let four = [pair(1.01)[0], pair(1.01)[1], (0.2, 0.0), (0.1, 0.0)];
        assert!(neimark_sacker_test(&four) > 0.0);
        assert!(
            (frequency_ratio(&pair(1.0)).unwrap() - 0.8f64.atan2(0.6) / std::f64::consts::TAU)
                .abs()
                < 1e-15
        );
    }
}
