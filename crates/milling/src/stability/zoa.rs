//! The zero-order approximation of the stability lobes (Altintas & Budak 1995;
//! Altintas, *Manufacturing Automation*, 2nd ed., Sec. 3.5).
//!
//! H(t) is replaced by its average a_p A₀ (A₀ = (N/2π) ∫ d over [φ_st, φ_ex], 3×2, the
//! z row from K_ac included). A chatter vibration y = Y e^{iωt} then gives
//! Y_r = a_p (1 − e^{−iωτ}) Φ(ω) Y_r with the oriented receptance Φ = G_{r,:}(iω) A₀
//! (2×2: the x, y displacement from the force x, y, z), so for each eigenvalue λ of Φ
//!
//! ```text
//!     a_lim = 1 / (2 Re λ)            (Re λ > 0),
//!     ω τ = ε + 2πk,  ε = π + 2 arg λ ∈ (0, 2π),   n = 60 / (N τ),  k = 0, 1, …
//! ```
//!
//! the same as Altintas' a_lim = −2π Λ_R (1 + κ²)/(N K_tc), ε = π − 2 atan κ written
//! with λ = −(N K_tc / 4π) / Λ. The lobes are swept over a chatter-frequency grid dense
//! near every structural pole (≥ 32 points per half-power bandwidth ζω), and the lower
//! envelope over the lobes k and the eigenvalues is interpolated linearly (in ω) onto the
//! requested speeds.

use super::Result;
use super::cut::Cut;
use super::directional::SpecificForce;
use super::structure::ToolPointStructure;
use nalgebra::{Complex, Matrix2};
use std::f64::consts::PI;

/// One lobe point of the zero-order approximation at a speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZoaPoint {
    /// Critical depth (m).
    pub a_lim_m: f64,
    /// Chatter frequency (Hz).
    pub chatter_hz: f64,
}

/// The chatter-frequency grid (rad/s): from 0.3 × the lowest to 3 × the highest
/// oscillatory pole, the step min(1 % ω, max(ζ_p ω_p / 32, 5 % |ω − ω_p|)) over the poles.
pub fn frequency_grid(structure: &ToolPointStructure) -> Vec<f64> {
    let poles: Vec<(f64, f64)> = structure
        .poles()
        .iter()
        .filter(|p| p.im > 0.0)
        .map(|p| (p.norm(), (-p.re / p.norm()).max(0.0)))
        .collect();
    let (lo, hi) = if poles.is_empty() {
        (2.0 * PI * 1.0, 2.0 * PI * 1e5)
    } else {
        let wmin = poles.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let wmax = poles.iter().map(|p| p.0).fold(0.0, f64::max);
        (0.3 * wmin, 3.0 * wmax)
    };
    let mut out = Vec::new();
    let mut w = lo;
    while w < hi {
        out.push(w);
        let mut step = 0.01 * w;
        for &(wp, z) in &poles {
            let local = (z * wp / 32.0).max(0.05 * (w - wp).abs()).max(1e-6 * wp);
            step = step.min(local);
        }
        w += step;
    }
    out.push(hi);
    out
}

/// Eigenvalues of a complex 2×2 matrix.
fn eigenvalues2(m: &Matrix2<Complex<f64>>) -> [Complex<f64>; 2] {
    let t = m[(0, 0)] + m[(1, 1)];
    let d = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    let s = (t * t - d * 4.0).sqrt();
    [(t + s) * 0.5, (t - s) * 0.5]
}

/// The zero-order lobes at the speeds `rpm`: per speed the lowest a_lim over the lobes
/// and eigenvalues, with its chatter frequency; `None` where no lobe lies below
/// `depth_max_m`.
pub fn zoa_lobes(
    structure: &ToolPointStructure,
    cut: &Cut,
    rpm: &[f64],
    depth_max_m: f64,
) -> Result<Vec<Option<ZoaPoint>>> {
    structure.validate()?;
    cut.validate()?;
    let a0 = SpecificForce::new(cut).average_per_depth();
    let teeth = cut.teeth as f64;
    let grid = frequency_grid(structure);
    // Eigenvalue branches along the grid, sorted for continuity.
    let mut branches: Vec<[Complex<f64>; 2]> = Vec::with_capacity(grid.len());
    for &w in &grid {
        let g = structure.receptance(w);
        let mut phi = Matrix2::<Complex<f64>>::zeros();
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..3 {
                    phi[(i, j)] += g[(i, k)] * a0[(k, j)];
                }
            }
        }
        let mut l = eigenvalues2(&phi);
        if let Some(prev) = branches.last() {
            let keep = (l[0] - prev[0]).norm() + (l[1] - prev[1]).norm();
            let swap = (l[0] - prev[1]).norm() + (l[1] - prev[0]).norm();
            if swap < keep {
                l.swap(0, 1);
            }
        }
        branches.push(l);
    }
    let mut order: Vec<usize> = (0..rpm.len()).collect();
    order.sort_by(|&i, &j| {
        rpm[i]
            .partial_cmp(&rpm[j])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let sorted: Vec<f64> = order.iter().map(|&i| rpm[i]).collect();
    let (nmin, nmax) = match (sorted.first(), sorted.last()) {
        (Some(a), Some(b)) => (*a, *b),
        _ => return Ok(Vec::new()),
    };
    let wmax = grid.last().copied().unwrap_or(0.0);
    let kmax = (60.0 * wmax / (teeth * 2.0 * PI * nmin)).ceil() as usize + 1;
    let mut best: Vec<Option<ZoaPoint>> = vec![None; rpm.len()];
    for b in [0usize, 1] {
        for (pair, wpair) in branches.windows(2).zip(grid.windows(2)) {
            let (l0, l1) = (pair[0][b], pair[1][b]);
            if !(l0.re > 0.0 && l1.re > 0.0 && l0.re.is_finite() && l1.re.is_finite()) {
                continue;
            }
            let (a_0, a_1) = (0.5 / l0.re, 0.5 / l1.re);
            if a_0.min(a_1) > depth_max_m {
                continue;
            }
            let (e0, e1) = (PI + 2.0 * l0.arg(), PI + 2.0 * l1.arg());
            let (w0, w1) = (wpair[0], wpair[1]);
            for k in 0..=kmax {
                let kk = 2.0 * PI * k as f64;
                let n0 = 60.0 * w0 / (teeth * (e0 + kk));
                let n1 = 60.0 * w1 / (teeth * (e1 + kk));
                let (lo, hi) = if n0 <= n1 { (n0, n1) } else { (n1, n0) };
                if hi < nmin || lo > nmax || !(hi - lo).is_finite() {
                    continue;
                }
                let start = sorted.partition_point(|&x| x < lo);
                let end = sorted.partition_point(|&x| x <= hi);
                for (s, &n) in sorted.iter().enumerate().take(end).skip(start) {
                    let t = if hi > lo { (n - n0) / (n1 - n0) } else { 0.0 };
                    let a = a_0 + t * (a_1 - a_0);
                    let w = w0 + t * (w1 - w0);
                    let slot = &mut best[order[s]];
                    if a <= depth_max_m && slot.is_none_or(|p| a < p.a_lim_m) {
                        *slot = Some(ZoaPoint {
                            a_lim_m: a,
                            chatter_hz: w / (2.0 * PI),
                        });
                    }
                }
            }
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stability::cut::MillingMode;
    use crate::stability::structure::ModalParameters;

    /// 1-DOF slotting: A₀_xx = −N K_rc / 4, so a_lim = 2/(N K_rc (−Re G)) with
    /// max(−Re G) = 1/(4kζ(1+ζ)) at r = 1 + ζ: the lowest point of the lobes is
    /// a_min = 8kζ(1+ζ)/(N K_rc) (Altintas Eq. 3.29 in this case), at every lobe.
    #[test]
    fn one_dof_slotting_minimum_in_closed_form() {
        let k = 1.34e6;
        let zeta = 0.011;
        let s = ToolPointStructure::from_modes(&[ModalParameters::new(922.0, zeta, k)], &[], &[])
            .unwrap();
        let cut = Cut {
            teeth: 2,
            radial_immersion: 1.0,
            mode: MillingMode::Down,
            k_tc: 6e8,
            k_rc: 2e8,
            k_ac: 0.0,
            ..Cut::default()
        };
        let rpm: Vec<f64> = (0..4001).map(|i| 5000.0 + 5.0 * i as f64).collect();
        let lobes = zoa_lobes(&s, &cut, &rpm, 1.0).unwrap();
        let amin = lobes
            .iter()
            .flatten()
            .map(|p| p.a_lim_m)
            .fold(f64::INFINITY, f64::min);
        let expect = 8.0 * k * zeta * (1.0 + zeta) / (2.0 * 2e8);
        assert!((amin - expect).abs() < 1e-3 * expect, "{amin} vs {expect}");
        // Chatter above the natural frequency everywhere (Re G < 0 needs r > 1).
        assert!(lobes.iter().flatten().all(|p| p.chatter_hz > 922.0));
    }
}
