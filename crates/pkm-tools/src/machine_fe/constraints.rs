//! Linear joint constraints C x = 0 on the assembled free system, and their reduction:
//! a basis N of the null space of C (x = N y), giving K_r = Nᵀ K N and M_r = Nᵀ M N.
//!
//! N comes from the reduced row-echelon form of C with complete pivoting: the pivot
//! DOFs are eliminated (x_pivot = −R x_free) and the remaining physical DOFs are the
//! reduced coordinates y. The basis is exact (no tolerance enters except the rank
//! decision), sparse in structure and keeps the reduced coordinates physical.

use nalgebra::DMatrix;
use pkm_core::error::{Error, Result};

/// One constraint row: Σ coefficient · `x[index]` = 0.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Row {
    /// (DOF index, coefficient).
    pub terms: Vec<(usize, f64)>,
}

impl Row {
    /// A row from its terms (zero coefficients are dropped).
    pub fn new(terms: impl IntoIterator<Item = (usize, f64)>) -> Self {
        Row {
            terms: terms.into_iter().filter(|(_, c)| *c != 0.0).collect(),
        }
    }
}

/// A set of constraint rows on `dofs` unknowns.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Constraints {
    /// Number of unknowns of the free system.
    pub dofs: usize,
    /// The rows.
    pub rows: Vec<Row>,
}

/// Relative pivot size below which a constraint row counts as dependent on the others.
const RANK_TOL: f64 = 1e-10;

impl Constraints {
    /// No constraints on `dofs` unknowns.
    pub fn new(dofs: usize) -> Self {
        Constraints {
            dofs,
            rows: Vec::new(),
        }
    }

    /// Adds a row.
    pub fn push(&mut self, row: Row) {
        self.rows.push(row);
    }

    /// The dense matrix C (rows × dofs).
    pub fn matrix(&self) -> DMatrix<f64> {
        let mut c = DMatrix::zeros(self.rows.len(), self.dofs);
        for (r, row) in self.rows.iter().enumerate() {
            for &(j, v) in &row.terms {
                c[(r, j)] += v;
            }
        }
        c
    }

    /// A basis N (dofs × (dofs − rank C)) of the null space of C, by Gauss–Jordan
    /// elimination with complete pivoting. Dependent rows are allowed (they are
    /// detected by the relative pivot size).
    pub fn null_space(&self) -> Result<DMatrix<f64>> {
        let n = self.dofs;
        let mut a = self.matrix();
        if a.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical(
                "constraint matrix has non-finite entries".into(),
            ));
        }
        let m = a.nrows();
        let scale = a.amax().max(f64::MIN_POSITIVE);
        let mut is_pivot = vec![false; n];
        let mut pivots: Vec<usize> = Vec::new();
        for r in 0..m {
            // Largest remaining entry over rows ≥ r and non-pivot columns.
            let (mut best, mut bi, mut bj) = (0.0, r, 0);
            for i in r..m {
                for j in (0..n).filter(|&j| !is_pivot[j]) {
                    let v = a[(i, j)].abs();
                    if v > best {
                        (best, bi, bj) = (v, i, j);
                    }
                }
            }
            if best <= RANK_TOL * scale {
                break;
            }
            a.swap_rows(r, bi);
            let p = a[(r, bj)];
            a.row_mut(r).scale_mut(1.0 / p);
            let pivot_row = a.row(r).clone_owned();
            for i in (0..m).filter(|&i| i != r) {
                let f = a[(i, bj)];
                if f != 0.0 {
                    for j in 0..n {
                        a[(i, j)] -= f * pivot_row[j];
                    }
                }
            }
            is_pivot[bj] = true;
            pivots.push(bj);
        }
        let free: Vec<usize> = (0..n).filter(|&j| !is_pivot[j]).collect();
        let mut basis = DMatrix::zeros(n, free.len());
        for (c, &f) in free.iter().enumerate() {
            basis[(f, c)] = 1.0;
            for (r, &p) in pivots.iter().enumerate() {
                basis[(p, c)] = -a[(r, f)];
            }
        }
        Ok(basis)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn null_space_is_annihilated_and_has_the_right_dimension() {
        let mut c = Constraints::new(6);
        c.push(Row::new([(0, 1.0), (3, -2.0)]));
        c.push(Row::new([(1, 0.5), (2, 0.25), (5, 1.0)]));
        // Dependent: sum of the first two.
        c.push(Row::new([
            (0, 1.0),
            (3, -2.0),
            (1, 0.5),
            (2, 0.25),
            (5, 1.0),
        ]));
        let n = c.null_space().unwrap();
        assert_eq!(n.ncols(), 4);
        assert!((c.matrix() * &n).amax() < 1e-15);
        // Full column rank.
        let s = n.clone().svd(false, false).singular_values;
        assert!(s.min() > 0.1);
    }

    #[test]
    fn no_constraints_give_the_identity() {
        let n = Constraints::new(3).null_space().unwrap();
        assert_eq!(n, DMatrix::identity(3, 3));
    }
}
