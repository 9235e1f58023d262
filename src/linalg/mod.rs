//! Dense linear algebra on faer with preallocated workspace: an in-place partial-pivot LU that
//! Newton iterations reuse without allocating, Floquet multipliers from faer's eigenvalues, and
//! the eigenvalues of a matrix already in Hessenberg form (an Arnoldi projection's).
//!
//! ```
//! use crank_inerter::linalg::DenseLu;
//!
//! let mut lu = DenseLu::new(2);
//! let m = lu.matrix_mut();
//! m[(0, 0)] = 2.0; m[(0, 1)] = 1.0;
//! m[(1, 0)] = 1.0; m[(1, 1)] = 3.0;
//! assert!(lu.factor());
//! let mut b = [3.0, 4.0]; // the solution is (1, 1)
//! lu.solve_in_place(&mut b);
//! assert!((b[0] - 1.0).abs() < 1e-14 && (b[1] - 1.0).abs() < 1e-14);
//! ```

mod hessenberg;

pub use hessenberg::hessenberg_eigenvalues;

use std::mem::MaybeUninit;

use dyn_stack::MemStack;
use faer::linalg::lu::partial_pivoting::factor;
use faer::{c64, Mat, Par};

/// A reusable LU factorisation with partial pivoting of an n x n matrix.
#[derive(Debug)]
pub struct DenseLu {
    lu: Mat<f64>,
    fwd: Vec<usize>,
    bwd: Vec<usize>,
    transpositions: usize,
    work: Vec<MaybeUninit<u8>>,
    /// The permuted right-hand side, then the solution.
    y: Vec<f64>,
}

impl DenseLu {
    /// Workspace for n x n systems with one right-hand side.
    pub fn new(n: usize) -> Self {
        let req = factor::lu_in_place_scratch::<usize, f64>(n, n, Par::Seq, Default::default());
        Self {
            lu: Mat::zeros(n, n),
            fwd: vec![0; n],
            bwd: vec![0; n],
            transpositions: 0,
            work: vec![MaybeUninit::uninit(); req.unaligned_bytes_required()],
            y: vec![0.0; n],
        }
    }

    /// The matrix to be factored: fill it, then call [`DenseLu::factor`].
    pub fn matrix_mut(&mut self) -> &mut Mat<f64> {
        &mut self.lu
    }

    /// Factors the matrix in place. Returns false if a pivot is zero or not finite (singular).
    pub fn factor(&mut self) -> bool {
        if self.lu.col_iter().any(|c| c.iter().any(|v| !v.is_finite())) {
            return false;
        }
        let stack = MemStack::new(&mut self.work);
        let (info, _) = factor::lu_in_place(
            self.lu.as_mut(),
            &mut self.fwd,
            &mut self.bwd,
            Par::Seq,
            stack,
            Default::default(),
        );
        self.transpositions = info.transposition_count;
        (0..self.lu.nrows()).all(|i| {
            let p = self.lu[(i, i)];
            p != 0.0 && p.is_finite()
        })
    }

    /// Solves A x = b in place (b becomes x), with the last factorisation: P b, then the unit
    /// lower and the upper triangle column by column (with one right-hand side of a few dozen
    /// to a few hundred unknowns, faer's blocked triangular solves spend more on their set-up
    /// than on the O(n^2) arithmetic).
    pub fn solve_in_place(&mut self, b: &mut [f64]) {
        let n = self.lu.nrows();
        let y = &mut self.y;
        for (yi, &f) in y.iter_mut().zip(&self.fwd) {
            *yi = b[f];
        }
        for j in 0..n {
            let yj = y[j];
            if yj != 0.0 {
                let col = &self.lu.col_as_slice(j)[j + 1..];
                for (yi, l) in y[j + 1..].iter_mut().zip(col) {
                    *yi -= l * yj;
                }
            }
        }
        for j in (0..n).rev() {
            let col = self.lu.col_as_slice(j);
            let xj = y[j] / col[j];
            y[j] = xj;
            if xj != 0.0 {
                for (yi, u) in y[..j].iter_mut().zip(&col[..j]) {
                    *yi -= u * xj;
                }
            }
        }
        b[..n].copy_from_slice(y);
    }

    /// Sign of the determinant of the last factored matrix (+1 or -1; 0 if singular).
    pub fn determinant_sign(&self) -> f64 {
        let mut sign = if self.transpositions.is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        for i in 0..self.lu.nrows() {
            let p = self.lu[(i, i)];
            if p == 0.0 {
                return 0.0;
            }
            if p < 0.0 {
                sign = -sign;
            }
        }
        sign
    }

    /// ln |det| of the last factored matrix (-inf if singular): with [`Self::determinant_sign`]
    /// a determinant that neither overflows nor underflows.
    pub fn log_abs_determinant(&self) -> f64 {
        (0..self.lu.nrows())
            .map(|i| self.lu[(i, i)].abs().ln())
            .sum()
    }
}

/// Eigenvalues of a real square matrix (Floquet multipliers of a monodromy matrix), sorted by
/// decreasing modulus, then by real part. `None` if the eigenvalue solver fails.
pub fn multipliers(m: &Mat<f64>) -> Option<Vec<c64>> {
    let mut ev = m.eigenvalues().ok()?;
    ev.sort_by(|a, b| b.norm().total_cmp(&a.norm()).then(b.re.total_cmp(&a.re)));
    Some(ev)
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::prelude::Solve;

    #[test]
    fn lu_solves_and_reports_determinant_sign() {
        let mut lu = DenseLu::new(3);
        let a = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]];
        for i in 0..3 {
            for j in 0..3 {
                lu.matrix_mut()[(i, j)] = a[i][j];
            }
        }
        assert!(lu.factor());
        let x = [1.0, -2.0, 0.5];
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a[i][j] * x[j]).sum())
            .collect();
        lu.solve_in_place(&mut b);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
        // det = 0*(1-0) - 2*(1-0) + 1*(0-3) = -5
        assert_eq!(lu.determinant_sign(), -1.0);
    }

    #[test]
    fn lu_solves_agree_with_faers_own_solver_at_every_size() {
        let mut state = 11u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for n in [1, 2, 5, 33, 67, 166] {
            let a = Mat::from_fn(n, n, |_, _| next());
            let x: Vec<f64> = (0..n).map(|_| next()).collect();
            let b: Vec<f64> = (0..n)
                .map(|i| (0..n).map(|j| a[(i, j)] * x[j]).sum())
                .collect();
            let mut lu = DenseLu::new(n);
            lu.matrix_mut().copy_from(&a);
            assert!(lu.factor());
            let mut ours = b.clone();
            lu.solve_in_place(&mut ours);
            let rhs = Mat::from_fn(n, 1, |i, _| b[i]);
            let theirs = a.partial_piv_lu().solve(&rhs);
            let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for i in 0..n {
                assert!(
                    (ours[i] - theirs[(i, 0)]).abs() < 1e-10 * scale,
                    "n {n}, row {i}"
                );
                assert!((ours[i] - x[i]).abs() < 1e-9 * scale, "n {n}, row {i}");
            }
        }
    }

    #[test]
    fn multipliers_are_sorted_by_modulus() {
        let m = Mat::from_fn(2, 2, |i, j| [[0.5, 0.0], [0.0, -2.0]][i][j]);
        let ev = multipliers(&m).unwrap();
        assert!((ev[0].re + 2.0).abs() < 1e-14 && (ev[1].re - 0.5).abs() < 1e-14);
    }
}
