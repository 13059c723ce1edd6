//! The paper's experiment (MODEL.md Sec. 6, Sec. 4.3 of the paper): from q_a0 at rest,
//! a rectangular force pulse at the tooltip excites the links; the elastic tooltip
//! response is recorded at every communication point.

use super::outputs::Outputs;
use super::simulator::{Simulator, SolverOptions};
use crate::dynamics::model::{Loads, MachineModel};
use crate::error::{Error, Result};
use crate::integrator::StepStats;

/// The impulse experiment's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpulseExperiment {
    /// Pulse force at the tooltip, {O} (N): (1, 1, 10).
    pub force: [f64; 3],
    /// Pulse start (s): 0.01.
    pub start: f64,
    /// Pulse width (s): 0.1 ms (MODEL.md Sec. 6).
    pub width: f64,
    /// End time (s): 0.05 (FMU DefaultExperiment).
    pub stop: f64,
    /// Communication/output step (s): 1e-5.
    pub step: f64,
}

impl Default for ImpulseExperiment {
    fn default() -> Self {
        ImpulseExperiment {
            force: [1.0, 1.0, 10.0],
            start: 0.01,
            width: 1e-4,
            stop: 0.05,
            step: 1e-5,
        }
    }
}

/// Relative tolerance with which a communication point is taken to be on a pulse edge
/// (the same rule as fmpy's `isclose` for input events).
const EDGE_TOLERANCE: f64 = 1e-9;

impl ImpulseExperiment {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        for (k, f) in self.force.iter().enumerate() {
            if !f.is_finite() {
                return Err(Error::parameter(
                    format!("pulse force[{}]", k + 1),
                    f,
                    "must be finite",
                ));
            }
        }
        for (name, v) in [("--pulse-start", self.start), ("--pulse-width", self.width)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::parameter(name, v, "must be finite and >= 0"));
            }
        }
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(Error::parameter(
                "--step",
                self.step,
                "must be finite and > 0",
            ));
        }
        if !(self.stop.is_finite() && self.stop > self.step) {
            return Err(Error::parameter(
                "--stop",
                self.stop,
                "must be finite and longer than one step",
            ));
        }
        Ok(())
    }

    /// The tool load applied over the communication step starting at t.
    pub fn tool_load(&self, t: f64) -> [f64; 3] {
        let eps = EDGE_TOLERANCE * t.abs().max(self.step);
        if t >= self.start - eps && t < self.start + self.width - eps {
            self.force
        } else {
            [0.0; 3]
        }
    }

    /// Communication points t_n = n·step, n = 0..N, with t_N = stop.
    pub fn points(&self) -> Vec<f64> {
        let n = (self.stop / self.step - 1e-9).ceil() as usize;
        (0..=n)
            .map(|k| (k as f64 * self.step).min(self.stop))
            .collect()
    }
}

/// Outputs at every communication point.
#[derive(Debug, Clone)]
pub struct ExperimentResult {
    /// Times (s).
    pub time: Vec<f64>,
    /// Outputs at each time.
    pub outputs: Vec<Outputs>,
    /// Integrator work.
    pub stats: StepStats,
    /// Work and indicator of the linearized method (None for radau).
    pub linearized: Option<crate::simulation::linearized::LinearizedStats>,
    /// Warnings of the linearized method's residual indicator.
    pub warnings: Vec<String>,
}

/// Runs the experiment on a model.
pub fn run(
    model: MachineModel,
    solver: SolverOptions,
    exp: &ImpulseExperiment,
) -> Result<ExperimentResult> {
    exp.validate()?;
    let mut sim = Simulator::new(model, solver, 0.0)?;
    let points = exp.points();
    let mut warnings = Vec::new();
    let mut time = Vec::with_capacity(points.len());
    let mut outputs = Vec::with_capacity(points.len());
    for (k, &t) in points.iter().enumerate() {
        sim.set_inputs(Loads {
            f_tool: exp.tool_load(t),
            ..Loads::default()
        })?;
        time.push(t);
        outputs.push(sim.outputs()?);
        if let Some(&next) = points.get(k + 1) {
            sim.step(t, next - t)?;
            warnings.extend(sim.take_warnings());
        }
    }
    Ok(ExperimentResult {
        time,
        outputs,
        stats: sim.stats(),
        linearized: sim.linearized_stats(),
        warnings,
    })
}
