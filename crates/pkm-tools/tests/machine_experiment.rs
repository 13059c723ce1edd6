//! The paper's experiment and the whole-machine model against independent checks:
//! Radau IIA against DOP853 on the machine, the tooltip Jacobian against finite
//! differences, the paper's trends (Sec. 4.3), and bad input.

use pkm_core::Error;
use pkm_core::dynamics::modal::{ActuatorCondition, linearize};
use pkm_core::dynamics::{Loads, MachineModel, MachineParameters, ShapeChoice};
use pkm_core::integrator::{Dop853, Radau5, RadauOptions};
use pkm_core::link::ShapeSet;
use pkm_core::simulation::experiment::{ImpulseExperiment, run};
use pkm_core::simulation::ode::MachineOde;
use pkm_core::simulation::{InputSignal, Simulator, SolverOptions};
use pkm_tools::report::peak_to_peak;

#[test]
fn radau_agrees_with_an_independent_explicit_integrator_on_the_machine() {
    let model = MachineModel::new(MachineParameters::default()).unwrap();
    let n = model.dofs();
    let sim = Simulator::new(model.clone(), SolverOptions::default(), 0.0).unwrap();
    let (q, _) = sim.coordinates();
    let mut y0 = vec![0.0; 2 * n];
    y0[6..n].copy_from_slice(&q[6..]);
    let inputs = InputSignal {
        value: Loads {
            f_tool: [1.0, 1.0, 10.0],
            ..Loads::default()
        },
        ..InputSignal::default()
    };
    let quiet = InputSignal::default();
    let opts = RadauOptions::with_tolerances(1e-11, 1e-15);
    let mut results = Vec::new();
    for explicit in [false, true] {
        let mut ws = model.workspace();
        let mut dep = model.mechanism.initial_guess(&q);
        let mut y = y0.clone();
        let mut t = 0.0;
        let mut radau = Radau5::new(2 * n, opts.clone()).unwrap();
        let mut dop = Dop853::new(2 * n, opts.clone()).unwrap();
        for (sig, t_end) in [(&inputs, 1e-4), (&quiet, 0.01)] {
            let mut ode = MachineOde::new(&model, &mut ws, &mut dep, sig);
            if explicit {
                dop.integrate(&mut ode, &mut t, &mut y, t_end).unwrap();
            } else {
                radau.integrate(&mut ode, &mut t, &mut y, t_end).unwrap();
            }
        }
        results.push(y);
    }
    // Modal coordinates are ~1e-7 m: agreement to 1e-12 m is 1e-5 of the motion.
    let dq = results[0][..n]
        .iter()
        .zip(&results[1][..n])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let scale = results[0][6..n].iter().map(|v| v.abs()).fold(0.0, f64::max);
    eprintln!("Radau vs DOP853 after 10 ms: max |dq| = {dq:.3e} (modal scale {scale:.3e})");
    assert!(dq < 1e-5 * scale, "{dq:e} vs {scale:e}");
}

#[test]
fn tool_jacobian_matches_finite_differences() {
    let model = MachineModel::new(MachineParameters::default()).unwrap();
    let n = model.dofs();
    let mut q = model.params.q0.to_vec();
    q.extend((0..n - 6).map(|k| 3e-5 * (k as f64 + 1.0).sin()));
    let mut dep = model.mechanism.initial_guess(&q);
    model.mechanism.forward(&q, &mut dep).unwrap();
    let j = model.tool_jacobian(&q, &dep).unwrap();
    let h = 1e-7;
    for k in 0..n {
        let tip = |s: f64| {
            let mut qq = q.clone();
            qq[k] += s;
            let mut d = dep;
            model.mechanism.forward(&qq, &mut d).unwrap();
            model.mechanism.tooltip(&d)
        };
        let fd = (tip(h) - tip(-h)) / (2.0 * h);
        assert!(
            (fd - j.column(k)).amax() < 1e-7,
            "column {k}: {fd} vs {}",
            j.column(k)
        );
    }
}

fn first_locked_mode(r: f64) -> f64 {
    let mut p = MachineParameters::default();
    p.set_mass_ratio(r);
    let model = MachineModel::new(p).unwrap();
    let lin = linearize(&model).unwrap();
    lin.modes(&model, ActuatorCondition::Locked).unwrap().modes[0].frequency_hz
}

fn experiment(r: f64, out: Option<&str>, inp: Option<&str>, stop: f64) -> [f64; 3] {
    let mut p = MachineParameters::default();
    p.set_mass_ratio(r);
    if let Some(s) = out {
        p.out_of_plane = ShapeChoice::Set(ShapeSet::parse(s).unwrap());
    }
    if let Some(s) = inp {
        p.in_plane = ShapeChoice::Set(ShapeSet::parse(s).unwrap());
    }
    let exp = ImpulseExperiment {
        stop,
        step: 2e-5,
        ..ImpulseExperiment::default()
    };
    let res = run(
        MachineModel::new(p).unwrap(),
        SolverOptions::default(),
        &exp,
    )
    .unwrap();
    peak_to_peak(&res, exp.start)
}

#[test]
fn paper_trends_of_section_4_3() {
    // Frequency falls with the mass ratio.
    let f: Vec<f64> = [1.0 / 300.0, 2.0 / 3.0, 50.0]
        .iter()
        .map(|r| first_locked_mode(*r))
        .collect();
    eprintln!("first locked mode: {f:?} Hz");
    assert!(f[0] > f[1] && f[1] > f[2], "{f:?}");
    // Fixed-free under-predicts the amplitude against fixed-mass (Table 3, set 1(b)).
    let ff = experiment(2.0 / 3.0, Some("fixed-free:1,fixed-mass:2"), None, 0.03);
    let fm = experiment(2.0 / 3.0, Some("fixed-mass:1,fixed-mass:2"), None, 0.03);
    eprintln!("r = 2/3 peak-to-peak: fixed-free {ff:?}, fixed-mass {fm:?}");
    for k in 0..2 {
        assert!(ff[k] < fm[k], "axis {k}: {} vs {}", ff[k], fm[k]);
    }
    // In-plane shapes contribute little: changing them moves the response by < 1%.
    let pm = experiment(1.0 / 300.0, None, Some("pinned-mass:1,pinned-mass:2"), 0.03);
    let pp = experiment(
        1.0 / 300.0,
        None,
        Some("pinned-pinned:1,pinned-pinned:2"),
        0.03,
    );
    eprintln!("r = 1/300 peak-to-peak: pinned-mass {pm:?}, pinned-pinned {pp:?}");
    for k in 0..3 {
        assert!(
            (pm[k] - pp[k]).abs() < 0.01 * pp[k],
            "axis {k}: {} vs {}",
            pm[k],
            pp[k]
        );
    }
}

#[test]
fn bad_input_is_an_error_naming_the_cause() {
    // A pose out of reach.
    let mut p = MachineParameters::default();
    p.q0[5] = 0.6;
    match MachineModel::new(p) {
        Err(Error::Kinematics(m)) => assert!(m.contains("q_a"), "{m}"),
        other => panic!("expected a kinematics error, got {other:?}"),
    }
    // Modes out of range.
    let p = MachineParameters {
        modes: 0,
        ..Default::default()
    };
    assert!(
        MachineModel::new(p)
            .unwrap_err()
            .to_string()
            .contains("modes")
    );
    // A non-finite load is refused and the state is kept.
    let model = MachineModel::new(MachineParameters::default()).unwrap();
    let mut sim = Simulator::new(model, SolverOptions::default(), 0.0).unwrap();
    let before = sim.snapshot();
    let e = sim
        .set_inputs(Loads {
            f_tool: [0.0, f64::NAN, 0.0],
            ..Loads::default()
        })
        .unwrap_err();
    assert!(e.to_string().contains("F_tool[2]"), "{e}");
    assert_eq!(sim.snapshot(), before);
    // A communication point that is not the instance time.
    let e = sim.step(0.5, 1e-3).unwrap_err();
    assert!(e.to_string().contains("currentCommunicationPoint"), "{e}");
    let e = sim.step(0.0, -1.0).unwrap_err();
    assert!(e.to_string().contains("communicationStepSize"), "{e}");
    assert_eq!(sim.snapshot(), before);
}
