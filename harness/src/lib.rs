//! The `harness` command line of kitefmu, a thin layer over the crates that do the work:
//! `cosim-master` (load, connect, step and record FMUs and SSP systems; it knows no kite),
//! `kite-analysis` (metrics against the desired path, plots, identification, sweeps) and
//! `kite-device-sim` (the simulated ground station). Here: [`package`] builds this
//! workspace's FMUs and packs its systems, [`bench`](mod@bench) measures, [`slurm`] writes
//! the submit script of a sweep on a cluster, [`monitor`] serves the live page of a
//! flight, and the shipped systems.

pub mod bench;
pub mod monitor;
pub mod package;
pub mod slurm;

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
