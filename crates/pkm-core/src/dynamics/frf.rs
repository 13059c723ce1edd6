//! The tool-point frequency response function of the machine and its modal model
//! (issue 16; MILLING.md Sec. 2: the receptance of the total tooltip deviation).
//!
//! Linearised at an equilibrium q* (`modal::linearize`: M = M_s(q*), K and C by central
//! differences of Q − h), the tooltip deviation x = J δq (J the tooltip Jacobian at q*,
//! so x = `tool.r` − `tool.r`* = `tool.deviation` while no motion is commanded) obeys
//!
//!   M δq̈ + C δq̇ + K δq = Jᵀ F_tool
//!
//! (virtual work: F·δr = Fᵀ J δq), so the receptance is
//!
//!   G(ω) = X(ω)/F(ω) = J (K − ω² M + iω C)⁻¹ Jᵀ   (3 × 3, m/N, frame {O}).
//!
//! **Actuators.** With the servo, Kp is in K and Kd in C (the closed loop): G is the
//! compliance of servo and links together. Without the servo the actuated joints have no
//! stiffness and the free machine is a mechanism (no static compliance); we then take
//! the actuators as locked (q_a rows and columns removed, as `machine-modes` does): G is
//! the compliance of the link elasticity alone.
//!
//! **Reciprocity.** K is the Hessian of the potential (strain, gravity, the servo spring
//! ½ΔqᵀKpΔq − τ_gᵀΔq: τ_g is a constant generalised force, hence conservative) in the
//! independent coordinates, so it is symmetric at any configuration, with or without
//! gravity prestress; the raw finite-difference K is symmetric to its round-off
//! (`stiffness_asymmetry`: 1.3e-15 of its largest entry at q_a0). C = C_f + Kd is
//! symmetric (the velocity-product terms of h are quadratic in u and drop out at u = 0),
//! M is symmetric, and the tool load F is a constant force in {O} whose linearisation
//! about F = 0 is Jᵀ δF (no load stiffness). We symmetrise K and C, so G = Gᵀ holds to
//! the round-off of the solve.
//!
//! **Modes.** From the quadratic eigenproblem (λ²M + λC + K)ψ = 0 of the symmetric
//! system (Tisseur & Meerbergen, SIAM Rev. 43 (2001), Sec. 3.4), with all eigenvalues
//! simple,
//!
//!   (K + sC + s²M)⁻¹ = Σ_j ψ_j ψ_jᵀ / (a_j (s − λ_j)),   a_j = ψ_jᵀ (2λ_j M + C) ψ_j,
//!
//! (plain transposes), so G(s) = Σ_k [R_k/(s − λ_k) + R̄_k/(s − λ̄_k)] over the modes with
//! Im λ_k > 0 (plus R_r/(s − λ_r) for real, overdamped poles), R_k = (Jψ_k)(Jψ_k)ᵀ/a_k.
//!
//! **Modal stiffness.** The table a lobe program takes (f_n, ζ, k per direction) is the
//! real-mode form k_j = −ω_n²/(2 ω_d Im R_jj): exact for proportional damping, and what
//! the quadrature (peak-picking) method of a modal test reads from Im G_jj at resonance.
//! The servo's Kd damps the machine non-proportionally (ζ ≈ 0.7 rigid-body modes), so the
//! link-mode residues have a real part of about 10 % and the real-mode table reproduces
//! G_xx, G_yy only to about 10 % at their peaks (`pkm frf` prints the figure); the complex
//! residues and [`ToolPointModel`] are exact.
//!
//! **Truncation.** [`ToolPointModes::state_space`] keeps the modes with f_n ≤ a cut-off.
//! The dropped modes' static compliance can be added as the feedthrough D
//! ([`ResidualCorrection::Static`]): exact at ω = 0 and the usual residual-flexibility
//! correction below the cut-off (at a 1 kHz cut-off: 2.1 % → 0.31 % worst error up to
//! 500 Hz, `tests/frf.rs`); without it the model is strictly proper (y = C x).

use super::modal::{ActuatorCondition, Linearization, linearize, principal_submatrix};
use super::model::MachineModel;
use crate::error::{Error, Result};
use crate::mechanism::ACTUATED;
use nalgebra::{Complex, DMatrix, DVector, Matrix3, Vector3};

/// A complex number.
pub type C64 = Complex<f64>;

const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

/// Inverse-iteration / Newton refinements of each eigenpair.
const REFINEMENTS: usize = 4;

/// The linearised second-order system seen from the tool point.
#[derive(Debug, Clone)]
pub struct ToolPointSystem {
    /// Actuator condition (servo closed loop, or locked actuators).
    pub condition: ActuatorCondition,
    /// Indices in q = (q_a, q_f) of the coordinates kept (all with the servo; q_f with the
    /// actuators locked).
    pub coordinates: Vec<usize>,
    /// Mass matrix M (kept coordinates).
    pub mass: DMatrix<f64>,
    /// Tangent stiffness K (symmetrised; Kp included with the servo).
    pub stiffness: DMatrix<f64>,
    /// Tangent damping C (symmetrised; C_f, and Kd with the servo).
    pub damping: DMatrix<f64>,
    /// Tooltip Jacobian J (3 × kept coordinates).
    pub tool_jacobian: DMatrix<f64>,
    /// Largest asymmetry of the raw finite-difference stiffness of the full q, relative
    /// to its largest entry.
    pub stiffness_asymmetry: f64,
    /// The same for the damping matrix (kept coordinates).
    pub damping_asymmetry: f64,
    /// The equilibrium q* (all coordinates).
    pub equilibrium: Vec<f64>,
    /// Tooltip position at q* (m, {O}).
    pub tool_position: Vector3<f64>,
    /// Kinetic-energy group of each kept coordinate (for naming the modes).
    groups: Vec<Group>,
}

/// Coordinate groups for the mode names (the vocabulary of `machine-modes`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Group {
    Actuators,
    InPlane(usize),
    OutOfPlane(usize),
}

/// One mode at the tool point (one complex-conjugate pair of poles, or a real pole).
#[derive(Debug, Clone)]
pub struct ToolPointMode {
    /// The pole λ (Im λ > 0; real and negative for an overdamped pole).
    pub pole: C64,
    /// Natural frequency |λ|/2π (Hz), as `machine-modes` reports the damped modes.
    pub frequency_hz: f64,
    /// Damped natural frequency Im λ/2π (Hz); 0 for a real pole.
    pub damped_frequency_hz: f64,
    /// Damping ratio −Re λ/|λ|.
    pub damping_ratio: f64,
    /// Residue R (m/N/s) at the tool: G(s) ∋ R/(s − λ) + R̄/(s − λ̄) (R/(s − λ) alone
    /// for a real pole).
    pub residue: Matrix3<C64>,
    /// Modal stiffness per direction x, y, z of {O} (N/m), the real-mode (proportional
    /// damping) form a lobe program takes with the natural frequency and damping ratio:
    /// k_j = −ω_n² / (2 ω_d Im R_jj), so that the mode's term in G_jj is
    /// (ω_n²/k_j) / (ω_n² − ω² + 2iζω_nω) when R_jj is imaginary (exact for
    /// proportional damping; the real part of R_jj is dropped otherwise). Equal to
    /// ω_n²/(J φ)_j² for a mass-normalised real mode φ. None for a real pole or where
    /// Im R_jj = 0 (the mode is not seen in that direction).
    pub modal_stiffness: [Option<f64>; 3],
    /// Tool vector c = J ψ (m per unit modal coordinate) of the balanced, phase-fixed
    /// eigenvector (R = c bᵀ, ‖c‖ = ‖b‖).
    pub tool_vector: Vector3<C64>,
    /// Load vector b = J ψ / a (R = c bᵀ).
    pub load_vector: Vector3<C64>,
    /// Dominant kinetic-energy group: "rigid-body", "in-plane link i",
    /// "out-of-plane link i", or "in-plane (links)" / "out-of-plane (links)".
    pub kind: String,
}

impl ToolPointMode {
    /// Whether this is a complex pair (an oscillating mode), not a real pole.
    pub fn is_oscillatory(&self) -> bool {
        self.pole.im > 0.0
    }

    /// The mode's contribution to G(s).
    pub fn receptance_at(&self, s: C64) -> Matrix3<C64> {
        let t = self.residue.map(|r| r / (s - self.pole));
        if self.is_oscillatory() {
            let pc = self.pole.conj();
            t + self.residue.map(|r| r.conj() / (s - pc))
        } else {
            t
        }
    }

    /// The number of real states of the mode (2 for a pair, 1 for a real pole).
    pub fn states(&self) -> usize {
        if self.is_oscillatory() { 2 } else { 1 }
    }
}

/// The mode table of the tool point.
#[derive(Debug, Clone)]
pub struct ToolPointModes {
    /// Actuator condition.
    pub condition: ActuatorCondition,
    /// All modes, ascending natural frequency.
    pub modes: Vec<ToolPointMode>,
    /// The static compliance G(0) (m/N) of the direct solve.
    pub static_compliance: Matrix3<f64>,
}

/// Whether a truncated state-space model carries the static residual of the modes it
/// drops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResidualCorrection {
    /// y = C x: the truncated modes are dropped.
    None,
    /// y = C x + D F with D = G(0) − Σ_kept G_k(0): the static compliance of the
    /// dropped modes, so that the model is exact at ω = 0.
    Static,
}

/// A truncated real state-space model of the tool point,
/// ẋ = A x + B F_tool, y = C x + D F_tool, y the tooltip deviation (m, {O}).
#[derive(Debug, Clone)]
pub struct ToolPointModel {
    /// A (n × n): block-diagonal, [[σ, −ω_d], [ω_d, σ]] per mode (λ = σ + iω_d), or λ
    /// for a real pole.
    pub a: DMatrix<f64>,
    /// B (n × 3): rows (Re b, Im b) per mode (b of [`ToolPointMode::load_vector`]).
    pub b: DMatrix<f64>,
    /// C (3 × n): columns (2 Re c, −2 Im c) per mode.
    pub c: DMatrix<f64>,
    /// D (3 × 3): zero, or the static residual of the truncated modes.
    pub d: DMatrix<f64>,
    /// The modes kept, in the order of the states.
    pub modes: Vec<ToolPointMode>,
    /// Modes with a natural frequency up to this are kept (Hz).
    pub cutoff_hz: f64,
    /// Number of modes dropped.
    pub truncated: usize,
    /// Static compliance of the dropped modes (m/N), whether or not it is in D.
    pub residual: Matrix3<f64>,
    /// Whether D carries `residual`.
    pub residual_correction: ResidualCorrection,
    /// The full model's static compliance G(0) (m/N).
    pub static_compliance: Matrix3<f64>,
}

impl ToolPointSystem {
    /// Linearises `model` at q0 with the links at their static deflection (the FMU's
    /// start) and reduces it for `condition`.
    pub fn new(model: &MachineModel, condition: ActuatorCondition) -> Result<Self> {
        let lin = linearize(model)?;
        Self::from_linearization(model, &lin, condition)
    }

    /// From an existing linearisation.
    pub fn from_linearization(
        model: &MachineModel,
        lin: &Linearization,
        condition: ActuatorCondition,
    ) -> Result<Self> {
        let n = lin.mass.nrows();
        let coordinates = condition.moving_coordinates(
            model,
            n,
            "the closed-loop tool-point FRF needs the servo (or lock the actuators)",
        )?;
        let k = coordinates.len();
        let sub = |m: &DMatrix<f64>| principal_submatrix(m, &coordinates);
        let raw_c = sub(&lin.damping);
        let damping = (&raw_c + raw_c.transpose()) * 0.5;
        let damping_asymmetry = if raw_c.amax() > 0.0 {
            (&raw_c - raw_c.transpose()).amax() / raw_c.amax()
        } else {
            0.0
        };
        let tool_jacobian = DMatrix::from_fn(3, k, |r, c| lin.tool_jacobian[(r, coordinates[c])]);
        let layout = model.layout();
        let groups = coordinates
            .iter()
            .map(|&g| {
                if g < ACTUATED {
                    Group::Actuators
                } else {
                    let i = (g - ACTUATED) / layout.modal();
                    let local = g - model.mechanism.modal_offset(i);
                    if local < layout.p_in {
                        Group::InPlane(i)
                    } else {
                        Group::OutOfPlane(i)
                    }
                }
            })
            .collect();
        let mut dep = model.mechanism.initial_guess(&lin.q);
        model.mechanism.forward(&lin.q, &mut dep)?;
        Ok(ToolPointSystem {
            condition,
            mass: sub(&lin.mass),
            stiffness: sub(&lin.stiffness),
            damping,
            tool_jacobian,
            stiffness_asymmetry: lin.stiffness_asymmetry,
            damping_asymmetry,
            equilibrium: lin.q.clone(),
            tool_position: model.mechanism.tooltip(&dep),
            groups,
            coordinates,
        })
    }

    /// Number of coordinates kept.
    pub fn dofs(&self) -> usize {
        self.coordinates.len()
    }

    /// The dynamic stiffness K + sC + s²M at a complex s.
    fn dynamic_stiffness(&self, s: C64) -> DMatrix<C64> {
        let s2 = s * s;
        DMatrix::from_fn(self.dofs(), self.dofs(), |r, c| {
            s2 * self.mass[(r, c)] + s * self.damping[(r, c)] + self.stiffness[(r, c)]
        })
    }

    /// G(ω) = J (K − ω²M + iωC)⁻¹ Jᵀ by a direct solve; ω in rad/s (≥ 0).
    pub fn receptance(&self, omega: f64) -> Result<Matrix3<C64>> {
        let d = self.dynamic_stiffness(C64::new(0.0, omega));
        let jt = self.tool_jacobian.transpose().map(|v| C64::new(v, 0.0));
        let x = d.lu().solve(&jt).ok_or_else(|| {
            Error::Numerical(format!(
                "the dynamic stiffness is singular at {:.6} Hz",
                omega / TWO_PI
            ))
        })?;
        let jc = self.tool_jacobian.map(|v| C64::new(v, 0.0));
        let g = jc * x;
        Ok(Matrix3::from_fn(|r, c| g[(r, c)]))
    }

    /// The static compliance G(0) = J K⁻¹ Jᵀ (m/N).
    pub fn static_compliance(&self) -> Result<Matrix3<f64>> {
        let chol = self.stiffness.clone().cholesky().ok_or_else(|| {
            Error::Numerical(
                "the tangent stiffness is not positive definite: not a stable equilibrium".into(),
            )
        })?;
        let x = chol.solve(&self.tool_jacobian.transpose());
        let g = &self.tool_jacobian * x;
        Ok(Matrix3::from_fn(|r, c| g[(r, c)]))
    }

    /// The modes at the tool point: eigenvalues of the first-order system in
    /// mass-normalised, frequency-scaled coordinates (real Schur form), each eigenpair then
    /// refined on λ²M + λC + K by inverse iteration and the Newton step of the
    /// Rayleigh functional, λ ← λ − ψᵀD(λ)ψ / ψᵀD'(λ)ψ.
    pub fn modes(&self) -> Result<ToolPointModes> {
        let n = self.dofs();
        let chol =
            self.mass.clone().cholesky().ok_or_else(|| {
                Error::Numerical("the mass matrix is not positive definite".into())
            })?;
        let l = chol.l();
        let congruent = |m: &DMatrix<f64>| -> Result<DMatrix<f64>> {
            // L⁻¹ m L⁻ᵀ for symmetric m.
            let x = l
                .solve_lower_triangular(m)
                .ok_or_else(|| Error::Numerical("singular mass factor".into()))?;
            l.solve_lower_triangular(&x.transpose())
                .ok_or_else(|| Error::Numerical("singular mass factor".into()))
        };
        let kt = congruent(&self.stiffness)?;
        let ct = congruent(&self.damping)?;
        let scale = kt.diagonal().amax().sqrt().max(1.0);
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n))
            .copy_from(&DMatrix::identity(n, n));
        a.view_mut((n, 0), (n, n))
            .copy_from(&(-kt / (scale * scale)));
        a.view_mut((n, n), (n, n)).copy_from(&(-ct / scale));
        let eig = a.complex_eigenvalues().map(|v| v * scale);
        let tol = 1e-9 * eig.iter().map(|v| v.norm()).fold(0.0, f64::max);
        let mut poles = Vec::with_capacity(n);
        let mut count = 0usize;
        for v in eig.iter() {
            if v.re > tol {
                return Err(Error::Numerical(format!(
                    "pole {:.6e}{:+.6e}i in the right half plane: not a stable equilibrium",
                    v.re, v.im
                )));
            }
            if v.im > tol {
                poles.push(*v);
                count += 2;
            } else if v.im.abs() <= tol {
                poles.push(C64::new(v.re, 0.0));
                count += 1;
            }
        }
        if count != 2 * n {
            return Err(Error::Numerical(format!(
                "{count} poles classified of {}: complex poles without their conjugates",
                2 * n
            )));
        }
        let mut modes = Vec::with_capacity(poles.len());
        for p in poles {
            modes.push(self.mode(p)?);
        }
        modes.sort_by(|x, y| x.frequency_hz.total_cmp(&y.frequency_hz));
        Ok(ToolPointModes {
            condition: self.condition,
            modes,
            static_compliance: self.static_compliance()?,
        })
    }

    /// Refines the pole `lambda0` and builds its mode.
    fn mode(&self, lambda0: C64) -> Result<ToolPointMode> {
        let n = self.dofs();
        let real = lambda0.im == 0.0;
        let mut lambda = lambda0;
        let mut psi = DVector::from_fn(n, |i, _| {
            let x = i as f64;
            C64::new(
                1.0 + 0.5 * (1.7 * x).sin(),
                if real { 0.0 } else { 0.3 * (0.9 * x).cos() },
            )
        });
        let derivative = |l: C64| -> DMatrix<C64> {
            DMatrix::from_fn(n, n, |r, c| {
                2.0 * l * self.mass[(r, c)] + self.damping[(r, c)]
            })
        };
        let tdot = |x: &DVector<C64>, y: &DVector<C64>| -> C64 {
            x.iter().zip(y.iter()).map(|(a, b)| a * b).sum()
        };
        for _ in 0..REFINEMENTS {
            let mut d = self.dynamic_stiffness(lambda);
            let mut solved = d.clone().lu().solve(&psi);
            if solved
                .as_ref()
                .is_none_or(|x| x.iter().any(|v| !v.is_finite()))
            {
                // λ exact to the last bit: shift off the singularity.
                let shifted = lambda * (1.0 + 1e-13);
                d = self.dynamic_stiffness(shifted);
                solved = d.clone().lu().solve(&psi);
            }
            let x = solved.ok_or_else(|| {
                Error::Numerical(format!("inverse iteration failed at pole {lambda}"))
            })?;
            psi = &x / C64::new(x.norm(), 0.0);
            let d = self.dynamic_stiffness(lambda);
            let num = tdot(&psi, &(&d * &psi));
            let den = tdot(&psi, &(derivative(lambda) * &psi));
            if den.norm() > 0.0 {
                let mut next = lambda - num / den;
                if real {
                    next.im = 0.0;
                }
                // Keep the refinement on the pole it started from.
                if (next - lambda0).norm() <= 1e-6 * lambda0.norm() {
                    lambda = next;
                }
            }
        }
        // An undamped mode's real part is round-off: make it exactly 0 (ζ = 0).
        if lambda.re.abs() <= 1e-12 * lambda.norm() {
            lambda.re = 0.0;
        }
        let a = tdot(&psi, &(derivative(lambda) * &psi));
        if a.norm() == 0.0 {
            return Err(Error::Numerical(format!(
                "defective pole {lambda}: the modal expansion does not exist"
            )));
        }
        // Balance and fix the phase: |a| = 1, the largest tool component real positive.
        let mut tool = &self.tool_jacobian.map(|v| C64::new(v, 0.0)) * &psi;
        let big = tool
            .iter()
            .copied()
            .max_by(|x, y| x.norm().total_cmp(&y.norm()))
            .unwrap_or(C64::new(1.0, 0.0));
        let phase = if real || big.norm() == 0.0 {
            C64::new(1.0, 0.0)
        } else {
            big.conj() / big.norm()
        };
        let factor = phase / a.norm().sqrt();
        psi *= factor;
        tool *= factor;
        let a = a * factor * factor;
        let c = Vector3::new(tool[0], tool[1], tool[2]);
        let b = c / a;
        let residue = c * b.transpose();
        let w = lambda.norm();
        let wd = lambda.im;
        let modal_stiffness = std::array::from_fn(|j| {
            let im = residue[(j, j)].im;
            if real || im == 0.0 {
                None
            } else {
                Some(-w * w / (2.0 * wd * im))
            }
        });
        Ok(ToolPointMode {
            pole: lambda,
            frequency_hz: w / TWO_PI,
            damped_frequency_hz: wd / TWO_PI,
            // (+ 0.0: no negative zero for an undamped mode.)
            damping_ratio: if w > 0.0 { -lambda.re / w + 0.0 } else { 0.0 },
            residue,
            modal_stiffness,
            tool_vector: c,
            load_vector: b,
            kind: self.kind(&psi),
        })
    }

    /// The dominant kinetic-energy group of a mode shape (the names of `machine-modes`).
    fn kind(&self, psi: &DVector<C64>) -> String {
        let mpsi = self.mass.map(|v| C64::new(v, 0.0)) * psi;
        let shares: Vec<f64> = psi
            .iter()
            .zip(mpsi.iter())
            .map(|(p, m)| (p.conj() * m).re)
            .collect();
        let total: f64 = shares.iter().sum();
        let of = |g: Group| -> f64 {
            self.groups
                .iter()
                .zip(&shares)
                .filter(|(x, _)| **x == g)
                .map(|(_, s)| s)
                .sum::<f64>()
                / total
        };
        let act = of(Group::Actuators);
        let mut kind = String::from("rigid-body");
        let mut best = act;
        let (mut in_sum, mut out_sum) = (0.0, 0.0);
        for i in 0..3 {
            let (e_in, e_out) = (of(Group::InPlane(i)), of(Group::OutOfPlane(i)));
            in_sum += e_in;
            out_sum += e_out;
            for (e, name) in [(e_in, "in-plane"), (e_out, "out-of-plane")] {
                if e > best {
                    best = e;
                    kind = format!("{name} link {}", i + 1);
                }
            }
        }
        if best < 0.5 && act < 0.5 {
            kind = if in_sum > out_sum {
                "in-plane (links)".into()
            } else {
                "out-of-plane (links)".into()
            };
        }
        kind
    }
}

impl ToolPointModes {
    /// G(iω) as the sum over every mode (equal to the direct solve when no mode is
    /// dropped).
    pub fn receptance(&self, omega: f64) -> Matrix3<C64> {
        let s = C64::new(0.0, omega);
        self.modes
            .iter()
            .fold(Matrix3::zeros(), |g, m| g + m.receptance_at(s))
    }

    /// The real state-space model of the modes with natural frequency ≤ `cutoff_hz`.
    pub fn state_space(
        &self,
        cutoff_hz: f64,
        residual_correction: ResidualCorrection,
    ) -> Result<ToolPointModel> {
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0) {
            return Err(Error::parameter(
                "cutoff",
                cutoff_hz,
                "must be finite and > 0 Hz",
            ));
        }
        let kept: Vec<ToolPointMode> = self
            .modes
            .iter()
            .filter(|m| m.frequency_hz <= cutoff_hz)
            .cloned()
            .collect();
        let ns: usize = kept.iter().map(|m| m.states()).sum();
        let mut a = DMatrix::zeros(ns, ns);
        let mut b = DMatrix::zeros(ns, 3);
        let mut c = DMatrix::zeros(3, ns);
        let mut kept_static = Matrix3::<C64>::zeros();
        let mut o = 0;
        for m in &kept {
            let (bv, cv) = (m.load_vector, m.tool_vector);
            kept_static += m.receptance_at(C64::new(0.0, 0.0));
            if m.is_oscillatory() {
                let (s, w) = (m.pole.re, m.pole.im);
                a[(o, o)] = s;
                a[(o, o + 1)] = -w;
                a[(o + 1, o)] = w;
                a[(o + 1, o + 1)] = s;
                for j in 0..3 {
                    b[(o, j)] = bv[j].re;
                    b[(o + 1, j)] = bv[j].im;
                    c[(j, o)] = 2.0 * cv[j].re;
                    c[(j, o + 1)] = -2.0 * cv[j].im;
                }
                o += 2;
            } else {
                a[(o, o)] = m.pole.re;
                for j in 0..3 {
                    b[(o, j)] = bv[j].re;
                    c[(j, o)] = cv[j].re;
                }
                o += 1;
            }
        }
        let residual = self.static_compliance - kept_static.map(|v| v.re);
        let d = match residual_correction {
            ResidualCorrection::None => DMatrix::zeros(3, 3),
            ResidualCorrection::Static => DMatrix::from_fn(3, 3, |r, c| residual[(r, c)]),
        };
        Ok(ToolPointModel {
            a,
            b,
            c,
            d,
            truncated: self.modes.len() - kept.len(),
            modes: kept,
            cutoff_hz,
            residual,
            residual_correction,
            static_compliance: self.static_compliance,
        })
    }
}

impl ToolPointModel {
    /// Number of states.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// C (iωI − A)⁻¹ B + D by a direct complex solve of the realisation.
    pub fn receptance(&self, omega: f64) -> Result<Matrix3<C64>> {
        let n = self.states();
        let s = C64::new(0.0, omega);
        let m = DMatrix::from_fn(n, n, |r, c| {
            let id = if r == c { s } else { C64::new(0.0, 0.0) };
            id - self.a[(r, c)]
        });
        let x = m
            .lu()
            .solve(&self.b.map(|v| C64::new(v, 0.0)))
            .ok_or_else(|| Error::Numerical("iωI − A is singular".into()))?;
        let y = self.c.map(|v| C64::new(v, 0.0)) * x;
        Ok(Matrix3::from_fn(|r, c| y[(r, c)] + self.d[(r, c)]))
    }
}

/// The tool-point model of `model` (linearised at q0, static equilibrium) for the
/// actuator condition: the modes with natural frequency ≤ `cutoff_hz` as a real
/// state-space model, and the full mode table.
pub fn tool_point_model(
    model: &MachineModel,
    condition: ActuatorCondition,
    cutoff_hz: f64,
    residual_correction: ResidualCorrection,
) -> Result<(ToolPointModel, ToolPointModes)> {
    let system = ToolPointSystem::new(model, condition)?;
    let modes = system.modes()?;
    Ok((modes.state_space(cutoff_hz, residual_correction)?, modes))
}
