//! The end mill and the cut (MILLING.md Secs. 1 and 3): teeth, diameter, helix, pitch,
//! radial immersion and milling mode, feed direction, the six cutting coefficients of the
//! linear edge-force model, radial runout and the axial discretisation. All quantities
//! are SI: m, rad, N/m² (K_·c), N/m (K_·e).
//!
//! Geometry (MILLING.md Sec. 1): tooth j of the slice at height z above the tip has the
//! immersion angle φ_j = Φ + θ_j − κ z, κ = 2 tan β / D (the helix lag, rad/m), measured
//! from +y_F toward +x_F; Φ is the spindle angle (Φ̇ = Ω > 0). Slice k of M spans
//! [k, k+1]·a_p/M and is evaluated at its mid-height z_k = (k + ½) a_p / M (midpoint rule).

use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};
use std::fmt;

/// Every error of the milling force model: the variable it concerns, its value and the
/// requirement it breaks.
#[derive(Clone, Debug, PartialEq)]
pub enum MillingError {
    /// A cutter parameter outside its domain.
    Parameter {
        name: String,
        value: f64,
        requirement: String,
    },
    /// An input (or the target time of a step) outside its domain.
    Input {
        name: String,
        value: f64,
        requirement: String,
    },
    /// A saved state that cannot be restored into this model.
    State { field: String, problem: String },
}

impl fmt::Display for MillingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MillingError::Parameter {
                name,
                value,
                requirement,
            } => write!(f, "invalid parameter {name} = {value}: {requirement}"),
            MillingError::Input {
                name,
                value,
                requirement,
            } => write!(f, "invalid input {name} = {value}: {requirement}"),
            MillingError::State { field, problem } => {
                write!(f, "invalid milling state, {field}: {problem}")
            }
        }
    }
}

impl std::error::Error for MillingError {}

fn parameter(name: &str, value: f64, ok: bool, requirement: &str) -> Result<(), MillingError> {
    if ok {
        Ok(())
    } else {
        Err(MillingError::Parameter {
            name: name.to_string(),
            value,
            requirement: requirement.to_string(),
        })
    }
}

/// Up-milling (the tooth enters at φ_st = 0) or down-milling (it leaves at φ_ex = π).
/// Both give the slot [0, π] at full immersion.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MillingMode {
    #[default]
    Up,
    Down,
}

/// The six coefficients of the linear edge-force model (MILLING.md Sec. 3):
/// dF_t = (K_tc h + K_te) dz, dF_r = (K_rc h + K_re) dz, dF_a = (K_ac h + K_ae) dz.
/// Cutting coefficients K_·c in N/m², edge coefficients K_·e in N/m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CuttingCoefficients {
    pub k_tc: f64,
    pub k_te: f64,
    pub k_rc: f64,
    pub k_re: f64,
    pub k_ac: f64,
    pub k_ae: f64,
}

impl CuttingCoefficients {
    /// Al7075-T6 as tabulated by Zhang et al., Chin. J. Mech. Eng. 34 (2021), Table 5
    /// (the MILLING.md default): 767.01, 27.7, 168.8, 26.6, 222, 0.7 N/mm², N/mm.
    pub const fn al7075_t6() -> Self {
        CuttingCoefficients {
            k_tc: 767.01e6,
            k_te: 27.7e3,
            k_rc: 168.8e6,
            k_re: 26.6e3,
            k_ac: 222e6,
            k_ae: 0.7e3,
        }
    }

    /// The CutPro Al7075 set quoted in MILLING.md Sec. 3: 1319.41, 19.65, 788.83, 26.77,
    /// 48.75, 2.05 N/mm², N/mm.
    pub const fn al7075_cutpro() -> Self {
        CuttingCoefficients {
            k_tc: 1319.41e6,
            k_te: 19.65e3,
            k_rc: 788.83e6,
            k_re: 26.77e3,
            k_ac: 48.75e6,
            k_ae: 2.05e3,
        }
    }

    fn named(&self) -> [(&'static str, f64); 6] {
        [
            ("K_tc", self.k_tc),
            ("K_te", self.k_te),
            ("K_rc", self.k_rc),
            ("K_re", self.k_re),
            ("K_ac", self.k_ac),
            ("K_ae", self.k_ae),
        ]
    }
}

impl Default for CuttingCoefficients {
    fn default() -> Self {
        Self::al7075_t6()
    }
}

/// Radial runout: the tool axis offset `offset` (m) from the spindle axis, at the angle
/// `angle` (rad, measured like the tooth angles θ_j). First-order model: tooth j's radius
/// is R_j = D/2 + e cos(θ_j − λ), and its chip gains R_j − R_i over the surface left by
/// tooth i (the usual chip-thickness correction, e.g. Kline & DeVor 1983).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Runout {
    pub offset: f64,
    pub angle: f64,
}

/// The axial and angular discretisation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Discretisation {
    /// Number of axial slices M over the depth a_p (slice height a_p/M). 0 = automatic:
    /// the smallest M with the slice lag κ a_p/M ≤ `angular_resolution` at the depth
    /// `max_axial_depth` (1 for straight flutes).
    pub slices: usize,
    /// Angular resolution (rad): the slice lag of automatic slicing and the spacing of the
    /// surface grid (the cut/no-cut boundaries of the surface are resolved to it).
    pub angular_resolution: f64,
    /// The deepest cut automatic slicing is sized for (m). Deeper cuts still work, with
    /// a slice lag above the resolution.
    pub max_axial_depth: f64,
}

impl Default for Discretisation {
    fn default() -> Self {
        Discretisation {
            slices: 0,
            angular_resolution: 2.0_f64.to_radians(),
            max_axial_depth: 1e-3,
        }
    }
}

/// Largest accepted slice count (explicit or automatic).
pub const MAX_SLICES: usize = 4096;
/// Largest accepted number of teeth.
pub const MAX_TEETH: usize = 256;

/// The parameters of the tool and the cut, as a user gives them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutterParameters {
    /// Number of teeth N ≥ 1.
    pub teeth: usize,
    /// Tool diameter D (m).
    pub diameter: f64,
    /// Helix angle β (rad), |β| < π/2; 0 = straight flutes, < 0 = left-hand helix.
    pub helix_angle: f64,
    /// Variable pitch: the N angles (rad) from tooth j to tooth j+1 (the last one back to
    /// tooth 0), positive, summing to 2π; θ_0 = 0, θ_{j+1} = θ_j + pitch_j.
    /// `None` = uniform pitch 2π/N.
    pub pitch_angles: Option<Vec<f64>>,
    /// Radial immersion a_e/D ∈ (0, 1] (1 = slotting).
    pub radial_immersion: f64,
    /// Up- or down-milling.
    pub mode: MillingMode,
    /// Feed direction ψ (rad): x_F at angle ψ from x_O about z.
    pub feed_direction: f64,
    pub coefficients: CuttingCoefficients,
    pub runout: Runout,
    pub discretisation: Discretisation,
}

impl Default for CutterParameters {
    /// MILLING.md Sec. 3: N = 2, D = 2 mm, β = 30°, slotting, feed along x_O, Al7075-T6.
    fn default() -> Self {
        CutterParameters {
            teeth: 2,
            diameter: 2e-3,
            helix_angle: 30.0_f64.to_radians(),
            pitch_angles: None,
            radial_immersion: 1.0,
            mode: MillingMode::Up,
            feed_direction: 0.0,
            coefficients: CuttingCoefficients::al7075_t6(),
            runout: Runout::default(),
            discretisation: Discretisation::default(),
        }
    }
}

/// A validated cutter with its derived geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct Cutter {
    params: CutterParameters,
    tooth_angles: Vec<f64>,
    radius_deviation: Vec<f64>,
    min_pitch: f64,
    entry: f64,
    exit: f64,
    lag: f64,
    slices: usize,
    feed_cos: f64,
    feed_sin: f64,
}

impl Default for Cutter {
    fn default() -> Self {
        Cutter::new(CutterParameters::default()).expect("the default cutter is valid")
    }
}

/// Entry and exit angles (φ_st, φ_ex) of MILLING.md Sec. 1 for the immersion a_e/D.
pub fn immersion_angles(radial_immersion: f64, mode: MillingMode) -> (f64, f64) {
    if radial_immersion >= 1.0 {
        return (0.0, PI);
    }
    match mode {
        MillingMode::Up => (0.0, (1.0 - 2.0 * radial_immersion).acos()),
        MillingMode::Down => ((2.0 * radial_immersion - 1.0).acos(), PI),
    }
}

impl Cutter {
    /// Validates the parameters; errors name the parameter and its value.
    pub fn new(params: CutterParameters) -> Result<Cutter, MillingError> {
        let p = &params;
        parameter(
            "teeth",
            p.teeth as f64,
            (1..=MAX_TEETH).contains(&p.teeth),
            &format!("the number of teeth must be in 1..={MAX_TEETH}"),
        )?;
        parameter(
            "diameter",
            p.diameter,
            p.diameter.is_finite() && p.diameter > 0.0,
            "the tool diameter must be finite and > 0 (m)",
        )?;
        parameter(
            "helix_angle",
            p.helix_angle,
            p.helix_angle.is_finite() && p.helix_angle.abs() < 0.5 * PI - 1e-6,
            "the helix angle must be finite with |beta| < pi/2 (rad)",
        )?;
        parameter(
            "radial_immersion",
            p.radial_immersion,
            p.radial_immersion.is_finite() && p.radial_immersion > 0.0 && p.radial_immersion <= 1.0,
            "the radial immersion a_e/D must be in (0, 1]",
        )?;
        parameter(
            "feed_direction",
            p.feed_direction,
            p.feed_direction.is_finite(),
            "the feed direction must be finite (rad)",
        )?;
        for (name, value) in p.coefficients.named() {
            parameter(
                name,
                value,
                value.is_finite(),
                "the cutting coefficient must be finite",
            )?;
        }
        parameter(
            "runout_offset",
            p.runout.offset,
            p.runout.offset.is_finite()
                && p.runout.offset >= 0.0
                && p.runout.offset < 0.5 * p.diameter,
            "the runout offset must be finite, >= 0 and below D/2 (m)",
        )?;
        parameter(
            "runout_angle",
            p.runout.angle,
            p.runout.angle.is_finite(),
            "the runout angle must be finite (rad)",
        )?;
        let d = &p.discretisation;
        parameter(
            "angular_resolution",
            d.angular_resolution,
            d.angular_resolution.is_finite()
                && d.angular_resolution > 0.0
                && d.angular_resolution <= 0.5 * PI,
            "the angular resolution must be in (0, pi/2] (rad)",
        )?;
        parameter(
            "max_axial_depth",
            d.max_axial_depth,
            d.max_axial_depth.is_finite() && d.max_axial_depth > 0.0,
            "the depth for automatic slicing must be finite and > 0 (m)",
        )?;
        parameter(
            "slices",
            d.slices as f64,
            d.slices <= MAX_SLICES,
            &format!("the slice count must be at most {MAX_SLICES} (0 = automatic)"),
        )?;

        let n = p.teeth;
        let tooth_angles: Vec<f64> = match &p.pitch_angles {
            None => (0..n).map(|j| TAU * j as f64 / n as f64).collect(),
            Some(pitch) => {
                parameter(
                    "pitch_angles",
                    pitch.len() as f64,
                    pitch.len() == n,
                    &format!("the pitch list must have one angle per tooth ({n})"),
                )?;
                for (j, &a) in pitch.iter().enumerate() {
                    parameter(
                        &format!("pitch_angles[{j}]"),
                        a,
                        a.is_finite() && a > 0.0,
                        "a pitch angle must be finite and > 0 (rad)",
                    )?;
                }
                let sum: f64 = pitch.iter().sum();
                parameter(
                    "pitch_angles",
                    sum,
                    (sum - TAU).abs() <= 1e-9 * TAU,
                    "the pitch angles must sum to 2 pi (the value is their sum)",
                )?;
                let mut theta = Vec::with_capacity(n);
                let mut acc = 0.0;
                for &a in &pitch[..n] {
                    theta.push(acc);
                    acc += a;
                }
                theta
            }
        };
        let min_pitch = (0..n)
            .map(|j| {
                let next = if j + 1 < n { tooth_angles[j + 1] } else { TAU };
                next - tooth_angles[j]
            })
            .fold(f64::INFINITY, f64::min);
        let radius_deviation = tooth_angles
            .iter()
            .map(|&t| p.runout.offset * (t - p.runout.angle).cos())
            .collect();
        let (entry, exit) = immersion_angles(p.radial_immersion, p.mode);
        let lag = 2.0 * p.helix_angle.tan() / p.diameter;
        let slices = if d.slices > 0 {
            d.slices
        } else {
            let m = (lag.abs() * d.max_axial_depth / d.angular_resolution).ceil();
            parameter(
                "angular_resolution",
                d.angular_resolution,
                m <= MAX_SLICES as f64,
                &format!(
                    "automatic slicing needs {m} slices at the helix and depth given, \
                     above the limit {MAX_SLICES}"
                ),
            )?;
            (m as usize).max(1)
        };
        let (feed_sin, feed_cos) = p.feed_direction.sin_cos();
        Ok(Cutter {
            tooth_angles,
            radius_deviation,
            min_pitch,
            entry,
            exit,
            lag,
            slices,
            feed_cos,
            feed_sin,
            params,
        })
    }

    pub fn parameters(&self) -> &CutterParameters {
        &self.params
    }

    pub fn teeth(&self) -> usize {
        self.params.teeth
    }

    pub fn radius(&self) -> f64 {
        0.5 * self.params.diameter
    }

    /// θ_j (rad).
    pub fn tooth_angle(&self, j: usize) -> f64 {
        self.tooth_angles[j]
    }

    /// The smallest angle between consecutive teeth (rad).
    pub fn min_pitch(&self) -> f64 {
        self.min_pitch
    }

    /// Runout: R_j − D/2 (m).
    pub fn radius_deviation(&self, j: usize) -> f64 {
        self.radius_deviation[j]
    }

    /// φ_st (rad).
    pub fn entry_angle(&self) -> f64 {
        self.entry
    }

    /// φ_ex (rad).
    pub fn exit_angle(&self) -> f64 {
        self.exit
    }

    /// φ ∈ [φ_st, φ_ex].
    #[inline]
    pub fn in_immersion(&self, phi: f64) -> bool {
        phi >= self.entry && phi <= self.exit
    }

    /// κ = 2 tan β / D (rad/m).
    pub fn helix_lag(&self) -> f64 {
        self.lag
    }

    pub fn coefficients(&self) -> &CuttingCoefficients {
        &self.params.coefficients
    }

    /// The slice count M.
    pub fn slices(&self) -> usize {
        self.slices
    }

    /// Slice height a_p / M (m).
    #[inline]
    pub fn slice_thickness(&self, axial_depth: f64) -> f64 {
        axial_depth / self.slices as f64
    }

    /// Mid-height z_k = (k + ½) a_p / M of slice k (m).
    #[inline]
    pub fn slice_height(&self, axial_depth: f64, k: usize) -> f64 {
        (k as f64 + 0.5) * self.slice_thickness(axial_depth)
    }

    /// θ_j − κ z: the immersion angle of tooth j at height z is Φ + this.
    #[inline]
    pub fn tooth_offset(&self, j: usize, z: f64) -> f64 {
        self.tooth_angles[j] - self.lag * z
    }

    /// (x, y) of {O} to {F}: the components along x_F = (cos ψ, sin ψ) and y_F.
    #[inline]
    pub fn to_feed_frame(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.feed_cos * x + self.feed_sin * y,
            -self.feed_sin * x + self.feed_cos * y,
        )
    }

    /// (x, y) of {F} to {O}.
    #[inline]
    pub fn to_machine_frame(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.feed_cos * x - self.feed_sin * y,
            self.feed_sin * x + self.feed_cos * y,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err_text(p: CutterParameters) -> String {
        Cutter::new(p).unwrap_err().to_string()
    }

    #[test]
    fn defaults_are_those_of_milling_md() {
        let c = Cutter::default();
        assert_eq!(c.teeth(), 2);
        assert_eq!(c.radius(), 1e-3);
        assert_eq!((c.entry_angle(), c.exit_angle()), (0.0, PI));
        let k = c.coefficients();
        assert_eq!(
            [k.k_tc, k.k_te, k.k_rc, k.k_re, k.k_ac, k.k_ae],
            [767.01e6, 27.7e3, 168.8e6, 26.6e3, 222e6, 700.0]
        );
        // κ = 2 tan 30° / 2 mm = 577.35 rad/m; 1 mm at 2° per slice: ceil(16.54) = 17.
        assert!((c.helix_lag() - 2.0 / 3f64.sqrt() / 2e-3).abs() < 1e-9);
        assert_eq!(c.slices(), 17);
        let lag = c.helix_lag() * c.slice_thickness(1e-3);
        assert!(lag <= 2f64.to_radians() && lag > 2f64.to_radians() * 16.0 / 17.0);
        assert_eq!(c.tooth_angle(1), PI);
    }

    #[test]
    fn immersion_angles_are_the_closed_forms() {
        // a_e/D = 1/4: cos φ_ex = 1/2 (up), cos φ_st = −1/2 (down).
        let (s, e) = immersion_angles(0.25, MillingMode::Up);
        assert_eq!(s, 0.0);
        assert!((e - PI / 3.0).abs() < 1e-15);
        let (s, e) = immersion_angles(0.25, MillingMode::Down);
        assert!((s - 2.0 * PI / 3.0).abs() < 1e-15);
        assert_eq!(e, PI);
        let (_, e) = immersion_angles(0.5, MillingMode::Up);
        assert!((e - PI / 2.0).abs() < 1e-15);
        assert_eq!(immersion_angles(1.0, MillingMode::Down), (0.0, PI));
    }

    #[test]
    fn variable_pitch_and_runout_geometry() {
        let p = CutterParameters {
            teeth: 3,
            pitch_angles: Some(vec![2.0, 2.5, TAU - 4.5]),
            runout: Runout {
                offset: 1e-6,
                angle: 0.3,
            },
            ..Default::default()
        };
        let c = Cutter::new(p).unwrap();
        assert_eq!(
            [c.tooth_angle(0), c.tooth_angle(1), c.tooth_angle(2)],
            [0.0, 2.0, 4.5]
        );
        assert!((c.min_pitch() - (TAU - 4.5)).abs() < 1e-15);
        assert!((c.radius_deviation(1) - 1e-6 * (1.7f64).cos()).abs() < 1e-22);
    }

    #[test]
    fn feed_frame_rotation_round_trips() {
        let c = Cutter::new(CutterParameters {
            feed_direction: 0.7,
            ..Default::default()
        })
        .unwrap();
        let (xf, yf) = c.to_feed_frame(0.7f64.cos(), 0.7f64.sin());
        assert!((xf - 1.0).abs() < 1e-15 && yf.abs() < 1e-15);
        let (x, y) = c.to_machine_frame(0.3, -0.2);
        let (a, b) = c.to_feed_frame(x, y);
        assert!((a - 0.3).abs() < 1e-15 && (b + 0.2).abs() < 1e-15);
    }

    #[test]
    fn bad_parameters_are_named() {
        let d = CutterParameters::default;
        let cases: Vec<(CutterParameters, &str)> = vec![
            (CutterParameters { teeth: 0, ..d() }, "teeth = 0"),
            (
                CutterParameters {
                    diameter: -1e-3,
                    ..d()
                },
                "diameter = -0.001",
            ),
            (
                CutterParameters {
                    helix_angle: f64::NAN,
                    ..d()
                },
                "helix_angle = NaN",
            ),
            (
                CutterParameters {
                    radial_immersion: 0.0,
                    ..d()
                },
                "radial_immersion = 0",
            ),
            (
                CutterParameters {
                    radial_immersion: 1.5,
                    ..d()
                },
                "radial_immersion = 1.5",
            ),
            (
                CutterParameters {
                    pitch_angles: Some(vec![PI]),
                    ..d()
                },
                "pitch_angles = 1",
            ),
            (
                CutterParameters {
                    pitch_angles: Some(vec![3.0, 3.0]),
                    ..d()
                },
                "pitch_angles = 6",
            ),
            (
                CutterParameters {
                    pitch_angles: Some(vec![TAU + 1.0, -1.0]),
                    ..d()
                },
                "pitch_angles[1] = -1",
            ),
            (
                CutterParameters {
                    coefficients: CuttingCoefficients {
                        k_re: f64::INFINITY,
                        ..Default::default()
                    },
                    ..d()
                },
                "K_re = inf",
            ),
            (
                CutterParameters {
                    runout: Runout {
                        offset: -1e-6,
                        angle: 0.0,
                    },
                    ..d()
                },
                "runout_offset = -0.000001",
            ),
            (
                CutterParameters {
                    discretisation: Discretisation {
                        angular_resolution: 0.0,
                        ..Default::default()
                    },
                    ..d()
                },
                "angular_resolution = 0",
            ),
            (
                CutterParameters {
                    discretisation: Discretisation {
                        angular_resolution: 1e-9,
                        ..Default::default()
                    },
                    ..d()
                },
                "automatic slicing needs",
            ),
        ];
        for (p, expected) in cases {
            let text = err_text(p);
            assert!(text.contains(expected), "{text:?} lacks {expected:?}");
        }
    }
}
