//! One FMU instance behind a safe interface, FMI 2.0 or FMI 3.0: every FMI status
//! becomes a `Result`.

use crate::error::{Error, Result};
use crate::ffi::*;
use crate::ffi3;
use crate::fmu::{Api, Api3, Binary, Fmu};
use std::collections::VecDeque;
use std::ffi::{c_void, CStr, CString};
use std::sync::{Arc, Mutex};

/// One message an FMU logged.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRecord {
    pub status: Status,
    pub category: String,
    pub message: String,
}

/// How many log records an instance keeps (the newest).
const KEPT_RECORDS: usize = 200;

/// Which log messages an instance prints to stderr as they come.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Echo {
    Nothing,
    /// `fmi2Warning` messages only: discards and errors reach the user through the
    /// harness's own report, which quotes them.
    Warnings,
    Everything,
}

/// Where an instance's log messages go: kept for error reports, optionally echoed.
#[derive(Debug)]
pub struct LogSink {
    instance: String,
    echo: Echo,
    records: Mutex<VecDeque<LogRecord>>,
}

impl LogSink {
    fn push(&self, record: LogRecord) {
        let echo = match self.echo {
            Echo::Nothing => false,
            Echo::Warnings => record.status == Status::Warning,
            Echo::Everything => true,
        };
        if echo {
            eprintln!(
                "[{}] {}: {}",
                self.instance,
                record.status.name(),
                record.message
            );
        }
        if let Ok(mut records) = self.records.lock() {
            if records.len() == KEPT_RECORDS {
                records.pop_front();
            }
            records.push_back(record);
        }
    }

    /// The records kept so far, oldest first.
    pub fn records(&self) -> Vec<LogRecord> {
        self.records
            .lock()
            .map(|r| r.iter().cloned().collect())
            .unwrap_or_default()
    }
}

extern "C" {
    /// The variadic `fmi2CallbackLogger` every FMU gets (`src/logger.c`): it formats the
    /// message with its arguments and calls [`cosim_master_log`].
    fn cosim_master_logger(
        env: fmi2ComponentEnvironment,
        instance: fmi2String,
        status: fmi2Status,
        category: fmi2String,
        format: fmi2String,
        ...
    );
}

/// Takes one finished log message from the C shim into the instance's [`LogSink`].
///
/// # Safety
/// Called by `cosim_master_logger` only: `env` is the `LogSink` of a live instance, each
/// string NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn cosim_master_log(
    env: fmi2ComponentEnvironment,
    _instance_name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    message: fmi2String,
) {
    let _ = std::panic::catch_unwind(|| {
        // SAFETY: env is the LogSink this master registered; strings are NUL-terminated.
        let Some(sink) = (unsafe { (env as *const LogSink).as_ref() }) else {
            return;
        };
        let text = |s: fmi2String| {
            if s.is_null() {
                String::new()
            } else {
                unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned()
            }
        };
        sink.push(LogRecord {
            status: Status::from_raw(status).unwrap_or(Status::Fatal),
            category: text(category),
            message: text(message),
        });
    });
}

/// How a step ended, short of an error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepStatus {
    Ok,
    Warning,
    /// The FMU computed only up to `last_successful_time`; `terminated` if it cannot go on.
    Discard {
        terminated: bool,
        last_successful_time: f64,
    },
}

/// A live FMU instance, freed on drop: one interface over FMI 2.0 and FMI 3.0
/// co-simulation FMUs (Real is FMI 3.0's Float64, Integer its Int32).
pub struct Instance {
    backend: Backend,
    name: String,
    // Must outlive the instance: the FMU keeps a pointer to it.
    sink: Box<LogSink>,
}

enum Backend {
    Fmi2 {
        api: Arc<Api>,
        component: fmi2Component,
        // Must outlive the component: the FMU keeps a pointer to it.
        _callbacks: Box<fmi2CallbackFunctions>,
    },
    Fmi3 {
        api: Arc<Api3>,
        instance: ffi3::fmi3Instance,
        /// `fmi3EnterInitializationMode` takes the start and stop times that FMI 2.0
        /// sets with `fmi2SetupExperiment`.
        experiment: (f64, Option<f64>),
    },
}

impl std::fmt::Debug for Instance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Instance")
            .field("name", &self.name)
            .finish()
    }
}

/// The FMI 3.0 log callback: the message is text already (no format).
///
/// # Safety
/// Called by an FMU with the `instanceEnvironment` this master gave it: the `LogSink` of
/// a live instance; each string NULL or NUL-terminated.
unsafe extern "C" fn cosim_master_log3(
    env: ffi3::fmi3InstanceEnvironment,
    status: ffi3::fmi3Status,
    category: ffi3::fmi3String,
    message: ffi3::fmi3String,
) {
    // SAFETY: the same contract.
    unsafe { cosim_master_log(env, std::ptr::null(), status, category, message) }
}

fn new_sink(name: &str, echo: Echo) -> Box<LogSink> {
    Box::new(LogSink {
        instance: name.to_string(),
        echo,
        records: Mutex::new(VecDeque::new()),
    })
}

impl Instance {
    /// Instantiates `fmu` as co-simulation slave `name`, printing the messages `echo` selects.
    pub fn new(fmu: &Fmu, name: &str, logging_on: bool, echo: Echo) -> Result<Self> {
        match &fmu.binary {
            Binary::Fmi2(_) => {
                let guid = fmu.model_description.guid.clone();
                Self::with_arguments(fmu, name, &guid, fmi2CoSimulation, logging_on, echo)
            }
            Binary::Fmi3(api) => Self::instantiate_fmi3(fmu, api, name, logging_on, echo),
        }
    }

    /// `fmi2Instantiate` with a chosen GUID and FMU type (conformance tests pass wrong ones);
    /// an FMI 3.0 FMU is refused.
    pub fn with_arguments(
        fmu: &Fmu,
        name: &str,
        guid: &str,
        fmu_type: fmi2Type,
        logging_on: bool,
        echo: Echo,
    ) -> Result<Self> {
        let Binary::Fmi2(api) = &fmu.binary else {
            return Err(Error::Usage(format!(
                "{}: fmi2Instantiate of an FMI 3.0 FMU",
                fmu.source.display()
            )));
        };
        let sink = new_sink(name, echo);
        let callbacks = Box::new(fmi2CallbackFunctions {
            logger: Some(cosim_master_logger),
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: &*sink as *const LogSink as *mut c_void,
        });
        let c_name =
            CString::new(name).map_err(|_| Error::Usage(format!("bad instance name {name:?}")))?;
        let guid = CString::new(guid).map_err(|_| Error::Usage("GUID with a NUL byte".into()))?;
        let resources = CString::new(file_uri(&fmu.resources())).unwrap_or_default();
        // SAFETY: every pointer is valid for the call; callbacks and sink outlive the instance.
        let component = unsafe {
            (api.fmi2Instantiate)(
                c_name.as_ptr(),
                fmu_type,
                guid.as_ptr(),
                resources.as_ptr(),
                &*callbacks,
                fmi2False,
                if logging_on { fmi2True } else { fmi2False },
            )
        };
        if component.is_null() {
            return Err(Error::Call {
                instance: name.to_string(),
                function: "fmi2Instantiate",
                status: "NULL",
                log: problems(&sink),
            });
        }
        Ok(Instance {
            backend: Backend::Fmi2 {
                api: api.clone(),
                component,
                _callbacks: callbacks,
            },
            name: name.to_string(),
            sink,
        })
    }

    /// `fmi3InstantiateCoSimulation`: no event mode, no early return, no intermediate
    /// updates; the resources folder's path (with its trailing separator) where the FMU
    /// has one.
    fn instantiate_fmi3(
        fmu: &Fmu,
        api: &Arc<Api3>,
        name: &str,
        logging_on: bool,
        echo: Echo,
    ) -> Result<Self> {
        let sink = new_sink(name, echo);
        let c_name =
            CString::new(name).map_err(|_| Error::Usage(format!("bad instance name {name:?}")))?;
        let token = CString::new(fmu.model_description.guid.as_str())
            .map_err(|_| Error::Usage("instantiationToken with a NUL byte".into()))?;
        // An absolute path (FMI 3.0: "the absolute file path"), however the FMU was named.
        let resources = fmu.resources();
        let resources = resources
            .is_dir()
            .then(|| std::path::absolute(&resources).ok())
            .flatten()
            .and_then(|resources| {
                let mut path = resources.into_os_string();
                path.push(std::path::MAIN_SEPARATOR_STR);
                CString::new(path.to_string_lossy().into_owned()).ok()
            });
        // SAFETY: every pointer is valid for the call; the sink outlives the instance.
        let instance = unsafe {
            (api.fmi3InstantiateCoSimulation)(
                c_name.as_ptr(),
                token.as_ptr(),
                resources.as_ref().map_or(std::ptr::null(), |r| r.as_ptr()),
                false,
                // FMI 3.0 logs nothing without loggingOn: on, so that warnings and errors
                // reach the log; debug logging off unless asked (below).
                true,
                false,
                false,
                std::ptr::null(),
                0,
                &*sink as *const LogSink as *mut c_void,
                Some(cosim_master_log3),
                None,
            )
        };
        if instance.is_null() {
            return Err(Error::Call {
                instance: name.to_string(),
                function: "fmi3InstantiateCoSimulation",
                status: "NULL",
                log: problems(&sink),
            });
        }
        let instance = Instance {
            backend: Backend::Fmi3 {
                api: api.clone(),
                instance,
                experiment: (0.0, None),
            },
            name: name.to_string(),
            sink,
        };
        if !logging_on {
            // SAFETY: the instance is live; no categories: all of them.
            let raw =
                unsafe { (api.fmi3SetDebugLogging)(instance.fmi3(), false, 0, std::ptr::null()) };
            instance.check("fmi3SetDebugLogging", raw)?;
        }
        Ok(instance)
    }

    /// The FMI 3.0 instance pointer (NULL for an FMI 2.0 instance).
    fn fmi3(&self) -> ffi3::fmi3Instance {
        match &self.backend {
            Backend::Fmi3 { instance, .. } => *instance,
            Backend::Fmi2 { .. } => std::ptr::null_mut(),
        }
    }

    /// The instance name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The log records kept so far.
    pub fn log(&self) -> Vec<LogRecord> {
        self.sink.records()
    }

    /// The raw FMI 2.0 API and component, for conformance tests that make illegal calls on
    /// purpose.
    ///
    /// # Panics
    /// On an FMI 3.0 instance (the conformance tests are FMI 2.0's).
    pub fn raw(&self) -> (&Api, fmi2Component) {
        match &self.backend {
            Backend::Fmi2 { api, component, .. } => (api, *component),
            Backend::Fmi3 { .. } => panic!("Instance::raw: {} is an FMI 3.0 instance", self.name),
        }
    }

    fn check(&self, function: &'static str, raw: fmi2Status) -> Result<Status> {
        match Status::from_raw(raw) {
            Some(s @ (Status::Ok | Status::Warning | Status::Discard | Status::Pending)) => Ok(s),
            Some(s) => Err(self.call_error(function, s.name())),
            None => Err(self.call_error(function, "an undefined status")),
        }
    }

    fn call_error(&self, function: &'static str, status: &'static str) -> Error {
        Error::Call {
            instance: self.name.clone(),
            function,
            status,
            log: problems(&self.sink),
        }
    }

    /// `fmi2SetupExperiment` without tolerance (FMI 3.0: the times are kept for
    /// `fmi3EnterInitializationMode`).
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<()> {
        let raw = match &mut self.backend {
            Backend::Fmi2 { api, component, .. } => {
                let (defined, stop) = stop.map_or((fmi2False, 0.0), |s| (fmi2True, s));
                // SAFETY: component is live.
                unsafe {
                    (api.fmi2SetupExperiment)(*component, fmi2False, 0.0, start, defined, stop)
                }
            }
            Backend::Fmi3 { experiment, .. } => {
                *experiment = (start, stop);
                return Ok(());
            }
        };
        self.check("fmi2SetupExperiment", raw).map(drop)
    }

    pub fn enter_initialization_mode(&mut self) -> Result<()> {
        // SAFETY (every call below): the component or instance is live; each array holds
        // the number of elements passed with it.
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => ("fmi2EnterInitializationMode", unsafe {
                (api.fmi2EnterInitializationMode)(*component)
            }),
            Backend::Fmi3 {
                api,
                instance,
                experiment: (start, stop),
            } => ("fmi3EnterInitializationMode", unsafe {
                (api.fmi3EnterInitializationMode)(
                    *instance,
                    false,
                    0.0,
                    *start,
                    stop.is_some(),
                    stop.unwrap_or(0.0),
                )
            }),
        };
        self.check(function, raw).map(drop)
    }

    pub fn exit_initialization_mode(&mut self) -> Result<()> {
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => ("fmi2ExitInitializationMode", unsafe {
                (api.fmi2ExitInitializationMode)(*component)
            }),
            Backend::Fmi3 { api, instance, .. } => ("fmi3ExitInitializationMode", unsafe {
                (api.fmi3ExitInitializationMode)(*instance)
            }),
        };
        self.check(function, raw).map(drop)
    }

    pub fn terminate(&mut self) -> Result<()> {
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => {
                ("fmi2Terminate", unsafe { (api.fmi2Terminate)(*component) })
            }
            Backend::Fmi3 { api, instance, .. } => {
                ("fmi3Terminate", unsafe { (api.fmi3Terminate)(*instance) })
            }
        };
        self.check(function, raw).map(drop)
    }

    pub fn reset(&mut self) -> Result<()> {
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => {
                ("fmi2Reset", unsafe { (api.fmi2Reset)(*component) })
            }
            Backend::Fmi3 { api, instance, .. } => {
                ("fmi3Reset", unsafe { (api.fmi3Reset)(*instance) })
            }
        };
        self.check(function, raw).map(drop)
    }

    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<()> {
        assert_eq!(vrs.len(), out.len());
        let (p, n, o) = (vrs.as_ptr(), vrs.len(), out.as_mut_ptr());
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => ("fmi2GetReal", unsafe {
                (api.fmi2GetReal)(*component, p, n, o)
            }),
            Backend::Fmi3 { api, instance, .. } => ("fmi3GetFloat64", unsafe {
                (api.fmi3GetFloat64)(*instance, p, n, o, n)
            }),
        };
        self.check(function, raw).map(drop)
    }

    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<()> {
        assert_eq!(vrs.len(), values.len());
        let (p, n, v) = (vrs.as_ptr(), vrs.len(), values.as_ptr());
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => ("fmi2SetReal", unsafe {
                (api.fmi2SetReal)(*component, p, n, v)
            }),
            Backend::Fmi3 { api, instance, .. } => ("fmi3SetFloat64", unsafe {
                (api.fmi3SetFloat64)(*instance, p, n, v, n)
            }),
        };
        self.check(function, raw).map(drop)
    }

    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<()> {
        assert_eq!(vrs.len(), out.len());
        let (p, n, o) = (vrs.as_ptr(), vrs.len(), out.as_mut_ptr());
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => ("fmi2GetInteger", unsafe {
                (api.fmi2GetInteger)(*component, p, n, o)
            }),
            Backend::Fmi3 { api, instance, .. } => ("fmi3GetInt32", unsafe {
                (api.fmi3GetInt32)(*instance, p, n, o, n)
            }),
        };
        self.check(function, raw).map(drop)
    }

    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Result<()> {
        assert_eq!(vrs.len(), values.len());
        let (p, n, v) = (vrs.as_ptr(), vrs.len(), values.as_ptr());
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => ("fmi2SetInteger", unsafe {
                (api.fmi2SetInteger)(*component, p, n, v)
            }),
            Backend::Fmi3 { api, instance, .. } => ("fmi3SetInt32", unsafe {
                (api.fmi3SetInt32)(*instance, p, n, v, n)
            }),
        };
        self.check(function, raw).map(drop)
    }

    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [bool]) -> Result<()> {
        assert_eq!(vrs.len(), out.len());
        let (p, n) = (vrs.as_ptr(), vrs.len());
        match &self.backend {
            Backend::Fmi2 { api, component, .. } => with_buffer(n, |raw_values| {
                let raw =
                    unsafe { (api.fmi2GetBoolean)(*component, p, n, raw_values.as_mut_ptr()) };
                self.check("fmi2GetBoolean", raw)?;
                for (o, r) in out.iter_mut().zip(raw_values) {
                    *o = *r != fmi2False;
                }
                Ok(())
            }),
            // Bytes, not bool: an FMU that writes another byte than 0 or 1 gives true,
            // not undefined behaviour (fmi3Boolean is C's bool, one byte).
            Backend::Fmi3 { api, instance, .. } => with_buffer(n, |raw_values: &mut [u8]| {
                let raw = unsafe {
                    (api.fmi3GetBoolean)(*instance, p, n, raw_values.as_mut_ptr().cast(), n)
                };
                self.check("fmi3GetBoolean", raw)?;
                for (o, r) in out.iter_mut().zip(raw_values) {
                    *o = *r != 0;
                }
                Ok(())
            }),
        }
    }

    pub fn set_boolean(&mut self, vrs: &[u32], values: &[bool]) -> Result<()> {
        assert_eq!(vrs.len(), values.len());
        let (p, n) = (vrs.as_ptr(), vrs.len());
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => with_buffer(n, |raw_values| {
                for (r, b) in raw_values.iter_mut().zip(values) {
                    *r = if *b { fmi2True } else { fmi2False };
                }
                ("fmi2SetBoolean", unsafe {
                    (api.fmi2SetBoolean)(*component, p, n, raw_values.as_ptr())
                })
            }),
            Backend::Fmi3 { api, instance, .. } => ("fmi3SetBoolean", unsafe {
                (api.fmi3SetBoolean)(*instance, p, n, values.as_ptr(), n)
            }),
        };
        self.check(function, raw).map(drop)
    }

    pub fn get_string(&mut self, vr: u32) -> Result<String> {
        let mut out: fmi2String = std::ptr::null();
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => ("fmi2GetString", unsafe {
                (api.fmi2GetString)(*component, &vr, 1, &mut out)
            }),
            Backend::Fmi3 { api, instance, .. } => ("fmi3GetString", unsafe {
                (api.fmi3GetString)(*instance, &vr, 1, &mut out, 1)
            }),
        };
        self.check(function, raw)?;
        if out.is_null() {
            return Err(self.call_error(function, "a NULL string"));
        }
        // SAFETY: a non-NULL string the FMU returned, valid until the next call.
        Ok(unsafe { CStr::from_ptr(out) }
            .to_string_lossy()
            .into_owned())
    }

    pub fn set_string(&mut self, vr: u32, value: &str) -> Result<()> {
        let value = CString::new(value)
            .map_err(|_| Error::Usage(format!("string with a NUL byte: {value:?}")))?;
        let ptr = value.as_ptr();
        let (function, raw) = match &self.backend {
            Backend::Fmi2 { api, component, .. } => ("fmi2SetString", unsafe {
                (api.fmi2SetString)(*component, &vr, 1, &ptr)
            }),
            Backend::Fmi3 { api, instance, .. } => ("fmi3SetString", unsafe {
                (api.fmi3SetString)(*instance, &vr, 1, &ptr, 1)
            }),
        };
        self.check(function, raw).map(drop)
    }

    /// One step; on a discard, whether the FMU terminated and how far it got (FMI 2.0
    /// asks with `fmi2GetBooleanStatus`/`fmi2GetRealStatus`; FMI 3.0's `fmi3DoStep` says
    /// so, also for a step that succeeded and asks to end the simulation).
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<StepStatus> {
        match &self.backend {
            Backend::Fmi2 { api, component, .. } => {
                let raw = unsafe { (api.fmi2DoStep)(*component, t, h, fmi2True) };
                match self.check("fmi2DoStep", raw)? {
                    Status::Ok => Ok(StepStatus::Ok),
                    Status::Warning => Ok(StepStatus::Warning),
                    Status::Discard => {
                        let mut terminated = fmi2False;
                        let mut last = f64::NAN;
                        let s1 = unsafe {
                            (api.fmi2GetBooleanStatus)(*component, fmi2Terminated, &mut terminated)
                        };
                        let s2 = unsafe {
                            (api.fmi2GetRealStatus)(*component, fmi2LastSuccessfulTime, &mut last)
                        };
                        Ok(StepStatus::Discard {
                            terminated: s1 == fmi2OK && terminated != fmi2False,
                            last_successful_time: if s2 == fmi2OK { last } else { t },
                        })
                    }
                    Status::Pending => Err(self.call_error(
                        "fmi2DoStep",
                        "fmi2Pending (asynchronous steps are not supported)",
                    )),
                    Status::Error | Status::Fatal => Err(self.call_error("fmi2DoStep", "an error")),
                }
            }
            Backend::Fmi3 { api, instance, .. } => {
                let (mut event, mut terminate, mut early, mut last) = (false, false, false, t);
                let raw = unsafe {
                    (api.fmi3DoStep)(
                        *instance,
                        t,
                        h,
                        true,
                        &mut event,
                        &mut terminate,
                        &mut early,
                        &mut last,
                    )
                };
                let status = self.check("fmi3DoStep", raw)?;
                let last = if last.is_finite() { last } else { t };
                match status {
                    Status::Ok | Status::Warning if terminate => Ok(StepStatus::Discard {
                        terminated: true,
                        last_successful_time: last,
                    }),
                    Status::Ok => Ok(StepStatus::Ok),
                    Status::Warning => Ok(StepStatus::Warning),
                    Status::Discard => Ok(StepStatus::Discard {
                        terminated: terminate,
                        last_successful_time: last,
                    }),
                    Status::Pending | Status::Error | Status::Fatal => {
                        Err(self.call_error("fmi3DoStep", "an error"))
                    }
                }
            }
        }
    }

    /// The last messages of status warning or worse, newest last.
    pub fn problems(&self) -> Vec<String> {
        problems(&self.sink)
    }
}

fn problems(sink: &LogSink) -> Vec<String> {
    let records = sink.records();
    let mut lines: Vec<String> = records
        .iter()
        .filter(|r| r.status >= Status::Warning)
        .map(|r| r.message.clone())
        .collect();
    let keep = lines.len().saturating_sub(3);
    lines.drain(..keep);
    lines
}

/// Runs `f` on `n` zeroed values: on the stack for as many as a step usually reads or
/// sets, so that stepping allocates nothing.
fn with_buffer<T: Copy + Default, R>(n: usize, f: impl FnOnce(&mut [T]) -> R) -> R {
    const ON_STACK: usize = 32;
    if n <= ON_STACK {
        f(&mut [T::default(); ON_STACK][..n])
    } else {
        f(&mut vec![T::default(); n])
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: the component or instance is live and freed exactly once.
        match &self.backend {
            Backend::Fmi2 { api, component, .. } => unsafe { (api.fmi2FreeInstance)(*component) },
            Backend::Fmi3 { api, instance, .. } => unsafe { (api.fmi3FreeInstance)(*instance) },
        }
    }
}

/// A `file:` URI of an absolute path, every byte but the unreserved ones and `/` escaped
/// (RFC 3986), as FMI 2.0 asks of `fmuResourceLocation` (`C:\x` becomes `file:///C:/x`).
pub fn file_uri(path: &std::path::Path) -> String {
    // A relative path (an unpacked FMU given as `dir`) is made absolute first: the URI
    // must not depend on where the FMU later resolves it.
    let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let text = path.to_string_lossy().replace('\\', "/");
    let mut uri = String::from(if text.starts_with('/') {
        "file://"
    } else {
        "file:///"
    });
    for &b in text.as_bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/:".contains(&b) {
            uri.push(b as char);
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri
}

#[cfg(test)]
mod uri_tests {
    #[test]
    fn a_folder_with_spaces_and_percent_signs_survives_its_file_uri() {
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("a b%c ü");
        std::fs::create_dir(&folder).unwrap();
        let uri = super::file_uri(&folder);
        assert!(uri.starts_with("file:///") && !uri.contains(' '), "{uri}");
        // The temporary folder's own name is made of unreserved characters only.
        let expected = format!("file://{}/a%20b%25c%20%C3%BC", dir.path().display());
        assert_eq!(uri, expected);
    }

    #[test]
    fn a_relative_path_gets_the_uri_of_its_absolute_path() {
        let here = std::env::current_dir().unwrap();
        let uri = super::file_uri(std::path::Path::new("some/dir"));
        assert_eq!(uri, super::file_uri(&here.join("some/dir")));
        assert!(
            uri.starts_with("file:///") && uri.ends_with("/some/dir"),
            "{uri}"
        );
    }
}
