//! The FMI 2.0 functions (common and Co-Simulation), generic over the model. Each one
//! catches panics, checks its pointers and dispatches to [`Instance`]; nothing else
//! happens here. [`crate::export_fmi2!`] exports them under their C names for one model.
//! Functions a model does not support log the reason and return fmi2Error.
#![allow(non_snake_case)]
#![allow(clippy::missing_safety_doc)]

use crate::description::VarType;
use crate::instance::{CallResult, Category, CoSimModel, Instance, Mode, Value, c_str, log_with};
use crate::registry;
use crate::types::*;
use std::ffi::{CStr, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};

fn panic_text(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

/// Runs `f` on the instance behind `c` (a live handle of this model, not in use by
/// another call), catching panics: a panic is logged and puts the instance into the
/// error state.
pub fn with<M: CoSimModel>(
    c: fmi2Component,
    func: &str,
    f: impl FnOnce(&mut Instance<M>) -> CallResult,
) -> fmi2Status {
    let r = registry::with_instance::<M, _>(c, func, |inst| {
        match catch_unwind(AssertUnwindSafe(|| f(&mut *inst))) {
            Ok(Ok(())) => FMI2_OK,
            Ok(Err(s)) => s,
            Err(p) => {
                let text = panic_text(p);
                let _ = catch_unwind(AssertUnwindSafe(|| {
                    inst.force_error(func, &format!("internal error (panic): {text}"));
                }));
                FMI2_ERROR
            }
        }
    });
    r.unwrap_or(FMI2_ERROR)
}

/// A slice from a pointer and a length (NULL is fine for length 0).
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the caller passes an array of n elements.
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the caller passes an array of n elements.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

fn null_arg<M: CoSimModel>(inst: &Instance<M>, func: &str, what: &str) -> fmi2Status {
    inst.error(func, format!("argument {what} is NULL"))
}

impl<M: CoSimModel> Instance<M> {
    /// After a panic: log and enter the error state.
    fn force_error(&mut self, func: &str, msg: &str) {
        self.error(func, msg);
        self.enter_error();
    }
}

// ---------------------------------------------------------------- common functions

pub fn fmi2GetTypesPlatform() -> *const fmi2Char {
    TYPES_PLATFORM.as_ptr()
}

pub fn fmi2GetVersion() -> *const fmi2Char {
    VERSION.as_ptr()
}

pub unsafe fn fmi2SetDebugLogging<M: CoSimModel>(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    const F: &str = "fmi2SetDebugLogging";
    with::<M>(c, F, |inst| {
        // SAFETY: an array of nCategories strings.
        let Some(cats) = (unsafe { slice(categories, nCategories) }) else {
            return Err(null_arg(inst, F, "categories"));
        };
        let mut names = Vec::with_capacity(cats.len());
        for &s in cats {
            // SAFETY: NUL-terminated strings.
            match unsafe { c_str(s) } {
                Some(n) => names.push(n),
                None => return Err(null_arg(inst, F, "categories[i]")),
            }
        }
        inst.set_debug_logging(loggingOn != FMI2_FALSE, &names)
    })
}

pub unsafe fn fmi2Instantiate<M: CoSimModel>(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    _fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let r = catch_unwind(AssertUnwindSafe(|| {
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        // SAFETY: a valid fmi2CallbackFunctions; it is copied.
        let callbacks = unsafe { *functions };
        // SAFETY: NUL-terminated strings or NULL.
        let name = unsafe { c_str(instanceName) };
        let guid = unsafe { c_str(fmuGUID) };
        let d = M::DESCRIPTION;
        let shown = name
            .clone()
            .unwrap_or_else(|| d.model_identifier.to_string());
        let shown_c = std::ffi::CString::new(shown.replace('\0', " ")).expect("no NUL");
        let refuse = |msg: String| {
            log_with(
                &callbacks,
                &shown_c,
                FMI2_ERROR,
                Category::Error,
                &format!("fmi2Instantiate: {msg}"),
            );
            std::ptr::null_mut()
        };
        let Some(name) = name.filter(|n| !n.is_empty()) else {
            return refuse("instanceName is NULL or empty".into());
        };
        if fmuType != FMI2_CO_SIMULATION {
            return refuse(format!(
                "fmuType {fmuType} is not supported: {} is a Co-Simulation FMU (fmi2CoSimulation = 1)",
                d.model_identifier
            ));
        }
        match guid {
            Some(g) if g == d.guid => {}
            Some(g) => {
                return refuse(format!(
                    "GUID '{g}' does not match this FMU's GUID '{}'",
                    d.guid
                ));
            }
            None => return refuse("fmuGUID is NULL".into()),
        }
        let inst = Instance::<M>::new(&name, callbacks, loggingOn != FMI2_FALSE);
        inst.log(
            FMI2_OK,
            Category::Events,
            &format!(
                "instantiated '{name}' ({}, GUID {})",
                d.model_identifier, d.guid
            ),
        );
        registry::insert(inst)
    }));
    r.unwrap_or(std::ptr::null_mut())
}

pub unsafe fn fmi2FreeInstance<M: CoSimModel>(c: fmi2Component) {
    // Refused (ignored) while another call on the instance runs; a stale handle is ignored.
    let mine = registry::with_instance::<M, _>(c, "fmi2FreeInstance", |_| ()).is_ok();
    if mine {
        let _ = catch_unwind(AssertUnwindSafe(|| registry::remove::<M>(c)));
    }
}

pub fn fmi2SetupExperiment<M: CoSimModel>(
    c: fmi2Component,
    toleranceDefined: fmi2Boolean,
    tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    with::<M>(c, "fmi2SetupExperiment", |inst| {
        inst.setup_experiment(
            (toleranceDefined != FMI2_FALSE).then_some(tolerance),
            startTime,
            (stopTimeDefined != FMI2_FALSE).then_some(stopTime),
        )
    })
}

pub fn fmi2EnterInitializationMode<M: CoSimModel>(c: fmi2Component) -> fmi2Status {
    with::<M>(c, "fmi2EnterInitializationMode", |i| {
        i.enter_initialization_mode()
    })
}

pub fn fmi2ExitInitializationMode<M: CoSimModel>(c: fmi2Component) -> fmi2Status {
    with::<M>(c, "fmi2ExitInitializationMode", |i| {
        i.exit_initialization_mode()
    })
}

pub fn fmi2Terminate<M: CoSimModel>(c: fmi2Component) -> fmi2Status {
    with::<M>(c, "fmi2Terminate", |i| i.terminate())
}

pub fn fmi2Reset<M: CoSimModel>(c: fmi2Component) -> fmi2Status {
    with::<M>(c, "fmi2Reset", |i| i.reset())
}

/// fmi2GetXXX: reads `vr` into `out` with `conv`, through a buffer (on the stack for up
/// to 16 values), so that a refused call writes nothing.
unsafe fn get_values<M: CoSimModel, T: Copy + Default>(
    c: fmi2Component,
    func: &'static str,
    vr: *const fmi2ValueReference,
    nvr: usize,
    out: *mut T,
    types: &'static [VarType],
    conv: impl Fn(Value) -> T,
) -> fmi2Status {
    with::<M>(c, func, |inst| {
        // SAFETY: arrays of nvr elements.
        let (Some(vrs), Some(dst)) = (unsafe { slice(vr, nvr) }, unsafe { slice_mut(out, nvr) })
        else {
            return Err(null_arg(inst, func, "vr or value"));
        };
        let (mut stack, mut heap) = ([T::default(); 16], Vec::new());
        let buf = if nvr <= stack.len() {
            &mut stack[..nvr]
        } else {
            heap.resize(nvr, T::default());
            &mut heap[..]
        };
        let mut k = 0;
        inst.get(func, vrs, types, |v| {
            buf[k] = conv(v);
            k += 1;
        })?;
        dst.copy_from_slice(buf);
        Ok(())
    })
}

/// fmi2SetXXX: converts `values` with `conv` and sets them.
unsafe fn set_values<M: CoSimModel, T: Copy>(
    c: fmi2Component,
    func: &'static str,
    vr: *const fmi2ValueReference,
    nvr: usize,
    values: *const T,
    types: &'static [VarType],
    conv: impl Fn(T) -> Option<Value>,
) -> fmi2Status {
    with::<M>(c, func, |inst| {
        // SAFETY: arrays of nvr elements.
        let (Some(vrs), Some(src)) = (unsafe { slice(vr, nvr) }, unsafe { slice(values, nvr) })
        else {
            return Err(null_arg(inst, func, "vr or value"));
        };
        inst.set(func, vrs, |i| conv(src[i]), types)
    })
}

const REAL: &[VarType] = &[VarType::Real];
const INTEGER: &[VarType] = &[VarType::Integer, VarType::Enumeration];
const BOOLEAN: &[VarType] = &[VarType::Boolean];
const STRING: &[VarType] = &[VarType::String];

pub unsafe fn fmi2GetReal<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    // SAFETY: forwarded arrays.
    unsafe {
        get_values::<M, _>(c, "fmi2GetReal", vr, nvr, value, REAL, |x| {
            if let Value::Real(r) = x { r } else { f64::NAN }
        })
    }
}

pub unsafe fn fmi2GetInteger<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    // SAFETY: forwarded arrays.
    unsafe {
        get_values::<M, _>(c, "fmi2GetInteger", vr, nvr, value, INTEGER, |x| {
            if let Value::Integer(i) = x { i } else { 0 }
        })
    }
}

pub unsafe fn fmi2GetBoolean<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    // SAFETY: forwarded arrays.
    unsafe {
        get_values::<M, _>(c, "fmi2GetBoolean", vr, nvr, value, BOOLEAN, |x| {
            c_int::from(matches!(x, Value::Boolean(true)))
        })
    }
}

pub unsafe fn fmi2GetString<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2String,
) -> fmi2Status {
    // SAFETY: forwarded arrays.
    unsafe {
        with::<M>(c, "fmi2GetString", |inst| {
            let (Some(vrs), Some(dst)) = (slice(vr, nvr), slice_mut(value, nvr)) else {
                return Err(null_arg(inst, "fmi2GetString", "vr or value"));
            };
            let mut texts = Vec::with_capacity(nvr);
            inst.get("fmi2GetString", vrs, STRING, |x| {
                texts.push(if let Value::String(s) = x {
                    s
                } else {
                    String::new()
                })
            })?;
            for (d, s) in dst.iter_mut().zip(inst.keep_strings(texts)) {
                *d = s.as_ptr();
            }
            Ok(())
        })
    }
}

pub unsafe fn fmi2SetReal<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    // SAFETY: forwarded arrays.
    unsafe {
        set_values::<M, _>(c, "fmi2SetReal", vr, nvr, value, REAL, |x| {
            Some(Value::Real(x))
        })
    }
}

pub unsafe fn fmi2SetInteger<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    // SAFETY: forwarded arrays.
    unsafe {
        set_values::<M, _>(c, "fmi2SetInteger", vr, nvr, value, INTEGER, |x| {
            Some(Value::Integer(x))
        })
    }
}

pub unsafe fn fmi2SetBoolean<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    // SAFETY: forwarded arrays.
    unsafe {
        set_values::<M, _>(c, "fmi2SetBoolean", vr, nvr, value, BOOLEAN, |x| {
            Some(Value::Boolean(x != FMI2_FALSE))
        })
    }
}

pub unsafe fn fmi2SetString<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    // SAFETY: forwarded arrays; each string is NUL-terminated or NULL (refused).
    unsafe {
        set_values::<M, _>(c, "fmi2SetString", vr, nvr, value, STRING, |x| {
            c_str(x).map(Value::String)
        })
    }
}

pub unsafe fn fmi2GetFMUstate<M: CoSimModel>(
    c: fmi2Component,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    const F: &str = "fmi2GetFMUstate";
    with::<M>(c, F, |inst| {
        if state.is_null() {
            return Err(null_arg(inst, F, "FMUstate"));
        }
        // SAFETY: a valid pointer to an fmi2FMUstate (NULL or one of ours).
        let existing = unsafe { *state };
        let s = inst.get_fmu_state(existing)?;
        // SAFETY: as above.
        unsafe { *state = s };
        Ok(())
    })
}

pub fn fmi2SetFMUstate<M: CoSimModel>(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    with::<M>(c, "fmi2SetFMUstate", |inst| inst.set_fmu_state(state))
}

pub unsafe fn fmi2FreeFMUstate<M: CoSimModel>(
    c: fmi2Component,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    const F: &str = "fmi2FreeFMUstate";
    with::<M>(c, F, |inst| {
        if state.is_null() {
            return Err(null_arg(inst, F, "FMUstate"));
        }
        // SAFETY: a valid pointer to an fmi2FMUstate.
        inst.free_fmu_state(unsafe { *state })?;
        // SAFETY: as above.
        unsafe { *state = std::ptr::null_mut() };
        Ok(())
    })
}

pub unsafe fn fmi2SerializedFMUstateSize<M: CoSimModel>(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    const F: &str = "fmi2SerializedFMUstateSize";
    with::<M>(c, F, |inst| {
        if size.is_null() {
            return Err(null_arg(inst, F, "size"));
        }
        let n = inst.serialize_fmu_state(F, state)?.len();
        // SAFETY: a valid pointer.
        unsafe { *size = n };
        Ok(())
    })
}

pub unsafe fn fmi2SerializeFMUstate<M: CoSimModel>(
    c: fmi2Component,
    state: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    const F: &str = "fmi2SerializeFMUstate";
    with::<M>(c, F, |inst| {
        let bytes = inst.serialize_fmu_state(F, state)?;
        if size < bytes.len() {
            return Err(inst.error(
                F,
                format!(
                    "buffer of {size} bytes is too small for {} bytes",
                    bytes.len()
                ),
            ));
        }
        // SAFETY: a buffer of `size` bytes.
        let Some(dst) = (unsafe { slice_mut(serializedState as *mut u8, bytes.len()) }) else {
            return Err(null_arg(inst, F, "serializedState"));
        };
        dst.copy_from_slice(&bytes);
        Ok(())
    })
}

pub unsafe fn fmi2DeSerializeFMUstate<M: CoSimModel>(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    const F: &str = "fmi2DeSerializeFMUstate";
    with::<M>(c, F, |inst| {
        // SAFETY: a buffer of `size` bytes.
        let Some(bytes) = (unsafe { slice(serializedState as *const u8, size) }) else {
            return Err(null_arg(inst, F, "serializedState"));
        };
        if state.is_null() {
            return Err(null_arg(inst, F, "FMUstate"));
        }
        // SAFETY: a valid pointer to an fmi2FMUstate (NULL or one to reuse).
        let existing = unsafe { *state };
        let s = inst.deserialize_fmu_state(bytes, existing)?;
        // SAFETY: a valid pointer.
        unsafe { *state = s };
        Ok(())
    })
}

pub fn fmi2GetDirectionalDerivative<M: CoSimModel>(
    c: fmi2Component,
    _vUnknown_ref: *const fmi2ValueReference,
    _nUnknown: usize,
    _vKnown_ref: *const fmi2ValueReference,
    _nKnown: usize,
    _dvKnown: *const fmi2Real,
    _dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    const F: &str = "fmi2GetDirectionalDerivative";
    with::<M>(c, F, |inst| {
        Err(inst.error(F, "not supported (providesDirectionalDerivative = false)"))
    })
}

// ---------------------------------------------------------------- co-simulation

pub unsafe fn fmi2SetRealInputDerivatives<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *const fmi2Real,
) -> fmi2Status {
    const F: &str = "fmi2SetRealInputDerivatives";
    with::<M>(c, F, |inst| {
        // SAFETY: arrays of nvr elements.
        let arrays = unsafe { (slice(vr, nvr), slice(order, nvr), slice(value, nvr)) };
        let (Some(vrs), Some(ord), Some(vals)) = arrays else {
            return Err(null_arg(inst, F, "vr, order or value"));
        };
        inst.set_input_derivatives(vrs, ord, vals)
    })
}

pub unsafe fn fmi2GetRealOutputDerivatives<M: CoSimModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *mut fmi2Real,
) -> fmi2Status {
    const F: &str = "fmi2GetRealOutputDerivatives";
    with::<M>(c, F, |inst| {
        // SAFETY: arrays of nvr elements.
        let arrays = unsafe { (slice(vr, nvr), slice(order, nvr), slice_mut(value, nvr)) };
        let (Some(vrs), Some(ord), Some(dst)) = arrays else {
            return Err(null_arg(inst, F, "vr, order or value"));
        };
        let vals = inst.output_derivatives(vrs, ord)?;
        dst.copy_from_slice(&vals);
        Ok(())
    })
}

pub fn fmi2DoStep<M: CoSimModel>(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    with::<M>(c, "fmi2DoStep", |inst| {
        inst.do_step(currentCommunicationPoint, communicationStepSize)
    })
}

pub fn fmi2CancelStep<M: CoSimModel>(c: fmi2Component) -> fmi2Status {
    const F: &str = "fmi2CancelStep";
    with::<M>(c, F, |inst| {
        Err(inst.error(
            F,
            "not supported: fmi2DoStep is synchronous and never returns fmi2Pending",
        ))
    })
}

pub unsafe fn fmi2GetStatus<M: CoSimModel>(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    const F: &str = "fmi2GetStatus";
    with::<M>(c, F, |inst| {
        if value.is_null() {
            return Err(null_arg(inst, F, "value"));
        }
        let v = inst.status(s)?;
        // SAFETY: a valid pointer.
        unsafe { *value = v };
        Ok(())
    })
}

pub unsafe fn fmi2GetRealStatus<M: CoSimModel>(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    const F: &str = "fmi2GetRealStatus";
    with::<M>(c, F, |inst| {
        if value.is_null() {
            return Err(null_arg(inst, F, "value"));
        }
        let v = inst.real_status(s)?;
        // SAFETY: a valid pointer.
        unsafe { *value = v };
        Ok(())
    })
}

pub fn fmi2GetIntegerStatus<M: CoSimModel>(
    c: fmi2Component,
    s: fmi2StatusKind,
    _value: *mut fmi2Integer,
) -> fmi2Status {
    const F: &str = "fmi2GetIntegerStatus";
    with::<M>(c, F, |inst| {
        inst.require(F, crate::instance::masks::STATUS)?;
        Err(inst.error(F, format!("status kind {s} has no Integer value")))
    })
}

pub unsafe fn fmi2GetBooleanStatus<M: CoSimModel>(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    const F: &str = "fmi2GetBooleanStatus";
    with::<M>(c, F, |inst| {
        if value.is_null() {
            return Err(null_arg(inst, F, "value"));
        }
        let v = inst.boolean_status(s)?;
        // SAFETY: a valid pointer.
        unsafe { *value = c_int::from(v) };
        Ok(())
    })
}

pub fn fmi2GetStringStatus<M: CoSimModel>(
    c: fmi2Component,
    s: fmi2StatusKind,
    _value: *mut fmi2String,
) -> fmi2Status {
    const F: &str = "fmi2GetStringStatus";
    with::<M>(c, F, |inst| {
        inst.require(F, crate::instance::masks::STATUS)?;
        Err(inst.error(
            F,
            format!(
                "status kind {s} has no String value (fmi2PendingStatus: steps are synchronous)"
            ),
        ))
    })
}

/// `fmi2Instantiate` of a Co-Simulation instance with this FMU's GUID and no callbacks,
/// for in-process callers (the benchmark, tests). NULL on failure.
pub fn instantiate_silent<M: CoSimModel>(name: &CStr) -> fmi2Component {
    let callbacks = fmi2CallbackFunctions::silent();
    let guid = std::ffi::CString::new(M::DESCRIPTION.guid).expect("GUID has no NUL");
    // SAFETY: valid strings and callbacks; the FMU copies them.
    unsafe {
        fmi2Instantiate::<M>(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            guid.as_ptr(),
            std::ptr::null(),
            &callbacks,
            FMI2_FALSE,
            FMI2_FALSE,
        )
    }
}

/// The instance state of a component (for tests).
pub fn mode_of<M: CoSimModel>(c: fmi2Component) -> Option<Mode> {
    registry::with_instance::<M, _>(c, "mode_of", |inst| inst.mode()).ok()
}

/// The version string as a Rust string.
pub fn version() -> &'static str {
    // SAFETY: a static C string literal.
    unsafe { CStr::from_ptr(fmi2GetVersion()) }
        .to_str()
        .unwrap_or("2.0")
}
