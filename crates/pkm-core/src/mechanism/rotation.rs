//! Platform orientation: unit quaternions updated by rotation vectors, and the Cardan
//! angles reported as `platform.angles` (R = R_z(γ) R_y(β) R_x(α), angles (α, β, γ)).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Skew matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The orientation after a small rotation δ (rotation vector, world frame): `exp([δ]×) R`.
pub fn rotate(q: &UnitQuaternion<f64>, delta: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*delta) * q
}

/// Cardan angles (α, β, γ) of R = R_z(γ) R_y(β) R_x(α).
pub fn cardan_angles(q: &UnitQuaternion<f64>) -> [f64; 3] {
    let (roll, pitch, yaw) = q.euler_angles();
    [roll, pitch, yaw]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cardan_convention() {
        let (a, b, g) = (0.1, -0.2, 0.3);
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), g)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a);
        let ang = cardan_angles(&r);
        assert!(
            (ang[0] - a).abs() < 1e-15 && (ang[1] - b).abs() < 1e-15 && (ang[2] - g).abs() < 1e-15
        );
    }

    #[test]
    fn skew_is_cross_product() {
        let v = Vector3::new(1.0, -2.0, 0.5);
        let w = Vector3::new(0.3, 0.7, -1.1);
        assert!((skew(&v) * w - v.cross(&w)).norm() < 1e-15);
    }
}
