//! The whole-machine commands: `machine-modes` and `simulate`.

use super::args::{Args, MassOption};
use crate::report::{SimulationCase, write_report};
use pkm_core::dynamics::modal::{ActuatorCondition, MachineModes, linearize};
use pkm_core::dynamics::{MachineModel, MachineParameters, ShapeChoice, TipInertia};
use pkm_core::error::{Error, Result};
use pkm_core::link::shape::Family;
use pkm_core::link::shape_set::ShapeSet;
use pkm_core::simulation::cases::PaperCase;
use pkm_core::simulation::experiment::{ImpulseExperiment, run};
use pkm_core::simulation::{SolverMethod, SolverOptions};
use serde_json::json;
use std::path::PathBuf;

/// Parses a shape choice: `recommended`, a family name, or a set string.
pub fn shape_choice(name: &str, text: &str) -> Result<ShapeChoice> {
    let t = text.trim();
    if t.eq_ignore_ascii_case("recommended") {
        return Ok(ShapeChoice::Recommended);
    }
    if t.contains(':') {
        return Ok(ShapeChoice::Set(ShapeSet::parse(t)?));
    }
    Family::parse(t).map(ShapeChoice::Family).map_err(|_| {
        Error::parameter(
            name,
            format!("'{text}'"),
            "expected 'recommended', a family (e.g. fixed-mass) or a set (e.g. fixed-mass:1,fixed-pinned:1)",
        )
    })
}

/// Reads the machine options shared by the commands into parameters.
pub fn machine_parameters(args: &mut Args) -> Result<MachineParameters> {
    let mut p = MachineParameters::default();
    args.take_f64_into("--E", &mut p.link.youngs_modulus)?;
    match args.take_mass()? {
        Some(MassOption::Ratio(r)) => {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::parameter(
                    "--mass-ratio",
                    r,
                    "must be finite and > 0",
                ));
            }
            p.set_mass_ratio(r);
        }
        Some(MassOption::Platform(m)) => p.masses.platform = m,
        None => {}
    }
    args.take_into("--modes", &mut p.modes)?;
    if let Some(s) = args.take::<String>("--out-of-plane")? {
        p.out_of_plane = shape_choice("--out-of-plane", &s)?;
    }
    if let Some(s) = args.take::<String>("--in-plane")? {
        p.in_plane = shape_choice("--in-plane", &s)?;
    }
    args.take_f64_into("--zeta", &mut p.damping_zeta)?;
    if let Some(t) = args.take::<String>("--tip-inertia")? {
        p.tip_inertia = match t.as_str() {
            "zero" => TipInertia::Zero,
            "platform" => TipInertia::Platform,
            other => {
                return Err(Error::parameter(
                    "--tip-inertia",
                    format!("'{other}'"),
                    "expected zero or platform",
                ));
            }
        };
    }
    if let Some(pose) = args.take_pose()? {
        p.q0 = pose;
    }
    if args.flag("--no-servo") {
        p.servo.enabled = false;
    }
    if args.flag("--undeformed-start") {
        p.static_equilibrium = false;
    }
    p.validate()?;
    Ok(p)
}

fn solver_options(args: &mut Args) -> Result<SolverOptions> {
    let mut s = SolverOptions::default();
    args.take_f64_into("--rtol", &mut s.rtol)?;
    args.take_f64_into("--atol", &mut s.atol)?;
    args.take_f64_into("--max-step", &mut s.max_step)?;
    args.take_f64_into("--refresh-distance", &mut s.linearized.refresh_distance)?;
    if let Some(m) = args.take::<String>("--method")? {
        s.method = match m.as_str() {
            "radau" => SolverMethod::Radau,
            "linearized" => SolverMethod::Linearized,
            "auto" => SolverMethod::Auto,
            other => {
                return Err(Error::parameter(
                    "--method",
                    format!("'{other}'"),
                    "expected radau, linearized or auto",
                ));
            }
        };
    }
    Ok(s)
}

fn modes_json(m: &MachineModes) -> serde_json::Value {
    serde_json::to_value(m).unwrap_or(serde_json::Value::Null)
}

/// `pkm machine-modes`.
pub fn machine_modes_cmd(mut args: Args) -> Result<String> {
    let p = machine_parameters(&mut args)?;
    let json = args.flag("--json");
    args.finish()?;
    let model = MachineModel::new(p)?;
    let lin = linearize(&model)?;
    let locked = lin.modes(&model, ActuatorCondition::Locked)?;
    let servo = if model.params.servo.enabled {
        Some(lin.damped_modes(&model)?)
    } else {
        None
    };
    let q = &lin.q;
    let mut dep = model.mechanism.initial_guess(q);
    model.mechanism.forward(q, &mut dep)?;
    let tool = model.mechanism.tooltip(&dep);
    let angles = pkm_core::mechanism::rotation::cardan_angles(&dep.orientation);
    if json {
        let v = json!({
            "q0": model.params.q0,
            "mass_ratio": model.params.mass_ratio(),
            "modes_per_direction": model.params.modes,
            "in_plane_set": model.shapes.in_plane_set.to_string(),
            "out_of_plane_set": model.shapes.out_of_plane_set.to_string(),
            "pose": {"phi": dep.phi, "platform_r": [dep.position.x, dep.position.y, dep.position.z],
                     "platform_angles": angles, "tool_r": [tool.x, tool.y, tool.z]},
            "locked": modes_json(&locked),
            "servo": servo.as_ref().map(modes_json),
        });
        return Ok(serde_json::to_string_pretty(&v).map_err(|e| Error::Io(e.to_string()))? + "\n");
    }
    let deg = |x: f64| x.to_degrees();
    let mut s = format!(
        "pose q0 = ({:.3}°, {:.3}°, {:.3}°, {:.4} m, {:.4} m, {:.4} m); r = {:.6}; p = {}\n\
         shapes: in-plane {}, out-of-plane {}\n\
         passive angles φ = ({:.4}°, {:.4}°, {:.4}°)\n\
         platform centre P = ({:.6}, {:.6}, {:.6}) m, angles = ({:.4}°, {:.4}°, {:.4}°)\n\
         tooltip = ({:.6}, {:.6}, {:.6}) m\n\n",
        deg(q[0]),
        deg(q[1]),
        deg(q[2]),
        q[3],
        q[4],
        q[5],
        model.params.mass_ratio(),
        model.params.modes,
        model.shapes.in_plane_set,
        model.shapes.out_of_plane_set,
        deg(dep.phi[0]),
        deg(dep.phi[1]),
        deg(dep.phi[2]),
        dep.position.x,
        dep.position.y,
        dep.position.z,
        deg(angles[0]),
        deg(angles[1]),
        deg(angles[2]),
        tool.x,
        tool.y,
        tool.z
    );
    s += "natural frequencies, actuators locked:\n";
    s += &locked.table();
    if let Some(sv) = servo {
        s += "\nnatural frequencies with the servo (damped eigenvalues):\n";
        s += &sv.table();
    }
    Ok(s)
}

/// `pkm simulate`.
pub fn simulate_cmd(mut args: Args) -> Result<String> {
    let case = args.take::<String>("--case")?;
    let mut p = machine_parameters(&mut args)?;
    let solver = solver_options(&mut args)?;
    let mut exp = ImpulseExperiment::default();
    args.take_f64_into("--stop", &mut exp.stop)?;
    args.take_f64_into("--step", &mut exp.step)?;
    args.take_f64_into("--pulse-width", &mut exp.width)?;
    let compare_out = args.take::<String>("--compare-out-of-plane")?;
    let compare_in = args.take::<String>("--compare-in-plane")?;
    let out: PathBuf = args
        .take::<String>("--out")?
        .ok_or_else(|| {
            Error::parameter(
                "--out",
                "(missing)",
                "simulate needs an output directory --out DIR",
            )
        })?
        .into();
    args.finish()?;
    let mut cases = Vec::new();
    let label_of = |p: &MachineParameters| -> Result<String> {
        let (i, o) = p.shape_sets()?;
        Ok(format!("out-of-plane {o}; in-plane {i}"))
    };
    if let Some(c) = case {
        let case = PaperCase::parse(&c)?;
        p.set_mass_ratio(case.mass_ratio());
        for run in case.runs() {
            let mut q = p.clone();
            q.out_of_plane = run.out_of_plane;
            q.in_plane = run.in_plane;
            cases.push(SimulationCase {
                label: run.label,
                params: q,
            });
        }
    } else {
        cases.push(SimulationCase {
            label: label_of(&p)?,
            params: p.clone(),
        });
        if compare_out.is_some() || compare_in.is_some() {
            let mut q = p.clone();
            if let Some(s) = &compare_out {
                q.out_of_plane = shape_choice("--compare-out-of-plane", s)?;
            }
            if let Some(s) = &compare_in {
                q.in_plane = shape_choice("--compare-in-plane", s)?;
            }
            cases.push(SimulationCase {
                label: label_of(&q)?,
                params: q,
            });
        }
    }
    let mut results = Vec::new();
    for c in &cases {
        let model = MachineModel::new(c.params.clone())?;
        let start = std::time::Instant::now();
        let res = run(model, solver, &exp)?;
        results.push((res, start.elapsed().as_secs_f64()));
    }
    write_report(&out, &cases, &results, &exp)
}

/// `pkm cross-check`: assumed-mode against finite-element frequencies for p = 1..6.
pub fn cross_check_cmd(mut args: Args) -> Result<String> {
    let p = machine_parameters(&mut args)?;
    let shown = args.take::<usize>("--show")?.unwrap_or(18);
    args.finish()?;
    let c = crate::study::cross_check::cross_check(&p)?;
    let mut s = format!(
        "assumed-mode (actuators locked, no gravity prestress) against the axially rigid FE \
         model (16/32 elements per link, extrapolated; torsion modes omitted), r = {:.6}\n\n",
        p.mass_ratio()
    );
    for (k, (i, o)) in c.sets.iter().enumerate() {
        s += &format!("p = {}: in-plane {i}; out-of-plane {o}\n", k + 1);
    }
    s += "\nfrequency [Hz] (relative gap to FE)\n\n";
    s += &c.table(shown);
    Ok(s)
}
