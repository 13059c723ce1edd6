//! The machine as an ODE y' = f(t, y) for any integrator: y = (q_a − q0, q_f, u_a, u_f),
//! f = (u, M_s⁻¹ (Q − h)) with the inputs of one communication step.

use super::simulator::InputSignal;
use crate::dynamics::model::{MachineModel, Workspace};
use crate::integrator::OdeSystem;
use crate::mechanism::DependentState;

/// The machine ODE over one communication step; borrows the model, a workspace, the
/// forward-kinematics warm start and the inputs.
pub struct MachineOde<'a> {
    model: &'a MachineModel,
    ws: &'a mut Workspace,
    dep: &'a mut DependentState,
    inputs: &'a InputSignal,
    q: Vec<f64>,
    u_dot: Vec<f64>,
}

impl<'a> MachineOde<'a> {
    /// The ODE of `model` with inputs `inputs`.
    pub fn new(
        model: &'a MachineModel,
        ws: &'a mut Workspace,
        dep: &'a mut DependentState,
        inputs: &'a InputSignal,
    ) -> Self {
        let n = model.dofs();
        MachineOde {
            model,
            ws,
            dep,
            inputs,
            q: vec![0.0; n],
            u_dot: vec![0.0; n],
        }
    }
}

impl OdeSystem for MachineOde<'_> {
    fn dim(&self) -> usize {
        2 * self.model.dofs()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> std::result::Result<(), String> {
        let n = self.model.dofs();
        self.q.copy_from_slice(&y[..n]);
        for (q, q0) in self.q.iter_mut().zip(&self.model.params.q0) {
            *q += q0;
        }
        let loads = self.inputs.at(t);
        self.model
            .accelerations(&self.q, &y[n..], &loads, self.dep, self.ws, &mut self.u_dot)
            .map_err(|e| e.to_string())?;
        dy[..n].copy_from_slice(&y[n..]);
        dy[n..].copy_from_slice(&self.u_dot);
        Ok(())
    }
}
