//! The generic FMI 2.0 Co-Simulation export layer that every FMU of PKM-Flex is built
//! on, in the manner of the Reference FMUs' `cosimulation.c`: the model crate supplies a
//! [`instance::CoSimModel`] and its generated [`description::ModelDescription`], and
//! [`export_fmi2!`] exports the C API for it.
//!
//! - [`types`]: the FMI 2.0 C types, declared once (no bindgen);
//! - [`description`]: the variable table types that `fmi_build` generates from an XML;
//! - [`instance`]: the instance: the FMI 2.0 state machine, logging with the XML's
//!   LogCategories, variable access by value reference with type and causality checks,
//!   FMU states and their serialization ([`bytes`]);
//! - [`api`]: the C functions, generic over the model (panics caught, pointers checked).

pub mod api;
/// The byte format of FMU states (crate `state-bytes`, shared with the models' state types).
pub use state_bytes as bytes;
pub mod description;
pub mod instance;
pub mod registry;
pub mod types;

/// Exports the 34 FMI 2.0 common and Co-Simulation functions under their C names for the
/// model `$model` (a [`instance::CoSimModel`]). Invoke it once, in the FMU's cdylib crate:
/// `fmi_export::export_fmi2!(MyModel);`. Each exported function only forwards to the
/// generic one of [`api`].
#[macro_export]
macro_rules! export_fmi2 {
    ($model:ty) => {
        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2GetTypesPlatform() -> *const $crate::types::fmi2Char {
            $crate::api::fmi2GetTypesPlatform()
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2GetVersion() -> *const $crate::types::fmi2Char {
            $crate::api::fmi2GetVersion()
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2SetDebugLogging(
            c: $crate::types::fmi2Component,
            loggingOn: $crate::types::fmi2Boolean,
            nCategories: usize,
            categories: *const $crate::types::fmi2String,
        ) -> $crate::types::fmi2Status {
            unsafe {
                $crate::api::fmi2SetDebugLogging::<$model>(c, loggingOn, nCategories, categories)
            }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2Instantiate(
            instanceName: $crate::types::fmi2String,
            fmuType: $crate::types::fmi2Type,
            fmuGUID: $crate::types::fmi2String,
            _fmuResourceLocation: $crate::types::fmi2String,
            functions: *const $crate::types::fmi2CallbackFunctions,
            _visible: $crate::types::fmi2Boolean,
            loggingOn: $crate::types::fmi2Boolean,
        ) -> $crate::types::fmi2Component {
            unsafe {
                $crate::api::fmi2Instantiate::<$model>(
                    instanceName,
                    fmuType,
                    fmuGUID,
                    _fmuResourceLocation,
                    functions,
                    _visible,
                    loggingOn,
                )
            }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2FreeInstance(c: $crate::types::fmi2Component) {
            unsafe { $crate::api::fmi2FreeInstance::<$model>(c) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2SetupExperiment(
            c: $crate::types::fmi2Component,
            toleranceDefined: $crate::types::fmi2Boolean,
            tolerance: $crate::types::fmi2Real,
            startTime: $crate::types::fmi2Real,
            stopTimeDefined: $crate::types::fmi2Boolean,
            stopTime: $crate::types::fmi2Real,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2SetupExperiment::<$model>(
                c,
                toleranceDefined,
                tolerance,
                startTime,
                stopTimeDefined,
                stopTime,
            )
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2EnterInitializationMode(
            c: $crate::types::fmi2Component,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2EnterInitializationMode::<$model>(c)
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2ExitInitializationMode(
            c: $crate::types::fmi2Component,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2ExitInitializationMode::<$model>(c)
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2Terminate(
            c: $crate::types::fmi2Component,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2Terminate::<$model>(c)
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2Reset(c: $crate::types::fmi2Component) -> $crate::types::fmi2Status {
            $crate::api::fmi2Reset::<$model>(c)
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetReal(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            value: *mut $crate::types::fmi2Real,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetReal::<$model>(c, vr, nvr, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetInteger(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            value: *mut $crate::types::fmi2Integer,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetInteger::<$model>(c, vr, nvr, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetBoolean(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            value: *mut $crate::types::fmi2Boolean,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetBoolean::<$model>(c, vr, nvr, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetString(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            value: *mut $crate::types::fmi2String,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetString::<$model>(c, vr, nvr, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2SetReal(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            value: *const $crate::types::fmi2Real,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2SetReal::<$model>(c, vr, nvr, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2SetInteger(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            value: *const $crate::types::fmi2Integer,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2SetInteger::<$model>(c, vr, nvr, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2SetBoolean(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            value: *const $crate::types::fmi2Boolean,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2SetBoolean::<$model>(c, vr, nvr, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2SetString(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            value: *const $crate::types::fmi2String,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2SetString::<$model>(c, vr, nvr, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetFMUstate(
            c: $crate::types::fmi2Component,
            state: *mut $crate::types::fmi2FMUstate,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetFMUstate::<$model>(c, state) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2SetFMUstate(
            c: $crate::types::fmi2Component,
            state: $crate::types::fmi2FMUstate,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2SetFMUstate::<$model>(c, state)
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2FreeFMUstate(
            c: $crate::types::fmi2Component,
            state: *mut $crate::types::fmi2FMUstate,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2FreeFMUstate::<$model>(c, state) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
            c: $crate::types::fmi2Component,
            state: $crate::types::fmi2FMUstate,
            size: *mut usize,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2SerializedFMUstateSize::<$model>(c, state, size) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2SerializeFMUstate(
            c: $crate::types::fmi2Component,
            state: $crate::types::fmi2FMUstate,
            serializedState: *mut $crate::types::fmi2Byte,
            size: usize,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2SerializeFMUstate::<$model>(c, state, serializedState, size) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
            c: $crate::types::fmi2Component,
            serializedState: *const $crate::types::fmi2Byte,
            size: usize,
            state: *mut $crate::types::fmi2FMUstate,
        ) -> $crate::types::fmi2Status {
            unsafe {
                $crate::api::fmi2DeSerializeFMUstate::<$model>(c, serializedState, size, state)
            }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2GetDirectionalDerivative(
            c: $crate::types::fmi2Component,
            _vUnknown_ref: *const $crate::types::fmi2ValueReference,
            _nUnknown: usize,
            _vKnown_ref: *const $crate::types::fmi2ValueReference,
            _nKnown: usize,
            _dvKnown: *const $crate::types::fmi2Real,
            _dvUnknown: *mut $crate::types::fmi2Real,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2GetDirectionalDerivative::<$model>(
                c,
                _vUnknown_ref,
                _nUnknown,
                _vKnown_ref,
                _nKnown,
                _dvKnown,
                _dvUnknown,
            )
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            order: *const $crate::types::fmi2Integer,
            value: *const $crate::types::fmi2Real,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2SetRealInputDerivatives::<$model>(c, vr, nvr, order, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
            c: $crate::types::fmi2Component,
            vr: *const $crate::types::fmi2ValueReference,
            nvr: usize,
            order: *const $crate::types::fmi2Integer,
            value: *mut $crate::types::fmi2Real,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetRealOutputDerivatives::<$model>(c, vr, nvr, order, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2DoStep(
            c: $crate::types::fmi2Component,
            currentCommunicationPoint: $crate::types::fmi2Real,
            communicationStepSize: $crate::types::fmi2Real,
            _noSetFMUStatePriorToCurrentPoint: $crate::types::fmi2Boolean,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2DoStep::<$model>(
                c,
                currentCommunicationPoint,
                communicationStepSize,
                _noSetFMUStatePriorToCurrentPoint,
            )
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2CancelStep(
            c: $crate::types::fmi2Component,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2CancelStep::<$model>(c)
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetStatus(
            c: $crate::types::fmi2Component,
            s: $crate::types::fmi2StatusKind,
            value: *mut $crate::types::fmi2Status,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetStatus::<$model>(c, s, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetRealStatus(
            c: $crate::types::fmi2Component,
            s: $crate::types::fmi2StatusKind,
            value: *mut $crate::types::fmi2Real,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetRealStatus::<$model>(c, s, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2GetIntegerStatus(
            c: $crate::types::fmi2Component,
            s: $crate::types::fmi2StatusKind,
            _value: *mut $crate::types::fmi2Integer,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2GetIntegerStatus::<$model>(c, s, _value)
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        /// # Safety
        /// The pointer arguments are as the FMI 2.0 standard requires for this function.
        pub unsafe extern "C" fn fmi2GetBooleanStatus(
            c: $crate::types::fmi2Component,
            s: $crate::types::fmi2StatusKind,
            value: *mut $crate::types::fmi2Boolean,
        ) -> $crate::types::fmi2Status {
            unsafe { $crate::api::fmi2GetBooleanStatus::<$model>(c, s, value) }
        }

        #[unsafe(no_mangle)]
        #[allow(non_snake_case)]
        pub extern "C" fn fmi2GetStringStatus(
            c: $crate::types::fmi2Component,
            s: $crate::types::fmi2StatusKind,
            _value: *mut $crate::types::fmi2String,
        ) -> $crate::types::fmi2Status {
            $crate::api::fmi2GetStringStatus::<$model>(c, s, _value)
        }
    };
}
