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
