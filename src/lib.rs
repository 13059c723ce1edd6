//! PKM-Flex: the vibration model of a 3-PPRS meso-milling parallel-kinematic machine
//! with flexible links (Mahmoodi, Mills, Benhabib 2015), and its FMI 2.0 export.
//!
//! Layers, bottom up: [`numerics`] (quadrature, roots, eigenproblems), [`link`] (beam
//! theory of one link: shape functions, integrals, Rayleigh–Ritz, finite elements),
//! [`mechanism`] (3-PPRS kinematics), [`dynamics`] (eq. 18: M_s, h, Q, statics),
//! [`integrator`] (Radau IIA), [`study`] (the paper's single-link shape-function
//! study), [`plot`] (PNG charts), [`cli`] (the `pkm` tool), [`fmi`] (the FMI 2.0
//! Co-Simulation export `PkmFlex.fmu`).

// Tests read best as "the defaults, with one field changed".
#![cfg_attr(test, allow(clippy::field_reassign_with_default))]

pub mod cell;
pub mod cli;
pub mod dynamics;
pub mod error;
pub mod fmi;
pub mod integrator;
pub mod link;
pub mod machine_fe;
pub mod mechanism;
pub mod numerics;
pub mod plot;
pub mod simulation;
pub mod study;

pub use error::{Error, Result};
