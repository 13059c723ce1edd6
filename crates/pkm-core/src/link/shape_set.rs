//! Sets of admissible shape functions: lists of (family, k), as in Tables 2–4.
//!
//! Text form: `fixed-mass:1,fixed-pinned:1` (family name, colon, 1-based mode index).

use super::shape::{
    Direction, Family, MAX_MODE_INDEX, ShapeFunction, TipRatios, validate_mode_index,
};
use crate::error::{Error, Result, require_count};
use serde::Serialize;
use std::fmt;

/// Mass ratio at which Table 2 switches the second out-of-plane shape.
pub const RECOMMENDATION_SWITCH_RATIO: f64 = 10.0 / 3.0;

/// One entry of a set: the k-th mode of a family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct ShapeSpec {
    /// Family.
    pub family: Family,
    /// Mode index, 1-based.
    pub k: usize,
}

/// An ordered set of shapes for one bending direction.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ShapeSet {
    entries: Vec<ShapeSpec>,
}

impl ShapeSet {
    /// A set from its entries; checks that it is non-empty, of one direction, without
    /// repeated entries, and that every k is valid.
    pub fn new(entries: Vec<ShapeSpec>) -> Result<Self> {
        let text = entries
            .iter()
            .map(|e| format!("{}:{}", e.family, e.k))
            .collect::<Vec<_>>()
            .join(",");
        if entries.is_empty() {
            return Err(Error::parameter(
                "shape set",
                "''",
                "must name at least one shape",
            ));
        }
        let dir = entries[0].family.direction();
        for (i, e) in entries.iter().enumerate() {
            validate_mode_index(e.k)?;
            if e.family.direction() != dir {
                return Err(Error::parameter(
                    "shape set",
                    format!("'{text}'"),
                    "mixes in-plane (pinned-*) and out-of-plane (fixed-*) families",
                ));
            }
            if entries[..i].contains(e) {
                return Err(Error::parameter(
                    "shape set",
                    format!("'{text}'"),
                    format!("repeats {}:{}", e.family, e.k),
                ));
            }
        }
        Ok(ShapeSet { entries })
    }

    /// Parses `family:k,family:k,...` (whitespace around items is ignored).
    pub fn parse(text: &str) -> Result<Self> {
        let mut entries = Vec::new();
        for item in text.split(',') {
            let item = item.trim();
            let (fam, k) = item.split_once(':').ok_or_else(|| {
                Error::parameter(
                    "shape set",
                    format!("'{text}'"),
                    format!("item '{item}' is not of the form family:k (e.g. fixed-mass:1)"),
                )
            })?;
            let family = Family::parse(fam)?;
            let k: usize = k.trim().parse().map_err(|_| {
                Error::parameter(
                    "shape set",
                    format!("'{text}'"),
                    format!(
                        "mode index '{}' of item '{item}' is not a positive integer",
                        k.trim()
                    ),
                )
            })?;
            entries.push(ShapeSpec { family, k });
        }
        ShapeSet::new(entries)
    }

    /// The first `p` modes of one family.
    pub fn of_family(family: Family, p: usize) -> Result<Self> {
        validate_modes(p)?;
        ShapeSet::new((1..=p).map(|k| ShapeSpec { family, k }).collect())
    }

    /// The recommended set of Table 2 for a direction and mass ratio, with `p` shapes.
    ///
    /// Out-of-plane: fixed-mass 1, 2 for r < 10/3; fixed-mass 1, fixed-pinned 1 for
    /// r ≥ 10/3. In-plane: pinned-pinned 1, 2. Continued for p > 2 by the next modes of
    /// the last family (MODEL.md Sec. 3).
    pub fn recommended(direction: Direction, mass_ratio: f64, p: usize) -> Result<Self> {
        validate_modes(p)?;
        let base = match direction {
            Direction::InPlane => "pinned-pinned:1,pinned-pinned:2",
            Direction::OutOfPlane if mass_ratio < RECOMMENDATION_SWITCH_RATIO => {
                "fixed-mass:1,fixed-mass:2"
            }
            Direction::OutOfPlane => "fixed-mass:1,fixed-pinned:1",
        };
        ShapeSet::parse(base)?.with_modes(p)
    }

    /// The set truncated or continued to `p` shapes: a longer set continues with the
    /// next modes of its last family.
    pub fn with_modes(&self, p: usize) -> Result<Self> {
        validate_modes(p)?;
        let mut entries: Vec<ShapeSpec> = self.entries.iter().copied().take(p).collect();
        let last = *self.entries.last().expect("sets are never empty");
        let mut k = last.k;
        while entries.len() < p {
            k += 1;
            let e = ShapeSpec {
                family: last.family,
                k,
            };
            if !entries.contains(&e) {
                entries.push(e);
            }
        }
        ShapeSet::new(entries)
    }

    /// Entries in order.
    pub fn entries(&self) -> &[ShapeSpec] {
        &self.entries
    }

    /// Number of shapes p.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Never true (sets are non-empty); present for API completeness.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Bending direction of the set.
    pub fn direction(&self) -> Direction {
        self.entries[0].family.direction()
    }

    /// The shape functions of the set for a link of length `length` and tip ratios `tip`.
    pub fn build(&self, tip: TipRatios, length: f64) -> Result<Vec<ShapeFunction>> {
        self.entries
            .iter()
            .map(|e| ShapeFunction::new(e.family, e.k, tip, length))
            .collect()
    }
}

/// Checks a number of shapes per direction p ∈ 1..=6.
pub fn validate_modes(p: usize) -> Result<()> {
    require_count("modes", p, MAX_MODES).map(|_| ())
}

/// Largest number of shapes per direction and link.
pub const MAX_MODES: usize = 6;

const _: () = assert!(MAX_MODES < MAX_MODE_INDEX);

impl fmt::Display for ShapeSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.entries.iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{}:{}", e.family, e.k)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_print_round_trip() {
        let s = ShapeSet::parse("fixed-mass:1, fixed-pinned:1").unwrap();
        assert_eq!(s.to_string(), "fixed-mass:1,fixed-pinned:1");
        assert_eq!(s.len(), 2);
        assert_eq!(s.direction(), Direction::OutOfPlane);
        assert_eq!(ShapeSet::parse(&s.to_string()).unwrap(), s);
    }

    #[test]
    fn malformed_sets_are_refused() {
        for bad in [
            "",
            "fixed-mass",
            "fixed-mass:0",
            "fixed-mass:x",
            "fixed-mass:1,pinned-pinned:1",
            "fixed-mass:1,fixed-mass:1",
            "fixed-masss:1",
            "fixed-mass:-1",
            "fixed-mass:99",
        ] {
            let e = ShapeSet::parse(bad);
            assert!(e.is_err(), "accepted '{bad}'");
        }
        let e = ShapeSet::parse("fixed-mass:1,pinned-pinned:1")
            .unwrap_err()
            .to_string();
        assert!(e.contains("fixed-mass:1,pinned-pinned:1"), "{e}");
    }

    #[test]
    fn recommended_sets_follow_table_2() {
        let lo = ShapeSet::recommended(Direction::OutOfPlane, 1.0, 2).unwrap();
        assert_eq!(lo.to_string(), "fixed-mass:1,fixed-mass:2");
        let hi = ShapeSet::recommended(Direction::OutOfPlane, 10.0 / 3.0, 2).unwrap();
        assert_eq!(hi.to_string(), "fixed-mass:1,fixed-pinned:1");
        let ip = ShapeSet::recommended(Direction::InPlane, 50.0, 2).unwrap();
        assert_eq!(ip.to_string(), "pinned-pinned:1,pinned-pinned:2");
        let hi3 = ShapeSet::recommended(Direction::OutOfPlane, 50.0, 3).unwrap();
        assert_eq!(
            hi3.to_string(),
            "fixed-mass:1,fixed-pinned:1,fixed-pinned:2"
        );
        let one = ShapeSet::recommended(Direction::OutOfPlane, 50.0, 1).unwrap();
        assert_eq!(one.to_string(), "fixed-mass:1");
        assert!(ShapeSet::recommended(Direction::InPlane, 1.0, 0).is_err());
        assert!(ShapeSet::recommended(Direction::InPlane, 1.0, 7).is_err());
    }
}
