//! The generic FMI layer on its own, against a mock model (`Decay`, below): every FMI 2.0
//! Co-Simulation entry point in every state of the FMI 2.0 state machine, through the C
//! functions that `export_fmi2!` generates. The expected statuses are the table of the
//! standard (FMI 2.0, Sec. 4.2.4, "state machine of calling sequence from master to
//! slave"), written out here by hand and not taken from the layer's own masks. Every
//! refused call must return fmi2Error, log a message that names the function, and leave
//! the instance exactly as it was (mode, serialized FMU state, the model itself, the FMU
//! states it holds, its log categories).

use fmi_export::api;
use fmi_export::bytes::{ByteReader, ByteWriter};
use fmi_export::description::*;
use fmi_export::instance::{Category, CoSimModel, Mode, Value};
use fmi_export::registry;
use fmi_export::types::*;
use std::ffi::{CStr, CString, c_char};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

/// The C API of the mock, exactly as an FMU's cdylib exports it.
mod c {
    fmi_export::export_fmi2!(super::Decay);
}

// ------------------------------------------------------------------ the mock model

/// Variables of the mock.
#[derive(Debug, Clone, Copy, PartialEq)]
enum V {
    X,
    U,
    K,
    Substeps,
    Frozen,
    Label,
}

/// What the variables share; each one below overrides the rest.
const BASE: Variable<V> = Variable {
    index: 0,
    name: "",
    value_reference: 0,
    ty: VarType::Real,
    causality: Causality::Output,
    variability: Variability::Continuous,
    start: None,
    unit: None,
    display_unit: None,
    min: None,
    max: None,
    declared_type: None,
    description: "",
    var: V::X,
};

use Causality::{Input, Parameter};
use Variability::{Discrete, Fixed, Tunable};

const VX: u32 = 0;
const VU: u32 = 1;
const VK: u32 = 2;
const VSUB: u32 = 3;
const VFROZEN: u32 = 4;
const VLABEL: u32 = 5;

const VARIABLES: &[Variable<V>] = &[
    Variable {
        index: 1,
        name: "x",
        value_reference: VX,
        ..BASE
    },
    Variable {
        index: 2,
        name: "u",
        value_reference: VU,
        causality: Input,
        start: Some(Start::Real(0.0)),
        var: V::U,
        ..BASE
    },
    Variable {
        index: 3,
        name: "k",
        value_reference: VK,
        causality: Parameter,
        variability: Fixed,
        start: Some(Start::Real(1.0)),
        min: Some(0.0),
        var: V::K,
        ..BASE
    },
    Variable {
        index: 4,
        name: "substeps",
        value_reference: VSUB,
        ty: VarType::Integer,
        causality: Parameter,
        variability: Tunable,
        start: Some(Start::Integer(1)),
        min: Some(1.0),
        var: V::Substeps,
        ..BASE
    },
    Variable {
        index: 5,
        name: "frozen",
        value_reference: VFROZEN,
        ty: VarType::Boolean,
        causality: Input,
        variability: Discrete,
        start: Some(Start::Boolean(false)),
        var: V::Frozen,
        ..BASE
    },
    Variable {
        index: 6,
        name: "label",
        value_reference: VLABEL,
        ty: VarType::String,
        causality: Parameter,
        variability: Fixed,
        start: Some(Start::String("decay")),
        var: V::Label,
        ..BASE
    },
];

const GUID: &str = "{00000000-mock-4000-8000-decay0000001}";

const DESCRIPTION: ModelDescription<V> = ModelDescription {
    guid: GUID,
    model_name: "Decay",
    model_identifier: "Decay",
    variables: VARIABLES,
    log_categories: &[
        ("logEvents", "events"),
        ("logStatusWarning", "warnings"),
        ("logStatusError", "errors"),
        ("logAll", "every call"),
    ],
    enumerations: &[],
    default_experiment: DefaultExperiment {
        start: 0.0,
        stop: 1.0,
        step: 0.1,
        tolerance: 1e-6,
    },
};

/// dx/dt = -k x + u by explicit Euler with `substeps` substeps per communication step,
/// x(0) = 1; output x. A step with k h / substeps > 1 fails (the Euler step would
/// overshoot): the master sees fmi2Discard. `k = 0` is accepted by `fmi2SetReal` (the
/// XML's min is 0) but refused by `fmi2ExitInitializationMode`, which puts the instance
/// into the error state. While `frozen`, a step leaves x as it is.
#[derive(Debug, Clone, PartialEq)]
struct Decay {
    x: f64,
    u: f64,
    du: f64,
    k: f64,
    substeps: i32,
    frozen: bool,
    label: String,
}

impl CoSimModel for Decay {
    type Var = V;
    const DESCRIPTION: &'static ModelDescription<V> = &DESCRIPTION;
    const STATE_MAGIC: &'static [u8; 8] = b"DECAYMCK";
    type State = Decay;

    fn new() -> Self {
        Decay {
            x: 1.0,
            u: 0.0,
            du: 0.0,
            k: 1.0,
            substeps: 1,
            frozen: false,
            label: "decay".into(),
        }
    }

    fn get(&mut self, v: &Variable<V>) -> Result<Value, String> {
        Ok(match v.var {
            V::X => Value::Real(self.x),
            V::U => Value::Real(self.u),
            V::K => Value::Real(self.k),
            V::Substeps => Value::Integer(self.substeps),
            V::Frozen => Value::Boolean(self.frozen),
            V::Label => Value::String(self.label.clone()),
        })
    }

    fn check(&self, _v: &Variable<V>, _value: &Value) -> Result<(), String> {
        Ok(())
    }

    fn set(&mut self, v: &Variable<V>, value: Value) -> Result<(), String> {
        match v.var {
            V::U => self.u = value.real(),
            V::K => self.k = value.real(),
            V::Substeps => self.substeps = value.int(),
            V::Frozen => self.frozen = value.boolean(),
            V::Label => self.label = value.string(),
            V::X => return Err("x is an output".into()),
        }
        Ok(())
    }

    fn output_derivative(&mut self, v: &Variable<V>, order: i32) -> Result<f64, String> {
        match (v.var, order) {
            (V::X, 1) => Ok(-self.k * self.x + self.u),
            _ => Err(format!(
                "{}: derivative of order {order} not provided",
                v.name
            )),
        }
    }

    fn set_input_derivative(&mut self, _v: &Variable<V>, value: f64) -> Result<(), String> {
        self.du = value;
        Ok(())
    }

    fn setup_experiment(&mut self, _tolerance: Option<f64>, _start: f64, _stop: Option<f64>) {}

    fn exit_initialization(&mut self) -> Result<String, String> {
        if self.k > 0.0 {
            Ok(format!("decay at k = {}", self.k))
        } else {
            Err(format!(
                "k = {} refused: the decay rate must be > 0",
                self.k
            ))
        }
    }

    fn do_step(&mut self, _t: f64, h: f64) -> Result<(), String> {
        let n = f64::from(self.substeps);
        if self.k * h / n > 1.0 {
            return Err(format!(
                "k h / substeps = {} > 1: the Euler step would overshoot",
                self.k * h / n
            ));
        }
        if !self.frozen {
            let dt = h / n;
            for i in 0..self.substeps {
                let u = self.u + self.du * dt * f64::from(i);
                self.x += dt * (-self.k * self.x + u);
            }
        }
        self.u += self.du * h;
        self.du = 0.0;
        Ok(())
    }

    fn reset(&mut self) {
        *self = Decay::new();
    }

    fn get_state(&mut self) -> Result<Decay, String> {
        Ok(self.clone())
    }

    fn set_state(&mut self, s: &Decay) -> Result<(), String> {
        *self = s.clone();
        Ok(())
    }

    fn serialize(s: &Decay, w: &mut ByteWriter) {
        for x in [s.x, s.u, s.du, s.k] {
            w.f64(x);
        }
        w.i32(s.substeps);
        w.bool(s.frozen);
        w.str(&s.label);
    }

    fn deserialize(r: &mut ByteReader) -> Result<Decay, String> {
        let [x, u, du, k] = r.f64_array::<4>("x, u, du, k")?;
        Ok(Decay {
            x,
            u,
            du,
            k,
            substeps: r.i32("substeps")?,
            frozen: r.bool("frozen")?,
            label: r.str("label")?,
        })
    }
}

// ------------------------------------------------------------------ the harness

/// One logged message: status, category, text.
type Logged = (fmi2Status, String, String);

/// The logger with the one string argument the layer passes (its format is always "%s").
type Logger6 = unsafe extern "C" fn(
    fmi2ComponentEnvironment,
    fmi2String,
    fmi2Status,
    fmi2String,
    fmi2String,
    fmi2String,
);

unsafe extern "C" fn record(
    env: fmi2ComponentEnvironment,
    _name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    format: fmi2String,
    text: fmi2String,
) {
    // SAFETY: env is the `Mutex<Vec<Logged>>` of the instance's `Fmu`, alive while it is;
    // the strings are NUL-terminated for the call.
    let (log, category, format, text) = unsafe {
        (
            &*(env as *const Mutex<Vec<Logged>>),
            CStr::from_ptr(category).to_string_lossy().into_owned(),
            CStr::from_ptr(format).to_string_lossy().into_owned(),
            CStr::from_ptr(text).to_string_lossy().into_owned(),
        )
    };
    assert_eq!(
        format, "%s",
        "the layer passes its messages as a %s argument"
    );
    log.lock().unwrap().push((status, category, text));
}

/// The logger as the variadic C type of `fmi2CallbackFunctions`.
fn logger() -> fmi2CallbackLogger {
    // SAFETY: the layer calls the logger with the format "%s" and exactly one string
    // argument (`log_with`); on the x86_64 and AArch64 Linux C ABIs a variadic call passes
    // these six pointer/int arguments exactly as a call of the six-argument function, and
    // an Option of a function pointer is the pointer (None is NULL).
    unsafe { std::mem::transmute::<Logger6, fmi2CallbackLogger>(record) }
}

/// An instance of the mock behind its C handle, with its captured log and the time of
/// the next step.
struct Fmu {
    c: fmi2Component,
    log: Box<Mutex<Vec<Logged>>>,
    /// An FMU state of this instance, taken in the state under test.
    state: fmi2FMUstate,
    time: f64,
}

const H: f64 = 0.1;

impl Fmu {
    fn new() -> Fmu {
        let log = Box::new(Mutex::new(Vec::new()));
        let callbacks = fmi2CallbackFunctions {
            logger: logger(),
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: &*log as *const Mutex<Vec<Logged>> as *mut _,
        };
        let name = CString::new("mock").unwrap();
        let guid = CString::new(GUID).unwrap();
        // SAFETY: valid strings and callbacks.
        let c = unsafe {
            c::fmi2Instantiate(
                name.as_ptr(),
                FMI2_CO_SIMULATION,
                guid.as_ptr(),
                null(),
                &callbacks,
                FMI2_FALSE,
                FMI2_FALSE,
            )
        };
        assert!(!c.is_null());
        Fmu {
            c,
            log,
            state: null_mut(),
            time: 0.0,
        }
    }

    fn mode(&self) -> Option<Mode> {
        api::mode_of::<Decay>(self.c)
    }

    fn take_log(&self) -> Vec<Logged> {
        std::mem::take(&mut *self.log.lock().unwrap())
    }

    fn set_real(&self, vr: u32, x: f64) -> fmi2Status {
        // SAFETY: arrays of one element.
        unsafe { c::fmi2SetReal(self.c, &vr, 1, &x) }
    }

    fn step(&mut self, h: f64) -> fmi2Status {
        let s = c::fmi2DoStep(self.c, self.time, h, FMI2_TRUE);
        if s == FMI2_OK {
            self.time += h;
        }
        s
    }

    /// A fresh instance driven into `mode` by legal calls only, holding an FMU state
    /// taken there.
    fn in_mode(mode: Mode) -> Fmu {
        let mut f = Fmu::new();
        let ok = |s: fmi2Status, what: &str| assert_eq!(s, FMI2_OK, "{what}");
        if mode == Mode::Error {
            ok(f.set_real(VK, 0.0), "k = 0");
        }
        if mode != Mode::Instantiated {
            let s = c::fmi2SetupExperiment(f.c, FMI2_TRUE, 1e-6, 0.0, FMI2_FALSE, 0.0);
            ok(s, "setup");
            ok(c::fmi2EnterInitializationMode(f.c), "enter");
        }
        match mode {
            Mode::Instantiated | Mode::InitializationMode => {}
            Mode::Error => {
                let s = c::fmi2ExitInitializationMode(f.c);
                assert_eq!(s, FMI2_ERROR, "exit with k = 0");
            }
            _ => {
                ok(c::fmi2ExitInitializationMode(f.c), "exit");
                ok(f.step(H), "a first step");
            }
        }
        match mode {
            Mode::StepFailed => {
                let s = f.step(100.0);
                assert_eq!(s, FMI2_DISCARD, "a step with k h = 100");
            }
            Mode::Terminated => ok(c::fmi2Terminate(f.c), "terminate"),
            _ => {}
        }
        assert_eq!(f.mode(), Some(mode), "driving a fresh instance to {mode:?}");
        // SAFETY: a valid pointer to a NULL state.
        ok(
            unsafe { c::fmi2GetFMUstate(f.c, &mut f.state) },
            "get state",
        );
        f.take_log();
        f
    }

    /// Everything a refused call must leave as it was.
    fn snapshot(&self) -> Option<Snapshot> {
        let held = self.state;
        registry::with_instance::<Decay, _>(self.c, "snapshot", |inst| {
            let now = inst.get_fmu_state(null_mut()).expect("a state of now");
            let bytes = inst.serialize_fmu_state("snapshot", now).expect("bytes");
            inst.free_fmu_state(now).expect("freed");
            let held = if held.is_null() {
                None
            } else {
                inst.serialize_fmu_state("snapshot", held).ok()
            };
            let logging = [
                Category::Events,
                Category::Warning,
                Category::Error,
                Category::All,
            ]
            .map(|k| inst.enabled(k));
            Snapshot {
                mode: inst.mode(),
                bytes,
                model: inst.model().clone(),
                held,
                logging,
            }
        })
        .ok()
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        // SAFETY: our handle (ignored when already freed).
        unsafe { c::fmi2FreeInstance(self.c) };
    }
}

#[derive(Debug, PartialEq)]
struct Snapshot {
    mode: Mode,
    bytes: Vec<u8>,
    model: Decay,
    held: Option<Vec<u8>>,
    logging: [bool; 4],
}

// ------------------------------------------------------------------ the calls

/// One legal-looking call of an entry point: valid arguments, so that a refusal comes
/// from the state alone.
type Call = fn(&mut Fmu) -> fmi2Status;

fn get_real(f: &mut Fmu) -> fmi2Status {
    let vr = [VX, VU, VK];
    let mut out = [0.0; 3];
    // SAFETY: arrays of three.
    unsafe { c::fmi2GetReal(f.c, vr.as_ptr(), 3, out.as_mut_ptr()) }
}

fn get_integer(f: &mut Fmu) -> fmi2Status {
    let mut out = 0;
    // SAFETY: arrays of one.
    unsafe { c::fmi2GetInteger(f.c, &VSUB, 1, &mut out) }
}

fn get_boolean(f: &mut Fmu) -> fmi2Status {
    let mut out = 0;
    // SAFETY: arrays of one.
    unsafe { c::fmi2GetBoolean(f.c, &VFROZEN, 1, &mut out) }
}

fn get_string(f: &mut Fmu) -> fmi2Status {
    let mut out: fmi2String = null();
    // SAFETY: arrays of one.
    unsafe { c::fmi2GetString(f.c, &VLABEL, 1, &mut out) }
}

fn set_real(f: &mut Fmu) -> fmi2Status {
    f.set_real(VU, 0.5)
}

fn set_integer(f: &mut Fmu) -> fmi2Status {
    // SAFETY: arrays of one.
    unsafe { c::fmi2SetInteger(f.c, &VSUB, 1, &4) }
}

fn set_boolean(f: &mut Fmu) -> fmi2Status {
    // SAFETY: arrays of one.
    unsafe { c::fmi2SetBoolean(f.c, &VFROZEN, 1, &FMI2_TRUE) }
}

fn set_string(f: &mut Fmu) -> fmi2Status {
    let s = CString::new("renamed").unwrap();
    let p = s.as_ptr();
    // SAFETY: arrays of one.
    unsafe { c::fmi2SetString(f.c, &VLABEL, 1, &p) }
}

fn serialized(f: &Fmu) -> Option<Vec<u8>> {
    let mut n = 0usize;
    // SAFETY: a valid pointer.
    if unsafe { c::fmi2SerializedFMUstateSize(f.c, f.state, &mut n) } != FMI2_OK {
        return None;
    }
    let mut buf = vec![0 as c_char; n];
    // SAFETY: a buffer of n bytes.
    let s = unsafe { c::fmi2SerializeFMUstate(f.c, f.state, buf.as_mut_ptr(), n) };
    (s == FMI2_OK).then(|| buf.iter().map(|&b| b as u8).collect())
}

/// The entry points that take an instance, each with one call of it.
const CALLS: &[(&str, Call)] = &[
    ("fmi2SetDebugLogging", |f| {
        let all = CString::new("logAll").unwrap();
        let p = all.as_ptr();
        // SAFETY: an array of one category name.
        unsafe { c::fmi2SetDebugLogging(f.c, FMI2_TRUE, 1, &p) }
    }),
    ("fmi2SetupExperiment", |f| {
        c::fmi2SetupExperiment(f.c, FMI2_TRUE, 1e-6, 0.0, FMI2_FALSE, 0.0)
    }),
    ("fmi2EnterInitializationMode", |f| {
        c::fmi2EnterInitializationMode(f.c)
    }),
    ("fmi2ExitInitializationMode", |f| {
        c::fmi2ExitInitializationMode(f.c)
    }),
    ("fmi2Terminate", |f| c::fmi2Terminate(f.c)),
    ("fmi2Reset", |f| c::fmi2Reset(f.c)),
    ("fmi2GetReal", get_real),
    ("fmi2GetInteger", get_integer),
    ("fmi2GetBoolean", get_boolean),
    ("fmi2GetString", get_string),
    ("fmi2SetReal", set_real),
    ("fmi2SetInteger", set_integer),
    ("fmi2SetBoolean", set_boolean),
    ("fmi2SetString", set_string),
    ("fmi2GetFMUstate", |f| {
        let mut s: fmi2FMUstate = null_mut();
        // SAFETY: a valid pointer to a NULL state.
        unsafe { c::fmi2GetFMUstate(f.c, &mut s) }
    }),
    ("fmi2SetFMUstate", |f| c::fmi2SetFMUstate(f.c, f.state)),
    ("fmi2FreeFMUstate", |f| {
        let mut s = f.state;
        // SAFETY: a valid pointer to one of the instance's states.
        unsafe { c::fmi2FreeFMUstate(f.c, &mut s) }
    }),
    ("fmi2SerializedFMUstateSize", |f| {
        let mut n = 0usize;
        // SAFETY: a valid pointer.
        unsafe { c::fmi2SerializedFMUstateSize(f.c, f.state, &mut n) }
    }),
    ("fmi2SerializeFMUstate", |f| match serialized(f) {
        Some(_) => FMI2_OK,
        None => FMI2_ERROR,
    }),
    ("fmi2DeSerializeFMUstate", |f| {
        let bytes = serialized(f).unwrap_or_default();
        let mut s: fmi2FMUstate = null_mut();
        // SAFETY: a buffer of bytes.len() bytes, a valid pointer to a NULL state.
        unsafe { c::fmi2DeSerializeFMUstate(f.c, bytes.as_ptr().cast(), bytes.len(), &mut s) }
    }),
    ("fmi2GetDirectionalDerivative", |f| {
        let mut dv = 0.0;
        c::fmi2GetDirectionalDerivative(f.c, &VX, 1, &VU, 1, &1.0, &mut dv)
    }),
    ("fmi2SetRealInputDerivatives", |f| {
        // SAFETY: arrays of one.
        unsafe { c::fmi2SetRealInputDerivatives(f.c, &VU, 1, &1, &2.0) }
    }),
    ("fmi2GetRealOutputDerivatives", |f| {
        let mut d = 0.0;
        // SAFETY: arrays of one.
        unsafe { c::fmi2GetRealOutputDerivatives(f.c, &VX, 1, &1, &mut d) }
    }),
    ("fmi2DoStep", |f| f.step(H)),
    ("fmi2CancelStep", |f| c::fmi2CancelStep(f.c)),
    ("fmi2GetStatus", |f| {
        let mut s = FMI2_FATAL;
        // SAFETY: a valid pointer.
        unsafe { c::fmi2GetStatus(f.c, FMI2_DO_STEP_STATUS, &mut s) }
    }),
    ("fmi2GetRealStatus", |f| {
        let mut t = f64::NAN;
        // SAFETY: a valid pointer.
        unsafe { c::fmi2GetRealStatus(f.c, FMI2_LAST_SUCCESSFUL_TIME, &mut t) }
    }),
    ("fmi2GetIntegerStatus", |f| {
        let mut i = 0;
        c::fmi2GetIntegerStatus(f.c, FMI2_DO_STEP_STATUS, &mut i)
    }),
    ("fmi2GetBooleanStatus", |f| {
        let mut b = 0;
        // SAFETY: a valid pointer.
        unsafe { c::fmi2GetBooleanStatus(f.c, FMI2_TERMINATED, &mut b) }
    }),
    ("fmi2GetStringStatus", |f| {
        let mut s: fmi2String = null();
        c::fmi2GetStringStatus(f.c, FMI2_PENDING_STATUS, &mut s)
    }),
];

// ------------------------------------------------------------------ the table

/// What a call must do in a state.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// fmi2OK, the instance stays in its state.
    K,
    /// fmi2OK, the instance moves to this state.
    To(Mode),
    /// Not allowed in this state (FMI 2.0 Sec. 4.2.4): fmi2Error, an "illegal call
    /// sequence" message, nothing changes.
    E,
    /// Allowed in this state, but not for this variable (footnote 6 of the table: after
    /// initialization only inputs and tunable parameters): fmi2Error, a message naming
    /// the variable, nothing changes.
    F,
    /// Allowed, but this FMU does not provide it (or has no value of the asked kind):
    /// fmi2Error, a message, nothing changes.
    N,
}

use Expect::{E, F, K, N, To};

/// The states, in the order of the table's columns.
const MODES: [Mode; 6] = [
    Mode::Instantiated,
    Mode::InitializationMode,
    Mode::StepComplete,
    Mode::StepFailed,
    Mode::Terminated,
    Mode::Error,
];

const INST: Expect = To(Mode::Instantiated);
const INIT: Expect = To(Mode::InitializationMode);
const STEP: Expect = To(Mode::StepComplete);
const TERM: Expect = To(Mode::Terminated);

/// FMI 2.0 Sec. 4.2.4 for Co-Simulation, with this FMU's capabilities: no directional
/// derivatives, synchronous steps (fmi2CancelStep only in stepInProgress, which never
/// happens), fmi2GetIntegerStatus and fmi2GetStringStatus with no value to give. The
/// settable variables: `u` (Real input), `substeps` (Integer tunable parameter),
/// `frozen` (Boolean input), `label` (String fixed parameter: not in stepComplete,
/// footnote 6 of the table).
#[rustfmt::skip]
const TABLE: &[(&str, [Expect; 6])] = &[
    //                               instantiated  init  stepComplete  stepFailed  terminated  error
    ("fmi2SetDebugLogging",          [K,    K,    K,    K,    K,    K]),
    ("fmi2SetupExperiment",          [K,    E,    E,    E,    E,    E]),
    ("fmi2EnterInitializationMode",  [INIT, E,    E,    E,    E,    E]),
    ("fmi2ExitInitializationMode",   [E,    STEP, E,    E,    E,    E]),
    ("fmi2Terminate",                [E,    E,    TERM, TERM, E,    E]),
    ("fmi2Reset",                    [INST, INST, INST, INST, INST, INST]),
    ("fmi2GetReal",                  [E,    K,    K,    K,    K,    K]),
    ("fmi2GetInteger",               [E,    K,    K,    K,    K,    K]),
    ("fmi2GetBoolean",               [E,    K,    K,    K,    K,    K]),
    ("fmi2GetString",                [E,    K,    K,    K,    K,    K]),
    ("fmi2SetReal",                  [K,    K,    K,    E,    E,    E]),
    ("fmi2SetInteger",               [K,    K,    K,    E,    E,    E]),
    ("fmi2SetBoolean",               [K,    K,    K,    E,    E,    E]),
    ("fmi2SetString",                [K,    K,    F,    E,    E,    E]),
    ("fmi2GetFMUstate",              [K,    K,    K,    K,    K,    K]),
    ("fmi2SetFMUstate",              [K,    K,    K,    K,    K,    K]),
    ("fmi2FreeFMUstate",             [K,    K,    K,    K,    K,    K]),
    ("fmi2SerializedFMUstateSize",   [K,    K,    K,    K,    K,    K]),
    ("fmi2SerializeFMUstate",        [K,    K,    K,    K,    K,    K]),
    ("fmi2DeSerializeFMUstate",      [K,    K,    K,    K,    K,    K]),
    ("fmi2GetDirectionalDerivative", [N,    N,    N,    N,    N,    N]),
    ("fmi2SetRealInputDerivatives",  [K,    K,    K,    E,    E,    E]),
    ("fmi2GetRealOutputDerivatives", [E,    E,    K,    K,    K,    K]),
    ("fmi2DoStep",                   [E,    E,    K,    E,    E,    E]),
    ("fmi2CancelStep",               [N,    N,    N,    N,    N,    N]),
    ("fmi2GetStatus",                [E,    E,    K,    K,    K,    E]),
    ("fmi2GetRealStatus",            [E,    E,    K,    K,    K,    E]),
    ("fmi2GetIntegerStatus",         [E,    E,    N,    N,    N,    E]),
    ("fmi2GetBooleanStatus",         [E,    E,    K,    K,    K,    E]),
    ("fmi2GetStringStatus",          [E,    E,    N,    N,    N,    E]),
];

fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::Instantiated => "instantiated",
        Mode::InitializationMode => "initialization mode",
        Mode::StepComplete => "step complete",
        Mode::StepFailed => "step failed",
        Mode::Terminated => "terminated",
        Mode::Error => "error",
    }
}

/// Runs `call` (named `name`) on a fresh instance in `mode` and checks it against
/// `expect`. Err: what went wrong.
fn check(name: &str, call: Call, mode: Mode, expect: Expect) -> Result<(), String> {
    let mut f = Fmu::in_mode(mode);
    let before = f.snapshot().ok_or("no snapshot")?;
    let status = call(&mut f);
    let log = f.take_log();
    let after = f.snapshot().ok_or("no snapshot after")?;
    let errors: Vec<&String> = log
        .iter()
        .filter(|(s, cat, _)| *s == FMI2_ERROR && cat == "logStatusError")
        .map(|(_, _, t)| t)
        .collect();
    let want = match expect {
        K | To(_) => FMI2_OK,
        E | F | N => FMI2_ERROR,
    };
    if status != want {
        return Err(format!(
            "returned {}, expected {}",
            status_name(status),
            status_name(want)
        ));
    }
    match expect {
        K if after.mode != mode => Err(format!("moved to {:?}", after.mode)),
        To(m) if after.mode != m => Err(format!("went to {:?}, expected {m:?}", after.mode)),
        K | To(_) if !errors.is_empty() => Err(format!("logged errors {errors:?}")),
        E | F | N if after != before => Err(format!(
            "refused but changed the instance:\n  before {before:?}\n  after  {after:?}"
        )),
        E | F | N if errors.len() != 1 || !errors[0].starts_with(&format!("{name}: ")) => Err(
            format!("refused with the messages {errors:?} (one, naming {name}, expected)"),
        ),
        E if !errors[0].contains(&format!(
            "illegal call sequence: not allowed in state '{}'",
            mode_name(mode)
        )) =>
        {
            Err(format!("refused, but not as illegal here: {:?}", errors[0]))
        }
        F if !errors[0].contains("label (value reference 5)") => Err(format!(
            "refused without naming the variable: {:?}",
            errors[0]
        )),
        _ => Ok(()),
    }
}

fn call_named(name: &str) -> Call {
    CALLS
        .iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no call {name}"))
        .1
}

#[test]
fn every_entry_point_in_every_state_does_what_the_standard_says() {
    // The table covers every entry point that takes an instance, once.
    let mut names: Vec<&str> = TABLE.iter().map(|(n, _)| *n).collect();
    let mut calls: Vec<&str> = CALLS.iter().map(|(n, _)| *n).collect();
    names.sort_unstable();
    calls.sort_unstable();
    assert_eq!(names, calls);
    assert_eq!(names.len(), 30);

    let mut failures = Vec::new();
    for (name, row) in TABLE {
        for (&mode, &expect) in MODES.iter().zip(row) {
            if let Err(e) = check(name, call_named(name), mode, expect) {
                failures.push(format!("{name} in {mode:?} ({expect:?}): {e}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cells differ from FMI 2.0 Sec. 4.2.4:\n{}",
        failures.len(),
        TABLE.len() * MODES.len(),
        failures.join("\n")
    );
}

/// The checker itself can fail: wrong expectations, a refusal that changes something, an
/// accepted call that should have been refused.
#[test]
fn a_wrong_expectation_fails_the_check() {
    // fmi2DoStep after fmi2Terminate is illegal; expecting OK must fail.
    assert!(check("fmi2DoStep", call_named("fmi2DoStep"), Mode::Terminated, K).is_err());
    // fmi2SetReal in stepComplete is legal; expecting a refusal must fail.
    assert!(
        check(
            "fmi2SetReal",
            call_named("fmi2SetReal"),
            Mode::StepComplete,
            E
        )
        .is_err()
    );
    // Wrong target state.
    let term = call_named("fmi2Terminate");
    assert!(check("fmi2Terminate", term, Mode::StepComplete, K).is_err());
    assert!(check("fmi2Terminate", term, Mode::StepComplete, TERM).is_ok());
    // A call that is refused after it has changed something (here: it sets u, then
    // reports an error) is caught by the snapshot comparison.
    let sneaky: Call = |f| {
        f.set_real(VU, 0.25);
        // SAFETY: an array of one: the unknown value reference 99 is refused.
        unsafe { c::fmi2SetReal(f.c, &99, 1, &1.0) }
    };
    let e = check("fmi2SetReal", sneaky, Mode::StepComplete, N).unwrap_err();
    assert!(e.contains("changed the instance"), "{e}");
    // A refusal must name the function that refused.
    let e = check(
        "fmi2GetReal",
        call_named("fmi2SetReal"),
        Mode::Terminated,
        E,
    )
    .unwrap_err();
    assert!(e.contains("naming fmi2GetReal"), "{e}");
}

#[test]
fn the_functions_without_an_instance() {
    // SAFETY: static C strings.
    unsafe {
        assert_eq!(CStr::from_ptr(c::fmi2GetVersion()).to_str(), Ok("2.0"));
        assert_eq!(
            CStr::from_ptr(c::fmi2GetTypesPlatform()).to_str(),
            Ok("default")
        );
    }
    let f = Fmu::new();
    assert_eq!(f.mode(), Some(Mode::Instantiated));
    assert_eq!(f.snapshot().unwrap().model, Decay::new());
    let name = CString::new("mock").unwrap();
    let bad_guid = CString::new("{not-this-one}").unwrap();
    let guid = CString::new(GUID).unwrap();
    let callbacks = fmi2CallbackFunctions::silent();
    let instantiate = |name: fmi2String, ty, guid: fmi2String, cb: *const _| {
        // SAFETY: valid or NULL strings, valid or NULL callbacks.
        unsafe { c::fmi2Instantiate(name, ty, guid, null(), cb, FMI2_FALSE, FMI2_FALSE) }
    };
    // Refused: wrong GUID, Model Exchange, no name, no callbacks.
    assert!(
        instantiate(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            bad_guid.as_ptr(),
            &callbacks
        )
        .is_null()
    );
    assert!(
        instantiate(
            name.as_ptr(),
            FMI2_MODEL_EXCHANGE,
            guid.as_ptr(),
            &callbacks
        )
        .is_null()
    );
    assert!(instantiate(null(), FMI2_CO_SIMULATION, guid.as_ptr(), &callbacks).is_null());
    assert!(instantiate(name.as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), null()).is_null());
}

/// fmi2FreeInstance is allowed in every state and ends the instance: its handle is then
/// refused by every function, as are NULL and a handle that was never issued.
#[test]
fn free_instance_in_every_state_and_calls_on_dead_handles() {
    for mode in MODES {
        let f = Fmu::in_mode(mode);
        let dead = f.c;
        drop(f);
        assert_eq!(api::mode_of::<Decay>(dead), None, "freed in {mode:?}");
        for handle in [dead, null_mut(), 0x1230 as fmi2Component] {
            // Dropping it frees the handle again, which is ignored.
            let mut g = Fmu {
                c: handle,
                log: Box::new(Mutex::new(Vec::new())),
                state: null_mut(),
                time: 0.0,
            };
            for (name, call) in CALLS {
                assert_eq!(
                    call(&mut g),
                    FMI2_ERROR,
                    "{name} on a dead handle ({mode:?})"
                );
            }
        }
    }
}

/// Taken out of the registry while a call runs on it from another thread, an instance is
/// dropped only after that call has ended (`remove` waits for the instance's lock), and no
/// call finds it afterwards: a call never outlives its instance.
#[test]
fn an_instance_removed_while_a_call_runs_on_it_is_dropped_after_the_call() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, mpsc};
    let f = Fmu::in_mode(Mode::StepComplete);
    let handle = f.c as usize;
    let (started, running) = mpsc::channel();
    let ended = Arc::new(AtomicBool::new(false));
    let end = ended.clone();
    let call = std::thread::spawn(move || {
        registry::with_instance::<Decay, _>(handle as fmi2Component, "the long call", |_| {
            started.send(()).expect("send");
            std::thread::sleep(std::time::Duration::from_millis(200));
            end.store(true, Ordering::SeqCst);
        })
        .is_ok()
    });
    running.recv().expect("the call has begun");
    assert!(registry::remove::<Decay>(f.c), "removed");
    assert!(
        ended.load(Ordering::SeqCst),
        "remove returned while the call on the instance was still running"
    );
    assert!(call.join().expect("joined"), "the call ran on its instance");
    assert_eq!(api::mode_of::<Decay>(f.c), None, "no call finds it now");
}

/// The transitions out of the failure states: fmi2SetFMUstate with a state of before
/// the failure leads back to stepping, and the run goes on as if the failure had not
/// been; fmi2Reset returns to the start values.
#[test]
fn a_saved_state_leads_out_of_step_failed_and_error() {
    let mut f = Fmu::in_mode(Mode::StepComplete);
    let good = f.state;
    let x_at = |f: &Fmu| {
        let mut x = f64::NAN;
        // SAFETY: arrays of one.
        let s = unsafe { c::fmi2GetReal(f.c, &VX, 1, &mut x) };
        assert_eq!(s, FMI2_OK);
        x
    };
    assert_eq!(f.step(100.0), FMI2_DISCARD);
    assert_eq!(f.mode(), Some(Mode::StepFailed));
    let mut t = f64::NAN;
    // SAFETY: a valid pointer.
    assert_eq!(
        unsafe { c::fmi2GetRealStatus(f.c, FMI2_LAST_SUCCESSFUL_TIME, &mut t) },
        FMI2_OK
    );
    assert_eq!(t, H, "the failed step is not counted");
    assert_eq!(c::fmi2SetFMUstate(f.c, good), FMI2_OK);
    assert_eq!(f.mode(), Some(Mode::StepComplete));
    assert_eq!(f.step(H), FMI2_OK);
    // Two Euler steps of h = 0.1 from x = 1 with k = 1, u = 0: 0.9².
    assert_eq!(x_at(&f), 0.9 * 0.9);

    // From the error state (a model failure at initialization) a state of a healthy
    // instance of the same FMU, deserialized, leads back as well.
    let bytes = serialized(&f).unwrap();
    let mut e = Fmu::in_mode(Mode::Error);
    let mut s: fmi2FMUstate = null_mut();
    // SAFETY: a buffer of bytes.len() bytes, a valid pointer.
    let st = unsafe { c::fmi2DeSerializeFMUstate(e.c, bytes.as_ptr().cast(), bytes.len(), &mut s) };
    assert_eq!(st, FMI2_OK);
    assert_eq!(c::fmi2SetFMUstate(e.c, s), FMI2_OK);
    assert_eq!(e.mode(), Some(Mode::StepComplete));
    e.time = H;
    assert_eq!(e.step(H), FMI2_OK);
    assert_eq!(x_at(&e), 0.9 * 0.9);

    for mode in MODES {
        let g = Fmu::in_mode(mode);
        assert_eq!(c::fmi2Reset(g.c), FMI2_OK);
        let snap = g.snapshot().unwrap();
        assert_eq!(
            (snap.mode, snap.model),
            (Mode::Instantiated, Decay::new()),
            "{mode:?}"
        );
    }
}

/// Refusals for bad values, in a state where the call itself is allowed: each names the
/// variable and the value, and changes nothing.
#[test]
fn refused_values_name_the_variable_and_change_nothing() {
    let cases: &[(&str, Call, &str)] = &[
        (
            "min of the XML",
            |f| f.set_real(VK, -1.0),
            "k = -1e0 refused",
        ),
        (
            "not finite",
            |f| f.set_real(VU, f64::NAN),
            "u = NaN refused",
        ),
        (
            "an output",
            |f| f.set_real(VX, 2.0),
            "x (value reference 0) is output",
        ),
        (
            "wrong type",
            |f| {
                // SAFETY: arrays of one.
                unsafe { c::fmi2SetInteger(f.c, &VU, 1, &3) }
            },
            "variable u (value reference 1) is of type Real",
        ),
        (
            "unknown reference",
            |f| f.set_real(77, 1.0),
            "unknown value reference 77",
        ),
        (
            "a later bad value of a batch",
            |f| {
                let vr = [VU, VK];
                let x = [0.75, -2.0];
                // SAFETY: arrays of two.
                unsafe { c::fmi2SetReal(f.c, vr.as_ptr(), 2, x.as_ptr()) }
            },
            "k = -2e0 refused",
        ),
        (
            "a step of another time",
            |f| c::fmi2DoStep(f.c, 5.0, H, FMI2_TRUE),
            "currentCommunicationPoint = 5e0",
        ),
        (
            "a step of zero length",
            |f| c::fmi2DoStep(f.c, f.time, 0.0, FMI2_TRUE),
            "communicationStepSize = 0e0",
        ),
    ];
    for (what, call, text) in cases {
        let mode = if what.contains("step") {
            Mode::StepComplete
        } else {
            Mode::InitializationMode
        };
        let mut f = Fmu::in_mode(mode);
        let before = f.snapshot().unwrap();
        assert_eq!(call(&mut f), FMI2_ERROR, "{what}");
        assert_eq!(f.snapshot().unwrap(), before, "{what}: refused but changed");
        let log = f.take_log();
        assert!(
            log.iter()
                .any(|(s, _, t)| *s == FMI2_ERROR && t.contains(text)),
            "{what}: {log:?} does not say {text:?}"
        );
    }
}

/// A value that is not finite is never handed out with fmi2OK: the getter refuses it,
/// naming the variable and the value, and changes nothing. dx/dt = −k x + u at x = 1 with
/// k = 1e308, u = −1e308 overflows to −∞ (the model does not check it; the layer does).
#[test]
fn a_value_that_is_not_finite_is_refused_where_it_is_handed_out() {
    let f = Fmu::new();
    assert_eq!(f.set_real(VK, 1e308), FMI2_OK);
    assert_eq!(
        c::fmi2SetupExperiment(f.c, FMI2_TRUE, 1e-6, 0.0, FMI2_FALSE, 0.0),
        FMI2_OK
    );
    assert_eq!(c::fmi2EnterInitializationMode(f.c), FMI2_OK);
    assert_eq!(f.set_real(VU, -1e308), FMI2_OK);
    assert_eq!(c::fmi2ExitInitializationMode(f.c), FMI2_OK);
    f.take_log();
    let before = f.snapshot().unwrap();
    let mut d = 0.0;
    // SAFETY: arrays of one.
    let s = unsafe { c::fmi2GetRealOutputDerivatives(f.c, &VX, 1, &1, &mut d) };
    assert_eq!(s, FMI2_ERROR);
    assert_eq!(f.snapshot().unwrap(), before, "refused but changed");
    let log = f.take_log();
    let text = "d^1/dt^1 of output x = -inf is not finite";
    assert!(
        log.iter()
            .any(|(s, _, t)| *s == FMI2_ERROR && t.contains(text)),
        "{log:?} does not say {text:?}"
    );
    // The finite output itself is handed out.
    let mut x = f64::NAN;
    // SAFETY: arrays of one.
    assert_eq!(unsafe { c::fmi2GetReal(f.c, &VX, 1, &mut x) }, FMI2_OK);
    assert_eq!(x, 1.0);
}

/// The getters buffer the values: a refused call writes nothing into the caller's array,
/// also beyond the 16 values buffered on the stack; a refused set changes no value.
#[test]
fn a_refused_get_writes_nothing_and_a_refused_set_changes_nothing() {
    let f = Fmu::in_mode(Mode::StepComplete);
    for n in [2usize, 20] {
        let mut vrs = vec![VX; n];
        let mut out = vec![-7.0; n];
        // SAFETY: arrays of n.
        let s = unsafe { c::fmi2GetReal(f.c, vrs.as_ptr(), n, out.as_mut_ptr()) };
        assert_eq!(s, FMI2_OK);
        assert!(out.iter().all(|&x| x == out[0] && x != -7.0), "{out:?}");
        vrs[n - 1] = 99;
        out.fill(-7.0);
        // SAFETY: arrays of n.
        let s = unsafe { c::fmi2GetReal(f.c, vrs.as_ptr(), n, out.as_mut_ptr()) };
        assert_eq!(s, FMI2_ERROR);
        assert!(out.iter().all(|&x| x == -7.0), "{out:?}");
    }
    let get_u = || {
        let mut u = f64::NAN;
        // SAFETY: arrays of one.
        assert_eq!(unsafe { c::fmi2GetReal(f.c, &VU, 1, &mut u) }, FMI2_OK);
        u
    };
    let u0 = get_u();
    // SAFETY: arrays of two.
    let s = unsafe { c::fmi2SetReal(f.c, [VU, VU].as_ptr(), 2, [u0 + 2.0, f64::NAN].as_ptr()) };
    assert_eq!(s, FMI2_ERROR);
    assert_eq!(get_u(), u0);
    // SAFETY: arrays of two.
    let s = unsafe { c::fmi2SetReal(f.c, [VU, VU].as_ptr(), 2, [u0 + 2.0, u0 + 3.0].as_ptr()) };
    assert_eq!(s, FMI2_OK);
    assert_eq!(get_u(), u0 + 3.0, "set in order");
    let mut label: [fmi2String; 2] = [std::ptr::null(); 2];
    // SAFETY: arrays of two.
    let s = unsafe { c::fmi2GetString(f.c, [VLABEL, 99].as_ptr(), 2, label.as_mut_ptr()) };
    assert_eq!(s, FMI2_ERROR);
    assert!(label.iter().all(|p| p.is_null()));
    // SAFETY: arrays of one; the string lives until the next call.
    let s = unsafe { c::fmi2GetString(f.c, &VLABEL, 1, label.as_mut_ptr()) };
    assert_eq!(s, FMI2_OK);
    // SAFETY: a NUL-terminated string of the instance.
    assert_eq!(
        unsafe { std::ffi::CStr::from_ptr(label[0]) }.to_str(),
        Ok("decay")
    );
}
