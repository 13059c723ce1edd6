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

/// Attempts in a row that may fail (rhs error, non-finite values, Newton divergence,
/// singular matrix) before the integrator gives up.
const MAX_CONSECUTIVE_FAILURES: u32 = 10;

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

/// Common argument checks of `integrate`: dimensions, finiteness, direction.
fn check_integrate_args(n: usize, sys_dim: usize, t: f64, y: &[f64], t_end: f64) -> Result<()> {
    if sys_dim != n {
        return Err(Error::parameter(
            "system dimension",
            sys_dim,
            format!("must equal the integrator's dimension {n}"),
        ));
    }
    if y.len() != n {
        return Err(Error::parameter(
            "y.len()",
            y.len(),
            format!("must equal the integrator's dimension {n}"),
        ));
    }
    if !t.is_finite() {
        return Err(Error::parameter("t", t, "must be finite"));
    }
    if !(t_end.is_finite() && t_end >= t) {
        return Err(Error::parameter(
            "t_end",
            t_end,
            format!("must be finite and >= t = {t}"),
        ));
    }
    if let Some(i) = y.iter().position(|v| !v.is_finite()) {
        return Err(Error::Integrator(format!(
            "non-finite initial value y[{i}] = {} at t = {t:e}",
            y[i]
        )));
    }
    Ok(())
}

/// Error for an rhs failure at the start point of an `integrate` call (nothing to retry).
fn start_failure(t: f64, failure: StepFailure) -> Error {
    Error::Integrator(format!("cannot start at t = {t:e}: {failure}"))
}

/// Error after `MAX_CONSECUTIVE_FAILURES` failed attempts in a row.
fn repeated_failure(t: f64, h: f64, failure: &StepFailure) -> Error {
    let what = match failure {
        StepFailure::Rhs { .. } => "rhs errors persist",
        StepFailure::NonFinite { .. } => "non-finite values persist",
        StepFailure::Newton => "Newton iteration diverges repeatedly",
        StepFailure::Singular => "iteration matrix repeatedly singular",
    };
    Error::Integrator(format!(
        "{what}: {MAX_CONSECUTIVE_FAILURES} failed attempts in a row from t = {t:e} \
         (last h = {h:e}); last failure: {failure}"
    ))
}

/// Error for a step size that became too small relative to t.
fn underflow(t: f64, h: f64, last_failure: &Option<StepFailure>) -> Error {
    let cause = match last_failure {
        Some(f) => format!("; last failure: {f}"),
        None => String::new(),
    };
    Error::Integrator(format!(
        "step size underflow at t = {t:e}: h = {h:e}{cause}"
    ))
}

/// The budget of one `integrate` call: step attempts and wall-clock time.
struct Budget {
    max_steps: u64,
    max_wall_time: f64,
    started: std::time::Instant,
    t_start: f64,
}

impl Budget {
    fn new(opts: &RadauOptions, t_start: f64) -> Self {
        Budget {
            max_steps: opts.max_steps as u64,
            max_wall_time: opts.max_wall_time,
            started: std::time::Instant::now(),
            t_start,
        }
    }

    /// Err once `attempts` or the time spent exceed the budget (checked before each
    /// attempt).
    fn check(&self, attempts: u64, t: f64, t_end: f64) -> Result<()> {
        let t_start = self.t_start;
        if attempts >= self.max_steps {
            return Err(Error::Integrator(format!(
                "too many steps: {attempts} step attempts from t = {t_start:e} reached only \
                 t = {t:e} of t_end = {t_end:e} (raise solver.max_steps_per_call)"
            )));
        }
        let spent = self.started.elapsed().as_secs_f64();
        if spent > self.max_wall_time {
            return Err(Error::Integrator(format!(
                "over the wall-clock budget: {spent:.3e} s and {attempts} step attempts from \
                 t = {t_start:e} reached only t = {t:e} of t_end = {t_end:e} (raise \
                 solver.max_wall_time = {:e} s)",
                self.max_wall_time
            )));
        }
        Ok(())
    }
}

/// The checks around the attempts of one `integrate` call, shared by both integrators:
/// the budget, the step-size underflow, and the failed attempts in a row.
struct StepGuard {
    budget: Budget,
    failures: u32,
    last_failure: Option<StepFailure>,
}

/// Why a [`StepGuard`] ends a call.
enum Stop {
    /// The budget is spent: the history stays valid.
    Budget(Error),
    /// The step size collapsed or attempts keep failing: the integrator forgets its
    /// step-size history before reporting.
    Collapse(Error),
}

impl StepGuard {
    fn new(opts: &RadauOptions, t_start: f64) -> Self {
        StepGuard {
            budget: Budget::new(opts, t_start),
            failures: 0,
            last_failure: None,
        }
    }

    /// Before an attempt (`attempts` made so far) from t: the step to try,
    /// min(h, max_step), unless the budget is spent or it underflows.
    fn h_try(
        &self,
        attempts: u64,
        t: f64,
        t_end: f64,
        h: f64,
        max_step: f64,
    ) -> std::result::Result<f64, Stop> {
        self.budget
            .check(attempts, t, t_end)
            .map_err(Stop::Budget)?;
        let h_try = nan_min(h, max_step);
        if step_too_small(t, h_try) {
            return Err(Stop::Collapse(underflow(t, h_try, &self.last_failure)));
        }
        Ok(h_try)
    }

    /// An accepted step: the count of failures in a row restarts.
    fn accepted(&mut self) {
        self.failures = 0;
        self.last_failure = None;
    }

    /// A failed attempt of size h from t (counted as rejected); the caller retries with
    /// h/2 unless this was one failure too many.
    fn failed(
        &mut self,
        call: &mut StepStats,
        t: f64,
        h: f64,
        failure: StepFailure,
    ) -> std::result::Result<(), Stop> {
        call.rejected += 1;
        self.failures += 1;
        if self.failures >= MAX_CONSECUTIVE_FAILURES {
            return Err(Stop::Collapse(repeated_failure(t, h, &failure)));
        }
        self.last_failure = Some(failure);
        Ok(())
    }
}

impl Stop {
    /// The error to report; `reset` forgets the history first after a collapse.
    fn report(self, reset: impl FnOnce()) -> Error {
        match self {
            Stop::Budget(e) => e,
            Stop::Collapse(e) => {
                reset();
                e
            }
        }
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

/// Smallest step size tried before reporting underflow: 10·u·|t|, and at least 1e-150
/// (so that t = 0 cannot make h shrink to zero).
fn step_too_small(t: f64, h: f64) -> bool {
    h.is_nan() || 0.1 * h <= t.abs() * UROUND || h < 1e-150
}
