//! The vibration model of the 3-PPRS meso-milling parallel-kinematic machine with
//! flexible links (Mahmoodi, Mills, Benhabib 2015). It knows nothing of FMI, plots or
//! files: the FMU (crate `pkm-flex`) and the tools (crate `pkm-tools`) build on it.
//!
//! Layers, bottom up: [`numerics`] (quadrature, roots, eigenproblems), [`link`] (beam
//! theory of one link: shape functions, integrals, Rayleigh–Ritz, finite elements),
//! [`mechanism`] (3-PPRS kinematics), [`dynamics`] (eq. 18: M_s, h, Q, statics, FRF,
//! servo), [`integrator`] (Radau IIA, DOP853), [`simulation`] (the machine as an ODE, the
//! linearized method, the simulator with its snapshots).

// Tests read best as "the defaults, with one field changed".
#![cfg_attr(test, allow(clippy::field_reassign_with_default))]

pub mod dynamics;
pub mod error;
pub mod integrator;
pub mod link;
pub mod mechanism;
pub mod numerics;
pub mod simulation;

pub use error::{Error, Result};
