//! The master's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in loading, connecting, stepping and recording.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An `.fmu` that cannot be used: missing file, bad zip, bad XML, missing symbol.
    #[error("{}: {message}", path.display())]
    Fmu { path: PathBuf, message: String },
    /// An FMI function returned `fmi2Error` or `fmi2Fatal` (or NULL from instantiate).
    #[error("{instance}: {function} returned {status}{}", log_suffix(.log))]
    Call {
        instance: String,
        function: &'static str,
        status: &'static str,
        /// The FMU's last log lines of status warning or worse.
        log: Vec<String>,
    },
    /// A system file that cannot be used.
    #[error("system {}: {message}", path.display())]
    System { path: PathBuf, message: String },
    /// A bad option value, parameter or signal.
    #[error("{0}")]
    Usage(String),
    /// A file that cannot be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// `cargo` failed while packaging.
    #[error("packaging failed: {0}")]
    Package(String),
}

fn log_suffix(log: &[String]) -> String {
    if log.is_empty() {
        String::new()
    } else {
        format!(": {}", log.join(" | "))
    }
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// The harness's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
