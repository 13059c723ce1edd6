//! The mechanistic cutting-force model of end milling with regenerative chip thickness
//! (MILLING.md Secs. 2-4), stepped like a fixed-step co-simulation slave: set the inputs
//! at a communication point, read the outputs for them, step to the next point.
//!
//! Per slice of height dz = a_p/M at mid-height z_k and per tooth j in the cut
//! (φ_j ∈ [φ_st, φ_ex] and h > 0), with h of [`crate::surface`]:
//!
//!   dF_t = (K_tc h + K_te) dz,  dF_r = (K_rc h + K_re) dz,  dF_a = (K_ac h + K_ae) dz,
//!   F_x = Σ (−dF_t cos φ − dF_r sin φ),  F_y = Σ (dF_t sin φ − dF_r cos φ),  F_z = Σ dF_a
//!
//! in {F}, rotated to {O} (F_z along +z_O). The force acts on the tool.
//!
//! Time semantics (MILLING.md Sec. 4): the outputs at a communication point are those of
//! the inputs at that point (dr, a_p, n, f_z all act at once: f_z through the static chip
//! N f_z Δ/2π, n through φ̇ in the derivative). A step [t, t+h] holds n (the spindle
//! angle grows by 2π n h / 60), a_p and f_z. The displacement is sampled at the
//! communication points and interpolated linearly in spindle angle between them; where
//! the teeth cut during a step is decided when the step is closed, i.e. at the next step
//! call, from the chips at both its ends ([`crate::surface`]; the outputs in between
//! account for it: a tooth meets the surface of the last decided cutting passage, and for
//! steps longer than a pitch the open step is settled on a copy first). `dr_dot` (the
//! input derivative, 0 if not given) enters only the output derivative `force_rate`.

use crate::cutter::{Cutter, MillingError};
use crate::surface::{
    DisplacementHistory, EdgeAngles, MAX_HISTORY_SAMPLES, PassageMemo, RegenerativeSurface, Sample,
    SteadyCut, SurfaceGrid, SurfaceMap, decode_passage,
};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// MILLING.md Sec. 3 default spindle speed (rpm).
pub const DEFAULT_SPINDLE_SPEED: f64 = 30_000.0;
/// MILLING.md Sec. 3 default feed per tooth (m).
pub const DEFAULT_FEED_PER_TOOTH: f64 = 5e-6;

/// Ω = 2π n / 60 (rad/s) of a speed n in rpm.
#[inline]
pub fn spindle_rate(n_rpm: f64) -> f64 {
    n_rpm * (TAU / 60.0)
}

/// The inputs at a communication point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    /// Tool displacement relative to the workpiece, in {O} (m): PkmFlex's total tooltip
    /// deviation. Only x and y enter the chip (rotated into {F} by ψ).
    pub dr: [f64; 3],
    /// Its time derivative (m/s), e.g. from fmi2SetRealInputDerivatives (0 = not given);
    /// it enters only the output derivative [`Outputs::force_rate`].
    pub dr_dot: [f64; 3],
    /// Axial depth of cut a_p ≥ 0 (m).
    pub a_p: f64,
    /// Spindle speed n ≥ 0 (rpm).
    pub n: f64,
    /// Feed per tooth f_z ≥ 0 (m).
    pub f_z: f64,
}

impl Default for Inputs {
    /// dr = 0, a_p = 0, n = 30,000 rpm, f_z = 5 µm (MILLING.md Sec. 4 start values).
    fn default() -> Self {
        Inputs {
            dr: [0.0; 3],
            dr_dot: [0.0; 3],
            a_p: 0.0,
            n: DEFAULT_SPINDLE_SPEED,
            f_z: DEFAULT_FEED_PER_TOOTH,
        }
    }
}

fn input(name: &str, value: f64, ok: bool, requirement: &str) -> Result<(), MillingError> {
    if ok {
        Ok(())
    } else {
        Err(MillingError::Input {
            name: name.to_string(),
            value,
            requirement: requirement.to_string(),
        })
    }
}

impl Inputs {
    /// Errors name the input (`dr[1]`…`dr[3]`, `der(dr[1])`…, `a_p`, `n`, `f_z`).
    pub fn validate(&self) -> Result<(), MillingError> {
        const DR: [&str; 3] = ["dr[1]", "dr[2]", "dr[3]"];
        const DR_DOT: [&str; 3] = ["der(dr[1])", "der(dr[2])", "der(dr[3])"];
        for i in 0..3 {
            input(
                DR[i],
                self.dr[i],
                self.dr[i].is_finite(),
                "must be finite (m)",
            )?;
            input(
                DR_DOT[i],
                self.dr_dot[i],
                self.dr_dot[i].is_finite(),
                "must be finite (m/s)",
            )?;
        }
        input(
            "a_p",
            self.a_p,
            self.a_p.is_finite() && self.a_p >= 0.0,
            "the axial depth must be finite and >= 0 (m)",
        )?;
        input(
            "n",
            self.n,
            self.n.is_finite() && self.n >= 0.0,
            "the spindle speed must be finite and >= 0 (rpm)",
        )?;
        input(
            "f_z",
            self.f_z,
            self.f_z.is_finite() && self.f_z >= 0.0,
            "the feed per tooth must be finite and >= 0 (m)",
        )
    }
}

/// The outputs at the current communication point.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outputs {
    /// F_tool: the cutting force on the tool, in {O} (N).
    pub force: [f64; 3],
    /// dF_tool/dt (N/s), analytic: the teeth turn at φ̇ = Ω (current n), the chip changes
    /// with `dr_dot` and with the history slope at the previous passage. Entry and exit
    /// of teeth (jumps of the force) are not in it.
    pub force_rate: [f64; 3],
    /// Cutting power (W): Ω · torque = Σ dF_t · (Ω D/2), the tangential forces times the
    /// cutting speed.
    pub power: f64,
    /// Spindle torque Σ dF_t · D/2 (N m), resisting the rotation.
    pub torque: f64,
    /// The largest chip thickness of the teeth in the cut (m; 0 if none or a_p = 0).
    pub max_chip: f64,
    /// Teeth in the cut, averaged over the slices: Σ_cutting (slice, tooth) 1/M
    /// (an integer for straight flutes; 0 if a_p = 0).
    pub teeth_in_cut: f64,
}

/// One (slice, tooth) edge inside the immersion, for diagnostics and tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Engagement {
    pub slice: usize,
    pub tooth: usize,
    /// Mid-height z_k (m).
    pub height: f64,
    /// Immersion angle φ ∈ [φ_st, φ_ex] (rad).
    pub angle: f64,
    /// Chip thickness h (m; the tooth cuts iff h > 0).
    pub chip: f64,
    /// dh/dt (m/s).
    pub chip_rate: f64,
    /// The tooth that left the surface, and the spindle angle since it passed (rad).
    pub previous_tooth: usize,
    pub gap: f64,
}

/// Options of [`MillingForceModel::new`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelOptions {
    /// Time of the first communication point (s).
    pub start_time: f64,
    /// Spindle angle Φ at the start (rad): tooth 0 of the tip slice at φ = Φ.
    pub initial_spindle_angle: f64,
}

impl Default for ModelOptions {
    fn default() -> Self {
        ModelOptions {
            start_time: 0.0,
            initial_spindle_angle: 0.0,
        }
    }
}

/// Everything that influences the future of a [`MillingForceModel`] (with its cutter):
/// plain numbers and vectors, for the FMU-state bytes. [`MillingState::to_words`] and
/// [`MillingState::from_words`] give one f64 layout of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MillingState {
    /// Current time (s).
    pub time: f64,
    /// Spindle angle Φ at `time` (rad, unbounded).
    pub spindle_angle: f64,
    /// false until the first step: the prehistory (a steady cut) follows the inputs.
    pub started: bool,
    /// The current inputs ([`Inputs`]).
    pub dr: [f64; 3],
    pub dr_dot: [f64; 3],
    pub a_p: f64,
    pub n: f64,
    pub f_z: f64,
    /// a_p and f_z at the last history sample (m).
    pub processed_depth: f64,
    pub processed_feed: f64,
    /// Displacement history (strictly increasing angles, non-decreasing times; x, y in
    /// {F}, m); equal lengths, 1..=MAX_HISTORY_SAMPLES.
    pub history_angle: Vec<f64>,
    pub history_time: Vec<f64>,
    pub history_x: Vec<f64>,
    pub history_y: Vec<f64>,
    /// Surface map, slice-major (slices × cells): the latest and previous cutting
    /// passage codes r·N + i (integers), with the displacement (m, {F}) at each.
    pub surface_latest: Vec<f64>,
    pub surface_latest_x: Vec<f64>,
    pub surface_latest_y: Vec<f64>,
    pub surface_previous: Vec<f64>,
    pub surface_previous_x: Vec<f64>,
    pub surface_previous_y: Vec<f64>,
    /// The chip of each edge at the last history sample (m; index k·N + j, slices × teeth;
    /// 0 outside the immersion).
    pub edge_chip: Vec<f64>,
}

/// Tag of the [`MillingState::to_words`] layout.
pub const STATE_FORMAT: f64 = 1.0;

fn state_error(field: &str, problem: impl Into<String>) -> MillingError {
    MillingError::State {
        field: field.to_string(),
        problem: problem.into(),
    }
}

fn all_finite(field: &str, v: &[f64]) -> Result<(), MillingError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(state_error(
            &format!("{field}[{i}]"),
            format!("{} is not finite", v[i]),
        )),
        None => Ok(()),
    }
}

impl MillingState {
    fn inputs(&self) -> Inputs {
        Inputs {
            dr: self.dr,
            dr_dot: self.dr_dot,
            a_p: self.a_p,
            n: self.n,
            f_z: self.f_z,
        }
    }

    /// Checks the state against the cutter it is to be restored into: finite values,
    /// valid inputs, history lengths, strictly increasing angles, non-decreasing times
    /// not after `time`, surface-map sizes (slices × cells of this cutter) and passage
    /// codes (integers).
    pub fn validate(&self, cutter: &Cutter) -> Result<(), MillingError> {
        all_finite("time", &[self.time])?;
        all_finite("spindle_angle", &[self.spindle_angle])?;
        for (field, v) in [
            ("processed_depth", self.processed_depth),
            ("processed_feed", self.processed_feed),
        ] {
            all_finite(field, &[v])?;
            if v < 0.0 {
                return Err(state_error(field, format!("{v} is negative")));
            }
        }
        self.inputs().validate().map_err(|e| match e {
            MillingError::Input {
                name,
                value,
                requirement,
            } => state_error(&name, format!("{value}: {requirement}")),
            other => other,
        })?;
        let n = self.history_angle.len();
        if n == 0 || n > MAX_HISTORY_SAMPLES {
            return Err(state_error(
                "history_angle",
                format!("{n} samples, expected 1..={MAX_HISTORY_SAMPLES}"),
            ));
        }
        for (field, v) in [
            ("history_time", &self.history_time),
            ("history_x", &self.history_x),
            ("history_y", &self.history_y),
        ] {
            if v.len() != n {
                return Err(state_error(
                    field,
                    format!("{} values, history_angle has {n}", v.len()),
                ));
            }
        }
        for (field, v) in [
            ("history_angle", &self.history_angle),
            ("history_time", &self.history_time),
            ("history_x", &self.history_x),
            ("history_y", &self.history_y),
        ] {
            all_finite(field, v)?;
        }
        for i in 1..n {
            if self.history_angle[i] <= self.history_angle[i - 1] {
                return Err(state_error(
                    &format!("history_angle[{i}]"),
                    "spindle angles not strictly increasing",
                ));
            }
            if self.history_time[i] < self.history_time[i - 1] {
                return Err(state_error(
                    &format!("history_time[{i}]"),
                    "times not monotone",
                ));
            }
        }
        if self.history_angle[n - 1] > self.spindle_angle {
            return Err(state_error(
                "history_angle",
                "last sample after the current spindle angle",
            ));
        }
        if self.history_time[n - 1] > self.time {
            return Err(state_error(
                "history_time",
                "last sample after the current time",
            ));
        }
        let len = cutter.slices() * SurfaceGrid::new(cutter).cells();
        let teeth = cutter.teeth();
        for (field, v, codes) in [
            ("surface_latest", &self.surface_latest, true),
            ("surface_latest_x", &self.surface_latest_x, false),
            ("surface_latest_y", &self.surface_latest_y, false),
            ("surface_previous", &self.surface_previous, true),
            ("surface_previous_x", &self.surface_previous_x, false),
            ("surface_previous_y", &self.surface_previous_y, false),
        ] {
            if v.len() != len {
                return Err(state_error(
                    field,
                    format!(
                        "{} values, the cutter has {} slices x {} cells = {len}",
                        v.len(),
                        cutter.slices(),
                        len / cutter.slices()
                    ),
                ));
            }
            all_finite(field, v)?;
            if codes
                && let Some(i) = v
                    .iter()
                    .position(|&c| c != c.round() || c.abs() > 2f64.powi(50))
            {
                return Err(state_error(
                    &format!("{field}[{i}]"),
                    format!("{} is not a passage code (an integer)", v[i]),
                ));
            }
            if codes {
                // A passage must not lie more than a revolution in the future.
                let cells = len / cutter.slices();
                let grid = SurfaceGrid::new(cutter);
                for (idx, &c) in v.iter().enumerate() {
                    let (r, i) = decode_passage(c, teeth);
                    let z = cutter.slice_height(self.processed_depth, idx / cells);
                    let at = grid.centre(idx % cells) + TAU * r - cutter.tooth_offset(i, z);
                    if at > self.spindle_angle + TAU {
                        return Err(state_error(
                            &format!("{field}[{idx}]"),
                            "a passage after the current spindle angle",
                        ));
                    }
                }
            }
        }
        let edges = cutter.slices() * teeth;
        if self.edge_chip.len() != edges {
            return Err(state_error(
                "edge_chip",
                format!(
                    "{} values, the cutter has {} slices x {teeth} teeth = {edges}",
                    self.edge_chip.len(),
                    cutter.slices()
                ),
            ));
        }
        all_finite("edge_chip", &self.edge_chip)?;
        Ok(())
    }

    /// One f64 layout, in order: `STATE_FORMAT`, time, spindle_angle, started (0/1),
    /// dr (3), dr_dot (3), a_p, n, f_z, processed_depth, processed_feed, H,
    /// history_angle (H), history_time (H), history_x (H), history_y (H), S, the six
    /// surface arrays (S each, in field order), E, edge_chip (E).
    pub fn to_words(&self) -> Vec<f64> {
        let h = self.history_angle.len();
        let s = self.surface_latest.len();
        let e = self.edge_chip.len();
        let mut w = Vec::with_capacity(19 + 4 * h + 6 * s + e);
        w.extend([
            STATE_FORMAT,
            self.time,
            self.spindle_angle,
            if self.started { 1.0 } else { 0.0 },
        ]);
        w.extend(self.dr);
        w.extend(self.dr_dot);
        w.extend([
            self.a_p,
            self.n,
            self.f_z,
            self.processed_depth,
            self.processed_feed,
            h as f64,
        ]);
        for v in [
            &self.history_angle,
            &self.history_time,
            &self.history_x,
            &self.history_y,
        ] {
            w.extend_from_slice(v);
        }
        w.push(s as f64);
        for v in [
            &self.surface_latest,
            &self.surface_latest_x,
            &self.surface_latest_y,
            &self.surface_previous,
            &self.surface_previous_x,
            &self.surface_previous_y,
        ] {
            w.extend_from_slice(v);
        }
        w.push(e as f64);
        w.extend_from_slice(&self.edge_chip);
        w
    }

    /// Parses [`to_words`](Self::to_words) (structure only; [`validate`](Self::validate)
    /// checks the content).
    pub fn from_words(w: &[f64]) -> Result<MillingState, MillingError> {
        let mut at = 0usize;
        let mut take = |count: usize, what: &str| -> Result<&[f64], MillingError> {
            if w.len() - at < count {
                return Err(state_error(
                    what,
                    format!(
                        "the state ends at {} values, {} more needed",
                        w.len(),
                        count
                    ),
                ));
            }
            let s = &w[at..at + count];
            at += count;
            Ok(s)
        };
        let head = take(4, "header")?;
        if head[0] != STATE_FORMAT {
            return Err(state_error(
                "format",
                format!("{} is not the state format {STATE_FORMAT}", head[0]),
            ));
        }
        let (time, spindle_angle, started) = (head[1], head[2], head[3]);
        if started != 0.0 && started != 1.0 {
            return Err(state_error("started", format!("{started} is not 0 or 1")));
        }
        let io = take(12, "inputs")?.to_vec();
        let count = |v: f64, what: &str| -> Result<usize, MillingError> {
            if v.is_finite() && v >= 0.0 && v == v.round() && v <= 1e9 {
                Ok(v as usize)
            } else {
                Err(state_error(what, format!("{v} is not a length")))
            }
        };
        let h = count(io[11], "history length")?;
        let mut vecs = Vec::with_capacity(10);
        for what in ["history_angle", "history_time", "history_x", "history_y"] {
            vecs.push(take(h, what)?.to_vec());
        }
        let s = count(take(1, "surface length")?[0], "surface length")?;
        for what in [
            "surface_latest",
            "surface_latest_x",
            "surface_latest_y",
            "surface_previous",
            "surface_previous_x",
            "surface_previous_y",
        ] {
            vecs.push(take(s, what)?.to_vec());
        }
        let e = count(take(1, "edge_chip length")?[0], "edge_chip length")?;
        vecs.push(take(e, "edge_chip")?.to_vec());
        if at != w.len() {
            return Err(state_error(
                "length",
                format!("{} values, the layout uses {at}", w.len()),
            ));
        }
        let mut v = vecs.into_iter();
        let mut next = || v.next().unwrap_or_default();
        Ok(MillingState {
            time,
            spindle_angle,
            started: started == 1.0,
            dr: [io[0], io[1], io[2]],
            dr_dot: [io[3], io[4], io[5]],
            a_p: io[6],
            n: io[7],
            f_z: io[8],
            processed_depth: io[9],
            processed_feed: io[10],
            history_angle: next(),
            history_time: next(),
            history_x: next(),
            history_y: next(),
            surface_latest: next(),
            surface_latest_x: next(),
            surface_latest_y: next(),
            surface_previous: next(),
            surface_previous_x: next(),
            surface_previous_y: next(),
            edge_chip: next(),
        })
    }
}

/// The cutting-force model (MILLING.md Secs. 2-4): a cutter, the current time, spindle
/// angle and inputs, and the regenerative surface.
#[derive(Clone, Debug)]
pub struct MillingForceModel {
    cutter: Cutter,
    time: f64,
    angle: f64,
    started: bool,
    inputs: Inputs,
    surface: RegenerativeSurface,
    /// The outputs and edge chips of the current inputs and state, once computed (not
    /// part of the state: recomputed bit-identically when missing).
    cache: Option<Evaluation>,
    /// A spare chip buffer (no allocation per step).
    spare: Vec<f64>,
}

#[derive(Clone, Debug)]
struct Evaluation {
    outputs: Outputs,
    /// Chip of edge k·N + j (NaN outside the immersion).
    chips: Vec<f64>,
}

/// The steady cut with `inputs` up to (`angle`, `time`), the tool held at (x, y) in {F}.
fn steady_cut(angle: f64, time: f64, (x, y): (f64, f64), inputs: &Inputs) -> SteadyCut {
    SteadyCut {
        angle,
        time,
        x,
        y,
        omega: spindle_rate(inputs.n),
        axial_depth: inputs.a_p,
        feed_per_tooth: inputs.f_z,
    }
}

impl MillingForceModel {
    /// A model at `options.start_time` with the default [`Inputs`]; until the first step
    /// the surface is that of a steady cut with the current inputs.
    pub fn new(cutter: Cutter, options: ModelOptions) -> Result<Self, MillingError> {
        input(
            "start_time",
            options.start_time,
            options.start_time.is_finite(),
            "must be finite (s)",
        )?;
        input(
            "initial_spindle_angle",
            options.initial_spindle_angle,
            options.initial_spindle_angle.is_finite(),
            "must be finite (rad)",
        )?;
        let inputs = Inputs::default();
        let surface = RegenerativeSurface::steady(
            &cutter,
            &steady_cut(
                options.initial_spindle_angle,
                options.start_time,
                (0.0, 0.0),
                &inputs,
            ),
        );
        Ok(MillingForceModel {
            cutter,
            time: options.start_time,
            angle: options.initial_spindle_angle,
            started: false,
            inputs,
            surface,
            cache: None,
            spare: Vec::new(),
        })
    }

    pub fn cutter(&self) -> &Cutter {
        &self.cutter
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Spindle angle Φ (rad).
    pub fn spindle_angle(&self) -> f64 {
        self.angle
    }

    pub fn inputs(&self) -> &Inputs {
        &self.inputs
    }

    pub fn surface(&self) -> &RegenerativeSurface {
        &self.surface
    }

    /// Sets the inputs at the current communication point (validated, the model is
    /// unchanged on error). Before the first step the prehistory follows them.
    pub fn set_inputs(&mut self, inputs: Inputs) -> Result<(), MillingError> {
        inputs.validate()?;
        self.inputs = inputs;
        self.cache = None;
        if !self.started {
            let (x, y) = self.cutter.to_feed_frame(inputs.dr[0], inputs.dr[1]);
            self.surface.seed(
                &self.cutter,
                &steady_cut(self.angle, self.time, (x, y), &inputs),
            );
        }
        Ok(())
    }

    /// Steps to the communication point `t` ≥ the current time (module docs).
    pub fn step_to(&mut self, t: f64) -> Result<(), MillingError> {
        if !t.is_finite() || t < self.time {
            return Err(MillingError::Input {
                name: "time".to_string(),
                value: t,
                requirement: format!("a step must end at a finite time >= {}", self.time),
            });
        }
        let h = t - self.time;
        if h == 0.0 {
            return Ok(());
        }
        let inp = self.inputs;
        // The chips at this point, as the outputs saw them (from the cache unless the
        // outputs came from a settled copy).
        let coarse = self.surface.open_step_is_coarse(&self.cutter, self.angle);
        let chips = match self.cache.take() {
            Some(e) if !coarse => e.chips,
            _ => {
                let buffer = std::mem::take(&mut self.spare);
                self.evaluate(buffer, |_, _, _, _| {}).chips
            }
        };
        let (x, y) = self.cutter.to_feed_frame(inp.dr[0], inp.dr[1]);
        self.surface.settle(
            &self.cutter,
            Sample {
                angle: self.angle,
                time: self.time,
                x,
                y,
            },
            inp.a_p,
            inp.f_z,
            &chips,
        );
        self.spare = chips;
        self.angle += spindle_rate(inp.n) * h;
        self.time = t;
        self.started = true;
        self.surface.prune(self.angle);
        Ok(())
    }

    /// Steps by `h` ≥ 0 (s).
    pub fn advance(&mut self, h: f64) -> Result<(), MillingError> {
        if !h.is_finite() || h < 0.0 {
            return Err(MillingError::Input {
                name: "step".to_string(),
                value: h,
                requirement: "the step size must be finite and >= 0 (s)".to_string(),
            });
        }
        self.step_to(self.time + h)
    }

    /// The outputs and edge chips for the current inputs and state; `visit` sees every
    /// (slice, tooth) edge inside the immersion.
    fn evaluate(
        &self,
        mut chips: Vec<f64>,
        mut visit: impl FnMut(&Engagement, f64, f64, f64),
    ) -> Evaluation {
        let c = &self.cutter;
        let inp = &self.inputs;
        let k = *c.coefficients();
        let teeth = c.teeth();
        let slices = c.slices();
        let omega = spindle_rate(inp.n);
        let (x, y) = c.to_feed_frame(inp.dr[0], inp.dr[1]);
        let (xd, yd) = c.to_feed_frame(inp.dr_dot[0], inp.dr_dot[1]);
        // The history is interpolated toward the current (uncommitted) sample.
        let beyond = match self.surface.history().last() {
            Some(&Sample {
                angle: a,
                x: lx,
                y: ly,
                ..
            }) if self.angle > a => {
                let inv = 1.0 / (self.angle - a);
                ((x - lx) * inv, (y - ly) * inv)
            }
            _ => (0.0, 0.0),
        };
        let dz = c.slice_thickness(inp.a_p);
        let feed_per_radian = teeth as f64 * inp.f_z / TAU;
        let (rot_s, rot_c) = (c.helix_lag() * dz).sin_cos();
        chips.clear();
        chips.resize(teeth * slices, f64::NAN);
        let mut memo = PassageMemo::default();
        let (mut fx, mut fy, mut fz) = (0.0, 0.0, 0.0);
        let (mut dfx, mut dfy, mut dfz) = (0.0, 0.0, 0.0);
        let (mut tangential, mut max_chip, mut edges) = (0.0, 0.0_f64, 0usize);
        for j in 0..teeth {
            let mut angles = EdgeAngles::new(c, self.angle, j, dz);
            // sin, cos of φ_j at successive slices by rotation through −κ dz.
            let (mut s, mut co) = (self.angle + c.tooth_offset(j, 0.5 * dz)).sin_cos();
            for slice in 0..slices {
                if slice > 0 {
                    (s, co) = (s * rot_c - co * rot_s, co * rot_c + s * rot_s);
                }
                let (phi, r) = angles.next_slice();
                if !c.in_immersion(phi) {
                    continue;
                }
                let e = self.surface.edge_chip(
                    c,
                    slice,
                    (phi, r),
                    (s, co),
                    j,
                    self.angle,
                    (x, y),
                    feed_per_radian,
                    beyond,
                    &mut memo,
                );
                chips[slice * teeth + j] = e.chip;
                let d = &e.displacement;
                let h = e.chip;
                let h_rate = (feed_per_radian * e.gap + x - d.x) * co * omega
                    + (xd - d.dx * omega) * s
                    + (yd - d.dy * omega) * co
                    - (y - d.y) * s * omega;
                visit(
                    &Engagement {
                        slice,
                        tooth: j,
                        height: (slice as f64 + 0.5) * dz,
                        angle: phi,
                        chip: h,
                        chip_rate: h_rate,
                        previous_tooth: e.previous_tooth,
                        gap: e.gap,
                    },
                    s,
                    co,
                    dz,
                );
                if h <= 0.0 {
                    continue;
                }
                let ft = (k.k_tc * h + k.k_te) * dz;
                let fr = (k.k_rc * h + k.k_re) * dz;
                let fa = (k.k_ac * h + k.k_ae) * dz;
                let (dft, dfr, dfa) = (
                    k.k_tc * h_rate * dz,
                    k.k_rc * h_rate * dz,
                    k.k_ac * h_rate * dz,
                );
                fx += -ft * co - fr * s;
                fy += ft * s - fr * co;
                fz += fa;
                dfx += -dft * co + ft * s * omega - dfr * s - fr * co * omega;
                dfy += dft * s + ft * co * omega - dfr * co + fr * s * omega;
                dfz += dfa;
                tangential += ft;
                max_chip = max_chip.max(h);
                edges += 1;
            }
        }
        let outputs = if inp.a_p > 0.0 {
            let (ox, oy) = c.to_machine_frame(fx, fy);
            let (dox, doy) = c.to_machine_frame(dfx, dfy);
            let torque = tangential * c.radius();
            Outputs {
                force: [ox, oy, fz],
                force_rate: [dox, doy, dfz],
                power: torque * omega,
                torque,
                max_chip,
                teeth_in_cut: edges as f64 / slices as f64,
            }
        } else {
            Outputs::default()
        };
        Evaluation { outputs, chips }
    }

    /// The outputs for the current inputs and state (computed once per communication
    /// point: one pass over the slices; later calls return the same values).
    pub fn outputs(&mut self) -> Outputs {
        if let Some(e) = &self.cache {
            return e.outputs;
        }
        let evaluation = match self.settled_copy() {
            Some(settled) => {
                // Not cached: `step_to` must settle from the unsettled surface.
                return settled.evaluate(Vec::new(), |_, _, _, _| {}).outputs;
            }
            None => {
                let buffer = std::mem::take(&mut self.spare);
                self.evaluate(buffer, |_, _, _, _| {})
            }
        };
        let outputs = evaluation.outputs;
        self.cache = Some(evaluation);
        outputs
    }

    /// For an open step longer than the smallest pitch (a tooth may have passed where
    /// another passed in it): a copy with the step settled at the current inputs.
    fn settled_copy(&self) -> Option<MillingForceModel> {
        if !self.surface.open_step_is_coarse(&self.cutter, self.angle) {
            return None;
        }
        let mut copy = self.clone();
        let chips = copy.evaluate(Vec::new(), |_, _, _, _| {}).chips;
        let (x, y) = self
            .cutter
            .to_feed_frame(self.inputs.dr[0], self.inputs.dr[1]);
        copy.surface.settle(
            &self.cutter,
            Sample {
                angle: self.angle,
                time: self.time,
                x,
                y,
            },
            self.inputs.a_p,
            self.inputs.f_z,
            &chips,
        );
        Some(copy)
    }

    /// The (slice, tooth) edges inside the immersion with their chips (diagnostics).
    pub fn engagement(&self) -> Vec<Engagement> {
        if let Some(settled) = self.settled_copy() {
            return settled.engagement();
        }
        let mut v = Vec::new();
        self.evaluate(Vec::new(), |e, _, _, _| v.push(*e));
        v
    }

    /// Everything that influences the future (see [`MillingState`]).
    pub fn state(&self) -> MillingState {
        let h = self.surface.history();
        let map = self.surface.map();
        let (processed_depth, processed_feed) = self.surface.processed_inputs();
        MillingState {
            time: self.time,
            spindle_angle: self.angle,
            started: self.started,
            dr: self.inputs.dr,
            dr_dot: self.inputs.dr_dot,
            a_p: self.inputs.a_p,
            n: self.inputs.n,
            f_z: self.inputs.f_z,
            processed_depth,
            processed_feed,
            history_angle: h.samples().map(|s| s.angle).collect(),
            history_time: h.samples().map(|s| s.time).collect(),
            history_x: h.samples().map(|s| s.x).collect(),
            history_y: h.samples().map(|s| s.y).collect(),
            surface_latest: map.latest,
            surface_latest_x: map.latest_x,
            surface_latest_y: map.latest_y,
            surface_previous: map.previous,
            surface_previous_x: map.previous_x,
            surface_previous_y: map.previous_y,
            edge_chip: map.edge_chip,
        }
    }

    /// Restores a state saved from a model with the same cutter (validated first; the
    /// model is unchanged on error). The continuation is bit-identical.
    pub fn restore(&mut self, state: &MillingState) -> Result<(), MillingError> {
        state.validate(&self.cutter)?;
        let history =
            DisplacementHistory::from_samples((0..state.history_angle.len()).map(|i| Sample {
                angle: state.history_angle[i],
                time: state.history_time[i],
                x: state.history_x[i],
                y: state.history_y[i],
            }));
        let map = SurfaceMap {
            latest: state.surface_latest.clone(),
            latest_x: state.surface_latest_x.clone(),
            latest_y: state.surface_latest_y.clone(),
            previous: state.surface_previous.clone(),
            previous_x: state.surface_previous_x.clone(),
            previous_y: state.surface_previous_y.clone(),
            edge_chip: state.edge_chip.clone(),
        };
        self.surface = RegenerativeSurface::from_parts(
            &self.cutter,
            history,
            map,
            state.processed_depth,
            state.processed_feed,
        );
        self.time = state.time;
        self.angle = state.spindle_angle;
        self.started = state.started;
        self.inputs = state.inputs();
        self.cache = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cutter::{
        CutterParameters, CuttingCoefficients, Discretisation, MillingMode, Runout,
    };
    use std::f64::consts::PI;

    fn cutter(p: CutterParameters) -> Cutter {
        Cutter::new(p).unwrap()
    }

    fn model(c: Cutter, inputs: Inputs) -> MillingForceModel {
        let mut m = MillingForceModel::new(c, ModelOptions::default()).unwrap();
        m.set_inputs(inputs).unwrap();
        m
    }

    fn with_depth(a_p: f64) -> Inputs {
        Inputs {
            a_p,
            ..Default::default()
        }
    }

    fn straight(teeth: usize, slices: usize) -> CutterParameters {
        CutterParameters {
            teeth,
            helix_angle: 0.0,
            discretisation: Discretisation {
                slices,
                ..Default::default()
            },
            ..Default::default()
        }
    }

    /// Gauss–Legendre nodes and weights on [−1, 1] (Newton on the Legendre recurrence).
    fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
        let legendre = |x: f64| {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let kf = k as f64;
                let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
                p0 = p1;
                p1 = p2;
            }
            (p1, n as f64 * (x * p1 - p0) / (x * x - 1.0))
        };
        (0..n)
            .map(|i| {
                let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
                for _ in 0..100 {
                    let (p, dp) = legendre(x);
                    let dx = p / dp;
                    x -= dx;
                    if dx.abs() < 1e-16 {
                        break;
                    }
                }
                let (_, dp) = legendre(x);
                (x, 2.0 / ((1.0 - x * x) * dp * dp))
            })
            .rev()
            .collect()
    }

    /// The force of one edge (MILLING.md Sec. 3) in {F}: [F_x, F_y, F_z, F_t].
    fn edge_force(k: &CuttingCoefficients, h: f64, phi: f64, dz: f64) -> [f64; 4] {
        let ft = (k.k_tc * h + k.k_te) * dz;
        let fr = (k.k_rc * h + k.k_re) * dz;
        let fa = (k.k_ac * h + k.k_ae) * dz;
        let (s, c) = phi.sin_cos();
        [-ft * c - fr * s, ft * s - fr * c, fa, ft]
    }

    /// Closed-form revolution means of F_x, F_y, F_z (in {F}) and Σ F_t for a rigid
    /// tool: (N a_p / 2π) ∫ over [φ_st, φ_ex] of the edge force per unit height with
    /// h = f_z sin φ, using ∫ sin cos = sin²/2, ∫ cos = sin, ∫ sin² = φ/2 − sin 2φ/4,
    /// ∫ sin = −cos.
    fn closed_form_mean(
        k: &CuttingCoefficients,
        teeth: usize,
        a_p: f64,
        f: f64,
        st: f64,
        ex: f64,
    ) -> [f64; 4] {
        let span = |g: fn(f64) -> f64| g(ex) - g(st);
        let i_sc = span(|u| 0.5 * u.sin().powi(2));
        let i_c = span(f64::sin);
        let i_ss = span(|u| 0.5 * u - 0.25 * (2.0 * u).sin());
        let i_s = span(|u| -u.cos());
        let i_1 = ex - st;
        let scale = teeth as f64 * a_p / TAU;
        [
            scale * (-k.k_tc * f * i_sc - k.k_te * i_c - k.k_rc * f * i_ss - k.k_re * i_s),
            scale * (k.k_tc * f * i_ss + k.k_te * i_s - k.k_rc * f * i_sc - k.k_re * i_c),
            scale * (k.k_ac * f * i_s + k.k_ae * i_1),
            scale * (k.k_tc * f * i_s + k.k_te * i_1),
        ]
    }

    /// The revolution mean of the model's force (in {O}) and power, by 10-point
    /// Gauss–Legendre on each interval between the spindle angles where an edge enters
    /// or leaves the immersion (computed here from the geometry of MILLING.md Sec. 1:
    /// Φ + θ_j − (2 tan β / D) z_k ∈ {φ_st, φ_ex} mod 2π, z_k = (k + ½) a_p / M). On each
    /// interval the rigid-tool force is a trigonometric polynomial of degree 2 in Φ, for
    /// which 10 nodes on an interval ≤ π err by < 1e-12 relative.
    fn revolution_mean(m: &mut MillingForceModel, p: &CutterParameters) -> ([f64; 3], f64) {
        let inputs = *m.inputs();
        let omega = spindle_rate(inputs.n);
        let n = p.teeth;
        let theta: Vec<f64> = match &p.pitch_angles {
            None => (0..n).map(|j| TAU * j as f64 / n as f64).collect(),
            Some(pitch) => (0..n).map(|j| pitch[..j].iter().sum()).collect(),
        };
        let lag = 2.0 * p.helix_angle.tan() / p.diameter;
        let slices = m.cutter().slices();
        let (st, ex) = crate::cutter::immersion_angles(p.radial_immersion, p.mode);
        let start = m.spindle_angle() + 0.3;
        let mut breaks = vec![start, start + TAU];
        for k in 0..slices {
            let z = (k as f64 + 0.5) * inputs.a_p / slices as f64;
            for t in &theta {
                for edge in [st, ex] {
                    let phi = edge - t + lag * z;
                    breaks.push(start + (phi - start).rem_euclid(TAU));
                }
            }
        }
        breaks.sort_by(f64::total_cmp);
        let gl = gauss_legendre(10);
        let (mut force, mut power) = ([0.0; 3], 0.0);
        for w in breaks.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b - a < 1e-12 {
                continue;
            }
            for &(x, wt) in &gl {
                let phi = 0.5 * (a + b) + 0.5 * (b - a) * x;
                m.step_to(phi / omega).unwrap();
                let o = m.outputs();
                let weight = 0.5 * (b - a) * wt / TAU;
                for (f, o) in force.iter_mut().zip(o.force) {
                    *f += weight * o;
                }
                power += weight * o.power;
            }
        }
        (force, power)
    }

    #[test]
    fn gauss_legendre_is_exact_for_polynomials() {
        let gl = gauss_legendre(10);
        let sum: f64 = gl.iter().map(|p| p.1).sum();
        assert!((sum - 2.0).abs() < 1e-14);
        let x18: f64 = gl.iter().map(|p| p.1 * p.0.powi(18)).sum();
        assert!((x18 - 2.0 / 19.0).abs() < 1e-14);
    }

    #[test]
    fn slotting_oracle_is_the_closed_form() {
        // MILLING.md Sec. 3 oracle against the general integral at φ ∈ [0, π].
        let k = CuttingCoefficients::al7075_t6();
        let (n, a_p, f) = (3, 0.7e-3, 4e-6);
        let cf = closed_form_mean(&k, n, a_p, f, 0.0, PI);
        let fx = -(n as f64) * a_p * (k.k_rc * f / 4.0 + k.k_re / PI);
        let fy = n as f64 * a_p * (k.k_tc * f / 4.0 + k.k_te / PI);
        assert!((cf[0] - fx).abs() < 1e-12 * fx.abs());
        assert!((cf[1] - fy).abs() < 1e-12 * fy.abs());
    }

    /// Mean forces and power of a rigid tool equal the closed forms (slotting oracle of
    /// MILLING.md and the integrals for up/down milling), any helix, slicing, pitch, ψ.
    #[test]
    fn rigid_tool_revolution_means_equal_the_closed_forms() {
        let d = CutterParameters::default;
        let mut cases: Vec<CutterParameters> = Vec::new();
        for helix in [0.0, 30.0, 45.0] {
            for slices in [1, 5, 0] {
                cases.push(CutterParameters {
                    helix_angle: f64::to_radians(helix),
                    discretisation: Discretisation {
                        slices,
                        ..Default::default()
                    },
                    ..d()
                });
            }
        }
        for mode in [MillingMode::Up, MillingMode::Down] {
            for immersion in [0.25, 0.5, 0.8] {
                cases.push(CutterParameters {
                    radial_immersion: immersion,
                    mode,
                    feed_direction: 0.6,
                    ..d()
                });
            }
        }
        cases.push(CutterParameters {
            teeth: 3,
            pitch_angles: Some(vec![1.8, 2.2, TAU - 4.0]),
            coefficients: CuttingCoefficients::al7075_cutpro(),
            ..d()
        });
        cases.push(CutterParameters {
            teeth: 4,
            radial_immersion: 0.3,
            helix_angle: 40f64.to_radians(),
            feed_direction: -2.0,
            ..d()
        });
        let mut worst = 0.0_f64;
        for p in cases {
            let inputs = Inputs {
                a_p: 0.6e-3,
                n: 24_000.0,
                f_z: 7e-6,
                ..Default::default()
            };
            let mut m = model(cutter(p.clone()), inputs);
            let (f, power) = revolution_mean(&mut m, &p);
            let (st, ex) = crate::cutter::immersion_angles(p.radial_immersion, p.mode);
            let cf = closed_form_mean(&p.coefficients, p.teeth, 0.6e-3, 7e-6, st, ex);
            let (s, c) = p.feed_direction.sin_cos();
            let expected = [c * cf[0] - s * cf[1], s * cf[0] + c * cf[1], cf[2]];
            let scale = expected.iter().map(|v| v * v).sum::<f64>().sqrt();
            for i in 0..3 {
                let e = (f[i] - expected[i]).abs() / scale;
                worst = worst.max(e);
                assert!(e < 1e-6, "{p:?}: F[{i}] = {} vs {}", f[i], expected[i]);
            }
            let p_cf = cf[3] * spindle_rate(24_000.0) * 0.5 * p.diameter;
            assert!(
                (power - p_cf).abs() < 1e-6 * p_cf,
                "power {power} vs {p_cf}"
            );
        }
        eprintln!("worst relative error of the mean force: {worst:.2e}");
    }

    /// Straight flutes: the instantaneous force is the formula at the tooth angles, and
    /// ψ rotates it from {F} to {O}.
    #[test]
    fn instantaneous_force_of_straight_teeth_is_the_formula() {
        let k = CuttingCoefficients::al7075_t6();
        let (a_p, f, n) = (0.3e-3, 8e-6, 20_000.0);
        let inputs = Inputs {
            a_p,
            n,
            f_z: f,
            ..Default::default()
        };
        let base = CutterParameters {
            radial_immersion: 0.6,
            ..straight(3, 3)
        };
        let mut m0 = model(cutter(base.clone()), inputs);
        let psi = 0.9;
        let mut m1 = model(
            cutter(CutterParameters {
                feed_direction: psi,
                ..base.clone()
            }),
            inputs,
        );
        let (st, ex) = (m0.cutter().entry_angle(), m0.cutter().exit_angle());
        let omega = spindle_rate(n);
        let mut checked = 0;
        for i in 1..400 {
            let t = i as f64 * 3.7e-6 + (i as f64 * 0.7).sin() * 1e-6;
            m0.step_to(t).unwrap();
            m1.step_to(t).unwrap();
            let angle = m0.spindle_angle();
            assert!((angle - omega * t).abs() < 1e-9);
            let mut expected = [0.0; 4];
            let (mut count, mut hmax) = (0.0, 0.0_f64);
            for j in 0..3 {
                let phi = (angle + TAU * j as f64 / 3.0).rem_euclid(TAU);
                let h = f * phi.sin();
                if phi >= st && phi <= ex && h > 0.0 {
                    let e = edge_force(&k, h, phi, a_p);
                    for q in 0..4 {
                        expected[q] += e[q];
                    }
                    count += 1.0;
                    hmax = hmax.max(h);
                }
            }
            let o = m0.outputs();
            let scale = 1e-9 * (1.0 + expected[0].abs() + expected[1].abs());
            assert!(
                (o.force[0] - expected[0]).abs() < scale,
                "{t}: {o:?} {expected:?}"
            );
            assert!((o.force[1] - expected[1]).abs() < scale);
            assert!((o.force[2] - expected[2]).abs() < scale);
            assert!((o.power - expected[3] * omega * 1e-3).abs() < 1e-9 * (1.0 + o.power));
            assert_eq!(o.teeth_in_cut, count);
            assert!((o.max_chip - hmax).abs() < 1e-18);
            if count > 0.0 {
                checked += 1;
            }
            let r = m1.outputs();
            let (s, c) = psi.sin_cos();
            let rot = [
                c * o.force[0] - s * o.force[1],
                s * o.force[0] + c * o.force[1],
            ];
            assert!((r.force[0] - rot[0]).abs() < scale && (r.force[1] - rot[1]).abs() < scale);
            assert_eq!(r.force[2], o.force[2]);
        }
        assert!(checked > 200);
    }

    /// Samples of a displacement with the tooth period, at communication point i.
    fn periodic(i: usize, period: usize) -> [f64; 3] {
        let u = TAU * (i % period) as f64 / period as f64;
        [
            2e-6 * (2.0 * u).sin() + 1e-6 * (5.0 * u).cos(),
            1.5e-6 * (u + 0.3).sin(),
            3e-6 * u.cos(),
        ]
    }

    #[test]
    fn displacement_with_the_tooth_period_leaves_the_static_chip() {
        // τ = 60/(2·30000) = 1 ms = 100 steps of 10 µs.
        let (h, steps_per_tooth) = (1e-5, 100);
        let mut rigid = model(Cutter::default(), with_depth(0.5e-3));
        let mut moving = model(Cutter::default(), with_depth(0.5e-3));
        // The first tooth period is not periodic against the prehistory (a steady cut
        // at dr(0)): where the chip is small (near entry and exit) the tool may leave
        // the cut there for good, a physical outcome of the start. A run-in with a
        // large feed makes every tooth cut everywhere in that period.
        let mut worst = 0.0_f64;
        for i in 0..800 {
            let f_z = if i < 150 { 1e-3 } else { 5e-6 };
            rigid
                .set_inputs(Inputs {
                    f_z,
                    ..with_depth(0.5e-3)
                })
                .unwrap();
            moving
                .set_inputs(Inputs {
                    dr: periodic(i, steps_per_tooth),
                    f_z,
                    ..with_depth(0.5e-3)
                })
                .unwrap();
            if i >= 300 {
                let (a, b) = (rigid.outputs(), moving.outputs());
                let scale = a.force.iter().map(|v| v.abs()).sum::<f64>();
                for q in 0..3 {
                    worst = worst.max((a.force[q] - b.force[q]).abs() / scale);
                }
                assert_eq!(a.teeth_in_cut, b.teeth_in_cut);
                for e in moving.engagement() {
                    let stat = 5e-6 * e.angle.sin();
                    assert!((e.chip - stat).abs() < 1e-17, "{i}: {e:?}");
                }
            }
            rigid.step_to((i + 1) as f64 * h).unwrap();
            moving.step_to((i + 1) as f64 * h).unwrap();
        }
        assert!(worst < 1e-10, "{worst:e}");
        // The same displacement with another period changes the chip.
        let e = moving.engagement();
        moving
            .set_inputs(Inputs {
                dr: periodic(837, 110),
                f_z: 5e-6,
                ..with_depth(0.5e-3)
            })
            .unwrap();
        assert!(
            moving
                .engagement()
                .iter()
                .zip(&e)
                .any(|(a, b)| (a.chip - b.chip).abs() > 1e-8)
        );
    }

    #[test]
    fn displacement_step_changes_the_chip_for_one_tooth_period() {
        // A step d along x_F and e along y_F (dr in {O}, ψ = 0.4) at communication point
        // 250 (N = 2, τ = 100 steps). Inside the cut the chip is (f + d) sin φ + e cos φ
        // for one tooth period, then f sin φ again; where that is ≤ 0 (near the exit,
        // where e cos φ < 0) the tooth does not cut and the following teeth meet the
        // older surface.
        //
        // The reference is a direct recursion over the passes at the edge's angle: pass
        // m (m = 0 now) happened m·τ ago at the tool position P_m = (s_m + x_m, y_m),
        // s the feed position (f per pass), x, y the displacement then (interpolated
        // between samples); pass m cut iff (P_m − P_L)·(sin φ, cos φ) > 0 with L the last
        // pass that cut. The model decides the cut at the centre of the grid cell
        // holding φ, so the recursion runs there, and the chip at φ is then
        // (P_0 − P_L)·(sin φ, cos φ) at φ itself.
        let psi = 0.4;
        let c = cutter(CutterParameters {
            feed_direction: psi,
            ..Default::default()
        });
        let grid = SurfaceGrid::new(&c);
        let (f, d, e) = (5e-6, 1e-6, 0.6e-6);
        let (s, co) = psi.sin_cos();
        let step = [co * d - s * e, s * d + co * e, 0.0];
        let steps_per_tooth = 100.0;
        let dphi = PI / steps_per_tooth; // spindle angle per step
        // Tool position (feed + displacement, {F}) at the fractional step q.
        let position = |q: f64| {
            let w = (q - 249.0).clamp(0.0, 1.0);
            (q * f / steps_per_tooth + w * d, w * e)
        };
        let mut m = model(c, with_depth(0.5e-3));
        let (mut plain, mut stepped, mut older) = (0, 0, 0);
        for i in 0..700 {
            let dr = if i >= 250 { step } else { [0.0; 3] };
            m.set_inputs(Inputs {
                dr,
                ..with_depth(0.5e-3)
            })
            .unwrap();
            for g in m.engagement() {
                let phi = g.angle;
                let centre = grid.centre(grid.cell_of(phi));
                let shift = (centre - phi) / dphi; // steps from φ to the centre
                let chip_at = |angle: f64, q: f64, ql: f64| {
                    let (p, l) = (position(q), position(ql));
                    (p.0 - l.0) * angle.sin() + (p.1 - l.1) * angle.cos()
                };
                let q = |back: usize| i as f64 - steps_per_tooth * back as f64;
                let mut last = 8;
                for back in (1..8).rev() {
                    if chip_at(centre, q(back) + shift, q(last) + shift) > 0.0 {
                        last = back;
                    }
                }
                let expected = chip_at(phi, q(0), q(last));
                assert!((g.chip - expected).abs() < 1e-17, "{i} {g:?} {expected:e}");
                match (last, (250..350).contains(&i)) {
                    (1, false) => plain += 1,
                    (1, true) => stepped += 1,
                    _ => older += 1,
                }
            }
            m.step_to((i + 1) as f64 * 1e-5).unwrap();
        }
        assert!(
            plain > 5000 && stepped > 500 && older > 50,
            "{plain} {stepped} {older}"
        );
    }

    #[test]
    fn teeth_out_of_the_cut_make_no_force_and_leave_the_surface() {
        // Straight flutes, N = 2, slotting, S steps per tooth period: tooth 0 is in the
        // slot for steps [2mS, (2m+1)S]. Pulled back by a = 8 µm > f_z during its pass
        // m = 2 it does not cut (zero force); tooth 1 then meets the surface it left
        // itself a revolution ago: h = 2 f_z sin φ (a delayed-signal model would give
        // (f_z + a) sin φ); the pass after is back to f_z sin φ. S = 100 (1.8° per step)
        // decides the cut from interpolated chips, S = 20 (9° per step) from chips at
        // the grid centres.
        let k = CuttingCoefficients::al7075_t6();
        let (f, a, a_p) = (5e-6, 8e-6, 0.4e-3);
        for steps in [100usize, 20] {
            let h = 1e-3 / steps as f64;
            let c = cutter(straight(2, 1));
            let spacing = SurfaceGrid::new(&c).spacing();
            // The grid cells at the ends of the slot saw the pull-back ramp between
            // communication points (tooth 1 at the exit when it starts, entering when
            // it ends), so their surfaces mix both passes.
            let margin = (2.0 * spacing).max(1.5 * PI / steps as f64);
            let mut m = model(c, with_depth(a_p));
            let mut doubled = 0;
            for i in 0..8 * steps {
                let x = if (4 * steps..=5 * steps).contains(&i) {
                    -a
                } else {
                    0.0
                };
                m.set_inputs(Inputs {
                    dr: [x, 0.0, 0.0],
                    ..with_depth(a_p)
                })
                .unwrap();
                let o = m.outputs();
                let phi = (m.spindle_angle()).rem_euclid(PI);
                let ends = phi < margin || phi > PI - margin;
                let chip = if (4 * steps + 1..5 * steps).contains(&i) {
                    Some(None)
                } else if (5 * steps + 1..6 * steps).contains(&i) {
                    if ends {
                        None
                    } else {
                        Some(Some(2.0 * f * phi.sin()))
                    }
                } else if i % steps != 0 {
                    Some(Some(f * phi.sin()))
                } else {
                    None // a tooth at an end of the slot
                };
                match chip {
                    None => {}
                    Some(None) => {
                        assert_eq!(o.force, [0.0; 3], "{steps} {i}");
                        assert_eq!((o.teeth_in_cut, o.max_chip, o.power), (0.0, 0.0, 0.0));
                    }
                    Some(Some(h)) => {
                        let e = edge_force(&k, h, phi, a_p);
                        for q in 0..3 {
                            assert!(
                                (o.force[q] - e[q]).abs() < 1e-9 * (1.0 + e[q].abs()),
                                "{steps} {i}: {o:?} {e:?} {:?}",
                                m.engagement()
                            );
                        }
                        assert_eq!(o.teeth_in_cut, 1.0);
                        if (5 * steps + 1..6 * steps).contains(&i) {
                            doubled += 1;
                        }
                    }
                }
                m.step_to((i + 1) as f64 * h).unwrap();
            }
            assert!(doubled as f64 > 0.8 * steps as f64, "{steps}: {doubled}");
        }
    }

    #[test]
    fn a_long_retreat_uses_the_surface_kept_in_the_map() {
        // Straight flutes, N = 2, slotting (100 steps per tooth pass). Pulled back by
        // a = 50 µm for three revolutions (samples 400..=1000) no tooth cuts (the chip
        // would be at most 6 f_z − a < 0); back in the cut, tooth 0 meets the surface
        // tooth 1 left 3.5 revolutions earlier: h = 7 f_z sin φ, with the displacement
        // of that passage older than the history (1.5 revolutions) and taken from the
        // surface map. The next tooth is back to f_z sin φ.
        let (f, a, a_p) = (5e-6, 50e-6, 0.4e-3);
        let c = cutter(straight(2, 1));
        let margin = 2.0 * SurfaceGrid::new(&c).spacing();
        let mut m = model(c, with_depth(a_p));
        let (mut seven, mut one) = (0, 0);
        for i in 0..1200usize {
            let x = if (400..=1000).contains(&i) { -a } else { 0.0 };
            m.set_inputs(Inputs {
                dr: [x, 0.0, 0.0],
                ..with_depth(a_p)
            })
            .unwrap();
            let phi = m.spindle_angle().rem_euclid(PI);
            let interior = phi > margin && phi < PI - margin;
            let o = m.outputs();
            if (401..1000).contains(&i) && interior {
                // (the end cells saw the pull-back ramp between communication points)
                assert_eq!(o.force, [0.0; 3], "{i}");
            } else if interior && (1001..1100).contains(&i) {
                let oldest = m.surface().history().samples().next().unwrap().angle;
                assert!(oldest > m.spindle_angle() - 2.0 * TAU);
                let g = m.engagement();
                assert!((g[0].gap - 7.0 * PI).abs() < 1e-9, "{i} {g:?}");
                assert!((g[0].chip - 7.0 * f * phi.sin()).abs() < 1e-17, "{i} {g:?}");
                seven += 1;
            } else if interior && (1101..1200).contains(&i) {
                let g = m.engagement();
                assert!((g[0].chip - f * phi.sin()).abs() < 1e-17, "{i} {g:?}");
                one += 1;
            }
            m.step_to((i + 1) as f64 * 1e-5).unwrap();
        }
        assert!(seven > 90 && one > 90, "{seven} {one}");
    }

    #[test]
    fn runout_concentrates_the_cut_on_the_long_tooth() {
        // N = 2, runout e at λ = 0: R_0 − R_1 = 2e. With 2e > f_z tooth 1 never cuts and
        // tooth 0 takes 2 f_z sin φ; with 2e < f_z tooth 1 cuts f_z sin φ − 2e where that
        // is positive, and tooth 0 takes f_z sin φ + 2e there, 2 f_z sin φ elsewhere.
        let f = 5e-6;
        for e in [4e-6, 1e-6] {
            let c = cutter(CutterParameters {
                runout: Runout {
                    offset: e,
                    angle: 0.0,
                },
                ..straight(2, 1)
            });
            let spacing = SurfaceGrid::new(&c).spacing();
            let mut m = model(c, with_depth(0.4e-3));
            let mut counts = [0; 3];
            for i in 0..800 {
                if i >= 400 {
                    for g in m.engagement() {
                        let (s, phi) = (g.angle.sin(), g.angle);
                        let expected = if g.tooth == 1 {
                            counts[0] += 1;
                            f * s - 2.0 * e
                        } else {
                            // boundary of tooth 1's cut: f sin φ = 2e
                            let b = (2.0 * e / f).min(1.0).asin();
                            if (phi - b).abs() < 2.0 * spacing
                                || (phi - (PI - b)).abs() < 2.0 * spacing
                            {
                                continue;
                            }
                            if f * s > 2.0 * e {
                                counts[1] += 1;
                                f * s + 2.0 * e
                            } else {
                                counts[2] += 1;
                                2.0 * f * s
                            }
                        };
                        assert!((g.chip - expected).abs() < 1e-16, "{e} {i} {g:?}");
                        let cutting = g.chip > 0.0;
                        assert_eq!(cutting, g.tooth == 0 || f * s > 2.0 * e);
                    }
                }
                m.step_to((i + 1) as f64 * 1e-5).unwrap();
            }
            assert!(counts.iter().all(|&c| c > 0) || (e == 4e-6 && counts[1] == 0));
        }
    }

    #[test]
    fn varying_speed_finds_the_previous_tooth_by_spindle_angle() {
        // n = 30,000 rpm until t1 = 1.5 ms, then 20,000; x = v t. The previous tooth
        // passed the same angle when Φ(t_p) = Φ(t) − π, solved here in closed form with
        // Φ(t) = Ω1 t (t ≤ t1), Ω1 t1 + Ω2 (t − t1); the chip is f sin φ + v (t − t_p) sin φ.
        let (v, f, a_p) = (2e-3, 5e-6, 0.4e-3);
        let (n1, n2) = (30_000.0, 20_000.0);
        let (w1, w2) = (spindle_rate(n1), spindle_rate(n2));
        let h = 1e-5;
        let k1 = 150usize;
        let t1 = k1 as f64 * h;
        let k = CuttingCoefficients::al7075_t6();
        let mut m = model(cutter(straight(2, 1)), with_depth(a_p));
        let mut straddling = 0;
        for i in 0..500usize {
            let t = i as f64 * h;
            let n = if i >= k1 { n2 } else { n1 };
            m.set_inputs(Inputs {
                dr: [v * t, 0.0, 0.0],
                n,
                f_z: f,
                a_p,
                ..Default::default()
            })
            .unwrap();
            let angle = if t <= t1 {
                w1 * t
            } else {
                w1 * t1 + w2 * (t - t1)
            };
            assert!((m.spindle_angle() - angle).abs() < 1e-10);
            let target = angle - PI;
            let tp = if target <= w1 * t1 {
                target / w1
            } else {
                t1 + (target - w1 * t1) / w2
            };
            if i >= 100 && i % 50 != 0 {
                if tp < t1 && t > t1 {
                    straddling += 1;
                }
                let phi = angle.rem_euclid(PI);
                let chip = (f + v * (t - tp)) * phi.sin();
                let g = m.engagement();
                assert_eq!(g.len(), 1);
                assert!(
                    (g[0].chip - chip).abs() < 1e-15,
                    "{i}: {} vs {chip}",
                    g[0].chip
                );
                let e = edge_force(&k, chip, phi, a_p);
                let o = m.outputs();
                assert!((o.force[0] - e[0]).abs() < 1e-9 * e[0].abs().max(1.0));
                assert!((o.force[1] - e[1]).abs() < 1e-9 * e[1].abs().max(1.0));
            }
            m.step_to(t + h).unwrap();
        }
        assert!(straddling > 50);
    }

    #[test]
    fn ramping_the_depth_keeps_the_static_chip() {
        // a_p up 0 → 1 mm in 50 steps, then down: the slices move along the helix by up
        // to a third of a grid cell per step; no grid centre is skipped or taken twice.
        let mut m = model(Cutter::default(), with_depth(0.0));
        let mut checked = 0;
        for i in 0..400usize {
            let a_p = match i {
                0..100 => 0.0,
                100..150 => (i - 100) as f64 * 2e-5,
                150..250 => 1e-3,
                250..300 => 1e-3 - (i - 250) as f64 * 1.5e-5,
                _ => 0.25e-3,
            };
            m.set_inputs(with_depth(a_p)).unwrap();
            for g in m.engagement() {
                assert!((g.chip - 5e-6 * g.angle.sin()).abs() < 1e-17, "{i} {g:?}");
                checked += 1;
            }
            m.step_to((i + 1) as f64 * 1e-5).unwrap();
        }
        assert!(checked > 3000);
    }

    #[test]
    fn steps_longer_than_a_tooth_period_still_give_the_static_chip() {
        let k = CuttingCoefficients::al7075_t6();
        let a_p = 0.4e-3;
        let mut m = model(cutter(straight(2, 1)), with_depth(a_p));
        for i in 1..30 {
            // 1.23 ms ≈ 1.23 τ: the previous tooth passed inside the open step.
            m.step_to(i as f64 * 1.23e-3).unwrap();
            let phi = m.spindle_angle().rem_euclid(PI);
            let e = edge_force(&k, 5e-6 * phi.sin(), phi, a_p);
            let o = m.outputs();
            assert!((o.force[0] - e[0]).abs() < 1e-9 * (1.0 + e[0].abs()), "{i}");
            assert!((o.force[1] - e[1]).abs() < 1e-9 * (1.0 + e[1].abs()));
        }
    }

    /// A displacement and its rate as functions of time.
    type Motion = dyn Fn(f64) -> ([f64; 3], [f64; 3]);
    /// (t, outputs, signature) at a communication point.
    type Record = (f64, Outputs, Vec<(usize, usize, usize, i64)>);

    /// Runs `steps` steps of h from the model's time with dr = g(t), dr_dot = g'(t);
    /// returns (t, outputs, signature) at each communication point; the signature (the
    /// cutting edges and the passages they meet) changes where the force jumps.
    fn run_smooth(m: &mut MillingForceModel, steps: usize, h: f64, g: &Motion) -> Vec<Record> {
        let mut out = Vec::with_capacity(steps);
        let t0 = m.time();
        for i in 0..steps {
            let t = t0 + i as f64 * h;
            let (dr, dr_dot) = g(t);
            let inp = Inputs {
                dr,
                dr_dot,
                ..*m.inputs()
            };
            m.set_inputs(inp).unwrap();
            let sig = m
                .engagement()
                .iter()
                .filter(|e| e.chip > 0.0)
                .map(|e| {
                    (
                        e.slice,
                        e.tooth,
                        e.previous_tooth,
                        (e.gap * 1e3).round() as i64,
                    )
                })
                .collect();
            out.push((t, m.outputs(), sig));
            m.step_to(t0 + (i + 1) as f64 * h).unwrap();
        }
        out
    }

    #[test]
    fn force_rate_matches_finite_differences() {
        let h = 2e-7;
        let cases: [(&str, f64, Box<Motion>); 3] = [
            ("rigid", 1e-6, Box::new(|_| ([0.0; 3], [0.0; 3]))),
            (
                "drift",
                1e-6,
                Box::new(|t| ([1e-3 * t, -0.5e-3 * t, 0.0], [1e-3, -0.5e-3, 0.0])),
            ),
            (
                "vibration",
                5e-4,
                Box::new(|t| {
                    let (w1, w2) = (TAU * 1700.0, TAU * 2300.0);
                    (
                        [1e-6 * (w1 * t).sin(), 0.8e-6 * (w2 * t).cos(), 0.0],
                        [
                            1e-6 * w1 * (w1 * t).cos(),
                            -0.8e-6 * w2 * (w2 * t).sin(),
                            0.0,
                        ],
                    )
                }),
            ),
        ];
        for (name, tol, g) in cases {
            let c = cutter(CutterParameters {
                feed_direction: 0.3,
                ..Default::default()
            });
            let mut m = model(c, with_depth(0.5e-3));
            // A revolution of history at the fine step first, so that the previous
            // passages fall on finely sampled (piecewise-linear) displacement.
            let _ = run_smooth(&mut m, 11_000, h, &*g);
            let rec = run_smooth(&mut m, 6000, h, &*g);
            let peak = rec
                .iter()
                .flat_map(|r| r.1.force_rate)
                .fold(0.0_f64, |a, b| a.max(b.abs()));
            let (mut worst, mut used) = (0.0_f64, 0);
            for w in rec.windows(3) {
                if w[0].2 != w[1].2 || w[1].2 != w[2].2 {
                    continue; // an edge enters or leaves, or meets another surface
                }
                used += 1;
                for q in 0..3 {
                    let fd = (w[2].1.force[q] - w[0].1.force[q]) / (2.0 * h);
                    let e = (fd - w[1].1.force_rate[q]).abs() / peak;
                    worst = worst.max(e);
                }
            }
            eprintln!("{name}: worst |FD − dF/dt| / peak = {worst:.2e} over {used} points");
            assert!(
                used > 5000 && used < 5998 && worst < tol,
                "{name}: {worst:e}"
            );
        }
    }

    fn vibrating(i: usize) -> Inputs {
        let t = i as f64 * 1e-5;
        Inputs {
            dr: [
                6e-6 * (TAU * 1210.0 * t).sin(),
                4e-6 * (TAU * 830.0 * t).cos(),
                0.0,
            ],
            a_p: 0.5e-3,
            n: 30_000.0 + 3000.0 * (TAU * 50.0 * t).sin(),
            ..Default::default()
        }
    }

    fn run_bits(m: &mut MillingForceModel, from: usize, to: usize) -> Vec<u64> {
        let mut bits = Vec::new();
        for i in from..to {
            m.set_inputs(vibrating(i)).unwrap();
            let o = m.outputs();
            bits.extend(o.force.iter().chain(&o.force_rate).map(|v| v.to_bits()));
            bits.extend([o.power, o.max_chip, o.teeth_in_cut].map(f64::to_bits));
            m.step_to((i + 1) as f64 * 1e-5).unwrap();
        }
        bits
    }

    #[test]
    fn state_round_trip_is_bit_exact() {
        let mut m = model(Cutter::default(), with_depth(0.5e-3));
        let _ = run_bits(&mut m, 0, 350);
        // A non-trivial history: some edges inside the immersion do not cut.
        let out_of_cut = m.engagement().iter().filter(|e| e.chip <= 0.0).count();
        let mut idle = out_of_cut;
        let saved = m.state();
        let first = run_bits(&mut m, 350, 600);
        m.restore(&saved).unwrap();
        assert_eq!(run_bits(&mut m, 350, 600), first);
        // Through the f64 layout, into a fresh model with the same cutter.
        let words = saved.to_words();
        let parsed = MillingState::from_words(&words).unwrap();
        assert_eq!(parsed, saved);
        let mut fresh = MillingForceModel::new(Cutter::default(), ModelOptions::default()).unwrap();
        fresh.restore(&parsed).unwrap();
        assert_eq!(run_bits(&mut fresh, 350, 600), first);
        for i in 350..600 {
            m.set_inputs(vibrating(i)).unwrap();
            idle += m.engagement().iter().filter(|e| e.chip <= 0.0).count();
        }
        assert!(idle > 0, "the test should exercise teeth out of the cut");
        assert!(saved.history_angle.len() > 100);
        // The outputs are cached per communication point; a run that never asks for
        // them ends in the same state, bit for bit.
        let mut quiet = MillingForceModel::new(Cutter::default(), ModelOptions::default()).unwrap();
        quiet.restore(&saved).unwrap();
        for i in 350..600 {
            quiet.set_inputs(vibrating(i)).unwrap();
            quiet.step_to((i + 1) as f64 * 1e-5).unwrap();
        }
        let mut loud = MillingForceModel::new(Cutter::default(), ModelOptions::default()).unwrap();
        loud.restore(&saved).unwrap();
        let _ = run_bits(&mut loud, 350, 600);
        let (a, b) = (quiet.state().to_words(), loud.state().to_words());
        assert!(a.len() == b.len() && a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    #[test]
    fn corrupted_states_are_refused_by_name() {
        let mut m = model(Cutter::default(), with_depth(0.5e-3));
        let _ = run_bits(&mut m, 0, 250);
        let good = m.state();
        let before = m.outputs();
        type Edit = Box<dyn Fn(&mut MillingState)>;
        let cases: Vec<(Edit, &str)> = vec![
            (
                Box::new(|s| {
                    s.history_x.pop();
                }),
                "history_x",
            ),
            (Box::new(|s| s.history_y[3] = f64::NAN), "history_y[3]"),
            (Box::new(|s| s.history_time.swap(5, 6)), "history_time[6]"),
            (
                Box::new(|s| s.history_angle[7] = s.history_angle[6]),
                "history_angle[7]",
            ),
            (
                Box::new(|s| {
                    s.surface_latest.push(0.0);
                }),
                "surface_latest",
            ),
            (
                Box::new(|s| s.surface_previous[10] += 0.5),
                "surface_previous[10]",
            ),
            (
                Box::new(|s| s.surface_latest_y[2] = f64::INFINITY),
                "surface_latest_y[2]",
            ),
            (Box::new(|s| s.a_p = -1.0), "a_p"),
            (Box::new(|s| s.time = f64::NAN), "time"),
            (
                Box::new(|s| s.history_time.iter_mut().for_each(|t| *t += 1.0)),
                "history_time",
            ),
            (
                Box::new(|s| s.surface_latest[0] += 1e6),
                "surface_latest[0]",
            ),
            (Box::new(|s| s.history_angle.clear()), "history_angle"),
        ];
        for (edit, field) in cases {
            let mut s = good.clone();
            edit(&mut s);
            let err = m.restore(&s).unwrap_err().to_string();
            assert!(err.contains(field), "{err:?} lacks {field:?}");
            assert_eq!(
                m.outputs(),
                before,
                "a refused state must leave the model as it was"
            );
        }
        // A state of another cutter (other slice count).
        let other = cutter(CutterParameters {
            discretisation: Discretisation {
                slices: 4,
                ..Default::default()
            },
            ..Default::default()
        });
        let err = good.validate(&other).unwrap_err().to_string();
        assert!(
            err.contains("surface_latest") && err.contains("4 slices"),
            "{err}"
        );
        // Malformed f64 layouts.
        let words = good.to_words();
        assert!(MillingState::from_words(&words[..words.len() - 1]).is_err());
        let mut w = words.clone();
        w.push(0.0);
        assert!(
            MillingState::from_words(&w)
                .unwrap_err()
                .to_string()
                .contains("length")
        );
        let mut w = words;
        w[0] = 7.0;
        assert!(
            MillingState::from_words(&w)
                .unwrap_err()
                .to_string()
                .contains("format")
        );
    }

    #[test]
    fn bad_inputs_are_refused_by_name() {
        let mut m = model(Cutter::default(), with_depth(0.5e-3));
        m.step_to(1e-5).unwrap();
        let d = || with_depth(0.5e-3);
        let cases = [
            (Inputs { a_p: -1e-3, ..d() }, "a_p = -0.001"),
            (Inputs { n: f64::NAN, ..d() }, "n = NaN"),
            (Inputs { n: -100.0, ..d() }, "n = -100"),
            (Inputs { f_z: -1e-6, ..d() }, "f_z = -0.000001"),
            (
                Inputs {
                    dr: [0.0, f64::INFINITY, 0.0],
                    ..d()
                },
                "dr[2] = inf",
            ),
            (
                Inputs {
                    dr_dot: [0.0, 0.0, f64::NAN],
                    ..d()
                },
                "der(dr[3]) = NaN",
            ),
        ];
        let before = m.outputs();
        for (inp, text) in cases {
            let err = m.set_inputs(inp).unwrap_err().to_string();
            assert!(err.contains(text), "{err:?} lacks {text:?}");
            assert_eq!(m.inputs(), &d());
        }
        assert_eq!(m.outputs(), before);
        assert!(m.step_to(0.0).unwrap_err().to_string().contains("time = 0"));
        assert!(
            m.advance(f64::NAN)
                .unwrap_err()
                .to_string()
                .contains("step = NaN")
        );
        let bad = ModelOptions {
            start_time: f64::INFINITY,
            ..Default::default()
        };
        let err = MillingForceModel::new(Cutter::default(), bad).unwrap_err();
        assert!(err.to_string().contains("start_time = inf"));
    }

    #[test]
    fn no_depth_no_force_and_a_stopped_spindle_is_finite() {
        let mut m = model(Cutter::default(), with_depth(0.0));
        m.step_to(1e-4).unwrap();
        assert_eq!(m.outputs(), Outputs::default());
        m.set_inputs(Inputs {
            n: 0.0,
            ..with_depth(0.5e-3)
        })
        .unwrap();
        let a = m.outputs();
        for i in 0..20 {
            m.step_to(1e-4 + i as f64 * 1e-5).unwrap();
        }
        let b = m.outputs();
        // Spindle at rest: same angle, same chips, no rotation terms in the rate.
        assert_eq!(a.force, b.force);
        assert!(b.force.iter().all(|v| v.is_finite()) && b.power == 0.0);
    }

    /// CPU time of this thread (ns) from /proc/thread-self/schedstat, so that the figure
    /// does not count time the shared machine gives to others; wall clock elsewhere.
    fn cpu_ns(wall: std::time::Instant) -> f64 {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
            .unwrap_or_else(|| wall.elapsed().as_nanos() as f64)
    }

    /// `cargo test -p milling --release -- --ignored --nocapture bench_step`
    #[test]
    #[ignore]
    fn bench_step() {
        let wall = std::time::Instant::now();
        let only = std::env::var("BENCH_CASE").unwrap_or_default();
        for (name, c) in [
            ("default (17 slices, 2 teeth)", Cutter::default()),
            ("straight, 1 slice", cutter(straight(2, 1))),
        ] {
            if !name.starts_with(only.as_str()) {
                continue;
            }
            let mut m = model(c, with_depth(0.5e-3));
            let steps: usize = std::env::var("BENCH_STEPS")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(1_000_000);
            let mut sink = 0.0;
            let start = cpu_ns(wall);
            for i in 0..steps {
                let t = i as f64 * 1e-5;
                m.set_inputs(Inputs {
                    dr: [
                        1e-6 * (TAU * 1210.0 * t).sin(),
                        1e-6 * (TAU * 830.0 * t).cos(),
                        0.0,
                    ],
                    a_p: 0.5e-3,
                    ..Default::default()
                })
                .unwrap();
                sink += m.outputs().force[0];
                m.step_to(t + 1e-5).unwrap();
            }
            let ns = (cpu_ns(wall) - start) / steps as f64;
            eprintln!("{name}: {ns:.0} ns CPU per step (set_inputs + outputs + step_to) {sink:e}");
            let start = cpu_ns(wall);
            for _ in 0..steps {
                sink += m.outputs().force[1];
            }
            let ns = (cpu_ns(wall) - start) / steps as f64;
            eprintln!("{name}: {ns:.0} ns CPU per outputs() alone {sink:e}");
        }
    }
}
