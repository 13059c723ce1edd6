//! Geometry of the machine (Table 1 with the assumptions of MODEL.md Sec. 1).

use crate::error::{Error, Result, require_at_most, require_positive, short};
use crate::link::section::{MACHINE_SIZE, MAX_LENGTH};

/// Largest magnitude of an angle parameter (rad): two turns either way.
pub const MAX_ANGLE: f64 = 4.0 * std::f64::consts::PI;
use nalgebra::Vector3;

/// Dimensions of the mechanism that the kinematics needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Radius R_b of the base circle carrying the circular prismatic joints (m).
    pub base_radius: f64,
    /// Radius R_pf of the platform joint circle (m).
    pub platform_radius: f64,
    /// Platform thickness t_pf (m), for its inertia.
    pub platform_thickness: f64,
    /// Distance L_tool from the platform centre to the tooltip (m), tool pointing down.
    pub tool_length: f64,
    /// Angles β_i of the spherical joints in the platform frame (rad).
    pub joint_angles: [f64; 3],
    /// Link length L (m).
    pub link_length: f64,
}

impl Geometry {
    /// Table 1 with β = (30°, 140°, 280°).
    pub const TABLE1: Geometry = Geometry {
        base_radius: 0.15,
        platform_radius: 0.0225,
        platform_thickness: 0.0225,
        tool_length: 0.015,
        joint_angles: [
            30.0 * std::f64::consts::PI / 180.0,
            140.0 * std::f64::consts::PI / 180.0,
            280.0 * std::f64::consts::PI / 180.0,
        ],
        link_length: 0.230,
    };

    /// Checks every dimension.
    pub fn validate(&self) -> Result<()> {
        require_positive("base.R", self.base_radius)?;
        require_positive("platform.R", self.platform_radius)?;
        require_positive("platform.thickness", self.platform_thickness)?;
        if !(self.tool_length.is_finite() && self.tool_length >= 0.0) {
            return Err(Error::parameter(
                "tool.L",
                self.tool_length,
                "must be finite and >= 0",
            ));
        }
        require_positive("link.L", self.link_length)?;
        let lengths = [
            ("base.R", self.base_radius),
            ("platform.R", self.platform_radius),
            ("platform.thickness", self.platform_thickness),
            ("tool.L", self.tool_length),
            ("link.L", self.link_length),
        ];
        for (name, x) in lengths {
            require_at_most(name, x, MAX_LENGTH, MACHINE_SIZE)?;
        }
        // The links lean inwards from the base circle to the platform (passive angles in
        // (0°, 90°)) and span the gap between the circles.
        if self.base_radius <= self.platform_radius {
            return Err(Error::parameter(
                "base.R",
                self.base_radius,
                format!(
                    "must be larger than platform.R = {}: the mechanism cannot be assembled",
                    short(self.platform_radius)
                ),
            ));
        }
        if self.link_length <= self.base_radius - self.platform_radius {
            return Err(Error::parameter(
                "link.L",
                self.link_length,
                format!(
                    "must be longer than base.R - platform.R = {}: the links cannot reach \
                     the platform",
                    short(self.base_radius - self.platform_radius)
                ),
            ));
        }
        for (i, b) in self.joint_angles.iter().enumerate() {
            if !(b.is_finite() && b.abs() <= MAX_ANGLE) {
                return Err(Error::parameter(
                    format!("platform.joint_angle[{}]", i + 1),
                    b,
                    "must be finite and within ±4π rad",
                ));
            }
        }
        // The three joints must not coincide (the platform would be undetermined).
        for i in 0..3 {
            for j in 0..i {
                if (self.joint_in_platform(i) - self.joint_in_platform(j)).norm()
                    < 1e-6 * self.platform_radius
                {
                    return Err(Error::parameter(
                        format!("platform.joint_angle[{}]", i + 1),
                        self.joint_angles[i],
                        format!("coincides with platform.joint_angle[{}]", j + 1),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Spherical joint i in the platform frame: b_i = R_pf (cos β_i, sin β_i, 0).
    pub fn joint_in_platform(&self, i: usize) -> Vector3<f64> {
        let (s, c) = self.joint_angles[i].sin_cos();
        Vector3::new(self.platform_radius * c, self.platform_radius * s, 0.0)
    }

    /// Tooltip in the platform frame: (0, 0, −L_tool).
    pub fn tool_in_platform(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -self.tool_length)
    }
}
