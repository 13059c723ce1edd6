//! Milling process models, independent of any machine and of FMI (MILLING.md):
//!
//! - [`cutter`], [`force`], [`surface`]: the mechanistic (linear edge-force) model of
//!   end milling with helix slices and regenerative chip thickness (MILLING.md Secs. 1-3);
//! - [`stability`]: chatter stability lobes of a tool-point structure: the zero-order
//!   approximation (Altintas & Budak 1995) and the discretisation of the delay equation
//!   (semi-discretisation, Insperger & Stépán 2002/2004; full discretisation, Ding et al.
//!   2010).

pub mod cutter;
pub mod force;
pub mod stability;
pub mod surface;
