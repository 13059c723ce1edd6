//! Closed-loop kinematics of the flexible 3-PPRS mechanism (MODEL.md Sec. 1, eq. 11).
//!
//! Independent coordinates q = (q_a, q_f): q_a = (θ_1..3, d_1..3), q_f per link
//! (in-plane, then out-of-plane), links 1, 2, 3. Dependent coordinates: the passive
//! angles φ_i and the platform pose (P, R). Constraints, 9 equations:
//!
//!   H_i = P + R b_i − r_i(L; θ_i, d_i, φ_i, q_f,i) = 0.
//!
//! Dependent velocities v_dep = (φ̇, Ṗ, ω) (ω the platform's angular velocity in {O})
//! satisfy H_dep v_dep + H_ind u = 0, so v_dep = G u with G = −H_dep⁻¹ H_ind, and
//! their accelerations a_dep = G u̇ + γ with γ = −H_dep⁻¹ c(q, u) (eqs. 16–17).

use super::chain::{
    ChainConfig, ChainFrame, ChainKinematics, ChainLayout, S_D, S_MODAL, S_PHI, S_THETA,
};
use super::geometry::Geometry;
use super::lu9::Lu9;
use super::rotation::{rotate, skew};
use super::{ACTUATED, CHAINS, d_index, theta_index};
use crate::error::{Error, Result};
use nalgebra::{Dyn, OMatrix, SMatrix, SVector, U9, UnitQuaternion, Vector3};

/// 9 × 9 matrices of the constraint system.
pub type Mat9 = SMatrix<f64, 9, 9>;
/// 9-vectors of the constraint system.
pub type Vec9 = SVector<f64, 9>;
/// 9 × n_u matrices (dependent rates per independent speed).
pub type Mat9xN = OMatrix<f64, U9, Dyn>;

/// Newton iterations allowed in forward kinematics.
const FK_MAX_ITERATIONS: usize = 60;
/// Converged when the Newton update is below this (m and rad).
const FK_ACCEPT_STEP: f64 = 1e-9;
/// A pivot ratio below this marks a singular configuration.
const SINGULAR_PIVOT_RATIO: f64 = 1e-9;

/// The dependent coordinates: passive angles and platform pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DependentState {
    /// Passive revolute angles φ_i (rad).
    pub phi: [f64; 3],
    /// Platform centre P in {O} (m).
    pub position: Vector3<f64>,
    /// Platform orientation R.
    pub orientation: UnitQuaternion<f64>,
}

/// The mechanism with a given layout of modal coordinates and shape tip values.
#[derive(Debug, Clone)]
pub struct Mechanism {
    /// Geometry.
    pub geometry: Geometry,
    /// Shapes per link and direction.
    pub layout: ChainLayout,
    /// Basis values at the tip, f(L) = (1, L, φ_m(L), ψ_m(L)).
    pub tip_basis: Vec<f64>,
}

impl Mechanism {
    /// A mechanism whose links have shapes with tip values `tip_in` (in-plane φ_m(L))
    /// and `tip_out` (out-of-plane ψ_m(L)).
    pub fn new(geometry: Geometry, tip_in: &[f64], tip_out: &[f64]) -> Self {
        let layout = ChainLayout {
            p_in: tip_in.len(),
            p_out: tip_out.len(),
        };
        let mut tip_basis = vec![1.0, geometry.link_length];
        tip_basis.extend_from_slice(tip_in);
        tip_basis.extend_from_slice(tip_out);
        Mechanism {
            geometry,
            layout,
            tip_basis,
        }
    }

    /// A mechanism with rigid links (no modal coordinates).
    pub fn rigid(geometry: Geometry) -> Self {
        Mechanism::new(geometry, &[], &[])
    }

    /// Number of independent coordinates n_u = 6 + 3 (p_in + p_out).
    pub fn independent(&self) -> usize {
        ACTUATED + CHAINS * self.layout.modal()
    }

    /// Index of link i's first modal coordinate in q.
    pub fn modal_offset(&self, i: usize) -> usize {
        ACTUATED + i * self.layout.modal()
    }

    /// Configuration of chain i.
    pub fn chain_config<'a>(&self, q: &'a [f64], i: usize, phi: f64) -> ChainConfig<'a> {
        let o = self.modal_offset(i);
        let p_in = self.layout.p_in;
        ChainConfig {
            theta: q[theta_index(i)],
            d: q[d_index(i)],
            phi,
            q_in: &q[o..o + p_in],
            q_out: &q[o + p_in..o + self.layout.modal()],
        }
    }

    /// The basis expansion of chain i.
    pub fn chain<'a>(&self, q: &'a [f64], i: usize, phi: f64) -> ChainKinematics<'a> {
        ChainKinematics::new(
            self.layout,
            self.geometry.base_radius,
            self.chain_config(q, i, phi),
        )
    }

    /// [`Mechanism::chain`] in the frame of chain i at (q, `dep`), from [`Mechanism::frames`].
    pub fn chain_in<'a>(
        &self,
        q: &'a [f64],
        dep: &DependentState,
        frames: &[ChainFrame; CHAINS],
        i: usize,
    ) -> ChainKinematics<'a> {
        ChainKinematics {
            layout: self.layout,
            frame: frames[i],
            config: self.chain_config(q, i, dep.phi[i]),
            base_radius: self.geometry.base_radius,
        }
    }

    /// The frames of the three chains at (θ_i, φ_i): computed once per configuration and
    /// shared by the velocity map, the link blocks and the force part of eq. (18).
    pub fn frames(&self, q: &[f64], dep: &DependentState) -> [ChainFrame; CHAINS] {
        std::array::from_fn(|i| ChainFrame::new(q[theta_index(i)], dep.phi[i]))
    }

    /// Deflections at the tip, (w_in(L), w_out(L)), of link i.
    fn tip_deflection(&self, q: &[f64], i: usize) -> (f64, f64) {
        let o = self.modal_offset(i);
        let p_in = self.layout.p_in;
        let t = &self.tip_basis[2..];
        let w_in = (0..p_in).map(|m| t[m] * q[o + m]).sum();
        let w_out = (p_in..self.layout.modal()).map(|m| t[m] * q[o + m]).sum();
        (w_in, w_out)
    }

    /// Tip r_i(L) of link i and its frame: r(L) = C + L u + w_in(L) n_in + w_out(L) e_t.
    fn tip(&self, q: &[f64], i: usize, phi: f64) -> (Vector3<f64>, ChainFrame, f64, f64) {
        self.tip_in(q, i, ChainFrame::new(q[theta_index(i)], phi))
    }

    /// [`Mechanism::tip`] in a given frame of chain i.
    fn tip_in(&self, q: &[f64], i: usize, f: ChainFrame) -> (Vector3<f64>, ChainFrame, f64, f64) {
        let (w_in, w_out) = self.tip_deflection(q, i);
        let c = self.geometry.base_radius * f.er + q[d_index(i)] * Vector3::z();
        let r = c + self.geometry.link_length * f.u + w_in * f.n_in + w_out * f.et;
        (r, f, w_in, w_out)
    }

    /// The residual of the rigid constraints (eq. 11 with q_f = 0) at a solution of the
    /// flexible ones with the chain frames `frames` there: the tip deflections
    /// w_in(L) n_in + w_out(L) e_t.
    pub fn rigid_residual(&self, q: &[f64], frames: &[ChainFrame; CHAINS]) -> Vec9 {
        let mut h = Vec9::zeros();
        for (i, f) in frames.iter().enumerate() {
            let (w_in, w_out) = self.tip_deflection(q, i);
            h.fixed_rows_mut::<3>(3 * i)
                .copy_from(&(w_in * f.n_in + w_out * f.et));
        }
        h
    }

    /// Tip r_i(L) of link i.
    pub fn link_tip(&self, q: &[f64], i: usize, phi: f64) -> Vector3<f64> {
        self.tip(q, i, phi).0
    }

    /// ∂r_i(L)/∂s_j for every local coordinate j of chain i (n_s columns):
    /// θ: (R_b − L cos φ + w_in sin φ) e_t − w_out e_r;  d: e_z;  φ: L n_in − w_in u;
    /// q_in,m: φ_m(L) n_in;  q_out,m: ψ_m(L) e_t.
    pub fn link_tip_jacobian(&self, q: &[f64], i: usize, phi: f64, out: &mut [Vector3<f64>]) {
        self.link_tip_jacobian_in(q, i, ChainFrame::new(q[theta_index(i)], phi), out);
    }

    /// [`Mechanism::link_tip_jacobian`] in a given frame of chain i.
    fn link_tip_jacobian_in(&self, q: &[f64], i: usize, f: ChainFrame, out: &mut [Vector3<f64>]) {
        let (_, f, w_in, w_out) = self.tip_in(q, i, f);
        let l = self.geometry.link_length;
        out[S_THETA] =
            (self.geometry.base_radius - l * f.cphi + w_in * f.sphi) * f.et - w_out * f.er;
        out[S_D] = Vector3::z();
        out[S_PHI] = l * f.n_in - w_in * f.u;
        let p_in = self.layout.p_in;
        let t = &self.tip_basis[2..];
        for m in 0..self.layout.modal() {
            out[S_MODAL + m] = t[m] * if m < p_in { f.n_in } else { f.et };
        }
    }

    /// Spherical joint i in {O}: P + R b_i.
    pub fn platform_joint(&self, dep: &DependentState, i: usize) -> Vector3<f64> {
        dep.position + dep.orientation * self.geometry.joint_in_platform(i)
    }

    /// Tooltip in {O}: P + R (0, 0, −L_tool).
    pub fn tooltip(&self, dep: &DependentState) -> Vector3<f64> {
        dep.position + dep.orientation * self.geometry.tool_in_platform()
    }

    /// Constraint residual H (eq. 11).
    pub fn residual(&self, q: &[f64], dep: &DependentState) -> Vec9 {
        self.residual_and_jacobian(q, dep).0
    }

    /// H and H_dep = ∂H/∂(φ, P, rotation vector) in one pass.
    pub fn residual_and_jacobian(&self, q: &[f64], dep: &DependentState) -> (Vec9, Mat9) {
        let mut h = Vec9::zeros();
        let mut m = Mat9::zeros();
        let l = self.geometry.link_length;
        for i in 0..CHAINS {
            let (r, f, w_in, _) = self.tip(q, i, dep.phi[i]);
            let rb = dep.orientation * self.geometry.joint_in_platform(i);
            h.fixed_rows_mut::<3>(3 * i)
                .copy_from(&(dep.position + rb - r));
            m.fixed_view_mut::<3, 1>(3 * i, i)
                .copy_from(&(w_in * f.u - l * f.n_in));
            m.fixed_view_mut::<3, 3>(3 * i, 3)
                .copy_from(&nalgebra::Matrix3::identity());
            m.fixed_view_mut::<3, 3>(3 * i, 6).copy_from(&(-skew(&rb)));
        }
        (h, m)
    }

    /// H_dep = ∂H/∂(φ, P, rotation vector) at the current state.
    pub fn dependent_jacobian(&self, q: &[f64], dep: &DependentState) -> Mat9 {
        self.residual_and_jacobian(q, dep).1
    }

    /// H_ind = ∂H/∂q (9 × n_u).
    pub fn independent_jacobian(&self, q: &[f64], dep: &DependentState, out: &mut Mat9xN) {
        out.fill(0.0);
        let mut col = [Vector3::zeros(); S_MODAL + 2 * crate::link::shape_set::MAX_MODES];
        for i in 0..CHAINS {
            self.link_tip_jacobian(q, i, dep.phi[i], &mut col);
            let rows = 3 * i;
            out.fixed_view_mut::<3, 1>(rows, theta_index(i))
                .copy_from(&(-col[S_THETA]));
            out.fixed_view_mut::<3, 1>(rows, d_index(i))
                .copy_from(&(-col[S_D]));
            let o = self.modal_offset(i);
            for m in 0..self.layout.modal() {
                out.fixed_view_mut::<3, 1>(rows, o + m)
                    .copy_from(&(-col[S_MODAL + m]));
            }
        }
    }

    /// LU of H_dep, or an error if the configuration is singular.
    pub fn factor_dependent(&self, q: &[f64], dep: &DependentState) -> Result<Lu9> {
        checked_lu(self.dependent_jacobian(q, dep), q)
    }

    /// Forward kinematics: solves H(q, z) = 0 for the dependent coordinates by Newton's
    /// method, starting from (and updating) `dep`. Returns the number of iterations.
    pub fn forward(&self, q: &[f64], dep: &mut DependentState) -> Result<usize> {
        self.forward_factored(q, dep).map(|(it, _)| it)
    }

    /// [`Mechanism::forward`], also returning the LU of H_dep from the last iteration
    /// (taken at most an accepted update of 1e-9 away from the solution, so it serves
    /// the velocity map to round-off).
    /// On failure `dep` is left as it was: a failed evaluation never moves the warm start.
    pub fn forward_factored(&self, q: &[f64], dep: &mut DependentState) -> Result<(usize, Lu9)> {
        if let Some((k, v)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(Error::Kinematics(format!(
                "non-finite coordinate q[{k}] = {v} in forward kinematics"
            )));
        }
        let start = *dep;
        let solved = self.newton_forward(q, dep);
        if solved.is_err() {
            *dep = start;
        }
        solved
    }

    /// The Newton iteration of [`Mechanism::forward_factored`] from `dep`.
    fn newton_forward(&self, q: &[f64], dep: &mut DependentState) -> Result<(usize, Lu9)> {
        for it in 1..=FK_MAX_ITERATIONS {
            let (h, m) = self.residual_and_jacobian(q, dep);
            let lu = checked_lu(m, q)?;
            let delta = lu.solve(&(-h)).ok_or_else(|| {
                Error::Kinematics("singular constraint Jacobian in forward kinematics".into())
            })?;
            // A NaN update is a failure, never a converged one (`amax` skips NaN).
            if delta.iter().any(|v| !v.is_finite()) {
                return Err(Error::Kinematics(format!(
                    "non-finite Newton update in forward kinematics at q_a = {:?}",
                    &q[..ACTUATED]
                )));
            }
            // Damp large steps (far from the solution the Newton step can overshoot).
            let size = delta.amax();
            let scale = (0.2 / size).min(1.0);
            self.displace(dep, &(delta * scale));
            // Newton converges quadratically: after an update of δ ≤ 1e-9 the remaining
            // error is of order δ²/L ≈ 1e-18.
            if scale == 1.0 && size < FK_ACCEPT_STEP {
                return Ok((it, lu));
            }
        }
        let res = self.residual(q, dep).amax();
        Err(Error::Kinematics(format!(
            "forward kinematics did not converge at q_a = {:?} (residual {res:.3e} m): \
             the pose is unreachable or the start is too far from it",
            &q[..ACTUATED]
        )))
    }

    /// Moves the dependent coordinates by δ = (Δφ, ΔP, rotation vector in {O}).
    pub fn displace(&self, dep: &mut DependentState, delta: &Vec9) {
        for i in 0..CHAINS {
            dep.phi[i] += delta[i];
        }
        dep.position += Vector3::new(delta[3], delta[4], delta[5]);
        dep.orientation = rotate(
            &dep.orientation,
            &Vector3::new(delta[6], delta[7], delta[8]),
        );
    }

    /// A starting guess for forward kinematics at q_a: a level platform centred between
    /// the link tips of links at the angle that would centre it.
    pub fn initial_guess(&self, q: &[f64]) -> DependentState {
        let g = &self.geometry;
        let c = ((g.base_radius - g.platform_radius) / g.link_length).clamp(-0.95, 0.95);
        let phi0 = c.acos();
        let mut p = Vector3::zeros();
        for i in 0..CHAINS {
            let rigid = ChainKinematics::new(
                ChainLayout { p_in: 0, p_out: 0 },
                g.base_radius,
                ChainConfig {
                    theta: q[theta_index(i)],
                    d: q[d_index(i)],
                    phi: phi0,
                    q_in: &[],
                    q_out: &[],
                },
            );
            let mut r = [Vector3::zeros(); 2];
            rigid.position_basis(&mut r);
            p += (r[0] + g.link_length * r[1]) / CHAINS as f64;
        }
        DependentState {
            phi: [phi0; 3],
            position: p,
            orientation: UnitQuaternion::identity(),
        }
    }

    /// Forward kinematics from the default initial guess.
    pub fn forward_from_guess(&self, q: &[f64]) -> Result<DependentState> {
        let mut dep = self.initial_guess(q);
        self.forward(q, &mut dep)?;
        Ok(dep)
    }

    /// Dependent velocities per independent speed, G = −H_dep⁻¹ H_ind (9 × n_u), and the
    /// LU of H_dep (for the acceleration terms).
    pub fn velocity_map(&self, q: &[f64], dep: &DependentState, g: &mut Mat9xN) -> Result<Lu9> {
        let lu = self.factor_dependent(q, dep)?;
        self.velocity_map_with(&lu, q, &self.frames(q, dep), g)?;
        Ok(lu)
    }

    /// G = −H_dep⁻¹ H_ind (eq. 16) with a given LU of H_dep and the chain frames at the
    /// configuration ([`Mechanism::frames`]). H_ind is block sparse (chain i's
    /// coordinates only enter rows 3i..3i+3), so G's columns are combinations of three
    /// columns of H_dep⁻¹.
    pub fn velocity_map_with(
        &self,
        lu: &Lu9,
        q: &[f64],
        frames: &[ChainFrame; CHAINS],
        g: &mut Mat9xN,
    ) -> Result<()> {
        let hinv = lu
            .inverse()
            .ok_or_else(|| Error::Kinematics("singular constraint Jacobian".into()))?;
        let mut col = [Vector3::zeros(); S_MODAL + 2 * crate::link::shape_set::MAX_MODES];
        let gs = g.as_mut_slice();
        for i in 0..CHAINS {
            self.link_tip_jacobian_in(q, i, frames[i], &mut col);
            let o = self.modal_offset(i);
            let cols = [(theta_index(i), S_THETA), (d_index(i), S_D)]
                .into_iter()
                .chain((0..self.layout.modal()).map(|m| (o + m, S_MODAL + m)));
            for (c, j) in cols {
                // H_ind[3i + k, c] = −∂r_i/∂s_j[k]  ⇒  G[:, c] = Σ_k H⁻¹[:, 3i + k] ∂r_i/∂s_j[k].
                let v = col[j];
                for r in 0..9 {
                    gs[9 * c + r] =
                        hinv[r][3 * i] * v.x + hinv[r][3 * i + 1] * v.y + hinv[r][3 * i + 2] * v.z;
                }
            }
        }
        Ok(())
    }

    /// The velocity-product part of the constraint acceleration,
    /// c_i = ω × (ω × R b_i) − α_i(L), given the dependent rates v_dep = (φ̇, Ṗ, ω), with
    /// the tip acceleration α(L) of `ChainKinematics::acceleration_basis` in closed form.
    pub fn constraint_bias(
        &self,
        q: &[f64],
        u: &[f64],
        dep: &DependentState,
        v_dep: &Vec9,
    ) -> Vec9 {
        self.constraint_bias_in(&self.frames(q, dep), q, u, dep, v_dep)
    }

    /// [`Mechanism::constraint_bias`] with the chain frames of [`Mechanism::frames`].
    pub fn constraint_bias_in(
        &self,
        frames: &[ChainFrame; CHAINS],
        q: &[f64],
        u: &[f64],
        dep: &DependentState,
        v_dep: &Vec9,
    ) -> Vec9 {
        let omega = Vector3::new(v_dep[6], v_dep[7], v_dep[8]);
        let l = self.geometry.link_length;
        let rbase = self.geometry.base_radius;
        let mut c = Vec9::zeros();
        for (i, frame) in frames.iter().enumerate() {
            let (_, f, w_in, w_out) = self.tip_in(q, i, *frame);
            let (wd_in, wd_out) = self.tip_deflection(u, i);
            let (th, ph) = (u[theta_index(i)], v_dep[i]);
            let n_dot = f.sphi * th * f.et - ph * f.u;
            let n_ddot = 2.0 * f.cphi * ph * th * f.et - f.sphi * th * th * f.er - ph * ph * f.n_in;
            let alpha = -rbase * th * th * f.er
                + l * (2.0 * f.sphi * ph * th * f.et + f.cphi * th * th * f.er - ph * ph * f.u)
                + 2.0 * wd_in * n_dot
                + w_in * n_ddot
                - 2.0 * wd_out * th * f.er
                - w_out * th * th * f.et;
            let rb = dep.orientation * self.geometry.joint_in_platform(i);
            c.fixed_rows_mut::<3>(3 * i)
                .copy_from(&(omega.cross(&omega.cross(&rb)) - alpha));
        }
        c
    }

    /// Local rates ṡ_i = (θ̇_i, ḋ_i, φ̇_i, q̇_f,i) of chain i.
    pub fn local_rates(&self, u: &[f64], i: usize, phi_dot: f64, out: &mut [f64]) {
        out[S_THETA] = u[theta_index(i)];
        out[S_D] = u[d_index(i)];
        out[S_PHI] = phi_dot;
        let o = self.modal_offset(i);
        out[S_MODAL..S_MODAL + self.layout.modal()].copy_from_slice(&u[o..o + self.layout.modal()]);
    }

    /// Inverse kinematics of the rigid mechanism: the actuated coordinates q_a and
    /// passive angles φ that place the platform at (P, R). θ_i is chosen nearest to
    /// `theta_ref[i]` (the carriage angle is periodic).
    pub fn inverse_rigid(
        &self,
        position: &Vector3<f64>,
        orientation: &UnitQuaternion<f64>,
        theta_ref: [f64; 3],
    ) -> Result<([f64; ACTUATED], [f64; 3])> {
        let g = &self.geometry;
        let mut qa = [0.0; ACTUATED];
        let mut phi = [0.0; 3];
        for i in 0..CHAINS {
            let b = position + orientation * g.joint_in_platform(i);
            let rho = b.x.hypot(b.y);
            if rho < 1e-12 {
                return Err(Error::Kinematics(format!(
                    "singular pose: spherical joint {} lies on the machine axis",
                    i + 1
                )));
            }
            let raw = b.y.atan2(b.x);
            let two_pi = 2.0 * std::f64::consts::PI;
            let theta = theta_ref[i]
                + (raw - theta_ref[i] + std::f64::consts::PI).rem_euclid(two_pi)
                - std::f64::consts::PI;
            let c = (g.base_radius - rho) / g.link_length;
            if c.is_nan() || c.abs() > 1.0 {
                return Err(Error::Kinematics(format!(
                    "pose out of reach: spherical joint {} is {rho:.6} m from the axis, \
                     link {} cannot reach it (|cos φ| = {:.4} > 1)",
                    i + 1,
                    i + 1,
                    c.abs()
                )));
            }
            let s = (1.0 - c * c).sqrt();
            phi[i] = s.atan2(c);
            qa[theta_index(i)] = theta;
            qa[d_index(i)] = b.z + g.link_length * s;
        }
        Ok((qa, phi))
    }
}

/// LU of H_dep, or an error if its pivots show a singular configuration.
fn checked_lu(m: Mat9, q: &[f64]) -> Result<Lu9> {
    let lu = Lu9::new(&m);
    let ratio = lu.pivot_ratio();
    if ratio.is_nan() || ratio <= SINGULAR_PIVOT_RATIO {
        return Err(Error::Kinematics(format!(
            "singular configuration at q_a = {:?} (constraint Jacobian pivot ratio {ratio:.3e})",
            &q[..ACTUATED]
        )));
    }
    Ok(lu)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(x: f64) -> f64 {
        x.to_radians()
    }

    fn q_a0() -> Vec<f64> {
        vec![deg(30.0), deg(140.0), deg(280.0), 0.164, 0.163, 0.163]
    }

    fn flexible() -> Mechanism {
        Mechanism::new(Geometry::TABLE1, &[0.0, 0.0], &[1.9, -1.7])
    }

    #[test]
    fn pose_at_q_a0_is_near_level_and_centred() {
        let m = Mechanism::rigid(Geometry::TABLE1);
        let q = q_a0();
        let dep = m.forward_from_guess(&q).unwrap();
        assert!(m.residual(&q, &dep).amax() < 1e-14);
        let p = dep.position;
        assert!(p.x.hypot(p.y) < 2e-3, "centred: {p}");
        let ang = crate::mechanism::rotation::cardan_angles(&dep.orientation);
        // d_1 is 1 mm above d_2, d_3: the platform tilts by under 2°.
        assert!(
            ang[0].abs() < 0.035 && ang[1].abs() < 0.035,
            "near level: {ang:?}"
        );
        for phi in dep.phi {
            assert!((phi - deg(56.34)).abs() < deg(1.0), "phi {phi}");
        }
    }

    #[test]
    fn inverse_and_forward_kinematics_are_inverse_to_round_off() {
        let m = Mechanism::rigid(Geometry::TABLE1);
        let q = q_a0();
        let dep = m.forward_from_guess(&q).unwrap();
        let (qa, phi) = m
            .inverse_rigid(&dep.position, &dep.orientation, [q[0], q[1], q[2]])
            .unwrap();
        for k in 0..6 {
            assert!((qa[k] - q[k]).abs() < 1e-12, "{k}: {} vs {}", qa[k], q[k]);
        }
        for (a, b) in phi.iter().zip(&dep.phi) {
            assert!((a - b).abs() < 1e-12);
        }
        // A displaced, tilted pose: IK, then FK from the default guess.
        let pos = dep.position + Vector3::new(0.004, -0.003, 0.01);
        let rot = UnitQuaternion::from_euler_angles(0.02, -0.015, 0.03);
        let (qa, _) = m.inverse_rigid(&pos, &rot, [q[0], q[1], q[2]]).unwrap();
        let back = m.forward_from_guess(&qa).unwrap();
        assert!((back.position - pos).norm() < 1e-12);
        assert!(back.orientation.angle_to(&rot) < 1e-12);
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let m = flexible();
        let mut q = q_a0();
        q.extend_from_slice(&[
            1e-4, -2e-4, 3e-4, 1e-4, -1e-4, 2e-4, 5e-5, 4e-5, -3e-5, 2e-5, 1e-5, -1e-5,
        ]);
        let dep = m.forward_from_guess(&q).unwrap();
        // H_dep by perturbing φ, P and a rotation vector.
        let hd = m.dependent_jacobian(&q, &dep);
        let h = 1e-7;
        for k in 0..9 {
            let mut delta = Vec9::zeros();
            delta[k] = h;
            let (mut a, mut b) = (dep, dep);
            m.displace(&mut a, &delta);
            m.displace(&mut b, &(-delta));
            let fd = (m.residual(&q, &a) - m.residual(&q, &b)) / (2.0 * h);
            assert!((fd - hd.column(k)).amax() < 1e-7, "H_dep column {k}");
        }
        let n = m.independent();
        let mut hi = Mat9xN::zeros(n);
        m.independent_jacobian(&q, &dep, &mut hi);
        for k in 0..n {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let fd = (m.residual(&qp, &dep) - m.residual(&qm, &dep)) / (2.0 * h);
            assert!((fd - hi.column(k)).amax() < 1e-7, "H_ind column {k}");
        }
    }

    #[test]
    fn velocity_map_and_bias_match_finite_differences_of_forward_kinematics() {
        let m = flexible();
        let mut q = q_a0();
        q.extend_from_slice(&[
            1e-4, -2e-4, 3e-4, 1e-4, -1e-4, 2e-4, 5e-5, 4e-5, -3e-5, 2e-5, 1e-5, -1e-5,
        ]);
        let n = m.independent();
        let u: Vec<f64> = (0..n)
            .map(|k| 0.3 * ((k as f64) * 0.7).sin() * if k < 6 { 1.0 } else { 0.01 })
            .collect();
        let dep = m.forward_from_guess(&q).unwrap();
        let mut g = Mat9xN::zeros(n);
        let lu = m.velocity_map(&q, &dep, &mut g).unwrap();
        let v_dep = &g * nalgebra::DVector::from_column_slice(&u);
        let v_dep = Vec9::from_iterator(v_dep.iter().copied());
        // Path q(t) = q + t u: the dependent coordinates z(t) from FK.
        let z_at = |t: f64| {
            let qt: Vec<f64> = q.iter().zip(&u).map(|(a, b)| a + t * b).collect();
            let mut d = dep;
            m.forward(&qt, &mut d).unwrap();
            d
        };
        let h = 1e-5;
        let (zp, zm) = (z_at(h), z_at(-h));
        for i in 0..3 {
            let fd = (zp.phi[i] - zm.phi[i]) / (2.0 * h);
            assert!((fd - v_dep[i]).abs() < 1e-8, "phi_dot {i}");
        }
        let fd_p = (zp.position - zm.position) / (2.0 * h);
        assert!((fd_p - Vector3::new(v_dep[3], v_dep[4], v_dep[5])).amax() < 1e-8);
        let w = (zp.orientation * zm.orientation.inverse()).scaled_axis() / (2.0 * h);
        assert!((w - Vector3::new(v_dep[6], v_dep[7], v_dep[8])).amax() < 1e-7);
        // Second derivative along the path (u̇ = 0): a_dep = γ = −H_dep⁻¹ c.
        let c = m.constraint_bias(&q, &u, &dep, &v_dep);
        let gamma = lu.solve(&(-c)).unwrap();
        let hh = 1e-4;
        let (zp, z0, zm) = (z_at(hh), dep, z_at(-hh));
        for i in 0..3 {
            let fd = (zp.phi[i] - 2.0 * z0.phi[i] + zm.phi[i]) / (hh * hh);
            assert!(
                (fd - gamma[i]).abs() < 1e-5 * gamma[i].abs().max(1.0),
                "phi_ddot {i}: {fd} vs {}",
                gamma[i]
            );
        }
        let fd_a = (zp.position - 2.0 * z0.position + zm.position) / (hh * hh);
        assert!((fd_a - Vector3::new(gamma[3], gamma[4], gamma[5])).amax() < 1e-5);
    }

    #[test]
    fn unreachable_and_singular_poses_are_errors() {
        let m = Mechanism::rigid(Geometry::TABLE1);
        let q = q_a0();
        let dep = m.forward_from_guess(&q).unwrap();
        // Far outside: the joints cannot be reached.
        let e = m
            .inverse_rigid(
                &(dep.position + Vector3::new(0.5, 0.0, 0.0)),
                &dep.orientation,
                [q[0], q[1], q[2]],
            )
            .unwrap_err();
        assert!(e.to_string().contains("out of reach"), "{e}");
        // Sliders so far apart that no assembly exists.
        let qbad = vec![q[0], q[1], q[2], 0.164, 0.163, 0.9];
        let e = m.forward_from_guess(&qbad).unwrap_err();
        assert!(matches!(e, Error::Kinematics(_)), "{e}");
        let e = m
            .forward_from_guess(&[f64::NAN, q[1], q[2], q[3], q[4], q[5]])
            .unwrap_err();
        assert!(e.to_string().contains("non-finite"), "{e}");
    }
}
