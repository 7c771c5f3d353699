//! The FMI 2.0 C interface as an importer sees it, declared here from the standard's
//! headers (`fmi2TypesPlatform.h`, `fmi2FunctionTypes.h`) independently of any exporter's
//! declarations, so that an ABI mistake on either side shows in a round trip; the
//! callback struct's layout is checked against the C compiler's (`src/logger.c`).
#![allow(non_camel_case_types, non_snake_case, non_upper_case_globals)]

use std::ffi::{c_char, c_int, c_uint, c_void};

pub type fmi2Component = *mut c_void;
pub type fmi2ComponentEnvironment = *mut c_void;
pub type fmi2FMUstate = *mut c_void;
pub type fmi2ValueReference = c_uint;
pub type fmi2Real = f64;
pub type fmi2Integer = c_int;
pub type fmi2Boolean = c_int;
pub type fmi2String = *const c_char;
pub type fmi2Byte = c_char;

pub const fmi2True: fmi2Boolean = 1;
pub const fmi2False: fmi2Boolean = 0;

/// `fmi2Status`, as an `int`: an FMU may return any value, which [`Status::from_raw`]
/// checks.
pub type fmi2Status = c_int;
pub const fmi2OK: fmi2Status = 0;
pub const fmi2Warning: fmi2Status = 1;
pub const fmi2Discard: fmi2Status = 2;
pub const fmi2Error: fmi2Status = 3;
pub const fmi2Fatal: fmi2Status = 4;
pub const fmi2Pending: fmi2Status = 5;

pub type fmi2Type = c_int;
pub const fmi2ModelExchange: fmi2Type = 0;
pub const fmi2CoSimulation: fmi2Type = 1;

pub type fmi2StatusKind = c_int;
pub const fmi2DoStepStatus: fmi2StatusKind = 0;
pub const fmi2PendingStatus: fmi2StatusKind = 1;
pub const fmi2LastSuccessfulTime: fmi2StatusKind = 2;
pub const fmi2Terminated: fmi2StatusKind = 3;

/// `fmi2CallbackLogger`: `printf`-style, variadic.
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

/// `fmi2CallbackFunctions`, passed to `fmi2Instantiate`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct fmi2CallbackFunctions {
    pub logger: fmi2CallbackLogger,
    pub allocateMemory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub freeMemory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub stepFinished: Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>,
    pub componentEnvironment: fmi2ComponentEnvironment,
}

/// The checked view of an `fmi2Status`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    Ok,
    Warning,
    Discard,
    Error,
    Fatal,
    Pending,
}

impl Status {
    /// The status of a C value, `None` for a value the standard does not define.
    pub const fn from_raw(raw: fmi2Status) -> Option<Status> {
        Some(match raw {
            fmi2OK => Status::Ok,
            fmi2Warning => Status::Warning,
            fmi2Discard => Status::Discard,
            fmi2Error => Status::Error,
            fmi2Fatal => Status::Fatal,
            fmi2Pending => Status::Pending,
            _ => return None,
        })
    }

    /// The name the standard gives this status.
    pub const fn name(self) -> &'static str {
        match self {
            Status::Ok => "fmi2OK",
            Status::Warning => "fmi2Warning",
            Status::Discard => "fmi2Discard",
            Status::Error => "fmi2Error",
            Status::Fatal => "fmi2Fatal",
            Status::Pending => "fmi2Pending",
        }
    }
}

/// `const fmi2ValueReference vr[], size_t nvr` and a value array.
type Get<T> =
    unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut T) -> fmi2Status;
type Set<T> =
    unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const T) -> fmi2Status;
type StatusOf<T> = unsafe extern "C" fn(fmi2Component, fmi2StatusKind, *mut T) -> fmi2Status;
type OnComponent = unsafe extern "C" fn(fmi2Component) -> fmi2Status;

/// The function types of `fmi2FunctionTypes.h`, by function name (co-simulation and the
/// common functions).
pub mod types {
    use super::*;
    pub type fmi2GetTypesPlatform = unsafe extern "C" fn() -> *const c_char;
    pub type fmi2GetVersion = unsafe extern "C" fn() -> *const c_char;
    pub type fmi2SetDebugLogging =
        unsafe extern "C" fn(fmi2Component, fmi2Boolean, usize, *const fmi2String) -> fmi2Status;
    pub type fmi2Instantiate = unsafe extern "C" fn(
        fmi2String,
        fmi2Type,
        fmi2String,
        fmi2String,
        *const fmi2CallbackFunctions,
        fmi2Boolean,
        fmi2Boolean,
    ) -> fmi2Component;
    pub type fmi2FreeInstance = unsafe extern "C" fn(fmi2Component);
    pub type fmi2SetupExperiment = unsafe extern "C" fn(
        fmi2Component,
        fmi2Boolean,
        fmi2Real,
        fmi2Real,
        fmi2Boolean,
        fmi2Real,
    ) -> fmi2Status;
    pub type fmi2EnterInitializationMode = OnComponent;
    pub type fmi2ExitInitializationMode = OnComponent;
    pub type fmi2Terminate = OnComponent;
    pub type fmi2Reset = OnComponent;
    pub type fmi2GetReal = Get<fmi2Real>;
    pub type fmi2GetInteger = Get<fmi2Integer>;
    pub type fmi2GetBoolean = Get<fmi2Boolean>;
    pub type fmi2GetString = Get<fmi2String>;
    pub type fmi2SetReal = Set<fmi2Real>;
    pub type fmi2SetInteger = Set<fmi2Integer>;
    pub type fmi2SetBoolean = Set<fmi2Boolean>;
    pub type fmi2SetString = Set<fmi2String>;
    pub type fmi2GetFMUstate = unsafe extern "C" fn(fmi2Component, *mut fmi2FMUstate) -> fmi2Status;
    pub type fmi2SetFMUstate = unsafe extern "C" fn(fmi2Component, fmi2FMUstate) -> fmi2Status;
    pub type fmi2FreeFMUstate =
        unsafe extern "C" fn(fmi2Component, *mut fmi2FMUstate) -> fmi2Status;
    pub type fmi2SerializedFMUstateSize =
        unsafe extern "C" fn(fmi2Component, fmi2FMUstate, *mut usize) -> fmi2Status;
    pub type fmi2SerializeFMUstate =
        unsafe extern "C" fn(fmi2Component, fmi2FMUstate, *mut fmi2Byte, usize) -> fmi2Status;
    pub type fmi2DeSerializeFMUstate = unsafe extern "C" fn(
        fmi2Component,
        *const fmi2Byte,
        usize,
        *mut fmi2FMUstate,
    ) -> fmi2Status;
    pub type fmi2GetDirectionalDerivative = unsafe extern "C" fn(
        fmi2Component,
        *const fmi2ValueReference,
        usize,
        *const fmi2ValueReference,
        usize,
        *const fmi2Real,
        *mut fmi2Real,
    ) -> fmi2Status;
    pub type fmi2SetRealInputDerivatives = unsafe extern "C" fn(
        fmi2Component,
        *const fmi2ValueReference,
        usize,
        *const fmi2Integer,
        *const fmi2Real,
    ) -> fmi2Status;
    pub type fmi2GetRealOutputDerivatives = unsafe extern "C" fn(
        fmi2Component,
        *const fmi2ValueReference,
        usize,
        *const fmi2Integer,
        *mut fmi2Real,
    ) -> fmi2Status;
    pub type fmi2DoStep =
        unsafe extern "C" fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status;
    pub type fmi2CancelStep = OnComponent;
    pub type fmi2GetStatus = StatusOf<fmi2Status>;
    pub type fmi2GetRealStatus = StatusOf<fmi2Real>;
    pub type fmi2GetIntegerStatus = StatusOf<fmi2Integer>;
    pub type fmi2GetBooleanStatus = StatusOf<fmi2Boolean>;
    pub type fmi2GetStringStatus = StatusOf<fmi2String>;
}

#[cfg(test)]
mod tests {
    use super::*;

    extern "C" {
        fn cosim_master_callbacks_layout(out: *mut usize, n: usize) -> usize;
    }

    /// The struct's size and each field's offset as the C compiler lays out the header's
    /// `fmi2CallbackFunctions` (`src/logger.c`).
    #[test]
    fn the_callback_struct_has_the_c_layout() {
        let mut c = [0usize; 6];
        assert_eq!(
            unsafe { cosim_master_callbacks_layout(c.as_mut_ptr(), c.len()) },
            6
        );
        let ours = [
            std::mem::size_of::<fmi2CallbackFunctions>(),
            std::mem::offset_of!(fmi2CallbackFunctions, logger),
            std::mem::offset_of!(fmi2CallbackFunctions, allocateMemory),
            std::mem::offset_of!(fmi2CallbackFunctions, freeMemory),
            std::mem::offset_of!(fmi2CallbackFunctions, stepFinished),
            std::mem::offset_of!(fmi2CallbackFunctions, componentEnvironment),
        ];
        assert_eq!(ours, c);
    }
}
