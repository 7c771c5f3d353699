//! One FMU instance: the FMI 2.0 co-simulation state machine, logging, and the checks
//! that every entry point applies before the model sees a call.

use crate::codec::{fnv1a64, CodecError, StateReader, StateWriter, FNV_OFFSET};
use crate::ffi::*;
use crate::guard::OutputGuard;
use crate::model::{Model, StepOutcome};
use crate::values::{Value, Values};
use crate::variables::{Causality, Kind, VarDecl};
use crate::xml::LOG_CATEGORIES;
use std::ffi::{c_char, CStr, CString};

/// The states of the FMI 2.0 co-simulation state machine that this layer can be in.
/// (`stepInProgress` and `stepCanceled` need asynchronous steps, which no FMU here offers.)
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum MachineState {
    Instantiated = 1,
    InitializationMode = 2,
    StepComplete = 4,
    StepFailed = 8,
    Terminated = 16,
    Error = 32,
}

impl MachineState {
    fn from_u8(raw: u8) -> Option<Self> {
        Some(match raw {
            1 => Self::Instantiated,
            2 => Self::InitializationMode,
            4 => Self::StepComplete,
            8 => Self::StepFailed,
            16 => Self::Terminated,
            32 => Self::Error,
            _ => return None,
        })
    }
}

/// A set of machine states, as a bit mask.
pub type StateMask = u8;

/// Which states each function may be called in (FMI 2.0, section 4.2.4). After an error
/// the getters remain (for diagnosis: they return the last values), the FMU state
/// functions (`fmi2SetFMUstate` with a state saved before the error lets the instance step
/// again), `fmi2SetDebugLogging`, `fmi2Reset` and `fmi2FreeInstance`.
pub mod allowed {
    use super::MachineState as S;
    use super::StateMask;
    const I: StateMask = S::Instantiated as StateMask;
    const INIT: StateMask = S::InitializationMode as StateMask;
    const OK: StateMask = S::StepComplete as StateMask;
    const FAILED: StateMask = S::StepFailed as StateMask;
    const TERM: StateMask = S::Terminated as StateMask;
    const ERR: StateMask = S::Error as StateMask;
    const ALIVE: StateMask = I | INIT | OK | FAILED | TERM;

    pub const SET_DEBUG_LOGGING: StateMask = ALIVE | ERR;
    pub const FREE_INSTANCE: StateMask = ALIVE | ERR;
    pub const SETUP_EXPERIMENT: StateMask = I;
    pub const ENTER_INITIALIZATION_MODE: StateMask = I;
    pub const EXIT_INITIALIZATION_MODE: StateMask = INIT;
    pub const TERMINATE: StateMask = OK | FAILED;
    pub const RESET: StateMask = ALIVE | ERR;
    pub const GET: StateMask = INIT | OK | FAILED | TERM | ERR;
    pub const SET: StateMask = I | INIT | OK;
    pub const GET_SET_FMU_STATE: StateMask = ALIVE | ERR;
    pub const FREE_FMU_STATE: StateMask = ALIVE | ERR;
    pub const DERIVATIVES: StateMask = ALIVE;
    pub const DO_STEP: StateMask = OK;
    /// `fmi2CancelStep` is only legal in `stepInProgress`, which never occurs here.
    pub const CANCEL_STEP: StateMask = 0;
    pub const STATUS: StateMask = OK | FAILED | TERM;
}

/// Time points closer than this are the same point, for times of magnitude up to `scale`:
/// 1 ns, or 8 units in the last place (ulps) of `scale`, whichever is larger.
///
/// Masters compute communication points as `t0 + k*h` or by summing steps, which differ
/// in the last bits: `t0 + k*h` and the FMU's `t + h` differ by five roundings of half an
/// ulp each (of `k*h`, which may be twice `max(|t0|, |t|)`, or of a time), about 4 ulps of
/// `max(|t0|, |t|)` at most. A bound relative to `t` let an error of 1e6 s pass at
/// 1e15 s; this one is 1 s there, where f64 resolves 0.125 s, and 1 ns up to 2^20 s
/// (12 days), where 8 ulps are less than that.
pub fn time_tolerance(scale: f64) -> f64 {
    const FLOOR_S: f64 = 1e-9;
    const ULPS: f64 = 8.0;
    FLOOR_S.max(ULPS * ulp(scale))
}

/// Whether a master may step from `t` by `h` (the names are FMI's `fmiXDoStep`
/// arguments'): finite, a step that moves the clock, from the FMU's current time `now`
/// (to within [`time_tolerance`]) and not past the stop time.
pub fn check_step(
    now: f64,
    start_time: f64,
    stop_time: Option<f64>,
    t: f64,
    h: f64,
) -> Result<(), String> {
    if !t.is_finite() {
        return Err(format!("currentCommunicationPoint = {t} is not finite"));
    }
    if !(h.is_finite() && h > 0.0) {
        return Err(format!(
            "communicationStepSize = {h} must be finite and > 0"
        ));
    }
    if t + h == t {
        // A master that waits for the clock to pass its stop time would loop for ever.
        return Err(format!(
            "communicationStepSize = {h:e} does not move the clock at t = {t} \
             (f64 resolves {:e} s there)",
            ulp(t)
        ));
    }
    let start = start_time.abs();
    let tolerance = time_tolerance(now.abs().max(start));
    if (t - now).abs() > tolerance {
        return Err(format!(
            "currentCommunicationPoint = {t} is not the FMU's current time {now} \
             (to within {tolerance:e} s)"
        ));
    }
    if let Some(stop) = stop_time {
        if t + h > stop + time_tolerance(stop.abs().max(start)) {
            return Err(format!(
                "a step from {t} by {h} ends at {} after the stop time {stop}",
                t + h
            ));
        }
    }
    Ok(())
}

/// The distance from `|x|` to the next larger f64 (NaN for a non-finite `x`, which
/// `time_tolerance` then ignores).
fn ulp(x: f64) -> f64 {
    let x = x.abs();
    f64::from_bits(x.to_bits() + 1) - x
}

/// A tag distinct for each model, checked after the registry on every call.
const fn instance_tag(model_identifier: &str) -> u64 {
    let bytes = model_identifier.as_bytes();
    let mut hash = FNV_OFFSET ^ 0x4b49_5445_464d_5549; // "KITEFMUI"
    let mut i = 0;
    while i < bytes.len() {
        hash ^= bytes[i] as u64;
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    hash
}

const SNAPSHOT_SALT: u64 = 0x5354_4154_4553_4e41; // "STATESNA"

/// The part of an instance that the FMU state holds besides values and model.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Core {
    pub state: MachineState,
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub terminated: bool,
    pub last_successful_time: f64,
    /// The model must be rebuilt from `values` before outputs are read.
    pub model_stale: bool,
}

impl Core {
    fn fresh() -> Self {
        Core {
            state: MachineState::Instantiated,
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            terminated: false,
            last_successful_time: 0.0,
            model_stale: true,
        }
    }
}

/// A saved FMU state (`fmi2FMUstate` points at one).
#[repr(C)]
pub(crate) struct Snapshot<M: Model> {
    tag: u64,
    pub core: Core,
    pub values: Values,
    pub model: Option<M>,
}

/// One instance (`fmi2Component` points at one).
#[repr(C)]
pub struct Instance<M: Model> {
    tag: u64,
    name: CString,
    pub(crate) guid: String,
    callbacks: fmi2CallbackFunctions,
    logging_on_at_instantiation: bool,
    categories: [bool; LOG_CATEGORIES.len()],
    pub(crate) core: Core,
    pub(crate) values: Values,
    pub(crate) model: Option<M>,
    /// The FMU's `resources` folder, from `fmuResourceLocation`.
    resources: Option<std::path::PathBuf>,
    /// The handle the master holds (the registry's), 0 until registered.
    pub(crate) handle: usize,
    /// The outputs before the model call in progress.
    pub(crate) guard: OutputGuard,
}

/// The master's logger as a model sees it: the instance's name, the callbacks and the
/// categories the master enabled, borrowed for one call.
#[derive(Clone, Copy)]
pub struct Logger<'a> {
    name: &'a CStr,
    callbacks: &'a fmi2CallbackFunctions,
    categories: &'a [bool; LOG_CATEGORIES.len()],
}

impl Logger<'_> {
    /// Logs through the master's callback, if the message's category is enabled. The
    /// logger must not call back into this FMU (FMI 2.0 does not allow it either).
    pub fn log(&self, status: Status, message: &str) {
        let category = match status {
            Status::Ok | Status::Pending => 0,
            Status::Warning => 1,
            Status::Discard => 2,
            Status::Error => 3,
            Status::Fatal => 4,
        };
        if !(self.categories[category] || self.categories[LOG_ALL]) {
            return;
        }
        let Some(logger) = self.callbacks.logger else {
            return;
        };
        // The message is the format string: escape '%' so that a printf-style logger prints
        // it as it is and never reads variadic arguments that are not there.
        let escaped = message.replace('%', "%%").replace('\0', " ");
        let Ok(text) = CString::new(escaped) else {
            return;
        };
        // SAFETY: the logger comes from the master's callback struct; every pointer passed
        // is a valid NUL-terminated string that lives for the duration of the call.
        unsafe {
            logger(
                self.callbacks.componentEnvironment,
                self.name.as_ptr(),
                status.raw(),
                CATEGORY_NAMES[category].as_ptr(),
                text.as_ptr(),
            );
        }
    }
}

/// The context of a model call, from the instance's fields (taken one by one, so that the
/// model and the values can be borrowed mutably beside it).
fn context_of<'a>(
    start_time: f64,
    resources: &'a Option<std::path::PathBuf>,
    name: &'a CStr,
    callbacks: &'a fmi2CallbackFunctions,
    categories: &'a [bool; LOG_CATEGORIES.len()],
) -> crate::Context<'a> {
    crate::Context {
        start_time,
        resources: resources.as_deref(),
        instance_name: name.to_str().unwrap_or("?"),
        logger: Some(Logger {
            name,
            callbacks,
            categories,
        }),
    }
}

fn category_index(name: &str) -> Option<usize> {
    LOG_CATEGORIES.iter().position(|(n, _)| *n == name)
}

const CATEGORY_NAMES: [&CStr; 6] = [
    c"logEvents",
    c"logStatusWarning",
    c"logStatusDiscard",
    c"logStatusError",
    c"logStatusFatal",
    c"logAll",
];
const LOG_ALL: usize = 5;

fn initial_categories(logging_on: bool) -> [bool; LOG_CATEGORIES.len()] {
    // Warnings, discards and errors are logged unless a master switches them off; events
    // and everything else only with debug logging.
    [logging_on, true, true, true, true, logging_on]
}

impl<M: Model> Instance<M> {
    pub(crate) fn new(
        name: CString,
        guid: String,
        callbacks: fmi2CallbackFunctions,
        logging_on: bool,
        resources: Option<std::path::PathBuf>,
    ) -> Self {
        Instance {
            tag: instance_tag(M::INFO.model_identifier),
            name,
            guid,
            callbacks,
            logging_on_at_instantiation: logging_on,
            categories: initial_categories(logging_on),
            core: Core::fresh(),
            values: Values::from_start(M::INFO.variables),
            model: None,
            resources,
            handle: 0,
            guard: OutputGuard::new(M::INFO.variables),
        }
    }

    /// The instance behind a component pointer, if it is a live instance of this model.
    ///
    /// # Safety
    /// No other reference to the instance is alive.
    pub(crate) unsafe fn from_component<'a>(c: fmi2Component) -> Option<&'a mut Self> {
        let address = crate::registry::instance_of(c as usize, crate::entry::handle_salt::<M>())?;
        let instance = (address as *mut Self).as_mut()?;
        (instance.tag == instance_tag(M::INFO.model_identifier)).then_some(instance)
    }

    /// Logs through the master's callback, if the message's category is enabled.
    pub fn log(&self, status: Status, message: &str) {
        self.logger().log(status, message);
    }

    fn logger(&self) -> Logger<'_> {
        Logger {
            name: &self.name,
            callbacks: &self.callbacks,
            categories: &self.categories,
        }
    }

    /// Logs an error and moves to the error state.
    pub(crate) fn fail(&mut self, function: &str, message: &str) {
        self.log(Status::Error, &format!("{function}: {message}"));
        self.core.state = MachineState::Error;
    }

    /// Switches the named categories (all of them for none) on or off. Names that are not
    /// categories of this FMU change nothing; they are returned, for the caller to warn.
    pub(crate) fn set_debug_logging<'a>(&mut self, on: bool, names: &'a [String]) -> Vec<&'a str> {
        if names.is_empty() {
            self.categories = [on; LOG_CATEGORIES.len()];
            return Vec::new();
        }
        let mut unknown = Vec::new();
        for name in names {
            match category_index(name) {
                Some(index) => self.categories[index] = on,
                None => unknown.push(name.as_str()),
            }
        }
        unknown
    }

    pub(crate) fn reset(&mut self) {
        self.categories = initial_categories(self.logging_on_at_instantiation);
        self.core = Core::fresh();
        self.values.assign(&Values::from_start(M::INFO.variables));
        self.model = None;
    }

    /// Builds the model from the current values if a value changed since it was built.
    pub(crate) fn ensure_model(&mut self) -> Result<&mut M, String> {
        if self.core.model_stale || self.model.is_none() {
            let context = context_of(
                self.core.start_time,
                &self.resources,
                &self.name,
                &self.callbacks,
                &self.categories,
            );
            let model = self
                .guard
                .build(self.model.take(), &mut self.values, &context)?;
            self.model = Some(model);
            self.core.model_stale = false;
        }
        self.model.as_mut().ok_or_else(|| "no model".to_string())
    }

    /// Runs one call of the built model with its outputs guarded ([`OutputGuard::call`]).
    pub(crate) fn guarded_call<T>(
        &mut self,
        call: impl FnOnce(&mut M, &mut Values, &crate::Context) -> Result<T, crate::ModelError>,
    ) -> Result<T, String> {
        let context = context_of(
            self.core.start_time,
            &self.resources,
            &self.name,
            &self.callbacks,
            &self.categories,
        );
        self.guard
            .call(self.model.as_mut(), &mut self.values, &context, call)
    }

    /// [`OutputGuard::keep_outputs_sound`] after a call that failed (or panicked).
    pub(crate) fn keep_outputs_sound(&mut self, failed: bool) {
        self.guard.keep_outputs_sound(&mut self.values, failed);
    }

    fn decl(&self, vr: fmi2ValueReference, kind: Kind) -> Result<&'static VarDecl, String> {
        crate::variables::declaration(M::INFO.variables, vr, kind)
    }

    /// Reads values, handing `each` the place of each and its value (no allocation: a
    /// getter is called every step); in initialization mode the outputs are first
    /// computed.
    pub(crate) fn get(
        &mut self,
        vrs: &[fmi2ValueReference],
        kind: Kind,
        mut each: impl FnMut(usize, &Value),
    ) -> Result<(), String> {
        for &vr in vrs {
            self.decl(vr, kind)?;
        }
        if self.core.state == MachineState::InitializationMode {
            self.ensure_model()?;
        }
        for (k, &vr) in vrs.iter().enumerate() {
            // Every declared variable has a value: a missing one is this layer's bug.
            let value = self
                .values
                .get(vr)
                .ok_or_else(|| format!("value reference {vr} has no value"))?;
            each(k, value);
        }
        Ok(())
    }

    /// Checks every value first and sets them only if all are acceptable; `value_of(k)`
    /// is the value for `vrs[k]`, called once to check and once to set (it must give the
    /// same value both times), so that the numeric setters, called every step, allocate
    /// nothing (a string is copied twice).
    pub(crate) fn set(
        &mut self,
        vrs: &[fmi2ValueReference],
        value_of: impl Fn(usize) -> Result<Value, String>,
    ) -> Result<(), String> {
        let before_end = matches!(
            self.core.state,
            MachineState::Instantiated | MachineState::InitializationMode
        );
        for (k, &vr) in vrs.iter().enumerate() {
            let value = &value_of(k)?;
            let kind = match value {
                Value::Real(_) => Kind::Real,
                Value::Integer(_) => Kind::Integer,
                Value::Boolean(_) => Kind::Boolean,
                Value::String(_) => Kind::String,
            };
            let decl = self.decl(vr, kind)?;
            decl.settable(before_end)?;
            check_range(decl, value)?;
        }
        let tunable_changed = !before_end
            && vrs.iter().any(|&vr| {
                M::INFO.variables[vr as usize].causality == crate::variables::Causality::Parameter
            });
        for (k, &vr) in vrs.iter().enumerate() {
            // The same conversion as checked above: it cannot fail now.
            if let Ok(value) = value_of(k) {
                self.values.put(vr, value);
            }
        }
        if before_end {
            self.core.model_stale = true;
        } else if tunable_changed && self.model.is_some() {
            self.guarded_call(|model, values, context| model.update_parameters(values, context))?;
        }
        Ok(())
    }

    pub(crate) fn do_step(&mut self, t: f64, h: f64) -> Result<Status, String> {
        check_step(
            self.core.time,
            self.core.start_time,
            self.core.stop_time,
            t,
            h,
        )?;
        let outcome =
            self.guarded_call(|model, values, context| model.do_step(values, context, t, h))?;
        match outcome {
            StepOutcome::Complete => {
                self.core.time = t + h;
                self.core.last_successful_time = t + h;
                Ok(Status::Ok)
            }
            StepOutcome::Warning(message) => {
                self.core.time = t + h;
                self.core.last_successful_time = t + h;
                self.log(Status::Warning, &format!("fmi2DoStep: {message}"));
                Ok(Status::Warning)
            }
            StepOutcome::Discard { time, reason } => {
                self.core.time = time;
                self.core.last_successful_time = time;
                self.core.terminated = true;
                self.core.state = MachineState::StepFailed;
                self.log(Status::Discard, &format!("fmi2DoStep: {reason}"));
                Ok(Status::Discard)
            }
        }
    }

    pub(crate) fn snapshot(&self) -> Snapshot<M> {
        Snapshot {
            tag: instance_tag(M::INFO.model_identifier) ^ SNAPSHOT_SALT,
            core: self.core.clone(),
            values: self.values.clone(),
            model: duplicate(&self.model),
        }
    }

    pub(crate) fn restore(&mut self, snapshot: &Snapshot<M>) {
        self.core = snapshot.core.clone();
        self.values.assign(&snapshot.values);
        self.model = duplicate(&snapshot.model);
    }

    /// The bytes of a saved state: magic, format, model and GUID, payload, checksum.
    pub(crate) fn serialize(&self, snapshot: &Snapshot<M>) -> Result<Vec<u8>, String> {
        let mut w = StateWriter::new();
        for b in SERIAL_MAGIC {
            w.put_u8(*b);
        }
        w.put_u32(SERIAL_FORMAT);
        w.put_u32(state_version::<M>());
        w.put_str(M::INFO.model_identifier);
        w.put_str(&self.guid);
        let core = &snapshot.core;
        w.put_u8(core.state as u8);
        w.put_f64(core.time);
        w.put_f64(core.start_time);
        w.put_bool(core.stop_time.is_some());
        w.put_f64(core.stop_time.unwrap_or(0.0));
        w.put_bool(core.terminated);
        w.put_f64(core.last_successful_time);
        w.put_bool(core.model_stale);
        snapshot.values.save(&mut w);
        w.put_bool(snapshot.model.is_some());
        if let (Some(model), Some(ops)) = (&snapshot.model, M::STATE) {
            (ops.save)(model, &mut w)?;
        }
        let checksum = fnv1a64(FNV_OFFSET, w.bytes());
        w.put_u64(checksum);
        Ok(w.into_bytes())
    }

    pub(crate) fn deserialize(&self, bytes: &[u8]) -> Result<Snapshot<M>, String> {
        let id = M::INFO.model_identifier;
        let not_ours = |why: String| format!("not a serialized {id} state: {why}");
        if bytes.len() < SERIAL_MAGIC.len() + 8 {
            return Err(not_ours(format!("only {} bytes", bytes.len())));
        }
        let (payload, tail) = bytes.split_at(bytes.len() - 8);
        let mut checksum = [0u8; 8];
        checksum.copy_from_slice(tail);
        if !payload.starts_with(SERIAL_MAGIC) {
            return Err(not_ours("wrong magic bytes".into()));
        }
        if u64::from_le_bytes(checksum) != fnv1a64(FNV_OFFSET, payload) {
            return Err(not_ours("checksum mismatch (corrupted bytes)".into()));
        }
        let mut r = StateReader::new(&payload[SERIAL_MAGIC.len()..]);
        let codec = |e: CodecError| not_ours(e.to_string());
        let format = r.get_u32().map_err(codec)?;
        if format != SERIAL_FORMAT {
            return Err(not_ours(format!(
                "format {format}, this FMU reads {SERIAL_FORMAT}"
            )));
        }
        let version = r.get_u32().map_err(codec)?;
        if version != state_version::<M>() {
            return Err(format!(
                "serialized state of layout version {version}, this build of {id} reads {}",
                state_version::<M>()
            ));
        }
        let other_id = r.get_str().map_err(codec)?;
        if other_id != id {
            return Err(format!(
                "serialized state of another FMU (\"{other_id}\"), not of {id}"
            ));
        }
        let other_guid = r.get_str().map_err(codec)?;
        if other_guid != self.guid {
            return Err(format!(
                "serialized state of another version of {id} (GUID {other_guid}, this FMU is {})",
                self.guid
            ));
        }
        let state = MachineState::from_u8(r.get_u8().map_err(codec)?)
            .ok_or_else(|| not_ours("unknown machine state".into()))?;
        let time = r.get_f64().map_err(codec)?;
        let start_time = r.get_f64().map_err(codec)?;
        let has_stop = r.get_bool().map_err(codec)?;
        let stop = r.get_f64().map_err(codec)?;
        let core = Core {
            state,
            time,
            start_time,
            stop_time: has_stop.then_some(stop),
            terminated: r.get_bool().map_err(codec)?,
            last_successful_time: r.get_f64().map_err(codec)?,
            model_stale: r.get_bool().map_err(codec)?,
        };
        // The clock as fmi2SetupExperiment and fmi2DoStep leave it: finite, the stop time
        // not before the start time (a NaN time would pass every communication point).
        let stop_ok = core
            .stop_time
            .is_none_or(|t| t.is_finite() && t >= start_time);
        if !(time.is_finite()
            && start_time.is_finite()
            && core.last_successful_time.is_finite()
            && stop_ok)
        {
            return Err(not_ours(format!(
                "its clock is not sound (time {time}, start {start_time}, stop {:?}, last \
                 successful {})",
                core.stop_time, core.last_successful_time
            )));
        }
        let values = Values::load(&mut r, M::INFO.variables).map_err(codec)?;
        for decl in M::INFO.variables {
            let Some(value) = values.get(decl.vr) else {
                continue;
            };
            if matches!(decl.causality, Causality::Parameter | Causality::Input) {
                check_range(decl, value).map_err(|e| not_ours(format!("variable {e}")))?;
            } else if let Value::Real(x) = value {
                // Outputs are finite after every step: a saved one is too.
                if !x.is_finite() {
                    return Err(not_ours(format!("its {} is {x}", decl.name)));
                }
            }
        }
        let model = if r.get_bool().map_err(codec)? {
            let ops = M::STATE.ok_or_else(|| {
                not_ours("it holds a model state, and this model has no FMU state".into())
            })?;
            let clock = crate::model::Clock {
                time: core.time,
                start_time: core.start_time,
            };
            Some((ops.load)(&mut r, &clock).map_err(codec)?)
        } else {
            None
        };
        r.finish().map_err(codec)?;
        Ok(Snapshot {
            tag: instance_tag(id) ^ SNAPSHOT_SALT,
            core,
            values,
            model,
        })
    }

    /// The snapshot behind an `fmi2FMUstate`, if it is a live one of this model's.
    ///
    /// # Safety
    /// No other reference to the snapshot is alive.
    pub(crate) unsafe fn snapshot_of<'a>(state: fmi2FMUstate) -> Option<&'a mut Snapshot<M>> {
        let address = crate::registry::state(state as usize)?;
        let snapshot = (address as *mut Snapshot<M>).as_mut()?;
        (snapshot.tag == instance_tag(M::INFO.model_identifier) ^ SNAPSHOT_SALT).then_some(snapshot)
    }
}

/// A copy of the model, by its [`StateOps`] (none without them: the layer refuses FMU
/// state for such a model before it gets here).
fn duplicate<M: Model>(model: &Option<M>) -> Option<M> {
    let ops = M::STATE?;
    model.as_ref().map(ops.duplicate)
}

/// The model's state layout version (0 for a model without FMU state).
fn state_version<M: Model>() -> u32 {
    M::STATE.map_or(0, |ops| ops.version)
}

const SERIAL_MAGIC: &[u8; 8] = b"KITEFMU\x02";
const SERIAL_FORMAT: u32 = 1;

/// Whether `value` is one `decl` may take: a finite Real, within the declared min and max.
pub fn check_range(decl: &VarDecl, value: &Value) -> Result<(), String> {
    let name = decl.name;
    let number = match value {
        Value::Real(x) => {
            if !x.is_finite() {
                return Err(format!("\"{name}\" = {x}: a Real must be finite"));
            }
            *x
        }
        Value::Integer(i) => f64::from(*i),
        Value::Boolean(_) | Value::String(_) => return Ok(()),
    };
    if let Some(min) = decl.min {
        if number < min {
            return Err(format!("\"{name}\" = {number} is below its min {min}"));
        }
    }
    if let Some(max) = decl.max {
        if number > max {
            return Err(format!("\"{name}\" = {number} is above its max {max}"));
        }
    }
    Ok(())
}

/// A C string argument as text, or an error that names the argument.
///
/// # Safety
/// `s` is null or points at a NUL-terminated string.
pub(crate) unsafe fn c_str_arg(s: *const c_char, what: &str) -> Result<String, String> {
    if s.is_null() {
        return Err(format!("argument {what} is NULL"));
    }
    Ok(CStr::from_ptr(s).to_string_lossy().into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_time_tolerance_is_1_ns_or_8_ulps() {
        assert_eq!(time_tolerance(0.0), 1e-9);
        assert_eq!(time_tolerance(1000.0), 1e-9);
        // 2^20 s: an ulp is 2^-32 s, 8 of them 2^-29 s.
        assert_eq!(time_tolerance(1_048_576.0), 2f64.powi(-29));
        // 1e15 lies in [2^49, 2^50): an ulp is 2^-3 s = 0.125 s.
        assert_eq!(time_tolerance(1e15), 1.0);
        assert_eq!(time_tolerance(-1e15), 1.0);
        assert_eq!(time_tolerance(f64::INFINITY), 1e-9);
    }

    /// A master computing `t0 + k*h` in f64 lands on the FMU's `t + h` (the previous point
    /// plus the step) within a few ulps, at every magnitude; errors of seconds at 1e15 s do not.
    #[test]
    fn a_master_computing_t0_plus_k_h_is_within_the_tolerance() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst_ulps: f64 = 0.0;
        for case in 0..100_000 {
            let sign = if uniform() < 0.5 { -1.0 } else { 1.0 };
            let t0 = if case % 4 == 0 {
                0.0
            } else {
                sign * 10f64.powf(-3.0 + 18.0 * uniform())
            };
            let h = 10f64.powf(-6.0 + 9.0 * uniform());
            let k = 1.0 + (10f64.powf(7.0 * uniform())).floor();
            let master = t0 + k * h;
            let fmu = (t0 + (k - 1.0) * h) + h;
            let scale = fmu.abs().max(t0.abs());
            let error = (master - fmu).abs();
            assert!(
                error <= time_tolerance(scale),
                "t0 = {t0}, h = {h}, k = {k}: {master} against {fmu}"
            );
            worst_ulps = worst_ulps.max(error / ulp(scale));
        }
        assert!(worst_ulps <= 4.0, "{worst_ulps} ulps");
        for error in [2.0, 3e5] {
            assert!(error > time_tolerance(1e15));
        }
    }
}
