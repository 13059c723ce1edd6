//! A minimal FMI 2.0 Co-Simulation importer for the FMUs' shared libraries: `dlopen` of
//! the `.so` (each library loaded privately, `RTLD_LOCAL`, so two FMUs exporting the same
//! `fmi2*` names coexist), the functions found with `dlsym`, and variables addressed by
//! name through the FMU's `modelDescription.xml`. It calls the C API exactly as an
//! importer would, for the benchmark and the master of our own (no logger: messages are
//! dropped; a failing call reports its status).

use fmi_build::Description;
use fmi_export::types::*;
use pkm_core::error::{Error, Result};
use std::ffi::{CString, c_int, c_void};
use std::path::Path;

type Instantiate = unsafe extern "C" fn(
    fmi2String,
    fmi2Type,
    fmi2String,
    fmi2String,
    *const fmi2CallbackFunctions,
    fmi2Boolean,
    fmi2Boolean,
) -> fmi2Component;
type Free = unsafe extern "C" fn(fmi2Component);
type Setup =
    unsafe extern "C" fn(fmi2Component, fmi2Boolean, f64, f64, fmi2Boolean, f64) -> fmi2Status;
type Plain = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
type RealIo = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *mut fmi2Real,
) -> fmi2Status;
type IntSet = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2Integer,
) -> fmi2Status;
type Derivatives = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2Integer,
    *mut fmi2Real,
) -> fmi2Status;
type DoStep = unsafe extern "C" fn(fmi2Component, f64, f64, fmi2Boolean) -> fmi2Status;

/// One loaded FMU library with its model description.
pub struct FmuLibrary {
    handle: *mut c_void,
    /// The model description.
    pub description: Description,
    instantiate: Instantiate,
    free: Free,
    setup: Setup,
    enter_init: Plain,
    exit_init: Plain,
    get_real: RealIo,
    set_real: RealIo,
    set_integer: IntSet,
    set_input_derivatives: Derivatives,
    get_output_derivatives: Derivatives,
    do_step: DoStep,
}

fn dl_error() -> String {
    // SAFETY: dlerror returns NULL or a NUL-terminated message.
    let e = unsafe { libc::dlerror() };
    if e.is_null() {
        "unknown error".into()
    } else {
        // SAFETY: as above.
        unsafe { std::ffi::CStr::from_ptr(e) }
            .to_string_lossy()
            .into_owned()
    }
}

impl FmuLibrary {
    /// Loads the shared library `so` of the FMU described by `xml`.
    pub fn load(so: &Path, xml: &str) -> Result<Self> {
        let path = CString::new(so.as_os_str().as_encoded_bytes())
            .map_err(|_| Error::Io(format!("{}: NUL in path", so.display())))?;
        // SAFETY: a valid path; the library's initialisers are the FMU's (none run code
        // beyond Rust's runtime set-up).
        let handle = unsafe { libc::dlopen(path.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
        if handle.is_null() {
            return Err(Error::Io(format!(
                "cannot load {}: {} (build it with `cargo build --release`)",
                so.display(),
                dl_error()
            )));
        }
        let sym = |name: &str| -> Result<*mut c_void> {
            let c = CString::new(name).expect("no NUL");
            // SAFETY: a live handle and a NUL-terminated name.
            let p = unsafe { libc::dlsym(handle, c.as_ptr()) };
            if p.is_null() {
                Err(Error::Io(format!("{}: no symbol {name}", so.display())))
            } else {
                Ok(p)
            }
        };
        // SAFETY: each symbol is the FMI 2.0 function of that name, whose C signature is
        // the type it is transmuted to.
        unsafe {
            Ok(FmuLibrary {
                instantiate: std::mem::transmute::<*mut c_void, Instantiate>(sym(
                    "fmi2Instantiate",
                )?),
                free: std::mem::transmute::<*mut c_void, Free>(sym("fmi2FreeInstance")?),
                setup: std::mem::transmute::<*mut c_void, Setup>(sym("fmi2SetupExperiment")?),
                enter_init: std::mem::transmute::<*mut c_void, Plain>(sym(
                    "fmi2EnterInitializationMode",
                )?),
                exit_init: std::mem::transmute::<*mut c_void, Plain>(sym(
                    "fmi2ExitInitializationMode",
                )?),
                get_real: std::mem::transmute::<*mut c_void, RealIo>(sym("fmi2GetReal")?),
                set_real: std::mem::transmute::<*mut c_void, RealIo>(sym("fmi2SetReal")?),
                set_integer: std::mem::transmute::<*mut c_void, IntSet>(sym("fmi2SetInteger")?),
                set_input_derivatives: std::mem::transmute::<*mut c_void, Derivatives>(sym(
                    "fmi2SetRealInputDerivatives",
                )?),
                get_output_derivatives: std::mem::transmute::<*mut c_void, Derivatives>(sym(
                    "fmi2GetRealOutputDerivatives",
                )?),
                do_step: std::mem::transmute::<*mut c_void, DoStep>(sym("fmi2DoStep")?),
                handle,
                description: fmi_build::parse(xml),
            })
        }
    }

    /// The value reference of the variable `name`.
    pub fn vr(&self, name: &str) -> Result<fmi2ValueReference> {
        self.description
            .variables
            .iter()
            .find(|v| v.name == name)
            .map(|v| v.vr)
            .ok_or_else(|| {
                Error::Io(format!(
                    "{} has no variable {name}",
                    self.description.model_identifier
                ))
            })
    }

    /// A new Co-Simulation instance (no logger).
    pub fn instantiate(&self, name: &str) -> Result<Slave<'_>> {
        let name_c = CString::new(name).expect("no NUL");
        let guid = CString::new(self.description.guid.clone()).expect("no NUL");
        let callbacks = fmi2CallbackFunctions::silent();
        // SAFETY: valid strings and callbacks, copied by the FMU.
        let c = unsafe {
            (self.instantiate)(
                name_c.as_ptr(),
                FMI2_CO_SIMULATION,
                guid.as_ptr(),
                std::ptr::null(),
                &callbacks,
                FMI2_FALSE,
                FMI2_FALSE,
            )
        };
        if c.is_null() {
            return Err(Error::Io(format!(
                "fmi2Instantiate of {} failed",
                self.description.model_identifier
            )));
        }
        Ok(Slave { lib: self, c })
    }
}

impl Drop for FmuLibrary {
    fn drop(&mut self) {
        // SAFETY: the handle came from dlopen; no instance outlives the library (they
        // borrow it).
        unsafe { libc::dlclose(self.handle) };
    }
}

/// One instance of a loaded FMU.
pub struct Slave<'a> {
    lib: &'a FmuLibrary,
    c: fmi2Component,
}

impl Slave<'_> {
    fn check(&self, what: &str, s: fmi2Status) -> Result<()> {
        if s == FMI2_OK {
            Ok(())
        } else {
            Err(Error::Io(format!(
                "{}: {what} returned {}",
                self.lib.description.model_identifier,
                status_name(s)
            )))
        }
    }

    /// `fmi2SetupExperiment` (start 0, no stop time) and `fmi2EnterInitializationMode`.
    pub fn enter_initialization(&mut self, tolerance: Option<f64>) -> Result<()> {
        // SAFETY: a live instance of this library.
        let s = unsafe {
            (self.lib.setup)(
                self.c,
                c_int::from(tolerance.is_some()),
                tolerance.unwrap_or(0.0),
                0.0,
                FMI2_FALSE,
                0.0,
            )
        };
        self.check("fmi2SetupExperiment", s)?;
        // SAFETY: as above.
        let s = unsafe { (self.lib.enter_init)(self.c) };
        self.check("fmi2EnterInitializationMode", s)
    }

    /// `fmi2ExitInitializationMode`.
    pub fn exit_initialization(&mut self) -> Result<()> {
        // SAFETY: a live instance.
        let s = unsafe { (self.lib.exit_init)(self.c) };
        self.check("fmi2ExitInitializationMode", s)
    }

    /// `fmi2SetReal`.
    pub fn set_real(&mut self, vrs: &[fmi2ValueReference], values: &[f64]) -> Result<()> {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: arrays of vrs.len() elements; the FMU only reads the values.
        let s = unsafe {
            (self.lib.set_real)(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr() as *mut f64)
        };
        self.check("fmi2SetReal", s)
    }

    /// `fmi2GetReal`.
    pub fn get_real(&mut self, vrs: &[fmi2ValueReference], out: &mut [f64]) -> Result<()> {
        assert_eq!(vrs.len(), out.len());
        // SAFETY: arrays of vrs.len() elements.
        let s = unsafe { (self.lib.get_real)(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) };
        self.check("fmi2GetReal", s)
    }

    /// `fmi2SetInteger`.
    pub fn set_integer(&mut self, vrs: &[fmi2ValueReference], values: &[i32]) -> Result<()> {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: arrays of vrs.len() elements.
        let s = unsafe { (self.lib.set_integer)(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr()) };
        self.check("fmi2SetInteger", s)
    }

    /// `fmi2SetRealInputDerivatives` of order 1.
    pub fn set_input_derivatives(
        &mut self,
        vrs: &[fmi2ValueReference],
        values: &[f64],
    ) -> Result<()> {
        let orders = vec![1; vrs.len()];
        // SAFETY: arrays of vrs.len() elements; the FMU only reads the values.
        let s = unsafe {
            (self.lib.set_input_derivatives)(
                self.c,
                vrs.as_ptr(),
                vrs.len(),
                orders.as_ptr(),
                values.as_ptr() as *mut f64,
            )
        };
        self.check("fmi2SetRealInputDerivatives", s)
    }

    /// `fmi2GetRealOutputDerivatives` of order 1.
    pub fn output_derivatives(
        &mut self,
        vrs: &[fmi2ValueReference],
        out: &mut [f64],
    ) -> Result<()> {
        let orders = vec![1; vrs.len()];
        // SAFETY: arrays of vrs.len() elements.
        let s = unsafe {
            (self.lib.get_output_derivatives)(
                self.c,
                vrs.as_ptr(),
                vrs.len(),
                orders.as_ptr(),
                out.as_mut_ptr(),
            )
        };
        self.check("fmi2GetRealOutputDerivatives", s)
    }

    /// `fmi2DoStep`.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<()> {
        // SAFETY: a live instance.
        let s = unsafe { (self.lib.do_step)(self.c, t, h, FMI2_TRUE) };
        self.check("fmi2DoStep", s)
    }
}

impl Drop for Slave<'_> {
    fn drop(&mut self) {
        // SAFETY: a live instance, freed once.
        unsafe { (self.lib.free)(self.c) };
    }
}
