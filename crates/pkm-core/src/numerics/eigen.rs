//! The generalized symmetric-definite eigenproblem K x = ω² M x.

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// Eigenvalues (ascending) and M-orthonormal eigenvectors (columns) of K x = λ M x,
/// for K symmetric and M symmetric positive definite.
#[derive(Debug, Clone)]
pub struct GeneralizedEigen {
    /// Eigenvalues λ, ascending.
    pub values: DVector<f64>,
    /// Eigenvectors as columns, with xᵀ M x = 1.
    pub vectors: DMatrix<f64>,
}

/// Solves K x = λ M x by Cholesky reduction to a standard symmetric problem.
pub fn generalized_symmetric(k: &DMatrix<f64>, m: &DMatrix<f64>) -> Result<GeneralizedEigen> {
    let n = k.nrows();
    if k.ncols() != n || m.nrows() != n || m.ncols() != n {
        return Err(Error::Numerical(
            "eigenproblem matrices are not square of equal size".into(),
        ));
    }
    if k.iter().chain(m.iter()).any(|v| !v.is_finite()) {
        return Err(Error::Numerical(
            "eigenproblem matrices contain non-finite entries".into(),
        ));
    }
    let ms = (m + m.transpose()) * 0.5;
    let chol = ms.cholesky().ok_or_else(|| {
        Error::Numerical("mass matrix is not positive definite (linearly dependent shapes?)".into())
    })?;
    let l = chol.l();
    // A = L⁻¹ K L⁻ᵀ
    let linv_k = l
        .solve_lower_triangular(&((k + k.transpose()) * 0.5))
        .ok_or_else(|| Error::Numerical("singular Cholesky factor".into()))?;
    let a = l
        .solve_lower_triangular(&linv_k.transpose())
        .ok_or_else(|| Error::Numerical("singular Cholesky factor".into()))?;
    let a = (&a + a.transpose()) * 0.5;
    let eig = a.symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let values = DVector::from_iterator(n, order.iter().map(|&i| eig.eigenvalues[i]));
    let mut y = DMatrix::zeros(n, n);
    for (c, &i) in order.iter().enumerate() {
        y.set_column(c, &eig.eigenvectors.column(i));
    }
    // x = L⁻ᵀ y
    let vectors = l
        .transpose()
        .solve_upper_triangular(&y)
        .ok_or_else(|| Error::Numerical("singular Cholesky factor".into()))?;
    Ok(GeneralizedEigen { values, vectors })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_mass_spring_chain() {
        // m1 = m2 = 1, k1 = k2 = 1: λ = (3 ∓ √5)/2
        let k = DMatrix::from_row_slice(2, 2, &[2.0, -1.0, -1.0, 1.0]);
        let m = DMatrix::identity(2, 2);
        let e = generalized_symmetric(&k, &m).unwrap();
        assert!((e.values[0] - (3.0 - 5f64.sqrt()) / 2.0).abs() < 1e-14);
        assert!((e.values[1] - (3.0 + 5f64.sqrt()) / 2.0).abs() < 1e-14);
    }

    #[test]
    fn vectors_are_mass_orthonormal() {
        let k = DMatrix::from_row_slice(3, 3, &[4.0, -1.0, 0.0, -1.0, 3.0, -1.0, 0.0, -1.0, 2.0]);
        let m = DMatrix::from_row_slice(3, 3, &[2.0, 0.5, 0.0, 0.5, 1.0, 0.1, 0.0, 0.1, 3.0]);
        let e = generalized_symmetric(&k, &m).unwrap();
        let g = e.vectors.transpose() * &m * &e.vectors;
        assert!((g - DMatrix::<f64>::identity(3, 3)).norm() < 1e-13);
        let r = &k * &e.vectors - &m * &e.vectors * DMatrix::from_diagonal(&e.values);
        assert!(r.norm() < 1e-12);
    }

    #[test]
    fn singular_mass_is_an_error() {
        let k = DMatrix::identity(2, 2);
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(generalized_symmetric(&k, &m).is_err());
    }
}
