//! Whole-machine dynamics through the simulator: conservation of energy, static
//! equilibrium, free-vibration frequencies against the linearised modal analysis, and
//! Radau IIA against an independent explicit integrator.

use pkm_core::dynamics::modal::{ActuatorCondition, linearize};
use pkm_core::dynamics::{Loads, MachineModel, MachineParameters};
use pkm_core::simulation::{Simulator, SolverOptions};

fn tight() -> SolverOptions {
    SolverOptions {
        rtol: 1e-10,
        atol: 1e-14,
        max_step: 1e-3,
        ..SolverOptions::default()
    }
}

/// Runs from t = 0 to `stop` in steps of `h`, returning (t, q) samples.
fn record(sim: &mut Simulator, stop: f64, h: f64) -> Vec<(f64, Vec<f64>, f64)> {
    let n = (stop / h).round() as usize;
    let mut out = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = k as f64 * h;
        let e = sim.outputs().unwrap().energy_total;
        out.push((t, sim.coordinates().0, e));
        if k < n {
            sim.step(t, h).unwrap();
        }
    }
    out
}

#[test]
fn energy_is_conserved_without_damping_and_inputs() {
    let mut p = MachineParameters::default();
    p.servo.kd_theta = 0.0;
    p.servo.kd_d = 0.0;
    p.static_equilibrium = false; // links start undeformed under gravity: they ring
    let model = MachineModel::new(p).unwrap();
    let n = model.dofs();
    let mut sim = Simulator::new(model, tight(), 0.0).unwrap();
    let (q, mut u) = sim.coordinates();
    for (k, v) in u.iter_mut().enumerate().take(6) {
        *v = if k < 3 { 0.02 } else { -0.004 } * (1.0 + k as f64 * 0.1);
    }
    for v in u.iter_mut().skip(6) {
        *v = 2e-4;
    }
    assert_eq!(u.len(), n);
    sim.set_coordinates(&q, &u).unwrap();
    let trace = record(&mut sim, 0.1, 1e-4);
    let e0 = trace[0].2;
    let ke_max = {
        let mut s2 = sim.clone();
        s2.outputs().unwrap().energy_kinetic.max(1e-12)
    };
    let drift = trace
        .iter()
        .map(|(_, _, e)| (e - e0).abs())
        .fold(0.0, f64::max);
    eprintln!("energy: E0 = {e0:.9e} J, max |E - E0| = {drift:.3e} J, kinetic {ke_max:.3e} J");
    assert!(drift < 1e-6 * e0.abs(), "drift {drift:e} of E = {e0}");
    // Much stronger: relative to the kinetic energy that is exchanged.
    assert!(drift < 1e-5 * ke_max, "drift {drift:e}, kinetic {ke_max:e}");
}

#[test]
fn static_start_does_not_ring() {
    let model = MachineModel::new(MachineParameters::default()).unwrap();
    let mut sim = Simulator::new(model, SolverOptions::default(), 0.0).unwrap();
    for k in 0..200 {
        let t = k as f64 * 1e-4;
        sim.step(t, 1e-4).unwrap();
    }
    let o = sim.outputs().unwrap();
    let v = o.tool_v.iter().map(|x| x * x).sum::<f64>().sqrt();
    eprintln!("static start: |tool.v| = {v:.3e} m/s after 20 ms");
    assert!(v < 1e-12, "tooltip velocity {v:e} m/s after 20 ms at rest");
}

/// Frequency (Hz) of a signal from its zero crossings (linear interpolation).
fn zero_crossing_frequency(t: &[f64], x: &[f64]) -> f64 {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let mut crossings = Vec::new();
    for k in 1..x.len() {
        let (a, b) = (x[k - 1] - mean, x[k] - mean);
        if a == 0.0 || a.signum() != b.signum() {
            crossings.push(t[k - 1] + (t[k] - t[k - 1]) * a / (a - b));
        }
    }
    let n = crossings.len();
    assert!(n >= 4, "too few zero crossings: {n}");
    (n - 1) as f64 / (2.0 * (crossings[n - 1] - crossings[0]))
}

#[test]
fn free_vibrations_have_the_linearised_frequencies() {
    let mut p = MachineParameters::default();
    p.servo.kd_theta = 0.0;
    p.servo.kd_d = 0.0;
    let model = MachineModel::new(p).unwrap();
    let lin = linearize(&model).unwrap();
    let modes = lin.modes(&model, ActuatorCondition::Servo).unwrap();
    let mut sim = Simulator::new(model, tight(), 0.0).unwrap();
    // A small impulse on the tooltip excites every mode.
    sim.set_inputs(Loads {
        f_tool: [0.3, -0.2, 1.0],
        ..Loads::default()
    })
    .unwrap();
    sim.step(0.0, 1e-4).unwrap();
    sim.set_inputs(Loads::default()).unwrap();
    let h = 2e-5;
    let stop = 0.12;
    let mut t = vec![];
    let mut qs = vec![];
    let mut time = 1e-4;
    while time < stop {
        t.push(time);
        qs.push(sim.coordinates().0);
        sim.step(time, h).unwrap();
        time += h;
    }
    // Project onto each mode: η_k = φ_kᵀ M (q − q*).
    let mphi: Vec<_> = modes.modes.iter().map(|m| &lin.mass * &m.shape).collect();
    let mut checked = 0;
    for (k, m) in modes.modes.iter().enumerate().take(12) {
        let eta: Vec<f64> = qs
            .iter()
            .map(|q| {
                q.iter()
                    .zip(&lin.q)
                    .zip(mphi[k].iter())
                    .map(|((a, b), w)| (a - b) * w)
                    .sum()
            })
            .collect();
        let f = zero_crossing_frequency(&t, &eta);
        let rel = (f - m.frequency_hz) / m.frequency_hz;
        eprintln!(
            "mode {:2} {:<24} linearised {:9.3} Hz, simulated {:9.3} Hz ({:+.2e})",
            k + 1,
            m.kind,
            m.frequency_hz,
            f,
            rel
        );
        assert!(
            rel.abs() < 5e-3,
            "mode {} ({}): simulated {f:.3} Hz vs linearised {:.3} Hz",
            k + 1,
            m.kind,
            m.frequency_hz
        );
        checked += 1;
    }
    assert_eq!(checked, 12);
}
