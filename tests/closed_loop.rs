//! The closed loop through the real FMUs (controller then plant, Gauss-Seidel), judged by
//! the harness's own metrics from the true kite position.

use cosim_master::master::ParamOverride;
use cosim_master::record::Table;
use cosim_master::{Algorithm, Outcome, RunOptions, RunReport, Simulation, SystemDef};
use kite_analysis::metrics::{self, EvaluateOptions, Metrics};
use kite_core::path::{FigureEight, Path};
use kite_core::sphere;
use kitefmu_tests::flight::{self, assert_flies, assert_regression, params};

/// Runs the shipped closed loop with `params` for `stop` seconds.
fn fly(params: &[String], stop: f64, algorithm: Algorithm) -> (RunReport, Table, Option<Metrics>) {
    flight::fly(&harness::default_system(), params, stop, algorithm)
}

#[test]
fn compensated_closed_loop_with_the_heading_estimated_from_position() {
    let (report, _, metrics) = fly(&[], 60.0, Algorithm::GaussSeidel);
    let m = assert_flies(&metrics, &report, 1.5, 4.0);
    // Measured 0.268 / 0.476 deg on 2026-12-16: bound 1.5x.
    assert_regression(&m, 0.40, 0.71);
}

#[test]
fn compensated_closed_loop_with_the_measured_heading() {
    let (report, _, metrics) = fly(
        &params(&["controller.use_measured_heading=true"]),
        60.0,
        Algorithm::GaussSeidel,
    );
    let m = assert_flies(&metrics, &report, 1.0, 3.0);
    // Measured 0.266 / 0.478 deg on 2026-12-16: bound 1.5x.
    assert_regression(&m, 0.40, 0.72);
}

#[test]
fn without_compensation_the_kite_crashes_or_tracks_at_least_twice_as_badly() {
    let (report, _, compensated) = fly(&[], 60.0, Algorithm::GaussSeidel);
    let compensated = assert_flies(&compensated, &report, 1.5, 4.0);
    for heading in ["false", "true"] {
        let (report, _, metrics) = fly(
            &params(&[
                "controller.delay_compensation=false",
                &format!("controller.use_measured_heading={heading}"),
            ]),
            60.0,
            Algorithm::GaussSeidel,
        );
        let crashed = matches!(report.outcome, Outcome::Discarded { .. });
        let worse = metrics.is_some_and(|m| m.rms_deg >= 2.0 * compensated.rms_deg);
        assert!(crashed || worse, "{:?}", report.outcome);
    }
}

#[test]
fn at_tau_0_18_the_compensated_loop_comes_close_to_the_delay_free_reference() {
    let (report, _, reference) = fly(
        &params(&["plant.tau=0", "controller.tau_hat=0"]),
        60.0,
        Algorithm::GaussSeidel,
    );
    let reference = assert_flies(&reference, &report, 1.5, 4.0);
    // Measured 0.266 / 0.478 deg on 2026-12-16: bound 1.5x.
    assert_regression(&reference, 0.40, 0.72);
    let (report, _, delayed) = fly(&[], 60.0, Algorithm::GaussSeidel);
    let delayed = assert_flies(&delayed, &report, 1.5, 4.0);
    assert!(
        delayed.rms_deg <= 1.25 * reference.rms_deg && delayed.max_deg <= 1.25 * reference.max_deg,
        "delayed {delayed:?} vs delay-free {reference:?}"
    );
}

#[test]
fn the_shipped_system_starts_engaged_on_the_path_heading_along_it() {
    let system = SystemDef::load(harness::default_system()).unwrap();
    let plant = system
        .components
        .iter()
        .find(|c| c.name == "plant")
        .unwrap();
    let value = |name: &str| -> f64 {
        plant
            .parameters
            .iter()
            .find(|(n, _)| n == name)
            .unwrap()
            .1
            .parse()
            .unwrap()
    };
    let engaged = Path::figure_eight(&FigureEight::default())
        .unwrap()
        .engaged_state(0.0, 5.0);
    assert!((value("theta0") - engaged.theta).abs() < 1e-9);
    assert!((value("phi0") - engaged.phi).abs() < 1e-9);
    assert!(
        (value("psi0") - engaged.psi).abs() < 1e-9,
        "psi0 {} vs {}",
        value("psi0"),
        engaged.psi
    );
}

#[test]
fn gauss_seidel_adds_no_sample_of_delay_and_jacobi_adds_one() {
    // With tau = 0 the plant reports the input of the step just finished as u_delayed.
    let list = params(&["plant.tau=0", "controller.tau_hat=0"]);
    let (_, table, _) = fly(&list, 3.0, Algorithm::GaussSeidel);
    let (u, applied) = (
        table.column("controller.u").unwrap(),
        table.column("plant.u_delayed").unwrap(),
    );
    assert!(u.iter().any(|x| x.abs() > 1e-3));
    for row in 1..u.len() {
        assert_eq!(
            applied[row], u[row],
            "row {row}: the plant flew u_k over [t_k, t_k+1)"
        );
    }
    let (_, table, _) = fly(&list, 3.0, Algorithm::Jacobi);
    let (u, applied) = (
        table.column("controller.u").unwrap(),
        table.column("plant.u_delayed").unwrap(),
    );
    for row in 2..u.len() {
        assert_eq!(
            applied[row],
            u[row - 1],
            "row {row}: Jacobi delivers u_k one step late"
        );
    }
}

/// The controller measures its cross-track error from its estimated position to the
/// branch it flies (near the VTP); the harness from the true position to the nearest point
/// of the whole path, which near the crossing of the eight can lie on the other branch. So
/// the controller's is never smaller by more than the estimation error, and equal almost
/// everywhere. The controller's row k+1 describes its sample at t_k (the measurement at
/// the start of the step), so it is compared with the true position of row k.
#[test]
fn the_controllers_own_cross_track_estimate_agrees_with_the_harness() {
    let (_, table, _) = fly(&[], 30.0, Algorithm::GaussSeidel);
    let path = Path::figure_eight(&FigureEight::default()).unwrap();
    let column = |name: &str| table.column(name).unwrap();
    let (time, theta, phi, own) = (
        column("time"),
        column("plant.theta"),
        column("plant.phi"),
        column("controller.cross_track"),
    );
    let mut differences = Vec::new();
    for i in 0..time.len() - 1 {
        if time[i] >= 10.0 {
            let (truth, _) = path.distance_to(&sphere::position(theta[i], phi[i]));
            let difference = (own[i + 1].abs() - truth).to_degrees();
            assert!(
                difference > -0.05,
                "t = {}: the controller's {} deg below the true {} deg",
                time[i],
                own[i + 1].abs().to_degrees(),
                truth.to_degrees()
            );
            differences.push(difference);
        }
    }
    differences.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let median = differences[differences.len() / 2].abs();
    assert!(median < 0.02, "median difference {median} deg");
}

fn path_file_case(extra: &[&str]) -> (RunReport, Option<Metrics>) {
    let eight = flight::path_file(&flight::sinusoidal_eight(72), 0.0);
    assert!(
        (eight.path.length() - 2.6).abs() < 0.05,
        "l_d {}",
        eight.path.length()
    );
    let mut list = eight.params.clone();
    list.extend(extra.iter().map(|s| s.to_string()));
    let (report, _, metrics) = fly(&list, 60.0, Algorithm::GaussSeidel);
    (report, metrics)
}

#[test]
fn a_figure_of_eight_from_a_path_file_is_flown_within_the_same_bounds() {
    let (report, metrics) = path_file_case(&[]);
    let m = assert_flies(&metrics, &report, 1.5, 4.0);
    // Measured 0.297 / 0.514 deg on 2026-12-16: bound 1.5x.
    assert_regression(&m, 0.45, 0.77);
    let (report, metrics) = path_file_case(&["controller.use_measured_heading=true"]);
    let m = assert_flies(&metrics, &report, 1.0, 3.0);
    // Measured 0.295 / 0.513 deg on 2026-12-16: bound 1.5x.
    assert_regression(&m, 0.44, 0.77);
}

#[test]
fn a_path_the_kite_cannot_fly_is_refused_at_initialization_with_where() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    let simulation = Simulation::load(SystemDef::load(harness::default_system()).unwrap()).unwrap();
    let mut options = RunOptions::new(dir.path().join("x.csv"));
    options.params = ["controller.path_width=0.3", "controller.path_height=0.1"]
        .iter()
        .map(|p| ParamOverride::parse(p).unwrap())
        .collect();
    let err = simulation.run(&options).unwrap_err().to_string();
    assert!(
        err.contains("controller") && err.contains("exceeds kappa_max = L g u_max = 9"),
        "{err}"
    );
}

/// A master with a communication step of two controller samples: the controller holds one
/// command over the step (the plant sees only the last output), and the loop still flies,
/// more loosely (it is a 16.7 Hz controller with gains chosen for 33 Hz).
#[test]
fn a_step_of_two_samples_holds_one_command_and_still_flies() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    let simulation = Simulation::load(SystemDef::load(harness::default_system()).unwrap()).unwrap();
    let mut options = RunOptions::new(dir.path().join("two.csv"));
    options.step = Some(0.06);
    let report = simulation.run(&options).unwrap();
    assert_eq!(report.outcome, Outcome::Completed);
    let table = Table::read(report.output.as_deref().expect("the run wrote a CSV")).unwrap();
    let path = metrics::path_of(&simulation, &[]).unwrap().unwrap();
    let m = metrics::evaluate(&table, &path, &EvaluateOptions::default()).unwrap();
    assert!(!m.crashed && m.rms_deg < 8.0, "{m}");
}

/// The columns a run keeps in memory (for the metrics, instead of reading the CSV back)
/// are the CSV's, bit for bit, and give the same metrics.
#[test]
fn the_columns_kept_in_memory_are_the_recorded_ones() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    let simulation = Simulation::load(SystemDef::load(harness::default_system()).unwrap()).unwrap();
    let mut options = RunOptions::new(dir.path().join("kept.csv"));
    options.stop = Some(12.0);
    options.keep = EvaluateOptions::default().columns();
    options.keep.push("no.such".into());
    let report = simulation.run(&options).unwrap();
    let table = Table::read(report.output.as_deref().expect("the run wrote a CSV")).unwrap();
    let mut expected = vec!["time".to_string()];
    expected.extend(EvaluateOptions::default().columns());
    assert_eq!(
        report.kept.columns, expected,
        "the unknown name is left out"
    );
    for name in &report.kept.columns {
        let (kept, read) = (
            report.kept.column(name).unwrap(),
            table.column(name).unwrap(),
        );
        assert_eq!(kept.len(), 401);
        let same = kept
            .iter()
            .zip(&read)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{name}");
    }
    let path = metrics::path_of(&simulation, &[]).unwrap().unwrap();
    let options = EvaluateOptions::default();
    assert_eq!(
        metrics::evaluate(&report.kept, &path, &options).unwrap(),
        metrics::evaluate(&table, &path, &options).unwrap()
    );
}

/// The inertial point-mass kite (lift, drag, gravity, roll steering) flies the default
/// figure-of-eight with the same controller and its default parameters.
#[test]
fn the_inertial_kite_flies_the_default_figure_of_eight_with_the_same_controller() {
    let system = harness::systems_dir().join("closed_loop_dynamic.ssd");
    // Regression bounds: measured 0.173 / 0.433 and 0.237 / 0.469 deg on 2026-12-16, 1.5x.
    for (heading, rms, max, regression) in [
        ("false", 1.5, 5.0, (0.26, 0.65)),
        ("true", 1.0, 3.0, (0.36, 0.70)),
    ] {
        let list = vec![format!("controller.use_measured_heading={heading}")];
        let (report, _, metrics) = flight::fly(&system, &list, 60.0, Algorithm::GaussSeidel);
        let m = assert_flies(&metrics, &report, rms, max);
        assert_regression(&m, regression.0, regression.1);
    }
}

#[test]
fn a_pinned_input_replaces_its_connection_and_a_bad_pin_changes_nothing() {
    use cosim_master::live::{Applied, Forcing, Pin};
    let dir = kitefmu_tests::scratch();
    let system = harness::default_system();
    let run = |name: &str, forcing: Option<std::sync::Arc<Forcing>>| {
        let mut options = RunOptions::new(dir.path().join(name));
        // Short: held to one command from its engaged start, the kite reaches the ground
        // in half a second.
        options.stop = Some(0.42);
        options.forcing = forcing;
        kitefmu_tests::run(&system, &options).1
    };
    // Pinned before the run, in force from its first step on: the plant gets 0.05, one
    // delay (tau = 0.18 s) later it flies it, whatever the controller commands.
    let forcing = Forcing::new();
    let generation = forcing.set(vec![Pin::new("plant", "u", "0.05")]);
    let pinned = run("pinned.csv", Some(forcing.clone()));
    assert_eq!(
        forcing.applied(generation),
        Some(Applied::From { time: 0.0 })
    );
    let (time, delayed, commanded) = (
        pinned.column("time").unwrap(),
        pinned.column("plant.u_delayed").unwrap(),
        pinned.column("controller.u").unwrap(),
    );
    let after: Vec<usize> = (0..time.len())
        .filter(|&k| time[k] >= 0.18 + 0.03)
        .collect();
    assert_eq!(time.last(), Some(&0.42));
    assert!(after.len() >= 6, "{time:?}");
    assert!(after.iter().all(|&k| delayed[k] == 0.05), "{delayed:?}");
    assert!(after.iter().any(|&k| commanded[k] != 0.05));

    // Pins on an output, an unknown variable or with a value of the wrong type are
    // refused whole, and the run is the plain run to the bit.
    let plain = run("plain.csv", None);
    for bad in [
        vec![
            Pin::new("plant", "u", "0.05"),
            Pin::new("plant", "theta", "0.5"),
        ],
        vec![Pin::new("plant", "no_such", "1")],
        vec![Pin::new("nobody", "u", "1")],
        vec![Pin::new("plant", "u", "fast")],
        vec![Pin::new("plant", "u", "NaN")],
    ] {
        let forcing = Forcing::new();
        let generation = forcing.set(bad.clone());
        let refused = run("refused.csv", Some(forcing.clone()));
        assert!(
            matches!(forcing.applied(generation), Some(Applied::Refused(_))),
            "{bad:?}: {:?}",
            forcing.applied(generation)
        );
        assert_eq!(refused.rows, plain.rows, "{bad:?}");
    }
}
