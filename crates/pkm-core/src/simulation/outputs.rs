//! The outputs of FMU.md computed from the state (MODEL.md Secs. 1, 5).

use crate::dynamics::model::{MachineModel, MotionSnapshot, Workspace};
use crate::error::Result;
use crate::mechanism::rotation::cardan_angles;
use crate::mechanism::{ACTUATED, CHAINS, DependentState};
use nalgebra::Vector3;
use serde::Serialize;

/// Every output variable of the FMU, SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Outputs {
    /// `tool.r`: tooltip position in {O} (m).
    pub tool_r: [f64; 3],
    /// `tool.dr`: elastic part, tool.r minus the rigid-link tooltip at the same q_a (m).
    pub tool_dr: [f64; 3],
    /// `tool.v` (m/s).
    pub tool_v: [f64; 3],
    /// `tool.a` (m/s²).
    pub tool_a: [f64; 3],
    /// `theta` (rad).
    pub theta: [f64; 3],
    /// `d` (m).
    pub d: [f64; 3],
    /// `theta_dot` (rad/s).
    pub theta_dot: [f64; 3],
    /// `d_dot` (m/s).
    pub d_dot: [f64; 3],
    /// `phi` (rad).
    pub phi: [f64; 3],
    /// `platform.r` (m).
    pub platform_r: [f64; 3],
    /// `platform.angles` (rad), R = R_z(γ) R_y(β) R_x(α).
    pub platform_angles: [f64; 3],
    /// `energy.kinetic` (J).
    pub energy_kinetic: f64,
    /// `energy.potential` (J).
    pub energy_potential: f64,
    /// `energy.total` (J).
    pub energy_total: f64,
}

/// Number of values in [`Outputs::to_array`].
pub const OUTPUT_VALUES: usize = 36;

impl Outputs {
    /// Every value in FMU.md order: tool.r, tool.dr, tool.v, tool.a, theta, d, theta_dot,
    /// d_dot, phi, platform.r, platform.angles, energy.total, energy.kinetic,
    /// energy.potential.
    pub fn to_array(&self) -> [f64; OUTPUT_VALUES] {
        let groups = [
            self.tool_r,
            self.tool_dr,
            self.tool_v,
            self.tool_a,
            self.theta,
            self.d,
            self.theta_dot,
            self.d_dot,
            self.phi,
            self.platform_r,
            self.platform_angles,
            [
                self.energy_total,
                self.energy_kinetic,
                self.energy_potential,
            ],
        ];
        let mut a = [0.0; OUTPUT_VALUES];
        for (k, g) in groups.iter().enumerate() {
            a[3 * k..3 * k + 3].copy_from_slice(g);
        }
        a
    }

    /// The inverse of [`Outputs::to_array`].
    pub fn from_array(a: &[f64; OUTPUT_VALUES]) -> Outputs {
        let g = |k: usize| [a[3 * k], a[3 * k + 1], a[3 * k + 2]];
        Outputs {
            tool_r: g(0),
            tool_dr: g(1),
            tool_v: g(2),
            tool_a: g(3),
            theta: g(4),
            d: g(5),
            theta_dot: g(6),
            d_dot: g(7),
            phi: g(8),
            platform_r: g(9),
            platform_angles: g(10),
            energy_total: a[33],
            energy_kinetic: a[34],
            energy_potential: a[35],
        }
    }
}

/// Number of outputs besides the three energies, the first entries of
/// [`Outputs::to_array`] (the linear output map of the linearized method).
pub const KINEMATIC_OUTPUTS: usize = OUTPUT_VALUES - 3;

fn arr(v: Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl Outputs {
    /// Outputs from the kinematic values (the first [`KINEMATIC_OUTPUTS`] of
    /// [`Outputs::to_array`]) and the kinetic and potential energies.
    pub fn from_kinematic(v: &[f64], kinetic: f64, potential: f64) -> Outputs {
        let mut o = Outputs::default();
        o.set_kinematic(v, kinetic, potential);
        o
    }

    /// [`Outputs::from_kinematic`] written in place (no copy of the whole).
    pub fn set_kinematic(&mut self, v: &[f64], kinetic: f64, potential: f64) {
        let v: &[f64; KINEMATIC_OUTPUTS] = v[..KINEMATIC_OUTPUTS].try_into().expect("length");
        let g = |k: usize| [v[3 * k], v[3 * k + 1], v[3 * k + 2]];
        self.tool_r = g(0);
        self.tool_dr = g(1);
        self.tool_v = g(2);
        self.tool_a = g(3);
        self.theta = g(4);
        self.d = g(5);
        self.theta_dot = g(6);
        self.d_dot = g(7);
        self.phi = g(8);
        self.platform_r = g(9);
        self.platform_angles = g(10);
        self.energy_total = kinetic + potential;
        self.energy_kinetic = kinetic;
        self.energy_potential = potential;
    }

    /// Outputs at (q, u) with the solved dependent state of the flexible and the rigid
    /// mechanism, and the dependent rates/accelerations and M_s (in `ws`) of the
    /// evaluation of the accelerations at this state.
    pub fn compute(
        model: &MachineModel,
        q: &[f64],
        u: &[f64],
        dep: &DependentState,
        rigid: &DependentState,
        motion: &MotionSnapshot,
        ws: &Workspace,
    ) -> Result<Outputs> {
        let mech = &model.mechanism;
        let tool = mech.tooltip(dep);
        let tool_rigid = model.rigid.tooltip(rigid);
        let rt = dep.orientation * model.params.geometry.tool_in_platform();
        let v = &motion.v_dep;
        let a = &motion.a_dep;
        let omega = Vector3::new(v[6], v[7], v[8]);
        let v_tool = Vector3::new(v[3], v[4], v[5]) + omega.cross(&rt);
        let a_tool = Vector3::new(a[3], a[4], a[5])
            + Vector3::new(a[6], a[7], a[8]).cross(&rt)
            + omega.cross(&omega.cross(&rt));
        let m = ws.mass().as_slice();
        let n = u.len();
        let ke = 0.5
            * (0..n)
                .map(|c| {
                    let mu: f64 = m[n * c..n * (c + 1)]
                        .iter()
                        .zip(u)
                        .map(|(a, b)| a * b)
                        .sum();
                    u[c] * mu
                })
                .sum::<f64>();
        let pe = model.potential_energy(q, dep);
        let mut o = Outputs {
            tool_r: arr(tool),
            tool_dr: arr(tool - tool_rigid),
            tool_v: arr(v_tool),
            tool_a: arr(a_tool),
            phi: dep.phi,
            platform_r: arr(dep.position),
            platform_angles: cardan_angles(&dep.orientation),
            energy_kinetic: ke,
            energy_potential: pe,
            energy_total: ke + pe,
            ..Outputs::default()
        };
        o.theta.copy_from_slice(&q[..CHAINS]);
        o.d.copy_from_slice(&q[CHAINS..ACTUATED]);
        o.theta_dot.copy_from_slice(&u[..CHAINS]);
        o.d_dot.copy_from_slice(&u[CHAINS..ACTUATED]);
        Ok(o)
    }
}
