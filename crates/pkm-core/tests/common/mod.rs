//! Helpers shared by the machine's integration tests: the machine of the paper (the
//! default parameters) and the default solver options with one method.

#![allow(dead_code)]

use pkm_core::dynamics::{MachineModel, MachineParameters};
use pkm_core::simulation::{SolverMethod, SolverOptions};

/// The machine with the default parameters (Table 1, the paper's pose).
pub fn model() -> MachineModel {
    MachineModel::new(MachineParameters::default()).unwrap()
}

/// The default solver options with `method`.
pub fn options(method: SolverMethod) -> SolverOptions {
    SolverOptions {
        method,
        ..SolverOptions::default()
    }
}
