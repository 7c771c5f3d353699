//! `harness bench`: the cost of a plant step through the FMI boundary, and co-simulation
//! throughput, measured in one run on this machine.

use crate::error::Result;
use crate::fmu::Fmu;
use crate::instance::{Echo, Instance, StepStatus};
use crate::master::{RunOptions, Simulation};
use crate::ssp::SystemDef;
use std::path::Path;
use std::time::Instant;

/// Spread of repeated measurements.
#[derive(Debug, Clone, Copy)]
pub struct Spread {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    fn of(mut samples: Vec<f64>) -> Self {
        samples.sort_by(f64::total_cmp);
        Spread {
            median: samples[samples.len() / 2],
            min: samples[0],
            max: samples[samples.len() - 1],
        }
    }
}

/// Nanoseconds per `fmi2DoStep` of `h` seconds, over `repeats` batches of `steps` steps
/// (the kite flies with u = 0; a crash resets it and the batch is measured again).
pub fn do_step_ns(fmu_path: &Path, h: f64, steps: usize, repeats: usize) -> Result<Spread> {
    let fmu = Fmu::load(fmu_path)?;
    let mut samples = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let mut instance = Instance::new(&fmu, "bench", false, Echo::Nothing)?;
        instance.setup_experiment(0.0, None)?;
        instance.enter_initialization_mode()?;
        instance.exit_initialization_mode()?;
        let began = Instant::now();
        for k in 0..steps {
            let status = instance.do_step(k as f64 * h, h)?;
            if matches!(status, StepStatus::Discard { .. }) {
                return Err(crate::Error::Usage(
                    "the kite crashed during the benchmark".into(),
                ));
            }
        }
        samples.push(began.elapsed().as_secs_f64() * 1e9 / steps as f64);
    }
    Ok(Spread::of(samples))
}

/// Simulated seconds per wall-clock second for `system` run to `stop`, recording every
/// output to a temporary CSV as a normal run does.
pub fn throughput(system: &Path, stop: f64, repeats: usize) -> Result<Spread> {
    let simulation = Simulation::load(SystemDef::load(system)?)?;
    let dir = tempfile::tempdir().map_err(|e| crate::Error::io(std::env::temp_dir(), e))?;
    let mut samples = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let mut options = RunOptions::new(dir.path().join("bench.csv"));
        options.stop = Some(stop);
        let report = simulation.run(&options)?;
        samples.push(report.real_time_factor());
    }
    Ok(Spread::of(samples))
}
