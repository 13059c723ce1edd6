//! A generic FMI 2.0 Co-Simulation instance: the state machine of the standard, logging
//! through the importer's callback with the LogCategories of the XML, variable access
//! by value reference with type and causality checks, FMU states and their
//! serialization, and the last successful time. It knows nothing of the machine: the
//! physics comes in through [`CoSimModel`].
//!
//! Errors: a refused call (illegal call sequence, unknown value reference, wrong type, a
//! value that cannot be accepted) returns fmi2Error and leaves the instance as it was; a
//! failure of the model (invalid parameters at `fmi2ExitInitializationMode`, a failed
//! `fmi2DoStep`) returns fmi2Error and puts the instance into the error state, from
//! which `fmi2SetFMUstate`, `fmi2Reset` and `fmi2FreeInstance` lead on.

use crate::bytes::{ByteReader, ByteWriter};
use crate::description::{Causality, ModelDescription, VarType, Variability, Variable};
use crate::types::*;
use std::collections::HashMap;
use std::ffi::{CStr, CString};

/// A value of any FMI type.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Real.
    Real(f64),
    /// Integer or Enumeration.
    Integer(i32),
    /// Boolean.
    Boolean(bool),
    /// String.
    String(String),
}

impl Value {
    /// The Real, or NaN for another type (the instance checks types before a model
    /// sees a value, so a model's setter can take this as given).
    pub fn real(&self) -> f64 {
        match self {
            Value::Real(x) => *x,
            _ => f64::NAN,
        }
    }

    /// The Integer, or `i32::MIN` for another type.
    pub fn int(&self) -> i32 {
        match self {
            Value::Integer(x) => *x,
            _ => i32::MIN,
        }
    }

    /// The Boolean (false for another type).
    pub fn boolean(&self) -> bool {
        matches!(self, Value::Boolean(true))
    }

    /// The String (empty for another type).
    pub fn string(&self) -> String {
        match self {
            Value::String(s) => s.clone(),
            _ => String::new(),
        }
    }
}

impl From<crate::description::Start> for Value {
    fn from(s: crate::description::Start) -> Self {
        use crate::description::Start;
        match s {
            Start::Real(x) => Value::Real(x),
            Start::Integer(x) => Value::Integer(x),
            Start::Boolean(x) => Value::Boolean(x),
            Start::String(x) => Value::String(x.to_string()),
        }
    }
}

/// The message for a non-finite value handed out: `output tool.a[1] = NaN is not
/// finite`.
fn not_finite<V>(v: &Variable<V>, what: &str, x: f64) -> String {
    let kind = match v.causality {
        Causality::Output => "output ",
        _ => "",
    };
    format!("{what}{kind}{} = {x:e} is not finite", v.name)
}

/// The model behind an instance. Errors are messages naming the variable and value.
pub trait CoSimModel: Sized + Clone + Send + 'static {
    /// The enum with one variant per variable, generated from the XML.
    type Var: Copy + std::fmt::Debug + 'static;
    /// The model description generated from the XML.
    const DESCRIPTION: &'static ModelDescription<Self::Var>;
    /// The first eight bytes of a serialized FMU state of this model.
    const STATE_MAGIC: &'static [u8; 8];
    /// The model's part of an FMU state.
    type State: Clone;

    /// A model with every variable at its start value.
    fn new() -> Self;
    /// Reads a variable (any causality).
    fn get(&mut self, v: &Variable<Self::Var>) -> Result<Value, String>;
    /// Checks that `value` can be set (type and mode checks are done already).
    fn check(&self, v: &Variable<Self::Var>, value: &Value) -> Result<(), String>;
    /// Sets an input or parameter (after [`CoSimModel::check`]).
    fn set(&mut self, v: &Variable<Self::Var>, value: Value) -> Result<(), String>;
    /// `fmi2GetRealOutputDerivatives`: the derivative of `order` (≥ 1) of a Real output
    /// at the current communication point.
    fn output_derivative(&mut self, v: &Variable<Self::Var>, order: i32) -> Result<f64, String> {
        let _ = order;
        Err(format!(
            "{}: output derivatives are not supported (maxOutputDerivativeOrder = 0)",
            v.name
        ))
    }
    /// Checks that the first derivative of the Real input `v` can be set (type, causality,
    /// order and finiteness are checked already), so that a derivative the model does not
    /// take is refused without a change instead of failing in
    /// [`CoSimModel::set_input_derivative`].
    fn check_input_derivative(&self, v: &Variable<Self::Var>) -> Result<(), String> {
        let _ = v;
        Ok(())
    }
    /// Sets the first derivative of a Real input, valid for the next step (after
    /// [`CoSimModel::check_input_derivative`]).
    fn set_input_derivative(&mut self, v: &Variable<Self::Var>, value: f64) -> Result<(), String>;
    /// `fmi2SetupExperiment`.
    fn setup_experiment(&mut self, tolerance: Option<f64>, start: f64, stop: Option<f64>);
    /// `fmi2ExitInitializationMode`: builds the model; returns a message to log as event.
    fn exit_initialization(&mut self) -> Result<String, String>;
    /// `fmi2DoStep`; on failure the state is unchanged.
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String>;
    /// What the last step did, for logAll (only formatted when logAll is on).
    fn step_summary(&self, t: f64, h: f64) -> String {
        format!("fmi2DoStep({t}, {h})")
    }
    /// Warnings of the last step, to be logged in logStatusWarning (the step still
    /// succeeded).
    fn take_warnings(&mut self) -> Vec<String> {
        Vec::new()
    }
    /// Events of the last step (e.g. a change of the integration method), to be logged
    /// in logEvents.
    fn take_events(&mut self) -> Vec<String> {
        Vec::new()
    }
    /// Back to the start values.
    fn reset(&mut self);
    /// Copies the state.
    fn get_state(&mut self) -> Result<Self::State, String>;
    /// Restores a state.
    fn set_state(&mut self, s: &Self::State) -> Result<(), String>;
    /// Writes a state.
    fn serialize(s: &Self::State, w: &mut ByteWriter);
    /// Reads a state, checking that it fits this model.
    fn deserialize(r: &mut ByteReader) -> Result<Self::State, String>;
}

/// The instance states of FMI 2.0 Co-Simulation; the discriminant is the mode's code in
/// the FMU state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Mode {
    /// After fmi2Instantiate or fmi2Reset.
    Instantiated = 0,
    /// Between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
    InitializationMode = 1,
    /// Ready for fmi2DoStep.
    StepComplete = 2,
    /// After a step that returned fmi2Discard (the model failed; its state is at the start
    /// of the step).
    StepFailed = 3,
    /// After fmi2Terminate.
    Terminated = 4,
    /// After a failure: only get, FMU state, reset and free.
    Error = 5,
}

impl Mode {
    fn code(self) -> u8 {
        self as u8
    }

    fn from_code(c: u8) -> Option<Mode> {
        masks::ANY.iter().copied().find(|m| m.code() == c)
    }

    fn name(self) -> &'static str {
        match self {
            Mode::Instantiated => "instantiated",
            Mode::InitializationMode => "initialization mode",
            Mode::StepComplete => "step complete",
            Mode::StepFailed => "step failed",
            Mode::Terminated => "terminated",
            Mode::Error => "error",
        }
    }
}

use Mode::*;

/// Where each function may be called (after the Reference FMUs' masks).
pub mod masks {
    use super::Mode::{self, *};
    /// Free, reset, FMU state functions, debug logging.
    pub const ANY: &[Mode] = &[
        Instantiated,
        InitializationMode,
        StepComplete,
        StepFailed,
        Terminated,
        Error,
    ];
    /// fmi2SetupExperiment, fmi2EnterInitializationMode.
    pub const INSTANTIATED: &[Mode] = &[Instantiated];
    /// fmi2ExitInitializationMode.
    pub const INITIALIZATION: &[Mode] = &[InitializationMode];
    /// fmi2GetXXX.
    pub const GET: &[Mode] = &[
        InitializationMode,
        StepComplete,
        StepFailed,
        Terminated,
        Error,
    ];
    /// fmi2GetRealOutputDerivatives: as fmi2GetXXX, but not in initialization mode.
    pub const OUTPUT_DERIVATIVES: &[Mode] = &[StepComplete, StepFailed, Terminated, Error];
    /// fmi2SetXXX, fmi2SetRealInputDerivatives.
    pub const SET: &[Mode] = &[Instantiated, InitializationMode, StepComplete];
    /// fmi2DoStep.
    pub const STEP: &[Mode] = &[StepComplete];
    /// fmi2Terminate.
    pub const TERMINATE: &[Mode] = &[StepComplete, StepFailed];
    /// fmi2GetStatus functions.
    pub const STATUS: &[Mode] = &[StepComplete, StepFailed, Terminated];
}

/// Log categories of the XML (by position in `LOG_CATEGORIES`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Category {
    /// Lifecycle events.
    Events,
    /// Warnings.
    Warning,
    /// Errors.
    Error,
    /// Every call.
    All,
}

impl Category {
    fn xml_name(self) -> &'static str {
        match self {
            Category::Events => "logEvents",
            Category::Warning => "logStatusWarning",
            Category::Error => "logStatusError",
            Category::All => "logAll",
        }
    }

    fn position<V>(self, d: &ModelDescription<V>) -> usize {
        d.log_category(self.xml_name())
            .expect("log category declared in modelDescription.xml")
    }
}

/// A copy of an instance's state (fmi2FMUstate points to one of these).
#[derive(Debug, Clone)]
pub struct FmuState<S> {
    mode: Mode,
    last_successful_time: f64,
    /// The experiment of `fmi2SetupExperiment`, so that a restored instance checks its
    /// steps against the experiment it was in.
    start_time: f64,
    stop_time: Option<f64>,
    model: S,
}

/// Relative tolerance of `currentCommunicationPoint` against the instance time.
pub const TIME_TOLERANCE: f64 = 1e-9;
/// Version of the serialized format.
pub const STATE_FORMAT_VERSION: u32 = 5;
const STATE_END: &[u8; 4] = b"END.";

/// An FMI 2.0 CS instance of model `M`.
pub struct Instance<M: CoSimModel> {
    name: CString,
    callbacks: fmi2CallbackFunctions,
    categories: Vec<bool>,
    mode: Mode,
    model: M,
    start_time: f64,
    stop_time: Option<f64>,
    last_successful_time: f64,
    strings: Vec<CString>,
    /// FMU states by their tokens.
    states: HashMap<usize, FmuState<M::State>>,
    warnings: WarningCounter,
}

/// Counts repeated warnings so that a long run does not flood the log: each kind of
/// warning (its text with the numbers taken out) is logged the first time, then only
/// counted, with a reminder at 10, 100, 1000, ... occurrences and a summary at
/// `fmi2Terminate`.
#[derive(Debug, Default)]
struct WarningCounter {
    /// (kind, occurrences, latest text), in order of first occurrence.
    kinds: Vec<(String, u64, String)>,
}

impl WarningCounter {
    /// The kind of a warning: its text with every number (a run of digits with its
    /// decimal point and exponent) replaced by `#`.
    fn kind(text: &str) -> String {
        let mut out = String::with_capacity(text.len());
        let mut in_number = false;
        for ch in text.chars() {
            let numeric =
                ch.is_ascii_digit() || (in_number && matches!(ch, '.' | 'e' | 'E' | '-' | '+'));
            if numeric {
                if !in_number {
                    out.push('#');
                }
                in_number = true;
            } else {
                in_number = false;
                out.push(ch);
            }
        }
        out
    }

    /// Records a warning; returns the text to log, if this occurrence is to be logged.
    fn record(&mut self, text: &str) -> Option<String> {
        let kind = Self::kind(text);
        let k = match self.kinds.iter().position(|(k, _, _)| *k == kind) {
            Some(k) => k,
            None => {
                self.kinds.push((kind, 0, String::new()));
                self.kinds.len() - 1
            }
        };
        let entry = &mut self.kinds[k];
        entry.1 += 1;
        entry.2 = text.to_string();
        let n = entry.1;
        if n == 1 {
            Some(format!(
                "{text} (a repeat of this warning is counted, not logged)"
            ))
        } else if n >= 10 && 10u64.pow(n.ilog10()) == n {
            Some(format!("{text} (this warning has occurred {n} times)"))
        } else {
            None
        }
    }

    /// One line per kind that repeated: how often, and its latest text.
    fn summary(&self) -> Vec<String> {
        self.kinds
            .iter()
            .filter(|(_, n, _)| *n > 1)
            .map(|(_, n, last)| format!("warning repeated {n} times, last: {last}"))
            .collect()
    }
}

// SAFETY: the only non-Send fields are the importer's callbacks (function pointers and
// its opaque environment pointer), which FMI 2.0 lets an FMU call from any thread the
// importer calls it on; the registry gives one call at a time exclusive access.
unsafe impl<M: CoSimModel> Send for Instance<M> {}

/// Result of an FMI call: Ok, or the status to return (the message was logged).
pub type CallResult<T = ()> = std::result::Result<T, fmi2Status>;

/// Converts a C string argument (may be NULL).
///
/// # Safety
/// `s` must be NULL or a NUL-terminated string.
pub unsafe fn c_str(s: fmi2String) -> Option<String> {
    if s.is_null() {
        None
    } else {
        // SAFETY: the caller promises a NUL-terminated string.
        Some(unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned())
    }
}

impl<M: CoSimModel> Instance<M> {
    /// `fmi2Instantiate` after the argument checks of the caller.
    pub fn new(name: &str, callbacks: fmi2CallbackFunctions, logging_on: bool) -> Self {
        let d = M::DESCRIPTION;
        let mut categories = vec![logging_on; d.log_categories.len()];
        categories[Category::Error.position(d)] = true;
        categories[Category::Warning.position(d)] = true;
        Instance {
            name: CString::new(name.replace('\0', " ")).expect("no NUL"),
            callbacks,
            categories,
            mode: Instantiated,
            model: M::new(),
            start_time: 0.0,
            stop_time: None,
            last_successful_time: 0.0,
            strings: Vec::new(),
            states: HashMap::new(),
            warnings: WarningCounter::default(),
        }
    }

    /// The importer's callbacks.
    pub fn callbacks(&self) -> fmi2CallbackFunctions {
        self.callbacks
    }

    /// The instance name.
    pub fn name(&self) -> &CStr {
        &self.name
    }

    /// The model (for tests and benchmarks).
    pub fn model(&mut self) -> &mut M {
        &mut self.model
    }

    /// The instance state.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Enters the error state (after a panic caught at the C boundary).
    pub fn enter_error(&mut self) {
        self.mode = Error;
    }

    /// Whether `category` is logged.
    pub fn enabled(&self, category: Category) -> bool {
        self.categories[category.position(M::DESCRIPTION)]
    }

    /// Logs `msg` with `status` in `category` if that category is enabled. The message is
    /// passed as the argument of a "%s" format, so `%` in it is printed as is.
    pub fn log(&self, status: fmi2Status, category: Category, msg: &str) {
        if !self.categories[category.position(M::DESCRIPTION)] {
            return;
        }
        log_with(&self.callbacks, &self.name, status, category, msg);
    }

    /// Logs an error in logStatusError and returns fmi2Error.
    pub fn error(&self, func: &str, msg: impl AsRef<str>) -> fmi2Status {
        self.log(
            FMI2_ERROR,
            Category::Error,
            &format!("{func}: {}", msg.as_ref()),
        );
        FMI2_ERROR
    }

    /// Checks that `func` may be called in the current state (and logs the call in
    /// logAll, except fmi2DoStep, whose one logAll message is its summary).
    pub fn require(&self, func: &str, allowed: &[Mode]) -> CallResult {
        if allowed.contains(&self.mode) {
            if func != "fmi2DoStep" {
                self.log(FMI2_OK, Category::All, func);
            }
            Ok(())
        } else {
            Err(self.error(
                func,
                format!(
                    "illegal call sequence: not allowed in state '{}'",
                    self.mode.name()
                ),
            ))
        }
    }

    /// A model failure: logs, enters the error state, returns fmi2Error.
    fn fail(&mut self, func: &str, msg: impl AsRef<str>) -> fmi2Status {
        self.mode = Error;
        self.error(func, msg)
    }

    /// `fmi2SetDebugLogging`.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[String]) -> CallResult {
        self.require("fmi2SetDebugLogging", masks::ANY)?;
        if categories.is_empty() {
            self.categories.iter_mut().for_each(|c| *c = on);
            return Ok(());
        }
        let mut positions = Vec::new();
        for name in categories {
            match M::DESCRIPTION.log_category(name) {
                Some(p) => positions.push(p),
                None => {
                    return Err(self.error(
                        "fmi2SetDebugLogging",
                        format!(
                            "unknown log category '{name}' (known: {})",
                            M::DESCRIPTION
                                .log_categories
                                .iter()
                                .map(|(n, _)| *n)
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ));
                }
            }
        }
        for p in positions {
            self.categories[p] = on;
        }
        Ok(())
    }

    /// `fmi2SetupExperiment`.
    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> CallResult {
        const F: &str = "fmi2SetupExperiment";
        self.require(F, masks::INSTANTIATED)?;
        if !start.is_finite() {
            return Err(self.error(F, format!("startTime = {start} must be finite")));
        }
        if let Some(t) = tolerance
            && !(t.is_finite() && t > 0.0)
        {
            return Err(self.error(F, format!("tolerance = {t} must be finite and > 0")));
        }
        if let Some(s) = stop
            && !(s.is_finite() && s >= start)
        {
            return Err(self.error(
                F,
                format!("stopTime = {s} must be finite and >= startTime = {start}"),
            ));
        }
        self.model.setup_experiment(tolerance, start, stop);
        self.start_time = start;
        self.stop_time = stop;
        self.last_successful_time = start;
        Ok(())
    }

    /// `fmi2EnterInitializationMode`.
    pub fn enter_initialization_mode(&mut self) -> CallResult {
        self.require("fmi2EnterInitializationMode", masks::INSTANTIATED)?;
        self.mode = InitializationMode;
        Ok(())
    }

    /// `fmi2ExitInitializationMode`: builds the model from the parameters.
    pub fn exit_initialization_mode(&mut self) -> CallResult {
        const F: &str = "fmi2ExitInitializationMode";
        self.require(F, masks::INITIALIZATION)?;
        match self.model.exit_initialization() {
            Ok(msg) => {
                if let Err(e) = self.finite_outputs() {
                    return Err(self.fail(F, e));
                }
                self.mode = StepComplete;
                self.last_successful_time = self.start_time;
                self.log(FMI2_OK, Category::Events, &msg);
                Ok(())
            }
            Err(e) => Err(self.fail(F, e)),
        }
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) -> CallResult {
        self.require("fmi2Terminate", masks::TERMINATE)?;
        self.mode = Terminated;
        for line in self.warnings.summary() {
            self.log(FMI2_OK, Category::Events, &line);
        }
        self.log(FMI2_OK, Category::Events, "terminated");
        Ok(())
    }

    /// `fmi2Reset`: back to the instantiated state with the start values.
    pub fn reset(&mut self) -> CallResult {
        self.require("fmi2Reset", masks::ANY)?;
        self.model.reset();
        self.warnings = WarningCounter::default();
        self.mode = Instantiated;
        self.start_time = 0.0;
        self.stop_time = None;
        self.last_successful_time = 0.0;
        self.log(FMI2_OK, Category::Events, "reset to the start values");
        Ok(())
    }

    fn lookup(&self, func: &str, vr: fmi2ValueReference) -> CallResult<&'static Variable<M::Var>> {
        M::DESCRIPTION
            .by_value_reference(vr)
            .ok_or_else(|| self.error(func, format!("unknown value reference {vr}")))
    }

    fn check_type(&self, func: &str, v: &Variable<M::Var>, types: &[VarType]) -> CallResult {
        if types.contains(&v.ty) {
            Ok(())
        } else {
            Err(self.error(
                func,
                format!(
                    "variable {} (value reference {}) is of type {}",
                    v.name,
                    v.value_reference,
                    v.ty.name()
                ),
            ))
        }
    }

    /// Reads the variables `vrs` of the given types, handing each value to `put` in order
    /// (up to the first that is refused).
    pub fn get(
        &mut self,
        func: &str,
        vrs: &[fmi2ValueReference],
        types: &[VarType],
        mut put: impl FnMut(Value),
    ) -> CallResult {
        self.require(func, masks::GET)?;
        for &vr in vrs {
            let v = self.lookup(func, vr)?;
            self.check_type(func, v, types)?;
            match self.model.get(v) {
                Ok(Value::Real(x)) if !x.is_finite() => {
                    return Err(self.error(func, not_finite(v, "", x)));
                }
                Ok(x) => put(x),
                Err(e) => return Err(self.error(func, e)),
            }
        }
        Ok(())
    }

    /// Keeps strings returned by fmi2GetString alive until the next call.
    pub fn keep_strings(&mut self, values: Vec<String>) -> &[CString] {
        self.strings = values
            .into_iter()
            .map(|s| CString::new(s.replace('\0', " ")).expect("no NUL"))
            .collect();
        &self.strings
    }

    /// Sets the variables `vrs` to `value(i)` (all checked before any is set; `value` is
    /// called twice per variable, for the check and for the set, so nothing is collected;
    /// None: the i-th value is a NULL pointer, refused).
    pub fn set(
        &mut self,
        func: &str,
        vrs: &[fmi2ValueReference],
        value: impl Fn(usize) -> Option<Value>,
        types: &[VarType],
    ) -> CallResult {
        self.require(func, masks::SET)?;
        for (i, &vr) in vrs.iter().enumerate() {
            let Some(value) = &value(i) else {
                return Err(self.error(func, "argument value[i] is NULL"));
            };
            let v = self.lookup(func, vr)?;
            self.check_type(func, v, types)?;
            self.check_settable(func, v)?;
            if let Value::Real(x) = value
                && !x.is_finite()
            {
                return Err(self.error(
                    func,
                    format!("{} = {x} refused: values must be finite", v.name),
                ));
            }
            if let Err(e) = self.model.check(v, value) {
                return Err(self.error(func, e));
            }
            // The model's own check first (its message is the more specific), then the
            // min/max of the XML for every Real and Integer.
            let number = match value {
                Value::Real(x) => Some(*x),
                Value::Integer(i) => Some(f64::from(*i)),
                _ => None,
            };
            if let Some(x) = number
                && (v.min.is_some_and(|lo| x < lo) || v.max.is_some_and(|hi| x > hi))
            {
                // Formatted only for the message: fmi2SetReal is on every step's path.
                let text = match value {
                    Value::Integer(i) => i.to_string(),
                    _ => format!("{x:e}"),
                };
                let bound =
                    |b: Option<f64>, inf: &str| b.map_or(inf.to_string(), |b| b.to_string());
                return Err(self.error(
                    func,
                    format!(
                        "{} = {text} refused: outside [{}, {}] (min, max of modelDescription.xml)",
                        v.name,
                        bound(v.min, "-inf"),
                        bound(v.max, "inf"),
                    ),
                ));
            }
        }
        for (i, &vr) in vrs.iter().enumerate() {
            // Both were had in the check above.
            let (Ok(v), Some(value)) = (self.lookup(func, vr), value(i)) else {
                return Err(self.fail(func, format!("value reference {vr}: lost after its check")));
            };
            if let Err(e) = self.model.set(v, value) {
                return Err(self.fail(func, e));
            }
        }
        Ok(())
    }

    fn check_settable(&self, func: &str, v: &Variable<M::Var>) -> CallResult {
        let refuse = |why: &str| {
            Err(self.error(
                func,
                format!("{} (value reference {}) {why}", v.name, v.value_reference),
            ))
        };
        match v.causality {
            Causality::Input => Ok(()),
            Causality::Parameter => {
                if self.mode == StepComplete && v.variability != Variability::Tunable {
                    refuse("is a fixed parameter and cannot be set after initialization")
                } else {
                    Ok(())
                }
            }
            other => refuse(&format!("is {} and cannot be set", other.name())),
        }
    }

    /// `fmi2SetRealInputDerivatives` (first order only).
    pub fn set_input_derivatives(
        &mut self,
        vrs: &[fmi2ValueReference],
        orders: &[fmi2Integer],
        values: &[f64],
    ) -> CallResult {
        const F: &str = "fmi2SetRealInputDerivatives";
        self.require(F, masks::SET)?;
        let mut vars = Vec::with_capacity(vrs.len());
        for ((&vr, &order), &x) in vrs.iter().zip(orders).zip(values) {
            let v = self.lookup(F, vr)?;
            if v.causality != Causality::Input || v.ty != VarType::Real {
                return Err(self.error(F, format!("{} is not a Real input", v.name)));
            }
            if order != 1 {
                return Err(self.error(
                    F,
                    format!(
                        "{}: derivative order {order} is not supported (only 1)",
                        v.name
                    ),
                ));
            }
            if !x.is_finite() {
                return Err(self.error(
                    F,
                    format!("d{}/dt = {x} refused: values must be finite", v.name),
                ));
            }
            if let Err(e) = self.model.check_input_derivative(v) {
                return Err(self.error(F, e));
            }
            vars.push(v);
        }
        for (v, &x) in vars.into_iter().zip(values) {
            if let Err(e) = self.model.set_input_derivative(v, x) {
                return Err(self.fail(F, e));
            }
        }
        Ok(())
    }

    /// `fmi2GetRealOutputDerivatives`.
    pub fn output_derivatives(
        &mut self,
        vrs: &[fmi2ValueReference],
        orders: &[fmi2Integer],
    ) -> CallResult<Vec<f64>> {
        const F: &str = "fmi2GetRealOutputDerivatives";
        self.require(F, masks::OUTPUT_DERIVATIVES)?;
        let mut out = Vec::with_capacity(vrs.len());
        for (&vr, &order) in vrs.iter().zip(orders) {
            let v = self.lookup(F, vr)?;
            if v.causality != Causality::Output || v.ty != VarType::Real {
                return Err(self.error(F, format!("{} is not a Real output", v.name)));
            }
            if order < 1 {
                return Err(self.error(
                    F,
                    format!("{}: derivative order {order} must be >= 1", v.name),
                ));
            }
            match self.model.output_derivative(v, order) {
                Ok(x) if !x.is_finite() => {
                    let what = format!("d^{order}/dt^{order} of ");
                    return Err(self.error(F, not_finite(v, &what, x)));
                }
                Ok(x) => out.push(x),
                Err(e) => return Err(self.error(F, e)),
            }
        }
        Ok(out)
    }

    /// `fmi2DoStep`.
    pub fn do_step(&mut self, t: f64, h: f64) -> CallResult {
        const F: &str = "fmi2DoStep";
        self.require(F, masks::STEP)?;
        // Arguments that cannot be stepped are refused (fmi2Error, nothing changes); a
        // failure of the model while stepping is a discarded step (below).
        if !(h.is_finite() && h > 0.0) {
            return Err(self.error(
                F,
                format!("communicationStepSize = {h:e} must be finite and > 0"),
            ));
        }
        let now = self.last_successful_time;
        if !t.is_finite() || (t - now).abs() > TIME_TOLERANCE * now.abs().max(1.0) {
            return Err(self.error(
                F,
                format!("currentCommunicationPoint = {t:e} differs from the instance time {now:e}"),
            ));
        }
        if let Some(stop) = self.stop_time
            && t + h > stop + 1e-9 * stop.abs().max(1.0)
        {
            return Err(self.error(
                F,
                format!(
                    "a step from {t} by {h} would pass the stopTime {stop} of fmi2SetupExperiment"
                ),
            ));
        }
        match self.model.do_step(t, h) {
            Ok(()) => {
                self.last_successful_time = t + h;
                if self.enabled(Category::All) {
                    self.log(FMI2_OK, Category::All, &self.model.step_summary(t, h));
                }
                for e in self.model.take_events() {
                    self.log(FMI2_OK, Category::Events, &format!("{F}: {e}"));
                }
                for w in self.model.take_warnings() {
                    if let Some(text) = self.warnings.record(&w) {
                        self.log(FMI2_WARNING, Category::Warning, &format!("{F}: {text}"));
                    }
                }
                Ok(())
            }
            Err(e) => {
                // The model left its state at t: the step is discarded, the master can
                // read fmi2LastSuccessfulTime, restore a state, reset or terminate.
                self.mode = StepFailed;
                self.log(FMI2_DISCARD, Category::Error, &format!("{F}: {e}"));
                Err(FMI2_DISCARD)
            }
        }
    }

    /// The final check of fmi2ExitInitializationMode: every Real output can be read and is
    /// finite, so that a model that cannot start is refused at once. After that, every
    /// value is checked where it is handed out (`get`, `output_derivatives`), so that
    /// fmi2OK never comes with a NaN or infinite value; checking all outputs after each
    /// fmi2DoStep instead would evaluate them twice per step in a coupled run, where the
    /// master sets new inputs before it reads.
    fn finite_outputs(&mut self) -> Result<(), String> {
        for v in M::DESCRIPTION.variables {
            if v.causality != Causality::Output || v.ty != VarType::Real {
                continue;
            }
            match self.model.get(v)? {
                Value::Real(x) if !x.is_finite() => {
                    return Err(format!("output {} = {x:e} is not finite", v.name));
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// A status query that has one answer: `value` for `kind == want`.
    fn status_query<T>(
        &self,
        func: &str,
        kind: fmi2StatusKind,
        want: fmi2StatusKind,
        value: T,
    ) -> CallResult<T> {
        self.require(func, masks::STATUS)?;
        if kind == want {
            Ok(value)
        } else {
            Err(self.error(
                func,
                format!("status kind {kind} is not available from {func} (steps are synchronous)"),
            ))
        }
    }

    /// `fmi2GetRealStatus(fmi2LastSuccessfulTime)`.
    pub fn real_status(&self, kind: fmi2StatusKind) -> CallResult<f64> {
        let t = self.last_successful_time;
        self.status_query("fmi2GetRealStatus", kind, FMI2_LAST_SUCCESSFUL_TIME, t)
    }

    /// `fmi2GetBooleanStatus(fmi2Terminated)`: the FMU never asks to terminate.
    pub fn boolean_status(&self, kind: fmi2StatusKind) -> CallResult<bool> {
        self.status_query("fmi2GetBooleanStatus", kind, FMI2_TERMINATED, false)
    }

    /// `fmi2GetStatus(fmi2DoStepStatus)`: steps are synchronous, so always fmi2OK.
    pub fn status(&self, kind: fmi2StatusKind) -> CallResult<fmi2Status> {
        self.status_query("fmi2GetStatus", kind, FMI2_DO_STEP_STATUS, FMI2_OK)
    }

    fn take_state(&mut self, func: &str) -> CallResult<FmuState<M::State>> {
        match self.model.get_state() {
            Ok(model) => Ok(FmuState {
                mode: self.mode,
                last_successful_time: self.last_successful_time,
                start_time: self.start_time,
                stop_time: self.stop_time,
                model,
            }),
            Err(e) => Err(self.error(func, e)),
        }
    }

    /// Stores a state under a new token.
    fn store_state(&mut self, s: FmuState<M::State>) -> fmi2FMUstate {
        let token = crate::registry::token();
        self.states.insert(token, s);
        token as fmi2FMUstate
    }

    /// `fmi2GetFMUstate`: a new state, or `existing` overwritten.
    pub fn get_fmu_state(&mut self, existing: fmi2FMUstate) -> CallResult<fmi2FMUstate> {
        const F: &str = "fmi2GetFMUstate";
        self.require(F, masks::ANY)?;
        if !existing.is_null() {
            self.known_state(F, existing)?;
        }
        let s = self.take_state(F)?;
        if existing.is_null() {
            return Ok(self.store_state(s));
        }
        self.states.insert(existing as usize, s);
        Ok(existing)
    }

    /// The state behind `ptr`, if this instance created it and it is not freed.
    fn known_state(&self, func: &str, ptr: fmi2FMUstate) -> CallResult<&FmuState<M::State>> {
        self.states.get(&(ptr as usize)).ok_or_else(|| {
            self.error(
                func,
                "the FMU state was not created by this instance (or was freed)",
            )
        })
    }

    /// `fmi2SetFMUstate`: restores into a copy of the model and keeps it only if the
    /// restore succeeds, so a refused state leaves the instance exactly as it was.
    pub fn set_fmu_state(&mut self, ptr: fmi2FMUstate) -> CallResult {
        const F: &str = "fmi2SetFMUstate";
        self.require(F, masks::ANY)?;
        let s = self.known_state(F, ptr)?.clone();
        let mut model = self.model.clone();
        if let Err(e) = model.set_state(&s.model) {
            return Err(self.error(F, e));
        }
        self.model = model;
        self.mode = s.mode;
        self.last_successful_time = s.last_successful_time;
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        Ok(())
    }

    /// `fmi2FreeFMUstate`.
    pub fn free_fmu_state(&mut self, ptr: fmi2FMUstate) -> CallResult {
        const F: &str = "fmi2FreeFMUstate";
        self.require(F, masks::ANY)?;
        if ptr.is_null() {
            return Ok(());
        }
        self.known_state(F, ptr)?;
        self.states.remove(&(ptr as usize));
        Ok(())
    }

    /// The serialized bytes of a state.
    pub fn serialize_fmu_state(&self, func: &str, ptr: fmi2FMUstate) -> CallResult<Vec<u8>> {
        self.require(func, masks::ANY)?;
        let s = self.known_state(func, ptr)?;
        let mut w = ByteWriter::new();
        w.raw(M::STATE_MAGIC);
        w.u32(STATE_FORMAT_VERSION);
        w.str(M::DESCRIPTION.guid);
        w.u8(s.mode.code());
        w.f64(s.last_successful_time);
        w.f64(s.start_time);
        w.u8(u8::from(s.stop_time.is_some()));
        w.f64(s.stop_time.unwrap_or(0.0));
        M::serialize(&s.model, &mut w);
        w.raw(STATE_END);
        Ok(w.into_bytes())
    }

    /// `fmi2DeSerializeFMUstate`: a state from bytes, in `existing` if that is one of
    /// this instance's states, else a new one.
    pub fn deserialize_fmu_state(
        &mut self,
        bytes: &[u8],
        existing: fmi2FMUstate,
    ) -> CallResult<fmi2FMUstate> {
        const F: &str = "fmi2DeSerializeFMUstate";
        self.require(F, masks::ANY)?;
        let state = parse_state::<M>(bytes).map_err(|e| self.error(F, e))?;
        if !existing.is_null() && self.states.contains_key(&(existing as usize)) {
            self.states.insert(existing as usize, state);
            return Ok(existing);
        }
        Ok(self.store_state(state))
    }
}

fn parse_state<M: CoSimModel>(bytes: &[u8]) -> Result<FmuState<M::State>, String> {
    let mut r = ByteReader::new(bytes);
    if r.raw(8, "magic")? != M::STATE_MAGIC {
        return Err(format!(
            "not a serialized {} FMU state (bad magic number)",
            M::DESCRIPTION.model_identifier
        ));
    }
    let version = r.u32("format version")?;
    if version != STATE_FORMAT_VERSION {
        return Err(format!(
            "serialized FMU state format version {version} is not supported (this FMU reads {STATE_FORMAT_VERSION})"
        ));
    }
    let guid = r.str("GUID")?;
    if guid != M::DESCRIPTION.guid {
        return Err(format!(
            "the FMU state is of GUID {guid}, this FMU is {}",
            M::DESCRIPTION.guid
        ));
    }
    let code = r.u8("instance state")?;
    let mode =
        Mode::from_code(code).ok_or_else(|| format!("corrupt FMU state: instance state {code}"))?;
    let finite = |x: f64, what: &str| {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(format!("corrupt FMU state: {what} = {x}"))
        }
    };
    let last_successful_time = finite(r.f64("last successful time")?, "last successful time")?;
    let start_time = finite(r.f64("start time")?, "start time")?;
    let has_stop = r.u8("stop time defined")?;
    let stop = finite(r.f64("stop time")?, "stop time")?;
    let stop_time = match has_stop {
        0 => None,
        1 if stop >= start_time => Some(stop),
        _ => {
            return Err(format!(
                "corrupt FMU state: stop time {stop} (flag {has_stop}) before start time {start_time}"
            ));
        }
    };
    let model = M::deserialize(&mut r)?;
    if r.raw(4, "end marker")? != STATE_END || r.remaining() != 0 {
        return Err("corrupt FMU state: bad end marker or trailing bytes".into());
    }
    Ok(FmuState {
        mode,
        last_successful_time,
        start_time,
        stop_time,
        model,
    })
}

/// Checks that an input ramped by its derivative over a step of `h`, `value + derivative·h`,
/// stays inside the min/max of the model description (for a model to call before it
/// steps: the end value is what it takes, so it is bounded as a set value is).
pub fn check_ramp<V>(v: &Variable<V>, value: f64, derivative: f64, h: f64) -> Result<(), String> {
    let end = value + derivative * h;
    let outside =
        !end.is_finite() || v.min.is_some_and(|lo| end < lo) || v.max.is_some_and(|hi| end > hi);
    if outside {
        let bound = |b: Option<f64>, inf: &str| b.map_or(inf.to_string(), |b| format!("{b:e}"));
        return Err(format!(
            "d{}/dt = {derivative:e} refused: it ramps {} from {value:e} to {end:e} in the step \
             of {h:e} s, outside [{}, {}] (min, max of modelDescription.xml)",
            v.name,
            v.name,
            bound(v.min, "-inf"),
            bound(v.max, "inf"),
        ));
    }
    Ok(())
}

/// Calls the logger with "%s" and `msg` as its argument.
pub fn log_with(
    callbacks: &fmi2CallbackFunctions,
    name: &CStr,
    status: fmi2Status,
    category: Category,
    msg: &str,
) {
    let Some(logger) = callbacks.logger else {
        return;
    };
    let text = CString::new(msg.replace('\0', " ")).expect("no NUL");
    let cat = CString::new(category.xml_name()).expect("no NUL");
    // SAFETY: the logger is the importer's printf-style function; every pointer is a
    // valid NUL-terminated string for the duration of the call, and the format "%s"
    // consumes exactly the one string argument.
    unsafe {
        logger(
            callbacks.componentEnvironment,
            name.as_ptr(),
            status,
            cat.as_ptr(),
            c"%s".as_ptr(),
            text.as_ptr(),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::WarningCounter;

    #[test]
    fn a_repeated_warning_is_logged_once_then_counted() {
        let mut w = WarningCounter::default();
        let text = |k: u64| {
            format!(
                "re-linearised {} times in the last 50 steps, rho = 1.5e-2",
                k
            )
        };
        let logged: Vec<u64> = (1..=2000)
            .filter(|&k| w.record(&text(k % 49 + 1)).is_some())
            .collect();
        assert_eq!(logged, vec![1, 10, 100, 1000]);
        assert!(w.record("another warning 3").is_some());
        let summary = w.summary();
        assert_eq!(summary.len(), 1);
        assert!(
            summary[0].starts_with("warning repeated 2000 times"),
            "{summary:?}"
        );
    }

    #[test]
    fn the_kind_of_a_warning_ignores_its_numbers_only() {
        assert_eq!(
            WarningCounter::kind("rho = 1.5e-2 at t = 0.25 s, link 3"),
            "rho = # at t = # s, link #"
        );
        assert_ne!(
            WarningCounter::kind("residual high"),
            WarningCounter::kind("refresh rate high")
        );
    }
}
