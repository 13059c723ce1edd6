//! Chatter stability lobes of milling for a tool-point structure given as a state-space
//! model (MILLING.md Secs. 1-3 for the angles, chip thickness and forces).
//!
//! The linearised regenerative force on the tool is
//!
//! ```text
//!     F(t) = a_p H(t) [y(t) − y(t − τ)],     τ = 60 / (N n),
//! ```
//!
//! with y the tool displacement relative to the workpiece (machine frame), H(t) the
//! τ-periodic specific-force matrix of the teeth in the cut (3×2: the chip depends on
//! the x, y displacement only) and the structure ẋ = A x + B F, y = C x. Two ways to
//! find the critical depth a_lim(n):
//!
//! - [`zoa`]: the zero-order approximation of Altintas & Budak (1995): H(t) replaced by
//!   its average, an eigenvalue problem over the chatter frequency;
//! - [`discretization`]: the Floquet multipliers of the delay equation over one tooth
//!   period, by semi-discretisation (Insperger & Stépán 2002, 2004) or full
//!   discretisation (Ding et al. 2010), and [`lobes`] for the depth search.
//!
//! [`structure`] holds the tool-point structure (built from modal parameters or from any
//! A, B, C), [`cut`] the cutter and the cut, [`directional`] the specific-force matrix.

pub mod cut;
pub mod directional;
pub mod discretization;
mod linalg;
pub mod lobes;
pub mod structure;
pub mod zoa;

#[cfg(test)]
mod benchmarks;

pub use cut::{Cut, MillingMode};
pub use discretization::{
    ChatterKind, CriticalMultiplier, DiscretizationMethod, FloquetModel, WorkCounts,
};
pub use lobes::{
    DepthResult, LobeCurve, LobeMethod, LobesOptions, StabilityDiagram, critical_depth,
    discretization_lobes, rpm_grid, stability_diagram, zoa_curve,
};
pub use structure::{ModalParameters, ToolPointStructure};

use std::fmt;

/// An error of the stability analysis: every message names the offending item.
#[derive(Debug, Clone, PartialEq)]
pub enum StabilityError {
    /// An input outside its valid range.
    InvalidParameter {
        /// The item, as the caller knows it (e.g. `modes_x[0].stiffness_n_per_m`).
        name: String,
        /// The offending value, printed.
        value: String,
        /// What the value must satisfy.
        reason: String,
    },
    /// A numerical procedure did not succeed.
    Numerical(String),
}

impl StabilityError {
    /// A parameter error naming `name`, its `value` and the `reason` it is refused.
    pub fn parameter(
        name: impl Into<String>,
        value: impl fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        StabilityError::InvalidParameter {
            name: name.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

impl fmt::Display for StabilityError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StabilityError::InvalidParameter {
                name,
                value,
                reason,
            } => write!(f, "invalid {name} = {value}: {reason}"),
            StabilityError::Numerical(m) => write!(f, "numerical failure: {m}"),
        }
    }
}

impl std::error::Error for StabilityError {}

/// Result with [`StabilityError`].
pub type Result<T> = std::result::Result<T, StabilityError>;

/// Checks that `value` is finite and > 0.
pub(crate) fn require_positive(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(StabilityError::parameter(
            name,
            value,
            "must be finite and > 0",
        ))
    }
}
