//! The rigid–flexible dynamics of the whole machine in independent coordinates
//! q = (q_a, q_f), eq. (18) in the projection (Kane) form of MODEL.md Sec. 5:
//!
//!   M_s(q) u̇ = Q(q, u, t) − h(q, u),   M_s = Σ J_kᵀ m_k J_k + Wᵀ I_pf W,
//!   h = Σ J_kᵀ m_k (J̇_k u) + Wᵀ (I_pf Ẇ u + ω × I_pf ω).
//!
//! Link inertia uses the constant Gram matrix of the shape basis {1, x, φ_m, ψ_m}
//! (`link::integrals::gram_with_rigid`), so one evaluation costs a 9×9 LU for the
//! dependent rates, three small link blocks and one n_u×n_u Cholesky solve.

use super::params::MachineParameters;
use super::servo::ServoTarget;
use crate::error::{Error, Result};
use crate::link::integrals::{ShapeIntegrals, gram_with_rigid};
use crate::link::rayleigh_ritz::{SingleLinkMatrices, TipLoad};
use crate::link::shape::{ShapeFunction, TipRatios};
use crate::link::shape_set::ShapeSet;
use crate::mechanism::anchors::PoseAnchors;
use crate::mechanism::chain::{
    B_ONE, B_SHAPE, B_X, ChainFrame, ChainLayout, S_D, S_MODAL, S_PHI, S_THETA,
};
use crate::mechanism::kinematics::{Mat9xN, Vec9};
use crate::mechanism::lu9::Lu9;
use crate::mechanism::rotation::skew;
use crate::mechanism::{ACTUATED, CHAINS, DependentState, Mechanism, d_index, theta_index};
use crate::numerics::eigen::generalized_symmetric;
use crate::numerics::same_bits;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// External loads: the FMU inputs (MODEL.md Sec. 5).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Loads {
    /// Tangential force of circular actuator i at radius R_b (N).
    pub f_theta: [f64; 3],
    /// Force of vertical actuator i (N).
    pub f_d: [f64; 3],
    /// Cutting load on the tooltip in {O} (N).
    pub f_tool: [f64; 3],
}

impl Loads {
    /// The nine inputs in FMU order: F_theta[1..3], F_d[1..3], F_tool[1..3].
    pub fn to_array(&self) -> [f64; 9] {
        let mut a = [0.0; 9];
        a[..3].copy_from_slice(&self.f_theta);
        a[3..6].copy_from_slice(&self.f_d);
        a[6..].copy_from_slice(&self.f_tool);
        a
    }

    /// From the nine inputs in FMU order.
    pub fn from_array(a: &[f64]) -> Self {
        Loads {
            f_theta: [a[0], a[1], a[2]],
            f_d: [a[3], a[4], a[5]],
            f_tool: [a[6], a[7], a[8]],
        }
    }

    /// Checks that every load is finite; names the FMU input otherwise.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("F_theta", &self.f_theta),
            ("F_d", &self.f_d),
            ("F_tool", &self.f_tool),
        ] {
            for (k, x) in v.iter().enumerate() {
                if !x.is_finite() {
                    return Err(Error::parameter(
                        format!("{name}[{}]", k + 1),
                        x,
                        "must be finite",
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The shape functions of one machine and their integrals.
#[derive(Debug, Clone)]
pub struct LinkShapes {
    /// In-plane set and functions φ_m.
    pub in_plane_set: ShapeSet,
    /// Out-of-plane set and functions ψ_m.
    pub out_of_plane_set: ShapeSet,
    /// φ_m.
    pub in_plane: Vec<ShapeFunction>,
    /// ψ_m.
    pub out_of_plane: Vec<ShapeFunction>,
    /// Single-link Rayleigh–Ritz matrices with the tip load, in-plane.
    pub single_in: SingleLinkMatrices,
    /// Single-link Rayleigh–Ritz matrices with the tip load, out-of-plane.
    pub single_out: SingleLinkMatrices,
}

/// Everything precomputed for the dynamics of one parameter set.
#[derive(Debug, Clone)]
pub struct MachineModel {
    /// Parameters it was built from.
    pub params: MachineParameters,
    /// Mechanism with the shapes' tip values.
    pub mechanism: Mechanism,
    /// Rigid mechanism (for the rigid reference tooltip).
    pub rigid: Mechanism,
    /// Shapes.
    pub shapes: LinkShapes,
    /// Gram matrix ∫ f_a f_b dx of the basis {1, x, φ, ψ}, times ρA.
    gram: DMatrix<f64>,
    /// Global index of each local coordinate of chain i (`chain_indices`).
    globals: [[usize; S_MAX]; CHAINS],
    /// ∫ f_a dx times ρA g.
    weight: DVector<f64>,
    /// Link stiffness K_l (modal × modal, block-diagonal in/out).
    link_stiffness: DMatrix<f64>,
    /// Link damping C_l.
    link_damping: DMatrix<f64>,
    /// Platform principal inertias (body frame).
    platform_inertia: Matrix3<f64>,
    /// Constant generalized servo force τ_g.
    pub tau_g: [f64; ACTUATED],
}

/// Buffers of one evaluation (allocated once per model), and the results of the last
/// evaluation that outputs reuse (M_s in `mass`, G in `g`).
#[derive(Debug, Clone)]
pub struct Workspace {
    g: Mat9xN,
    mass: DMatrix<f64>,
    force: DVector<f64>,
    /// Cholesky factor of `mass` (valid with `chol_ready`).
    chol: DMatrix<f64>,
    /// Per chain: M_l (ns × ns, column-major) and the frame coefficients of E's θ and φ
    /// columns.
    ml: Vec<f64>,
    columns: [ColumnCoefficients; CHAINS],
    /// Platform inertia in {O}, R I_pf Rᵀ.
    iw: Matrix3<f64>,
    /// The chain frames at the configuration (`Mechanism::frames`).
    frames: [ChainFrame; CHAINS],
    alpha: Vec<Vector3<f64>>,
    rates: Vec<f64>,
    hl: DVector<f64>,
    /// W^½ G + W^-½ X (9 × n_u), M_s = Sᵀ M_l' S + its Gram matrix (`assemble_mass`).
    root: Mat9xN,
    f9: Vec9,
    u_dot: DVector<f64>,
    /// Forward-kinematics cache: q and solution of the last solve, with its LU.
    fk_q: Vec<f64>,
    /// Anchors of the forward kinematics (memo).
    anchors: PoseAnchors,
    fk_dep: Option<(DependentState, Lu9)>,
    /// The configuration part (G, E, W, M_l, `iw`, M_s) is that of `fk_q`.
    config_ready: bool,
    /// `chol` is the factor of that M_s.
    chol_ready: bool,
    /// The inputs (u, loads, servo target) of the last evaluation at `fk_q`, whose u̇
    /// (`u_dot`) and motion (`motion`) an evaluation with the same bits returns
    /// (valid with `force_ready`).
    force_key: Vec<f64>,
    motion: MotionSnapshot,
    force_ready: bool,
}

impl Workspace {
    /// M_s of the last evaluation.
    pub fn mass(&self) -> &DMatrix<f64> {
        &self.mass
    }

    /// G (dependent rates per independent speed) of the last evaluation.
    pub fn velocity_map(&self) -> &Mat9xN {
        &self.g
    }
}

/// The kinematic by-products of an evaluation that outputs need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSnapshot {
    /// Dependent rates (φ̇, Ṗ, ω).
    pub v_dep: Vec9,
    /// Dependent accelerations (φ̈, P̈, ω̇).
    pub a_dep: Vec9,
}

impl MachineModel {
    /// Builds the model: shapes for the mass ratio, integrals, K_f, C_f and τ_g.
    pub fn new(params: MachineParameters) -> Result<Self> {
        params.validate()?;
        let link = params.link;
        let (in_set, out_set) = params.shape_sets()?;
        let r = params.mass_ratio();
        let (j_in, j_out) = params.tip_inertias();
        let ml2 = link.mass() * link.length.powi(2);
        let ratios = |j: f64| TipRatios {
            mass_ratio: r,
            inertia_ratio: j / ml2,
        };
        let in_plane = in_set.build(ratios(j_in), link.length)?;
        let out_of_plane = out_set.build(ratios(j_out), link.length)?;
        let m_tip = params.masses.platform / MachineParameters::LINKS;
        let single = |shapes: &[ShapeFunction], j: f64| {
            SingleLinkMatrices::from_integrals(
                &link,
                &ShapeIntegrals::new(shapes, link.length),
                TipLoad {
                    mass: m_tip,
                    inertia: j,
                },
            )
        };
        let single_in = single(&in_plane, j_in);
        let single_out = single(&out_of_plane, j_out);
        let tip = |s: &[ShapeFunction]| s.iter().map(|f| f.value(link.length)).collect::<Vec<_>>();
        let geometry = params.effective_geometry();
        let mechanism = Mechanism::new(geometry, &tip(&in_plane), &tip(&out_of_plane));
        let rigid = Mechanism::rigid(geometry);
        let mut all = in_plane.clone();
        all.extend(out_of_plane.iter().cloned());
        let (gram, ints) = gram_with_rigid(&all, link.length);
        let rho_a = link.mass_per_length();
        let p_in = in_plane.len();
        let nf = all.len();
        let mut link_stiffness = DMatrix::zeros(nf, nf);
        let mut link_damping = DMatrix::zeros(nf, nf);
        for (off, s) in [(0, &single_in), (p_in, &single_out)] {
            let n = s.stiffness.nrows();
            link_stiffness
                .view_mut((off, off), (n, n))
                .copy_from(&s.stiffness);
            if params.damping_zeta > 0.0 {
                let c = modal_damping(s, params.damping_zeta)?;
                link_damping.view_mut((off, off), (n, n)).copy_from(&c);
            }
        }
        let pi = params.platform_inertia();
        let mut model = MachineModel {
            mechanism,
            rigid,
            shapes: LinkShapes {
                in_plane_set: in_set,
                out_of_plane_set: out_set,
                in_plane,
                out_of_plane,
                single_in,
                single_out,
            },
            gram: gram * rho_a,
            globals: [[0; S_MAX]; CHAINS],
            weight: ints * (rho_a * params.gravity),
            link_stiffness,
            link_damping,
            platform_inertia: Matrix3::from_diagonal(&Vector3::new(pi[0], pi[1], pi[2])),
            tau_g: [0.0; ACTUATED],
            params,
        };
        model.globals = std::array::from_fn(|i| model.chain_indices(i));
        model.tau_g = super::statics::servo_gravity_force(&model)?;
        Ok(model)
    }

    /// Number of independent coordinates n_u.
    pub fn dofs(&self) -> usize {
        self.mechanism.independent()
    }

    /// Layout of one chain.
    pub fn layout(&self) -> ChainLayout {
        self.mechanism.layout
    }

    /// A workspace for [`MachineModel::accelerations`].
    pub fn workspace(&self) -> Workspace {
        let n = self.dofs();
        let l = self.layout();
        let (nb, ns) = (l.basis(), l.coords());
        Workspace {
            g: Mat9xN::zeros(n),
            mass: DMatrix::zeros(n, n),
            force: DVector::zeros(n),
            ml: {
                let mut ml = vec![0.0; CHAINS * ns * ns];
                for block in ml.chunks_exact_mut(ns * ns) {
                    self.link_block_constant(block);
                }
                ml
            },
            columns: [ColumnCoefficients::default(); CHAINS],
            iw: Matrix3::zeros(),
            frames: [ChainFrame::new(0.0, 0.0); CHAINS],
            alpha: vec![Vector3::zeros(); nb],
            rates: vec![0.0; ns],
            hl: DVector::zeros(ns),
            root: Mat9xN::zeros(n),
            f9: Vec9::zeros(),
            u_dot: DVector::zeros(n),
            chol: DMatrix::zeros(n, n),
            fk_q: vec![f64::NAN; n],
            fk_dep: None,
            config_ready: false,
            chol_ready: false,
            force_key: vec![f64::NAN; n + FORCE_INPUTS],
            motion: MotionSnapshot {
                v_dep: Vec9::zeros(),
                a_dep: Vec9::zeros(),
            },
            force_ready: false,
            anchors: PoseAnchors::new(self.params.q0),
        }
    }

    /// The initial configuration q0 with the given modal coordinates (zero or static).
    pub fn configuration(&self, q_f: &[f64]) -> Vec<f64> {
        let mut q = self.params.q0.to_vec();
        q.extend_from_slice(q_f);
        q
    }

    /// q = (q_a, q_f) into `q` from the integrated coordinates y_q = (q_a − q0, q_f) (the
    /// first n of the state vector y).
    pub fn configuration_from_state(&self, y_q: &[f64], q: &mut [f64]) {
        q.copy_from_slice(y_q);
        for (qk, q0) in q.iter_mut().zip(&self.params.q0) {
            *qk += q0;
        }
    }

    /// Servo and actuator generalized forces on q_a: τ = Kp (q_ref − q_a) +
    /// Kd (q̇_ref − q̇_a) + τ_g(q_ref) + inputs (`dynamics::servo`).
    fn actuator_forces(
        &self,
        q: &[f64],
        u: &[f64],
        loads: &Loads,
        target: &ServoTarget,
    ) -> [f64; ACTUATED] {
        let s = &self.params.servo;
        let rb = self.params.geometry.base_radius;
        let mut tau = [0.0; ACTUATED];
        for (k, t) in tau.iter_mut().enumerate() {
            let servo = if s.enabled {
                s.kp(k) * (target.q[k] - q[k]) - s.kd(k) * (u[k] - target.q_dot[k])
                    + target.tau_g[k]
            } else {
                0.0
            };
            let input = if k < 3 {
                rb * loads.f_theta[k]
            } else {
                loads.f_d[k - 3]
            };
            *t = servo + input;
        }
        tau
    }

    /// Forward kinematics at q (`mechanism::anchors`: a function of q alone, whatever was
    /// solved before), cached: an unchanged q (bitwise) reuses the last solution and its LU
    /// (the finite-difference Jacobian perturbs u alone for half its columns). `dep`
    /// receives the solution; its value on entry is not used.
    fn kinematics(&self, q: &[f64], dep: &mut DependentState, ws: &mut Workspace) -> Result<Lu9> {
        if let Some((d, lu)) = &ws.fk_dep
            && ws.fk_q.as_slice() == q
        {
            *dep = *d;
            return Ok(*lu);
        }
        ws.config_ready = false;
        ws.chol_ready = false;
        ws.force_ready = false;
        let (d, lu) = ws.anchors.solve(&self.mechanism, q)?;
        ws.fk_q.copy_from_slice(q);
        ws.fk_dep = Some((d, lu));
        *dep = d;
        Ok(lu)
    }

    /// The dependent coordinates of the flexible mechanism at q: a function of q alone.
    pub fn pose(&self, q: &[f64], ws: &mut Workspace) -> Result<DependentState> {
        let mut dep = self.mechanism.initial_guess(q);
        self.kinematics(q, &mut dep, ws)?;
        Ok(dep)
    }

    /// The pose of the rigid mechanism at q_a (for `tool.dr`), a function of q: Newton for
    /// the rigid links from the flexible pose at q (cached) moved by one step with its LU
    /// (the rigid constraints' residual there is the tip deflection, eq. 11), so that one
    /// iteration converges; from the anchors if that fails.
    pub fn rigid_pose(&self, q: &[f64], ws: &mut Workspace) -> Result<DependentState> {
        let qa = &q[..ACTUATED];
        let mut dep = DependentState {
            phi: [0.0; CHAINS],
            position: Vector3::zeros(),
            orientation: nalgebra::UnitQuaternion::identity(),
        };
        if let Ok(lu) = self.kinematics(q, &mut dep, ws)
            && let frames = if ws.config_ready {
                ws.frames
            } else {
                self.mechanism.frames(q, &dep)
            }
            && let Some(delta) = lu.solve(&(-self.mechanism.rigid_residual(q, &frames)))
        {
            self.mechanism.displace(&mut dep, &delta);
            if self.rigid.forward(qa, &mut dep).is_ok() {
                return Ok(dep);
            }
        }
        ws.anchors.solve_rigid(&self.mechanism, &self.rigid, q)
    }

    /// Assembles M_s and Q − h at (q, u) after forward kinematics (`dep` receives the pose
    /// at q). Returns the dependent rates and the convective accelerations γ.
    /// Everything that depends on q alone (G, the link blocks, M_s) is kept for the next
    /// evaluation at the same q, bitwise (the configuration cache of `kinematics`): at the
    /// start of a step after the outputs, and in the u-columns of a finite-difference
    /// Jacobian, only the force part is evaluated. Allocation-free.
    fn assemble(
        &self,
        q: &[f64],
        u: &[f64],
        loads: &Loads,
        target: &ServoTarget,
        dep: &mut DependentState,
        ws: &mut Workspace,
    ) -> Result<(Vec9, Vec9)> {
        let lu = self.kinematics(q, dep, ws)?;
        if !ws.config_ready {
            self.assemble_mass(q, &lu, dep, ws)?;
            ws.config_ready = true;
        }
        self.assemble_force(q, u, loads, target, &lu, dep, ws)
    }

    /// The configuration part of eq. (18) at q: G (eq. 16), M_l per chain, the platform
    /// inertia in {O}, and M_s. Not inlined, nor are its parts and the force part: one
    /// inlined body of them all kept fewer operands in registers (3 % more instructions).
    #[inline(never)]
    fn assemble_mass(
        &self,
        q: &[f64],
        lu: &Lu9,
        dep: &DependentState,
        ws: &mut Workspace,
    ) -> Result<()> {
        let mech = &self.mechanism;
        ws.frames = mech.frames(q, dep);
        mech.velocity_map_with(lu, q, &ws.frames, &mut ws.g)?;
        let n = self.dofs();
        let layout = self.layout();
        let ns = layout.coords();
        // Links: M_l in closed form (`link_block`).
        let nss = ns * ns;
        for i in 0..CHAINS {
            let cfg = mech.chain_config(q, i, dep.phi[i]);
            let f = &ws.frames[i];
            ws.columns[i] = self.column_coefficients(f, cfg.q_in, cfg.q_out);
            self.link_block(f, &ws.columns[i], &mut ws.ml[i * nss..(i + 1) * nss]);
        }

        // Platform + spindle: v_P = G_P u, ω = G_ω u, I_w = R I_pf Rᵀ.
        let rot = dep.orientation.to_rotation_matrix();
        let rt = rot.matrix().transpose();
        ws.iw = rot.matrix() * self.platform_inertia * rt;
        // With X (rows: the link φ couplings M_l[j][φ] at chain i's coordinates) and
        // W = diag(M_l,φφ, m_pf I, I_w): M_s = Sᵀ M_l S + Xᵀ G + Gᵀ X + Gᵀ W G
        // = Sᵀ M_l' S + Hᵀ H with H = W^½ G + W^-½ X (W^½ = diag(√M_l,φφ, √m_pf I,
        // I_pf^½ Rᵀ)) and M_l' = M_l − m_φ m_φᵀ / M_l,φφ off φ.
        let phi_phi: [f64; CHAINS] = std::array::from_fn(|i| ws.ml[i * nss + S_PHI * (ns + 1)]);
        let root_phi = phi_phi.map(f64::sqrt);
        let root_pf = self.params.masses.platform.sqrt();
        let root_i = self.platform_inertia.diagonal().map(f64::sqrt);
        {
            let gs = ws.g.as_slice();
            let hs = ws.root.as_mut_slice();
            for (gc, hc) in gs.chunks_exact(9).zip(hs.chunks_exact_mut(9)) {
                for k in 0..3 {
                    hc[k] = root_phi[k] * gc[k];
                    hc[3 + k] = root_pf * gc[3 + k];
                    hc[6 + k] =
                        root_i[k] * (rt[(k, 0)] * gc[6] + rt[(k, 1)] * gc[7] + rt[(k, 2)] * gc[8]);
                }
            }
            for (i, global) in self.globals.iter().enumerate() {
                let ml_phi = &ws.ml[i * nss + ns * S_PHI..i * nss + ns * (S_PHI + 1)];
                for (j, (gj, x)) in global[..ns].iter().zip(ml_phi).enumerate() {
                    if j != S_PHI {
                        hs[i + 9 * gj] += x / root_phi[i];
                    }
                }
            }
            let hs = ws.root.as_slice();
            let m = ws.mass.as_mut_slice();
            gram_of_columns(hs.as_chunks::<9>().0, m);
            // Direct part Sᵀ M_l' S (the φ row and column went through H).
            for (i, global) in self.globals.iter().enumerate() {
                let ml = &ws.ml[i * nss..(i + 1) * nss];
                let ml_phi = &ml[ns * S_PHI..ns * (S_PHI + 1)];
                for (k, (gk, mk)) in global[..ns].iter().zip(ml.chunks_exact(ns)).enumerate() {
                    if k == S_PHI {
                        continue;
                    }
                    let xk = ml_phi[k] / phi_phi[i];
                    for (j, (gj, v)) in global[..ns].iter().zip(mk).enumerate() {
                        if j != S_PHI {
                            m[gj + n * gk] += v - ml_phi[j] * xk;
                        }
                    }
                }
            }
        }
        // Carriage + column at A_i, slider at C_i.
        let ms = &self.params.masses;
        let rb = self.params.geometry.base_radius;
        for i in 0..CHAINS {
            let (t, d) = (theta_index(i), d_index(i));
            ws.mass[(t, t)] += (ms.carriage + ms.column + ms.slider) * rb * rb;
            ws.mass[(d, d)] += ms.slider;
        }
        Ok(())
    }

    /// Global index of each local coordinate of chain i (φ, local S_PHI, has none: its
    /// entry is unused).
    fn chain_indices(&self, i: usize) -> [usize; S_MAX] {
        let o = self.mechanism.modal_offset(i);
        let mut global = [0usize; S_MAX];
        for (j, gj) in global[..self.layout().coords()].iter_mut().enumerate() {
            *gj = match j {
                0 => theta_index(i),
                1 => d_index(i),
                m => o + m - 3,
            };
        }
        global
    }

    /// The frame coefficients of chain i's θ and φ columns of E (`ChainKinematics::
    /// velocity_basis`): ∂r/∂θ = Σ_a f_a (ct_a e_t + cr_a e_r), ∂r/∂φ = x n_in + Σ_a f_a cu_a u.
    #[inline(never)]
    fn column_coefficients(
        &self,
        f: &ChainFrame,
        q_in: &[f64],
        q_out: &[f64],
    ) -> ColumnCoefficients {
        let mut c = ColumnCoefficients::default();
        c.ct[B_ONE] = self.params.geometry.base_radius;
        c.ct[B_X] = -f.cphi;
        for (m, qm) in q_in.iter().enumerate() {
            c.ct[B_SHAPE + m] = qm * f.sphi;
            c.cu[B_SHAPE + m] = -qm;
        }
        for (m, qm) in q_out.iter().enumerate() {
            c.cr[B_SHAPE + q_in.len() + m] = -qm;
        }
        c
    }

    /// The link block M_l = Σ_ab G_ab E_aᵀ E_b (MODEL.md Sec. 5) in closed form from the
    /// frame dot products (e_t ⊥ e_r, e_z, u, n_in; u ⊥ n_in; e_z·u = −sin φ,
    /// e_z·n_in = −cos φ, e_r·u = −cos φ, e_r·n_in = sin φ): with g = G c for the column
    /// coefficients c of `column_coefficients`, M_θθ = ct·G ct + cr·G cr,
    /// M_θφ = sin φ (G cr)_x − cos φ cu·G cr, M_dφ = −cos φ G_1x − sin φ (G cu)_1,
    /// M_φφ = G_xx + cu·G cu; the rest, Gram entries or zeros, are `link_block_constant`'s.
    /// Column-major ns × ns; writes the entries that depend on q.
    #[inline(never)]
    fn link_block(&self, f: &ChainFrame, c: &ColumnCoefficients, ml: &mut [f64]) {
        let layout = self.layout();
        let (nb, ns, p_in) = (layout.basis(), layout.coords(), layout.p_in);
        let gram = self.gram.as_slice();
        let g = |a: usize, b: usize| gram[a + nb * b];
        let (mut gct, mut gcr, mut gcu) = ([0.0; B_MAX], [0.0; B_MAX], [0.0; B_MAX]);
        for b in 0..nb {
            let col = &gram[nb * b..nb * (b + 1)];
            gct[b] = dot_plain(&c.ct[..nb], col);
            gcr[b] = dot_plain(&c.cr[..nb], col);
            gcu[b] = dot_plain(&c.cu[..nb], col);
        }
        let (cphi, sphi) = (f.cphi, f.sphi);
        let mut put = |j: usize, k: usize, v: f64| {
            ml[j + ns * k] = v;
            ml[k + ns * j] = v;
        };
        put(
            S_THETA,
            S_THETA,
            dot_plain(&c.ct[..nb], &gct[..nb]) + dot_plain(&c.cr[..nb], &gcr[..nb]),
        );
        put(
            S_THETA,
            S_PHI,
            sphi * gcr[B_X] - cphi * dot_plain(&c.cu[..nb], &gcr[..nb]),
        );
        put(S_D, S_PHI, -cphi * g(B_ONE, B_X) - sphi * gcu[B_ONE]);
        put(
            S_PHI,
            S_PHI,
            g(B_X, B_X) + dot_plain(&c.cu[..nb], &gcu[..nb]),
        );
        for m in 0..layout.modal() {
            let (j, a) = (S_MODAL + m, B_SHAPE + m);
            if m < p_in {
                put(S_THETA, j, sphi * gcr[a]);
                put(S_D, j, -cphi * g(B_ONE, a));
            } else {
                put(S_THETA, j, gct[a]);
            }
        }
    }

    /// The entries of M_l that do not depend on q (`link_block` writes the others): Gram
    /// entries (M_dd, M_φ,in, the modal blocks) and zeros (M_θd, M_d,out, M_φ,out,
    /// M_in,out).
    fn link_block_constant(&self, ml: &mut [f64]) {
        let layout = self.layout();
        let (ns, p_in) = (layout.coords(), layout.p_in);
        let g = |a: usize, b: usize| self.gram[(a, b)];
        let mut put = |j: usize, k: usize, v: f64| {
            ml[j + ns * k] = v;
            ml[k + ns * j] = v;
        };
        put(S_THETA, S_D, 0.0);
        put(S_D, S_D, g(B_ONE, B_ONE));
        let modal = layout.modal();
        for m in 0..modal {
            let (j, a) = (S_MODAL + m, B_SHAPE + m);
            let inp = m < p_in;
            if !inp {
                put(S_D, j, 0.0);
            }
            put(S_PHI, j, if inp { g(B_X, a) } else { 0.0 });
            for l in 0..modal {
                let same = (l < p_in) == inp;
                put(j, S_MODAL + l, if same { g(a, B_SHAPE + l) } else { 0.0 });
            }
        }
    }

    /// The link's generalized inertia and gravity forces on its local coordinates,
    /// −Σ_a E_aj · β_a with β_a = Σ_b G_ab α_b + w_a e_z (w: the weights ∫ f_a ρA g dx),
    /// over the frame coefficients of E (`column_coefficients`).
    #[inline(never)]
    fn link_force(
        &self,
        f: &ChainFrame,
        c: &ColumnCoefficients,
        alpha: &[Vector3<f64>],
        hl: &mut [f64],
    ) {
        let layout = self.layout();
        let (nb, p_in) = (layout.basis(), layout.p_in);
        let gram = self.gram.as_slice();
        let weight = self.weight.as_slice();
        // The projections of β_a that E's columns need (the coefficients vanish
        // elsewhere): e_t for 1, x and the in-plane shapes (θ) and the out-of-plane
        // shapes, e_r for the out-of-plane (θ), u for the in-plane (φ), n_in for x (φ)
        // and the in-plane shapes, e_z for 1 (d).
        let (mut s_t, mut s_r, mut s_u, mut bn_x) = (-0.0, -0.0, -0.0, 0.0);
        for a in 0..nb {
            let mut beta = Vector3::new(0.0, 0.0, weight[a]);
            for (b, ab) in alpha.iter().enumerate() {
                beta += gram[a + nb * b] * ab;
            }
            if a < B_SHAPE + p_in {
                s_t += c.ct[a] * beta.dot(&f.et);
            }
            match a {
                B_ONE => hl[S_D] = -beta.z,
                B_X => bn_x = beta.dot(&f.n_in),
                _ if a < B_SHAPE + p_in => {
                    s_u += c.cu[a] * beta.dot(&f.u);
                    hl[S_MODAL + a - B_SHAPE] = -beta.dot(&f.n_in);
                }
                _ => {
                    s_r += c.cr[a] * beta.dot(&f.er);
                    hl[S_MODAL + a - B_SHAPE] = -beta.dot(&f.et);
                }
            }
        }
        hl[S_THETA] = -(s_t + s_r);
        hl[S_PHI] = -(bn_x + s_u);
    }

    /// The force part Q − h of eq. (18) at (q, u), over the configuration part in `ws`.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn assemble_force(
        &self,
        q: &[f64],
        u: &[f64],
        loads: &Loads,
        target: &ServoTarget,
        lu: &Lu9,
        dep: &DependentState,
        ws: &mut Workspace,
    ) -> Result<(Vec9, Vec9)> {
        let mech = &self.mechanism;
        let mut v_dep = Vec9::zeros();
        for (gc, uc) in ws.g.as_slice().chunks_exact(9).zip(u) {
            if *uc != 0.0 {
                for (v, g) in v_dep.iter_mut().zip(gc) {
                    *v += g * uc;
                }
            }
        }
        let c = mech.constraint_bias_in(&ws.frames, q, u, dep, &v_dep);
        let gamma = lu
            .solve(&(-c))
            .ok_or_else(|| Error::Kinematics("singular constraint Jacobian".into()))?;
        let layout = self.layout();
        let (nb, ns) = (layout.basis(), layout.coords());
        let nss = ns * ns;
        let g = self.params.gravity;
        ws.force.as_mut_slice().fill(0.0);

        // Links: f_l[j] = −Σ_ab G_ab E_aj · α_b − gravity_j − M_l[j][φ] γ_i (`link_force`).
        for i in 0..CHAINS {
            mech.local_rates(u, i, v_dep[i], &mut ws.rates);
            mech.chain_in(q, dep, &ws.frames, i)
                .acceleration_basis(&ws.rates, &mut ws.alpha);
            let ml = &ws.ml[i * nss..(i + 1) * nss];
            let hl = ws.hl.as_mut_slice();
            self.link_force(&ws.frames[i], &ws.columns[i], &ws.alpha[..nb], hl);
            for (j, h) in hl.iter_mut().enumerate() {
                *h -= ml[j + ns * S_PHI] * gamma[i];
            }
            // Direct part Sᵀ f_l; the φ part goes through G below.
            let force = ws.force.as_mut_slice();
            for (j, (gj, h)) in self.globals[i][..ns].iter().zip(hl.iter()).enumerate() {
                if j != S_PHI {
                    force[*gj] += h;
                }
            }
            ws.f9[i] = hl[S_PHI];
        }

        // Platform + spindle: v_P = G_P u, ω = G_ω u.
        let m_pf = self.params.masses.platform;
        let iw = ws.iw;
        let omega = Vector3::new(v_dep[6], v_dep[7], v_dep[8]);
        let rt = dep.orientation * self.params.geometry.tool_in_platform();
        let gamma_p = Vector3::new(gamma[3], gamma[4], gamma[5]);
        let gamma_w = Vector3::new(gamma[6], gamma[7], gamma[8]);
        let tool = Vector3::from(loads.f_tool);
        let f_p = Vector3::new(0.0, 0.0, -m_pf * g) - m_pf * gamma_p + tool;
        let moment = -iw * gamma_w - omega.cross(&(iw * omega)) + rt.cross(&tool);
        for k in 0..3 {
            ws.f9[3 + k] = f_p[k];
            ws.f9[6 + k] = moment[k];
        }
        // f += Gᵀ f9.
        let f = ws.force.as_mut_slice();
        for (fc, gc) in f.iter_mut().zip(ws.g.as_slice().chunks_exact(9)) {
            *fc += gc.iter().zip(ws.f9.iter()).map(|(a, b)| a * b).sum::<f64>();
        }

        // Slider weight; actuators and servo.
        let ms = &self.params.masses;
        let tau = self.actuator_forces(q, u, loads, target);
        for i in 0..CHAINS {
            ws.force[d_index(i)] -= ms.slider * g;
        }
        for (k, t) in tau.iter().enumerate() {
            ws.force[k] += t;
        }
        // Elastic and damping forces of the links.
        let nf = layout.modal();
        let (ks, cs) = (self.link_stiffness.as_slice(), self.link_damping.as_slice());
        let force = ws.force.as_mut_slice();
        for i in 0..CHAINS {
            let o = mech.modal_offset(i);
            let (qf, uf) = (&q[o..o + nf], &u[o..o + nf]);
            for (r, fr) in force[o..o + nf].iter_mut().enumerate() {
                let mut f = 0.0;
                for c in 0..nf {
                    f += ks[r + nf * c] * qf[c] + cs[r + nf * c] * uf[c];
                }
                *fr -= f;
            }
        }
        Ok((v_dep, gamma))
    }

    /// Accelerations u̇ = M_s⁻¹ (Q − h) at (q, u) for the loads; `dep` receives the
    /// forward kinematics at q (a function of q alone; its value on entry is not used). Also returns the dependent rates/accelerations;
    /// M_s and G stay in the workspace for the outputs.
    pub fn accelerations(
        &self,
        q: &[f64],
        u: &[f64],
        loads: &Loads,
        dep: &mut DependentState,
        ws: &mut Workspace,
        u_dot: &mut [f64],
    ) -> Result<MotionSnapshot> {
        self.accelerations_with(q, u, loads, &ServoTarget::hold(self), dep, ws, u_dot)
    }

    /// [`MachineModel::accelerations`] with the servo tracking `target`.
    #[allow(clippy::too_many_arguments)]
    pub fn accelerations_with(
        &self,
        q: &[f64],
        u: &[f64],
        loads: &Loads,
        target: &ServoTarget,
        dep: &mut DependentState,
        ws: &mut Workspace,
        u_dot: &mut [f64],
    ) -> Result<MotionSnapshot> {
        if ws.force_ready
            && let Some((d, _)) = &ws.fk_dep
            && same_bits(&ws.fk_q, q)
            && force_key(u, loads, target).eq_bits(&ws.force_key)
        {
            // The same (q, u, inputs) as the last evaluation: its results, bit for bit
            // (the start of a step after the outputs with unchanged inputs).
            *dep = *d;
            u_dot.copy_from_slice(ws.u_dot.as_slice());
            return Ok(ws.motion);
        }
        ws.force_ready = false;
        let (v_dep, gamma) = self.assemble(q, u, loads, target, dep, ws)?;
        if !ws.chol_ready {
            ws.chol.as_mut_slice().copy_from_slice(ws.mass.as_slice());
            if !cholesky_factor_in_place(&mut ws.chol) {
                return Err(Error::Numerical(
                    "generalized mass matrix M_s is not positive definite".into(),
                ));
            }
            ws.chol_ready = true;
        }
        ws.u_dot.as_mut_slice().copy_from_slice(ws.force.as_slice());
        cholesky_solve(&ws.chol, ws.u_dot.as_mut_slice());
        if ws.u_dot.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical("non-finite accelerations".into()));
        }
        u_dot.copy_from_slice(ws.u_dot.as_slice());
        let mut a_dep = gamma;
        for (gc, ud) in ws.g.as_slice().chunks_exact(9).zip(ws.u_dot.iter()) {
            for (a, g) in a_dep.iter_mut().zip(gc) {
                *a += g * ud;
            }
        }
        ws.motion = MotionSnapshot { v_dep, a_dep };
        force_key(u, loads, target).store(&mut ws.force_key);
        ws.force_ready = true;
        Ok(ws.motion)
    }

    /// The generalized mass matrix M_s(q) (for tests and the modal analysis).
    pub fn mass_matrix(&self, q: &[f64], dep: &mut DependentState) -> Result<DMatrix<f64>> {
        let mut ws = self.workspace();
        let u = vec![0.0; self.dofs()];
        self.assemble(
            q,
            &u,
            &Loads::default(),
            &ServoTarget::hold(self),
            dep,
            &mut ws,
        )?;
        Ok(ws.mass)
    }

    /// Q − h at (q, u) (for tests and the modal analysis).
    pub fn generalized_force(
        &self,
        q: &[f64],
        u: &[f64],
        loads: &Loads,
        dep: &mut DependentState,
    ) -> Result<DVector<f64>> {
        self.generalized_force_with(q, u, loads, &ServoTarget::hold(self), dep)
    }

    /// [`MachineModel::generalized_force`] with the servo tracking `target`.
    pub fn generalized_force_with(
        &self,
        q: &[f64],
        u: &[f64],
        loads: &Loads,
        target: &ServoTarget,
        dep: &mut DependentState,
    ) -> Result<DVector<f64>> {
        let mut ws = self.workspace();
        self.assemble(q, u, loads, target, dep, &mut ws)?;
        Ok(ws.force)
    }

    /// The generalized forces of the elastic links on q_f: −K_f q_f (for statics).
    pub fn link_stiffness(&self) -> &DMatrix<f64> {
        &self.link_stiffness
    }

    /// Kinetic energy ½ uᵀ M_s u.
    pub fn kinetic_energy(&self, q: &[f64], u: &[f64], dep: &mut DependentState) -> Result<f64> {
        let m = self.mass_matrix(q, dep)?;
        let uv = DVector::from_column_slice(u);
        Ok(0.5 * uv.dot(&(&m * &uv)))
    }

    /// Potential energy: strain + gravity (z = 0 at the base plane) + servo spring
    /// ½ Δqᵀ Kp Δq − τ_gᵀ Δq, Δq = q_a − q0 (FMU.md `energy.potential`). Requires `dep`
    /// to be the forward kinematics solution at q.
    pub fn potential_energy(&self, q: &[f64], dep: &DependentState) -> f64 {
        let mech = &self.mechanism;
        let layout = self.layout();
        let nf = layout.modal();
        let mut strain = 0.0;
        let mut gravity = 0.0;
        let mut r = [Vector3::zeros(); B_MAX];
        let k = self.link_stiffness.as_slice();
        for i in 0..CHAINS {
            let o = mech.modal_offset(i);
            let qf = &q[o..o + nf];
            let kq: f64 = (0..nf)
                .map(|c| qf[c] * dot_plain(&k[nf * c..nf * (c + 1)], qf))
                .sum();
            strain += 0.5 * kq;
            mech.chain(q, i, dep.phi[i])
                .position_basis(&mut r[..layout.basis()]);
            gravity += self
                .weight
                .iter()
                .zip(&r)
                .map(|(w, v)| w * v.z)
                .sum::<f64>();
            gravity += self.params.masses.slider * self.params.gravity * q[d_index(i)];
        }
        gravity += self.params.masses.platform * self.params.gravity * dep.position.z;
        let mut servo = 0.0;
        if self.params.servo.enabled {
            for (k, (qk, q0k)) in q.iter().zip(&self.params.q0).enumerate() {
                let dq = qk - q0k;
                servo += 0.5 * self.params.servo.kp(k) * dq * dq - self.tau_g[k] * dq;
            }
        }
        strain + gravity + servo
    }

    /// The tooltip Jacobian J_tool = G_P − [R t]× G_ω (3 × n_u) at the current state.
    pub fn tool_jacobian(
        &self,
        q: &[f64],
        dep: &DependentState,
    ) -> Result<nalgebra::Matrix3xX<f64>> {
        let mut g = Mat9xN::zeros(self.dofs());
        self.mechanism.velocity_map(q, dep, &mut g)?;
        let rt = dep.orientation * self.params.geometry.tool_in_platform();
        Ok(g.fixed_rows::<3>(3) - skew(&rt) * g.fixed_rows::<3>(6))
    }
}

/// Largest number of local coordinates of a chain, n_s = 3 + 2·MAX_MODES.
const S_MAX: usize = S_MODAL + 2 * crate::link::shape_set::MAX_MODES;

/// Largest number of basis functions of a chain, n_b = 2 + 2·MAX_MODES.
const B_MAX: usize = B_SHAPE + 2 * crate::link::shape_set::MAX_MODES;

/// The frame coefficients of a chain's θ and φ columns of E (`column_coefficients`).
#[derive(Debug, Clone, Copy, Default)]
struct ColumnCoefficients {
    /// θ column on e_t.
    ct: [f64; B_MAX],
    /// θ column on e_r.
    cr: [f64; B_MAX],
    /// φ column on u (besides x n_in).
    cu: [f64; B_MAX],
}

/// M = Hᵀ H (column-major n × n) for the n columns of H (9 each): every entry as two
/// partial sums over the even and the odd k < 8 (two lanes), then k = 8; the lower
/// triangle, mirrored.
#[inline(never)]
fn gram_of_columns(h: &[[f64; 9]], m: &mut [f64]) {
    let n = h.len();
    for (c, hc) in h.iter().enumerate() {
        for (r, hr) in h.iter().enumerate().skip(c) {
            let mut acc = [0.0; 2];
            for k in 0..4 {
                acc[0] += hr[2 * k] * hc[2 * k];
                acc[1] += hr[2 * k + 1] * hc[2 * k + 1];
            }
            let v = (acc[0] + acc[1]) + hr[8] * hc[8];
            m[r + n * c] = v;
            m[c + n * r] = v;
        }
    }
}

/// Σ x_i y_i in order.
fn dot_plain(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).map(|(a, b)| a * b).sum()
}

/// Which basis functions appear in each column of the velocity basis E (chain.rs):
/// θ: all; d: 1; φ: x and the in-plane shapes; q_in,m: φ_m; q_out,m: ψ_m.
#[cfg(test)]
fn velocity_pattern(layout: ChainLayout) -> Vec<Vec<usize>> {
    let (p_in, nb) = (layout.p_in, layout.basis());
    let mut pat = vec![
        (0..nb).collect(),
        vec![B_ONE],
        std::iter::once(B_X)
            .chain((0..p_in).map(|m| B_SHAPE + m))
            .collect(),
    ];
    for m in 0..layout.modal() {
        pat.push(vec![B_SHAPE + m]);
    }
    pat
}

/// Cholesky factorization A = L Lᵀ of a symmetric positive definite A in place: row i
/// of L is kept in column i (entries a[n i .. n i + i], the diagonal at a[n i + i]), so
/// that every inner product runs over contiguous memory. False if A is not positive
/// definite.
#[inline(never)]
fn cholesky_factor_in_place(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    let a = a.as_mut_slice();
    // The sizes n_u = 6 + 6p of the machine as constants (the loops know their bounds).
    match n {
        12 => cholesky_rows_n(a, 12),
        18 => cholesky_rows_n(a, 18),
        24 => cholesky_rows_n(a, 24),
        _ => cholesky_rows_n(a, n),
    }
}

/// [`cholesky_factor_in_place`] on the n × n slice `a`; inlined at constant n.
#[inline(always)]
fn cholesky_rows_n(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let (head, tail) = a.split_at_mut(n * (j + 1));
        let lj = &head[n * j..n * j + j];
        let d = head[n * j + j] - dot(lj, lj);
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        head[n * j + j] = d;
        let lj = &head[n * j..n * j + j];
        for i in j + 1..n {
            let col = &mut tail[n * (i - j - 1)..n * (i - j)];
            col[j] = (col[j] - dot(&col[..j], lj)) / d;
        }
    }
    true
}

/// Solves L Lᵀ x = b in place with the factor of [`cholesky_factor_in_place`].
#[inline(never)]
fn cholesky_solve(l: &DMatrix<f64>, b: &mut [f64]) {
    let a = l.as_slice();
    match b.len() {
        12 => cholesky_solve_n(a, &mut b[..12], 12),
        18 => cholesky_solve_n(a, &mut b[..18], 18),
        24 => cholesky_solve_n(a, &mut b[..24], 24),
        n => cholesky_solve_n(a, b, n),
    }
}

/// [`cholesky_solve`] with the factor `a` (n × n); inlined at constant n.
#[inline(always)]
fn cholesky_solve_n(a: &[f64], b: &mut [f64], n: usize) {
    // Forward: L y = b with L(i, k) = a[n i + k].
    for i in 0..n {
        let s = b[i] - dot(&a[n * i..n * i + i], &b[..i]);
        b[i] = s / a[n * i + i];
    }
    // Backward: Lᵀ x = y by columns of Lᵀ (rows of L, contiguous): x_i, then
    // b_k −= L(i, k) x_i for k < i.
    for i in (0..n).rev() {
        let xi = b[i] / a[n * i + i];
        b[i] = xi;
        for (bk, l) in b[..i].iter_mut().zip(&a[n * i..n * i + i]) {
            *bk -= l * xi;
        }
    }
}

/// Inputs of the force part besides q: the nine loads and the servo target.
const FORCE_INPUTS: usize = 9 + 3 * ACTUATED;

/// The key of the force memo: u, then the loads and the servo target.
struct ForceKey<'a> {
    u: &'a [f64],
    inputs: [f64; FORCE_INPUTS],
}

fn force_key<'a>(u: &'a [f64], loads: &Loads, target: &ServoTarget) -> ForceKey<'a> {
    let mut inputs = [0.0; FORCE_INPUTS];
    inputs[..9].copy_from_slice(&loads.to_array());
    let servo = [&target.q, &target.q_dot, &target.tau_g];
    for (chunk, v) in inputs[9..].chunks_exact_mut(ACTUATED).zip(servo) {
        chunk.copy_from_slice(v);
    }
    ForceKey { u, inputs }
}

impl ForceKey<'_> {
    /// The key equals `stored` bit for bit.
    fn eq_bits(&self, stored: &[f64]) -> bool {
        let (su, si) = stored.split_at(self.u.len());
        same_bits(su, self.u) && same_bits(si, &self.inputs)
    }

    fn store(&self, stored: &mut [f64]) {
        let (su, si) = stored.split_at_mut(self.u.len());
        su.copy_from_slice(self.u);
        si.copy_from_slice(&self.inputs);
    }
}

/// Σ x_i y_i with four partial sums (independent additions: the factorization's inner
/// products are otherwise one chain of dependent additions each).
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let (xc, yc) = (x.chunks_exact(4), y.chunks_exact(4));
    let tail: f64 = xc
        .remainder()
        .iter()
        .zip(yc.remainder())
        .map(|(p, q)| p * q)
        .sum();
    let mut acc = [0.0; 4];
    for (p, q) in xc.zip(yc) {
        for k in 0..4 {
            acc[k] += p[k] * q[k];
        }
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// C = 2ζ M (M⁻¹K)^{1/2} = 2ζ M V Ω Vᵀ M with M-orthonormal V (MODEL.md Sec. 5).
fn modal_damping(s: &SingleLinkMatrices, zeta: f64) -> Result<DMatrix<f64>> {
    let e = generalized_symmetric(&s.stiffness, &s.mass)?;
    let omega = DMatrix::from_diagonal(&e.values.map(|v| v.max(0.0).sqrt()));
    let mv = &s.mass * &e.vectors;
    Ok((&mv * omega * mv.transpose()) * (2.0 * zeta))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default machine with `modes` shapes per direction.
    fn model_with_modes(modes: usize) -> MachineModel {
        MachineModel::new(MachineParameters {
            modes,
            ..Default::default()
        })
        .unwrap()
    }

    pub(crate) fn sample_state(model: &MachineModel) -> (Vec<f64>, Vec<f64>) {
        let n = model.dofs();
        let mut q = model.params.q0.to_vec();
        q[0] += 0.01;
        q[4] -= 0.002;
        for k in ACTUATED..n {
            q.push(2e-4 * ((k as f64) * 1.3).sin());
        }
        let u: Vec<f64> = (0..n)
            .map(|k| {
                if k < ACTUATED {
                    0.2 * ((k as f64) * 0.9).cos()
                } else {
                    0.05 * ((k as f64) * 0.4).sin()
                }
            })
            .collect();
        (q, u)
    }

    #[test]
    fn configuration_cache_gives_the_bits_of_a_fresh_evaluation() {
        // The same q with another u (and loads) reuses G, the link blocks and M_s's
        // factor; the result must be bit for bit that of a fresh workspace, also after
        // the cache moved to another q and back.
        let model = MachineModel::new(MachineParameters::default()).unwrap();
        let (q, u) = sample_state(&model);
        let n = model.dofs();
        let u2: Vec<f64> = u.iter().map(|v| -0.7 * v + 1e-3).collect();
        let loads = Loads {
            f_tool: [1.0, -2.0, 10.0],
            ..Loads::default()
        };
        let eval = |ws: &mut Workspace, q: &[f64], u: &[f64], loads: &Loads| {
            let mut dep = model.mechanism.initial_guess(q);
            let mut out = vec![0.0; n];
            let m = model
                .accelerations(q, u, loads, &mut dep, ws, &mut out)
                .unwrap();
            (
                bits(&out),
                bits(m.a_dep.as_slice()),
                bits(ws.mass().as_slice()),
            )
        };
        let fresh = eval(&mut model.workspace(), &q, &u2, &loads);
        let mut ws = model.workspace();
        eval(&mut ws, &q, &u, &Loads::default());
        assert_eq!(eval(&mut ws, &q, &u2, &loads), fresh);
        let mut q_other = q.clone();
        q_other[ACTUATED] += 1e-6;
        eval(&mut ws, &q_other, &u, &loads);
        model.pose(&q, &mut ws).unwrap();
        assert_eq!(eval(&mut ws, &q, &u2, &loads), fresh);
    }

    #[test]
    fn force_memo_returns_the_last_evaluation_only_for_the_same_inputs() {
        // A repeated (q, u, loads, target) returns the stored u̇; a change of any of them
        // is evaluated afresh (each against a fresh workspace).
        let model = MachineModel::new(MachineParameters::default()).unwrap();
        let (q, u) = sample_state(&model);
        let n = model.dofs();
        let loads = Loads {
            f_tool: [1.0, -2.0, 10.0],
            ..Loads::default()
        };
        let target = ServoTarget::hold(&model);
        let eval = |ws: &mut Workspace, u: &[f64], loads: &Loads, target: &ServoTarget| {
            let mut dep = model.mechanism.initial_guess(&q);
            let mut out = vec![0.0; n];
            let m = model
                .accelerations_with(&q, u, loads, target, &mut dep, ws, &mut out)
                .unwrap();
            (
                bits(&out),
                bits(m.v_dep.as_slice()),
                bits(m.a_dep.as_slice()),
            )
        };
        let mut ws = model.workspace();
        let first = eval(&mut ws, &u, &loads, &target);
        assert_eq!(eval(&mut ws, &u, &loads, &target), first);
        let mut u2 = u.clone();
        u2[n - 1] += 1e-3;
        let mut loads2 = loads;
        loads2.f_tool[0] = -loads2.f_tool[0];
        let mut target2 = target;
        target2.q[2] += 1e-4;
        for (u, loads, target) in [
            (&u2, &loads, &target),
            (&u, &loads2, &target),
            (&u, &loads, &target2),
        ] {
            let fresh = eval(&mut model.workspace(), u, loads, target);
            assert_ne!(fresh.0, first.0);
            assert_eq!(eval(&mut ws, u, loads, target), fresh);
            eval(&mut ws, &u2, &loads2, &target2);
        }
    }

    /// M_l and the link force by the sums over the basis that the closed forms replace:
    /// E from `velocity_basis`, W_bk = Σ_a G_ab E_ak over the non-zero pattern,
    /// M_l[j][k] = Σ_b E_bj · W_bk, f_l[j] = −Σ_b W_bj · α_b − Σ_b w_b E_bj,z.
    fn link_terms_by_basis(
        model: &MachineModel,
        q: &[f64],
        dep: &DependentState,
        i: usize,
        rates: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let layout = model.layout();
        let (nb, ns) = (layout.basis(), layout.coords());
        let pattern = velocity_pattern(layout);
        let gram = model.gram.as_slice();
        let chain = model.mechanism.chain(q, i, dep.phi[i]);
        let mut e = vec![Vector3::zeros(); nb * ns];
        chain.velocity_basis(&mut e);
        let mut w = vec![Vector3::zeros(); nb * ns];
        for (k, pat) in pattern.iter().enumerate() {
            for &a in pat {
                for b in 0..nb {
                    w[b * ns + k] += gram[a + nb * b] * e[a * ns + k];
                }
            }
        }
        let mut ml = vec![0.0; ns * ns];
        for j in 0..ns {
            for k in 0..ns {
                ml[j + ns * k] = pattern[j]
                    .iter()
                    .map(|&b| e[b * ns + j].dot(&w[b * ns + k]))
                    .sum();
            }
        }
        let mut alpha = vec![Vector3::zeros(); nb];
        chain.acceleration_basis(rates, &mut alpha);
        let hl = (0..ns)
            .map(|j| {
                let h: f64 = (0..nb).map(|b| w[b * ns + j].dot(&alpha[b])).sum();
                let grav: f64 = pattern[j]
                    .iter()
                    .map(|&b| model.weight[b] * e[b * ns + j].z)
                    .sum();
                -grav - h
            })
            .collect();
        (ml, hl)
    }

    #[test]
    fn link_block_and_force_match_the_sums_over_the_basis() {
        // The closed forms against the basis sums, for p = 1, 2, 3, at a deflected,
        // moving state.
        for modes in [1, 2, 3] {
            let model = model_with_modes(modes);
            let (q, u) = sample_state(&model);
            let dep = model.pose(&q, &mut model.workspace()).unwrap();
            let layout = model.layout();
            let (nb, ns) = (layout.basis(), layout.coords());
            let frames = model.mechanism.frames(&q, &dep);
            for i in 0..CHAINS {
                let mut rates = vec![0.0; ns];
                model
                    .mechanism
                    .local_rates(&u, i, 0.3 + i as f64, &mut rates);
                let (ml_ref, hl_ref) = link_terms_by_basis(&model, &q, &dep, i, &rates);
                let cfg = model.mechanism.chain_config(&q, i, dep.phi[i]);
                let c = model.column_coefficients(&frames[i], cfg.q_in, cfg.q_out);
                let mut ml = vec![f64::NAN; ns * ns];
                model.link_block_constant(&mut ml);
                model.link_block(&frames[i], &c, &mut ml);
                let mut alpha = vec![Vector3::zeros(); nb];
                model
                    .mechanism
                    .chain_in(&q, &dep, &frames, i)
                    .acceleration_basis(&rates, &mut alpha);
                let mut hl = vec![f64::NAN; ns];
                model.link_force(&frames[i], &c, &alpha, &mut hl);
                let scale = ml_ref.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for (k, (a, b)) in ml.iter().zip(&ml_ref).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-14 * scale,
                        "p={modes} chain {i} M_l[{}][{}]: {a} vs {b}",
                        k % ns,
                        k / ns
                    );
                }
                let scale = hl_ref.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for (j, (a, b)) in hl.iter().zip(&hl_ref).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-14 * scale,
                        "p={modes} chain {i} f_l[{j}]: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn dot_and_cholesky_solve_match_plain_references() {
        // dot against the sum in order, for every remainder of the four partial sums;
        // L Lᵀ x = b against nalgebra's Cholesky of a made-up SPD matrix.
        for len in 0..14 {
            let x: Vec<f64> = (0..len).map(|k| (k as f64 * 0.37).sin()).collect();
            let y: Vec<f64> = (0..len).map(|k| (k as f64 * 0.91).cos()).collect();
            let plain: f64 = x.iter().zip(&y).map(|(a, b)| a * b).sum();
            assert!(
                (dot(&x, &y) - plain).abs() <= 1e-15 * len as f64,
                "length {len}"
            );
        }
        let n = 13;
        let r = DMatrix::from_fn(n, n, |i, j| ((3 * i + 7 * j) as f64 * 0.29).sin());
        let a = &r * r.transpose() + DMatrix::identity(n, n) * 0.5;
        let b: Vec<f64> = (0..n).map(|k| (k as f64 * 0.53).cos()).collect();
        let reference = a
            .clone()
            .cholesky()
            .unwrap()
            .solve(&DVector::from_column_slice(&b));
        let mut l = a.clone();
        assert!(cholesky_factor_in_place(&mut l));
        let mut x = b.clone();
        cholesky_solve(&l, &mut x);
        for (k, (xk, rk)) in x.iter().zip(reference.iter()).enumerate() {
            assert!(
                (xk - rk).abs() < 1e-11 * rk.abs().max(1.0),
                "x[{k}]: {xk} vs {rk}"
            );
        }
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite() {
        for modes in [1, 2, 4] {
            let model = model_with_modes(modes);
            let (q, _) = sample_state(&model);
            let mut dep = model.mechanism.initial_guess(&q);
            let m = model.mass_matrix(&q, &mut dep).unwrap();
            assert!((&m - m.transpose()).amax() < 1e-14 * m.amax());
            let e = m.clone().symmetric_eigen();
            assert!(
                e.eigenvalues.min() > 0.0,
                "modes={modes}: {}",
                e.eigenvalues.min()
            );
        }
    }

    #[test]
    fn kinetic_energy_equals_the_sum_over_bodies() {
        // ½ uᵀ M_s u against a direct sum: links by quadrature of ½ρA|ṙ(x)|², platform,
        // carriages, columns and sliders, with velocities from finite differences of FK.
        let model = MachineModel::new(MachineParameters::default()).unwrap();
        let (q, u) = sample_state(&model);
        let mut dep = model.mechanism.initial_guess(&q);
        model.mechanism.forward(&q, &mut dep).unwrap();
        let ke = model.kinetic_energy(&q, &u, &mut dep.clone()).unwrap();
        let h = 1e-6;
        let at = |t: f64| -> (Vec<f64>, DependentState) {
            let qt: Vec<f64> = q.iter().zip(&u).map(|(a, b)| a + t * b).collect();
            let mut d = dep;
            model.mechanism.forward(&qt, &mut d).unwrap();
            (qt, d)
        };
        let (qp, dp) = at(h);
        let (qm, dm) = at(-h);
        let gl = crate::numerics::quadrature::GaussLegendre::new(40);
        let link = model.params.link;
        let mut direct = 0.0;
        for i in 0..3 {
            let point = |qq: &[f64], dd: &DependentState, x: f64| {
                let mut r = vec![Vector3::zeros(); model.layout().basis()];
                model
                    .mechanism
                    .chain(qq, i, dd.phi[i])
                    .position_basis(&mut r);
                let mut f = vec![1.0, x];
                f.extend(model.shapes.in_plane.iter().map(|s| s.value(x)));
                f.extend(model.shapes.out_of_plane.iter().map(|s| s.value(x)));
                crate::mechanism::chain::combine(&f, &r)
            };
            direct += gl.integrate(0.0, link.length, |x| {
                let v = (point(&qp, &dp, x) - point(&qm, &dm, x)) / (2.0 * h);
                0.5 * link.mass_per_length() * v.norm_squared()
            });
            let rb = model.params.geometry.base_radius;
            let ms = model.params.masses;
            direct += 0.5 * (ms.carriage + ms.column + ms.slider) * (rb * u[i]).powi(2);
            direct += 0.5 * ms.slider * u[3 + i].powi(2);
        }
        let vp = (dp.position - dm.position) / (2.0 * h);
        let w = (dp.orientation * dm.orientation.inverse()).scaled_axis() / (2.0 * h);
        let rot = dep.orientation.to_rotation_matrix();
        let iw = rot.matrix() * model.platform_inertia * rot.matrix().transpose();
        direct += 0.5 * model.params.masses.platform * vp.norm_squared() + 0.5 * w.dot(&(iw * w));
        assert!((ke - direct).abs() < 1e-7 * ke, "{ke} vs {direct}");
    }

    #[test]
    fn generalized_gravity_is_minus_the_gradient_of_the_potential() {
        let mut p = MachineParameters::default();
        p.servo.enabled = false;
        let model = MachineModel::new(p).unwrap();
        let (q, _) = sample_state(&model);
        let zero = vec![0.0; model.dofs()];
        let mut dep = model.mechanism.initial_guess(&q);
        let f = model
            .generalized_force(&q, &zero, &Loads::default(), &mut dep)
            .unwrap();
        let pot = |qq: &[f64]| {
            let mut d = dep;
            model.mechanism.forward(qq, &mut d).unwrap();
            model.potential_energy(qq, &d)
        };
        for k in 0..model.dofs() {
            let h = if k < ACTUATED { 1e-6 } else { 1e-8 };
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let fd = -(pot(&qp) - pot(&qm)) / (2.0 * h);
            let scale = f.amax().max(1.0);
            assert!((fd - f[k]).abs() < 1e-6 * scale, "q[{k}]: {fd} vs {}", f[k]);
        }
    }

    #[test]
    fn velocity_terms_match_lagranges_equations() {
        // With zero stiffness/gravity effects removed, h(q, u) = d/dt(M u) − ∂T/∂q
        // along the motion: check Q − h against (M(q+δ) − M(q−δ))/2δ·u − ∇_q T by FD.
        let mut p = MachineParameters::default();
        p.servo.enabled = false;
        p.gravity = 0.0;
        let model = MachineModel::new(p).unwrap();
        let (q, u) = sample_state(&model);
        let n = model.dofs();
        let mut dep = model.mechanism.initial_guess(&q);
        model.mechanism.forward(&q, &mut dep).unwrap();
        let mass_at = |qq: &[f64]| {
            let mut d = dep;
            model.mass_matrix(qq, &mut d).unwrap()
        };
        let uv = DVector::from_column_slice(&u);
        let h = 1e-6;
        // Ṁ u = Σ_k ∂M/∂q_k u_k u.
        let mut mdot_u = DVector::zeros(n);
        let mut grad_t = DVector::zeros(n);
        for k in 0..n {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let dm = (mass_at(&qp) - mass_at(&qm)) / (2.0 * h);
            mdot_u += &dm * &uv * u[k];
            grad_t[k] = 0.5 * uv.dot(&(&dm * &uv));
        }
        let h_lagrange = mdot_u - grad_t;
        // Our force without elastic terms: f = −h − K q_f (gravity 0, no servo, no load).
        let f = model
            .generalized_force(&q, &u, &Loads::default(), &mut dep)
            .unwrap();
        let mut elastic = DVector::zeros(n);
        let nf = model.layout().modal();
        for i in 0..3 {
            let o = model.mechanism.modal_offset(i);
            let qf = DVector::from_column_slice(&q[o..o + nf]);
            elastic
                .rows_mut(o, nf)
                .copy_from(&(model.link_stiffness() * qf));
        }
        let ours = -(f + elastic);
        let scale = h_lagrange.amax();
        assert!(
            (&ours - &h_lagrange).amax() < 1e-6 * scale,
            "{ours} vs {h_lagrange}"
        );
    }
}
