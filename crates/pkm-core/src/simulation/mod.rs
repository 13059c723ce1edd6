//! Time simulation of the machine: the stepping instance behind `pkm simulate` and the
//! FMU, its outputs, and the paper's tooltip impulse experiment.

pub mod auto;
pub mod cases;
pub mod experiment;
pub mod linearized;
pub mod machine_plant;
pub mod ode;
pub mod outputs;
pub mod reference;
pub mod simulator;

pub use outputs::Outputs;
pub use simulator::{InputSignal, MachineState, Simulator, Snapshot, SolverMethod, SolverOptions};
