//! The single-link study commands: `link-modes`, `sweep`, `recommend`.

use super::args::{Args, MassOption};
use crate::study::link_modes::link_modes;
use crate::study::recommend::recommend;
use crate::study::sweep::{SweepOptions, sweep};
use crate::study::{StudyCase, mass_ratio_of_platform};
use pkm_core::error::{Error, Result};

/// Reads `--E`, `--mass-ratio` / `--platform-mass` and `--tip-inertia` into a case.
fn study_case(args: &mut Args) -> Result<StudyCase> {
    let mut case = StudyCase::table1();
    args.take_f64_into("--E", &mut case.link.youngs_modulus)?;
    match args.take_mass()? {
        Some(MassOption::Ratio(r)) => case.mass_ratio = r,
        Some(MassOption::Platform(m)) => {
            if m.is_nan() || m < 0.0 {
                return Err(Error::parameter("--platform-mass", m, "must be >= 0"));
            }
            case.mass_ratio = mass_ratio_of_platform(&case.link, m);
        }
        None => {}
    }
    args.take_f64_into("--tip-inertia", &mut case.tip_inertia)?;
    case.validate()?;
    Ok(case)
}

/// `pkm link-modes`.
pub fn link_modes_cmd(mut args: Args) -> Result<String> {
    let case = study_case(&mut args)?;
    let modes = args.take::<usize>("--modes")?.unwrap_or(2);
    let json = args.flag("--json");
    args.finish()?;
    let m = link_modes(&case, modes)?;
    Ok(if json {
        serde_json::to_string_pretty(&m).map_err(|e| Error::Io(e.to_string()))? + "\n"
    } else {
        m.table()
    })
}

/// `pkm sweep`.
pub fn sweep_cmd(mut args: Args) -> Result<String> {
    let mut o = SweepOptions::default();
    args.take_range(&mut o.from, &mut o.to, &mut o.points)?;
    args.take_f64_into("--E", &mut o.link.youngs_modulus)?;
    args.take_f64_into("--tip-inertia", &mut o.tip_inertia)?;
    let out = args.take_out("sweep")?;
    args.finish()?;
    o.link.validate()?;
    let data = sweep(&o)?;
    let files = data.write(&out, o.link.youngs_modulus)?;
    let mut s = format!(
        "swept r = {} .. {} ({} points, E = {:.4e} Pa); wrote\n",
        o.from, o.to, o.points, o.link.youngs_modulus
    );
    for f in files {
        s += &format!("  {}\n", f.display());
    }
    Ok(s)
}

/// `pkm recommend`.
pub fn recommend_cmd(mut args: Args) -> Result<String> {
    let case = study_case(&mut args)?;
    let json = args.flag("--json");
    args.finish()?;
    let r = recommend(&case)?;
    Ok(if json {
        serde_json::to_string_pretty(&r).map_err(|e| Error::Io(e.to_string()))? + "\n"
    } else {
        r.table()
    })
}
