//! Parameters of the whole machine (MODEL.md Secs. 1, 5; FMU.md parameter table), with
//! defaults from Table 1 and Sec. 4.3 and validation whose messages name the FMU
//! variable and its value.

use crate::error::{Error, Result, require_at_most, require_finite, require_non_negative, short};
use crate::link::section::{MACHINE_SIZE, MAX_LENGTH};
use crate::mechanism::geometry::MAX_ANGLE;

/// Largest servo gain (N/m, N·m/rad, N·s/m, N·m·s/rad): a closed-loop frequency of
/// 10⁶ rad/s on a 1 kg body, far above the link modes.
pub const MAX_GAIN: f64 = 1e12;
/// Largest gravity (m/s²).
pub const MAX_GRAVITY: f64 = 1e3;
/// Largest explicit tip inertia (kg·m²).
pub const MAX_TIP_INERTIA: f64 = 1e3;
/// Smallest angular distance of two carriages on the base circle (rad).
pub const MIN_CARRIAGE_GAP: f64 = 1e-6;
use crate::link::LinkProperties;
use crate::link::shape::{Direction, Family};
use crate::link::shape_set::{ShapeSet, validate_modes};
pub use crate::mechanism::Masses;
use crate::mechanism::{ACTUATED, CHAINS, Geometry, Q_A0};

/// Which admissible functions a direction uses (`shape.in_plane`, `shape.out_of_plane`,
/// `shape.*_set`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShapeChoice {
    /// Table 2's recommended set for the machine's mass ratio.
    Recommended,
    /// The first p modes of one family.
    Family(Family),
    /// An explicit set (continued to p shapes with its last family, if shorter).
    Set(ShapeSet),
}

impl ShapeChoice {
    /// The set of `p` shapes for a direction at mass ratio r.
    pub fn resolve(
        &self,
        direction: Direction,
        mass_ratio: f64,
        p: usize,
        name: &str,
    ) -> Result<ShapeSet> {
        let set = match self {
            ShapeChoice::Recommended => ShapeSet::recommended(direction, mass_ratio, p)?,
            ShapeChoice::Family(f) => {
                if f.direction() != direction {
                    return Err(Error::parameter(
                        name,
                        f.name(),
                        format!("is not a {} family", direction.name()),
                    ));
                }
                ShapeSet::of_family(*f, p)?
            }
            ShapeChoice::Set(s) => {
                if s.direction() != direction {
                    return Err(Error::parameter(
                        format!("{name}_set"),
                        format!("'{s}'"),
                        format!("is not a {} set", direction.name()),
                    ));
                }
                if s.len() > p {
                    return Err(Error::parameter(
                        format!("{name}_set"),
                        format!("'{s}'"),
                        format!("has {} shapes but modes = {p}", s.len()),
                    ));
                }
                s.with_modes(p)?
            }
        };
        Ok(set)
    }
}

/// How the tip rotary inertia J of the shape functions is chosen (MODEL.md Sec. 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TipInertia {
    /// J = 0: a spherical joint transmits no moment (the default).
    Zero,
    /// J = I_xx/3 of the platform + spindle cylinder, both directions.
    Platform,
    /// Explicit values (kg·m²).
    Explicit {
        /// In-plane J.
        in_plane: f64,
        /// Out-of-plane J.
        out_of_plane: f64,
    },
}

/// The built-in joint servo holding q0 (FMU.md): τ = Kp (q0 − q_a) − Kd q̇_a + τ_g.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servo {
    /// `servo.enabled`.
    pub enabled: bool,
    /// `servo.Kp_theta` (N·m/rad).
    pub kp_theta: f64,
    /// `servo.Kd_theta` (N·m·s/rad).
    pub kd_theta: f64,
    /// `servo.Kp_d` (N/m).
    pub kp_d: f64,
    /// `servo.Kd_d` (N·s/m).
    pub kd_d: f64,
}

impl Servo {
    /// FMU.md defaults (rigid-body modes near 34–37 Hz, damping ratio ≈ 0.7).
    pub const DEFAULT: Servo = Servo {
        enabled: true,
        kp_theta: 2000.0,
        kd_theta: 13.0,
        kp_d: 4.0e4,
        kd_d: 240.0,
    };

    /// Stiffness of actuated coordinate k (θ for k < 3, d otherwise).
    pub fn kp(&self, k: usize) -> f64 {
        if !self.enabled {
            0.0
        } else if k < 3 {
            self.kp_theta
        } else {
            self.kp_d
        }
    }

    /// Damping of actuated coordinate k.
    pub fn kd(&self, k: usize) -> f64 {
        if !self.enabled {
            0.0
        } else if k < 3 {
            self.kd_theta
        } else {
            self.kd_d
        }
    }
}

/// Everything that defines a machine instance.
#[derive(Debug, Clone, PartialEq)]
pub struct MachineParameters {
    /// Link tube and material (`link.*`).
    pub link: LinkProperties,
    /// Geometry (`base.R`, `platform.R`, `platform.thickness`, `tool.L`,
    /// `platform.joint_angle[1..3]`); its link length mirrors `link.L`.
    pub geometry: Geometry,
    /// Body masses (`mass.*`).
    pub masses: Masses,
    /// Initial and servo reference configuration q0 = (θ_1..3, d_1..3) (`q0.theta`, `q0.d`).
    pub q0: [f64; ACTUATED],
    /// Shapes per direction per link, 1..=6 (`modes`).
    pub modes: usize,
    /// Out-of-plane shapes.
    pub out_of_plane: ShapeChoice,
    /// In-plane shapes.
    pub in_plane: ShapeChoice,
    /// Tip inertia of the shape functions.
    pub tip_inertia: TipInertia,
    /// Modal damping ratio of the link modes (`damping.zeta`).
    pub damping_zeta: f64,
    /// Gravity (m/s²) (`gravity`).
    pub gravity: f64,
    /// Built-in servo.
    pub servo: Servo,
    /// Start the links at their static deflection (`init.static_equilibrium`).
    pub static_equilibrium: bool,
}

impl Default for MachineParameters {
    /// Table 1, q_a0 of Sec. 4.3, p = 2, recommended shapes, no damping, servo on.
    fn default() -> Self {
        MachineParameters {
            link: LinkProperties::TABLE1,
            geometry: Geometry::TABLE1,
            masses: Masses::TABLE1,
            q0: Q_A0,
            modes: 2,
            out_of_plane: ShapeChoice::Recommended,
            in_plane: ShapeChoice::Recommended,
            tip_inertia: TipInertia::Zero,
            damping_zeta: 0.0,
            gravity: 9.81,
            servo: Servo::DEFAULT,
            static_equilibrium: true,
        }
    }
}

impl MachineParameters {
    /// Number of links sharing the platform mass: one per chain.
    pub const LINKS: f64 = CHAINS as f64;

    /// Mass ratio r = (M_pf + M_sp)/(n m) (MODEL.md Sec. 3).
    pub fn mass_ratio(&self) -> f64 {
        self.masses.platform / (Self::LINKS * self.link.mass())
    }

    /// Sets the platform mass that gives mass ratio r.
    pub fn set_mass_ratio(&mut self, r: f64) {
        self.masses.platform = r * Self::LINKS * self.link.mass();
    }

    /// Principal inertias of the platform + spindle (solid cylinder) about its centre:
    /// (I_xx, I_yy, I_zz) = m ((3R² + t²)/12, (3R² + t²)/12, R²/2).
    pub fn platform_inertia(&self) -> [f64; 3] {
        let m = self.masses.platform;
        let r = self.geometry.platform_radius;
        let t = self.geometry.platform_thickness;
        let ixx = m * (3.0 * r * r + t * t) / 12.0;
        [ixx, ixx, m * r * r / 2.0]
    }

    /// Tip inertias (J_in, J_out) of the shape functions (kg·m²).
    pub fn tip_inertias(&self) -> (f64, f64) {
        match self.tip_inertia {
            TipInertia::Zero => (0.0, 0.0),
            TipInertia::Platform => {
                let j = self.platform_inertia()[0] / Self::LINKS;
                (j, j)
            }
            TipInertia::Explicit {
                in_plane,
                out_of_plane,
            } => (in_plane, out_of_plane),
        }
    }

    /// Checks every parameter; the message names the FMU variable and its value.
    pub fn validate(&self) -> Result<()> {
        self.link.validate()?;
        let mut g = self.geometry;
        g.link_length = self.link.length;
        g.validate()?;
        self.masses.validate()?;
        for i in 0..3 {
            let theta = format!("q0.theta[{}]", i + 1);
            require_finite(&theta, self.q0[i])?;
            require_at_most(&theta, self.q0[i].abs(), MAX_ANGLE, "two turns either way")?;
            let d = format!("q0.d[{}]", i + 1);
            require_finite(&d, self.q0[3 + i])?;
            require_at_most(&d, self.q0[3 + i].abs(), MAX_LENGTH, MACHINE_SIZE)?;
        }
        // Two carriages at one place: the constraint Jacobian is singular.
        for i in 0..3 {
            for j in 0..i {
                let gap = (self.q0[i] - self.q0[j]).rem_euclid(std::f64::consts::TAU);
                if gap.min(std::f64::consts::TAU - gap) < MIN_CARRIAGE_GAP {
                    return Err(Error::parameter(
                        format!("q0.theta[{}]", i + 1),
                        self.q0[i],
                        format!(
                            "coincides with q0.theta[{}] = {}: two carriages at one place",
                            j + 1,
                            short(self.q0[j])
                        ),
                    ));
                }
            }
        }
        validate_modes(self.modes)?;
        require_non_negative("damping.zeta", self.damping_zeta)?;
        if self.damping_zeta >= 1.0 {
            return Err(Error::parameter(
                "damping.zeta",
                self.damping_zeta,
                "must be < 1",
            ));
        }
        require_non_negative("gravity", self.gravity)?;
        require_at_most("gravity", self.gravity, MAX_GRAVITY, "a hundred g")?;
        let gains = [
            ("servo.Kp_theta", self.servo.kp_theta),
            ("servo.Kd_theta", self.servo.kd_theta),
            ("servo.Kp_d", self.servo.kp_d),
            ("servo.Kd_d", self.servo.kd_d),
        ];
        for (name, k) in gains {
            require_non_negative(name, k)?;
            require_at_most(
                name,
                k,
                MAX_GAIN,
                "the servo would be stiffer than any link mode",
            )?;
        }
        if let TipInertia::Explicit {
            in_plane,
            out_of_plane,
        } = self.tip_inertia
        {
            for (name, j) in [("shape.J_in", in_plane), ("shape.J_out", out_of_plane)] {
                require_non_negative(name, j)?;
                require_at_most(name, j, MAX_TIP_INERTIA, "a machine-tool body")?;
            }
        }
        Ok(())
    }

    /// The geometry with the link length of `link.L`.
    pub fn effective_geometry(&self) -> Geometry {
        Geometry {
            link_length: self.link.length,
            ..self.geometry
        }
    }

    /// The resolved (in-plane, out-of-plane) shape sets.
    pub fn shape_sets(&self) -> Result<(ShapeSet, ShapeSet)> {
        let r = self.mass_ratio();
        Ok((
            self.in_plane
                .resolve(Direction::InPlane, r, self.modes, "shape.in_plane")?,
            self.out_of_plane.resolve(
                Direction::OutOfPlane,
                r,
                self.modes,
                "shape.out_of_plane",
            )?,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_table_1() {
        let p = MachineParameters::default();
        p.validate().unwrap();
        assert!((p.mass_ratio() - 0.3316121508).abs() < 1e-9);
        let (ip, op) = p.shape_sets().unwrap();
        assert_eq!(ip.to_string(), "pinned-pinned:1,pinned-pinned:2");
        assert_eq!(op.to_string(), "fixed-mass:1,fixed-mass:2");
        let mut q = p.clone();
        q.set_mass_ratio(50.0);
        assert!((q.mass_ratio() - 50.0).abs() < 1e-12);
        assert_eq!(
            q.shape_sets().unwrap().1.to_string(),
            "fixed-mass:1,fixed-pinned:1"
        );
    }

    #[test]
    fn parameters_that_cannot_assemble_or_overflow_are_refused_in_short_numbers() {
        type Patch = fn(&mut MachineParameters);
        let cases: [(Patch, &str); 8] = [
            (
                |p| p.geometry.base_radius = 0.01,
                "invalid base.R = 0.01: must be larger than platform.R = 0.0225",
            ),
            (
                |p| p.link.length = 0.1,
                "invalid link.L = 0.1: must be longer than base.R - platform.R",
            ),
            (
                |p| p.q0[2] = p.q0[0] + std::f64::consts::TAU,
                "coincides with q0.theta[1]",
            ),
            (
                |p| p.link.youngs_modulus = 1e300,
                "invalid link.E = 1e300: must be <= 1e13",
            ),
            (
                |p| p.servo.kp_d = f64::MAX,
                "invalid servo.Kp_d = 1.7976931348623157e308: must be <= 1e12",
            ),
            (
                |p| p.geometry.platform_thickness = 9.2e18,
                "invalid platform.thickness = 9.2e18: must be <= 10",
            ),
            (|p| p.masses.slider = 1e200, "invalid mass.slider = 1e200"),
            (|p| p.q0[4] = -1e30, "invalid q0.d[2] = 1e30"),
        ];
        for (patch, want) in cases {
            let mut p = MachineParameters::default();
            patch(&mut p);
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains(want) && e.len() < 200, "{e}");
        }
        let o = crate::integrator::RadauOptions {
            max_step: 1e-300,
            ..Default::default()
        };
        let e = o.validate(2).unwrap_err().to_string();
        assert!(
            e.starts_with("invalid solver.max_step = 1e-300: must be >= 1e-12"),
            "{e}"
        );
    }

    #[test]
    fn invalid_parameters_name_the_variable() {
        let mut p = MachineParameters::default();
        p.masses.platform = -1.0;
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("mass.platform")
        );
        let mut p = MachineParameters::default();
        p.modes = 7;
        assert!(p.validate().unwrap_err().to_string().contains("modes"));
        let mut p = MachineParameters::default();
        p.q0[4] = f64::NAN;
        assert!(p.validate().unwrap_err().to_string().contains("q0.d[2]"));
        let mut p = MachineParameters::default();
        p.in_plane = ShapeChoice::Family(Family::FixedMass);
        assert!(
            p.shape_sets()
                .unwrap_err()
                .to_string()
                .contains("shape.in_plane")
        );
        let mut p = MachineParameters::default();
        p.out_of_plane =
            ShapeChoice::Set(ShapeSet::parse("fixed-mass:1,fixed-pinned:1,fixed-fixed:1").unwrap());
        assert!(
            p.shape_sets()
                .unwrap_err()
                .to_string()
                .contains("shape.out_of_plane_set")
        );
    }
}
