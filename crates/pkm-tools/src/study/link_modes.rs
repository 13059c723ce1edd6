//! `pkm link-modes`: the first P single-link frequencies of every family (Rayleigh–Ritz
//! with the family's first P shapes) and the finite-element reference per base.

use super::StudyCase;
use pkm_core::error::Result;
use pkm_core::link::fe;
use pkm_core::link::rayleigh_ritz::frequencies_hz;
use pkm_core::link::shape::{Direction, Family};
use pkm_core::link::shape_set::{ShapeSet, validate_modes};
use serde::Serialize;
use std::collections::BTreeMap;

/// Frequencies of one study case.
#[derive(Debug, Clone, Serialize)]
pub struct LinkModes {
    /// Young's modulus (Pa).
    #[serde(rename = "E")]
    pub e: f64,
    /// r = M/m.
    pub mass_ratio: f64,
    /// M (kg).
    pub tip_mass: f64,
    /// J (kg·m²).
    pub tip_inertia: f64,
    /// Family name → first P frequencies (Hz).
    pub families: BTreeMap<String, Vec<f64>>,
    /// "fixed" / "pinned" → FE frequencies (Hz) of the link with the tip load.
    pub fe_reference: BTreeMap<String, Vec<f64>>,
}

/// Computes the table for `modes` = P frequencies per family.
pub fn link_modes(case: &StudyCase, modes: usize) -> Result<LinkModes> {
    case.validate()?;
    validate_modes(modes)?;
    let tip = case.tip();
    let mut families = BTreeMap::new();
    for f in Family::ALL {
        let set = ShapeSet::of_family(f, modes)?;
        families.insert(f.name().to_string(), frequencies_hz(&case.link, &set, tip)?);
    }
    let mut fe_reference = BTreeMap::new();
    for (name, dir) in [
        ("fixed", Direction::OutOfPlane),
        ("pinned", Direction::InPlane),
    ] {
        fe_reference.insert(
            name.to_string(),
            fe::frequencies_hz(&case.link, dir.base(), tip, fe::DEFAULT_ELEMENTS, modes)?,
        );
    }
    Ok(LinkModes {
        e: case.link.youngs_modulus,
        mass_ratio: case.mass_ratio,
        tip_mass: case.tip_mass(),
        tip_inertia: case.tip_inertia,
        families,
        fe_reference,
    })
}

impl LinkModes {
    /// A plain-text table, one row per family, in-plane first.
    pub fn table(&self) -> String {
        let p = self.families.values().next().map_or(0, Vec::len);
        let mut s = format!(
            "E = {:.4e} Pa, r = M/m = {:.6}, M = {:.6e} kg, J = {:.3e} kg m^2\n",
            self.e, self.mass_ratio, self.tip_mass, self.tip_inertia
        );
        s += &format!("{:<22}", "shape family");
        for k in 1..=p {
            s += &format!("{:>12}", format!("f{k} [Hz]"));
        }
        s.push('\n');
        let mut row = |name: &str, v: &[f64]| {
            s += &format!("{name:<22}");
            for f in v {
                s += &format!("{f:>12.1}");
            }
            s.push('\n');
        };
        for dir in [Direction::InPlane, Direction::OutOfPlane] {
            for f in Family::of_direction(dir) {
                row(f.name(), &self.families[f.name()]);
            }
            let (key, label) = match dir {
                Direction::InPlane => ("pinned", "FE reference (pinned)"),
                Direction::OutOfPlane => ("fixed", "FE reference (fixed)"),
            };
            row(label, &self.fe_reference[key]);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_and_json_have_every_family() {
        let m = link_modes(&StudyCase::table1(), 3).unwrap();
        assert_eq!(m.families.len(), 8);
        assert!(m.families.values().all(|v| v.len() == 3));
        // The mass family is exact: it matches the FE reference at its own r.
        for (fam, base) in [("fixed-mass", "fixed"), ("pinned-mass", "pinned")] {
            for (a, b) in m.families[fam].iter().zip(&m.fe_reference[base]) {
                assert!((a - b).abs() / b < 1e-4, "{fam}: {a} vs {b}");
            }
        }
        let t = m.table();
        assert!(t.contains("fixed-mass") && t.contains("FE reference (pinned)"));
        let j = serde_json::to_value(&m).unwrap();
        for key in [
            "E",
            "mass_ratio",
            "tip_mass",
            "tip_inertia",
            "families",
            "fe_reference",
        ] {
            assert!(j.get(key).is_some(), "{key}");
        }
    }

    #[test]
    fn out_of_range_modes_are_refused() {
        assert!(link_modes(&StudyCase::table1(), 0).is_err());
        assert!(link_modes(&StudyCase::table1(), 7).is_err());
    }
}
