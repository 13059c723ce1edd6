//! Milling process models, independent of any machine and of FMI (MILLING.md):
//!
//! - [`cutter`], [`force`], [`surface`]: the mechanistic (linear edge-force) model of
//!   end milling with helix slices and regenerative chip thickness (MILLING.md Secs. 1-3);

pub mod cutter;
pub mod force;
pub mod surface;
