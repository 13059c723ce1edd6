//! The commanded motion (FMU inputs `tool.r_cmd[1..3]`, `q_cmd.theta[1..3]`,
//! `q_cmd.d[1..3]`, start 0 = no motion) and the servo reference it makes:
//!
//!   q_ref(t) = q0 + Δq_cmd(t) + IK(P0 + r_cmd(t)) − IK(P0),
//!   q̇_ref(t) = Δq̇_cmd + ∂IK/∂P · ṙ_cmd     (velocity feed-forward),
//!
//! with first-order input derivatives inside a communication step (value + derivative ·
//! (t − t_c)), τ_g(q_ref) from the gravity compensation whose anchor is fixed over the
//! step (`dynamics::servo`), and the commanded tooltip position of `tool.deviation`.

use crate::dynamics::model::MachineModel;
use crate::dynamics::servo::{GravityCompensation, PoseCommand, ServoTarget};
use crate::error::{Error, Result};
use crate::mechanism::ACTUATED;

/// Number of command inputs: tool offset (3) and joint offsets (6).
pub const COMMAND_VALUES: usize = 9;

/// The commanded offsets from the initial state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// `tool.r_cmd[1..3]`: tool position offset from its initial position in {O} (m).
    pub tool: [f64; 3],
    /// `q_cmd.theta[1..3]`, `q_cmd.d[1..3]`: joint setpoint offsets from q0 (rad, m).
    pub joints: [f64; ACTUATED],
}

impl Command {
    /// tool, then joints.
    pub fn to_array(&self) -> [f64; COMMAND_VALUES] {
        let mut a = [0.0; COMMAND_VALUES];
        a[..3].copy_from_slice(&self.tool);
        a[3..].copy_from_slice(&self.joints);
        a
    }

    /// From [`Command::to_array`] order.
    pub fn from_array(a: &[f64]) -> Self {
        let mut c = Command::default();
        c.tool.copy_from_slice(&a[..3]);
        c.joints.copy_from_slice(&a[3..COMMAND_VALUES]);
        c
    }

    /// No motion commanded.
    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|v| *v == 0.0)
    }

    /// Every value finite; names the FMU input otherwise.
    pub fn validate(&self) -> Result<()> {
        for (k, v) in self.to_array().iter().enumerate() {
            if !v.is_finite() {
                let name = match k {
                    0..3 => format!("tool.r_cmd[{}]", k + 1),
                    3..6 => format!("q_cmd.theta[{}]", k - 2),
                    _ => format!("q_cmd.d[{}]", k - 5),
                };
                return Err(Error::parameter(name, v, "must be finite"));
            }
        }
        Ok(())
    }
}

/// The command over one communication step: value at `t_ref` and first derivative.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CommandSignal {
    /// Values at the communication point.
    pub value: Command,
    /// d/dt (fmi2SetRealInputDerivatives, order 1).
    pub derivative: Command,
    /// Time the values refer to.
    pub t_ref: f64,
}

impl CommandSignal {
    /// The command at t.
    pub fn at(&self, t: f64) -> Command {
        let dt = t - self.t_ref;
        let v = self.value.to_array();
        let d = self.derivative.to_array();
        let mut a = [0.0; COMMAND_VALUES];
        for k in 0..COMMAND_VALUES {
            a[k] = v[k] + d[k] * dt;
        }
        Command::from_array(&a)
    }

    /// Neither a command nor a rate.
    pub fn is_zero(&self) -> bool {
        self.value.is_zero() && self.derivative.is_zero()
    }
}

/// The servo reference of the machine: IK of the tool command and the gravity
/// compensation (its anchor; refreshed between communication steps only).
#[derive(Debug, Clone)]
pub struct Reference {
    /// IK of the commanded tool offset.
    pub pose: PoseCommand,
    /// Anchor spacing of τ_g (m or rad) (`servo.gravity_grid`).
    pub grid: f64,
    /// τ_g at the current anchor.
    pub gravity: GravityCompensation,
    /// Top of the slider travel (m) (`slider.d_max`); the bottom is the base, d = 0.
    pub slider_max: f64,
}

impl Reference {
    /// At q0 (anchor q0).
    pub fn new(model: &MachineModel, grid: f64, slider_max: f64) -> Result<Self> {
        if !(grid.is_finite() && grid > 0.0) {
            return Err(Error::parameter(
                "servo.gravity_grid",
                grid,
                "must be finite and > 0",
            ));
        }
        let q0 = model.params.q0;
        if !(slider_max.is_finite() && (3..ACTUATED).all(|k| q0[k] <= slider_max)) {
            return Err(Error::parameter(
                "slider.d_max",
                slider_max,
                format!(
                    "must be finite and at least the initial slider heights q0.d = ({}, {}, {}) m",
                    q0[3], q0[4], q0[5]
                ),
            ));
        }
        Ok(Reference {
            pose: PoseCommand::new(model)?,
            grid,
            gravity: GravityCompensation::at_q0(model),
            slider_max,
        })
    }

    /// q_ref − q0 and q̇_ref of a command and its rate (the IK checks the workspace, this
    /// the slider travel 0 ≤ d_i ≤ `slider.d_max` of the sum; errors name the commands).
    pub fn joints(
        &self,
        model: &MachineModel,
        c: &Command,
        rate: &Command,
    ) -> Result<([f64; ACTUATED], [f64; ACTUATED])> {
        let dq_tool = self.pose.joints(&model.rigid, &c.tool)?;
        let qd_tool = self.pose.joint_rates(&model.rigid, &c.tool, &rate.tool);
        let (mut dq, mut qd) = ([0.0; ACTUATED], [0.0; ACTUATED]);
        for k in 0..ACTUATED {
            dq[k] = c.joints[k] + dq_tool[k];
            qd[k] = rate.joints[k] + qd_tool[k];
        }
        let q0 = model.params.q0;
        for i in 0..3 {
            let d = q0[3 + i] + dq[3 + i];
            if !(0.0..=self.slider_max).contains(&d) {
                return Err(Error::Kinematics(format!(
                    "tool.r_cmd = ({:.6e}, {:.6e}, {:.6e}) m with q_cmd.d[{}] = {:.6e} m leaves \
                     the workspace: slider {} would be at d = {d:.6} m, outside its travel \
                     0..{} m (slider.d_max)",
                    c.tool[0],
                    c.tool[1],
                    c.tool[2],
                    i + 1,
                    c.joints[3 + i],
                    i + 1,
                    self.slider_max
                )));
            }
        }
        Ok((dq, qd))
    }

    /// q_ref = q0 + Δq.
    pub fn absolute(model: &MachineModel, dq: &[f64; ACTUATED]) -> [f64; ACTUATED] {
        let mut q = model.params.q0;
        for k in 0..ACTUATED {
            q[k] += dq[k];
        }
        q
    }

    /// The servo target for q_ref − q0 = `dq` and rate `qd` with the current anchor.
    pub fn target_of(
        &self,
        model: &MachineModel,
        dq: &[f64; ACTUATED],
        qd: &[f64; ACTUATED],
    ) -> ServoTarget {
        let q = Self::absolute(model, dq);
        ServoTarget {
            q,
            q_dot: *qd,
            tau_g: self.gravity.force(&q),
        }
    }

    /// The servo target at time t of a command signal.
    pub fn target(
        &self,
        model: &MachineModel,
        signal: &CommandSignal,
        t: f64,
    ) -> Result<ServoTarget> {
        if signal.is_zero() {
            return Ok(ServoTarget::hold(model));
        }
        let (dq, qd) = self.joints(model, &signal.at(t), &signal.derivative)?;
        Ok(self.target_of(model, &dq, &qd))
    }

    /// Moves the anchor of τ_g to the grid point of the reference at the start of a step
    /// (an exact static solve and its gradient when the grid cell changed; the gradient
    /// at q0 is computed on the first commanded step).
    pub fn refresh(&mut self, model: &MachineModel, dq: &[f64; ACTUATED]) -> Result<()> {
        let q = Self::absolute(model, dq);
        let anchor = GravityCompensation::grid_anchor(&model.params.q0, &q, self.grid);
        if anchor != self.gravity.anchor {
            self.gravity = if anchor == model.params.q0 {
                GravityCompensation::at_q0(model)
            } else {
                GravityCompensation::exact(model, anchor)?
            };
        }
        // The reference moves within the step: the gradient is needed from here on.
        self.gravity.ensure_gradient(model)
    }

    /// The commanded tooltip position: the rigid tooltip of the commanded pose plus the
    /// static offset `offset0` (tool.r − rigid tooltip at t = 0, links at their initial
    /// deflection). With no joint offsets the rigid tooltip is tool0 + r_cmd (the IK
    /// keeps the platform orientation); otherwise the rigid forward kinematics of q_ref.
    pub fn commanded_tool(
        &self,
        model: &MachineModel,
        c: &Command,
        offset0: &[f64; 3],
    ) -> Result<[f64; 3]> {
        let rigid = if c.joints == [0.0; ACTUATED] {
            self.pose.tool0 + nalgebra::Vector3::from_column_slice(&c.tool)
        } else {
            let (dq, _) = self.joints(model, c, &Command::default())?;
            let q = Self::absolute(model, &dq);
            let dep = model.rigid.forward_from_guess(&q)?;
            model.rigid.tooltip(&dep)
        };
        Ok([
            rigid.x + offset0[0],
            rigid.y + offset0[1],
            rigid.z + offset0[2],
        ])
    }
}
