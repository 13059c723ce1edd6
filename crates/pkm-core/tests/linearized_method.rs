//! Issue 6: the `linearized` method against tight-tolerance Radau on the paper's
//! experiment, its residual indicator outside its range, and the stepping contract it
//! shares with Radau (state save/restore, step-size changes, input derivatives).

use pkm_core::dynamics::Loads;
use pkm_core::simulation::experiment::{ImpulseExperiment, run};
use pkm_core::simulation::{Simulator, SolverMethod, SolverOptions};

mod common;
use common::model;

fn linearized() -> SolverOptions {
    SolverOptions {
        method: SolverMethod::Linearized,
        ..SolverOptions::default()
    }
}

#[test]
fn paper_experiment_agrees_with_tight_radau_within_1e_3_of_the_peak() {
    let exp = ImpulseExperiment {
        step: 1e-4,
        ..ImpulseExperiment::default()
    };
    let tight = SolverOptions {
        rtol: 1e-10,
        atol: 1e-14,
        ..SolverOptions::default()
    };
    let reference = run(model(), tight, &exp).unwrap();
    let fast = run(model(), linearized(), &exp).unwrap();
    let d0 = reference.outputs[0].tool_dr;
    let mut peak = 0.0f64;
    let mut err = 0.0f64;
    for (r, f) in reference.outputs.iter().zip(&fast.outputs) {
        for ((a, b), z) in r.tool_dr.iter().zip(&f.tool_dr).zip(&d0) {
            peak = peak.max((a - z).abs());
            err = err.max((a - b).abs());
        }
    }
    eprintln!(
        "linearized vs tight Radau: max |Δ tool.dr| = {err:.3e} m, peak {peak:.3e} m ({:.2e})",
        err / peak
    );
    assert!(err < 1e-3 * peak, "{err:e} vs peak {peak:e}");
    let l = fast.linearized.unwrap();
    assert_eq!(l.linearizations, 1, "{l:?}");
    assert_eq!(l.warnings, 0, "{l:?}");
    assert!(fast.warnings.is_empty());
}

#[test]
fn a_large_actuator_force_fires_the_indicator() {
    let mut sim = Simulator::new(model(), linearized(), 0.0).unwrap();
    // 200 N on a slider moves the machine by millimetres against the servo.
    sim.set_inputs(Loads {
        f_d: [200.0, 0.0, 0.0],
        ..Loads::default()
    })
    .unwrap();
    let h = 1e-4;
    let mut warnings = Vec::new();
    for k in 0..300 {
        sim.step(k as f64 * h, h).unwrap();
        warnings.extend(sim.take_warnings());
    }
    let stats = sim.linearized_stats().unwrap();
    eprintln!(
        "large force: {stats:?}; first warning: {:?}",
        warnings.first()
    );
    assert!(!warnings.is_empty(), "{stats:?}");
    assert!(stats.linearizations > 1);
    assert!(warnings[0].contains("radau"), "{}", warnings[0]);
}

#[test]
fn snapshot_restore_is_bitwise_and_serialisable() {
    let mut sim = Simulator::new(model(), linearized(), 0.0).unwrap();
    let h = 1e-4;
    sim.set_inputs(Loads {
        f_tool: [1.0, 1.0, 10.0],
        ..Loads::default()
    })
    .unwrap();
    sim.step(0.0, h).unwrap();
    sim.set_inputs(Loads::default()).unwrap();
    for k in 1..20 {
        sim.step(k as f64 * h, h).unwrap();
    }
    let snap = sim.snapshot();
    let run_to = |s: &mut Simulator| {
        for k in 20..60 {
            s.step(k as f64 * h, h).unwrap();
        }
        s.outputs().unwrap()
    };
    let first = run_to(&mut sim);
    sim.restore(&snap).unwrap();
    let again = run_to(&mut sim);
    assert_eq!(first, again);
    let json = serde_json::to_string(&snap).unwrap();
    let back: pkm_core::simulation::Snapshot = serde_json::from_str(&json).unwrap();
    let mut fresh = Simulator::new(model(), linearized(), 0.0).unwrap();
    fresh.restore(&back).unwrap();
    // serde_json may not round-trip every f64 bit; the result must still agree closely.
    let third = run_to(&mut fresh);
    for k in 0..3 {
        assert!(
            (third.tool_dr[k] - first.tool_dr[k]).abs() < 1e-15,
            "{third:?} vs {first:?}"
        );
    }
    // A radau snapshot is refused by a linearized instance.
    let radau = Simulator::new(model(), SolverOptions::default(), 0.0).unwrap();
    assert!(fresh.restore(&radau.snapshot()).is_err());
}

#[test]
fn step_size_changes_and_input_derivatives() {
    // Mixed steps reach the same state as uniform ones (exact propagators).
    let drive = |steps: &[f64]| {
        let mut sim = Simulator::new(model(), linearized(), 0.0).unwrap();
        sim.set_inputs(Loads {
            f_tool: [0.0, 0.0, 5.0],
            ..Loads::default()
        })
        .unwrap();
        let mut t = 0.0;
        for h in steps {
            sim.step(t, *h).unwrap();
            t += h;
        }
        sim.outputs().unwrap().tool_dr
    };
    let uniform = drive(&[1e-4; 40]);
    let mut mixed = vec![1e-5; 100];
    mixed.extend([1e-4; 30]);
    let b = drive(&mixed);
    for k in 0..3 {
        assert!((uniform[k] - b[k]).abs() < 1e-14, "{uniform:?} vs {b:?}");
    }
    // A ramped load: first-order hold with the derivative is exact; without it the
    // zero-order hold lags.
    let ramp = |with_derivative: bool, h: f64| {
        let mut sim = Simulator::new(model(), linearized(), 0.0).unwrap();
        let n = (4e-3 / h).round() as usize;
        for k in 0..n {
            let t = k as f64 * h;
            sim.set_inputs(Loads {
                f_tool: [0.0, 0.0, 2000.0 * t],
                ..Loads::default()
            })
            .unwrap();
            if with_derivative {
                sim.set_input_derivatives(Loads {
                    f_tool: [0.0, 0.0, 2000.0],
                    ..Loads::default()
                })
                .unwrap();
            }
            sim.step(t, h).unwrap();
        }
        sim.outputs().unwrap().tool_dr[2]
    };
    let fine = ramp(true, 1e-6);
    let foh = ramp(true, 1e-4);
    let zoh = ramp(false, 1e-4);
    eprintln!("ramp: fine {fine:.6e}, with derivatives {foh:.6e}, without {zoh:.6e}");
    assert!(
        (foh - fine).abs() < 1e-3 * (zoh - fine).abs(),
        "{foh} {zoh} {fine}"
    );
}

#[test]
fn setting_the_held_inputs_again_still_drops_a_derivative_and_keeps_the_sign_of_zero() {
    let load = Loads {
        f_tool: [1.0, 0.0, 2.0],
        ..Loads::default()
    };
    let ramp = Loads {
        f_tool: [0.0, 500.0, 0.0],
        ..Loads::default()
    };
    let run = |calls: &dyn Fn(&mut Simulator)| {
        let mut sim = Simulator::new(model(), linearized(), 0.0).unwrap();
        sim.set_inputs(load).unwrap();
        sim.step(0.0, 1e-4).unwrap();
        calls(&mut sim);
        sim.step(1e-4, 1e-4).unwrap();
        sim.outputs().unwrap().tool_dr
    };
    let held = run(&|_| {});
    let again = run(&|s| {
        s.set_input_derivatives(ramp).unwrap();
        s.set_inputs(load).unwrap();
    });
    let ramped = run(&|s| {
        s.set_inputs(load).unwrap();
        s.set_input_derivatives(ramp).unwrap();
    });
    assert_eq!(again, held);
    assert_ne!(ramped, held);
    let mut sim = Simulator::new(model(), linearized(), 0.0).unwrap();
    let minus = Loads {
        f_d: [-0.0, 0.0, 0.0],
        ..Loads::default()
    };
    sim.set_inputs(minus).unwrap();
    assert!(sim.inputs().f_d[0].is_sign_negative());
}
