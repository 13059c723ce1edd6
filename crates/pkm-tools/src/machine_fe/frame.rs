//! The 3D frame (beam) element: two nodes with three translations and three small
//! rotations each (12 DOFs), axial, torsional and two bending deformations.
//!
//! Element frame: local x along the element axis (node a → node b), local y and z the
//! principal axes of the section; `axes` holds their components in the global frame as
//! rows (local = `axes` · global). Local DOFs per node: (u_x, u_y, u_z, r_x, r_y, r_z).
//!
//! - axial (u_x) and torsion (r_x): linear elements, EA/h and GJ/h; consistent mass
//!   ρAh/6 [2 1; 1 2] and ρJ_p h/6 [2 1; 1 2];
//! - bending with deflection along y (slope u_y' = r_z) and along z (slope
//!   u_z' = −r_y): Euler–Bernoulli Hermite cubics, stiffness EI/h³ [...], consistent
//!   translational mass ρAh/420 [...]; the rotary inertia of the section is neglected,
//!   as in the assumed-mode model (MODEL.md Sec. 2).
//!
//! The four deformations are uncoupled in the local frame, so the element's strain
//! energy splits exactly into [`Part`]s (used to classify the machine's modes).

use nalgebra::{Matrix3, SMatrix, SVector};
use pkm_core::link::LinkProperties;
use pkm_core::link::fe::hermite_element;

/// 12 × 12 element matrices.
pub type Mat12 = SMatrix<f64, 12, 12>;
/// 12-vectors of element DOFs.
pub type Vec12 = SVector<f64, 12>;

/// DOFs per node.
pub const NODE_DOFS: usize = 6;

/// Section and material of a frame element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSection {
    /// Axial stiffness EA (N).
    pub ea: f64,
    /// Torsional stiffness GJ (N·m²).
    pub gj: f64,
    /// Bending stiffness for deflection along local y (N·m²).
    pub ei_y: f64,
    /// Bending stiffness for deflection along local z (N·m²).
    pub ei_z: f64,
    /// Mass per length ρA (kg/m).
    pub rho_a: f64,
    /// Polar mass moment per length ρJ_p (kg·m).
    pub rho_jp: f64,
}

impl FrameSection {
    /// The tube of a link, G = E/(2(1+ν)), torsion constant J = J_p = 2I (circular tube).
    pub fn of_link(link: &LinkProperties, poisson: f64) -> Self {
        let g = link.youngs_modulus / (2.0 * (1.0 + poisson));
        FrameSection {
            ea: link.youngs_modulus * link.area(),
            gj: g * link.polar_moment(),
            ei_y: link.bending_stiffness(),
            ei_z: link.bending_stiffness(),
            rho_a: link.mass_per_length(),
            rho_jp: link.density * link.polar_moment(),
        }
    }
}

/// A deformation of the element, for the strain-energy split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// Stretch along the axis.
    Axial,
    /// Twist about the axis.
    Torsion,
    /// Bending with deflection along local y.
    BendingY,
    /// Bending with deflection along local z.
    BendingZ,
}

impl Part {
    /// All parts.
    pub const ALL: [Part; 4] = [Part::Axial, Part::Torsion, Part::BendingY, Part::BendingZ];
}

/// Local DOFs of a bending plane (w_a, slope_a, w_b, slope_b) and the sign of the
/// slope in terms of the local rotation DOF.
fn bending_dofs(part: Part) -> ([usize; 4], f64) {
    match part {
        Part::BendingY => ([1, 5, 7, 11], 1.0),
        Part::BendingZ => ([2, 4, 8, 10], -1.0),
        _ => unreachable!("not a bending part"),
    }
}

/// One frame element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameElement {
    /// Length h (m).
    pub length: f64,
    /// Rows: the local x, y, z axes in global components.
    pub axes: Matrix3<f64>,
    /// Section.
    pub section: FrameSection,
}

impl FrameElement {
    /// Local stiffness of one deformation part.
    pub fn local_stiffness_part(&self, part: Part) -> Mat12 {
        let h = self.length;
        let s = &self.section;
        let mut k = Mat12::zeros();
        let mut two_node = |dofs: [usize; 2], c: f64| {
            for (a, &i) in dofs.iter().enumerate() {
                for (b, &j) in dofs.iter().enumerate() {
                    k[(i, j)] += if a == b { c } else { -c };
                }
            }
        };
        match part {
            Part::Axial => two_node([0, 6], s.ea / h),
            Part::Torsion => two_node([3, 9], s.gj / h),
            Part::BendingY | Part::BendingZ => {
                let ei = if part == Part::BendingY {
                    s.ei_y
                } else {
                    s.ei_z
                };
                let (ke, _) = hermite_element(h, ei, s.rho_a);
                place_bending(&mut k, part, &ke);
            }
        }
        k
    }

    /// Local stiffness (sum of the parts).
    pub fn local_stiffness(&self) -> Mat12 {
        Part::ALL
            .iter()
            .fold(Mat12::zeros(), |acc, p| acc + self.local_stiffness_part(*p))
    }

    /// Local consistent mass.
    pub fn local_mass(&self) -> Mat12 {
        let h = self.length;
        let s = &self.section;
        let mut m = Mat12::zeros();
        for (dofs, c) in [([0, 6], s.rho_a * h / 6.0), ([3, 9], s.rho_jp * h / 6.0)] {
            for (a, &i) in dofs.iter().enumerate() {
                for (b, &j) in dofs.iter().enumerate() {
                    m[(i, j)] += if a == b { 2.0 * c } else { c };
                }
            }
        }
        for part in [Part::BendingY, Part::BendingZ] {
            let (_, me) = hermite_element(h, 0.0, s.rho_a);
            place_bending(&mut m, part, &me);
        }
        m
    }

    /// T with local DOFs = T · global DOFs (the axes on each of the four 3-blocks).
    pub fn transformation(&self) -> Mat12 {
        let mut t = Mat12::zeros();
        for b in 0..4 {
            t.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(&self.axes);
        }
        t
    }

    /// Global stiffness Tᵀ K T.
    pub fn global_stiffness(&self) -> Mat12 {
        let t = self.transformation();
        t.transpose() * self.local_stiffness() * t
    }

    /// Global mass Tᵀ M T.
    pub fn global_mass(&self) -> Mat12 {
        let t = self.transformation();
        t.transpose() * self.local_mass() * t
    }

    /// Strain energy ½ xᵀ K_part x of each part (order of [`Part::ALL`]) for global
    /// element DOFs `x`.
    pub fn strain_energy_parts(&self, x: &Vec12) -> [f64; 4] {
        let xl = self.transformation() * x;
        Part::ALL.map(|p| 0.5 * xl.dot(&(self.local_stiffness_part(p) * xl)))
    }
}

/// Adds a 4 × 4 bending block (w_a, w_a', w_b, w_b') into the 12 × 12 local matrix.
fn place_bending(target: &mut Mat12, part: Part, block: &[[f64; 4]; 4]) {
    let (dofs, sign) = bending_dofs(part);
    let s = [1.0, sign, 1.0, sign];
    for a in 0..4 {
        for b in 0..4 {
            target[(dofs[a], dofs[b])] += s[a] * s[b] * block[a][b];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    fn element() -> FrameElement {
        let r = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        FrameElement {
            length: 0.037,
            axes: r.matrix().transpose(),
            section: FrameSection::of_link(&LinkProperties::TABLE1, 0.3),
        }
    }

    #[test]
    fn matrices_are_symmetric() {
        let e = element();
        for m in [e.global_stiffness(), e.global_mass()] {
            let scale = m.amax();
            assert!((m - m.transpose()).amax() <= 1e-14 * scale);
        }
    }

    #[test]
    fn stiffness_has_exactly_six_rigid_body_modes() {
        let e = element();
        let k = e.global_stiffness();
        let ev = k.symmetric_eigenvalues();
        let mut v: Vec<f64> = ev.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        let scale = v[11];
        assert!(v[0] > -1e-12 * scale, "PSD: {}", v[0]);
        assert!(v[5].abs() < 1e-12 * scale, "six zeros: {v:?}");
        assert!(v[6] > 1e-9 * scale, "no seventh zero: {v:?}");
        // The rigid motions are in the null space: translation t and rotation ω about
        // node a, u(p) = t + ω × (p − p_a).
        let axis = e.axes.row(0).transpose();
        for k6 in 0..6 {
            let mut t = Vector3::zeros();
            let mut w = Vector3::zeros();
            if k6 < 3 {
                t[k6] = 1.0;
            } else {
                w[k6 - 3] = 1.0;
            }
            let mut x = Vec12::zeros();
            x.fixed_rows_mut::<3>(0).copy_from(&t);
            x.fixed_rows_mut::<3>(3).copy_from(&w);
            x.fixed_rows_mut::<3>(6)
                .copy_from(&(t + w.cross(&(axis * e.length))));
            x.fixed_rows_mut::<3>(9).copy_from(&w);
            assert!((k * x).amax() < 1e-12 * scale, "rigid motion {k6}");
        }
    }

    #[test]
    fn mass_is_positive_definite_and_has_the_element_mass() {
        let e = element();
        let m = e.global_mass();
        assert!(m.cholesky().is_some());
        // A unit translation along any direction carries the mass ρAh.
        let d = Vector3::new(0.3, -0.5, 0.8).normalize();
        let mut x = Vec12::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&d);
        x.fixed_rows_mut::<3>(6).copy_from(&d);
        let mass = x.dot(&(m * x));
        let exact = e.section.rho_a * e.length;
        assert!((mass - exact).abs() < 1e-14 * exact, "{mass} vs {exact}");
    }

    #[test]
    fn strain_energy_parts_sum_to_the_total() {
        let e = element();
        let x = Vec12::from_fn(|i, _| ((i as f64) * 1.7).sin() * 1e-4);
        let parts = e.strain_energy_parts(&x);
        let total = 0.5 * x.dot(&(e.global_stiffness() * x));
        assert!(parts.iter().all(|p| *p >= 0.0));
        assert!((parts.iter().sum::<f64>() - total).abs() < 1e-12 * total);
    }

    // ---- Single straight beams against closed-form frequencies -------------------

    use nalgebra::DMatrix;
    use pkm_core::link::shape::{Family, TipRatios, eigenvalues};
    use pkm_core::numerics::eigen::generalized_symmetric;

    const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

    /// A straight beam of `n` Table-1 elements along an oblique axis.
    fn beam_element(n: usize) -> FrameElement {
        let link = LinkProperties::TABLE1;
        FrameElement {
            length: link.length / n as f64,
            ..element()
        }
    }

    fn assemble(el: &FrameElement, n: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let dofs = NODE_DOFS * (n + 1);
        let (ke, me) = (el.global_stiffness(), el.global_mass());
        let mut k = DMatrix::zeros(dofs, dofs);
        let mut m = DMatrix::zeros(dofs, dofs);
        for e in 0..n {
            let o = NODE_DOFS * e;
            for a in 0..12 {
                for b in 0..12 {
                    k[(o + a, o + b)] += ke[(a, b)];
                    m[(o + a, o + b)] += me[(a, b)];
                }
            }
        }
        (k, m)
    }

    /// How a node is held.
    #[derive(Clone, Copy)]
    enum Hold {
        /// All six DOFs.
        Clamp,
        /// Translations and the twist about the axis.
        Pin,
        /// Translations only.
        Translations,
    }

    /// A basis of the DOFs left free by the holds.
    fn basis(el: &FrameElement, n: usize, holds: &[(usize, Hold)]) -> DMatrix<f64> {
        use super::super::constraints::{Constraints, Row};
        let mut c = Constraints::new(NODE_DOFS * (n + 1));
        let axis = el.axes.row(0).transpose();
        for &(node, hold) in holds {
            let d = NODE_DOFS * node;
            let count = if matches!(hold, Hold::Clamp) { 6 } else { 3 };
            for k in 0..count {
                c.push(Row::new([(d + k, 1.0)]));
            }
            if matches!(hold, Hold::Pin) {
                c.push(Row::new((0..3).map(|k| (d + 3 + k, axis[k]))));
            }
        }
        c.null_space().unwrap()
    }

    /// Frequencies (Hz) with the dominant strain-energy part of each mode.
    fn modes(el: &FrameElement, n: usize, holds: &[(usize, Hold)]) -> Vec<(f64, Part)> {
        let (k, m) = assemble(el, n);
        let nb = basis(el, n, holds);
        let kr = nb.transpose() * &k * &nb;
        let mr = nb.transpose() * &m * &nb;
        let eig = generalized_symmetric(&kr, &mr).unwrap();
        let x = &nb * &eig.vectors;
        (0..eig.values.len())
            .map(|j| {
                let mut parts = [0.0; 4];
                for e in 0..n {
                    let xe = Vec12::from_fn(|a, _| x[(NODE_DOFS * e + a, j)]);
                    for (p, v) in parts.iter_mut().zip(el.strain_energy_parts(&xe)) {
                        *p += v;
                    }
                }
                let best = (0..4)
                    .max_by(|&a, &b| parts[a].total_cmp(&parts[b]))
                    .unwrap();
                (eig.values[j].max(0.0).sqrt() / TWO_PI, Part::ALL[best])
            })
            .collect()
    }

    /// The frequencies of the modes of some parts, ascending (zero modes left out).
    fn of_parts(modes: &[(f64, Part)], parts: &[Part]) -> Vec<f64> {
        modes
            .iter()
            .filter(|(f, p)| *f > 1.0 && parts.contains(p))
            .map(|(f, _)| *f)
            .collect()
    }

    fn bending(modes: &[(f64, Part)]) -> Vec<f64> {
        of_parts(modes, &[Part::BendingY, Part::BendingZ])
    }

    /// Clamped-free rod frequencies (2k−1)/(4L) √(modulus/ρ), k = 1..count.
    fn quarter_wave(modulus: f64, count: usize) -> Vec<f64> {
        let link = LinkProperties::TABLE1;
        (1..=count)
            .map(|k| (2 * k - 1) as f64 / (4.0 * link.length) * (modulus / link.density).sqrt())
            .collect()
    }

    /// Each closed-form λ_k twice (the two bending planes), as Hz.
    fn pairs(lambdas: &[f64]) -> Vec<f64> {
        let link = LinkProperties::TABLE1;
        lambdas
            .iter()
            .flat_map(|l| [link.hz_from_lambda(*l); 2])
            .collect()
    }

    fn assert_close(fe: &[f64], exact: &[f64], tol: f64, what: &str) {
        assert!(fe.len() >= exact.len(), "{what}: {fe:?}");
        for (k, (f, x)) in fe.iter().zip(exact).enumerate() {
            let rel = (f - x) / x;
            println!(
                "{what} mode {}: {f:.6} Hz vs {x:.6} Hz, rel {rel:.2e}",
                k + 1
            );
            assert!(
                rel.abs() < tol,
                "{what} mode {}: {f} vs {x} ({rel:.2e})",
                k + 1
            );
            // Conforming elements with consistent mass bound from above (up to the eigen
            // solver's round-off, ~eps λ_max/λ of the mode).
            assert!(
                rel > -1e-7,
                "{what} mode {}: below the exact value ({rel:.2e})",
                k + 1
            );
        }
    }

    #[test]
    fn cantilever_matches_the_closed_forms() {
        // 60 elements: the third bending pair within 2e-7 (error ∝ h⁴).
        let n = 60;
        let el = beam_element(n);
        let m = modes(&el, n, &[(0, Hold::Clamp)]);
        assert!(
            m.iter().all(|(f, _)| *f > 100.0),
            "no zero modes when clamped"
        );
        let lam = eigenvalues(Family::FixedFree, TipRatios::NONE, 3).unwrap();
        assert!((lam[0] - 1.875104).abs() < 1e-6 && (lam[1] - 4.694091).abs() < 1e-6);
        assert_close(&bending(&m), &pairs(&lam), 1e-6, "clamped-free bending");
        // Linear axial and torsion elements converge as h²: error ≈ π²(2k−1)²/(96 n²)
        // = 2.9e-5 for k = 1 at n = 60 (the fine-mesh tests below reach 1e-6).
        let link = LinkProperties::TABLE1;
        let g = link.youngs_modulus / (2.0 * 1.3);
        let tol = 1.1 * std::f64::consts::PI.powi(2) / (96.0 * (n * n) as f64);
        assert_close(
            &of_parts(&m, &[Part::Torsion]),
            &quarter_wave(g, 1),
            tol,
            "torsion",
        );
        assert_close(
            &of_parts(&m, &[Part::Axial]),
            &quarter_wave(link.youngs_modulus, 1),
            tol,
            "axial",
        );
    }

    /// Projects the element on one scalar field (the axial displacement or the twist,
    /// `rotation`), clamped at node 0: the 3D element maps that subspace to itself (a
    /// straight beam's axial and torsional motions are uncoupled from bending), so the
    /// projected problem's eigenvalues are eigenvalues of the full 3D problem.
    fn scalar_field(el: &FrameElement, n: usize, rotation: bool) -> (DMatrix<f64>, DMatrix<f64>) {
        let axis = el.axes.row(0).transpose();
        let off = if rotation { 3 } else { 0 };
        let mut p = nalgebra::SMatrix::<f64, 12, 2>::zeros();
        for k in 0..3 {
            p[(off + k, 0)] = axis[k];
            p[(6 + off + k, 1)] = axis[k];
        }
        let (ke, me) = (el.global_stiffness(), el.global_mass());
        // Invariance: K P = P (Pᵀ K P) and M P = P (Pᵀ M P).
        for a in [ke, me] {
            let r = a * p - p * (p.transpose() * a * p);
            assert!(r.amax() < 1e-12 * a.amax(), "subspace is not invariant");
        }
        let (kp, mp) = (p.transpose() * ke * p, p.transpose() * me * p);
        let mut k = DMatrix::zeros(n + 1, n + 1);
        let mut m = DMatrix::zeros(n + 1, n + 1);
        for e in 0..n {
            for a in 0..2 {
                for b in 0..2 {
                    k[(e + a, e + b)] += kp[(a, b)];
                    m[(e + a, e + b)] += mp[(a, b)];
                }
            }
        }
        (
            k.remove_row(0).remove_column(0),
            m.remove_row(0).remove_column(0),
        )
    }

    #[test]
    fn axial_and_torsional_modes_converge_to_the_closed_forms() {
        let link = LinkProperties::TABLE1;
        let g = link.youngs_modulus / (2.0 * 1.3);
        for (rotation, modulus, what) in
            [(false, link.youngs_modulus, "axial"), (true, g, "torsion")]
        {
            // Fine mesh: the first mode within 1e-6 of (2k−1)/(4L) √(modulus/ρ).
            let n = 400;
            let (k, m) = scalar_field(&beam_element(n), n, rotation);
            let eig = generalized_symmetric(&k, &m).unwrap();
            let f: Vec<f64> = eig.values.iter().map(|v| v.sqrt() / TWO_PI).collect();
            assert_close(
                &f[..1],
                &quarter_wave(modulus, 1),
                1e-6,
                &format!("{what} (400 elements)"),
            );
            // Any mesh: linear elements with consistent mass have the exact discrete
            // spectrum ω² = (6c²/h²)(1 − cos κh)/(2 + cos κh), κ = (2k−1)π/(2L), which
            // tends to the closed form as h → 0.
            let n = 12;
            let el = beam_element(n);
            let (k, m) = scalar_field(&el, n, rotation);
            let eig = generalized_symmetric(&k, &m).unwrap();
            let c2 = modulus / link.density;
            let h = el.length;
            for (j, lam) in eig.values.iter().enumerate().take(6) {
                let kh = (2 * j + 1) as f64 * std::f64::consts::PI / (2.0 * n as f64);
                let exact = 6.0 * c2 / (h * h) * (1.0 - kh.cos()) / (2.0 + kh.cos());
                assert!(
                    (lam - exact).abs() < 1e-11 * exact,
                    "{what} mode {}: {lam} vs {exact}",
                    j + 1
                );
            }
        }
    }

    #[test]
    fn pinned_pinned_and_pinned_free_bending_match_the_closed_forms_to_1e_6() {
        let n = 60;
        let el = beam_element(n);
        // Pinned–pinned: both ends' translations, twist at the base.
        let m = modes(&el, n, &[(0, Hold::Pin), (n, Hold::Translations)]);
        let pi = std::f64::consts::PI;
        assert_close(
            &bending(&m),
            &pairs(&[pi, 2.0 * pi, 3.0 * pi]),
            1e-6,
            "pinned-pinned",
        );
        // Pinned–free: two rigid rotations about the pin, then the pinned-free modes.
        let m = modes(&el, n, &[(0, Hold::Pin)]);
        // (Round-off puts the zero modes at ~0.01 Hz: eps λ_max with f_max ~ 1.7e7 Hz.)
        let zeros = m.iter().filter(|(f, _)| *f < 1.0).count();
        assert_eq!(zeros, 2, "{:?}", &m[..4]);
        assert!(m[2].0 > 1000.0);
        let lam = eigenvalues(Family::PinnedFree, TipRatios::NONE, 3).unwrap();
        assert!((lam[0] - 3.926602).abs() < 1e-6 && (lam[1] - 7.068583).abs() < 1e-6);
        assert_close(&bending(&m), &pairs(&lam), 1e-6, "pinned-free");
    }
}
