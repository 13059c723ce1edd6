//! The step loop of an adaptive one-step method, one for [`super::Radau5`] and
//! [`super::Dop853`] (RADAU5's `RADCOR`, DOP853's `DP86CO`): the argument checks and
//! counters of an `integrate` call, its budget, the step-size underflow and the failures
//! in a row ([`StepGuard`]), and the landing on t_end. Each method supplies its
//! [`Stepper`]: the first evaluation, the split of what is left into steps, and one
//! attempt with its error test and step-size control.

use super::{OdeSystem, RadauOptions, StepFailure, StepStats, UROUND, nan_min};
use crate::error::{Error, Result};

/// What one attempt came to.
pub(super) enum Attempted {
    /// Accepted: `y` holds the new state, and the method its next step size.
    Accepted,
    /// Rejected by the error test or a predicted slow convergence; the method has chosen
    /// the step size of the retry.
    Rejected,
    /// Failed (f not evaluable, non-finite values, Newton divergence, a singular matrix):
    /// retried after [`Stepper::after_failure`] unless it keeps happening.
    Failed(StepFailure),
}

/// The parts of the step loop that differ between methods.
pub(super) trait Stepper {
    /// Dimension n.
    fn dim(&self) -> usize;
    /// The options (budget, `max_step`).
    fn options(&self) -> &RadauOptions;
    /// The cumulative counters.
    fn stats_mut(&mut self) -> &mut StepStats;
    /// Forgets the step-size history (after the step size collapsed).
    fn forget(&mut self);
    /// At the start of a call: f(t, y) and, if there is none yet, the first step size.
    fn begin(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        call: &mut StepStats,
    ) -> std::result::Result<(), StepFailure>;
    /// The step size the method proposes next.
    fn step_size(&self) -> f64;
    /// The step h to take, given `remaining` to t_end and the proposal `h_try` (≤
    /// max_step), and whether it lands on t_end.
    fn split(&self, remaining: f64, h_try: f64) -> (f64, bool);
    /// One attempt of size h from (t, y); `y` changes only when it is accepted.
    #[allow(clippy::too_many_arguments)]
    fn attempt_step(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &mut [f64],
        h: f64,
        h_try: f64,
        last: bool,
        call: &mut StepStats,
    ) -> Result<Attempted>;
    /// After a failed attempt of size h: the retry's step size and flags.
    fn after_failure(&mut self, h: f64);
}

/// Advances from `*t` to exactly `t_end` (≥ `*t`) and returns the counters of this call;
/// on error `*t` and `y` hold the last accepted state, and after a step-size underflow or
/// repeated failures the history is also forgotten.
pub(super) fn integrate<S: Stepper>(
    stepper: &mut S,
    sys: &mut impl OdeSystem,
    t: &mut f64,
    y: &mut [f64],
    t_end: f64,
) -> Result<StepStats> {
    check_integrate_args(stepper.dim(), sys.dim(), *t, y, t_end)?;
    let mut call = StepStats::default();
    let result = run(stepper, sys, t, y, t_end, &mut call);
    stepper.stats_mut().add(&call);
    result.map(|()| call)
}

fn run<S: Stepper>(
    s: &mut S,
    sys: &mut impl OdeSystem,
    t: &mut f64,
    y: &mut [f64],
    t_end: f64,
    call: &mut StepStats,
) -> Result<()> {
    if t_end == *t {
        return Ok(());
    }
    let mut guard = StepGuard::new(s.options(), *t);
    s.begin(sys, *t, y, call)
        .map_err(|f| start_failure(*t, f))?;
    loop {
        let (h_proposed, h_max) = (s.step_size(), s.options().max_step);
        let h_try = guard
            .h_try(call.steps, *t, t_end, h_proposed, h_max)
            .map_err(|stop| stop.report(|| s.forget()))?;
        let (h, last) = s.split(t_end - *t, h_try);
        call.steps += 1;
        match s.attempt_step(sys, *t, y, h, h_try, last, call)? {
            Attempted::Accepted => {
                *t = if last { t_end } else { *t + h };
                call.accepted += 1;
                guard.accepted();
                if last {
                    return Ok(());
                }
            }
            Attempted::Rejected => call.rejected += 1,
            Attempted::Failed(f) => {
                guard
                    .failed(call, *t, h, f)
                    .map_err(|stop| stop.report(|| s.forget()))?;
                s.after_failure(h);
            }
        }
    }
}

/// Attempts in a row that may fail (rhs error, non-finite values, Newton divergence,
/// singular matrix) before the integrator gives up.
const MAX_CONSECUTIVE_FAILURES: u32 = 10;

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

/// Smallest step size tried before reporting underflow: 10·u·|t|, and at least 1e-150
/// (so that t = 0 cannot make h shrink to zero).
fn step_too_small(t: f64, h: f64) -> bool {
    h.is_nan() || 0.1 * h <= t.abs() * UROUND || h < 1e-150
}
