//! The machine as an ODE y' = f(t, y) for any integrator: y = (q_a − q0, q_f, u_a, u_f),
//! f = (u, M_s⁻¹ (Q − h)) with the inputs of one communication step.

use super::reference::{CommandSignal, Reference};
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
    /// The servo reference and the commanded motion (None: the servo holds q0).
    servo: Option<(&'a Reference, &'a CommandSignal)>,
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
            servo: None,
            q: vec![0.0; n],
            u_dot: vec![0.0; n],
        }
    }

    /// The ODE with the servo tracking a commanded motion (`simulation::reference`).
    pub fn tracking(
        model: &'a MachineModel,
        ws: &'a mut Workspace,
        dep: &'a mut DependentState,
        inputs: &'a InputSignal,
        reference: &'a Reference,
        command: &'a CommandSignal,
    ) -> Self {
        let mut ode = Self::new(model, ws, dep, inputs);
        ode.servo = Some((reference, command));
        ode
    }
}

impl OdeSystem for MachineOde<'_> {
    fn dim(&self) -> usize {
        2 * self.model.dofs()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> std::result::Result<(), String> {
        let n = self.model.dofs();
        self.model.configuration_from_state(&y[..n], &mut self.q);
        let loads = self.inputs.at(t);
        match self.servo {
            None => self.model.accelerations(
                &self.q,
                &y[n..],
                &loads,
                self.dep,
                self.ws,
                &mut self.u_dot,
            ),
            Some((reference, command)) => {
                let target = reference
                    .target(self.model, command, t)
                    .map_err(|e| e.to_string())?;
                self.model.accelerations_with(
                    &self.q,
                    &y[n..],
                    &loads,
                    &target,
                    self.dep,
                    self.ws,
                    &mut self.u_dot,
                )
            }
        }
        .map_err(|e| e.to_string())?;
        dy[..n].copy_from_slice(&y[n..]);
        dy[n..].copy_from_slice(&self.u_dot);
        Ok(())
    }

    /// y = (q − q0, u) with q̇ = u: Radau's Newton systems reduce to n_u × n_u.
    fn second_order(&self) -> bool {
        true
    }
}
