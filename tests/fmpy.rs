//! Cross-checks with fmpy (the Python FMI library): it validates the packaged plant, and
//! simulating the plant with `fmpy.simulate_fmu` gives the harness's trajectory.
//!
//! Both masters drive the same `.fmu` with the same communication points `k * 0.03`, the
//! same start values and the same input table (sampled at every communication point, so
//! that both interpolations return the table's values exactly). The FMU is deterministic,
//! so the trajectories must agree to rounding (1e-12), and a crash must end both runs at
//! the same time in the same state.

use harness::master::{InputOverride, ParamOverride};
use harness::record::Table;
use harness::{Outcome, RunOptions, RunReport, SystemDef};
use kitefmu_tests::{open_loop_system, plant_fmu, run, run_python, scratch};
use std::ffi::OsStr;
use std::path::Path;

/// The plant's default communication step, used by both masters.
const STEP: f64 = 0.03;
/// Agreement required of every value and time.
const TOLERANCE: f64 = 1e-12;
/// The state columns that must be recorded; every other output is compared as well.
const STATES: [&str; 5] = ["theta", "phi", "psi", "psi_dot", "gamma"];

#[test]
fn fmpy_validate_fmu_finds_no_problem_in_kite_plant() {
    let fmu = plant_fmu();
    let stdout = run_python("validate.py", &[fmu.as_os_str()]);
    // The script exits non-zero on any problem (run_python panics then); check that it
    // really looked at the FMU.
    assert!(
        stdout.lines().any(|l| l.starts_with("0 problem(s) in ")),
        "validate.py did not report on the FMU:\n{stdout}"
    );
}

/// One open-loop run: stop time, input `u(t)`, parameters as `name=value`.
struct Case {
    stop: f64,
    u: fn(f64) -> f64,
    params: &'static [&'static str],
}

/// Both results of one case.
struct Runs {
    report: RunReport,
    harness: Table,
    fmpy: Table,
    _dir: tempfile::TempDir,
}

/// Writes `time,value` with the input at every communication point up to past `stop`.
fn write_input(path: &Path, stop: f64, u: fn(f64) -> f64) {
    let n = (stop / STEP).ceil() as usize + 1;
    let mut text = String::from("time,value\n");
    for k in 0..=n {
        // The same expression as the grids of both masters (`start + k h`, start 0).
        let t = k as f64 * STEP;
        text.push_str(&format!("{t},{}\n", u(t)));
    }
    std::fs::write(path, text).expect("input table written");
}

/// The parameters the open-loop system binds, then the case's: what the harness sets,
/// so that fmpy gets the same start values.
fn start_values(case: &Case) -> Vec<String> {
    let system = SystemDef::load(open_loop_system()).expect("open-loop system");
    let plant = system
        .components
        .iter()
        .find(|c| c.name == "plant")
        .expect("the open-loop system has a component plant");
    plant
        .parameters
        .iter()
        .map(|(name, value)| format!("{name}={value}"))
        .chain(case.params.iter().map(|p| p.to_string()))
        .collect()
}

fn run_both(case: &Case) -> Runs {
    let dir = scratch();
    let input = dir.path().join("u.csv");
    write_input(&input, case.stop, case.u);

    let mut options = RunOptions::new(dir.path().join("harness.csv"));
    options.stop = Some(case.stop);
    options.step = Some(STEP);
    options.inputs = vec![
        InputOverride::parse(&format!("plant.u=csv:{}", input.display())).expect("input override"),
    ];
    options.params = case
        .params
        .iter()
        .map(|p| ParamOverride::parse(&format!("plant.{p}")).expect("param override"))
        .collect();
    let (report, harness) = run(&open_loop_system(), &options);

    let fmpy_csv = dir.path().join("fmpy.csv");
    let fmu = plant_fmu();
    let stop = case.stop.to_string();
    let step = STEP.to_string();
    let input_arg = format!("u={}", input.display());
    let mut args: Vec<String> = vec![
        "--stop".into(),
        stop,
        "--step".into(),
        step,
        "--input".into(),
        input_arg,
        "--prefix".into(),
        "plant.".into(),
    ];
    for value in start_values(case) {
        args.push("--start".into());
        args.push(value);
    }
    let mut os_args: Vec<&OsStr> = vec![fmu.as_os_str(), fmpy_csv.as_os_str()];
    os_args.extend(args.iter().map(OsStr::new));
    run_python("simulate_plant.py", &os_args);
    let fmpy = Table::read(&fmpy_csv).expect("fmpy result CSV");

    Runs {
        report,
        harness,
        fmpy,
        _dir: dir,
    }
}

fn column(table: &Table, name: &str, who: &str) -> Vec<f64> {
    table
        .column(name)
        .unwrap_or_else(|| panic!("{who} result has no column {name}: {:?}", table.columns))
}

/// The largest difference per column (time included) between the two results, after
/// checking that they have the same columns and the same number of rows.
fn differences(runs: &Runs) -> Vec<(String, f64, f64)> {
    let (h, f) = (&runs.harness, &runs.fmpy);
    let mut hc = h.columns.clone();
    let mut fc = f.columns.clone();
    hc.sort();
    fc.sort();
    assert_eq!(hc, fc, "the harness and fmpy record different columns");
    for state in STATES {
        let name = format!("plant.{state}");
        assert!(hc.contains(&name), "no column {name}: {hc:?}");
    }
    assert_eq!(
        h.rows.len(),
        f.rows.len(),
        "the harness recorded {} rows (last time {:?}), fmpy {} (last time {:?})",
        h.rows.len(),
        h.rows.last().map(|r| r[0]),
        f.rows.len(),
        f.rows.last().map(|r| r[0]),
    );
    let times = column(h, "time", "harness");
    h.columns
        .iter()
        .map(|name| {
            let a = column(h, name, "harness");
            let b = column(f, name, "fmpy");
            let (mut max, mut at) = (0.0_f64, times[0]);
            for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                assert!(
                    x.is_finite() && y.is_finite(),
                    "{name} at t = {}: harness {x}, fmpy {y}",
                    times[i]
                );
                let d = (x - y).abs();
                if d > max {
                    max = d;
                    at = times[i];
                }
            }
            (name.clone(), max, at)
        })
        .collect()
}

/// Asserts that every column agrees to [`TOLERANCE`] at every time point; returns the
/// largest difference.
fn assert_agree(runs: &Runs, label: &str) -> f64 {
    let diffs = differences(runs);
    let mut worst = 0.0_f64;
    for (name, max, at) in &diffs {
        println!("{label}: max |harness - fmpy| of {name} = {max:e} (at t = {at})");
        worst = worst.max(*max);
    }
    let bad: Vec<_> = diffs
        .iter()
        .filter(|(_, max, _)| *max > TOLERANCE)
        .collect();
    assert!(
        bad.is_empty(),
        "{label}: the harness and fmpy differ by more than {TOLERANCE:e} in {bad:?} \
         (column, max difference, time of it)"
    );
    worst
}

fn final_value(table: &Table, name: &str, who: &str) -> f64 {
    *column(table, name, who).last().expect("at least one row")
}

/// Steering small enough to keep the (open-loop unstable) kite in the air for 20 s with
/// both parameter sets: `0.05 sin(2 pi 0.2 t)` puts it on the ground at 8.8 s (6.9 s with
/// the changed parameters); this one leaves it above |phi| = 0.6 (1.2) rad.
fn sine(t: f64) -> f64 {
    0.02 * (std::f64::consts::TAU * 0.5 * t).sin()
}

/// A sine input keeps the kite in the air for the whole run; checks the run, that the
/// parameters reached both masters, and returns the largest difference between them.
fn check_flight(case: &Case, label: &str, theta0: f64, psi0: f64, tau: f64) -> f64 {
    let runs = run_both(case);
    assert_eq!(
        runs.report.outcome,
        Outcome::Completed,
        "{label}: the kite must stay in the air"
    );
    assert_eq!(runs.report.end_time, case.stop, "{label}: harness end time");
    let expected_rows = (case.stop / STEP).ceil() as usize + 1;
    assert_eq!(
        runs.harness.rows.len(),
        expected_rows,
        "{label}: harness rows"
    );
    // u(0) = 0, so the delayed input first differs from 0 one step after tau.
    let first_delayed = (tau / STEP).round() as usize + 1;
    for (table, who) in [(&runs.harness, "harness"), (&runs.fmpy, "fmpy")] {
        let crashed = column(table, "plant.crashed", who);
        assert!(
            crashed.iter().all(|c| *c == 0.0),
            "{label}: {who} reports a crash"
        );
        // The input really drives the kite: it turns both ways.
        let psi_dot = column(table, "plant.psi_dot", who);
        assert!(
            psi_dot.iter().any(|r| *r > 1e-3) && psi_dot.iter().any(|r| *r < -1e-3),
            "{label}: {who}'s kite does not steer both ways"
        );
        // The parameters reached the FMU: the start state and the delay.
        let theta = column(table, "plant.theta", who)[0];
        let psi = column(table, "plant.psi", who)[0];
        assert!(
            (theta - theta0).abs() <= TOLERANCE && (psi - psi0).abs() <= TOLERANCE,
            "{label}: {who} starts at theta {theta}, psi {psi} instead of {theta0}, {psi0}"
        );
        let delayed = column(table, "plant.u_delayed", who);
        assert_eq!(
            delayed.iter().position(|u| *u != 0.0),
            Some(first_delayed),
            "{label}: {who}'s u_delayed does not show a delay of {tau} s: {:?}",
            &delayed[..first_delayed + 2]
        );
    }
    let worst = assert_agree(&runs, label);
    assert!(
        (final_value(&runs.fmpy, "time", "fmpy") - case.stop).abs() <= TOLERANCE,
        "{label}: fmpy ends at {} instead of {}",
        final_value(&runs.fmpy, "time", "fmpy"),
        case.stop
    );
    worst
}

#[test]
fn fmpy_simulate_fmu_reproduces_the_harness_trajectory() {
    let defaults = Case {
        stop: 20.0,
        u: sine,
        params: &[],
    };
    let default = check_flight(&defaults, "sine input, default parameters", 0.4, 0.0, 0.18);
    let custom = Case {
        stop: 20.0,
        u: sine,
        params: &["tau=0.27", "psi0=0.3", "theta0=0.5"],
    };
    let changed = check_flight(
        &custom,
        "sine input, tau 0.27, psi0 0.3, theta0 0.5",
        0.5,
        0.3,
        0.27,
    );
    println!("largest difference: {default:e} (defaults), {changed:e} (changed parameters)");
}

#[test]
fn fmpy_and_the_harness_report_a_crash_the_same_way() {
    let case = Case {
        stop: 20.0,
        u: |_| 0.3,
        params: &["tau=0"],
    };
    let runs = run_both(&case);
    let crash_time = match &runs.report.outcome {
        Outcome::Discarded {
            component, time, ..
        } => {
            assert_eq!(component, "plant");
            *time
        }
        other => panic!("the kite must crash before {} s, got {other:?}", case.stop),
    };
    assert!(
        crash_time > 0.0 && crash_time < case.stop,
        "crash at {crash_time}"
    );
    let harness_end = final_value(&runs.harness, "time", "harness");
    let fmpy_end = final_value(&runs.fmpy, "time", "fmpy");
    println!("crash: harness ends at {harness_end}, fmpy at {fmpy_end}");
    assert_eq!(
        harness_end, crash_time,
        "the harness's last row is the crash"
    );
    assert!(
        (fmpy_end - harness_end).abs() <= TOLERANCE,
        "fmpy ends at {fmpy_end}, the harness at {harness_end}"
    );
    for (table, who) in [(&runs.harness, "harness"), (&runs.fmpy, "fmpy")] {
        assert_eq!(
            final_value(table, "plant.crashed", who),
            1.0,
            "{who}: crashed is not true at the end"
        );
        // The kite is on the ground (z <= 0) only at the end.
        let crashed = column(table, "plant.crashed", who);
        assert!(
            crashed[..crashed.len() - 1].iter().all(|c| *c == 0.0),
            "{who}: crashed before the last row"
        );
    }
    // The final state, then the whole trajectory up to the crash.
    for name in STATES.iter().map(|s| format!("plant.{s}")) {
        let (a, b) = (
            final_value(&runs.harness, &name, "harness"),
            final_value(&runs.fmpy, &name, "fmpy"),
        );
        assert!(
            (a - b).abs() <= TOLERANCE,
            "final {name}: harness {a}, fmpy {b}"
        );
    }
    let worst = assert_agree(&runs, "crash");
    println!("crash: largest difference {worst:e}");
}
