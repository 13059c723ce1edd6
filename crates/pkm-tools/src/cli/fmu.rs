//! The FMU commands: `package-fmu` (writes `target/fmu/PkmFlex.fmu` and
//! `target/fmu/MillingForce.fmu`), `plot-tooltip`
//! (PNG of a tooltip CSV, e.g. from fmpy) and `bench-fmu` (cost of fmi2DoStep).

use super::args::Args;
use crate::package::{write_fmu, write_milling_force_fmu};
use pkm_core::error::{Error, Result};
use pkm_core::simulation::experiment::ImpulseExperiment;
use std::path::PathBuf;

/// The directory of the running executable (`target/release` for `pkm`).
fn exe_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe()?;
    exe.parent()
        .map(|p| p.to_path_buf())
        .ok_or_else(|| Error::Io("cannot locate the pkm executable".into()))
}

/// `pkm package-fmu [--lib PATH] [--out PATH] [--no-plot] [--milling-lib PATH]
/// [--milling-out PATH]`: PkmFlex.fmu, and MillingForce.fmu when its library is built
/// (`cargo build --release` of the workspace builds both).
pub fn package_fmu_cmd(mut args: Args) -> Result<String> {
    let dir = exe_dir()?;
    let fmu_dir = dir.join("..").join("fmu");
    let lib: PathBuf = args
        .take::<String>("--lib")?
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("libpkm_flex.so"));
    let out: PathBuf = args
        .take::<String>("--out")?
        .map(PathBuf::from)
        .unwrap_or_else(|| fmu_dir.join("PkmFlex.fmu"));
    let milling_lib: PathBuf = args
        .take::<String>("--milling-lib")?
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("libmilling_force.so"));
    let milling_out: PathBuf = args
        .take::<String>("--milling-out")?
        .map(PathBuf::from)
        .unwrap_or_else(|| fmu_dir.join("MillingForce.fmu"));
    let plot = !args.flag("--no-plot");
    args.finish()?;
    let mut text = write_fmu(&lib, &out, plot)?;
    text += &write_milling_force_fmu(&milling_lib, &milling_out)?;
    Ok(text)
}

/// Reads a CSV with a header line into (column names, rows).
fn read_csv(path: &std::path::Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Io(format!("cannot read {}: {e}", path.display())))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| Error::Io(format!("{} is empty", path.display())))?
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .collect();
    let mut rows = Vec::new();
    for (k, l) in lines.enumerate() {
        let row: std::result::Result<Vec<f64>, _> =
            l.split(',').map(|s| s.trim().parse::<f64>()).collect();
        let row = row
            .map_err(|_| Error::Io(format!("{}: line {} is not numeric", path.display(), k + 2)))?;
        if row.len() != header.len() {
            return Err(Error::Io(format!(
                "{}: line {} has {} values, the header {}",
                path.display(),
                k + 2,
                row.len(),
                header.len()
            )));
        }
        rows.push(row);
    }
    Ok((header, rows))
}

/// `pkm plot-tooltip --csv FILE --out PNG [--title TEXT]`: the elastic tooltip response
/// (columns `time`, `tool.dr[1]`, `tool.dr[2]`, `tool.dr[3]`, as written by fmpy) relative
/// to its value at the first time, in the style of `pkm simulate`.
pub fn plot_tooltip_cmd(mut args: Args) -> Result<String> {
    use crate::plot::{Chart, LineStyle, Series, write_png};
    let need = |v: Option<String>, name: &str| {
        v.ok_or_else(|| Error::parameter(name, "(missing)", "plot-tooltip needs it"))
    };
    let csv = PathBuf::from(need(args.take("--csv")?, "--csv")?);
    let out = PathBuf::from(need(args.take("--out")?, "--out")?);
    let label = args
        .take::<String>("--label")?
        .unwrap_or_else(|| "PkmFlex.fmu through fmpy".into());
    args.finish()?;
    let (header, rows) = read_csv(&csv)?;
    let col = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            Error::Io(format!(
                "{}: no column '{name}' (has {})",
                csv.display(),
                header.join(", ")
            ))
        })
    };
    let t = col("time")?;
    let first = rows
        .first()
        .ok_or_else(|| Error::Io(format!("{} has no data", csv.display())))?;
    let mut charts = Vec::new();
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let c = col(&format!("tool.dr[{}]", k + 1))?;
        let pts = rows
            .iter()
            .map(|r| (r[t] * 1e3, (r[c] - first[c]) * 1e6))
            .collect();
        charts.push(
            Chart::new(
                format!("elastic tooltip response, {axis} (relative to t = 0)"),
                "time [ms]",
                format!("tool.dr_{axis} − tool.dr_{axis}(0) [µm]"),
            )
            .with(Series::new(label.clone(), pts, LineStyle::Solid)),
        );
    }
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    write_png(&out, &charts, 1, (1100, 330))?;
    Ok(format!("wrote {}\n", out.display()))
}

/// `pkm bench-fmu [--stop S] [--repeat N] [--method radau|linearized|auto|all]`: the cost
/// of `fmi2DoStep` through the C API (the exported functions, called as an importer
/// would) at h = 1e-5 and 1e-4, running the paper's impulse from t = 0 to `stop`
/// (default 0.02 s), best of `repeat` (3), for one solver method or all (default). The
/// first step (its propagator or Jacobian is set up then) is also left out: the steady
/// cost per step. `fmi2DoStep` is timed per call in passes of its own: the loop's time
/// comes from passes without a clock read per step.
pub fn bench_fmu_cmd(mut args: Args) -> Result<String> {
    use pkm_flex::fmi::api::*;
    use pkm_flex::fmi::types::*;
    use pkm_flex::fmi::variables::by_name;
    let stop = args.take_f64("--stop")?.unwrap_or(0.02);
    let repeat = args.take::<usize>("--repeat")?.unwrap_or(3).max(1);
    let only = args
        .take::<String>("--method")?
        .unwrap_or_else(|| "all".into());
    args.finish()?;
    let methods: Vec<(i32, &str)> = [(1, "radau"), (2, "linearized"), (3, "auto")]
        .into_iter()
        .filter(|(_, name)| only == "all" || only == *name)
        .collect();
    if methods.is_empty() {
        return Err(Error::parameter(
            "--method",
            only,
            "must be radau, linearized, auto or all",
        ));
    }
    let vr = |n: &str| by_name(n).map(|v| v.value_reference).expect("variable");
    let tool = [vr("F_tool[1]"), vr("F_tool[2]"), vr("F_tool[3]")];
    let dr = [vr("tool.dr[1]"), vr("tool.dr[2]"), vr("tool.dr[3]")];
    let ok = |s: fmi2Status, what: &str| {
        if s == FMI2_OK {
            Ok(())
        } else {
            Err(Error::Integrator(format!(
                "{what} returned {}",
                status_name(s)
            )))
        }
    };
    let mut out = format!(
        "fmi2DoStep through the C API: the paper's impulse (1, 1, 10) N at 10 ms, 0 to {stop} s, \
         fmi2SetReal(F_tool) + fmi2DoStep + fmi2GetReal(tool.dr) per step, best of {repeat}\n"
    );
    let method_vr = vr("solver.method");
    let impulse = ImpulseExperiment::default();
    for (method, method_name) in methods {
        for h in [1e-5, 1e-4] {
            let n = (stop / h).round() as usize;
            // One pass: `timed` reads the clock around each fmi2DoStep (for its cost per
            // call); the whole loop is timed from passes without those reads.
            let pass = |timed: bool| -> Result<(f64, f64, f64, f64)> {
                // SAFETY: the FMI calling sequence on an instance created here.
                unsafe {
                    let c = instantiate_silent(c"bench");
                    if c.is_null() {
                        return Err(Error::Integrator("fmi2Instantiate returned NULL".into()));
                    }
                    ok(
                        fmi2SetupExperiment(c, FMI2_TRUE, 1e-6, 0.0, FMI2_FALSE, 0.0),
                        "setup",
                    )?;
                    ok(fmi2EnterInitializationMode(c), "enter")?;
                    ok(fmi2SetInteger(c, &method_vr, 1, &method), "solver.method")?;
                    ok(fmi2ExitInitializationMode(c), "exit")?;
                    let mut step_time = 0.0;
                    let mut y = [0.0; 3];
                    let total = std::time::Instant::now();
                    let (mut first_step, mut after_first) = (0.0, total);
                    for k in 0..n {
                        if k == 1 {
                            first_step = step_time;
                            after_first = std::time::Instant::now();
                        }
                        let t = k as f64 * h;
                        let f = impulse.tool_load(t);
                        ok(fmi2SetReal(c, tool.as_ptr(), 3, f.as_ptr()), "fmi2SetReal")?;
                        let s = timed.then(std::time::Instant::now);
                        ok(
                            fmi2DoStep(c, t, (k + 1) as f64 * h - t, FMI2_TRUE),
                            "fmi2DoStep",
                        )?;
                        if let Some(s) = s {
                            step_time += s.elapsed().as_secs_f64();
                        }
                        ok(
                            fmi2GetReal(c, dr.as_ptr(), 3, y.as_mut_ptr()),
                            "fmi2GetReal",
                        )?;
                    }
                    let wall = total.elapsed().as_secs_f64();
                    let steady_wall = after_first.elapsed().as_secs_f64();
                    fmi2FreeInstance(c);
                    Ok((step_time, step_time - first_step, wall, steady_wall))
                }
            };
            // Best of `repeat`: fmi2DoStep from the timed passes, the loop from the others.
            let (mut step, mut steady_step) = (f64::INFINITY, f64::INFINITY);
            let (mut wall, mut steady_wall) = (f64::INFINITY, f64::INFINITY);
            for _ in 0..repeat {
                let (s, ss, _, _) = pass(true)?;
                let (_, _, w, sw) = pass(false)?;
                (step, steady_step) = (step.min(s), steady_step.min(ss));
                (wall, steady_wall) = (wall.min(w), steady_wall.min(sw));
            }
            let best = (step, wall);
            let best_steady = (steady_step, steady_wall);
            let per = |s: f64, steps: usize| s / steps.max(1) as f64 * 1e6;
            out += &format!(
                "  {method_name:<10} h = {h:e}: {n} steps, fmi2DoStep {:.1} µs per call; whole loop {:.3} s for {stop} s \
             simulated, {:.2} µs per step ({:.3}x real time); without the first step: fmi2DoStep {:.2} µs, \
             whole loop {:.2} µs per step\n",
                per(best.0, n),
                best.1,
                per(best.1, n),
                stop / best.1,
                per(best_steady.0, n.saturating_sub(1)),
                per(best_steady.1, n.saturating_sub(1)),
            );
        }
    }
    Ok(out)
}
