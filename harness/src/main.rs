//! The `harness` command line: argument handling and wiring only; the work is in the
//! library.

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use cosim_master::master::{InputOverride, ParamOverride};
use cosim_master::realtime::LoopTiming;
use cosim_master::record::Table;
use cosim_master::{Algorithm, Outcome, RunOptions, RunReport, Simulation, SystemDef};
use harness::package::{package_workspace, PackageOptions};
use kite_analysis::metrics::{self, EvaluateOptions, Metrics};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "harness",
    version,
    about = "Co-simulation master for the kitefmu FMI 2.0 FMUs",
    long_about = "Co-simulation master for the kitefmu FMI 2.0 FMUs.\n\n\
        Without a command it packages the workspace's FMUs and flies the default system \
        (harness/systems/closed_loop.ssd: the controller flying the kite, 60 s at tau = 0.18 s), \
        writing target/results/closed_loop.csv and printing the path-following metrics.",
    after_help = "Examples:\n  \
        harness package\n  \
        harness simulate harness/systems/open_loop.ssd --stop 20 --input plant.u=sine:0.05:0.2 -o run.csv\n  \
        harness simulate --param plant.tau=0.3 --param plant.psi0=0.5\n  \
        harness bench\n\n\
        Exit status: 0 when the run completed, 2 when an FMU discarded a step (a kite crash), 1 on any error."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Build every FMU crate in release mode and write target/fmu/<modelIdentifier>.fmu,
    /// then pack every harness/systems/<system>.ssd into target/ssp/<system>.ssp.
    Package {
        /// Also rewrite modelDescription/<modelIdentifier>.xml and docs/fmu/<modelIdentifier>.html
        /// from the built FMUs.
        #[arg(long)]
        write_model_descriptions: bool,
        /// Print cargo's output.
        #[arg(long)]
        verbose: bool,
        /// Link against this machine's glibc even where cargo-zigbuild is found (by default
        /// the libraries need glibc 2.17 only).
        #[arg(long)]
        native: bool,
        /// Ship FILE in the FMU's resources/ folder (repeatable), e.g.
        /// kite_controller=paths/lap.csv; the controller then finds path_file = lap.csv
        /// there, in any tool and working directory.
        #[arg(long, value_name = "ID=FILE")]
        resource: Vec<String>,
    },
    /// Simulate an SSP system (.ssd or .ssp) and write a CSV of every output.
    Simulate(SimulateArgs),
    /// Fly a system at wall-clock pace (default harness/systems/fly.ssd: the controller and
    /// the hardware adapter) and report the loop's timing; Ctrl-C ends it with neutral
    /// steering and a complete log. Rehearse with `harness device-sim --link PATH` and
    /// `--param hardware.port=PATH`.
    Fly(SimulateArgs),
    /// Path-following metrics of a result CSV: cross-track error, laps, lowest elevation.
    Evaluate {
        /// The result CSV (from `simulate`).
        result: PathBuf,
        /// The system that made it, for the desired path (default: the closed loop).
        #[arg(long)]
        system: Option<PathBuf>,
        /// The overrides the run used, for the path parameters: component.variable=value.
        #[arg(long = "param", value_name = "COMPONENT.VARIABLE=VALUE")]
        params: Vec<String>,
        /// Seconds at the start that the cross-track statistics leave out.
        #[arg(long, default_value_t = 10.0)]
        settle: f64,
    },
    /// Draw a result: trajectory on the wind window, gamma, prediction, LMS error (PNG and SVG).
    Plot {
        /// The result CSV (from `simulate`).
        result: PathBuf,
        /// The system that made it, for the desired path (default: the closed loop).
        #[arg(long)]
        system: Option<PathBuf>,
        /// The overrides the run used, for the path parameters: component.variable=value.
        #[arg(long = "param", value_name = "COMPONENT.VARIABLE=VALUE")]
        params: Vec<String>,
        /// Other results whose LMS errors are drawn beside this one's (e.g. the same flight
        /// with l_lms = 1, like the paper's Fig. 5); labelled by file name.
        #[arg(long)]
        compare: Vec<PathBuf>,
        /// The folder to write the pictures to.
        #[arg(short, long, default_value = "plots")]
        output: PathBuf,
    },
    /// Run a system over a parameter grid and many seeds, in parallel; one summary row per run.
    Sweep(SweepArgs),
    /// Merge the summaries of a sweep's shards (`sweep --shard I/N`) into the one summary
    /// a single sweep writes, with its statistics; lists the runs missing (exit status 1).
    SweepMerge {
        /// The shards' summaries.
        #[arg(required = true)]
        summaries: Vec<PathBuf>,
        /// The merged summary CSV.
        #[arg(short, long, default_value = "sweep.csv")]
        output: PathBuf,
    },
    /// Estimate the delay N_d and the gain g_bar = w_bar g from a log (Eq. 17).
    Identify(IdentifyArgs),
    /// Simulate the ground station (steering motor, encoders, kite) on a pseudo-terminal
    /// linked at --link, for rehearsing the hardware adapter; serves until Ctrl-C. Fault
    /// lines on stdin (noise=200, stall@5+1, clear, ...) apply at once.
    DeviceSim(DeviceSimArgs),
    /// Measure fmi2DoStep costs, harness throughput, and the closed loop under fmpy.
    Bench(BenchArgs),
}

/// What `harness bench` measures, and how long.
#[derive(Args)]
struct BenchArgs {
    /// Steps per measured batch.
    #[arg(long, default_value_t = 200_000)]
    steps: usize,
    /// Batches (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Packages the FMUs first (skip with --no-package if they are up to date).
    #[arg(long)]
    no_package: bool,
    /// The Python with fmpy for the fmpy comparison (default: .venv/bin/python).
    #[arg(long)]
    python: Option<PathBuf>,
    /// Wall-clock seconds of the flight-loop benchmark over a pty (0: skip it).
    #[arg(long, default_value_t = 30.0)]
    flight_seconds: f64,
    /// Pairs of flights without and with the live monitor (alternating, each of
    /// --flight-seconds).
    #[arg(long, default_value_t = 2)]
    flight_pairs: usize,
}

#[derive(Args)]
struct DeviceSimArgs {
    /// The symbolic link to the pty's slave that the host opens (an existing link is
    /// replaced, a file never).
    #[arg(long)]
    link: PathBuf,
    /// State frames per second.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Seconds without a command after which the device latches the fail-safe.
    #[arg(long, default_value_t = 0.2)]
    watchdog: f64,
    /// Largest rate of change of the applied u [1/s].
    #[arg(long, default_value_t = 10.0)]
    slew_rate: f64,
    /// Time constant of the steering motor [s].
    #[arg(long, default_value_t = 0.01)]
    motor_lag: f64,
    /// The kite's own input delay [s].
    #[arg(long, default_value_t = 0.16)]
    kite_tau: f64,
    /// Wind speed [m/s].
    #[arg(long, default_value_t = 7.0)]
    wind: f64,
    /// Turbulence intensity of the wind (0.1 = 10 %).
    #[arg(long, default_value_t = 0.0)]
    turbulence: f64,
    /// Standard deviation of the encoders' noise [rad].
    #[arg(long, default_value_t = 0.0)]
    encoder_noise: f64,
    /// Encoder mounting: angle_1 = SIGN_1 theta + OFFSET_1 (the host's calibration
    /// undoes it: theta = (angle_1 - offset_1) sign_1).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    encoder_sign_1: f64,
    /// See --encoder-sign-1 [rad].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    encoder_offset_1: f64,
    /// Encoder mounting: angle_2 = SIGN_2 phi + OFFSET_2.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    encoder_sign_2: f64,
    /// See --encoder-sign-2 [rad].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    encoder_offset_2: f64,
    /// The identifier the device answers a Hello with.
    #[arg(long, default_value_t = 1)]
    device_id: u32,
    /// A CSV of the device's truth (u applied, motor, true kite position), one row per tick.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Seed of the faults' and the wind's random numbers.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A fault from the start (repeatable): noise=BYTES_PER_S, drop=FRACTION,
    /// corrupt=FRACTION, latency=S, stall, disconnect, encoder-fault, version=N, replay,
    /// deaf, implausible, hello-seq=N, each with an optional @START (seconds into every
    /// session) and +DURATION.
    #[arg(long = "fault", value_name = "SPEC")]
    faults: Vec<String>,
}

#[derive(Args)]
struct SimulateArgs {
    /// The system structure file (.ssd); default: harness/systems/closed_loop.ssd.
    system: Option<PathBuf>,
    /// Start time [s] (default: the system's DefaultExperiment, else 0).
    #[arg(long)]
    start: Option<f64>,
    /// Stop time [s] (default: the system's DefaultExperiment, else the first FMU's).
    #[arg(long)]
    stop: Option<f64>,
    /// Communication step [s] (default: the system's fixed step, else the smallest
    /// stepSize of the FMUs).
    #[arg(long)]
    step: Option<f64>,
    /// The CSV to write (default: <system name>.csv).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Set a parameter or start value: component.variable=value (repeatable).
    #[arg(long = "param", value_name = "COMPONENT.VARIABLE=VALUE")]
    params: Vec<String>,
    /// Drive an unconnected Real input (repeatable). SIGNAL is one of:
    /// const:V | step:T:BEFORE:AFTER | sine:AMPLITUDE:FREQUENCY_HZ[:OFFSET[:PHASE]] | csv:FILE
    #[arg(long = "input", value_name = "COMPONENT.VARIABLE=SIGNAL")]
    inputs: Vec<String>,
    /// Jacobi instead of Gauss-Seidel: every component sees the previous outputs.
    #[arg(long)]
    jacobi: bool,
    /// Record only these outputs (comma-separated component.variable).
    #[arg(long, value_delimiter = ',')]
    record: Option<Vec<String>>,
    /// Turn on the FMUs' debug logging and print their messages.
    #[arg(long)]
    debug_logging: bool,
    /// Pace the steps to the wall clock and report the loop's timing (always on for `fly`).
    #[arg(long)]
    real_time: bool,
    /// Serve a live page of the flight at ADDR (HOST:PORT, or a port on 127.0.0.1;
    /// default 127.0.0.1:8080; port 0 picks one): the wind window, the command, the link,
    /// the loop's timing, and a neutral control (needs --real-time with `simulate`).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = harness::monitor::DEFAULT_ADDR)]
    monitor: Option<String>,
    /// The token every control request of the page must carry; required when --monitor
    /// binds beyond loopback (from the environment, it stays out of the process list).
    /// Open the page as http://HOST:PORT/#token=TOKEN.
    #[arg(
        long,
        value_name = "TOKEN",
        env = "KITEFMU_MONITOR_TOKEN",
        hide_env_values = true
    )]
    monitor_token: Option<String>,
    /// `--monitor-token` was typed (not taken from the environment).
    #[arg(skip)]
    monitor_token_typed: bool,
}

/// A run's report and, for a system with the controller, its path-following metrics.
struct Simulated {
    report: RunReport,
    metrics: Option<cosim_master::Result<Metrics>>,
}

#[derive(Args)]
struct SweepArgs {
    /// The system (default: the closed loop).
    system: Option<PathBuf>,
    /// Seeds, FIRST..LAST inclusive (a sweep too large for one machine: --shard).
    #[arg(long, default_value = "1..10")]
    seeds: String,
    /// The parameter each seed is given.
    #[arg(long, default_value = "plant.seed")]
    seed_param: String,
    /// A swept parameter: component.variable=v1,v2,... (repeatable; runs are the product).
    #[arg(long = "grid", value_name = "COMPONENT.VARIABLE=V1,V2,...")]
    grid: Vec<String>,
    /// A fixed override of every run: component.variable=value (repeatable).
    #[arg(long = "param", value_name = "COMPONENT.VARIABLE=VALUE")]
    params: Vec<String>,
    /// Stop time [s] (default: the system's).
    #[arg(long)]
    stop: Option<f64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Seconds the cross-track statistics leave out.
    #[arg(long, default_value_t = 10.0)]
    settle: f64,
    /// The summary CSV, one row per run (with --shard: the shard's summary, resumed if it
    /// holds runs of this shard already).
    #[arg(short, long, default_value = "sweep.csv")]
    output: PathBuf,
    /// Run only shard I of N of the run list (`auto`: the Slurm array task's); merge the
    /// shards' summaries with `sweep-merge`.
    #[arg(long, value_name = "I/N|auto")]
    shard: Option<String>,
    /// Write a script that submits the sweep to Slurm (a job array of --shards shards and
    /// a merge job after them; `bash FILE`) instead of running it.
    #[arg(long, value_name = "FILE")]
    slurm_script: Option<PathBuf>,
    /// With --slurm-script: the shards (the array's tasks).
    #[arg(long, default_value_t = 4)]
    shards: usize,
    /// With --slurm-script: cores per task (each shard's threads).
    #[arg(long, default_value_t = 2)]
    cpus_per_task: usize,
    /// With --slurm-script: each job's time limit (sbatch --time).
    #[arg(long)]
    time: Option<String>,
    /// With --slurm-script: the partition (sbatch --partition).
    #[arg(long)]
    partition: Option<String>,
    /// With --slurm-script: a further sbatch option for every job, e.g. --sbatch=--mem=2G
    /// (repeatable).
    #[arg(long = "sbatch", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch: Vec<String>,
}

/// `sweep --slurm-script FILE`: the submit script, with absolute paths.
fn write_slurm_script(
    args: &SweepArgs,
    system: &std::path::Path,
    options: &kite_analysis::sweep::SweepOptions,
    script: &std::path::Path,
) -> Result<ExitCode, cosim_master::Error> {
    if args.shards == 0 || args.cpus_per_task == 0 {
        return Err(cosim_master::Error::Usage(
            "--shards and --cpus-per-task must be at least 1".into(),
        ));
    }
    let absolute =
        |p: &std::path::Path| std::path::absolute(p).map_err(|e| cosim_master::Error::io(p, e));
    let system = absolute(system)?;
    let id = kite_analysis::sweep::sweep_id(&system, options)?;
    let mut sweep_args = vec![
        system.display().to_string(),
        "--seeds".to_string(),
        args.seeds.clone(),
        "--seed-param".to_string(),
        args.seed_param.clone(),
        "--settle".to_string(),
        args.settle.to_string(),
    ];
    for grid in &args.grid {
        sweep_args.extend(["--grid".to_string(), grid.clone()]);
    }
    for param in &args.params {
        sweep_args.extend(["--param".to_string(), param.clone()]);
    }
    if let Some(stop) = args.stop {
        sweep_args.extend(["--stop".to_string(), stop.to_string()]);
    }
    let harness = std::env::current_exe().map_err(|e| cosim_master::Error::io("harness", e))?;
    let workdir = std::env::current_dir().map_err(|e| cosim_master::Error::io(".", e))?;
    let text = harness::slurm::submit_script(
        &harness,
        &workdir,
        &sweep_args,
        &absolute(&args.output)?,
        &id,
        &harness::slurm::SlurmOptions {
            shards: args.shards,
            cpus_per_task: args.cpus_per_task,
            time: args.time.clone(),
            partition: args.partition.clone(),
            extra: args.sbatch.clone(),
        },
    );
    std::fs::write(script, text).map_err(|e| cosim_master::Error::io(script, e))?;
    println!(
        "wrote {}: `bash {}` submits sweep {id} as {} shards and their merge into {}",
        script.display(),
        script.display(),
        args.shards,
        args.output.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[derive(Args)]
struct IdentifyArgs {
    /// The log: a result CSV of `simulate` (or any CSV with the named columns).
    log: PathBuf,
    /// The time column.
    #[arg(long, default_value = "time")]
    time: String,
    /// The input column.
    #[arg(long, default_value = "controller.u")]
    u: String,
    /// The input column holds the input applied from each row's time on (an input table,
    /// `plant.u_delayed`), not, as a recorded controller output, over the step before it.
    #[arg(long)]
    u_applied_from_row: bool,
    /// The theta column.
    #[arg(long, default_value = "plant.theta")]
    theta: String,
    /// The phi column.
    #[arg(long, default_value = "plant.phi")]
    phi: String,
    /// The psi column (used without a psi_dot column).
    #[arg(long, default_value = "plant.psi")]
    psi: String,
    /// The measured psi_dot column, used when the log has it.
    #[arg(long, default_value = "plant.psi_dot")]
    psi_dot: String,
    /// Ignore any psi_dot column: turn rates from finite differences of psi.
    #[arg(long)]
    no_psi_dot: bool,
    /// The largest candidate delay [samples].
    #[arg(long, default_value_t = 20)]
    n_max: usize,
    /// Wind speed w [m/s], with --glide-ratio: also fit the gain g = g_bar / w_bar.
    #[arg(long, requires = "glide_ratio")]
    wind: Option<f64>,
    /// Glide ratio E, with --wind.
    #[arg(long, requires = "wind")]
    glide_ratio: Option<f64>,
}

fn simulate(
    args: SimulateArgs,
    default_output: Option<PathBuf>,
) -> cosim_master::Result<Simulated> {
    if args.monitor.is_none() && args.monitor_token_typed {
        return Err(cosim_master::Error::Usage(
            "--monitor-token goes with --monitor".into(),
        ));
    }
    let path = args.system.unwrap_or_else(harness::default_system);
    let system = SystemDef::load(&path)?;
    let output = args
        .output
        .or(default_output)
        .unwrap_or_else(|| PathBuf::from(format!("{}.csv", system.name)));
    let mut options = RunOptions::new(output);
    options.start = args.start;
    options.stop = args.stop;
    options.step = args.step;
    options.algorithm = if args.jacobi {
        Algorithm::Jacobi
    } else {
        Algorithm::GaussSeidel
    };
    options.params = args
        .params
        .iter()
        .map(|p| ParamOverride::parse(p))
        .collect::<Result<_, _>>()?;
    options.inputs = args
        .inputs
        .iter()
        .map(|i| InputOverride::parse(i))
        .collect::<Result<_, _>>()?;
    options.record = args.record;
    // The metrics read a few columns: kept in memory, not read back from the CSV.
    options.keep = ["plant", "hardware"]
        .into_iter()
        .flat_map(|kite| {
            EvaluateOptions {
                plant: kite.to_string(),
                ..EvaluateOptions::default()
            }
            .columns()
        })
        .collect();
    // Both kites name the same controller column.
    options.keep.sort();
    options.keep.dedup();
    options.debug_logging = args.debug_logging;
    options.progress = std::io::stderr().is_terminal() && !args.real_time;
    if args.real_time {
        options.real_time = true;
        let interrupt = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&interrupt);
        ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
            .map_err(|e| cosim_master::Error::Usage(format!("cannot catch Ctrl-C: {e}")))?;
        options.interrupt = Some(interrupt);
    }
    let simulation = Simulation::load(system)?;
    // The kite's position comes from the plant, or in flight from the hardware adapter.
    let kite = ["plant", "hardware"].into_iter().find(|name| {
        simulation
            .system()
            .components
            .iter()
            .any(|c| c.name == *name)
    });
    // Kept until the run's end: dropping it stops the page.
    let _monitor = match &args.monitor {
        Some(addr) => {
            let kite = kite.ok_or_else(|| {
                cosim_master::Error::Usage(
                    "--monitor: the system has no plant or hardware component".into(),
                )
            })?;
            let monitor = harness::monitor::Monitor::watch(
                &simulation,
                kite,
                &mut options,
                &harness::monitor::MonitorOptions {
                    addr: addr.clone(),
                    token: args.monitor_token.clone(),
                },
            )?;
            if monitor.token_required() {
                eprintln!(
                    "monitor: page at {} (to control, open {}#token=<your token>)",
                    monitor.url(),
                    monitor.url()
                );
            } else {
                eprintln!("monitor: page at {}", monitor.url());
            }
            Some(monitor)
        }
        None => None,
    };
    // The desired path (milliseconds to build) is built while the run goes on, on another
    // core; after it for a real-time run, which nothing may delay.
    let path_of = || kite.and_then(|_| metrics::path_of(&simulation, &options.params));
    let (report, path) = if options.real_time {
        let report = simulation.run(&options)?;
        (report, path_of())
    } else {
        std::thread::scope(|scope| {
            let path = scope.spawn(path_of);
            let report = simulation.run(&options);
            let path = path
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            report.map(|report| (report, path))
        })?
    };
    let metrics = kite.zip(path).map(|(kite, path)| {
        let evaluate = EvaluateOptions {
            plant: kite.to_string(),
            ..EvaluateOptions::default()
        };
        metrics::evaluate(&report.kept, &path?, &evaluate)
    });
    Ok(Simulated { report, metrics })
}

fn print_simulated(run: &Simulated) {
    print_report(&run.report);
    match &run.metrics {
        Some(Ok(m)) => println!("{m}"),
        Some(Err(e)) => println!("metrics: {e}"),
        None => {}
    }
}

/// The desired path that the controller of `system` (default: the closed loop) flies with
/// the `--param` overrides `params`; `None` for a system without the controller.
fn desired_path(
    system: Option<PathBuf>,
    params: &[String],
) -> cosim_master::Result<Option<kite_core::path::Path>> {
    let simulation = Simulation::load(SystemDef::load(
        system.unwrap_or_else(harness::default_system),
    )?)?;
    let overrides = params
        .iter()
        .map(|p| ParamOverride::parse(p))
        .collect::<Result<Vec<_>, _>>()?;
    metrics::path_of(&simulation, &overrides).transpose()
}

fn print_report(report: &RunReport) {
    println!(
        "system {}: {} steps of {} s from {} s to {} s in {:.3} s wall ({:.0}x real time)",
        report.system,
        report.steps,
        report.step,
        report.start,
        report.end_time,
        report.wall.as_secs_f64(),
        report.real_time_factor()
    );
    println!("outcome: {}", report.outcome);
    if let Some(timing) = &report.timing {
        println!("{timing}");
    }
    if let Some(output) = &report.output {
        if report.timing.is_some() {
            println!(
                "wrote {} (per-step lateness and work)",
                cosim_master::master::timing_path(output).display()
            );
        }
        println!(
            "wrote {} ({} columns)",
            output.display(),
            report.columns.len() + 1
        );
    }
    let finals: Vec<String> = report
        .columns
        .iter()
        .zip(&report.last_row)
        .take(12)
        .map(|(c, v)| format!("{c} = {v:.6}"))
        .collect();
    println!("final values: {}", finals.join(", "));
}

fn exit_code(report: &RunReport) -> ExitCode {
    match report.outcome {
        Outcome::Completed => ExitCode::SUCCESS,
        Outcome::Discarded { .. } => ExitCode::from(2),
        Outcome::Failed { .. } => ExitCode::FAILURE,
        // Stopping a flight by hand is its normal end.
        Outcome::Interrupted { .. } => ExitCode::SUCCESS,
    }
}

fn package(
    write_model_descriptions: bool,
    verbose: bool,
    native: bool,
    resources: &[String],
) -> cosim_master::Result<()> {
    let mut options = PackageOptions::for_this_workspace();
    for item in resources {
        let (id, file) = item.split_once('=').ok_or_else(|| {
            cosim_master::Error::Usage(format!("--resource {item}: expected ID=FILE"))
        })?;
        options
            .resources
            .push((id.to_string(), PathBuf::from(file)));
    }
    options.write_model_descriptions = write_model_descriptions;
    options.native = native;
    options.verbose = verbose;
    let packages = package_workspace(&options)?;
    for fmu in &packages.fmus {
        eprintln!(
            "packaged {} -> {}",
            fmu.model_identifier,
            fmu.path.display()
        );
    }
    for fmu in &packages.fmus3 {
        eprintln!(
            "packaged {} (FMI 3.0) -> {}",
            fmu.model_identifier,
            fmu.path.display()
        );
    }
    for system in &packages.systems {
        eprintln!("packed {}", system.display());
    }
    Ok(())
}

fn bench(args: BenchArgs) -> cosim_master::Result<()> {
    let BenchArgs {
        steps,
        repeats,
        no_package,
        python,
        flight_seconds,
        flight_pairs,
    } = args;
    if !no_package {
        package(false, false, false, &[])?;
    }
    if flight_seconds > 0.0 {
        // First, while the machine is otherwise idle: this measures wall-clock timing.
        let figures = harness::bench::flight(flight_seconds, repeats, flight_pairs)?;
        println!(
            "flight loop (fly.ssd over a pty to the device simulator, 33 Hz, {flight_seconds} s): {}; {} steps with link_ok false (stale_after 0.05 s)",
            figures.timing, figures.stale_steps
        );
        let pairs = &figures.monitor_pairs;
        for (k, (without, with)) in pairs.iter().enumerate() {
            println!(
                "flight pair {}: without the monitor jitter p50 {:.3} ms, p99 {:.3} ms, {} overruns; with the monitor and one page reading its events p50 {:.3} ms, p99 {:.3} ms, {} overruns",
                k + 1,
                without.jitter_p50 * 1e3,
                without.jitter_p99 * 1e3,
                without.overruns,
                with.jitter_p50 * 1e3,
                with.jitter_p99 * 1e3,
                with.overruns
            );
        }
        let mean = |of: &dyn Fn(&(LoopTiming, LoopTiming)) -> f64| {
            pairs.iter().map(of).sum::<f64>() / pairs.len().max(1) as f64
        };
        let (p50_without, p50_with) = (mean(&|p| p.0.jitter_p50), mean(&|p| p.1.jitter_p50));
        let (p99_without, p99_with) = (mean(&|p| p.0.jitter_p99), mean(&|p| p.1.jitter_p99));
        println!(
            "flight loop with the live monitor against without ({} alternating pairs, means): jitter p50 {:.2}x, p99 {:.2}x",
            pairs.len(),
            p50_with / p50_without.max(1e-12),
            p99_with / p99_without.max(1e-12)
        );
        match &figures.tracking {
            Some(m) => println!(
                "real-time flight's tracking from the host's angles: RMS {:.3} deg, max {:.3} deg, {} laps",
                m.rms_deg, m.max_deg, m.laps
            ),
            None => println!("real-time flight's tracking: no metrics"),
        }
        let (ticks, skipped) = figures.ticks;
        println!(
            "device simulator during the flight and the fail-safe rounds: {ticks} ticks of 10 ms on its clock, {skipped} skipped (a machine too busy for them)"
        );
        let reaction = figures.reaction;
        println!(
            "fail-safe at neutral after the host's last command: median {:.3} s, min {:.3}, max {:.3} ({repeats} times; watchdog 0.2 s)",
            reaction.median, reaction.min, reaction.max
        );
        for (fault, after) in &figures.losses {
            println!(
                "device {fault}: the adapter's fmi2Error after median {:.3} s, min {:.3}, max {:.3} ({repeats} times; link_timeout 0.5 s)",
                after.median, after.min, after.max
            );
        }
    }
    let workspace = harness::package::default_workspace();
    let fmus = workspace.join("target/fmu");
    let plant =
        harness::bench::do_step_ns(&fmus.join("kite_plant.fmu"), &[], 0.03, steps, repeats)?;
    println!(
        "kite_plant fmi2DoStep (h = 0.03 s, 10 RK4 sub-steps): median {:.0} ns, min {:.0}, max {:.0} ({repeats} x {steps} steps)",
        plant.median, plant.min, plant.max
    );
    let samples = (steps / 10).max(1);
    let controller = harness::bench::do_step_ns(
        &fmus.join("kite_controller.fmu"),
        &[("theta", 0.5), ("phi", 0.1)],
        0.03,
        samples,
        repeats,
    )?;
    println!(
        "kite_controller fmi2DoStep (one sample, Ts = 0.03 s, constant measurements): median {:.0} ns, min {:.0}, max {:.0} ({repeats} x {samples} samples)",
        controller.median, controller.min, controller.max
    );
    let (in_flight, h) =
        harness::bench::controller_in_flight_ns(&harness::default_system(), samples, repeats)?;
    println!(
        "kite_controller fmi2DoStep in flight (h = {h} s, the default closed loop after 10 s): median {:.0} ns, min {:.0}, max {:.0} ({repeats} x {samples} steps)",
        in_flight.median, in_flight.min, in_flight.max
    );
    let counted = harness::bench::controller_operations_in_flight();
    let costs = harness::bench::OperationCosts::measure();
    let floor = costs.of(&counted);
    println!(
        "kite_controller sample counted (kite_core::operations, the same flight): {:.0} arithmetic operations, {:.0} sin_cos, {:.0} other elementary calls, {:.0} floor; at this machine's {:.3} ns, {:.1} ns, {:.1} ns, {:.1} ns each they take {floor:.0} ns: the sample in flight costs {:.2}x that floor",
        counted.arithmetic,
        counted.sin_cos,
        counted.elementary,
        counted.floor,
        costs.arithmetic,
        costs.sin_cos,
        costs.elementary,
        costs.floor,
        in_flight.median / floor
    );
    let open = harness::bench::throughput(&harness::open_loop_system(), 600.0, repeats)?;
    println!(
        "harness open_loop (600 s, all outputs recorded to CSV): median {:.0} simulated s per wall s, min {:.0}, max {:.0}",
        open.median, open.min, open.max
    );
    let closed = harness::bench::throughput(&harness::default_system(), 60.0, repeats)?;
    println!(
        "harness closed_loop (60 s, all outputs recorded to CSV): median {:.0} simulated s per wall s, min {:.0}, max {:.0}",
        closed.median, closed.min, closed.max
    );
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut rates = Vec::new();
    for jobs in [1, cores] {
        let options = kite_analysis::sweep::SweepOptions {
            axes: Vec::new(),
            // Enough runs that the threads' start and the last run's tail do not dominate.
            seeds: (1..=(16 * cores as i64).max(32)).collect(),
            seed_parameter: "plant.seed".into(),
            params: Vec::new(),
            stop: Some(30.0),
            jobs: Some(jobs),
            settle: 10.0,
        };
        let began = std::time::Instant::now();
        let (runs, _) = kite_analysis::sweep::sweep(
            &harness::systems_dir().join("closed_loop_realistic.ssd"),
            &options,
        )?;
        rates.push(runs.len() as f64 / began.elapsed().as_secs_f64());
    }
    println!(
        "sweep of the realistic closed loop (30 s runs): {:.1} runs/s on 1 core, {:.1} runs/s on {cores} cores: parallel efficiency {:.0}%",
        rates[0],
        rates[1],
        100.0 * rates[1] / rates[0] / cores as f64
    );
    let python = python.unwrap_or_else(|| workspace.join(".venv/bin/python"));
    if python.exists() {
        let script = workspace.join("tests/python/closed_loop.py");
        let (fmpy, ours) = harness::bench::fmpy_closed_loop(
            &python,
            &script,
            &harness::default_system(),
            60.0,
            repeats,
        )?;
        println!(
            "closed_loop 60 s stepped by fmpy {:.3} s vs the harness {:.3} s (medians, alternating runs): fmpy takes {:.2}x the harness's time",
            fmpy.median,
            ours.median,
            fmpy.median / ours.median
        );
    } else {
        println!("fmpy comparison skipped: no Python at {} (bash tests/run.sh creates .venv; or pass --python)", python.display());
    }
    Ok(())
}

fn run(cli: Cli) -> cosim_master::Result<ExitCode> {
    match cli.command {
        None => {
            package(false, false, false, &[])?;
            let output =
                harness::package::default_workspace().join("target/results/closed_loop.csv");
            let args = SimulateArgs {
                system: None,
                start: None,
                stop: None,
                step: None,
                output: Some(output),
                params: Vec::new(),
                inputs: Vec::new(),
                jacobi: false,
                record: None,
                debug_logging: false,
                real_time: false,
                monitor: None,
                monitor_token: None,
                monitor_token_typed: false,
            };
            let run = simulate(args, None)?;
            print_simulated(&run);
            Ok(exit_code(&run.report))
        }
        Some(Command::Package {
            write_model_descriptions,
            verbose,
            native,
            resource,
        }) => {
            package(write_model_descriptions, verbose, native, &resource)?;
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Simulate(args)) => {
            let run = simulate(args, None)?;
            print_simulated(&run);
            Ok(exit_code(&run.report))
        }
        Some(Command::Fly(mut args)) => {
            args.system = args.system.or_else(|| Some(harness::fly_system()));
            args.real_time = true;
            let run = simulate(args, None)?;
            print_simulated(&run);
            Ok(exit_code(&run.report))
        }
        Some(Command::Evaluate {
            result,
            system,
            params,
            settle,
        }) => {
            let path = desired_path(system, &params)?.ok_or_else(|| {
                cosim_master::Error::Usage(
                    "the system has no kite_controller component to take the path from".into(),
                )
            })?;
            let options = EvaluateOptions {
                settle,
                ..EvaluateOptions::default()
            };
            println!(
                "{}",
                metrics::evaluate(&Table::read(&result)?, &path, &options)?
            );
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Plot {
            result,
            system,
            params,
            compare,
            output,
        }) => {
            let path = desired_path(system, &params)?;
            let others: Vec<(String, PathBuf)> = compare
                .into_iter()
                .map(|p| {
                    (
                        p.file_stem()
                            .map_or("other".into(), |n| n.to_string_lossy().into_owned()),
                        p,
                    )
                })
                .collect();
            for file in
                kite_analysis::plot::plot_compared(&result, &others, path.as_ref(), &output)?
            {
                println!("wrote {}", file.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Sweep(args)) => {
            let options = kite_analysis::sweep::SweepOptions {
                axes: args
                    .grid
                    .iter()
                    .map(|g| kite_analysis::sweep::Axis::parse(g))
                    .collect::<Result<_, _>>()?,
                seeds: kite_analysis::sweep::parse_seeds(&args.seeds)?,
                seed_parameter: args.seed_param.clone(),
                params: args
                    .params
                    .iter()
                    .map(|p| ParamOverride::parse(p))
                    .collect::<Result<_, _>>()?,
                stop: args.stop,
                jobs: args.jobs,
                settle: args.settle,
            };
            let system = args.system.clone().unwrap_or_else(harness::default_system);
            let began = std::time::Instant::now();
            if let Some(script) = &args.slurm_script {
                return write_slurm_script(&args, &system, &options, script);
            }
            if let Some(shard) = &args.shard {
                let shard = match shard.as_str() {
                    "auto" => kite_analysis::sweep::Shard::from_slurm(|v| std::env::var(v).ok())?,
                    text => kite_analysis::sweep::Shard::parse(text)?,
                };
                let report =
                    kite_analysis::sweep::run_shard(&system, &options, shard, &args.output)?;
                print!(
                    "{}",
                    kite_analysis::sweep::stats_table(&options.axes, &report.stats)
                );
                println!(
                    "shard {}/{} of sweep {}: {} runs, {} run now in {:.2} s, {} already in {}",
                    shard.index,
                    shard.count,
                    report.id,
                    report.runs,
                    report.ran,
                    began.elapsed().as_secs_f64(),
                    report.resumed,
                    args.output.display()
                );
                return Ok(ExitCode::SUCCESS);
            }
            let (summaries, stats) = kite_analysis::sweep::sweep(&system, &options)?;
            let seconds = began.elapsed().as_secs_f64();
            let csv = kite_analysis::sweep::summary_csv(&options.axes, &summaries);
            std::fs::write(&args.output, csv)
                .map_err(|e| cosim_master::Error::io(&args.output, e))?;
            print!(
                "{}",
                kite_analysis::sweep::stats_table(&options.axes, &stats)
            );
            if let [axis] = options.axes.as_slice() {
                for file in kite_analysis::plot::plot_sweep(&axis.target, &stats, &args.output)? {
                    println!("wrote {}", file.display());
                }
            }
            println!(
                "{} runs in {seconds:.2} s ({:.1} runs/s); summary in {}",
                summaries.len(),
                summaries.len() as f64 / seconds,
                args.output.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::SweepMerge { summaries, output }) => {
            let same = |a: &std::path::Path| matches!((a.canonicalize(), output.canonicalize()), (Ok(a), Ok(b)) if a == b);
            if let Some(input) = summaries.iter().find(|s| same(s)) {
                return Err(cosim_master::Error::Usage(format!(
                    "sweep-merge: the output {} is one of the shards' summaries ({}): give another -o",
                    output.display(),
                    input.display()
                )));
            }
            let merged = kite_analysis::sweep::merge(&summaries)?;
            if !merged.missing.is_empty() {
                eprintln!(
                    "sweep {}: {} runs missing, no summary written:",
                    merged.id,
                    merged.missing.len()
                );
                for (point, seed) in merged.missing.iter().take(20) {
                    let at: Vec<String> = merged
                        .axes
                        .iter()
                        .zip(point)
                        .map(|(a, v)| format!("{}={v}", a.target))
                        .collect();
                    eprintln!("  {} seed {seed}", at.join(" "));
                }
                if merged.missing.len() > 20 {
                    eprintln!("  ... and {} more", merged.missing.len() - 20);
                }
                return Ok(ExitCode::from(1));
            }
            std::fs::write(&output, &merged.summary)
                .map_err(|e| cosim_master::Error::io(&output, e))?;
            print!(
                "{}",
                kite_analysis::sweep::stats_table(&merged.axes, &merged.stats)
            );
            if let [axis] = merged.axes.as_slice() {
                for file in kite_analysis::plot::plot_sweep(&axis.target, &merged.stats, &output)? {
                    println!("wrote {}", file.display());
                }
            }
            println!(
                "sweep {}: {} shard summaries merged; summary in {}",
                merged.id,
                summaries.len(),
                output.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Identify(args)) => {
            let options = kite_analysis::identify::IdentifyOptions {
                time: args.time,
                u: args.u,
                u_recorded_after_step: !args.u_applied_from_row,
                theta: args.theta,
                phi: args.phi,
                psi: args.psi,
                psi_dot: (!args.no_psi_dot).then_some(args.psi_dot),
                n_max: args.n_max,
                wind: args.wind,
                glide_ratio: args.glide_ratio,
            };
            println!(
                "{}",
                kite_analysis::identify::identify_csv(&args.log, &options)?
            );
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::DeviceSim(args)) => {
            use kite_device_sim::{DeviceConfig, Encoders, FaultSpec, SimOptions};
            let mut options = SimOptions::new(args.link);
            options.rate = args.rate;
            options.device = DeviceConfig {
                watchdog: args.watchdog,
                slew_rate: args.slew_rate,
                device_id: args.device_id,
            };
            options.motor_lag = args.motor_lag;
            options.kite.tau = args.kite_tau;
            options.kite.params.w = args.wind;
            options.kite.disturbances.seed = args.seed;
            options.kite.disturbances.wind.turbulence_intensity = args.turbulence;
            options.kite.disturbances.wind.turbulence_time_constant = 2.0;
            options.kite.disturbances.sensors.noise_std = args.encoder_noise;
            options.encoders = Encoders {
                sign_1: args.encoder_sign_1,
                offset_1: args.encoder_offset_1,
                sign_2: args.encoder_sign_2,
                offset_2: args.encoder_offset_2,
            };
            options.log = args.log;
            options.seed = args.seed;
            options.faults = args
                .faults
                .iter()
                .map(|f| f.parse::<FaultSpec>())
                .collect::<Result<_, _>>()
                .map_err(|e| cosim_master::Error::Usage(e.to_string()))?;
            kite_device_sim::serve_until_interrupted(options)
                .map_err(|e| cosim_master::Error::Usage(format!("device-sim: {e}")))?;
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Bench(args)) => {
            bench(args)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let mut cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let (Some(Command::Simulate(args) | Command::Fly(args)), Some((_, sub))) =
        (&mut cli.command, matches.subcommand())
    {
        args.monitor_token_typed =
            sub.value_source("monitor_token") == Some(clap::parser::ValueSource::CommandLine);
    }
    match run(cli) {
        Ok(code) => code,
        Err(error) => {
            eprintln!("error: {error}");
            ExitCode::FAILURE
        }
    }
}
