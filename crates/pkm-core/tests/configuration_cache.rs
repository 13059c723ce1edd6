//! Issue 10 (A): the right-hand side and the outputs are functions of (t, state, inputs)
//! alone. The forward kinematics starts from an anchor that depends on q only
//! (`mechanism::anchors`), and the configuration cache keyed on q returns what a fresh
//! evaluation computes, so reading outputs never changes a trajectory.

use pkm_core::dynamics::Loads;
use pkm_core::mechanism::ACTUATED;
use pkm_core::simulation::{Simulator, SolverMethod};

mod common;
use common::{model, options};

/// The coordinates after each of `steps` steps of h under `load` (applied from the
/// second step), reading all outputs `reads` times after every step.
fn trajectory(
    method: SolverMethod,
    load: Loads,
    steps: usize,
    h: f64,
    reads: usize,
) -> Vec<Vec<f64>> {
    let mut sim = Simulator::new(model(), options(method), 0.0).unwrap();
    let mut out = Vec::new();
    for k in 0..steps {
        if k == 1 {
            sim.set_inputs(load).unwrap();
        }
        for _ in 0..reads {
            sim.outputs().unwrap();
        }
        sim.step(k as f64 * h, h).unwrap();
        let (q, u) = sim.coordinates();
        out.push(q.into_iter().chain(u).collect());
    }
    out
}

fn assert_bitwise(a: &[Vec<f64>], b: &[Vec<f64>], what: &str) {
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        let same = x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits());
        assert!(same, "{what}: step {k} differs: {x:?} vs {y:?}");
    }
}

#[test]
fn outputs_read_every_step_or_never_give_identical_trajectories_radau() {
    // A tool load (vibration about q0) and a slider force that moves the machine across
    // several anchor cells.
    for (load, steps) in [
        (
            Loads {
                f_tool: [1.0, 1.0, 10.0],
                ..Loads::default()
            },
            20,
        ),
        (
            Loads {
                f_d: [200.0, 0.0, 0.0],
                ..Loads::default()
            },
            30,
        ),
    ] {
        let never = trajectory(SolverMethod::Radau, load, steps, 2e-4, 0);
        let every = trajectory(SolverMethod::Radau, load, steps, 2e-4, 1);
        let thrice = trajectory(SolverMethod::Radau, load, steps, 2e-4, 3);
        assert_bitwise(&never, &every, "radau, read every step");
        assert_bitwise(&never, &thrice, "radau, read three times per step");
    }
}

#[test]
fn outputs_read_every_step_or_never_give_identical_trajectories_linearized() {
    for load in [
        Loads {
            f_tool: [1.0, 1.0, 10.0],
            ..Loads::default()
        },
        // Re-linearises as it moves: the linearisations must not see the reads either.
        Loads {
            f_d: [200.0, 0.0, 0.0],
            ..Loads::default()
        },
    ] {
        let never = trajectory(SolverMethod::Linearized, load, 200, 1e-4, 0);
        let every = trajectory(SolverMethod::Linearized, load, 200, 1e-4, 1);
        assert_bitwise(&never, &every, "linearized, read every step");
    }
}

#[test]
fn the_cache_agrees_with_a_fresh_evaluation_and_an_independent_start() {
    let model = model();
    let n = model.dofs();
    let mut q = model.params.q0.to_vec();
    q[0] += 2.3e-3;
    q[4] -= 0.7e-3;
    for k in ACTUATED..n {
        q.push(3e-6 * ((k as f64) * 1.3).sin());
    }
    let u: Vec<f64> = (0..n).map(|k| 0.01 * ((k as f64) * 0.9).cos()).collect();
    let loads = Loads {
        f_tool: [3.0, -2.0, 5.0],
        ..Loads::default()
    };
    let eval = |ws: &mut pkm_core::dynamics::Workspace, dep_in| {
        let mut dep = dep_in;
        let mut ud = vec![0.0; n];
        let m = model
            .accelerations(&q, &u, &loads, &mut dep, ws, &mut ud)
            .unwrap();
        (ud, dep, m)
    };
    // A workspace that evaluated elsewhere first (its caches hold another q and other
    // anchors), with a nonsense warm start: bit for bit the fresh evaluation.
    let guess = model.mechanism.initial_guess(&q);
    let mut used = model.workspace();
    let mut elsewhere = q.clone();
    elsewhere[3] += 4e-3;
    let mut d = guess;
    let mut ud = vec![0.0; n];
    model
        .accelerations(&elsewhere, &u, &loads, &mut d, &mut used, &mut ud)
        .unwrap();
    let mut far = guess;
    far.phi = [0.3, 1.2, 0.9];
    let cached = eval(&mut used, far);
    let again = eval(&mut used, guess);
    let fresh = eval(&mut model.workspace(), guess);
    for (a, b) in [(&cached, &fresh), (&again, &fresh)] {
        assert_eq!(a.0, b.0, "accelerations");
        assert_eq!(a.1, b.1, "pose");
        assert_eq!(a.2, b.2, "dependent rates and accelerations");
    }
    // Independent: Newton from the default guess, the mass matrix and forces of a
    // separate assembly, solved by nalgebra.
    let mut dep = model.mechanism.initial_guess(&q);
    model.mechanism.forward(&q, &mut dep).unwrap();
    assert!((dep.position - fresh.1.position).amax() < 1e-14);
    let mass = model.mass_matrix(&q, &mut dep.clone()).unwrap();
    let force = model
        .generalized_force(&q, &u, &loads, &mut dep.clone())
        .unwrap();
    let ud = mass.cholesky().unwrap().solve(&force);
    let scale = ud.amax();
    for (a, b) in ud.iter().zip(&fresh.0) {
        assert!((a - b).abs() < 1e-10 * scale, "{a} vs {b}");
    }
    // The rigid pose of tool.dr against Newton from the default guess.
    let rigid = model.rigid_pose(&q, &mut used).unwrap();
    let r_ref = model.rigid.forward_from_guess(&q[..ACTUATED]).unwrap();
    assert!((rigid.position - r_ref.position).amax() < 1e-14);
    assert!(rigid.orientation.angle_to(&r_ref.orientation) < 1e-14);
}
