//! Stability of a harmonic-balance solution by Hill's method: the Floquet exponents of the HB
//! approximation itself, from the same AFT Jacobian, so that its verdict is the approximation's
//! at any H (the monodromy integrated along a truncated orbit is not: at small H it reports
//! stability changes the approximation does not have).
//!
//! A perturbation d = e^(lambda tau) u(theta), u periodic, of M q'' + C q' + K q + g = f obeys
//!   [M_e d^2 + C_e d + K_e] u + lambda [2 M_e d + C_e] u + lambda^2 M_e u = 0,
//! with M_e = M + dg/dq'', C_e = C + dg/dq', K_e = K + dg/dq along the solution and d = d/dtau.
//! Truncated to the HB harmonics this is the quadratic eigenvalue problem
//!   (J0 + lambda J1 + lambda^2 J2) u = 0,   J0 = dR/dx (the HB Jacobian),
//!   J1 = 2 P(M_e) D + P(C_e),   J2 = P(M_e),
//! P(f) the projection of multiplication by f (the AFT convolution) and D the derivative on the
//! coefficients. Each true exponent appears with copies lambda + i k Omega (u shifted by k
//! harmonics). The 2N exponents are chosen by the standard criterion: the copies whose
//! eigenvectors are most symmetric about harmonic 0 (their harmonic centroid nearest 0); the
//! multipliers are exp(lambda T), T = 2 pi / Omega, the same for every copy.
//!
//! Only the eigenvalues near the imaginary axis are needed: for more than 12 unknowns they come
//! from shift-and-invert Arnoldi on the linearised pencil (one LU of J0 + s J1 + s^2 J2 per
//! point), otherwise from faer's full eigendecomposition. Along a branch the search starts from
//! the last solution's eigenvectors, whose Krylov space holds the next ones nearly: 16 steps
//! instead of at least 24 ([`stability_from`]). A forced system has no trivial
//! exponent; an autonomous one would have lambda = 0 (the phase), which this selection keeps.

use faer::{c64, Mat};

use crate::linalg::{hessenberg_eigenvalues, DenseLu};

/// The quadratic eigenvalue problem of one HB solution.
#[derive(Debug, Clone)]
pub struct HillMatrices {
    /// dR/dx.
    pub j0: Mat<f64>,
    /// The first-order coefficient 2 P(M_e) D + P(C_e).
    pub j1: Mat<f64>,
    /// The second-order coefficient P(M_e).
    pub j2: Mat<f64>,
    /// Degrees of freedom N.
    pub dofs: usize,
    /// Harmonics H.
    pub harmonics: usize,
    /// The series' fundamental: Omega, or Omega / P for a response of P forcing periods.
    pub omega: f64,
    /// The period's mean of tr(M_e^-1 C_e) along the solution (per unit tau), on the AFT
    /// grid: by Liouville's formula, det(monodromy) = exp(-T times it), so the 2N exponents'
    /// real parts sum to minus it. None where M_e is singular at a sample.
    pub damping_trace: Option<f64>,
}

/// Adds 2 J2 D to J1, D the derivative d/dtau on the coefficients (one block of 2H + 1 per
/// degree of freedom): (J2 D)[:, a_k] = -k Omega J2[:, b_k], (J2 D)[:, b_k] = k Omega J2[:, a_k].
pub fn add_inertia_derivative(j1: &mut Mat<f64>, j2: &Mat<f64>, dofs: usize, h: usize, omega: f64) {
    let m = 2 * h + 1;
    let dim = j2.nrows();
    for j in 0..dofs {
        for k in 1..=h {
            let kw = k as f64 * omega;
            let (ca, cb) = (j * m + 2 * k - 1, j * m + 2 * k);
            for row in 0..dim {
                let (va, vb) = (j2[(row, ca)], j2[(row, cb)]);
                j1[(row, ca)] -= 2.0 * kw * vb;
                j1[(row, cb)] += 2.0 * kw * va;
            }
        }
    }
}

/// Floquet exponents (per unit tau) and multipliers of an HB solution by Hill's method.
#[derive(Debug, Clone, PartialEq)]
pub struct HillStability {
    /// The 2N exponents chosen (re, im).
    pub exponents: Vec<(f64, f64)>,
    /// exp(lambda T), by decreasing modulus.
    pub multipliers: Vec<(f64, f64)>,
    /// |ln det(monodromy)| between the exponents and Liouville's formula: T |sum Re lambda +
    /// mean tr(M_e^-1 C_e)| (None without [`HillMatrices::damping_trace`]). Hill's exponents of a
    /// resolved solution meet the formula to truncation error; a defect above
    /// [`LIOUVILLE_TOL`] means they are not the solution's (a truncation too coarse for its
    /// stability, or copies chosen wrongly).
    pub liouville_defect: Option<f64>,
}

/// The largest [`HillStability::liouville_defect`] accepted: 1e-3 in ln det, a thousandth of
/// the monodromy's determinant.
pub const LIOUVILLE_TOL: f64 = 1e-3;

impl HillStability {
    /// True unless the exponents contradict Liouville's formula by more than [`LIOUVILLE_TOL`].
    pub fn consistent(&self) -> bool {
        self.liouville_defect.is_none_or(|d| d <= LIOUVILLE_TOL)
    }
}

/// The 2N Floquet exponents of the Hill problem `m` and their multipliers; None if the
/// eigenvalue solver fails. Where the first Ritz values' exponents contradict Liouville's
/// formula, more are asked for (up to the full spectrum) and the set that meets it best is
/// kept.
pub fn stability(m: &HillMatrices) -> Option<HillStability> {
    stability_from(m, None).map(|s| s.stability)
}

/// Arnoldi steps of a search started from the last solution's eigenvectors.
pub const WARM_STEPS: usize = 16;

/// Arnoldi steps of a started search for k = 4N + 2 Ritz values: k + 10, and at least
/// [`WARM_STEPS`] (one degree of freedom's).
fn warm_steps(k: usize) -> usize {
    WARM_STEPS.max(k + 10)
}

/// Hill's stability of one solution, and the start for the next one's search.
#[derive(Debug, Clone)]
pub struct HillSearch {
    /// The exponents and multipliers.
    pub stability: HillStability,
    /// The chosen exponents' eigenvectors [u; lambda u] combined (real and imaginary parts,
    /// each normalised): a Krylov space from it holds the next solution's eigenvectors nearly,
    /// so a short search finds them. Empty if a chosen vector is not finite.
    pub start: Vec<f64>,
    /// True if the exponents came from the short search from the given start
    /// ([`WARM_STEPS`] Arnoldi steps instead of at least 24) and met Liouville's formula.
    pub warm: bool,
}

/// [`stability`], first trying [`WARM_STEPS`] Arnoldi steps from `start` (the last solution's
/// [`HillSearch::start`] along a branch): their exponents are kept only if they meet
/// Liouville's formula (so never where the formula's trace is unknown); otherwise the result
/// is [`stability`]'s, the search from the fixed start.
pub fn stability_from(m: &HillMatrices, start: Option<&[f64]>) -> Option<HillSearch> {
    let n = m.j0.nrows();
    let want = 2 * m.dofs;
    let t = std::f64::consts::TAU / m.omega;
    let defect = |chosen: &[c64]| {
        m.damping_trace
            .map(|tr| t * (chosen.iter().map(|l| l.re).sum::<f64>() + tr).abs())
    };
    // Each attempt's 2N exponents (and the next start); the one that meets Liouville's formula
    // best is kept, and the search stops at the first that meets it.
    let mut best: Option<(f64, Vec<c64>, Vec<f64>, bool)> = None;
    // A short search's exponents count only if they meet the formula.
    let mut consider = |candidates: &[Candidate], warm: bool| -> bool {
        let chosen = select(m, candidates, want);
        if chosen.len() != want {
            return false;
        }
        let lambdas: Vec<c64> = chosen.iter().map(|c| c.0).collect();
        let d = match (defect(&lambdas), warm) {
            (Some(d), true) if d > LIOUVILLE_TOL => return false,
            (None, true) => return false,
            (d, _) => d.unwrap_or(0.0),
        };
        if best.as_ref().is_none_or(|(b, ..)| d < *b) {
            let next = next_start(candidates, &chosen, n);
            best = Some((d, lambdas, next, warm));
        }
        d <= LIOUVILLE_TOL
    };
    if 2 * n <= 24 {
        consider(&full_eigen(m)?, false);
    } else {
        let mut k = (4 * m.dofs + 2).min(2 * n);
        let from_start = start
            .filter(|s| s.len() == 2 * n)
            .and_then(|s| arnoldi_nearest(m, k, warm_steps(k).min(2 * n), Some(s)));
        if !from_start.is_some_and(|c| consider(&c, true)) {
            // 2k steps for k Ritz values (ARPACK's advice), at least 24; a retry with more
            // Ritz values (the first k did not give the 2N exponents, or not the solution's) 10
            // more, and the full spectrum last.
            let mut extra = 0;
            loop {
                let steps = (2 * k + extra).max(24).min(2 * n);
                let Some(c) = arnoldi_nearest(m, k, steps, None) else {
                    break;
                };
                if consider(&c, false) || k >= 2 * n {
                    break;
                }
                k = (2 * k).min(2 * n);
                extra = 10;
                if k == 2 * n {
                    if let Some(c) = full_eigen(m) {
                        consider(&c, false);
                    }
                    break;
                }
            }
        }
    }
    let (_, chosen, start, warm) = best?;
    Some(HillSearch {
        stability: HillStability {
            exponents: chosen.iter().map(|l| (l.re, l.im)).collect(),
            multipliers: multipliers(&chosen, t),
            liouville_defect: defect(&chosen),
        },
        start,
        warm,
    })
}

/// exp(lambda T) of each exponent, by decreasing modulus.
fn multipliers(exponents: &[c64], t: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = exponents
        .iter()
        .map(|l| {
            let z = (c64::new(l.re, l.im) * t).exp();
            (z.re, z.im)
        })
        .collect();
    out.sort_by(|a, b| {
        b.0.hypot(b.1)
            .total_cmp(&a.0.hypot(a.1))
            .then(b.0.total_cmp(&a.0))
    });
    out
}

/// The start for the next search: the chosen candidates' [u; lambda u], each normalised, real
/// part plus imaginary part weighted 1 / (j + 1) (so that a conjugate pair keeps both); empty
/// if a vector is not finite (the next search then starts from the fixed vector).
fn next_start(candidates: &[Candidate], chosen: &[(c64, usize)], n: usize) -> Vec<f64> {
    let mut v = vec![0.0; 2 * n];
    for (j, &(_, i)) in chosen.iter().enumerate() {
        let c = &candidates[i];
        if c.u.len() != n {
            return Vec::new();
        }
        let z: Vec<c64> =
            c.u.iter()
                .copied()
                .chain(c.u.iter().map(|x| c.lambda * x))
                .collect();
        let s = z.iter().map(|x| x.norm_sqr()).sum::<f64>().sqrt();
        if !(s.is_finite() && s > 0.0) {
            return Vec::new();
        }
        let w = 1.0 / (j + 1) as f64;
        for (o, x) in v.iter_mut().zip(&z) {
            *o += (x.re + w * x.im) / s;
        }
    }
    v
}

/// An eigenvalue lambda of the pencil with the u part of its eigenvector (length N (2H + 1)).
struct Candidate {
    lambda: c64,
    u: Vec<c64>,
}

/// The harmonic centroid sum_k k |c_k|^2 / sum |c_k|^2 of a vector of coefficients (per degree
/// of freedom [c0, a1, b1, ...]), with complex harmonics c_k = (a_k - i b_k) / 2,
/// c_-k = (a_k + i b_k) / 2.
fn centroid(u: &[c64], dofs: usize, h: usize) -> f64 {
    let m = 2 * h + 1;
    let (mut num, mut den) = (0.0, 0.0);
    for j in 0..dofs {
        let b = &u[j * m..(j + 1) * m];
        den += b[0].norm_sqr();
        for k in 1..=h {
            let (a, s) = (b[2 * k - 1], b[2 * k]);
            let i = c64::new(0.0, 1.0);
            let plus = (a - i * s) * 0.5;
            let minus = (a + i * s) * 0.5;
            let (wp, wm) = (plus.norm_sqr(), minus.norm_sqr());
            num += k as f64 * (wp - wm);
            den += wp + wm;
        }
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// The `want` exponents, from the candidates whose eigenvectors are most symmetric about
/// harmonic 0 (centroid nearest 0, to a hundredth of a harmonic) and, among equally symmetric
/// ones, nearest the real axis (the fundamental strip |Im| <= Omega / 2): copies of one
/// exponent are kept once. Each is reported as its most symmetric copy lambda + i s Omega (s
/// the whole number nearest its centroid); the multiplier is the same for every copy.
///
/// The tie-break matters when H is small: at H = 1 a symmetric oscillator's perturbations of
/// harmonic 0 and of harmonic 1 decouple and both have centroid exactly 0, but only the
/// harmonic-1 exponents are the HB approximation's own (one of them is 0 exactly where the HB
/// Jacobian is singular, at its folds); the harmonic-0 ones are truncated copies whose partner
/// harmonic 2 is missing.
fn select(m: &HillMatrices, candidates: &[Candidate], want: usize) -> Vec<(c64, usize)> {
    let mut moved: Vec<(c64, (i64, f64), usize)> = candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| c.lambda.re.is_finite() && c.lambda.im.is_finite())
        .map(|(i, c)| {
            let cen = centroid(&c.u, m.dofs, m.harmonics);
            let s = cen.round();
            let symmetry = (100.0 * cen.abs()).round() as i64;
            (
                c.lambda + c64::new(0.0, s * m.omega),
                (symmetry, c.lambda.im.abs()),
                i,
            )
        })
        .collect();
    moved.sort_by(|a, b| a.1 .0.cmp(&b.1 .0).then(a.1 .1.total_cmp(&b.1 .1)));
    let mut out: Vec<(c64, usize)> = Vec::new();
    let scale = m.omega.max(1e-300);
    for (l, _, i) in moved {
        if out.len() == want {
            break;
        }
        let copy = out.iter().any(|(o, _)| {
            let d = (l - o) / c64::new(0.0, scale);
            (d.re - d.re.round()).abs() < 1e-6 && d.im.abs() < 1e-6
        });
        if !copy {
            out.push((l, i));
        }
    }
    out
}

/// Every eigenvalue of the linearised pencil, by faer: [[0, I], [-J2^-1 J0, -J2^-1 J1]].
fn full_eigen(m: &HillMatrices) -> Option<Vec<Candidate>> {
    let n = m.j0.nrows();
    let mut lu = DenseLu::new(n);
    lu.matrix_mut().copy_from(&m.j2);
    if !lu.factor() {
        return None;
    }
    let mut a = Mat::<f64>::zeros(2 * n, 2 * n);
    for i in 0..n {
        a[(i, n + i)] = 1.0;
    }
    let mut col = vec![0.0; n];
    for j in 0..n {
        for (src, off) in [(&m.j0, 0), (&m.j1, n)] {
            for i in 0..n {
                col[i] = -src[(i, j)];
            }
            lu.solve_in_place(&mut col);
            for i in 0..n {
                a[(n + i, off + j)] = col[i];
            }
        }
    }
    let e = a.eigen().ok()?;
    let (u, s) = (e.U(), e.S());
    Some(
        (0..2 * n)
            .map(|k| Candidate {
                lambda: s[k],
                u: (0..n).map(|i| u[(i, k)]).collect(),
            })
            .collect(),
    )
}

/// The k eigenvalues of the pencil nearest the shift sigma = -Omega / 4, by Arnoldi on
/// (A - sigma B)^-1 B with full reorthogonalisation, `steps` steps. Each application costs one
/// solve with Q(sigma) = J0 + sigma J1 + sigma^2 J2 (factored once).
fn arnoldi_nearest(
    m: &HillMatrices,
    k: usize,
    steps: usize,
    start: Option<&[f64]>,
) -> Option<Vec<Candidate>> {
    let n = m.j0.nrows();
    let dim = 2 * n;
    let sigma = -0.25 * m.omega;
    let mut lu = DenseLu::new(n);
    {
        let q = lu.matrix_mut();
        for j in 0..n {
            let (c0, c1, c2) = (
                m.j0.col_as_slice(j),
                m.j1.col_as_slice(j),
                m.j2.col_as_slice(j),
            );
            let qc = q.col_as_slice_mut(j);
            for i in 0..n {
                qc[i] = c0[i] + sigma * c1[i] + sigma * sigma * c2[i];
            }
        }
    }
    if !lu.factor() {
        return None;
    }
    let j2 = Product::of_columns(n, |j, col| col.copy_from_slice(m.j2.col_as_slice(j)));
    // J1 + sigma J2, so that an application costs two products and one solve.
    let j1s = Product::of_columns(n, |j, col| {
        let (c1, c2) = (m.j1.col_as_slice(j), m.j2.col_as_slice(j));
        for i in 0..n {
            col[i] = c1[i] + sigma * c2[i];
        }
    });
    // w = (A - sigma B)^-1 B v, v = [v1; v2], B v = [v1; J2 v2]:
    // w1 = -Q^-1 (J2 v2 + (J1 + sigma J2) v1), w2 = v1 + sigma w1.
    let (mut r2, mut t1) = (vec![0.0; n], vec![0.0; n]);
    let mut apply = |v: &[f64], w: &mut [f64]| {
        let (v1, v2) = v.split_at(n);
        j2.apply(v2, &mut r2);
        j1s.apply(v1, &mut t1);
        let (w1, w2) = w.split_at_mut(n);
        for i in 0..n {
            w1[i] = -(r2[i] + t1[i]);
        }
        lu.solve_in_place(w1);
        for i in 0..n {
            w2[i] = v1[i] + sigma * w1[i];
        }
    };
    let (basis, hess, beta) = arnoldi(&mut apply, dim, steps, start)?;
    let p = hess.ncols();
    let mut theta = hessenberg_eigenvalues(&hess)?;
    theta.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    let mut out = Vec::new();
    for t in theta.into_iter().filter(|t| t.norm() > 0.0) {
        if out.len() == k {
            break;
        }
        let Some(y) = hessenberg_vector(&hess, t) else {
            continue;
        };
        // A Ritz pair whose residual beta |y_p| is small against its value.
        if beta * y[p - 1].norm() > 1e-9 * t.norm() {
            continue;
        }
        let u: Vec<c64> = (0..n)
            .map(|r| {
                (0..p)
                    .map(|c| y[c] * basis[c][r])
                    .fold(c64::new(0.0, 0.0), |a, b| a + b)
            })
            .collect();
        out.push(Candidate {
            lambda: c64::new(sigma, 0.0) + t.inv(),
            u,
        });
    }
    Some(out)
}

/// An n x n matrix kept for products with vectors: row-major, or in compressed rows where at
/// most a quarter of its entries are non-zero (a network's mass and damping matrices couple few
/// degrees of freedom, and a linear element's harmonics not at all).
enum Product {
    Dense {
        n: usize,
        rows: Vec<f64>,
    },
    Sparse {
        start: Vec<usize>,
        col: Vec<usize>,
        val: Vec<f64>,
    },
}

impl Product {
    #[cfg(test)]
    fn of(n: usize, a: impl Fn(usize, usize) -> f64) -> Self {
        Self::of_columns(n, |j, col| {
            for (i, c) in col.iter_mut().enumerate() {
                *c = a(i, j);
            }
        })
    }

    /// The matrix whose column j `fill(j, column)` writes.
    fn of_columns(n: usize, mut fill: impl FnMut(usize, &mut [f64])) -> Self {
        let mut rows = vec![0.0; n * n];
        let mut col = vec![0.0; n];
        let mut nonzero = 0;
        for j in 0..n {
            fill(j, &mut col);
            for (i, v) in col.iter().enumerate() {
                rows[i * n + j] = *v;
                nonzero += usize::from(*v != 0.0);
            }
        }
        if 4 * nonzero > n * n {
            return Product::Dense { n, rows };
        }
        let (mut start, mut col, mut val) = (vec![0], Vec::new(), Vec::new());
        for row in rows.chunks_exact(n.max(1)) {
            for (j, v) in row.iter().enumerate().filter(|(_, v)| **v != 0.0) {
                col.push(j);
                val.push(*v);
            }
            start.push(col.len());
        }
        Product::Sparse { start, col, val }
    }

    /// out = A x.
    fn apply(&self, x: &[f64], out: &mut [f64]) {
        match self {
            Product::Dense { n, rows } => {
                for (o, row) in out.iter_mut().zip(rows.chunks_exact(*n)) {
                    *o = dot(row, x);
                }
            }
            Product::Sparse { start, col, val } => {
                for (i, o) in out.iter_mut().enumerate() {
                    let r = start[i]..start[i + 1];
                    *o = col[r.clone()]
                        .iter()
                        .zip(&val[r])
                        .map(|(j, v)| v * x[*j])
                        .sum();
                }
            }
        }
    }
}

/// A unit eigenvector of the upper Hessenberg matrix h for its eigenvalue theta, by one step of
/// inverse iteration (elimination on h - theta I, shifted off the exact eigenvalue by a relative
/// 1e-12 so that it stays solvable): O(p^2), as h has one subdiagonal.
fn hessenberg_vector(h: &Mat<f64>, theta: c64) -> Option<Vec<c64>> {
    let p = h.nrows();
    let shift = theta + c64::new(1e-12 * theta.norm().max(1e-300), 0.0);
    // Row-major copy of h - shift I (only the upper Hessenberg part is non-zero).
    let mut a: Vec<c64> = vec![c64::new(0.0, 0.0); p * p];
    for i in 0..p {
        for j in i.saturating_sub(1)..p {
            a[i * p + j] = c64::new(h[(i, j)], 0.0);
        }
        a[i * p + i] -= shift;
    }
    let mut y: Vec<c64> = (0..p)
        .map(|i| c64::new(1.0 + 0.1 * i as f64, 0.0))
        .collect();
    let l1 = |z: c64| z.re.abs() + z.im.abs();
    // Eliminate the subdiagonal, pivoting between rows k and k + 1.
    for k in 0..p.saturating_sub(1) {
        if l1(a[(k + 1) * p + k]) > l1(a[k * p + k]) {
            for j in k..p {
                a.swap(k * p + j, (k + 1) * p + j);
            }
            y.swap(k, k + 1);
        }
        let d = a[k * p + k];
        if l1(d) == 0.0 {
            a[k * p + k] = c64::new(1e-300, 0.0);
        }
        let f = a[(k + 1) * p + k] / a[k * p + k];
        if l1(f) != 0.0 {
            for j in k..p {
                let v = a[k * p + j];
                a[(k + 1) * p + j] -= f * v;
            }
            let yk = y[k];
            y[k + 1] -= f * yk;
        }
    }
    for r in (0..p).rev() {
        let mut s = y[r];
        for j in r + 1..p {
            s -= a[r * p + j] * y[j];
        }
        let d = a[r * p + r];
        y[r] = if l1(d) == 0.0 { s / 1e-300 } else { s / d };
    }
    let norm = y.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    y.iter_mut().for_each(|z| *z /= norm);
    Some(y)
}

/// x . y with four partial sums, so that the compiler can vectorise it.
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (xc, yc) = (x.chunks_exact(4), y.chunks_exact(4));
    let tail: f64 = xc
        .remainder()
        .iter()
        .zip(yc.remainder())
        .map(|(a, b)| a * b)
        .sum();
    for (a, b) in xc.zip(yc) {
        for l in 0..4 {
            acc[l] += a[l] * b[l];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// `steps` Arnoldi steps of the operator from `start` or a fixed start vector: the orthonormal basis, the
/// square Hessenberg matrix and the last subdiagonal entry beta (fewer steps, beta = 0, if the
/// Krylov space closes).
fn arnoldi(
    apply: &mut impl FnMut(&[f64], &mut [f64]),
    dim: usize,
    steps: usize,
    start: Option<&[f64]>,
) -> Option<(Vec<Vec<f64>>, Mat<f64>, f64)> {
    let norm = |v: &[f64]| dot(v, v).sqrt();
    // The given start, or one with weight on every unknown (deterministic).
    let given = start.filter(|s| s.len() == dim && norm(s).is_finite() && norm(s) > 0.0);
    let mut v0: Vec<f64> = match given {
        Some(s) => s.to_vec(),
        None => (0..dim)
            .map(|i| 1.0 + 0.37 * ((i * 7919) % 101) as f64 / 101.0)
            .collect(),
    };
    let s = norm(&v0);
    v0.iter_mut().for_each(|a| *a /= s);
    let mut basis = vec![v0];
    let mut h = Mat::<f64>::zeros(steps + 1, steps);
    let mut w = vec![0.0; dim];
    for j in 0..steps {
        apply(&basis[j], &mut w);
        if w.iter().any(|a| !a.is_finite()) {
            return None;
        }
        // Classical Gram-Schmidt, twice.
        for _ in 0..2 {
            for (i, b) in basis.iter().enumerate() {
                let c = dot(b, &w);
                h[(i, j)] += c;
                w.iter_mut().zip(b).for_each(|(x, y)| *x -= c * y);
            }
        }
        let beta = norm(&w);
        if beta < 1e-14 {
            let p = j + 1;
            return Some((basis, h.as_ref().submatrix(0, 0, p, p).to_owned(), 0.0));
        }
        h[(j + 1, j)] = beta;
        basis.push(w.iter().map(|a| a / beta).collect());
    }
    let beta = h[(steps, steps - 1)];
    basis.truncate(steps);
    Some((
        basis,
        h.as_ref().submatrix(0, 0, steps, steps).to_owned(),
        beta,
    ))
}

#[cfg(test)]
mod tests {
    use super::Product;

    /// A x summed directly, for the products to be checked against.
    fn direct(n: usize, a: &dyn Fn(usize, usize) -> f64, x: &[f64]) -> Vec<f64> {
        (0..n)
            .map(|i| (0..n).map(|j| a(i, j) * x[j]).sum())
            .collect()
    }

    #[test]
    fn sparse_and_dense_products_agree_with_the_direct_sum() {
        let n = 13;
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let banded = |i: usize, j: usize| {
            if i.abs_diff(j) <= 1 {
                1.0 + (i + 2 * j) as f64
            } else {
                0.0
            }
        };
        let full = |i: usize, j: usize| 1.0 / (1.0 + (i + j) as f64);
        for (a, sparse) in [
            (&banded as &dyn Fn(usize, usize) -> f64, true),
            (&full, false),
        ] {
            let p = Product::of(n, a);
            assert_eq!(matches!(p, Product::Sparse { .. }), sparse);
            let mut out = vec![0.0; n];
            p.apply(&x, &mut out);
            for (o, d) in out.iter().zip(direct(n, a, &x)) {
                assert!((o - d).abs() <= 1e-14 * (1.0 + d.abs()), "{o} against {d}");
            }
        }
    }
}
