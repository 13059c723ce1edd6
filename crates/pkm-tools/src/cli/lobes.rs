//! `pkm lobes`: chatter stability lobes of a tool-point structure (crate `milling`,
//! module `stability`): the zero-order approximation and a discretisation (semi- or
//! full) side by side.
//!
//! The command is split so that another structure source can be added: the cut and the
//! diagram options are parsed by [`parse_request`], the structure by
//! [`structure_from_args`] (the modes of `--modes-x/-y/-z`, or `--machine`: the machine
//! linearised at a pose, its modes below `--cutoff`), and [`diagram`] takes
//! any [`ToolPointStructure`] with the request; [`render`] writes the output.

use super::args::Args;
use crate::plot::{Chart, LineStyle, Series, write_png};
use milling::stability::cut::{AL7075_K_AC, AL7075_K_RC, AL7075_K_TC};
use milling::stability::{
    ChatterKind, CriticalMultiplier, Cut, DiscretizationMethod, FloquetModel, LobeCurve,
    LobesOptions, MillingMode, ModalParameters, StabilityDiagram, StabilityError,
    ToolPointStructure, rpm_grid, stability_diagram,
};
use pkm_core::error::{Error, Result};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Flags of `pkm lobes`.
pub const FLAGS: [&str; 6] = [
    "--json",
    "--up",
    "--down",
    "--machine",
    "--no-servo",
    "--undeformed-start",
];

/// What to compute and how to report it: the cut, the speeds, the options.
#[derive(Debug, Clone)]
pub struct LobesRequest {
    /// The cut.
    pub cut: Cut,
    /// Spindle speeds (rpm).
    pub rpm: Vec<f64>,
    /// Discretisation options.
    pub options: LobesOptions,
    /// JSON on stdout.
    pub json: bool,
    /// Output directory for lobes.csv and lobes.png.
    pub out: Option<PathBuf>,
    /// `--multiplier-at DEPTH`: also the critical Floquet multiplier of the
    /// discretisation at this depth (m) at every speed.
    pub multiplier_at: Option<f64>,
}

/// A library error with the names of the command's options.
fn cli_error(e: StabilityError) -> Error {
    match e {
        StabilityError::InvalidParameter {
            name,
            value,
            reason,
        } => {
            let option = match name.as_str() {
                "teeth" => "--teeth".to_string(),
                "diameter_m" => "--diameter".to_string(),
                "helix_deg" => "--helix".to_string(),
                "radial_immersion" => "--immersion".to_string(),
                "feed_angle_deg" => "--feed-angle".to_string(),
                "k_tc" => "--kt".to_string(),
                "k_rc" => "--kr".to_string(),
                "k_ac" => "--ka".to_string(),
                "steps" => "--steps".to_string(),
                "depth_max_m" => "--depth-max".to_string(),
                "threads" => "--threads".to_string(),
                "rpm" => "--rpm".to_string(),
                "modes" => "--modes-x/--modes-y/--modes-z".to_string(),
                other => other.to_string(),
            };
            Error::parameter(option, value, reason)
        }
        StabilityError::Numerical(m) => Error::Numerical(m),
    }
}

/// Parses `f:zeta:k[,f:zeta:k...]` (Hz, damping ratio, modal stiffness N/m) of `option`;
/// every mode is checked (f > 0, ζ ≥ 0, k > 0).
pub fn parse_modes(option: &str, text: &str) -> Result<Vec<ModalParameters>> {
    let bad = |why: String| Error::parameter(option, format!("'{text}'"), why);
    let mut modes = Vec::new();
    for (i, item) in text.split(',').enumerate() {
        let v: Vec<f64> = item
            .split(':')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad(format!("mode {}: expected f:zeta:k (Hz : - : N/m)", i + 1)))?;
        if v.len() != 3 {
            return Err(bad(format!(
                "mode {} has {} values; expected f:zeta:k (Hz : - : N/m)",
                i + 1,
                v.len()
            )));
        }
        let m = ModalParameters::new(v[0], v[1], v[2]);
        if !(m.frequency_hz.is_finite() && m.frequency_hz > 0.0) {
            return Err(bad(format!("mode {}: the frequency must be > 0 Hz", i + 1)));
        }
        if !(m.damping_ratio.is_finite() && m.damping_ratio >= 0.0) {
            return Err(bad(format!(
                "mode {}: the damping ratio must be >= 0",
                i + 1
            )));
        }
        if !(m.stiffness_n_per_m.is_finite() && m.stiffness_n_per_m > 0.0) {
            return Err(bad(format!(
                "mode {}: the modal stiffness must be > 0 N/m",
                i + 1
            )));
        }
        modes.push(m);
    }
    Ok(modes)
}

/// The structure source of `pkm lobes`: uncoupled modes along x, y, z from
/// `--modes-x`, `--modes-y`, `--modes-z` (at least one mode in all). A machine source
/// (`--machine`) would be another branch here returning a [`ToolPointStructure`].
pub fn structure_from_args(args: &mut Args) -> Result<ToolPointStructure> {
    if args.flag("--machine") {
        return machine_structure(args);
    }
    let mut dirs: [Vec<ModalParameters>; 3] = Default::default();
    for (d, option) in ["--modes-x", "--modes-y", "--modes-z"].iter().enumerate() {
        if let Some(t) = args.take::<String>(option)? {
            dirs[d] = parse_modes(option, &t)?;
        }
    }
    if dirs.iter().all(|m| m.is_empty()) {
        return Err(Error::parameter(
            "--modes-x/--modes-y/--modes-z",
            "(none)",
            "give at least one mode, e.g. --modes-x 922:0.011:1.34e6",
        ));
    }
    ToolPointStructure::from_modes(&dirs[0], &dirs[1], &dirs[2]).map_err(cli_error)
}

/// `--machine [machine options] [--servo on|off] [--cutoff HZ]`: the tool point of the
/// machine linearised at a pose (as `pkm frf`), every mode up to the cut-off (default
/// 5 kHz) in the real state-space form of `dynamics::frf` (x, y, z coupled).
fn machine_structure(args: &mut Args) -> Result<ToolPointStructure> {
    use pkm_core::dynamics::MachineModel;
    use pkm_core::dynamics::frf::{ResidualCorrection, tool_point_model};
    use pkm_core::dynamics::modal::ActuatorCondition;
    let p = super::frf::tool_point_parameters(args)?;
    let cutoff = args.take_f64("--cutoff")?.unwrap_or(5000.0);
    if !(cutoff.is_finite() && cutoff > 0.0) {
        return Err(Error::parameter("--cutoff", cutoff, "must be > 0 Hz"));
    }
    let model = MachineModel::new(p)?;
    let condition = if model.params.servo.enabled {
        ActuatorCondition::Servo
    } else {
        ActuatorCondition::Locked
    };
    let (tp, _) = tool_point_model(&model, condition, cutoff, ResidualCorrection::None)?;
    if tp.modes.is_empty() {
        return Err(Error::parameter(
            "--cutoff",
            cutoff,
            "keeps no mode of the machine: raise it",
        ));
    }
    ToolPointStructure::new(tp.a, tp.b, tp.c).map_err(cli_error)
}

/// Parses `--rpm FROM:TO:COUNT`.
fn parse_rpm(text: &str) -> Result<Vec<f64>> {
    let bad = |why: &str| Error::parameter("--rpm", format!("'{text}'"), why);
    let parts: Vec<&str> = text.split(':').collect();
    if parts.len() != 3 {
        return Err(bad("expected FROM:TO:COUNT (rpm, rpm, number of speeds)"));
    }
    let from: f64 = parts[0]
        .trim()
        .parse()
        .map_err(|_| bad("FROM is not a number"))?;
    let to: f64 = parts[1]
        .trim()
        .parse()
        .map_err(|_| bad("TO is not a number"))?;
    let count: usize = parts[2]
        .trim()
        .parse()
        .map_err(|_| bad("COUNT is not a whole number"))?;
    rpm_grid(from, to, count).map_err(|e| match e {
        StabilityError::InvalidParameter { reason, .. } => bad(&reason),
        other => cli_error(other),
    })
}

/// Parses the cut, the speeds and the options (everything but the structure source).
pub fn parse_request(args: &mut Args) -> Result<LobesRequest> {
    let mut cut = Cut {
        k_tc: AL7075_K_TC,
        k_rc: AL7075_K_RC,
        k_ac: AL7075_K_AC,
        ..Cut::default()
    };
    args.take_into("--teeth", &mut cut.teeth)?;
    args.take_f64_into("--diameter", &mut cut.diameter_m)?;
    args.take_f64_into("--helix", &mut cut.helix_deg)?;
    args.take_f64_into("--immersion", &mut cut.radial_immersion)?;
    args.take_f64_into("--feed-angle", &mut cut.feed_angle_deg)?;
    args.take_f64_into("--kt", &mut cut.k_tc)?;
    args.take_f64_into("--kr", &mut cut.k_rc)?;
    args.take_f64_into("--ka", &mut cut.k_ac)?;
    match (args.flag("--up"), args.flag("--down")) {
        (true, true) => {
            return Err(Error::parameter(
                "--up",
                "(with --down)",
                "give either --up or --down, not both",
            ));
        }
        (true, false) => cut.mode = MillingMode::Up,
        _ => cut.mode = MillingMode::Down,
    }
    cut.validate().map_err(cli_error)?;
    let rpm = match args.take::<String>("--rpm")? {
        Some(t) => parse_rpm(&t)?,
        None => rpm_grid(5000.0, 25000.0, 401).map_err(cli_error)?,
    };
    let mut options = LobesOptions::default();
    if let Some(m) = args.take::<String>("--method")? {
        options.method = DiscretizationMethod::parse(&m)
            .ok_or_else(|| Error::parameter("--method", format!("'{m}'"), "expected sd or fd"))?;
    }
    args.take_into("--steps", &mut options.steps)?;
    args.take_f64_into("--depth-max", &mut options.depth_max_m)?;
    args.take_into("--threads", &mut options.threads)?;
    options.validate().map_err(cli_error)?;
    let multiplier_at = args.take_f64("--multiplier-at")?;
    if let Some(a) = multiplier_at
        && !(a.is_finite() && a >= 0.0)
    {
        return Err(Error::parameter(
            "--multiplier-at",
            a,
            "must be a finite depth >= 0 m",
        ));
    }
    let json = args.flag("--json");
    let out = args.take::<String>("--out")?.map(PathBuf::from);
    Ok(LobesRequest {
        cut,
        rpm,
        options,
        json,
        out,
        multiplier_at,
    })
}

/// The critical Floquet multiplier μ of the discretisation (the request's method and
/// steps) at `depth` (m) at every speed of the request: |μ| < 1 is a stable cut, and a
/// deviation from the forced periodic motion changes by μ per tooth period, so a
/// time-domain simulation can be checked against ln|μ| / τ.
pub fn multipliers(
    structure: &ToolPointStructure,
    req: &LobesRequest,
    depth: f64,
) -> Result<Vec<CriticalMultiplier>> {
    let mut model = FloquetModel::new(structure, &req.cut, req.options.method, req.options.steps)
        .map_err(cli_error)?;
    req.rpm
        .iter()
        .map(|&n| {
            model.set_speed(n).map_err(cli_error)?;
            Ok(model.critical_multiplier(depth))
        })
        .collect()
}

fn multipliers_json(depth: f64, rpm: &[f64], m: &[CriticalMultiplier]) -> serde_json::Value {
    json!({
        "depth_m": depth,
        "rpm": rpm,
        "re": m.iter().map(|c| c.multiplier.re).collect::<Vec<_>>(),
        "im": m.iter().map(|c| c.multiplier.im).collect::<Vec<_>>(),
        "abs": m.iter().map(|c| c.multiplier.norm()).collect::<Vec<_>>(),
        "chatter_hz": m.iter().map(|c| c.chatter_hz).collect::<Vec<_>>(),
        "kind": m.iter().map(|c| c.kind).collect::<Vec<_>>(),
    })
}

/// The diagram of any structure for the request.
pub fn diagram(structure: &ToolPointStructure, req: &LobesRequest) -> Result<StabilityDiagram> {
    stability_diagram(structure, &req.cut, &req.rpm, &req.options).map_err(cli_error)
}

fn curve_json(c: &LobeCurve) -> serde_json::Value {
    json!({
        "rpm": c.rpm,
        "a_lim_m": c.a_lim_m,
        "chatter_hz": c.chatter_hz,
        "kind": c.kind,
    })
}

fn cell(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.6e}")).unwrap_or_default()
}

/// lobes.csv: rpm, a_lim per method (m), chatter frequency per method (Hz), kind per
/// method (empty cells where stable up to --depth-max).
fn csv(d: &StabilityDiagram) -> String {
    let m = d.discretization.method.name();
    let mut s =
        format!("rpm,a_lim_zoa_m,a_lim_{m}_m,chatter_zoa_hz,chatter_{m}_hz,kind_zoa,kind_{m}\n");
    for i in 0..d.zoa.rpm.len() {
        s += &format!(
            "{},{},{},{},{},{},{}\n",
            d.zoa.rpm[i],
            cell(d.zoa.a_lim_m[i]),
            cell(d.discretization.a_lim_m[i]),
            cell(d.zoa.chatter_hz[i]),
            cell(d.discretization.chatter_hz[i]),
            d.zoa.kind[i].name(),
            d.discretization.kind[i].name()
        );
    }
    s
}

/// (rpm, a_lim in mm); a speed stable up to the largest depth is drawn at that depth.
fn points(c: &LobeCurve, top_m: f64, keep: impl Fn(usize) -> bool) -> Vec<(f64, f64)> {
    (0..c.rpm.len())
        .filter(|&i| keep(i))
        .map(|i| (c.rpm[i], c.a_lim_m[i].unwrap_or(top_m) * 1e3))
        .collect()
}

/// lobes.png: a_lim (mm) against the speed, both methods, flip points marked.
fn chart(d: &StabilityDiagram, req: &LobesRequest) -> Chart {
    let m = d.discretization.method.name();
    let c = &req.cut;
    let top = req.options.depth_max_m;
    let title = format!(
        "Stability lobes: N = {}, a_e/D = {}, {}-milling, m = {} (stable to {} mm: drawn at {} mm)",
        c.teeth,
        c.radial_immersion,
        match c.mode {
            MillingMode::Up => "up",
            MillingMode::Down => "down",
        },
        req.options.steps,
        top * 1e3,
        top * 1e3
    );
    let mut chart = Chart::new(title, "spindle speed n [rpm]", "a_lim [mm]")
        .with(Series::new(
            format!("{m} (discretisation)"),
            points(&d.discretization, top, |_| true),
            LineStyle::Solid,
        ))
        .with(Series::new(
            "zoa (zero-order)",
            points(&d.zoa, top, |_| true),
            LineStyle::Dashed,
        ));
    let flips = points(&d.discretization, top, |i| {
        d.discretization.kind[i] == ChatterKind::Flip
    });
    if !flips.is_empty() {
        chart = chart.with(Series::new(
            format!("{m}: flip (period doubling)"),
            flips,
            LineStyle::Markers,
        ));
    }
    chart
}

fn lowest(c: &LobeCurve) -> Option<(f64, f64, f64)> {
    (0..c.rpm.len())
        .filter_map(|i| Some((c.a_lim_m[i]?, c.rpm[i], c.chatter_hz[i]?)))
        .min_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal))
}

/// The text, JSON or files of a diagram.
pub fn render(
    structure: &ToolPointStructure,
    d: &StabilityDiagram,
    req: &LobesRequest,
) -> Result<String> {
    let m = d.discretization.method.name();
    if let Some(dir) = &req.out {
        write_files(dir, d, req)?;
    }
    if req.json {
        let mut v = json!({
            "cut": req.cut,
            "states": structure.states(),
            "steps": req.options.steps,
            "depth_max_m": req.options.depth_max_m,
            "zoa": curve_json(&d.zoa),
        });
        v[m] = curve_json(&d.discretization);
        if let Some(a) = req.multiplier_at {
            v["multiplier"] = multipliers_json(a, &req.rpm, &multipliers(structure, req, a)?);
        }
        return Ok(serde_json::to_string_pretty(&v).map_err(|e| Error::Io(e.to_string()))? + "\n");
    }
    let mut s = format!(
        "stability lobes: {} speeds {:.0}..{:.0} rpm, {} states, {m} with m = {} steps, \
         depths to {} mm\n",
        req.rpm.len(),
        req.rpm.first().copied().unwrap_or(0.0),
        req.rpm.last().copied().unwrap_or(0.0),
        structure.states(),
        req.options.steps,
        req.options.depth_max_m * 1e3
    );
    for c in [&d.zoa, &d.discretization] {
        match lowest(c) {
            Some((a, n, f)) => {
                s += &format!(
                    "  lowest a_lim {}: {:.4} mm at {:.0} rpm (chatter {:.1} Hz)\n",
                    c.method.name(),
                    a * 1e3,
                    n,
                    f
                )
            }
            None => s += &format!("  {}: stable up to the largest depth\n", c.method.name()),
        }
    }
    if let Some(a) = req.multiplier_at {
        s += &format!(
            "  critical Floquet multiplier ({m}) at a_p = {:.4} mm:\n{:>11} {:>10} {:>10} {:>8} {:>7}\n",
            a * 1e3,
            "rpm",
            "|mu|",
            "arg [deg]",
            "f [Hz]",
            "kind"
        );
        for (n, c) in req.rpm.iter().zip(multipliers(structure, req, a)?) {
            s += &format!(
                "{:>11.1} {:>10.6} {:>10.3} {:>8.1} {:>7}\n",
                n,
                c.multiplier.norm(),
                c.multiplier.arg().to_degrees(),
                c.chatter_hz,
                c.kind.name()
            );
        }
    }
    if let Some(dir) = &req.out {
        s += &format!(
            "wrote\n  {}\n  {}\n",
            dir.join("lobes.csv").display(),
            dir.join("lobes.png").display()
        );
        return Ok(s);
    }
    s += &format!(
        "\n{:>9} {:>12} {:>11} {:>12} {:>11} {:>7}\n",
        "rpm",
        "zoa a [mm]",
        "zoa f [Hz]",
        format!("{m} a [mm]"),
        format!("{m} f [Hz]"),
        "kind"
    );
    let fmt = |v: Option<f64>, scale: f64, w: usize, p: usize| {
        v.map(|x| format!("{:>w$.p$}", x * scale))
            .unwrap_or_else(|| format!("{:>w$}", "-"))
    };
    for i in 0..req.rpm.len() {
        s += &format!(
            "{:>9.1} {} {} {} {} {:>7}\n",
            req.rpm[i],
            fmt(d.zoa.a_lim_m[i], 1e3, 12, 4),
            fmt(d.zoa.chatter_hz[i], 1.0, 11, 1),
            fmt(d.discretization.a_lim_m[i], 1e3, 12, 4),
            fmt(d.discretization.chatter_hz[i], 1.0, 11, 1),
            d.discretization.kind[i].name()
        );
    }
    Ok(s)
}

fn write_files(dir: &Path, d: &StabilityDiagram, req: &LobesRequest) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("lobes.csv"), csv(d))?;
    write_png(&dir.join("lobes.png"), &[chart(d, req)], 1, (1000, 620))
}

/// `pkm lobes`.
pub fn lobes_cmd(mut args: Args) -> Result<String> {
    let structure = structure_from_args(&mut args)?;
    let req = parse_request(&mut args)?;
    args.finish()?;
    let d = diagram(&structure, &req)?;
    render(&structure, &d, &req)
}
