//! The built-in joint servo with a moving setpoint (FMU.md `servo.*`, `tool.r_cmd`,
//! `q_cmd.*`):
//!
//!   τ = Kp (q_ref − q_a) + Kd (q̇_ref − q̇_a) + τ_g(q_ref),
//!
//! where τ_g(q_ref) is the generalized actuator force that holds the machine at rest at
//! q_a = q_ref with the links at their static deflection under gravity (the exact static
//! solve of `statics::gravity_force_at`). It changes slowly with the pose, so it is
//! evaluated exactly at anchor points of a grid (spacing `servo.gravity_grid` per
//! coordinate, m or rad, centred on q0) and extrapolated linearly with its gradient
//! (central differences of exact solves): the error is ½ |∂²τ_g| (grid / 2)², bounded in
//! the README. At q_ref = q0 the anchor is q0 itself and τ_g is the constant of
//! [`MachineModel::tau_g`], bit for bit.
//!
//! The commanded tool position enters through the inverse kinematics of the rigid
//! mechanism ([`PoseCommand`]): the platform keeps the orientation it has at q0 (rigid
//! links) and its centre moves by the commanded offset, so the rigid tooltip moves by the
//! same offset.

use super::model::MachineModel;
use super::statics::gravity_force_at;
use crate::error::{Error, Result};
use crate::mechanism::{ACTUATED, CHAINS, DependentState, Mechanism, d_index, theta_index};
use nalgebra::{UnitQuaternion, Vector3};

/// What the servo tracks at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoTarget {
    /// q_ref (rad, m).
    pub q: [f64; ACTUATED],
    /// q̇_ref: velocity feed-forward (rad/s, m/s).
    pub q_dot: [f64; ACTUATED],
    /// τ_g(q_ref): gravity compensation (N·m, N).
    pub tau_g: [f64; ACTUATED],
}

impl ServoTarget {
    /// Holding q0 at rest (no motion commanded): the servo of FMU.md before setpoints.
    pub fn hold(model: &MachineModel) -> Self {
        ServoTarget {
            q: model.params.q0,
            q_dot: [0.0; ACTUATED],
            tau_g: model.tau_g,
        }
    }
}

/// The workspace of a commanded pose: passive angles within PHI_MIN..PHI_MAX (rad).
pub const PHI_MIN: f64 = 5.0 * std::f64::consts::PI / 180.0;
/// Upper bound: the link horizontal-inward at 0, vertical at 90°.
pub const PHI_MAX: f64 = std::f64::consts::FRAC_PI_2;

/// Finite-difference step of the gradient of τ_g (m, rad).
const GRADIENT_STEP: f64 = 1e-5;

/// τ_g exact at an anchor, with its gradient for the linear extrapolation around it.
#[derive(Debug, Clone, PartialEq)]
pub struct GravityCompensation {
    /// Anchor q̂ (actuated coordinates).
    pub anchor: [f64; ACTUATED],
    /// τ_g(q̂).
    pub tau: [f64; ACTUATED],
    /// ∂τ_g/∂q_a at q̂ (row-major 6 × 6); None until needed (q_ref ≠ q̂).
    pub gradient: Option<[[f64; ACTUATED]; ACTUATED]>,
}

impl GravityCompensation {
    /// At q0: the model's τ_g, the gradient computed when first needed.
    pub fn at_q0(model: &MachineModel) -> Self {
        GravityCompensation {
            anchor: model.params.q0,
            tau: model.tau_g,
            gradient: None,
        }
    }

    /// Exact at the anchor q̂, with the gradient.
    pub fn exact(model: &MachineModel, anchor: [f64; ACTUATED]) -> Result<Self> {
        let mut g = GravityCompensation {
            anchor,
            tau: gravity_force_at(model, &anchor)?,
            gradient: None,
        };
        g.ensure_gradient(model)?;
        Ok(g)
    }

    /// Computes the gradient (12 static solves) if not known yet.
    pub fn ensure_gradient(&mut self, model: &MachineModel) -> Result<()> {
        if self.gradient.is_some() {
            return Ok(());
        }
        let mut grad = [[0.0; ACTUATED]; ACTUATED];
        for c in 0..ACTUATED {
            let (mut qp, mut qm) = (self.anchor, self.anchor);
            qp[c] += GRADIENT_STEP;
            qm[c] -= GRADIENT_STEP;
            let (tp, tm) = (gravity_force_at(model, &qp)?, gravity_force_at(model, &qm)?);
            for r in 0..ACTUATED {
                grad[r][c] = (tp[r] - tm[r]) / (2.0 * GRADIENT_STEP);
            }
        }
        self.gradient = Some(grad);
        Ok(())
    }

    /// τ_g(q_ref) ≈ τ(q̂) + ∂τ/∂q (q_ref − q̂); exactly τ(q̂) at q_ref = q̂ (and while the
    /// gradient is not known: [`GravityCompensation::ensure_gradient`] first).
    pub fn force(&self, q_ref: &[f64; ACTUATED]) -> [f64; ACTUATED] {
        let Some(grad) = self.gradient.as_ref().filter(|_| *q_ref != self.anchor) else {
            return self.tau;
        };
        let mut t = self.tau;
        for (r, tr) in t.iter_mut().enumerate() {
            for c in 0..ACTUATED {
                *tr += grad[r][c] * (q_ref[c] - self.anchor[c]);
            }
        }
        t
    }

    /// The grid anchor of q_ref: q0 + s·round((q_ref − q0)/s) per coordinate.
    pub fn grid_anchor(q0: &[f64; ACTUATED], q_ref: &[f64; ACTUATED], spacing: f64) -> [f64; 6] {
        let mut a = *q0;
        for k in 0..ACTUATED {
            let cells = ((q_ref[k] - q0[k]) / spacing).round();
            if cells != 0.0 {
                a[k] = q0[k] + spacing * cells;
            }
        }
        a
    }
}

/// The inverse kinematics of a commanded tool offset: rigid links, the platform at its
/// rigid orientation of q0, its centre (and so the rigid tooltip) moved by the offset.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseCommand {
    /// Rigid platform centre at q0.
    pub position0: Vector3<f64>,
    /// Rigid platform orientation at q0 (kept).
    pub orientation: UnitQuaternion<f64>,
    /// Rigid tooltip at q0.
    pub tool0: Vector3<f64>,
    /// IK of the rigid pose at q0 (q0 to round-off).
    q_ik0: [f64; ACTUATED],
    /// Branch reference of the carriage angles.
    theta_ref: [f64; CHAINS],
}

impl PoseCommand {
    /// From the rigid forward kinematics at q0.
    pub fn new(model: &MachineModel) -> Result<Self> {
        let q0 = model.params.q0;
        let dep = model.rigid.forward_from_guess(&q0)?;
        let theta_ref = [q0[0], q0[1], q0[2]];
        let (q_ik0, _) = model
            .rigid
            .inverse_rigid(&dep.position, &dep.orientation, theta_ref)?;
        Ok(PoseCommand {
            position0: dep.position,
            orientation: dep.orientation,
            tool0: model.rigid.tooltip(&dep),
            q_ik0,
            theta_ref,
        })
    }

    /// Δq_a = IK(P0 + offset) − IK(P0): exactly zero for a zero offset. Checks that the
    /// pose is reachable and not singular (the constraint Jacobian of the rigid
    /// mechanism); the error names the offset.
    pub fn joints(&self, rigid: &Mechanism, offset: &[f64; 3]) -> Result<[f64; ACTUATED]> {
        if *offset == [0.0; 3] {
            return Ok([0.0; ACTUATED]);
        }
        let p = self.position0 + Vector3::from_column_slice(offset);
        let where_ = || {
            format!(
                "tool.r_cmd = ({:.6e}, {:.6e}, {:.6e}) m leaves the workspace",
                offset[0], offset[1], offset[2]
            )
        };
        let (qa, phi) = rigid
            .inverse_rigid(&p, &self.orientation, self.theta_ref)
            .map_err(|e| Error::Kinematics(format!("{}: {e}", where_())))?;
        // The assembly branch of MODEL.md Sec. 1: every link inward and down, away from
        // the horizontal singularity, sliders above the base.
        for (i, f) in phi.iter().enumerate() {
            if !(PHI_MIN..=PHI_MAX).contains(f) {
                return Err(Error::Kinematics(format!(
                    "{}: passive angle phi[{}] = {:.2} deg would leave {:.0}..{:.0} deg \
                     (links inward and down, away from the horizontal singularity)",
                    where_(),
                    i + 1,
                    f.to_degrees(),
                    PHI_MIN.to_degrees(),
                    PHI_MAX.to_degrees()
                )));
            }
            if qa[d_index(i)] < 0.0 {
                return Err(Error::Kinematics(format!(
                    "{}: slider {} would be below the base (d = {:.6} m)",
                    where_(),
                    i + 1,
                    qa[d_index(i)]
                )));
            }
        }
        let dep = DependentState {
            phi,
            position: p,
            orientation: self.orientation,
        };
        rigid
            .factor_dependent(&qa, &dep)
            .map_err(|e| Error::Kinematics(format!("{}: {e}", where_())))?;
        let mut dq = [0.0; ACTUATED];
        for k in 0..ACTUATED {
            dq[k] = qa[k] - self.q_ik0[k];
        }
        Ok(dq)
    }

    /// q̇_a = ∂IK/∂P · rate at the offset (analytic: θ_i = atan2(b_y, b_x),
    /// d_i = b_z + L sin φ_i with cos φ_i = (R_b − ρ_i)/L, b_i the spherical joint).
    pub fn joint_rates(
        &self,
        rigid: &Mechanism,
        offset: &[f64; 3],
        rate: &[f64; 3],
    ) -> [f64; ACTUATED] {
        let mut qd = [0.0; ACTUATED];
        if *rate == [0.0; 3] {
            return qd;
        }
        let g = &rigid.geometry;
        let p = self.position0 + Vector3::from_column_slice(offset);
        for i in 0..CHAINS {
            let b = p + self.orientation * g.joint_in_platform(i);
            let rho2 = b.x * b.x + b.y * b.y;
            let rho = rho2.sqrt();
            let c = (g.base_radius - rho) / g.link_length;
            let s = (1.0 - c * c).sqrt();
            let drho = (b.x * rate[0] + b.y * rate[1]) / rho;
            qd[theta_index(i)] = (b.x * rate[1] - b.y * rate[0]) / rho2;
            qd[d_index(i)] = rate[2] + c / s * drho;
        }
        qd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MachineParameters;

    #[test]
    fn ik_rates_match_finite_differences_and_the_rigid_tooltip_moves_by_the_offset() {
        let model = MachineModel::new(MachineParameters::default()).unwrap();
        let pc = PoseCommand::new(&model).unwrap();
        let off = [2e-3, -1.5e-3, 1e-3];
        let rate = [0.01, 0.02, -0.005];
        let qd = pc.joint_rates(&model.rigid, &off, &rate);
        let h = 1e-6;
        let at = |s: f64| {
            let o = [
                off[0] + s * rate[0],
                off[1] + s * rate[1],
                off[2] + s * rate[2],
            ];
            pc.joints(&model.rigid, &o).unwrap()
        };
        let (p, m) = (at(h), at(-h));
        for k in 0..ACTUATED {
            let fd = (p[k] - m[k]) / (2.0 * h);
            assert!((fd - qd[k]).abs() < 1e-9, "{k}: {fd} vs {}", qd[k]);
        }
        // FK of q0 + Δq puts the rigid tooltip at tool0 + offset.
        let dq = pc.joints(&model.rigid, &off).unwrap();
        let mut q = model.params.q0;
        for k in 0..ACTUATED {
            q[k] += dq[k];
        }
        let dep = model.rigid.forward_from_guess(&q).unwrap();
        let moved = model.rigid.tooltip(&dep) - pc.tool0;
        for k in 0..3 {
            assert!((moved[k] - off[k]).abs() < 1e-12, "{k}: {moved}");
        }
        assert_eq!(pc.joints(&model.rigid, &[0.0; 3]).unwrap(), [0.0; 6]);
        let e = pc.joints(&model.rigid, &[0.3, 0.0, 0.0]).unwrap_err();
        assert!(e.to_string().contains("leaves the workspace"), "{e}");
    }
}
