//! Classification of the machine's modes by energy: the fractions of modal strain
//! energy per link in in-plane bending (deflection along n_in), out-of-plane bending
//! (along e_t), axial stretch and torsion, the servo springs' share, and the kinetic
//! energy shares of the links, the platform and the actuated joints. The mode's kind
//! is the largest strain-energy share summed over the links; its link is the link
//! holding most of that kind's energy.

use super::frame::Part;
use super::model::MachineFe;
use nalgebra::DVector;
use pkm_core::mechanism::{ACTUATED, CHAINS};
use serde::Serialize;
use std::fmt;

/// What deforms in a mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModeKind {
    /// Link bending in the plane of link and column (deflection along n_in).
    InPlane,
    /// Link bending normal to that plane (deflection along e_t).
    OutOfPlane,
    /// Link stretch.
    Axial,
    /// Link twist.
    Torsion,
    /// Servo springs of the actuated joints (rigid-body motion of the mechanism).
    Servo,
}

impl ModeKind {
    /// All kinds, in the order of [`ModeClass::kind_shares`].
    pub const ALL: [ModeKind; 5] = [
        ModeKind::InPlane,
        ModeKind::OutOfPlane,
        ModeKind::Axial,
        ModeKind::Torsion,
        ModeKind::Servo,
    ];

    /// "in-plane", "out-of-plane", ...
    pub fn name(self) -> &'static str {
        match self {
            ModeKind::InPlane => "in-plane",
            ModeKind::OutOfPlane => "out-of-plane",
            ModeKind::Axial => "axial",
            ModeKind::Torsion => "torsion",
            ModeKind::Servo => "servo",
        }
    }
}

impl fmt::Display for ModeKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Strain-energy fractions of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LinkShare {
    /// In-plane bending.
    pub in_plane: f64,
    /// Out-of-plane bending.
    pub out_of_plane: f64,
    /// Axial.
    pub axial: f64,
    /// Torsion.
    pub torsion: f64,
}

impl LinkShare {
    /// The fraction of one kind (0 for the servo).
    pub fn of(&self, kind: ModeKind) -> f64 {
        match kind {
            ModeKind::InPlane => self.in_plane,
            ModeKind::OutOfPlane => self.out_of_plane,
            ModeKind::Axial => self.axial,
            ModeKind::Torsion => self.torsion,
            ModeKind::Servo => 0.0,
        }
    }
}

/// The energy classification of one mode (all entries are fractions of the mode's
/// total strain or kinetic energy).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeClass {
    /// Dominant kind.
    pub kind: ModeKind,
    /// Link (1-based) holding most of the dominant kind's strain energy; 0 for servo.
    pub link: usize,
    /// Strain-energy fractions per link.
    pub links: [LinkShare; CHAINS],
    /// Strain-energy fraction of the servo springs.
    pub servo: f64,
    /// Kinetic-energy fraction of each link.
    pub link_kinetic: [f64; CHAINS],
    /// Kinetic-energy fraction of the platform.
    pub platform_kinetic: f64,
    /// Kinetic-energy fraction of carriages, columns and sliders.
    pub joint_kinetic: f64,
}

impl ModeClass {
    /// Strain-energy fractions per kind, summed over the links (order of
    /// [`ModeKind::ALL`]).
    pub fn kind_shares(&self) -> [f64; 5] {
        ModeKind::ALL.map(|k| match k {
            ModeKind::Servo => self.servo,
            _ => self.links.iter().map(|l| l.of(k)).sum(),
        })
    }

    /// Strain-energy fraction of one kind.
    pub fn share(&self, kind: ModeKind) -> f64 {
        let i = ModeKind::ALL.iter().position(|k| *k == kind).expect("kind");
        self.kind_shares()[i]
    }
}

/// Classifies the mode with full DOF vector `x` of `model`.
pub fn classify(model: &MachineFe, x: &DVector<f64>) -> ModeClass {
    let mut links = [LinkShare::default(); CHAINS];
    let mut link_kinetic = [0.0; CHAINS];
    for (i, share) in links.iter_mut().enumerate() {
        let el = &model.link_elements[i];
        let me = el.global_mass();
        for e in 0..model.options.elements {
            let xe = model.element_vector(x, i, e);
            let parts = el.strain_energy_parts(&xe);
            for (p, v) in Part::ALL.iter().zip(parts) {
                match p {
                    Part::Axial => share.axial += v,
                    Part::Torsion => share.torsion += v,
                    // Element y = e_t (out-of-plane), z = n_in (in-plane).
                    Part::BendingY => share.out_of_plane += v,
                    Part::BendingZ => share.in_plane += v,
                }
            }
            link_kinetic[i] += 0.5 * xe.dot(&(me * xe));
        }
    }
    let mut servo = 0.0;
    let mut joint_kinetic = 0.0;
    for j in 0..ACTUATED {
        if let (Some(d), Some((m, k))) = (model.servo_dof(j), model.servo_joint(j)) {
            servo += 0.5 * k * x[d] * x[d];
            joint_kinetic += 0.5 * m * x[d] * x[d];
        }
    }
    let p = model.platform_dof();
    let xp = x.rows(p, 6).clone_owned();
    let platform_kinetic = 0.5 * xp.dot(&(model.platform_mass_matrix() * &xp));
    let strain: f64 = links
        .iter()
        .map(|l| l.in_plane + l.out_of_plane + l.axial + l.torsion)
        .sum::<f64>()
        + servo;
    let kinetic = link_kinetic.iter().sum::<f64>() + platform_kinetic + joint_kinetic;
    let s = if strain > 0.0 { 1.0 / strain } else { 0.0 };
    for l in &mut links {
        l.in_plane *= s;
        l.out_of_plane *= s;
        l.axial *= s;
        l.torsion *= s;
    }
    let kfac = if kinetic > 0.0 { 1.0 / kinetic } else { 0.0 };
    let mut class = ModeClass {
        kind: ModeKind::InPlane,
        link: 0,
        links,
        servo: servo * s,
        link_kinetic: link_kinetic.map(|v| v * kfac),
        platform_kinetic: platform_kinetic * kfac,
        joint_kinetic: joint_kinetic * kfac,
    };
    let shares = class.kind_shares();
    let best = (0..shares.len())
        .max_by(|&a, &b| shares[a].total_cmp(&shares[b]))
        .expect("kinds");
    class.kind = ModeKind::ALL[best];
    class.link = if class.kind == ModeKind::Servo {
        0
    } else {
        // The lowest-numbered link within 1e-6 of the largest share: mirror-image links
        // (2 and 3 at q_a0) tie, and round-off must not pick between them.
        let best = (0..CHAINS)
            .map(|a| class.links[a].of(class.kind))
            .fold(f64::NEG_INFINITY, f64::max);
        1 + (0..CHAINS)
            .find(|&a| class.links[a].of(class.kind) >= best - 1e-6)
            .expect("links")
    };
    class
}
