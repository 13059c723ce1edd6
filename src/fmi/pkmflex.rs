//! The PkmFlex model behind the generic instance: maps the variables of
//! `modelDescription.xml` to [`MachineParameters`], [`Loads`] and [`Outputs`], builds the
//! [`MachineModel`] and the [`Simulator`] (at `fmi2ExitInitializationMode`, or on the
//! first read of a calculated parameter or output in initialization mode), steps it and
//! serializes its state.
//!
//! `PkmFlex::read` and `PkmFlex::write` match [`Var`] exhaustively: a variable of the
//! XML that is not served here does not compile.
//!
//! Inputs: values set with fmi2SetReal hold until set again; derivatives set with
//! fmi2SetRealInputDerivatives apply to the next fmi2DoStep only, where the input is
//! value + derivative·(t − t_comm); after that step the input holds its value at the end
//! of the step and the derivatives are zero.

use super::bytes::{ByteReader, ByteWriter, StateBytes};
use super::instance::{CoSimModel, Value, check_ramp};
use super::variables::{Causality, VARIABLES, Var, VarType, Variable};
use pkm_core::dynamics::{Loads, MachineModel, MachineParameters, ShapeChoice, TipInertia};
use pkm_core::error::{Error, require_field};
use pkm_core::integrator::StepStats;
use pkm_core::link::shape::Family;
use pkm_core::link::shape_set::{MAX_MODES, ShapeSet};
use pkm_core::simulation::outputs::OUTPUT_VALUES;
use pkm_core::simulation::reference::{COMMAND_VALUES, Command};
use pkm_core::simulation::{Outputs, Simulator, Snapshot, SolverMethod, SolverOptions};

/// Number of Real inputs: the loads F_theta, F_d, F_tool (0..9), then the commanded
/// motion tool.r_cmd, q_cmd.theta, q_cmd.d (9..18).
const INPUTS: usize = 9 + COMMAND_VALUES;
/// Index of the first command input.
const COMMAND: usize = 9;
/// Entries of `link.f_in` / `link.f_out`.
const FREQUENCIES: usize = MAX_MODES;

/// Every parameter value of an instance, as set through the FMI.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The physical parameters (shape choices and tip inertia are resolved from the
    /// fields below when the model is built).
    pub params: MachineParameters,
    /// `shape.out_of_plane` (Integer code, see `choice_items`).
    pub shape_out: i32,
    /// `shape.in_plane`.
    pub shape_in: i32,
    /// `shape.out_of_plane_set`.
    pub out_set: String,
    /// `shape.in_plane_set`.
    pub in_set: String,
    /// `shape.tip_inertia`.
    pub tip: i32,
    /// `shape.J_in`.
    pub j_in: f64,
    /// `shape.J_out`.
    pub j_out: f64,
    /// `solver.rtol`, `solver.atol`, `solver.max_step`.
    pub solver: SolverOptions,
    /// `solver.method`.
    pub method: i32,
}

/// Calculated parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Calculated {
    mass_ratio: f64,
    f_in: [f64; FREQUENCIES],
    f_out: [f64; FREQUENCIES],
}

/// What the model was built from: the configuration and the experiment.
#[derive(Debug, Clone, PartialEq)]
struct BuildKey {
    config: Config,
    tolerance: Option<f64>,
    start: f64,
}

#[derive(Debug, Clone)]
struct Built {
    key: BuildKey,
    sim: Simulator,
    calc: Calculated,
    /// The commanded tooltip position: the initial tooltip (no motion is commanded), the
    /// reference of `tool.deviation`.
    tool_command: [f64; 3],
}

/// Everything of an instance but its built model (what an FMU state keeps besides the
/// simulator snapshot).
#[derive(Debug, Clone)]
struct Core {
    config: Config,
    tolerance: Option<f64>,
    start: f64,
    inputs: [f64; INPUTS],
    derivatives: [f64; INPUTS],
    outputs: Option<Outputs>,
}

impl Core {
    fn key(&self) -> BuildKey {
        BuildKey {
            config: self.config.clone(),
            tolerance: self.tolerance,
            start: self.start,
        }
    }
}

/// The model's part of an FMU state.
#[derive(Debug, Clone)]
pub struct PkmState {
    core: Core,
    snapshot: Option<Snapshot>,
}

/// The PkmFlex model.
#[derive(Debug, Clone)]
pub struct PkmFlex {
    core: Core,
    built: Option<Built>,
    /// Warnings of the linearized method from the last step.
    warnings: Vec<String>,
    /// Switches of `auto` in the last step.
    events: Vec<String>,
    /// Statistics of the last step (for logAll).
    last_stats: StepStats,
    /// The simulator holds the loads of `core.inputs` as its inputs at its current time,
    /// without derivatives: true after a successful `do_step` until any other call that
    /// may change them, their derivatives or the simulator (each sets it false), so that
    /// handing them over again, which would change nothing, can be left out.
    loads_handed: bool,
    /// The same for the command of `core.inputs` (`tool.r_cmd`, `q_cmd.*`).
    command_handed: bool,
}

/// The items of the Integer-coded choices, value k + 1 for item k, as the descriptions in
/// the XML list them. Integer, not Enumeration: libcosim ignores Enumeration variables
/// and ecos registers them under no type, so these could not be set there.
fn choice_items(var: Var) -> Option<&'static [&'static str]> {
    Some(match var {
        Var::shape_out_of_plane => &[
            "recommended",
            "fixed_free",
            "fixed_pinned",
            "fixed_fixed",
            "fixed_mass",
        ],
        Var::shape_in_plane => &[
            "recommended",
            "pinned_free",
            "pinned_pinned",
            "pinned_fixed",
            "pinned_mass",
        ],
        Var::shape_tip_inertia => &["zero", "platform", "explicit"],
        Var::solver_method => &["radau", "linearized", "auto"],
        _ => return None,
    })
}

/// The item of an Integer-coded choice.
fn choice_item(v: &Variable, value: i32) -> Result<&'static str, String> {
    let items = choice_items(v.var).ok_or_else(|| format!("{} is not a choice", v.name))?;
    usize::try_from(value)
        .ok()
        .and_then(|k| k.checked_sub(1))
        .and_then(|k| items.get(k).copied())
        .ok_or_else(|| {
            format!(
                "invalid {} = {value}: must be one of {}",
                v.name,
                items
                    .iter()
                    .enumerate()
                    .map(|(k, i)| format!("{} = {i}", k + 1))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
}

/// The position of an input in `Core::inputs`.
fn input_index(var: Var) -> Option<usize> {
    Some(match var {
        Var::F_theta(i) => i,
        Var::F_d(i) => 3 + i,
        Var::F_tool(i) => 6 + i,
        Var::tool_r_cmd(i) => COMMAND + i,
        Var::q_cmd_theta(i) => COMMAND + 3 + i,
        Var::q_cmd_d(i) => COMMAND + 6 + i,
        _ => return None,
    })
}

fn command(a: &[f64; INPUTS]) -> Command {
    Command::from_array(&a[COMMAND..])
}

fn loads(a: &[f64; INPUTS]) -> Loads {
    Loads {
        f_theta: [a[0], a[1], a[2]],
        f_d: [a[3], a[4], a[5]],
        f_tool: [a[6], a[7], a[8]],
    }
}

fn msg(e: Error) -> String {
    e.to_string()
}

impl Config {
    /// The machine parameters with the shape choices and tip inertia resolved.
    pub fn machine_parameters(&self) -> Result<MachineParameters, String> {
        let mut p = self.params.clone();
        let by = |name: &str| VARIABLES.iter().find(|v| v.name == name).expect("in XML");
        let choice = |name: &str, value: i32, set: &str| -> Result<ShapeChoice, String> {
            if !set.trim().is_empty() {
                return ShapeSet::parse(set)
                    .map(ShapeChoice::Set)
                    .map_err(|e| format!("invalid {name}_set = '{set}': {e}"));
            }
            match choice_item(by(name), value)? {
                "recommended" => Ok(ShapeChoice::Recommended),
                item => Family::parse(item).map(ShapeChoice::Family).map_err(msg),
            }
        };
        p.out_of_plane = choice("shape.out_of_plane", self.shape_out, &self.out_set)?;
        p.in_plane = choice("shape.in_plane", self.shape_in, &self.in_set)?;
        p.tip_inertia = match choice_item(by("shape.tip_inertia"), self.tip)? {
            "zero" => TipInertia::Zero,
            "platform" => TipInertia::Platform,
            "explicit" => TipInertia::Explicit {
                in_plane: self.j_in,
                out_of_plane: self.j_out,
            },
            item => return Err(format!("shape.tip_inertia: item '{item}' is not served")),
        };
        Ok(p)
    }

    /// The solver options with the method resolved.
    pub fn solver_options(&self, tolerance: Option<f64>) -> Result<SolverOptions, String> {
        let by = VARIABLES
            .iter()
            .find(|v| v.name == "solver.method")
            .expect("in XML");
        let method = match choice_item(by, self.method)? {
            "radau" => SolverMethod::Radau,
            "linearized" => SolverMethod::Linearized,
            "auto" => SolverMethod::Auto,
            item => return Err(format!("solver.method: item '{item}' is not served")),
        };
        Ok(SolverOptions {
            method,
            rtol: tolerance.unwrap_or(self.solver.rtol),
            ..self.solver
        })
    }
}

impl PkmFlex {
    /// Reads a variable; outputs and calculated parameters need the built model.
    fn read(&mut self, var: Var) -> Result<Value, String> {
        let c = &self.core.config;
        let p = &c.params;
        let r = Value::Real;
        Ok(match var {
            Var::F_theta(i) => r(self.core.inputs[i]),
            Var::F_d(i) => r(self.core.inputs[3 + i]),
            Var::F_tool(i) => r(self.core.inputs[6 + i]),
            Var::tool_r(i) => r(self.current_outputs()?.tool_r[i]),
            Var::tool_dr(i) => r(self.current_outputs()?.tool_dr[i]),
            Var::tool_deviation(i) => {
                let r_tool = self.current_outputs()?.tool_r[i];
                r(r_tool - self.commanded_tool()?[i])
            }
            Var::tool_r_command(i) => r(self.commanded_tool()?[i]),
            Var::tool_r_cmd(i) => r(self.core.inputs[COMMAND + i]),
            Var::q_cmd_theta(i) => r(self.core.inputs[COMMAND + 3 + i]),
            Var::q_cmd_d(i) => r(self.core.inputs[COMMAND + 6 + i]),
            Var::servo_gravity_grid => r(c.solver.gravity_grid),
            Var::slider_d_max => r(c.solver.slider_max),
            Var::tool_v(i) => r(self.current_outputs()?.tool_v[i]),
            Var::tool_a(i) => r(self.current_outputs()?.tool_a[i]),
            Var::theta(i) => r(self.current_outputs()?.theta[i]),
            Var::d(i) => r(self.current_outputs()?.d[i]),
            Var::theta_dot(i) => r(self.current_outputs()?.theta_dot[i]),
            Var::d_dot(i) => r(self.current_outputs()?.d_dot[i]),
            Var::phi(i) => r(self.current_outputs()?.phi[i]),
            Var::platform_r(i) => r(self.current_outputs()?.platform_r[i]),
            Var::platform_angles(i) => r(self.current_outputs()?.platform_angles[i]),
            Var::energy_total => r(self.current_outputs()?.energy_total),
            Var::energy_kinetic => r(self.current_outputs()?.energy_kinetic),
            Var::energy_potential => r(self.current_outputs()?.energy_potential),
            Var::link_D_outer => r(p.link.d_outer),
            Var::link_D_inner => r(p.link.d_inner),
            Var::link_L => r(p.link.length),
            Var::link_E => r(p.link.youngs_modulus),
            Var::link_rho => r(p.link.density),
            Var::base_R => r(p.geometry.base_radius),
            Var::platform_R => r(p.geometry.platform_radius),
            Var::platform_thickness => r(p.geometry.platform_thickness),
            Var::tool_L => r(p.geometry.tool_length),
            Var::platform_joint_angle(i) => r(p.geometry.joint_angles[i]),
            Var::mass_carriage => r(p.masses.carriage),
            Var::mass_slider => r(p.masses.slider),
            Var::mass_column => r(p.masses.column),
            Var::mass_platform => r(p.masses.platform),
            Var::q0_theta(i) => r(p.q0[i]),
            Var::q0_d(i) => r(p.q0[3 + i]),
            Var::modes => Value::Integer(p.modes as i32),
            Var::shape_out_of_plane => Value::Integer(c.shape_out),
            Var::shape_in_plane => Value::Integer(c.shape_in),
            Var::shape_out_of_plane_set => Value::String(c.out_set.clone()),
            Var::shape_in_plane_set => Value::String(c.in_set.clone()),
            Var::shape_tip_inertia => Value::Integer(c.tip),
            Var::shape_J_in => r(c.j_in),
            Var::shape_J_out => r(c.j_out),
            Var::damping_zeta => r(p.damping_zeta),
            Var::gravity => r(p.gravity),
            Var::servo_enabled => Value::Boolean(p.servo.enabled),
            Var::servo_Kp_theta => r(p.servo.kp_theta),
            Var::servo_Kd_theta => r(p.servo.kd_theta),
            Var::servo_Kp_d => r(p.servo.kp_d),
            Var::servo_Kd_d => r(p.servo.kd_d),
            Var::init_static_equilibrium => Value::Boolean(p.static_equilibrium),
            Var::solver_rtol => r(c.solver.rtol),
            Var::solver_atol => r(c.solver.atol),
            Var::solver_max_step => r(c.solver.max_step),
            Var::solver_max_steps_per_call => {
                Value::Integer(i32::try_from(c.solver.max_steps_per_call).unwrap_or(i32::MAX))
            }
            Var::solver_max_wall_time => r(c.solver.max_wall_time),
            Var::solver_method => Value::Integer(c.method),
            Var::solver_refresh_distance => r(c.solver.linearized.refresh_distance),
            Var::mass_ratio => r(self.built()?.calc.mass_ratio),
            Var::link_f_in(i) => r(self.built()?.calc.f_in[i]),
            Var::link_f_out(i) => r(self.built()?.calc.f_out[i]),
        })
    }

    /// Writes an input or parameter of config `c` / inputs `inputs`.
    fn write(c: &mut Config, inputs: &mut [f64; INPUTS], var: Var, v: &Value) {
        let p = &mut c.params;
        match var {
            Var::F_theta(i) => inputs[i] = v.real(),
            Var::F_d(i) => inputs[3 + i] = v.real(),
            Var::F_tool(i) => inputs[6 + i] = v.real(),
            Var::tool_r_cmd(i) => inputs[COMMAND + i] = v.real(),
            Var::q_cmd_theta(i) => inputs[COMMAND + 3 + i] = v.real(),
            Var::q_cmd_d(i) => inputs[COMMAND + 6 + i] = v.real(),
            Var::servo_gravity_grid => c.solver.gravity_grid = v.real(),
            Var::slider_d_max => c.solver.slider_max = v.real(),
            Var::tool_r_command(_)
            | Var::tool_r(_)
            | Var::tool_dr(_)
            | Var::tool_deviation(_)
            | Var::tool_v(_)
            | Var::tool_a(_)
            | Var::theta(_)
            | Var::d(_)
            | Var::theta_dot(_)
            | Var::d_dot(_)
            | Var::phi(_)
            | Var::platform_r(_)
            | Var::platform_angles(_)
            | Var::energy_total
            | Var::energy_kinetic
            | Var::energy_potential
            | Var::mass_ratio
            | Var::link_f_in(_)
            | Var::link_f_out(_) => {} // refused by the instance (causality)
            Var::link_D_outer => p.link.d_outer = v.real(),
            Var::link_D_inner => p.link.d_inner = v.real(),
            Var::link_L => {
                p.link.length = v.real();
                p.geometry.link_length = v.real();
            }
            Var::link_E => p.link.youngs_modulus = v.real(),
            Var::link_rho => p.link.density = v.real(),
            Var::base_R => p.geometry.base_radius = v.real(),
            Var::platform_R => p.geometry.platform_radius = v.real(),
            Var::platform_thickness => p.geometry.platform_thickness = v.real(),
            Var::tool_L => p.geometry.tool_length = v.real(),
            Var::platform_joint_angle(i) => p.geometry.joint_angles[i] = v.real(),
            Var::mass_carriage => p.masses.carriage = v.real(),
            Var::mass_slider => p.masses.slider = v.real(),
            Var::mass_column => p.masses.column = v.real(),
            Var::mass_platform => p.masses.platform = v.real(),
            Var::q0_theta(i) => p.q0[i] = v.real(),
            Var::q0_d(i) => p.q0[3 + i] = v.real(),
            Var::modes => p.modes = v.int().max(0) as usize,
            Var::shape_out_of_plane => c.shape_out = v.int(),
            Var::shape_in_plane => c.shape_in = v.int(),
            Var::shape_out_of_plane_set => c.out_set = v.string(),
            Var::shape_in_plane_set => c.in_set = v.string(),
            Var::shape_tip_inertia => c.tip = v.int(),
            Var::shape_J_in => c.j_in = v.real(),
            Var::shape_J_out => c.j_out = v.real(),
            Var::damping_zeta => p.damping_zeta = v.real(),
            Var::gravity => p.gravity = v.real(),
            Var::servo_enabled => p.servo.enabled = v.boolean(),
            Var::servo_Kp_theta => p.servo.kp_theta = v.real(),
            Var::servo_Kd_theta => p.servo.kd_theta = v.real(),
            Var::servo_Kp_d => p.servo.kp_d = v.real(),
            Var::servo_Kd_d => p.servo.kd_d = v.real(),
            Var::init_static_equilibrium => p.static_equilibrium = v.boolean(),
            Var::solver_rtol => c.solver.rtol = v.real(),
            Var::solver_atol => c.solver.atol = v.real(),
            Var::solver_max_step => c.solver.max_step = v.real(),
            Var::solver_max_steps_per_call => {
                c.solver.max_steps_per_call = usize::try_from(v.int()).unwrap_or(0)
            }
            Var::solver_max_wall_time => c.solver.max_wall_time = v.real(),
            Var::solver_method => c.method = v.int(),
            Var::solver_refresh_distance => c.solver.linearized.refresh_distance = v.real(),
        }
    }

    /// The configuration of the XML's start values.
    pub fn start_config() -> Config {
        let mut c = Config {
            params: MachineParameters::default(),
            shape_out: 0,
            shape_in: 0,
            out_set: String::new(),
            in_set: String::new(),
            tip: 0,
            j_in: 0.0,
            j_out: 0.0,
            solver: SolverOptions::default(),
            method: 0,
        };
        let mut inputs = [0.0; INPUTS];
        for v in VARIABLES {
            if let Some(s) = v.start {
                Self::write(&mut c, &mut inputs, v.var, &Value::from(s));
            }
        }
        c
    }

    /// Builds model and simulator for the current configuration (if not built yet).
    fn built(&mut self) -> Result<&mut Built, String> {
        if self.built.is_none() {
            self.hand_over_again();
            self.built = Some(build(self.core.key())?);
            self.core.outputs = None;
        }
        Ok(self.built.as_mut().expect("built"))
    }

    /// The simulator.
    pub fn simulator(&mut self) -> Result<&mut Simulator, String> {
        self.hand_over_again();
        Ok(&mut self.built()?.sim)
    }

    /// The commanded tooltip position of `tool.deviation` for the current command: the
    /// initial tooltip while no motion is commanded; otherwise the rigid tooltip of the
    /// commanded pose plus the static offset of t = 0 (`simulation::reference`).
    fn commanded_tool(&mut self) -> Result<[f64; 3], String> {
        let c = command(&self.core.inputs);
        c.validate().map_err(msg)?;
        let b = self.built()?;
        if c.is_zero() {
            return Ok(b.tool_command);
        }
        let reference = b.sim.reference();
        let tool0 = reference.pose.tool0;
        let offset0 = [
            b.tool_command[0] - tool0.x,
            b.tool_command[1] - tool0.y,
            b.tool_command[2] - tool0.z,
        ];
        reference
            .commanded_tool(b.sim.model(), &c, &offset0)
            .map_err(msg)
    }

    /// Loads and command are to be handed to the simulator again before its next use.
    fn hand_over_again(&mut self) {
        self.loads_handed = false;
        self.command_handed = false;
    }

    /// The input `var` (or its derivative) is set: its part of the inputs is no longer the
    /// simulator's.
    fn not_handed(&mut self, var: Var) {
        match input_index(var) {
            Some(k) if k < COMMAND => self.loads_handed = false,
            Some(_) => self.command_handed = false,
            None => self.hand_over_again(),
        }
    }

    /// The outputs at the current time and inputs (computed once per change).
    fn current_outputs(&mut self) -> Result<&Outputs, String> {
        if self.core.outputs.is_none() {
            let i = &self.core.inputs;
            let l = (!self.loads_handed).then(|| loads(i));
            let c = (!self.command_handed).then(|| command(i));
            self.built()?;
            let sim = &mut self.built.as_mut().expect("built").sim;
            if let Some(l) = l {
                sim.set_inputs(l).map_err(msg)?;
            }
            if let Some(c) = c {
                sim.set_command(c).map_err(msg)?;
            }
            // Computed in place, not copied.
            let out = &mut self.core.outputs;
            if let Err(e) = sim.outputs_into(out.get_or_insert_with(Outputs::default)) {
                *out = None;
                return Err(msg(e));
            }
        }
        self.core
            .outputs
            .as_ref()
            .ok_or_else(|| "the outputs are not computed".to_string())
    }
}

fn build(key: BuildKey) -> Result<Built, String> {
    let params = key.config.machine_parameters()?;
    let options = key.config.solver_options(key.tolerance)?;
    let q0 = params.q0;
    // A kinematic failure while building means q0 cannot be assembled: say so.
    let pose = |e: Error| match e {
        Error::Kinematics(m) => format!(
            "the initial pose q0.theta = ({:.6}, {:.6}, {:.6}) rad, q0.d = ({:.6}, {:.6}, {:.6}) m \
             cannot be assembled: {m}",
            q0[0], q0[1], q0[2], q0[3], q0[4], q0[5]
        ),
        other => other.to_string(),
    };
    let model = MachineModel::new(params).map_err(pose)?;
    let hz = |w: Vec<f64>| {
        let mut f = [0.0; FREQUENCIES];
        for (k, x) in w.into_iter().take(FREQUENCIES).enumerate() {
            f[k] = x / (2.0 * std::f64::consts::PI);
        }
        f
    };
    let calc = Calculated {
        mass_ratio: model.params.mass_ratio(),
        f_in: hz(model.shapes.single_in.omegas().map_err(msg)?),
        f_out: hz(model.shapes.single_out.omegas().map_err(msg)?),
    };
    let mut sim = Simulator::new(model, options, key.start).map_err(pose)?;
    let tool_command = sim.outputs().map_err(msg)?.tool_r;
    Ok(Built {
        key,
        sim,
        calc,
        tool_command,
    })
}

impl CoSimModel for PkmFlex {
    type Var = Var;
    const DESCRIPTION: &'static fmi_export::description::ModelDescription<Var> =
        &super::variables::DESCRIPTION;
    const STATE_MAGIC: &'static [u8; 8] = b"PKMFLEXS";
    type State = PkmState;

    fn new() -> Self {
        PkmFlex {
            core: Core {
                config: Self::start_config(),
                tolerance: None,
                start: 0.0,
                inputs: [0.0; INPUTS],
                derivatives: [0.0; INPUTS],
                outputs: None,
            },
            built: None,
            warnings: Vec::new(),
            events: Vec::new(),
            last_stats: StepStats::default(),
            loads_handed: false,
            command_handed: false,
        }
    }

    fn get(&mut self, v: &Variable) -> Result<Value, String> {
        self.read(v.var)
    }

    fn check(&self, v: &Variable, value: &Value) -> Result<(), String> {
        match (v.ty, value) {
            (VarType::Integer, Value::Integer(x)) if choice_items(v.var).is_some() => {
                choice_item(v, *x).map(|_| ())
            }
            (VarType::Integer, Value::Integer(x)) if v.var == Var::modes => {
                if (1..=MAX_MODES as i32).contains(x) {
                    Ok(())
                } else {
                    Err(format!("invalid modes = {x}: must be in 1..={MAX_MODES}"))
                }
            }
            (VarType::String, Value::String(s)) if !s.trim().is_empty() => ShapeSet::parse(s)
                .map(|_| ())
                .map_err(|e| format!("invalid {} = '{s}': {e}", v.name)),
            _ => Ok(()),
        }
    }

    fn set(&mut self, v: &Variable, value: Value) -> Result<(), String> {
        if v.causality == Causality::Input {
            self.not_handed(v.var);
            Self::write(&mut self.core.config, &mut self.core.inputs, v.var, &value);
            self.core.outputs = None;
            return Ok(());
        }
        self.hand_over_again();
        let before = self.core.config.clone();
        Self::write(&mut self.core.config, &mut self.core.inputs, v.var, &value);
        if self.core.config != before {
            self.built = None;
            self.core.outputs = None;
        }
        Ok(())
    }

    fn set_input_derivative(&mut self, v: &Variable, value: f64) -> Result<(), String> {
        let k = input_index(v.var).ok_or_else(|| format!("{} is not an input", v.name))?;
        self.not_handed(v.var);
        self.core.derivatives[k] = value;
        Ok(())
    }

    fn setup_experiment(&mut self, tolerance: Option<f64>, start: f64, _stop: Option<f64>) {
        self.hand_over_again();
        self.core.tolerance = tolerance;
        self.core.start = start;
        self.built = None;
        self.core.outputs = None;
    }

    fn exit_initialization(&mut self) -> Result<String, String> {
        self.hand_over_again();
        let b = self.built()?;
        let m = b.sim.model();
        let o = b.sim.options();
        let method = match o.method {
            SolverMethod::Radau => "1 (radau)",
            SolverMethod::Linearized => "2 (linearized)",
            SolverMethod::Auto => "3 (auto)",
        };
        Ok(format!(
            "initialized: mass_ratio = {:.6}, modes = {}, shape sets in-plane {}, out-of-plane {} \
             ({} independent coordinates); solver.method = {method}, solver.rtol = {:e}, \
             solver.atol = {:e}, solver.max_step = {:e} s, solver.refresh_distance = {:e}",
            m.params.mass_ratio(),
            m.params.modes,
            m.shapes.in_plane_set,
            m.shapes.out_of_plane_set,
            m.dofs(),
            o.rtol,
            o.atol,
            o.max_step,
            o.linearized.refresh_distance
        ))
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        // The inputs at the end of the step stay inside their min/max (nothing moves else).
        if self.core.derivatives.iter().any(|d| *d != 0.0) {
            for v in VARIABLES.iter().filter(|v| v.causality == Causality::Input) {
                if let Some(k) = input_index(v.var)
                    && self.core.derivatives[k] != 0.0
                {
                    check_ramp(v, self.core.inputs[k], self.core.derivatives[k], h)?;
                }
            }
        }
        // After a step with nothing of them set since (`loads_handed`, `command_handed`),
        // the calls below would return at once on the values the simulator holds: left out.
        let (i, di) = (&self.core.inputs, &self.core.derivatives);
        let l = (!self.loads_handed).then(|| (loads(i), loads(di)));
        let c = (!self.command_handed).then(|| (command(i), command(di)));
        let sim = self.simulator()?;
        if let Some((l, d)) = l {
            sim.set_inputs(l).map_err(msg)?;
            sim.set_input_derivatives(d).map_err(msg)?;
        }
        if let Some((c, cd)) = c {
            sim.set_command(c).map_err(msg)?;
            sim.set_command_derivatives(cd).map_err(msg)?;
        }
        let stats: StepStats = sim.step(t, h).map_err(msg)?;
        let warnings = sim.take_warnings();
        let events = sim.take_events();
        let now = sim.inputs();
        let now_command = sim.command().to_array();
        self.core.inputs[..COMMAND].copy_from_slice(&now.to_array());
        self.core.inputs[COMMAND..].copy_from_slice(&now_command);
        self.core.derivatives = [0.0; INPUTS];
        self.core.outputs = None;
        self.warnings = warnings;
        self.events = events;
        self.last_stats = stats;
        self.loads_handed = true;
        self.command_handed = true;
        Ok(())
    }

    fn step_summary(&self, t: f64, h: f64) -> String {
        let stats = &self.last_stats;
        format!(
            "fmi2DoStep({t}, {h}): {} steps ({} rejected), {} rhs evaluations, {} Jacobians",
            stats.steps, stats.rejected, stats.rhs_evals, stats.jac_evals
        )
    }

    fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    fn take_events(&mut self) -> Vec<String> {
        std::mem::take(&mut self.events)
    }

    fn reset(&mut self) {
        *self = <Self as CoSimModel>::new();
    }

    fn get_state(&mut self) -> Result<PkmState, String> {
        Ok(PkmState {
            core: self.core.clone(),
            snapshot: self.built.as_ref().map(|b| b.sim.snapshot()),
        })
    }

    fn set_state(&mut self, s: &PkmState) -> Result<(), String> {
        self.hand_over_again();
        let key = s.core.key();
        let mut built = self.built.take().filter(|b| b.key == key);
        if let Some(snap) = &s.snapshot {
            let mut b = match built {
                Some(b) => b,
                None => build(key)?,
            };
            b.sim.restore(snap).map_err(msg)?;
            built = Some(b);
        } else {
            built = None;
        }
        self.built = built;
        self.core = s.core.clone();
        Ok(())
    }

    fn serialize(s: &PkmState, w: &mut ByteWriter) {
        // Parameters by value reference, so that a state can be checked against (and
        // restored into) a fresh instance.
        let params: Vec<&Variable> = VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Parameter)
            .collect();
        w.len(params.len());
        let mut probe = PkmFlex::new();
        probe.core.config = s.core.config.clone();
        for v in params {
            w.u32(v.value_reference);
            match probe.read(v.var).expect("parameters are readable") {
                Value::Real(x) => {
                    w.u8(0);
                    w.f64(x);
                }
                Value::Integer(x) => {
                    w.u8(1);
                    w.i32(x);
                }
                Value::Boolean(x) => {
                    w.u8(2);
                    w.bool(x);
                }
                Value::String(x) => {
                    w.u8(3);
                    w.str(&x);
                }
            }
        }
        w.bool(s.core.tolerance.is_some());
        w.f64(s.core.tolerance.unwrap_or(0.0));
        w.f64(s.core.start);
        for x in s.core.inputs.iter().chain(&s.core.derivatives) {
            w.f64(*x);
        }
        w.bool(s.snapshot.is_some());
        if let Some(snap) = &s.snapshot {
            snap.write(w);
        }
        w.bool(s.core.outputs.is_some());
        if let Some(o) = &s.core.outputs {
            for x in o.to_array() {
                w.f64(x);
            }
        }
    }

    fn deserialize(r: &mut ByteReader) -> Result<PkmState, String> {
        let params: Vec<&Variable> = VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Parameter)
            .collect();
        let n = r.len("parameter count", 5)?;
        if n != params.len() {
            return Err(format!(
                "incompatible FMU state: {n} parameters, this FMU has {}",
                params.len()
            ));
        }
        let mut config = PkmFlex::start_config();
        let mut inputs = [0.0; INPUTS];
        let model = PkmFlex::new();
        for v in params {
            let vr = r.u32("parameter value reference")?;
            let tag = r.u8("parameter type")?;
            let value = match tag {
                0 => Value::Real(r.f64(v.name)?),
                1 => Value::Integer(r.i32(v.name)?),
                2 => Value::Boolean(r.bool(v.name)?),
                3 => Value::String(r.str(v.name)?),
                t => return Err(format!("corrupt FMU state: parameter type tag {t}")),
            };
            let expected = match v.ty {
                VarType::Real => 0,
                VarType::Integer | VarType::Enumeration => 1,
                VarType::Boolean => 2,
                VarType::String => 3,
            };
            if vr != v.value_reference || tag != expected {
                return Err(format!(
                    "incompatible FMU state: parameter {vr} (type {tag}) where this FMU has {} = {} ({})",
                    v.value_reference,
                    v.name,
                    v.ty.name()
                ));
            }
            model
                .check(v, &value)
                .map_err(|e| format!("FMU state: {e}"))?;
            Self::write(&mut config, &mut inputs, v.var, &value);
        }
        let has_tol = r.bool("tolerance defined")?;
        let tol = r.f64("tolerance")?;
        let start = r.f64("start time")?;
        let mut io = [0.0; 2 * INPUTS];
        for x in &mut io {
            *x = r.f64("inputs")?;
        }
        let snapshot = if r.bool("has snapshot")? {
            Some(Snapshot::read(r)?)
        } else {
            None
        };
        let outputs = if r.bool("has outputs")? {
            let mut a = [0.0; OUTPUT_VALUES];
            for x in &mut a {
                *x = r.f64("outputs")?;
            }
            require_field("outputs", &a, OUTPUT_VALUES).map_err(msg)?;
            Some(Outputs::from_array(&a))
        } else {
            None
        };
        if has_tol && !(tol.is_finite() && tol > 0.0) {
            return Err(format!("corrupt FMU state: tolerance = {tol:e}"));
        }
        require_field("start time", &[start], 1).map_err(msg)?;
        require_field("input derivatives", &io[INPUTS..], INPUTS).map_err(msg)?;
        // The inputs as the set functions would take them: finite, inside min/max.
        for v in VARIABLES.iter().filter(|v| v.causality == Causality::Input) {
            let Some(x) = input_index(v.var).map(|k| io[k]) else {
                continue;
            };
            if !x.is_finite() || v.min.is_some_and(|lo| x < lo) || v.max.is_some_and(|hi| x > hi) {
                return Err(format!(
                    "corrupt FMU state: input {} = {x:e} is not finite or outside its min/max",
                    v.name
                ));
            }
        }
        Ok(PkmState {
            core: Core {
                config,
                tolerance: has_tol.then_some(tol),
                start,
                inputs: io[..INPUTS].try_into().expect("INPUTS"),
                derivatives: io[INPUTS..].try_into().expect("INPUTS"),
                outputs,
            },
            snapshot,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_xml_descriptions_of_the_integer_choices_list_the_items_of_the_code() {
        for v in super::super::variables::VARIABLES {
            let Some(items) = choice_items(v.var) else {
                continue;
            };
            assert_eq!(v.ty, VarType::Integer, "{}", v.name);
            for (k, item) in items.iter().enumerate() {
                let entry = format!("{} = {item}", k + 1);
                assert!(v.description.contains(&entry), "{}: no '{entry}'", v.name);
            }
            let next = format!("{} = ", items.len() + 1);
            assert!(!v.description.contains(&next), "{}: more items", v.name);
            assert!(choice_item(v, 0).is_err() && choice_item(v, items.len() as i32 + 1).is_err());
        }
    }

    use super::super::variables::by_name;

    /// A PkmFlex with `params` set, initialized and stepped `steps` times by 1e-4 s.
    fn running(params: &[(&str, Value)], steps: usize) -> PkmFlex {
        let mut m = PkmFlex::new();
        for (name, value) in params {
            let v = by_name(name).unwrap();
            m.check(v, value).unwrap();
            m.set(v, value.clone()).unwrap();
        }
        m.exit_initialization().unwrap();
        m.set(by_name("F_tool[3]").unwrap(), Value::Real(10.0))
            .unwrap();
        for k in 0..steps {
            m.do_step(k as f64 * 1e-4, 1e-4).unwrap();
        }
        m
    }

    /// `state` through the byte format and into a copy of `m`: the error, if any.
    fn restore(m: &PkmFlex, state: &PkmState) -> Result<(), String> {
        let mut w = ByteWriter::new();
        PkmFlex::serialize(state, &mut w);
        let bytes = w.into_bytes();
        let parsed = PkmFlex::deserialize(&mut ByteReader::new(&bytes))?;
        m.clone().set_state(&parsed)
    }

    const LINEARIZED: (&str, Value) = ("solver.method", Value::Integer(2));
    const RADAU: (&str, Value) = ("solver.method", Value::Integer(1));

    #[test]
    fn a_state_that_parses_but_does_not_fit_is_refused_naming_the_field() {
        type Patch = fn(&mut PkmState);
        let linear: Vec<(&str, Patch)> = vec![
            ("y", |s| {
                s.snapshot.as_mut().unwrap().state.y.pop();
            }),
            ("y[3]", |s| {
                s.snapshot.as_mut().unwrap().state.y[3] = f64::NAN
            }),
            ("inputs[2]", |s| {
                s.snapshot.as_mut().unwrap().inputs[2] = f64::INFINITY
            }),
            ("q_cmd.d[1]", |s| {
                s.snapshot.as_mut().unwrap().command[6] = f64::NAN
            }),
            ("linearized.A", |s| {
                let l = s.snapshot.as_mut().unwrap().linearized.as_mut().unwrap();
                l.stepper.lin.as_mut().unwrap().a.truncate(10);
            }),
            ("linearized.G[5]", |s| {
                let l = s.snapshot.as_mut().unwrap().linearized.as_mut().unwrap();
                l.stepper.lin.as_mut().unwrap().g[5] = f64::NAN;
            }),
            ("linearized.do/dw", |s| {
                let l = s.snapshot.as_mut().unwrap().linearized.as_mut().unwrap();
                let lin = l.stepper.lin.as_mut().unwrap();
                let mut longer = lin.o_w.to_vec();
                longer.push(0.0);
                lin.o_w = longer.into();
            }),
            ("linearized.Φ", |s| {
                let l = s.snapshot.as_mut().unwrap().linearized.as_mut().unwrap();
                l.stepper.propagators[0].phi.pop();
            }),
            ("propagator h", |s| {
                let l = s.snapshot.as_mut().unwrap().linearized.as_mut().unwrap();
                l.stepper.propagators[0].h = -1e-4;
            }),
            ("energy.M*", |s| {
                let l = s.snapshot.as_mut().unwrap().linearized.as_mut().unwrap();
                l.energy.mass.truncate(3);
            }),
            ("energy.q*[0]", |s| {
                let l = s.snapshot.as_mut().unwrap().linearized.as_mut().unwrap();
                l.energy.q[0] = f64::NEG_INFINITY;
            }),
            ("outputs[7]", |s| {
                let mut a = s.core.outputs.unwrap().to_array();
                a[7] = f64::NAN;
                s.core.outputs = Some(Outputs::from_array(&a));
            }),
            ("input F_d[2]", |s| s.core.inputs[4] = 1e300),
            ("input derivatives[0]", |s| s.core.derivatives[0] = f64::NAN),
        ];
        let radau: Vec<(&str, Patch)> = vec![
            ("RadauMemory.cont", |s| {
                s.snapshot.as_mut().unwrap().integrator.cont.pop();
            }),
            ("RadauMemory.h_old", |s| {
                s.snapshot.as_mut().unwrap().integrator.h_old = f64::NAN
            }),
            ("RadauMemory.dim", |s| {
                s.snapshot.as_mut().unwrap().integrator.dim += 1
            }),
        ];
        for (params, patches) in [(vec![LINEARIZED], linear), (vec![], radau)] {
            let mut m = running(&params, 3);
            m.current_outputs().unwrap();
            let good = m.get_state().unwrap();
            restore(&m, &good).unwrap();
            for (field, patch) in patches {
                let mut bad = good.clone();
                patch(&mut bad);
                let e = restore(&m, &bad).expect_err(field);
                assert!(e.contains(field), "{field}: {e}");
            }
        }
    }

    #[test]
    fn truncated_and_length_patched_states_are_refused_or_restored_never_a_panic() {
        for params in [vec![LINEARIZED], vec![]] {
            let mut m = running(&params, 2);
            let state = m.get_state().unwrap();
            let mut w = ByteWriter::new();
            PkmFlex::serialize(&state, &mut w);
            let bytes = w.into_bytes();
            for cut in (0..bytes.len()).step_by(7) {
                assert!(PkmFlex::deserialize(&mut ByteReader::new(&bytes[..cut])).is_err());
            }
            // Every 4-byte window patched to a few lengths: parsed states that are
            // accepted must restore or be refused, the restored model must step.
            let mut accepted = 0;
            for at in (0..bytes.len().saturating_sub(4)).step_by(5) {
                for patch in [0u32, 1, 9, 0xFFFF_FFFF] {
                    let mut b = bytes.clone();
                    b[at..at + 4].copy_from_slice(&patch.to_le_bytes());
                    let Ok(s) = PkmFlex::deserialize(&mut ByteReader::new(&b)) else {
                        continue;
                    };
                    let mut copy = m.clone();
                    if copy.set_state(&s).is_ok() {
                        accepted += 1;
                        if let Ok(t) = copy.simulator().map(|sim| sim.time()) {
                            let _ = copy.do_step(t, 1e-4);
                        }
                    }
                }
            }
            assert!(accepted > 0);
        }
    }

    #[test]
    fn a_huge_entry_of_a_restored_linearisation_is_refused_at_the_step_not_looped_on() {
        let mut m = running(&[LINEARIZED], 2);
        let mut s = m.get_state().unwrap();
        let l = s.snapshot.as_mut().unwrap().linearized.as_mut().unwrap();
        l.stepper.lin.as_mut().unwrap().a[0] = -1e200;
        l.stepper.propagators.clear();
        restore(&m, &s).unwrap();
        m.set_state(&s).unwrap();
        let t = m.simulator().unwrap().time();
        let clock = std::time::Instant::now();
        let e = m.do_step(t, 1e-4).unwrap_err();
        assert!(e.contains("exceeds"), "{e}");
        assert!(clock.elapsed().as_secs_f64() < 2.0);
        assert_eq!(m.simulator().unwrap().time(), t);
    }

    #[test]
    fn a_step_over_its_budget_is_refused_with_the_state_at_its_start() {
        // radau fmi2DoStep(0, 1e300): over the wall-clock budget, then over the steps.
        for (params, what) in [
            (
                ("solver.max_wall_time", Value::Real(0.2)),
                "wall-clock budget",
            ),
            (
                ("solver.max_steps_per_call", Value::Integer(20)),
                "too many steps",
            ),
        ] {
            let mut m = running(&[RADAU, params], 1);
            let before = *m.current_outputs().unwrap();
            let clock = std::time::Instant::now();
            let e = m.do_step(1e-4, 1e300).unwrap_err();
            assert!(e.contains(what), "{e}");
            assert!(clock.elapsed().as_secs_f64() < 5.0);
            assert_eq!(m.simulator().unwrap().time(), 1e-4);
            m.core.outputs = None;
            let after = m.current_outputs().unwrap();
            for (a, b) in before.to_array().iter().zip(after.to_array()) {
                assert!((a - b).abs() <= 1e-9 * a.abs().max(1e-12), "{a} {b}");
            }
        }
    }

    #[test]
    fn a_ramped_input_leaving_its_bounds_refuses_the_step() {
        let mut m = running(&[LINEARIZED], 1);
        let v = by_name("F_d[3]").unwrap();
        m.set_input_derivative(v, 1e300).unwrap();
        let e = m.do_step(1e-4, 1e-4).unwrap_err();
        assert!(e.contains("dF_d[3]/dt = 1e300") && e.contains("1e6"), "{e}");
        assert_eq!(m.simulator().unwrap().time(), 1e-4);
    }

    #[test]
    fn the_cases_of_issue_14_are_refused_quickly_naming_the_variable() {
        let clock = std::time::Instant::now();
        // link.E = 1e100 with linearized: its matrix exponential once never returned.
        let mut m = PkmFlex::new();
        m.set(by_name("link.E").unwrap(), Value::Real(1e100))
            .unwrap();
        m.set(by_name("solver.method").unwrap(), Value::Integer(2))
            .unwrap();
        let e = m.exit_initialization().unwrap_err();
        assert!(e.contains("invalid link.E = 1e100: must be <= 1e13"), "{e}");
        // modes = 6 and an input derivative of 9e18 N/s (a step once took 4-100 s).
        let mut m = running(&[("modes", Value::Integer(6))], 1);
        m.set_input_derivative(by_name("F_d[1]").unwrap(), 9e18)
            .unwrap();
        let e = m.do_step(1e-4, 1e-4).unwrap_err();
        assert!(e.contains("dF_d[1]/dt = 9e18"), "{e}");
        assert!(clock.elapsed().as_secs_f64() < 10.0);
    }

    #[test]
    fn a_non_finite_output_is_refused_where_it_is_read_naming_it() {
        use fmi_export::instance::{Instance, Mode};
        use fmi_export::types::{FMI2_ERROR, fmi2CallbackFunctions};
        let callbacks = fmi2CallbackFunctions {
            logger: None,
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: std::ptr::null_mut(),
        };
        let mut inst = Instance::<PkmFlex>::new("test", callbacks, false);
        let method = by_name("solver.method").unwrap().value_reference;
        inst.set(
            "fmi2SetInteger",
            &[method],
            |_| Some(Value::Integer(2)),
            &[VarType::Integer],
        )
        .unwrap();
        inst.enter_initialization_mode().unwrap();
        inst.exit_initialization_mode().unwrap();
        inst.do_step(0.0, 1e-4).unwrap();
        // A restored energy model that is finite but overflows at the next state.
        let m = inst.model();
        let mut s = m.get_state().unwrap();
        let e = &mut s
            .snapshot
            .as_mut()
            .unwrap()
            .linearized
            .as_mut()
            .unwrap()
            .energy;
        e.potential = f64::MAX;
        e.stiffness.fill(f64::MAX);
        m.set_state(&s).unwrap();
        m.set(by_name("F_tool[1]").unwrap(), Value::Real(100.0))
            .unwrap();
        // The step itself is fine (the state stays finite); the energy cannot be handed
        // out: fmi2Error naming it, and nothing changes (the instance stays usable).
        inst.do_step(1e-4, 1e-4).unwrap();
        let read = |inst: &mut Instance<PkmFlex>, name: &str| {
            let vr = by_name(name).unwrap().value_reference;
            let mut values = Vec::new();
            inst.get("fmi2GetReal", &[vr], &[VarType::Real], |v| values.push(v))
                .map(|()| values)
        };
        assert_eq!(read(&mut inst, "energy.potential"), Err(FMI2_ERROR));
        assert_eq!(inst.mode(), Mode::StepComplete);
        let r = read(&mut inst, "tool.dr[1]").unwrap();
        assert!(matches!(r[..], [Value::Real(x)] if x.is_finite()), "{r:?}");
    }

    #[test]
    fn start_values_are_the_model_defaults() {
        let c = PkmFlex::start_config();
        let p = c.machine_parameters().unwrap();
        assert_eq!(p, MachineParameters::default());
        // The FMU's default method is auto (the library's and pkm simulate's: radau).
        let auto = SolverOptions {
            method: SolverMethod::Auto,
            ..SolverOptions::default()
        };
        assert_eq!(c.solver_options(None).unwrap(), auto);
    }

    #[test]
    fn every_variable_is_readable_after_initialization() {
        let mut m = PkmFlex::new();
        m.exit_initialization().unwrap();
        for v in VARIABLES {
            let x = m.get(v).unwrap();
            if let Value::Real(x) = x {
                assert!(x.is_finite(), "{}", v.name);
            }
        }
        let f = |m: &mut PkmFlex, name: &str| {
            m.read(super::super::variables::by_name(name).unwrap().var)
                .unwrap()
                .real()
        };
        assert!((f(&mut m, "mass_ratio") - 0.3316121508).abs() < 1e-9);
        // fixed-mass:1,2 at r = 0.33 (README: 176.3 Hz and 1340.0 Hz).
        assert!((f(&mut m, "link.f_out[1]") - 176.3).abs() < 0.1);
        assert!((f(&mut m, "link.f_out[2]") - 1340.0).abs() < 0.5);
        assert_eq!(f(&mut m, "link.f_out[3]"), 0.0);
    }
}
