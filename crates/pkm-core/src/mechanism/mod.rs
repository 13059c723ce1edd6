//! The 3-PPRS mechanism (MODEL.md Sec. 1): geometry, the kinematics of one chain with
//! its flexible link, and the closed-loop kinematics (constraints, inverse and forward
//! kinematics, velocity and acceleration of the dependent coordinates).

pub mod anchors;
pub mod bodies;
pub mod chain;
pub mod geometry;
pub mod kinematics;
pub mod lu9;
pub mod rotation;

pub use bodies::{Masses, Q_A0};
pub use geometry::Geometry;
pub use kinematics::{DependentState, Mechanism};

/// Number of kinematic chains (and flexible links).
pub const CHAINS: usize = 3;
/// Number of actuated coordinates q_a = (θ_1, θ_2, θ_3, d_1, d_2, d_3).
pub const ACTUATED: usize = 6;

/// Index of θ_i in q_a.
pub const fn theta_index(i: usize) -> usize {
    i
}

/// Index of d_i in q_a.
pub const fn d_index(i: usize) -> usize {
    CHAINS + i
}
