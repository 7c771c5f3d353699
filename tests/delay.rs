//! The controller finds the delay that matters: with its defaults and `tau_hat` left at
//! 0.18 s it flies plants whose delay is another, masters that add a sample (Jacobi), and
//! the inertial kite, each about as well as when told the truth; without compensation
//! every case crashes or tracks at least twice as badly. Through the real FMUs, judged by
//! the harness's metrics from the true kite position after 10 s of a 60 s flight.

use cosim_master::{Algorithm, Outcome, RunReport};
use kite_analysis::metrics::Metrics;
use kitefmu_tests::flight::{
    self, assert_flies_laps, assert_regression, gerono_eight, path_file, sinusoidal_eight,
};

/// The least laps in 60 s on the tests' paths (the Gerono eight, 3.2 rad long, is flown 19
/// times; the others 27-31).
const LAPS: u32 = 15;
use std::path::PathBuf;

const TS: f64 = 0.03;

fn closed_loop() -> PathBuf {
    harness::default_system()
}

/// The last value of a controller output.
fn last(table: &cosim_master::record::Table, name: &str) -> f64 {
    *table
        .column(&format!("controller.{name}"))
        .unwrap()
        .last()
        .unwrap()
}

/// Flies `params` and asserts the bounds and the delay found; returns the metrics.
fn flies_finding(
    system: &std::path::Path,
    params: &[String],
    algorithm: Algorithm,
    rms: f64,
    max: f64,
    delay: f64,
) -> Metrics {
    let (report, table, metrics) = flight::fly(system, params, 60.0, algorithm);
    let m = assert_flies_laps(&metrics, &report, rms, max, LAPS);
    let (found, confidence) = (last(&table, "delay"), last(&table, "delay_confidence"));
    assert!(
        (found - delay).abs() < 1e-9 && last(&table, "n_d") == (delay / TS).round(),
        "{params:?}: the delay in use is {found} s, not {delay} s"
    );
    assert!(confidence > 0.9, "{params:?}: confidence {confidence}");
    m
}

/// Without compensation the same flight crashes or tracks at least twice as badly.
fn worse_without_compensation(
    system: &std::path::Path,
    params: &[String],
    algorithm: Algorithm,
    compensated: &Metrics,
) {
    let mut off = params.to_vec();
    off.push("controller.delay_compensation=false".into());
    let (report, _, metrics): (RunReport, _, Option<Metrics>) =
        flight::fly(system, &off, 60.0, algorithm);
    let crashed = matches!(report.outcome, Outcome::Discarded { .. });
    let worse = metrics.is_some_and(|m| m.crashed || m.rms_deg >= 2.0 * compensated.rms_deg);
    assert!(
        crashed || worse,
        "{off:?}: {:?} is not worse than {compensated:?}",
        report.outcome
    );
}

fn with(base: &[String], more: &[&str]) -> Vec<String> {
    let mut list = base.to_vec();
    list.extend(more.iter().map(|s| s.to_string()));
    list
}

#[test]
fn told_the_right_delay_it_tracks_the_built_in_path_and_path_files() {
    let m = flies_finding(&closed_loop(), &[], Algorithm::GaussSeidel, 0.4, 1.0, 0.18);
    worse_without_compensation(&closed_loop(), &[], Algorithm::GaussSeidel, &m);
    for points in [sinusoidal_eight(72), gerono_eight(90)] {
        let eight = path_file(&points, 0.0);
        let list = with(&eight.params, &["plant.tau=0.18"]);
        let m = flies_finding(
            &closed_loop(),
            &list,
            Algorithm::GaussSeidel,
            0.7,
            2.0,
            0.18,
        );
        worse_without_compensation(&closed_loop(), &list, Algorithm::GaussSeidel, &m);
    }
}

/// Told 0.18 s, the controller flies a plant of another delay as well as the controller
/// told the truth without the search (within 5 %, once it has found it).
#[test]
fn a_plant_delay_other_than_tau_hat_is_found_and_flown_as_if_told() {
    let gerono = path_file(&gerono_eight(90), 0.0);
    for tau in [0.09, 0.27, 0.36] {
        for base in [&[][..], &gerono.params[..]] {
            let list = with(base, &[&format!("plant.tau={tau}")]);
            let m = flies_finding(&closed_loop(), &list, Algorithm::GaussSeidel, 1.0, 3.0, tau);
            // Next to the 1.0 / 3.0 deg bars, regression bounds 1.5x the worst of the three
            // delays measured on 2026-12-16: built-in eight 0.272 / 0.485, Gerono 0.389 / 0.972.
            if base.is_empty() {
                assert_regression(&m, 0.41, 0.73);
            } else {
                assert_regression(&m, 0.59, 1.46);
            }
            let told = with(
                &list,
                &[
                    &format!("controller.tau_hat={tau}"),
                    "controller.delay_search=false",
                ],
            );
            let (report, _, reference) =
                flight::fly(&closed_loop(), &told, 60.0, Algorithm::GaussSeidel);
            let reference = assert_flies_laps(&reference, &report, 1.0, 3.0, LAPS);
            assert!(
                m.rms_deg <= 1.05 * reference.rms_deg,
                "{list:?}: RMS {} deg, told the truth {} deg",
                m.rms_deg,
                reference.rms_deg
            );
            worse_without_compensation(&closed_loop(), &list, Algorithm::GaussSeidel, &m);
        }
    }
}

/// A Jacobi master (libcosim, OMSimulator, fmpy's SSP runner) steps both FMUs from the
/// same communication point, so the plant gets each command one sample late: the search
/// counts that sample into the delay.
#[test]
fn a_jacobi_master_adds_a_sample_and_the_search_counts_it() {
    let sine = path_file(&sinusoidal_eight(72), 0.0);
    for tau in [0.18, 0.27] {
        for base in [&[][..], &sine.params[..]] {
            let list = with(base, &[&format!("plant.tau={tau}")]);
            let m = flies_finding(&closed_loop(), &list, Algorithm::Jacobi, 1.0, 3.0, tau + TS);
            // Next to the bars, regression bounds 1.5x the worse of the two delays measured
            // on 2026-12-16: built-in eight 0.265 / 0.471, sinusoidal eight 0.296 / 0.513.
            if base.is_empty() {
                assert_regression(&m, 0.40, 0.71);
            } else {
                assert_regression(&m, 0.45, 0.77);
            }
            worse_without_compensation(&closed_loop(), &list, Algorithm::Jacobi, &m);
        }
    }
}

/// The inertial point-mass kite, whose turn law is only approximately Eq. 1c, with a
/// 0.27 s delay and the controller told 0.18 s.
#[test]
fn the_inertial_kite_with_an_unknown_delay_flies() {
    let system = harness::systems_dir().join("closed_loop_dynamic.ssd");
    let list = vec!["plant.tau=0.27".to_string()];
    let (report, _, metrics) = flight::fly(&system, &list, 60.0, Algorithm::GaussSeidel);
    let m = assert_flies_laps(&metrics, &report, 1.5, 4.0, LAPS);
    // Measured 0.207 / 0.519 deg on 2026-12-16: bound 1.5x.
    assert_regression(&m, 0.31, 0.78);
    worse_without_compensation(&system, &list, Algorithm::GaussSeidel, &m);
}

/// The controller logs each change of the delay in use as an event (`logEvents`, on with
/// debug logging): from the cautious start (1.5 `tau_hat` = 0.27 s) to the plant's 0.18 s
/// within the first seconds, the same times and values as its `delay` output shows.
#[test]
fn each_change_of_the_delay_in_use_is_logged_as_an_event() {
    use cosim_master::instance::{Echo, Instance};
    use cosim_master::Fmu;
    let dir = kitefmu_tests::fmu_dir();
    let (plant_fmu, controller_fmu) = (
        Fmu::load(dir.join("kite_plant.fmu")).unwrap(),
        Fmu::load(dir.join("kite_controller.fmu")).unwrap(),
    );
    let vr = |fmu: &Fmu, name: &str| {
        fmu.model_description
            .variable(name)
            .unwrap()
            .value_reference
    };
    let mut plant = Instance::new(&plant_fmu, "plant", false, Echo::Nothing).unwrap();
    let mut controller = Instance::new(&controller_fmu, "controller", true, Echo::Nothing).unwrap();
    plant.set_real(&[vr(&plant_fmu, "tau")], &[0.18]).unwrap();
    for inst in [&mut plant, &mut controller] {
        inst.setup_experiment(0.0, None).unwrap();
        inst.enter_initialization_mode().unwrap();
        inst.exit_initialization_mode().unwrap();
    }
    let angles = [vr(&plant_fmu, "theta"), vr(&plant_fmu, "phi")];
    let inputs = [vr(&controller_fmu, "theta"), vr(&controller_fmu, "phi")];
    let (u, delay) = (vr(&controller_fmu, "u"), vr(&controller_fmu, "delay"));
    let mut changes = Vec::new();
    let mut in_use = f64::NAN;
    for k in 0..200 {
        let t = k as f64 * TS;
        let mut measured = [0.0; 2];
        plant.get_real(&angles, &mut measured).unwrap();
        controller.set_real(&inputs, &measured).unwrap();
        controller.do_step(t, TS).unwrap();
        let mut out = [0.0; 2];
        controller.get_real(&[u, delay], &mut out).unwrap();
        if out[1] != in_use && k > 0 {
            changes.push((t + TS, out[1]));
        }
        in_use = out[1];
        plant.set_real(&[vr(&plant_fmu, "u")], &[out[0]]).unwrap();
        plant.do_step(t, TS).unwrap();
    }
    let logged: Vec<(f64, f64)> = controller
        .log()
        .iter()
        .filter(|r| r.category == "logEvents" && r.message.contains("the delay in use is now"))
        .map(|r| {
            let number = |after: &str| -> f64 {
                let rest = &r.message[r.message.find(after).unwrap() + after.len()..];
                rest.split_whitespace().next().unwrap().parse().unwrap()
            };
            (number("t = "), number("is now "))
        })
        .collect();
    assert!(!changes.is_empty(), "the delay never changed");
    assert_eq!(
        changes.last().unwrap().1,
        0.18,
        "found the plant's delay: {changes:?}"
    );
    assert_eq!(
        logged.len(),
        changes.len(),
        "{logged:?} against {changes:?}"
    );
    for ((lt, ld), (t, d)) in logged.iter().zip(&changes) {
        assert!(
            (lt - t).abs() < 1e-3 && (ld - d).abs() < 1e-3,
            "{logged:?} against {changes:?}"
        );
    }
}
