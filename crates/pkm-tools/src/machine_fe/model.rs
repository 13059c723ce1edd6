//! The whole machine at a pose as a finite-element model: three links of frame
//! elements, the rigid platform + spindle, the joints as linear constraints, and
//! (as an option) the actuated joints with servo springs.
//!
//! **Geometry.** The pose comes from the rigid-link forward kinematics
//! (`Mechanism::rigid(geometry).forward_from_guess(q_a)`): passive angles φ_i, platform
//! centre P and orientation R. Link i runs from C_i = R_b e_r(θ_i) + d_i e_z along
//! u_i (length L, `elements` equal frame elements, element frame x = u_i, y = e_t(θ_i),
//! z = n_in,i) to the spherical joint B_i = P + R b_i.
//!
//! **Free system.** DOFs: 6 per link node (translations and small rotations in {O}),
//! links 1, 2, 3, nodes from the revolute joint (node 0) to the spherical joint (node n);
//! then the platform (translation of P, small rotation vector δθ); then, with the servo
//! option, the actuated joints (δθ_1..3, δd_1..3). The platform is a solid cylinder of
//! mass m_pf, radius R_pf, thickness t_pf, centre of mass at P: I_zz = m R²/2,
//! I_xx = I_yy = m (3R² + t²)/12 in the platform frame, R I Rᵀ in {O}.
//!
//! **Joints** (rows of C x = 0, see [`Joints`]):
//! - revolute joint at the slider, actuators locked: base-node translation zero, base
//!   rotation zero about u_i and n_in,i (free only about e_t(θ_i): the passive angle);
//! - with the servo: the carriage rotation δθ_i about e_z carries the slider, so the
//!   base node translates by R_b δθ_i e_t + δd_i e_z and its rotation minus δθ_i e_z is
//!   free only about e_t; carriage + column (point mass at A_i, MODEL.md Sec. 5)
//!   move R_b δθ_i e_t, the slider R_b δθ_i e_t + δd_i e_z; springs `servo.Kp_theta` on
//!   θ_i and `servo.Kp_d` on d_i (FMU.md);
//! - spherical joint: the tip node shares the platform's translation at the joint,
//!   x_tip = t + δθ × R b_i; the tip rotations stay free (no moment is transmitted);
//! - axially rigid option: every node's displacement along u_i equals the base node's
//!   (for a like-for-like comparison with the assumed-mode model, which neglects axial
//!   deformation; with locked actuators this also constrains the platform).
//!
//! **Neglected**: prestress (geometric stiffness from gravity or preload; the axial
//! loads are ~10⁻⁴ of the links' Euler load), rotary inertia of the link section,
//! shear deformation, flexibility of columns, carriages and platform.

use super::classify::{ModeClass, classify};
use super::constraints::{Constraints, Row};
use super::frame::{FrameElement, FrameSection, Mat12, NODE_DOFS, Vec12};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use pkm_core::error::{Error, Result, require_count, require_non_negative};
use pkm_core::link::LinkProperties;
use pkm_core::mechanism::chain::ChainFrame;
use pkm_core::mechanism::rotation::cardan_angles;
use pkm_core::mechanism::{
    ACTUATED, CHAINS, DependentState, Geometry, Mechanism, d_index, theta_index,
};
use pkm_core::mechanism::{Masses, Q_A0};
use pkm_core::numerics::eigen::generalized_symmetric;
use serde::Serialize;

/// Default number of frame elements per link: the first twelve modes (up to ~3.1 kHz)
/// within 2e-5 of the 32-element values (`pkm fe-convergence`), solved in ~0.1 s.
pub const DEFAULT_ELEMENTS: usize = 16;
/// Largest mesh accepted (the solver is dense).
pub const MAX_ELEMENTS: usize = 64;
/// Poisson's ratio of the links (MODEL.md Sec. 1, assumption), for G = E/(2(1+ν)).
pub const DEFAULT_POISSON: f64 = 0.3;

/// Joint servo stiffnesses (FMU.md `servo.Kp_theta`, `servo.Kp_d`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ServoGains {
    /// N·m/rad on each θ_i.
    pub kp_theta: f64,
    /// N/m on each d_i.
    pub kp_d: f64,
}

impl ServoGains {
    /// The FMU defaults: 2000 N·m/rad and 4.0e4 N/m.
    pub const FMU_DEFAULT: ServoGains = ServoGains {
        kp_theta: 2000.0,
        kp_d: 4.0e4,
    };
}

/// The joint at the link base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BaseJoint {
    /// Revolute joint about e_t(θ_i) on a locked slider.
    Locked,
    /// Revolute joint on the actuated joints with servo springs.
    Servo(ServoGains),
    /// No base joint (tests of the constraint model).
    Free,
}

/// Which joints the model imposes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joints {
    /// Base joint of every link.
    pub base: BaseJoint,
    /// Spherical joints between link tips and platform.
    pub spherical: bool,
    /// Axially rigid links.
    pub axially_rigid: bool,
}

/// Options of the whole-machine model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MachineFeOptions {
    /// Geometry (Table 1 by default).
    pub geometry: Geometry,
    /// Link section and material (E may be set; the paper's study used 200 GPa).
    pub link: LinkProperties,
    /// Poisson's ratio ν (torsion only).
    pub poisson: f64,
    /// Rigid-body masses.
    pub masses: Masses,
    /// Frame elements per link.
    pub elements: usize,
    /// Axially rigid links.
    pub axially_rigid: bool,
    /// Servo springs on the actuated joints instead of locked actuators.
    pub servo: Option<ServoGains>,
}

impl Default for MachineFeOptions {
    /// Table 1 (E = 205 GPa, platform 0.158 kg), ν = 0.3, 16 elements, locked
    /// actuators, axially flexible links.
    fn default() -> Self {
        MachineFeOptions {
            geometry: Geometry::TABLE1,
            link: LinkProperties::TABLE1,
            poisson: DEFAULT_POISSON,
            masses: Masses::TABLE1,
            elements: DEFAULT_ELEMENTS,
            axially_rigid: false,
            servo: None,
        }
    }
}

impl MachineFeOptions {
    /// Checks every option; errors name the parameter.
    pub fn validate(&self) -> Result<()> {
        self.geometry.validate()?;
        self.link.validate()?;
        if (self.geometry.link_length - self.link.length).abs() > 1e-12 * self.link.length {
            return Err(Error::parameter(
                "link.L",
                self.link.length,
                format!(
                    "differs from the geometry's link length {}",
                    self.geometry.link_length
                ),
            ));
        }
        if !(self.poisson.is_finite() && self.poisson > -1.0 && self.poisson < 0.5) {
            return Err(Error::parameter(
                "poisson",
                self.poisson,
                "must be in (-1, 0.5)",
            ));
        }
        self.masses.validate()?;
        require_count("elements", self.elements, MAX_ELEMENTS)?;
        if let Some(s) = self.servo {
            require_non_negative("servo.Kp_theta", s.kp_theta)?;
            require_non_negative("servo.Kp_d", s.kp_d)?;
        }
        Ok(())
    }

    /// The mass ratio r = (m_pf/3)/m.
    pub fn mass_ratio(&self) -> f64 {
        self.masses.platform / (CHAINS as f64 * self.link.mass())
    }

    /// The joints these options impose.
    pub fn joints(&self) -> Joints {
        Joints {
            base: match self.servo {
                Some(g) => BaseJoint::Servo(g),
                None => BaseJoint::Locked,
            },
            spherical: true,
            axially_rigid: self.axially_rigid,
        }
    }
}

/// The undeformed geometry of chain i at the pose.
#[derive(Debug, Clone, Copy)]
pub struct ChainGeometry {
    /// Carriage angle θ_i (rad).
    pub theta: f64,
    /// Passive angle φ_i (rad).
    pub phi: f64,
    /// Revolute joint C_i (m).
    pub base: Vector3<f64>,
    /// Unit vectors e_r, e_t, u, n_in.
    pub frame: ChainFrame,
    /// Spherical joint B_i = P + R b_i (m).
    pub joint: Vector3<f64>,
    /// R b_i: the joint relative to the platform centre (m).
    pub arm: Vector3<f64>,
}

/// The assembled model: free matrices and constraints.
#[derive(Debug, Clone)]
pub struct MachineFe {
    /// Options.
    pub options: MachineFeOptions,
    /// Joints imposed.
    pub joints: Joints,
    /// Actuated coordinates (rad, m).
    pub q_a: [f64; ACTUATED],
    /// Rigid-link pose at q_a.
    pub pose: DependentState,
    /// Chain geometry.
    pub chains: [ChainGeometry; CHAINS],
    /// The element of each link (all elements of a link are equal).
    pub link_elements: [FrameElement; CHAINS],
    /// Free stiffness (no joints).
    pub stiffness: DMatrix<f64>,
    /// Free mass.
    pub mass: DMatrix<f64>,
    /// Joint constraints.
    pub constraints: Constraints,
}

/// The constrained system in reduced coordinates (x = N y).
#[derive(Debug, Clone)]
pub struct Reduced {
    /// Null-space basis N.
    pub basis: DMatrix<f64>,
    /// K_r = Nᵀ K N.
    pub stiffness: DMatrix<f64>,
    /// M_r = Nᵀ M N.
    pub mass: DMatrix<f64>,
}

impl MachineFe {
    /// The model with the joints of `options` at q_a.
    pub fn new(q_a: &[f64; ACTUATED], options: &MachineFeOptions) -> Result<Self> {
        Self::with_joints(q_a, options, options.joints())
    }

    /// The model with an explicit joint set (partial sets test the constraint model).
    pub fn with_joints(
        q_a: &[f64; ACTUATED],
        options: &MachineFeOptions,
        joints: Joints,
    ) -> Result<Self> {
        options.validate()?;
        if let Some((k, v)) = q_a.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(Error::parameter(
                "pose",
                format!("q_a[{k}] = {v}"),
                "must be finite",
            ));
        }
        let g = &options.geometry;
        let pose = Mechanism::rigid(*g).forward_from_guess(q_a)?;
        let section = FrameSection::of_link(&options.link, options.poisson);
        let h = options.link.length / options.elements as f64;
        let chains: [ChainGeometry; CHAINS] = std::array::from_fn(|i| {
            let theta = q_a[theta_index(i)];
            let frame = ChainFrame::new(theta, pose.phi[i]);
            let arm = pose.orientation * g.joint_in_platform(i);
            ChainGeometry {
                theta,
                phi: pose.phi[i],
                base: g.base_radius * frame.er + q_a[d_index(i)] * Vector3::z(),
                frame,
                joint: pose.position + arm,
                arm,
            }
        });
        for (i, c) in chains.iter().enumerate() {
            let gap = (c.base + g.link_length * c.frame.u - c.joint).norm();
            if gap > 1e-9 * g.link_length {
                return Err(Error::Kinematics(format!(
                    "link {} does not reach its spherical joint at the pose (gap {gap:.3e} m)",
                    i + 1
                )));
            }
        }
        let link_elements = chains.map(|c| FrameElement {
            length: h,
            axes: Matrix3::from_rows(&[
                c.frame.u.transpose(),
                c.frame.et.transpose(),
                c.frame.n_in.transpose(),
            ]),
            section,
        });
        let mut model = MachineFe {
            options: *options,
            joints,
            q_a: *q_a,
            pose,
            chains,
            link_elements,
            stiffness: DMatrix::zeros(0, 0),
            mass: DMatrix::zeros(0, 0),
            constraints: Constraints::new(0),
        };
        model.assemble();
        model.constraints = model.build_constraints();
        Ok(model)
    }

    /// Nodes per link.
    pub fn nodes(&self) -> usize {
        self.options.elements + 1
    }

    /// First DOF of node `node` of link `link`.
    pub fn node_dof(&self, link: usize, node: usize) -> usize {
        NODE_DOFS * (link * self.nodes() + node)
    }

    /// First platform DOF (translation x, y, z, then rotation x, y, z).
    pub fn platform_dof(&self) -> usize {
        NODE_DOFS * CHAINS * self.nodes()
    }

    /// DOF of actuated joint j (index into q_a) when the servo is modelled.
    pub fn servo_dof(&self, j: usize) -> Option<usize> {
        match self.joints.base {
            BaseJoint::Servo(_) => Some(self.platform_dof() + 6 + j),
            _ => None,
        }
    }

    /// Number of free DOFs.
    pub fn dofs(&self) -> usize {
        self.platform_dof()
            + 6
            + match self.joints.base {
                BaseJoint::Servo(_) => ACTUATED,
                _ => 0,
            }
    }

    /// The 12 global DOFs of element `e` of link `link`.
    pub fn element_dofs(&self, link: usize, e: usize) -> [usize; 12] {
        let a = self.node_dof(link, e);
        std::array::from_fn(|k| a + k)
    }

    /// The platform's rigid-body mass matrix in {O} (6 × 6, about P).
    pub fn platform_mass_matrix(&self) -> DMatrix<f64> {
        let g = &self.options.geometry;
        let m = self.options.masses.platform;
        let (r, t) = (g.platform_radius, g.platform_thickness);
        let body = Matrix3::from_diagonal(&Vector3::new(
            m * (3.0 * r * r + t * t) / 12.0,
            m * (3.0 * r * r + t * t) / 12.0,
            m * r * r / 2.0,
        ));
        let rot = self.pose.orientation.to_rotation_matrix();
        let inertia = rot.matrix() * body * rot.matrix().transpose();
        let mut out = DMatrix::zeros(6, 6);
        for k in 0..3 {
            out[(k, k)] = m;
        }
        out.view_mut((3, 3), (3, 3)).copy_from(&inertia);
        out
    }

    /// Servo (mass, stiffness) of actuated joint j: θ_i carries carriage, column and
    /// slider at radius R_b; d_i carries the slider.
    pub fn servo_joint(&self, j: usize) -> Option<(f64, f64)> {
        let BaseJoint::Servo(gains) = self.joints.base else {
            return None;
        };
        let ms = &self.options.masses;
        let rb = self.options.geometry.base_radius;
        Some(if j < CHAINS {
            (
                (ms.carriage + ms.column + ms.slider) * rb * rb,
                gains.kp_theta,
            )
        } else {
            (ms.slider, gains.kp_d)
        })
    }

    fn assemble(&mut self) {
        let n = self.dofs();
        let mut k = DMatrix::zeros(n, n);
        let mut m = DMatrix::zeros(n, n);
        for link in 0..CHAINS {
            let el = &self.link_elements[link];
            let (ke, me): (Mat12, Mat12) = (el.global_stiffness(), el.global_mass());
            for e in 0..self.options.elements {
                let d = self.element_dofs(link, e);
                for a in 0..12 {
                    for b in 0..12 {
                        k[(d[a], d[b])] += ke[(a, b)];
                        m[(d[a], d[b])] += me[(a, b)];
                    }
                }
            }
        }
        let p = self.platform_dof();
        m.view_mut((p, p), (6, 6))
            .copy_from(&self.platform_mass_matrix());
        for j in 0..ACTUATED {
            if let (Some(d), Some((mass, spring))) = (self.servo_dof(j), self.servo_joint(j)) {
                m[(d, d)] += mass;
                k[(d, d)] += spring;
            }
        }
        self.stiffness = k;
        self.mass = m;
    }

    fn build_constraints(&self) -> Constraints {
        let mut c = Constraints::new(self.dofs());
        let ez: Vector3<f64> = Vector3::z();
        let rb = self.options.geometry.base_radius;
        let p = self.platform_dof();
        let dot_row = |dof: usize, v: &Vector3<f64>| {
            let v = *v;
            (0..3).map(move |k| (dof + k, v[k]))
        };
        for (i, ch) in self.chains.iter().enumerate() {
            let f = &ch.frame;
            let base = self.node_dof(i, 0);
            // Revolute joint: base translation = slider motion, base rotation − carriage
            // rotation free only about e_t.
            let servo = match self.joints.base {
                BaseJoint::Free => None,
                BaseJoint::Locked => Some(None),
                BaseJoint::Servo(_) => Some(Some((
                    self.servo_dof(theta_index(i)).expect("servo dof"),
                    self.servo_dof(d_index(i)).expect("servo dof"),
                ))),
            };
            if let Some(servo) = servo {
                for k in 0..3 {
                    let mut terms = vec![(base + k, 1.0)];
                    if let Some((dt, dd)) = servo {
                        terms.push((dt, -rb * f.et[k]));
                        terms.push((dd, -ez[k]));
                    }
                    c.push(Row::new(terms));
                }
                for axis in [f.u, f.n_in] {
                    let mut terms: Vec<(usize, f64)> = dot_row(base + 3, &axis).collect();
                    if let Some((dt, _)) = servo {
                        terms.push((dt, -axis.dot(&ez)));
                    }
                    c.push(Row::new(terms));
                }
            }
            let tip = self.node_dof(i, self.options.elements);
            if self.joints.spherical {
                // x_tip − t − δθ × (R b_i) = 0; the δθ coefficients of row k are e_k × R b_i.
                for k in 0..3 {
                    let ek = Vector3::ith(k, 1.0);
                    let w = ek.cross(&ch.arm);
                    let mut terms = vec![(tip + k, 1.0), (p + k, -1.0)];
                    terms.extend(dot_row(p + 3, &w));
                    c.push(Row::new(terms));
                }
            }
            if self.joints.axially_rigid {
                for node in 1..self.nodes() {
                    let d = self.node_dof(i, node);
                    let terms = dot_row(d, &f.u).chain(dot_row(base, &(-f.u)));
                    c.push(Row::new(terms));
                }
            }
        }
        c
    }

    /// The constrained system in reduced coordinates.
    pub fn reduce(&self) -> Result<Reduced> {
        let basis = self.constraints.null_space()?;
        let kn = &self.stiffness * &basis;
        let mn = &self.mass * &basis;
        let bt = basis.transpose();
        let sym = |a: DMatrix<f64>| (&a + a.transpose()) * 0.5;
        Ok(Reduced {
            stiffness: sym(&bt * kn),
            mass: sym(&bt * mn),
            basis,
        })
    }

    /// Natural frequencies and classified mode shapes, ascending.
    pub fn solve(&self) -> Result<FeModes> {
        let red = self.reduce()?;
        let eig = generalized_symmetric(&red.stiffness, &red.mass)?;
        let shapes = &red.basis * &eig.vectors;
        let two_pi = 2.0 * std::f64::consts::PI;
        let modes = eig
            .values
            .iter()
            .enumerate()
            .map(|(k, &lambda)| {
                let mut x = shapes.column(k).clone_owned();
                // Sign rule: the largest entry is positive.
                let imax = x.iamax();
                if x[imax] < 0.0 {
                    x.neg_mut();
                }
                Mode {
                    index: k + 1,
                    frequency_hz: lambda.max(0.0).sqrt() / two_pi,
                    eigenvalue: lambda,
                    class: classify(self, &x),
                    shape: x,
                }
            })
            .collect();
        let g = &self.options;
        Ok(FeModes {
            q_a: self.q_a,
            phi: self.pose.phi,
            platform_position: self.pose.position.into(),
            platform_angles: cardan_angles(&self.pose.orientation),
            elements: g.elements,
            axially_rigid: self.joints.axially_rigid,
            servo: matches!(self.joints.base, BaseJoint::Servo(_)),
            youngs_modulus: g.link.youngs_modulus,
            platform_mass: g.masses.platform,
            mass_ratio: g.mass_ratio(),
            reduced_dofs: red.basis.ncols(),
            modes,
        })
    }

    /// The motion of link `link` in a mode: per node, the displacement along u
    /// (axial), e_t (out-of-plane), n_in (in-plane), and the rotation about u (twist).
    pub fn link_deflection(&self, x: &DVector<f64>, link: usize) -> LinkDeflection {
        let f = &self.chains[link].frame;
        let h = self.options.link.length / self.options.elements as f64;
        let mut out = LinkDeflection::default();
        for node in 0..self.nodes() {
            let d = self.node_dof(link, node);
            let t = Vector3::new(x[d], x[d + 1], x[d + 2]);
            let r = Vector3::new(x[d + 3], x[d + 4], x[d + 5]);
            out.x.push(node as f64 * h);
            out.axial.push(t.dot(&f.u));
            out.out_of_plane.push(t.dot(&f.et));
            out.in_plane.push(t.dot(&f.n_in));
            out.twist.push(r.dot(&f.u));
        }
        out
    }

    /// The platform's motion in a mode: (translation of P, rotation vector).
    pub fn platform_motion(&self, x: &DVector<f64>) -> [f64; 6] {
        let p = self.platform_dof();
        std::array::from_fn(|k| x[p + k])
    }

    /// Element DOF vector of element `e` of link `link` from a full DOF vector.
    pub fn element_vector(&self, x: &DVector<f64>, link: usize, e: usize) -> Vec12 {
        let d = self.element_dofs(link, e);
        Vec12::from_fn(|k, _| x[d[k]])
    }
}

/// One link's motion in a mode, sampled at the nodes.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LinkDeflection {
    /// Arc length of each node from the revolute joint (m).
    pub x: Vec<f64>,
    /// Displacement along u.
    pub axial: Vec<f64>,
    /// Displacement along e_t (out-of-plane).
    pub out_of_plane: Vec<f64>,
    /// Displacement along n_in (in-plane).
    pub in_plane: Vec<f64>,
    /// Rotation about u.
    pub twist: Vec<f64>,
}

/// One mode of the machine.
#[derive(Debug, Clone, Serialize)]
pub struct Mode {
    /// 1-based index in ascending frequency.
    pub index: usize,
    /// Natural frequency (Hz).
    pub frequency_hz: f64,
    /// ω² (rad²/s²), the eigenvalue.
    pub eigenvalue: f64,
    /// Energy classification.
    pub class: ModeClass,
    /// Mass-normalised shape over the free DOFs of [`MachineFe`] (xᵀ M x = 1).
    #[serde(skip)]
    pub shape: DVector<f64>,
}

/// The modes of the machine at a pose.
#[derive(Debug, Clone, Serialize)]
pub struct FeModes {
    /// Actuated coordinates (rad, m).
    pub q_a: [f64; ACTUATED],
    /// Passive angles (rad).
    pub phi: [f64; 3],
    /// Platform centre P (m).
    pub platform_position: [f64; 3],
    /// Platform Cardan angles (rad).
    pub platform_angles: [f64; 3],
    /// Elements per link.
    pub elements: usize,
    /// Axially rigid links.
    pub axially_rigid: bool,
    /// Servo springs instead of locked actuators.
    pub servo: bool,
    /// E (Pa).
    #[serde(rename = "E")]
    pub youngs_modulus: f64,
    /// Platform + spindle mass (kg).
    pub platform_mass: f64,
    /// r = (m_pf/3)/m.
    pub mass_ratio: f64,
    /// Number of reduced (independent) DOFs.
    pub reduced_dofs: usize,
    /// Modes, ascending.
    pub modes: Vec<Mode>,
}

impl FeModes {
    /// Frequencies (Hz), ascending.
    pub fn frequencies_hz(&self) -> Vec<f64> {
        self.modes.iter().map(|m| m.frequency_hz).collect()
    }
}

/// The cross-check entry point: FE frequencies and classified modes of the whole
/// machine at the actuated coordinates `q_a` (rad, m), for the link `link`, the body
/// masses `masses` (Table 1 with the platform mass set, e.g.
/// `Masses::TABLE1.with_platform(m)`), `elements` frame elements per link, axially
/// rigid links or not, and the FMU's default servo springs instead of locked actuators
/// or not. Geometry Table 1, ν = 0.3.
pub fn whole_machine_modes(
    q_a: &[f64; ACTUATED],
    link: &LinkProperties,
    masses: &Masses,
    elements: usize,
    axially_rigid: bool,
    servo: bool,
) -> Result<FeModes> {
    let options = MachineFeOptions {
        link: *link,
        masses: *masses,
        elements,
        axially_rigid,
        servo: servo.then_some(ServoGains::FMU_DEFAULT),
        ..MachineFeOptions::default()
    };
    MachineFe::new(q_a, &options)?.solve()
}

/// Mesh-converged frequencies (Hz) of the first `count` modes: Richardson
/// extrapolation f = f_2n − (f_n − f_2n)/15 of the meshes n = `elements` and 2n, for the
/// h⁴ convergence of the Hermite bending elements (linear axial elements converge as
/// h², so use this with `axially_rigid` or for bending-dominated modes).
pub fn extrapolated_frequencies_hz(
    q_a: &[f64; ACTUATED],
    options: &MachineFeOptions,
    count: usize,
) -> Result<Vec<f64>> {
    let coarse = MachineFe::new(q_a, options)?.solve()?;
    let fine_opts = MachineFeOptions {
        elements: 2 * options.elements,
        ..*options
    };
    let fine = MachineFe::new(q_a, &fine_opts)?.solve()?;
    Ok(coarse
        .modes
        .iter()
        .zip(&fine.modes)
        .take(count)
        .map(|(c, f)| f.frequency_hz - (c.frequency_hz - f.frequency_hz) / 15.0)
        .collect())
}

/// q_a as text: "(θ1°, θ2°, θ3°, d1 m, d2 m, d3 m)".
pub fn pose_text(q: &[f64; ACTUATED]) -> String {
    format!(
        "({:.2}°, {:.2}°, {:.2}°, {:.4} m, {:.4} m, {:.4} m)",
        q[0].to_degrees(),
        q[1].to_degrees(),
        q[2].to_degrees(),
        q[3],
        q[4],
        q[5]
    )
}

/// The paper's initial configuration q_a0 (`mechanism::Q_A0`).
pub fn paper_pose() -> [f64; ACTUATED] {
    Q_A0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::machine_fe::classify::ModeKind;
    use nalgebra::{Matrix6, SMatrix};
    use pkm_core::mechanism::rotation::skew;

    const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

    fn options(elements: usize) -> MachineFeOptions {
        MachineFeOptions {
            elements,
            ..MachineFeOptions::default()
        }
    }

    /// The modes of the machine at the paper's pose.
    fn paper_modes(o: &MachineFeOptions) -> FeModes {
        MachineFe::new(&paper_pose(), o).unwrap().solve().unwrap()
    }

    fn model(o: &MachineFeOptions, joints: Joints) -> MachineFe {
        MachineFe::with_joints(&paper_pose(), o, joints).unwrap()
    }

    /// Frequencies (Hz) of the reduced problem.
    fn frequencies(m: &MachineFe) -> Vec<f64> {
        let red = m.reduce().unwrap();
        let eig = generalized_symmetric(&red.stiffness, &red.mass).unwrap();
        eig.values
            .iter()
            .map(|v| v.max(0.0).sqrt() / TWO_PI)
            .collect()
    }

    /// Number of modes below 1 Hz (round-off puts zero modes at ~0.01 Hz); the first
    /// elastic mode must be clearly above.
    fn zero_modes(m: &MachineFe) -> usize {
        let f = frequencies(m);
        let z = f.iter().filter(|v| **v < 1.0).count();
        assert!(
            f[z] > 10.0,
            "no clear gap after {z} zero modes: {:?}",
            &f[..z + 2]
        );
        z
    }

    #[test]
    fn constrained_matrices_are_symmetric_k_psd_m_pd() {
        let variants = [
            options(6),
            MachineFeOptions {
                axially_rigid: true,
                ..options(6)
            },
            MachineFeOptions {
                servo: Some(ServoGains::FMU_DEFAULT),
                ..options(6)
            },
        ];
        for o in variants {
            let m = MachineFe::new(&paper_pose(), &o).unwrap();
            for a in [&m.stiffness, &m.mass] {
                assert!(
                    (a - a.transpose()).amax() <= 1e-14 * a.amax(),
                    "free matrices"
                );
            }
            let red = m.reduce().unwrap();
            let c = m.constraints.matrix();
            assert!((&c * &red.basis).amax() < 1e-13, "C N = 0");
            // Nᵀ K N before symmetrisation is symmetric to round-off.
            let kr = red.basis.transpose() * &m.stiffness * &red.basis;
            assert!((&kr - kr.transpose()).amax() <= 1e-12 * kr.amax());
            let ev = red.stiffness.clone().symmetric_eigenvalues();
            assert!(ev.min() > -1e-12 * ev.amax(), "K_r PSD: {}", ev.min());
            let mv = red.mass.clone().symmetric_eigenvalues();
            assert!(mv.min() > 0.0, "M_r PD: {}", mv.min());
            assert!(red.mass.clone().cholesky().is_some());
            // Locked or servo-held, the machine is a structure: no zero modes.
            assert_eq!(zero_modes(&m), 0);
        }
    }

    #[test]
    fn joints_leave_the_expected_rigid_body_modes() {
        let o = options(4);
        let gains0 = ServoGains {
            kp_theta: 0.0,
            kp_d: 0.0,
        };
        let cases = [
            // Links and platform all free: 3 × 6 + 6.
            (BaseJoint::Free, false, false, 24),
            // Floating assembly: 6 rigid-body + each link swinging about its spherical joint.
            (BaseJoint::Free, true, false, 15),
            // Links on their revolute joints (one pin rotation each), platform free.
            (BaseJoint::Locked, false, false, 3 + 6),
            (BaseJoint::Locked, true, false, 0),
            (BaseJoint::Locked, true, true, 0),
            // Unsprung actuated joints: the mechanism's six degrees of freedom.
            (BaseJoint::Servo(gains0), true, false, 6),
            (BaseJoint::Servo(gains0), true, true, 6),
            (BaseJoint::Servo(ServoGains::FMU_DEFAULT), true, false, 0),
        ];
        for (base, spherical, axially_rigid, expected) in cases {
            let joints = Joints {
                base,
                spherical,
                axially_rigid,
            };
            let m = model(&o, joints);
            assert_eq!(zero_modes(&m), expected, "{joints:?}");
        }
    }

    #[test]
    fn a_free_rigid_platform_has_six_zero_modes() {
        let m = model(
            &options(2),
            Joints {
                base: BaseJoint::Free,
                spherical: false,
                axially_rigid: false,
            },
        );
        let p = m.platform_dof();
        let k = m.stiffness.view((p, p), (6, 6)).clone_owned();
        let mp = m.mass.view((p, p), (6, 6)).clone_owned();
        assert_eq!(k.amax(), 0.0);
        let eig = generalized_symmetric(&k, &mp).unwrap();
        assert!(eig.values.iter().all(|v| v.abs() < 1e-12), "{}", eig.values);
        // The platform's mass matrix: m on translations, the cylinder's inertia.
        let ms = Masses::TABLE1.platform;
        let g = Geometry::TABLE1;
        let (r, t) = (g.platform_radius, g.platform_thickness);
        let trace = mp[(3, 3)] + mp[(4, 4)] + mp[(5, 5)];
        let exact = ms * (3.0 * r * r + t * t) / 6.0 + ms * r * r / 2.0;
        assert!((mp[(0, 0)] - ms).abs() < 1e-15 && (trace - exact).abs() < 1e-15 * exact);
    }

    #[test]
    fn rigid_motions_of_the_floating_assembly_satisfy_the_joints_without_strain() {
        let m = model(
            &options(4),
            Joints {
                base: BaseJoint::Free,
                spherical: true,
                axially_rigid: false,
            },
        );
        let t = Vector3::new(1e-3, -2e-3, 0.5e-3);
        let w = Vector3::new(0.01, 0.02, -0.015);
        let mut x = DVector::zeros(m.dofs());
        let mut put = |d: usize, p: Vector3<f64>| {
            let u = t + w.cross(&p);
            for k in 0..3 {
                x[d + k] = u[k];
                x[d + 3 + k] = w[k];
            }
        };
        for (i, ch) in m.chains.iter().enumerate() {
            for node in 0..m.nodes() {
                let s = node as f64 * m.options.link.length / m.options.elements as f64;
                put(m.node_dof(i, node), ch.base + s * ch.frame.u);
            }
        }
        put(m.platform_dof(), m.pose.position);
        assert!((m.constraints.matrix() * &x).amax() < 1e-15);
        assert!((&m.stiffness * &x).amax() < 1e-12 * m.stiffness.amax() * x.amax());
    }

    #[test]
    fn unsprung_servo_modes_are_the_rigid_mechanism_motions() {
        // With zero servo gains the six zero modes are the mechanism's motions: their
        // platform motion and passive angles follow the rigid-link velocity map
        // G = −H_dep⁻¹ H_ind of `mechanism` for the joint motion δq_a of the mode.
        let o = MachineFeOptions {
            servo: Some(ServoGains {
                kp_theta: 0.0,
                kp_d: 0.0,
            }),
            ..options(4)
        };
        let m = MachineFe::new(&paper_pose(), &o).unwrap();
        let fe = m.solve().unwrap();
        let mech = Mechanism::rigid(Geometry::TABLE1);
        let mut g = pkm_core::mechanism::kinematics::Mat9xN::zeros(ACTUATED);
        mech.velocity_map(&paper_pose(), &m.pose, &mut g).unwrap();
        for md in &fe.modes[..6] {
            assert!(md.frequency_hz < 1.0, "{}", md.frequency_hz);
            let x = &md.shape;
            let dq = DVector::from_fn(ACTUATED, |j, _| x[m.servo_dof(j).unwrap()]);
            let dep = &g * &dq;
            let pm = m.platform_motion(x);
            let scale = dq.amax();
            for k in 0..6 {
                assert!((pm[k] - dep[3 + k]).abs() < 1e-9 * scale, "platform {k}");
            }
            for i in 0..CHAINS {
                // Rotation α about e_t turns u by −α n_in: δφ = −α.
                let d = m.node_dof(i, 0) + 3;
                let rot = Vector3::new(x[d], x[d + 1], x[d + 2]);
                let alpha = rot.dot(&m.chains[i].frame.et);
                assert!((dep[i] + alpha).abs() < 1e-9 * scale, "phi {i}");
            }
        }
    }

    #[test]
    fn heavy_platform_matches_the_rigid_platform_on_link_springs() {
        // r = 1000: the links' inertia is negligible; each link is a spring on its joint:
        // EA/L along u, 3EI/L³ along e_t (clamped out of plane, free tip rotation), none
        // along n_in (the pin). K_p = Σ J_iᵀ k_i J_i with J_i = [I, −[R b_i]×].
        let link = LinkProperties::TABLE1;
        let o = MachineFeOptions {
            masses: Masses::TABLE1.with_mass_ratio(&link, 1000.0),
            ..options(8)
        };
        let m = MachineFe::new(&paper_pose(), &o).unwrap();
        let fe = m.solve().unwrap();
        let (ka, kt) = (
            link.youngs_modulus * link.area() / link.length,
            3.0 * link.bending_stiffness() / link.length.powi(3),
        );
        let mut kp = Matrix6::zeros();
        for ch in &m.chains {
            let mut j = SMatrix::<f64, 3, 6>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&Matrix3::identity());
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&ch.arm)));
            let f = &ch.frame;
            let kl = ka * f.u * f.u.transpose() + kt * f.et * f.et.transpose();
            kp += j.transpose() * kl * j;
        }
        let mp = m.platform_mass_matrix();
        let eig =
            generalized_symmetric(&DMatrix::from_iterator(6, 6, kp.iter().copied()), &mp).unwrap();
        for k in 0..6 {
            let exact = eig.values[k].sqrt() / TWO_PI;
            let rel = (fe.modes[k].frequency_hz - exact) / exact;
            println!(
                "heavy platform mode {}: FE {:.6} Hz, spring model {exact:.6} Hz, rel {rel:.2e}",
                k + 1,
                fe.modes[k].frequency_hz
            );
            assert!(
                rel.abs() < 5e-4,
                "mode {}: {} vs {exact} ({rel:.2e})",
                k + 1,
                fe.modes[k].frequency_hz
            );
        }
        // Three soft modes (out-of-plane bending) below three axial ones.
        assert!(
            fe.modes[..3]
                .iter()
                .all(|md| md.class.kind == ModeKind::OutOfPlane)
        );
        assert!(
            fe.modes[3..6]
                .iter()
                .all(|md| md.class.kind == ModeKind::Axial)
        );
    }

    #[test]
    fn axially_rigid_machine_has_pinned_pinned_modes_with_the_platform_at_rest() {
        // The links can bend in plane as pinned–pinned beams while the platform stays at
        // rest: a whole-machine mode with the closed-form frequency λ = π.
        let o = MachineFeOptions {
            axially_rigid: true,
            ..options(24)
        };
        let fe = paper_modes(&o);
        let exact = o.link.hz_from_lambda(std::f64::consts::PI);
        let md = fe
            .modes
            .iter()
            .min_by(|a, b| {
                (a.frequency_hz - exact)
                    .abs()
                    .total_cmp(&(b.frequency_hz - exact).abs())
            })
            .unwrap();
        let rel = (md.frequency_hz - exact) / exact;
        println!(
            "machine mode {}: {:.6} Hz, pinned-pinned {exact:.6} Hz, rel {rel:.2e}, platform KE {:.1e}",
            md.index, md.frequency_hz, md.class.platform_kinetic
        );
        assert!(
            rel.abs() < 1e-6 && rel > -1e-9,
            "{} vs {exact}: {rel:.2e}",
            md.frequency_hz
        );
        assert!(
            md.class.platform_kinetic < 1e-12,
            "{}",
            md.class.platform_kinetic
        );
        assert_eq!(md.class.kind, ModeKind::InPlane);
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn nested_meshes_lower_every_frequency_at_the_expected_rate() {
        // Nested conforming meshes: every frequency falls monotonically. Hermite bending
        // elements: error ∝ h⁴ (ratio 16 per halving). The linear axial elements (h²)
        // carry too little of the energy of these modes to show (measured 14.8–15.8
        // both with and without axial rigidity).
        for (axially_rigid, min_ratio) in [(true, 12.0), (false, 12.0)] {
            let f: Vec<Vec<f64>> = [2, 4, 8, 16]
                .iter()
                .map(|&n| {
                    let o = MachineFeOptions {
                        axially_rigid,
                        ..options(n)
                    };
                    paper_modes(&o).frequencies_hz()
                })
                .collect();
            for k in 0..12 {
                for m in 0..3 {
                    assert!(
                        f[m + 1][k] <= f[m][k] * (1.0 + 1e-10),
                        "mode {}: n = {} gives {} > {}",
                        k + 1,
                        2 << m,
                        f[m + 1][k],
                        f[m][k]
                    );
                }
                let (d1, d2) = (f[1][k] - f[2][k], f[2][k] - f[3][k]);
                println!(
                    "axially rigid {axially_rigid}, mode {}: f = {:.4?} Hz, (f4 - f8)/(f8 - f16) = {:.2}",
                    k + 1,
                    [f[0][k], f[1][k], f[2][k], f[3][k]],
                    d1 / d2
                );
                if d2 > 1e-8 * f[3][k] {
                    assert!(
                        d1 / d2 > min_ratio,
                        "axially rigid {axially_rigid}, mode {}: ratio {}",
                        k + 1,
                        d1 / d2
                    );
                }
            }
        }
    }

    #[test]
    fn axial_rigidity_raises_or_keeps_every_frequency() {
        // A constraint restricts the admissible space: by the min–max principle the k-th
        // frequency can only rise (interlacing), never fall.
        let flexible = paper_modes(&options(8));
        let o = MachineFeOptions {
            axially_rigid: true,
            ..options(8)
        };
        let rigid = paper_modes(&o);
        assert_eq!(flexible.reduced_dofs - rigid.reduced_dofs, 3 * 8);
        for (a, b) in rigid.modes.iter().zip(&flexible.modes) {
            assert!(
                a.frequency_hz >= b.frequency_hz * (1.0 - 1e-10),
                "mode {}: rigid {} < flexible {}",
                a.index,
                a.frequency_hz,
                b.frequency_hz
            );
        }
        // The bending modes barely change; the axial ones disappear.
        let rel = (rigid.modes[0].frequency_hz - flexible.modes[0].frequency_hz)
            / flexible.modes[0].frequency_hz;
        assert!(rel < 1e-3, "{rel}");
        assert!(rigid.modes.iter().all(|m| m.class.kind != ModeKind::Axial));
    }

    #[test]
    fn servo_adds_six_rigid_body_modes_near_34_to_40_hz() {
        let locked = paper_modes(&options(8));
        let o = MachineFeOptions {
            servo: Some(ServoGains::FMU_DEFAULT),
            ..options(8)
        };
        let servo = paper_modes(&o);
        for m in &servo.modes[..6] {
            println!("servo mode {}: {:.3} Hz", m.index, m.frequency_hz);
            assert_eq!(m.class.kind, ModeKind::Servo);
            assert!(m.class.servo > 0.99, "{}", m.class.servo);
            assert!((33.0..40.0).contains(&m.frequency_hz), "{}", m.frequency_hz);
        }
        assert!(servo.modes[6].frequency_hz > 90.0);
        let (fs, fl) = (servo.frequencies_hz(), locked.frequencies_hz());
        // Locking the six joints is six constraints: λ_k(servo) ≤ λ_k(locked) ≤ λ_{k+6}(servo).
        for k in 0..fl.len().min(fs.len() - 6) {
            assert!(fs[k] <= fl[k] * (1.0 + 1e-10) && fl[k] <= fs[k + 6] * (1.0 + 1e-10));
        }
        // The link modes stay near the locked ones.
        for k in 0..12 {
            let rel = (fs[k + 6] - fl[k]) / fl[k];
            println!(
                "servo mode {}: {:.3} Hz, locked mode {}: {:.3} Hz ({rel:+.4})",
                k + 7,
                fs[k + 6],
                k + 1,
                fl[k]
            );
            assert!(
                rel.abs() < 0.05,
                "mode {}: {} vs {} ({rel:.3})",
                k + 1,
                fs[k + 6],
                fl[k]
            );
        }
    }

    #[test]
    fn modes_are_mass_normalised_and_come_in_groups_of_three() {
        let m = MachineFe::new(&paper_pose(), &options(8)).unwrap();
        let fe = m.solve().unwrap();
        use ModeKind::{InPlane as I, OutOfPlane as O};
        let expected = [O, O, O, I, I, I, O, O, O, I, I, I];
        for (md, kind) in fe.modes.iter().zip(expected) {
            assert_eq!(md.class.kind, kind, "mode {}", md.index);
            let x = &md.shape;
            assert!((x.dot(&(&m.mass * x)) - 1.0).abs() < 1e-9);
            // Strain energy ½ xᵀ K x = ½ ω² for a mass-normalised mode.
            let strain = 0.5 * x.dot(&(&m.stiffness * x));
            assert!((2.0 * strain - md.eigenvalue).abs() < 1e-8 * md.eigenvalue);
            let shares: f64 = md.class.kind_shares().iter().sum();
            let kinetic = md.class.link_kinetic.iter().sum::<f64>()
                + md.class.platform_kinetic
                + md.class.joint_kinetic;
            assert!((shares - 1.0).abs() < 1e-12 && (kinetic - 1.0).abs() < 1e-12);
        }
        // Chains 2 and 3 are mirror images at q_a0 (β and θ symmetric about 30°, d_2 = d_3).
        for md in &fe.modes[..12] {
            let l = &md.class.links;
            assert!((l[1].of(md.class.kind) - l[2].of(md.class.kind)).abs() < 1e-6);
        }
        // The link deflection at the tip follows the platform (spherical joint).
        let md = &fe.modes[0];
        let d = m.link_deflection(&md.shape, 0);
        let pm = m.platform_motion(&md.shape);
        let tip = Vector3::new(pm[0], pm[1], pm[2])
            + Vector3::new(pm[3], pm[4], pm[5]).cross(&m.chains[0].arm);
        let f = &m.chains[0].frame;
        let n = d.x.len() - 1;
        assert!((d.out_of_plane[n] - tip.dot(&f.et)).abs() < 1e-12);
        assert!((d.in_plane[n] - tip.dot(&f.n_in)).abs() < 1e-12);
        assert!(d.out_of_plane[0].abs() < 1e-15 && (d.x[n] - 0.23).abs() < 1e-15);
    }

    #[test]
    fn the_entry_point_and_the_extrapolation_agree_with_the_model() {
        let link = LinkProperties::TABLE1;
        let masses = Masses::TABLE1.with_mass_ratio(&link, 2.0 / 3.0);
        assert!((masses.platform - 2.0 * link.mass()).abs() < 1e-15);
        let a = whole_machine_modes(&paper_pose(), &link, &masses, 8, true, false).unwrap();
        assert!((a.mass_ratio - 2.0 / 3.0).abs() < 1e-12 && a.axially_rigid && !a.servo);
        let o = MachineFeOptions {
            masses,
            axially_rigid: true,
            ..options(8)
        };
        let ext = extrapolated_frequencies_hz(&paper_pose(), &o, 12).unwrap();
        let fine = paper_modes(&MachineFeOptions { elements: 32, ..o });
        for ((e, f), coarse) in ext.iter().zip(&fine.modes).zip(&a.modes) {
            assert!(*e <= coarse.frequency_hz);
            // Richardson from 8/16 elements is as good as 32 elements.
            let rel = (e - f.frequency_hz) / f.frequency_hz;
            println!(
                "extrapolated mode {}: {e:.6} Hz vs 32 elements {:.6} Hz ({rel:.1e})",
                f.index, f.frequency_hz
            );
            assert!(
                rel.abs() < 2e-6,
                "mode {}: {e} vs {}",
                f.index,
                f.frequency_hz
            );
        }
    }

    #[test]
    fn bad_options_are_refused_with_their_name() {
        let q = paper_pose();
        let check = |o: MachineFeOptions, name: &str| {
            let e = MachineFe::new(&q, &o).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        };
        check(options(0), "elements");
        check(options(MAX_ELEMENTS + 1), "elements");
        check(
            MachineFeOptions {
                poisson: 0.5,
                ..options(4)
            },
            "poisson",
        );
        check(
            MachineFeOptions {
                masses: Masses::TABLE1.with_platform(0.0),
                ..options(4)
            },
            "mass.platform",
        );
        let mut o = options(4);
        o.link.length = 0.3;
        check(o, "link.L");
        let mut bad = q;
        bad[2] = f64::NAN;
        assert!(MachineFe::new(&bad, &options(4)).is_err());
        bad = q;
        bad[5] = 0.9;
        let e = MachineFe::new(&bad, &options(4)).unwrap_err();
        assert!(matches!(e, Error::Kinematics(_)), "{e}");
    }
}
