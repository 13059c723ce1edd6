//! PkmFlex's exported FMI 2.0 functions: the generic C API of `fmi_export` for the
//! [`PkmFlex`] model adapter, and shorthands for in-process callers (the benchmark,
//! tests).
#![allow(clippy::missing_safety_doc)]

use super::pkmflex::PkmFlex;
use fmi_export::instance::Mode;
use fmi_export::types::fmi2Component;
use std::ffi::CStr;

fmi_export::export_fmi2!(PkmFlex);

/// The instance type behind PkmFlex's `fmi2Component`.
pub type PkmInstance = fmi_export::instance::Instance<PkmFlex>;

/// `fmi2Instantiate` of a Co-Simulation instance with this FMU's GUID and no callbacks,
/// for in-process callers. NULL on failure.
pub fn instantiate_silent(name: &CStr) -> fmi2Component {
    fmi_export::api::instantiate_silent::<PkmFlex>(name)
}

/// The instance state of a component (for tests).
pub fn mode_of(c: fmi2Component) -> Option<Mode> {
    fmi_export::api::mode_of::<PkmFlex>(c)
}

/// The version string as a Rust string.
pub fn version() -> &'static str {
    fmi_export::api::version()
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmi_export::types::*;

    fn instantiate() -> fmi2Component {
        instantiate_silent(c"t")
    }

    #[test]
    fn a_panic_is_caught_at_the_boundary_and_the_instance_can_be_reset() {
        let c = instantiate();
        assert!(!c.is_null());
        let s = fmi_export::api::with::<PkmFlex>(c, "fmi2Test", |_| panic!("boom 100%s"));
        assert_eq!(s, FMI2_ERROR);
        assert_eq!(mode_of(c), Some(Mode::Error));
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(mode_of(c), Some(Mode::Instantiated));
        // SAFETY: a live instance, then a freed one (refused, not used).
        unsafe { fmi2FreeInstance(c) };
        assert_eq!(mode_of(c), None);
        assert_eq!(fmi2DoStep(c, 0.0, 1e-5, FMI2_TRUE), FMI2_ERROR);
        assert_eq!(fmi2Reset(std::ptr::null_mut()), FMI2_ERROR);
        unsafe { fmi2FreeInstance(c) };
    }

    #[test]
    fn instantiate_refuses_model_exchange_null_callbacks_and_a_wrong_guid() {
        let guid = std::ffi::CString::new(super::super::variables::GUID).unwrap();
        // SAFETY: valid or NULL arguments, as an importer may pass them.
        unsafe {
            assert!(
                fmi2Instantiate(
                    c"t".as_ptr(),
                    FMI2_CO_SIMULATION,
                    guid.as_ptr(),
                    std::ptr::null(),
                    std::ptr::null(),
                    0,
                    0
                )
                .is_null()
            );
            let cb = fmi2CallbackFunctions::silent();
            assert!(
                fmi2Instantiate(
                    c"t".as_ptr(),
                    FMI2_MODEL_EXCHANGE,
                    guid.as_ptr(),
                    std::ptr::null(),
                    &cb,
                    0,
                    0
                )
                .is_null()
            );
            assert!(
                fmi2Instantiate(
                    c"t".as_ptr(),
                    FMI2_CO_SIMULATION,
                    c"{x}".as_ptr(),
                    std::ptr::null(),
                    &cb,
                    0,
                    0
                )
                .is_null()
            );
        }
    }
}
