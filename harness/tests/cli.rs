//! The `harness` command line: exit status, messages and files a user sees.

use cosim_master::record::Table;
use harness::package::{package_workspace, PackageOptions};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn harness(args: &[&str]) -> Output {
    static PACKAGED: OnceLock<()> = OnceLock::new();
    PACKAGED.get_or_init(|| {
        package_workspace(&PackageOptions::for_this_workspace()).expect("FMUs package");
    });
    Command::new(env!("CARGO_BIN_EXE_harness"))
        .args(args)
        // A token the developer exported would change what the monitor's tests see.
        .env_remove("KITEFMU_MONITOR_TOKEN")
        .output()
        .expect("harness runs")
}

/// The plant alone (the default system is the closed loop, whose u is connected).
const OPEN_LOOP: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/systems/open_loop.ssd");

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn a_crash_stops_the_run_with_status_2_and_keeps_the_results() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("crash.csv");
    let out = harness(&[
        "simulate",
        OPEN_LOOP,
        "--stop",
        "30",
        "--param",
        "plant.tau=0",
        "--input",
        "plant.u=const:0.3",
        "-o",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("plant discarded the step") && stdout.contains("touched the ground"),
        "{stdout}"
    );
    let table = Table::read(&csv).unwrap();
    let crashed = table.column("plant.crashed").unwrap();
    assert_eq!(crashed.last(), Some(&1.0));
    assert!(crashed[..crashed.len() - 1].iter().all(|c| *c == 0.0));
    let time = table.column("time").unwrap();
    assert!(*time.last().unwrap() < 30.0);
}

#[test]
fn bad_parameters_and_signals_are_one_clear_line_and_status_1() {
    let cases: [(&[&str], &str); 4] = [
        (
            &["simulate", OPEN_LOOP, "--param", "plant.tauu=0.1"],
            "has no variable \"tauu\"; it has: u, L, E",
        ),
        (
            &["simulate", OPEN_LOOP, "--param", "plant.tau=9"],
            "\"tau\" = 9 is above its max 5",
        ),
        (
            &["simulate", OPEN_LOOP, "--param", "kite.tau=0.1"],
            "unknown component \"kite\"",
        ),
        (
            &["simulate", OPEN_LOOP, "--input", "plant.u=ramp:1"],
            "expected const:V | step:T:BEFORE:AFTER",
        ),
    ];
    for (args, expected) in cases {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("x.csv");
        let mut all = args.to_vec();
        all.extend(["-o", csv.to_str().unwrap()]);
        let out = harness(&all);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let stderr = text(&out.stderr);
        assert!(
            stderr.contains("error: ") && stderr.contains(expected),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn record_selects_columns_and_jacobi_equals_gauss_seidel_for_one_component() {
    let dir = tempfile::tempdir().unwrap();
    let gs = dir.path().join("gs.csv");
    let jacobi = dir.path().join("jacobi.csv");
    let common = [
        "simulate",
        OPEN_LOOP,
        "--stop",
        "5",
        "--input",
        "plant.u=sine:0.02:0.5",
        "--record",
        "plant.theta,plant.psi",
    ];
    let a = harness(&[&common[..], &["-o", gs.to_str().unwrap()]].concat());
    let b = harness(&[&common[..], &["--jacobi", "-o", jacobi.to_str().unwrap()]].concat());
    assert!(
        a.status.success() && b.status.success(),
        "{}{}",
        text(&a.stderr),
        text(&b.stderr)
    );
    let table = Table::read(&gs).unwrap();
    assert_eq!(table.columns, ["time", "plant.theta", "plant.psi"]);
    assert_eq!(
        table.rows.len(),
        168,
        "t = 0 and 167 steps of 0.03 s to 5 s"
    );
    assert_eq!(std::fs::read(&gs).unwrap(), std::fs::read(&jacobi).unwrap());
}

#[test]
fn help_shows_examples_and_exit_statuses() {
    let out = Command::new(env!("CARGO_BIN_EXE_harness"))
        .arg("--help")
        .output()
        .unwrap();
    let help = text(&out.stdout);
    assert!(
        help.contains("Examples:")
            && help.contains("--input plant.u=sine")
            && help.contains("Exit status"),
        "{help}"
    );
}

#[test]
fn an_fmu_error_mid_run_names_the_fmu_and_keeps_the_rows_so_far() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("error.csv");
    // u = 2 is outside the plant's declared range [-1, 1]: fmi2SetReal fails at the first
    // communication point at or after 1 s, 34 * 0.03 = 1.02 s, after the row of 1.02 s.
    let out = harness(&[
        "simulate",
        OPEN_LOOP,
        "--stop",
        "5",
        "--input",
        "plant.u=step:1:0:2",
        "-o",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("plant failed") && stdout.contains("\"u\" = 2 is above its max 1"),
        "{stdout}"
    );
    let time = Table::read(&csv).unwrap().column("time").unwrap();
    assert!(
        (time.last().unwrap() - 1.02).abs() < 1e-12,
        "rows up to the last good step: {:?}",
        time.last()
    );
}

#[test]
fn plot_draws_every_picture_as_png_and_svg_with_labelled_axes() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("closed.csv");
    let out = harness(&["simulate", "--stop", "15", "-o", csv.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let pictures = dir.path().join("plots");
    let other = dir.path().join("other_run.csv");
    std::fs::copy(&csv, &other).unwrap();
    let out = harness(&[
        "plot",
        csv.to_str().unwrap(),
        "--compare",
        other.to_str().unwrap(),
        "-o",
        pictures.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for (name, labels) in [
        (
            "trajectory",
            &[
                "azimuth from downwind [deg]",
                "elevation [deg]",
                "desired path",
                "flown path",
                "start",
            ][..],
        ),
        (
            "gamma",
            &["time [s]", "velocity angle [deg]", "gamma_des"][..],
        ),
        (
            "prediction",
            &["theta [deg]", "phi [deg]", "gamma [deg]", "predicted"][..],
        ),
        (
            "lms_error",
            &["iteration", "|LMS error| [rad/s]", "closed", "other_run"][..],
        ),
    ] {
        let png = std::fs::read(pictures.join(format!("{name}.png"))).unwrap();
        assert!(
            png.starts_with(b"\x89PNG") && png.len() > 10_000,
            "{name}.png"
        );
        let svg = std::fs::read_to_string(pictures.join(format!("{name}.svg"))).unwrap();
        for label in labels {
            assert!(svg.contains(label), "{name}.svg lacks {label:?}");
        }
    }
}

#[test]
fn sweep_writes_its_summary_statistics_and_picture() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("gain.csv");
    let out = harness(&[
        "sweep",
        "--seeds",
        "1..2",
        "--grid",
        "controller.k_p=12,16",
        "--stop",
        "12",
        "-o",
        csv.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("| controller.k_p | runs | crashed |") && stdout.contains("4 runs in"),
        "{stdout}"
    );
    let table = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(table.lines().count(), 5, "{table}");
    let svg = std::fs::read_to_string(dir.path().join("gain.svg")).unwrap();
    assert!(svg.contains("RMS cross-track after settling [deg]") && svg.contains("controller.k_p"));
    assert!(dir.path().join("gain.png").exists());
}

#[test]
fn the_monitor_needs_real_time_and_beyond_localhost_a_token() {
    let without_real_time = harness(&["simulate", "--monitor", "127.0.0.1:0", "--stop", "1"]);
    assert_eq!(without_real_time.status.code(), Some(1));
    assert!(text(&without_real_time.stderr).contains("add --real-time"));
    let open = harness(&[
        "simulate",
        "--real-time",
        "--monitor",
        "0.0.0.0:0",
        "--stop",
        "1",
    ]);
    assert_eq!(open.status.code(), Some(1));
    let message = text(&open.stderr);
    assert!(
        message.contains("--monitor-token") && message.contains("127.0.0.1"),
        "{message}"
    );
    let weak = harness(&[
        "simulate",
        "--real-time",
        "--monitor",
        "0.0.0.0:0",
        "--monitor-token",
        "abc",
        "--stop",
        "1",
    ]);
    assert_eq!(weak.status.code(), Some(1));
    assert!(text(&weak.stderr).contains("at least 8"));
    let alone = harness(&["simulate", "--monitor-token", "abcdefgh1", "--stop", "1"]);
    assert_eq!(alone.status.code(), Some(1));
    assert!(text(&alone.stderr).contains("goes with --monitor"));
    // From the environment the token stays out of the process list, and out of the log.
    let token = "from-the-environment-1";
    let from_env = Command::new(env!("CARGO_BIN_EXE_harness"))
        .args([
            "simulate",
            "--real-time",
            "--monitor",
            "0.0.0.0:0",
            "--stop",
            "0.3",
        ])
        .arg("-o")
        .arg(tempfile::tempdir().unwrap().path().join("env.csv"))
        .env("KITEFMU_MONITOR_TOKEN", token)
        .output()
        .unwrap();
    let log = text(&from_env.stderr);
    assert_eq!(from_env.status.code(), Some(0), "{log}");
    assert!(
        log.contains("#token=<your token>") && !log.contains(token),
        "{log}"
    );
    // A token in the environment does not make a typed --monitor-token alone valid.
    let typed_alone = Command::new(env!("CARGO_BIN_EXE_harness"))
        .args(["simulate", "--monitor-token", "abcdefgh1", "--stop", "1"])
        .env("KITEFMU_MONITOR_TOKEN", token)
        .output()
        .unwrap();
    assert_eq!(typed_alone.status.code(), Some(1));
    assert!(text(&typed_alone.stderr).contains("goes with --monitor"));
    let bad_address = harness(&["fly", "--monitor", "somewhere", "--stop", "1"]);
    assert_eq!(bad_address.status.code(), Some(1));
    assert!(text(&bad_address.stderr).contains("--monitor somewhere"));
}
