//! A co-simulation master for FMI 2.0 FMUs.
//!
//! It loads `.fmu` files and talks to them only through the FMI C API ([`fmu`],
//! [`instance`]), reads systems from SSP files ([`ssp`]), steps them with a fixed-step
//! master ([`master`]) and records CSV ([`record`]). [`package`] builds this workspace's
//! FMUs. [`device_sim`] simulates the ground station on a pseudo-terminal for the
//! hardware adapter. The `harness` binary is a thin command line over these modules.

pub mod archive;
pub mod bench;
pub mod device_sim;
pub mod error;
pub mod fmu;
pub mod identify;
pub mod instance;
pub mod master;
pub mod metrics;
pub mod model_description;
pub mod package;
pub mod plot;
pub mod realtime;
pub mod record;
pub mod signal;
pub mod ssp;
pub mod sweep;

pub use error::{Error, Result};
pub use fmu::Fmu;
pub use instance::Instance;
pub use master::{Algorithm, Outcome, RunOptions, RunReport, Simulation};
pub use ssp::SystemDef;

/// The systems shipped with the harness (`harness/systems`).
pub fn systems_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("systems")
}

/// The system `cargo run --release` simulates: the closed loop.
pub fn default_system() -> std::path::PathBuf {
    systems_dir().join("closed_loop.ssd")
}

/// The kite plant alone, open loop.
pub fn open_loop_system() -> std::path::PathBuf {
    systems_dir().join("open_loop.ssd")
}

/// The flight system `harness fly` runs: the controller and the hardware adapter.
pub fn fly_system() -> std::path::PathBuf {
    systems_dir().join("fly.ssd")
}
