//! `solver.method = auto`: the linearized propagator while it is accurate and cheap,
//! radau while it is not (issue 10). The choice compares costs in right-hand-side
//! evaluations, counted, never timed, so that a run is reproducible to the bit:
//!
//! - a linearisation costs C_lin = 2 n + m + 3 evaluations (central differences over the
//!   n states, forward ones over the m inputs, the point itself and the energy model);
//! - the linearized method re-linearises every τ seconds of simulated time (τ the
//!   running mean of the intervals between its refreshes), so it costs C_lin / τ per
//!   second;
//! - radau costs R evaluations per simulated second (running mean of what it used,
//!   Jacobians included).
//!
//! Linearized → radau when a refresh is due and C_lin / τ > R (before radau has run,
//! when τ is shorter than [`super::linearized::MIN_STEPS_PER_LINEARIZATION`] steps), or
//! when the validity indicator warns (the affine model is off by more than a percent).
//! Radau → linearized when the configuration has stayed within `refresh_distance` of one
//! point for T_settle = [`HYSTERESIS`] · C_lin / R: the linearisation would then pay for
//! itself [`HYSTERESIS`] times over. Between the two thresholds the active method stays.

use serde::{Deserialize, Serialize};
use state_bytes::{ByteReader, ByteWriter, ReadResult, StateBytes};

/// Factor between the two switching thresholds.
pub const HYSTERESIS: f64 = 4.0;

/// Weight of the newest sample in the running means.
const NEW_WEIGHT: f64 = 0.5;

/// The method `auto` runs at present.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActiveMethod {
    /// Radau IIA.
    Radau,
    /// The linearized propagator.
    Linearized,
}

/// Why the active method was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SwitchReason {
    /// The start: linearized about the initial state.
    Start,
    /// Re-linearisations came so often that radau was cheaper.
    Refresh,
    /// The validity indicator found the affine model off by more than a percent.
    Residual,
    /// The configuration settled: the linearized method is cheap again.
    Settled,
}

impl SwitchReason {
    /// Code in the FMU state.
    pub fn code(self) -> u8 {
        match self {
            SwitchReason::Start => 0,
            SwitchReason::Refresh => 1,
            SwitchReason::Residual => 2,
            SwitchReason::Settled => 3,
        }
    }

    /// The reason of a code.
    pub fn from_code(c: u8) -> Option<Self> {
        [
            SwitchReason::Start,
            SwitchReason::Refresh,
            SwitchReason::Residual,
            SwitchReason::Settled,
        ]
        .into_iter()
        .find(|r| r.code() == c)
    }
}

/// The controller of `auto`: active method, reason, and the running measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AutoState {
    /// Active method.
    pub active: ActiveMethod,
    /// Why it is active.
    pub reason: SwitchReason,
    /// Switches so far.
    pub switches: u64,
    /// Running mean of the simulated time between linearisations (s; ∞: none yet).
    pub refresh_interval: f64,
    /// Time of the last linearisation (s).
    pub last_linearization: f64,
    /// Running mean of radau's right-hand sides per simulated second (NaN: not measured).
    pub radau_rate: f64,
    /// Radau active: start (s) of the window in which the configuration stayed within
    /// `refresh_distance` of `settle_q`.
    pub settle_t: f64,
    /// The configuration at `settle_t`.
    pub settle_q: Vec<f64>,
}

/// FMU-state bytes of the controller (∞ and NaN are valid in its running means).
impl StateBytes for AutoState {
    fn write(&self, w: &mut ByteWriter) {
        w.bool(self.active == ActiveMethod::Linearized);
        w.u8(self.reason.code());
        w.u64(self.switches);
        for x in [
            self.refresh_interval,
            self.last_linearization,
            self.radau_rate,
            self.settle_t,
        ] {
            w.f64(x);
        }
        w.f64s(&self.settle_q);
    }

    fn read(r: &mut ByteReader) -> ReadResult<Self> {
        let active = if r.bool("auto: active method")? {
            ActiveMethod::Linearized
        } else {
            ActiveMethod::Radau
        };
        let code = r.u8("auto: reason")?;
        let reason = SwitchReason::from_code(code)
            .ok_or_else(|| format!("corrupt FMU state: auto switch reason {code}"))?;
        Ok(AutoState {
            active,
            reason,
            switches: r.u64("auto: switches")?,
            refresh_interval: r.f64("auto: refresh interval")?,
            last_linearization: r.f64("auto: last linearisation")?,
            radau_rate: r.f64("auto: radau rate")?,
            settle_t: r.f64("auto: settle time")?,
            settle_q: r.f64s("auto: settle configuration")?,
        })
    }
}

impl AutoState {
    /// Linearized about the initial state at t0.
    pub fn new(t0: f64) -> Self {
        AutoState {
            active: ActiveMethod::Linearized,
            reason: SwitchReason::Start,
            switches: 0,
            refresh_interval: f64::INFINITY,
            last_linearization: t0,
            radau_rate: f64::NAN,
            settle_t: t0,
            settle_q: Vec::new(),
        }
    }

    fn mean(old: f64, new: f64) -> f64 {
        if old.is_finite() {
            (1.0 - NEW_WEIGHT) * old + NEW_WEIGHT * new
        } else {
            new
        }
    }

    /// A linearisation happened at t.
    pub fn linearized_at(&mut self, t: f64) {
        self.refresh_interval = Self::mean(self.refresh_interval, t - self.last_linearization);
        self.last_linearization = t;
    }

    /// A refresh is due at t (communication step h, linearisation cost `c_lin`
    /// right-hand sides): whether radau is cheaper than re-linearising.
    pub fn radau_is_cheaper(&self, t: f64, h: f64, c_lin: f64) -> bool {
        let tau = Self::mean(self.refresh_interval, t - self.last_linearization);
        if self.radau_rate.is_finite() {
            c_lin / tau > self.radau_rate
        } else {
            tau < super::linearized::MIN_STEPS_PER_LINEARIZATION as f64 * h
        }
    }

    /// Switches to `active` for `reason` at t (configuration q).
    pub fn switch(&mut self, active: ActiveMethod, reason: SwitchReason, t: f64, q: &[f64]) {
        self.active = active;
        self.reason = reason;
        self.switches += 1;
        self.settle_t = t;
        self.settle_q.clear();
        if active == ActiveMethod::Radau {
            self.settle_q.extend_from_slice(q);
        } else {
            self.last_linearization = t;
            self.refresh_interval = f64::INFINITY;
        }
    }

    /// Radau took `dt` seconds with `rhs` right-hand sides and reached the configuration
    /// q at t. Returns whether the linearized method is cheap again.
    pub fn radau_segment(
        &mut self,
        dt: f64,
        rhs: f64,
        t: f64,
        q: &[f64],
        refresh_distance: f64,
        c_lin: f64,
    ) -> bool {
        if dt > 0.0 {
            self.radau_rate = Self::mean(self.radau_rate, rhs / dt);
        }
        let moved = self.settle_q.len() != q.len()
            || q.iter()
                .zip(&self.settle_q)
                .any(|(a, b)| (a - b).abs() > refresh_distance);
        if moved {
            self.settle_t = t;
            self.settle_q = q.to_vec();
            return false;
        }
        let needed = HYSTERESIS * c_lin / self.radau_rate;
        t - self.settle_t >= needed
    }
}

/// Right-hand sides of one linearisation of a plant with n states and m inputs.
pub fn linearization_cost(n: usize, m: usize) -> f64 {
    (2 * n + m + 3) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switching_thresholds_have_hysteresis() {
        // Radau measured at 1e6 rhs/s; a linearisation costs 100 rhs.
        let mut a = AutoState::new(0.0);
        a.radau_rate = 1e6;
        let c = 100.0;
        // Refreshes every 50 µs: 2e6 rhs/s, radau is cheaper.
        a.linearized_at(50e-6);
        assert!(a.radau_is_cheaper(100e-6, 1e-5, c));
        // Every 200 µs: 5e5 rhs/s, keep linearized.
        let mut b = AutoState::new(0.0);
        b.radau_rate = 1e6;
        b.linearized_at(200e-6);
        assert!(!b.radau_is_cheaper(400e-6, 1e-5, c));
        // Back to linearized only after 4 · 100 / 1e6 = 400 µs without moving.
        a.switch(ActiveMethod::Radau, SwitchReason::Refresh, 0.0, &[0.0]);
        assert!(!a.radau_segment(1e-4, 100.0, 1e-4, &[0.0], 1e-5, c));
        assert!(!a.radau_segment(1e-4, 100.0, 2e-4, &[2e-5], 1e-5, c));
        assert!(!a.radau_segment(1e-4, 100.0, 5e-4, &[2e-5], 1e-5, c));
        assert!(a.radau_segment(1e-4, 100.0, 6.5e-4, &[2.5e-5], 1e-5, c));
        for r in [
            SwitchReason::Start,
            SwitchReason::Refresh,
            SwitchReason::Residual,
            SwitchReason::Settled,
        ] {
            assert_eq!(SwitchReason::from_code(r.code()), Some(r));
        }
    }
}
