//! Floquet analysis of the milling delay equation
//!
//! ```text
//!     ẋ = A x + B F,  y = C x,   F(t) = a_p H(t) [y(t) − y(t − τ)],
//! ```
//!
//! over one tooth period τ = 60/(N n) divided into m steps of h = τ/m, by
//!
//! - semi-discretisation (Insperger & Stépán 2002, 2004, first order): on each step
//!   H(t) ≈ H̄_k (its exact step average) kept in the exponent, the delayed output
//!   interpolated linearly between y_{k−m} and y_{k−m+1}:
//!   x_{k+1} = e^{A_k h} x_k − (Γ₀ − Γ₁) y_{k−m} − Γ₁ y_{k−m+1},
//!   A_k = A + a_p B H̄_k C, Γ₀ = ∫₀^h e^{A_k ξ} dξ B H̄_k, Γ₁ = ∫₀^h e^{A_k(h−s)} (s/h) ds B H̄_k
//!   (e^{A_k h} and the φ-functions of A_k h on B H̄_k per cutting step and depth);
//! - full discretisation (Ding, Zhu, Zhang & Ding 2010, first order): A(t) = a_p B H(t) C,
//!   x(t) and y(t − τ) all interpolated linearly between the nodes (H sampled at the
//!   nodes, the product kept to second order as in the paper; where a tooth enters or
//!   leaves at a node, each step takes the one-sided value from its side, so that a
//!   cut starting on a node is not ramped in over the step before it):
//!   (I − U_k C) x_{k+1} = Φ₀ x_k + V_k (C x_k − y_{k−m}) − U_k y_{k+1−m},
//!   U_k = W_a H_{k+1} + W_b H_k, V_k = W_b H_{k+1} + W_c H_k, with Φ₀ = e^{Ah},
//!   W_a = Φ₁ − 2Φ₂/h + Φ₃/h², W_b = Φ₂/h − Φ₃/h², W_c = Φ₃/h² (times B),
//!   Φ_j = ∫₀^h ξ^j e^{Aξ} dξ: one exponential per speed, none per depth.
//!
//! Only the r ≤ 2 delayed outputs (x, y displacement; H does not depend on z) are
//! delayed: the state of the map is z = (x, y_{k−m}, …, y_{k−1}) of dimension
//! N = n + r m, the delay part a shift register. The monodromy Φ (N×N) is built by
//! marching the N unit initial conditions through the m steps, the columns of the
//! delayed samples entering only when they are used (a prefix of active columns), and
//! the Riccati-like implicit step of the full discretisation solved with the r×r
//! Woodbury formula. When A is block diagonal (a modal model: 2×2 blocks per mode),
//! e^{Ah} is applied block by block.
//!
//! Stability: ρ(Φ) < 1. The spectral radius is estimated by repeated squaring of the
//! balanced Φ (a certified upper bound after each squaring, [`SQUARINGS`] squarings =
//! 2^16 periods, Richardson-extrapolated), cheaper than the eigenvalues of Φ; the
//! critical multiplier μ comes from a Rayleigh–Ritz step on the dominant subspace that
//! the squaring produced (verified by its residual; all eigenvalues of Φ otherwise).
//!
//! Chatter frequency rule: the Floquet solution is y(t) = e^{σt} p(t), σ = ln μ / τ,
//! p τ-periodic, so its spectrum holds (arg μ + 2πq)/τ for all integers q. The chatter
//! frequency reported is the q of the largest harmonic of p in the critical
//! eigenvector (its delayed part samples y over one period): the frequency that
//! dominates the displacement spectrum a user measures.

use super::cut::Cut;
use super::directional::{ForceMatrix, Limit, SpecificForce};
use super::linalg::{ExpmWork, PhiWork, Squaring, balance, expm, expm_phi, log_spectral_radius};

use super::structure::ToolPointStructure;
use super::{Result, StabilityError};
use nalgebra::{Complex, DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Squarings of the spectral-radius estimate (ρ from ‖Φ^(2^16)‖).
pub const SQUARINGS: u32 = 16;

/// The discretisation of the delay equation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DiscretizationMethod {
    /// Semi-discretisation (Insperger & Stépán 2002, 2004), first order.
    #[serde(rename = "sd")]
    Semi,
    /// Full discretisation (Ding et al. 2010), first order.
    #[serde(rename = "fd")]
    Full,
}

impl DiscretizationMethod {
    /// Short name: `sd` or `fd`.
    pub fn name(&self) -> &'static str {
        match self {
            DiscretizationMethod::Semi => "sd",
            DiscretizationMethod::Full => "fd",
        }
    }

    /// From `sd` or `fd`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "sd" => Some(DiscretizationMethod::Semi),
            "fd" => Some(DiscretizationMethod::Full),
            _ => None,
        }
    }
}

/// How the cut loses stability at the critical depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChatterKind {
    /// A complex pair of multipliers leaves the unit circle (secondary Hopf /
    /// Neimark–Sacker): quasi-periodic chatter.
    Hopf,
    /// A real multiplier passes −1 (period doubling): chatter at odd multiples of half
    /// the tooth-passing frequency.
    Flip,
    /// A real multiplier passes +1 (not expected in milling).
    Fold,
    /// No instability up to the largest depth searched.
    Stable,
}

impl ChatterKind {
    /// Lower-case name.
    pub fn name(&self) -> &'static str {
        match self {
            ChatterKind::Hopf => "hopf",
            ChatterKind::Flip => "flip",
            ChatterKind::Fold => "fold",
            ChatterKind::Stable => "stable",
        }
    }
}

/// The critical Floquet multiplier at a depth and what it means.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticalMultiplier {
    /// The multiplier of largest modulus.
    pub multiplier: Complex<f64>,
    /// Chatter frequency (Hz) by the rule of the module documentation.
    pub chatter_hz: f64,
    /// Hopf, flip or fold by the multiplier (never `Stable`).
    pub kind: ChatterKind,
}

/// The delay equation of one structure and cut, discretised with m steps; set a speed
/// with [`FloquetModel::set_speed`], then ask for the monodromy at any depth.
#[derive(Debug, Clone)]
pub struct FloquetModel {
    method: DiscretizationMethod,
    steps: usize,
    n: usize,
    r: usize,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c_r: DMatrix<f64>,
    /// C_rᵀ (n×r), its columns contiguous.
    c_rt: DMatrix<f64>,
    out_rows: Vec<usize>,
    /// The diagonal blocks (offset, size ≤ 2) of A if it is block diagonal (a modal
    /// model): then e^{Ah} is too and is applied block by block.
    blocks: Option<Vec<(usize, usize)>>,
    force: SpecificForce,
    max_pole_re: f64,
    least_damped_pole_rad_s: f64,
    rpm: f64,
    tau: f64,
    h: f64,
    dphi: f64,
    phi0: DMatrix<f64>,
    wa: DMatrix<f64>,
    wb: DMatrix<f64>,
    wc: DMatrix<f64>,
    x: DMatrix<f64>,
    rbuf: DMatrix<f64>,
    phi: DMatrix<f64>,
    p: DMatrix<f64>,
    q: DMatrix<f64>,
    pb: DMatrix<f64>,
    zk: DMatrix<f64>,
    ek: DMatrix<f64>,
    g0: DMatrix<f64>,
    g1: DMatrix<f64>,
    phi_work: PhiWork,
    /// The last converged Ritz pair: depth, multiplier, eigenvector (unbalanced).
    last_ritz: Option<(f64, Complex<f64>, Vec<Complex<f64>>)>,
    stats: WorkCounts,
}

/// Work done by a [`FloquetModel`] so far (a cost measure independent of the machine).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WorkCounts {
    /// Monodromy matrices built.
    pub monodromies: usize,
    /// N×N products of the spectral-radius squaring.
    pub squarings: usize,
    /// Rayleigh–Ritz attempts.
    pub ritz: usize,
}

fn norm1(a: &DMatrix<f64>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

impl FloquetModel {
    /// The model of `structure` and `cut` with `steps` steps per tooth period.
    pub fn new(
        structure: &ToolPointStructure,
        cut: &Cut,
        method: DiscretizationMethod,
        steps: usize,
    ) -> Result<Self> {
        structure.validate()?;
        cut.validate()?;
        if steps < 1 {
            return Err(StabilityError::parameter("steps", steps, "must be >= 1"));
        }
        let n = structure.states();
        // Balance the state coordinates (a similarity: the multipliers do not change).
        let mut a = structure.a.clone();
        let d = balance(&mut a);
        let b = DMatrix::from_fn(n, 3, |i, j| structure.b[(i, j)] / d[i]);
        let c = DMatrix::from_fn(3, n, |i, j| structure.c[(i, j)] * d[j]);
        let out_rows: Vec<usize> = (0..2)
            .filter(|&i| c.row(i).iter().any(|v| *v != 0.0))
            .collect();
        let r = out_rows.len();
        let c_r = DMatrix::from_fn(r, n, |i, j| c[(out_rows[i], j)]);
        let poles = structure.poles();
        let max_pole_re = poles.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
        let least_damped_pole_rad_s = poles
            .iter()
            .filter(|p| p.im > 0.0)
            .max_by(|p, q| {
                (p.re / p.norm())
                    .partial_cmp(&(q.re / q.norm()))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .map(|p| p.im)
            .unwrap_or(0.0);
        let nn = n + r * steps;
        let blocks = diagonal_blocks(&a);
        Ok(FloquetModel {
            method,
            steps,
            n,
            r,
            a,
            b,
            c_rt: c_r.transpose(),
            c_r,
            out_rows,
            blocks,
            force: SpecificForce::new(cut),
            max_pole_re,
            least_damped_pole_rad_s,
            rpm: f64::NAN,
            tau: f64::NAN,
            h: f64::NAN,
            dphi: 2.0 * PI / (cut.teeth as f64 * steps as f64),
            phi0: DMatrix::zeros(n, n),
            wa: DMatrix::zeros(n, 3),
            wb: DMatrix::zeros(n, 3),
            wc: DMatrix::zeros(n, 3),
            x: DMatrix::zeros(n, nn),
            rbuf: DMatrix::zeros(n, nn),
            phi: DMatrix::zeros(nn, nn),
            p: DMatrix::zeros(nn, nn),
            q: DMatrix::zeros(nn, nn),
            pb: DMatrix::zeros(nn, nn),
            zk: DMatrix::zeros(n, n),
            ek: DMatrix::zeros(n, n),
            g0: DMatrix::zeros(n, r),
            g1: DMatrix::zeros(n, r),
            phi_work: PhiWork::new(n, r),
            last_ritz: None,
            stats: WorkCounts::default(),
        })
    }

    /// The discretisation.
    pub fn method(&self) -> DiscretizationMethod {
        self.method
    }

    /// Steps m per tooth period.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Dimension N = n + r m of the monodromy.
    pub fn dimension(&self) -> usize {
        self.n + self.r * self.steps
    }

    /// Number r of delayed outputs (the x, y displacement rows of C that are not zero).
    pub fn delayed_outputs(&self) -> usize {
        self.r
    }

    /// The tooth period τ (s) of the current speed.
    pub fn tooth_period_s(&self) -> f64 {
        self.tau
    }

    /// ln ρ at zero depth: max Re(pole) τ (the structure alone over one period).
    pub fn log_spectral_radius_at_zero_depth(&self) -> f64 {
        self.max_pole_re * self.tau
    }

    /// The least-damped structural pole's damped frequency (rad/s).
    pub fn least_damped_pole_rad_s(&self) -> f64 {
        self.least_damped_pole_rad_s
    }

    /// Sets the spindle speed (rpm): τ, h and the exponentials that do not depend on
    /// the depth (Φ₀ = e^{Ah}; for the full discretisation W_a, W_b, W_c).
    pub fn set_speed(&mut self, rpm: f64) -> Result<()> {
        if !(rpm.is_finite() && rpm > 0.0) {
            return Err(StabilityError::parameter(
                "rpm",
                rpm,
                "must be finite and > 0",
            ));
        }
        self.rpm = rpm;
        self.tau = 60.0 / (self.force.teeth() as f64 * rpm);
        self.h = self.tau / self.steps as f64;
        let n = self.n;
        let h = self.h;
        match self.method {
            DiscretizationMethod::Semi => {
                let mut w = ExpmWork::new(n);
                let ah = &self.a * h;
                expm(&ah, &mut self.phi0, &mut w);
            }
            DiscretizationMethod::Full => {
                // exp [[A h, α B h, 0, 0], [0, 0, β I, 0], [0, 0, 0, β I], 0]: blocks
                // α Φ₁B, αβ ∫e^{Aξ}B(1 − ξ/h), αβ² ∫e^{Aξ}B(1 − ξ/h)²/2.
                let na = n + 9;
                let mut z = DMatrix::zeros(na, na);
                let ah = &self.a * h;
                let nu = norm1(&ah).max(1e-3);
                let bh = &self.b * h;
                let alpha = nu / norm1(&bh).max(f64::MIN_POSITIVE);
                let beta = nu;
                z.view_mut((0, 0), (n, n)).copy_from(&ah);
                z.view_mut((0, n), (n, 3)).copy_from(&(&bh * alpha));
                for i in 0..3 {
                    z[(n + i, n + 3 + i)] = beta;
                    z[(n + 3 + i, n + 6 + i)] = beta;
                }
                let mut e = DMatrix::zeros(na, na);
                let mut w = ExpmWork::new(na);
                expm(&z, &mut e, &mut w);
                self.phi0.copy_from(&e.view((0, 0), (n, n)));
                let x12 = e.view((0, n), (n, 3)) / alpha;
                let x13 = e.view((0, n + 3), (n, 3)) / (alpha * beta);
                let x14 = e.view((0, n + 6), (n, 3)) / (alpha * beta * beta);
                self.wa = &x14 * 2.0;
                self.wb = &x13 - &x14 * 2.0;
                self.wc = &x12 - &x13 * 2.0 + &x14 * 2.0;
            }
        }
        Ok(())
    }

    /// H (3×r: the delayed-output columns) at node k or averaged over step k.
    fn force_columns(&self, m: ForceMatrix) -> DMatrix<f64> {
        DMatrix::from_fn(3, self.r, |i, j| m[(i, self.out_rows[j])])
    }

    /// The work done so far.
    pub fn work(&self) -> WorkCounts {
        self.stats
    }

    /// Builds the monodromy at `depth` into `self.phi`.
    fn build(&mut self, depth: f64) {
        self.stats.monodromies += 1;
        let (n, r, m) = (self.n, self.r, self.steps);
        let nn = n + r * m;
        self.phi.fill(0.0);
        self.x.fill(0.0);
        self.rbuf.fill(0.0);
        for i in 0..n {
            self.x[(i, i)] = 1.0;
        }
        // Full discretisation: U_k, V_k and (U_k M_k), M_k = (I − C U_k)⁻¹, per step.
        let mut fd: Vec<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> = Vec::new();
        if self.method == DiscretizationMethod::Full && r > 0 {
            for k in 0..m {
                // H at the ends of step k, one-sided where a tooth enters or leaves.
                let start = self.force_columns(self.force.at_limit(
                    k as f64 * self.dphi,
                    depth,
                    Limit::Above,
                ));
                let end = self.force_columns(self.force.at_limit(
                    (k + 1) as f64 * self.dphi,
                    depth,
                    Limit::Below,
                ));
                let u = &self.wa * &end + &self.wb * &start;
                let v = &self.wb * &end + &self.wc * &start;
                let cu = &self.c_r * &u;
                let mut mk = DMatrix::identity(r, r) - cu;
                if !mk.try_inverse_mut() {
                    mk.fill(f64::NAN);
                }
                let um = &u * mk;
                fd.push((u, v, um));
            }
        }
        for k in 0..m {
            let w = (n + r * (k + 2)).min(nn);
            // y_k = C_r x_k, column by column (C_r is r×n with r ≤ 2).
            for j in 0..w {
                let xj = &self.x.as_slice()[j * n..(j + 1) * n];
                for c in 0..r {
                    let cr = &self.c_rt.as_slice()[c * n..(c + 1) * n];
                    self.phi[(n + r * k + c, j)] = dot(cr, xj);
                }
            }
            match self.method {
                DiscretizationMethod::Full => {
                    let Some((u, v, um)) = fd.get(k) else {
                        // r = 0: no cutting term.
                        let mut rv = self.rbuf.columns_mut(0, w);
                        apply_phi0(&self.blocks, &self.phi0, &self.x, w, &mut rv);
                        std::mem::swap(&mut self.x, &mut self.rbuf);
                        continue;
                    };
                    {
                        let mut rv = self.rbuf.columns_mut(0, w);
                        apply_phi0(&self.blocks, &self.phi0, &self.x, w, &mut rv);
                    }
                    // Per column j: R_j += V (y_k − y_{k−m})_j − U (y_{k+1−m})_j, then
                    // x_{k+1, j} = R_j + (U M) C_r R_j.
                    let (us, vs, ums) = (u.as_slice(), v.as_slice(), um.as_slice());
                    let rs = self.rbuf.as_mut_slice();
                    let ct = self.c_rt.as_slice();
                    for j in 0..w {
                        let rj = &mut rs[j * n..(j + 1) * n];
                        for c in 0..r {
                            let mut t = self.phi[(n + r * k + c, j)];
                            if j == n + r * k + c {
                                t -= 1.0;
                            }
                            let mut d = 0.0;
                            if k + 1 < m {
                                if j == n + r * (k + 1) + c {
                                    d = 1.0;
                                }
                            } else {
                                d = self.phi[(n + c, j)];
                            }
                            axpy(t, &vs[c * n..(c + 1) * n], rj);
                            axpy(-d, &us[c * n..(c + 1) * n], rj);
                        }
                        let mut cr = [0.0; 2];
                        for (c, v) in cr.iter_mut().enumerate().take(r) {
                            *v = dot(&ct[c * n..(c + 1) * n], rj);
                        }
                        for (c, v) in cr.iter().enumerate().take(r) {
                            axpy(*v, &ums[c * n..(c + 1) * n], rj);
                        }
                    }
                }
                DiscretizationMethod::Semi => {
                    let avg = self.force_columns(self.force.step_average(
                        k as f64 * self.dphi,
                        (k + 1) as f64 * self.dphi,
                        depth,
                    ));
                    let g = &self.b * &avg * self.h; // n×r
                    let cutting = r > 0 && g.iter().any(|v| *v != 0.0);
                    let mut rv = self.rbuf.columns_mut(0, w);
                    if !cutting {
                        apply_phi0(&self.blocks, &self.phi0, &self.x, w, &mut rv);
                    } else {
                        // Z = (A + B H̄ C) h; e^Z, Γ₀ = φ₁(Z) B H̄ h, Γ₁ = φ₂(Z) B H̄ h.
                        self.zk.copy_from(&self.a);
                        self.zk *= self.h;
                        self.zk.gemm(1.0, &g, &self.c_r, 1.0);
                        expm_phi(
                            &self.zk,
                            &g,
                            &mut self.ek,
                            &mut self.g0,
                            &mut self.g1,
                            &mut self.phi_work,
                        );
                        rv.gemm(1.0, &self.ek, &self.x.columns(0, w), 0.0);
                        // − (Γ₀ − Γ₁) y_{k−m}: slot k is a unit selector.
                        for c in 0..r {
                            let mut col = rv.column_mut(n + r * k + c);
                            col -= self.g0.column(c);
                            col += self.g1.column(c);
                        }
                        // − Γ₁ y_{k+1−m}
                        if k + 1 < m {
                            for c in 0..r {
                                let mut col = rv.column_mut(n + r * (k + 1) + c);
                                col -= self.g1.column(c);
                            }
                        } else {
                            rv.gemm(-1.0, &self.g1, &self.phi.view((n, 0), (r, w)), 1.0);
                        }
                    }
                }
            }
            std::mem::swap(&mut self.x, &mut self.rbuf);
        }
        self.phi.view_mut((0, 0), (n, nn)).copy_from(&self.x);
    }

    /// The monodromy Φ (N×N) at `depth` (m) in the balanced state coordinates; the state
    /// is (x, y_{−m}, …, y_{−1}) with y the r delayed outputs.
    pub fn monodromy(&mut self, depth: f64) -> &DMatrix<f64> {
        self.build(depth);
        &self.phi
    }

    /// ρ(Φ) from all eigenvalues of Φ (the reference; slower than the estimate).
    pub fn spectral_radius(&mut self, depth: f64) -> f64 {
        self.build(depth);
        self.p.copy_from(&self.phi);
        balance(&mut self.p);
        self.p
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max)
    }

    /// ln ρ(Φ) at `depth`: Φ (balanced) is squared repeatedly; after each squaring
    /// ln‖Φ^k‖/k is a certified upper bound (returned at once if below `stop_below`),
    /// and from k = 16 on a Rayleigh–Ritz step on the range of Φ^k (12 vectors) gives
    /// the dominant multiplier, returned when its residual ‖Φv − μv‖ ≤ 1e-9 ‖Φ‖ ‖v‖. Without a
    /// converged Ritz pair after [`SQUARINGS`] squarings, the Richardson extrapolation
    /// of the bounds.
    pub fn log_spectral_radius(&mut self, depth: f64, stop_below: f64) -> f64 {
        self.build(depth);
        self.pb.copy_from(&self.phi);
        let d = balance(&mut self.pb);
        self.p.copy_from(&self.pb);
        let mut squaring = match Squaring::start(&mut self.p) {
            Ok(s) => s,
            Err(answer) => return answer,
        };
        for s in 1..=SQUARINGS {
            self.stats.squarings += 1;
            match squaring.square(&mut self.p, &mut self.q) {
                Ok(bound) if bound < stop_below => return bound,
                Ok(_) => {}
                Err(answer) => return answer,
            }
            if s >= 4 {
                self.stats.ritz += 1;
                if let Some((mu, v)) = ritz(&self.pb, &self.p, 1e-9) {
                    let v = v.iter().zip(&d).map(|(x, s)| x * *s).collect();
                    self.last_ritz = Some((depth, mu, v));
                    return mu.norm().ln();
                }
            }
        }
        squaring.extrapolation()
    }

    /// The critical multiplier at `depth`, its chatter frequency and kind.
    pub fn critical_multiplier(&mut self, depth: f64) -> CriticalMultiplier {
        self.build(depth);
        self.pb.copy_from(&self.phi);
        let d = balance(&mut self.pb);
        self.p.copy_from(&self.pb);
        log_spectral_radius(&mut self.p, &mut self.q, SQUARINGS, f64::NEG_INFINITY);
        let (mu, vb) = ritz(&self.pb, &self.p, 1e-8).unwrap_or_else(|| dense_dominant(&self.pb));
        let v: Vec<Complex<f64>> = vb.iter().zip(&d).map(|(x, s)| x * *s).collect();
        self.interpret(mu, &v)
    }

    /// As [`Self::critical_multiplier`], reusing the Ritz pair of the last evaluation of
    /// [`Self::log_spectral_radius`] if its depth is within `rel_tol` of `depth`.
    pub fn critical_multiplier_near(&mut self, depth: f64, rel_tol: f64) -> CriticalMultiplier {
        if let Some((a, mu, v)) = self.last_ritz.take() {
            if (a - depth).abs() <= rel_tol * depth.abs() {
                let cm = self.interpret(mu, &v);
                self.last_ritz = Some((a, mu, v));
                return cm;
            }
            self.last_ritz = Some((a, mu, v));
        }
        self.critical_multiplier(depth)
    }

    fn interpret(&self, mu: Complex<f64>, v: &[Complex<f64>]) -> CriticalMultiplier {
        let kind = if mu.im.abs() <= 1e-9 * mu.norm() {
            if mu.re < 0.0 {
                ChatterKind::Flip
            } else {
                ChatterKind::Fold
            }
        } else {
            ChatterKind::Hopf
        };
        CriticalMultiplier {
            multiplier: mu,
            chatter_hz: self.chatter_frequency(mu, v),
            kind,
        }
    }

    /// The chatter frequency (Hz) of the eigenvector `v` of multiplier `mu`.
    fn chatter_frequency(&self, mu: Complex<f64>, v: &[Complex<f64>]) -> f64 {
        let (n, r, m) = (self.n, self.r, self.steps);
        let arg = mu.arg();
        let omega_of = |q: i64| (arg + 2.0 * PI * q as f64) / self.tau;
        let q_lo = -(((m as i64) - 1) / 2);
        let q_hi = (m as i64) / 2;
        let total: f64 = v.iter().map(|z| z.norm_sqr()).sum();
        let delayed: f64 = v[n..].iter().map(|z| z.norm_sqr()).sum();
        let mut best_q = 0;
        if r > 0 && delayed > 1e-20 * total && mu.norm() > 0.0 {
            let ln_mu = mu.ln();
            // p_i = y(t_i) e^{−σ t_i}, t_i = (i − m) h, σ τ = ln μ.
            let p: Vec<Vec<Complex<f64>>> = (0..m)
                .map(|i| {
                    let f = (ln_mu * ((m - i) as f64 / m as f64)).exp();
                    (0..r).map(|c| v[n + r * i + c] * f).collect()
                })
                .collect();
            let mut best = -1.0;
            for q in q_lo..=q_hi {
                let mut power = 0.0;
                for c in 0..r {
                    let mut s = Complex::new(0.0, 0.0);
                    for (i, pi) in p.iter().enumerate() {
                        let th = -2.0 * PI * (q as f64) * (i as f64) / m as f64;
                        s += pi[c] * Complex::new(th.cos(), th.sin());
                    }
                    power += s.norm_sqr();
                }
                if power > best {
                    best = power;
                    best_q = q;
                }
            }
        } else {
            // No delayed part: the frequency nearest the least-damped structural mode.
            let target = self.least_damped_pole_rad_s;
            let mut best = f64::INFINITY;
            for q in -(m as i64)..=(m as i64) {
                let dist = (omega_of(q).abs() - target).abs();
                if dist < best {
                    best = dist;
                    best_q = q;
                }
            }
        }
        omega_of(best_q).abs() / (2.0 * PI)
    }
}

/// The partition of `a` into diagonal blocks of size 1 or 2 with nothing outside them,
/// if there is one.
fn diagonal_blocks(a: &DMatrix<f64>) -> Option<Vec<(usize, usize)>> {
    let n = a.nrows();
    let mut blocks = Vec::new();
    let mut i = 0;
    while i < n {
        let size = if i + 1 < n && (a[(i, i + 1)] != 0.0 || a[(i + 1, i)] != 0.0) {
            2
        } else {
            1
        };
        blocks.push((i, size));
        i += size;
    }
    let mut owner = vec![0; n];
    for (b, &(o, s)) in blocks.iter().enumerate() {
        owner[o..o + s].fill(b);
    }
    for j in 0..n {
        for i in 0..n {
            if owner[i] != owner[j] && a[(i, j)] != 0.0 {
                return None;
            }
        }
    }
    Some(blocks)
}

/// out = Φ₀ x[:, ..w], block by block when A (hence Φ₀ = e^{Ah}) is block diagonal.
fn apply_phi0(
    blocks: &Option<Vec<(usize, usize)>>,
    phi0: &DMatrix<f64>,
    x: &DMatrix<f64>,
    w: usize,
    out: &mut nalgebra::DMatrixViewMut<'_, f64>,
) {
    let Some(blocks) = blocks else {
        out.gemm(1.0, phi0, &x.columns(0, w), 0.0);
        return;
    };
    for j in 0..w {
        for &(o, s) in blocks {
            if s == 1 {
                out[(o, j)] = phi0[(o, o)] * x[(o, j)];
            } else {
                let (x0, x1) = (x[(o, j)], x[(o + 1, j)]);
                out[(o, j)] = phi0[(o, o)] * x0 + phi0[(o, o + 1)] * x1;
                out[(o + 1, j)] = phi0[(o + 1, o)] * x0 + phi0[(o + 1, o + 1)] * x1;
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// y += alpha x.
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    if alpha != 0.0 {
        for (yi, xi) in y.iter_mut().zip(x) {
            *yi += alpha * xi;
        }
    }
}

/// A deterministic pseudo-random number in [−0.5, 0.5).
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
}

/// ‖Φ v − μ v‖ / (‖Φ‖ ‖v‖) for a complex v.
fn residual(phi: &DMatrix<f64>, mu: Complex<f64>, v: &DVector<Complex<f64>>) -> f64 {
    let re = phi * v.map(|z| z.re);
    let im = phi * v.map(|z| z.im);
    let mut s = 0.0;
    for i in 0..v.len() {
        s += (Complex::new(re[i], im[i]) - mu * v[i]).norm_sqr();
    }
    s.sqrt() / (phi.norm() * v.norm()).max(f64::MIN_POSITIVE)
}

/// The eigenvector of the (complex) matrix `m` for the eigenvalue `mu` by inverse
/// iteration.
fn inverse_iteration(m: &DMatrix<Complex<f64>>, mu: Complex<f64>) -> DVector<Complex<f64>> {
    let k = m.nrows();
    let shift = mu * (1.0 + 1e-12) + Complex::new(1e-14 * mu.norm().max(1.0), 0.0);
    let a = m - DMatrix::from_diagonal_element(k, k, shift);
    let lu = a.lu();
    let mut seed = 5;
    let mut v = DVector::from_fn(k, |_, _| Complex::new(1.0 + lcg(&mut seed), lcg(&mut seed)));
    for _ in 0..3 {
        if let Some(w) = lu.solve(&v) {
            let nv = w.norm();
            if nv.is_finite() && nv > 0.0 {
                v = w / Complex::new(nv, 0.0);
            }
        }
    }
    v
}

/// Rayleigh–Ritz on the range of the normalised power `power` = Φ^k/‖Φ^k‖: the
/// dominant multiplier and its eigenvector, if the residual confirms them.
fn ritz(
    phi: &DMatrix<f64>,
    power: &DMatrix<f64>,
    tol: f64,
) -> Option<(Complex<f64>, DVector<Complex<f64>>)> {
    let nn = phi.nrows();
    let q = 12.min(nn);
    let mut seed = 17;
    let omega = DMatrix::from_fn(nn, q, |_, _| lcg(&mut seed));
    let y = power * omega;
    let mut basis: Vec<DVector<f64>> = Vec::new();
    for j in 0..q {
        let mut v = y.column(j).into_owned();
        let n0 = v.norm();
        for _ in 0..2 {
            for b in &basis {
                let d = b.dot(&v);
                v.axpy(-d, b, 1.0);
            }
        }
        let nv = v.norm();
        if n0 > 0.0 && nv > 1e-9 * n0 {
            basis.push(v / nv);
        }
    }
    if basis.is_empty() {
        return None;
    }
    let vm = DMatrix::from_columns(&basis);
    let t = vm.transpose() * (phi * &vm);
    let eig = t.complex_eigenvalues();
    let mu = *eig.iter().max_by(|a, b| {
        a.norm()
            .partial_cmp(&b.norm())
            .unwrap_or(std::cmp::Ordering::Equal)
    })?;
    let tc = t.map(|x| Complex::new(x, 0.0));
    let w = inverse_iteration(&tc, mu);
    let vc = vm.map(|x| Complex::new(x, 0.0)) * w;
    (residual(phi, mu, &vc) < tol).then_some((mu, vc))
}

/// The dominant eigenvalue of Φ from all its eigenvalues, and its eigenvector.
fn dense_dominant(phi: &DMatrix<f64>) -> (Complex<f64>, DVector<Complex<f64>>) {
    let eig = phi.complex_eigenvalues();
    let mu = eig
        .iter()
        .copied()
        .max_by(|a, b| {
            a.norm()
                .partial_cmp(&b.norm())
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .unwrap_or(Complex::new(0.0, 0.0));
    let v = inverse_iteration(&phi.map(|x| Complex::new(x, 0.0)), mu);
    (mu, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stability::benchmarks::{cut, one_dof};
    use crate::stability::structure::ModalParameters;

    /// A plain reference: the semi-discretisation with the whole state delayed, the
    /// monodromy as a dense product of m step matrices (z = (x_k, x_{k−1}, …, x_{k−m})),
    /// exponentials from nalgebra. Same method, independent implementation.
    fn reference_sd(s: &ToolPointStructure, c: &Cut, rpm: f64, m: usize, depth: f64) -> f64 {
        let n = s.states();
        let f = SpecificForce::new(c);
        let tau = c.tooth_period_s(rpm);
        let h = tau / m as f64;
        let dphi = 2.0 * PI / (c.teeth as f64 * m as f64);
        let dim = n * (m + 1);
        let mut phi = DMatrix::<f64>::identity(dim, dim);
        let cxy = s.c.rows(0, 2).into_owned();
        for k in 0..m {
            let hbar = f.step_average(k as f64 * dphi, (k + 1) as f64 * dphi, depth);
            let hm = DMatrix::from_fn(3, 2, |i, j| hbar[(i, j)]);
            let bdc = &s.b * &hm * &cxy; // n×n, the delayed state term
            let ak = &s.a + &bdc;
            // [[A_k h, B̃ h, 0], [0, 0, I], [0, 0, 0]] with B̃ = −B H C acting on x(t−τ)
            let mut z = DMatrix::zeros(3 * n, 3 * n);
            z.view_mut((0, 0), (n, n)).copy_from(&(&ak * h));
            z.view_mut((0, n), (n, n)).copy_from(&(&bdc * (-h)));
            z.view_mut((n, 2 * n), (n, n))
                .copy_from(&DMatrix::identity(n, n));
            let e = z.exp();
            let p = e.view((0, 0), (n, n)).into_owned();
            let g1 = e.view((0, 2 * n), (n, n)).into_owned();
            let g0 = e.view((0, n), (n, n)).into_owned();
            let mut step = DMatrix::zeros(dim, dim);
            step.view_mut((0, 0), (n, n)).copy_from(&p);
            // x(t − τ) ≈ x_{k−m} (1 − s/h) + x_{k−m+1} s/h
            step.view_mut((0, n * m), (n, n)).copy_from(&(&g0 - &g1));
            step.view_mut((0, n * (m - 1)), (n, n)).copy_from(&g1);
            for j in 0..m {
                for i in 0..n {
                    step[(n * (j + 1) + i, n * j + i)] = 1.0;
                }
            }
            phi = step * phi;
        }
        phi.complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max)
    }

    /// The structured (shift-register, delayed outputs only, active columns, Woodbury)
    /// semi-discretisation gives the same spectral radius as the plain dense product.
    #[test]
    fn structured_monodromy_matches_dense_reference() {
        let s = ToolPointStructure::from_modes(
            &[ModalParameters::new(922.0, 0.011, 1.34e6)],
            &[ModalParameters::new(1030.0, 0.02, 2.1e6)],
            &[],
        )
        .unwrap();
        for (ae, rpm, depth) in [(1.0, 12_000.0, 5e-4), (0.1, 21_000.0, 2e-3)] {
            let c = cut(ae);
            let m = 12;
            let mut model = FloquetModel::new(&s, &c, DiscretizationMethod::Semi, m).unwrap();
            model.set_speed(rpm).unwrap();
            let rho = model.spectral_radius(depth);
            let reference = reference_sd(&s, &c, rpm, m, depth);
            assert!(
                (rho - reference).abs() < 1e-9 * reference,
                "a_e/D {ae}: {rho} vs {reference}"
            );
        }
    }

    /// The multipliers do not depend on the state coordinates: a dense similarity of a
    /// modal (block-diagonal) structure gives the same spectral radius, both methods
    /// (the dense and the block-by-block paths of e^{Ah}).
    #[test]
    fn state_coordinates_do_not_matter() {
        let s = ToolPointStructure::from_modes(
            &[ModalParameters::new(922.0, 0.011, 1.34e6)],
            &[ModalParameters::new(1030.0, 0.02, 2.1e6)],
            &[ModalParameters::new(2000.0, 0.03, 9e6)],
        )
        .unwrap();
        let n = s.states();
        let mut seed = 9;
        let t = DMatrix::from_fn(n, n, |i, j| {
            lcg(&mut seed) * 0.5 + if i == j { 1.0 } else { 0.0 }
        });
        let ti = t.clone().try_inverse().unwrap();
        let dense = ToolPointStructure::new(&ti * &s.a * &t, &ti * &s.b, &s.c * &t).unwrap();
        for method in [DiscretizationMethod::Semi, DiscretizationMethod::Full] {
            let c = cut(0.3);
            let mut m0 = FloquetModel::new(&s, &c, method, 20).unwrap();
            let mut m1 = FloquetModel::new(&dense, &c, method, 20).unwrap();
            assert!(m0.blocks.is_some() && m1.blocks.is_none());
            for rpm in [9_000.0, 17_000.0] {
                m0.set_speed(rpm).unwrap();
                m1.set_speed(rpm).unwrap();
                let (r0, r1) = (m0.spectral_radius(1.5e-3), m1.spectral_radius(1.5e-3));
                assert!(
                    (r0 - r1).abs() < 1e-9 * r0,
                    "{method:?} {rpm}: {r0} vs {r1}"
                );
            }
        }
    }

    /// The squaring estimate of ρ agrees with the eigenvalues of Φ, for both methods,
    /// and the early exit is an upper bound.
    #[test]
    fn estimate_matches_eigenvalues() {
        let s = one_dof();
        for method in [DiscretizationMethod::Semi, DiscretizationMethod::Full] {
            let mut model = FloquetModel::new(&s, &cut(0.5), method, 30).unwrap();
            for (rpm, depth) in [(8_000.0, 1e-3), (15_000.0, 4e-3), (22_000.0, 2e-3)] {
                model.set_speed(rpm).unwrap();
                let rho = model.spectral_radius(depth);
                let est = model.log_spectral_radius(depth, f64::NEG_INFINITY).exp();
                assert!(
                    (est - rho).abs() < 2e-4 * rho,
                    "{method:?} {rpm}: {est} vs {rho}"
                );
                let bound = model.log_spectral_radius(depth, 1e9);
                assert!(bound.exp() >= rho * (1.0 - 1e-12));
            }
        }
    }
}
