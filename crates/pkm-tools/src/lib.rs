//! The tools of PKM-Flex around the machine model (crate `pkm-core`) and its FMUs: the
//! `pkm` command ([`cli`]), the paper's single-link shape-function study ([`study`]), the
//! whole-machine finite-element reference ([`machine_fe`]), PNG charts ([`plot`]) and
//! experiment reports ([`report`]), FMU and SSP packaging ([`package`]), and the milling
//! cell over the FMUs' C API ([`cell`]).

// Tests read best as "the defaults, with one field changed".
#![cfg_attr(test, allow(clippy::field_reassign_with_default))]

pub mod cell;
pub mod cli;
pub mod machine_fe;
pub mod package;
pub mod plot;
pub mod report;
pub mod study;

pub use pkm_core::{Error, Result};
