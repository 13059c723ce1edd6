//! The two linear systems of Radau IIA's transformed simplified Newton iteration
//! (Hairer & Wanner, *Solving ODEs II*, Sec. IV.8, eq. 8.19):
//!
//! ```text
//!     (λ I − J) x = b,   λ = γ/h (real) and λ = (α + iβ)/h (complex),
//! ```
//!
//! factored once per (J, h) and solved for every iteration and the error estimate.
//!
//! **Second-order systems.** When y = (x, v) with x' = v exactly (n = 2m), J has the
//! structure [[0, I], [A_x, A_v]] and each system reduces to one of size m, as in
//! RADAU5's `M1 > 0` branch (Hairer & Wanner, IV.8, "Implicit differential equations";
//! routines `DECOMR`/`SLVRAR`): with b = (b₁, b₂), the first block row gives
//! x₁ = (b₁ + x₂)/λ, and substituting it into the second,
//!
//! ```text
//!     (λ I − A_v − A_x/λ) x₂ = b₂ + A_x b₁/λ,   x₁ = (b₁ + x₂)/λ.
//! ```
//!
//! The factorization then costs (m/n)³ = 1/8 of the full one and a solve about half.

use super::dense_lu::{DenseLu, LuScalar, Singular};
use nalgebra::Complex;
use std::ops::Mul;

/// The factored matrices λ I − J for the real and the complex eigenvalue, in full (n) or
/// reduced (n/2) form. Allocation-free after construction.
#[derive(Debug, Clone)]
pub struct IterationMatrices {
    n: usize,
    /// Full-size factors (first-order systems).
    full: Pair,
    /// Reduced factors (second-order systems; dimension n/2, none if n is odd).
    reduced: Option<Pair>,
    /// Which of the two holds the current factors.
    form: Form,
    /// λ of the real and of the complex system for the current factors.
    lam_real: f64,
    lam_cplx: Complex<f64>,
}

/// Which factors are current.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    /// J is a general n×n matrix.
    Full,
    /// y = (x, v), x' = v: J = [[0, I], [A_x, A_v]] (only A_x, A_v are read).
    SecondOrder,
}

#[derive(Debug, Clone)]
struct Pair {
    real: DenseLu<f64>,
    cplx: DenseLu<Complex<f64>>,
}

impl Pair {
    fn new(n: usize) -> Self {
        Pair {
            real: DenseLu::new(n),
            cplx: DenseLu::new(n),
        }
    }
}

impl IterationMatrices {
    /// Workspace for dimension n (the reduced form only if n is even).
    pub fn new(n: usize) -> Self {
        IterationMatrices {
            n,
            full: Pair::new(n),
            reduced: n.is_multiple_of(2).then(|| Pair::new(n / 2)),
            form: Form::Full,
            lam_real: 0.0,
            lam_cplx: Complex::new(0.0, 0.0),
        }
    }

    /// Whether `form` is available for this dimension.
    pub fn supports(&self, form: Form) -> bool {
        form == Form::Full || self.reduced.is_some()
    }

    /// Factors λ I − J for λ = `lam_real` and `lam_cplx` (J column-major n×n) in `form`.
    pub fn factor(
        &mut self,
        jac: &[f64],
        lam_real: f64,
        lam_cplx: Complex<f64>,
        form: Form,
    ) -> Result<(), Singular> {
        let n = self.n;
        self.form = form;
        self.lam_real = lam_real;
        self.lam_cplx = lam_cplx;
        match form {
            Form::Full => {
                fill_full(self.full.real.matrix_mut(), jac, n, lam_real);
                fill_full(self.full.cplx.matrix_mut(), jac, n, lam_cplx);
                self.full.real.factor()?;
                self.full.cplx.factor()
            }
            Form::SecondOrder => {
                let pair = self.reduced.as_mut().expect("reduced form for an even n");
                fill_reduced(pair.real.matrix_mut(), jac, n, lam_real);
                fill_reduced(pair.cplx.matrix_mut(), jac, n, lam_cplx);
                pair.real.factor()?;
                pair.cplx.factor()
            }
        }
    }

    /// Solves (λ_real I − J) x = b in place (b of length n).
    pub fn solve_real(&self, jac: &[f64], b: &mut [f64]) {
        match (self.form, &self.reduced) {
            (Form::SecondOrder, Some(pair)) => {
                solve_reduced(&pair.real, jac, self.n, self.lam_real, b)
            }
            _ => self.full.real.solve(b),
        }
    }

    /// Solves (λ_cplx I − J) x = b in place (b of length n).
    pub fn solve_cplx(&self, jac: &[f64], b: &mut [Complex<f64>]) {
        match (self.form, &self.reduced) {
            (Form::SecondOrder, Some(pair)) => {
                solve_reduced(&pair.cplx, jac, self.n, self.lam_cplx, b)
            }
            _ => self.full.cplx.solve(b),
        }
    }
}

/// λ I − J, n×n.
fn fill_full<T: LuScalar + From<f64>>(e: &mut [T], jac: &[f64], n: usize, lam: T) {
    for (e, j) in e.iter_mut().zip(jac) {
        *e = -T::from(*j);
    }
    for i in 0..n {
        e[i + i * n] = e[i + i * n] + lam;
    }
}

/// λ I − A_v − A_x/λ, m×m with m = n/2: A_x = J[m.., ..m], A_v = J[m.., m..].
fn fill_reduced<T: LuScalar + From<f64>>(e: &mut [T], jac: &[f64], n: usize, lam: T) {
    let m = n / 2;
    let inv = T::from(1.0) / lam;
    for j in 0..m {
        let (ax, av) = (
            &jac[n * j + m..n * j + n],
            &jac[n * (m + j) + m..n * (m + j) + n],
        );
        for (i, e) in e[m * j..m * j + m].iter_mut().enumerate() {
            *e = -(T::from(av[i]) + T::from(ax[i]) * inv);
        }
        e[j + j * m] = e[j + j * m] + lam;
    }
}

/// The reduced solve of the module documentation: b₂ += A_x b₁/λ, solve for x₂,
/// x₁ = (b₁ + x₂)/λ.
fn solve_reduced<T>(lu: &DenseLu<T>, jac: &[f64], n: usize, lam: T, b: &mut [T])
where
    T: LuScalar + From<f64> + Mul<f64, Output = T>,
{
    let m = n / 2;
    let inv = T::from(1.0) / lam;
    let (b1, b2) = b.split_at_mut(m);
    for (j, b1j) in b1.iter().enumerate() {
        let s = *b1j * inv;
        for (b2i, a) in b2.iter_mut().zip(&jac[n * j + m..n * j + n]) {
            *b2i = *b2i + s * *a;
        }
    }
    lu.solve(b2);
    for (b1i, b2i) in b1.iter_mut().zip(b2.iter()) {
        *b1i = (*b1i + *b2i) * inv;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A second-order Jacobian [[0, I], [A_x, A_v]] with made-up blocks, n = 2m.
    fn second_order_jacobian(m: usize) -> Vec<f64> {
        let n = 2 * m;
        let mut j = vec![0.0; n * n];
        for i in 0..m {
            j[i + n * (m + i)] = 1.0;
            for k in 0..m {
                j[m + i + n * k] =
                    -((i + 2 * k) as f64).sin() * 3e4 - if i == k { 1e6 } else { 0.0 };
                j[m + i + n * (m + k)] = ((3 * i + k) as f64).cos() * 40.0;
            }
        }
        j
    }

    #[test]
    fn reduced_solves_equal_the_full_ones() {
        let m = 5;
        let n = 2 * m;
        let jac = second_order_jacobian(m);
        let (lr, lc) = (3.6e5, Complex::new(2.7e5, 3.1e5));
        let mut full = IterationMatrices::new(n);
        let mut red = IterationMatrices::new(n);
        full.factor(&jac, lr, lc, Form::Full).unwrap();
        red.factor(&jac, lr, lc, Form::SecondOrder).unwrap();
        let b: Vec<f64> = (0..n).map(|k| (k as f64 * 0.7).sin() + 0.1).collect();
        let (mut x_full, mut x_red) = (b.clone(), b.clone());
        full.solve_real(&jac, &mut x_full);
        red.solve_real(&jac, &mut x_red);
        let cplx = |v: &[f64]| v.iter().map(|x| Complex::new(*x, 0.0)).collect::<Vec<_>>();
        assert!(rel_diff(&cplx(&x_full), &cplx(&x_red)) < 1e-12);
        // The residual of the reduced solution in the full system, independently.
        let b_max = b.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        for i in 0..n {
            let jx: f64 = (0..n).map(|k| jac[i + n * k] * x_red[k]).sum();
            let r = lr * x_red[i] - jx - b[i];
            assert!(r.abs() < 1e-9 * b_max, "row {i}: {r}");
        }
        let bc: Vec<Complex<f64>> = b
            .iter()
            .enumerate()
            .map(|(k, v)| Complex::new(*v, (k as f64).cos()))
            .collect();
        let (mut c_full, mut c_red) = (bc.clone(), bc.clone());
        full.solve_cplx(&jac, &mut c_full);
        red.solve_cplx(&jac, &mut c_red);
        assert!(rel_diff(&c_full, &c_red) < 1e-12);
    }

    /// max |a_i − b_i| / max |a_i|.
    fn rel_diff(a: &[Complex<f64>], b: &[Complex<f64>]) -> f64 {
        let scale = a.iter().fold(0.0_f64, |m, v| m.max(v.norm()));
        let diff = a
            .iter()
            .zip(b)
            .fold(0.0_f64, |m, (x, y)| m.max((x - y).norm()));
        diff / scale
    }

    #[test]
    fn odd_dimensions_have_no_reduced_form() {
        assert!(!IterationMatrices::new(3).supports(Form::SecondOrder));
        assert!(IterationMatrices::new(4).supports(Form::SecondOrder));
    }
}
