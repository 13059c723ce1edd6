//! The milling cell over the C API of the built FMUs (PkmFlex.so and MillingForce.so):
//! [`importer`] loads an FMU's shared library as an importer would, [`master`] runs the
//! fixed-step coupling of MILLING.md Sec. 5. Used by `pkm bench-cell`.

pub mod importer;
pub mod master;
