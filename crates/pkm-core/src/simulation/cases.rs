//! The simulation cases of Tables 3 and 4 (Sec. 4.3): for three mass ratios, a shape
//! set against its reference, out-of-plane (Table 3, Fig. 7) and in-plane (Table 4,
//! Fig. 8), the other direction keeping the recommended set.

use crate::dynamics::ShapeChoice;
use crate::error::{Error, Result};
use crate::link::shape_set::ShapeSet;

/// A case of Table 3 (1a, 1b, 1c) or Table 4 (2a, 2b, 2c).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PaperCase {
    /// r = 1/300: first fixed-free against first fixed-mass (Fig. 7a).
    Set1a,
    /// r = 2/3: first fixed-free against first fixed-mass (Fig. 7b).
    Set1b,
    /// r = 150/3: first fixed-pinned against second fixed-mass (Fig. 7c).
    Set1c,
    /// r = 1/300: pinned-mass against pinned-pinned in-plane shapes (Fig. 8a).
    Set2a,
    /// r = 2/3 (Fig. 8b).
    Set2b,
    /// r = 150/3 (Fig. 8c).
    Set2c,
}

/// One run of a case: a label and the shapes of both directions.
#[derive(Debug, Clone)]
pub struct ShapeRun {
    /// Legend label.
    pub label: String,
    /// Out-of-plane shapes.
    pub out_of_plane: ShapeChoice,
    /// In-plane shapes.
    pub in_plane: ShapeChoice,
}

fn set(text: &str) -> ShapeChoice {
    ShapeChoice::Set(ShapeSet::parse(text).expect("built-in set"))
}

impl PaperCase {
    /// From "1a" ... "2c".
    pub fn parse(text: &str) -> Result<Self> {
        Ok(match text {
            "1a" => PaperCase::Set1a,
            "1b" => PaperCase::Set1b,
            "1c" => PaperCase::Set1c,
            "2a" => PaperCase::Set2a,
            "2b" => PaperCase::Set2b,
            "2c" => PaperCase::Set2c,
            other => {
                return Err(Error::parameter(
                    "--case",
                    format!("'{other}'"),
                    "expected 1a, 1b, 1c (Table 3) or 2a, 2b, 2c (Table 4)",
                ));
            }
        })
    }

    /// The case's mass ratio.
    pub fn mass_ratio(self) -> f64 {
        match self {
            PaperCase::Set1a | PaperCase::Set2a => 1.0 / 300.0,
            PaperCase::Set1b | PaperCase::Set2b => 2.0 / 3.0,
            PaperCase::Set1c | PaperCase::Set2c => 150.0 / 3.0,
        }
    }

    /// The set and its reference. Table 4 is garbled in the extracted text; the
    /// in-plane runs follow the caption of Fig. 8 (first and second pinned-mass against
    /// first and second pinned-pinned).
    pub fn runs(self) -> [ShapeRun; 2] {
        let out = |text: &str| ShapeRun {
            label: format!("out-of-plane {text}"),
            out_of_plane: set(text),
            in_plane: ShapeChoice::Recommended,
        };
        let inp = |text: &str| ShapeRun {
            label: format!("in-plane {text}"),
            out_of_plane: ShapeChoice::Recommended,
            in_plane: set(text),
        };
        match self {
            PaperCase::Set1a | PaperCase::Set1b => [
                out("fixed-free:1,fixed-mass:2"),
                out("fixed-mass:1,fixed-mass:2"),
            ],
            PaperCase::Set1c => [
                out("fixed-mass:1,fixed-pinned:1"),
                out("fixed-mass:1,fixed-mass:2"),
            ],
            _ => [
                inp("pinned-mass:1,pinned-mass:2"),
                inp("pinned-pinned:1,pinned-pinned:2"),
            ],
        }
    }
}
