//! Single-link Rayleigh–Ritz modal analysis (MODEL.md Sec. 4): the frequencies
//! "obtained from a shape function" set, for one link carrying the tip mass M and tip
//! rotary inertia J:
//!
//!   K_mn = EI ∫ φ_m'' φ_n'' dx,
//!   M_mn = ρA ∫ φ_m φ_n dx + M φ_m(L) φ_n(L) + J φ_m'(L) φ_n'(L),   K c = ω² M c.

use super::integrals::ShapeIntegrals;
use super::section::LinkProperties;
use super::shape::{ShapeFunction, TipRatios};
use super::shape_set::ShapeSet;
use crate::error::{Error, Result, require_non_negative};
use crate::numerics::eigen::generalized_symmetric;
use nalgebra::DMatrix;
use serde::Serialize;

/// Dimensional tip load of one link: M = (M_pf + M_sp)/n and J.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TipLoad {
    /// Tip mass M (kg).
    pub mass: f64,
    /// Tip rotary inertia J (kg·m²) about the bending axis.
    pub inertia: f64,
}

impl TipLoad {
    /// Tip load from the mass ratio r = M/m and the inertia ratio j = J/(mL²).
    pub fn from_ratios(link: &LinkProperties, ratios: TipRatios) -> Self {
        TipLoad {
            mass: ratios.mass_ratio * link.mass(),
            inertia: ratios.inertia_ratio * link.mass() * link.length.powi(2),
        }
    }

    /// μ = M/m and j = J/(mL²).
    pub fn ratios(&self, link: &LinkProperties) -> TipRatios {
        TipRatios {
            mass_ratio: self.mass / link.mass(),
            inertia_ratio: self.inertia / (link.mass() * link.length.powi(2)),
        }
    }

    /// Checks M, J ≥ 0 and finite.
    pub fn validate(&self) -> Result<()> {
        require_non_negative("tip mass M", self.mass)?;
        require_non_negative("tip inertia J", self.inertia)?;
        Ok(())
    }
}

/// Stiffness and mass matrices of the single-link Rayleigh–Ritz problem.
#[derive(Debug, Clone)]
pub struct SingleLinkMatrices {
    /// K_mn = EI ∫ φ_m''φ_n''.
    pub stiffness: DMatrix<f64>,
    /// M_mn = ρA ∫ φ_mφ_n + M φ_m(L)φ_n(L) + J φ_m'(L)φ_n'(L).
    pub mass: DMatrix<f64>,
}

impl SingleLinkMatrices {
    /// The matrices for given shape integrals.
    pub fn from_integrals(link: &LinkProperties, ints: &ShapeIntegrals, tip: TipLoad) -> Self {
        let stiffness = &ints.curvature * link.bending_stiffness();
        let mass = &ints.mass * link.mass_per_length()
            + &ints.tip_value * ints.tip_value.transpose() * tip.mass
            + &ints.tip_slope * ints.tip_slope.transpose() * tip.inertia;
        SingleLinkMatrices { stiffness, mass }
    }

    /// Natural frequencies ω (rad/s), ascending.
    pub fn omegas(&self) -> Result<Vec<f64>> {
        let e = generalized_symmetric(&self.stiffness, &self.mass)?;
        Ok(e.values.iter().map(|l| l.max(0.0).sqrt()).collect())
    }
}

/// Builds the shapes of `set` for the tip load (the -mass families use its ratios).
pub fn build_shapes(
    link: &LinkProperties,
    set: &ShapeSet,
    tip: TipLoad,
) -> Result<Vec<ShapeFunction>> {
    link.validate()?;
    tip.validate()?;
    set.build(tip.ratios(link), link.length)
}

/// The single-link natural frequencies (Hz) obtained from a shape set.
pub fn frequencies_hz(link: &LinkProperties, set: &ShapeSet, tip: TipLoad) -> Result<Vec<f64>> {
    let shapes = build_shapes(link, set, tip)?;
    let ints = ShapeIntegrals::new(&shapes, link.length);
    let omegas = SingleLinkMatrices::from_integrals(link, &ints, tip)
        .omegas()
        .map_err(|e| match e {
            Error::Numerical(m) => Error::Numerical(format!("shape set {set}: {m}")),
            other => other,
        })?;
    Ok(omegas
        .into_iter()
        .map(|w| w / (2.0 * std::f64::consts::PI))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::shape::{Direction, Family, eigenvalues};

    fn paper_link() -> LinkProperties {
        LinkProperties {
            youngs_modulus: 200e9,
            ..LinkProperties::TABLE1
        }
    }

    #[test]
    fn paper_fixed_pinned_and_fixed_fixed_frequencies_independent_of_r() {
        let link = paper_link();
        for r in [
            1.0 / 300.0,
            1.0 / 30.0,
            1.0 / 3.0,
            2.0 / 3.0,
            10.0 / 3.0,
            50.0,
        ] {
            let tip = TipLoad::from_ratios(&link, TipRatios::mass_only(r));
            let fp =
                frequencies_hz(&link, &ShapeSet::parse("fixed-pinned:1").unwrap(), tip).unwrap();
            let ff =
                frequencies_hz(&link, &ShapeSet::parse("fixed-fixed:1").unwrap(), tip).unwrap();
            assert!((fp[0] - 1170.3).abs() / 1170.3 < 1e-3, "r={r}: {}", fp[0]);
            assert!((ff[0] - 1698.8).abs() / 1698.8 < 1e-3, "r={r}: {}", ff[0]);
        }
        // Table 1 modulus (205 GPa) gives 1185 Hz and 1720 Hz (MODEL.md Sec. 4).
        let link = LinkProperties::TABLE1;
        let tip = TipLoad::from_ratios(&link, TipRatios::mass_only(1.0 / 3.0));
        let fp = frequencies_hz(&link, &ShapeSet::parse("fixed-pinned:1").unwrap(), tip).unwrap();
        assert!((fp[0] - 1185.0).abs() < 1.0, "{}", fp[0]);
    }

    #[test]
    fn the_mass_family_at_its_own_r_is_exact() {
        let link = paper_link();
        for (dir, r, j) in [
            (Direction::OutOfPlane, 2.0 / 3.0, 0.0),
            (Direction::OutOfPlane, 50.0, 0.2),
            (Direction::InPlane, 1.0 / 3.0, 0.05),
        ] {
            let fam = match dir {
                Direction::InPlane => Family::PinnedMass,
                Direction::OutOfPlane => Family::FixedMass,
            };
            let ratios = TipRatios {
                mass_ratio: r,
                inertia_ratio: j,
            };
            let tip = TipLoad::from_ratios(&link, ratios);
            let f = frequencies_hz(&link, &ShapeSet::of_family(fam, 4).unwrap(), tip).unwrap();
            let lam = eigenvalues(fam, ratios, 4).unwrap();
            for (fk, lk) in f.iter().zip(&lam) {
                let exact = link.hz_from_lambda(*lk);
                assert!((fk - exact).abs() < 1e-9 * exact, "{fam}: {fk} vs {exact}");
            }
        }
    }

    #[test]
    fn rayleigh_quotient_bounds_the_exact_frequency_from_above() {
        let link = paper_link();
        for r in [0.01, 0.3, 3.0, 30.0] {
            let ratios = TipRatios::mass_only(r);
            let tip = TipLoad::from_ratios(&link, ratios);
            let exact = link.hz_from_lambda(eigenvalues(Family::FixedMass, ratios, 1).unwrap()[0]);
            for set in [
                "fixed-free:1",
                "fixed-pinned:1",
                "fixed-fixed:1",
                "fixed-free:1,fixed-free:2",
            ] {
                let f = frequencies_hz(&link, &ShapeSet::parse(set).unwrap(), tip).unwrap();
                assert!(
                    f[0] >= exact * (1.0 - 1e-12),
                    "{set} r={r}: {} < {exact}",
                    f[0]
                );
            }
        }
    }
}
