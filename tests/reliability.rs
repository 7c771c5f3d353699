//! Inputs that used to hang, crash or fool the FMUs (issue 11), through the packaged
//! FMUs' C API: each call must come back within a bound (a hang fails the test instead of
//! stalling it) with a defined result or a clear error.

use cosim_master::ffi::Status;
use cosim_master::instance::{Echo, Instance, StepStatus};
use cosim_master::Fmu;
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

/// A lull of 100 % turbulence stops the wind; with a negative airspeed exponent the gain
/// law gave an infinite gain and psi_dot = NaN with fmi2OK at initialization (418 of 3000
/// seeds). The gain is held below a twentieth of the nominal airspeed: finite from the
/// first outputs on, for every seed.
#[test]
fn a_lull_that_stops_the_wind_leaves_the_turn_rate_finite() {
    let outputs = within(Duration::from_secs(30), || {
        let fmu = fmu("kite_plant");
        let (seed, turbulence, exponent, psi_dot) = (
            vr(&fmu, "seed"),
            vr(&fmu, "turbulence_intensity"),
            vr(&fmu, "gain_airspeed_exponent"),
            vr(&fmu, "psi_dot"),
        );
        let mut worst = 0.0f64;
        for k in 0..60 {
            let mut inst = Instance::new(&fmu, "lull", true, Echo::Nothing).expect("instantiate");
            inst.setup_experiment(0.0, None).unwrap();
            inst.set_integer(&[seed], &[k]).unwrap();
            inst.set_real(&[turbulence, exponent], &[1.0, -3.0])
                .unwrap();
            inst.enter_initialization_mode().unwrap();
            inst.exit_initialization_mode().expect("initialization");
            for step in 0..=20 {
                let mut x = [f64::NAN];
                inst.get_real(&[psi_dot], &mut x).expect("psi_dot");
                assert!(
                    x[0].is_finite(),
                    "seed {k}, step {step}: psi_dot = {}",
                    x[0]
                );
                worst = worst.max(x[0].abs());
                if step < 20 && inst.do_step(0.03 * step as f64, 0.03).is_err() {
                    break;
                }
            }
        }
        worst
    });
    println!("largest |psi_dot| over 60 seeds: {outputs} rad/s");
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

/// A long step is cut into sub-steps of at most the plant's longest (a 30 s step in 10
/// sub-steps of 3 s reported a crash at a made-up time, 1e300 s one at 3.6e284 s with
/// non-finite outputs): the crash of one 30 s step at u = 0.3 is where 1000 steps of 30 ms
/// put it (to the coarser sub-steps' error), and a step beyond the bound of work is
/// refused at once.
#[test]
fn a_long_step_crashes_where_short_ones_do_and_a_longer_one_is_refused() {
    for (name, longest) in [("kite_plant", "10000 s"), ("kite_plant_dynamic", "5000 s")] {
        let (short, long, refused) = within(Duration::from_secs(20), move || {
            let fmu = fmu(name);
            let crash = |inst: &mut Instance, h: f64| {
                inst.set_real(&[vr(&fmu, "u")], &[0.3]).unwrap();
                for k in 0..(30.0 / h).round() as usize {
                    match inst.do_step(k as f64 * h, h) {
                        Ok(StepStatus::Discard {
                            last_successful_time,
                            ..
                        }) => {
                            let mut out = [f64::NAN; 3];
                            inst.get_real(
                                &[vr(&fmu, "theta"), vr(&fmu, "phi"), vr(&fmu, "psi")],
                                &mut out,
                            )
                            .unwrap();
                            assert!(out.iter().all(|x| x.is_finite()), "{name}: {out:?}");
                            return last_successful_time;
                        }
                        Ok(_) => {}
                        Err(e) => panic!("{name}: {e}"),
                    }
                }
                panic!("{name}: u = 0.3 for 30 s does not crash")
            };
            let short = crash(&mut initialized(&fmu, &[]).unwrap(), 0.03);
            let long = crash(&mut initialized(&fmu, &[]).unwrap(), 30.0);
            let mut inst = initialized(&fmu, &[]).unwrap();
            assert!(inst.do_step(0.0, 1e300).is_err());
            (short, long, last_error(&inst))
        });
        println!("{name}: crash at {short} s in short steps, {long} s in one");
        assert!(
            (short - long).abs() < 1e-3,
            "{name}: crash at {short} s in short steps, {long} s in one"
        );
        assert!(
            refused.contains(longest) && refused.contains("split it"),
            "{name}: {refused}"
        );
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
    let text = kitefmu_tests::flight::path_csv(&[lap.as_slice(), &lap].concat());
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

/// The FMU's state after `steps` steps of 30 ms, serialized.
fn genuine_state(fmu: &Fmu, steps: usize) -> (Vec<u8>, f64) {
    let mut inst = initialized(fmu, &[]).expect("initialized");
    for k in 0..steps {
        inst.do_step(0.03 * k as f64, 0.03).expect("a genuine step");
    }
    (serialize(&inst), 0.03 * steps as f64)
}

use kitefmu_tests::serialize;

/// Deserializes `bytes` and sets the instance to them; whether both were accepted.
fn restore(inst: &Instance, bytes: &[u8]) -> bool {
    use cosim_master::ffi::*;
    let (api, c) = inst.raw();
    let mut state: fmi2FMUstate = std::ptr::null_mut();
    unsafe {
        let bytes_ptr = bytes.as_ptr() as *const fmi2Byte;
        if (api.fmi2DeSerializeFMUstate)(c, bytes_ptr, bytes.len(), &mut state) != fmi2OK {
            return false;
        }
        let set = (api.fmi2SetFMUstate)(c, state) == fmi2OK;
        let _ = (api.fmi2FreeFMUstate)(c, &mut state);
        set
    }
}

/// Structure-aware state hunting: a genuine serialized state with one 8-byte slot
/// overwritten by a hostile value (NaN, infinities, huge, tiny, negative, counts of 2^40,
/// random bits) and its checksum recomputed, so that only the content checks can refuse
/// it. Each is refused, or set and then stepped 10 times, each step an error, a discard,
/// or finite outputs, and the restored outputs are finite before any step: never
/// non-finite outputs with an OK status, never a hang.
#[test]
fn mutated_states_are_refused_or_step_to_finite_outputs() {
    use kite_core::random::Stream;
    for (name, cases) in [
        ("kite_plant", 400),
        ("kite_plant_dynamic", 300),
        ("kite_controller", 300),
    ] {
        let (refused, stepped) = within(Duration::from_secs(60), move || {
            let fmu = fmu(name);
            let outputs: Vec<u32> = fmu
                .model_description
                .model_variables
                .variables
                .iter()
                .filter(|v| {
                    v.causality == "output"
                        && v.var_type() == Some(cosim_master::model_description::VarType::Real)
                })
                .map(|v| v.value_reference)
                .collect();
            let (genuine, time) = genuine_state(&fmu, 40);
            let payload = genuine.len() - 8;
            let mut rng = Stream::new(11, 0);
            let (mut refused, mut stepped) = (0, 0);
            for case in 0..cases {
                let hostile: u64 = match case % 10 {
                    0 => f64::NAN.to_bits(),
                    1 => f64::INFINITY.to_bits(),
                    2 => f64::NEG_INFINITY.to_bits(),
                    3 => 1e300f64.to_bits(),
                    4 => (-1e300f64).to_bits(),
                    5 => (-25.0f64).to_bits(),
                    6 => 1e-300f64.to_bits(),
                    7 => 1u64 << 40,
                    8 => u64::MAX,
                    _ => {
                        (rng.uniform() * 2f64.powi(53)) as u64
                            ^ ((rng.uniform() * 2f64.powi(53)) as u64) << 11
                    }
                };
                let at = (rng.uniform() * (payload - 8) as f64) as usize;
                let mut bytes = genuine.clone();
                bytes[at..at + 8].copy_from_slice(&hostile.to_le_bytes());
                let checksum =
                    fmi2_cosim::codec::fnv1a64(fmi2_cosim::codec::FNV_OFFSET, &bytes[..payload]);
                bytes[payload..].copy_from_slice(&checksum.to_le_bytes());
                let mut inst =
                    Instance::new(&fmu, "hunted", true, Echo::Nothing).expect("instantiate");
                if !restore(&inst, &bytes) {
                    refused += 1;
                    continue;
                }
                stepped += 1;
                // What the restored state reports, before any step recomputes it.
                let mut values = vec![0.0; outputs.len()];
                if inst.get_real(&outputs, &mut values).is_ok() {
                    assert!(
                        values.iter().all(|x| x.is_finite()),
                        "{name}, case {case}: 0x{hostile:016x} at byte {at}: restored outputs {values:?}"
                    );
                }
                for k in 0..10 {
                    if name == "kite_controller" {
                        let _ = inst.set_real(&[vr(&fmu, "theta"), vr(&fmu, "phi")], &[0.5, 0.05]);
                    }
                    match inst.do_step(time + 0.03 * k as f64, 0.03) {
                        Ok(StepStatus::Ok | StepStatus::Warning) => {
                            let mut values = vec![0.0; outputs.len()];
                            inst.get_real(&outputs, &mut values)
                                .expect("outputs after an OK step");
                            assert!(
                                values.iter().all(|x| x.is_finite()),
                                "{name}, case {case}: 0x{hostile:016x} at byte {at}: non-finite outputs {values:?}"
                            );
                        }
                        _ => break,
                    }
                }
            }
            (refused, stepped)
        });
        println!("{name}: {refused} mutated states refused, {stepped} accepted and stepped");
        assert!(
            refused > 0 && stepped > 0,
            "{name}: {refused} refused, {stepped} stepped"
        );
    }
}
