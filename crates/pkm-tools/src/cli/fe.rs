//! The whole-machine finite-element commands: `fe-modes`, `fe-convergence`,
//! `shape-study`.

use super::args::{Args, MassOption};
use crate::machine_fe::convergence::convergence;
use crate::machine_fe::model::{
    FeModes, MachineFe, MachineFeOptions, ServoGains, paper_pose, pose_text,
};
use crate::machine_fe::study::{ShapeStudyOptions, shape_study};
use pkm_core::error::{Error, Result};
use pkm_core::link::LinkProperties;
use pkm_core::mechanism::ACTUATED;
use std::fmt::Write as _;

/// Parses `--pose θ1,θ2,θ3,d1,d2,d3` (degrees, m) into q_a (rad, m).
fn pose(args: &mut Args) -> Result<[f64; ACTUATED]> {
    Ok(args.take_pose()?.unwrap_or_else(paper_pose))
}

/// Reads `--E`, `--mass-ratio` / `--platform-mass`, `--elements`, `--axially-rigid` and
/// `--servo` into machine options, starting from `base`.
fn machine_options(args: &mut Args, base: MachineFeOptions) -> Result<MachineFeOptions> {
    let mut o = base;
    args.take_f64_into("--E", &mut o.link.youngs_modulus)?;
    o.link.validate()?;
    match args.take_mass()? {
        Some(MassOption::Ratio(r)) => {
            if r <= 0.0 {
                return Err(Error::parameter("--mass-ratio", r, "must be > 0"));
            }
            o.masses = o.masses.with_mass_ratio(&o.link, r);
        }
        Some(MassOption::Platform(m)) => {
            if m <= 0.0 {
                return Err(Error::parameter("--platform-mass", m, "must be > 0"));
            }
            o.masses = o.masses.with_platform(m);
        }
        None => {}
    }
    args.take_into("--elements", &mut o.elements)?;
    o.axially_rigid |= args.flag("--axially-rigid");
    if args.flag("--servo") {
        o.servo = Some(ServoGains::FMU_DEFAULT);
    }
    o.validate()
        .map_err(|e| rename(e, "elements", "--elements"))?;
    Ok(o)
}

/// Replaces a parameter's library name by its option name in an error.
fn rename(e: Error, from: &str, to: &str) -> Error {
    match e {
        Error::InvalidParameter {
            name,
            value,
            reason,
        } if name == from => Error::InvalidParameter {
            name: to.to_string(),
            value,
            reason,
        },
        other => other,
    }
}

fn json(v: &impl serde::Serialize) -> Result<String> {
    Ok(serde_json::to_string_pretty(v).map_err(|e| Error::Io(e.to_string()))? + "\n")
}

/// The model settings, one line each: material, platform and joints; the pose.
fn settings(q: &[f64; ACTUATED], o: &MachineFeOptions) -> String {
    format!(
        "E = {:.4e} Pa, platform {:.6} kg (r = {:.6}), {}, {}\npose q_a = {}\n",
        o.link.youngs_modulus,
        o.masses.platform,
        o.mass_ratio(),
        if o.servo.is_some() {
            "servo springs on the actuated joints"
        } else {
            "actuators locked"
        },
        if o.axially_rigid {
            "axially rigid links"
        } else {
            "axially flexible links"
        },
        pose_text(q)
    )
}

fn header(o: &MachineFeOptions, m: &FeModes) -> String {
    format!(
        "whole-machine FE modes, {} elements/link\n{}\
         φ = ({:.3}°, {:.3}°, {:.3}°), P = ({:.5}, {:.5}, {:.5}) m, {} reduced DOFs\n",
        m.elements,
        settings(&m.q_a, o),
        m.phi[0].to_degrees(),
        m.phi[1].to_degrees(),
        m.phi[2].to_degrees(),
        m.platform_position[0],
        m.platform_position[1],
        m.platform_position[2],
        m.reduced_dofs
    )
}

/// `pkm fe-modes`.
pub fn fe_modes_cmd(mut args: Args) -> Result<String> {
    let q_a = pose(&mut args)?;
    let o = machine_options(&mut args, MachineFeOptions::default())?;
    let count = args.take::<usize>("--modes")?.unwrap_or(12);
    if count == 0 {
        return Err(Error::parameter("--modes", count, "must be at least 1"));
    }
    let as_json = args.flag("--json");
    args.finish()?;
    let mut m = MachineFe::new(&q_a, &o)?.solve()?;
    m.modes.truncate(count);
    if as_json {
        return json(&m);
    }
    let mut s = header(&o, &m);
    s += "\nmode      f [Hz]  kind          link  strain of kind per link [%]   platform KE [%]\n";
    s += "                                          L1     L2     L3\n";
    for md in &m.modes {
        let c = &md.class;
        let per: Vec<f64> = c.links.iter().map(|l| 100.0 * l.of(c.kind)).collect();
        let link = if c.link == 0 {
            "-".to_string()
        } else {
            c.link.to_string()
        };
        let _ = writeln!(
            s,
            "{:>4} {:>11.3}  {:<13} {:>4}  {:>6.1} {:>6.1} {:>6.1}   {:>12.1}",
            md.index,
            md.frequency_hz,
            c.kind.name(),
            link,
            per[0],
            per[1],
            per[2],
            100.0 * c.platform_kinetic
        );
    }
    s += "\nkind: largest share of modal strain energy (in-plane / out-of-plane bending, axial, \
          torsion, servo springs); link: the link holding most of it.\n";
    Ok(s)
}

/// `pkm fe-convergence`.
pub fn fe_convergence_cmd(mut args: Args) -> Result<String> {
    let q_a = pose(&mut args)?;
    let meshes: Vec<usize> = match args.take::<String>("--elements")? {
        None => vec![2, 4, 8, 16, 32],
        Some(t) => t
            .split(',')
            .map(|x| x.trim().parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| {
                Error::parameter(
                    "--elements",
                    format!("'{t}'"),
                    "expected a comma-separated list of element counts, e.g. 2,4,8,16",
                )
            })?,
    };
    let o = machine_options(&mut args, MachineFeOptions::default())?;
    let count = args.take::<usize>("--modes")?.unwrap_or(12);
    let as_json = args.flag("--json");
    args.finish()?;
    for &n in &meshes {
        MachineFeOptions { elements: n, ..o }
            .validate()
            .map_err(|e| rename(e, "elements", "--elements"))?;
    }
    let c = convergence(&q_a, &o, &meshes, count)?;
    if as_json {
        return json(&c);
    }
    let mut s = format!("whole-machine FE convergence\n{}\n", settings(&q_a, &o));
    s += &c.table();
    Ok(s)
}

/// `pkm shape-study`.
pub fn shape_study_cmd(mut args: Args) -> Result<String> {
    let mut o = ShapeStudyOptions {
        q_a: pose(&mut args)?,
        ..Default::default()
    };
    args.take_range(&mut o.from, &mut o.to, &mut o.points)?;
    if let Some(e) = args.take_f64("--E")? {
        o.machine.link = LinkProperties {
            youngs_modulus: e,
            ..o.machine.link
        };
    }
    args.take_into("--elements", &mut o.machine.elements)?;
    let out = args.take_out("shape-study")?;
    args.finish()?;
    o.machine
        .validate()
        .map_err(|e| rename(e, "elements", "--elements"))?;
    let study = shape_study(&o)?;
    let files = study.write(&out)?;
    let mut s = format!(
        "shape study: r = {} .. {} ({} points), E = {:.4e} Pa, {} elements/link; wrote\n",
        o.from, o.to, o.points, o.machine.link.youngs_modulus, o.machine.elements
    );
    for f in files {
        let _ = writeln!(s, "  {}", f.display());
    }
    Ok(s)
}
