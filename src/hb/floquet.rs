//! Stability of a harmonic-balance solution by the monodromy of the linearised equation.
//!
//! Along the HB solution y(theta) the variation d obeys
//!   (1 + g_a) d'' + (2 xi + g_v) d' + (1 + g_y) d = 0,
//! a 2 x 2 linear system with periodic coefficients. Its monodromy matrix comes from classic RK4
//! over one period on a grid where the coefficients are known exactly (the Fourier series is
//! band-limited, so an inverse FFT evaluates it anywhere); the Floquet multipliers are its
//! eigenvalues. We prefer this to Hill's method: it costs one pass over a grid and a 2 x 2
//! eigenproblem per point, where Hill needs the eigenvalues of a (4H + 2)-square matrix and a
//! sorting heuristic to pick the 2 physical exponents out of them.

use faer::{c64, Mat};
use serde::{Deserialize, Serialize};

use crate::linalg::multipliers;
use crate::model::ForcedOscillator;

/// Floquet data of a periodic solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Floquet {
    /// Monodromy matrix, row-major 2 x 2.
    pub monodromy: [[f64; 2]; 2],
    /// Multipliers (re, im), by decreasing modulus.
    pub multipliers: Vec<(f64, f64)>,
}

impl Floquet {
    /// True if every multiplier lies strictly inside the unit circle.
    pub fn stable(&self) -> bool {
        self.multipliers.iter().all(|&(re, im)| re.hypot(im) < 1.0)
    }

    /// det(I + M): changes sign when a real multiplier crosses -1 (period doubling).
    pub fn period_doubling_test(&self) -> f64 {
        let m = &self.monodromy;
        (1.0 + m[0][0]) * (1.0 + m[1][1]) - m[0][1] * m[1][0]
    }

    /// det(M) - 1: the squared modulus of a complex pair minus one (Neimark-Sacker when the pair
    /// is complex).
    pub fn neimark_sacker_test(&self) -> f64 {
        let m = &self.monodromy;
        m[0][0] * m[1][1] - m[0][1] * m[1][0] - 1.0
    }

    /// det(M - I): changes sign when a real multiplier crosses +1 (fold).
    pub fn fold_test(&self) -> f64 {
        let m = &self.monodromy;
        (m[0][0] - 1.0) * (m[1][1] - 1.0) - m[0][1] * m[1][0]
    }

    /// prod(1 + mu_i) - the general form of det(I + M) from the multipliers.
    pub fn multipliers_period_doubling_test(mu: &[(f64, f64)]) -> f64 {
        let mut z = (1.0, 0.0);
        for &(re, im) in mu {
            z = (z.0 * (1.0 + re) - z.1 * im, z.0 * im + z.1 * (1.0 + re));
        }
        z.0
    }

    /// prod(mu_i) - 1, the general form of det(M) - 1.
    pub fn multipliers_neimark_sacker_test(mu: &[(f64, f64)]) -> f64 {
        let mut z = (1.0, 0.0);
        for &(re, im) in mu {
            z = (z.0 * re - z.1 * im, z.0 * im + z.1 * re);
        }
        z.0 - 1.0
    }

    /// True if the multipliers are a complex-conjugate pair.
    pub fn complex_pair(&self) -> bool {
        self.multipliers.iter().any(|&(_, im)| im.abs() > 1e-12)
    }
}

/// Monodromy and multipliers of a periodic solution given on a grid of m (even) phases
/// theta_i = 2 pi i / m by y, dy/dtheta and d2y/dtheta2, at frequency omega: m / 2 RK4 steps.
pub fn floquet<O: ForcedOscillator>(
    model: &O,
    y: &[f64],
    yt: &[f64],
    ytt: &[f64],
    omega: f64,
) -> Option<Floquet> {
    let xi = model.xi();
    let (k, c): (Vec<f64>, Vec<f64>) = (0..y.len())
        .map(|i| {
            let p = model.nonlinear(y[i], omega * yt[i], omega * omega * ytt[i]);
            linear_coefficients(xi, &p)
        })
        .unzip();
    floquet_from_coefficients(&k, &c, omega)
}

/// The coefficients (k, c) of the variational equation d'' + c d' + k d = 0 at one instant.
pub fn linear_coefficients(xi: f64, p: &crate::model::Partials) -> (f64, f64) {
    let mass = 1.0 + p.da;
    ((1.0 + p.dy) / mass, (2.0 * xi + p.dv) / mass)
}

/// Monodromy of d'' + c(theta) d' + k(theta) d = 0 from k, c on m equally spaced phases of one
/// period 2 pi / omega (m / 2 RK4 steps, midpoints on the odd phases).
pub fn floquet_from_coefficients(k: &[f64], c: &[f64], omega: f64) -> Option<Floquet> {
    let m = k.len();
    let at = |v: &[f64], i: usize| v[i % m];
    let period = 2.0 * std::f64::consts::PI / omega;
    let h = period / (m / 2) as f64;
    let f = |i: usize, z: [f64; 2]| [z[1], -at(k, i) * z[0] - at(c, i) * z[1]];
    let mut cols = [[1.0, 0.0], [0.0, 1.0]];
    for col in cols.iter_mut() {
        let mut z = *col;
        for s in 0..m / 2 {
            let (i0, i1, i2) = (2 * s, 2 * s + 1, 2 * s + 2);
            let k1 = f(i0, z);
            let k2 = f(i1, [z[0] + 0.5 * h * k1[0], z[1] + 0.5 * h * k1[1]]);
            let k3 = f(i1, [z[0] + 0.5 * h * k2[0], z[1] + 0.5 * h * k2[1]]);
            let k4 = f(i2, [z[0] + h * k3[0], z[1] + h * k3[1]]);
            for j in 0..2 {
                z[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
        }
        *col = z;
    }
    let monodromy = [[cols[0][0], cols[1][0]], [cols[0][1], cols[1][1]]];
    if monodromy.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    let mat = Mat::from_fn(2, 2, |i, j| monodromy[i][j]);
    let mu: Vec<c64> = multipliers(&mat)?;
    Some(Floquet {
        monodromy,
        multipliers: mu.iter().map(|z| (z.re, z.im)).collect(),
    })
}
