//! `pkm bench-linearized`: the two integration methods side by side (issue 6): the
//! paper's experiment and a milling-like load, simulated seconds per wall-clock second
//! and the error of each against a tight-tolerance Radau reference; and the range of
//! the linearized method (load against error and indicator).

use super::args::Args;
use pkm_core::dynamics::{Loads, MachineModel, MachineParameters};
use pkm_core::error::{Error, Result};
use pkm_core::simulation::experiment::ImpulseExperiment;
use pkm_core::simulation::{Outputs, Simulator, SolverMethod, SolverOptions};
use std::fmt::Write as _;
use std::time::Instant;

/// A load history sampled at communication points, with its derivative.
type LoadFn = dyn Fn(f64) -> (Loads, Loads);

/// Result of one run: the recorded output at every point, wall time, indicator warnings.
struct Run {
    dr: Vec<[f64; 3]>,
    wall: f64,
    warnings: usize,
    linearizations: u64,
    switches: u64,
}

/// Runs to `stop` with communication step h, recording `pick(outputs)` at every point.
fn drive(
    p: &MachineParameters,
    solver: SolverOptions,
    h: f64,
    stop: f64,
    load: &LoadFn,
    pick: fn(&Outputs) -> [f64; 3],
) -> Result<Run> {
    let start = Instant::now();
    let mut sim = Simulator::new(MachineModel::new(p.clone())?, solver, 0.0)?;
    let n = (stop / h).round() as usize;
    let mut dr = Vec::with_capacity(n + 1);
    let mut warnings = 0;
    for k in 0..=n {
        let t = k as f64 * h;
        let (w, wd) = load(t);
        sim.set_inputs(w)?;
        sim.set_input_derivatives(wd)?;
        dr.push(pick(&sim.outputs()?));
        if k < n {
            sim.step(t, (k + 1) as f64 * h - t)?;
            warnings += sim.take_warnings().len();
        }
    }
    Ok(Run {
        dr,
        wall: start.elapsed().as_secs_f64(),
        warnings,
        linearizations: sim.linearized_stats().map_or(0, |s| s.linearizations),
        switches: sim.auto_state().map_or(0, |a| a.switches),
    })
}

/// Max |Δ tool.dr| against the reference, relative to the reference's peak deviation
/// from its initial value.
fn relative_error(run: &Run, reference: &Run) -> f64 {
    let d0 = reference.dr[0];
    let (mut err, mut peak) = (0.0f64, 0.0f64);
    for (a, r) in run.dr.iter().zip(&reference.dr) {
        for k in 0..3 {
            err = err.max((a[k] - r[k]).abs());
            peak = peak.max((r[k] - d0[k]).abs());
        }
    }
    err / peak.max(f64::MIN_POSITIVE)
}

/// The paper's impulse (MODEL.md Sec. 6), by the experiment's own pulse rule.
fn pulse(t: f64) -> (Loads, Loads) {
    (
        Loads {
            f_tool: ImpulseExperiment::default().tool_load(t),
            ..Loads::default()
        },
        Loads::default(),
    )
}

/// Tooth-passing frequency of the milling-like load (Hz): 4 flutes at 6000 rpm.
const TOOTH_PASSING_HZ: f64 = 400.0;

fn milling(t: f64) -> (Loads, Loads) {
    let w = 2.0 * std::f64::consts::PI * TOOTH_PASSING_HZ;
    let amp = [5.0, 3.0, 2.0];
    let s = 0.5 * (1.0 - (w * t).cos());
    let ds = 0.5 * w * (w * t).sin();
    (
        Loads {
            f_tool: amp.map(|a| a * s),
            ..Loads::default()
        },
        Loads {
            f_tool: amp.map(|a| a * ds),
            ..Loads::default()
        },
    )
}

/// 200 N on slider 1 from t = 0: millimetres of motion against the servo.
fn slider(_t: f64) -> (Loads, Loads) {
    (
        Loads {
            f_d: [200.0, 0.0, 0.0],
            ..Loads::default()
        },
        Loads::default(),
    )
}

fn solver(method: SolverMethod) -> SolverOptions {
    SolverOptions {
        method,
        ..SolverOptions::default()
    }
}

/// `pkm bench-linearized`.
pub fn bench_linearized_cmd(mut args: Args) -> Result<String> {
    let milling_stop = args.take_f64("--milling-duration")?.unwrap_or(1.0);
    let reference_stop_p6 = args.take_f64("--reference-duration-p6")?.unwrap_or(0.1);
    let quick = args.flag("--quick");
    args.finish()?;
    if !(milling_stop > 0.0 && reference_stop_p6 > 0.0) {
        return Err(Error::parameter(
            "--milling-duration",
            milling_stop,
            "durations must be > 0",
        ));
    }
    let tight = SolverOptions {
        rtol: 1e-10,
        atol: 1e-14,
        ..SolverOptions::default()
    };
    let mut s = String::from(
        "radau (rtol 1e-6, atol 1e-10), linearized and auto against Radau at rtol 1e-10, atol 1e-14;\n\
         error: max |Δ tool.dr| / peak |tool.dr − tool.dr(0)| of the reference (tool.r for the slider force);\n\
         RT: simulated s per wall s; auto/best: auto's wall time over the faster of radau and linearized\n\n",
    );
    s += "case                           p  h [s]   radau RT   radau err  linearized RT  lin. err  lin. warnings   auto RT  auto err  switches  auto/best\n";
    let modes: &[usize] = if quick { &[2] } else { &[2, 6] };
    for &p in modes {
        let params = MachineParameters {
            modes: p,
            ..Default::default()
        };
        let cases: [(&str, &LoadFn, f64, f64); 4] = [
            ("paper impulse", &pulse, 1e-4, 0.05),
            ("paper impulse", &pulse, 1e-5, 0.05),
            (
                "milling 400 Hz",
                &milling,
                1e-4,
                if p == 6 {
                    reference_stop_p6.min(milling_stop)
                } else {
                    milling_stop
                },
            ),
            ("slider 200 N", &slider, 1e-4, 0.03),
        ];
        for (name, load, h, stop) in cases {
            let pick: fn(&Outputs) -> [f64; 3] = if name.starts_with("slider") {
                |o| o.tool_r
            } else {
                |o| o.tool_dr
            };
            let reference = drive(&params, tight, h, stop, load, pick)?;
            let radau = drive(&params, solver(SolverMethod::Radau), h, stop, load, pick)?;
            let lin = drive(
                &params,
                solver(SolverMethod::Linearized),
                h,
                stop,
                load,
                pick,
            )?;
            let auto = drive(&params, solver(SolverMethod::Auto), h, stop, load, pick)?;
            let _ = writeln!(
                s,
                "{:<30} {p}  {h:.0e}  {:>8.3}x  {:>9.2e}  {:>12.1}x  {:>8.2e}  {:>13}  {:>7.2}x  {:>8.2e}  {:>8}  {:>9.2}",
                format!("{name} ({stop} s)"),
                stop / radau.wall,
                relative_error(&radau, &reference),
                stop / lin.wall,
                relative_error(&lin, &reference),
                lin.warnings,
                stop / auto.wall,
                relative_error(&auto, &reference),
                auto.switches,
                auto.wall / radau.wall.min(lin.wall),
            );
        }
    }
    // Range: a constant slider force held from t = 0 for 30 ms.
    s += "\nrange of the linearized method: F_d[1] applied at t = 0 for 30 ms, p = 2, h = 1e-4\n";
    s += "F_d [N]   peak |Δ tool.r| [m]   linearized err   linearisations   warnings\n";
    let params = MachineParameters::default();
    for f in [0.1, 1.0, 10.0, 50.0, 200.0] {
        let load = move |_t: f64| {
            (
                Loads {
                    f_d: [f, 0.0, 0.0],
                    ..Loads::default()
                },
                Loads::default(),
            )
        };
        // The rigid motion matters here: record the tooltip position.
        let r = |o: &Outputs| o.tool_r;
        let reference = drive(&params, tight, 1e-4, 0.03, &load, r)?;
        let lin = drive(
            &params,
            solver(SolverMethod::Linearized),
            1e-4,
            0.03,
            &load,
            r,
        )?;
        let d0 = reference.dr[0];
        let peak = reference
            .dr
            .iter()
            .map(|d| (0..3).map(|k| (d[k] - d0[k]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        let _ = writeln!(
            s,
            "{f:>7}   {peak:>19.3e}   {:>14.2e}   {:>14}   {:>8}",
            relative_error(&lin, &reference),
            lin.linearizations,
            lin.warnings
        );
    }
    Ok(s)
}
