//! Dense kernels of the discretisation, allocation-free in the hot loops: the matrix
//! exponential (Taylor degree 16 by Paterson–Stockmeyer, with scaling and squaring),
//! diagonal balancing (Parlett & Reinsch 1969, as LAPACK's gebal without permutations)
//! and the spectral-radius estimate by repeated squaring (Gelfand's formula).

use nalgebra::DMatrix;

/// 1/i! for i = 0..=16.
const INV_FACT: [f64; 17] = {
    let mut c = [1.0; 17];
    let mut i = 1;
    while i < 17 {
        c[i] = c[i - 1] / i as f64;
        i += 1;
    }
    c
};

/// Buffers of [`expm`] for one matrix size.
#[derive(Debug, Clone)]
pub(crate) struct ExpmWork {
    x: DMatrix<f64>,
    x2: DMatrix<f64>,
    x3: DMatrix<f64>,
    x4: DMatrix<f64>,
    acc: DMatrix<f64>,
    tmp: DMatrix<f64>,
}

impl ExpmWork {
    pub(crate) fn new(n: usize) -> Self {
        let z = DMatrix::zeros(n, n);
        ExpmWork {
            x: z.clone(),
            x2: z.clone(),
            x3: z.clone(),
            x4: z.clone(),
            acc: z.clone(),
            tmp: z,
        }
    }
}

/// The 1-norm (largest column sum of |a_ij|).
fn norm1(a: &DMatrix<f64>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// e^a into `out` (same size as `a`): a is scaled by 2^-s to ‖a‖₁ ≤ 1, the Taylor
/// polynomial of degree 16 (truncation ≤ 1/17! ≈ 2.8e-15) is evaluated with
/// Paterson–Stockmeyer (6 products), then squared s times.
pub(crate) fn expm(a: &DMatrix<f64>, out: &mut DMatrix<f64>, w: &mut ExpmWork) {
    let nrm = norm1(a);
    let s = if nrm > 1.0 {
        nrm.log2().ceil() as i32
    } else {
        0
    };
    expm_scaled(a, s, out, w);
    for _ in 0..s {
        w.tmp.gemm(1.0, out, out, 0.0);
        std::mem::swap(out, &mut w.tmp);
    }
}

/// e^{a/2^s} into `out`; leaves x = a/2^s and its powers in `w`.
fn expm_scaled(a: &DMatrix<f64>, s: i32, out: &mut DMatrix<f64>, w: &mut ExpmWork) {
    let n = a.nrows();
    let scale = 2f64.powi(-s);
    w.x.copy_from(a);
    w.x *= scale;
    w.x2.gemm(1.0, &w.x, &w.x, 0.0);
    w.x3.gemm(1.0, &w.x2, &w.x, 0.0);
    w.x4.gemm(1.0, &w.x2, &w.x2, 0.0);
    // Horner in X⁴ over the blocks B_j = c_{4j} + c_{4j+1} X + c_{4j+2} X² + c_{4j+3} X³.
    let block =
        |j: usize, m: &mut DMatrix<f64>, x: &DMatrix<f64>, x2: &DMatrix<f64>, x3: &DMatrix<f64>| {
            for col in 0..n {
                for row in 0..n {
                    m[(row, col)] += INV_FACT[4 * j + 1] * x[(row, col)]
                        + INV_FACT[4 * j + 2] * x2[(row, col)]
                        + INV_FACT[4 * j + 3] * x3[(row, col)];
                }
                m[(col, col)] += INV_FACT[4 * j];
            }
        };
    // S = c16 X⁴ + B_3
    w.acc.copy_from(&w.x4);
    w.acc *= INV_FACT[16];
    block(3, &mut w.acc, &w.x, &w.x2, &w.x3);
    for j in (0..3).rev() {
        w.tmp.gemm(1.0, &w.acc, &w.x4, 0.0);
        std::mem::swap(&mut w.acc, &mut w.tmp);
        block(j, &mut w.acc, &w.x, &w.x2, &w.x3);
    }
    out.copy_from(&w.acc);
}

/// Buffers of [`expm_phi`] for n×n and n×r.
#[derive(Debug, Clone)]
pub(crate) struct PhiWork {
    e: ExpmWork,
    xg: [DMatrix<f64>; 4],
    acc: DMatrix<f64>,
    tmp: DMatrix<f64>,
    enew: DMatrix<f64>,
}

impl PhiWork {
    pub(crate) fn new(n: usize, r: usize) -> Self {
        let g = DMatrix::zeros(n, r);
        PhiWork {
            e: ExpmWork::new(n),
            xg: [g.clone(), g.clone(), g.clone(), g.clone()],
            acc: g.clone(),
            tmp: g,
            enew: DMatrix::zeros(n, n),
        }
    }
}

/// e^z, φ₁(z) g and φ₂(z) g (φ₁(z) = Σ zᵏ/(k+1)!, φ₂(z) = Σ zᵏ/(k+2)!; z n×n, g n×r)
/// by the Taylor polynomials of degree 16 of z/2^s (‖z/2^s‖₁ ≤ 1) and s doublings
/// e^{2x} = (e^x)², φ₁(2x) = ½(e^x + I) φ₁(x), φ₂(2x) = ¼[φ₁(x) + (e^x + I) φ₂(x)]:
/// the blocks of exp [[z, g, 0], [0, 0, I], [0, 0, 0]] at the cost of n×n products.
pub(crate) fn expm_phi(
    z: &DMatrix<f64>,
    g: &DMatrix<f64>,
    e: &mut DMatrix<f64>,
    p1: &mut DMatrix<f64>,
    p2: &mut DMatrix<f64>,
    w: &mut PhiWork,
) {
    let nrm = norm1(z);
    let s = if nrm > 1.0 {
        nrm.log2().ceil() as i32
    } else {
        0
    };
    // e^x with x = z/2^s; the powers x, x², x³, x⁴ stay in w.e.
    expm_scaled(z, s, e, &mut w.e);
    // x^j g for j = 0..3
    w.xg[0].copy_from(g);
    for j in 1..4 {
        let (lo, hi) = w.xg.split_at_mut(j);
        hi[0].gemm(1.0, &w.e.x, &lo[j - 1], 0.0);
    }
    for (out, shift) in [(&mut *p1, 1usize), (&mut *p2, 2usize)] {
        // Σ_{k=0}^{16} x^k g / (k + shift)!, Horner in x⁴.
        let c = |k: usize| {
            if k + shift <= 18 {
                inv_fact(k + shift)
            } else {
                0.0
            }
        };
        w.acc.copy_from(&w.xg[0]);
        w.acc *= c(16);
        for j in (0..4).rev() {
            w.tmp.gemm(1.0, &w.e.x4, &w.acc, 0.0);
            for l in 0..4 {
                let cl = c(4 * j + l);
                w.tmp.zip_apply(&w.xg[l], |t, v| *t += cl * v);
            }
            std::mem::swap(&mut w.acc, &mut w.tmp);
        }
        out.copy_from(&w.acc);
    }
    for _ in 0..s {
        // φ₂ ← ¼[φ₁ + e φ₂ + φ₂], φ₁ ← ½[e φ₁ + φ₁], e ← e²
        w.tmp.gemm(1.0, e, p2, 0.0);
        w.tmp += &*p2;
        w.tmp += &*p1;
        w.tmp *= 0.25;
        std::mem::swap(p2, &mut w.tmp);
        w.tmp.gemm(1.0, e, p1, 0.0);
        w.tmp += &*p1;
        w.tmp *= 0.5;
        std::mem::swap(p1, &mut w.tmp);
        w.enew.gemm(1.0, e, e, 0.0);
        std::mem::swap(e, &mut w.enew);
    }
}

/// 1/k! for k ≤ 18.
fn inv_fact(k: usize) -> f64 {
    (1..=k).fold(1.0, |f, i| f / i as f64)
}

/// Balances `a` in place by a diagonal similarity D⁻¹ a D with powers of 2 (Parlett &
/// Reinsch); returns the diagonal d.
pub(crate) fn balance(a: &mut DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut d = vec![1.0; n];
    for _ in 0..64 {
        let mut converged = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += a[(j, i)].abs();
                    r += a[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 || !c.is_finite() || !r.is_finite() {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut g = r / 2.0;
            while c < g {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while c > g {
                f /= 2.0;
                c /= 4.0;
            }
            if (c + r) / f < 0.95 * s {
                converged = false;
                d[i] *= f;
                let inv = 1.0 / f;
                for j in 0..n {
                    a[(i, j)] *= inv;
                }
                for j in 0..n {
                    a[(j, i)] *= f;
                }
            }
        }
        if converged {
            break;
        }
    }
    d
}

/// Repeated squaring of a matrix p = Φ for ln ρ(Φ): after s squarings
/// L_s = ln‖Φ^(2^s)‖_F / 2^s ≥ ln ρ (Gelfand; the Frobenius norm bounds every
/// eigenvalue), with p kept as the normalised Φ^(2^s) so that it neither overflows nor
/// underflows. The state of [`log_spectral_radius`] and of the Floquet model's estimate,
/// which adds a Ritz step. Where a power of Φ is zero or not finite, the answer is
/// known at once: the `Err` of [`start`](Self::start) and [`square`](Self::square)
/// (−∞, or NaN).
pub(crate) struct Squaring {
    /// l = ln‖Φ^k‖ with p = Φ^k / ‖Φ^k‖.
    l: f64,
    /// k = 2^s.
    k: f64,
    /// L_s.
    bound: f64,
    /// L_{s−1} (L_0 before the first squaring).
    prev_bound: f64,
}

/// Scales p to unit Frobenius norm; ln of the norm, or the answer ln ρ of
/// [`Squaring`] for a zero (−∞) or non-finite (NaN) p.
fn normalise(p: &mut DMatrix<f64>) -> Result<f64, f64> {
    let nu = p.norm();
    if nu == 0.0 {
        return Err(f64::NEG_INFINITY);
    }
    if !nu.is_finite() {
        return Err(f64::NAN);
    }
    *p /= nu;
    Ok(nu.ln())
}

impl Squaring {
    /// Starts from p = Φ, normalised in place (L_0 = ln‖Φ‖).
    pub(crate) fn start(p: &mut DMatrix<f64>) -> Result<Squaring, f64> {
        let l = normalise(p)?;
        Ok(Squaring {
            l,
            k: 1.0,
            bound: l,
            prev_bound: l,
        })
    }

    /// One squaring, p ← p² normalised (`tmp` is scratch); the new bound L_s.
    pub(crate) fn square(
        &mut self,
        p: &mut DMatrix<f64>,
        tmp: &mut DMatrix<f64>,
    ) -> Result<f64, f64> {
        tmp.gemm(1.0, p, p, 0.0);
        std::mem::swap(p, tmp);
        self.l = 2.0 * self.l + normalise(p)?;
        self.k *= 2.0;
        self.prev_bound = self.bound;
        self.bound = self.l / self.k;
        Ok(self.bound)
    }

    /// The Richardson extrapolation 2 L_s − L_{s−1} (the error of L_s is ~ ln(c)/2^s).
    pub(crate) fn extrapolation(&self) -> f64 {
        2.0 * self.bound - self.prev_bound
    }
}

/// Upper bound and extrapolation of ln ρ(p) by [`Squaring`]: stops early once
/// L_s < `stop_below` (returning L_s, a certified bound); otherwise returns the
/// Richardson extrapolation 2 L_S − L_{S−1} after S = `squarings` (L_0 if none). `p` is
/// overwritten by the normalised p^(2^s); `tmp` is scratch.
pub(crate) fn log_spectral_radius(
    p: &mut DMatrix<f64>,
    tmp: &mut DMatrix<f64>,
    squarings: u32,
    stop_below: f64,
) -> f64 {
    let mut squaring = match Squaring::start(p) {
        Ok(s) => s,
        Err(answer) => return answer,
    };
    if squarings == 0 {
        return squaring.bound;
    }
    for _ in 0..squarings {
        match squaring.square(p, tmp) {
            Ok(bound) if bound < stop_below => return bound,
            Ok(_) => {}
            Err(answer) => return answer,
        }
    }
    squaring.extrapolation()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }

    /// e^A for A = [[0, w], [−w, −2ζw]] scaled by t against the closed form of the
    /// damped oscillator, and e^A e^{−A} = I for a random matrix of norm 20.
    #[test]
    fn expm_against_closed_form() {
        let (w, z, t) = (5000.0f64, 0.05f64, 1.3e-3f64);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, w, -w, -2.0 * z * w]) * t;
        let mut out = DMatrix::zeros(2, 2);
        let mut ws = ExpmWork::new(2);
        expm(&a, &mut out, &mut ws);
        let wd = w * (1.0 - z * z).sqrt();
        let e = (-z * w * t).exp();
        let (s, c) = (wd * t).sin_cos();
        let exact = DMatrix::from_row_slice(
            2,
            2,
            &[
                e * (c + z * w / wd * s),
                e * w / wd * s,
                -e * w / wd * s,
                e * (c - z * w / wd * s),
            ],
        );
        assert!((&out - &exact).norm() < 1e-12, "{out} {exact}");
        let mut seed = 7;
        let r = DMatrix::from_fn(12, 12, |_, _| lcg(&mut seed)) * 8.0;
        let mut ws = ExpmWork::new(12);
        let (mut e1, mut e2) = (DMatrix::zeros(12, 12), DMatrix::zeros(12, 12));
        expm(&r, &mut e1, &mut ws);
        expm(&(-&r), &mut e2, &mut ws);
        let id = &e1 * &e2;
        assert!((id - DMatrix::identity(12, 12)).norm() < 1e-9 * e1.norm() * e2.norm() * 1e-3);
    }

    /// expm_phi gives the blocks of the augmented exponential (nalgebra's Padé).
    #[test]
    fn phi_functions_against_augmented_exponential() {
        let mut seed = 5;
        let (n, r) = (7, 2);
        for scale in [0.3, 3.0, 40.0] {
            let z = DMatrix::from_fn(n, n, |_, _| lcg(&mut seed)) * scale;
            let g = DMatrix::from_fn(n, r, |_, _| lcg(&mut seed));
            let mut aug = DMatrix::zeros(n + 2 * r, n + 2 * r);
            aug.view_mut((0, 0), (n, n)).copy_from(&z);
            aug.view_mut((0, n), (n, r)).copy_from(&g);
            for i in 0..r {
                aug[(n + i, n + r + i)] = 1.0;
            }
            let ea = aug.exp();
            let (mut e, mut p1, mut p2) = (
                DMatrix::zeros(n, n),
                DMatrix::zeros(n, r),
                DMatrix::zeros(n, r),
            );
            let mut w = PhiWork::new(n, r);
            expm_phi(&z, &g, &mut e, &mut p1, &mut p2, &mut w);
            let tol = 1e-12 * ea.norm();
            assert!((&e - ea.view((0, 0), (n, n))).norm() < tol, "scale {scale}");
            assert!(
                (&p1 - ea.view((0, n), (n, r))).norm() < tol,
                "scale {scale}"
            );
            assert!(
                (&p2 - ea.view((0, n + r), (n, r))).norm() < tol,
                "scale {scale}"
            );
        }
    }

    #[test]
    fn balancing_is_a_similarity() {
        let mut seed = 3;
        let mut a = DMatrix::from_fn(8, 8, |i, j| {
            lcg(&mut seed) * 10f64.powi(i as i32 - j as i32)
        });
        let orig = a.clone();
        let d = balance(&mut a);
        let back = DMatrix::from_fn(8, 8, |i, j| a[(i, j)] * d[i] / d[j]);
        assert!((back - &orig).norm() < 1e-12 * orig.norm());
        assert!(a.norm() < orig.norm());
    }

    #[test]
    fn spectral_radius_estimate() {
        let mut seed = 11;
        let n = 20;
        let q = DMatrix::from_fn(n, n, |_, _| lcg(&mut seed));
        let qi = q.clone().try_inverse().unwrap();
        let mut diag = DMatrix::zeros(n, n);
        for i in 0..n {
            diag[(i, i)] = 0.5 + 0.02 * i as f64; // ρ = 0.88
        }
        let m = &q * diag * &qi;
        let (mut p, mut t) = (m.clone(), m.clone());
        let est = log_spectral_radius(&mut p, &mut t, 16, f64::NEG_INFINITY);
        assert!((est - 0.88f64.ln()).abs() < 1e-6, "{est}");
        let mut p = m.clone();
        let early = log_spectral_radius(&mut p, &mut t, 16, -0.05);
        assert!(early < -0.05 && early >= 0.88f64.ln() - 1e-12);
    }
}
