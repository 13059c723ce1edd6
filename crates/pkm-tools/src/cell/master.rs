//! A fixed-step master of the milling cell (MILLING.md Sec. 5) over the C API of the two
//! FMUs, the Rust twin of `tests/fmpy/cell.py` (same order of exchange, same holds):
//! at each communication point t_k = k h, read PkmFlex `tool.deviation` (and `tool.v`),
//! set MillingForce `dr` (and with [`Holds::Both`] its derivative `tool.v`, exact while
//! no motion is commanded) and the depth `a_p(t_k)`, read MillingForce `F_tool` (the
//! force for the deviation at t_k) and with [`Holds::Force`] or [`Holds::Both`] its
//! first derivative, set PkmFlex `F_tool` (and its input derivative), then step both.
//! PkmFlex's deviation depends directly on no force input (only on the motion commands,
//! which the cell leaves at zero), so this order has no
//! algebraic loop; the coupling lags only by the hold of the force over a step.

use super::importer::FmuLibrary;
use pkm_core::error::{Error, Result};

/// How the coupling variables are held over a communication step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Holds {
    /// Zero-order hold of every coupling variable.
    None,
    /// First-order hold of the force (MillingForce's output derivatives).
    Force,
    /// First-order hold of the force and of the deviation.
    Both,
}

/// The depth of cut over time: 0 before `t_in`, a linear ramp over `ramp` to `depth`,
/// held, and (if `t_out` is given) a ramp back to 0 from `t_out`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthProfile {
    /// Axial depth of the cut (m).
    pub depth: f64,
    /// Start of the ramp in (s).
    pub t_in: f64,
    /// Duration of each ramp (s).
    pub ramp: f64,
    /// Start of the ramp out (s).
    pub t_out: Option<f64>,
}

impl DepthProfile {
    /// a_p(t) (m).
    pub fn at(&self, t: f64) -> f64 {
        let up = ((t - self.t_in) / self.ramp).clamp(0.0, 1.0);
        let down = self
            .t_out
            .map_or(1.0, |t_out| 1.0 - ((t - t_out) / self.ramp).clamp(0.0, 1.0));
        self.depth * up.min(down)
    }
}

/// A cell run.
#[derive(Debug, Clone)]
pub struct CellOptions {
    /// Communication step (s).
    pub step: f64,
    /// Number of communication steps.
    pub steps: usize,
    /// The depth of cut.
    pub depth: DepthProfile,
    /// Spindle speed (rpm).
    pub speed_rpm: f64,
    /// PkmFlex `solver.method` (1 radau, 2 linearized).
    pub method: i32,
    /// PkmFlex `damping.zeta` (MILLING.md Sec. 5: 0.02).
    pub zeta: f64,
    /// Holds of the coupling.
    pub holds: Holds,
    /// Keep the time series (off for benchmarks).
    pub record: bool,
}

/// The time series of a cell run, at the communication points.
#[derive(Debug, Clone, Default)]
pub struct CellRun {
    /// t_k (s).
    pub time: Vec<f64>,
    /// PkmFlex `tool.deviation` (m).
    pub deviation: Vec<[f64; 3]>,
    /// MillingForce `F_tool` (N).
    pub force: Vec<[f64; 3]>,
    /// a_p(t_k) (m).
    pub depth: Vec<f64>,
    /// Wall-clock time of the stepping loop (s), initialization excluded.
    pub wall: f64,
}

/// Runs the cell with the FMUs' libraries `machine` (PkmFlex) and `cutting`
/// (MillingForce).
pub fn run_cell(machine: &FmuLibrary, cutting: &FmuLibrary, o: &CellOptions) -> Result<CellRun> {
    if !(o.step.is_finite() && o.step > 0.0) {
        return Err(Error::parameter("--step", o.step, "must be finite and > 0"));
    }
    let vrs = |lib: &FmuLibrary, names: &[&str]| -> Result<Vec<u32>> {
        names.iter().map(|n| lib.vr(n)).collect()
    };
    let deviation = vrs(
        machine,
        &[
            "tool.deviation[1]",
            "tool.deviation[2]",
            "tool.deviation[3]",
        ],
    )?;
    let velocity = vrs(machine, &["tool.v[1]", "tool.v[2]", "tool.v[3]"])?;
    let load = vrs(machine, &["F_tool[1]", "F_tool[2]", "F_tool[3]"])?;
    let dr = vrs(cutting, &["dr[1]", "dr[2]", "dr[3]"])?;
    let force = vrs(cutting, &["F_tool[1]", "F_tool[2]", "F_tool[3]"])?;
    let (a_p, speed) = (cutting.vr("a_p")?, cutting.vr("n")?);

    let mut pkm = machine.instantiate("machine")?;
    let mut mf = cutting.instantiate("cutting")?;
    pkm.enter_initialization(None)?;
    pkm.set_integer(&[machine.vr("solver.method")?], &[o.method])?;
    pkm.set_real(&[machine.vr("damping.zeta")?], &[o.zeta])?;
    pkm.exit_initialization()?;
    mf.enter_initialization(None)?;
    mf.set_real(&[speed], &[o.speed_rpm])?;
    mf.exit_initialization()?;

    let mut run = CellRun::default();
    let (mut x, mut v, mut f, mut fd) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
    let start = std::time::Instant::now();
    for k in 0..=o.steps {
        let t = k as f64 * o.step;
        pkm.get_real(&deviation, &mut x)?;
        mf.set_real(&dr, &x)?;
        if o.holds == Holds::Both {
            pkm.get_real(&velocity, &mut v)?;
            mf.set_input_derivatives(&dr, &v)?;
        }
        let depth = o.depth.at(t);
        mf.set_real(&[a_p], &[depth])?;
        mf.get_real(&force, &mut f)?;
        if o.record {
            run.time.push(t);
            run.deviation.push(x);
            run.force.push(f);
            run.depth.push(depth);
        }
        if k == o.steps {
            break;
        }
        pkm.set_real(&load, &f)?;
        if o.holds != Holds::None {
            mf.output_derivatives(&force, &mut fd)?;
            pkm.set_input_derivatives(&load, &fd)?;
        }
        pkm.do_step(t, o.step).map_err(|e| at(e, t))?;
        mf.do_step(t, o.step).map_err(|e| at(e, t))?;
    }
    run.wall = start.elapsed().as_secs_f64();
    Ok(run)
}

fn at(e: Error, t: f64) -> Error {
    Error::Io(format!("{e} at t = {t:e} s"))
}
