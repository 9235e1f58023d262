//! Eigenvalues of a small matrix that is already upper Hessenberg (an Arnoldi iteration's
//! projection), by the Francis double-shift QR iteration (EISPACK's `hqr`).
//!
//! faer and nalgebra take a general matrix and reduce it to Hessenberg form first (Householder
//! reflections over every column, O(p^3) again); neither exposes its QR sweep on a Hessenberg
//! matrix. For the 24 x 24 projections of Hill's method, that reduction and the generic
//! machinery around it were half of the stability's cost.

use faer::{c64, Mat};

/// Iterations allowed for one eigenvalue (or pair) before the iteration is declared failed;
/// exceptional shifts are taken at every tenth.
const MAX_ITERATIONS: usize = 60;

/// Every eigenvalue of the upper Hessenberg matrix `h` (entries below the subdiagonal are
/// ignored), in no particular order; None if h is not square, holds a non-finite entry, or the
/// QR iteration does not converge.
///
/// ```
/// use crank_inerter::linalg::hessenberg_eigenvalues;
/// use faer::Mat;
///
/// // [[0, -1], [1, 0]]: the rotation, eigenvalues +-i.
/// let h = Mat::from_fn(2, 2, |i, j| [[0.0, -1.0], [1.0, 0.0]][i][j]);
/// let mut ev = hessenberg_eigenvalues(&h).unwrap();
/// ev.sort_by(|a, b| a.im.total_cmp(&b.im));
/// assert!((ev[0].im + 1.0).abs() < 1e-15 && (ev[1].im - 1.0).abs() < 1e-15);
/// ```
pub fn hessenberg_eigenvalues(h: &Mat<f64>) -> Option<Vec<c64>> {
    let n = h.nrows();
    if h.ncols() != n {
        return None;
    }
    // Row-major copy of the Hessenberg part.
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        for j in i.saturating_sub(1)..n {
            a[i * n + j] = h[(i, j)];
        }
    }
    if a.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut qr = Francis { a, n };
    qr.eigenvalues()
}

/// The working copy of the matrix (row-major) during the QR iteration.
struct Francis {
    a: Vec<f64>,
    n: usize,
}

impl Francis {
    fn at(&self, i: usize, j: usize) -> f64 {
        self.a[i * self.n + j]
    }

    fn at_mut(&mut self, i: usize, j: usize) -> &mut f64 {
        &mut self.a[i * self.n + j]
    }

    /// Deflates from the bottom: one eigenvalue (a 1 x 1 block) or a pair (2 x 2) at a time,
    /// with double-shift QR sweeps on the active block in between.
    fn eigenvalues(&mut self) -> Option<Vec<c64>> {
        let n = self.n;
        let norm: f64 = (0..n)
            .flat_map(|i| (i.saturating_sub(1)..n).map(move |j| (i, j)))
            .map(|(i, j)| self.at(i, j).abs())
            .sum();
        let mut out = Vec::with_capacity(n);
        // The sum of the exceptional shifts taken out of the diagonal.
        let mut shifted = 0.0;
        let mut last = n;
        let mut its = 0;
        while last > 0 {
            let nn = last - 1;
            let l = self.small_subdiagonal(nn, norm);
            if l == nn {
                out.push(c64::new(self.at(nn, nn) + shifted, 0.0));
                last -= 1;
                its = 0;
                continue;
            }
            if l + 1 == nn {
                out.extend(self.pair(nn, shifted));
                last -= 2;
                its = 0;
                continue;
            }
            if its == MAX_ITERATIONS {
                return None;
            }
            let (x, y, w) = if its > 0 && its % 10 == 0 {
                // Exceptional shift: break a cycle of the standard one.
                let x = self.at(nn, nn);
                shifted += x;
                for i in 0..=nn {
                    *self.at_mut(i, i) -= x;
                }
                let s = self.at(nn, nn - 1).abs() + self.at(nn - 1, nn - 2).abs();
                (0.75 * s, 0.75 * s, -0.4375 * s * s)
            } else {
                let (x, y) = (self.at(nn, nn), self.at(nn - 1, nn - 1));
                (x, y, self.at(nn, nn - 1) * self.at(nn - 1, nn))
            };
            its += 1;
            self.sweep(l, nn, (x, y, w));
        }
        Some(out)
    }

    /// The largest l <= nn whose subdiagonal entry (l, l - 1) is negligible against its
    /// diagonal neighbours (set to zero), or 0: the active block is rows l..=nn.
    fn small_subdiagonal(&mut self, nn: usize, norm: f64) -> usize {
        let mut l = nn;
        while l >= 1 {
            let mut s = self.at(l - 1, l - 1).abs() + self.at(l, l).abs();
            if s == 0.0 {
                s = norm;
            }
            if self.at(l, l - 1).abs() + s == s {
                *self.at_mut(l, l - 1) = 0.0;
                return l;
            }
            l -= 1;
        }
        0
    }

    /// The two eigenvalues of the trailing 2 x 2 block ending at row nn.
    fn pair(&self, nn: usize, shifted: f64) -> [c64; 2] {
        let (x, y) = (self.at(nn, nn), self.at(nn - 1, nn - 1));
        let w = self.at(nn, nn - 1) * self.at(nn - 1, nn);
        let p = 0.5 * (y - x);
        let q = p * p + w;
        let z = q.abs().sqrt();
        let x = x + shifted;
        if q >= 0.0 {
            // Real pair: the larger root from the stable sum, the other from the product.
            let z = p + z.copysign(p);
            let other = if z != 0.0 { x - w / z } else { x + z };
            [c64::new(x + z, 0.0), c64::new(other, 0.0)]
        } else {
            [c64::new(x + p, -z), c64::new(x + p, z)]
        }
    }

    /// One double-shift QR sweep over the active block l..=nn with the shifts of (x, y, w):
    /// the eigenvalues of [[y, .], [., x]] with product term w. It starts below the lowest
    /// pair of consecutive small subdiagonal entries, where the bulge can be chased.
    fn sweep(&mut self, l: usize, nn: usize, (x, y, w): (f64, f64, f64)) {
        let (m, mut pqr) = self.bulge_start(l, nn, (x, y, w));
        for i in m + 2..=nn {
            *self.at_mut(i, i - 2) = 0.0;
            if i != m + 2 {
                *self.at_mut(i, i - 3) = 0.0;
            }
        }
        for k in m..nn {
            let mut scale = 0.0;
            if k != m {
                let r = if k + 1 != nn {
                    self.at(k + 2, k - 1)
                } else {
                    0.0
                };
                pqr = [self.at(k, k - 1), self.at(k + 1, k - 1), r];
                scale = pqr.iter().map(|v| v.abs()).sum::<f64>();
                if scale != 0.0 {
                    pqr.iter_mut().for_each(|v| *v /= scale);
                }
            }
            let [p, q, r] = pqr;
            let s = (p * p + q * q + r * r).sqrt().copysign(p);
            if s == 0.0 {
                continue;
            }
            if k == m {
                if l != m {
                    *self.at_mut(k, k - 1) = -self.at(k, k - 1);
                }
            } else {
                *self.at_mut(k, k - 1) = -s * scale;
            }
            self.reflect(k, l, nn, [p, q, r], s);
        }
    }

    /// Where the sweep starts (m, from nn - 2 down to l) and its first column (p, q, r),
    /// scaled.
    fn bulge_start(&self, l: usize, nn: usize, (x, y, w): (f64, f64, f64)) -> (usize, [f64; 3]) {
        let mut m = nn - 2;
        loop {
            let z = self.at(m, m);
            let (r, s) = (x - z, y - z);
            let p = (r * s - w) / self.at(m + 1, m) + self.at(m, m + 1);
            let q = self.at(m + 1, m + 1) - z - r - s;
            let r = self.at(m + 2, m + 1);
            let scale = p.abs() + q.abs() + r.abs();
            let (p, q, r) = (p / scale, q / scale, r / scale);
            if m == l {
                return (m, [p, q, r]);
            }
            let u = self.at(m, m - 1).abs() * (q.abs() + r.abs());
            let v = p.abs() * (self.at(m - 1, m - 1).abs() + z.abs() + self.at(m + 1, m + 1).abs());
            if u + v == v {
                return (m, [p, q, r]);
            }
            m -= 1;
        }
    }

    /// Applies the 3 x 3 (2 x 2 at the block's end) Householder reflection of (p, q, r),
    /// s = +-|(p, q, r)|, to rows k..k+2 and columns k..k+2 of the active block l..=nn.
    fn reflect(&mut self, k: usize, l: usize, nn: usize, [p, q, r]: [f64; 3], s: f64) {
        let p = p + s;
        let (x, y, z) = (p / s, q / s, r / s);
        let (q, r) = (q / p, r / p);
        let three = k + 1 != nn;
        for j in k..=nn {
            let mut t = self.at(k, j) + q * self.at(k + 1, j);
            if three {
                t += r * self.at(k + 2, j);
                *self.at_mut(k + 2, j) -= t * z;
            }
            *self.at_mut(k + 1, j) -= t * y;
            *self.at_mut(k, j) -= t * x;
        }
        for i in l..=nn.min(k + 3) {
            let mut t = x * self.at(i, k) + y * self.at(i, k + 1);
            if three {
                t += z * self.at(i, k + 2);
                *self.at_mut(i, k + 2) -= t * r;
            }
            *self.at_mut(i, k + 1) -= t * q;
            *self.at_mut(i, k) -= t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random number in [-1, 1).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// Each eigenvalue of `a` matched to its nearest in `b`, the largest distance relative to
    /// the spectral scale.
    fn mismatch(a: &[c64], b: &[c64]) -> f64 {
        let scale = b.iter().map(|z| z.norm()).fold(1e-300, f64::max);
        let mut used = vec![false; b.len()];
        let mut worst: f64 = 0.0;
        for z in a {
            let (j, d) = b
                .iter()
                .enumerate()
                .filter(|(j, _)| !used[*j])
                .map(|(j, w)| (j, (z - w).norm()))
                .fold((usize::MAX, f64::INFINITY), |acc, x| {
                    if x.1 < acc.1 {
                        x
                    } else {
                        acc
                    }
                });
            used[j] = true;
            worst = worst.max(d / scale);
        }
        worst
    }

    #[test]
    fn random_hessenberg_eigenvalues_agree_with_faers_general_solver() {
        let mut state = 7;
        for n in [1, 2, 3, 4, 7, 12, 24, 44] {
            for _ in 0..5 {
                let h = Mat::from_fn(n, n, |i, j| if i <= j + 1 { lcg(&mut state) } else { 0.0 });
                let ours = hessenberg_eigenvalues(&h).expect("converges");
                let faer = h.eigenvalues().expect("faer converges");
                assert_eq!(ours.len(), n);
                let d = mismatch(&ours, &faer);
                assert!(d < 1e-10, "n {n}: eigenvalues differ by {d:e}");
            }
        }
    }

    #[test]
    fn known_spectra_are_reproduced() {
        // A companion-like Hessenberg matrix of (z - 1)(z - 2)(z - 3)(z^2 + 1): real roots and a
        // complex pair, as exact values.
        // z^5 - 6 z^4 + 12 z^3 - 12 z^2 + 11 z - 6
        let c = [-6.0, 11.0, -12.0, 12.0, -6.0];
        let n = 5;
        let h = Mat::from_fn(n, n, |i, j| {
            if i == 0 {
                -c[n - 1 - j]
            } else if i == j + 1 {
                1.0
            } else {
                0.0
            }
        });
        let ours = hessenberg_eigenvalues(&h).expect("converges");
        let exact = [
            c64::new(1.0, 0.0),
            c64::new(2.0, 0.0),
            c64::new(3.0, 0.0),
            c64::new(0.0, 1.0),
            c64::new(0.0, -1.0),
        ];
        assert!(mismatch(&ours, &exact) < 1e-12);
        // Zero subdiagonal: the diagonal blocks' eigenvalues; the zero matrix.
        let d = Mat::from_fn(3, 3, |i, j| if i == j { i as f64 } else { 0.0 });
        let ev = hessenberg_eigenvalues(&d).expect("diagonal");
        assert!(
            mismatch(
                &ev,
                &[c64::new(0.0, 0.0), c64::new(1.0, 0.0), c64::new(2.0, 0.0)]
            ) < 1e-15
        );
        assert_eq!(
            hessenberg_eigenvalues(&Mat::zeros(2, 2)).map(|v| v.len()),
            Some(2)
        );
    }

    #[test]
    fn non_square_and_non_finite_matrices_are_refused() {
        assert!(hessenberg_eigenvalues(&Mat::zeros(2, 3)).is_none());
        let mut h = Mat::<f64>::zeros(2, 2);
        h[(0, 1)] = f64::NAN;
        assert!(hessenberg_eigenvalues(&h).is_none());
    }
}
