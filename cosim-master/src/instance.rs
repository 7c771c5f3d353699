//! One FMU instance behind a safe interface: every FMI status becomes a `Result`.

use crate::error::{Error, Result};
use crate::ffi::*;
use crate::fmu::{Api, Fmu};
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

/// A live FMU instance, freed on drop.
pub struct Instance {
    api: Arc<Api>,
    component: fmi2Component,
    name: String,
    // Both must outlive the component: the FMU keeps pointers to them.
    sink: Box<LogSink>,
    _callbacks: Box<fmi2CallbackFunctions>,
}

impl std::fmt::Debug for Instance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Instance")
            .field("name", &self.name)
            .finish()
    }
}

impl Instance {
    /// Instantiates `fmu` as co-simulation slave `name`, printing the messages `echo` selects.
    pub fn new(fmu: &Fmu, name: &str, logging_on: bool, echo: Echo) -> Result<Self> {
        let guid = fmu.model_description.guid.clone();
        Self::with_arguments(fmu, name, &guid, fmi2CoSimulation, logging_on, echo)
    }

    /// `fmi2Instantiate` with a chosen GUID and FMU type (conformance tests pass wrong ones).
    pub fn with_arguments(
        fmu: &Fmu,
        name: &str,
        guid: &str,
        fmu_type: fmi2Type,
        logging_on: bool,
        echo: Echo,
    ) -> Result<Self> {
        let sink = Box::new(LogSink {
            instance: name.to_string(),
            echo,
            records: Mutex::new(VecDeque::new()),
        });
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
            (fmu.api.fmi2Instantiate)(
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
            api: fmu.api.clone(),
            component,
            name: name.to_string(),
            sink,
            _callbacks: callbacks,
        })
    }

    /// The instance name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The log records kept so far.
    pub fn log(&self) -> Vec<LogRecord> {
        self.sink.records()
    }

    /// The raw API and component, for conformance tests that make illegal calls on purpose.
    pub fn raw(&self) -> (&Api, fmi2Component) {
        (&self.api, self.component)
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

    /// `fmi2SetupExperiment` without tolerance.
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<()> {
        let (defined, stop) = stop.map_or((fmi2False, 0.0), |s| (fmi2True, s));
        // SAFETY: component is live.
        let raw = unsafe {
            (self.api.fmi2SetupExperiment)(self.component, fmi2False, 0.0, start, defined, stop)
        };
        self.check("fmi2SetupExperiment", raw).map(drop)
    }

    pub fn enter_initialization_mode(&mut self) -> Result<()> {
        let raw = unsafe { (self.api.fmi2EnterInitializationMode)(self.component) };
        self.check("fmi2EnterInitializationMode", raw).map(drop)
    }

    pub fn exit_initialization_mode(&mut self) -> Result<()> {
        let raw = unsafe { (self.api.fmi2ExitInitializationMode)(self.component) };
        self.check("fmi2ExitInitializationMode", raw).map(drop)
    }

    pub fn terminate(&mut self) -> Result<()> {
        let raw = unsafe { (self.api.fmi2Terminate)(self.component) };
        self.check("fmi2Terminate", raw).map(drop)
    }

    pub fn reset(&mut self) -> Result<()> {
        let raw = unsafe { (self.api.fmi2Reset)(self.component) };
        self.check("fmi2Reset", raw).map(drop)
    }

    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<()> {
        assert_eq!(vrs.len(), out.len());
        let raw = unsafe {
            (self.api.fmi2GetReal)(self.component, vrs.as_ptr(), vrs.len(), out.as_mut_ptr())
        };
        self.check("fmi2GetReal", raw).map(drop)
    }

    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<()> {
        assert_eq!(vrs.len(), values.len());
        let raw = unsafe {
            (self.api.fmi2SetReal)(self.component, vrs.as_ptr(), vrs.len(), values.as_ptr())
        };
        self.check("fmi2SetReal", raw).map(drop)
    }

    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<()> {
        assert_eq!(vrs.len(), out.len());
        let raw = unsafe {
            (self.api.fmi2GetInteger)(self.component, vrs.as_ptr(), vrs.len(), out.as_mut_ptr())
        };
        self.check("fmi2GetInteger", raw).map(drop)
    }

    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Result<()> {
        assert_eq!(vrs.len(), values.len());
        let raw = unsafe {
            (self.api.fmi2SetInteger)(self.component, vrs.as_ptr(), vrs.len(), values.as_ptr())
        };
        self.check("fmi2SetInteger", raw).map(drop)
    }

    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [bool]) -> Result<()> {
        let mut raw_values = vec![fmi2False; vrs.len()];
        let raw = unsafe {
            (self.api.fmi2GetBoolean)(
                self.component,
                vrs.as_ptr(),
                vrs.len(),
                raw_values.as_mut_ptr(),
            )
        };
        self.check("fmi2GetBoolean", raw)?;
        for (o, r) in out.iter_mut().zip(raw_values) {
            *o = r != fmi2False;
        }
        Ok(())
    }

    pub fn set_boolean(&mut self, vrs: &[u32], values: &[bool]) -> Result<()> {
        let raw_values: Vec<fmi2Boolean> = values
            .iter()
            .map(|b| if *b { fmi2True } else { fmi2False })
            .collect();
        let raw = unsafe {
            (self.api.fmi2SetBoolean)(self.component, vrs.as_ptr(), vrs.len(), raw_values.as_ptr())
        };
        self.check("fmi2SetBoolean", raw).map(drop)
    }

    pub fn get_string(&mut self, vr: u32) -> Result<String> {
        let mut out: fmi2String = std::ptr::null();
        let raw = unsafe { (self.api.fmi2GetString)(self.component, &vr, 1, &mut out) };
        self.check("fmi2GetString", raw)?;
        if out.is_null() {
            return Err(self.call_error("fmi2GetString", "a NULL string"));
        }
        Ok(unsafe { CStr::from_ptr(out) }
            .to_string_lossy()
            .into_owned())
    }

    pub fn set_string(&mut self, vr: u32, value: &str) -> Result<()> {
        let value = CString::new(value)
            .map_err(|_| Error::Usage(format!("string with a NUL byte: {value:?}")))?;
        let ptr = value.as_ptr();
        let raw = unsafe { (self.api.fmi2SetString)(self.component, &vr, 1, &ptr) };
        self.check("fmi2SetString", raw).map(drop)
    }

    /// `fmi2DoStep`; on `fmi2Discard` it asks whether the FMU terminated and how far it got.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<StepStatus> {
        let raw = unsafe { (self.api.fmi2DoStep)(self.component, t, h, fmi2True) };
        match self.check("fmi2DoStep", raw)? {
            Status::Ok => Ok(StepStatus::Ok),
            Status::Warning => Ok(StepStatus::Warning),
            Status::Discard => {
                let mut terminated = fmi2False;
                let mut last = f64::NAN;
                let s1 = unsafe {
                    (self.api.fmi2GetBooleanStatus)(self.component, fmi2Terminated, &mut terminated)
                };
                let s2 = unsafe {
                    (self.api.fmi2GetRealStatus)(self.component, fmi2LastSuccessfulTime, &mut last)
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

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: the component is live and freed exactly once.
        unsafe { (self.api.fmi2FreeInstance)(self.component) };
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
