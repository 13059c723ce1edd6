//! Radau IIA of order 5 (3 stages) with step-size control: the RADAU5 algorithm of
//! Hairer & Wanner, *Solving Ordinary Differential Equations II*, Sec. IV.8.
//!
//! One step from (t, y) with step h solves the collocation system for the stage increments
//! Z = (Z1, Z2, Z3), Z_i = Y_i − y,
//!
//! ```text
//!     Z = h (A ⊗ I) F(Z),   F(Z)_i = f(t + c_i h, y + Z_i),   y_new = y + Z3,
//! ```
//!
//! with c = ((4−√6)/10, (4+√6)/10, 1) and A the Radau IIA matrix. The method is L-stable and
//! stiffly accurate (y_new is the last stage). The implementation follows IV.8:
//!
//! - **Transformed simplified Newton.** With T⁻¹A⁻¹T = diag(γ, [[α, −β], [β, α]]) and
//!   W = (T⁻¹ ⊗ I) Z, each Newton iteration solves one real system with
//!   (γ/h) I − J and one complex system with ((α + iβ)/h) I − J, where J ≈ ∂f/∂y at the
//!   start of the step.
//! - **Second-order systems** (`OdeSystem::second_order`: y = (x, v), x' = v) solve both
//!   systems in size n/2 (`iteration_matrix`, RADAU5's `M1 > 0` form).
//! - **Jacobian and LU reuse.** J is kept after an accepted step whose Newton contraction
//!   θ was ≤ `thet` (`jac_recompute_theta`), and, unlike RADAU5, after a step rejected by
//!   the error test alone with such a θ (J is not what failed; a finite-difference J costs
//!   n + 1 right-hand sides); the LU factors are kept when, in addition, the new step size
//!   would change by a factor in [1, 1.2] (then h is not changed).
//! - **Equal steps to t_end.** The interval to t_end is divided into k equal steps of at
//!   most the proposed size (+10⁻⁴), so that one step size, and one LU factorization,
//!   serves a whole communication interval and the next, where a last step shortened to
//!   hit t_end would need factors of its own.
//! - **Starting values** of the Newton iteration are the collocation polynomial of the
//!   previous step extrapolated to the new stage points.
//! - **Stopping criterion**: η‖ΔW‖ ≤ κ·tol with η = θ/(1−θ), and the prediction of slow
//!   convergence that shrinks h before the iteration limit is hit.
//! - **Error estimate** err = (I − hγ₀J)⁻¹ [γ₀ h f(t, y) + e₁Z₁ + e₂Z₂ + e₃Z₃] (γ₀ = 1/γ),
//!   filtered once more through f after a rejected or first step.
//! - **Step size**: h_new = h · fac · err^(−1/4), fac = min(0.9, 0.9(2·nit + 1)/(newt + 2·nit)), with
//!   Gustafsson's predictive controller, limited to [h/5, 8h] and `max_step`.
//! - **Tolerances** are transformed as in RADAU5, rtol' = 0.1 rtol^(2/3), atol' = atol·rtol'/rtol,
//!   so that the *global* error is roughly of the size of the user's tolerance.

// The method coefficients are quoted with the digits of their published sources.
#![allow(clippy::excessive_precision)]

use super::iteration_matrix::{Form, IterationMatrices};
use super::step_loop::{self, Attempted, Stepper};
use super::{OdeSystem, RadauOptions, StepFailure, StepStats, UROUND, eval_rhs, nan_max, nan_min};
use crate::error::{Error, Result, require_field};
use nalgebra::Complex;
use serde::{Deserialize, Serialize};
use state_bytes::{ByteReader, ByteWriter, ReadResult, StateBytes};

/// Node c1 = (4 − √6)/10.
const C1: f64 = 0.155_051_025_721_682_190_180_271_592_529_410_860_8;
/// Node c2 = (4 + √6)/10.
const C2: f64 = 0.644_948_974_278_317_809_819_728_407_470_589_139_2;
const C1M1: f64 = C1 - 1.0;
const C2M1: f64 = C2 - 1.0;
const C1MC2: f64 = C1 - C2;
/// Real eigenvalue γ of A⁻¹.
const GAMMA: f64 = 3.637_834_252_744_495_732_208_418_513_577_775_8;
/// Complex eigenvalues α ± iβ of A⁻¹.
const ALPHA: f64 = 2.681_082_873_627_752_133_895_790_743_211_112_1;
const BETA: f64 = 3.050_430_199_247_410_569_426_377_624_787_567_9;
/// T with T⁻¹A⁻¹T = diag(γ, [[α, −β], [β, α]]) (RADAU5's normalisation).
const T: [[f64; 3]; 3] = [
    [
        9.123_239_487_089_294_279_2e-2,
        -0.141_255_295_020_954_208_43,
        -3.002_919_410_514_742_449_2e-2,
    ],
    [
        0.241_717_932_707_107_018_96,
        0.204_129_352_293_799_931_99,
        0.382_942_112_757_261_937_79,
    ],
    [0.966_048_182_615_092_936_19, 1.0, 0.0],
];
/// T⁻¹.
const TI: [[f64; 3]; 3] = [
    [
        4.325_579_890_063_155_351_0,
        0.339_199_251_815_809_869_54,
        0.541_770_539_935_874_871_19,
    ],
    [
        -4.178_718_591_551_904_727_3,
        -0.327_682_820_761_062_387_08,
        0.476_623_554_500_550_451_96,
    ],
    [
        -0.502_872_634_945_786_875_95,
        2.571_926_949_855_605_429_2,
        -0.596_039_204_828_224_924_97,
    ],
];
/// Weights of the embedded error estimate, e_i/γ₀: −(13 + 7√6)/3, (−13 + 7√6)/3, −1/3.
const DD: [f64; 3] = [
    -10.048_809_399_827_415_562_460_329_507_647_08,
    1.382_142_733_160_748_895_793_662_840_980_413,
    -1.0 / 3.0,
];
/// Maximal number of Newton iterations per step (RADAU5's `NIT`).
const NIT: usize = 7;
/// Safety factor of the step-size prediction.
const SAFE: f64 = 0.9;
/// Bounds of h/h_new: h_new ∈ [h/5, 8h].
const FACL: f64 = 5.0;
const FACR: f64 = 0.125;
/// If h_new/h ∈ [QUOT1, QUOT2] and J is kept, h and the LU factors are kept too.
const QUOT1: f64 = 1.0;
const QUOT2: f64 = 1.2;
/// Lower bound of the scaled error estimate (RADAU5).
const ERR_FLOOR: f64 = 1e-10;
/// RADAU5's first step size when none is given.
const DEFAULT_INITIAL_STEP: f64 = 1e-6;
/// LU factors computed for step h' are reused for a step h with |h − h'| ≤ this·h'
/// (equal steps to `t_end`, in one call and the next, differ by rounding only).
const LU_REUSE_REL: f64 = 1e-6;

/// Result of one attempted step (Newton iteration plus error estimate).
enum Attempt {
    /// Newton converged after `newt` iterations with contraction `theta`; `err` is the
    /// scaled error estimate (accept if < 1).
    Converged { err: f64, newt: usize, theta: f64 },
    /// Slow convergence predicted: retry with h multiplied by this factor.
    Shrink(f64),
    /// The attempt failed; retry with h/2.
    Failed(StepFailure),
}

/// The Radau IIA (order 5) integrator for a system of fixed dimension n.
///
/// All workspace is allocated by [`Radau5::new`]; stepping allocates nothing. `Clone` gives a
/// complete snapshot (restoring = assigning the clone); [`Radau5::memory`] /
/// [`Radau5::restore`] do the same through a serializable [`RadauMemory`].
#[derive(Debug, Clone)]
pub struct Radau5 {
    n: usize,
    opts: RadauOptions,
    /// Transformed relative tolerance rtol' = 0.1 rtol^(2/3).
    rtol: f64,
    /// Transformed absolute tolerances atol·rtol'/rtol.
    atol: Vec<f64>,
    /// Newton stopping tolerance κ·tol = max(10u/rtol', min(0.03, √rtol')).
    fnewt: f64,

    // --- history: everything here is in RadauMemory ---
    /// Step size for the next attempt (0: not yet chosen).
    h: f64,
    /// Size of the last accepted step (scales the collocation polynomial in `cont`).
    h_old: f64,
    /// No step accepted since construction or `reset` (zero Newton starting values).
    first: bool,
    /// The last attempt was not accepted.
    reject: bool,
    /// η = θ/(1−θ) of the last Newton iteration, carried to the next step.
    faccon: f64,
    /// Gustafsson controller: last accepted h and its error (h_acc = 0: none yet).
    h_acc: f64,
    err_acc: f64,
    /// Collocation polynomial of the last accepted step: u(s) = y + s(c₁ + (s − c2 + 1)
    /// (c₂ + (s − c1 + 1) c₃)), s = (τ − t)/h_old with t the end of that step; stored as
    /// [c₁ | c₂ | c₃], each of length n.
    cont: Vec<f64>,
    /// ∂f/∂y, column-major, evaluated at time `jac_t`.
    jac: Vec<f64>,
    jac_t: f64,
    /// `jac` may be used for the next step (else it is re-evaluated first).
    jac_valid: bool,
    /// Step size the LU factors were computed for (0: none valid).
    lu_h: f64,
    /// Cumulative counters.
    stats: StepStats,

    // --- per-step state and workspace ---
    /// `jac` was evaluated at the start point of the current step (RADAU5's `CALJAC`).
    jac_fresh: bool,
    /// LU of (γ/h) I − J and ((α + iβ)/h) I − J, full or reduced.
    lu: IterationMatrices,
    /// The form of the current factors.
    lu_form: Form,
    /// The factors for `lu_h` are in `lu` (false after a restore: they are rebuilt, for
    /// `lu_h` exactly and in the form of the system, before their first use and not
    /// counted as a new decomposition).
    lu_built: bool,
    /// f(t, y) at the start of the step.
    f0: Vec<f64>,
    /// f at the end point of the step (the next f0), and scratch.
    fnew: Vec<f64>,
    /// Stage increments Z (3n).
    z: Vec<f64>,
    /// Transformed increments W = (T⁻¹ ⊗ I) Z (3n).
    w: Vec<f64>,
    /// Stage derivatives F(Z), then the Newton corrections ΔW (3n).
    fz: Vec<f64>,
    /// Complex right-hand side / solution of the complex system.
    cz: Vec<Complex<f64>>,
    /// Error weights atol'_i + rtol'·|y_i|.
    scal: Vec<f64>,
    /// Stage argument y + Z_i, and scratch.
    ytmp: Vec<f64>,
    /// Error vector.
    err_vec: Vec<f64>,
    /// (e₁Z₁ + e₂Z₂ + e₃Z₃)/(γ₀h) of the error estimate.
    err_rhs: Vec<f64>,
}

impl Radau5 {
    /// An integrator for dimension `n` (≥ 1) with validated `options`; allocates all
    /// workspace.
    pub fn new(n: usize, options: RadauOptions) -> Result<Self> {
        if n == 0 {
            return Err(Error::parameter("n", n, "must be >= 1"));
        }
        options.validate(n)?;
        let rtol = 0.1 * options.rtol.powf(2.0 / 3.0);
        let atol = options
            .atol_vector(n)
            .into_iter()
            .map(|a| a * rtol / options.rtol)
            .collect();
        let fnewt = (10.0 * UROUND / rtol).max(0.03_f64.min(rtol.sqrt()));
        Ok(Radau5 {
            n,
            opts: options,
            rtol,
            atol,
            fnewt,
            h: 0.0,
            h_old: 0.0,
            first: true,
            reject: false,
            faccon: 1.0,
            h_acc: 0.0,
            err_acc: 0.0,
            cont: vec![0.0; 3 * n],
            jac: vec![0.0; n * n],
            jac_t: 0.0,
            jac_valid: false,
            lu_h: 0.0,
            stats: StepStats::default(),
            jac_fresh: false,
            lu: IterationMatrices::new(n),
            lu_form: Form::Full,
            lu_built: false,
            f0: vec![0.0; n],
            fnew: vec![0.0; n],
            z: vec![0.0; 3 * n],
            w: vec![0.0; 3 * n],
            fz: vec![0.0; 3 * n],
            cz: vec![Complex::new(0.0, 0.0); n],
            scal: vec![0.0; n],
            ytmp: vec![0.0; n],
            err_vec: vec![0.0; n],
            err_rhs: vec![0.0; n],
        })
    }

    /// Dimension n.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// The options this integrator was built with.
    pub fn options(&self) -> &RadauOptions {
        &self.opts
    }

    /// Cumulative counters since construction (or as restored).
    pub fn stats(&self) -> StepStats {
        self.stats
    }

    /// The step size the next step will try, if one has been chosen.
    pub fn suggested_step(&self) -> Option<f64> {
        (self.h > 0.0).then_some(self.h)
    }

    /// Forgets the integration history (step size, Jacobian, Newton starting values,
    /// controller memory), e.g. after the inputs jump; the counters are kept.
    pub fn reset(&mut self) {
        self.h = 0.0;
        self.h_old = 0.0;
        self.first = true;
        self.reject = false;
        self.faccon = 1.0;
        self.h_acc = 0.0;
        self.err_acc = 0.0;
        self.cont.fill(0.0);
        self.jac_valid = false;
        self.jac_fresh = false;
        self.lu_h = 0.0;
    }

    /// Advances from `*t` to exactly `t_end` (≥ `*t`), updating `y` in place; returns the
    /// counters of this call. On error, `*t` and `y` hold the last accepted state; after a
    /// step-size underflow or repeated failures the history is also [reset](Self::reset).
    pub fn integrate(
        &mut self,
        sys: &mut impl OdeSystem,
        t: &mut f64,
        y: &mut [f64],
        t_end: f64,
    ) -> Result<StepStats> {
        step_loop::integrate(self, sys, t, y, t_end)
    }

    /// f(t + h, y + Z3), the next step's f(t, y), into `fnew`; an rhs failure there rejects
    /// the step. The last step of a call leaves it to the next call.
    fn end_point_rhs(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        h: f64,
        last: bool,
        call: &mut StepStats,
    ) -> std::result::Result<(), StepFailure> {
        if last {
            return Ok(());
        }
        for ((yn, yi), zi) in self.ytmp.iter_mut().zip(y).zip(&self.z[2 * self.n..]) {
            *yn = yi + zi;
        }
        eval_rhs(sys, t + h, &self.ytmp, &mut self.fnew, call)
    }

    /// Bookkeeping after an attempt that was not accepted: a Jacobian not evaluated at this
    /// point is re-evaluated before the retry, unless `keep_jacobian` (the attempt failed
    /// the error test only, after a Newton iteration that contracted by at most
    /// `jac_recompute_theta`: the criterion that keeps J after an accepted step; RADAU5
    /// re-evaluates J after every rejection, here n + 1 right-hand sides).
    fn after_unsuccessful(&mut self, keep_jacobian: bool) {
        self.reject = true;
        if !self.jac_fresh && !keep_jacobian {
            self.jac_valid = false;
        }
    }

    /// Commits an accepted step: y ← y + Z3, the collocation polynomial for the next
    /// starting values, f0, and whether J is kept (θ ≤ thet).
    fn accept(&mut self, y: &mut [f64], h: f64, theta: f64, last: bool) {
        let n = self.n;
        for (i, yi) in y.iter_mut().enumerate() {
            let (z1, z2, z3) = (self.z[i], self.z[n + i], self.z[2 * n + i]);
            *yi += z3;
            // Divided differences of the collocation polynomial through
            // (−1, y), (c1 − 1, y + Z1), (c2 − 1, y + Z2), (0, y + Z3) in s = (τ − t_new)/h.
            let c1 = (z2 - z3) / C2M1;
            let ak = (z1 - z2) / C1MC2;
            let acont3 = (ak - z1 / C1) / C2;
            let c2 = (ak - c1) / C1M1;
            self.cont[i] = c1;
            self.cont[n + i] = c2;
            self.cont[2 * n + i] = c2 - acont3;
        }
        if !last {
            std::mem::swap(&mut self.f0, &mut self.fnew);
        }
        self.h_old = h;
        self.first = false;
        self.jac_fresh = false;
        self.jac_valid = theta <= self.opts.jac_recompute_theta;
    }

    /// Step size after an accepted step of size `h` (`h_try` before shortening to t_end)
    /// with error `err`, from the controller quotient h/h_new = `quot_raw` (before limiting).
    fn next_step(&mut self, h: f64, h_try: f64, err: f64, quot_raw: f64) -> f64 {
        let mut hnew = nan_min(h / quot_raw.clamp(FACR, FACL), self.opts.max_step);
        if h < h_try {
            // The step was shortened to reach t_end in equal steps: do not let that shrink
            // the next one, as far as the error estimate supports the step size tried
            // before (an error at its floor says nothing about larger steps).
            let h_est = if err <= ERR_FLOOR {
                h_try
            } else {
                h / quot_raw
            };
            hnew = nan_max(hnew, nan_min(h_est, h_try));
        }
        if self.reject {
            hnew = nan_min(hnew, h_try);
        }
        self.reject = false;
        let qt = hnew / h;
        if self.jac_valid && (QUOT1..=QUOT2).contains(&qt) {
            // Keep h, and with it the LU factors (also across the end of the call: the
            // next call divides its interval into steps of this size again).
            hnew = h;
        }
        hnew
    }

    /// One attempted step of size h from (t, y): Jacobian and LU if needed, starting values,
    /// simplified Newton iteration, error estimate. Errors are fatal (Jacobian failures).
    fn attempt(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        h: f64,
        call: &mut StepStats,
    ) -> Result<Attempt> {
        let form = if sys.second_order() && self.lu.supports(Form::SecondOrder) {
            Form::SecondOrder
        } else {
            Form::Full
        };
        if !self.jac_valid {
            self.compute_jacobian(sys, t, y, form, call)?;
        }
        let same_h = self.lu_h > 0.0 && (h - self.lu_h).abs() <= LU_REUSE_REL * self.lu_h;
        if !(same_h && self.lu_built && self.lu_form == form) {
            // Factors restored for this h are rebuilt as they were (the form is the
            // system's, as when they were first built): not a new decomposition.
            let restored = same_h && !self.lu_built;
            if !restored {
                call.lu_decomps += 1;
            }
            let h_lu = if same_h { self.lu_h } else { h };
            if self.decompose(h_lu, form).is_err() {
                return Ok(Attempt::Failed(StepFailure::Singular));
            }
        }
        for ((s, a), yi) in self.scal.iter_mut().zip(&self.atol).zip(y) {
            *s = a + self.rtol * yi.abs();
        }
        self.starting_values(h);
        match self.newton(sys, t, y, h, call) {
            Ok((newt, theta)) => Ok(match self.estimate_error(sys, t, y, h, call) {
                Some(err) => Attempt::Converged { err, newt, theta },
                None => Attempt::Failed(StepFailure::NonFinite { t: t + h }),
            }),
            Err(a) => Ok(a),
        }
    }

    /// J = ∂f/∂y at (t, y): analytic if the system provides it, else forward differences
    /// with increments √(u·max(1e-5, |y_i|)) (RADAU5); for a second-order system the
    /// upper half of the rows is the exact [0, I]. A failure here is fatal.
    fn compute_jacobian(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        form: Form,
        call: &mut StepStats,
    ) -> Result<()> {
        let n = self.n;
        call.jac_evals += 1;
        match sys.jacobian(t, y, &self.f0, &mut self.jac) {
            Some(Ok(())) => {
                if let Some(k) = self.jac.iter().position(|v| !v.is_finite()) {
                    return Err(Error::Integrator(format!(
                        "non-finite Jacobian entry ({}, {}) = {} at t = {t:e}",
                        k % n,
                        k / n,
                        self.jac[k]
                    )));
                }
            }
            Some(Err(message)) => {
                return Err(Error::Integrator(format!(
                    "the Jacobian could not be evaluated at t = {t:e}: {message}"
                )));
            }
            None => {
                self.ytmp.copy_from_slice(y);
                for (j, &y_j) in y.iter().enumerate() {
                    let delta = (UROUND * y_j.abs().max(1e-5)).sqrt();
                    self.ytmp[j] = y_j + delta;
                    eval_rhs(sys, t, &self.ytmp, &mut self.fnew, call).map_err(|f| {
                        Error::Integrator(format!(
                            "finite-difference Jacobian failed at t = {t:e}: {f}"
                        ))
                    })?;
                    self.ytmp[j] = y_j;
                    let col = &mut self.jac[j * n..(j + 1) * n];
                    for ((c, fp), f) in col.iter_mut().zip(&self.fnew).zip(&self.f0) {
                        *c = (fp - f) / delta;
                    }
                    if form == Form::SecondOrder {
                        let m = n / 2;
                        col[..m].fill(0.0);
                        if j >= m {
                            col[j - m] = 1.0;
                        }
                    }
                }
            }
        }
        self.jac_t = t;
        self.jac_valid = true;
        self.jac_fresh = true;
        self.lu_h = 0.0;
        Ok(())
    }

    /// LU factors of (γ/h) I − J and ((α + iβ)/h) I − J in `form`.
    fn decompose(
        &mut self,
        h: f64,
        form: Form,
    ) -> std::result::Result<(), super::dense_lu::Singular> {
        self.lu_h = 0.0;
        self.lu_built = false;
        self.lu.factor(
            &self.jac,
            GAMMA / h,
            Complex::new(ALPHA / h, BETA / h),
            form,
        )?;
        self.lu_h = h;
        self.lu_form = form;
        self.lu_built = true;
        Ok(())
    }

    /// Newton starting values: zero on the first step, else the previous collocation
    /// polynomial evaluated at the new stage points t + c_i h.
    fn starting_values(&mut self, h: f64) {
        let n = self.n;
        if self.first {
            self.z.fill(0.0);
            self.w.fill(0.0);
            return;
        }
        let c3q = h / self.h_old;
        let c1q = C1 * c3q;
        let c2q = C2 * c3q;
        for i in 0..n {
            let (ak1, ak2, ak3) = (self.cont[i], self.cont[n + i], self.cont[2 * n + i]);
            let u = |s: f64| s * (ak1 + (s - C2M1) * (ak2 + (s - C1M1) * ak3));
            let z = [u(c1q), u(c2q), u(c3q)];
            for k in 0..3 {
                self.z[k * n + i] = z[k];
                self.w[k * n + i] = TI[k][0] * z[0] + TI[k][1] * z[1] + TI[k][2] * z[2];
            }
        }
    }

    /// Simplified Newton iteration on the transformed stage system. Returns the number of
    /// iterations and the contraction factor θ, or the reason to retry with a smaller h.
    fn newton(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        h: f64,
        call: &mut StepStats,
    ) -> std::result::Result<(usize, f64), Attempt> {
        let n = self.n;
        let (fac1, alphn, betan) = (GAMMA / h, ALPHA / h, BETA / h);
        let nodes = [C1, C2, 1.0];
        self.faccon = nan_max(self.faccon, UROUND).powf(0.8);
        let mut theta = self.opts.jac_recompute_theta;
        let mut dyno_old = 0.0;
        let mut thq_old = 0.0;
        let mut newt = 0;
        loop {
            if newt >= NIT {
                return Err(Attempt::Failed(StepFailure::Newton));
            }
            // F(Z): the stage derivatives.
            for (k, c) in nodes.iter().enumerate() {
                for ((yt, yi), zi) in self.ytmp.iter_mut().zip(y).zip(&self.z[k * n..]) {
                    *yt = yi + zi;
                }
                let fk = &mut self.fz[k * n..(k + 1) * n];
                eval_rhs(sys, t + c * h, &self.ytmp, fk, call).map_err(Attempt::Failed)?;
            }
            // Right-hand sides (T⁻¹ ⊗ I) F(Z) − h⁻¹(Λ ⊗ I) W of the two transformed systems.
            for i in 0..n {
                let a = [self.fz[i], self.fz[n + i], self.fz[2 * n + i]];
                let ti = |k: usize| TI[k][0] * a[0] + TI[k][1] * a[1] + TI[k][2] * a[2];
                let (w1, w2, w3) = (self.w[i], self.w[n + i], self.w[2 * n + i]);
                self.fz[i] = ti(0) - fac1 * w1;
                self.cz[i] = Complex::new(
                    ti(1) - alphn * w2 + betan * w3,
                    ti(2) - alphn * w3 - betan * w2,
                );
            }
            self.lu.solve_real(&self.jac, &mut self.fz[..n]);
            self.lu.solve_cplx(&self.jac, &mut self.cz);
            let mut sum = 0.0;
            for i in 0..n {
                self.fz[n + i] = self.cz[i].re;
                self.fz[2 * n + i] = self.cz[i].im;
                let s = self.scal[i];
                sum += (self.fz[i] / s).powi(2)
                    + (self.fz[n + i] / s).powi(2)
                    + (self.fz[2 * n + i] / s).powi(2);
            }
            newt += 1;
            call.newton_iters += 1;
            let dyno = (sum / (3 * n) as f64).sqrt();
            if !dyno.is_finite() {
                return Err(Attempt::Failed(StepFailure::Newton));
            }
            // Convergence rate θ and the prediction of the remaining iterations.
            if newt > 1 && newt < NIT {
                let thq = dyno / dyno_old;
                theta = if newt == 2 {
                    thq
                } else {
                    (thq * thq_old).sqrt()
                };
                thq_old = thq;
                if theta < 0.99 {
                    self.faccon = theta / (1.0 - theta);
                    let dyth =
                        self.faccon * dyno * theta.powi((NIT - 1 - newt) as i32) / self.fnewt;
                    if dyth >= 1.0 {
                        let qnewt = dyth.clamp(1e-4, 20.0);
                        let hhfac = 0.8 * qnewt.powf(-1.0 / (4 + NIT - 1 - newt) as f64);
                        return Err(Attempt::Shrink(hhfac));
                    }
                } else {
                    return Err(Attempt::Failed(StepFailure::Newton));
                }
            }
            dyno_old = dyno.max(UROUND);
            // W ← W + ΔW, Z = (T ⊗ I) W.
            for i in 0..n {
                let w1 = self.w[i] + self.fz[i];
                let w2 = self.w[n + i] + self.fz[n + i];
                let w3 = self.w[2 * n + i] + self.fz[2 * n + i];
                self.w[i] = w1;
                self.w[n + i] = w2;
                self.w[2 * n + i] = w3;
                self.z[i] = T[0][0] * w1 + T[0][1] * w2 + T[0][2] * w3;
                self.z[n + i] = T[1][0] * w1 + T[1][1] * w2 + T[1][2] * w3;
                self.z[2 * n + i] = T[2][0] * w1 + w2;
            }
            if self.faccon * dyno <= self.fnewt {
                return Ok((newt, theta));
            }
        }
    }

    /// Scaled norm of the embedded error estimate
    /// err = (I − hγ₀J)⁻¹ [γ₀ h f(t, y) + e₁Z₁ + e₂Z₂ + e₃Z₃], computed as
    /// ((γ/h) I − J)⁻¹ [f(t, y) + (DD·Z)/h]; after a first or rejected step with err ≥ 1 the
    /// estimate is filtered once more, ((γ/h) I − J)⁻¹ [f(t, y + err) + (DD·Z)/h].
    /// None if it is not finite.
    fn estimate_error(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        h: f64,
        call: &mut StepStats,
    ) -> Option<f64> {
        let n = self.n;
        let hee = [DD[0] / h, DD[1] / h, DD[2] / h];
        for i in 0..n {
            let r = hee[0] * self.z[i] + hee[1] * self.z[n + i] + hee[2] * self.z[2 * n + i];
            self.err_rhs[i] = r;
            self.err_vec[i] = r + self.f0[i];
        }
        self.lu.solve_real(&self.jac, &mut self.err_vec);
        let mut err = scaled_rms(&self.err_vec, &self.scal);
        if err >= 1.0 && (self.first || self.reject) {
            for ((yt, yi), e) in self.ytmp.iter_mut().zip(y).zip(&self.err_vec) {
                *yt = yi + e;
            }
            // If f cannot be evaluated there, the first estimate (≥ 1, a rejection) stands.
            if eval_rhs(sys, t, &self.ytmp, &mut self.fnew, call).is_ok() {
                for ((e, f), r) in self.err_vec.iter_mut().zip(&self.fnew).zip(&self.err_rhs) {
                    *e = f + r;
                }
                self.lu.solve_real(&self.jac, &mut self.err_vec);
                err = scaled_rms(&self.err_vec, &self.scal);
            }
        }
        err.is_finite().then_some(err.max(ERR_FLOOR))
    }

    /// Snapshot of everything that influences future results.
    pub fn memory(&self) -> RadauMemory {
        let mut m = RadauMemory::default();
        self.memory_into(&mut m);
        m
    }

    /// [`Radau5::memory`] into `m`, reusing its allocations (the backup before each
    /// communication step, so that a failed step can be undone).
    pub fn memory_into(&self, m: &mut RadauMemory) {
        m.dim = self.n;
        m.h = self.h;
        m.h_old = self.h_old;
        m.first = self.first;
        m.reject = self.reject;
        m.faccon = self.faccon;
        m.h_acc = self.h_acc;
        m.err_acc = self.err_acc;
        m.cont.clone_from(&self.cont);
        match (self.jac_valid, &mut m.jacobian) {
            (true, Some(j)) => j.clone_from(&self.jac),
            (true, None) => m.jacobian = Some(self.jac.clone()),
            (false, _) => m.jacobian = None,
        }
        m.jacobian_t = self.jac_t;
        m.lu_h = if self.jac_valid { self.lu_h } else { 0.0 };
        m.stats = self.stats;
    }

    /// Restores a snapshot taken by [`Radau5::memory`] (from this or another integrator of
    /// the same dimension and options); continuing then reproduces the original run
    /// bit for bit. The LU factors are recomputed from the stored Jacobian.
    pub fn restore(&mut self, m: &RadauMemory) -> Result<()> {
        let n = self.n;
        if m.dim != n {
            return Err(Error::parameter(
                "RadauMemory.dim",
                m.dim,
                format!("must equal the integrator's dimension {n}"),
            ));
        }
        if m.cont.len() != 3 * n {
            return Err(Error::parameter(
                "RadauMemory.cont",
                format!("length {}", m.cont.len()),
                format!("must have length 3n = {}", 3 * n),
            ));
        }
        if let Some(j) = &m.jacobian
            && j.len() != n * n
        {
            return Err(Error::parameter(
                "RadauMemory.jacobian",
                format!("length {}", j.len()),
                format!("must have length n² = {}", n * n),
            ));
        }
        let scalars = [
            ("h", m.h),
            ("h_old", m.h_old),
            ("faccon", m.faccon),
            ("h_acc", m.h_acc),
            ("err_acc", m.err_acc),
            ("lu_h", m.lu_h),
        ];
        for (field, v) in scalars {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::parameter(
                    format!("RadauMemory.{field}"),
                    v,
                    "must be finite and >= 0",
                ));
            }
        }
        require_field("RadauMemory.jacobian_t", &[m.jacobian_t], 1)?;
        require_field("RadauMemory.cont", &m.cont, 3 * n)?;
        if let Some(j) = &m.jacobian {
            require_field("RadauMemory.jacobian", j, n * n)?;
        }
        if !m.first && m.h_old <= 0.0 {
            return Err(Error::parameter(
                "RadauMemory.h_old",
                m.h_old,
                "must be > 0 after the first step",
            ));
        }
        self.h = m.h;
        self.h_old = m.h_old;
        self.first = m.first;
        self.reject = m.reject;
        self.faccon = m.faccon;
        self.h_acc = m.h_acc;
        self.err_acc = m.err_acc;
        self.cont.copy_from_slice(&m.cont);
        self.jac_t = m.jacobian_t;
        self.stats = m.stats;
        self.jac_fresh = false;
        self.lu_h = 0.0;
        self.lu_built = false;
        self.jac_valid = false;
        if let Some(j) = &m.jacobian {
            self.jac.copy_from_slice(j);
            self.jac_valid = true;
            // The factors are rebuilt for lu_h at their first use, in the form of the
            // system then integrated (a singular one makes that attempt fail and retry).
            self.lu_h = m.lu_h;
        }
        Ok(())
    }
}

/// RADAU5's part of the step loop (`RADCOR`): the simplified Newton iteration, the error
/// test, the step-size control with Gustafsson's predictive controller, and the reuse of
/// J and the LU factors.
impl Stepper for Radau5 {
    fn dim(&self) -> usize {
        self.n
    }

    fn options(&self) -> &RadauOptions {
        &self.opts
    }

    fn stats_mut(&mut self) -> &mut StepStats {
        &mut self.stats
    }

    fn forget(&mut self) {
        self.reset();
    }

    fn begin(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        call: &mut StepStats,
    ) -> std::result::Result<(), StepFailure> {
        eval_rhs(sys, t, y, &mut self.f0, call)?;
        if self.h <= 0.0 {
            self.h = self.opts.initial_step.unwrap_or(DEFAULT_INITIAL_STEP);
        }
        Ok(())
    }

    fn step_size(&self) -> f64 {
        self.h
    }

    /// Equal steps to t_end ([`equal_step`]).
    fn split(&self, remaining: f64, h_try: f64) -> (f64, bool) {
        equal_step(remaining, h_try, self.opts.max_step)
    }

    fn attempt_step(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &mut [f64],
        h: f64,
        h_try: f64,
        last: bool,
        call: &mut StepStats,
    ) -> Result<Attempted> {
        match self.attempt(sys, t, y, h, call)? {
            Attempt::Converged { err, newt, theta } => {
                // Step-size proposal (RADAU5): fac·err^(-1/4), with the iteration count.
                let fac = SAFE.min(SAFE * (1 + 2 * NIT) as f64 / (newt + 2 * NIT) as f64);
                let mut quot_raw = err.powf(0.25) / fac;
                if err >= 1.0 {
                    self.h = if self.first {
                        0.1 * h
                    } else {
                        h / quot_raw.clamp(FACR, FACL)
                    };
                    // Newton converged: J is as good as after an accepted step.
                    self.after_unsuccessful(theta <= self.opts.jac_recompute_theta);
                    return Ok(Attempted::Rejected);
                }
                if let Err(f) = self.end_point_rhs(sys, t, y, h, last, call) {
                    return Ok(Attempted::Failed(f));
                }
                // Gustafsson's predictive controller.
                if self.h_acc > 0.0 {
                    let facgus = (self.h_acc / h) * (err * err / self.err_acc).powf(0.25) / SAFE;
                    quot_raw = nan_max(quot_raw, facgus);
                }
                self.h_acc = h;
                self.err_acc = err.max(1e-2);
                self.accept(y, h, theta, last);
                self.h = self.next_step(h, h_try, err, quot_raw);
                Ok(Attempted::Accepted)
            }
            Attempt::Shrink(factor) => {
                self.h = h * factor;
                self.after_unsuccessful(false);
                Ok(Attempted::Rejected)
            }
            Attempt::Failed(f) => Ok(Attempted::Failed(f)),
        }
    }

    fn after_failure(&mut self, h: f64) {
        self.h = 0.5 * h;
        self.after_unsuccessful(false);
    }
}

/// The step toward t_end, `remaining` ahead, for a proposal `h_try` (≤ `max_step`): the
/// interval divided into k equal steps of at most 1.0001 h_try and `max_step`, and whether
/// this is the last (k = 1). Equal steps keep one step size, and so one LU factorization,
/// through a communication interval and from one interval to the next, where a step
/// shortened to hit t_end would need factors of its own.
fn equal_step(remaining: f64, h_try: f64, max_step: f64) -> (f64, bool) {
    let mut k = (remaining / (1.0001 * h_try)).ceil().max(1.0);
    if !k.is_finite() {
        return (h_try, false);
    }
    let mut h = remaining / k;
    if h > max_step {
        k += 1.0;
        h = remaining / k;
    }
    (if k == 1.0 { remaining } else { h }, k == 1.0)
}

/// √(Σ (v_i/s_i)² / n).
fn scaled_rms(v: &[f64], scal: &[f64]) -> f64 {
    let sum: f64 = v.iter().zip(scal).map(|(v, s)| (v / s).powi(2)).sum();
    (sum / v.len() as f64).sqrt()
}

/// The integration history of a [`Radau5`]: everything that influences its future results.
/// Restoring it ([`Radau5::restore`]) into an integrator of the same dimension and options
/// continues bit-identically.
///
/// Its FMU-state form is [`StateBytes`] (every `f64` bit for bit); the serde derives
/// serve `simulation::Snapshot`'s.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RadauMemory {
    /// Dimension n.
    pub dim: usize,
    /// Step size of the next attempt (0: not yet chosen).
    pub h: f64,
    /// Last accepted step size.
    pub h_old: f64,
    /// No step accepted yet (first step).
    pub first: bool,
    /// The last attempt was rejected.
    pub reject: bool,
    /// Newton convergence factor η carried between steps.
    pub faccon: f64,
    /// Gustafsson controller memory: last accepted h (0: none) and its error.
    pub h_acc: f64,
    /// See `h_acc`.
    pub err_acc: f64,
    /// Collocation polynomial of the last step (3n), for the Newton starting values.
    pub cont: Vec<f64>,
    /// The Jacobian (column-major n×n) if it is reused for the next step.
    pub jacobian: Option<Vec<f64>>,
    /// Time at which the Jacobian was evaluated.
    pub jacobian_t: f64,
    /// Step size of the LU factors to reuse with `jacobian` (0: none).
    pub lu_h: f64,
    /// Cumulative counters.
    pub stats: StepStats,
}

/// FMU-state bytes of the integrator's memory; `Radau5::restore` checks the values.
impl StateBytes for RadauMemory {
    fn write(&self, w: &mut ByteWriter) {
        w.len(self.dim);
        w.f64(self.h);
        w.f64(self.h_old);
        w.bool(self.first);
        w.bool(self.reject);
        for x in [self.faccon, self.h_acc, self.err_acc] {
            w.f64(x);
        }
        w.f64s(&self.cont);
        w.bool(self.jacobian.is_some());
        if let Some(j) = &self.jacobian {
            w.f64s(j);
        }
        w.f64(self.jacobian_t);
        w.f64(self.lu_h);
        self.stats.write(w);
    }

    fn read(r: &mut ByteReader) -> ReadResult<Self> {
        Ok(RadauMemory {
            dim: r.u32("integrator dimension")? as usize,
            h: r.f64("h")?,
            h_old: r.f64("h_old")?,
            first: r.bool("first")?,
            reject: r.bool("reject")?,
            faccon: r.f64("faccon")?,
            h_acc: r.f64("h_acc")?,
            err_acc: r.f64("err_acc")?,
            cont: r.f64s("collocation polynomial")?,
            jacobian: if r.bool("has Jacobian")? {
                Some(r.f64s("Jacobian")?)
            } else {
                None
            },
            jacobian_t: r.f64("Jacobian time")?,
            lu_h: r.f64("LU step size")?,
            stats: StepStats::read(r)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::AbsTol;
    use crate::integrator::test_problems::{
        LinearOscillator, Polynomial, Robertson, ScalarOde, SecondOrder, StiffLinear, VanDerPol,
    };
    use std::f64::consts::PI;

    fn radau(n: usize, rtol: f64, atol: impl Into<AbsTol>) -> Radau5 {
        Radau5::new(n, RadauOptions::with_tolerances(rtol, atol)).unwrap()
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    fn bits(y: &[f64]) -> Vec<u64> {
        y.iter().map(|v| v.to_bits()).collect()
    }

    /// Integrates the 1 kHz oscillator over 10 periods; returns the max error and the stats.
    fn oscillator_error(zeta: f64, rtol: f64) -> (f64, StepStats) {
        let mut sys = LinearOscillator {
            omega: 2.0 * PI * 1000.0,
            zeta,
        };
        let mut r = radau(2, rtol, rtol);
        let (mut t, mut y) = (0.0, [1.0, 0.0]);
        let stats = r.integrate(&mut sys, &mut t, &mut y, 0.01).unwrap();
        assert_eq!(t, 0.01);
        (max_diff(&y, &sys.exact(0.01, [1.0, 0.0])), stats)
    }

    #[test]
    fn coefficients_diagonalize_the_inverse_butcher_matrix() {
        let s6 = 6.0_f64.sqrt();
        assert!((C1 - (4.0 - s6) / 10.0).abs() < 1e-16);
        assert!((C2 - (4.0 + s6) / 10.0).abs() < 1e-16);
        assert!((DD[0] + (13.0 + 7.0 * s6) / 3.0).abs() < 1e-14);
        assert!((DD[1] - (-13.0 + 7.0 * s6) / 3.0).abs() < 1e-14);
        // Radau IIA matrix (Hairer–Wanner IV.5, Table 5.6).
        let a = [
            [
                (88.0 - 7.0 * s6) / 360.0,
                (296.0 - 169.0 * s6) / 1800.0,
                (-2.0 + 3.0 * s6) / 225.0,
            ],
            [
                (296.0 + 169.0 * s6) / 1800.0,
                (88.0 + 7.0 * s6) / 360.0,
                (-2.0 - 3.0 * s6) / 225.0,
            ],
            [(16.0 - s6) / 36.0, (16.0 + s6) / 36.0, 1.0 / 9.0],
        ];
        let c = [C1, C2, 1.0];
        // Collocation conditions Σ_j a_ij c_j^(k−1) = c_i^k / k, k = 1, 2, 3.
        for (i, row) in a.iter().enumerate() {
            for k in 1..=3 {
                let lhs: f64 = (0..3).map(|j| row[j] * c[j].powi(k - 1)).sum();
                assert!((lhs - c[i].powi(k) / k as f64).abs() < 1e-15);
            }
        }
        let mul = |x: &[[f64; 3]; 3], y: &[[f64; 3]; 3]| {
            let mut p = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    p[i][j] = (0..3).map(|k| x[i][k] * y[k][j]).sum();
                }
            }
            p
        };
        let ti_t = mul(&TI, &T);
        // T⁻¹ A T = diag(1/γ, [[α, −β], [β, α]]⁻¹), i.e. Λ⁻¹ with Λ = T⁻¹A⁻¹T.
        let ti_a_t = mul(&mul(&TI, &a), &T);
        let cno = ALPHA * ALPHA + BETA * BETA;
        let expect = [
            [1.0 / GAMMA, 0.0, 0.0],
            [0.0, ALPHA / cno, BETA / cno],
            [0.0, -BETA / cno, ALPHA / cno],
        ];
        for i in 0..3 {
            for j in 0..3 {
                let id = if i == j { 1.0 } else { 0.0 };
                assert!((ti_t[i][j] - id).abs() < 1e-14, "T⁻¹T[{i}][{j}]");
                assert!(
                    (ti_a_t[i][j] - expect[i][j]).abs() < 1e-14,
                    "T⁻¹AT[{i}][{j}]"
                );
            }
        }
    }

    #[test]
    fn oscillator_error_is_a_small_multiple_of_the_tolerance() {
        // 10 periods of a 1 kHz mode. RADAU5 scales the tolerance (rtol' = 0.1 rtol^(2/3)),
        // so the global error grows like rtol^(5/6): relative to rtol it is larger at 1e-10.
        // Measured: ζ = 0: 5.3e-6, 2.4e-9; ζ = 0.05: 1.3e-6, 5.8e-10.
        for (zeta, rtol, factor) in [
            (0.0, 1e-6, 10.0),
            (0.0, 1e-10, 40.0),
            (0.05, 1e-6, 5.0),
            (0.05, 1e-10, 10.0),
        ] {
            let (err, stats) = oscillator_error(zeta, rtol);
            assert!(
                err < factor * rtol,
                "zeta {zeta}, rtol {rtol:e}: error {err:e}"
            );
            // Linear problem: one Jacobian for the whole run, no rejected step.
            assert_eq!(stats.jac_evals, 1);
            assert_eq!(stats.rejected, 0);
        }
    }

    #[test]
    fn equal_steps_keep_one_factorization_through_many_calls() {
        // 100 calls of 1e-4 s on a 1 kHz oscillator, each a few accepted steps: equal steps
        // in every interval keep one step size, so after the start-up the LU factors are
        // reused from call to call (a step shortened to each interval's end would need its
        // own: two or more factorizations per call). The result stays accurate.
        let mut sys = LinearOscillator {
            omega: 2.0 * PI * 1000.0,
            zeta: 0.0,
        };
        let mut r = Radau5::new(
            2,
            RadauOptions {
                jac_recompute_theta: 0.1,
                ..RadauOptions::with_tolerances(1e-6, 1e-6)
            },
        )
        .unwrap();
        let (mut t, mut y) = (0.0, [1.0, 0.0]);
        for k in 1..=100 {
            r.integrate(&mut sys, &mut t, &mut y, 1e-4 * k as f64)
                .unwrap();
        }
        let s = r.stats();
        assert!(s.accepted > 200, "{s:?}");
        assert!(s.lu_decomps < 10, "{s:?}");
        let err = max_diff(&y, &sys.exact(t, [1.0, 0.0]));
        assert!(err < 1e-4, "error {err:e}");
    }

    #[test]
    fn oscillator_error_decreases_with_order_five() {
        // Global error ∝ h^5 ∝ N^-5 (N steps): the observed order from the errors and step
        // counts at rtol 1e-6 and 1e-10 (measured 5.0 for ζ = 0 and 5.1 for ζ = 0.05). In
        // terms of the tolerance the error ratio is (1e4)^(5/6) ≈ 2150 (measured 2220).
        for zeta in [0.0, 0.05] {
            let (e1, s1) = oscillator_error(zeta, 1e-6);
            let (e2, s2) = oscillator_error(zeta, 1e-10);
            let order = (e1 / e2).ln() / (s2.accepted as f64 / s1.accepted as f64).ln();
            assert!((4.5..5.6).contains(&order), "zeta {zeta}: order {order}");
            let ratio = e1 / e2;
            assert!(
                (1000.0..5000.0).contains(&ratio),
                "zeta {zeta}: ratio {ratio}"
            );
        }
    }

    /// Van der Pol, y(0) = (2, 0), to t_end; returns y and the stats.
    fn van_der_pol(mu: f64, rtol: f64, analytic: bool, t_end: f64) -> ([f64; 2], StepStats) {
        let mut sys = VanDerPol {
            mu,
            analytic_jacobian: analytic,
        };
        let mut r = radau(2, rtol, rtol);
        let (mut t, mut y) = (0.0, [2.0, 0.0]);
        let stats = r.integrate(&mut sys, &mut t, &mut y, t_end).unwrap();
        (y, stats)
    }

    /// Reference solution of y1' = y2, y2' = 1e6((1 − y1²) y2 − y1), y(0) = (2, 0), at t = 2:
    /// the IVP Test Set (Mazzia & Magherini, Univ. Bari), problem VDPOLM ("van der Pol
    /// modified", computed with RADAU in quadruple-like precision, uround 1e-19,
    /// tol 1.1e-18): the same trajectory in the time scale t·1e3 with y2 scaled by 1e-3,
    /// y(2000) = (1.706167732170469, −0.8928097010248125e-3). Confirmed by
    /// `van_der_pol_reference_confirmed_by_tight_run`.
    const VDP_REF: [f64; 2] = [1.706167732170469, -0.8928097010248125];

    #[test]
    fn second_order_form_meets_the_same_reference() {
        // The reduced Newton systems (n/2) solve the same equations as the full ones: the
        // same error against VDP_REF, and nearly the same trajectory, with either Jacobian.
        for analytic in [true, false] {
            for (rtol, bound) in [(1e-6, 2e-6), (1e-10, 5e-10)] {
                let sys = VanDerPol {
                    mu: 1e6,
                    analytic_jacobian: analytic,
                };
                let run = |sys: &mut dyn FnMut(&mut Radau5, &mut f64, &mut [f64; 2])| {
                    let mut r = radau(2, rtol, rtol);
                    let (mut t, mut y) = (0.0, [2.0, 0.0]);
                    sys(&mut r, &mut t, &mut y);
                    (y, r.stats())
                };
                let (y_full, s_full) = run(&mut |r, t, y| {
                    r.integrate(&mut sys.clone(), t, y, 2.0).unwrap();
                });
                let (y_red, s_red) = run(&mut |r, t, y| {
                    r.integrate(&mut SecondOrder(sys.clone()), t, y, 2.0)
                        .unwrap();
                });
                let err = max_diff(&y_red, &VDP_REF);
                assert!(
                    err < bound,
                    "analytic {analytic}, rtol {rtol:e}: error {err:e}"
                );
                assert!(max_diff(&y_red, &y_full) < bound, "{y_red:?} vs {y_full:?}");
                let ratio = s_red.steps as f64 / s_full.steps as f64;
                assert!((0.9..1.1).contains(&ratio), "{s_red:?} vs {s_full:?}");
            }
        }
    }

    #[test]
    fn van_der_pol_mu_1e6_against_reference_with_few_steps() {
        // Measured: rtol 1e-6: error 2.8e-7 in 501 steps; rtol 1e-10: 5.3e-11 in 2272 steps.
        let (y, stats) = van_der_pol(1e6, 1e-6, true, 2.0);
        let err = max_diff(&y, &VDP_REF);
        assert!(err < 2e-6, "error {err:e}");
        assert!(stats.steps < 1000, "{stats:?}");
        let (y, stats) = van_der_pol(1e6, 1e-10, true, 2.0);
        let err = max_diff(&y, &VDP_REF);
        assert!(err < 5e-10, "error {err:e}");
        assert!(stats.steps < 4000, "{stats:?}");
    }

    #[test]
    fn van_der_pol_reference_confirmed_by_tight_run() {
        let (y, _) = van_der_pol(1e6, 1e-14, true, 2.0);
        let err = max_diff(&y, &VDP_REF);
        assert!(err < 1e-12, "y = {y:?}, difference {err:e}");
    }

    #[test]
    fn van_der_pol_stiffness_sweep() {
        // μ = 1e3 … 1e6 over almost two relaxation periods (t_end = 3 lies in a slow phase):
        // the rtol = 1e-6 result against an rtol = 1e-11 run, and the number of steps
        // that must not grow with the stiffness.
        for mu in [1e3, 1e4, 1e5, 1e6] {
            let (y, stats) = van_der_pol(mu, 1e-6, true, 3.0);
            let (y_ref, _) = van_der_pol(mu, 1e-11, true, 3.0);
            let err = max_diff(&y, &y_ref);
            assert!(err < 1e-5, "mu {mu:e}: error {err:e}");
            assert!(stats.steps < 1200, "mu {mu:e}: {stats:?}");
            assert!(y[0].abs() < 2.1, "mu {mu:e}: left the limit cycle: {y:?}");
        }
    }

    #[test]
    fn analytic_and_finite_difference_jacobians_agree() {
        for mu in [1e3, 1e6] {
            let (ya, sa) = van_der_pol(mu, 1e-8, true, 2.0);
            let (yf, sf) = van_der_pol(mu, 1e-8, false, 2.0);
            let diff = max_diff(&ya, &yf);
            assert!(diff < 1e-7, "mu {mu:e}: {ya:?} vs {yf:?}");
            // Same algorithm, so nearly the same step sequence; FD costs n extra f per J.
            assert!(
                sa.steps.abs_diff(sf.steps) * 20 < sa.steps,
                "{sa:?} vs {sf:?}"
            );
            assert!(sf.rhs_evals > sa.rhs_evals);
        }
    }

    /// Reference y(40) of Robertson's problem (Hairer & Wanner, Sec. IV.10 / IV.1), confirmed
    /// by `robertson_reference_confirmed_by_tight_run`.
    const ROBER_40: [f64; 3] = [0.7158270687193342, 9.185534764557338e-6, 0.2841637457462413];
    /// y(1e11), IVP Test Set (Mazzia & Magherini), problem ROBER.
    const ROBER_1E11: [f64; 3] = [
        0.2083340149701255e-7,
        0.8333360770334713e-13,
        0.9999999791665050,
    ];

    fn robertson(rtol: f64, atol: AbsTol, t_end: f64) -> ([f64; 3], StepStats) {
        let mut r = radau(3, rtol, atol);
        let (mut t, mut y) = (0.0, [1.0, 0.0, 0.0]);
        let stats = r.integrate(&mut Robertson, &mut t, &mut y, t_end).unwrap();
        (y, stats)
    }

    #[test]
    fn robertson_to_40() {
        let (y, stats) = robertson(1e-8, AbsTol::Scalar(1e-12), 40.0);
        assert_robertson(&y, &ROBER_40, 1e-7);
        assert!(stats.steps < 200, "{stats:?}");
    }

    #[test]
    fn robertson_to_1e11() {
        let atol = AbsTol::PerComponent(vec![1e-12, 1e-20, 1e-12]);
        let (y, stats) = robertson(1e-8, atol, 1e11);
        assert_robertson(&y, &ROBER_1E11, 1e-7);
        assert!(stats.steps < 1000, "{stats:?}");
    }

    #[test]
    fn robertson_reference_confirmed_by_tight_run() {
        let (y, _) = robertson(1e-13, AbsTol::Scalar(1e-18), 40.0);
        assert_robertson(&y, &ROBER_40, 1e-11);
    }

    /// Every component of `y` within `rel` of `reference` (relative), and mass conserved.
    fn assert_robertson(y: &[f64; 3], reference: &[f64; 3], rel: f64) {
        for i in 0..3 {
            let e = (y[i] - reference[i]).abs() / reference[i];
            assert!(e < rel, "y{} = {:e}, rel. error {e:e}", i + 1, y[i]);
        }
        assert!((y.iter().sum::<f64>() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn stiff_linear_system_is_damped_and_takes_large_steps() {
        // Eigenvalues −1 and −1e6: after the fast transient (1e-6 s) the step size is set
        // by the smooth g(t) alone, h·|λ_fast| ≫ 1, and L-stability (R(∞) = 0) damps the
        // fast mode instead of letting it oscillate.
        let mut sys = StiffLinear {
            lambda_slow: -1.0,
            lambda_fast: -1e6,
        };
        let y0 = [2.0, -1.0];
        let mut r = radau(2, 1e-6, 1e-6);
        let (mut t, mut y) = (0.0, y0);
        let mut total = StepStats::default();
        for k in 1..=100 {
            let t_out = 0.1 * k as f64;
            total.add(&r.integrate(&mut sys, &mut t, &mut y, t_out).unwrap());
            let err = max_diff(&y, &sys.exact(t, y0));
            assert!(err < 1e-5, "t = {t}: error {err:e}");
            assert!(StiffLinear::fast_component(t, &y).abs() < 1e-8, "t = {t}");
        }
        assert!(total.steps < 400, "{total:?}");
        assert!(r.suggested_step().unwrap() > 0.05);
        // One forced step h = 1 (10⁶ times the fast time constant): the fast mode, 2 at
        // t = 0, is multiplied by the stability function R(−1e6) ≈ 3e-6 > 0 (the
        // trapezoidal rule would give R ≈ −1: an undamped oscillation).
        let mut opts = RadauOptions::with_tolerances(1e-1, 1e-1);
        opts.initial_step = Some(1.0);
        let mut r = Radau5::new(2, opts).unwrap();
        let mut sys = StiffLinear {
            lambda_slow: 0.0,
            lambda_fast: -1e6,
        };
        let (mut t, mut y) = (0.0, y0);
        let stats = r.integrate(&mut sys, &mut t, &mut y, 1.0).unwrap();
        assert_eq!(stats.accepted, 1, "{stats:?}");
        let fast = StiffLinear::fast_component(1.0, &y);
        let z: f64 = -1e6;
        let r_z =
            (1.0 + 0.4 * z + z * z / 20.0) / (1.0 - 0.6 * z + 0.15 * z * z - z * z * z / 60.0);
        assert!(
            (fast - 2.0 * r_z).abs() < 1e-8,
            "fast component {fast:e}, 2R = {:e}",
            2.0 * r_z
        );
    }

    #[test]
    fn polynomials_of_degree_four_are_integrated_exactly() {
        let mut sys = Polynomial {
            coeffs: vec![1.0, 2.0, -3.0, 4.0, -5.0],
        };
        let mut r = radau(1, 1e-6, 1e-6);
        let (mut t, mut y) = (0.0, [0.0]);
        let first = r.integrate(&mut sys, &mut t, &mut y, 1.0).unwrap();
        assert!((y[0] - sys.integral(1.0)).abs() < 1e-14, "{}", y[0]);
        // The steps grow by up to 8× from h = 1e-6 (measured: 19 steps); the next call
        // continues with the suggested step instead of restarting from a small one.
        assert!(first.steps <= 30, "{first:?}");
        let h_suggested = r.suggested_step().unwrap();
        assert!(h_suggested > 0.01, "{h_suggested:e}");
        let second = r.integrate(&mut sys, &mut t, &mut y, 2.0).unwrap();
        assert!((y[0] - sys.integral(2.0)).abs() < 1e-13, "{}", y[0]);
        assert!(second.steps <= 30, "{second:?}");
        // A single step of h = 1 is exact too (degree 4 ≤ 2s − 2), degree 5 is not.
        // (Tolerances so loose that the error test accepts the step.)
        for (coeffs, exact) in [
            (vec![0.0, 0.0, 0.0, 0.0, 5.0], true),
            (vec![0.0, 0.0, 0.0, 0.0, 0.0, 6.0], false),
        ] {
            let mut sys = Polynomial { coeffs };
            let mut opts = RadauOptions::with_tolerances(1.0, 1e6);
            opts.initial_step = Some(1.0);
            let mut r = Radau5::new(1, opts).unwrap();
            let (mut t, mut y) = (0.0, [0.0]);
            let stats = r.integrate(&mut sys, &mut t, &mut y, 1.0).unwrap();
            assert_eq!(stats.steps, 1);
            let err = (y[0] - sys.integral(1.0)).abs();
            assert_eq!(
                err < 1e-14,
                exact,
                "degree {}: error {err:e}",
                sys.coeffs.len() - 1
            );
        }
    }

    #[test]
    fn step_counters_are_consistent() {
        let mut sys = VanDerPol {
            mu: 1e3,
            analytic_jacobian: false,
        };
        let mut r = radau(2, 1e-6, 1e-6);
        let (mut t, mut y) = (0.0, [2.0, 0.0]);
        let mut sum = StepStats::default();
        for k in 1..=20 {
            let s = r
                .integrate(&mut sys, &mut t, &mut y, 0.1 * k as f64)
                .unwrap();
            assert_eq!(s.steps, s.accepted + s.rejected);
            assert!(s.accepted >= 1 && s.lu_decomps <= s.steps);
            // 3 f per Newton iteration, at most 2 more per attempt, 2 per FD Jacobian,
            // 1 at the start of the call.
            let bound = 3 * s.newton_iters + 2 * s.steps + 2 * s.jac_evals + 1;
            assert!(
                s.rhs_evals >= 3 * s.newton_iters && s.rhs_evals <= bound,
                "{s:?}"
            );
            sum.add(&s);
        }
        assert_eq!(r.stats(), sum);
        // A call with t_end == t does nothing.
        let t_now = t;
        let s = r.integrate(&mut sys, &mut t, &mut y, t_now).unwrap();
        assert_eq!(s, StepStats::default());
        // reset keeps the counters but forgets the step size.
        r.reset();
        assert_eq!(r.stats(), sum);
        assert_eq!(r.suggested_step(), None);
    }

    #[test]
    fn many_short_calls_match_one_long_call() {
        // A lightly damped 1 kHz mode over 0.1 s (100 periods), as 10 000 co-simulation
        // steps of 1e-5 s and as one call. Measured: 10 002 steps and 4 LU decompositions
        // for the short calls (2179 steps for the long one); errors against the exact
        // solution 1.2e-5 (long; 100 periods) and 3.7e-9 (short).
        let mut sys = LinearOscillator {
            omega: 2.0 * PI * 1000.0,
            zeta: 0.005,
        };
        let y0 = [1.0, 0.0];
        let exact = sys.exact(0.1, y0);
        let mut long = radau(2, 1e-6, 1e-6);
        let (mut t, mut y_long) = (0.0, y0);
        long.integrate(&mut sys, &mut t, &mut y_long, 0.1).unwrap();
        let mut short = radau(2, 1e-6, 1e-6);
        let (mut t, mut y) = (0.0, y0);
        let calls = 10_000;
        for k in 1..=calls {
            let t_end = k as f64 * 1e-5;
            short.integrate(&mut sys, &mut t, &mut y, t_end).unwrap();
            assert_eq!(t, t_end);
        }
        let err_long = max_diff(&y_long, &exact);
        let err_short = max_diff(&y, &exact);
        assert!(
            err_long < 1e-4 && err_short < 1e-4,
            "{err_long:e} {err_short:e}"
        );
        assert!(max_diff(&y, &y_long) < 1e-4);
        let s = short.stats();
        assert!(s.steps <= calls + calls / 20, "{s:?}");
        assert!(s.lu_decomps < 20, "{s:?}");
    }

    /// y' = −y that cannot be evaluated for t ≥ `t_bad` (Err) or gives NaN there.
    fn failing(
        t_bad: f64,
        nan: bool,
    ) -> ScalarOde<impl FnMut(f64, f64) -> std::result::Result<f64, String>> {
        ScalarOde(move |t: f64, y: f64| match (t >= t_bad, nan) {
            (false, _) => Ok(-y),
            (true, true) => Ok(f64::NAN),
            (true, false) => Err(format!("kinematic singularity at t = {t}")),
        })
    }

    fn integrator_message(e: Error) -> String {
        match e {
            Error::Integrator(m) => m,
            other => panic!("expected Error::Integrator, got {other:?}"),
        }
    }

    #[test]
    fn rhs_error_everywhere_is_reported_with_its_message() {
        let mut r = radau(1, 1e-6, 1e-6);
        let (mut t, mut y) = (0.0, [1.0]);
        let mut sys = failing(-1.0, false);
        let m = integrator_message(r.integrate(&mut sys, &mut t, &mut y, 1.0).unwrap_err());
        assert!(m.contains("kinematic singularity"), "{m}");
        assert_eq!((t, y), (0.0, [1.0]));
    }

    #[test]
    fn persistent_rhs_failure_leaves_the_last_accepted_state() {
        for nan in [false, true] {
            let mut r = radau(1, 1e-8, 1e-8);
            let (mut t, mut y) = (0.0, [1.0]);
            let mut sys = failing(0.5, nan);
            let m = integrator_message(r.integrate(&mut sys, &mut t, &mut y, 1.0).unwrap_err());
            let expected = if nan {
                "non-finite"
            } else {
                "kinematic singularity"
            };
            assert!(m.contains(expected), "{m}");
            assert!(m.contains("t = "), "{m}");
            // Stopped just before the singularity, on the exact solution e^(−t).
            assert!(t < 0.5 && t > 0.49, "t = {t}");
            assert!((y[0] - (-t).exp()).abs() < 1e-7, "y = {}", y[0]);
            // The collapsed step size is forgotten: the next call starts afresh.
            assert_eq!(r.suggested_step(), None);
        }
        // NaN everywhere: the start point cannot be evaluated.
        let mut r = radau(1, 1e-6, 1e-6);
        let (mut t, mut y) = (0.0, [1.0]);
        let mut sys = failing(-1.0, true);
        let m = integrator_message(r.integrate(&mut sys, &mut t, &mut y, 1.0).unwrap_err());
        assert!(m.contains("non-finite"), "{m}");
    }

    #[test]
    fn too_small_max_steps_is_an_error_at_the_last_accepted_state() {
        let mut opts = RadauOptions::with_tolerances(1e-8, 1e-8);
        opts.max_steps = 20;
        let mut r = Radau5::new(2, opts).unwrap();
        let mut sys = VanDerPol {
            mu: 1e3,
            analytic_jacobian: true,
        };
        let (mut t, mut y) = (0.0, [2.0, 0.0]);
        let m = integrator_message(r.integrate(&mut sys, &mut t, &mut y, 2.0).unwrap_err());
        assert!(m.contains("too many steps"), "{m}");
        assert!(t > 0.0 && t < 2.0);
        // The state is a correct accepted state: continuing from it reaches the reference.
        let mut r2 = radau(2, 1e-8, 1e-8);
        r2.integrate(&mut sys, &mut t, &mut y, 2.0).unwrap();
        let (y_ref, _) = van_der_pol(1e3, 1e-8, true, 2.0);
        assert!(max_diff(&y, &y_ref) < 1e-6);
    }

    #[test]
    fn invalid_options_and_arguments_are_refused() {
        let name = |r: Result<Radau5>| match r {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("expected InvalidParameter, got {other:?}"),
        };
        let base = RadauOptions::default();
        for (opts, expected) in [
            (
                RadauOptions {
                    rtol: 0.0,
                    ..base.clone()
                },
                "solver.rtol",
            ),
            (
                RadauOptions {
                    rtol: f64::NAN,
                    ..base.clone()
                },
                "solver.rtol",
            ),
            (
                RadauOptions {
                    rtol: -1e-6,
                    ..base.clone()
                },
                "solver.rtol",
            ),
            (
                RadauOptions {
                    atol: AbsTol::Scalar(0.0),
                    ..base.clone()
                },
                "solver.atol",
            ),
            (
                RadauOptions {
                    atol: AbsTol::Scalar(f64::INFINITY),
                    ..base.clone()
                },
                "solver.atol",
            ),
            (
                RadauOptions {
                    atol: AbsTol::PerComponent(vec![1e-6]),
                    ..base.clone()
                },
                "solver.atol",
            ),
            (
                RadauOptions {
                    atol: AbsTol::PerComponent(vec![1e-6, -1.0]),
                    ..base.clone()
                },
                "solver.atol",
            ),
            (
                RadauOptions {
                    max_step: 0.0,
                    ..base.clone()
                },
                "solver.max_step",
            ),
            (
                RadauOptions {
                    max_step: f64::NAN,
                    ..base.clone()
                },
                "solver.max_step",
            ),
            (
                RadauOptions {
                    initial_step: Some(-1.0),
                    ..base.clone()
                },
                "solver.initial_step",
            ),
            (
                RadauOptions {
                    max_steps: 0,
                    ..base.clone()
                },
                "solver.max_steps_per_call",
            ),
            (
                RadauOptions {
                    max_wall_time: 0.0,
                    ..base.clone()
                },
                "solver.max_wall_time",
            ),
            (
                RadauOptions {
                    max_step: 1e-300,
                    ..base.clone()
                },
                "solver.max_step",
            ),
            (
                RadauOptions {
                    jac_recompute_theta: 1.0,
                    ..base.clone()
                },
                "solver.jac_recompute_theta",
            ),
        ] {
            assert_eq!(name(Radau5::new(2, opts)), expected);
        }
        assert_eq!(name(Radau5::new(0, base.clone())), "n");
        // Arguments of integrate.
        let mut r = Radau5::new(2, base).unwrap();
        let mut sys = VanDerPol {
            mu: 1.0,
            analytic_jacobian: true,
        };
        let mut y = [2.0, 0.0];
        let mut t = 0.0;
        assert!(matches!(
            r.integrate(&mut sys, &mut t, &mut y, -1.0),
            Err(Error::InvalidParameter { .. })
        ));
        assert!(matches!(
            r.integrate(&mut sys, &mut t, &mut y, f64::NAN),
            Err(Error::InvalidParameter { .. })
        ));
        assert!(matches!(
            r.integrate(&mut sys, &mut t, &mut y[..1], 1.0),
            Err(Error::InvalidParameter { .. })
        ));
        let mut y_nan = [f64::NAN, 0.0];
        assert!(matches!(
            r.integrate(&mut sys, &mut t, &mut y_nan, 1.0),
            Err(Error::Integrator(_))
        ));
        let mut polynomial = Polynomial { coeffs: vec![1.0] };
        assert!(matches!(
            r.integrate(&mut polynomial, &mut t, &mut y, 1.0),
            Err(Error::InvalidParameter { .. })
        ));
        assert_eq!((t, y), (0.0, [2.0, 0.0]));
    }

    #[test]
    fn jacobian_failure_is_reported() {
        /// An analytic Jacobian that fails (false) or is NaN (true).
        struct BadJacobian(bool);
        impl OdeSystem for BadJacobian {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(
                &mut self,
                _t: f64,
                y: &[f64],
                dy: &mut [f64],
            ) -> std::result::Result<(), String> {
                dy[0] = -y[0];
                Ok(())
            }
            fn jacobian(
                &mut self,
                _t: f64,
                _y: &[f64],
                _f: &[f64],
                jac: &mut [f64],
            ) -> Option<std::result::Result<(), String>> {
                if self.0 {
                    jac[0] = f64::NAN;
                    Some(Ok(()))
                } else {
                    Some(Err("no Jacobian here".into()))
                }
            }
        }
        let mut r = radau(1, 1e-6, 1e-6);
        let (mut t, mut y) = (0.0, [1.0]);
        let m = integrator_message(
            r.integrate(&mut BadJacobian(false), &mut t, &mut y, 1.0)
                .unwrap_err(),
        );
        assert!(m.contains("no Jacobian here"), "{m}");
        let m = integrator_message(
            r.integrate(&mut BadJacobian(true), &mut t, &mut y, 1.0)
                .unwrap_err(),
        );
        assert!(m.contains("non-finite Jacobian"), "{m}");
        assert_eq!((t, y), (0.0, [1.0]));
    }

    #[test]
    fn newton_divergence_is_reported() {
        // y' = −y plus ±1e3 alternating from call to call: no iteration can converge.
        let mut calls = 0u64;
        let mut inconsistent = ScalarOde(move |_, y: f64| {
            calls += 1;
            Ok(-y + if calls.is_multiple_of(2) { 1e3 } else { -1e3 })
        });
        let mut r = radau(1, 1e-6, 1e-6);
        let (mut t, mut y) = (1.0, [1.0]);
        let m = integrator_message(
            r.integrate(&mut inconsistent, &mut t, &mut y, 2.0)
                .unwrap_err(),
        );
        assert!(m.contains("Newton iteration diverges repeatedly"), "{m}");
        assert!(t < 2.0 && y[0].is_finite());
    }

    #[test]
    fn a_tiny_last_interval_does_not_lose_the_step_size() {
        let mut sys = VanDerPol {
            mu: 1e3,
            analytic_jacobian: true,
        };
        let mut r = radau(2, 1e-6, 1e-6);
        let (mut t, mut y) = (0.0, [2.0, 0.0]);
        r.integrate(&mut sys, &mut t, &mut y, 0.5).unwrap();
        let h = r.suggested_step().unwrap();
        let stats = r.integrate(&mut sys, &mut t, &mut y, 0.5 + 1e-13).unwrap();
        assert_eq!((stats.steps, t), (1, 0.5 + 1e-13));
        assert_eq!(r.suggested_step().unwrap(), h);
    }

    /// Integrates Van der Pol μ = 1e3 (finite-difference Jacobian; declared of second
    /// order or not) in calls of 0.01 to `t_end`, recording y after each call.
    fn run_calls(
        r: &mut Radau5,
        t: &mut f64,
        y: &mut [f64; 2],
        t_end: f64,
        second_order: bool,
    ) -> Vec<Vec<u64>> {
        let sys = VanDerPol {
            mu: 1e3,
            analytic_jacobian: false,
        };
        let mut out = Vec::new();
        while *t < t_end {
            let t_next = (*t + 0.01).min(t_end);
            if second_order {
                r.integrate(&mut SecondOrder(sys.clone()), t, y, t_next)
            } else {
                r.integrate(&mut sys.clone(), t, y, t_next)
            }
            .unwrap();
            out.push(bits(y.as_slice()));
        }
        out
    }

    #[test]
    fn snapshot_and_restore_are_bit_exact() {
        for second_order in [false, true] {
            let run = |r: &mut Radau5, t: &mut f64, y: &mut [f64; 2], t_end: f64| {
                run_calls(r, t, y, t_end, second_order)
            };
            // J kept as the simulator keeps it, so that the memory holds factors to rebuild.
            let opts = RadauOptions {
                jac_recompute_theta: 0.1,
                ..RadauOptions::with_tolerances(1e-7, 1e-7)
            };
            let mut r = Radau5::new(2, opts.clone()).unwrap();
            let (mut t, mut y) = (0.0, [2.0, 0.0]);
            run(&mut r, &mut t, &mut y, 0.37);
            // Snapshot at the first call end from 0.37 on that keeps J and its factors.
            while r.memory().lu_h == 0.0 {
                assert!(t < 1.0, "no call end with LU factors");
                let t_next = t + 0.01;
                run(&mut r, &mut t, &mut y, t_next);
            }
            let (t1, y1) = (t, y);
            let snapshot = r.clone();
            let memory = r.memory();
            assert!(memory.jacobian.is_some());
            let mut w = ByteWriter::new();
            memory.write(&mut w);
            let bytes = w.into_bytes();

            let reference = run(&mut r, &mut t, &mut y, 1.5);
            let memory_end = r.memory();
            let stats_end = r.stats();
            assert!(reference.len() > 100);

            // 1. Restore by assigning the clone.
            let mut r1 = snapshot.clone();
            let (mut t, mut y) = (t1, y1);
            assert_eq!(run(&mut r1, &mut t, &mut y, 1.5), reference);
            assert_eq!(r1.memory(), memory_end);
            // 2. Restore the memory into the integrator that has moved on (its factors
            // are rebuilt for the stored step size, uncounted).
            r.restore(&memory).unwrap();
            let (mut t, mut y) = (t1, y1);
            assert_eq!(run(&mut r, &mut t, &mut y, 1.5), reference);
            assert_eq!(r.stats(), stats_end);
            // 3. Restore into a fresh integrator with the same options.
            let mut fresh = Radau5::new(2, opts.clone()).unwrap();
            fresh.restore(&memory).unwrap();
            let (mut t, mut y) = (t1, y1);
            assert_eq!(run(&mut fresh, &mut t, &mut y, 1.5), reference);
            assert_eq!(fresh.memory(), memory_end);
            // 4. Through the FMU-state bytes.
            let mut reader = ByteReader::new(&bytes);
            let decoded = RadauMemory::read(&mut reader).unwrap();
            assert_eq!(reader.remaining(), 0);
            assert_eq!(decoded, memory);
            let mut fresh = Radau5::new(2, opts).unwrap();
            fresh.restore(&decoded).unwrap();
            let (mut t, mut y) = (t1, y1);
            assert_eq!(run(&mut fresh, &mut t, &mut y, 1.5), reference);
            assert_eq!(fresh.stats(), stats_end);
        }
    }

    #[test]
    fn restore_checks_the_memory() {
        let r = radau(2, 1e-6, 1e-6);
        let mut other = radau(3, 1e-6, 1e-6);
        assert!(matches!(
            other.restore(&r.memory()),
            Err(Error::InvalidParameter { .. })
        ));
        let mut m = r.memory();
        m.cont.pop();
        let mut same = radau(2, 1e-6, 1e-6);
        assert!(same.restore(&m).is_err());
        let mut m = r.memory();
        m.jacobian = Some(vec![0.0; 3]);
        assert!(same.restore(&m).is_err());
        let mut m = r.memory();
        m.h = f64::NAN;
        assert!(same.restore(&m).is_err());
    }

    mod allocations {
        //! Counts heap allocations of the current thread, to check that stepping
        //! allocates nothing.
        use std::alloc::{GlobalAlloc, Layout, System};
        use std::cell::Cell;

        struct Counting;

        thread_local! {
            static COUNT: Cell<u64> = const { Cell::new(0) };
        }

        fn bump() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }

        // SAFETY: forwards to the system allocator; counting touches only a thread-local
        // Cell without destructor.
        unsafe impl GlobalAlloc for Counting {
            unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
                bump();
                unsafe { System.alloc(layout) }
            }
            unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
                bump();
                unsafe { System.alloc_zeroed(layout) }
            }
            unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
                bump();
                unsafe { System.realloc(ptr, layout, new_size) }
            }
            unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
                unsafe { System.dealloc(ptr, layout) }
            }
        }

        #[global_allocator]
        static GLOBAL: Counting = Counting;

        /// Allocations made by this thread so far.
        pub fn count() -> u64 {
            COUNT.with(|c| c.get())
        }
    }

    #[test]
    fn stepping_does_not_allocate() {
        for analytic in [true, false] {
            let mut sys = VanDerPol {
                mu: 1e3,
                analytic_jacobian: analytic,
            };
            let mut r = radau(2, 1e-6, 1e-6);
            let (mut t, mut y) = (0.0, [2.0, 0.0]);
            r.integrate(&mut sys, &mut t, &mut y, 0.01).unwrap();
            let before = allocations::count();
            let mut steps = 0;
            for k in 2..=200 {
                steps += r
                    .integrate(&mut sys, &mut t, &mut y, 0.01 * k as f64)
                    .unwrap()
                    .steps;
            }
            assert_eq!(allocations::count(), before, "allocations in {steps} steps");
            assert!(steps > 100);
        }
        // The explicit cross-check integrator as well.
        let mut sys = VanDerPol {
            mu: 10.0,
            analytic_jacobian: false,
        };
        let mut d = crate::integrator::Dop853::new(2, RadauOptions::default()).unwrap();
        let (mut t, mut y) = (0.0, [2.0, 0.0]);
        d.integrate(&mut sys, &mut t, &mut y, 0.01).unwrap();
        let before = allocations::count();
        for k in 2..=200 {
            d.integrate(&mut sys, &mut t, &mut y, 0.01 * k as f64)
                .unwrap();
        }
        assert_eq!(allocations::count(), before);
    }
}
