//! The body of every FMI 2.0 co-simulation function, generic over the model.
//!
//! Each function is reached through [`export_fmu!`](crate::export_fmu), which defines the
//! `#[no_mangle] extern "C"` symbols of one FMU. Every body runs inside `guard`: a null
//! or foreign instance pointer, a call outside the allowed states, a bad argument or a
//! panic each end in a log line and `fmi2Error`; nothing unwinds into the caller.
//!
//! # Safety
//! Every `unsafe fn` here has the contract of the FMI 2.0 function it implements: the
//! component is NULL or came from this model's `fmi2Instantiate`; each non-NULL array
//! holds the stated number of elements; each non-NULL string is NUL-terminated. NULL
//! pointers are checked and refused.
#![allow(clippy::missing_safety_doc)] // one contract for all, stated above

use crate::ffi::*;
use crate::instance::{allowed, c_str_arg, Instance, MachineState, Snapshot, StateMask};
use crate::model::Model;
use crate::values::Value;
use crate::variables::{validate_table, Kind};
use crate::xml::{self, LOG_CATEGORIES};
use std::any::{Any, TypeId};
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::slice;
use std::sync::Mutex;

/// The text of a panic's payload.
pub fn panic_text(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_string()
    }
}

/// Runs `body` on a live instance in an allowed state; maps every failure to `fmi2Error`.
unsafe fn guard<M: Model>(
    c: fmi2Component,
    function: &'static str,
    mask: StateMask,
    body: impl FnOnce(&mut Instance<M>) -> Result<Status, String>,
) -> fmi2Status {
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the master passes what our fmi2Instantiate returned; a foreign or freed
        // pointer fails the tag check.
        let Some(instance) = (unsafe { Instance::<M>::from_component(c) }) else {
            return fmi2Error;
        };
        if instance_state_bit(instance) & mask == 0 {
            let state = instance.core.state;
            instance.fail(
                function,
                &format!("illegal call sequence: {function} is not allowed in state {state:?}"),
            );
            return fmi2Error;
        }
        let instance_ptr: *mut Instance<M> = instance;
        let result = catch_unwind(AssertUnwindSafe(|| body(unsafe { &mut *instance_ptr })));
        // SAFETY: the instance outlives the call; the body's borrow has ended.
        let instance = unsafe { &mut *instance_ptr };
        match result {
            Ok(Ok(status)) => status.raw(),
            Ok(Err(message)) => {
                instance.fail(function, &message);
                fmi2Error
            }
            Err(payload) => {
                let text = panic_text(payload.as_ref());
                // A payload whose Drop panics would unwind out of here: never drop it.
                std::mem::forget(payload);
                instance.keep_outputs_sound(true);
                instance.fail(function, &format!("internal error (panic): {text}"));
                fmi2Error
            }
        }
    }));
    outcome.unwrap_or_else(|payload| {
        std::mem::forget(payload);
        fmi2Fatal
    })
}

/// A new FMU state, registered: its handle; the library's handles spent, an error.
fn register_state<M: Model>(snapshot: Snapshot<M>, owner: usize) -> Result<fmi2FMUstate, String> {
    let address = Box::into_raw(Box::new(snapshot));
    match crate::registry::add_state(address as usize, owner, handle_salt::<M>()) {
        Some(handle) => Ok(handle as fmi2FMUstate),
        None => {
            // SAFETY: never registered, so never handed out.
            drop(unsafe { Box::from_raw(address) });
            Err("this library has given out 2^32 handles and gives out no more".into())
        }
    }
}

/// The registry's hash of this model for its handles: of its model identifier.
pub(crate) fn handle_salt<M: Model>() -> u64 {
    crate::codec::fnv1a64(
        crate::codec::FNV_OFFSET,
        M::INFO.model_identifier.as_bytes(),
    )
}

fn instance_state_bit<M: Model>(instance: &Instance<M>) -> StateMask {
    instance.core.state as StateMask
}

/// Checks what `slice::from_raw_parts` requires of a C array that the master passed.
fn check_array<T>(ptr: *const T, n: usize, what: &str) -> Result<(), String> {
    if ptr.is_null() {
        return Err(format!("argument {what} is NULL with {n} elements"));
    }
    if !ptr.is_aligned() {
        return Err(format!("argument {what} is not aligned for its type"));
    }
    if n.checked_mul(std::mem::size_of::<T>())
        .is_none_or(|bytes| bytes > isize::MAX as usize)
    {
        return Err(format!(
            "argument {what}: {n} elements is more than memory holds"
        ));
    }
    Ok(())
}

/// A slice from a C array, or an error naming the argument when it is NULL or misaligned.
unsafe fn array<'a, T>(ptr: *const T, n: usize, what: &str) -> Result<&'a [T], String> {
    if n == 0 {
        return Ok(&[]);
    }
    check_array(ptr, n, what)?;
    Ok(slice::from_raw_parts(ptr, n))
}

unsafe fn array_mut<'a, T>(ptr: *mut T, n: usize, what: &str) -> Result<&'a mut [T], String> {
    if n == 0 {
        return Ok(&mut []);
    }
    check_array(ptr, n, what)?;
    Ok(slice::from_raw_parts_mut(ptr, n))
}

pub fn get_types_platform() -> *const c_char {
    c"default".as_ptr()
}

pub fn get_version() -> *const c_char {
    c"2.0".as_ptr()
}

/// [`xml::guid`] of `M`, computed once per process: it hashes the whole model
/// description, and a sweep instantiates its FMUs for every run.
fn guid_of<M: Model>() -> String {
    static GUIDS: Mutex<Vec<(TypeId, String)>> = Mutex::new(Vec::new());
    let mut guids = GUIDS
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let model = TypeId::of::<M>();
    if let Some((_, guid)) = guids.iter().find(|(m, _)| *m == model) {
        return guid.clone();
    }
    let guid = xml::guid(&M::INFO);
    guids.push((model, guid.clone()));
    guid
}

/// `fmi2Instantiate`. Returns NULL, after logging why where a logger was given, for a
/// wrong GUID, a model-exchange request, a blank instance name, or missing arguments.
pub unsafe fn instantiate<M: Model>(
    instance_name: fmi2String,
    fmu_type: fmi2Type,
    guid: fmi2String,
    resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        let Some(callbacks) = (unsafe { functions.as_ref() }).copied() else {
            return std::ptr::null_mut();
        };
        let name = unsafe { c_str_arg(instance_name, "instanceName") };
        let instance = Instance::<M>::new(
            CString::new(name.clone().unwrap_or_else(|_| "?".into())).unwrap_or_default(),
            guid_of::<M>(),
            callbacks,
            logging_on != fmi2False,
            (!resource_location.is_null())
                .then(|| unsafe { CStr::from_ptr(resource_location) }.to_bytes())
                .and_then(crate::context::resources_folder),
        );
        let check = || -> Result<(), String> {
            let name = name?;
            // FMI 2.0, 2.1.5: "this string must be non-empty (in other words must have at
            // least one character that is no white space)".
            if name.trim().is_empty() {
                return Err(format!(
                    "instanceName = \"{}\" is blank: FMI 2.0 requires at least one character \
                     that is not white space",
                    name.escape_debug()
                ));
            }
            if fmu_type != fmi2CoSimulation {
                return Err(format!(
                    "fmuType = {fmu_type}: {} is a co-simulation FMU only (fmi2CoSimulation = 1)",
                    M::INFO.model_identifier
                ));
            }
            let given = unsafe { c_str_arg(guid, "fmuGUID") }?;
            if given != instance.guid {
                return Err(format!(
                    "fmuGUID = \"{given}\" does not match this FMU's GUID \"{}\"",
                    instance.guid
                ));
            }
            validate_table(M::INFO.variables)?;
            xml::check_units(&M::INFO)
        };
        match check() {
            Ok(()) => {
                instance.log(Status::Ok, "fmi2Instantiate: instance created");
                let address = Box::into_raw(Box::new(instance));
                match crate::registry::add_instance(address as usize, handle_salt::<M>()) {
                    Some(handle) => {
                        // SAFETY: just made, not shared yet.
                        unsafe { (*address).handle = handle };
                        handle as fmi2Component
                    }
                    None => {
                        // SAFETY: never registered, so never handed out.
                        let instance = unsafe { Box::from_raw(address) };
                        instance.log(
                            Status::Error,
                            "fmi2Instantiate: this library has given out 2^32 handles and \
                             gives out no more (load the FMU again)",
                        );
                        std::ptr::null_mut()
                    }
                }
            }
            Err(message) => {
                instance.log(Status::Error, &format!("fmi2Instantiate: {message}"));
                std::ptr::null_mut()
            }
        }
    }));
    outcome.unwrap_or_else(|payload| {
        std::mem::forget(payload);
        std::ptr::null_mut()
    })
}

/// `fmi2FreeInstance`: frees the instance and every FMU state it made that was not freed.
pub unsafe fn free_instance<M: Model>(c: fmi2Component) {
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        if unsafe { Instance::<M>::from_component(c) }.is_some() {
            if let Some((address, states)) = crate::registry::remove_instance(c as usize) {
                for state in states {
                    drop(unsafe { Box::from_raw(state as *mut Snapshot<M>) });
                }
                drop(unsafe { Box::from_raw(address as *mut Instance<M>) });
            }
        }
    }));
    if let Err(payload) = outcome {
        std::mem::forget(payload);
    }
}

pub unsafe fn set_debug_logging<M: Model>(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    n: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2SetDebugLogging",
        allowed::SET_DEBUG_LOGGING,
        |inst| {
            let pointers = unsafe { array(categories, n, "categories") }?;
            let mut names = Vec::with_capacity(n);
            for (i, p) in pointers.iter().enumerate() {
                names.push(unsafe { c_str_arg(*p, &format!("categories[{i}]")) }?);
            }
            let unknown = inst.set_debug_logging(logging_on != fmi2False, &names);
            if unknown.is_empty() {
                return Ok(Status::Ok);
            }
            // FMI 2.0 (2.1.5) says only that "the allowed values of categories are defined
            // by the modeling environment that generated the FMU", not what an unknown one
            // does. fmi2Error would end the instance ("The simulation cannot be continued
            // with this FMU instance", 2.1.3) for a mistake that harms nothing; fmi2Warning
            // is "things are not quite right, but the computation can continue".
            let quoted: Vec<String> = unknown.iter().map(|name| format!("\"{name}\"")).collect();
            let known: Vec<&str> = LOG_CATEGORIES.iter().map(|(name, _)| *name).collect();
            let plural = if unknown.len() == 1 { "y" } else { "ies" };
            inst.log(
                Status::Warning,
                &format!(
                    "fmi2SetDebugLogging: unknown log categor{plural} {} ignored (known: {})",
                    quoted.join(", "),
                    known.join(", ")
                ),
            );
            Ok(Status::Warning)
        },
    )
}

pub unsafe fn setup_experiment<M: Model>(
    c: fmi2Component,
    _tolerance_defined: fmi2Boolean,
    _tolerance: fmi2Real,
    start_time: fmi2Real,
    stop_time_defined: fmi2Boolean,
    stop_time: fmi2Real,
) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2SetupExperiment",
        allowed::SETUP_EXPERIMENT,
        |inst| {
            if !start_time.is_finite() {
                return Err(format!("startTime = {start_time} is not finite"));
            }
            let stop = if stop_time_defined != fmi2False {
                if !stop_time.is_finite() || stop_time < start_time {
                    return Err(format!(
                    "stopTime = {stop_time} must be finite and not before startTime = {start_time}"
                ));
                }
                Some(stop_time)
            } else {
                None
            };
            inst.core.start_time = start_time;
            inst.core.time = start_time;
            inst.core.last_successful_time = start_time;
            inst.core.stop_time = stop;
            inst.core.model_stale = true;
            Ok(Status::Ok)
        },
    )
}

pub unsafe fn enter_initialization_mode<M: Model>(c: fmi2Component) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2EnterInitializationMode",
        allowed::ENTER_INITIALIZATION_MODE,
        |inst| {
            inst.core.state = MachineState::InitializationMode;
            inst.core.model_stale = true;
            Ok(Status::Ok)
        },
    )
}

pub unsafe fn exit_initialization_mode<M: Model>(c: fmi2Component) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2ExitInitializationMode",
        allowed::EXIT_INITIALIZATION_MODE,
        |inst| {
            inst.ensure_model()?;
            inst.guarded_call(|model, values, context| model.exit_initialization(values, context))
                .map_err(|e| format!("initialization failed: {e}"))?;
            inst.core.time = inst.core.start_time;
            inst.core.state = MachineState::StepComplete;
            inst.log(Status::Ok, "fmi2ExitInitializationMode: initialized");
            Ok(Status::Ok)
        },
    )
}

pub unsafe fn terminate<M: Model>(c: fmi2Component) -> fmi2Status {
    guard::<M>(c, "fmi2Terminate", allowed::TERMINATE, |inst| {
        if inst.model.is_some() {
            inst.guarded_call(|model, values, context| model.terminate(values, context))?;
        }
        inst.core.state = MachineState::Terminated;
        Ok(Status::Ok)
    })
}

pub unsafe fn reset<M: Model>(c: fmi2Component) -> fmi2Status {
    guard::<M>(c, "fmi2Reset", allowed::RESET, |inst| {
        if inst.model.is_some()
            && matches!(
                inst.core.state,
                MachineState::StepComplete | MachineState::StepFailed
            )
        {
            // Release what the model holds (a device) before it is dropped.
            let _ = inst.guarded_call(|model, values, context| model.terminate(values, context));
        }
        inst.reset();
        Ok(Status::Ok)
    })
}

macro_rules! getter {
    ($fn_name:ident, $c_name:literal, $ty:ty, $kind:ident, $convert:expr) => {
        pub unsafe fn $fn_name<M: Model>(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            out: *mut $ty,
        ) -> fmi2Status {
            guard::<M>(c, $c_name, allowed::GET, |inst| {
                let vrs = unsafe { array(vr, n, "vr") }?;
                let out = unsafe { array_mut(out, n, "value") }?;
                inst.get(vrs, Kind::$kind, |k, value| out[k] = $convert(value))?;
                Ok(Status::Ok)
            })
        }
    };
}

getter!(
    get_real,
    "fmi2GetReal",
    fmi2Real,
    Real,
    |v: &Value| match v {
        Value::Real(x) => *x,
        _ => f64::NAN,
    }
);
getter!(
    get_integer,
    "fmi2GetInteger",
    fmi2Integer,
    Integer,
    |v: &Value| match v {
        Value::Integer(i) => *i,
        _ => 0,
    }
);
getter!(
    get_boolean,
    "fmi2GetBoolean",
    fmi2Boolean,
    Boolean,
    |v: &Value| match v {
        Value::Boolean(true) => fmi2True,
        _ => fmi2False,
    }
);
// The pointers stay valid until the variable's text changes (fmi2SetString, fmi2SetFMUstate,
// fmi2Reset or the model) or the instance is freed: see `same_text` in values.rs.
getter!(
    get_string,
    "fmi2GetString",
    fmi2String,
    String,
    |v: &Value| match v {
        Value::String(s) => s.as_ptr(),
        _ => c"".as_ptr(),
    }
);

macro_rules! setter {
    ($fn_name:ident, $c_name:literal, $ty:ty, $convert:expr) => {
        pub unsafe fn $fn_name<M: Model>(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *const $ty,
        ) -> fmi2Status {
            guard::<M>(c, $c_name, allowed::SET, |inst| {
                let vrs = unsafe { array(vr, n, "vr") }?;
                let raw = unsafe { array(value, n, "value") }?;
                inst.set(vrs, |k| $convert(vrs[k], raw[k]))?;
                Ok(Status::Ok)
            })
        }
    };
}

setter!(set_real, "fmi2SetReal", fmi2Real, |_, x| Ok(Value::Real(x)));
setter!(set_integer, "fmi2SetInteger", fmi2Integer, |_, i| Ok(
    Value::Integer(i)
));
setter!(
    set_boolean,
    "fmi2SetBoolean",
    fmi2Boolean,
    |vr, b| match b {
        b if b == fmi2False => Ok(Value::Boolean(false)),
        b if b == fmi2True => Ok(Value::Boolean(true)),
        other => Err(format!(
            "value reference {vr}: Boolean value {other} is neither fmi2True (1) nor fmi2False (0)"
        )),
    }
);
setter!(
    set_string,
    "fmi2SetString",
    fmi2String,
    |vr, s: fmi2String| {
        if s.is_null() {
            return Err(format!("value reference {vr}: string value is NULL"));
        }
        Ok(Value::String(unsafe { CStr::from_ptr(s) }.to_owned()))
    }
);

fn require_state_capability<M: Model>() -> Result<(), String> {
    if M::INFO.can_get_and_set_fmu_state && M::STATE.is_some() {
        Ok(())
    } else {
        Err(format!(
            "{} cannot save or restore its state (canGetAndSetFMUstate=\"false\")",
            M::INFO.model_identifier
        ))
    }
}

pub unsafe fn get_fmu_state<M: Model>(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    guard::<M>(c, "fmi2GetFMUstate", allowed::GET_SET_FMU_STATE, |inst| {
        require_state_capability::<M>()?;
        let slot = unsafe { state.as_mut() }.ok_or("argument FMUstate is NULL")?;
        let snapshot = inst.snapshot();
        if slot.is_null() {
            *slot = register_state(snapshot, inst.handle)?;
        } else {
            let existing = unsafe { Instance::<M>::snapshot_of(*slot) }
                .ok_or("*FMUstate is not a state of this FMU")?;
            *existing = snapshot;
        }
        Ok(Status::Ok)
    })
}

pub unsafe fn set_fmu_state<M: Model>(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    guard::<M>(c, "fmi2SetFMUstate", allowed::GET_SET_FMU_STATE, |inst| {
        require_state_capability::<M>()?;
        if state.is_null() {
            return Err("argument FMUstate is NULL".into());
        }
        let snapshot = unsafe { Instance::<M>::snapshot_of(state) }
            .ok_or("FMUstate is not a state of this FMU")?;
        inst.restore(snapshot);
        Ok(Status::Ok)
    })
}

pub unsafe fn free_fmu_state<M: Model>(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    guard::<M>(c, "fmi2FreeFMUstate", allowed::FREE_FMU_STATE, |_| {
        let slot = unsafe { state.as_mut() }.ok_or("argument FMUstate is NULL")?;
        if slot.is_null() {
            return Ok(Status::Ok);
        }
        unsafe { Instance::<M>::snapshot_of(*slot) }
            .ok_or("*FMUstate is not a live state of this FMU")?;
        if let Some(address) = crate::registry::remove_state(*slot as usize) {
            drop(unsafe { Box::from_raw(address as *mut Snapshot<M>) });
        }
        *slot = std::ptr::null_mut();
        Ok(Status::Ok)
    })
}

pub unsafe fn serialized_fmu_state_size<M: Model>(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2SerializedFMUstateSize",
        allowed::GET_SET_FMU_STATE,
        |inst| {
            require_state_capability::<M>()?;
            let size = unsafe { size.as_mut() }.ok_or("argument size is NULL")?;
            let snapshot = unsafe { Instance::<M>::snapshot_of(state) }
                .ok_or("FMUstate is NULL or not a state of this FMU")?;
            *size = inst.serialize(snapshot)?.len();
            Ok(Status::Ok)
        },
    )
}

pub unsafe fn serialize_fmu_state<M: Model>(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2SerializeFMUstate",
        allowed::GET_SET_FMU_STATE,
        |inst| {
            require_state_capability::<M>()?;
            let snapshot = unsafe { Instance::<M>::snapshot_of(state) }
                .ok_or("FMUstate is NULL or not a state of this FMU")?;
            let serialized = inst.serialize(snapshot)?;
            if bytes.is_null() {
                return Err("argument serializedState is NULL".into());
            }
            if size < serialized.len() {
                return Err(format!(
                "size = {size} bytes is too small: the state needs {} (fmi2SerializedFMUstateSize)",
                serialized.len()
            ));
            }
            let out = unsafe { array_mut(bytes as *mut u8, serialized.len(), "serializedState") }?;
            out.copy_from_slice(&serialized);
            Ok(Status::Ok)
        },
    )
}

pub unsafe fn deserialize_fmu_state<M: Model>(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2DeSerializeFMUstate",
        allowed::GET_SET_FMU_STATE,
        |inst| {
            require_state_capability::<M>()?;
            let slot = unsafe { state.as_mut() }.ok_or("argument FMUstate is NULL")?;
            if bytes.is_null() {
                return Err("argument serializedState is NULL".into());
            }
            let raw = unsafe { array(bytes as *const u8, size, "serializedState") }?;
            let snapshot = inst.deserialize(raw)?;
            // A non-NULL *FMUstate of ours is reused, as fmi2GetFMUstate does.
            if let Some(existing) = unsafe { Instance::<M>::snapshot_of(*slot) } {
                *existing = snapshot;
            } else {
                *slot = register_state(snapshot, inst.handle)?;
            }
            Ok(Status::Ok)
        },
    )
}

fn unsupported(what: &str) -> Result<Status, String> {
    Err(format!("{what} are not provided by this FMU"))
}

pub unsafe fn get_directional_derivative<M: Model>(c: fmi2Component) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2GetDirectionalDerivative",
        allowed::DERIVATIVES,
        |_| unsupported("directional derivatives (providesDirectionalDerivative=\"false\")"),
    )
}

pub unsafe fn set_real_input_derivatives<M: Model>(c: fmi2Component) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2SetRealInputDerivatives",
        allowed::DERIVATIVES,
        |_| unsupported("input derivatives (canInterpolateInputs=\"false\")"),
    )
}

pub unsafe fn get_real_output_derivatives<M: Model>(c: fmi2Component) -> fmi2Status {
    guard::<M>(
        c,
        "fmi2GetRealOutputDerivatives",
        allowed::DERIVATIVES,
        |_| unsupported("output derivatives (maxOutputDerivativeOrder=\"0\")"),
    )
}

pub unsafe fn do_step<M: Model>(
    c: fmi2Component,
    current_communication_point: fmi2Real,
    communication_step_size: fmi2Real,
    _no_set_fmu_state_prior: fmi2Boolean,
) -> fmi2Status {
    guard::<M>(c, "fmi2DoStep", allowed::DO_STEP, |inst| {
        inst.do_step(current_communication_point, communication_step_size)
    })
}

pub unsafe fn cancel_step<M: Model>(c: fmi2Component) -> fmi2Status {
    guard::<M>(c, "fmi2CancelStep", allowed::CANCEL_STEP, |_| {
        Ok(Status::Ok)
    })
}

/// A status kind that the standard defines but this FMU cannot report: `fmi2Discard`
/// (FMI 2.0, 4.2.3), logged; an integer that is no status kind at all is an error.
fn status_not_available<M: Model>(
    inst: &Instance<M>,
    function: &str,
    kind: fmi2StatusKind,
) -> Result<Status, String> {
    if !(fmi2DoStepStatus..=fmi2Terminated).contains(&kind) {
        return Err(format!("status kind {kind} is not an fmi2StatusKind"));
    }
    inst.log(
        Status::Discard,
        &format!("{function}: status kind {kind} is not available (no asynchronous steps)"),
    );
    Ok(Status::Discard)
}

pub unsafe fn get_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    _value: *mut fmi2Status,
) -> fmi2Status {
    guard::<M>(c, "fmi2GetStatus", allowed::STATUS, |inst| {
        status_not_available(inst, "fmi2GetStatus", kind)
    })
}

pub unsafe fn get_real_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    guard::<M>(c, "fmi2GetRealStatus", allowed::STATUS, |inst| {
        if kind != fmi2LastSuccessfulTime {
            return status_not_available(inst, "fmi2GetRealStatus", kind);
        }
        let out = unsafe { value.as_mut() }.ok_or("argument value is NULL")?;
        *out = inst.core.last_successful_time;
        Ok(Status::Ok)
    })
}

pub unsafe fn get_integer_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    _value: *mut fmi2Integer,
) -> fmi2Status {
    guard::<M>(c, "fmi2GetIntegerStatus", allowed::STATUS, |inst| {
        status_not_available(inst, "fmi2GetIntegerStatus", kind)
    })
}

pub unsafe fn get_boolean_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    guard::<M>(c, "fmi2GetBooleanStatus", allowed::STATUS, |inst| {
        if kind != fmi2Terminated {
            return status_not_available(inst, "fmi2GetBooleanStatus", kind);
        }
        let out = unsafe { value.as_mut() }.ok_or("argument value is NULL")?;
        *out = if inst.core.terminated {
            fmi2True
        } else {
            fmi2False
        };
        Ok(Status::Ok)
    })
}

pub unsafe fn get_string_status<M: Model>(
    c: fmi2Component,
    kind: fmi2StatusKind,
    _value: *mut fmi2String,
) -> fmi2Status {
    guard::<M>(c, "fmi2GetStringStatus", allowed::STATUS, |inst| {
        status_not_available(inst, "fmi2GetStringStatus", kind)
    })
}
