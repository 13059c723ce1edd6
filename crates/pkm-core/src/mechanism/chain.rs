//! Kinematics of one chain: carriage at θ on the base circle, slider at height d, the
//! revolute joint at C with passive angle φ, and the flexible link (MODEL.md Secs. 1–2):
//!
//!   r(x) = C + x u + w_in(x) n_in + w_out(x) e_t,
//!   C = R_b e_r + d e_z,  u = −cos φ e_r − sin φ e_z,  n_in = sin φ e_r − cos φ e_z.
//!
//! Everything is linear in the *shape basis* f(x) = {1, x, φ_1..φ_pin, ψ_1..ψ_pout}:
//! r(x) = Σ_a f_a(x) R_a, ∂r/∂s_j = Σ_a f_a(x) E_aj and the velocity-product part of
//! the acceleration r̈ = Σ_a f_a(x) α_a, for the local coordinates
//! s = (θ, d, φ, q_in, q_out). The link's inertia then reduces to the constant Gram
//! matrix ∫ f_a f_b dx (MODEL.md Sec. 5).

use nalgebra::Vector3;

/// Local coordinate index of θ.
pub const S_THETA: usize = 0;
/// Local coordinate index of d.
pub const S_D: usize = 1;
/// Local coordinate index of φ.
pub const S_PHI: usize = 2;
/// First local modal coordinate (in-plane, then out-of-plane).
pub const S_MODAL: usize = 3;

/// Basis index of the constant function 1.
pub const B_ONE: usize = 0;
/// Basis index of x.
pub const B_X: usize = 1;
/// First shape-function basis index (in-plane, then out-of-plane).
pub const B_SHAPE: usize = 2;

/// Sizes of the local problem of one chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChainLayout {
    /// In-plane shapes p_in.
    pub p_in: usize,
    /// Out-of-plane shapes p_out.
    pub p_out: usize,
}

impl ChainLayout {
    /// Number of local coordinates n_s = 3 + p_in + p_out.
    pub fn coords(&self) -> usize {
        S_MODAL + self.p_in + self.p_out
    }

    /// Number of basis functions n_b = 2 + p_in + p_out.
    pub fn basis(&self) -> usize {
        B_SHAPE + self.p_in + self.p_out
    }

    /// Modal coordinates per link.
    pub fn modal(&self) -> usize {
        self.p_in + self.p_out
    }
}

/// The unit vectors of a chain at (θ, φ).
#[derive(Debug, Clone, Copy)]
pub struct ChainFrame {
    /// e_r(θ), radial.
    pub er: Vector3<f64>,
    /// e_t(θ), tangential (the revolute axis; out-of-plane deflection direction).
    pub et: Vector3<f64>,
    /// u, the undeformed link direction.
    pub u: Vector3<f64>,
    /// n_in, the in-plane deflection direction.
    pub n_in: Vector3<f64>,
    /// cos φ.
    pub cphi: f64,
    /// sin φ.
    pub sphi: f64,
}

impl ChainFrame {
    /// Frame at carriage angle θ and passive angle φ.
    pub fn new(theta: f64, phi: f64) -> Self {
        let (st, ct) = theta.sin_cos();
        let (sphi, cphi) = phi.sin_cos();
        let er = Vector3::new(ct, st, 0.0);
        let et = Vector3::new(-st, ct, 0.0);
        let ez = Vector3::z();
        ChainFrame {
            er,
            et,
            u: -cphi * er - sphi * ez,
            n_in: sphi * er - cphi * ez,
            cphi,
            sphi,
        }
    }
}

/// Configuration of one chain: carriage angle, slider height, passive angle, modal
/// coordinates.
#[derive(Debug, Clone, Copy)]
pub struct ChainConfig<'a> {
    /// θ (rad).
    pub theta: f64,
    /// d (m).
    pub d: f64,
    /// φ (rad).
    pub phi: f64,
    /// In-plane modal coordinates (m).
    pub q_in: &'a [f64],
    /// Out-of-plane modal coordinates (m).
    pub q_out: &'a [f64],
}

/// The shape-basis expansion of one chain at a configuration.
pub struct ChainKinematics<'a> {
    /// Layout.
    pub layout: ChainLayout,
    /// Frame at (θ, φ).
    pub frame: ChainFrame,
    /// Configuration.
    pub config: ChainConfig<'a>,
    /// Base radius R_b.
    pub base_radius: f64,
}

impl<'a> ChainKinematics<'a> {
    /// The expansion for a configuration.
    pub fn new(layout: ChainLayout, base_radius: f64, config: ChainConfig<'a>) -> Self {
        ChainKinematics {
            layout,
            frame: ChainFrame::new(config.theta, config.phi),
            config,
            base_radius,
        }
    }

    /// Position coefficients R_a: r(x) = Σ_a f_a(x) R_a.
    pub fn position_basis(&self, out: &mut [Vector3<f64>]) {
        let f = &self.frame;
        let c = &self.config;
        out[B_ONE] = self.base_radius * f.er + c.d * Vector3::z();
        out[B_X] = f.u;
        for (m, q) in c.q_in.iter().enumerate() {
            out[B_SHAPE + m] = *q * f.n_in;
        }
        for (m, q) in c.q_out.iter().enumerate() {
            out[B_SHAPE + self.layout.p_in + m] = *q * f.et;
        }
    }

    /// Velocity coefficients E_aj (∂r/∂s_j = Σ_a f_a(x) E_aj), row-major `out[a * n_s + j]`.
    pub fn velocity_basis(&self, out: &mut [Vector3<f64>]) {
        let ns = self.layout.coords();
        let p_in = self.layout.p_in;
        let f = &self.frame;
        let c = &self.config;
        out.iter_mut().for_each(|v| *v = Vector3::zeros());
        // θ: R_b e_t − x cos φ e_t + w_in sin φ e_t − w_out e_r.
        out[B_ONE * ns + S_THETA] = self.base_radius * f.et;
        out[B_X * ns + S_THETA] = -f.cphi * f.et;
        // d: e_z.
        out[B_ONE * ns + S_D] = Vector3::z();
        // φ: x n_in − w_in u.
        out[B_X * ns + S_PHI] = f.n_in;
        for (m, q) in c.q_in.iter().enumerate() {
            let a = B_SHAPE + m;
            out[a * ns + S_THETA] = *q * f.sphi * f.et;
            out[a * ns + S_PHI] = -*q * f.u;
            out[a * ns + S_MODAL + m] = f.n_in;
        }
        for (m, q) in c.q_out.iter().enumerate() {
            let a = B_SHAPE + p_in + m;
            out[a * ns + S_THETA] = -*q * f.er;
            out[a * ns + S_MODAL + p_in + m] = f.et;
        }
    }

    /// Velocity-product accelerations α_a (r̈ = Σ_a f_a(x) (Σ_j E_aj s̈_j + α_a)) for the
    /// local rates ṡ = (θ̇, ḋ, φ̇, q̇_in, q̇_out).
    pub fn acceleration_basis(&self, rates: &[f64], out: &mut [Vector3<f64>]) {
        let f = &self.frame;
        let c = &self.config;
        let p_in = self.layout.p_in;
        let (th, ph) = (rates[S_THETA], rates[S_PHI]);
        // ṅ_in = sin φ θ̇ e_t − φ̇ u;  n̈_in (products) = 2 cos φ φ̇ θ̇ e_t − sin φ θ̇² e_r − φ̇² n_in.
        let n_dot = f.sphi * th * f.et - ph * f.u;
        let n_ddot = 2.0 * f.cphi * ph * th * f.et - f.sphi * th * th * f.er - ph * ph * f.n_in;
        out[B_ONE] = -self.base_radius * th * th * f.er;
        out[B_X] = 2.0 * f.sphi * ph * th * f.et + f.cphi * th * th * f.er - ph * ph * f.u;
        for m in 0..p_in {
            let (q, qd) = (c.q_in[m], rates[S_MODAL + m]);
            out[B_SHAPE + m] = 2.0 * qd * n_dot + q * n_ddot;
        }
        for m in 0..self.layout.p_out {
            let (q, qd) = (c.q_out[m], rates[S_MODAL + p_in + m]);
            // ė_t = −θ̇ e_r, ë_t (products) = −θ̇² e_t.
            out[B_SHAPE + p_in + m] = -2.0 * qd * th * f.er - q * th * th * f.et;
        }
    }
}

/// Σ_a w_a v_a: evaluates an expansion at a point from the basis values w = f(x).
pub fn combine(weights: &[f64], vectors: &[Vector3<f64>]) -> Vector3<f64> {
    weights
        .iter()
        .zip(vectors)
        .fold(Vector3::zeros(), |acc, (w, v)| acc + *w * v)
}

/// Column j of Σ_a w_a E_aj (row-major E with n_s columns).
pub fn combine_column(weights: &[f64], e: &[Vector3<f64>], ns: usize, j: usize) -> Vector3<f64> {
    weights
        .iter()
        .enumerate()
        .fold(Vector3::zeros(), |acc, (a, w)| acc + *w * e[a * ns + j])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chain with two made-up "shapes" f_2 = sin(x), f_3 = x², f_4 = cos(x) − 1.
    fn basis_values(x: f64) -> [f64; 5] {
        [1.0, x, x.sin(), x * x, x.cos() - 1.0]
    }

    /// The chain of the tests: two in-plane shapes, one out-of-plane, R_b = 0.15, at
    /// s = (θ, d, φ, q_in1, q_in2, q_out1).
    fn chain(s: &[f64; 6]) -> ChainKinematics<'_> {
        ChainKinematics::new(
            ChainLayout { p_in: 2, p_out: 1 },
            0.15,
            ChainConfig {
                theta: s[0],
                d: s[1],
                phi: s[2],
                q_in: &s[3..5],
                q_out: &s[5..6],
            },
        )
    }

    fn position(s: &[f64; 6], x: f64) -> Vector3<f64> {
        let k = chain(s);
        let mut r = [Vector3::zeros(); 5];
        k.position_basis(&mut r);
        combine(&basis_values(x), &r)
    }

    #[test]
    fn velocity_basis_is_the_jacobian_of_the_position() {
        let s = [0.7, 0.16, 0.95, 1e-3, -2e-3, 3e-3];
        let k = chain(&s);
        let mut e = vec![Vector3::zeros(); 5 * 6];
        k.velocity_basis(&mut e);
        for x in [0.0, 0.1, 0.23] {
            for j in 0..6 {
                let h = 1e-6;
                let (mut sp, mut sm) = (s, s);
                sp[j] += h;
                sm[j] -= h;
                let fd = (position(&sp, x) - position(&sm, x)) / (2.0 * h);
                let an = combine_column(&basis_values(x), &e, 6, j);
                assert!((fd - an).norm() < 1e-9, "x={x} j={j}: {fd} vs {an}");
            }
        }
    }

    #[test]
    fn acceleration_basis_is_the_second_derivative_along_a_path() {
        // Along s(t) = s0 + t v: r̈ = Σ_jk ∂²r/∂s_j∂s_k v_j v_k = Σ_a f_a α_a.
        let s0 = [0.7, 0.16, 0.95, 1e-3, -2e-3, 3e-3];
        let v = [2.0, 0.3, -1.5, 0.02, 0.05, -0.03];
        let k = chain(&s0);
        let mut alpha = [Vector3::zeros(); 5];
        k.acceleration_basis(&v, &mut alpha);
        let at = |t: f64| {
            let mut s = s0;
            for j in 0..6 {
                s[j] += t * v[j];
            }
            s
        };
        for x in [0.05, 0.23] {
            let h = 1e-4;
            let fd = (position(&at(h), x) - 2.0 * position(&at(0.0), x) + position(&at(-h), x))
                / (h * h);
            let an = combine(&basis_values(x), &alpha);
            assert!(
                (fd - an).norm() < 1e-6 * an.norm().max(1.0),
                "x={x}: {fd} vs {an}"
            );
        }
    }

    #[test]
    fn frame_is_orthonormal() {
        let f = ChainFrame::new(1.2, 0.8);
        assert!((f.u.norm() - 1.0).abs() < 1e-15 && (f.n_in.norm() - 1.0).abs() < 1e-15);
        assert!(f.u.dot(&f.n_in).abs() < 1e-15 && f.u.dot(&f.et).abs() < 1e-15);
        assert!(f.n_in.dot(&f.et).abs() < 1e-15);
    }
}
