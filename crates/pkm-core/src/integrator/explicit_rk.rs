//! Explicit Runge–Kutta method of order 8 with embedded error estimators of orders 5 and 3:
//! Dormand–Prince 8(5,3), the DOP853 code of Hairer, Nørsett & Wanner, *Solving Ordinary
//! Differential Equations I*, Sec. II.10 (coefficients of Dormand & Prince 1980, as in
//! DOP853). Independent of [`super::Radau5`], for cross-checking it at tight tolerance.
//!
//! Each step takes 12 stages; the error is the combination of the 5th- and 3rd-order
//! estimates, err = h·e₅²/√(e₅² + 0.01 e₃²) (scaled rms norms), and the step size follows
//! h_new = h · 0.9 · err^(−1/8), limited to [h/3, 6h] and `max_step`.

// The method coefficients are quoted with the digits of their published sources.
#![allow(clippy::excessive_precision)]

use super::step_loop::{self, Attempted, Stepper};
use super::{OdeSystem, RadauOptions, StepFailure, StepStats, eval_rhs, nan_max, nan_min};
use crate::error::{Error, Result};

/// Number of stages.
const S: usize = 12;

/// Nodes c_i.
const C: [f64; S] = [
    0.0,
    0.526_001_519_587_677_318_785_587_544_488e-1,
    0.789_002_279_381_515_978_178_381_316_732e-1,
    0.118_350_341_907_227_396_726_757_197_510,
    0.281_649_658_092_772_603_273_242_802_490,
    0.333_333_333_333_333_333_333_333_333_333,
    0.25,
    0.307_692_307_692_307_692_307_692_307_692,
    0.651_282_051_282_051_282_051_282_051_282,
    0.6,
    0.857_142_857_142_857_142_857_142_857_142,
    1.0,
];

/// Runge–Kutta matrix, row i holds a_ij for j < i (zeros are skipped).
const A: [[f64; S]; S] = {
    let mut a = [[0.0; S]; S];
    a[1][0] = 5.260_015_195_876_773_187_855_875_444_88e-2;
    a[2][0] = 1.972_505_698_453_789_945_445_953_291_83e-2;
    a[2][1] = 5.917_517_095_361_369_836_337_859_875_49e-2;
    a[3][0] = 2.958_758_547_680_684_918_168_929_937_75e-2;
    a[3][2] = 8.876_275_643_042_054_754_506_789_813_24e-2;
    a[4][0] = 2.413_651_341_592_666_855_023_697_986_65e-1;
    a[4][2] = -8.845_494_793_282_860_853_448_649_627_17e-1;
    a[4][3] = 9.248_340_032_617_920_031_157_379_665_43e-1;
    a[5][0] = 3.703_703_703_703_703_703_703_703_703_7e-2;
    a[5][3] = 1.708_286_087_294_738_712_796_044_821_73e-1;
    a[5][4] = 1.254_676_875_668_224_250_166_918_141_23e-1;
    a[6][0] = 3.710_937_5e-2;
    a[6][3] = 1.702_522_110_195_440_393_149_780_602_72e-1;
    a[6][4] = 6.021_653_898_045_596_068_502_193_972_83e-2;
    a[6][5] = -1.757_812_5e-2;
    a[7][0] = 3.709_200_011_850_479_271_087_793_198_36e-2;
    a[7][3] = 1.703_839_257_122_399_938_102_140_547_05e-1;
    a[7][4] = 1.072_620_304_463_732_846_518_091_991_68e-1;
    a[7][5] = -1.531_943_774_862_440_175_279_361_582_36e-2;
    a[7][6] = 8.273_789_163_814_022_887_584_737_660_02e-3;
    a[8][0] = 6.241_109_587_160_757_171_144_295_778_12e-1;
    a[8][3] = -3.360_892_629_446_941_294_068_571_098_25;
    a[8][4] = -8.682_193_468_417_260_068_181_898_914_53e-1;
    a[8][5] = 2.759_209_969_944_670_830_494_156_007_97e1;
    a[8][6] = 2.015_406_755_047_789_340_861_867_889_79e1;
    a[8][7] = -4.348_988_418_106_995_884_773_662_551_44e1;
    a[9][0] = 4.776_625_364_382_643_658_904_339_085_27e-1;
    a[9][3] = -2.488_114_619_971_667_641_926_425_864_68;
    a[9][4] = -5.902_908_268_368_429_963_714_464_757_43e-1;
    a[9][5] = 2.123_005_144_818_119_423_472_889_498_97e1;
    a[9][6] = 1.527_923_363_288_242_358_325_969_229_38e1;
    a[9][7] = -3.328_821_096_898_486_291_944_532_655_87e1;
    a[9][8] = -2.033_120_170_850_862_613_582_229_285_93e-2;
    a[10][0] = -9.371_424_300_859_873_257_170_402_165_8e-1;
    a[10][3] = 5.186_372_428_844_063_708_300_238_532_09;
    a[10][4] = 1.091_437_348_996_729_578_185_002_546_54;
    a[10][5] = -8.149_787_010_746_926_125_139_972_673_57;
    a[10][6] = -1.852_006_565_999_695_986_415_661_807_01e1;
    a[10][7] = 2.273_948_709_935_050_428_189_700_567_34e1;
    a[10][8] = 2.493_605_552_679_652_389_870_893_967_62;
    a[10][9] = -3.046_764_471_898_219_500_382_366_902_2;
    a[11][0] = 2.273_310_147_516_538_207_923_597_684_49;
    a[11][3] = -1.053_449_546_673_725_019_840_666_898_79e1;
    a[11][4] = -2.000_872_058_224_862_499_096_757_184_44;
    a[11][5] = -1.795_893_186_311_879_891_727_659_505_34e1;
    a[11][6] = 2.794_888_452_941_996_005_084_998_088_37e1;
    a[11][7] = -2.858_998_277_135_023_694_740_655_086_74;
    a[11][8] = -8.872_856_933_530_629_544_335_492_892_58;
    a[11][9] = 1.236_056_717_579_430_306_472_662_015_28e1;
    a[11][10] = 6.433_927_460_157_635_303_559_704_840_46e-1;
    a
};

/// Weights b_i of the 8th-order solution.
const B: [f64; S] = [
    5.429_373_411_656_876_223_805_357_663_63e-2,
    0.0,
    0.0,
    0.0,
    0.0,
    4.450_312_892_752_408_881_441_139_505_66,
    1.891_517_899_314_500_383_042_815_990_44,
    -5.801_203_960_010_584_781_467_211_422_7,
    3.111_643_669_578_198_944_089_160_623_7e-1,
    -1.521_609_496_625_160_785_561_788_068_05e-1,
    2.013_654_008_040_303_483_747_765_375_01e-1,
    4.471_061_572_777_259_051_768_855_690_43e-2,
];

/// Weights of the 3rd-order estimate: e₃ = Σ b_i k_i − (bhh₁ k₁ + bhh₂ k₉ + bhh₃ k₁₂).
const BHH: [f64; 3] = [
    0.244_094_488_188_976_377_952_755_905_512,
    0.733_846_688_281_611_857_341_361_741_547,
    0.220_588_235_294_117_647_058_823_529_412e-1,
];

/// Weights of the 5th-order estimate e₅ = Σ er_i k_i.
const ER: [f64; S] = [
    0.131_200_449_941_948_807_325_010_299_6e-1,
    0.0,
    0.0,
    0.0,
    0.0,
    -0.122_515_644_637_620_444_072_056_975_3e1,
    -0.495_758_949_657_250_191_521_407_995_2,
    0.166_437_718_245_498_653_696_153_041_5e1,
    -0.350_328_848_749_973_681_688_648_729_0,
    0.334_179_118_713_017_479_029_731_884_1,
    0.819_232_064_851_157_124_657_074_261_3e-1,
    -0.223_553_078_638_862_952_588_442_784_5e-1,
];

/// Safety factor and step-ratio limits of DOP853 (h_new/h ∈ [1/3, 6]).
const SAFE: f64 = 0.9;
const FAC_MIN: f64 = 0.333;
const FAC_MAX: f64 = 6.0;

/// The DOP853 integrator for a system of fixed dimension n (all workspace preallocated).
#[derive(Debug, Clone)]
pub struct Dop853 {
    n: usize,
    opts: RadauOptions,
    atol: Vec<f64>,
    /// Step size for the next attempt (0: not yet chosen).
    h: f64,
    /// The last attempt was rejected.
    reject: bool,
    stats: StepStats,
    /// Stage derivatives k_1..k_12 (S·n).
    k: Vec<f64>,
    /// Stage argument, and scratch.
    y1: Vec<f64>,
    /// Candidate solution.
    y_new: Vec<f64>,
    /// f at the candidate solution (the next k1).
    k_next: Vec<f64>,
}

impl Dop853 {
    /// An integrator for dimension `n` (≥ 1); uses `rtol`, `atol`, `max_step`,
    /// `initial_step` and `max_steps` of `options`.
    pub fn new(n: usize, options: RadauOptions) -> Result<Self> {
        if n == 0 {
            return Err(Error::parameter("n", n, "must be >= 1"));
        }
        options.validate(n)?;
        Ok(Dop853 {
            n,
            atol: options.atol_vector(n),
            opts: options,
            h: 0.0,
            reject: false,
            stats: StepStats::default(),
            k: vec![0.0; S * n],
            y1: vec![0.0; n],
            y_new: vec![0.0; n],
            k_next: vec![0.0; n],
        })
    }

    /// Cumulative counters.
    pub fn stats(&self) -> StepStats {
        self.stats
    }

    /// Forgets the step-size history.
    pub fn reset(&mut self) {
        self.h = 0.0;
        self.reject = false;
    }

    /// Advances from `*t` to exactly `t_end` (≥ `*t`); on error `*t` and `y` hold the last
    /// accepted state; after a step-size underflow or repeated failures the step-size
    /// history is also [reset](Self::reset).
    pub fn integrate(
        &mut self,
        sys: &mut impl OdeSystem,
        t: &mut f64,
        y: &mut [f64],
        t_end: f64,
    ) -> Result<StepStats> {
        step_loop::integrate(self, sys, t, y, t_end)
    }

    /// One attempted step: the stages, the error estimate, and (if the step will be
    /// accepted and is not the last of the call) f at the new point, the next k1, into
    /// `k_next`. Returns the scaled error.
    fn try_step(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        h: f64,
        last: bool,
        call: &mut StepStats,
    ) -> std::result::Result<f64, StepFailure> {
        self.stages(sys, t, y, h, call)?;
        let err = self
            .error_norm(y, h)
            .ok_or(StepFailure::NonFinite { t: t + h })?;
        if err <= 1.0 && !last {
            eval_rhs(sys, t + h, &self.y_new, &mut self.k_next, call)?;
        }
        Ok(err)
    }

    /// The 12 stages from (t, y) with k1 = f(t, y) already in place; the 8th-order
    /// solution goes to `y_new`.
    fn stages(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        h: f64,
        call: &mut StepStats,
    ) -> std::result::Result<(), StepFailure> {
        let n = self.n;
        for s in 1..S {
            self.y1.copy_from_slice(y);
            for (j, &a) in A[s][..s].iter().enumerate() {
                if a != 0.0 {
                    let kj = &self.k[j * n..(j + 1) * n];
                    for (yi, ki) in self.y1.iter_mut().zip(kj) {
                        *yi += h * a * ki;
                    }
                }
            }
            let ks = &mut self.k[s * n..(s + 1) * n];
            eval_rhs(sys, t + C[s] * h, &self.y1, ks, call)?;
        }
        for (i, (yn, yi)) in self.y_new.iter_mut().zip(y).enumerate() {
            let bk: f64 = (0..S).map(|s| B[s] * self.k[s * n + i]).sum();
            *yn = yi + h * bk;
        }
        Ok(())
    }

    /// DOP853's scaled error of the step (accept if ≤ 1); None if not finite.
    fn error_norm(&self, y: &[f64], h: f64) -> Option<f64> {
        let n = self.n;
        let k = |s: usize, i: usize| self.k[s * n + i];
        let (mut err5, mut err3) = (0.0, 0.0);
        for (i, (yi, yn)) in y.iter().zip(&self.y_new).enumerate() {
            let sk = self.atol[i] + self.opts.rtol * yi.abs().max(yn.abs());
            let bk: f64 = (0..S).map(|s| B[s] * k(s, i)).sum();
            let e3 = bk - BHH[0] * k(0, i) - BHH[1] * k(8, i) - BHH[2] * k(11, i);
            let e5: f64 = (0..S).map(|s| ER[s] * k(s, i)).sum();
            err3 += (e3 / sk).powi(2);
            err5 += (e5 / sk).powi(2);
        }
        let mut deno = err5 + 0.01 * err3;
        if deno <= 0.0 {
            deno = 1.0;
        }
        let err = h.abs() * err5 * (1.0 / (n as f64 * deno)).sqrt();
        err.is_finite().then_some(err)
    }

    /// Hairer's starting step size (`HINIT`, order 8): h such that h⁸·max(‖f‖, ‖f'‖) ≈ 0.01,
    /// from one explicit Euler step. k1 = f(t, y) must be in place.
    fn initial_step(
        &mut self,
        sys: &mut impl OdeSystem,
        t: f64,
        y: &[f64],
        call: &mut StepStats,
    ) -> f64 {
        let n = self.n;
        let rtol = self.opts.rtol;
        let (mut dnf, mut dny) = (0.0, 0.0);
        for ((fi, yi), a) in self.k[..n].iter().zip(y).zip(&self.atol) {
            let sk = a + rtol * yi.abs();
            dnf += (fi / sk).powi(2);
            dny += (yi / sk).powi(2);
        }
        let h0 = if dnf <= 1e-10 || dny <= 1e-10 {
            1e-6
        } else {
            (dny / dnf).sqrt() * 0.01
        }
        .min(self.opts.max_step);
        let (k1, rest) = self.k.split_at_mut(n);
        for ((y1, yi), fi) in self.y1.iter_mut().zip(y).zip(k1.iter()) {
            *y1 = yi + h0 * fi;
        }
        let f1 = &mut rest[..n];
        if eval_rhs(sys, t + h0, &self.y1, f1, call).is_err() {
            return h0;
        }
        let mut der2 = 0.0;
        for (((f1i, f0i), yi), a) in f1.iter().zip(k1.iter()).zip(y).zip(&self.atol) {
            der2 += ((f1i - f0i) / (a + rtol * yi.abs())).powi(2);
        }
        let der2 = der2.sqrt() / h0;
        let der12 = der2.abs().max(dnf.sqrt());
        let h1 = if der12 <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / der12).powf(1.0 / 8.0)
        };
        (100.0 * h0).min(h1).min(self.opts.max_step)
    }
}

/// DOP853's part of the step loop: the error test and step-size control of `DP86CO`.
impl Stepper for Dop853 {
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
        eval_rhs(sys, t, y, &mut self.k[..self.n], call)?;
        if self.h <= 0.0 {
            self.h = match self.opts.initial_step {
                Some(h) => h,
                None => self.initial_step(sys, t, y, call),
            };
        }
        Ok(())
    }

    fn step_size(&self) -> f64 {
        self.h
    }

    /// The rest in one step when it is within 1.01 of the proposal (and max_step).
    fn split(&self, remaining: f64, h_try: f64) -> (f64, bool) {
        let last = remaining <= 1.01 * h_try && remaining <= self.opts.max_step;
        (if last { remaining } else { h_try }, last)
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
        let err = match self.try_step(sys, t, y, h, last, call) {
            Ok(err) => err,
            Err(f) => return Ok(Attempted::Failed(f)),
        };
        let fac11 = err.powf(0.125);
        if err > 1.0 {
            self.h = h / FAC_MIN.recip().min(fac11 / SAFE);
            self.reject = true;
            return Ok(Attempted::Rejected);
        }
        y.copy_from_slice(&self.y_new);
        if !last {
            let n = self.n;
            self.k[..n].copy_from_slice(&self.k_next);
        }
        let quot = (fac11 / SAFE).clamp(FAC_MAX.recip(), FAC_MIN.recip());
        let mut hnew = nan_min(h / quot, self.opts.max_step);
        if last && h < h_try {
            // Shortened to hit t_end: keep the earlier step size if the error allows.
            hnew = nan_max(hnew, nan_min(h * SAFE / fac11, h_try));
        }
        if self.reject {
            hnew = nan_min(hnew, h_try);
        }
        self.reject = false;
        self.h = hnew;
        Ok(Attempted::Accepted)
    }

    fn after_failure(&mut self, h: f64) {
        self.h = 0.5 * h;
        self.reject = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::Radau5;
    use crate::integrator::test_problems::{LinearOscillator, ScalarOde, VanDerPol};
    use std::f64::consts::PI;

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn coefficients_are_consistent() {
        for s in 0..S {
            let row: f64 = A[s].iter().sum();
            assert!((row - C[s]).abs() < 1e-14, "row {s}: {row} vs c = {}", C[s]);
        }
        assert!((B.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        assert!(ER.iter().sum::<f64>().abs() < 1e-14);
        assert!((BHH.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        // Order conditions Σ b_i c_i^(k−1) = 1/k up to k = 8.
        for k in 1..=8 {
            let q: f64 = (0..S).map(|i| B[i] * C[i].powi(k - 1)).sum();
            assert!((q - 1.0 / k as f64).abs() < 1e-13, "k = {k}: {q}");
        }
    }

    /// 10 periods of the 1 kHz oscillator; returns the max error and the stats.
    fn oscillator_error(zeta: f64, tol: f64) -> (f64, StepStats) {
        let mut sys = LinearOscillator {
            omega: 2.0 * PI * 1000.0,
            zeta,
        };
        let mut d = Dop853::new(2, RadauOptions::with_tolerances(tol, tol)).unwrap();
        let (mut t, mut y) = (0.0, [1.0, 0.0]);
        let stats = d.integrate(&mut sys, &mut t, &mut y, 0.01).unwrap();
        assert_eq!(t, 0.01);
        (max_diff(&y, &sys.exact(0.01, [1.0, 0.0])), stats)
    }

    #[test]
    fn oscillator_against_the_exact_solution() {
        // DOP853 controls the local error: over 10 periods the global error is ~10 tol
        // (measured, ζ = 0: 9.5e-6 and 1.05e-9 at tol 1e-6 and 1e-10; ζ = 0.05: 1.7e-6 and
        // 1.8e-10). Observed order from the step counts: 8.0.
        for zeta in [0.0, 0.05] {
            let (e1, s1) = oscillator_error(zeta, 1e-6);
            let (e2, s2) = oscillator_error(zeta, 1e-10);
            assert!(e1 < 2e-5 && e2 < 2e-9, "zeta {zeta}: {e1:e} {e2:e}");
            let order = (e1 / e2).ln() / (s2.accepted as f64 / s1.accepted as f64).ln();
            assert!((6.5..9.5).contains(&order), "zeta {zeta}: order {order}");
        }
    }

    #[test]
    fn agrees_with_radau_on_van_der_pol() {
        // μ = 10, two cycles, both methods at tolerance 1e-12: independent methods agree to
        // ~1e-11 (measured 6e-12).
        let mut sys = VanDerPol {
            mu: 10.0,
            analytic_jacobian: false,
        };
        let opts = RadauOptions::with_tolerances(1e-12, 1e-12);
        let mut d = Dop853::new(2, opts.clone()).unwrap();
        let mut r = Radau5::new(2, opts).unwrap();
        let (mut td, mut yd) = (0.0, [2.0, 0.0]);
        let (mut tr, mut yr) = (0.0, [2.0, 0.0]);
        for k in 1..=10 {
            let t_out = 0.5 * k as f64;
            d.integrate(&mut sys, &mut td, &mut yd, t_out).unwrap();
            r.integrate(&mut sys, &mut tr, &mut yr, t_out).unwrap();
            let diff = max_diff(&yd, &yr);
            assert!(diff < 1e-10, "t = {t_out}: {yd:?} vs {yr:?}");
        }
        assert_eq!(d.stats().steps, d.stats().accepted + d.stats().rejected);
    }

    #[test]
    fn failures_are_reported_at_the_last_accepted_state() {
        let mut singular = ScalarOde(|t: f64, y: f64| {
            if t >= 0.5 {
                Err("singular pose".to_string())
            } else {
                Ok(-y)
            }
        });
        let mut d = Dop853::new(1, RadauOptions::with_tolerances(1e-8, 1e-8)).unwrap();
        let (mut t, mut y) = (0.0, [1.0]);
        match d.integrate(&mut singular, &mut t, &mut y, 1.0) {
            Err(Error::Integrator(m)) => assert!(m.contains("singular pose"), "{m}"),
            other => panic!("{other:?}"),
        }
        assert!(t < 0.5 && t > 0.49, "t = {t}");
        assert!((y[0] - (-t).exp()).abs() < 1e-7);
        // Too many steps.
        let mut opts = RadauOptions::with_tolerances(1e-8, 1e-8);
        opts.max_steps = 5;
        let mut d = Dop853::new(2, opts).unwrap();
        let mut sys = VanDerPol {
            mu: 10.0,
            analytic_jacobian: false,
        };
        let (mut t, mut y) = (0.0, [2.0, 0.0]);
        match d.integrate(&mut sys, &mut t, &mut y, 5.0) {
            Err(Error::Integrator(m)) => assert!(m.contains("too many steps"), "{m}"),
            other => panic!("{other:?}"),
        }
        assert!(t > 0.0 && t < 5.0);
        assert!(matches!(
            Dop853::new(2, RadauOptions::with_tolerances(-1.0, 1e-6)),
            Err(Error::InvalidParameter { .. })
        ));
    }

    #[test]
    fn short_calls_keep_the_step_size() {
        let mut sys = LinearOscillator {
            omega: 2.0 * PI * 1000.0,
            zeta: 0.005,
        };
        let mut d = Dop853::new(2, RadauOptions::with_tolerances(1e-8, 1e-8)).unwrap();
        let (mut t, mut y) = (0.0, [1.0, 0.0]);
        for k in 1..=1000 {
            d.integrate(&mut sys, &mut t, &mut y, k as f64 * 1e-5)
                .unwrap();
        }
        assert!(max_diff(&y, &sys.exact(t, [1.0, 0.0])) < 1e-7);
        assert!(d.stats().steps <= 1050, "{:?}", d.stats());
    }
}
