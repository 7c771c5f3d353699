//! Closed-loop flights through the shipped systems, judged by the harness's metrics from
//! the true kite position, and the path files they fly.

use cosim_master::master::ParamOverride;
use cosim_master::record::Table;
use cosim_master::{Algorithm, Outcome, RunOptions, RunReport, Simulation, SystemDef};
use kite_analysis::metrics::{self, EvaluateOptions, Metrics};
use kite_core::path::Path;
use kite_core::sphere;
use std::path::Path as FilePath;

/// Runs `system` with `params` (`component.variable=value`) for `stop` seconds.
pub fn fly(
    system: &FilePath,
    params: &[String],
    stop: f64,
    algorithm: Algorithm,
) -> (RunReport, Table, Option<Metrics>) {
    crate::fmu_dir();
    let dir = crate::scratch();
    let simulation = Simulation::load(SystemDef::load(system).unwrap()).unwrap();
    let mut options = RunOptions::new(dir.path().join("flight.csv"));
    options.stop = Some(stop);
    options.algorithm = algorithm;
    options.params = params
        .iter()
        .map(|p| ParamOverride::parse(p).unwrap())
        .collect();
    let report = simulation.run(&options).unwrap();
    let table = Table::read(report.output.as_deref().expect("the run wrote a CSV")).unwrap();
    let path = metrics::path_of(&simulation, &options.params)
        .unwrap()
        .unwrap();
    let metrics = metrics::evaluate(&table, &path, &EvaluateOptions::default()).ok();
    println!(
        "{params:?} {algorithm:?}: {:?}\n{}",
        report.outcome,
        metrics
            .as_ref()
            .map_or("no metrics".into(), |m| m.to_string())
    );
    (report, table, metrics)
}

/// `["a=1", ...]` as owned strings.
pub fn params(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

/// Asserts a completed flight within the bounds after 10 s of settling, and at least 20
/// laps in 60 s (the built-in eight is flown 31 times).
pub fn assert_flies(metrics: &Option<Metrics>, report: &RunReport, rms: f64, max: f64) -> Metrics {
    assert_flies_laps(metrics, report, rms, max, 20)
}

/// [`assert_flies`] with another least number of laps, for longer paths.
pub fn assert_flies_laps(
    metrics: &Option<Metrics>,
    report: &RunReport,
    rms: f64,
    max: f64,
    laps: u32,
) -> Metrics {
    assert_eq!(report.outcome, Outcome::Completed);
    let m = metrics.clone().expect("metrics");
    assert!(!m.crashed);
    assert!(
        m.rms_deg <= rms && m.max_deg <= max,
        "RMS {} (<= {rms}) and max {} (<= {max}) deg",
        m.rms_deg,
        m.max_deg
    );
    assert!(m.laps >= laps, "{} laps in 60 s (>= {laps})", m.laps);
    m
}

/// A regression bound next to a bar (the bars stay as the issues set them): the flight's
/// RMS and max within `rms`, `max`, each set at 1.5x the value measured on the date its
/// caller states. The flights are bit-identical on one binary; the 50 % leave room for
/// another machine's floating point and small changes of the controller; a larger change
/// should re-measure them.
pub fn assert_regression(m: &Metrics, rms: f64, max: f64) {
    assert!(
        m.rms_deg <= rms && m.max_deg <= max,
        "regression bound: RMS {} (<= {rms}) and max {} (<= {max}) deg",
        m.rms_deg,
        m.max_deg
    );
}

/// Lays plane coordinates `(across, up)` \[rad\] on the sphere around `(θ_c, φ_c)`.
fn on_sphere(theta_c: f64, phi_c: f64, plane: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    let centre = sphere::position(theta_c, phi_c);
    let (across, up) = (sphere::e_phi(phi_c), sphere::e_theta(theta_c, phi_c));
    plane
        .map(|(x, y)| sphere::angles(&sphere::exp_map(&centre, &(across * x + up * y))))
        .collect()
}

/// A figure-of-eight with sinusoidal geodesic curvature `κ(s) = (2π B / l) sin(2π s / l)`
/// with `J0(B) = 0`, which closes it, laid on the sphere around (θ, φ) = (0.6, 0.15) and
/// 2.6 rad long: rounder lobes than the built-in lemniscate, an off-centre position,
/// another length. `n` points.
pub fn sinusoidal_eight(n: usize) -> Vec<(f64, f64)> {
    const B: f64 = 2.404_825_557_695_773; // first zero of J0
    let length = 2.6;
    let fine = 20_000;
    let (mut x, mut y) = (0.0, 0.0);
    let mut plane = Vec::with_capacity(fine);
    for i in 0..fine {
        let s = length * i as f64 / fine as f64;
        plane.push((x, y));
        let alpha = -B * (std::f64::consts::TAU * (s + 0.5 * length / fine as f64) / length).cos();
        x += alpha.cos() * length / fine as f64;
        y += alpha.sin() * length / fine as f64;
    }
    let (cx, cy) = plane.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + p.0 / fine as f64, a.1 + p.1 / fine as f64)
    });
    // The lobes lie along y in this construction; turn them to lie across the wind.
    on_sphere(
        0.6,
        0.15,
        (0..n).map(|k| {
            let (px, py) = plane[k * fine / n];
            (py - cy, px - cx)
        }),
    )
}

/// A lemniscate of Gerono, `(across, up) = (a sin t, b sin t cos t)`, around
/// (θ, φ) = (0.55, 0.1), 1.2 rad wide and 0.45 rad high: pointed lobes off the wind axis,
/// peak curvature 6.8 rad⁻¹ at the lobes' tips. `n` points.
pub fn gerono_eight(n: usize) -> Vec<(f64, f64)> {
    let (a, b) = (0.6, 0.45);
    on_sphere(
        0.55,
        0.1,
        (0..n).map(|k| {
            let t = std::f64::consts::TAU * k as f64 / n as f64;
            (a * t.sin(), b * t.sin() * t.cos())
        }),
    )
}

/// The text of a path file: the header `theta,phi`, then the points in flight order.
pub fn path_csv(points: &[(f64, f64)]) -> String {
    let mut text = String::from("theta,phi\n");
    for (theta, phi) in points {
        text.push_str(&format!("{theta},{phi}\n"));
    }
    text
}

/// A path file in a scratch directory and the overrides that fly it from an engaged
/// start at arc length `s0` (the kite on the path, heading along it).
pub struct PathFile {
    /// `controller.path_file=...` and the plant's `theta0`, `phi0`, `psi0`.
    pub params: Vec<String>,
    /// The path, as the controller reads it.
    pub path: Path,
    _dir: tempfile::TempDir,
}

/// Writes `points` (θ, φ in flight order) as a path file.
pub fn path_file(points: &[(f64, f64)], s0: f64) -> PathFile {
    let dir = crate::scratch();
    let file = dir.path().join("eight.csv");
    let text = path_csv(points);
    std::fs::write(&file, &text).unwrap();
    let path = Path::from_csv(&text).unwrap();
    let start = path.engaged_state(s0, 5.0);
    PathFile {
        params: vec![
            format!("controller.path_file={}", file.display()),
            format!("plant.theta0={}", start.theta),
            format!("plant.phi0={}", start.phi),
            format!("plant.psi0={}", start.psi),
        ],
        path,
        _dir: dir,
    }
}
