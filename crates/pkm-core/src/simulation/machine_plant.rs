//! The machine as a [`Plant`] of the linearized method: F(y, w) and the kinematic
//! outputs at any state and input, and the quadratic energy model at a linearisation
//! point (a linear map would leave the kinetic energy at zero).

use super::linearized::Plant;
use super::outputs::{KINEMATIC_OUTPUTS, Outputs};
use super::reference::Reference;
use crate::dynamics::model::{Loads, MachineModel, MotionSnapshot, Workspace};
use crate::dynamics::servo::ServoTarget;
use crate::error::{Result, require_field};
use crate::mechanism::{ACTUATED, DependentState};
use crate::numerics::{dense, scratch};
use serde::{Deserialize, Serialize};
use state_bytes::{ByteReader, ByteWriter, ReadResult, StateBytes};

/// Finite-difference steps of the linearisation: configuration (m, rad), speeds.
const CONFIGURATION_STEP: f64 = 1e-7;
const SPEED_STEP: f64 = 1e-5;

/// The machine ODE for the linearized method: F and the outputs are functions of
/// (y, w) alone.
pub struct MachinePlant<'a> {
    /// Model.
    pub model: &'a MachineModel,
    /// Workspace (caches that never change a result).
    pub ws: &'a mut Workspace,
    /// The pose of the last evaluation (an output of the kinematics).
    dep: DependentState,
    /// With a commanded motion: the servo reference, whose setpoints are the inputs
    /// 9..15 (q_ref − q0) and 15..21 (q̇_ref) after the nine loads; None: nine inputs and
    /// the servo holds q0.
    pub reference: Option<&'a Reference>,
}

/// Inputs of the plant with a commanded motion: loads, q_ref − q0, q̇_ref.
pub const TRACKING_INPUTS: usize = 9 + 2 * ACTUATED;

/// Inputs of the plant: the nine loads, with a commanded motion also the setpoints.
pub fn input_count(tracking: bool) -> usize {
    if tracking { TRACKING_INPUTS } else { 9 }
}

/// An input vector w of the plant on the stack (no allocation in a step): the nine
/// loads, then with a commanded motion q_ref − q0 and q̇_ref.
#[derive(Debug, Clone, Copy)]
pub struct PlantInputs {
    values: [f64; TRACKING_INPUTS],
    len: usize,
}

impl PlantInputs {
    /// The nine loads alone.
    pub fn loads(loads: &Loads) -> Self {
        let mut values = [0.0; TRACKING_INPUTS];
        values[..9].copy_from_slice(&loads.to_array());
        PlantInputs { values, len: 9 }
    }

    /// The loads followed by the setpoints q_ref − q0 and q̇_ref.
    pub fn with_setpoints(loads: &Loads, dq: &[f64; ACTUATED], qd: &[f64; ACTUATED]) -> Self {
        let mut w = Self::loads(loads);
        w.values[9..9 + ACTUATED].copy_from_slice(dq);
        w.values[9 + ACTUATED..].copy_from_slice(qd);
        w.len = TRACKING_INPUTS;
        w
    }
}

impl std::ops::Deref for PlantInputs {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

impl<'a> MachinePlant<'a> {
    /// dy = F(y, w) = (u, u̇) of eq. (18); returns q and the motion of the evaluation
    /// (for the outputs).
    fn evaluate(
        &mut self,
        y: &[f64],
        w: &[f64],
        dy: &mut [f64],
    ) -> Result<(Vec<f64>, MotionSnapshot)> {
        let n = self.model.dofs();
        let q = self.coordinates(y);
        let (u, u_dot) = (&y[n..], &mut dy[n..]);
        let target = self.target(w);
        let motion = self.model.accelerations_with(
            &q,
            u,
            &Loads::from_array(w),
            &target,
            &mut self.dep,
            self.ws,
            u_dot,
        )?;
        dy[..n].copy_from_slice(&y[n..]);
        Ok((q, motion))
    }

    /// The plant of `model` (with a commanded motion: its servo reference).
    pub fn new(
        model: &'a MachineModel,
        ws: &'a mut Workspace,
        reference: Option<&'a Reference>,
    ) -> Self {
        MachinePlant {
            // Overwritten by every evaluation.
            dep: DependentState {
                phi: [0.0; 3],
                position: nalgebra::Vector3::zeros(),
                orientation: nalgebra::UnitQuaternion::identity(),
            },
            model,
            ws,
            reference,
        }
    }

    /// The servo target of the inputs w.
    fn target(&self, w: &[f64]) -> ServoTarget {
        match self.reference {
            None => ServoTarget::hold(self.model),
            Some(r) => {
                let mut dq = [0.0; ACTUATED];
                let mut qd = [0.0; ACTUATED];
                dq.copy_from_slice(&w[9..9 + ACTUATED]);
                qd.copy_from_slice(&w[9 + ACTUATED..TRACKING_INPUTS]);
                r.target_of(self.model, &dq, &qd)
            }
        }
    }

    fn coordinates(&self, y: &[f64]) -> Vec<f64> {
        let n = self.model.dofs();
        let mut q = vec![0.0; n];
        self.model.configuration_from_state(&y[..n], &mut q);
        q
    }
}

impl Plant for MachinePlant<'_> {
    fn state_dim(&self) -> usize {
        2 * self.model.dofs()
    }

    fn input_dim(&self) -> usize {
        input_count(self.reference.is_some())
    }

    fn output_dim(&self) -> usize {
        KINEMATIC_OUTPUTS
    }

    fn configuration_dim(&self) -> usize {
        self.model.dofs()
    }

    fn rhs(&mut self, y: &[f64], w: &[f64], dy: &mut [f64]) -> Result<()> {
        self.evaluate(y, w, dy).map(|_| ())
    }

    fn outputs(&mut self, y: &[f64], w: &[f64], out: &mut [f64]) -> Result<()> {
        let mut dy = vec![0.0; y.len()];
        self.rhs_outputs(y, w, &mut dy, out)
    }

    fn rhs_outputs(&mut self, y: &[f64], w: &[f64], dy: &mut [f64], out: &mut [f64]) -> Result<()> {
        let (q, motion) = self.evaluate(y, w, dy)?;
        let u = &y[self.model.dofs()..];
        let rigid = self.model.rigid_pose(&q, self.ws)?;
        let o = Outputs::compute(self.model, &q, u, &self.dep, &rigid, &motion, self.ws)?;
        out.copy_from_slice(&o.to_array()[..KINEMATIC_OUTPUTS]);
        Ok(())
    }

    fn state_steps(&self) -> Vec<f64> {
        let n = self.model.dofs();
        (0..2 * n)
            .map(|k| {
                if k < n {
                    CONFIGURATION_STEP
                } else {
                    SPEED_STEP
                }
            })
            .collect()
    }
}

/// Kinetic ½ uᵀ M* u and potential V* − f*ᵀ Δq + ½ Δqᵀ K* Δq energies about q*.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnergyModel {
    /// q*.
    pub q: Vec<f64>,
    /// M_s(q*) (column-major, symmetric: the energies read its upper triangle).
    pub mass: Vec<f64>,
    /// K* = −∂f/∂q at (q*, u = 0) (symmetrised, column-major).
    pub stiffness: Vec<f64>,
    /// Conservative generalized force f* = −∇V at q*.
    pub force: Vec<f64>,
    /// V(q*).
    pub potential: f64,
}

/// FMU-state bytes of the energy model; [`EnergyModel::validate`] checks them.
impl StateBytes for EnergyModel {
    fn write(&self, w: &mut ByteWriter) {
        for v in [&self.q, &self.mass, &self.stiffness, &self.force] {
            w.f64s(v);
        }
        w.f64(self.potential);
    }

    fn read(r: &mut ByteReader) -> ReadResult<Self> {
        Ok(EnergyModel {
            q: r.f64s("energy q*")?,
            mass: r.f64s("energy M*")?,
            stiffness: r.f64s("energy K*")?,
            force: r.f64s("energy f*")?,
            potential: r.f64("energy V*")?,
        })
    }
}

impl EnergyModel {
    /// The model at configuration q from the linearised dynamics: M* = M_s(q*) and
    /// K* = −M* ∂u̇/∂q (symmetrised; `accel_q` is the n × n block ∂u̇/∂q of ∂F/∂y,
    /// column-major), f* = (Q − h)(q*, 0) with no inputs, V* = V(q*).
    pub fn at(model: &MachineModel, q: &[f64], accel_q: &[f64]) -> Result<Self> {
        let mut dep = model.mechanism.initial_guess(q);
        model.mechanism.forward(q, &mut dep)?;
        let n = q.len();
        let mass = model.mass_matrix(q, &mut dep)?;
        let force = model.generalized_force(q, &vec![0.0; n], &Loads::default(), &mut dep)?;
        let a = nalgebra::DMatrix::from_column_slice(n, n, accel_q);
        let k = -(&mass * a);
        let stiffness = (&k + k.transpose()) * 0.5;
        Ok(EnergyModel {
            q: q.to_vec(),
            mass: mass.as_slice().to_vec(),
            stiffness: stiffness.as_slice().to_vec(),
            force: force.as_slice().to_vec(),
            potential: model.potential_energy(q, &dep),
        })
    }

    /// Checks a restored model for `n` coordinates (messages name the field).
    pub fn validate(&self, n: usize) -> Result<()> {
        require_field("energy.q*", &self.q, n)?;
        require_field("energy.M*", &self.mass, n * n)?;
        require_field("energy.K*", &self.stiffness, n * n)?;
        require_field("energy.f*", &self.force, n)?;
        require_field("energy.V*", &[self.potential], 1)
    }

    /// (kinetic, potential) at (q, u): ½ uᵀ M* u and V* − f*ᵀ Δq + ½ Δqᵀ K* Δq with
    /// Δq = q − q*.
    pub fn energies(&self, q: &[f64], u: &[f64]) -> (f64, f64) {
        let n = q.len();
        scratch::with_zeros(n, |dq| {
            dq.iter_mut()
                .zip(q.iter().zip(&self.q))
                .for_each(|(d, (a, b))| *d = a - b);
            let ke = dense::symmetric_quadratic_form(&self.mass, u);
            let pe2 = dense::symmetric_quadratic_form(&self.stiffness, dq);
            let linear: f64 = self.force.iter().zip(dq.iter()).map(|(f, d)| f * d).sum();
            (0.5 * ke, self.potential - linear + 0.5 * pe2)
        })
    }
}
