//! Tube cross-section and material of a flexible link (MODEL.md Sec. 2, Table 1).

use crate::error::{Error, Result, require_at_most, require_positive, short};

/// Largest length of the machine's parameters (m): beyond any machine tool, far below
/// where its inertias overflow (`platform.thickness = 9.2e18` once gave NaN outputs).
pub const MAX_LENGTH: f64 = 10.0;
/// Why [`MAX_LENGTH`] bounds a length.
pub const MACHINE_SIZE: &str = "a machine-tool dimension";
/// Largest Young's modulus (Pa).
pub const MAX_MODULUS: f64 = 1e13;
/// Largest density (kg/m³).
pub const MAX_DENSITY: f64 = 1e5;
use serde::Serialize;

/// Geometry and material of one flexible link: a circular tube of length `length`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkProperties {
    /// Outer diameter D_o (m).
    pub d_outer: f64,
    /// Inner diameter D_i (m); 0 for a solid rod.
    pub d_inner: f64,
    /// Length L (m).
    pub length: f64,
    /// Young's modulus E (Pa).
    pub youngs_modulus: f64,
    /// Density ρ (kg/m³).
    pub density: f64,
}

impl LinkProperties {
    /// Table 1 of the paper: 16/12 mm steel tube, 230 mm long, E = 205 GPa.
    pub const TABLE1: LinkProperties = LinkProperties {
        d_outer: 0.016,
        d_inner: 0.012,
        length: 0.230,
        youngs_modulus: 205e9,
        density: 7850.0,
    };

    /// Checks every property; the error names the offending one.
    pub fn validate(&self) -> Result<()> {
        require_positive("link.D_outer", self.d_outer)?;
        if !(self.d_inner.is_finite() && self.d_inner >= 0.0) {
            return Err(Error::parameter(
                "link.D_inner",
                self.d_inner,
                "must be finite and >= 0",
            ));
        }
        if self.d_inner >= self.d_outer {
            return Err(Error::parameter(
                "link.D_inner",
                self.d_inner,
                format!(
                    "must be smaller than link.D_outer = {}",
                    short(self.d_outer)
                ),
            ));
        }
        require_at_most("link.D_outer", self.d_outer, MAX_LENGTH, MACHINE_SIZE)?;
        require_positive("link.L", self.length)?;
        require_at_most("link.L", self.length, MAX_LENGTH, MACHINE_SIZE)?;
        require_positive("link.E", self.youngs_modulus)?;
        require_at_most(
            "link.E",
            self.youngs_modulus,
            MAX_MODULUS,
            "ten times diamond's; the link modes would overflow",
        )?;
        require_positive("link.rho", self.density)?;
        require_at_most(
            "link.rho",
            self.density,
            MAX_DENSITY,
            "four times osmium's; the link inertia would overflow",
        )?;
        Ok(())
    }

    /// Cross-section area A = π(D_o² − D_i²)/4.
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * (self.d_outer.powi(2) - self.d_inner.powi(2)) / 4.0
    }

    /// Second moment of area I = π(D_o⁴ − D_i⁴)/64 (the same about both bending axes).
    pub fn second_moment(&self) -> f64 {
        std::f64::consts::PI * (self.d_outer.powi(4) - self.d_inner.powi(4)) / 64.0
    }

    /// Polar moment of area J_p = 2I (for torsion in the finite-element model).
    pub fn polar_moment(&self) -> f64 {
        2.0 * self.second_moment()
    }

    /// Bending stiffness EI (N·m²).
    pub fn bending_stiffness(&self) -> f64 {
        self.youngs_modulus * self.second_moment()
    }

    /// Mass per unit length ρA (kg/m).
    pub fn mass_per_length(&self) -> f64 {
        self.density * self.area()
    }

    /// Link mass m = ρAL (kg).
    pub fn mass(&self) -> f64 {
        self.mass_per_length() * self.length
    }

    /// Natural frequency ω (rad/s) for the eigenvalue λ = βL: ω = β² √(EI L / m) (eq. 23).
    pub fn omega_from_lambda(&self, lambda: f64) -> f64 {
        let beta = lambda / self.length;
        beta * beta * (self.bending_stiffness() / self.mass_per_length()).sqrt()
    }

    /// Natural frequency in Hz for the eigenvalue λ.
    pub fn hz_from_lambda(&self, lambda: f64) -> f64 {
        self.omega_from_lambda(lambda) / (2.0 * std::f64::consts::PI)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_section_values() {
        let p = LinkProperties::TABLE1;
        p.validate().unwrap();
        assert!((p.area() - 8.796459430051421e-5).abs() < 1e-18);
        assert!((p.second_moment() - 2.199114857512855e-9).abs() < 1e-21);
        assert!((p.mass() - 0.158820075).abs() < 1e-9);
    }

    #[test]
    fn invalid_properties_are_named() {
        let mut p = LinkProperties::TABLE1;
        p.d_inner = 0.02;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("link.D_inner") && e.contains("0.02"), "{e}");
        let mut p = LinkProperties::TABLE1;
        p.youngs_modulus = -1.0;
        assert!(p.validate().unwrap_err().to_string().contains("link.E"));
        let mut p = LinkProperties::TABLE1;
        p.length = f64::NAN;
        assert!(p.validate().unwrap_err().to_string().contains("link.L"));
        let mut p = LinkProperties::TABLE1;
        p.density = 0.0;
        assert!(p.validate().unwrap_err().to_string().contains("link.rho"));
        let mut p = LinkProperties::TABLE1;
        p.d_outer = 0.0;
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("link.D_outer")
        );
    }
}
