//! `harness bench`: the cost of a plant step through the FMI boundary, co-simulation
//! throughput, and the flight loop's timing over a pty, measured in one run on this machine.

use cosim_master::error::Result;
use cosim_master::fmu::Fmu;
use cosim_master::instance::{Echo, Instance, StepStatus};
use cosim_master::master::{RunOptions, Simulation};
use cosim_master::realtime::LoopTiming;
use cosim_master::ssp::SystemDef;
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

/// Nanoseconds per `fmi2DoStep` of `h` seconds, over `repeats` batches of `steps` steps,
/// with the Real inputs `inputs` (name, value) set once before the batch. The plant flies
/// with u = 0; the controller samples constant measurements (every block of the controller
/// still runs: observer, LMS, prediction, guidance, steering).
pub fn do_step_ns(
    fmu_path: &Path,
    inputs: &[(&str, f64)],
    h: f64,
    steps: usize,
    repeats: usize,
) -> Result<Spread> {
    let fmu = Fmu::load(fmu_path)?;
    let vrs: Vec<u32> = inputs
        .iter()
        .map(|(name, _)| {
            fmu.model_description
                .require(name, "bench")
                .map(|v| v.value_reference)
        })
        .collect::<Result<_>>()?;
    let values: Vec<f64> = inputs.iter().map(|(_, v)| *v).collect();
    let mut samples = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let mut instance = Instance::new(&fmu, "bench", false, Echo::Nothing)?;
        instance.setup_experiment(0.0, None)?;
        instance.enter_initialization_mode()?;
        instance.set_real(&vrs, &values)?;
        instance.exit_initialization_mode()?;
        let began = Instant::now();
        for k in 0..steps {
            let status = instance.do_step(k as f64 * h, h)?;
            if matches!(status, StepStatus::Discard { .. }) {
                return Err(cosim_master::Error::Usage(
                    "the kite crashed during the benchmark".into(),
                ));
            }
        }
        samples.push(began.elapsed().as_secs_f64() * 1e9 / steps as f64);
    }
    Ok(Spread::of(samples))
}

/// Nanoseconds per controller `fmi2DoStep` in flight: the controller and the plant of
/// `system` (components `controller` and `plant`, their Real and Boolean parameters, the
/// system's Real connections between them and its step) in a Gauss-Seidel loop,
/// controller first; `steps` steps per batch after the first 10 s, over `repeats`
/// batches. Only the controller's `fmi2DoStep` calls are timed. Returns the spread and
/// the step \[s\].
pub fn controller_in_flight_ns(
    system: &Path,
    steps: usize,
    repeats: usize,
) -> Result<(Spread, f64)> {
    let definition = SystemDef::load(system)?;
    let h = definition.step.unwrap_or(0.03);
    let settle = (10.0 / h).ceil() as usize;
    let component = |name: &str| {
        definition
            .components
            .iter()
            .find(|c| c.name == name)
            .ok_or_else(|| {
                cosim_master::Error::Usage(format!("the system has no component {name}"))
            })
    };
    let (plant_def, controller_def) = (component("plant")?, component("controller")?);
    let (plant_fmu, controller_fmu) = (
        Fmu::load(&plant_def.source)?,
        Fmu::load(&controller_def.source)?,
    );
    let vr = |fmu: &Fmu, name: &str| {
        fmu.model_description
            .require(name, "bench")
            .map(|v| v.value_reference)
    };
    // The connections from one component to the other: (outputs, inputs).
    let wiring =
        |from: &str, from_fmu: &Fmu, to: &str, to_fmu: &Fmu| -> Result<(Vec<u32>, Vec<u32>)> {
            let mut wires = (Vec::new(), Vec::new());
            for c in &definition.connections {
                if c.start_element == from && c.end_element == to {
                    wires.0.push(vr(from_fmu, &c.start_connector)?);
                    wires.1.push(vr(to_fmu, &c.end_connector)?);
                }
            }
            Ok(wires)
        };
    let measured = wiring("plant", &plant_fmu, "controller", &controller_fmu)?;
    let commanded = wiring("controller", &controller_fmu, "plant", &plant_fmu)?;
    let mut spreads = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let mut plant = Instance::new(&plant_fmu, "plant", false, Echo::Nothing)?;
        let mut controller = Instance::new(&controller_fmu, "controller", false, Echo::Nothing)?;
        for (instance, fmu, def) in [
            (&mut plant, &plant_fmu, plant_def),
            (&mut controller, &controller_fmu, controller_def),
        ] {
            instance.setup_experiment(0.0, None)?;
            for (name, text) in &def.parameters {
                let vr = vr(fmu, name)?;
                match (text.as_str(), text.parse::<f64>()) {
                    ("true" | "false", _) => instance.set_boolean(&[vr], &[text == "true"])?,
                    (_, Ok(x)) => instance.set_real(&[vr], &[x])?,
                    _ => {
                        return Err(cosim_master::Error::Usage(format!(
                            "{}.{name} = {text}: the bench sets Real and Boolean parameters only",
                            def.name
                        )))
                    }
                }
            }
            instance.enter_initialization_mode()?;
            instance.exit_initialization_mode()?;
        }
        let mut values = (vec![0.0; measured.0.len()], vec![0.0; commanded.0.len()]);
        let mut timed = std::time::Duration::ZERO;
        for k in 0..settle + steps {
            let t = k as f64 * h;
            plant.get_real(&measured.0, &mut values.0)?;
            controller.set_real(&measured.1, &values.0)?;
            let began = Instant::now();
            controller.do_step(t, h)?;
            if k >= settle {
                timed += began.elapsed();
            }
            controller.get_real(&commanded.0, &mut values.1)?;
            plant.set_real(&commanded.1, &values.1)?;
            if matches!(plant.do_step(t, h)?, StepStatus::Discard { .. }) {
                return Err(cosim_master::Error::Usage(format!(
                    "the kite crashed at t = {t} s during the benchmark of {}",
                    system.display()
                )));
            }
        }
        spreads.push(timed.as_secs_f64() * 1e9 / steps.max(1) as f64);
    }
    Ok((Spread::of(spreads), h))
}

/// The closed loop stepped by fmpy (`tests/python/closed_loop.py`, a Python master on
/// fmpy's `FMU2Slave`) against the harness, alternately in the same run: the wall time of
/// the stepping loops \[s\] of each, for `stop` simulated seconds.
pub fn fmpy_closed_loop(
    python: &Path,
    script: &Path,
    system: &Path,
    stop: f64,
    repeats: usize,
) -> Result<(Spread, Spread)> {
    let definition = SystemDef::load(system)?;
    let simulation = Simulation::load(definition.clone())?;
    let dir = tempfile::tempdir().map_err(|e| cosim_master::Error::io(std::env::temp_dir(), e))?;
    let mut args: Vec<String> = Vec::new();
    for name in ["controller", "plant"] {
        let component = definition
            .components
            .iter()
            .find(|c| c.name == name)
            .ok_or_else(|| {
                cosim_master::Error::Usage(format!("the system has no component {name}"))
            })?;
        args.push(component.source.display().to_string());
    }
    args.push(dir.path().join("fmpy.csv").display().to_string());
    args.extend([
        "--stop".into(),
        stop.to_string(),
        "--step".into(),
        "0.03".into(),
    ]);
    for component in &definition.components {
        for (name, value) in &component.parameters {
            args.push(format!("--{}", component.name));
            args.push(format!("{name}={value}"));
        }
    }
    let (mut fmpy, mut ours) = (Vec::new(), Vec::new());
    for _ in 0..repeats.max(1) {
        let output = std::process::Command::new(python)
            .arg(script)
            .args(&args)
            .output()
            .map_err(|e| {
                cosim_master::Error::Usage(format!("cannot run {}: {e}", python.display()))
            })?;
        let stdout = String::from_utf8_lossy(&output.stdout);
        let seconds = stdout
            .split_whitespace()
            .find_map(|w| w.strip_prefix("loop_seconds=")?.parse::<f64>().ok())
            .filter(|_| output.status.success())
            .ok_or_else(|| {
                cosim_master::Error::Usage(format!(
                    "the fmpy master failed: {stdout}{}",
                    String::from_utf8_lossy(&output.stderr)
                ))
            })?;
        fmpy.push(seconds);
        let mut options = RunOptions::new(dir.path().join("harness.csv"));
        options.stop = Some(stop);
        ours.push(simulation.run(&options)?.wall.as_secs_f64());
    }
    Ok((Spread::of(fmpy), Spread::of(ours)))
}

/// Simulated seconds per wall-clock second for `system` run to `stop`, recording every
/// output to a temporary CSV as a normal run does.
pub fn throughput(system: &Path, stop: f64, repeats: usize) -> Result<Spread> {
    let simulation = Simulation::load(SystemDef::load(system)?)?;
    let dir = tempfile::tempdir().map_err(|e| cosim_master::Error::io(std::env::temp_dir(), e))?;
    let mut samples = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let mut options = RunOptions::new(dir.path().join("bench.csv"));
        options.stop = Some(stop);
        let report = simulation.run(&options)?;
        samples.push(report.real_time_factor());
    }
    Ok(Spread::of(samples))
}

/// What [`flight`] measured.
#[derive(Debug, Clone)]
pub struct FlightFigures {
    /// The flight loop's timing.
    pub timing: LoopTiming,
    /// Steps of the flight whose `link_ok` was false (a state or command older than
    /// `stale_after`, 0.05 s).
    pub stale_steps: usize,
    /// Cross-track tracking of the real-time flight from the host's angles (after 10 s, or
    /// a third of a shorter flight).
    pub tracking: Option<kite_analysis::metrics::Metrics>,
    /// The device simulator's ticks during the flight and the fail-safe rounds: run, and
    /// skipped (a machine too busy for a tick), on its clock.
    pub ticks: (usize, usize),
    /// The fail-safe's reaction after the host's last command, on the device's clock \[s\].
    pub reaction: Spread,
    /// The wall time from a fault (stall, deaf, disconnect) to the adapter's fmi2Error \[s\].
    pub losses: Vec<(&'static str, Spread)>,
    /// Alternating flights of the same length without and with the live monitor and one
    /// page reading its events (the first without is [`FlightFigures::timing`]).
    pub monitor_pairs: Vec<(LoopTiming, LoopTiming)>,
}

/// The flight loop at 33 Hz over a pty: `harness/systems/fly.ssd` against the device
/// simulator for `seconds` of wall-clock time (its timing, its stale steps, its tracking,
/// the device's ticks), the fail-safe's reaction time measured from the last command
/// `repeats` times (the host goes silent after 0.3 s of u = 0.4; the time until the device
/// reports fail-safe with u_applied = 0 and the motor within 0.02 of neutral, on the
/// device's clock), and `repeats` times each, the wall time from a device that stalls,
/// stops reading commands (link_timeout 0.5 s) or hangs up to the adapter's fmi2Error;
/// and `pairs` alternating flights without and with the live monitor and a page.
pub fn flight(seconds: f64, repeats: usize, pairs: usize) -> Result<FlightFigures> {
    use kite_device_sim::{DeviceSim, SimOptions};
    let dir = tempfile::tempdir().map_err(|e| cosim_master::Error::io(std::env::temp_dir(), e))?;
    let sim_error = |e: kite_device_sim::DeviceSimError| cosim_master::Error::Usage(e.to_string());
    let device_log = dir.path().join("device.csv");
    let mut sim_options = SimOptions::new(dir.path().join("station"));
    sim_options.verbose = false;
    sim_options.log = Some(device_log.clone());
    let sim = DeviceSim::start(sim_options.clone()).map_err(sim_error)?;
    let port = sim.link().display().to_string();
    let simulation = Simulation::load(SystemDef::load(crate::fly_system())?)?;
    let flight_log = dir.path().join("fly.csv");
    let mut options = RunOptions::new(&flight_log);
    // Whole controller samples only: the controller refuses a last step shorter than Ts.
    options.stop = Some((seconds / 0.03).round().max(1.0) * 0.03);
    options.real_time = true;
    options.params = vec![cosim_master::master::ParamOverride::parse(&format!(
        "hardware.port={port}"
    ))?];
    let timing_of = |options: &RunOptions| -> Result<LoopTiming> {
        let report = simulation.run(options)?;
        if report.outcome != cosim_master::Outcome::Completed {
            return Err(cosim_master::Error::Usage(format!(
                "the benchmark flight did not complete: {}",
                report.outcome
            )));
        }
        report
            .timing
            .ok_or_else(|| cosim_master::Error::Usage("a paced run without timing".into()))
    };
    let timing = timing_of(&options)?;
    let table = cosim_master::record::Table::read(&flight_log)?;
    let stale_steps = table
        .column("hardware.link_ok")
        .map_or(0, |ok| ok.iter().filter(|&&x| x != 1.0).count());
    let tracking = match kite_analysis::metrics::path_of(&simulation, &options.params) {
        Some(path) => {
            // 10 s of settling, less for a short flight.
            let evaluate = kite_analysis::metrics::EvaluateOptions {
                plant: "hardware".into(),
                settle: (options.stop.unwrap_or(seconds) / 3.0).min(10.0),
                ..Default::default()
            };
            kite_analysis::metrics::evaluate(&table, &path?, &evaluate).ok()
        }
        None => None,
    };

    let monitored_flight = || -> Result<LoopTiming> {
        let mut options = options.clone();
        options.output = Some(dir.path().join("monitored.csv"));
        let monitor = crate::monitor::Monitor::watch(
            &simulation,
            "hardware",
            &mut options,
            &crate::monitor::MonitorOptions {
                addr: "127.0.0.1:0".into(),
                token: None,
            },
        )?;
        let page = page_reading_events(monitor.local_addr())?;
        let timing = timing_of(&options)?;
        drop(monitor);
        let events = page.join().unwrap_or(0);
        if events == 0 {
            return Err(cosim_master::Error::Usage(
                "the monitored flight's page read no events".into(),
            ));
        }
        Ok(timing)
    };
    // Alternately, so that the machine's drift falls on both alike.
    let mut monitor_pairs = Vec::with_capacity(pairs.max(1));
    for k in 0..pairs.max(1) {
        let without = if k == 0 {
            timing.clone()
        } else {
            timing_of(&options)?
        };
        monitor_pairs.push((without, monitored_flight()?));
    }

    let fmu = Fmu::load(crate::package::default_workspace().join("target/fmu/kite_hardware.fmu"))?;
    let var = |name: &str| {
        fmu.model_description
            .require(name, "bench")
            .map(|v| v.value_reference)
    };
    let (port_vr, u_vr) = (var("port")?, var("u")?);
    let connect = |port: &str| -> Result<Instance> {
        let mut instance = Instance::new(&fmu, "bench", false, Echo::Nothing)?;
        instance.set_string(port_vr, port)?;
        instance.setup_experiment(0.0, None)?;
        instance.enter_initialization_mode()?;
        instance.exit_initialization_mode()?;
        for k in 0..10 {
            instance.set_real(&[u_vr], &[0.4])?;
            instance.do_step(f64::from(k) * 0.03, 0.03)?;
        }
        Ok(instance)
    };
    let mut reactions = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let instance = connect(&port)?;
        let neutral = sim
            .wait_until(std::time::Duration::from_secs(2), |s| {
                s.failsafe && s.u_applied == 0.0 && s.motor_position.abs() < 0.02
            })
            .map_err(|s| {
                cosim_master::Error::Usage(format!(
                    "the device did not reach fail-safe neutral within 2 s: {s:?}"
                ))
            })?;
        let last = neutral.last_command_time.unwrap_or(neutral.time);
        reactions.push(neutral.time - last);
        // Dropping the instance frees it: the port is released for the next round.
        drop(instance);
    }
    sim.stop().map_err(sim_error)?;
    let device = cosim_master::record::Table::read(&device_log)?;
    let time = device.column("time").unwrap_or_default();
    let skipped = time
        .windows(2)
        .map(|w| (((w[1] - w[0]) / 0.01).round() as usize).saturating_sub(1))
        .sum();

    let mut losses = Vec::new();
    for fault in ["stall", "deaf", "disconnect"] {
        let mut samples = Vec::with_capacity(repeats);
        for _ in 0..repeats.max(1) {
            let mut options = sim_options.clone();
            options.log = None;
            let sim = DeviceSim::start(options).map_err(sim_error)?;
            let port = sim.link().display().to_string();
            let mut instance = connect(&port)?;
            sim.set_fault(fault.parse().map_err(|e: kite_device_sim::FaultError| {
                cosim_master::Error::Usage(e.to_string())
            })?)
            .map_err(sim_error)?;
            let began = Instant::now();
            let mut t = 0.3;
            while instance.do_step(t, 0.03).is_ok() {
                t += 0.03;
                if began.elapsed().as_secs_f64() > 10.0 {
                    return Err(cosim_master::Error::Usage(format!(
                        "{fault}: the adapter did not fail within 10 s"
                    )));
                }
            }
            samples.push(began.elapsed().as_secs_f64());
            drop(instance);
            sim.stop().map_err(sim_error)?;
        }
        losses.push((fault, Spread::of(samples)));
    }
    Ok(FlightFigures {
        timing,
        stale_steps,
        tracking,
        ticks: (time.len(), skipped),
        reaction: Spread::of(reactions),
        losses,
        monitor_pairs,
    })
}

/// A client of the monitor's event stream that reads every event, as an open page does;
/// the thread returns the events read when the stream ends.
fn page_reading_events(addr: std::net::SocketAddr) -> Result<std::thread::JoinHandle<usize>> {
    use std::io::{BufRead, Write};
    let mut stream = std::net::TcpStream::connect(addr)
        .map_err(|e| cosim_master::Error::Usage(format!("the monitor at {addr}: {e}")))?;
    write!(stream, "GET /events HTTP/1.1\r\nHost: {addr}\r\n\r\n")
        .map_err(|e| cosim_master::Error::Usage(format!("the monitor at {addr}: {e}")))?;
    Ok(std::thread::spawn(move || {
        std::io::BufReader::new(stream)
            .lines()
            .map_while(std::result::Result::ok)
            .filter(|line| line.starts_with("data: "))
            .count()
    }))
}

/// This machine's cost of the operations [`kite_core::operations`] counts, each the best
/// of three batches \[ns\]: an arithmetic operation among independent multiply-adds (the
/// throughput a perfectly scheduled sample would reach; divisions and square roots are
/// dearer, so the floor is a lower bound), a `sin_cos` call, an `atan2` call (for every
/// other elementary function) and a `floor` call.
#[derive(Debug, Clone, Copy)]
pub struct OperationCosts {
    pub arithmetic: f64,
    pub sin_cos: f64,
    pub elementary: f64,
    pub floor: f64,
}

impl OperationCosts {
    /// Measures them.
    pub fn measure() -> Self {
        use std::hint::black_box;
        let angles: Vec<f64> = (0..1024)
            .map(|i| -3.0 + 6.0 * f64::from(i) / 1024.0)
            .collect();
        let rounds = 2000;
        let arithmetic = best_of_three(|| {
            let (x, y) = (black_box(1.000_000_1), black_box(1e-9));
            let mut sums = [0.0f64; 8];
            let iterations = 4_000_000;
            let began = Instant::now();
            for _ in 0..iterations {
                for s in &mut sums {
                    *s = *s * x + y;
                }
            }
            black_box(sums);
            began.elapsed().as_nanos() as f64 / (iterations * 8 * 2) as f64
        });
        let sin_cos = ns_per_call(&angles, rounds, |a| {
            let (s, c) = kite_core::trig::sin_cos(a);
            s + c
        });
        let elementary = ns_per_call(&angles, rounds, |a| kite_core::trig::atan2(a, 1.5));
        let floor = ns_per_call(&angles, rounds, |a| (a * 7.3).floor());
        OperationCosts {
            arithmetic,
            sin_cos,
            elementary,
            floor,
        }
    }

    /// What `operations` cost at these rates \[ns\].
    pub fn of(&self, operations: &kite_core::operations::Operations) -> f64 {
        operations.arithmetic * self.arithmetic
            + operations.sin_cos * self.sin_cos
            + operations.elementary * self.elementary
            + operations.floor * self.floor
    }
}

/// Nanoseconds per call of `f` over `angles`, `rounds` times over, its results summed (the
/// best of three batches).
fn ns_per_call(angles: &[f64], rounds: usize, f: impl Fn(f64) -> f64) -> f64 {
    use std::hint::black_box;
    let calls = (rounds * angles.len()) as f64;
    best_of_three(|| {
        let began = Instant::now();
        let mut sum = 0.0;
        for _ in 0..rounds {
            for a in black_box(angles) {
                sum += f(*a);
            }
        }
        black_box(sum);
        began.elapsed().as_nanos() as f64 / calls
    })
}

/// The least of three runs of `batch`.
fn best_of_three(batch: impl Fn() -> f64) -> f64 {
    (0..3).map(|_| batch()).fold(f64::INFINITY, f64::min)
}

/// The operations of a sample of the default controller in flight: the kite-core loop of
/// the default closed loop (delay 0.18 s, the built-in eight) at 10 s, as
/// [`controller_in_flight_ns`] measures it through the FMI boundary.
pub fn controller_operations_in_flight() -> kite_core::operations::Operations {
    use kite_core::controller::{Controller, ControllerConfig};
    use kite_core::path::{FigureEight, Path};
    use kite_core::plant::Plant;
    let config = ControllerConfig::default();
    let ts = config.ts;
    let path = Path::figure_eight(&FigureEight::default()).expect("the built-in eight");
    let start = path.engaged_state(0.0, config.model.e);
    let mut plant = Plant::new(config.model, 0.18, 10, start, 0.0, 0.0);
    let mut controller = Controller::new(config, path).expect("the default configuration");
    for k in 0..333 {
        let u = controller.step(&plant.outputs().measurement()).u;
        plant.advance(k as f64 * ts, ts, u);
    }
    kite_core::operations::controller_sample(&controller)
}
