//! The FMU commands: `package-fmu` (writes `target/fmu/PkmFlex.fmu`), `plot-tooltip`
//! (PNG of a tooltip CSV, e.g. from fmpy) and `bench-fmu` (cost of fmi2DoStep).

use super::args::Args;
use crate::error::{Error, Result};
use crate::fmi::package::write_fmu;
use std::path::PathBuf;

/// The directory of the running executable (`target/release` for `pkm`).
fn exe_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe()?;
    exe.parent()
        .map(|p| p.to_path_buf())
        .ok_or_else(|| Error::Io("cannot locate the pkm executable".into()))
}

/// `pkm package-fmu [--lib PATH] [--out PATH] [--no-plot]`.
pub fn package_fmu_cmd(mut args: Args) -> Result<String> {
    let dir = exe_dir()?;
    let lib: PathBuf = args
        .take::<String>("--lib")?
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("libpkm_flex.so"));
    let out: PathBuf = args
        .take::<String>("--out")?
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("..").join("fmu").join("PkmFlex.fmu"));
    let plot = !args.flag("--no-plot");
    args.finish()?;
    write_fmu(&lib, &out, plot)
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
