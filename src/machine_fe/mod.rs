//! Whole-machine finite-element modal reference (issue 5): the three links as 3D frame
//! elements, the platform and spindle as a rigid body, the joints as linear constraints,
//! the generalized symmetric eigenproblem, and the classification of every mode.
//!
//! - [`frame`]: the 12-DOF frame element;
//! - [`constraints`]: constraint rows and their null-space reduction.

pub mod constraints;
pub mod frame;
