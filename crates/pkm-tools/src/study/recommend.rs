//! `pkm recommend`: the recommended shapes of Table 2 for a mass ratio, with the paper's
//! published error figures and our own single-link numbers beside them.
//!
//! Our numbers compare the frequency obtained from each shape alone (Rayleigh quotient
//! with the tip mass) with the exact single-link frequency of the same mode (the
//! -mass family at that r, confirmed by the finite-element reference). The paper's
//! errors are against a whole-machine FEA; ours are single-link.

use super::StudyCase;
use super::paper::TABLE2;
use pkm_core::error::Result;
use pkm_core::link::rayleigh_ritz::frequencies_hz;
use pkm_core::link::shape::{Direction, Family};
use pkm_core::link::shape_set::{RECOMMENDATION_SWITCH_RATIO, ShapeSet};
use serde::Serialize;

/// One link mode's recommendation.
#[derive(Debug, Clone, Serialize)]
pub struct Recommendation {
    /// "first out-of-plane", ...
    pub mode: String,
    /// Recommended shape (Table 2) for this r.
    pub shape: String,
    /// The paper's maximum error (%) in this r range.
    pub paper_error_pct: f64,
    /// Frequency from the recommended shape alone (Hz).
    pub shape_hz: f64,
    /// Exact single-link frequency of this mode (Hz).
    pub exact_hz: f64,
    /// Our single-link error (%) of the recommended shape.
    pub error_pct: f64,
    /// The candidate shape closest to the exact single-link frequency, and its error (%).
    pub best_single_link: (String, f64),
}

/// Table 2 for one r, with the recommended sets for p = 2.
#[derive(Debug, Clone, Serialize)]
pub struct RecommendReport {
    /// r.
    pub mass_ratio: f64,
    /// Young's modulus used (Pa).
    #[serde(rename = "E")]
    pub e: f64,
    /// Recommended out-of-plane set.
    pub out_of_plane_set: String,
    /// Recommended in-plane set.
    pub in_plane_set: String,
    /// One entry per mode of Table 2.
    pub modes: Vec<Recommendation>,
}

/// Builds the report.
pub fn recommend(case: &StudyCase) -> Result<RecommendReport> {
    case.validate()?;
    let r = case.mass_ratio;
    let tip = case.tip();
    let single = |spec: &str| -> Result<f64> {
        Ok(frequencies_hz(&case.link, &ShapeSet::parse(spec)?, tip)?[0])
    };
    let mut modes = Vec::new();
    for (i, row) in TABLE2.iter().enumerate() {
        let (shape, paper) = if r < RECOMMENDATION_SWITCH_RATIO {
            (row.low_shape, row.low_error_pct)
        } else {
            (row.high_shape, row.high_error_pct)
        };
        let (dir, mode_k) = match i {
            0 => (Direction::OutOfPlane, 1),
            1 => (Direction::OutOfPlane, 2),
            2 => (Direction::InPlane, 1),
            _ => (Direction::InPlane, 2),
        };
        let mass_family = match dir {
            Direction::OutOfPlane => Family::FixedMass,
            Direction::InPlane => Family::PinnedMass,
        };
        let exact = single(&format!("{mass_family}:{mode_k}"))?;
        let shape_hz = single(shape)?;
        // Candidates: the mode_k-th shape of every family of the direction, and for the
        // second mode also the first shapes of the pinned/fixed-tip families (Fig. 5b).
        let mut candidates: Vec<String> = Family::of_direction(dir)
            .iter()
            .map(|f| format!("{f}:{mode_k}"))
            .collect();
        if mode_k == 2 {
            for f in Family::of_direction(dir) {
                if !f.depends_on_tip() && f.tip() != pkm_core::link::EndCondition::Free {
                    candidates.push(format!("{f}:1"));
                }
            }
        }
        let mut best = (String::new(), f64::INFINITY);
        for c in candidates
            .iter()
            .filter(|c| !c.starts_with(mass_family.name()))
        {
            let e = 100.0 * (single(c)? - exact) / exact;
            if e.abs() < best.1.abs() {
                best = (c.clone(), e);
            }
        }
        modes.push(Recommendation {
            mode: row.mode.to_string(),
            shape: shape.to_string(),
            paper_error_pct: paper,
            shape_hz,
            exact_hz: exact,
            error_pct: 100.0 * (shape_hz - exact) / exact,
            best_single_link: best,
        });
    }
    Ok(RecommendReport {
        mass_ratio: r,
        e: case.link.youngs_modulus,
        out_of_plane_set: ShapeSet::recommended(Direction::OutOfPlane, r, 2)?.to_string(),
        in_plane_set: ShapeSet::recommended(Direction::InPlane, r, 2)?.to_string(),
        modes,
    })
}

impl RecommendReport {
    /// Plain-text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "r = {:.6} (Table 2 range: {}), E = {:.4e} Pa\n\
             recommended sets (p = 2): out-of-plane {}, in-plane {}\n\n",
            self.mass_ratio,
            if self.mass_ratio < RECOMMENDATION_SWITCH_RATIO {
                "r < 10/3"
            } else {
                "r >= 10/3"
            },
            self.e,
            self.out_of_plane_set,
            self.in_plane_set
        );
        s += &format!(
            "{:<20} {:<16} {:>10} {:>11} {:>11} {:>10}   {}\n",
            "link mode",
            "recommended",
            "paper err",
            "shape [Hz]",
            "exact [Hz]",
            "our err",
            "best other single-link shape"
        );
        for m in &self.modes {
            s += &format!(
                "{:<20} {:<16} {:>9.1}% {:>11.1} {:>11.1} {:>9.2}%   {} ({:+.2}%)\n",
                m.mode,
                m.shape,
                m.paper_error_pct,
                m.shape_hz,
                m.exact_hz,
                m.error_pct,
                m.best_single_link.0,
                m.best_single_link.1
            );
        }
        s += "\npaper err: maximum error against the paper's whole-machine FEA (Table 2).\n\
              our err: the shape alone against the exact single-link mode with the tip mass.\n";
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recommendation_switches_at_ten_thirds() {
        let mut case = StudyCase::table1();
        case.mass_ratio = 1.0;
        let lo = recommend(&case).unwrap();
        assert_eq!(lo.out_of_plane_set, "fixed-mass:1,fixed-mass:2");
        assert_eq!(lo.modes[1].shape, "fixed-mass:2");
        assert!(
            lo.modes[0].error_pct.abs() < 1e-6,
            "the mass family is exact"
        );
        case.mass_ratio = 50.0;
        let hi = recommend(&case).unwrap();
        assert_eq!(hi.out_of_plane_set, "fixed-mass:1,fixed-pinned:1");
        assert_eq!(hi.modes[1].shape, "fixed-pinned:1");
        assert_eq!(hi.modes[1].paper_error_pct, 5.2);
        // At r = 50 the first fixed-pinned shape is close to the second exact mode.
        assert!(
            hi.modes[1].error_pct.abs() < 6.0,
            "{}",
            hi.modes[1].error_pct
        );
        assert!(hi.table().contains("fixed-pinned:1"));
    }
}
