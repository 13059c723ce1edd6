//! The beam theory of one flexible link (MODEL.md Secs. 2–4): tube section, admissible
//! shape functions, shape sets, shape integrals, single-link Rayleigh–Ritz frequencies
//! and the finite-element reference.

pub mod fe;
pub mod integrals;
pub mod rayleigh_ritz;
pub mod section;
pub mod shape;
pub mod shape_set;

pub use section::LinkProperties;
pub use shape::{Direction, EndCondition, Family, ShapeFunction, TipRatios};
pub use shape_set::ShapeSet;
