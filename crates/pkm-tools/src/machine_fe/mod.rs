//! Whole-machine finite-element modal reference (issue 5): the three links as 3D frame
//! elements, the platform and spindle as a rigid body, the joints as linear constraints,
//! the generalized symmetric eigenproblem, and the classification of every mode. It is
//! the independent reference for the shape-function study (our Table 2) and for the
//! assumed-mode model of the whole machine.
//!
//! - [`frame`]: the 12-DOF frame element;
//! - [`constraints`]: constraint rows and their null-space reduction;
//! - [`model`]: the machine at a pose (assembly, joints, solution);
//! - [`classify`]: energy classification of the modes;
//! - [`convergence`]: frequencies against the mesh;
//! - [`study`]: the shape-function study against the machine model (our Table 2).

pub mod classify;
pub mod constraints;
pub mod convergence;
pub mod frame;
pub mod model;
pub mod study;

pub use classify::{ModeClass, ModeKind};
pub use model::{
    FeModes, MachineFe, MachineFeOptions, ServoGains, paper_pose, whole_machine_modes,
};
pub use pkm_core::mechanism::Masses;
