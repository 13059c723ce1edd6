//! The rigid bodies' masses (Table 1; their inertia models are in MODEL.md Sec. 5) and
//! the paper's initial configuration (Sec. 4.3).

use super::{ACTUATED, CHAINS};
use crate::error::{Result, require_at_most, require_non_negative, require_positive};

/// Largest mass of a body (kg).
pub const MAX_MASS: f64 = 1e4;
use crate::link::LinkProperties;
use serde::Serialize;

/// The paper's initial configuration q_a0 = (30°, 140°, 280°, 0.164 m, 0.163 m, 0.163 m).
pub const Q_A0: [f64; ACTUATED] = [
    30.0 * std::f64::consts::PI / 180.0,
    140.0 * std::f64::consts::PI / 180.0,
    280.0 * std::f64::consts::PI / 180.0,
    0.164,
    0.163,
    0.163,
];

/// Masses of the rigid bodies (kg), per chain except the platform.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Masses {
    /// Carriage of circular actuator i, point mass at A_i (`mass.carriage`).
    pub carriage: f64,
    /// Vertical actuator joint/housing (slider), point mass at C_i (`mass.slider`).
    pub slider: f64,
    /// Column i, point mass at A_i, rigid with the carriage (`mass.column`).
    pub column: f64,
    /// Platform + spindle, solid cylinder (`mass.platform`).
    pub platform: f64,
}

impl Masses {
    /// Table 1.
    pub const TABLE1: Masses = Masses {
        carriage: 0.328,
        slider: 0.545,
        column: 0.976,
        platform: 0.158,
    };

    /// The same masses with another platform mass.
    pub fn with_platform(self, platform: f64) -> Self {
        Masses { platform, ..self }
    }

    /// The platform mass that gives the mass ratio r = (m_pf/3)/m for `link`.
    pub fn with_mass_ratio(self, link: &LinkProperties, mass_ratio: f64) -> Self {
        self.with_platform(mass_ratio * CHAINS as f64 * link.mass())
    }

    /// Checks the masses (platform > 0, the others ≥ 0).
    pub fn validate(&self) -> Result<()> {
        require_non_negative("mass.carriage", self.carriage)?;
        require_non_negative("mass.column", self.column)?;
        require_non_negative("mass.slider", self.slider)?;
        require_positive("mass.platform", self.platform)?;
        let masses = [
            ("mass.carriage", self.carriage),
            ("mass.column", self.column),
            ("mass.slider", self.slider),
            ("mass.platform", self.platform),
        ];
        for (name, m) in masses {
            require_at_most(name, m, MAX_MASS, "a machine-tool body")?;
        }
        Ok(())
    }
}
