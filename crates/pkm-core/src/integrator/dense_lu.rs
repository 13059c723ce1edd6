//! Dense LU decomposition with partial (row) pivoting, column-major, allocation-free after
//! construction, for real (`f64`) and complex (`Complex<f64>`) matrices.
//!
//! This is Gaussian elimination in the LINPACK `DGEFA`/`DGESL` organisation (the one used by
//! Hairer's `DEC`/`SOL` and `DECC`/`SOLC` behind RADAU5): the multipliers overwrite the strict
//! lower triangle, U the upper triangle, and the row interchanges are applied column by column
//! so that every inner loop runs down a contiguous column.

use nalgebra::Complex;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// The scalar operations the elimination needs.
pub trait LuScalar:
    Copy
    + PartialEq
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Additive identity.
    const ZERO: Self;
    /// Size used to choose the pivot (|x| for reals, |re| + |im| for complex numbers, as in
    /// Hairer's `DECC`).
    fn pivot_size(self) -> f64;
}

impl LuScalar for f64 {
    const ZERO: Self = 0.0;
    fn pivot_size(self) -> f64 {
        self.abs()
    }
}

impl LuScalar for Complex<f64> {
    const ZERO: Self = Complex::new(0.0, 0.0);
    fn pivot_size(self) -> f64 {
        self.re.abs() + self.im.abs()
    }
}

/// The matrix is singular: a zero (or non-finite) pivot was met in this column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Singular {
    /// Column (0-based) of the zero pivot.
    pub column: usize,
}

/// An n×n matrix in column-major storage together with its LU factors.
///
/// Fill the matrix through [`DenseLu::matrix_mut`] (element (i, j) at `i + j*n`), call
/// [`DenseLu::factor`], then [`DenseLu::solve`] any number of right-hand sides.
#[derive(Debug, Clone)]
pub struct DenseLu<T: LuScalar> {
    n: usize,
    a: Vec<T>,
    pivots: Vec<usize>,
    factored: bool,
}

impl<T: LuScalar> DenseLu<T> {
    /// Workspace for an n×n matrix (zero-filled, not factored).
    pub fn new(n: usize) -> Self {
        DenseLu {
            n,
            a: vec![T::ZERO; n * n],
            pivots: vec![0; n],
            factored: false,
        }
    }

    /// The matrix storage (column-major, n*n) to be filled before [`DenseLu::factor`];
    /// writing to it invalidates a previous factorization.
    pub fn matrix_mut(&mut self) -> &mut [T] {
        self.factored = false;
        &mut self.a
    }

    /// Whether the storage currently holds valid LU factors.
    pub fn is_factored(&self) -> bool {
        self.factored
    }

    /// Factors the stored matrix in place, P A = L U, with partial pivoting.
    pub fn factor(&mut self) -> Result<(), Singular> {
        let n = self.n;
        self.factored = false;
        for k in 0..n {
            // Pivot: the largest entry of column k on or below the diagonal.
            let col_k = k * n;
            let mut p = k;
            let mut best = self.a[col_k + k].pivot_size();
            for i in k + 1..n {
                let s = self.a[col_k + i].pivot_size();
                if s > best {
                    best = s;
                    p = i;
                }
            }
            self.pivots[k] = p;
            if !(best > 0.0 && best.is_finite()) {
                return Err(Singular { column: k });
            }
            if p != k {
                self.a.swap(col_k + k, col_k + p);
            }
            // Multipliers l_ik = -a_ik / a_kk (stored negated, as LINPACK does).
            let pivot = self.a[col_k + k];
            for i in k + 1..n {
                self.a[col_k + i] = -(self.a[col_k + i] / pivot);
            }
            // Eliminate column by column, applying the row interchange first.
            for j in k + 1..n {
                let col_j = j * n;
                let t = self.a[col_j + p];
                if p != k {
                    self.a[col_j + p] = self.a[col_j + k];
                    self.a[col_j + k] = t;
                }
                if t != T::ZERO {
                    for i in k + 1..n {
                        let l = self.a[col_k + i];
                        self.a[col_j + i] = self.a[col_j + i] + t * l;
                    }
                }
            }
        }
        self.factored = true;
        Ok(())
    }

    /// Solves A x = b in place (`b` becomes x). Requires a successful [`DenseLu::factor`];
    /// `b.len()` must be n.
    pub fn solve(&self, b: &mut [T]) {
        debug_assert!(self.factored, "DenseLu::solve before a successful factor");
        debug_assert_eq!(b.len(), self.n);
        let n = self.n;
        // Forward elimination: apply P and L^{-1}.
        for k in 0..n {
            let p = self.pivots[k];
            let t = b[p];
            if p != k {
                b[p] = b[k];
                b[k] = t;
            }
            let l = &self.a[k * n + k + 1..(k + 1) * n];
            for (bi, &li) in b[k + 1..].iter_mut().zip(l) {
                *bi = *bi + t * li;
            }
        }
        // Back substitution with U, column-oriented.
        for k in (0..n).rev() {
            let col_k = k * n;
            b[k] = b[k] / self.a[col_k + k];
            let t = -b[k];
            for (bi, &ui) in b[..k].iter_mut().zip(&self.a[col_k..col_k + k]) {
                *bi = *bi + t * ui;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Column-major product A x.
    fn matvec<T: LuScalar>(n: usize, a: &[T], x: &[T]) -> Vec<T> {
        (0..n)
            .map(|i| (0..n).fold(T::ZERO, |s, j| s + a[i + j * n] * x[j]))
            .collect()
    }

    #[test]
    fn real_solve_needs_pivoting() {
        // a_11 = 0 forces a row interchange.
        let n = 3;
        let a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 3.0, 2.0, -1.0, 0.5];
        let x_true = [1.0, -2.0, 0.5];
        let mut b = matvec(n, &a, &x_true);
        let mut lu = DenseLu::<f64>::new(n);
        lu.matrix_mut().copy_from_slice(&a);
        lu.factor().unwrap();
        lu.solve(&mut b);
        for (x, xt) in b.iter().zip(x_true) {
            assert!((x - xt).abs() < 1e-14, "{x} vs {xt}");
        }
    }

    #[test]
    fn real_solve_random_well_conditioned() {
        // Deterministic pseudo-random, diagonally shifted matrix of size 40.
        let n = 40;
        let mut s: u64 = 12345;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut a: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
        for i in 0..n {
            a[i + i * n] += 4.0;
        }
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut b = matvec(n, &a, &x_true);
        let mut lu = DenseLu::<f64>::new(n);
        lu.matrix_mut().copy_from_slice(&a);
        lu.factor().unwrap();
        lu.solve(&mut b);
        let err = b
            .iter()
            .zip(&x_true)
            .map(|(x, t)| (x - t).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-13, "max error {err}");
    }

    #[test]
    fn complex_solve() {
        let n = 2;
        let c = Complex::new;
        // A = [[1+i, 2], [3, -1+2i]] column-major.
        let a = vec![c(1.0, 1.0), c(3.0, 0.0), c(2.0, 0.0), c(-1.0, 2.0)];
        let x_true = [c(0.5, -1.0), c(2.0, 0.25)];
        let mut b = matvec(n, &a, &x_true);
        let mut lu = DenseLu::<Complex<f64>>::new(n);
        lu.matrix_mut().copy_from_slice(&a);
        lu.factor().unwrap();
        lu.solve(&mut b);
        for (x, xt) in b.iter().zip(x_true) {
            assert!((x - xt).norm() < 1e-14, "{x} vs {xt}");
        }
    }

    #[test]
    fn singular_and_non_finite_are_reported() {
        let mut lu = DenseLu::<f64>::new(2);
        lu.matrix_mut().copy_from_slice(&[1.0, 2.0, 2.0, 4.0]);
        assert_eq!(lu.factor(), Err(Singular { column: 1 }));
        assert!(!lu.is_factored());
        lu.matrix_mut().copy_from_slice(&[f64::NAN, 0.0, 0.0, 1.0]);
        assert_eq!(lu.factor(), Err(Singular { column: 0 }));
        let mut empty = DenseLu::<f64>::new(0);
        assert!(empty.factor().is_ok());
        empty.solve(&mut []);
    }
}
