//! The machine that moves (README "The machine that moves"): the servo tracking commanded
//! setpoints, the pose-following gravity compensation, and both methods on a motion.

// Tests read best as "the defaults, with one field changed" and index x, y, z.
#![allow(clippy::field_reassign_with_default, clippy::needless_range_loop)]
use pkm_core::dynamics::servo::GravityCompensation;
use pkm_core::dynamics::statics::{gravity_force_at, static_deflection_at};
use pkm_core::dynamics::{MachineModel, MachineParameters};
use pkm_core::simulation::reference::Command;
use pkm_core::simulation::{Simulator, SolverMethod, SolverOptions};

mod common;
use common::model;

/// Damped links (ζ = 0.02), so that the vibration a start excites dies out.
fn damped() -> MachineModel {
    MachineModel::new(MachineParameters {
        damping_zeta: 0.02,
        ..MachineParameters::default()
    })
    .unwrap()
}

fn radau() -> SolverOptions {
    SolverOptions {
        rtol: 1e-8,
        atol: 1e-12,
        ..SolverOptions::default()
    }
}

/// Runs to `stop` in steps of h with the command c(t) and its rate given at every
/// communication point; returns (t, q_a, q_ref) samples of the actuated coordinates.
fn run(
    sim: &mut Simulator,
    stop: f64,
    h: f64,
    c: impl Fn(f64) -> (Command, Command),
) -> Vec<(f64, Vec<f64>)> {
    let n = (stop / h).round() as usize;
    let mut out = Vec::new();
    for k in 0..n {
        let t = k as f64 * h;
        let (v, d) = c(t);
        sim.set_command(v).unwrap();
        sim.set_command_derivatives(d).unwrap();
        sim.step(t, h).unwrap();
        out.push((t + h, sim.coordinates().0[..6].to_vec()));
    }
    out
}

fn joint_ramp(rate: f64, feed_forward: bool) -> impl Fn(f64) -> (Command, Command) {
    move |t| {
        let mut v = Command::default();
        let mut d = Command::default();
        v.joints[3] = rate * t;
        if feed_forward {
            d.joints[3] = rate;
        }
        (v, d)
    }
}

/// The tool commanded along a circle of `radius` from its start, turning at `w` rad/s
/// (counter-clockwise in x, y, starting in +y), with the exact rate.
fn tool_arc(radius: f64, w: f64) -> impl Fn(f64) -> (Command, Command) + Copy {
    move |t| {
        let mut v = Command::default();
        let mut d = Command::default();
        let a = w * t;
        v.tool = [radius * (a.cos() - 1.0), radius * a.sin(), 0.0];
        d.tool = [-radius * w * a.sin(), radius * w * a.cos(), 0.0];
        (v, d)
    }
}

#[test]
fn a_slow_ramp_is_tracked_with_the_lag_kd_v_over_kp_or_none_with_feed_forward() {
    // Slider 1 ramped at 1 mm/s. Without feed-forward the steady lag of a PD servo is
    // Kd v / Kp = 240 / 4e4 · 1e-3 = 6 µm; with the velocity feed-forward it vanishes.
    let m = damped();
    let q0 = m.params.q0;
    let rate = 1e-3;
    let lag = |ff: bool| {
        let mut sim = Simulator::new(m.clone(), radau(), 0.0).unwrap();
        let s = run(&mut sim, 0.2, 1e-3, joint_ramp(rate, ff));
        let (t, q) = s.last().unwrap();
        (q0[3] + rate * t) - q[3]
    };
    let (plain, ff) = (lag(false), lag(true));
    // The setpoint is held over each 1 ms step without its derivative: + v h / 2.
    let expected = m.params.servo.kd_d / m.params.servo.kp_d * rate + rate * 1e-3 / 2.0;
    println!(
        "ramp 1 mm/s: lag without feed-forward {plain:.4e} m (Kd v/Kp = {expected:.4e}), with {ff:.3e} m"
    );
    assert!(
        (plain - expected).abs() < 0.01 * expected,
        "{plain} vs {expected}"
    );
    assert!(ff.abs() < 1e-3 * expected, "{ff}");
}

#[test]
fn gravity_compensation_follows_the_pose_and_the_machine_rests_at_the_commanded_pose() {
    let m = damped();
    let q0 = m.params.q0;
    // τ_g at a pose 3 mm away changes by far more than the grid's extrapolation error.
    let m = MachineModel::new(MachineParameters {
        damping_zeta: 0.05,
        ..MachineParameters::default()
    })
    .unwrap();
    let mut sim = Simulator::new(m.clone(), radau(), 0.0).unwrap();
    let target = [3e-3, -2e-3, 1.5e-3];
    let ramp = 0.03;
    let cmd = |t: f64| {
        let s = (t / ramp).min(1.0);
        let mut v = Command::default();
        let mut d = Command::default();
        for k in 0..3 {
            v.tool[k] = target[k] * s;
            d.tool[k] = if t < ramp { target[k] / ramp } else { 0.0 };
        }
        (v, d)
    };
    run(&mut sim, 0.5, 1e-3, cmd);
    let (q, u) = sim.coordinates();
    let (dq, _) = sim
        .reference()
        .joints(&m, &sim.command(), &Command::default())
        .unwrap();
    let mut q_ref = q0;
    for k in 0..6 {
        q_ref[k] += dq[k];
    }
    // The exact static equilibrium at q_ref: actuators at q_ref, links at q_f*(q_ref).
    let qf = static_deflection_at(&m, &q_ref).unwrap();
    let pose_err = (0..6).map(|k| (q[k] - q_ref[k]).abs()).fold(0.0, f64::max);
    let flex_err = qf
        .iter()
        .zip(&q[6..])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let speed = u.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    // What a constant τ_g(q0) would leave: Kp⁻¹ (τ_g(q_ref) − τ_g(q0)).
    let exact = gravity_force_at(&m, &q_ref).unwrap();
    let stale = (0..6)
        .map(|k| ((exact[k] - m.tau_g[k]) / m.params.servo.kp(k)).abs())
        .fold(0.0, f64::max);
    let clock = std::time::Instant::now();
    let anchored =
        GravityCompensation::exact(&m, GravityCompensation::grid_anchor(&q0, &q_ref, 1e-3))
            .unwrap();
    println!(
        "anchor refresh (exact tau_g and gradient) {:.3} ms",
        clock.elapsed().as_secs_f64() * 1e3
    );
    let approx = anchored.force(&q_ref);
    let grid_err = (0..6)
        .map(|k| (approx[k] - exact[k]).abs())
        .fold(0.0, f64::max);
    let predicted = (0..6)
        .map(|k| ((approx[k] - exact[k]) / m.params.servo.kp(k)).abs())
        .fold(0.0, f64::max);
    println!(
        "at rest at tool.r_cmd = {target:?}: |q_a - q_ref| = {pose_err:.3e}, |q_f - q_f*| = {flex_err:.3e}, \
         |u| = {speed:.3e}; tau_g(q_ref) grid error {grid_err:.3e}; a constant tau_g(q0) would leave {stale:.3e}"
    );
    assert!(stale > 1e-7, "{stale}");
    println!("predicted static offset of the grid error {predicted:.3e}");
    assert!(
        pose_err < 2.0 * predicted + 1e-10,
        "{pose_err} vs {predicted}"
    );
    assert!(pose_err < 0.2 * stale, "{pose_err} vs {stale}");
    assert!(flex_err < 1e-8, "{flex_err}");
    assert!(speed < 1e-5, "{speed}");
}

#[test]
fn both_methods_agree_on_a_commanded_arc() {
    // A quarter circle of radius 2 mm at 10 mm/s (feed 600 mm/min), h = 1e-4 s.
    let m = model();
    let (radius, feed) = (2e-3, 1e-2);
    let w = feed / radius;
    let arc = tool_arc(radius, w);
    let stop = 0.02;
    let mut reference = Simulator::new(
        m.clone(),
        SolverOptions {
            rtol: 1e-10,
            atol: 1e-14,
            ..SolverOptions::default()
        },
        0.0,
    )
    .unwrap();
    let r = run(&mut reference, stop, 1e-4, arc);
    let mut lin = Simulator::new(
        m.clone(),
        SolverOptions {
            method: SolverMethod::Linearized,
            ..SolverOptions::default()
        },
        0.0,
    )
    .unwrap();
    let l = run(&mut lin, stop, 1e-4, arc);
    let mut err: f64 = 0.0;
    let mut lag: f64 = 0.0;
    let q0 = m.params.q0;
    for ((t, a), (_, b)) in r.iter().zip(&l) {
        let (dq, _) = reference
            .reference()
            .joints(&m, &arc(*t).0, &Command::default())
            .unwrap();
        for k in 0..6 {
            err = err.max((a[k] - b[k]).abs());
            lag = lag.max((q0[k] + dq[k] - a[k]).abs());
        }
    }
    let stats = lin.linearized_stats().unwrap();
    println!(
        "arc r = 2 mm at 10 mm/s: max tracking error {lag:.3e}, linearized vs radau {err:.3e}, {} linearisations in {} steps",
        stats.linearizations, stats.steps
    );
    assert!(err < 1e-3 * lag, "{err} vs {lag}");
}

#[test]
fn a_setpoint_outside_the_workspace_is_an_error_and_changes_nothing() {
    let m = model();
    let mut sim = Simulator::new(m, radau(), 0.0).unwrap();
    let mut far = Command::default();
    far.tool = [0.3, 0.0, 0.0];
    let e = sim.set_command(far).unwrap_err().to_string();
    assert!(e.contains("leaves the workspace"), "{e}");
    // A rate that leaves the workspace within the step: refused, the state kept.
    let mut rate = Command::default();
    rate.tool = [300.0, 0.0, 0.0];
    sim.set_command(Command::default()).unwrap();
    sim.set_command_derivatives(rate).unwrap();
    let before = sim.snapshot();
    let e = sim.step(0.0, 1e-3).unwrap_err().to_string();
    assert!(e.contains("leaves the workspace"), "{e}");
    assert_eq!(sim.snapshot().state, before.state);
    let mut nan = Command::default();
    nan.joints[2] = f64::NAN;
    let e = sim.set_command(nan).unwrap_err().to_string();
    assert!(e.contains("q_cmd.theta[3]"), "{e}");
}

/// A setpoint whose inverse kinematics exists but at which the linearized method cannot
/// linearise (carriage 2 turned by −1 rad: the flexible forward kinematics does not
/// converge there): refused, the command as before, and refused again when repeated
/// (found by the call-sequence fuzzer, seed 376: the repeat was accepted).
#[test]
fn a_setpoint_the_linearisation_refuses_leaves_the_command_as_it_was() {
    for method in [SolverMethod::Linearized, SolverMethod::Auto] {
        let options = SolverOptions {
            method,
            ..SolverOptions::default()
        };
        let mut sim = Simulator::new(model(), options, 0.0).unwrap();
        let mut turned = Command::default();
        turned.joints[1] = -1.0;
        for attempt in 0..2 {
            let e = sim.set_command(turned).unwrap_err().to_string();
            assert!(e.contains("did not converge"), "{method:?} {attempt}: {e}");
            assert_eq!(sim.command(), Command::default(), "{method:?} {attempt}");
            assert!(!sim.is_tracking(), "{method:?} {attempt}");
        }
        // A command that can be linearised is taken afterwards.
        let mut ok = Command::default();
        ok.tool = [1e-4, 0.0, 0.0];
        sim.set_command(ok).unwrap();
        sim.step(0.0, 1e-4).unwrap();
        assert_eq!(sim.command(), ok);
    }
}

#[test]
fn a_commanded_run_restores_bit_for_bit() {
    let m = model();
    let (radius, w) = (1e-3, 5.0);
    let arc = tool_arc(radius, w);
    for method in [SolverMethod::Radau, SolverMethod::Linearized] {
        let opts = SolverOptions {
            method,
            ..SolverOptions::default()
        };
        let mut sim = Simulator::new(m.clone(), opts, 0.0).unwrap();
        let h = 1e-4;
        let go = |sim: &mut Simulator, from: usize, to: usize| {
            let mut out = Vec::new();
            for k in from..to {
                let t = k as f64 * h;
                let (v, d) = arc(t);
                sim.set_command(v).unwrap();
                sim.set_command_derivatives(d).unwrap();
                sim.step(t, h).unwrap();
                out.push(sim.coordinates());
            }
            out
        };
        go(&mut sim, 0, 20);
        let snap = sim.snapshot();
        let first = go(&mut sim, 20, 40);
        sim.restore(&snap).unwrap();
        let again = go(&mut sim, 20, 40);
        assert_eq!(first, again, "{method:?}");
    }
}
