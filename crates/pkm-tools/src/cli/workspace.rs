//! `pkm workspace-map`: the machine across its workspace. Over a grid of tool positions
//! (a horizontal plane or a box, offsets from the tooltip at q0), the rigid inverse
//! kinematics with the platform at its q0 orientation (`dynamics::PoseCommand`) gives the
//! pose; the machine is built there (static equilibrium, `MachineModel`), linearised
//! (`dynamics::modal`) and reduced to the tool point (`dynamics::frf`): the lowest
//! natural frequencies (actuators locked, and damped with the servo), the static tool
//! stiffness k_j = 1 / G_jj(0), the peak of |G_jj(ω)| on a frequency grid and the lowest
//! critical depth of the lobes (`milling::stability`) for a cut. Unreachable poses are
//! marked per point, not failures.

use super::args::Args;
use super::frf::tool_point_parameters;
use super::lobes::{LobesRequest, diagram, parse_request};
use milling::stability::{ToolPointStructure, rpm_grid};
use pkm_core::dynamics::frf::{ResidualCorrection, ToolPointSystem};
use pkm_core::dynamics::modal::{ActuatorCondition, linearize};
use pkm_core::dynamics::{MachineModel, MachineParameters, PoseCommand};
use pkm_core::error::{Error, Result};
use pkm_core::simulation::simulator::DEFAULT_SLIDER_MAX;
use plotters::prelude::*;
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Flags of `pkm workspace-map`.
pub const FLAGS: [&str; 7] = [
    "--json",
    "--no-servo",
    "--undeformed-start",
    "--up",
    "--down",
    "--box",
    "--no-lobes",
];

/// Default speed grid of the critical depth (coarse: 21 speeds).
const DEFAULT_RPM: (f64, f64, usize) = (5000.0, 25000.0, 21);
/// Default frequency grid of the peak compliance (that of `pkm frf`).
const DEFAULT_FREQ: (f64, f64, usize) = (10.0, 5000.0, 2000);
const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

/// Parses an axis `FROM:TO:N` (m): N ≥ 1 equally spaced values, FROM = TO when N = 1.
pub fn parse_axis(option: &str, text: &str) -> Result<Vec<f64>> {
    let bad = |why: &str| Error::parameter(option, format!("'{text}'"), why);
    let parts: Vec<&str> = text.split(':').collect();
    if parts.len() != 3 {
        return Err(bad("expected FROM:TO:N"));
    }
    let num = |s: &str, what: &str| -> Result<f64> {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(&format!("{what} is not a finite number")))
    };
    let from = num(parts[0], "FROM")?;
    let to = num(parts[1], "TO")?;
    let n: usize = parts[2]
        .trim()
        .parse()
        .map_err(|_| bad("N is not a whole number"))?;
    if n == 0 {
        return Err(bad("N = 0: the grid is empty"));
    }
    if to < from {
        return Err(bad("TO < FROM: the range is empty"));
    }
    if n == 1 {
        if to != from {
            return Err(bad("N = 1 needs FROM = TO"));
        }
        return Ok(vec![from]);
    }
    if to == from {
        return Err(bad("N > 1 needs TO > FROM"));
    }
    Ok((0..n)
        .map(|k| {
            if k == n - 1 {
                to
            } else {
                from + (to - from) * k as f64 / (n - 1) as f64
            }
        })
        .collect())
}

/// The grid of tool offsets (m) from the tooltip at q0; x fastest, then y, then z.
#[derive(Debug, Clone, PartialEq)]
pub struct ToolGrid {
    /// x offsets (m).
    pub x: Vec<f64>,
    /// y offsets (m).
    pub y: Vec<f64>,
    /// z offsets (m): one for a plane.
    pub z: Vec<f64>,
}

impl ToolGrid {
    /// Number of points.
    pub fn count(&self) -> usize {
        self.x.len() * self.y.len() * self.z.len()
    }

    /// The offset of point `k` (grid order).
    pub fn offset(&self, k: usize) -> [f64; 3] {
        let (nx, ny) = (self.x.len(), self.y.len());
        [self.x[k % nx], self.y[(k / nx) % ny], self.z[k / (nx * ny)]]
    }
}

/// What a point is.
#[derive(Debug, Clone, PartialEq)]
pub enum PointStatus {
    /// Evaluated.
    Ok,
    /// The inverse kinematics has no admissible pose (reason).
    Unreachable(String),
    /// The pose exists but the model failed there (reason).
    Failed(String),
}

/// The critical depth of a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticalDepth {
    /// Lowest a_lim of the discretisation over the speeds (m); None: stable to depth-max.
    pub a_lim_m: Option<f64>,
    /// Its speed (rpm) and chatter frequency (Hz).
    pub rpm: f64,
    /// Chatter frequency (Hz).
    pub chatter_hz: f64,
    /// Lowest a_lim of the zero-order approximation (m).
    pub zoa_a_lim_m: Option<f64>,
}

/// The machine at one tool position.
#[derive(Debug, Clone, PartialEq)]
pub struct PointResult {
    /// Offset of the commanded (rigid) tooltip from the tooltip at q0 (m).
    pub offset: [f64; 3],
    /// Status.
    pub status: PointStatus,
    /// The actuated pose q_a (rad, m).
    pub q: Option<[f64; 6]>,
    /// Static tooltip at the pose (gravity deflection included), m.
    pub tool_r: [f64; 3],
    /// Lowest natural frequencies, actuators locked (Hz).
    pub f_locked_hz: Vec<f64>,
    /// Lowest natural frequencies with the servo, damped eigenvalues (Hz).
    pub f_servo_hz: Vec<f64>,
    /// Damping ratios of `f_servo_hz`.
    pub zeta_servo: Vec<f64>,
    /// Static compliance G(0) (m/N, rows).
    pub static_compliance: [[f64; 3]; 3],
    /// Static stiffness 1 / G_jj(0) along x, y, z (N/m).
    pub stiffness: [f64; 3],
    /// max over the grid of |G_jj(ω)| (m/N) and where (Hz).
    pub peak_compliance: [f64; 3],
    /// Frequencies of the peaks (Hz).
    pub peak_hz: [f64; 3],
    /// Lowest critical depth (None with --no-lobes).
    pub lobes: Option<CriticalDepth>,
}

impl PointResult {
    fn marked(offset: [f64; 3], status: PointStatus) -> Self {
        PointResult {
            offset,
            status,
            q: None,
            tool_r: [f64::NAN; 3],
            f_locked_hz: Vec::new(),
            f_servo_hz: Vec::new(),
            zeta_servo: Vec::new(),
            static_compliance: [[f64::NAN; 3]; 3],
            stiffness: [f64::NAN; 3],
            peak_compliance: [f64::NAN; 3],
            peak_hz: [f64::NAN; 3],
            lobes: None,
        }
    }

    /// Whether the point was evaluated.
    pub fn is_ok(&self) -> bool {
        self.status == PointStatus::Ok
    }

    /// Largest peak compliance over x, y, z (m/N).
    pub fn peak_max(&self) -> f64 {
        self.peak_compliance
            .iter()
            .copied()
            .fold(f64::NAN, f64::max)
    }
}

/// What is computed at every point.
#[derive(Debug, Clone)]
pub struct MapSettings {
    /// Machine at the reference pose q0 (its tooltip is the origin of the offsets).
    pub params: MachineParameters,
    /// Number of lowest frequencies kept.
    pub frequencies: usize,
    /// Frequency grid of the peak compliance (Hz).
    pub freq_hz: Vec<f64>,
    /// Mode cut-off of the lobes' state-space model (Hz).
    pub cutoff_hz: f64,
    /// The cut and speeds of the lobes; None: no lobes.
    pub lobes: Option<LobesRequest>,
}

/// The machine at one offset; unreachable and failed poses are marked, never errors.
pub fn evaluate_point(
    settings: &MapSettings,
    command: &PoseCommand,
    base: &MachineModel,
    offset: [f64; 3],
) -> PointResult {
    let dq = match command.joints(&base.rigid, &offset) {
        Ok(dq) => dq,
        Err(e) => return PointResult::marked(offset, PointStatus::Unreachable(e.to_string())),
    };
    let mut p = settings.params.clone();
    for (q, d) in p.q0.iter_mut().zip(dq) {
        *q += d;
    }
    if let Some(i) = (0..3).find(|&i| p.q0[3 + i] > DEFAULT_SLIDER_MAX) {
        return PointResult::marked(
            offset,
            PointStatus::Unreachable(format!(
                "slider {} would be at d = {:.6} m, above its travel (slider.d_max = {} m)",
                i + 1,
                p.q0[3 + i],
                DEFAULT_SLIDER_MAX
            )),
        );
    }
    let q = p.q0;
    match evaluate_pose(settings, p, offset) {
        Ok(r) => r,
        // The rigid pose exists; a failure of the machine model there is marked as such,
        // not as unreachable, with the conditioning of the rigid mechanism there (the
        // failures seen are poses near a singularity, where the links' static deflection
        // under gravity grows and its iteration diverges, or the equilibrium is unstable).
        Err(e) => {
            let ratio = |q: &[f64; 6]| {
                base.rigid
                    .forward_from_guess(q)
                    .and_then(|dep| base.rigid.factor_dependent(q, &dep))
                    .map_or(f64::NAN, |lu| lu.pivot_ratio())
            };
            PointResult::marked(
                offset,
                PointStatus::Failed(format!(
                    "{e} (the rigid mechanism's constraint Jacobian has the pivot ratio \
                     {:.1e} here, {:.1e} at q0)",
                    ratio(&q),
                    ratio(&base.params.q0)
                )),
            )
        }
    }
}

fn evaluate_pose(
    settings: &MapSettings,
    p: MachineParameters,
    offset: [f64; 3],
) -> Result<PointResult> {
    let q = p.q0;
    let model = MachineModel::new(p)?;
    let lin = linearize(&model)?;
    let k = settings.frequencies;
    let locked = lin.modes(&model, ActuatorCondition::Locked)?;
    let mut r = PointResult::marked(offset, PointStatus::Ok);
    r.q = Some(q);
    r.f_locked_hz = locked
        .modes
        .iter()
        .take(k)
        .map(|m| m.frequency_hz)
        .collect();
    let condition = if model.params.servo.enabled {
        let servo = lin.damped_modes(&model)?;
        r.f_servo_hz = servo.modes.iter().take(k).map(|m| m.frequency_hz).collect();
        r.zeta_servo = servo
            .modes
            .iter()
            .take(k)
            .map(|m| m.damping_ratio)
            .collect();
        ActuatorCondition::Servo
    } else {
        ActuatorCondition::Locked
    };
    let system = ToolPointSystem::from_linearization(&model, &lin, condition)?;
    let t = system.tool_position;
    r.tool_r = [t.x, t.y, t.z];
    let g0 = system.static_compliance()?;
    for i in 0..3 {
        for j in 0..3 {
            r.static_compliance[i][j] = g0[(i, j)];
        }
        r.stiffness[i] = 1.0 / g0[(i, i)];
    }
    r.peak_compliance = [0.0; 3];
    for &f in &settings.freq_hz {
        let g = system.receptance(TWO_PI * f)?;
        for j in 0..3 {
            let v = g[(j, j)].norm();
            if v > r.peak_compliance[j] {
                r.peak_compliance[j] = v;
                r.peak_hz[j] = f;
            }
        }
    }
    if let Some(req) = &settings.lobes {
        let modes = system.modes()?;
        let ss = modes.state_space(settings.cutoff_hz, ResidualCorrection::None)?;
        if ss.modes.is_empty() {
            return Err(Error::parameter(
                "--cutoff",
                settings.cutoff_hz,
                "keeps no mode of the machine: raise it",
            ));
        }
        let structure = ToolPointStructure::new(ss.a, ss.b, ss.c)
            .map_err(|e| Error::Numerical(format!("tool-point structure: {e}")))?;
        let d = diagram(&structure, req)?;
        let lowest = |c: &milling::stability::LobeCurve| {
            (0..c.rpm.len())
                .filter_map(|i| {
                    Some((c.a_lim_m[i]?, c.rpm[i], c.chatter_hz[i].unwrap_or(f64::NAN)))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
        };
        let sd = lowest(&d.discretization);
        r.lobes = Some(CriticalDepth {
            a_lim_m: sd.map(|v| v.0),
            rpm: sd.map_or(f64::NAN, |v| v.1),
            chatter_hz: sd.map_or(f64::NAN, |v| v.2),
            zoa_a_lim_m: lowest(&d.zoa).map(|v| v.0),
        });
    }
    Ok(r)
}

/// The map over `grid` on `threads` threads (points handed out one at a time, results
/// in grid order); `progress` is called from the calling thread with (done, total).
pub fn workspace_map(
    settings: &MapSettings,
    grid: &ToolGrid,
    threads: usize,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<PointResult>> {
    let base = MachineModel::new(settings.params.clone())?;
    let command = PoseCommand::new(&base)?;
    let n = grid.count();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let mut out: Vec<Option<PointResult>> = vec![None; n];
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.clamp(1, n.max(1)))
            .map(|_| {
                s.spawn(|| {
                    let mut local = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        if k >= n {
                            break;
                        }
                        local.push((k, evaluate_point(settings, &command, &base, grid.offset(k))));
                        done.fetch_add(1, Ordering::Relaxed);
                    }
                    local
                })
            })
            .collect();
        loop {
            let d = done.load(Ordering::Relaxed);
            progress(d, n);
            if d >= n || handles.iter().all(|h| h.is_finished()) {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        for h in handles {
            match h.join() {
                Ok(local) => {
                    for (k, r) in local {
                        out[k] = Some(r);
                    }
                }
                Err(_) => return Err(Error::Numerical("a workspace-map thread panicked".into())),
            }
        }
        Ok(())
    })?;
    out.into_iter()
        .enumerate()
        .map(|(k, r)| r.ok_or_else(|| Error::Numerical(format!("point {k} was not computed"))))
        .collect()
}

/// `pkm workspace-map`.
pub fn workspace_map_cmd(mut args: Args) -> Result<String> {
    let json = args.flag("--json");
    let out: Option<PathBuf> = args.take::<String>("--out")?.map(PathBuf::from);
    let threads = match args.take::<usize>("--threads")? {
        Some(0) => return Err(Error::parameter("--threads", 0, "must be at least 1")),
        Some(t) => t,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let no_lobes = args.flag("--no-lobes");
    let is_box = args.flag("--box");
    let x = parse_axis(
        "--x",
        &args.take::<String>("--x")?.unwrap_or("0:0:1".into()),
    )?;
    let y = parse_axis(
        "--y",
        &args.take::<String>("--y")?.unwrap_or("0:0:1".into()),
    )?;
    let plane_z = args.take_f64("--plane-z")?;
    let z_text = args.take::<String>("--z")?;
    let z = match (is_box, plane_z, z_text) {
        (true, Some(_), _) => {
            return Err(Error::parameter(
                "--plane-z",
                "(with --box)",
                "a box takes --z FROM:TO:N, not --plane-z",
            ));
        }
        (true, None, Some(t)) => parse_axis("--z", &t)?,
        (true, None, None) => {
            return Err(Error::parameter(
                "--z",
                "(missing)",
                "--box needs --z FROM:TO:N",
            ));
        }
        (false, _, Some(_)) => {
            return Err(Error::parameter(
                "--z",
                "(without --box)",
                "--z FROM:TO:N is for --box; a plane takes --plane-z Z",
            ));
        }
        (false, z, None) => vec![z.unwrap_or(0.0)],
    };
    let grid = ToolGrid { x, y, z };
    let frequencies = args.take::<usize>("--frequencies")?.unwrap_or(3);
    if frequencies == 0 {
        return Err(Error::parameter("--frequencies", 0, "must be at least 1"));
    }
    let (mut from, mut to, mut points) = DEFAULT_FREQ;
    args.take_range(&mut from, &mut to, &mut points)?;
    if !(from > 0.0 && to > from && points >= 2) {
        return Err(Error::parameter(
            "--from/--to/--points",
            format!("{from}..{to} Hz, {points} points"),
            "need 0 < --from < --to and --points >= 2 (log grid)",
        ));
    }
    let freq_hz: Vec<f64> = (0..points)
        .map(|k| {
            if k == points - 1 {
                to
            } else {
                from * (to / from).powf(k as f64 / (points - 1) as f64)
            }
        })
        .collect();
    let cutoff_hz = args.take_f64("--cutoff")?.unwrap_or(5000.0);
    if cutoff_hz <= 0.0 {
        return Err(Error::parameter("--cutoff", cutoff_hz, "must be > 0 Hz"));
    }
    let rpm_text = args.take::<String>("--rpm")?;
    let params = tool_point_parameters(&mut args)?;
    let mut req = parse_request(&mut args)?;
    args.finish()?;
    let (f0, f1, count) = match &rpm_text {
        None => DEFAULT_RPM,
        Some(t) => {
            let v: Vec<&str> = t.split(':').collect();
            let bad = || Error::parameter("--rpm", format!("'{t}'"), "expected FROM:TO:COUNT");
            if v.len() != 3 {
                return Err(bad());
            }
            (
                v[0].trim().parse().map_err(|_| bad())?,
                v[1].trim().parse().map_err(|_| bad())?,
                v[2].trim().parse().map_err(|_| bad())?,
            )
        }
    };
    req.rpm = rpm_grid(f0, f1, count)
        .map_err(|e| Error::parameter("--rpm", format!("{f0}:{f1}:{count}"), e.to_string()))?;
    req.options.threads = 1;
    let settings = MapSettings {
        params,
        frequencies,
        freq_hz,
        cutoff_hz,
        lobes: (!no_lobes).then_some(req),
    };
    let tty = std::io::stderr().is_terminal();
    let start = Instant::now();
    let mut progress = |d: usize, n: usize| {
        if tty {
            let w = 40;
            let fill = (d * w).checked_div(n).unwrap_or(w).min(w);
            eprint!(
                "\rworkspace-map [{}{}] {d}/{n} points, {:.1} s",
                "#".repeat(fill),
                " ".repeat(w - fill),
                start.elapsed().as_secs_f64()
            );
            if d >= n {
                eprintln!();
            }
        }
    };
    let results = workspace_map(&settings, &grid, threads, &mut progress)?;
    let seconds = start.elapsed().as_secs_f64();
    let reachable = results.iter().filter(|r| r.is_ok()).count();
    if reachable == 0 {
        let first = match &results[0].status {
            PointStatus::Unreachable(m) | PointStatus::Failed(m) => m.clone(),
            PointStatus::Ok => String::new(),
        };
        return Err(Error::parameter(
            if is_box { "--z" } else { "--plane-z" },
            format!("{:?}", grid.z),
            format!("no point of the grid is reachable (first point: {first})"),
        ));
    }
    let command0 = {
        let base = MachineModel::new(settings.params.clone())?;
        PoseCommand::new(&base)?.tool0
    };
    let mut written = Vec::new();
    if let Some(dir) = &out {
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::Io(format!("cannot create {}: {e}", dir.display())))?;
        let csv = dir.join("workspace.csv");
        std::fs::write(&csv, csv_text(&settings, &results))
            .map_err(|e| Error::Io(format!("cannot write {}: {e}", csv.display())))?;
        written.push(csv);
        written.extend(write_maps(dir, &settings, &grid, &results)?);
    }
    let rate = results.len() as f64 / seconds;
    if json {
        let v = json!({
            "origin_tool_r": [command0.x, command0.y, command0.z],
            "offsets": "tool positions are offsets (m) from the rigid tooltip at q0, platform orientation of q0",
            "condition": if settings.params.servo.enabled { "servo" } else { "locked" },
            "grid": {"x": grid.x, "y": grid.y, "z": grid.z, "box": is_box},
            "lobes": settings.lobes.as_ref().map(|r| json!({"cut": r.cut, "rpm": r.rpm, "steps": r.options.steps, "depth_max_m": r.options.depth_max_m})),
            "points": results.iter().map(point_json).collect::<Vec<_>>(),
            "reachable": reachable,
            "threads": threads,
            "seconds": seconds,
            "points_per_second": rate,
            "files": written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        });
        return Ok(serde_json::to_string_pretty(&v).map_err(|e| Error::Io(e.to_string()))? + "\n");
    }
    Ok(report(
        &settings, &grid, &results, command0, threads, seconds, &written,
    ))
}

fn nan_null(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

fn point_json(r: &PointResult) -> Value {
    let (status, reason) = match &r.status {
        PointStatus::Ok => ("ok", None),
        PointStatus::Unreachable(m) => ("unreachable", Some(m.clone())),
        PointStatus::Failed(m) => ("failed", Some(m.clone())),
    };
    json!({
        "offset": r.offset,
        "status": status,
        "reason": reason,
        "q0": r.q,
        "tool_r": r.tool_r.map(nan_null),
        "f_locked_hz": r.f_locked_hz,
        "f_servo_hz": r.f_servo_hz,
        "zeta_servo": r.zeta_servo,
        "static_compliance": r.static_compliance.map(|row| row.map(nan_null)),
        "stiffness_n_per_m": r.stiffness.map(nan_null),
        "peak_compliance_m_per_n": r.peak_compliance.map(nan_null),
        "peak_hz": r.peak_hz.map(nan_null),
        "lobes": r.lobes.map(|l| json!({"a_lim_m": l.a_lim_m, "rpm": nan_null(l.rpm),
            "chatter_hz": nan_null(l.chatter_hz), "zoa_a_lim_m": l.zoa_a_lim_m})),
    })
}

fn cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.9e}")
    } else {
        String::new()
    }
}

fn csv_text(settings: &MapSettings, results: &[PointResult]) -> String {
    let k = settings.frequencies;
    let mut s = String::from("x_m,y_m,z_m,status");
    for i in 1..=k {
        let _ = write!(s, ",f_locked_{i}_hz");
    }
    for i in 1..=k {
        let _ = write!(s, ",f_servo_{i}_hz,zeta_servo_{i}");
    }
    s += ",k_x_n_per_m,k_y_n_per_m,k_z_n_per_m,peak_G_xx_m_per_n,peak_G_yy_m_per_n,\
          peak_G_zz_m_per_n,peak_xx_hz,peak_yy_hz,peak_zz_hz,a_lim_min_m,a_lim_rpm,\
          chatter_hz,zoa_a_lim_min_m,theta1_rad,theta2_rad,theta3_rad,d1_m,d2_m,d3_m,reason\n";
    for r in results {
        let (status, reason) = match &r.status {
            PointStatus::Ok => ("ok", String::new()),
            PointStatus::Unreachable(m) => ("unreachable", m.replace(['"', '\n'], "'")),
            PointStatus::Failed(m) => ("failed", m.replace(['"', '\n'], "'")),
        };
        let _ = write!(
            s,
            "{},{},{},{status}",
            r.offset[0], r.offset[1], r.offset[2]
        );
        for i in 0..k {
            let _ = write!(
                s,
                ",{}",
                cell(r.f_locked_hz.get(i).copied().unwrap_or(f64::NAN))
            );
        }
        for i in 0..k {
            let _ = write!(
                s,
                ",{},{}",
                cell(r.f_servo_hz.get(i).copied().unwrap_or(f64::NAN)),
                cell(r.zeta_servo.get(i).copied().unwrap_or(f64::NAN))
            );
        }
        for v in r
            .stiffness
            .iter()
            .chain(&r.peak_compliance)
            .chain(&r.peak_hz)
        {
            let _ = write!(s, ",{}", cell(*v));
        }
        let l = r.lobes.unwrap_or(CriticalDepth {
            a_lim_m: None,
            rpm: f64::NAN,
            chatter_hz: f64::NAN,
            zoa_a_lim_m: None,
        });
        let _ = write!(
            s,
            ",{},{},{},{}",
            cell(l.a_lim_m.unwrap_or(f64::NAN)),
            cell(l.rpm),
            cell(l.chatter_hz),
            cell(l.zoa_a_lim_m.unwrap_or(f64::NAN))
        );
        for v in r.q.unwrap_or([f64::NAN; 6]) {
            let _ = write!(s, ",{}", cell(v));
        }
        let _ = writeln!(s, ",\"{reason}\"");
    }
    s
}

fn report(
    settings: &MapSettings,
    grid: &ToolGrid,
    results: &[PointResult],
    origin: nalgebra::Vector3<f64>,
    threads: usize,
    seconds: f64,
    written: &[PathBuf],
) -> String {
    let reachable = results.iter().filter(|r| r.is_ok()).count();
    let mut s = format!(
        "workspace map: {} x {} x {} tool positions, offsets (m) from the rigid tooltip at q0 \
         = ({:.6}, {:.6}, {:.6}) m, platform orientation of q0; {} reachable; actuators: {}\n",
        grid.x.len(),
        grid.y.len(),
        grid.z.len(),
        origin.x,
        origin.y,
        origin.z,
        reachable,
        if settings.params.servo.enabled {
            "servo"
        } else {
            "locked"
        }
    );
    let _ = writeln!(
        s,
        "{} points in {seconds:.2} s on {threads} threads: {:.2} points/s\n",
        results.len(),
        results.len() as f64 / seconds
    );
    let _ = writeln!(
        s,
        "{:>9} {:>9} {:>9} {:>10} {:>10} {:>9} {:>9} {:>9} {:>11} {:>10}",
        "x [mm]",
        "y [mm]",
        "z [mm]",
        "f_lock[Hz]",
        "f_serv[Hz]",
        "k_x[N/um]",
        "k_y[N/um]",
        "k_z[N/um]",
        "peak[um/N]",
        "a_lim [mm]"
    );
    for r in results {
        let _ = write!(
            s,
            "{:>9.3} {:>9.3} {:>9.3}",
            r.offset[0] * 1e3,
            r.offset[1] * 1e3,
            r.offset[2] * 1e3
        );
        match &r.status {
            PointStatus::Ok => {
                let f = |v: Option<&f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
                let a = r
                    .lobes
                    .map(|l| {
                        l.a_lim_m
                            .map_or("stable".into(), |a| format!("{:.4}", a * 1e3))
                    })
                    .unwrap_or_else(|| "-".into());
                let _ = writeln!(
                    s,
                    " {:>10} {:>10} {:>9.3} {:>9.3} {:>9.3} {:>11.4} {:>10}",
                    f(r.f_locked_hz.first()),
                    f(r.f_servo_hz.first()),
                    r.stiffness[0] * 1e-6,
                    r.stiffness[1] * 1e-6,
                    r.stiffness[2] * 1e-6,
                    r.peak_max() * 1e6,
                    a
                );
            }
            PointStatus::Unreachable(m) => {
                let _ = writeln!(s, "  unreachable: {m}");
            }
            PointStatus::Failed(m) => {
                let _ = writeln!(s, "  failed: {m}");
            }
        }
    }
    for w in written {
        let _ = writeln!(s, "wrote {}", w.display());
    }
    s
}

// ---------------------------------------------------------------- heat maps

const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::Io(format!("plot: {e}"))
}

/// Viridis (van der Walt & Smith, matplotlib) by linear interpolation of five stops.
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// One panel: values on the (x, y) cells of a layer (None: unreachable).
struct HeatPanel {
    title: String,
    values: Vec<Option<f64>>,
}

fn write_heat_png(
    path: &Path,
    unit: &str,
    grid: &ToolGrid,
    panels: &[HeatPanel],
    cols: usize,
) -> Result<()> {
    register_font();
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols);
    let (pw, ph) = (620u32, 520u32);
    let root = BitMapBackend::new(path, (pw * cols as u32, ph * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in panels.iter().flat_map(|p| p.values.iter().flatten()) {
        if v.is_finite() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi <= lo {
        hi = lo + lo.abs().max(1e-12) * 1e-6;
    }
    for (panel, area) in panels.iter().zip(root.split_evenly((rows, cols)).iter()) {
        let (map_area, bar_area) = area.split_horizontally(pw - 110);
        draw_heat(panel, &map_area, grid, (lo, hi))?;
        draw_bar(&bar_area, unit, (lo, hi))?;
    }
    root.present().map_err(plot_error)
}

/// The cell edges of axis values v (mm): midpoints, half a step outside the ends.
fn edges(v: &[f64]) -> Vec<f64> {
    let mm: Vec<f64> = v.iter().map(|x| x * 1e3).collect();
    if mm.len() == 1 {
        return vec![mm[0] - 0.5, mm[0] + 0.5];
    }
    let mut e = vec![mm[0] - 0.5 * (mm[1] - mm[0])];
    for w in mm.windows(2) {
        e.push(0.5 * (w[0] + w[1]));
    }
    let n = mm.len();
    e.push(mm[n - 1] + 0.5 * (mm[n - 1] - mm[n - 2]));
    e
}

fn draw_heat(
    panel: &HeatPanel,
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    grid: &ToolGrid,
    (lo, hi): (f64, f64),
) -> Result<()> {
    let (ex, ey) = (edges(&grid.x), edges(&grid.y));
    let (nx, ny) = (grid.x.len(), grid.y.len());
    let mut ctx = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 18))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(ex[0]..ex[nx], ey[0]..ey[ny])
        .map_err(plot_error)?;
    ctx.configure_mesh()
        .disable_mesh()
        .x_desc("tool offset x [mm]")
        .y_desc("tool offset y [mm]")
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(plot_error)?;
    let reach = |ix: isize, iy: isize| -> bool {
        ix >= 0
            && iy >= 0
            && (ix as usize) < nx
            && (iy as usize) < ny
            && panel.values[iy as usize * nx + ix as usize].is_some()
    };
    let mut cells = Vec::new();
    let mut boundary = Vec::new();
    for iy in 0..ny {
        for ix in 0..nx {
            let (x0, x1, y0, y1) = (ex[ix], ex[ix + 1], ey[iy], ey[iy + 1]);
            let colour = match panel.values[iy * nx + ix] {
                Some(v) => viridis((v - lo) / (hi - lo)),
                None => RGBColor(215, 215, 215),
            };
            cells.push(Rectangle::new([(x0, y0), (x1, y1)], colour.filled()));
            if panel.values[iy * nx + ix].is_none() {
                continue;
            }
            let (i, j) = (ix as isize, iy as isize);
            if !reach(i - 1, j) {
                boundary.push(vec![(x0, y0), (x0, y1)]);
            }
            if !reach(i + 1, j) {
                boundary.push(vec![(x1, y0), (x1, y1)]);
            }
            if !reach(i, j - 1) {
                boundary.push(vec![(x0, y0), (x1, y0)]);
            }
            if !reach(i, j + 1) {
                boundary.push(vec![(x0, y1), (x1, y1)]);
            }
        }
    }
    ctx.draw_series(cells).map_err(plot_error)?;
    ctx.draw_series(
        boundary
            .into_iter()
            .map(|seg| PathElement::new(seg, BLACK.stroke_width(3))),
    )
    .map_err(plot_error)?;
    Ok(())
}

fn draw_bar(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    unit: &str,
    (lo, hi): (f64, f64),
) -> Result<()> {
    let mut ctx = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(56)
        .margin_right(8)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(plot_error)?;
    ctx.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(unit)
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .draw()
        .map_err(plot_error)?;
    let steps = 64;
    ctx.draw_series((0..steps).map(|k| {
        let a = lo + (hi - lo) * k as f64 / steps as f64;
        let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            viridis((k as f64 + 0.5) / steps as f64).filled(),
        )
    }))
    .map_err(plot_error)?;
    Ok(())
}

/// The heat maps: one file per quantity, a panel per z layer (and per direction).
fn write_maps(
    dir: &Path,
    settings: &MapSettings,
    grid: &ToolGrid,
    results: &[PointResult],
) -> Result<Vec<PathBuf>> {
    let layer = grid.x.len() * grid.y.len();
    let panels = |name: &str, f: &dyn Fn(&PointResult) -> Option<f64>| -> Vec<HeatPanel> {
        grid.z
            .iter()
            .enumerate()
            .map(|(iz, z)| HeatPanel {
                title: format!("{name}, z offset {:.1} mm", z * 1e3),
                values: results[iz * layer..(iz + 1) * layer]
                    .iter()
                    .map(|r| {
                        if r.is_ok() {
                            f(r).filter(|v| v.is_finite())
                        } else {
                            None
                        }
                    })
                    .collect(),
            })
            .collect()
    };
    let cols = grid.z.len().min(3);
    let mut files = Vec::new();
    let mut put = |file: &str, unit: &str, p: Vec<HeatPanel>, cols: usize| -> Result<()> {
        let path = dir.join(file);
        write_heat_png(&path, unit, grid, &p, cols)?;
        files.push(path);
        Ok(())
    };
    if settings.params.servo.enabled {
        put(
            "f_servo.png",
            "f [Hz]",
            panels("lowest frequency, servo on", &|r| {
                r.f_servo_hz.first().copied()
            }),
            cols,
        )?;
    }
    put(
        "f_locked.png",
        "f [Hz]",
        panels("lowest frequency, actuators locked", &|r| {
            r.f_locked_hz.first().copied()
        }),
        cols,
    )?;
    let mut stiff = Vec::new();
    for (j, a) in ['x', 'y', 'z'].iter().enumerate() {
        stiff.extend(panels(&format!("static stiffness k_{a}"), &|r| {
            Some(r.stiffness[j] * 1e-6)
        }));
    }
    // Layers in rows, directions in columns.
    let nz = grid.z.len();
    let stiff: Vec<HeatPanel> = {
        let mut by_layer: Vec<Option<HeatPanel>> = stiff.into_iter().map(Some).collect();
        let mut v = Vec::new();
        for iz in 0..nz {
            for j in 0..3 {
                if let Some(p) = by_layer[j * nz + iz].take() {
                    v.push(p);
                }
            }
        }
        v
    };
    put("stiffness.png", "k [N/µm]", stiff, 3)?;
    put(
        "peak_compliance.png",
        "max |G_jj| [µm/N]",
        panels("peak compliance max_j,ω |G_jj|", &|r| {
            Some(r.peak_max() * 1e6)
        }),
        cols,
    )?;
    if settings.lobes.is_some() {
        let top = settings
            .lobes
            .as_ref()
            .map_or(0.0, |r| r.options.depth_max_m);
        put(
            "a_lim.png",
            "a_lim [mm]",
            panels("lowest critical depth a_lim", &|r| {
                r.lobes.map(|l| l.a_lim_m.unwrap_or(top) * 1e3)
            }),
            cols,
        )?;
    }
    Ok(files)
}
