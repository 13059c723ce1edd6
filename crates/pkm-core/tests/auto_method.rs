//! Issue 10 (B): `solver.method = auto` against Radau at rtol 1e-10 on the paper's
//! impulse, the 400 Hz milling load and a 200 N slider force (the chattering cut is in
//! tests/fmpy/test_auto.py); a switch inside a communication step; snapshots across a
//! switch, bit for bit. Its speed against the two methods is `pkm bench-linearized`'s
//! (never a timed test).

use pkm_core::dynamics::Loads;
use pkm_core::simulation::auto::{ActiveMethod, SwitchReason};
use pkm_core::simulation::{Simulator, SolverMethod, SolverOptions};

mod common;
use common::{model, options};

fn tight() -> SolverOptions {
    SolverOptions {
        rtol: 1e-10,
        atol: 1e-14,
        ..SolverOptions::default()
    }
}

/// A load history: (value, derivative) at t.
type Load = dyn Fn(f64) -> (Loads, Loads);

/// The tooltip (`tool.r`) at every communication point of steps h to `stop` under
/// `load(t)` (value, derivative), and the simulator at the end.
fn run(opts: SolverOptions, h: f64, stop: f64, load: &Load) -> (Vec<[f64; 3]>, Simulator) {
    let mut sim = Simulator::new(model(), opts, 0.0).unwrap();
    let n = (stop / h).round() as usize;
    let mut out = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = k as f64 * h;
        let (w, wd) = load(t);
        sim.set_inputs(w).unwrap();
        sim.set_input_derivatives(wd).unwrap();
        out.push(sim.outputs().unwrap().tool_r);
        if k < n {
            sim.step(t, (k + 1) as f64 * h - t).unwrap();
        }
    }
    (out, sim)
}

/// max |Δ| / peak |r − r(0)| of the reference.
fn relative_error(run: &[[f64; 3]], reference: &[[f64; 3]]) -> f64 {
    let r0 = reference[0];
    let (mut err, mut peak) = (0.0f64, 0.0f64);
    for (a, r) in run.iter().zip(reference) {
        for k in 0..3 {
            err = err.max((a[k] - r[k]).abs());
            peak = peak.max((r[k] - r0[k]).abs());
        }
    }
    err / peak
}

fn tool(f: [f64; 3]) -> Loads {
    Loads {
        f_tool: f,
        ..Loads::default()
    }
}

fn pulse(t: f64) -> (Loads, Loads) {
    let on = (0.01 - 1e-12..0.0101 - 1e-12).contains(&t);
    (
        tool(if on { [1.0, 1.0, 10.0] } else { [0.0; 3] }),
        Loads::default(),
    )
}

fn milling(t: f64) -> (Loads, Loads) {
    let w = 2.0 * std::f64::consts::PI * 400.0;
    let amp = [5.0, 3.0, 2.0];
    let s = 0.5 * (1.0 - (w * t).cos());
    let ds = 0.5 * w * (w * t).sin();
    (tool(amp.map(|a| a * s)), tool(amp.map(|a| a * ds)))
}

fn slider(_t: f64) -> (Loads, Loads) {
    (
        Loads {
            f_d: [200.0, 0.0, 0.0],
            ..Loads::default()
        },
        Loads::default(),
    )
}

#[test]
fn auto_agrees_with_tight_radau_on_the_impulse_the_milling_load_and_a_slider_force() {
    let cases: [(&str, &Load, f64, f64); 3] = [
        ("paper impulse", &pulse, 1e-4, 0.03),
        ("milling 400 Hz", &milling, 1e-4, 0.02),
        ("slider 200 N", &slider, 1e-4, 0.03),
    ];
    for (name, load, h, stop) in cases {
        let (reference, _) = run(tight(), h, stop, load);
        let (lin, _) = run(options(SolverMethod::Linearized), h, stop, load);
        let (auto, sim) = run(options(SolverMethod::Auto), h, stop, load);
        let (e_lin, e_auto) = (
            relative_error(&lin, &reference),
            relative_error(&auto, &reference),
        );
        let a = sim.auto_state().unwrap();
        eprintln!(
            "{name}: auto {e_auto:.2e}, linearized {e_lin:.2e} of the peak; {} switches, active {:?}",
            a.switches, a.active
        );
        assert!(e_auto <= 1e-3, "{name}: auto {e_auto:e}");
        if name == "slider 200 N" {
            // Re-linearising every few steps costs more than radau: auto switches.
            assert!(a.switches >= 1, "{name}: {a:?}");
        } else {
            // Vibration about a pose: one linearisation, never radau.
            assert_eq!(a.switches, 0, "{name}: {a:?}");
            assert_eq!(e_auto, e_lin, "{name}");
        }
    }
}

/// 200 N on a slider for 2 ms, then nothing: the machine moves, then rings down.
fn kick(t: f64) -> (Loads, Loads) {
    let f = if t < 2e-3 - 1e-12 { 200.0 } else { 0.0 };
    (
        Loads {
            f_d: [f, 0.0, 0.0],
            ..Loads::default()
        },
        Loads::default(),
    )
}

#[test]
fn auto_switches_inside_a_communication_step_and_snapshots_replay_across_switches() {
    // Steps of 1e-4 while the slider is pushed (auto goes to radau), then steps of
    // 2e-3: the return to the linearized method falls inside one of them.
    let mut sim = Simulator::new(model(), options(SolverMethod::Auto), 0.0).unwrap();
    let mut t = 0.0;
    let mut snapshot = None;
    let mut events = Vec::new();
    let mut trace = Vec::new();
    while t < 0.1 - 1e-12 {
        let h = if t < 3e-3 - 1e-12 { 1e-4 } else { 2e-3 };
        if snapshot.is_none() && t > 1e-3 {
            snapshot = Some((t, sim.snapshot()));
        }
        sim.set_inputs(kick(t).0).unwrap();
        sim.step(t, h).unwrap();
        t += h;
        events.extend(sim.take_events());
        let (q, u) = sim.coordinates();
        trace.push((t, q, u));
    }
    eprintln!("{events:#?}");
    let a = sim.auto_state().unwrap().clone();
    assert_eq!(a.active, ActiveMethod::Linearized, "{a:?}");
    assert_eq!(a.reason, SwitchReason::Settled);
    assert!(a.switches >= 2, "{a:?}");
    let back = events
        .iter()
        .rfind(|e| e.contains("switches to linearized"))
        .expect("an event of the switch back");
    // "t = 0.0xxxxxxxx s: ..." between two communication points of 2e-3.
    let t_switch: f64 = back[4..back.find(" s:").unwrap()].parse().unwrap();
    let k = (t_switch - 3e-3) / 2e-3;
    assert!(
        (k - k.round()).abs() > 1e-3,
        "the switch at {t_switch} is at a communication point"
    );
    // Restore the snapshot from before the first switch and replay: bit for bit.
    let (t0, snap) = snapshot.unwrap();
    sim.restore(&snap).unwrap();
    let mut t = t0;
    let mut replay = Vec::new();
    while t < 0.1 - 1e-12 {
        let h = if t < 3e-3 - 1e-12 { 1e-4 } else { 2e-3 };
        sim.set_inputs(kick(t).0).unwrap();
        sim.step(t, h).unwrap();
        t += h;
        let (q, u) = sim.coordinates();
        replay.push((t, q, u));
    }
    let tail = &trace[trace.len() - replay.len()..];
    assert_eq!(tail, &replay[..]);
    assert_eq!(sim.auto_state().unwrap(), &a);
    // Against tight radau at every communication point, relative to the peak motion.
    let drive = |opts: SolverOptions| {
        let mut sim = Simulator::new(model(), opts, 0.0).unwrap();
        let (mut t, mut out) = (0.0, vec![sim.outputs().unwrap().tool_r]);
        while t < 0.1 - 1e-12 {
            let h = if t < 3e-3 - 1e-12 { 1e-4 } else { 2e-3 };
            sim.set_inputs(kick(t).0).unwrap();
            sim.step(t, h).unwrap();
            t += h;
            out.push(sim.outputs().unwrap().tool_r);
        }
        out
    };
    let err = relative_error(&drive(options(SolverMethod::Auto)), &drive(tight()));
    eprintln!("auto against tight radau: {err:.2e} of the peak motion");
    assert!(err <= 1e-3, "{err:e}");
}
