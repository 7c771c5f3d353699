//! A co-simulation master for FMI 2.0 and FMI 3.0 co-simulation FMUs, knowing no
//! particular model.
//!
//! It loads `.fmu` files and talks to them only through the FMI C API, declared here on
//! its own ([`ffi`], [`ffi3`], [`fmu`], [`instance`]: one instance interface over both
//! versions); reads systems from SSP 1.0 files and archives
//! ([`ssp`]); steps them with a fixed-step master, Gauss-Seidel or Jacobi, optionally at
//! wall-clock pace ([`master`], [`realtime`]); feeds inputs from signals ([`signal`]) and
//! records CSV ([`record`]); a run can be watched and its inputs pinned while it goes on
//! ([`live`]). [`archive`] writes `.fmu` and `.ssp` archives whole.

pub mod archive;
pub mod error;
pub mod ffi;
pub mod ffi3;
pub mod fmu;
pub mod instance;
pub mod live;
pub mod master;
pub mod model_description;
pub mod realtime;
pub mod record;
pub mod signal;
pub mod ssp;

pub use error::{Error, Result};
pub use fmu::Fmu;
pub use instance::Instance;
pub use master::{Algorithm, Outcome, RunOptions, RunReport, Simulation};
pub use ssp::SystemDef;
