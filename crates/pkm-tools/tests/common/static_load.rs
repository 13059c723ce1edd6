//! An independent static solve of the machine under a tool load (for the FRF and the
//! workspace-map tests): Newton on the residual Q − h = 0 of the nonlinear model with its
//! own finite-difference Jacobian, from the gravity equilibrium, and the static
//! compliance it gives.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use pkm_core::dynamics::statics::static_deflection;
use pkm_core::dynamics::{Loads, MachineModel};

/// The tooltip at the configuration `q` (forward kinematics from the default guess).
pub fn tooltip(model: &MachineModel, q: &[f64]) -> Vector3<f64> {
    let mut dep = model.mechanism.initial_guess(q);
    model.mechanism.forward(q, &mut dep).unwrap();
    model.mechanism.tooltip(&dep)
}

/// The static equilibrium under gravity and the tool load `f` (N): Newton on the
/// residual Q − h = 0 of the coordinates that are free (all with the servo, q_f with the
/// actuators locked at q0), with its own finite-difference Jacobian, from the gravity
/// equilibrium. Returns the tooltip position.
pub fn loaded_tooltip(model: &MachineModel, free: &[usize], f: [f64; 3]) -> Vector3<f64> {
    let qf = static_deflection(model).unwrap();
    let mut q = model.configuration(&qf);
    let n = model.dofs();
    let zero = vec![0.0; n];
    let loads = Loads {
        f_tool: f,
        ..Default::default()
    };
    let residual = |q: &[f64]| -> DVector<f64> {
        let mut dep = model.mechanism.initial_guess(q);
        let r = model.generalized_force(q, &zero, &loads, &mut dep).unwrap();
        DVector::from_iterator(free.len(), free.iter().map(|&k| r[k]))
    };
    // Jacobian by forward differences (step 1e-7, unlike the linearisation's central
    // 1e-8), at the start point: a modified Newton iteration.
    let r0 = residual(&q);
    let mut jac = DMatrix::zeros(free.len(), free.len());
    for (c, &k) in free.iter().enumerate() {
        let mut qp = q.clone();
        qp[k] += 1e-7;
        jac.set_column(c, &((residual(&qp) - &r0) / 1e-7));
    }
    let lu = jac.lu();
    for _ in 0..60 {
        let r = residual(&q);
        let dq = lu.solve(&r).unwrap();
        for (c, &k) in free.iter().enumerate() {
            q[k] -= dq[c];
        }
        if dq.amax() < 1e-16 {
            break;
        }
    }
    let r = residual(&q);
    assert!(r.amax() < 1e-10, "Newton residual {}", r.amax());
    tooltip(model, &q)
}

/// The static tool-point compliance (m/N; column j the tooltip displacement per unit
/// load along j) of the coordinates `free`, by [`loaded_tooltip`] under ±1 N along x, y,
/// z in turn: the central difference cancels the even-order nonlinearity.
pub fn static_compliance(model: &MachineModel, free: &[usize]) -> Matrix3<f64> {
    let mut g = Matrix3::zeros();
    for j in 0..3 {
        let mut f = [0.0; 3];
        f[j] = 1.0;
        let plus = loaded_tooltip(model, free, f);
        f[j] = -1.0;
        let minus = loaded_tooltip(model, free, f);
        g.set_column(j, &((plus - minus) / 2.0));
    }
    g
}
