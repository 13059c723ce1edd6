//! The FMI 2.0 C types (`fmi2TypesPlatform.h`, `fmi2FunctionTypes.h`), declared once
//! here so that the product builds without bindgen/libclang (rust-fmi's `fmi-sys`
//! generates them at build time; it is used by the tests' importer only).
//!
//! C enums are passed as `c_int` with named constants: a Rust `enum` must never receive
//! a value outside its variants, which a foreign caller cannot promise.
#![allow(non_camel_case_types, non_snake_case)]

use std::ffi::{c_char, c_int, c_uint, c_void};

/// Opaque instance pointer.
pub type fmi2Component = *mut c_void;
/// The importer's pointer handed back in callbacks.
pub type fmi2ComponentEnvironment = *mut c_void;
/// Opaque FMU state pointer.
pub type fmi2FMUstate = *mut c_void;
/// Value reference.
pub type fmi2ValueReference = c_uint;
/// Real.
pub type fmi2Real = f64;
/// Integer.
pub type fmi2Integer = c_int;
/// Boolean (0 or 1).
pub type fmi2Boolean = c_int;
/// Character.
pub type fmi2Char = c_char;
/// NUL-terminated string.
pub type fmi2String = *const fmi2Char;
/// Byte of a serialized FMU state.
pub type fmi2Byte = c_char;

/// fmi2True.
pub const FMI2_TRUE: fmi2Boolean = 1;
/// fmi2False.
pub const FMI2_FALSE: fmi2Boolean = 0;

/// fmi2Status.
pub type fmi2Status = c_int;
/// fmi2OK.
pub const FMI2_OK: fmi2Status = 0;
/// fmi2Warning.
pub const FMI2_WARNING: fmi2Status = 1;
/// fmi2Discard.
pub const FMI2_DISCARD: fmi2Status = 2;
/// fmi2Error.
pub const FMI2_ERROR: fmi2Status = 3;
/// fmi2Fatal.
pub const FMI2_FATAL: fmi2Status = 4;
/// fmi2Pending.
pub const FMI2_PENDING: fmi2Status = 5;

/// fmi2Type.
pub type fmi2Type = c_int;
/// fmi2ModelExchange.
pub const FMI2_MODEL_EXCHANGE: fmi2Type = 0;
/// fmi2CoSimulation.
pub const FMI2_CO_SIMULATION: fmi2Type = 1;

/// fmi2StatusKind.
pub type fmi2StatusKind = c_int;
/// fmi2DoStepStatus.
pub const FMI2_DO_STEP_STATUS: fmi2StatusKind = 0;
/// fmi2PendingStatus.
pub const FMI2_PENDING_STATUS: fmi2StatusKind = 1;
/// fmi2LastSuccessfulTime.
pub const FMI2_LAST_SUCCESSFUL_TIME: fmi2StatusKind = 2;
/// fmi2Terminated.
pub const FMI2_TERMINATED: fmi2StatusKind = 3;

/// The printf-style logger: (environment, instance name, status, category, format, ...).
pub type fmi2CallbackLogger = Option<
    unsafe extern "C" fn(
        fmi2ComponentEnvironment,
        fmi2String,
        fmi2Status,
        fmi2String,
        fmi2String,
        ...
    ),
>;
/// calloc-like allocator (unused: canNotUseMemoryManagementFunctions).
pub type fmi2CallbackAllocateMemory = Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>;
/// free-like deallocator (unused).
pub type fmi2CallbackFreeMemory = Option<unsafe extern "C" fn(*mut c_void)>;
/// Asynchronous step notification (unused: no asynchronous steps).
pub type fmi2StepFinished = Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>;

/// fmi2CallbackFunctions.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct fmi2CallbackFunctions {
    /// Logger.
    pub logger: fmi2CallbackLogger,
    /// Allocator.
    pub allocateMemory: fmi2CallbackAllocateMemory,
    /// Deallocator.
    pub freeMemory: fmi2CallbackFreeMemory,
    /// Step finished.
    pub stepFinished: fmi2StepFinished,
    /// Environment pointer for the logger.
    pub componentEnvironment: fmi2ComponentEnvironment,
}

impl fmi2CallbackFunctions {
    /// No callbacks at all (no logging): for in-process callers such as the benchmark.
    pub const fn silent() -> Self {
        fmi2CallbackFunctions {
            logger: None,
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: std::ptr::null_mut(),
        }
    }
}

/// `fmi2GetTypesPlatform()`.
pub const TYPES_PLATFORM: &std::ffi::CStr = c"default";
/// `fmi2GetVersion()`.
pub const VERSION: &std::ffi::CStr = c"2.0";

/// Name of a status for messages.
pub fn status_name(s: fmi2Status) -> &'static str {
    match s {
        FMI2_OK => "fmi2OK",
        FMI2_WARNING => "fmi2Warning",
        FMI2_DISCARD => "fmi2Discard",
        FMI2_ERROR => "fmi2Error",
        FMI2_FATAL => "fmi2Fatal",
        FMI2_PENDING => "fmi2Pending",
        _ => "(unknown status)",
    }
}
