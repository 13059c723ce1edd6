//! `pkm frf`: the tool-point receptance G(ω) of the machine (the total tooltip deviation
//! per newton of tool load), its static compliance, the tool-point mode table a lobe
//! program takes, and the truncated state-space model (`dynamics::frf`).

use super::args::Args;
use super::machine::machine_parameters;
use crate::plot::{Chart, LineStyle, Series, write_png};
use nalgebra::Matrix3;
use pkm_core::dynamics::MachineModel;
use pkm_core::dynamics::MachineParameters;
use pkm_core::dynamics::frf::{
    C64, ResidualCorrection, ToolPointModel, ToolPointModes, ToolPointSystem,
};
use pkm_core::dynamics::modal::ActuatorCondition;
use pkm_core::error::{Error, Result};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Default frequency grid (Hz) and cut-off.
const DEFAULT_FROM: f64 = 10.0;
const DEFAULT_TO: f64 = 5000.0;
const DEFAULT_POINTS: usize = 2000;

const AXES: [char; 3] = ['x', 'y', 'z'];

/// The frequency grid of `--from`, `--to`, `--points`, `--spacing`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Grid {
    from: f64,
    to: f64,
    points: usize,
    log: bool,
}

impl Grid {
    fn from_args(args: &mut Args) -> Result<Grid> {
        let (mut from, mut to, mut points) = (DEFAULT_FROM, DEFAULT_TO, DEFAULT_POINTS);
        args.take_range(&mut from, &mut to, &mut points)?;
        let log = match args.take::<String>("--spacing")?.as_deref() {
            None | Some("log") => true,
            Some("linear") => false,
            Some(other) => {
                return Err(Error::parameter(
                    "--spacing",
                    format!("'{other}'"),
                    "expected log or linear",
                ));
            }
        };
        if from < 0.0 {
            return Err(Error::parameter("--from", from, "must be ≥ 0 Hz"));
        }
        if log && from == 0.0 {
            return Err(Error::parameter(
                "--from",
                from,
                "must be > 0 Hz on a log grid (use --spacing linear to include 0 Hz)",
            ));
        }
        if to <= from {
            return Err(Error::parameter(
                "--to",
                to,
                format!("the range {from} .. {to} Hz is empty: --to must exceed --from"),
            ));
        }
        if points < 2 {
            return Err(Error::parameter("--points", points, "must be at least 2"));
        }
        Ok(Grid {
            from,
            to,
            points,
            log,
        })
    }

    fn frequencies(&self) -> Vec<f64> {
        let n = self.points - 1;
        (0..self.points)
            .map(|k| {
                let t = k as f64 / n as f64;
                if k == n {
                    self.to
                } else if self.log {
                    self.from * (self.to / self.from).powf(t)
                } else {
                    self.from + (self.to - self.from) * t
                }
            })
            .collect()
    }
}

/// `--servo on|off` (or the machine option `--no-servo`): the actuator condition.
fn actuator_condition(args: &mut Args) -> Result<Option<bool>> {
    match args.take::<String>("--servo")?.as_deref() {
        None => Ok(None),
        Some("on") => Ok(Some(true)),
        Some("off") => Ok(Some(false)),
        Some(other) => Err(Error::parameter(
            "--servo",
            format!("'{other}'"),
            "expected on or off",
        )),
    }
}

/// The machine of the tool-point commands: the machine options, `--servo on|off` and the
/// servo gains, about the static equilibrium (`pkm frf`, `pkm lobes --machine`).
pub(super) fn tool_point_parameters(args: &mut Args) -> Result<MachineParameters> {
    let servo_opt = actuator_condition(args)?;
    let mut p = machine_parameters(args)?;
    if !p.static_equilibrium {
        return Err(Error::parameter(
            "--undeformed-start",
            "(flag)",
            "does not apply: the FRF is taken about the static equilibrium",
        ));
    }
    match servo_opt {
        Some(true) if !p.servo.enabled => {
            return Err(Error::parameter(
                "--servo",
                "'on'",
                "contradicts --no-servo",
            ));
        }
        Some(on) => p.servo.enabled = on,
        None => {}
    }
    let servo = &mut p.servo;
    for (name, gain) in [
        ("--kp-theta", &mut servo.kp_theta),
        ("--kd-theta", &mut servo.kd_theta),
        ("--kp-d", &mut servo.kp_d),
        ("--kd-d", &mut servo.kd_d),
    ] {
        args.take_f64_into(name, gain)?;
    }
    p.validate()?;
    Ok(p)
}

/// `pkm frf`.
pub fn frf_cmd(mut args: Args) -> Result<String> {
    let p = tool_point_parameters(&mut args)?;
    let grid = Grid::from_args(&mut args)?;
    let cutoff = args.take_f64("--cutoff")?.unwrap_or(grid.to);
    if cutoff <= 0.0 {
        return Err(Error::parameter("--cutoff", cutoff, "must be > 0 Hz"));
    }
    let residual = if args.flag("--residual") {
        ResidualCorrection::Static
    } else {
        ResidualCorrection::None
    };
    let json = args.flag("--json");
    let out: Option<PathBuf> = args.take::<String>("--out")?.map(PathBuf::from);
    args.finish()?;

    let model = MachineModel::new(p)?;
    let condition = if model.params.servo.enabled {
        ActuatorCondition::Servo
    } else {
        ActuatorCondition::Locked
    };
    let system = ToolPointSystem::new(&model, condition)?;
    let freqs = grid.frequencies();
    let g: Vec<Matrix3<C64>> = freqs
        .iter()
        .map(|f| system.receptance(2.0 * std::f64::consts::PI * f))
        .collect::<Result<_>>()?;
    let modes = system.modes()?;
    let ss = modes.state_space(cutoff, residual)?;
    let g0 = modes.static_compliance;
    let gmax = g
        .iter()
        .map(|m| m.map(|v| v.norm()).max())
        .fold(0.0, f64::max);
    let reciprocity = g
        .iter()
        .map(|m| (m - m.transpose()).map(|v| v.norm()).max())
        .fold(0.0, f64::max)
        / gmax;
    let mut written = Vec::new();
    if let Some(dir) = &out {
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::Io(format!("cannot create {}: {e}", dir.display())))?;
        let csv = dir.join("frf.csv");
        write_csv(&csv, &freqs, &g)?;
        let png = dir.join("frf.png");
        write_plot(&png, &freqs, &g, condition)?;
        written.push(csv);
        written.push(png);
    }
    if json {
        let v = json!({
            "condition": condition,
            "quantity": "receptance of the total tooltip deviation, G = X_tool / F_tool (m/N, frame {O})",
            "q0": model.params.q0,
            "mass_ratio": model.params.mass_ratio(),
            "modes_per_direction": model.params.modes,
            "damping_zeta": model.params.damping_zeta,
            "servo": {"enabled": model.params.servo.enabled, "Kp_theta": model.params.servo.kp_theta,
                      "Kd_theta": model.params.servo.kd_theta, "Kp_d": model.params.servo.kp_d,
                      "Kd_d": model.params.servo.kd_d},
            "in_plane_set": model.shapes.in_plane_set.to_string(),
            "out_of_plane_set": model.shapes.out_of_plane_set.to_string(),
            "tool_r": [system.tool_position.x, system.tool_position.y, system.tool_position.z],
            "static_compliance": real3(&g0),
            "stiffness_asymmetry": system.stiffness_asymmetry,
            "damping_asymmetry": system.damping_asymmetry,
            "reciprocity": reciprocity,
            "frequency_hz": freqs,
            "receptance": {
                "re": g.iter().map(|m| real3(&m.map(|v| v.re))).collect::<Vec<_>>(),
                "im": g.iter().map(|m| real3(&m.map(|v| v.im))).collect::<Vec<_>>(),
            },
            "modes": modes.modes.iter().map(mode_json).collect::<Vec<_>>(),
            "state_space": state_space_json(&ss),
            "files": written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        });
        return Ok(serde_json::to_string_pretty(&v).map_err(|e| Error::Io(e.to_string()))? + "\n");
    }
    Ok(report(
        &model,
        &system,
        &modes,
        &ss,
        &freqs,
        &g,
        reciprocity,
        &written,
    ))
}

fn real3(m: &Matrix3<f64>) -> Value {
    json!(
        (0..3)
            .map(|r| (0..3).map(|c| m[(r, c)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    )
}

fn mode_json(m: &pkm_core::dynamics::frf::ToolPointMode) -> Value {
    json!({
        "frequency_hz": m.frequency_hz,
        "damped_frequency_hz": m.damped_frequency_hz,
        "damping_ratio": m.damping_ratio,
        "pole": [m.pole.re, m.pole.im],
        "oscillatory": m.is_oscillatory(),
        "residue": {"re": real3(&m.residue.map(|v| v.re)), "im": real3(&m.residue.map(|v| v.im))},
        "modal_stiffness": m.modal_stiffness,
        "kind": m.kind,
    })
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Value {
    json!(
        m.row_iter()
            .map(|r| r.iter().copied().collect::<Vec<_>>())
            .collect::<Vec<_>>()
    )
}

fn state_space_json(ss: &ToolPointModel) -> Value {
    json!({
        "cutoff_hz": ss.cutoff_hz,
        "states": ss.states(),
        "modes": ss.modes.len(),
        "truncated": ss.truncated,
        "residual_included": ss.residual_correction == ResidualCorrection::Static,
        "residual": real3(&ss.residual),
        "a": rows(&ss.a),
        "b": rows(&ss.b),
        "c": rows(&ss.c),
        "d": rows(&ss.d),
    })
}

fn write_csv(path: &Path, freqs: &[f64], g: &[Matrix3<C64>]) -> Result<()> {
    let mut s = String::from("frequency_hz");
    for i in AXES {
        for j in AXES {
            let _ = write!(s, ",G_{i}{j}_re_m_per_N,G_{i}{j}_im_m_per_N");
        }
    }
    s.push('\n');
    for (f, m) in freqs.iter().zip(g) {
        let _ = write!(s, "{f:.9e}");
        for r in 0..3 {
            for c in 0..3 {
                let _ = write!(s, ",{:.12e},{:.12e}", m[(r, c)].re, m[(r, c)].im);
            }
        }
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| Error::Io(format!("cannot write {}: {e}", path.display())))
}

fn write_plot(
    path: &Path,
    freqs: &[f64],
    g: &[Matrix3<C64>],
    condition: ActuatorCondition,
) -> Result<()> {
    let entries = [
        (0, 0, "G_xx"),
        (1, 1, "G_yy"),
        (0, 1, "G_xy"),
        (2, 2, "G_zz"),
    ];
    let what = match condition {
        ActuatorCondition::Servo => "servo on",
        ActuatorCondition::Locked => "actuators locked",
    };
    let mut mag = Chart::new(
        format!("Tool-point receptance, magnitude ({what})"),
        "frequency [Hz]",
        "log10 |G| [log10 (m/N)]",
    )
    .log_x();
    let mut phase = Chart::new(
        "Tool-point receptance, phase",
        "frequency [Hz]",
        "phase [deg]",
    )
    .log_x();
    for (r, c, name) in entries {
        let pts = |f: &dyn Fn(C64) -> f64| -> Vec<(f64, f64)> {
            freqs
                .iter()
                .zip(g)
                .map(|(x, m)| (*x, f(m[(r, c)])))
                .collect()
        };
        mag = mag.with(Series::new(
            name,
            pts(&|v: C64| v.norm().log10()),
            LineStyle::Solid,
        ));
        phase = phase.with(Series::new(
            name,
            pts(&|v: C64| {
                // In (−270°, 90°]: a driving-point receptance stays in [−180°, 0°]
                // without wrapping at −180°.
                let d = v.arg().to_degrees();
                if d > 90.0 { d - 360.0 } else { d }
            }),
            LineStyle::Solid,
        ));
    }
    write_png(path, &[mag, phase], 1, (1100, 420))
}

/// A modal stiffness for the table: "-" where the mode's resonant compliance in that
/// direction, 1/(2ζ|k|), is below 1e-9 of the largest static compliance (not seen).
fn fmt_k(k: Option<f64>, zeta: f64, g0: f64) -> String {
    match k {
        Some(v) if 1.0 / (2.0 * zeta.max(1e-6) * v.abs()) >= 1e-9 * g0 => format!("{v:.4e}"),
        _ => "-".into(),
    }
}

/// The real-mode form of the table, Σ (ω_n²/k_j) / (ω_n² − ω² + 2iζω_nω), for G_jj.
fn real_mode_fit(modes: &ToolPointModes, j: usize, omega: f64) -> C64 {
    modes
        .modes
        .iter()
        .filter_map(|m| {
            let k = m.modal_stiffness[j]?;
            let wn = 2.0 * std::f64::consts::PI * m.frequency_hz;
            Some(
                C64::new(wn * wn / k, 0.0)
                    / C64::new(wn * wn - omega * omega, 2.0 * m.damping_ratio * wn * omega),
            )
        })
        .sum()
}

#[allow(clippy::too_many_arguments)]
fn report(
    model: &MachineModel,
    system: &ToolPointSystem,
    modes: &ToolPointModes,
    ss: &ToolPointModel,
    freqs: &[f64],
    g: &[Matrix3<C64>],
    reciprocity: f64,
    written: &[PathBuf],
) -> String {
    let p = &model.params;
    let q = &p.q0;
    let mut s = String::from(
        "tool-point FRF: receptance of the total tooltip deviation, G = X_tool / F_tool \
         (m/N, frame {O})\n",
    );
    let _ = writeln!(
        s,
        "pose q0 = ({:.3}°, {:.3}°, {:.3}°, {:.4} m, {:.4} m, {:.4} m); r = {:.6}; p = {}; \
         damping.zeta = {}",
        q[0].to_degrees(),
        q[1].to_degrees(),
        q[2].to_degrees(),
        q[3],
        q[4],
        q[5],
        p.mass_ratio(),
        p.modes,
        p.damping_zeta
    );
    let _ = writeln!(
        s,
        "shapes: in-plane {}, out-of-plane {}",
        model.shapes.in_plane_set, model.shapes.out_of_plane_set
    );
    match system.condition {
        ActuatorCondition::Servo => {
            let _ = writeln!(
                s,
                "actuators: servo on (Kp_theta = {} N·m/rad, Kd_theta = {} N·m·s/rad, Kp_d = {} N/m, \
                 Kd_d = {} N·s/m)",
                p.servo.kp_theta, p.servo.kd_theta, p.servo.kp_d, p.servo.kd_d
            );
        }
        ActuatorCondition::Locked => {
            s += "actuators: locked (servo off: no actuator stiffness, so the actuated joints \
                  are held; G is the link elasticity alone)\n";
        }
    }
    let t = system.tool_position;
    let _ = writeln!(
        s,
        "linearised at the static equilibrium; tooltip = ({:.6}, {:.6}, {:.6}) m",
        t.x, t.y, t.z
    );
    let _ = writeln!(
        s,
        "reciprocity: raw stiffness asymmetry {:.2e} (of its largest entry); \
         max |G − Gᵀ| / max |G| on the grid {:.2e}\n",
        system.stiffness_asymmetry, reciprocity
    );
    s += "static compliance G(0) [µm/N]:\n";
    let _ = writeln!(s, "{:>4} {:>12} {:>12} {:>12}", "", "x", "y", "z");
    for (r, a) in AXES.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:>4} {:>12.5} {:>12.5} {:>12.5}",
            a,
            modes.static_compliance[(r, 0)] * 1e6,
            modes.static_compliance[(r, 1)] * 1e6,
            modes.static_compliance[(r, 2)] * 1e6
        );
    }
    // Peaks of the direct receptances on the grid.
    s += "\nlargest |G_jj| on the grid:";
    for (j, a) in AXES.iter().enumerate() {
        let (f, v) = freqs
            .iter()
            .zip(g)
            .map(|(f, m)| (*f, m[(j, j)].norm()))
            .fold((0.0, 0.0), |b, x| if x.1 > b.1 { x } else { b });
        let _ = write!(s, "  G_{a}{a} {:.4} µm/N at {:.2} Hz", v * 1e6, f);
    }
    s += "\n\ntool-point modes (for a lobe program: f_n, zeta and k per direction):\n";
    let _ = writeln!(
        s,
        "{:>4} {:>10} {:>10} {:>8} {:>12} {:>12} {:>12}  kind",
        "mode", "f_n [Hz]", "f_d [Hz]", "zeta", "k_x [N/m]", "k_y [N/m]", "k_z [N/m]"
    );
    let g0max = modes.static_compliance.map(|v| v.abs()).max();
    for (k, m) in modes.modes.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:>4} {:>10.3} {:>10.3} {:>8.5} {:>12} {:>12} {:>12}  {}",
            k + 1,
            m.frequency_hz,
            m.damped_frequency_hz,
            m.damping_ratio,
            fmt_k(m.modal_stiffness[0], m.damping_ratio, g0max),
            fmt_k(m.modal_stiffness[1], m.damping_ratio, g0max),
            fmt_k(m.modal_stiffness[2], m.damping_ratio, g0max),
            m.kind
        );
    }
    s += "modal stiffness k_j = −ω_n² / (2 ω_d Im R_jj), R the residue of the mode at the tool \
          (real-mode form: the term (ω_n²/k_j) / (ω_n² − ω² + 2iζω_nω) of G_jj); complete \
          residues in --json; \"-\": not seen in that direction\n";
    s += "real-mode form of the table against the full G_jj on the grid, max |error| / max |G_jj|:";
    for (j, a) in AXES.iter().enumerate() {
        let (mut err, mut big) = (0.0f64, 0.0f64);
        for (f, m) in freqs.iter().zip(g) {
            let fit = real_mode_fit(modes, j, 2.0 * std::f64::consts::PI * f);
            err = err.max((fit - m[(j, j)]).norm());
            big = big.max(m[(j, j)].norm());
        }
        let _ = write!(s, " {a} {:.2} %", 100.0 * err / big);
    }
    s += "\n";
    let res = ss.residual.map(|v| v.abs()).max();
    let _ = writeln!(
        s,
        "\nstate-space model: {} states ({} modes with f_n ≤ {} Hz, {} truncated); static \
         residual of the truncated modes max {:.3e} m/N ({:.2e} of max |G(0)|), {}",
        ss.states(),
        ss.modes.len(),
        ss.cutoff_hz,
        ss.truncated,
        res,
        res / modes.static_compliance.map(|v| v.abs()).max(),
        if ss.residual_correction == ResidualCorrection::Static {
            "included as D"
        } else {
            "not included (--residual adds it as D)"
        }
    );
    for w in written {
        let _ = writeln!(s, "wrote {}", w.display());
    }
    s
}
