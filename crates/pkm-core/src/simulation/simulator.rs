//! A machine instance that advances in time between communication points: the state
//! (q, u), the inputs (with first-order input
//! derivatives inside a step) and the stiff integrator. `pkm simulate` and the FMU
//! both drive this, so they compute the same thing.
//!
//! Integration variables: y = (q_a − q0, q_f, u_a, u_f). Integrating the deviation of
//! the actuated coordinates from q0 makes the relative tolerance act on the motion,
//! not on the 0.16 m slider heights.

use super::auto::{ActiveMethod, AutoState, SwitchReason, linearization_cost};
use super::linearized::{LinearizedOptions, LinearizedStepper, RangeWarning};
use super::machine_plant::{EnergyModel, MachinePlant, PlantInputs, input_count};
use super::ode::MachineOde;
use super::outputs::KINEMATIC_OUTPUTS;
use super::outputs::Outputs;
use super::reference::{COMMAND_VALUES, Command, CommandSignal, Reference};
use crate::dynamics::model::{Loads, MachineModel, MotionSnapshot, Workspace};
use crate::dynamics::statics::static_deflection;
use crate::error::{Error, Result, require_field};
use crate::integrator::{AbsTol, Radau5, RadauMemory, RadauOptions, StepStats};
use crate::mechanism::{ACTUATED, DependentState};
use crate::numerics;
use serde::{Deserialize, Serialize};
use state_bytes::{ByteReader, ByteWriter, ReadResult, StateBytes};

/// Relative tolerance of the check of `currentCommunicationPoint` against the time.
pub const TIME_TOLERANCE: f64 = 1e-9;

/// Longest radau segment of `auto` between two questions to its controller (s): a
/// long communication step can switch back to the linearized method inside.
pub const AUTO_SEGMENT: f64 = 1e-4;

/// Default anchor spacing of the gravity compensation (m, rad): README "The machine that
/// moves" gives the error of τ_g(q_ref) it leaves.
pub const DEFAULT_GRAVITY_GRID: f64 = 1e-3;
/// Default slider travel: d ∈ [0, 0.3] m (`slider.d_max`) **[choice: Table 1 gives no
/// column height; 0.3 m leaves 0.136 m above q0's 0.164 m]**.
pub const DEFAULT_SLIDER_MAX: f64 = 0.3;

/// Integration method (`solver.method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SolverMethod {
    /// Radau IIA of order 5 with error control: general (the default of the library and
    /// `pkm simulate`).
    #[default]
    Radau,
    /// The fast path for vibration about a slowly moving configuration (issue 6).
    Linearized,
    /// Linearized while it is accurate and cheap, radau otherwise (`simulation::auto`;
    /// the default of the FMU).
    Auto,
}

/// Options of the internal integrator (FMU.md `solver.*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Integration method (`solver.method`).
    pub method: SolverMethod,
    /// Relative tolerance (`solver.rtol`).
    pub rtol: f64,
    /// Absolute tolerance on every integration variable, m, rad, m/s, rad/s
    /// (`solver.atol`).
    pub atol: f64,
    /// Largest internal step (s) (`solver.max_step`).
    pub max_step: f64,
    /// Options of the linearized method.
    pub linearized: LinearizedOptions,
    /// Anchor spacing of the servo's gravity compensation τ_g(q_ref) per actuated
    /// coordinate (m or rad) (`servo.gravity_grid`, `dynamics::servo`).
    pub gravity_grid: f64,
    /// Top of the slider travel (m): a setpoint with d_i above it (or below 0) leaves the
    /// workspace (`slider.d_max`).
    pub slider_max: f64,
    /// Budget of one communication step: step attempts of radau
    /// (`solver.max_steps_per_call`).
    pub max_steps_per_call: usize,
    /// Budget of one communication step: wall-clock time, s (`solver.max_wall_time`).
    pub max_wall_time: f64,
}

/// Default of [`SolverOptions::max_steps_per_call`].
pub const DEFAULT_MAX_STEPS_PER_CALL: usize = 100_000;
/// Default of [`SolverOptions::max_wall_time`] (s).
pub const DEFAULT_MAX_WALL_TIME: f64 = 10.0;

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            method: SolverMethod::Radau,
            rtol: 1e-6,
            atol: 1e-10,
            max_step: 1e-3,
            linearized: LinearizedOptions::default(),
            gravity_grid: DEFAULT_GRAVITY_GRID,
            slider_max: DEFAULT_SLIDER_MAX,
            max_steps_per_call: DEFAULT_MAX_STEPS_PER_CALL,
            max_wall_time: DEFAULT_MAX_WALL_TIME,
        }
    }
}

impl SolverOptions {
    fn radau(&self) -> RadauOptions {
        RadauOptions {
            rtol: self.rtol,
            atol: AbsTol::Scalar(self.atol),
            max_step: self.max_step,
            // A finite-difference Jacobian costs n + 1 right-hand sides: keep it unless
            // Newton contracts slower than 0.1 per iteration (Hairer's advice for
            // expensive Jacobians).
            jac_recompute_theta: 0.1,
            max_steps: self.max_steps_per_call,
            max_wall_time: self.max_wall_time,
            ..RadauOptions::default()
        }
    }
}

/// Inputs over one communication step: value at the step start and first derivative.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InputSignal {
    /// Values at the communication point.
    pub value: Loads,
    /// d/dt of the values (FMI `fmi2SetRealInputDerivatives`, order 1).
    pub derivative: Loads,
    /// Time the values refer to.
    pub t_ref: f64,
}

impl InputSignal {
    /// The loads at time t: value + derivative · (t − t_ref).
    pub fn at(&self, t: f64) -> Loads {
        let dt = t - self.t_ref;
        let lin = |v: [f64; 3], d: [f64; 3]| [v[0] + d[0] * dt, v[1] + d[1] * dt, v[2] + d[2] * dt];
        Loads {
            f_theta: lin(self.value.f_theta, self.derivative.f_theta),
            f_d: lin(self.value.f_d, self.derivative.f_d),
            f_tool: lin(self.value.f_tool, self.derivative.f_tool),
        }
    }
}

/// Everything that evolves: time and integration variables (the dependent coordinates
/// are a function of them, `mechanism::anchors`).
#[derive(Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct MachineState {
    /// Time (s).
    pub t: f64,
    /// y = (q_a − q0, q_f, u_a, u_f).
    pub y: Vec<f64>,
}

/// `clone_from` reuses the allocation of `y` (the backup of every step).
impl Clone for MachineState {
    fn clone(&self) -> Self {
        MachineState {
            t: self.t,
            y: self.y.clone(),
        }
    }

    fn clone_from(&mut self, source: &Self) {
        self.t = source.t;
        self.y.clone_from(&source.y);
    }
}

/// Runs `f` on the machine as a [`MachinePlant`].
fn with_plant<T>(
    model: &MachineModel,
    ws: &mut Workspace,
    reference: Option<&Reference>,
    f: impl FnOnce(&mut MachinePlant<'_>) -> Result<T>,
) -> Result<T> {
    f(&mut MachinePlant::new(model, ws, reference))
}

/// (q_ref − q0, q̇_ref) at the start and at the end of a step.
type SetpointEnds = (
    ([f64; ACTUATED], [f64; ACTUATED]),
    ([f64; ACTUATED], [f64; ACTUATED]),
);

/// A simulator snapshot (FMU state): the machine state, inputs and integrator memory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Evolving state.
    pub state: MachineState,
    /// Input values at the last communication point.
    pub inputs: [f64; 9],
    /// Integrator memory.
    pub integrator: RadauMemory,
    /// State of the linearized method (None for radau).
    pub linearized: Option<LinearState>,
    /// Commanded motion at the last communication point (tool.r_cmd, q_cmd).
    pub command: [f64; COMMAND_VALUES],
    /// Whether a motion has been commanded since the start (the linearized method then
    /// takes the setpoints as inputs).
    pub tracking: bool,
    /// `solver.method = auto`: the active method, why, and the controller's measurements.
    pub auto: Option<AutoState>,
}

/// FMU-state bytes of a snapshot; [`Snapshot::validate`] checks it against the model.
impl StateBytes for Snapshot {
    fn write(&self, w: &mut ByteWriter) {
        let st = &self.state;
        w.f64(st.t);
        w.f64s(&st.y);
        for x in &self.inputs {
            w.f64(*x);
        }
        self.integrator.write(w);
        self.linearized.write(w);
        for x in &self.command {
            w.f64(*x);
        }
        w.bool(self.tracking);
        self.auto.write(w);
    }

    fn read(r: &mut ByteReader) -> ReadResult<Self> {
        let s = Snapshot {
            state: MachineState {
                t: r.f64("time")?,
                y: r.f64s("integration variables")?,
            },
            inputs: r.f64_array::<9>("snapshot inputs")?,
            integrator: RadauMemory::read(r)?,
            linearized: Option::<LinearState>::read(r)?,
            command: r.f64_array::<COMMAND_VALUES>("commanded motion")?,
            tracking: r.bool("tracking")?,
            auto: Option::<AutoState>::read(r)?,
        };
        if let Some(a) = &s.auto
            && (a.active == ActiveMethod::Linearized) != s.linearized.is_some()
        {
            return Err(
                "corrupt FMU state: auto's active method and the linearized state disagree".into(),
            );
        }
        Ok(s)
    }
}

impl Snapshot {
    /// Checks a snapshot against the model it is restored into: every length, every
    /// value finite, the linearized method's parts of the plant's sizes (the integrator memory is checked by [`Radau5::restore`]).
    /// Messages name the field.
    pub fn validate(&self, model: &MachineModel) -> Result<()> {
        let n = model.dofs();
        let st = &self.state;
        require_field("time", &[st.t], 1)?;
        require_field("y", &st.y, 2 * n)?;
        require_field("inputs", &self.inputs, 9)?;
        Command::from_array(&self.command).validate()?;
        if let Some(l) = &self.linearized {
            let m = input_count(self.tracking);
            l.stepper.validate(2 * n, m, KINEMATIC_OUTPUTS)?;
            l.energy.validate(n)?;
        }
        Ok(())
    }
}

/// The linearized method's stepper and the energy model of its linearisation point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearState {
    /// Linearisation, propagators and counters.
    pub stepper: LinearizedStepper,
    /// Quadratic energies about the linearisation point.
    pub energy: EnergyModel,
    /// The stepper's linearisation count the energy model belongs to.
    pub energy_of: u64,
}

/// FMU-state bytes of the linearized method's state (format version 2).
impl StateBytes for LinearState {
    fn write(&self, w: &mut ByteWriter) {
        self.stepper.write(w);
        self.energy.write(w);
        w.u64(self.energy_of);
    }

    fn read(r: &mut ByteReader) -> ReadResult<Self> {
        Ok(LinearState {
            stepper: LinearizedStepper::read(r)?,
            energy: EnergyModel::read(r)?,
            energy_of: r.u64("energy model count")?,
        })
    }
}

/// A machine that steps in time.
#[derive(Debug, Clone)]
pub struct Simulator {
    model: MachineModel,
    ws: Workspace,
    /// The pose of the last evaluation (an output of the kinematics, never a start).
    dep: DependentState,
    integrator: Radau5,
    state: MachineState,
    inputs: InputSignal,
    options: SolverOptions,
    linear: Option<LinearState>,
    warnings: Vec<String>,
    events: Vec<String>,
    auto: Option<AutoState>,
    reference: Reference,
    command: CommandSignal,
    tracking: bool,
    /// Scratch of a step: the state at its start (read only to undo a failed step).
    backup: MachineState,
    /// Scratch of a radau step: the integrator's memory at its start (likewise).
    radau_backup: RadauMemory,
}

/// Whether two loads are the same to the bit (a −0 is not a +0).
fn same_bits(a: &Loads, b: &Loads) -> bool {
    numerics::same_bits(&a.to_array(), &b.to_array())
}

impl Simulator {
    /// A simulator at t = `t0`, at q0 with the links undeformed or at their static
    /// deflection (`params.static_equilibrium`), at rest.
    pub fn new(model: MachineModel, options: SolverOptions, t0: f64) -> Result<Self> {
        let n = model.dofs();
        let qf = if model.params.static_equilibrium {
            static_deflection(&model)?
        } else {
            vec![0.0; n - ACTUATED]
        };
        let q = model.configuration(&qf);
        let mut ws = model.workspace();
        let dep = model.pose(&q, &mut ws)?;
        model.rigid_pose(&q, &mut ws)?;
        let mut y = vec![0.0; 2 * n];
        y[ACTUATED..n].copy_from_slice(&qf);
        let integrator = Radau5::new(2 * n, options.radau())?;
        let reference = Reference::new(&model, options.gravity_grid, options.slider_max)?;
        Ok(Simulator {
            reference,
            command: CommandSignal {
                t_ref: t0,
                ..CommandSignal::default()
            },
            tracking: false,
            ws,
            dep,
            model,
            integrator,
            backup: MachineState {
                t: t0,
                y: y.clone(),
            },
            radau_backup: RadauMemory::default(),
            state: MachineState { t: t0, y },
            inputs: InputSignal {
                t_ref: t0,
                ..InputSignal::default()
            },
            options,
            linear: None,
            warnings: Vec::new(),
            events: Vec::new(),
            auto: (options.method == SolverMethod::Auto).then(|| AutoState::new(t0)),
        })
        .and_then(|mut sim| {
            if options.method != SolverMethod::Radau {
                options.linearized.validate()?;
                sim.linear = Some(sim.linearize()?);
            }
            Ok(sim)
        })
    }

    /// A fresh linearisation at the current state and inputs.
    fn linearize(&mut self) -> Result<LinearState> {
        let mut stepper = LinearizedStepper::new(self.options.linearized)?;
        let t = self.state.t;
        let w = self.plant_inputs(t)?;
        let y = &self.state.y;
        let reference = self.tracking.then_some(&self.reference);
        with_plant(&self.model, &mut self.ws, reference, |plant| {
            stepper.linearize(plant, y, &w)
        })?;
        let energy = self.energy_model(&stepper)?;
        Ok(LinearState {
            energy_of: stepper.stats.linearizations,
            energy,
            stepper,
        })
    }

    /// The energy model of a stepper's linearisation point.
    fn energy_model(&self, stepper: &LinearizedStepper) -> Result<EnergyModel> {
        let lin = stepper
            .lin
            .as_ref()
            .ok_or_else(|| Error::Integrator("linearized: no linearisation".into()))?;
        let n = self.model.dofs();
        let mut q = lin.y[..n].to_vec();
        for (qk, q0) in q.iter_mut().zip(&self.model.params.q0) {
            *qk += q0;
        }
        // ∂u̇/∂q: rows n..2n, columns 0..n of ∂F/∂y (2n × 2n, column-major).
        let accel_q: Vec<f64> = (0..n)
            .flat_map(|c| (0..n).map(move |r| (r, c)))
            .map(|(r, c)| lin.a[(n + r) + 2 * n * c])
            .collect();
        EnergyModel::at(&self.model, &q, &accel_q)
    }

    /// q_ref − q0 and q̇_ref of the commanded motion at time t (None while no motion was
    /// ever commanded), with the gravity compensation's anchor moved to them.
    fn reference_at(&mut self, t: f64) -> Result<Option<([f64; ACTUATED], [f64; ACTUATED])>> {
        if !self.tracking {
            return Ok(None);
        }
        let (dq, qd) =
            self.reference
                .joints(&self.model, &self.command.at(t), &self.command.derivative)?;
        self.reference.refresh(&self.model, &dq)?;
        Ok(Some((dq, qd)))
    }

    /// The inputs of the linearized plant at t: the loads, then (with a commanded motion)
    /// q_ref − q0 and q̇_ref.
    fn plant_inputs(&mut self, t: f64) -> Result<PlantInputs> {
        let loads = self.inputs.at(t);
        Ok(match self.reference_at(t)? {
            Some((dq, qd)) => PlantInputs::with_setpoints(&loads, &dq, &qd),
            None => PlantInputs::loads(&loads),
        })
    }

    /// Sets the commanded motion (at the current time): offsets of the tool position and
    /// of the joint setpoints; their derivatives are reset to zero. A setpoint outside
    /// the workspace is refused (error, nothing changed).
    pub fn set_command(&mut self, command: Command) -> Result<()> {
        // The command it holds already (checked when it was set): nothing to do.
        if command == self.command.value
            && self.command.derivative.is_zero()
            && self.command.t_ref == self.state.t
        {
            return Ok(());
        }
        command.validate()?;
        self.reference
            .joints(&self.model, &command, &Command::default())?;
        let signal = CommandSignal {
            value: command,
            derivative: Command::default(),
            t_ref: self.state.t,
        };
        self.command_with_tracking(signal)
    }

    /// Sets the first derivatives of the commanded motion for the next step (velocity
    /// feed-forward).
    pub fn set_command_derivatives(&mut self, derivative: Command) -> Result<()> {
        // The derivatives it holds already, and no tracking to start: nothing to do.
        if derivative == self.command.derivative
            && self.command.t_ref == self.state.t
            && (self.tracking || self.command.is_zero())
        {
            return Ok(());
        }
        derivative.validate()?;
        let signal = CommandSignal {
            derivative,
            t_ref: self.state.t,
            ..self.command
        };
        self.command_with_tracking(signal)
    }

    /// Takes `signal` as the command, starting the tracking it may need; if that fails
    /// (the linearisation at the new setpoints), the command is as before.
    fn command_with_tracking(&mut self, signal: CommandSignal) -> Result<()> {
        let previous = std::mem::replace(&mut self.command, signal);
        let result = self.start_tracking();
        if result.is_err() {
            self.command = previous;
        }
        result
    }

    /// The first nonzero command switches the linearized method to the setpoint inputs.
    fn start_tracking(&mut self) -> Result<()> {
        if self.tracking || self.command.is_zero() {
            return Ok(());
        }
        self.tracking = true;
        // The setpoints become inputs of the linear model: linearise again now, so that
        // the outputs (and the FMU state) are those of the tracking model from here on.
        if self.linear.is_some() {
            match self.linearize() {
                Ok(lin) => self.linear = Some(lin),
                Err(e) => {
                    self.tracking = false;
                    return Err(e);
                }
            }
        }
        Ok(())
    }

    /// Current command values.
    pub fn command(&self) -> Command {
        self.command.value
    }

    /// The servo reference (IK of the tool command, gravity compensation).
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// Whether a motion has been commanded.
    pub fn is_tracking(&self) -> bool {
        self.tracking
    }

    /// Warnings of the linearized method's residual indicator since the last call.
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// Switches of `auto` since the last call (for logEvents).
    pub fn take_events(&mut self) -> Vec<String> {
        std::mem::take(&mut self.events)
    }

    /// `auto`'s controller (None for the other methods).
    pub fn auto_state(&self) -> Option<&AutoState> {
        self.auto.as_ref()
    }

    /// Counters of the linearized method (None for radau).
    pub fn linearized_stats(&self) -> Option<super::linearized::LinearizedStats> {
        self.linear.as_ref().map(|l| l.stepper.stats)
    }

    /// The model.
    pub fn model(&self) -> &MachineModel {
        &self.model
    }

    /// Current time.
    pub fn time(&self) -> f64 {
        self.state.t
    }

    /// Solver options.
    pub fn options(&self) -> SolverOptions {
        self.options
    }

    /// Cumulative integrator statistics.
    pub fn stats(&self) -> StepStats {
        self.integrator.stats()
    }

    /// Sets the input values (at the current time); derivatives are reset to zero.
    pub fn set_inputs(&mut self, loads: Loads) -> Result<()> {
        // The values it holds already (checked when they were set), bit for bit, with no
        // derivative: nothing to do.
        if same_bits(&loads, &self.inputs.value)
            && same_bits(&self.inputs.derivative, &Loads::default())
            && self.inputs.t_ref == self.state.t
        {
            return Ok(());
        }
        loads.validate()?;
        self.inputs = InputSignal {
            value: loads,
            derivative: Loads::default(),
            t_ref: self.state.t,
        };
        Ok(())
    }

    /// Sets the first derivatives of the inputs for the next step.
    pub fn set_input_derivatives(&mut self, derivative: Loads) -> Result<()> {
        if same_bits(&derivative, &self.inputs.derivative) && self.inputs.t_ref == self.state.t {
            return Ok(());
        }
        derivative.validate()?;
        self.inputs.derivative = derivative;
        self.inputs.t_ref = self.state.t;
        Ok(())
    }

    /// Current input values.
    pub fn inputs(&self) -> Loads {
        self.inputs.value
    }

    /// Advances from the communication point `t_comm` (which must equal the current time
    /// within [`TIME_TOLERANCE`]) to `t_comm + h`; time is taken from the caller, never
    /// accumulated. On failure the state is unchanged.
    pub fn step(&mut self, t_comm: f64, h: f64) -> Result<StepStats> {
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::parameter(
                "communicationStepSize",
                h,
                "must be finite and > 0",
            ));
        }
        let tol = TIME_TOLERANCE * self.state.t.abs().max(1.0);
        if !t_comm.is_finite() || (t_comm - self.state.t).abs() > tol {
            return Err(Error::parameter(
                "currentCommunicationPoint",
                t_comm,
                format!("differs from the instance time {}", self.state.t),
            ));
        }
        self.state.t = t_comm;
        let t_end = t_comm + h;
        self.inputs.t_ref = t_comm;
        let ends = self.setpoint_ends(t_end)?;
        if self.auto.is_some() {
            return self.step_auto(t_comm, h, ends);
        }
        if self.linear.is_some() {
            return self.step_linearized(t_comm, h, ends);
        }
        // The state and the integrator's memory at the start, for a failed step, in
        // buffers kept between steps.
        self.backup.clone_from(&self.state);
        self.integrator.memory_into(&mut self.radau_backup);
        match self.radau_to(t_end) {
            Ok(stats) => {
                self.end_step(t_end);
                Ok(stats)
            }
            Err(e) => {
                self.state.clone_from(&self.backup);
                self.integrator.restore(&self.radau_backup)?;
                Err(e)
            }
        }
    }

    /// Moves the command reference to the current time and checks that the setpoints at
    /// both ends of the step to `t_end` lie in the workspace.
    fn setpoint_ends(&mut self, t_end: f64) -> Result<Option<SetpointEnds>> {
        let t = self.state.t;
        self.command.value = self.command.at(t);
        self.command.t_ref = t;
        Ok(match self.reference_at(t)? {
            Some(start) => {
                let end = self.reference.joints(
                    &self.model,
                    &self.command.at(t_end),
                    &self.command.derivative,
                )?;
                Some((start, end))
            }
            None => None,
        })
    }

    /// Radau from the current time to `t_end` (the state is left where it failed).
    fn radau_to(&mut self, t_end: f64) -> Result<StepStats> {
        let mut ode = if self.tracking {
            MachineOde::tracking(
                &self.model,
                &mut self.ws,
                &mut self.dep,
                &self.inputs,
                &self.reference,
                &self.command,
            )
        } else {
            MachineOde::new(&self.model, &mut self.ws, &mut self.dep, &self.inputs)
        };
        let mut t = self.state.t;
        let stats = self
            .integrator
            .integrate(&mut ode, &mut t, &mut self.state.y, t_end)?;
        self.state.t = t_end;
        Ok(stats)
    }

    /// After a step to `t_end`: inputs and commands keep their values there; their
    /// derivatives applied to this step only.
    fn end_step(&mut self, t_end: f64) {
        self.state.t = t_end;
        self.inputs.value = self.inputs.at(t_end);
        self.inputs.derivative = Loads::default();
        self.inputs.t_ref = t_end;
        self.end_command(t_end);
    }

    /// Right-hand sides of one linearisation of the plant.
    fn linearization_cost(&self) -> f64 {
        let m = if self.tracking {
            super::machine_plant::TRACKING_INPUTS
        } else {
            9
        };
        linearization_cost(self.state.y.len(), m)
    }

    /// The configuration coordinates of y.
    fn configuration(&self) -> &[f64] {
        &self.state.y[..self.model.dofs()]
    }

    /// Records a switch of `auto` at the current time and says so in the events.
    fn switch_to(&mut self, active: ActiveMethod, reason: SwitchReason) {
        let t = self.state.t;
        let q = self.configuration().to_vec();
        let auto = self.auto.as_mut().expect("auto");
        let why = match reason {
            SwitchReason::Refresh if auto.radau_rate.is_nan() => format!(
                "re-linearisations every {:.3e} s, fewer than {} steps apart",
                auto.refresh_interval.min(t - auto.last_linearization),
                super::linearized::MIN_STEPS_PER_LINEARIZATION
            ),
            SwitchReason::Refresh => format!(
                "re-linearisations every {:.3e} s cost more than radau ({:.3e} right-hand sides per s)",
                auto.refresh_interval.min(t - auto.last_linearization),
                auto.radau_rate
            ),
            SwitchReason::Residual => {
                "the validity indicator found the affine model off by more than a percent".into()
            }
            SwitchReason::Settled => format!(
                "the configuration stayed within solver.refresh_distance = {:e} since t = {:.6} s",
                self.options.linearized.refresh_distance, auto.settle_t
            ),
            SwitchReason::Start => "start".into(),
        };
        auto.switch(active, reason, t, &q);
        let name = match active {
            ActiveMethod::Radau => "radau",
            ActiveMethod::Linearized => "linearized",
        };
        self.events.push(format!(
            "t = {t:.9} s: solver.method = auto switches to {name}: {why}"
        ));
    }

    /// One step of `auto`: the linearized propagator while it is cheap and accurate,
    /// radau otherwise, switching inside the step where the controller says so. On
    /// failure everything is as before the step.
    fn step_auto(&mut self, t_comm: f64, h: f64, ends: Option<SetpointEnds>) -> Result<StepStats> {
        self.backup.clone_from(&self.state);
        let before = (
            self.auto.clone(),
            self.linear.is_some(),
            self.inputs,
            self.command,
            self.events.len(),
        );
        // Radau's memory is copied only by a step that is about to use radau.
        let mut memory = None;
        let result = self.auto_advance(t_comm + h, ends, &mut memory);
        if result.is_err() {
            self.state.clone_from(&self.backup);
            if let Some(m) = memory {
                self.integrator.restore(&m)?;
            }
            self.auto = before.0;
            if !before.1 {
                self.linear = None;
            }
            self.inputs = before.2;
            self.command = before.3;
            self.events.truncate(before.4);
        }
        result
    }

    fn auto_advance(
        &mut self,
        t_end: f64,
        ends: Option<SetpointEnds>,
        memory: &mut Option<RadauMemory>,
    ) -> Result<StepStats> {
        let c_lin = self.linearization_cost();
        let h = t_end - self.state.t;
        let active = self.auto.as_ref().expect("auto").active;
        if active == ActiveMethod::Linearized {
            let refresh_due = self
                .linear
                .as_ref()
                .is_none_or(|l| l.stepper.needs_refresh(&self.state.y, self.model.dofs()));
            let auto = self.auto.as_ref().expect("auto");
            if refresh_due && auto.radau_is_cheaper(self.state.t, h, c_lin) {
                *memory = Some(self.integrator.memory());
                self.linear = None;
                self.integrator.reset();
                self.switch_to(ActiveMethod::Radau, SwitchReason::Refresh);
            } else {
                let count = self
                    .linear
                    .as_ref()
                    .map_or(0, |l| l.stepper.stats.linearizations);
                let t = self.state.t;
                let warning = self.linear_step(h, ends, false)?;
                let lin = self.linear.as_ref().expect("linear");
                if lin.stepper.stats.linearizations != count {
                    self.auto.as_mut().expect("auto").linearized_at(t);
                }
                self.end_step(t_end);
                if matches!(warning, Some(RangeWarning::Residual { .. })) {
                    *memory = Some(self.integrator.memory());
                    self.linear = None;
                    self.integrator.reset();
                    self.switch_to(ActiveMethod::Radau, SwitchReason::Residual);
                }
                return Ok(StepStats {
                    steps: 1,
                    accepted: 1,
                    ..StepStats::default()
                });
            }
        }
        // Radau in segments of at most AUTO_SEGMENT, the controller asked after each.
        if memory.is_none() {
            *memory = Some(self.integrator.memory());
        }
        let segments = (h / AUTO_SEGMENT).ceil().max(1.0);
        let t0 = self.state.t;
        let mut stats = StepStats::default();
        for k in 1..=segments as usize {
            let t_seg = if k == segments as usize {
                t_end
            } else {
                t0 + h * k as f64 / segments
            };
            let (ta, rhs0) = (self.state.t, self.integrator.stats().rhs_evals);
            stats.add(&self.radau_to(t_seg)?);
            let rhs = (self.integrator.stats().rhs_evals - rhs0) as f64;
            let q = self.configuration().to_vec();
            let refresh = self.options.linearized.refresh_distance;
            let settled = self.auto.as_mut().expect("auto").radau_segment(
                t_seg - ta,
                rhs,
                t_seg,
                &q,
                refresh,
                c_lin,
            );
            if settled {
                // The rest of the step with the linearized method, linearised here.
                self.inputs.value = self.inputs.at(t_seg);
                self.inputs.t_ref = t_seg;
                let ends = self.setpoint_ends(t_end)?;
                self.linear = Some(self.linearize()?);
                self.switch_to(ActiveMethod::Linearized, SwitchReason::Settled);
                if t_seg < t_end {
                    self.linear_step(t_end - t_seg, ends, false)?;
                    stats.steps += 1;
                    stats.accepted += 1;
                }
                break;
            }
        }
        self.end_step(t_end);
        Ok(stats)
    }

    /// One step of the linearized method. On failure the machine state is unchanged;
    /// the stepper may keep a linearisation it made during the attempt (any
    /// linearisation is valid at any state, it only sets the accuracy).
    fn step_linearized(
        &mut self,
        t_comm: f64,
        h: f64,
        ends: Option<SetpointEnds>,
    ) -> Result<StepStats> {
        // The state at the start, for a failed step, in a buffer kept between steps.
        self.backup.clone_from(&self.state);
        let result = self.linear_step(h, ends, true);
        match result {
            Ok(_) => {
                self.end_step(t_comm + h);
                Ok(StepStats {
                    steps: 1,
                    accepted: 1,
                    ..StepStats::default()
                })
            }
            Err(e) => {
                self.state.clone_from(&self.backup);
                Err(e)
            }
        }
    }

    /// The linearized method over h from the current state; `warn`: its indicator's
    /// warnings go to [`Simulator::take_warnings`] (`auto` acts on them instead).
    fn linear_step(
        &mut self,
        h: f64,
        ends: Option<SetpointEnds>,
        warn: bool,
    ) -> Result<Option<RangeWarning>> {
        let lin = self.linear.as_mut().expect("linearized method");
        let (value, derivative) = (&self.inputs.value, &self.inputs.derivative);
        // The setpoints as inputs, ramped linearly between their values at both ends.
        let (w, wd) = match ends {
            Some(((dq0, qd0), (dq1, qd1))) => {
                let slope = |b: [f64; ACTUATED], a: [f64; ACTUATED]| {
                    std::array::from_fn(|k| (b[k] - a[k]) / h)
                };
                (
                    PlantInputs::with_setpoints(value, &dq0, &qd0),
                    PlantInputs::with_setpoints(derivative, &slope(dq1, dq0), &slope(qd1, qd0)),
                )
            }
            None => (PlantInputs::loads(value), PlantInputs::loads(derivative)),
        };
        let y = &mut self.state.y;
        let reference = self.tracking.then_some(&self.reference);
        let warning = with_plant(&self.model, &mut self.ws, reference, |plant| {
            lin.stepper.step(plant, y, &w, &wd, h)
        })?;
        if warn && let Some(warning) = &warning {
            self.warnings.push(warning.to_string());
        }
        if lin.energy_of != lin.stepper.stats.linearizations {
            let count = lin.stepper.stats.linearizations;
            let energy = self.energy_model(&self.linear.as_ref().expect("linear").stepper)?;
            let lin = self.linear.as_mut().expect("linear");
            lin.energy = energy;
            lin.energy_of = count;
        }
        Ok(warning)
    }

    /// After a step: the command holds its value at the end, its derivatives are zero.
    fn end_command(&mut self, t_end: f64) {
        self.command.value = self.command.at(t_end);
        self.command.derivative = Command::default();
        self.command.t_ref = t_end;
    }

    /// Sets the independent coordinates q and speeds u (solving the kinematics and
    /// forgetting the integrator history).
    pub fn set_coordinates(&mut self, q: &[f64], u: &[f64]) -> Result<()> {
        let n = self.model.dofs();
        if q.len() != n || u.len() != n {
            return Err(Error::parameter(
                "coordinates",
                format!("{} and {} values", q.len(), u.len()),
                format!("need {n} each"),
            ));
        }
        self.dep = self.model.pose(q, &mut self.ws)?;
        self.model.rigid_pose(q, &mut self.ws)?;
        for k in 0..n {
            self.state.y[k] = q[k]
                - if k < ACTUATED {
                    self.model.params.q0[k]
                } else {
                    0.0
                };
            self.state.y[n + k] = u[k];
        }
        self.integrator.reset();
        if self.linear.is_some() {
            self.linear = Some(self.linearize()?);
        }
        Ok(())
    }

    /// Forgets the integrator's step-size history (after a discontinuity of the inputs).
    pub fn reset_integrator(&mut self) {
        self.integrator.reset();
    }

    /// Independent coordinates q and speeds u.
    pub fn coordinates(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.model.dofs();
        let mut q = vec![0.0; n];
        self.model
            .configuration_from_state(&self.state.y[..n], &mut q);
        (q, self.state.y[n..].to_vec())
    }

    /// All outputs of FMU.md at the current time (with the linearized method: its
    /// affine output map and quadratic energies).
    pub fn outputs(&mut self) -> Result<Outputs> {
        let mut out = Outputs::default();
        self.outputs_into(&mut out)?;
        Ok(out)
    }

    /// [`Simulator::outputs`] written into `out` (unchanged on an error).
    pub fn outputs_into(&mut self, out: &mut Outputs) -> Result<()> {
        let t = self.state.t;
        let w = self.plant_inputs(t)?;
        if let Some(lin) = &self.linear {
            let mut v = [0.0; KINEMATIC_OUTPUTS];
            lin.stepper.outputs(&self.state.y, &w, &mut v)?;
            // q = y[..n] + (q0, 0) on the stack.
            let n = self.model.dofs();
            let (ke, pe) = numerics::scratch::with_zeros(n, |q| {
                self.model.configuration_from_state(&self.state.y[..n], q);
                lin.energy.energies(q, &self.state.y[n..])
            });
            out.set_kinematic(&v, ke, pe);
            return Ok(());
        }
        let (q, u) = self.coordinates();
        let n = self.model.dofs();
        let mut u_dot = vec![0.0; n];
        let loads = self.inputs.at(self.state.t);
        let target = self.reference.target(&self.model, &self.command, t)?;
        let motion: MotionSnapshot = self.model.accelerations_with(
            &q,
            &u,
            &loads,
            &target,
            &mut self.dep,
            &mut self.ws,
            &mut u_dot,
        )?;
        let rigid = self.model.rigid_pose(&q, &mut self.ws)?;
        *out = Outputs::compute(&self.model, &q, &u, &self.dep, &rigid, &motion, &self.ws)?;
        Ok(())
    }

    /// A snapshot of everything that influences the future.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            state: self.state.clone(),
            inputs: self.inputs.value.to_array(),
            integrator: self.integrator.memory(),
            linearized: self.linear.clone(),
            command: self.command.value.to_array(),
            tracking: self.tracking,
            auto: self.auto.clone(),
        }
    }

    /// Restores a snapshot of a simulator of the same model.
    pub fn restore(&mut self, s: &Snapshot) -> Result<()> {
        s.validate(&self.model)?;
        let other = if self.auto.is_some() {
            s.auto.is_none()
        } else {
            s.auto.is_some() || s.linearized.is_some() != self.linear.is_some()
        };
        if other {
            return Err(Error::parameter(
                "FMU state",
                "(other solver.method)",
                "was saved by an instance with another solver.method",
            ));
        }
        self.integrator.restore(&s.integrator)?;
        self.linear = s.linearized.clone();
        self.state = s.state.clone();
        let i = &s.inputs;
        self.inputs = InputSignal {
            value: Loads {
                f_theta: [i[0], i[1], i[2]],
                f_d: [i[3], i[4], i[5]],
                f_tool: [i[6], i[7], i[8]],
            },
            derivative: Loads::default(),
            t_ref: s.state.t,
        };
        self.command = CommandSignal {
            value: Command::from_array(&s.command),
            derivative: Command::default(),
            t_ref: s.state.t,
        };
        self.tracking = s.tracking;
        self.auto = s.auto.clone();
        Ok(())
    }
}
