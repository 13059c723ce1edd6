//! PKM-Flex: the vibration model of a 3-PPRS meso-milling parallel-kinematic machine
//! with flexible links (Mahmoodi, Mills, Benhabib 2015), and its FMI 2.0 export.
//!
//! Layers, bottom up: [`numerics`] (quadrature, roots, eigenproblems), [`link`] (beam
//! theory of one link: shape functions, integrals, Rayleigh–Ritz, finite elements),
//! [`study`] (the paper's single-link shape-function study), [`plot`] (PNG charts).

pub mod cli;
pub mod error;
pub mod integrator;
pub mod link;
pub mod machine_fe;
pub mod mechanism;
pub mod numerics;
pub mod plot;
pub mod study;

pub use error::{Error, Result};
