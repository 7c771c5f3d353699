//! The shipped systems in other SSP tools (the interop issue): schema-valid system files,
//! `.ssp` archives that the harness runs as it runs the `.ssd`, and that libcosim opens
//! and runs as they are, its step from the file.

use harness::{RunOptions, SystemDef};
use kitefmu_tests::{run, run_python, scratch, shipped_systems, ssp_dir};
use std::ffi::OsStr;
use std::path::PathBuf;

/// `target/ssp/<system>.ssp` of each shipped system.
fn archives() -> Vec<PathBuf> {
    let dir = ssp_dir();
    shipped_systems()
        .iter()
        .map(|ssd| dir.join(ssd.file_stem().unwrap()).with_extension("ssp"))
        .collect()
}

/// Every shipped `.ssd`, and the `SystemStructure.ssd` of every `.ssp`, is well-formed
/// and valid against the SSP 1.0 schemas fmpy ships; fmpy's reader opens each archive.
#[test]
fn every_shipped_system_and_archive_is_valid_ssp_1_0() {
    let mut files = shipped_systems();
    files.extend(archives());
    let args: Vec<&OsStr> = std::iter::once(OsStr::new("validate"))
        .chain(files.iter().map(|f| f.as_os_str()))
        .collect();
    let out = run_python("ssp_check.py", &args);
    assert_eq!(out.matches("valid: ").count(), files.len(), "{out}");
    assert!(!out.contains("invalid"), "{out}");
}

/// Each system declares every connector it connects, a default experiment and the fixed
/// step libcosim reads (the harness's loader checks the connectors).
#[test]
fn every_shipped_system_has_its_experiment_and_step() {
    for ssd in shipped_systems() {
        let system = SystemDef::load(&ssd).unwrap_or_else(|e| panic!("{}: {e}", ssd.display()));
        assert!(
            system.stop_time.is_some(),
            "{}: no stop time",
            ssd.display()
        );
        assert_eq!(system.step, Some(0.03), "{}: the fixed step", ssd.display());
        for c in &system.components {
            assert!(
                !c.connectors.is_empty(),
                "{}: {} declares no connector",
                ssd.display(),
                c.name
            );
        }
    }
}

/// `harness simulate target/ssp/closed_loop.ssp` is the run of the `.ssd`, bit for bit.
#[test]
fn an_archive_runs_as_its_system_file_does() {
    let dir = scratch();
    let ssp = ssp_dir().join("closed_loop.ssp");
    let ssd = kitefmu_tests::workspace().join("harness/systems/closed_loop.ssd");
    let options = |name: &str| RunOptions {
        stop: Some(10.0),
        ..RunOptions::new(dir.path().join(name))
    };
    let (report_ssp, from_ssp) = run(&ssp, &options("ssp.csv"));
    let (report_ssd, from_ssd) = run(&ssd, &options("ssd.csv"));
    assert_eq!(report_ssp.step, 0.03, "the archive's fixed step");
    assert_eq!(report_ssp.steps, report_ssd.steps);
    assert_eq!(from_ssp.columns, from_ssd.columns);
    assert_eq!(from_ssp.rows, from_ssd.rows);
}

/// libcosim (libcosimpy's C++ master) opens every shipped archive without being given a
/// step size and runs it to its stop time. `fly.ssp` needs the ground station at
/// `hardware.port`: it is left to the hardware tests.
#[test]
fn libcosim_runs_every_shipped_archive_as_it_is() {
    for ssp in archives() {
        if ssp.file_stem() == Some(OsStr::new("fly")) {
            continue;
        }
        let stop = SystemDef::load(&ssp).unwrap().stop_time.unwrap();
        let out = run_python(
            "ssp_check.py",
            &[
                OsStr::new("libcosim"),
                ssp.as_os_str(),
                OsStr::new(&stop.to_string()),
            ],
        );
        assert!(
            out.contains(&format!("reached {stop:.6} s, error code 0")),
            "{}: {out}",
            ssp.display()
        );
    }
}
