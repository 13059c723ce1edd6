//! The specific-force (directional factor) matrix H(t) of the regenerative force
//! F = a_p H(t) [y(t) − y(t − τ)] (MILLING.md Secs. 1-3).
//!
//! A tooth at immersion φ (from +y_F toward +x_F) with radial unit vector
//! r = (sin φ, cos φ) cuts the dynamic chip Δh = r · [u(t) − u(t − τ)] and makes
//! F_x = −F_t cos φ − F_r sin φ, F_y = F_t sin φ − F_r cos φ, F_z = F_a with
//! F_· = K_·c Δh per unit height: per unit chip and height the force is d(φ) = f(φ) rᵀ,
//! f = (−K_tc cos φ − K_rc sin φ, K_tc sin φ − K_rc cos φ, K_ac) (3×2, feed frame).
//! H sums d over the teeth in the cut (screen φ mod 2π ∈ [φ_st, φ_ex]) and, with a
//! helix, integrates it along the flute, φ_j(z) = φ + 2πj/N − (2 tan β / D) z, over
//! z ∈ [0, a_p]: H = Σ_j [E(φ_j) − E(φ_j − κ a_p)] / (κ a_p) with E the cumulative
//! integral of the screened d and κ = 2 tan β / D. Everything is in closed form (the
//! antiderivatives of sin², sin cos, cos², sin, cos), so the helix is exact, not sliced.
//! Rotated to the machine frame by the feed angle ψ: H_O = R₃(ψ) H_F R₂(ψ)ᵀ.

use super::cut::Cut;
use nalgebra::{Matrix2, Matrix3, Matrix3x2};
use std::f64::consts::PI;

/// A 3×2 force matrix: force (x, y, z) per unit displacement (x, y).
pub type ForceMatrix = Matrix3x2<f64>;

const TWO_PI: f64 = 2.0 * PI;
/// Angular tolerance of the closed screen [φ_st, φ_ex] at sampled angles (rad).
const SCREEN_TOL: f64 = 1e-9;
/// Below this helix lag κ a_p (rad) the flute is treated as straight.
const STRAIGHT_LAG: f64 = 1e-9;

/// Which value of H at a sampled angle where a tooth enters or leaves the cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// The closed screen [φ_st, φ_ex] (both teeth counted at a switching angle).
    Closed,
    /// The limit from later times (t → t⁺): a tooth at φ_ex has left.
    Above,
    /// The limit from earlier times (t → t⁻): a tooth at φ_st has not entered.
    Below,
}

/// The specific-force matrix of one cut.
#[derive(Debug, Clone)]
pub struct SpecificForce {
    teeth: usize,
    phi_st: f64,
    phi_ex: f64,
    kt: f64,
    kr: f64,
    ka: f64,
    rot3: Matrix3<f64>,
    rot2t: Matrix2<f64>,
    helix_lag: f64,
    /// E over one revolution of one tooth, ∫ screened d (feed frame).
    period: ForceMatrix,
    /// ∫₀^{2π} e(χ) dχ (feed frame), for the second cumulative integral.
    period2: ForceMatrix,
}

impl SpecificForce {
    /// The specific force of `cut` (assumed validated).
    pub fn new(cut: &Cut) -> Self {
        let (phi_st, phi_ex) = cut.entry_exit_rad();
        let psi = cut.feed_angle_deg.to_radians();
        let (s, c) = psi.sin_cos();
        let rot3 = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let rot2t = Matrix2::new(c, s, -s, c);
        let mut f = SpecificForce {
            teeth: cut.teeth,
            phi_st,
            phi_ex,
            kt: cut.k_tc,
            kr: cut.k_rc,
            ka: cut.k_ac,
            rot3,
            rot2t,
            helix_lag: cut.helix_lag_per_m(),
            period: ForceMatrix::zeros(),
            period2: ForceMatrix::zeros(),
        };
        f.period = f.f1(phi_ex) - f.f1(phi_st);
        f.period2 = f.partial2(TWO_PI);
        f
    }

    /// Number of teeth.
    pub fn teeth(&self) -> usize {
        self.teeth
    }

    /// d(φ) per unit chip and unit height, feed frame, unscreened.
    pub fn density(&self, phi: f64) -> ForceMatrix {
        let (s, c) = phi.sin_cos();
        let fx = -self.kt * c - self.kr * s;
        let fy = self.kt * s - self.kr * c;
        ForceMatrix::new(fx * s, fx * c, fy * s, fy * c, self.ka * s, self.ka * c)
    }

    /// An antiderivative of d(φ).
    fn f1(&self, phi: f64) -> ForceMatrix {
        let (s, c) = phi.sin_cos();
        let s2 = (2.0 * phi).sin();
        let (kt, kr, ka) = (self.kt, self.kr, self.ka);
        let ss = phi / 2.0 - s2 / 4.0; // ∫ sin²
        let cc = phi / 2.0 + s2 / 4.0; // ∫ cos²
        let sc = s * s / 2.0; // ∫ sin cos
        ForceMatrix::new(
            -kt * sc - kr * ss,
            -kt * cc - kr * sc,
            kt * ss - kr * sc,
            kt * sc - kr * cc,
            -ka * c,
            ka * s,
        )
    }

    /// An antiderivative of [`Self::f1`].
    fn f2(&self, phi: f64) -> ForceMatrix {
        let (s, c) = phi.sin_cos();
        let s2 = (2.0 * phi).sin();
        let c2 = (2.0 * phi).cos();
        let (kt, kr, ka) = (self.kt, self.kr, self.ka);
        let iss = phi * phi / 4.0 + c2 / 8.0; // ∫∫ sin²
        let icc = phi * phi / 4.0 - c2 / 8.0; // ∫∫ cos²
        let isc = phi / 4.0 - s2 / 8.0; // ∫∫ sin cos
        ForceMatrix::new(
            -kt * isc - kr * iss,
            -kt * icc - kr * isc,
            kt * iss - kr * isc,
            kt * isc - kr * icc,
            -ka * s,
            -ka * c,
        )
    }

    /// e(χ) = ∫₀^χ g d for χ ∈ [0, 2π] (g the screen).
    fn partial(&self, chi: f64) -> ForceMatrix {
        if chi <= self.phi_st {
            ForceMatrix::zeros()
        } else {
            self.f1(chi.min(self.phi_ex)) - self.f1(self.phi_st)
        }
    }

    /// ε₂(χ) = ∫₀^χ e for χ ∈ [0, 2π].
    fn partial2(&self, chi: f64) -> ForceMatrix {
        if chi <= self.phi_st {
            return ForceMatrix::zeros();
        }
        let x = chi.min(self.phi_ex);
        let inside = self.f2(x) - self.f2(self.phi_st) - self.f1(self.phi_st) * (x - self.phi_st);
        if chi <= self.phi_ex {
            inside
        } else {
            inside + self.period * (chi - self.phi_ex)
        }
    }

    /// E(ψ) = ∫₀^ψ g d for any ψ (feed frame), by whole revolutions plus a remainder.
    fn cumulative(&self, psi: f64) -> ForceMatrix {
        let q = (psi / TWO_PI).floor();
        let chi = psi - TWO_PI * q;
        self.period * q + self.partial(chi)
    }

    /// E₂(ψ) = ∫₀^ψ E (feed frame).
    fn cumulative2(&self, psi: f64) -> ForceMatrix {
        let q = (psi / TWO_PI).floor();
        let chi = psi - TWO_PI * q;
        self.period * (PI * q * (q - 1.0) + q * chi) + self.period2 * q + self.partial2(chi)
    }

    /// Whether a tooth at `phi` is in the screen: the closed [φ_st, φ_ex] for
    /// [`Limit::Closed`], [φ_st, φ_ex) for the limit from above (t → t⁺) and
    /// (φ_st, φ_ex] from below, within a tolerance of 1e-9 rad at sampled angles.
    pub fn in_cut(&self, phi: f64, limit: Limit) -> bool {
        let mut chi = phi.rem_euclid(TWO_PI);
        if chi > TWO_PI - SCREEN_TOL {
            chi -= TWO_PI;
        }
        let (st, ex) = (self.phi_st, self.phi_ex);
        match limit {
            Limit::Closed => chi >= st - SCREEN_TOL && chi <= ex + SCREEN_TOL,
            Limit::Above => chi >= st - SCREEN_TOL && chi < ex - SCREEN_TOL,
            Limit::Below => chi > st + SCREEN_TOL && chi <= ex + SCREEN_TOL,
        }
    }

    /// From the feed frame to the machine frame: R₃ m R₂ᵀ.
    fn to_machine(&self, m: ForceMatrix) -> ForceMatrix {
        self.rot3 * m * self.rot2t
    }

    /// The average of H over a tooth period per unit depth, A₀ = (N / 2π) ∫ d over
    /// [φ_st, φ_ex] (machine frame); the helix does not change it.
    pub fn average_per_depth(&self) -> ForceMatrix {
        self.to_machine(self.period * (self.teeth as f64 / TWO_PI))
    }

    fn tooth_angle(&self, phi: f64, j: usize) -> f64 {
        phi + TWO_PI * j as f64 / self.teeth as f64
    }

    /// H at the spindle angle `phi` (tooth 0 at φ) for the axial depth `depth` (the force
    /// per unit displacement, N/m; machine frame). Straight flutes: depth Σ g d(φ_j),
    /// screen closed; helix: the exact integral along the flute.
    pub fn at(&self, phi: f64, depth: f64) -> ForceMatrix {
        self.at_limit(phi, depth, Limit::Closed)
    }

    /// H at `phi` as [`Self::at`], the straight-flute screen taken as the one-sided
    /// `limit` (H jumps where a tooth enters or leaves; with a helix it is continuous).
    pub fn at_limit(&self, phi: f64, depth: f64, limit: Limit) -> ForceMatrix {
        let lag = self.helix_lag * depth;
        let mut sum = ForceMatrix::zeros();
        if lag.abs() < STRAIGHT_LAG {
            for j in 0..self.teeth {
                let pj = self.tooth_angle(phi, j);
                if self.in_cut(pj, limit) {
                    sum += self.density(pj);
                }
            }
            sum *= depth;
        } else {
            for j in 0..self.teeth {
                let pj = self.tooth_angle(phi, j);
                sum += self.cumulative(pj) - self.cumulative(pj - lag);
            }
            sum /= self.helix_lag;
        }
        self.to_machine(sum)
    }

    /// The average of H over the spindle angles [phi0, phi1] (machine frame), exact.
    pub fn step_average(&self, phi0: f64, phi1: f64, depth: f64) -> ForceMatrix {
        let lag = self.helix_lag * depth;
        let dphi = phi1 - phi0;
        let mut sum = ForceMatrix::zeros();
        if lag.abs() < STRAIGHT_LAG {
            for j in 0..self.teeth {
                sum += self.cumulative(self.tooth_angle(phi1, j))
                    - self.cumulative(self.tooth_angle(phi0, j));
            }
            sum *= depth / dphi;
        } else {
            for j in 0..self.teeth {
                let (p0, p1) = (self.tooth_angle(phi0, j), self.tooth_angle(phi1, j));
                sum += self.cumulative2(p1) - self.cumulative2(p0) - self.cumulative2(p1 - lag)
                    + self.cumulative2(p0 - lag);
            }
            sum /= self.helix_lag * dphi;
        }
        self.to_machine(sum)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stability::cut::MillingMode;

    fn cut(ae: f64, mode: MillingMode) -> Cut {
        Cut {
            teeth: 3,
            radial_immersion: ae,
            mode,
            k_tc: 6e8,
            k_rc: 2e8,
            k_ac: 1e8,
            ..Cut::default()
        }
    }

    /// Altintas & Budak (1995), Altintas (2012) Eq. (3.20): the average directional
    /// factors α_xx = ½[cos 2φ − 2K_r φ + K_r sin 2φ], α_xy = ½[−sin 2φ − 2φ + K_r cos 2φ],
    /// α_yx = ½[−sin 2φ + 2φ + K_r cos 2φ], α_yy = ½[−cos 2φ − 2K_r φ − K_r sin 2φ]
    /// between φ_st and φ_ex, K_r = K_rc/K_tc, and F = ½ a K_t (N/2π) [α] Δ.
    #[test]
    fn average_matches_altintas_budak_closed_form() {
        for (ae, mode) in [
            (1.0, MillingMode::Down),
            (0.5, MillingMode::Down),
            (0.5, MillingMode::Up),
            (0.1, MillingMode::Down),
            (0.05, MillingMode::Up),
            (0.73, MillingMode::Up),
        ] {
            let c = cut(ae, mode);
            let f = SpecificForce::new(&c);
            let (st, ex) = c.entry_exit_rad();
            let kr = c.k_rc / c.k_tc;
            let ev = |g: &dyn Fn(f64) -> f64| 0.5 * (g(ex) - g(st));
            let axx = ev(&|p| (2.0 * p).cos() - 2.0 * kr * p + kr * (2.0 * p).sin());
            let axy = ev(&|p| -(2.0 * p).sin() - 2.0 * p + kr * (2.0 * p).cos());
            let ayx = ev(&|p| -(2.0 * p).sin() + 2.0 * p + kr * (2.0 * p).cos());
            let ayy = ev(&|p| -(2.0 * p).cos() - 2.0 * kr * p - kr * (2.0 * p).sin());
            let s = 0.5 * c.k_tc * c.teeth as f64 / (2.0 * PI);
            let a0 = f.average_per_depth();
            let expect = [[axx, axy], [ayx, ayy]];
            for i in 0..2 {
                for j in 0..2 {
                    assert!(
                        (a0[(i, j)] - s * expect[i][j]).abs() < 1e-9 * s,
                        "a_e/D {ae} {mode:?} [{i}{j}]: {} vs {}",
                        a0[(i, j)],
                        s * expect[i][j]
                    );
                }
            }
            // z row: (N/2π) K_ac [−cos φ, sin φ] between φ_st and φ_ex.
            let n2 = c.teeth as f64 / (2.0 * PI);
            assert!((a0[(2, 0)] - n2 * c.k_ac * (st.cos() - ex.cos())).abs() < 1e-6);
            assert!((a0[(2, 1)] - n2 * c.k_ac * (ex.sin() - st.sin())).abs() < 1e-6);
        }
    }

    /// The time average of the sampled H (straight and helical flutes, by a fine
    /// midpoint rule over one tooth period) equals depth × A₀; the exact step average
    /// equals a fine midpoint rule over the step.
    #[test]
    fn sampled_and_step_averages_agree_with_quadrature() {
        for helix in [0.0, 30.0] {
            let c = Cut {
                helix_deg: helix,
                diameter_m: 0.01,
                ..cut(0.3, MillingMode::Down)
            };
            let f = SpecificForce::new(&c);
            let depth = 4e-3;
            let pitch = TWO_PI / c.teeth as f64;
            let k = 200_000;
            let mut avg = ForceMatrix::zeros();
            for i in 0..k {
                avg += f.at((i as f64 + 0.5) * pitch / k as f64, depth);
            }
            avg /= k as f64;
            let expect = f.average_per_depth() * depth;
            assert!(
                (avg - expect).norm() < 1e-4 * expect.norm(),
                "{avg} vs {expect}"
            );
            for (p0, p1) in [(0.1, 0.3), (2.0, 2.05), (2.5, 3.3), (-0.4, 0.2)] {
                let k = 20_000;
                let mut q = ForceMatrix::zeros();
                for i in 0..k {
                    q += f.at(p0 + (i as f64 + 0.5) * (p1 - p0) / k as f64, depth);
                }
                q /= k as f64;
                let s = f.step_average(p0, p1, depth);
                assert!(
                    (q - s).norm() < 1e-4 * expect.norm().max(s.norm()),
                    "helix {helix} [{p0}, {p1}]: {s} vs {q}"
                );
            }
        }
    }

    /// With a helix, H tends to depth × (straight-flute H) as the depth → 0, and for a
    /// slot with the flute lag equal to the pitch it is constant (the cut is uniform).
    #[test]
    fn helix_limits() {
        let c = Cut {
            helix_deg: 30.0,
            diameter_m: 0.01,
            ..cut(1.0, MillingMode::Down)
        };
        let f = SpecificForce::new(&c);
        let straight = SpecificForce::new(&Cut {
            helix_deg: 0.0,
            ..c
        });
        let d = 1e-7;
        for phi in [0.3, 1.0, 2.0] {
            let h = f.at(phi, d);
            let s = straight.at(phi, d);
            assert!((h - s).norm() < 1e-3 * s.norm(), "{h} {s}");
        }
        let pitch_depth = (TWO_PI / 3.0) / c.helix_lag_per_m();
        let h0 = f.at(0.1, pitch_depth);
        for phi in [0.7, 1.9, 4.0] {
            assert!((f.at(phi, pitch_depth) - h0).norm() < 1e-9 * h0.norm());
        }
        assert!((h0 - f.average_per_depth() * pitch_depth).norm() < 1e-9 * h0.norm());
    }

    /// The feed-frame force is the textbook one: F = d Δu for a unit displacement.
    #[test]
    fn density_and_rotation() {
        let c = Cut {
            feed_angle_deg: 90.0,
            teeth: 1,
            ..cut(1.0, MillingMode::Down)
        };
        let f = SpecificForce::new(&c);
        let phi: f64 = 0.7;
        let d = f.density(phi);
        let h = phi.sin(); // unit Δx_F
        assert!((d[(0, 0)] - h * (-6e8 * phi.cos() - 2e8 * phi.sin())).abs() < 1e-6);
        assert!((d[(1, 0)] - h * (6e8 * phi.sin() - 2e8 * phi.cos())).abs() < 1e-6);
        // With ψ = 90°, x_F = y_O, y_F = −x_O: a unit displacement along y_O is a unit
        // Δx_F, whose force (F_x, F_y)_F is (−F_y, F_x)... in O: (−F_yF, F_xF).
        let hm = f.at(phi, 1.0);
        assert!((hm[(0, 1)] - (-d[(1, 0)])).abs() < 1e-6);
        assert!((hm[(1, 1)] - d[(0, 0)]).abs() < 1e-6);
    }
}
