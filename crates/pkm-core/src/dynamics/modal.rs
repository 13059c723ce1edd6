//! Linearised modal analysis of the whole machine at an equilibrium (MODEL.md Sec. 5):
//! M = M_s(q*), K = −∂(Q − h)/∂q and C = −∂(Q − h)/∂u at (q*, u = 0) by central
//! differences. With the actuators locked, the q_a rows and columns are removed; with
//! the servo, the full system (Kp in K, Kd in C) gives the closed-loop modes.

use super::model::{Loads, MachineModel};
use super::statics::static_deflection;
use crate::error::{Error, Result};
use crate::mechanism::{ACTUATED, CHAINS};
use crate::numerics::eigen::generalized_symmetric;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// Step of the central differences (m, rad; m/s, rad/s).
const FD_STEP: f64 = 1e-8;

/// How the actuated joints are treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActuatorCondition {
    /// q_a held fixed: only the link modes.
    Locked,
    /// The built-in servo (Kp, Kd) about q0.
    Servo,
}

impl ActuatorCondition {
    /// The coordinates (of n) that move under this condition: q_f with the actuators
    /// locked, all with the servo, which must then be enabled (else the error, with
    /// `without_servo` as its reason).
    pub fn moving_coordinates(
        self,
        model: &MachineModel,
        n: usize,
        without_servo: &str,
    ) -> Result<Vec<usize>> {
        match self {
            ActuatorCondition::Locked => Ok((ACTUATED..n).collect()),
            ActuatorCondition::Servo => {
                if !model.params.servo.enabled {
                    return Err(Error::parameter("servo.enabled", false, without_servo));
                }
                Ok((0..n).collect())
            }
        }
    }
}

/// The rows and columns `keep` of the square matrix m.
pub(crate) fn principal_submatrix(m: &DMatrix<f64>, keep: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(keep.len(), keep.len(), |a, b| m[(keep[a], keep[b])])
}

/// The linearisation at an equilibrium.
#[derive(Debug, Clone)]
pub struct Linearization {
    /// Equilibrium configuration q*.
    pub q: Vec<f64>,
    /// M_s(q*).
    pub mass: DMatrix<f64>,
    /// Tangent stiffness, symmetrised.
    pub stiffness: DMatrix<f64>,
    /// Tangent damping.
    pub damping: DMatrix<f64>,
    /// Largest asymmetry of the raw stiffness, relative to its largest entry.
    pub stiffness_asymmetry: f64,
    /// Tooltip Jacobian at q* (3 × n_u).
    pub tool_jacobian: DMatrix<f64>,
}

/// One mode.
#[derive(Debug, Clone, Serialize)]
pub struct Mode {
    /// Natural frequency (Hz) (undamped, or |λ|/2π of the damped eigenvalue).
    pub frequency_hz: f64,
    /// Damping ratio (0 for the undamped analysis).
    pub damping_ratio: f64,
    /// Fractions of modal kinetic energy: actuated joints, then per link in-plane and
    /// out-of-plane (links 1..3).
    pub energy_actuators: f64,
    /// Per link [in-plane, out-of-plane] shares of the modal kinetic energy.
    pub energy_links: [[f64; 2]; 3],
    /// Dominant kind: "rigid-body", "in-plane link i", "out-of-plane link i", or mixed.
    pub kind: String,
    /// Tooltip displacement of the mass-normalised mode (m per √(kg)·m... per unit modal mass).
    pub tool_participation: f64,
    /// Mode shape in q (mass-normalised, undamped analysis).
    #[serde(skip)]
    pub shape: DVector<f64>,
}

/// The modes of the machine.
#[derive(Debug, Clone, Serialize)]
pub struct MachineModes {
    /// Actuator condition.
    pub condition: ActuatorCondition,
    /// Modes, ascending frequency.
    pub modes: Vec<Mode>,
}

/// Linearises the model about q* = (q0, q_f*) (the static equilibrium), u = 0.
pub fn linearize(model: &MachineModel) -> Result<Linearization> {
    let qf = static_deflection(model)?;
    linearize_at(model, &model.configuration(&qf))
}

/// Linearises about a given configuration (an equilibrium for meaningful results).
pub fn linearize_at(model: &MachineModel, q: &[f64]) -> Result<Linearization> {
    let n = model.dofs();
    let zero = vec![0.0; n];
    let mut dep = model.mechanism.initial_guess(q);
    model.mechanism.forward(q, &mut dep)?;
    let mass = model.mass_matrix(q, &mut dep)?;
    let loads = Loads::default();
    let mut raw = DMatrix::zeros(n, n);
    let mut damping = DMatrix::zeros(n, n);
    for k in 0..n {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[k] += FD_STEP;
        qm[k] -= FD_STEP;
        let mut d = dep;
        let fp = model.generalized_force(&qp, &zero, &loads, &mut d)?;
        let mut d = dep;
        let fm = model.generalized_force(&qm, &zero, &loads, &mut d)?;
        raw.set_column(k, &(-(fp - fm) / (2.0 * FD_STEP)));
        let (mut up, mut um) = (zero.clone(), zero.clone());
        up[k] = FD_STEP;
        um[k] = -FD_STEP;
        let mut d = dep;
        let fp = model.generalized_force(q, &up, &loads, &mut d)?;
        let mut d = dep;
        let fm = model.generalized_force(q, &um, &loads, &mut d)?;
        damping.set_column(k, &(-(fp - fm) / (2.0 * FD_STEP)));
    }
    let stiffness = (&raw + raw.transpose()) * 0.5;
    let stiffness_asymmetry = (&raw - raw.transpose()).amax() / raw.amax().max(f64::MIN_POSITIVE);
    let tool_jacobian = {
        let j = model.tool_jacobian(q, &dep)?;
        DMatrix::from_fn(3, n, |r, c| j[(r, c)])
    };
    Ok(Linearization {
        q: q.to_vec(),
        mass,
        stiffness,
        damping,
        stiffness_asymmetry,
        tool_jacobian,
    })
}

impl Linearization {
    /// Undamped modes for the actuator condition (the servo's stiffness is part of K).
    pub fn modes(
        &self,
        model: &MachineModel,
        condition: ActuatorCondition,
    ) -> Result<MachineModes> {
        let n = self.mass.nrows();
        let keep = condition.moving_coordinates(
            model,
            n,
            "the closed-loop modes need the servo (or lock the actuators)",
        )?;
        let sub = |m: &DMatrix<f64>| principal_submatrix(m, &keep);
        let (ms, ks) = (sub(&self.mass), sub(&self.stiffness));
        let eig = generalized_symmetric(&ks, &ms)?;
        let two_pi = 2.0 * std::f64::consts::PI;
        let mut modes = Vec::with_capacity(keep.len());
        for (c, lambda) in eig.values.iter().enumerate() {
            if *lambda < 0.0 {
                return Err(Error::Numerical(format!(
                    "negative stiffness eigenvalue {lambda:.3e}: the configuration is not a stable equilibrium"
                )));
            }
            let mut shape = DVector::zeros(n);
            for (a, &k) in keep.iter().enumerate() {
                shape[k] = eig.vectors[(a, c)];
            }
            modes.push(self.describe(model, lambda.sqrt() / two_pi, 0.0, shape));
        }
        Ok(MachineModes { condition, modes })
    }

    /// Damped closed-loop modes with the servo: eigenvalues of the first-order system
    /// [[0, I], [−M⁻¹K, −M⁻¹C]]; one mode per complex-conjugate pair (or real pair).
    pub fn damped_modes(&self, model: &MachineModel) -> Result<MachineModes> {
        let undamped = self.modes(model, ActuatorCondition::Servo)?;
        let n = self.mass.nrows();
        let minv = self
            .mass
            .clone()
            .cholesky()
            .ok_or_else(|| Error::Numerical("M_s is not positive definite".into()))?
            .inverse();
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n))
            .copy_from(&DMatrix::identity(n, n));
        a.view_mut((n, 0), (n, n))
            .copy_from(&(-&minv * &self.stiffness));
        a.view_mut((n, n), (n, n))
            .copy_from(&(-&minv * &self.damping));
        let ev = a.complex_eigenvalues();
        let mut pairs: Vec<(f64, f64)> = ev
            .iter()
            .filter(|l| l.im >= 0.0)
            .map(|l| {
                let w = l.norm();
                (
                    w / (2.0 * std::f64::consts::PI),
                    if w > 0.0 { -l.re / w } else { 0.0 },
                )
            })
            .collect();
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
        // Match each undamped mode to the damped eigenvalue of nearest frequency.
        let mut modes = undamped.modes;
        let mut used = vec![false; pairs.len()];
        for m in modes.iter_mut() {
            if let Some((j, p)) =
                pairs
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| !used[*j])
                    .min_by(|a, b| {
                        (a.1.0 - m.frequency_hz)
                            .abs()
                            .total_cmp(&(b.1.0 - m.frequency_hz).abs())
                    })
            {
                used[j] = true;
                m.frequency_hz = p.0;
                m.damping_ratio = p.1;
            }
        }
        modes.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
        Ok(MachineModes {
            condition: ActuatorCondition::Servo,
            modes,
        })
    }

    fn describe(&self, model: &MachineModel, f: f64, zeta: f64, shape: DVector<f64>) -> Mode {
        // Kinetic-energy shares per coordinate group: ½ φ_g·(M φ)_g.
        let mphi = &self.mass * &shape;
        let share = |range: std::ops::Range<usize>| range.map(|k| shape[k] * mphi[k]).sum::<f64>();
        let total: f64 = shape.dot(&mphi);
        let layout = model.layout();
        let mut links = [[0.0; 2]; 3];
        for (i, l) in links.iter_mut().enumerate() {
            let o = model.mechanism.modal_offset(i);
            l[0] = share(o..o + layout.p_in) / total;
            l[1] = share(o + layout.p_in..o + layout.modal()) / total;
        }
        let act = share(0..ACTUATED) / total;
        let mut kind = String::from("rigid-body");
        let mut best = act;
        for (i, l) in links.iter().enumerate() {
            for (d, name) in [(0, "in-plane"), (1, "out-of-plane")] {
                if l[d] > best {
                    best = l[d];
                    kind = format!("{name} link {}", i + 1);
                }
            }
        }
        // Group into the direction when no single link dominates.
        let in_sum: f64 = links.iter().map(|l| l[0]).sum();
        let out_sum: f64 = links.iter().map(|l| l[1]).sum();
        if best < 0.5 && act < 0.5 {
            kind = if in_sum > out_sum {
                "in-plane (links)".into()
            } else {
                "out-of-plane (links)".into()
            };
        }
        let _ = CHAINS;
        let tool = &self.tool_jacobian * &shape;
        Mode {
            frequency_hz: f,
            damping_ratio: zeta,
            energy_actuators: act,
            energy_links: links,
            kind,
            tool_participation: tool.norm(),
            shape,
        }
    }
}

impl MachineModes {
    /// A plain-text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:>4} {:>11} {:>7} {:<24} {:>7} {:>22} {:>12}\n",
            "mode", "f [Hz]", "zeta", "kind", "E_act", "E_in / E_out (links)", "tool [m]"
        );
        for (k, m) in self.modes.iter().enumerate() {
            let e_in: f64 = m.energy_links.iter().map(|l| l[0]).sum();
            let e_out: f64 = m.energy_links.iter().map(|l| l[1]).sum();
            s += &format!(
                "{:>4} {:>11.2} {:>7.4} {:<24} {:>7.3} {:>10.3} / {:<9.3} {:>12.4e}\n",
                k + 1,
                m.frequency_hz,
                m.damping_ratio,
                m.kind,
                m.energy_actuators,
                e_in,
                e_out,
                m.tool_participation
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::params::MachineParameters;

    #[test]
    fn stiffness_is_symmetric_at_the_equilibrium_and_modes_are_sensible() {
        let model = MachineModel::new(MachineParameters::default()).unwrap();
        let lin = linearize(&model).unwrap();
        assert!(
            lin.stiffness_asymmetry < 1e-6,
            "{}",
            lin.stiffness_asymmetry
        );
        let locked = lin.modes(&model, ActuatorCondition::Locked).unwrap();
        assert_eq!(locked.modes.len(), 12);
        // The lowest locked modes are out-of-plane link modes, below the single-link
        // fixed-mass frequency (176 Hz at r = 0.33, E = 205 GPa): in the machine the
        // links also swing about their revolute joints, adding tip inertia.
        let f1 = locked.modes[0].frequency_hz;
        assert!(f1 > 50.0 && f1 < 176.0, "{f1}");
        assert!(
            locked.modes[0].kind.contains("out-of-plane"),
            "{}",
            locked.table()
        );
        let servo = lin.damped_modes(&model).unwrap();
        let rigid: Vec<&Mode> = servo
            .modes
            .iter()
            .filter(|m| m.kind == "rigid-body")
            .collect();
        assert_eq!(rigid.len(), 6, "{}", servo.table());
        for m in rigid {
            // FMU.md: the servo defaults put the rigid-body modes near 34–37 Hz, ζ ≈ 0.7.
            assert!(
                m.frequency_hz > 25.0 && m.frequency_hz < 50.0,
                "{}",
                servo.table()
            );
            assert!(
                m.damping_ratio > 0.4 && m.damping_ratio < 1.0,
                "{}",
                servo.table()
            );
        }
    }
}
