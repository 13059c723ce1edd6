//! The paper's single-link shape-function study (Sec. 4.2, Figs. 5–6, Table 2):
//! frequencies per family, sweeps over the mass ratio, and the recommended sets.

pub mod cross_check;
pub mod link_modes;
pub mod paper;
pub mod recommend;
pub mod sweep;

use pkm_core::dynamics::MachineParameters;
use pkm_core::error::{Error, Result, require_non_negative};
use pkm_core::link::LinkProperties;
use pkm_core::link::rayleigh_ritz::TipLoad;
use pkm_core::link::shape::{MAX_TIP_RATIO, TipRatios};
use pkm_core::mechanism::Masses;

/// Number of links sharing the platform mass (M = m_platform / n).
pub const LINKS: f64 = MachineParameters::LINKS;

/// Table 1 platform + spindle mass (kg).
pub const TABLE1_PLATFORM_MASS: f64 = Masses::TABLE1.platform;

/// The link and tip of one single-link study case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StudyCase {
    /// Link section and material.
    pub link: LinkProperties,
    /// Mass ratio r = M/m.
    pub mass_ratio: f64,
    /// Tip rotary inertia J (kg·m²).
    pub tip_inertia: f64,
}

impl StudyCase {
    /// Table 1 defaults: E = 205 GPa, platform 0.158 kg (r ≈ 0.33), J = 0.
    pub fn table1() -> Self {
        let link = LinkProperties::TABLE1;
        StudyCase {
            link,
            mass_ratio: mass_ratio_of_platform(&link, TABLE1_PLATFORM_MASS),
            tip_inertia: 0.0,
        }
    }

    /// Checks the link, r and J.
    pub fn validate(&self) -> Result<()> {
        self.link.validate()?;
        require_non_negative("mass ratio", self.mass_ratio)?;
        if self.mass_ratio > MAX_TIP_RATIO {
            return Err(Error::parameter(
                "mass ratio",
                self.mass_ratio,
                format!("must not exceed {MAX_TIP_RATIO:e}"),
            ));
        }
        require_non_negative("tip inertia", self.tip_inertia)?;
        self.tip().ratios(&self.link).validate()
    }

    /// Tip mass M = r m (kg).
    pub fn tip_mass(&self) -> f64 {
        self.mass_ratio * self.link.mass()
    }

    /// The dimensional tip load (M, J).
    pub fn tip(&self) -> TipLoad {
        TipLoad {
            mass: self.tip_mass(),
            inertia: self.tip_inertia,
        }
    }

    /// Nondimensional tip ratios (μ, j).
    pub fn ratios(&self) -> TipRatios {
        self.tip().ratios(&self.link)
    }
}

/// Mass ratio r = (M_pf + M_sp)/(n m) of a platform mass (Sec. 3).
pub fn mass_ratio_of_platform(link: &LinkProperties, platform_mass: f64) -> f64 {
    platform_mass / (LINKS * link.mass())
}
