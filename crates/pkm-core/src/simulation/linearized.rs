//! The `linearized` integration path (issue 6): the motion is split into a linearisation
//! point y* and a perturbation z = y − y* that is propagated exactly for the affine
//! model
//!
//!   ż = F(y*, w*) + A z + B (w(t) − w*),   A = ∂F/∂y, B = ∂F/∂w at (y*, w*),
//!
//! over a communication step of length h with the inputs held (w constant) or ramped
//! (w(t) = w_k + ẇ_k (t − t_k), from the input derivatives). The exact discrete
//! propagator comes from Van Loan's block exponential
//!
//!   exp([[A, G, 0], [0, 0, I], [0, 0, 0]] h) = [[Φ, Γ₁, Γ₂], [0, I, hI], [0, 0, I]],
//!   z_{k+1} = Φ z_k + Γ₁ g_k + Γ₂ ġ_k,   g = (w, 1), G = [B, F* − B w*],
//!
//! so a step costs one matrix–vector product. The nonlinear remainder is measured, not
//! assumed small: every `check_interval` steps the true F is evaluated and compared
//! with the affine model (the residual indicator); above `residual_tolerance` a
//! warning is reported and the model is re-linearised at the current state, as it is
//! when the configuration has moved more than `refresh_distance` from y*. Re-linearising
//! at every step would make this the exponential Rosenbrock–Euler method.

// Column-major matrix kernels read best with explicit row/column indices.
#![allow(clippy::needless_range_loop)]

use crate::error::{Error, Result, require_field};
use crate::numerics::dense::{self, SparseMatrix};
use crate::numerics::scratch;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use state_bytes::{ByteReader, ByteWriter, ReadResult, StateBytes};
use std::sync::OnceLock;

/// The system seen by the linearised stepper.
pub trait Plant {
    /// Dimension of y.
    fn state_dim(&self) -> usize;
    /// Number of inputs w.
    fn input_dim(&self) -> usize;
    /// Number of outputs propagated by the linear output map.
    fn output_dim(&self) -> usize;
    /// Coordinates of y that measure the configuration (for `refresh_distance`).
    fn configuration_dim(&self) -> usize;
    /// dy = F(y, w).
    fn rhs(&mut self, y: &[f64], w: &[f64], dy: &mut [f64]) -> Result<()>;
    /// o(y, w).
    fn outputs(&mut self, y: &[f64], w: &[f64], out: &mut [f64]) -> Result<()>;
    /// Finite-difference steps for each coordinate of y (central differences).
    fn state_steps(&self) -> Vec<f64>;
    /// F(y, w) and o(y, w) together (plants that share work between them override).
    fn rhs_outputs(&mut self, y: &[f64], w: &[f64], dy: &mut [f64], out: &mut [f64]) -> Result<()> {
        self.rhs(y, w, dy)?;
        self.outputs(y, w, out)
    }
}

/// Options of the linearised method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinearizedOptions {
    /// Re-linearise when a configuration coordinate has moved this far from y* (m, rad)
    /// (`solver.refresh_distance`). The error of a large, slow motion scales with it.
    pub refresh_distance: f64,
    /// The residual indicator: ρ = ‖F − F_affine‖ / (‖F_affine − F*‖ + floor) (∞-norms
    /// of the acceleration part). Above this the model is re-linearised; above
    /// [`WARNING_FACTOR`] times this the indicator also warns (the affine accelerations
    /// are off by a percent at the default 1e-3); large but slow motions are caught by
    /// the refresh rate instead.
    pub residual_tolerance: f64,
    /// Absolute floor of the indicator's scale (units of the accelerations; for the
    /// machine m/s² and rad/s²: 1 nm of vibration at 100 Hz is 4e-4 m/s²), so that a
    /// state at rest at y* does not divide round-off by zero.
    pub residual_floor: f64,
    /// Steps between residual checks (stretched to at most [`MAX_CHECK_SPACING`] of
    /// simulated time while the residual stays below 1/[`STRETCH_MARGIN`] of its
    /// tolerance).
    pub check_interval: u64,
}

impl Default for LinearizedOptions {
    fn default() -> Self {
        LinearizedOptions {
            refresh_distance: 1e-5,
            residual_tolerance: 1e-3,
            residual_floor: 1e-4,
            check_interval: 50,
        }
    }
}

impl LinearizedOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        if !(self.refresh_distance.is_finite() && self.refresh_distance > 0.0) {
            return Err(Error::parameter(
                "solver.refresh_distance",
                self.refresh_distance,
                "must be finite and > 0",
            ));
        }
        if !(self.residual_tolerance.is_finite() && self.residual_tolerance > 0.0) {
            return Err(Error::parameter(
                "solver.residual_tolerance",
                self.residual_tolerance,
                "must be finite and > 0",
            ));
        }
        if !(self.residual_floor.is_finite() && self.residual_floor > 0.0) {
            return Err(Error::parameter(
                "solver.residual_floor",
                self.residual_floor,
                "must be finite and > 0",
            ));
        }
        if self.check_interval == 0 {
            return Err(Error::parameter("solver.check_interval", 0, "must be >= 1"));
        }
        Ok(())
    }
}

/// The affine model at (y*, w*).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Linearization {
    /// y*.
    pub y: Vec<f64>,
    /// w*.
    pub w: Vec<f64>,
    /// F(y*, w*).
    pub f: Vec<f64>,
    /// A = ∂F/∂y (column-major, n × n).
    pub a: Vec<f64>,
    /// G = [B, F* − B w*] (n × (m + 1)).
    pub g: Vec<f64>,
    /// o(y*, w*).
    pub o: Vec<f64>,
    /// ∂o/∂y (column-major, n_o × n).
    pub o_y: OutputMap,
    /// ∂o/∂w (n_o × m; nonzero only in the rows of the accelerations).
    pub o_w: OutputMap,
}

/// ∂o/∂y or ∂o/∂w and, from its first product on, its nonzero entries (a
/// [`SparseMatrix`]): the values cannot be changed in place, so the sparse copy cannot go
/// stale.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(from = "Vec<f64>", into = "Vec<f64>")]
pub struct OutputMap {
    values: Vec<f64>,
    sparse: OnceLock<SparseMatrix>,
}

impl From<Vec<f64>> for OutputMap {
    fn from(values: Vec<f64>) -> Self {
        OutputMap {
            values,
            sparse: OnceLock::new(),
        }
    }
}

impl From<OutputMap> for Vec<f64> {
    fn from(map: OutputMap) -> Self {
        map.values
    }
}

impl std::ops::Deref for OutputMap {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.values
    }
}

impl PartialEq for OutputMap {
    fn eq(&self, other: &Self) -> bool {
        self.values == other.values
    }
}

impl OutputMap {
    /// y ← y + M x over the nonzero entries of the map M (y.len() its rows, x.len() its
    /// columns).
    pub fn add_product(&self, y: &mut [f64], x: &[f64]) {
        let sparse = self
            .sparse
            .get_or_init(|| SparseMatrix::of(&self.values, y.len()));
        if sparse.fits(y, x) {
            sparse.add_matrix_vector(y, x);
        } else {
            dense::add_matrix_vector(y, &self.values, x);
        }
    }
}

/// The exact discrete propagator for one step size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Propagator {
    /// Step size h.
    pub h: f64,
    /// Φ = e^{Ah} (n × n).
    pub phi: Vec<f64>,
    /// Γ₁ (n × (m + 1)).
    pub gamma1: Vec<f64>,
    /// Γ₂ (n × (m + 1)).
    pub gamma2: Vec<f64>,
}

/// Work counters and the indicator.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LinearizedStats {
    /// Steps taken.
    pub steps: u64,
    /// Linearisations computed.
    pub linearizations: u64,
    /// Propagators computed.
    pub propagators: u64,
    /// Residual checks.
    pub checks: u64,
    /// Checks whose residual exceeded the tolerance.
    pub warnings: u64,
    /// Residual of the last check.
    pub last_residual: f64,
    /// Steps since the last check.
    pub since_check: u64,
    /// Linearisations since the last check.
    pub window_linearizations: u64,
    /// Steps from one residual check to the next: `check_interval`, stretched while the
    /// residual stays far below its tolerance ([`LinearizedStepper::step`]); 0 before the
    /// first linearisation.
    pub check_every: u64,
}

/// The linearised stepper: linearisation, propagator cache and counters (all serialisable
/// for FMU states; the work vector is not state).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LinearizedStepper {
    /// Options.
    pub options: LinearizedOptions,
    /// The current affine model.
    pub lin: Option<Linearization>,
    /// Propagators for the last step sizes used (most recent first).
    pub propagators: Vec<Propagator>,
    /// Counters.
    pub stats: LinearizedStats,
    /// Work vector of a step (not part of the state).
    #[serde(skip)]
    scratch: Vec<f64>,
}

/// FMU-state bytes of the stepper: options, linearisation, propagators, counters;
/// [`LinearizedStepper::validate`] checks them against the plant.
impl StateBytes for LinearizedStepper {
    fn write(&self, w: &mut ByteWriter) {
        let o = &self.options;
        w.f64(o.refresh_distance);
        w.f64(o.residual_tolerance);
        w.f64(o.residual_floor);
        w.u64(o.check_interval);
        w.bool(self.lin.is_some());
        if let Some(lin) = &self.lin {
            for v in [
                &lin.y[..],
                &lin.w,
                &lin.f,
                &lin.a,
                &lin.g,
                &lin.o,
                &lin.o_y,
                &lin.o_w,
            ] {
                w.f64s(v);
            }
        }
        w.len(self.propagators.len());
        for p in &self.propagators {
            w.f64(p.h);
            w.f64s(&p.phi);
            w.f64s(&p.gamma1);
            w.f64s(&p.gamma2);
        }
        let c = &self.stats;
        for x in [
            c.steps,
            c.linearizations,
            c.propagators,
            c.checks,
            c.warnings,
        ] {
            w.u64(x);
        }
        w.f64(c.last_residual);
        w.u64(c.since_check);
        w.u64(c.window_linearizations);
        w.u64(c.check_every);
    }

    fn read(r: &mut ByteReader) -> ReadResult<Self> {
        let options = LinearizedOptions {
            refresh_distance: r.f64("refresh distance")?,
            residual_tolerance: r.f64("residual tolerance")?,
            residual_floor: r.f64("residual floor")?,
            check_interval: r.u64("check interval")?,
        };
        let lin = if r.bool("has linearisation")? {
            Some(Linearization {
                y: r.f64s("y*")?,
                w: r.f64s("w*")?,
                f: r.f64s("F*")?,
                a: r.f64s("A")?,
                g: r.f64s("G")?,
                o: r.f64s("o*")?,
                o_y: r.f64s("do/dy")?.into(),
                o_w: r.f64s("do/dw")?.into(),
            })
        } else {
            None
        };
        let count = r.len("propagators", 8)?;
        let mut propagators = Vec::with_capacity(count);
        for _ in 0..count {
            propagators.push(Propagator {
                h: r.f64("propagator step")?,
                phi: r.f64s("Φ")?,
                gamma1: r.f64s("Γ1")?,
                gamma2: r.f64s("Γ2")?,
            });
        }
        let mut c = [0u64; 5];
        for x in &mut c {
            *x = r.u64("linearized statistics")?;
        }
        let stats = LinearizedStats {
            steps: c[0],
            linearizations: c[1],
            propagators: c[2],
            checks: c[3],
            warnings: c[4],
            last_residual: r.f64("last residual")?,
            since_check: r.u64("steps since check")?,
            window_linearizations: r.u64("linearisations in the window")?,
            check_every: r.u64("steps between checks")?,
        };
        Ok(LinearizedStepper::from_parts(
            options,
            lin,
            propagators,
            stats,
        ))
    }
}

/// A message of the validity indicator for the caller to log.
#[derive(Debug, Clone, PartialEq)]
pub enum RangeWarning {
    /// The affine model's residual exceeded the tolerance.
    Residual {
        /// Residual found.
        residual: f64,
        /// Tolerance exceeded.
        tolerance: f64,
    },
    /// The configuration moved so fast that re-linearisations came more often than one
    /// per [`MIN_STEPS_PER_LINEARIZATION`] steps: accurate, but slower than radau.
    Refresh {
        /// Linearisations in the window.
        linearizations: u64,
        /// Steps in the window.
        steps: u64,
    },
}

/// The residual indicator warns above this multiple of `residual_tolerance`.
pub const WARNING_FACTOR: f64 = 10.0;

/// Fewer steps per linearisation than this over a check window: the indicator warns. A
/// linearisation costs about two radau steps at p = 2, so at one per five steps the
/// method has lost most of its advantage over radau.
pub const MIN_STEPS_PER_LINEARIZATION: u64 = 5;

/// A residual check below 1/`STRETCH_MARGIN` of the tolerance doubles the steps to the
/// next one. The residual is second order in the distance from y*, so a state that has
/// moved no more than twice as far as at the check keeps it below a quarter of the
/// tolerance; the refresh distance bounds the configuration's part at every step.
pub const STRETCH_MARGIN: f64 = 100.0;

/// Simulated time the checks are stretched to at most (s): the spacing the default
/// `check_interval` of 50 steps has at h = 1e-4, so that a state is checked at least
/// that often at any step size; at h = 1e-5 up to 500 steps instead of 50.
pub const MAX_CHECK_SPACING: f64 = 5e-3;

impl std::fmt::Display for RangeWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RangeWarning::Residual {
                residual,
                tolerance,
            } => write!(
                f,
                "solver.method = linearized: nonlinear residual {residual:.3e} exceeds \
                 {tolerance:.1e}; the motion leaves the range of the linearisation \
                 (re-linearised; use solver.method = radau for large motions)"
            ),
            RangeWarning::Refresh {
                linearizations,
                steps,
            } => write!(
                f,
                "solver.method = linearized: re-linearised {linearizations} times in the last \
                 {steps} steps; the configuration moves too far to stay linear (the method \
                 stays accurate but is slower than radau: use solver.method = radau for large \
                 motions)"
            ),
        }
    }
}

impl PartialEq for LinearizedStepper {
    fn eq(&self, other: &Self) -> bool {
        self.options == other.options
            && self.lin == other.lin
            && self.propagators == other.propagators
            && self.stats == other.stats
    }
}

const PROPAGATOR_CACHE: usize = 8;

/// Relative tolerance under which two step sizes share a propagator.
const STEP_MATCH: f64 = 1e-10;

impl LinearizedStepper {
    /// A stepper without a linearisation yet.
    pub fn new(options: LinearizedOptions) -> Result<Self> {
        options.validate()?;
        Ok(LinearizedStepper {
            options,
            lin: None,
            propagators: Vec::new(),
            stats: LinearizedStats::default(),
            scratch: Vec::new(),
        })
    }

    /// A stepper from its serialised parts.
    pub fn from_parts(
        options: LinearizedOptions,
        lin: Option<Linearization>,
        propagators: Vec<Propagator>,
        stats: LinearizedStats,
    ) -> Self {
        LinearizedStepper {
            options,
            lin,
            propagators,
            stats,
            scratch: Vec::new(),
        }
    }

    /// Forgets the linearisation (the next step re-linearises).
    pub fn reset(&mut self) {
        self.lin = None;
        self.propagators.clear();
    }

    /// Linearises the plant at (y, w) by central differences.
    pub fn linearize(&mut self, plant: &mut impl Plant, y: &[f64], w: &[f64]) -> Result<()> {
        let (n, m, no) = (plant.state_dim(), plant.input_dim(), plant.output_dim());
        let mut f = vec![0.0; n];
        let mut o = vec![0.0; no];
        plant.rhs_outputs(y, w, &mut f, &mut o)?;
        let steps = plant.state_steps();
        let mut a = vec![0.0; n * n];
        let mut o_y = vec![0.0; no * n];
        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
        let (mut op, mut om) = (vec![0.0; no], vec![0.0; no]);
        let mut yy = y.to_vec();
        for k in 0..n {
            let hk = steps[k];
            yy[k] = y[k] + hk;
            plant.rhs_outputs(&yy, w, &mut fp, &mut op)?;
            yy[k] = y[k] - hk;
            plant.rhs_outputs(&yy, w, &mut fm, &mut om)?;
            yy[k] = y[k];
            for r in 0..n {
                a[r + n * k] = (fp[r] - fm[r]) / (2.0 * hk);
            }
            for r in 0..no {
                o_y[r + no * k] = (op[r] - om[r]) / (2.0 * hk);
            }
        }
        // Inputs enter F and o linearly: a unit forward step is exact up to round-off.
        let mut g = vec![0.0; n * (m + 1)];
        let mut o_w = vec![0.0; no * m];
        let mut ww = w.to_vec();
        for j in 0..m {
            ww[j] = w[j] + 1.0;
            plant.rhs_outputs(y, &ww, &mut fp, &mut op)?;
            ww[j] = w[j];
            for r in 0..n {
                g[r + n * j] = fp[r] - f[r];
            }
            for r in 0..no {
                o_w[r + no * j] = op[r] - o[r];
            }
        }
        // Constant column: F* − B w*.
        for r in 0..n {
            let bw: f64 = (0..m).map(|j| g[r + n * j] * w[j]).sum();
            g[r + n * m] = f[r] - bw;
        }
        self.lin = Some(Linearization {
            y: y.to_vec(),
            w: w.to_vec(),
            f,
            a,
            g,
            o,
            o_y: o_y.into(),
            o_w: o_w.into(),
        });
        self.propagators.clear();
        self.stats.linearizations += 1;
        self.stats.window_linearizations += 1;
        // A new model is checked at the base interval again.
        self.stats.check_every = self.options.check_interval;
        Ok(())
    }

    /// The propagator for step h (computed and cached if new). Step sizes within
    /// [`STEP_MATCH`] relative are the same step: communication points t_k = k·Δt give
    /// differences t_{k+1} − t_k that vary in their last bits (≈ 1e-12 relative), and the
    /// resulting time error (< 1e-10 h per step) is far below any tolerance here.
    fn propagator(&mut self, h: f64) -> Result<&Propagator> {
        if let Some(i) = self
            .propagators
            .iter()
            .position(|p| (p.h - h).abs() <= STEP_MATCH * h)
        {
            self.propagators[..=i].rotate_right(1);
            return Ok(&self.propagators[0]);
        }
        let lin = self
            .lin
            .as_ref()
            .ok_or_else(|| Error::Integrator("no linearisation".into()))?;
        let n = lin.y.len();
        let mg = lin.g.len() / n;
        let dim = n + 2 * mg;
        let mut big = DMatrix::zeros(dim, dim);
        for c in 0..n {
            for r in 0..n {
                big[(r, c)] = lin.a[r + n * c] * h;
            }
        }
        for c in 0..mg {
            for r in 0..n {
                big[(r, n + c)] = lin.g[r + n * c] * h;
            }
            big[(n + c, n + mg + c)] = h;
        }
        let e = bounded_exp(&big).map_err(|why| {
            Error::Integrator(format!("linearized: the propagator for h = {h:e}: {why}"))
        })?;
        let block = |r0: usize, c0: usize, cols: usize| -> Vec<f64> {
            let mut v = vec![0.0; n * cols];
            for c in 0..cols {
                for r in 0..n {
                    v[r + n * c] = e[(r0 + r, c0 + c)];
                }
            }
            v
        };
        let p = Propagator {
            h,
            phi: block(0, 0, n),
            gamma1: block(0, n, mg),
            gamma2: block(0, n + mg, mg),
        };
        self.propagators.insert(0, p);
        self.propagators.truncate(PROPAGATOR_CACHE);
        self.stats.propagators += 1;
        Ok(&self.propagators[0])
    }

    /// Whether a step from y re-linearises: no linearisation yet, or one of the first
    /// `cdim` (configuration) coordinates has moved more than `refresh_distance` from y*.
    pub fn needs_refresh(&self, y: &[f64], cdim: usize) -> bool {
        match &self.lin {
            None => true,
            // Without an early exit (the loop vectorises).
            Some(l) => {
                let d = self.options.refresh_distance;
                y[..cdim]
                    .iter()
                    .zip(&l.y[..cdim])
                    .fold(false, |moved, (a, b)| moved | ((a - b).abs() > d))
            }
        }
    }

    /// Advances y by h with inputs w and input derivatives w_dot (held over the step).
    /// Returns a warning when the residual indicator fired during this step.
    pub fn step(
        &mut self,
        plant: &mut impl Plant,
        y: &mut [f64],
        w: &[f64],
        w_dot: &[f64],
        h: f64,
    ) -> Result<Option<RangeWarning>> {
        // A step that rounds to no time at all (a tiny communication step after a
        // communication point within the time tolerance) leaves y as it is; it must not
        // put a propagator for h = 0 into the cache.
        if h <= 0.0 {
            return Ok(None);
        }
        if self.needs_refresh(y, plant.configuration_dim()) {
            self.linearize(plant, y, w)?;
        }
        let n = y.len();
        let m = w.len();
        self.propagator(h)?;
        let (lin, p) = match (&self.lin, self.propagators.first()) {
            (Some(l), Some(p)) => (l, p),
            _ => return Err(Error::Integrator("linearized: no propagator".into())),
        };
        // z_{k+1} = Φ z_k + Γ₁ g + Γ₂ ġ with g = (w, 1), ġ = (ẇ, 0); one scratch holds
        // z_{k+1}, z_k, g and ġ.
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.resize(2 * n + 2 * (m + 1), 0.0);
        let (next, rest) = scratch.split_at_mut(n);
        next.fill(0.0);
        let (z, rest) = rest.split_at_mut(n);
        let (g, g_dot) = rest.split_at_mut(m + 1);
        z.iter_mut()
            .zip(y.iter().zip(&lin.y))
            .for_each(|(zi, (a, b))| *zi = a - b);
        g[..m].copy_from_slice(w);
        g[m] = 1.0;
        g_dot[..m].copy_from_slice(w_dot);
        g_dot[m] = 0.0;
        dense::add_matrix_vectors(next, &[(&p.phi, z), (&p.gamma1, g), (&p.gamma2, g_dot)]);
        for ((yi, zi), ys) in y.iter_mut().zip(next.iter()).zip(&lin.y) {
            *yi = ys + zi;
        }
        self.scratch = scratch;
        if !all_finite(y) {
            return Err(Error::Integrator("linearized: non-finite state".into()));
        }
        self.stats.steps += 1;
        self.stats.since_check += 1;
        if self.stats.since_check >= self.stats.check_every.max(1) {
            let window = self.stats.since_check;
            let relinearized = self.stats.window_linearizations;
            self.stats.since_check = 0;
            self.stats.window_linearizations = 0;
            let w_end: Vec<f64> = w.iter().zip(w_dot).map(|(a, d)| a + d * h).collect();
            let residual = self.residual(plant, y, &w_end)?;
            self.stats.checks += 1;
            self.stats.last_residual = residual;
            let tolerance = self.options.residual_tolerance;
            self.stats.check_every = if residual <= tolerance / STRETCH_MARGIN {
                self.stats
                    .check_every
                    .saturating_mul(2)
                    .clamp(self.options.check_interval, self.longest_check_spacing([h]))
            } else {
                self.options.check_interval
            };
            if residual > self.options.residual_tolerance {
                self.linearize(plant, y, &w_end)?;
                self.stats.window_linearizations = 0;
                let limit = WARNING_FACTOR * self.options.residual_tolerance;
                if residual > limit {
                    self.stats.warnings += 1;
                    return Ok(Some(RangeWarning::Residual {
                        residual,
                        tolerance: limit,
                    }));
                }
            }
            if relinearized * MIN_STEPS_PER_LINEARIZATION > window {
                self.stats.warnings += 1;
                return Ok(Some(RangeWarning::Refresh {
                    linearizations: relinearized,
                    steps: window,
                }));
            }
        }
        Ok(None)
    }

    /// The residual indicator at (y, w): ‖F − F_affine‖∞ / (‖F_affine − F*‖∞ + floor)
    /// over the second half of F (the accelerations).
    pub fn residual(&self, plant: &mut impl Plant, y: &[f64], w: &[f64]) -> Result<f64> {
        let lin = self
            .lin
            .as_ref()
            .ok_or_else(|| Error::Integrator("no linearisation".into()))?;
        let n = y.len();
        let m = w.len();
        let mut f = vec![0.0; n];
        plant.rhs(y, w, &mut f)?;
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for r in n / 2..n {
            let mut fa = 0.0;
            for c in 0..n {
                fa += lin.a[r + n * c] * (y[c] - lin.y[c]);
            }
            for j in 0..m {
                fa += lin.g[r + n * j] * (w[j] - lin.w[j]);
            }
            worst = worst.max((f[r] - lin.f[r] - fa).abs());
            scale = scale.max(fa.abs());
        }
        Ok(worst / (scale + self.options.residual_floor))
    }

    /// Outputs of the affine model at (y, w): o* + ∂o/∂y (y − y*) + ∂o/∂w (w − w*).
    pub fn outputs(&self, y: &[f64], w: &[f64], out: &mut [f64]) -> Result<()> {
        let lin = self
            .lin
            .as_ref()
            .ok_or_else(|| Error::Integrator("no linearisation".into()))?;
        out.copy_from_slice(&lin.o);
        // y − y* and w − w* (on the stack for the machine's sizes).
        scratch::with_two_zeros(y.len(), w.len(), |dy, dw| {
            dy.iter_mut()
                .zip(y.iter().zip(&lin.y))
                .for_each(|(di, (a, b))| *di = a - b);
            dw.iter_mut()
                .zip(w.iter().zip(&lin.w))
                .for_each(|(di, (a, b))| *di = a - b);
            lin.o_y.add_product(out, dy);
            lin.o_w.add_product(out, dw);
        });
        Ok(())
    }

    /// Checks a restored stepper against a plant with `n` states, `m` inputs and `no`
    /// outputs: options, every length and every value finite (messages name the field).
    pub fn validate(&self, n: usize, m: usize, no: usize) -> Result<()> {
        self.options.validate()?;
        if let Some(l) = &self.lin {
            for (field, v, len) in [
                ("linearized.y*", &l.y[..], n),
                ("linearized.w*", &l.w, m),
                ("linearized.F*", &l.f, n),
                ("linearized.A", &l.a, n * n),
                ("linearized.G", &l.g, n * (m + 1)),
                ("linearized.o*", &l.o, no),
                ("linearized.do/dy", &l.o_y, no * n),
                ("linearized.do/dw", &l.o_w, no * m),
            ] {
                require_field(field, v, len)?;
            }
        } else if !self.propagators.is_empty() {
            return Err(Error::parameter(
                "FMU state linearized.propagators",
                self.propagators.len(),
                "must be empty without a linearisation",
            ));
        }
        if self.propagators.len() > PROPAGATOR_CACHE {
            return Err(Error::parameter(
                "FMU state linearized.propagators",
                self.propagators.len(),
                format!("at most {PROPAGATOR_CACHE} are kept"),
            ));
        }
        for p in &self.propagators {
            if !(p.h.is_finite() && p.h > 0.0) {
                return Err(Error::parameter(
                    "FMU state linearized propagator h",
                    p.h,
                    "must be finite and > 0",
                ));
            }
            require_field("linearized.Φ", &p.phi, n * n)?;
            require_field("linearized.Γ1", &p.gamma1, n * (m + 1))?;
            require_field("linearized.Γ2", &p.gamma2, n * (m + 1))?;
        }
        let longest = self.longest_check_spacing(self.propagators.iter().map(|p| p.h));
        if self.stats.check_every > longest {
            return Err(Error::parameter(
                "FMU state linearized.check_every",
                self.stats.check_every,
                format!("at most {longest} steps between residual checks"),
            ));
        }
        require_field("linearized.last_residual", &[self.stats.last_residual], 1)
    }

    /// The most steps the residual checks may be apart at the step sizes `hs`:
    /// [`MAX_CHECK_SPACING`] at the smallest step, never fewer than `check_interval`.
    fn longest_check_spacing(&self, hs: impl IntoIterator<Item = f64>) -> u64 {
        hs.into_iter()
            .map(|h| (MAX_CHECK_SPACING / h).round() as u64)
            .fold(self.options.check_interval, u64::max)
    }

    /// A = ∂F/∂y of the current linearisation as a matrix (for tests and diagnostics).
    pub fn jacobian(&self) -> Option<DMatrix<f64>> {
        self.lin.as_ref().map(|l| {
            let n = l.y.len();
            DMatrix::from_column_slice(n, n, &l.a)
        })
    }
}

/// Whether every value is finite: 0·x is ±0 for a finite x and NaN for ±∞ or NaN (no
/// early exit, and a float compare: the loop vectorises on the x86-64 baseline).
fn all_finite(v: &[f64]) -> bool {
    v.iter().fold(true, |ok, x| ok & (0.0 * x == 0.0))
}

/// Largest 1-norm of A·h whose exponential is computed: scaling and squaring takes
/// log2(‖A h‖₁ / 4.25) squarings, here at most 48 (milliseconds at the machine's size).
/// The stiffest link mode of the machine (ω² ≈ 1e12 s⁻² at six modes) gives ‖A h‖₁ of
/// order 1e10 at h = 1e-2 s.
pub const MAX_EXP_NORM: f64 = 1e15;

/// e^M by scaling and squaring (nalgebra), refused unless M is finite with ‖M‖₁ ≤
/// [`MAX_EXP_NORM`]: nalgebra takes ceil(log2 ‖M‖) squarings, so an overflowing norm
/// would loop 2⁶⁴ times, and its LU solve panics on a singular Padé denominator.
pub fn bounded_exp(m: &DMatrix<f64>) -> std::result::Result<DMatrix<f64>, String> {
    if let Some(k) = m.iter().position(|v| !v.is_finite()) {
        let (r, c) = (k % m.nrows(), k / m.nrows());
        return Err(format!("entry ({r}, {c}) = {:e} is not finite", m[k]));
    }
    let norm = m
        .column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if norm.is_nan() || norm > MAX_EXP_NORM {
        return Err(format!(
            "‖A h‖₁ = {norm:e} exceeds {MAX_EXP_NORM:e}: the linearisation is not a model \
             of this machine (or the step is far too long)"
        ));
    }
    let e = m.exp();
    match e.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(format!(
            "the matrix exponential overflows (entry ({}, {}) = {:e})",
            k % m.nrows(),
            k / m.nrows(),
            e[k]
        )),
        None => Ok(e),
    }
}

/// Canonical test plants beside the method.
#[cfg(test)]
mod tests {
    use super::*;

    /// A one-degree-of-freedom plant x'' = a(x, x', w) with the output `gain`·x and the
    /// finite-difference steps `steps`.
    struct SecondOrder<A: Fn(f64, f64, f64) -> f64> {
        acceleration: A,
        gain: f64,
        steps: [f64; 2],
    }

    impl<A: Fn(f64, f64, f64) -> f64> Plant for SecondOrder<A> {
        fn state_dim(&self) -> usize {
            2
        }
        fn input_dim(&self) -> usize {
            1
        }
        fn output_dim(&self) -> usize {
            1
        }
        fn configuration_dim(&self) -> usize {
            1
        }
        fn rhs(&mut self, y: &[f64], w: &[f64], dy: &mut [f64]) -> Result<()> {
            dy[0] = y[1];
            dy[1] = (self.acceleration)(y[0], y[1], w[0]);
            Ok(())
        }
        fn outputs(&mut self, y: &[f64], _w: &[f64], out: &mut [f64]) -> Result<()> {
            out[0] = self.gain * y[0];
            Ok(())
        }
        fn state_steps(&self) -> Vec<f64> {
            self.steps.to_vec()
        }
    }

    /// A damped oscillator x'' + 2ζω x' + ω² x = w (linear: the method is exact), output 3 x.
    fn oscillator(omega: f64, zeta: f64) -> impl Plant {
        SecondOrder {
            acceleration: move |x, v, w| w - 2.0 * zeta * omega * v - omega * omega * x,
            gain: 3.0,
            steps: [1e-4, 1e-2],
        }
    }

    /// A pendulum θ'' = −(g/l) sin θ + w (nonlinear), output θ.
    fn pendulum() -> impl Plant {
        SecondOrder {
            acceleration: |x: f64, _, w| -9.81 * x.sin() + w,
            gain: 1.0,
            steps: [1e-5, 1e-5],
        }
    }

    #[test]
    fn exact_for_a_linear_oscillator_with_ramped_input() {
        let (omega, zeta) = (2.0 * std::f64::consts::PI * 50.0, 0.02);
        let mut plant = oscillator(omega, zeta);
        let opts = LinearizedOptions {
            refresh_distance: 1.0,
            ..Default::default()
        };
        let mut s = LinearizedStepper::new(opts).unwrap();
        let mut y = vec![1e-3, 0.0];
        let h = 1e-3;
        let slope = 40.0;
        for k in 0..400 {
            let t = k as f64 * h;
            s.step(&mut plant, &mut y, &[slope * t], &[slope], h)
                .unwrap();
        }
        // Exact: particular solution of the ramp w = s t is x_p = (s t − 2ζω s/ω²... )/ω².
        let t = 400.0 * h;
        let w2 = omega * omega;
        let xp = |t: f64| slope * t / w2 - 2.0 * zeta * omega * slope / (w2 * w2);
        let vp = slope / w2;
        // Homogeneous part from x(0) − x_p(0), v(0) − v_p(0).
        let wd = omega * (1.0 - zeta * zeta).sqrt();
        let (x0, v0) = (1e-3 - xp(0.0), -vp);
        let decay = (-zeta * omega * t).exp();
        let xh = decay * (x0 * (wd * t).cos() + (v0 + zeta * omega * x0) / wd * (wd * t).sin());
        let exact = xp(t) + xh;
        assert!((y[0] - exact).abs() < 1e-12, "{} vs {exact}", y[0]);
        assert_eq!(s.stats.linearizations, 1);
        assert_eq!(s.stats.propagators, 1);
        let mut o = [0.0];
        s.outputs(&y, &[slope * t], &mut o).unwrap();
        assert!((o[0] - 3.0 * y[0]).abs() < 1e-12);
    }

    #[test]
    fn outputs_follow_a_replaced_output_map_and_equal_the_dense_product() {
        // Two outputs of a 2-state plant: the map's pattern changes with the linearisation.
        let lin = |o_y: Vec<f64>| Linearization {
            y: vec![0.5, -0.25],
            w: vec![1.0],
            f: vec![0.0; 2],
            a: vec![0.0; 4],
            g: vec![0.0; 4],
            o: vec![0.125, -2.0],
            o_y: o_y.into(),
            o_w: vec![0.5, 0.0].into(),
        };
        let mut s = LinearizedStepper::new(LinearizedOptions::default()).unwrap();
        let (y, w) = ([0.75, 1.5], [3.0]);
        for o_y in [vec![2.0, 0.0, 0.0, -3.0], vec![2.0, 7.0, 5.0, -3.0]] {
            s.lin = Some(lin(o_y.clone()));
            let mut out = [0.0; 2];
            s.outputs(&y, &w, &mut out).unwrap();
            let l = s.lin.as_ref().unwrap();
            let mut dense_out = l.o.clone();
            let dy = [y[0] - l.y[0], y[1] - l.y[1]];
            dense::add_matrix_vectors(&mut dense_out, &[(&o_y, &dy), (&l.o_w, &[w[0] - l.w[0]])]);
            assert_eq!(out.to_vec(), dense_out);
        }
    }

    #[test]
    fn checks_stretch_while_the_residual_is_far_below_tolerance_up_to_the_time_cap() {
        let plant = || oscillator(2.0 * std::f64::consts::PI * 50.0, 0.02);
        let run = |h: f64, steps: usize| {
            let mut s = LinearizedStepper::new(LinearizedOptions {
                refresh_distance: 1.0,
                ..Default::default()
            })
            .unwrap();
            let mut y = vec![1e-3, 0.0];
            for _ in 0..steps {
                s.step(&mut plant(), &mut y, &[0.0], &[0.0], h).unwrap();
            }
            s
        };
        // Exact affine model (residual at round-off): 50, 100, 200, 400, then the cap of
        // 5 ms = 500 steps at h = 1e-5: checks after steps 50, 150, 350, 750, 1250, 1750.
        // At h = 1e-4 the 50 steps are the cap already: every 50 steps, as before.
        for (h, checks, every) in [(1e-5, 6, 500), (1e-4, 40, 50)] {
            let s = run(h, 2000);
            let got = (s.stats.checks, s.stats.check_every);
            assert_eq!(got, (checks, every), "h = {h}: {:?}", s.stats);
        }
        // A restored stepper whose spacing exceeds what its step sizes allow is refused.
        let mut bad = run(1e-4, 100);
        bad.stats.check_every = 51;
        let e = bad.validate(2, 1, 1).unwrap_err().to_string();
        assert!(e.contains("check_every") && e.contains("51"), "{e}");
        bad.stats.check_every = 50;
        bad.validate(2, 1, 1).unwrap();
    }

    #[test]
    fn stretched_checks_still_catch_a_large_swing_and_a_residual_near_tolerance_resets_them() {
        // A large pendulum swing at h = 1e-5: the checks stretch while the pendulum is near
        // y*, come back to every 50 steps as the residual grows, and re-linearise the
        // model whenever it exceeds the tolerance (here some 200 times in 0.4 s).
        let mut s = LinearizedStepper::new(LinearizedOptions {
            refresh_distance: 10.0,
            ..Default::default()
        })
        .unwrap();
        let tolerance = s.options.residual_tolerance;
        let mut y = vec![1.0, 0.0];
        let (mut checks, mut every, mut stretched) = (0, 50, 0);
        for _ in 0..40_000 {
            s.step(&mut pendulum(), &mut y, &[0.0], &[0.0], 1e-5)
                .unwrap();
            if s.stats.checks > checks {
                checks = s.stats.checks;
                let r = s.stats.last_residual;
                let expect = if r > tolerance {
                    50 // re-linearised: the base interval
                } else if r <= tolerance / STRETCH_MARGIN {
                    (2 * every).min(500)
                } else {
                    50
                };
                assert_eq!(s.stats.check_every, expect, "residual {r:e}: {:?}", s.stats);
                stretched += usize::from(expect > 50);
                every = s.stats.check_every;
            }
        }
        assert!(s.stats.linearizations > 100, "{:?}", s.stats);
        assert!(stretched > 0, "the checks never stretched: {:?}", s.stats);
    }

    #[test]
    fn small_pendulum_swings_are_accurate_and_large_ones_fire_the_indicator() {
        let h = 1e-3;
        // Small swing: period close to 2π √(l/g); linear model accurate to the amplitude².
        let mut s = LinearizedStepper::new(LinearizedOptions {
            refresh_distance: 1.0,
            ..Default::default()
        })
        .unwrap();
        let mut y = vec![1e-3, 0.0];
        for _ in 0..2000 {
            assert!(
                s.step(&mut pendulum(), &mut y, &[0.0], &[0.0], h)
                    .unwrap()
                    .is_none()
            );
        }
        let exact_small = 1e-3 * (9.81f64.sqrt() * 2.0).cos();
        assert!(
            (y[0] - exact_small).abs() < 1e-8,
            "{} vs {exact_small}",
            y[0]
        );
        // Large swing: the indicator fires and the model is re-linearised.
        let mut s = LinearizedStepper::new(LinearizedOptions {
            refresh_distance: 10.0,
            ..Default::default()
        })
        .unwrap();
        let mut y = vec![1.0, 0.0];
        let mut fired = 0;
        for _ in 0..500 {
            if s.step(&mut pendulum(), &mut y, &[0.0], &[0.0], h)
                .unwrap()
                .is_some()
            {
                fired += 1;
            }
        }
        assert!(fired > 0 && s.stats.linearizations > 1, "{:?}", s.stats);
        let msg = RangeWarning::Residual {
            residual: 0.1,
            tolerance: 1e-3,
        }
        .to_string();
        assert!(msg.contains("radau"));
        let msg = RangeWarning::Refresh {
            linearizations: 20,
            steps: 50,
        }
        .to_string();
        assert!(msg.contains("radau") && msg.contains("20"));
    }

    #[test]
    fn a_step_of_no_time_leaves_the_state_and_caches_no_propagator() {
        // The fuzzer found a state refused at restore: a tiny step after a communication
        // point within the time tolerance had cached a propagator for h = 0.
        let mut s = LinearizedStepper::new(LinearizedOptions::default()).unwrap();
        let mut y = vec![1e-3, 0.0];
        s.step(&mut pendulum(), &mut y, &[0.0], &[0.0], 1e-3)
            .unwrap();
        let (y1, cached) = (y.clone(), s.propagators.len());
        for h in [0.0, -1e-18] {
            assert_eq!(
                s.step(&mut pendulum(), &mut y, &[0.0], &[0.0], h).unwrap(),
                None
            );
        }
        assert_eq!((y, s.propagators.len()), (y1, cached));
        assert!(s.propagators.iter().all(|p| p.h > 0.0));
    }

    #[test]
    fn refresh_distance_bounds_the_error_of_a_large_motion() {
        // With frequent re-linearisation the method tracks the nonlinear pendulum.
        let h = 1e-3;
        let mut s = LinearizedStepper::new(LinearizedOptions {
            refresh_distance: 1e-3,
            ..Default::default()
        })
        .unwrap();
        let mut y = vec![1.0, 0.0];
        for _ in 0..1000 {
            s.step(&mut pendulum(), &mut y, &[0.0], &[0.0], h).unwrap();
        }
        // Reference by RK4 with a small step.
        let (mut th, mut om) = (1.0f64, 0.0f64);
        let dt = 1e-5;
        let f = |th: f64| -9.81 * th.sin();
        for _ in 0..100_000 {
            let k1 = (om, f(th));
            let k2 = (om + 0.5 * dt * k1.1, f(th + 0.5 * dt * k1.0));
            let k3 = (om + 0.5 * dt * k2.1, f(th + 0.5 * dt * k2.0));
            let k4 = (om + dt * k3.1, f(th + dt * k3.0));
            th += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            om += dt / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        }
        assert!((y[0] - th).abs() < 2e-3, "{} vs {th}", y[0]);
    }

    #[test]
    fn all_finite_refuses_infinities_and_nans_anywhere_and_only_them() {
        let finite = [
            0.0,
            -0.0,
            1.0,
            -f64::MAX,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            -1e300,
        ];
        assert!(all_finite(&finite));
        assert!(all_finite(&[]));
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN] {
            for k in 0..finite.len() {
                let mut v = finite;
                v[k] = bad;
                assert!(!all_finite(&v), "{bad} at {k}");
            }
        }
    }

    #[test]
    fn the_matrix_exponential_is_bounded_and_refuses_non_finite_or_huge_matrices() {
        // e^{diag(-1, 2)} against the closed form.
        let m = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, 2.0]);
        let e = bounded_exp(&m).unwrap();
        assert!(
            (e[(0, 0)] - (-1f64).exp()).abs() < 1e-15 && (e[(1, 1)] - 2f64.exp()).abs() < 1e-14
        );
        // nalgebra's own exp would take 2^64 squarings here (the norm overflows).
        let huge = DMatrix::from_row_slice(2, 2, &[-1e200, 1.0, 0.0, -1.0]);
        let t = std::time::Instant::now();
        assert!(bounded_exp(&huge).unwrap_err().contains("exceeds"));
        assert!(t.elapsed().as_secs_f64() < 1.0);
        let nan = DMatrix::from_row_slice(2, 2, &[0.0, f64::NAN, 0.0, 0.0]);
        assert!(bounded_exp(&nan).unwrap_err().contains("(0, 1) = NaN"));
        // An unstable model whose exponential overflows: refused, not inf.
        let grow = DMatrix::from_row_slice(2, 2, &[800.0, 0.0, 0.0, 0.0]);
        assert!(bounded_exp(&grow).unwrap_err().contains("overflows"));
    }

    #[test]
    fn options_are_validated() {
        assert!(
            LinearizedStepper::new(LinearizedOptions {
                refresh_distance: 0.0,
                ..Default::default()
            })
            .is_err()
        );
        assert!(
            LinearizedStepper::new(LinearizedOptions {
                residual_tolerance: f64::NAN,
                ..Default::default()
            })
            .is_err()
        );
        assert!(
            LinearizedStepper::new(LinearizedOptions {
                check_interval: 0,
                ..Default::default()
            })
            .is_err()
        );
    }
}
