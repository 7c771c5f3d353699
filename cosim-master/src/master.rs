//! The fixed-step co-simulation master.
//!
//! Gauss-Seidel (default) steps the components in the order the system lists them, each
//! one receiving the outputs its sources have after their own step, so a discrete
//! controller listed before the plant adds no sample of loop delay. Jacobi gives every
//! component the outputs of the previous communication point.

use crate::error::{Error, Result};
use crate::fmu::Fmu;
use crate::instance::{Echo, Instance, StepStatus};
use crate::live::{Applied, Forcing, LiveEvent, LiveFeed, LiveRow, Pin};
use crate::model_description::{ScalarVariable, VarType};
use crate::realtime::{LoopTiming, Pacing};
use crate::record::{CsvRecorder, Table};
use crate::signal::Signal;
use crate::ssp::SystemDef;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The order in which components see each other's outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Algorithm {
    #[default]
    GaussSeidel,
    Jacobi,
}

/// `component.variable = value`, as given by `--param`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamOverride {
    pub component: String,
    pub variable: String,
    pub value: String,
}

impl ParamOverride {
    /// Parses `tank.gain=0.3`.
    pub fn parse(text: &str) -> Result<Self> {
        let (target, value) = text.split_once('=').ok_or_else(|| {
            Error::Usage(format!(
                "--param \"{text}\": expected component.variable=value"
            ))
        })?;
        let (component, variable) = split_target(target, "--param")?;
        Ok(ParamOverride {
            component,
            variable,
            value: value.trim().to_string(),
        })
    }
}

/// `component.variable = signal`, as given by `--input`.
#[derive(Debug, Clone, PartialEq)]
pub struct InputOverride {
    pub component: String,
    pub variable: String,
    pub signal: Signal,
}

impl InputOverride {
    /// Parses `tank.inflow=sine:0.05:0.2`.
    pub fn parse(text: &str) -> Result<Self> {
        let (target, signal) = text.split_once('=').ok_or_else(|| {
            Error::Usage(format!(
                "--input \"{text}\": expected component.variable=SIGNAL"
            ))
        })?;
        let (component, variable) = split_target(target, "--input")?;
        Ok(InputOverride {
            component,
            variable,
            signal: Signal::parse(signal.trim())?,
        })
    }
}

fn split_target(target: &str, option: &str) -> Result<(String, String)> {
    target
        .trim()
        .split_once('.')
        .map(|(c, v)| (c.to_string(), v.to_string()))
        .ok_or_else(|| {
            Error::Usage(format!(
                "{option} \"{target}\": expected component.variable"
            ))
        })
}

/// Everything a run needs besides the system.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub start: Option<f64>,
    pub stop: Option<f64>,
    pub step: Option<f64>,
    pub algorithm: Algorithm,
    pub params: Vec<ParamOverride>,
    pub inputs: Vec<InputOverride>,
    /// `component.variable` columns to record; `None` records every output.
    pub record: Option<Vec<String>>,
    /// Recorded columns to keep in memory as well ([`RunReport::kept`]), so that a caller
    /// can analyse them without reading the CSV back; names not recorded are left out.
    pub keep: Vec<String>,
    /// The CSV to write; `None` writes nothing (a run analysed from [`RunReport::kept`]
    /// alone, such as a sweep's: no formatting, no file).
    pub output: Option<PathBuf>,
    /// Passed as `loggingOn` to every FMU, and echoes their info messages.
    pub debug_logging: bool,
    /// Shows a progress bar on a terminal when the run lasts more than a second.
    pub progress: bool,
    /// Paces the steps to the wall clock (flying hardware) and measures the loop's timing.
    pub real_time: bool,
    /// Set (by a Ctrl-C handler) to end the run after the current step: every component
    /// is terminated, so hardware goes to neutral, and the log is complete up to there.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Every step's recorded row, offered to a live observer (a monitor) without waiting.
    pub live: Option<LiveFeed>,
    /// Inputs another thread pins to values while the run goes on (a monitor's neutral).
    pub forcing: Option<Arc<Forcing>>,
}

impl RunOptions {
    /// Defaults for everything but the output file.
    pub fn new(output: impl Into<PathBuf>) -> Self {
        RunOptions {
            output: Some(output.into()),
            ..RunOptions::in_memory()
        }
    }

    /// Defaults, writing no file: only [`RunOptions::keep`] reaches the caller.
    pub fn in_memory() -> Self {
        RunOptions {
            start: None,
            stop: None,
            step: None,
            algorithm: Algorithm::GaussSeidel,
            params: Vec::new(),
            inputs: Vec::new(),
            record: None,
            keep: Vec::new(),
            output: None,
            debug_logging: false,
            progress: false,
            real_time: false,
            interrupt: None,
            live: None,
            forcing: None,
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Every step to the stop time completed.
    Completed,
    /// A component returned `fmi2Discard` (it cannot go on, e.g. a crash) and stopped.
    Discarded {
        component: String,
        time: f64,
        reason: String,
    },
    /// A component returned `fmi2Error` or `fmi2Fatal`.
    Failed { component: String, error: String },
    /// The run was interrupted (Ctrl-C) after the step that ended at `time`.
    Interrupted { time: f64 },
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Outcome::Completed => write!(f, "completed"),
            Outcome::Discarded {
                component,
                time,
                reason,
            } => write!(
                f,
                "{component} discarded the step at t = {time} s and stopped: {reason}"
            ),
            Outcome::Failed { component, error } => write!(f, "{component} failed: {error}"),
            Outcome::Interrupted { time } => write!(f, "interrupted after t = {time} s"),
        }
    }
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub system: String,
    pub outcome: Outcome,
    pub start: f64,
    pub stop: f64,
    pub step: f64,
    /// The last time recorded.
    pub end_time: f64,
    pub steps: usize,
    pub wall: Duration,
    /// The CSV written, if any ([`RunOptions::output`]).
    pub output: Option<PathBuf>,
    pub columns: Vec<String>,
    /// The last recorded row (without time).
    pub last_row: Vec<f64>,
    /// `time` and the columns of [`RunOptions::keep`] that were recorded, every row.
    pub kept: Table,
    /// The loop's timing, for a run paced to the wall clock.
    pub timing: Option<LoopTiming>,
}

impl RunReport {
    /// Simulated seconds per wall-clock second.
    pub fn real_time_factor(&self) -> f64 {
        (self.end_time - self.start) / self.wall.as_secs_f64().max(1e-12)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Port {
    Real(usize),
    Integer(usize),
    Boolean(usize),
}

/// One component: its instance and cached outputs.
struct Slot {
    name: String,
    instance: Instance,
    real_vrs: Vec<u32>,
    reals: Vec<f64>,
    integer_vrs: Vec<u32>,
    integers: Vec<i32>,
    boolean_vrs: Vec<u32>,
    booleans: Vec<bool>,
    /// Output names to their place in the caches.
    ports: Vec<(String, Port)>,
    /// Connected inputs: destination vr, source slot and port.
    links: Vec<(u32, usize, Port)>,
    /// External input signals: destination vr and signal.
    signals: Vec<(u32, Signal)>,
    /// Inputs pinned by a [`Forcing`]: destination vr and value, over links and signals.
    pinned: Vec<(u32, ParsedValue)>,
    // Reused buffers for setting inputs.
    set_real_vrs: Vec<u32>,
    set_reals: Vec<f64>,
}

impl Slot {
    fn new(name: &str, fmu: &Fmu, logging: bool) -> Result<Self> {
        let echo = if logging {
            Echo::Everything
        } else {
            Echo::Warnings
        };
        let instance = Instance::new(fmu, name, logging, echo)?;
        let mut slot = Slot {
            name: name.to_string(),
            instance,
            real_vrs: Vec::new(),
            reals: Vec::new(),
            integer_vrs: Vec::new(),
            integers: Vec::new(),
            boolean_vrs: Vec::new(),
            booleans: Vec::new(),
            ports: Vec::new(),
            links: Vec::new(),
            signals: Vec::new(),
            pinned: Vec::new(),
            set_real_vrs: Vec::new(),
            set_reals: Vec::new(),
        };
        for v in fmu.model_description.outputs() {
            let port = match v.var_type() {
                Some(VarType::Real) => {
                    slot.real_vrs.push(v.value_reference);
                    slot.reals.push(f64::NAN);
                    Port::Real(slot.real_vrs.len() - 1)
                }
                Some(VarType::Integer | VarType::Enumeration) => {
                    slot.integer_vrs.push(v.value_reference);
                    slot.integers.push(0);
                    Port::Integer(slot.integer_vrs.len() - 1)
                }
                Some(VarType::Boolean) => {
                    slot.boolean_vrs.push(v.value_reference);
                    slot.booleans.push(false);
                    Port::Boolean(slot.boolean_vrs.len() - 1)
                }
                Some(VarType::String) | None => continue,
            };
            slot.ports.push((v.name.clone(), port));
        }
        Ok(slot)
    }

    fn port(&self, name: &str) -> Option<Port> {
        self.ports.iter().find(|(n, _)| n == name).map(|(_, p)| *p)
    }

    fn value(&self, port: Port) -> f64 {
        match port {
            Port::Real(i) => self.reals[i],
            Port::Integer(i) => f64::from(self.integers[i]),
            Port::Boolean(i) => f64::from(u8::from(self.booleans[i])),
        }
    }

    fn refresh(&mut self) -> Result<()> {
        if !self.real_vrs.is_empty() {
            self.instance.get_real(&self.real_vrs, &mut self.reals)?;
        }
        if !self.integer_vrs.is_empty() {
            self.instance
                .get_integer(&self.integer_vrs, &mut self.integers)?;
        }
        if !self.boolean_vrs.is_empty() {
            self.instance
                .get_boolean(&self.boolean_vrs, &mut self.booleans)?;
        }
        Ok(())
    }
}

/// Sets the connected and external inputs of slot `i` at time `t`.
fn set_inputs(slots: &mut [Slot], i: usize, t: f64) -> Result<()> {
    let (mut vrs, mut reals) = {
        let slot = &mut slots[i];
        (
            std::mem::take(&mut slot.set_real_vrs),
            std::mem::take(&mut slot.set_reals),
        )
    };
    vrs.clear();
    reals.clear();
    let mut integers: Vec<(u32, i32)> = Vec::new();
    let mut booleans: Vec<(u32, bool)> = Vec::new();
    for &(vr, source, port) in &slots[i].links {
        let from = &slots[source];
        match port {
            Port::Real(k) => {
                vrs.push(vr);
                reals.push(from.reals[k]);
            }
            Port::Integer(k) => integers.push((vr, from.integers[k])),
            Port::Boolean(k) => booleans.push((vr, from.booleans[k])),
        }
    }
    for (vr, signal) in &slots[i].signals {
        vrs.push(*vr);
        reals.push(signal.value_at(t));
    }
    for (vr, value) in &slots[i].pinned {
        match value {
            ParsedValue::Real(x) => match vrs.iter().position(|v| v == vr) {
                Some(k) => reals[k] = *x,
                None => {
                    vrs.push(*vr);
                    reals.push(*x);
                }
            },
            ParsedValue::Integer(k) => pin(&mut integers, *vr, *k),
            ParsedValue::Boolean(b) => pin(&mut booleans, *vr, *b),
            // Refused when pinned.
            ParsedValue::String(_) => {}
        }
    }
    let slot = &mut slots[i];
    let result = (|| {
        if !vrs.is_empty() {
            slot.instance.set_real(&vrs, &reals)?;
        }
        for (vr, value) in &integers {
            slot.instance.set_integer(&[*vr], &[*value])?;
        }
        for (vr, value) in &booleans {
            slot.instance.set_boolean(&[*vr], &[*value])?;
        }
        Ok(())
    })();
    slot.set_real_vrs = vrs;
    slot.set_reals = reals;
    result
}

/// Sets `vr` to `value` in a list of inputs to set: replaces its entry, or adds one.
fn pin<T>(inputs: &mut Vec<(u32, T)>, vr: u32, value: T) {
    match inputs.iter_mut().find(|(v, _)| *v == vr) {
        Some(entry) => entry.1 = value,
        None => inputs.push((vr, value)),
    }
}

fn parse_value(var: &ScalarVariable, text: &str, component: &str) -> Result<ParsedValue> {
    let bad =
        |kind: &str| Error::Usage(format!("{component}.{} = \"{text}\": not {kind}", var.name));
    Ok(match var.var_type() {
        Some(VarType::Real) => ParsedValue::Real(
            text.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad("a finite number"))?,
        ),
        Some(VarType::Integer | VarType::Enumeration) => {
            ParsedValue::Integer(text.parse::<i32>().map_err(|_| bad("an integer"))?)
        }
        Some(VarType::Boolean) => ParsedValue::Boolean(match text {
            "true" | "1" => true,
            "false" | "0" => false,
            _ => return Err(bad("a Boolean (true, false, 1, 0)")),
        }),
        Some(VarType::String) => ParsedValue::String(text.to_string()),
        None => return Err(bad("a typed variable")),
    })
}

#[derive(Debug, Clone)]
enum ParsedValue {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

fn apply(instance: &mut Instance, var: &ScalarVariable, value: ParsedValue) -> Result<()> {
    let vr = var.value_reference;
    match value {
        ParsedValue::Real(x) => instance.set_real(&[vr], &[x]),
        ParsedValue::Integer(i) => instance.set_integer(&[vr], &[i]),
        ParsedValue::Boolean(b) => instance.set_boolean(&[vr], &[b]),
        ParsedValue::String(s) => instance.set_string(vr, &s),
    }
}

/// The communication points `t_0 .. t_n`: `start + k h`, the last one exactly `stop`.
pub fn time_grid(start: f64, stop: f64, step: f64) -> Result<Vec<f64>> {
    if !(start.is_finite() && stop.is_finite() && stop > start) {
        return Err(Error::Usage(format!(
            "stop time {stop} must be finite and after the start time {start}"
        )));
    }
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::Usage(format!(
            "step size {step} must be finite and > 0"
        )));
    }
    let n = ((stop - start) / step * (1.0 - 1e-12)).ceil().max(1.0);
    if n > 1e9 {
        return Err(Error::Usage(format!("{n} steps are too many")));
    }
    let n = n as usize;
    let mut grid: Vec<f64> = (0..n).map(|k| start + k as f64 * step).collect();
    grid.push(stop);
    Ok(grid)
}

/// A system with its FMUs loaded, ready to run.
pub struct Simulation {
    system: SystemDef,
    fmus: Vec<Fmu>,
}

impl Simulation {
    /// Loads every FMU of `system`.
    pub fn load(system: SystemDef) -> Result<Self> {
        let fmus = system
            .components
            .iter()
            .map(|c| Fmu::load(&c.source))
            .collect::<Result<Vec<_>>>()?;
        Ok(Simulation { system, fmus })
    }

    /// The system.
    pub fn system(&self) -> &SystemDef {
        &self.system
    }

    /// The value a run gives `component.variable` before initialization, as text: the
    /// `--param` override, else the system's binding, else the start value of the model
    /// description. `None` for an unknown component or variable.
    pub fn parameter(
        &self,
        component: &str,
        variable: &str,
        overrides: &[ParamOverride],
    ) -> Option<String> {
        let index = self
            .system
            .components
            .iter()
            .position(|c| c.name == component)?;
        let var = self.fmus[index].model_description.variable(variable)?;
        let from_override = overrides
            .iter()
            .rev()
            .find(|p| p.component == component && p.variable == variable)
            .map(|p| p.value.clone());
        let from_binding = self.system.components[index]
            .parameters
            .iter()
            .rev()
            .find(|(name, _)| name == variable)
            .map(|(_, value)| value.clone());
        from_override
            .or(from_binding)
            .or_else(|| var.attributes().start)
    }

    /// The loaded FMU of a component.
    pub fn fmu_of(&self, component: &str) -> Option<&Fmu> {
        let index = self
            .system
            .components
            .iter()
            .position(|c| c.name == component)?;
        self.fmus.get(index)
    }

    /// The name of the first component whose FMU has this model identifier.
    pub fn component_of(&self, model_identifier: &str) -> Option<&str> {
        self.system
            .components
            .iter()
            .zip(&self.fmus)
            .find(|(_, f)| f.model_identifier == model_identifier)
            .map(|(c, _)| c.name.as_str())
    }

    /// The default step: the smallest `stepSize` of the FMUs' default experiments.
    fn default_step(&self) -> Option<f64> {
        self.fmus
            .iter()
            .filter_map(|f| {
                f.model_description
                    .default_experiment
                    .and_then(|d| d.step_size)
            })
            .filter(|s| s.is_finite() && *s > 0.0)
            .reduce(f64::min)
    }

    fn default_stop(&self) -> Option<f64> {
        self.fmus.iter().find_map(|f| {
            f.model_description
                .default_experiment
                .and_then(|d| d.stop_time)
        })
    }

    /// Runs the system once, writing the CSV as it goes.
    pub fn run(&self, options: &RunOptions) -> Result<RunReport> {
        let report = self.run_and_end(options);
        if let (Err(error), Some(feed)) = (&report, &options.live) {
            // The normal end told the feed itself; an error on the way did not.
            feed.end(format!("failed: {error}"));
        }
        report
    }

    fn run_and_end(&self, options: &RunOptions) -> Result<RunReport> {
        let wall_start = Instant::now();
        let start = options.start.or(self.system.start_time).unwrap_or(0.0);
        let stop = options
            .stop
            .or(self.system.stop_time)
            .or_else(|| self.default_stop())
            .unwrap_or(start + 10.0);
        let step = options
            .step
            .or(self.system.step)
            .or_else(|| self.default_step())
            .unwrap_or(0.01);
        let grid = time_grid(start, stop, step)?;
        let mut slots = self.instantiate(options, start, stop)?;
        let columns = record_columns(&slots, options.record.as_deref())?;
        let mut recorder = match &options.output {
            Some(path) => Some(CsvRecorder::create(
                path,
                &columns.iter().map(|c| c.0.clone()).collect::<Vec<_>>(),
            )?),
            None => None,
        };
        let mut row = vec![0.0; columns.len()];
        let keep: Vec<usize> = options
            .keep
            .iter()
            .filter_map(|name| columns.iter().position(|c| c.0 == *name))
            .collect();
        let mut kept = Table {
            columns: std::iter::once("time".to_string())
                .chain(keep.iter().map(|&i| columns[i].0.clone()))
                .collect(),
            rows: Vec::new(),
        };
        let mut record = |recorder: &mut Option<CsvRecorder>, time: f64, row: &[f64]| {
            if !keep.is_empty() {
                kept.rows.push(
                    std::iter::once(time)
                        .chain(keep.iter().map(|&i| row[i]))
                        .collect(),
                );
            }
            recorder.as_mut().map_or(Ok(()), |r| r.row(time, row))
        };
        let fill = |slots: &[Slot], row: &mut Vec<f64>| {
            for (value, (_, slot, port)) in row.iter_mut().zip(&columns) {
                *value = slots[*slot].value(*port);
            }
        };

        // Initialization: outputs in initialization mode feed the inputs, in system order.
        for slot in slots.iter_mut() {
            slot.instance.enter_initialization_mode()?;
        }
        for slot in slots.iter_mut() {
            slot.refresh()?;
        }
        for i in 0..slots.len() {
            set_inputs(&mut slots, i, start)?;
            slots[i].refresh()?;
        }
        for slot in slots.iter_mut() {
            slot.instance.exit_initialization_mode()?;
        }
        for slot in slots.iter_mut() {
            slot.refresh()?;
        }
        fill(&slots, &mut row);
        record(&mut recorder, start, &row)?;
        let live = options.live.as_ref();
        let offer_row = |time: f64, row: &[f64], steps: usize, pacing: Option<&Pacing>| {
            if let Some(feed) = live {
                let (lateness, overruns) = pacing
                    .and_then(Pacing::last)
                    .map_or((None, 0), |(late, overruns)| (Some(late), overruns));
                feed.offer(LiveEvent::Row(LiveRow {
                    time,
                    values: row.to_vec(),
                    lateness,
                    steps,
                    overruns,
                }));
            }
        };
        if let Some(feed) = live {
            feed.offer(LiveEvent::Columns(
                columns.iter().map(|c| c.0.clone()).collect(),
            ));
        }
        offer_row(start, &row, 0, None);
        let mut pins_seen = 0;
        // Fates the master could not report yet (the setter held the lock), oldest first.
        let mut unreported: Vec<(u64, Applied)> = Vec::new();

        let mut progress = Progress::new(options.progress, grid.len() - 1);
        let mut outcome = Outcome::Completed;
        let mut end_time = start;
        let mut steps = 0;
        let mut pacing = options.real_time.then(|| Pacing::start(start));
        'run: for window in grid.windows(2) {
            let (t, t_next) = (window[0], window[1]);
            let h = t_next - t;
            if options
                .interrupt
                .as_ref()
                .is_some_and(|flag| flag.load(Ordering::Relaxed))
            {
                outcome = Outcome::Interrupted { time: t };
                break 'run;
            }
            if let Some(pacing) = pacing.as_mut() {
                pacing.wait_for_step(t, h);
            }
            if let Some(forcing) = &options.forcing {
                while let Some((generation, applied)) = unreported.first() {
                    if !forcing.try_report(*generation, applied.clone()) {
                        break;
                    }
                    unreported.remove(0);
                }
                if forcing.generation() != pins_seen {
                    if let Some((generation, pins)) = forcing.try_take() {
                        pins_seen = generation;
                        let applied = match self.resolve_pins(&pins) {
                            Ok(pinned) => {
                                for (slot, pinned) in slots.iter_mut().zip(pinned) {
                                    slot.pinned = pinned;
                                }
                                Applied::From { time: t }
                            }
                            Err(e) => Applied::Refused(e.to_string()),
                        };
                        if !unreported.is_empty()
                            || !forcing.try_report(generation, applied.clone())
                        {
                            unreported.push((generation, applied));
                        }
                    }
                }
            }
            let order: Vec<usize> = (0..slots.len()).collect();
            if options.algorithm == Algorithm::Jacobi {
                for &i in &order {
                    if let Err(e) = set_inputs(&mut slots, i, t) {
                        outcome = failed(&slots[i], e);
                        break 'run;
                    }
                }
            }
            for &i in &order {
                if options.algorithm == Algorithm::GaussSeidel {
                    if let Err(e) = set_inputs(&mut slots, i, t) {
                        outcome = failed(&slots[i], e);
                        break 'run;
                    }
                }
                match slots[i].instance.do_step(t, h) {
                    Ok(StepStatus::Ok | StepStatus::Warning) => {
                        if options.algorithm == Algorithm::GaussSeidel {
                            if let Err(e) = slots[i].refresh() {
                                outcome = failed(&slots[i], e);
                                break 'run;
                            }
                        }
                    }
                    Ok(StepStatus::Discard {
                        last_successful_time,
                        ..
                    }) => {
                        let _ = slots[i].refresh();
                        fill(&slots, &mut row);
                        record(&mut recorder, last_successful_time, &row)?;
                        offer_row(last_successful_time, &row, steps, pacing.as_ref());
                        end_time = last_successful_time;
                        outcome = Outcome::Discarded {
                            component: slots[i].name.clone(),
                            time: last_successful_time,
                            reason: slots[i].instance.problems().join(" | "),
                        };
                        break 'run;
                    }
                    Err(e) => {
                        outcome = failed(&slots[i], e);
                        break 'run;
                    }
                }
            }
            if options.algorithm == Algorithm::Jacobi {
                for slot in slots.iter_mut() {
                    if let Err(e) = slot.refresh() {
                        outcome = failed(slot, e);
                        break 'run;
                    }
                }
            }
            if let Some(pacing) = pacing.as_mut() {
                pacing.step_done(t_next);
            }
            fill(&slots, &mut row);
            record(&mut recorder, t_next, &row)?;
            end_time = t_next;
            steps += 1;
            offer_row(t_next, &row, steps, pacing.as_ref());
            progress.tick(steps, wall_start);
        }
        if let Some(forcing) = &options.forcing {
            // The run is over: no step to wait for, so the reports may wait.
            for (generation, applied) in unreported.drain(..) {
                while !forcing.try_report(generation, applied.clone()) {
                    std::thread::yield_now();
                }
            }
        }
        if let Some(feed) = live {
            feed.end(outcome.to_string());
        }
        if let Some(recorder) = recorder.as_mut() {
            recorder.flush()?;
        }
        progress.finish();
        let timing = match &pacing {
            Some(pacing) => Some(write_timing(
                pacing,
                options.output.as_deref(),
                start,
                step,
            )?),
            None => None,
        };
        let failed_component = match &outcome {
            Outcome::Failed { component, .. } => Some(component.clone()),
            _ => None,
        };
        for slot in slots.iter_mut() {
            // Every other component is terminated even after a failure, so that hardware
            // goes to neutral and releases its port at once. A terminated instance reports
            // its own problem; the run's outcome is already decided.
            if failed_component.as_deref() != Some(slot.name.as_str()) {
                let _ = slot.instance.terminate();
            }
        }
        Ok(RunReport {
            system: self.system.name.clone(),
            outcome,
            start,
            stop,
            step,
            end_time,
            steps,
            wall: wall_start.elapsed(),
            output: options.output.clone(),
            columns: columns.into_iter().map(|c| c.0).collect(),
            last_row: row,
            kept,
            timing,
        })
    }

    /// Each component's pinned inputs: vr and typed value; refused whole if any pin names
    /// an unknown component or variable, a variable that is no input, a String input or a
    /// value its type cannot hold.
    fn resolve_pins(&self, pins: &[Pin]) -> Result<Vec<Vec<(u32, ParsedValue)>>> {
        let components = &self.system.components;
        let mut pinned = vec![Vec::new(); components.len()];
        for p in pins {
            let i = components
                .iter()
                .position(|c| c.name == p.component)
                .ok_or_else(|| {
                    Error::Usage(format!(
                        "pin {}.{}: no such component",
                        p.component, p.variable
                    ))
                })?;
            let var = self.fmus[i]
                .model_description
                .require(&p.variable, &p.component)?;
            if var.causality != "input" || var.var_type() == Some(VarType::String) {
                return Err(Error::Usage(format!(
                    "pin {}.{}: not a Real, Integer or Boolean input",
                    p.component, p.variable
                )));
            }
            let value = parse_value(var, &p.value, &p.component)?;
            pinned[i].retain(|(vr, _)| *vr != var.value_reference);
            pinned[i].push((var.value_reference, value));
        }
        Ok(pinned)
    }

    fn instantiate(&self, options: &RunOptions, start: f64, stop: f64) -> Result<Vec<Slot>> {
        let components = &self.system.components;
        let index = |name: &str, what: &str| {
            components
                .iter()
                .position(|c| c.name == name)
                .ok_or_else(|| {
                    let names: Vec<&str> = components.iter().map(|c| c.name.as_str()).collect();
                    Error::Usage(format!(
                        "{what} names the unknown component \"{name}\"; the system has {}",
                        names.join(", ")
                    ))
                })
        };
        let mut slots = Vec::with_capacity(components.len());
        for (def, fmu) in components.iter().zip(&self.fmus) {
            let mut slot = Slot::new(&def.name, fmu, options.debug_logging)?;
            slot.instance.setup_experiment(start, Some(stop))?;
            slots.push(slot);
        }
        let mut bindings: Vec<(usize, String, String)> = Vec::new();
        for (i, def) in components.iter().enumerate() {
            for (variable, value) in &def.parameters {
                bindings.push((i, variable.clone(), value.clone()));
            }
        }
        for p in &options.params {
            bindings.push((
                index(&p.component, "--param")?,
                p.variable.clone(),
                p.value.clone(),
            ));
        }
        for (i, variable, value) in bindings {
            let md = &self.fmus[i].model_description;
            let var = md.require(&variable, &components[i].name)?;
            let parsed = parse_value(var, &value, &components[i].name)?;
            apply(&mut slots[i].instance, var, parsed)?;
        }
        for c in &self.system.connections {
            let from = index(&c.start_element, "a connection")?;
            let to = index(&c.end_element, "a connection")?;
            let port = slots[from].port(&c.start_connector).ok_or_else(|| {
                Error::Usage(format!(
                    "connection {}.{} -> {}.{}: \"{}\" is not an output of {}",
                    c.start_element,
                    c.start_connector,
                    c.end_element,
                    c.end_connector,
                    c.start_connector,
                    c.start_element
                ))
            })?;
            let dest = self.fmus[to]
                .model_description
                .require(&c.end_connector, &c.end_element)?;
            if dest.causality != "input" {
                return Err(Error::Usage(format!(
                    "connection to {}.{}: it is not an input",
                    c.end_element, c.end_connector
                )));
            }
            let compatible = matches!(
                (port, dest.var_type()),
                (Port::Real(_), Some(VarType::Real))
                    | (
                        Port::Integer(_),
                        Some(VarType::Integer | VarType::Enumeration)
                    )
                    | (Port::Boolean(_), Some(VarType::Boolean))
            );
            if !compatible {
                return Err(Error::Usage(format!(
                    "connection {}.{} -> {}.{}: the types differ",
                    c.start_element, c.start_connector, c.end_element, c.end_connector
                )));
            }
            slots[to].links.push((dest.value_reference, from, port));
        }
        for input in &options.inputs {
            let i = index(&input.component, "--input")?;
            let var = self.fmus[i]
                .model_description
                .require(&input.variable, &input.component)?;
            if var.causality != "input" || var.var_type() != Some(VarType::Real) {
                return Err(Error::Usage(format!(
                    "--input {}.{}: not a Real input",
                    input.component, input.variable
                )));
            }
            if slots[i]
                .links
                .iter()
                .any(|(vr, _, _)| *vr == var.value_reference)
            {
                return Err(Error::Usage(format!(
                    "--input {}.{}: already connected in the system",
                    input.component, input.variable
                )));
            }
            slots[i]
                .signals
                .push((var.value_reference, input.signal.clone()));
        }
        Ok(slots)
    }
}

/// `run.csv` -> `run.timing.csv`: where a paced run writes its per-step timing.
pub fn timing_path(output: &std::path::Path) -> PathBuf {
    output.with_extension("timing.csv")
}

/// Writes every step's start lateness and work next to the result (if there is one),
/// returns the summary.
fn write_timing(
    pacing: &Pacing,
    output: Option<&std::path::Path>,
    start: f64,
    step: f64,
) -> Result<LoopTiming> {
    let Some(output) = output else {
        return Ok(pacing.timing());
    };
    let (lateness, busy) = pacing.samples();
    let mut recorder = CsvRecorder::create(
        timing_path(output),
        &["lateness".to_string(), "busy".to_string()],
    )?;
    for (k, (late, work)) in lateness.iter().zip(busy).enumerate() {
        recorder.row(start + k as f64 * step, &[*late, *work])?;
    }
    recorder.flush()?;
    Ok(pacing.timing())
}

fn failed(slot: &Slot, error: Error) -> Outcome {
    Outcome::Failed {
        component: slot.name.clone(),
        error: error.to_string(),
    }
}

fn record_columns(
    slots: &[Slot],
    selection: Option<&[String]>,
) -> Result<Vec<(String, usize, Port)>> {
    let all: Vec<(String, usize, Port)> = slots
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            s.ports
                .iter()
                .map(move |(name, port)| (format!("{}.{name}", s.name), i, *port))
        })
        .collect();
    let Some(selection) = selection else {
        return Ok(all);
    };
    selection
        .iter()
        .map(|wanted| {
            all.iter()
                .find(|(name, _, _)| name == wanted)
                .cloned()
                .ok_or_else(|| {
                    Error::Usage(format!(
                        "--record {wanted}: no such output (outputs: {})",
                        all.iter()
                            .map(|c| c.0.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ))
                })
        })
        .collect()
}

/// A progress bar that appears only on a terminal and only after a second.
struct Progress {
    enabled: bool,
    total: usize,
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    fn new(enabled: bool, total: usize) -> Self {
        Progress {
            enabled,
            total,
            bar: None,
        }
    }

    fn tick(&mut self, done: usize, since: Instant) {
        if !self.enabled || !done.is_multiple_of(64) {
            return;
        }
        if self.bar.is_none() && since.elapsed() > Duration::from_secs(1) {
            let bar = indicatif::ProgressBar::with_draw_target(
                Some(self.total as u64),
                indicatif::ProgressDrawTarget::stderr(),
            );
            if let Ok(style) =
                indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} steps, {eta} left")
            {
                bar.set_style(style);
            }
            self.bar = Some(bar);
        }
        if let Some(bar) = &self.bar {
            bar.set_position(done as u64);
        }
    }

    fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_ends_exactly_at_the_stop_time() {
        let grid = time_grid(0.0, 1.0, 0.03).unwrap();
        assert_eq!(grid.len(), 35);
        assert_eq!(grid[33], 33.0 * 0.03);
        assert_eq!(*grid.last().unwrap(), 1.0);
        let exact = time_grid(0.0, 0.9, 0.03).unwrap();
        assert_eq!(exact.len(), 31, "0.9 / 0.03 is 30 steps, not 31");
    }

    #[test]
    fn overrides_parse_component_variable_and_value() {
        let p = ParamOverride::parse("tank.gain=0.3").unwrap();
        assert_eq!(
            (p.component.as_str(), p.variable.as_str(), p.value.as_str()),
            ("tank", "gain", "0.3")
        );
        assert!(ParamOverride::parse("gain=0.3").is_err());
        assert!(InputOverride::parse("tank.inflow=const:0.1").is_ok());
        assert!(InputOverride::parse("tank.inflow").is_err());
    }
}
