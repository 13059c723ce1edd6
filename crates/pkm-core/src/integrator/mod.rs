//! Integrators for y' = f(t, y).
//!
//! - [`Radau5`]: the stiff workhorse, the 3-stage Radau IIA method of order 5 with step-size
//!   control, as in Hairer & Wanner, *Solving Ordinary Differential Equations II*, Sec. IV.8
//!   (the RADAU5 code). One-step, L-stable and stiffly accurate; its state can be snapshot
//!   ([`RadauMemory`]) and restored bit-exactly, as an FMU needs.
//! - [`Dop853`]: an independent explicit Runge–Kutta method of order 8 (Dormand–Prince 8(5,3),
//!   Hairer, Nørsett & Wanner, *Solving ODEs I*, Sec. II.10), for cross-checks at tight
//!   tolerance on non-stiff or mildly stiff problems.
//!
//! Both advance from `t` to exactly `t_end` with [`Radau5::integrate`] /
//! [`Dop853::integrate`], keep their step-size history between calls (so many short
//! co-simulation intervals cost about one step each), allocate nothing per step, and report
//! [`StepStats`]. A failure is an [`Error::Integrator`] and leaves `t` and `y` at the last
//! accepted state.

pub mod dense_lu;
pub mod explicit_rk;
pub mod iteration_matrix;
pub mod radau5;
mod step_loop;
pub mod test_problems;

pub use explicit_rk::Dop853;
pub use radau5::{Radau5, RadauMemory};

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use state_bytes::{ByteReader, ByteWriter, ReadResult, StateBytes};

/// A system y' = f(t, y).
pub trait OdeSystem {
    /// Dimension n of y.
    fn dim(&self) -> usize;
    /// dy = f(t, y). An Err means f cannot be evaluated here (e.g. a kinematic
    /// singularity): the integrator rejects the step and retries with a smaller one,
    /// and reports a failure if that keeps happening.
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> std::result::Result<(), String>;
    /// Whether the system is of second order, y = (x, v) with x' = v exactly (n even,
    /// the first n/2 components of f are the last n/2 of y). Radau then solves its
    /// Newton systems in the reduced size n/2 (`iteration_matrix`) and evaluates only
    /// the lower half of a finite-difference Jacobian's rows; the upper half is [0, I].
    fn second_order(&self) -> bool {
        false
    }
    /// Optional analytic Jacobian ∂f/∂y, written column-major into `jac` (n*n), where
    /// `f` = f(t, y) is given for convenience.
    /// Return None to let the integrator use forward finite differences
    /// (with Hairer's increment sqrt(eps * max(1e-5, |y_i|))).
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _f: &[f64],
        _jac: &mut [f64],
    ) -> Option<std::result::Result<(), String>> {
        None
    }
}

/// Absolute tolerance: one value for all components, or one per component.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum AbsTol {
    /// The same absolute tolerance for every component.
    Scalar(f64),
    /// One absolute tolerance per component (length n).
    PerComponent(Vec<f64>),
}

impl From<f64> for AbsTol {
    fn from(v: f64) -> Self {
        AbsTol::Scalar(v)
    }
}

impl From<Vec<f64>> for AbsTol {
    fn from(v: Vec<f64>) -> Self {
        AbsTol::PerComponent(v)
    }
}

impl AbsTol {
    /// The tolerance of component `i`.
    fn get(&self, i: usize) -> f64 {
        match self {
            AbsTol::Scalar(v) => *v,
            AbsTol::PerComponent(v) => v[i],
        }
    }
}

/// Options of the integrators. The error of component i is measured against
/// `atol_i + rtol * |y_i|`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadauOptions {
    /// Relative tolerance, > 1e-15 (`solver.rtol`).
    pub rtol: f64,
    /// Absolute tolerance(s), > 0 (`solver.atol`).
    pub atol: AbsTol,
    /// Largest step size, > 0; `f64::INFINITY` for no limit (`solver.max_step`).
    pub max_step: f64,
    /// First step size; `None` lets the integrator choose (RADAU5: 1e-6; DOP853: Hairer's
    /// starting-step estimate). Used once: later calls continue with the step size
    /// suggested by the controller (`solver.initial_step`).
    pub initial_step: Option<f64>,
    /// Largest number of step attempts in one `integrate` call
    /// (`solver.max_steps_per_call`).
    pub max_steps: usize,
    /// Wall-clock budget of one `integrate` call (s; infinity for none)
    /// (`solver.max_wall_time`).
    pub max_wall_time: f64,
    /// Radau only: the Jacobian is kept for the next step when the Newton contraction
    /// factor was at most this (Hairer's `thet`, default 0.001; raise to ~0.1 when the
    /// Jacobian is expensive). In [0, 1) (`solver.jac_recompute_theta`).
    pub jac_recompute_theta: f64,
}

impl Default for RadauOptions {
    fn default() -> Self {
        RadauOptions {
            rtol: 1e-6,
            atol: AbsTol::Scalar(1e-6),
            max_step: f64::INFINITY,
            initial_step: None,
            max_steps: 100_000,
            max_wall_time: f64::INFINITY,
            jac_recompute_theta: 0.001,
        }
    }
}

impl RadauOptions {
    /// Options with the given tolerances, the rest default.
    pub fn with_tolerances(rtol: f64, atol: impl Into<AbsTol>) -> Self {
        RadauOptions {
            rtol,
            atol: atol.into(),
            ..RadauOptions::default()
        }
    }

    /// Checks the options for a system of dimension `n`.
    pub fn validate(&self, n: usize) -> Result<()> {
        if !(self.rtol.is_finite() && self.rtol > 10.0 * UROUND) {
            return Err(Error::parameter(
                "solver.rtol",
                self.rtol,
                "must be finite and > 1e-15",
            ));
        }
        match &self.atol {
            AbsTol::Scalar(a) => check_atol(*a)?,
            AbsTol::PerComponent(v) => {
                if v.len() != n {
                    return Err(Error::parameter(
                        "solver.atol",
                        format!("a vector of length {}", v.len()),
                        format!("must have one entry per component (n = {n})"),
                    ));
                }
                for a in v {
                    check_atol(*a)?;
                }
            }
        }
        if self.max_step.is_nan() || self.max_step < MIN_MAX_STEP {
            return Err(Error::parameter(
                "solver.max_step",
                self.max_step,
                "must be >= 1e-12 s (or infinity for no limit): shorter steps lose the time \
                 to round-off and cannot finish a step within solver.max_steps_per_call",
            ));
        }
        if let Some(h) = self.initial_step
            && !(h.is_finite() && h > 0.0)
        {
            return Err(Error::parameter(
                "solver.initial_step",
                h,
                "must be finite and > 0",
            ));
        }
        if self.max_steps == 0 {
            return Err(Error::parameter(
                "solver.max_steps_per_call",
                0,
                "must be >= 1",
            ));
        }
        if self.max_wall_time.is_nan() || self.max_wall_time <= 0.0 {
            return Err(Error::parameter(
                "solver.max_wall_time",
                self.max_wall_time,
                "must be > 0 s (or infinity for no limit)",
            ));
        }
        if !(self.jac_recompute_theta >= 0.0 && self.jac_recompute_theta < 1.0) {
            return Err(Error::parameter(
                "solver.jac_recompute_theta",
                self.jac_recompute_theta,
                "must be in [0, 1)",
            ));
        }
        Ok(())
    }

    /// The absolute tolerances expanded to one per component.
    fn atol_vector(&self, n: usize) -> Vec<f64> {
        (0..n).map(|i| self.atol.get(i)).collect()
    }
}

fn check_atol(a: f64) -> Result<()> {
    if a.is_finite() && a > 0.0 {
        Ok(())
    } else {
        Err(Error::parameter("solver.atol", a, "must be finite and > 0"))
    }
}

/// Work counters of an integrator: per `integrate` call (its return value) or cumulative
/// since construction (`stats()`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepStats {
    /// Step attempts; `steps = accepted + rejected`.
    pub steps: u64,
    /// Accepted steps.
    pub accepted: u64,
    /// Attempts not accepted: by the error test, or because the Newton iteration failed,
    /// the rhs could not be evaluated, or the iteration matrix was singular.
    pub rejected: u64,
    /// Evaluations of f, including those for finite-difference Jacobians.
    pub rhs_evals: u64,
    /// Jacobian evaluations (analytic or finite-difference).
    pub jac_evals: u64,
    /// LU decompositions (each is one real and one complex n×n factorization for Radau).
    pub lu_decomps: u64,
    /// Simplified-Newton iterations.
    pub newton_iters: u64,
}

/// FMU-state bytes of the counters (any values are valid).
impl StateBytes for StepStats {
    fn write(&self, w: &mut ByteWriter) {
        for x in [
            self.steps,
            self.accepted,
            self.rejected,
            self.rhs_evals,
            self.jac_evals,
            self.lu_decomps,
            self.newton_iters,
        ] {
            w.u64(x);
        }
    }

    fn read(r: &mut ByteReader) -> ReadResult<Self> {
        let mut c = [0u64; 7];
        for x in &mut c {
            *x = r.u64("integrator statistics")?;
        }
        Ok(StepStats {
            steps: c[0],
            accepted: c[1],
            rejected: c[2],
            rhs_evals: c[3],
            jac_evals: c[4],
            lu_decomps: c[5],
            newton_iters: c[6],
        })
    }
}

impl StepStats {
    /// Adds the counters of `other` to `self`.
    pub fn add(&mut self, other: &StepStats) {
        self.steps += other.steps;
        self.accepted += other.accepted;
        self.rejected += other.rejected;
        self.rhs_evals += other.rhs_evals;
        self.jac_evals += other.jac_evals;
        self.lu_decomps += other.lu_decomps;
        self.newton_iters += other.newton_iters;
    }
}

/// Smallest `max_step` (s).
pub const MIN_MAX_STEP: f64 = 1e-12;

/// Unit roundoff used in the step-size underflow test and the finite-difference increments
/// (RADAU5's default `UROUND`).
const UROUND: f64 = 1e-16;

/// Why an attempted step could not be completed; the step is retried with a smaller h.
#[derive(Debug, Clone)]
enum StepFailure {
    /// The rhs returned an error.
    Rhs { t: f64, message: String },
    /// The rhs or the iterates produced NaN or infinity.
    NonFinite { t: f64 },
    /// The simplified Newton iteration diverged or did not converge in time.
    Newton,
    /// The iteration matrix was singular.
    Singular,
}

impl std::fmt::Display for StepFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepFailure::Rhs { t, message } => {
                write!(f, "the rhs could not be evaluated at t = {t:e}: {message}")
            }
            StepFailure::NonFinite { t } => {
                write!(f, "non-finite values (NaN or inf) at t = {t:e}")
            }
            StepFailure::Newton => write!(f, "the Newton iteration did not converge"),
            StepFailure::Singular => write!(f, "the iteration matrix was singular"),
        }
    }
}

/// Evaluates f(t, y) into `dy`, counting it, and checks that the result is finite.
fn eval_rhs(
    sys: &mut impl OdeSystem,
    t: f64,
    y: &[f64],
    dy: &mut [f64],
    stats: &mut StepStats,
) -> std::result::Result<(), StepFailure> {
    stats.rhs_evals += 1;
    sys.rhs(t, y, dy)
        .map_err(|message| StepFailure::Rhs { t, message })?;
    if dy.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(StepFailure::NonFinite { t })
    }
}

/// `a.min(b)` that propagates NaN (`f64::min` returns the other operand, which would let
/// a NaN step-size proposal pass as the limit).
pub(crate) fn nan_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.min(b)
    }
}

/// `a.max(b)` that propagates NaN.
pub(crate) fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}
