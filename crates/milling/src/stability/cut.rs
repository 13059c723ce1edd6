//! The cutter and the cut of a stability analysis: teeth (uniform pitch), diameter,
//! helix, radial immersion, up or down milling, feed direction and the cutting
//! coefficients (MILLING.md Secs. 1 and 3; the edge coefficients do not affect
//! stability).

use super::{Result, StabilityError, require_positive};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Up- or down-milling (MILLING.md Sec. 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MillingMode {
    /// Up-milling: φ_st = 0, φ_ex = arccos(1 − 2 a_e/D).
    Up,
    /// Down-milling: φ_st = arccos(2 a_e/D − 1), φ_ex = π.
    Down,
}

/// The cut. Angles in degrees, lengths in m, coefficients in N/m².
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cut {
    /// Number of teeth N (uniform pitch 2π/N).
    pub teeth: usize,
    /// Cutter diameter D (m); enters through the helix lag 2 tan β / D only.
    pub diameter_m: f64,
    /// Helix angle β (degrees, 0 = straight flutes).
    pub helix_deg: f64,
    /// Radial immersion a_e/D ∈ (0, 1].
    pub radial_immersion: f64,
    /// Up- or down-milling.
    pub mode: MillingMode,
    /// Feed direction ψ (degrees): x_F at ψ from the machine x axis in the xy plane.
    pub feed_angle_deg: f64,
    /// Tangential cutting coefficient K_tc (N/m²).
    pub k_tc: f64,
    /// Radial cutting coefficient K_rc (N/m²).
    pub k_rc: f64,
    /// Axial cutting coefficient K_ac (N/m²).
    pub k_ac: f64,
}

/// MILLING.md Sec. 3 default coefficients (Al7075-T6, Zhang et al. 2021), N/m².
pub const AL7075_K_TC: f64 = 767.01e6;
/// See [`AL7075_K_TC`].
pub const AL7075_K_RC: f64 = 168.8e6;
/// See [`AL7075_K_TC`].
pub const AL7075_K_AC: f64 = 222.0e6;

impl Default for Cut {
    /// MILLING.md's default cutter and cut (N = 2, D = 2 mm, slotting, feed along x,
    /// Al7075 coefficients) with straight flutes (β = 0, as in the published stability
    /// charts), down-milling.
    fn default() -> Self {
        Cut {
            teeth: 2,
            diameter_m: 2e-3,
            helix_deg: 0.0,
            radial_immersion: 1.0,
            mode: MillingMode::Down,
            feed_angle_deg: 0.0,
            k_tc: AL7075_K_TC,
            k_rc: AL7075_K_RC,
            k_ac: AL7075_K_AC,
        }
    }
}

impl Cut {
    /// Checks N ≥ 1, D > 0, |β| < 90°, a_e/D ∈ (0, 1], ψ finite, K_tc > 0 and K_rc,
    /// K_ac finite; the error names the field.
    pub fn validate(&self) -> Result<()> {
        if self.teeth < 1 {
            return Err(StabilityError::parameter(
                "teeth",
                self.teeth,
                "must be >= 1",
            ));
        }
        require_positive("diameter_m", self.diameter_m)?;
        if !(self.helix_deg.is_finite() && self.helix_deg.abs() < 90.0) {
            return Err(StabilityError::parameter(
                "helix_deg",
                self.helix_deg,
                "must be finite and in (-90, 90)",
            ));
        }
        let ae = self.radial_immersion;
        if !(ae.is_finite() && ae > 0.0 && ae <= 1.0) {
            return Err(StabilityError::parameter(
                "radial_immersion",
                ae,
                "a_e/D must be in (0, 1]",
            ));
        }
        if !self.feed_angle_deg.is_finite() {
            return Err(StabilityError::parameter(
                "feed_angle_deg",
                self.feed_angle_deg,
                "must be finite",
            ));
        }
        require_positive("k_tc", self.k_tc)?;
        for (name, v) in [("k_rc", self.k_rc), ("k_ac", self.k_ac)] {
            if !v.is_finite() {
                return Err(StabilityError::parameter(name, v, "must be finite"));
            }
        }
        Ok(())
    }

    /// Entry and exit angles (φ_st, φ_ex) in rad (MILLING.md Sec. 1).
    pub fn entry_exit_rad(&self) -> (f64, f64) {
        let ae = self.radial_immersion.clamp(0.0, 1.0);
        match self.mode {
            MillingMode::Up => (0.0, (1.0 - 2.0 * ae).clamp(-1.0, 1.0).acos()),
            MillingMode::Down => ((2.0 * ae - 1.0).clamp(-1.0, 1.0).acos(), PI),
        }
    }

    /// Tooth period τ = 60 / (N n) (s) at `rpm`.
    pub fn tooth_period_s(&self, rpm: f64) -> f64 {
        60.0 / (self.teeth as f64 * rpm)
    }

    /// Angular lag of the flute per unit height, 2 tan β / D (rad/m).
    pub fn helix_lag_per_m(&self) -> f64 {
        2.0 * self.helix_deg.to_radians().tan() / self.diameter_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn engagement_angles() {
        let mut c = Cut {
            radial_immersion: 0.5,
            ..Cut::default()
        };
        let (s, e) = c.entry_exit_rad();
        assert!((s - PI / 2.0).abs() < 1e-15 && e == PI);
        c.mode = MillingMode::Up;
        let (s, e) = c.entry_exit_rad();
        assert!(s == 0.0 && (e - PI / 2.0).abs() < 1e-15);
        c.radial_immersion = 1.0;
        assert_eq!(c.entry_exit_rad(), (0.0, PI));
        assert!((c.tooth_period_s(30_000.0) - 1e-3).abs() < 1e-18);
    }

    #[test]
    fn bad_cuts_are_named() {
        let cases: [(Cut, &str); 6] = [
            (
                Cut {
                    teeth: 0,
                    ..Cut::default()
                },
                "teeth",
            ),
            (
                Cut {
                    radial_immersion: 0.0,
                    ..Cut::default()
                },
                "radial_immersion",
            ),
            (
                Cut {
                    radial_immersion: 1.5,
                    ..Cut::default()
                },
                "radial_immersion",
            ),
            (
                Cut {
                    diameter_m: -1.0,
                    ..Cut::default()
                },
                "diameter_m",
            ),
            (
                Cut {
                    helix_deg: 90.0,
                    ..Cut::default()
                },
                "helix_deg",
            ),
            (
                Cut {
                    k_tc: 0.0,
                    ..Cut::default()
                },
                "k_tc",
            ),
        ];
        for (c, needle) in cases {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
        Cut::default().validate().unwrap();
    }
}
