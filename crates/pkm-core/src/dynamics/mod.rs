//! Dynamics of the whole machine (MODEL.md Sec. 5, eq. 18): parameters, the model
//! (M_s, h, Q), static equilibrium and the servo's gravity force.

pub mod frf;
pub mod modal;
pub mod model;
pub mod params;
pub mod servo;
pub mod statics;

pub use model::{Loads, MachineModel, Workspace};
pub use params::{MachineParameters, Masses, Servo, ShapeChoice, TipInertia};
pub use servo::{GravityCompensation, PoseCommand, ServoTarget};
