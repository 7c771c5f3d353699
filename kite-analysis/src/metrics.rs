//! Path-following metrics from a recorded trajectory, computed by the harness itself: the
//! true kite position (the plant's θ, φ) against the desired path, independently of the
//! controller's own `cross_track` output.

use cosim_master::error::{Error, Result};
use cosim_master::master::{ParamOverride, Simulation};
use cosim_master::record::Table;
use kite_core::path::{Path, PathSpec};
use kite_core::{sphere, trig};
use std::fmt;
use std::sync::{Arc, Mutex};

/// How to read a result.
#[derive(Debug, Clone)]
pub struct EvaluateOptions {
    /// Samples before this time \[s\] are not counted in the cross-track statistics
    /// (default 10 s: the controller's start and the LMS settle).
    pub settle: f64,
    /// The plant component (default `plant`): columns `<plant>.theta`, `.phi`, `.crashed`.
    pub plant: String,
    /// The controller component (default `controller`): `<controller>.saturated`.
    pub controller: String,
}

impl EvaluateOptions {
    /// The columns [`evaluate`] reads (`time` aside).
    pub fn columns(&self) -> Vec<String> {
        ["theta", "phi", "crashed"]
            .iter()
            .map(|v| format!("{}.{v}", self.plant))
            .chain([format!("{}.saturated", self.controller)])
            .collect()
    }
}

impl Default for EvaluateOptions {
    fn default() -> Self {
        EvaluateOptions {
            settle: 10.0,
            plant: "plant".into(),
            controller: "controller".into(),
        }
    }
}

/// The numbers a control engineer reads first.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// Cross-track error (geodesic distance from the kite to the path) after settling \[deg\].
    pub rms_deg: f64,
    /// Mean cross-track error after settling \[deg\].
    pub mean_deg: f64,
    /// Largest cross-track error after settling \[deg\].
    pub max_deg: f64,
    /// Samples after settling.
    pub samples: usize,
    /// Whole laps of the path flown (progress of the closest path point).
    pub laps: u32,
    /// Lowest elevation `asin(sin θ cos φ)` over the run \[deg\].
    pub min_elevation_deg: f64,
    /// Whether the kite crashed.
    pub crashed: bool,
    /// Fraction of controller samples at the saturation, if the result records it.
    pub saturated_fraction: Option<f64>,
    /// The last time of the result \[s\].
    pub end_time: f64,
}

impl fmt::Display for Metrics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "cross-track after settling ({} samples): RMS {:.3} deg, mean {:.3} deg, max {:.3} deg",
            self.samples, self.rms_deg, self.mean_deg, self.max_deg
        )?;
        write!(
            f,
            "laps {}, minimum elevation {:.2} deg, crashed {}, u saturated {}, end {} s",
            self.laps,
            self.min_elevation_deg,
            if self.crashed { "yes" } else { "no" },
            self.saturated_fraction
                .map_or("n/a".to_string(), |x| format!(
                    "{:.1}% of samples",
                    100.0 * x
                )),
            self.end_time
        )
    }
}

/// The desired path of a run: the controller component's path parameters as the run sets
/// them (override, binding, or start value), made into the path as the controller makes it
/// ([`PathSpec`]), its file found as the controller finds it (in the FMU's resources
/// first). `None` without a `kite_controller` component.
pub fn path_of(simulation: &Simulation, overrides: &[ParamOverride]) -> Option<Result<Path>> {
    PathCache::default()
        .path_of(simulation, overrides)
        .map(|path| path.map(Arc::unwrap_or_clone))
}

/// [`path_of`] for many runs of one simulation: each distinct path (by its [`PathSpec`])
/// is built once (the runs of a sweep mostly fly one path; building it is milliseconds),
/// and the last [`PathCache::KEPT`] are kept (a sweep over the path's own parameters
/// keeps its memory flat).
#[derive(Debug, Default)]
pub struct PathCache {
    built: Mutex<Vec<(PathSpec, Arc<Path>)>>,
}

impl PathCache {
    /// How many paths it keeps (about 100 kB each).
    pub const KEPT: usize = 16;

    /// The desired path of a run, as [`path_of`] gives it.
    pub fn path_of(
        &self,
        simulation: &Simulation,
        overrides: &[ParamOverride],
    ) -> Option<Result<Arc<Path>>> {
        let controller = simulation.component_of("kite_controller")?.to_string();
        let fmu = simulation.fmu_of(&controller)?;
        let resources = Some(fmu.resources()).filter(|r| r.is_dir());
        let context = fmi2_cosim::Context::with_resources(0.0, resources.as_deref());
        Some((|| {
            let spec = PathSpec::from_parameters(|name| {
                simulation.parameter(&controller, name, overrides)
            })
            .map_err(|e| Error::Usage(format!("{controller}.{e}")))?;
            let built = |built: &Vec<(PathSpec, Arc<Path>)>| {
                built
                    .iter()
                    .find(|(s, _)| *s == spec)
                    .map(|(_, p)| p.clone())
            };
            if let Some(path) = built(&self.built.lock().unwrap_or_else(|e| e.into_inner())) {
                return Ok(path);
            }
            let path = spec
                .build(|file| context.read_text(file, kite_core::path::MAX_FILE_BYTES))
                .map_err(|e| Error::Usage(format!("the desired path: {e}")))?;
            let path = Arc::new(path);
            let mut cache = self.built.lock().unwrap_or_else(|e| e.into_inner());
            if built(&cache).is_none() {
                if cache.len() >= Self::KEPT {
                    cache.remove(0);
                }
                cache.push((spec, path.clone()));
            }
            Ok(path)
        })())
    }
}

/// The kite's distance from the path and its progress along it, sample by sample: what
/// [`evaluate`] computes over a record, and a live monitor as the samples come.
#[derive(Debug, Clone, Default)]
pub struct Tracker {
    /// The arc length of the closest point, followed continuously.
    tracked: Option<f64>,
    /// Arc length travelled along the path \[rad\].
    progress: f64,
}

impl Tracker {
    /// Takes the next sample (θ, φ) and returns its geodesic distance from `path` \[rad\].
    pub fn add(&mut self, path: &Path, theta: f64, phi: f64) -> f64 {
        let l_d = path.length();
        let p = sphere::position(theta, phi);
        let (distance, s_global) = path.distance_to(&p);
        // Laps: follow the closest point continuously, so that the crossing of the eight,
        // where two branches are equally close, does not make the count jump.
        let s = match self.tracked {
            None => s_global,
            Some(previous) => {
                let (from, to) = (previous - 0.2 * l_d, previous + 0.3 * l_d);
                // The nearest point, in the lap of `previous`: inside the window it is
                // the window's nearest as well (the same grid, the same point but for
                // the refinement at the window's very ends), found without a second
                // search.
                let image = s_global + l_d * ((previous - s_global) / l_d).round();
                if (from..=to).contains(&image) {
                    image
                } else {
                    path.closest_in(&p, from, to).0
                }
            }
        };
        if let Some(previous) = self.tracked {
            self.progress += s - previous;
        }
        self.tracked = Some(s);
        distance
    }

    /// Whole laps of `path` flown so far.
    pub fn laps(&self, path: &Path) -> u32 {
        (self.progress / path.length()).max(0.0).floor() as u32
    }
}

/// Computes the metrics of a result table against `path`.
pub fn evaluate(table: &Table, path: &Path, options: &EvaluateOptions) -> Result<Metrics> {
    let column = |name: String| {
        table
            .column(&name)
            .ok_or_else(|| Error::Usage(format!("the result has no column {name}")))
    };
    let time = column("time".into())?;
    let theta = column(format!("{}.theta", options.plant))?;
    let phi = column(format!("{}.phi", options.plant))?;
    if time.is_empty() {
        return Err(Error::Usage("the result has no rows".into()));
    }
    let crashed = table
        .column(&format!("{}.crashed", options.plant))
        .is_some_and(|c| c.iter().any(|x| *x != 0.0));
    let saturated_fraction = table
        .column(&format!("{}.saturated", options.controller))
        .filter(|c| c.len() > 1)
        .map(|c| c[1..].iter().filter(|x| **x != 0.0).count() as f64 / (c.len() - 1) as f64);

    let (mut sum, mut sum_squares, mut max, mut samples) = (0.0, 0.0, 0.0f64, 0usize);
    let mut min_elevation = f64::INFINITY;
    let mut tracker = Tracker::default();
    for ((t, th), ph) in time.iter().zip(&theta).zip(&phi) {
        min_elevation = min_elevation.min(trig::asin(
            (trig::sin(*th) * trig::cos(*ph)).clamp(-1.0, 1.0),
        ));
        let distance = tracker.add(path, *th, *ph);
        if *t >= options.settle {
            let d = distance.to_degrees();
            sum += d;
            sum_squares += d * d;
            max = max.max(d);
            samples += 1;
        }
    }
    let end_time = *time.last().unwrap_or(&0.0);
    if samples == 0 {
        return Err(Error::Usage(format!(
            "the result ends at {end_time} s, before the settling time {} s",
            options.settle
        )));
    }
    Ok(Metrics {
        rms_deg: (sum_squares / samples as f64).sqrt(),
        mean_deg: sum / samples as f64,
        max_deg: max,
        samples,
        laps: tracker.laps(path),
        min_elevation_deg: min_elevation.to_degrees(),
        crashed,
        saturated_fraction,
        end_time,
    })
}
