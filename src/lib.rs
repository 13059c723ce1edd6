//! `PkmFlex.fmu`: the vibration model of the flexible-link 3-PPRS machine (crate
//! `pkm-core`) as an FMI 2.0 Co-Simulation FMU, over the generic FMI layer of crate
//! `fmi-export`. This crate is the FMU's binary and nothing else: the `pkm` tools live in
//! crate `pkm-tools`.

pub mod fmi;
