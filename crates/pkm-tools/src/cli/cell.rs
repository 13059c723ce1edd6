//! `pkm bench-cell`: the cost of the milling cell through the C API of the two built
//! FMUs, as an importer sees it (the master of `crate::cell::master`).

use super::args::Args;
use crate::cell::importer::FmuLibrary;
use crate::cell::master::{CellOptions, DepthProfile, Holds, run_cell};
use crate::package::{MILLING_FORCE_XML, MODEL_DESCRIPTION_XML};
use pkm_core::error::{Error, Result};
use std::fmt::Write as _;
use std::path::PathBuf;

/// `pkm bench-cell [--stop S] [--step H] [--depth MM] [--speed RPM] [--lib PATH]
/// [--milling-lib PATH] [--method linearized|radau|both]`: simulated seconds per wall second of the default cut (depth
/// ramped in over 5 ms from 2 ms), for both solver methods and both holds of the force.
pub fn bench_cell_cmd(mut args: Args) -> Result<String> {
    let exe = std::env::current_exe()?;
    let dir = exe
        .parent()
        .ok_or_else(|| Error::Io("cannot locate the pkm executable".into()))?
        .to_path_buf();
    let stop: f64 = args.take("--stop")?.unwrap_or(0.05);
    let step: f64 = args.take("--step")?.unwrap_or(1e-5);
    let depth_mm: f64 = args.take("--depth")?.unwrap_or(0.05);
    let speed: f64 = args.take("--speed")?.unwrap_or(30000.0);
    let which: String = args.take("--method")?.unwrap_or_else(|| "both".into());
    let methods: &[(i32, &str)] = match which.as_str() {
        "both" => &[(2, "linearized"), (1, "radau")],
        "linearized" => &[(2, "linearized")],
        "radau" => &[(1, "radau")],
        other => {
            return Err(Error::parameter(
                "--method",
                format!("'{other}'"),
                "must be linearized, radau or both",
            ));
        }
    };
    let lib = args
        .take::<String>("--lib")?
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("libpkm_flex.so"));
    let milling_lib = args
        .take::<String>("--milling-lib")?
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("libmilling_force.so"));
    args.finish()?;
    for (name, v) in [("--stop", stop), ("--step", step)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::parameter(name, v, "must be finite and > 0"));
        }
    }
    if !(depth_mm.is_finite() && depth_mm >= 0.0) {
        return Err(Error::parameter("--depth", depth_mm, "must be >= 0 (mm)"));
    }
    let machine = FmuLibrary::load(&lib, MODEL_DESCRIPTION_XML)?;
    let cutting = FmuLibrary::load(&milling_lib, MILLING_FORCE_XML)?;
    let steps = (stop / step).round() as usize;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "milling cell through the C API (PkmFlex.so + MillingForce.so), default cut: \
         {speed} rpm, a_p = {depth_mm} mm ramped in from 2 ms over 5 ms, damping.zeta = 0.02, \
         h = {step:e} s, {stop} s simulated\n"
    );
    let _ = writeln!(
        out,
        "solver.method  force hold   wall [s]   simulated/wall   us per step   peak |deviation| [um]"
    );
    for &(method, label) in methods {
        for (holds, hold) in [(Holds::None, "zero-order"), (Holds::Force, "first-order")] {
            let o = CellOptions {
                step,
                steps,
                depth: DepthProfile {
                    depth: depth_mm * 1e-3,
                    t_in: 2e-3,
                    ramp: 5e-3,
                    t_out: None,
                },
                speed_rpm: speed,
                method,
                zeta: 0.02,
                holds,
                record: true,
            };
            let run = run_cell(&machine, &cutting, &o)?;
            let peak = run
                .deviation
                .iter()
                .map(|d| d[0].hypot(d[1]))
                .fold(0.0, f64::max);
            let _ = writeln!(
                out,
                "{label:<14} {hold:<11} {:>9.3} {:>15.2}x {:>13.2} {:>21.3}",
                run.wall,
                stop / run.wall,
                run.wall / steps as f64 * 1e6,
                peak * 1e6
            );
        }
    }
    let _ = writeln!(
        out,
        "\nsimulated/wall > 1 is faster than real time; one core; each row a fresh pair of instances."
    );
    Ok(out)
}
