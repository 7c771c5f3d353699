//! Inputs that used to hang, crash or fool the FMUs (issue 11), through the packaged
//! FMUs' C API: each call must come back within a bound (a hang fails the test instead of
//! stalling it) with a defined result or a clear error.

use fmi2_cosim::ffi::Status;
use harness::instance::{Echo, Instance, StepStatus};
use harness::Fmu;
use std::sync::mpsc;
use std::time::Duration;

/// Runs `work` on a thread of its own and returns its result, or fails if it takes longer
/// than `bound` (the thread is left behind; the test process ends without it).
fn within<T: Send + 'static>(bound: Duration, work: impl FnOnce() -> T + Send + 'static) -> T {
    // The FMUs are packaged (built) once per process, before any clock starts.
    kitefmu_tests::fmu_dir();
    let (sender, receiver) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = sender.send(work());
    });
    match receiver.recv_timeout(bound) {
        Ok(result) => result,
        Err(mpsc::RecvTimeoutError::Timeout) => panic!("no answer within {bound:?}: a hang"),
        Err(mpsc::RecvTimeoutError::Disconnected) => panic!("the work panicked (above)"),
    }
}

fn fmu(name: &str) -> Fmu {
    Fmu::load(kitefmu_tests::fmu_dir().join(format!("{name}.fmu"))).expect("the FMU loads")
}

fn vr(fmu: &Fmu, name: &str) -> u32 {
    fmu.model_description
        .variable(name)
        .unwrap_or_else(|| panic!("no variable {name}"))
        .value_reference
}

/// An instance with `strings` set, initialized from t = 0 without a stop time.
fn initialized(fmu: &Fmu, strings: &[(&str, &str)]) -> Result<Instance, String> {
    let mut inst = Instance::new(fmu, "it", true, Echo::Nothing).expect("instantiate");
    inst.setup_experiment(0.0, None).expect("setup");
    for (name, value) in strings {
        inst.set_string(vr(fmu, name), value).expect("set a string");
    }
    inst.enter_initialization_mode().expect("initialization");
    match inst.exit_initialization_mode() {
        Ok(()) => Ok(inst),
        Err(_) => Err(last_error(&inst)),
    }
}

fn last_error(inst: &Instance) -> String {
    inst.log()
        .iter()
        .rev()
        .find(|r| r.status == Status::Error)
        .map(|r| r.message.clone())
        .unwrap_or_else(|| panic!("no error logged: {:?}", inst.log()))
}

/// `fmi2DoStep(0, 5e-324)`: h / substeps underflows to 0, which asked for u32::MAX
/// sub-steps. Now a tiny step is at most `substeps` sub-steps.
#[test]
fn a_step_of_the_least_positive_size_returns_at_once_on_both_plants() {
    for name in ["kite_plant", "kite_plant_dynamic"] {
        let status = within(Duration::from_secs(5), move || {
            let fmu = fmu(name);
            let mut inst = initialized(&fmu, &[]).expect("initialized");
            let status = inst.do_step(0.0, 5e-324).map_err(|e| e.to_string());
            let mut theta = [f64::NAN];
            inst.get_real(&[vr(&fmu, "theta")], &mut theta).unwrap();
            (status, theta[0])
        });
        assert!(matches!(status.0, Ok(StepStatus::Ok)), "{name}: {status:?}");
        assert!(status.1.is_finite(), "{name}: theta {}", status.1);
    }
}

/// A step of 1e300 s (no stop time was set, so nothing else refuses it) would run the
/// controller's observer through 3e301 samples: refused, with the bound.
#[test]
fn a_controller_step_beyond_the_bound_of_work_is_refused() {
    let message = within(Duration::from_secs(5), || {
        let fmu = fmu("kite_controller");
        let mut inst = initialized(&fmu, &[]).expect("initialized");
        assert!(inst.do_step(0.0, 0.03 * 1e300).is_err());
        last_error(&inst)
    });
    assert!(message.contains("more than 100000 samples"), "{message}");
}

/// Path files that never end, block, or are too large are refused at initialization,
/// without reading them: /dev/zero, a FIFO with no writer, a directory, a file past the
/// size limit.
#[test]
fn path_files_that_never_end_block_or_are_too_large_are_refused() {
    let dir = kitefmu_tests::scratch();
    let fifo = dir.path().join("fifo.csv");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo runs");
    assert!(made.success());
    let big = dir.path().join("big.csv");
    let row = "0.5,0.1\n";
    let rows = (kite_core::path::MAX_FILE_BYTES as usize) / row.len() + 2;
    std::fs::write(&big, format!("theta,phi\n{}", row.repeat(rows))).unwrap();
    for (file, why) in [
        ("/dev/zero".to_string(), "not a regular file"),
        (fifo.display().to_string(), "not a regular file"),
        (dir.path().display().to_string(), "not a regular file"),
        (big.display().to_string(), "more than the"),
    ] {
        let message = within(Duration::from_secs(5), move || {
            let fmu = fmu("kite_controller");
            initialized(&fmu, &[("path_file", &file)]).expect_err("refused")
        });
        assert!(message.contains(why), "{message}");
    }
}

/// A path file that flies one lap twice is refused at initialization with where.
#[test]
fn a_path_file_with_a_lap_given_twice_is_refused() {
    let dir = kitefmu_tests::scratch();
    let file = dir.path().join("twice.csv");
    let lap = kitefmu_tests::flight::sinusoidal_eight(60);
    let mut text = String::from("theta,phi\n");
    for (t, p) in lap.iter().chain(&lap) {
        text.push_str(&format!("{t},{p}\n"));
    }
    std::fs::write(&file, text).unwrap();
    let file = file.display().to_string();
    let message = within(Duration::from_secs(5), move || {
        let fmu = fmu("kite_controller");
        initialized(&fmu, &[("path_file", &file)]).expect_err("refused")
    });
    assert!(message.contains("runs along itself"), "{message}");
}

/// θ = 0 (the kite parked downwind, encoders zeroed) at the first fixes: a warning and a
/// neutral, finite command, not NaN with fmi2OK.
#[test]
fn a_measurement_on_the_wind_axis_gives_a_warning_and_neutral_steering() {
    let (statuses, u) = within(Duration::from_secs(5), || {
        let fmu = fmu("kite_controller");
        let mut inst = initialized(&fmu, &[]).expect("initialized");
        let mut statuses = Vec::new();
        for k in 0..5 {
            inst.set_real(&[vr(&fmu, "theta")], &[0.0]).unwrap();
            statuses.push(
                inst.do_step(0.03 * k as f64, 0.03)
                    .map_err(|e| e.to_string()),
            );
        }
        let mut u = [f64::NAN];
        inst.get_real(&[vr(&fmu, "u")], &mut u).unwrap();
        (statuses, u[0])
    });
    assert!(
        matches!(statuses[0], Ok(StepStatus::Warning)),
        "{statuses:?}"
    );
    assert!(
        statuses[1..]
            .iter()
            .all(|s| matches!(s, Ok(StepStatus::Ok))),
        "{statuses:?}"
    );
    assert_eq!(u, 0.0);
}
