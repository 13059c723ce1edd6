//! The tool-point structure: a real state-space model ẋ = A x + B F, y = C x from the
//! force on the tool F ∈ R³ (machine frame x, y, z) to the tool displacement relative
//! to the workpiece y ∈ R³. Any A (non-symmetric, coupled x/y/z) is accepted; a
//! structure from uncoupled modes per direction is built by [`ToolPointStructure::from_modes`].

use super::{Result, StabilityError, require_positive};
use nalgebra::{Complex, DMatrix, Matrix3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One mode of a direction: natural frequency, damping ratio and modal stiffness
/// k = ω_n² m. Its receptance is 1 / (k (1 − r² + 2iζr)), r = ω/ω_n.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModalParameters {
    /// Natural frequency f_n (Hz).
    pub frequency_hz: f64,
    /// Damping ratio ζ (-).
    pub damping_ratio: f64,
    /// Modal stiffness k (N/m).
    pub stiffness_n_per_m: f64,
}

impl ModalParameters {
    /// A mode from f_n (Hz), ζ and k (N/m).
    pub fn new(frequency_hz: f64, damping_ratio: f64, stiffness_n_per_m: f64) -> Self {
        ModalParameters {
            frequency_hz,
            damping_ratio,
            stiffness_n_per_m,
        }
    }

    /// Natural angular frequency ω_n (rad/s).
    pub fn omega(&self) -> f64 {
        2.0 * PI * self.frequency_hz
    }

    /// Modal mass m = k / ω_n² (kg).
    pub fn mass_kg(&self) -> f64 {
        self.stiffness_n_per_m / (self.omega() * self.omega())
    }

    /// The receptance 1 / (k (1 − r² + 2iζr)) at `omega_rad_s` (m/N).
    pub fn receptance(&self, omega_rad_s: f64) -> Complex<f64> {
        let r = omega_rad_s / self.omega();
        Complex::new(1.0, 0.0)
            / (Complex::new(1.0 - r * r, 2.0 * self.damping_ratio * r) * self.stiffness_n_per_m)
    }

    /// Checks f_n > 0, k > 0 and ζ ≥ 0 (all finite); `name` prefixes the field names.
    pub fn validate(&self, name: &str) -> Result<()> {
        require_positive(&format!("{name}.frequency_hz"), self.frequency_hz)?;
        require_positive(&format!("{name}.stiffness_n_per_m"), self.stiffness_n_per_m)?;
        if !(self.damping_ratio.is_finite() && self.damping_ratio >= 0.0) {
            return Err(StabilityError::parameter(
                format!("{name}.damping_ratio"),
                self.damping_ratio,
                "must be finite and >= 0",
            ));
        }
        Ok(())
    }
}

/// The tool-point structure ẋ = A x + B F, y = C x (x ∈ Rⁿ, F and y ∈ R³ in the machine
/// frame x, y, z).
#[derive(Debug, Clone, PartialEq)]
pub struct ToolPointStructure {
    /// State matrix A (n×n).
    pub a: DMatrix<f64>,
    /// Input matrix B (n×3): force on the tool (N) to ẋ.
    pub b: DMatrix<f64>,
    /// Output matrix C (3×n): x to the tool displacement relative to the workpiece (m).
    pub c: DMatrix<f64>,
}

impl ToolPointStructure {
    /// A structure from A, B, C, validated (see [`ToolPointStructure::validate`]).
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>, c: DMatrix<f64>) -> Result<Self> {
        let s = ToolPointStructure { a, b, c };
        s.validate()?;
        Ok(s)
    }

    /// Uncoupled modes along the machine x, y and z axes (lists may be empty, not all of
    /// them). Each mode has the states (q, q̇/ω_n): ẋ₁ = ω_n x₂,
    /// ẋ₂ = −ω_n x₁ − 2ζω_n x₂ + (ω_n/k) F, so that C (iω − A)⁻¹ B is the sum of the
    /// modal receptances of each direction.
    pub fn from_modes(
        x: &[ModalParameters],
        y: &[ModalParameters],
        z: &[ModalParameters],
    ) -> Result<Self> {
        let dirs = [("modes_x", x), ("modes_y", y), ("modes_z", z)];
        let count: usize = dirs.iter().map(|(_, m)| m.len()).sum();
        if count == 0 {
            return Err(StabilityError::parameter(
                "modes",
                "(none)",
                "the structure needs at least one mode (x, y or z)",
            ));
        }
        for (name, modes) in dirs {
            for (i, m) in modes.iter().enumerate() {
                m.validate(&format!("{name}[{i}]"))?;
            }
        }
        let n = 2 * count;
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, 3);
        let mut c = DMatrix::zeros(3, n);
        let mut s = 0;
        for (d, (_, modes)) in dirs.iter().enumerate() {
            for m in modes.iter() {
                let w = m.omega();
                a[(s, s + 1)] = w;
                a[(s + 1, s)] = -w;
                a[(s + 1, s + 1)] = -2.0 * m.damping_ratio * w;
                b[(s + 1, d)] = w / m.stiffness_n_per_m;
                c[(d, s)] = 1.0;
                s += 2;
            }
        }
        ToolPointStructure::new(a, b, c)
    }

    /// Number of states n.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// Checks the dimensions (A n×n with n ≥ 1, B n×3, C 3×n) and that every entry is
    /// finite; the error names the matrix and the entry.
    pub fn validate(&self) -> Result<()> {
        let n = self.a.nrows();
        if n == 0 || self.a.ncols() != n {
            return Err(StabilityError::parameter(
                "structure.a",
                format!("{}×{}", self.a.nrows(), self.a.ncols()),
                "must be square with at least one state",
            ));
        }
        if self.b.nrows() != n || self.b.ncols() != 3 {
            return Err(StabilityError::parameter(
                "structure.b",
                format!("{}×{}", self.b.nrows(), self.b.ncols()),
                format!("must be {n}×3 (states × force x, y, z)"),
            ));
        }
        if self.c.nrows() != 3 || self.c.ncols() != n {
            return Err(StabilityError::parameter(
                "structure.c",
                format!("{}×{}", self.c.nrows(), self.c.ncols()),
                format!("must be 3×{n} (displacement x, y, z × states)"),
            ));
        }
        for (name, m) in [("a", &self.a), ("b", &self.b), ("c", &self.c)] {
            for j in 0..m.ncols() {
                for i in 0..m.nrows() {
                    if !m[(i, j)].is_finite() {
                        return Err(StabilityError::parameter(
                            format!("structure.{name}[{i},{j}]"),
                            m[(i, j)],
                            "must be finite",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The receptance matrix C (iω − A)⁻¹ B (m/N) at `omega_rad_s`; entry (i, j) is the
    /// displacement along i per unit force along j. Non-finite at an undamped pole.
    pub fn receptance(&self, omega_rad_s: f64) -> Matrix3<Complex<f64>> {
        let n = self.states();
        let m = DMatrix::from_fn(n, n, |i, j| {
            let d = if i == j { omega_rad_s } else { 0.0 };
            Complex::new(-self.a[(i, j)], d)
        });
        let rhs = self.b.map(|v| Complex::new(v, 0.0));
        let x = m
            .lu()
            .solve(&rhs)
            .unwrap_or_else(|| DMatrix::from_element(n, 3, Complex::new(f64::NAN, f64::NAN)));
        let c = self.c.map(|v| Complex::new(v, 0.0));
        let g = c * x;
        Matrix3::from_fn(|i, j| g[(i, j)])
    }

    /// The poles of the structure (eigenvalues of A).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        self.a.complex_eigenvalues().iter().copied().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn modes() -> (
        Vec<ModalParameters>,
        Vec<ModalParameters>,
        Vec<ModalParameters>,
    ) {
        (
            vec![
                ModalParameters::new(922.0, 0.011, 1.34e6),
                ModalParameters::new(2400.0, 0.03, 8.0e6),
            ],
            vec![ModalParameters::new(1100.0, 0.02, 2.0e6)],
            vec![ModalParameters::new(3000.0, 0.05, 3.0e7)],
        )
    }

    /// C (iω − A)⁻¹ B equals the sum of the modal receptances 1/(k(1 − r² + 2iζr)) of
    /// each direction, with no cross terms.
    #[test]
    fn state_space_receptance_is_the_sum_of_modal_receptances() {
        let (x, y, z) = modes();
        let s = ToolPointStructure::from_modes(&x, &y, &z).unwrap();
        assert_eq!(s.states(), 8);
        for f in [10.0, 500.0, 922.0, 1100.0, 1800.0, 2400.0, 3000.0, 9000.0] {
            let w = 2.0 * PI * f;
            let g = s.receptance(w);
            let sum = |ms: &[ModalParameters]| {
                ms.iter()
                    .map(|m| {
                        let r = w / (2.0 * PI * m.frequency_hz);
                        1.0 / (Complex::new(1.0 - r * r, 2.0 * m.damping_ratio * r)
                            * m.stiffness_n_per_m)
                    })
                    .sum::<Complex<f64>>()
            };
            let expect = [sum(&x), sum(&y), sum(&z)];
            for i in 0..3 {
                for j in 0..3 {
                    let e = if i == j {
                        expect[i]
                    } else {
                        Complex::new(0.0, 0.0)
                    };
                    let scale = expect[i].norm();
                    assert!(
                        (g[(i, j)] - e).norm() <= 1e-12 * scale,
                        "f = {f}: G[{i},{j}] = {} vs {e}",
                        g[(i, j)]
                    );
                }
            }
        }
        // The static compliance is Σ 1/k.
        let g0 = s.receptance(0.0);
        assert!((g0[(0, 0)].re - (1.0 / 1.34e6 + 1.0 / 8.0e6)).abs() < 1e-18);
    }

    /// A rotated (coupled, non-diagonal) structure: the receptance transforms as
    /// R G Rᵀ, checked against the modal sum in the rotated frame.
    #[test]
    fn coupled_structure_receptance() {
        let (x, y, _) = modes();
        let s = ToolPointStructure::from_modes(&x, &y, &[]).unwrap();
        let th: f64 = 0.4;
        let r = DMatrix::from_row_slice(
            3,
            3,
            &[
                th.cos(),
                -th.sin(),
                0.0,
                th.sin(),
                th.cos(),
                0.0,
                0.0,
                0.0,
                1.0,
            ],
        );
        let rot = ToolPointStructure::new(s.a.clone(), &s.b * r.transpose(), &r * &s.c).unwrap();
        let w = 2.0 * PI * 1000.0;
        let g = s.receptance(w);
        let gr = rot.receptance(w);
        let rc = r.map(|v| Complex::new(v, 0.0));
        let gm = DMatrix::from_fn(3, 3, |i, j| g[(i, j)]);
        let expect = &rc * gm * rc.transpose();
        for i in 0..3 {
            for j in 0..3 {
                assert!((gr[(i, j)] - expect[(i, j)]).norm() < 1e-12 * expect.norm());
            }
        }
        assert!(gr[(0, 1)].norm() > 1e-3 * gr[(0, 0)].norm());
    }

    #[test]
    fn bad_structures_are_named() {
        let good = ModalParameters::new(900.0, 0.01, 1e6);
        let e = ToolPointStructure::from_modes(&[], &[], &[]).unwrap_err();
        assert!(e.to_string().contains("modes"), "{e}");
        let e = ToolPointStructure::from_modes(
            &[good],
            &[ModalParameters::new(900.0, 0.01, -1e6)],
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("modes_y[0].stiffness_n_per_m"), "{e}");
        let e =
            ToolPointStructure::from_modes(&[ModalParameters::new(900.0, -0.01, 1e6)], &[], &[])
                .unwrap_err()
                .to_string();
        assert!(e.contains("modes_x[0].damping_ratio"), "{e}");
        let e = ToolPointStructure::from_modes(&[], &[], &[ModalParameters::new(0.0, 0.01, 1e6)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("modes_z[0].frequency_hz"), "{e}");
        let e = ToolPointStructure::new(
            DMatrix::zeros(2, 2),
            DMatrix::zeros(2, 2),
            DMatrix::zeros(3, 2),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("structure.b"), "{e}");
        let mut a = DMatrix::zeros(2, 2);
        a[(1, 0)] = f64::NAN;
        let e = ToolPointStructure::new(a, DMatrix::zeros(2, 3), DMatrix::zeros(3, 2))
            .unwrap_err()
            .to_string();
        assert!(e.contains("structure.a[1,0]"), "{e}");
    }
}
