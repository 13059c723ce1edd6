//! Static equilibrium at q0: the links' deflection under gravity (MODEL.md Sec. 5,
//! "q_f0 = static equilibrium") and the servo's constant generalized force τ_g that
//! makes (q0, q_f*) an equilibrium (FMU.md `servo.*`).

use super::model::{Loads, MachineModel};
use super::servo::ServoTarget;
use crate::error::{Error, Result};
use crate::mechanism::ACTUATED;
use nalgebra::DVector;

/// Fixed-point iterations allowed for the static deflection.
const MAX_ITERATIONS: usize = 100;

/// The modal coordinates q_f* with Q_f(q0, q_f*) = K_f q_f* (links at rest under gravity
/// with the actuators held at q0), by the fixed-point iteration q_f ← K_f⁻¹ Q_f(q_f),
/// which contracts fast because gravity depends only weakly on the deflection.
pub fn static_deflection(model: &MachineModel) -> Result<Vec<f64>> {
    static_deflection_at(model, &model.params.q0)
}

/// The static deflection q_f* of [`static_deflection`] with the actuators held at `q_a`.
pub fn static_deflection_at(model: &MachineModel, q_a: &[f64; ACTUATED]) -> Result<Vec<f64>> {
    let n = model.dofs();
    let nf = model.layout().modal();
    let zero = vec![0.0; n];
    let chol =
        model.link_stiffness().clone().cholesky().ok_or_else(|| {
            Error::Numerical("link stiffness K_f is not positive definite".into())
        })?;
    let mut q = q_a.to_vec();
    q.extend(std::iter::repeat_n(0.0, n - ACTUATED));
    let mut dep = model.mechanism.initial_guess(&q);
    for _ in 0..MAX_ITERATIONS {
        let f = model.generalized_force(&q, &zero, &Loads::default(), &mut dep)?;
        let mut change = 0.0f64;
        let mut size = 0.0f64;
        for i in 0..3 {
            let o = model.mechanism.modal_offset(i);
            // f_f = Q_f − K q_f  ⇒  q_f + K⁻¹ f_f = K⁻¹ Q_f.
            let step = chol.solve(&DVector::from_column_slice(&f.as_slice()[o..o + nf]));
            if step.iter().any(|s| !s.is_finite()) {
                return Err(Error::Numerical(
                    "static deflection under gravity: non-finite iterate".into(),
                ));
            }
            for (k, s) in step.iter().enumerate() {
                q[o + k] += s;
                change = change.max(s.abs());
                size = size.max(q[o + k].abs());
            }
        }
        // Round-off floor of the iteration is a few ulp of the deflection.
        if change <= 1e-13 * size.max(1e-12) {
            return Ok(q[ACTUATED..].to_vec());
        }
    }
    Err(Error::Numerical(
        "static deflection under gravity did not converge".into(),
    ))
}

/// τ_g = −Q_a(q0, q_f*, u = 0): the constant actuator force that holds the machine at
/// q0 with the links at their static deflection.
pub fn servo_gravity_force(model: &MachineModel) -> Result<[f64; ACTUATED]> {
    gravity_force_at(model, &model.params.q0)
}

/// τ_g(q_a) = −Q_a(q_a, q_f*(q_a), u = 0) without the servo: the actuator force that holds
/// the machine at rest at q_a with the links at their static deflection there (the
/// gravity compensation of a moving setpoint, `dynamics::servo`).
pub fn gravity_force_at(model: &MachineModel, q_a: &[f64; ACTUATED]) -> Result<[f64; ACTUATED]> {
    let qf = static_deflection_at(model, q_a)?;
    let mut q = q_a.to_vec();
    q.extend_from_slice(&qf);
    let zero = vec![0.0; model.dofs()];
    let mut dep = model.mechanism.initial_guess(&q);
    // The servo aimed at q_a itself with no feed-forward contributes Kp·0 − Kd·0 + 0.
    let target = ServoTarget {
        q: *q_a,
        q_dot: [0.0; ACTUATED],
        tau_g: [0.0; ACTUATED],
    };
    let f = model.generalized_force_with(&q, &zero, &Loads::default(), &target, &mut dep)?;
    let mut tau = [0.0; ACTUATED];
    for (k, t) in tau.iter_mut().enumerate() {
        *t = 0.0 - f[k];
    }
    Ok(tau)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::params::MachineParameters;

    #[test]
    fn static_start_is_an_equilibrium() {
        let model = MachineModel::new(MachineParameters::default()).unwrap();
        let qf = static_deflection(&model).unwrap();
        let q = model.configuration(&qf);
        let n = model.dofs();
        let mut dep = model.mechanism.initial_guess(&q);
        let mut ws = model.workspace();
        let mut udot = vec![0.0; n];
        model
            .accelerations(
                &q,
                &vec![0.0; n],
                &Loads::default(),
                &mut dep,
                &mut ws,
                &mut udot,
            )
            .unwrap();
        for (k, a) in udot.iter().enumerate() {
            assert!(a.abs() < 1e-9, "u_dot[{k}] = {a}");
        }
        // The static deflection is of the order of a micrometre (MODEL.md Sec. 6).
        let amax = qf.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(amax > 1e-8 && amax < 1e-5, "{amax}");
    }
}
