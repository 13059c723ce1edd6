//! `MillingForce.fmu`: the mechanistic cutting-force model of end milling with
//! regenerative chip thickness (crate `milling`, MILLING.md) behind the generic FMI 2.0
//! Co-Simulation layer of `fmi_export`. This crate is only the model adapter: it maps the
//! variables of `modelDescription.xml` to [`CutterParameters`] and [`Inputs`], builds the
//! [`MillingForceModel`] at `fmi2ExitInitializationMode` (or on the first read of an
//! output in initialization mode), steps it and writes its state into FMU-state bytes.
//!
//! Time (MILLING.md Sec. 4): the force read at a communication point is the force for
//! the inputs set at that point; `fmi2DoStep` turns the spindle over the step with the
//! speed held and samples the surface history at the communication points. Input
//! derivatives (`fmi2SetRealInputDerivatives`, order 1) are taken for `dr`: inside a step
//! it is dr + ḋr·(t − t_c), after the step it holds its value at the end of the step and
//! the derivative is zero; they also enter the output derivative of `F_tool`.
//!
//! The input `feed_direction` δ (a toolpath's tangent) turns the feed frame: the model
//! sees dr rotated by −δ and its force is rotated back by +δ, so a constant δ is the same
//! cut as the parameter `feed_angle` + δ (MILLING.md Sec. 1, ψ). δ is held over a step; the
//! surface history stays in the feed frame, so a turning feed frame takes the previous
//! passage's displacement in the current frame (an error of δ̇·τ relative to the
//! displacement: 1e-3 on a 5 mm radius at 300 mm/min).

pub mod variables;

use fmi_export::bytes::{ByteReader, ByteWriter};
use fmi_export::instance::{CoSimModel, Value};
use milling::cutter::{
    Cutter, CutterParameters, CuttingCoefficients, Discretisation, MillingError, MillingMode,
    Runout,
};
use milling::force::{Inputs, MillingForceModel, MillingState, ModelOptions, Outputs};

use variables::{VARIABLES, Var, Variable};

fmi_export::export_fmi2!(MillingForce);

/// Largest number of teeth (the `max` of `teeth` in the XML).
const MAX_TEETH: i32 = 16;
/// Largest explicit slice count (the `max` of `slices` in the XML).
const MAX_SLICES: i32 = 1000;

/// The parameters as set through the FMI.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameters {
    /// `teeth`.
    pub teeth: i32,
    /// `D` (m).
    pub diameter: f64,
    /// `helix` (rad).
    pub helix: f64,
    /// `pitch`: pitch angles in deg, comma-separated, or empty.
    pub pitch: String,
    /// `immersion` (a_e/D).
    pub immersion: f64,
    /// `up_milling`.
    pub up_milling: bool,
    /// `feed_angle` (rad).
    pub feed_angle: f64,
    /// `K_tc`, `K_te`, `K_rc`, `K_re`, `K_ac`, `K_ae`.
    pub coefficients: CuttingCoefficients,
    /// `slices` (0: automatic).
    pub slices: i32,
    /// `runout.offset` (m).
    pub runout_offset: f64,
    /// `runout.angle` (rad).
    pub runout_angle: f64,
}

impl Parameters {
    /// The start values of the XML.
    fn start() -> Self {
        let mut p = Parameters {
            teeth: 0,
            diameter: 0.0,
            helix: 0.0,
            pitch: String::new(),
            immersion: 0.0,
            up_milling: false,
            feed_angle: 0.0,
            coefficients: CuttingCoefficients::default(),
            slices: 0,
            runout_offset: 0.0,
            runout_angle: 0.0,
        };
        let mut inputs = Inputs::default();
        for v in VARIABLES {
            if let Some(s) = v.start {
                write(&mut p, &mut inputs, v.var, &Value::from(s));
            }
        }
        p
    }

    /// The cutter they describe; errors name the FMU variable.
    pub fn cutter(&self) -> Result<Cutter, String> {
        let pitch = parse_pitch(&self.pitch)?;
        if let Some(p) = &pitch
            && p.len() != self.teeth as usize
        {
            return Err(format!(
                "invalid pitch = '{}': {} angles for teeth = {} (give one per tooth, or none)",
                self.pitch,
                p.len(),
                self.teeth
            ));
        }
        let params = CutterParameters {
            teeth: usize::try_from(self.teeth).unwrap_or(0),
            diameter: self.diameter,
            helix_angle: self.helix,
            pitch_angles: pitch,
            radial_immersion: self.immersion,
            mode: if self.up_milling {
                MillingMode::Up
            } else {
                MillingMode::Down
            },
            feed_direction: self.feed_angle,
            coefficients: self.coefficients,
            runout: Runout {
                offset: self.runout_offset,
                angle: self.runout_angle,
            },
            discretisation: Discretisation {
                slices: usize::try_from(self.slices).unwrap_or(0),
                ..Discretisation::default()
            },
        };
        Cutter::new(params).map_err(fmu_names)
    }
}

/// The pitch angles (rad) of the `pitch` string (deg, comma-separated); None if empty.
fn parse_pitch(s: &str) -> Result<Option<Vec<f64>>, String> {
    if s.trim().is_empty() {
        return Ok(None);
    }
    s.split(',')
        .map(|a| {
            a.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .map(f64::to_radians)
                .ok_or_else(|| {
                    format!(
                        "invalid pitch = '{s}': '{}' is not a number of degrees",
                        a.trim()
                    )
                })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

/// A model error in the names of the FMU's variables.
fn fmu_names(e: MillingError) -> String {
    let text = e.to_string();
    let renames = [
        ("parameter diameter", "parameter D"),
        ("parameter helix_angle", "parameter helix"),
        ("parameter radial_immersion", "parameter immersion"),
        ("parameter feed_direction", "parameter feed_angle"),
        ("parameter runout_offset", "parameter runout.offset"),
        ("parameter runout_angle", "parameter runout.angle"),
        ("parameter pitch_angles", "parameter pitch (rad)"),
    ];
    renames
        .iter()
        .fold(text, |t, (from, to)| t.replacen(from, to, 1))
}

/// Writes an input or parameter.
fn write(p: &mut Parameters, inputs: &mut Inputs, var: Var, v: &Value) {
    match var {
        Var::dr(i) => inputs.dr[i] = v.real(),
        Var::a_p => inputs.a_p = v.real(),
        Var::n => inputs.n = v.real(),
        Var::f_z => inputs.f_z = v.real(),
        Var::feed_direction => {} // the adapter's own input (MillingForce::set)
        Var::F_tool(_) | Var::power | Var::h_max | Var::teeth_in_cut => {} // refused by the instance
        Var::teeth => p.teeth = v.int(),
        Var::D => p.diameter = v.real(),
        Var::helix => p.helix = v.real(),
        Var::pitch => p.pitch = v.string(),
        Var::immersion => p.immersion = v.real(),
        Var::up_milling => p.up_milling = v.boolean(),
        Var::feed_angle => p.feed_angle = v.real(),
        Var::K_tc => p.coefficients.k_tc = v.real(),
        Var::K_te => p.coefficients.k_te = v.real(),
        Var::K_rc => p.coefficients.k_rc = v.real(),
        Var::K_re => p.coefficients.k_re = v.real(),
        Var::K_ac => p.coefficients.k_ac = v.real(),
        Var::K_ae => p.coefficients.k_ae = v.real(),
        Var::slices => p.slices = v.int(),
        Var::runout_offset => p.runout_offset = v.real(),
        Var::runout_angle => p.runout_angle = v.real(),
    }
}

/// The MillingForce model behind the generic instance.
#[derive(Debug, Clone)]
pub struct MillingForce {
    params: Parameters,
    inputs: Inputs,
    start: f64,
    model: Option<MillingForceModel>,
    /// `feed_direction` δ (rad): the feed frame turned by δ from `feed_angle`.
    feed_direction: f64,
    /// The inputs given to the model differ from `inputs`.
    dirty: bool,
}

/// MillingForce's part of an FMU state.
#[derive(Debug, Clone)]
pub struct MillingForceState {
    params: Parameters,
    inputs: Inputs,
    start: f64,
    feed_direction: f64,
    model: Option<MillingState>,
}

/// (x, y) of a vector in {O} rotated by `angle` about z (the z component unchanged).
fn turned(v: [f64; 3], angle: f64) -> [f64; 3] {
    if angle == 0.0 {
        return v;
    }
    let (s, c) = angle.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}

impl MillingForce {
    fn model(&mut self) -> Result<&mut MillingForceModel, String> {
        if self.model.is_none() {
            let cutter = self.params.cutter()?;
            let options = ModelOptions {
                start_time: self.start,
                ..ModelOptions::default()
            };
            self.model = Some(MillingForceModel::new(cutter, options).map_err(fmu_names)?);
            self.dirty = true;
        }
        let inputs = self.model_inputs(self.inputs);
        let m = self.model.as_mut().expect("built");
        if self.dirty {
            m.set_inputs(inputs).map_err(fmu_names)?;
            self.dirty = false;
        }
        Ok(m)
    }

    /// The inputs in the turned feed frame: dr and its rate rotated by −δ.
    fn model_inputs(&self, mut inputs: Inputs) -> Inputs {
        inputs.dr = turned(inputs.dr, -self.feed_direction);
        inputs.dr_dot = turned(inputs.dr_dot, -self.feed_direction);
        inputs
    }

    /// The outputs in {O}: the force and its rate rotated back by +δ.
    fn outputs(&mut self) -> Result<Outputs, String> {
        let delta = self.feed_direction;
        let mut out = self.model()?.outputs();
        out.force = turned(out.force, delta);
        out.force_rate = turned(out.force_rate, delta);
        Ok(out)
    }
}

impl CoSimModel for MillingForce {
    type Var = Var;
    const DESCRIPTION: &'static fmi_export::description::ModelDescription<Var> =
        &variables::DESCRIPTION;
    const STATE_MAGIC: &'static [u8; 8] = b"MILLFRCS";
    type State = MillingForceState;

    fn new() -> Self {
        MillingForce {
            params: Parameters::start(),
            inputs: {
                let mut i = Inputs::default();
                let mut p = Parameters::start();
                for v in VARIABLES {
                    if let (Some(s), fmi_export::description::Causality::Input) =
                        (v.start, v.causality)
                    {
                        write(&mut p, &mut i, v.var, &Value::from(s));
                    }
                }
                i
            },
            start: 0.0,
            feed_direction: 0.0,
            model: None,
            dirty: true,
        }
    }

    fn get(&mut self, v: &Variable) -> Result<Value, String> {
        let p = &self.params;
        let r = Value::Real;
        Ok(match v.var {
            Var::dr(i) => r(self.inputs.dr[i]),
            Var::a_p => r(self.inputs.a_p),
            Var::n => r(self.inputs.n),
            Var::f_z => r(self.inputs.f_z),
            Var::feed_direction => r(self.feed_direction),
            Var::F_tool(i) => r(self.outputs()?.force[i]),
            Var::power => r(self.outputs()?.power),
            Var::h_max => r(self.outputs()?.max_chip),
            Var::teeth_in_cut => r(self.outputs()?.teeth_in_cut),
            Var::teeth => Value::Integer(p.teeth),
            Var::D => r(p.diameter),
            Var::helix => r(p.helix),
            Var::pitch => Value::String(p.pitch.clone()),
            Var::immersion => r(p.immersion),
            Var::up_milling => Value::Boolean(p.up_milling),
            Var::feed_angle => r(p.feed_angle),
            Var::K_tc => r(p.coefficients.k_tc),
            Var::K_te => r(p.coefficients.k_te),
            Var::K_rc => r(p.coefficients.k_rc),
            Var::K_re => r(p.coefficients.k_re),
            Var::K_ac => r(p.coefficients.k_ac),
            Var::K_ae => r(p.coefficients.k_ae),
            Var::slices => Value::Integer(p.slices),
            Var::runout_offset => r(p.runout_offset),
            Var::runout_angle => r(p.runout_angle),
        })
    }

    fn check(&self, v: &Variable, value: &Value) -> Result<(), String> {
        let bad = |why: &str| Err(format!("invalid {} = {}: {why}", v.name, show(value)));
        match (v.var, value) {
            (Var::teeth, Value::Integer(x)) if !(1..=MAX_TEETH).contains(x) => {
                bad(&format!("the number of teeth must be in 1..={MAX_TEETH}"))
            }
            (Var::slices, Value::Integer(x)) if !(0..=MAX_SLICES).contains(x) => {
                bad(&format!("must be in 0..={MAX_SLICES} (0: automatic)"))
            }
            (Var::D, Value::Real(x)) if *x <= 0.0 => bad("the diameter must be > 0 (m)"),
            (Var::immersion, Value::Real(x)) if !(*x > 0.0 && *x <= 1.0) => {
                bad("the radial immersion a_e/D must be in (0, 1]")
            }
            (Var::a_p, Value::Real(x)) if *x < 0.0 => bad("the axial depth must be >= 0 (m)"),
            (Var::n, Value::Real(x)) if *x < 0.0 => bad("the spindle speed must be >= 0 (rpm)"),
            (Var::f_z, Value::Real(x)) if *x < 0.0 => bad("the feed per tooth must be >= 0 (m)"),
            (Var::runout_offset, Value::Real(x)) if *x < 0.0 => {
                bad("the runout offset must be >= 0 (m)")
            }
            (Var::pitch, Value::String(s)) => parse_pitch(s).map(|_| ()),
            _ => Ok(()),
        }
    }

    fn set(&mut self, v: &Variable, value: Value) -> Result<(), String> {
        if v.causality == fmi_export::description::Causality::Parameter {
            self.model = None;
        }
        match v.var {
            Var::feed_direction => self.feed_direction = value.real(),
            _ => write(&mut self.params, &mut self.inputs, v.var, &value),
        }
        self.dirty = true;
        Ok(())
    }

    fn check_input_derivative(&self, v: &Variable) -> Result<(), String> {
        match v.var {
            Var::dr(_) => Ok(()),
            _ => Err(format!(
                "{}: input derivatives are taken for dr only (a_p, n, f_z and feed_direction are held over a step)",
                v.name
            )),
        }
    }

    fn set_input_derivative(&mut self, v: &Variable, value: f64) -> Result<(), String> {
        match v.var {
            Var::dr(i) => {
                self.inputs.dr_dot[i] = value;
                self.dirty = true;
                Ok(())
            }
            _ => Err(format!(
                "{}: input derivatives are taken for dr only (a_p, n, f_z and feed_direction are held over a step)",
                v.name
            )),
        }
    }

    fn output_derivative(&mut self, v: &Variable, order: i32) -> Result<f64, String> {
        match (v.var, order) {
            (Var::F_tool(i), 1) => Ok(self.outputs()?.force_rate[i]),
            (Var::F_tool(_), _) => Err(format!(
                "{}: derivative order {order} is not available (maxOutputDerivativeOrder = 1)",
                v.name
            )),
            _ => Err(format!("{} has no output derivative (only F_tool)", v.name)),
        }
    }

    fn setup_experiment(&mut self, _tolerance: Option<f64>, start: f64, _stop: Option<f64>) {
        self.start = start;
        self.model = None;
    }

    fn exit_initialization(&mut self) -> Result<String, String> {
        let teeth = self.params.teeth;
        let m = self.model()?;
        Ok(format!(
            "initialized: {teeth} teeth, {} axial slices, entry {:.1} deg, exit {:.1} deg",
            m.cutter().slices(),
            m.cutter().entry_angle().to_degrees(),
            m.cutter().exit_angle().to_degrees()
        ))
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        let mut next = self.inputs;
        for i in 0..3 {
            next.dr[i] += next.dr_dot[i] * h;
            next.dr_dot[i] = 0.0;
        }
        // Everything that could refuse the step is checked before the model moves (the
        // instance has checked t against its time, and h > 0).
        next.validate().map_err(fmu_names)?;
        let given = self.model_inputs(next);
        let m = self.model()?;
        if !(t + h).is_finite() || t + h < m.time() {
            return Err(format!("cannot step from {t:e} by {h:e} s"));
        }
        m.step_to(t + h).map_err(fmu_names)?;
        m.set_inputs(given).map_err(fmu_names)?;
        self.inputs = next;
        Ok(())
    }

    fn reset(&mut self) {
        *self = <Self as CoSimModel>::new();
    }

    fn get_state(&mut self) -> Result<MillingForceState, String> {
        let model = match self.model.is_some() {
            true => Some(self.model()?.state()),
            false => None,
        };
        Ok(MillingForceState {
            params: self.params.clone(),
            inputs: self.inputs,
            start: self.start,
            feed_direction: self.feed_direction,
            model,
        })
    }

    fn set_state(&mut self, s: &MillingForceState) -> Result<(), String> {
        let mut restored = MillingForce {
            params: s.params.clone(),
            inputs: s.inputs,
            start: s.start,
            feed_direction: s.feed_direction,
            model: None,
            dirty: true,
        };
        if let Some(ms) = &s.model {
            let m = restored.model()?;
            m.restore(ms).map_err(fmu_names)?;
            restored.dirty = false;
        }
        *self = restored;
        Ok(())
    }

    fn serialize(s: &MillingForceState, w: &mut ByteWriter) {
        let p = &s.params;
        w.i32(p.teeth);
        fixed(w, &[p.diameter, p.helix, p.immersion, p.feed_angle]);
        w.str(&p.pitch);
        w.bool(p.up_milling);
        let k = &p.coefficients;
        fixed(w, &[k.k_tc, k.k_te, k.k_rc, k.k_re, k.k_ac, k.k_ae]);
        w.i32(p.slices);
        fixed(w, &[p.runout_offset, p.runout_angle]);
        let i = &s.inputs;
        fixed(
            w,
            &[
                i.dr[0],
                i.dr[1],
                i.dr[2],
                i.dr_dot[0],
                i.dr_dot[1],
                i.dr_dot[2],
                i.a_p,
                i.n,
                i.f_z,
            ],
        );
        w.f64(s.start);
        w.f64(s.feed_direction);
        w.bool(s.model.is_some());
        if let Some(m) = &s.model {
            w.f64s(&m.to_words());
        }
    }

    fn deserialize(r: &mut ByteReader) -> Result<MillingForceState, String> {
        let teeth = r.i32("teeth")?;
        let [diameter, helix, immersion, feed_angle] = r.f64_array::<4>("cutter geometry")?;
        let pitch = r.str("pitch")?;
        let up_milling = r.bool("up_milling")?;
        let [k_tc, k_te, k_rc, k_re, k_ac, k_ae] = r.f64_array::<6>("cutting coefficients")?;
        let slices = r.i32("slices")?;
        let [runout_offset, runout_angle] = r.f64_array::<2>("runout")?;
        let [x, y, z, xd, yd, zd, a_p, n, f_z] = r.f64_array::<9>("inputs")?;
        let start = r.f64("start time")?;
        let feed_direction = r.f64("feed_direction")?;
        let params = Parameters {
            teeth,
            diameter,
            helix,
            pitch,
            immersion,
            up_milling,
            feed_angle,
            coefficients: CuttingCoefficients {
                k_tc,
                k_te,
                k_rc,
                k_re,
                k_ac,
                k_ae,
            },
            slices,
            runout_offset,
            runout_angle,
        };
        let inputs = Inputs {
            dr: [x, y, z],
            dr_dot: [xd, yd, zd],
            a_p,
            n,
            f_z,
        };
        if !start.is_finite() {
            return Err(format!("corrupt FMU state: start time {start}"));
        }
        if !(feed_direction.is_finite() && feed_direction.abs() <= std::f64::consts::TAU) {
            return Err(format!(
                "corrupt FMU state: feed_direction {feed_direction}"
            ));
        }
        inputs
            .validate()
            .map_err(|e| format!("corrupt FMU state: {e}"))?;
        // The cutter must be one these parameters make: checked here, not at the restore.
        let cutter = params
            .cutter()
            .map_err(|e| format!("corrupt FMU state: {e}"))?;
        let model = if r.bool("model built")? {
            let ms = MillingState::from_words(&r.f64s("milling state")?)
                .map_err(|e| format!("corrupt FMU state: {e}"))?;
            ms.validate(&cutter)
                .map_err(|e| format!("corrupt FMU state: {e}"))?;
            Some(ms)
        } else {
            None
        };
        Ok(MillingForceState {
            params,
            inputs,
            start,
            feed_direction,
            model,
        })
    }
}

/// Values of a fixed count, without a length (read back with `f64_array`).
fn fixed(w: &mut ByteWriter, values: &[f64]) {
    for &x in values {
        w.f64(x);
    }
}

fn show(v: &Value) -> String {
    match v {
        Value::Real(x) => format!("{x:e}"),
        Value::Integer(x) => x.to_string(),
        Value::Boolean(b) => b.to_string(),
        Value::String(s) => format!("'{s}'"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmi_export::api;
    use fmi_export::types::*;
    use variables::VarType;

    #[test]
    fn start_values_are_the_model_defaults_of_milling_md() {
        let p = Parameters::start();
        let d = CutterParameters::default();
        assert_eq!(p.teeth as usize, d.teeth);
        assert_eq!(p.diameter, d.diameter);
        assert!((p.helix - d.helix_angle).abs() < 1e-15);
        assert_eq!(p.immersion, d.radial_immersion);
        assert_eq!(p.coefficients, CuttingCoefficients::al7075_t6());
        let m = MillingForce::new();
        assert_eq!(m.inputs.n, 30000.0);
        assert_eq!(m.inputs.f_z, 5e-6);
        assert_eq!(m.inputs.a_p, 0.0);
        assert!(VARIABLES.iter().all(|v| v.ty != VarType::Enumeration));
    }

    #[test]
    fn the_c_api_steps_a_cut_and_reports_forces_and_their_derivatives() {
        let c = api::instantiate_silent::<MillingForce>(c"mf");
        assert!(!c.is_null());
        let vr = |name: &str| variables::by_name(name).unwrap().value_reference;
        unsafe {
            assert_eq!(api::fmi2EnterInitializationMode::<MillingForce>(c), FMI2_OK);
            assert_eq!(api::fmi2ExitInitializationMode::<MillingForce>(c), FMI2_OK);
            let depth = [vr("a_p")];
            assert_eq!(
                api::fmi2SetReal::<MillingForce>(c, depth.as_ptr(), 1, [0.2e-3].as_ptr()),
                FMI2_OK
            );
            let mut t = 0.0;
            for _ in 0..50 {
                assert_eq!(
                    api::fmi2DoStep::<MillingForce>(c, t, 1e-5, FMI2_TRUE),
                    FMI2_OK
                );
                t += 1e-5;
            }
            let f = [vr("F_tool[1]"), vr("F_tool[2]"), vr("F_tool[3]")];
            let mut force = [0.0; 3];
            assert_eq!(
                api::fmi2GetReal::<MillingForce>(c, f.as_ptr(), 3, force.as_mut_ptr()),
                FMI2_OK
            );
            assert!(force.iter().all(|x| x.is_finite()) && force[1].abs() > 0.0);
            let mut rate = [0.0; 3];
            assert_eq!(
                api::fmi2GetRealOutputDerivatives::<MillingForce>(
                    c,
                    f.as_ptr(),
                    3,
                    [1, 1, 1].as_ptr(),
                    rate.as_mut_ptr()
                ),
                FMI2_OK
            );
            assert!(rate.iter().all(|x| x.is_finite()));
            // bad input: a negative depth is refused, nothing changes
            assert_eq!(
                api::fmi2SetReal::<MillingForce>(c, depth.as_ptr(), 1, [-1e-3].as_ptr()),
                FMI2_ERROR
            );
            let mut again = [0.0; 3];
            api::fmi2GetReal::<MillingForce>(c, f.as_ptr(), 3, again.as_mut_ptr());
            assert_eq!(force, again);
            api::fmi2FreeInstance::<MillingForce>(c);
        }
    }
    /// A cut with dr(t) wandering in x and y; `set` gives the parameters and inputs by
    /// name before initialization. The force at every communication point.
    fn cut(set: &[(&str, f64)], steps: usize) -> (MillingForce, Vec<[f64; 3]>) {
        let mut m = MillingForce::new();
        let v = |name: &str| variables::by_name(name).unwrap();
        for (name, x) in set {
            m.set(v(name), Value::Real(*x)).unwrap();
        }
        m.set(v("a_p"), Value::Real(0.2e-3)).unwrap();
        m.exit_initialization().unwrap();
        let mut forces = Vec::new();
        for k in 0..steps {
            let t = k as f64 * 1e-5;
            m.set(v("dr[1]"), Value::Real(2e-7 * (900.0 * t).sin()))
                .unwrap();
            m.set(v("dr[2]"), Value::Real(-1e-7 * (1300.0 * t).cos()))
                .unwrap();
            let f = m.outputs().unwrap().force;
            forces.push(f);
            m.do_step(t, 1e-5).unwrap();
        }
        (m, forces)
    }

    #[test]
    fn a_constant_feed_direction_is_the_cut_at_feed_angle_plus_it() {
        let (_, by_input) = cut(&[("feed_angle", 0.2), ("feed_direction", 0.5)], 300);
        let (_, by_parameter) = cut(&[("feed_angle", 0.7)], 300);
        let peak = by_parameter
            .iter()
            .flatten()
            .fold(0.0f64, |a, x| a.max(x.abs()));
        assert!(peak > 0.1, "the cut makes a force: {peak}");
        for (a, b) in by_input.iter().zip(&by_parameter) {
            for i in 0..3 {
                assert!((a[i] - b[i]).abs() <= 1e-12 * peak, "{a:?} vs {b:?}");
            }
        }
        // and it is not the cut along x
        let (_, along_x) = cut(&[], 300);
        let d = along_x
            .iter()
            .zip(&by_parameter)
            .map(|(a, b)| (a[0] - b[0]).abs());
        assert!(d.fold(0.0, f64::max) > 0.1 * peak);
    }

    #[test]
    fn the_feed_direction_is_in_the_fmu_state_and_its_bytes() {
        let (mut m, _) = cut(&[("feed_direction", -1.1)], 40);
        let state = m.get_state().unwrap();
        let mut w = ByteWriter::new();
        MillingForce::serialize(&state, &mut w);
        let v = variables::by_name("feed_direction").unwrap();
        m.set(v, Value::Real(0.3)).unwrap();
        m.set_state(&state).unwrap();
        assert_eq!(m.get(v).unwrap(), Value::Real(-1.1));
        let bytes = w.into_bytes();
        let back = MillingForce::deserialize(&mut ByteReader::new(&bytes)).unwrap();
        assert_eq!(back.feed_direction, -1.1);
        let mut fresh = MillingForce::new();
        fresh.set_state(&back).unwrap();
        assert_eq!(fresh.outputs().unwrap().force, m.outputs().unwrap().force);
        assert!(
            MillingForce::new()
                .check_input_derivative(v)
                .unwrap_err()
                .contains("feed_direction are held")
        );
    }
}
