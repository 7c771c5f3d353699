//! A simulated ground station on a pseudo-terminal, so that the host side (the
//! kite_hardware FMU) can be flown, and its faults rehearsed, without the hardware.
//!
//! [`DeviceSim::start`] opens a pty, points a symbolic link at its slave (the host opens
//! the link like `/dev/ttyUSB0`) and serves it from a thread. Every tick (`rate` Hz on
//! the wall clock, without drift) the thread reads what the host wrote, hands each frame
//! to the reference behaviour [`kite_protocol::device::Device`], advances the steering
//! motor and the kite ([`kite`]) and writes one State frame. Faults ([`fault`]) can be
//! set at any time through the [`DeviceSimHandle`], which also gives a [`Snapshot`] of
//! the device's truth and, with `log`, writes it to a CSV, one row per tick.
//!
//! Time: the device's clock is `k / rate` at tick `k` (so `device_time_us` and the kite's
//! integration grid are regular); the kite starts over at each Hello, parked until the
//! session's first armed command, so that a host's run is reproducible.

pub mod fault;
pub mod kite;
mod pty;

pub use fault::{ActiveFaults, Fault, FaultCommand, FaultError, FaultKind, FaultSpec};
pub use kite::{Encoders, Flight, KiteOptions, ENGAGED_START};
pub use kite_protocol::device::DeviceConfig;

use cosim_master::record::CsvRecorder;
use kite::{Kite, KiteEvent, Motor};
use kite_core::random::Stream;
use kite_protocol::device::{ConfigError, Device, Measurement};
use kite_protocol::{FrameError, FrameReader, Message};
use pty::Pty;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Random streams of the faults under the simulator's seed (the kite's disturbances have
/// their own seed and streams 1-4 of it).
const NOISE_STREAM: u64 = 101;
const DROP_STREAM: u64 = 102;
const CORRUPT_STREAM: u64 = 103;

/// Why the simulator cannot start or ended.
#[derive(Debug, thiserror::Error)]
pub enum DeviceSimError {
    /// A bad option.
    #[error("{0}")]
    Options(String),
    /// A bad device setting.
    #[error("device: {0}")]
    Device(#[from] ConfigError),
    /// A bad fault.
    #[error(transparent)]
    Fault(#[from] FaultError),
    /// The pseudo-terminal could not be made.
    #[error("pseudo-terminal: {0}")]
    Pty(serialport::Error),
    /// The link could not be made.
    #[error("{}: {source}", path.display())]
    Link {
        /// The link.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Something other than a symbolic link is in the link's place.
    #[error("{}: exists and is not a symbolic link; refusing to replace it", .0.display())]
    LinkOccupied(PathBuf),
    /// The CSV log could not be created.
    #[error("log: {0}")]
    Log(cosim_master::Error),
    /// The simulator's thread could not start or panicked.
    #[error("simulator thread: {0}")]
    Thread(String),
    /// Ctrl-C cannot be caught.
    #[error("cannot catch Ctrl-C: {0}")]
    Signal(String),
    /// The simulator has stopped: faults can no longer be set.
    #[error("the simulator has stopped")]
    Stopped,
}

/// How to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct SimOptions {
    /// The symbolic link the host opens (replaced if it is a link, never if a file).
    pub link: PathBuf,
    /// Ticks per second: State frames sent and host bytes read (default 100, in [1, 2000]).
    pub rate: f64,
    /// The device's watchdog, slew rate and identifier.
    pub device: DeviceConfig,
    /// Time constant of the steering motor's lag \[s\] (default 0.01; 0: none).
    pub motor_lag: f64,
    /// The kite.
    pub kite: KiteOptions,
    /// The encoders' signs and offsets.
    pub encoders: Encoders,
    /// Seed of the faults' random numbers (the kite's are `kite.disturbances.seed`).
    pub seed: u64,
    /// A CSV of the [`Snapshot`] at every tick.
    pub log: Option<PathBuf>,
    /// Faults from the start.
    pub faults: Vec<FaultSpec>,
    /// Print sessions, fault changes, the fail-safe and crashes to stderr.
    pub verbose: bool,
}

impl SimOptions {
    /// The defaults, serving through `link`.
    pub fn new(link: impl Into<PathBuf>) -> Self {
        SimOptions {
            link: link.into(),
            rate: 100.0,
            device: DeviceConfig::default(),
            motor_lag: 0.01,
            kite: KiteOptions::default(),
            encoders: Encoders::default(),
            seed: 1,
            log: None,
            faults: Vec::new(),
            verbose: true,
        }
    }

    /// Checks every option.
    pub fn validate(&self) -> Result<(), DeviceSimError> {
        if !(1.0..=2000.0).contains(&self.rate) {
            return Err(DeviceSimError::Options(format!(
                "rate {} Hz: must be in [1, 2000]",
                self.rate
            )));
        }
        if !(0.0..=1.0).contains(&self.motor_lag) {
            return Err(DeviceSimError::Options(format!(
                "motor lag {} s: must be in [0, 1]",
                self.motor_lag
            )));
        }
        self.device.validate()?;
        self.kite.validate().map_err(DeviceSimError::Options)?;
        self.encoders.validate().map_err(DeviceSimError::Options)?;
        for fault in &self.faults {
            fault.validate()?;
        }
        Ok(())
    }
}

/// The device's truth at one tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Device time \[s\] (0 at start).
    pub time: f64,
    /// Hellos received.
    pub sessions: u32,
    /// Device time of the last Hello (0 before the first) \[s\].
    pub session_start: f64,
    /// Device time at which the last command of this session was applied \[s\].
    pub last_command_time: Option<f64>,
    /// Its sequence number.
    pub last_command_seq: Option<u32>,
    /// The applied `u`.
    pub u_applied: f64,
    /// The motor position.
    pub motor_position: f64,
    /// Armed.
    pub armed: bool,
    /// Fail-safe latched.
    pub failsafe: bool,
    /// Frames received that the device could not use.
    pub bad_frames: u32,
    /// The kite's true θ \[rad\].
    pub theta: f64,
    /// True φ \[rad\].
    pub phi: f64,
    /// True ψ, wrapped \[rad\].
    pub psi: f64,
    /// Parked, flying or crashed.
    pub flight: Flight,
    /// The kite crashed (`flight == Crashed`).
    pub crashed: bool,
    /// State frames the device made (sent, dropped by a fault or by a full port).
    pub states: u64,
    /// The pty's slave being served (`None` while disconnected).
    pub port: Option<PathBuf>,
    /// The faults active.
    pub faults: ActiveFaults,
}

/// The log's columns after `time`, named so that `harness evaluate` reads the kite's
/// `plant.theta`, `plant.phi`, `plant.crashed` as it does a simulation's.
const LOG_COLUMNS: [&str; 13] = [
    "device.session",
    "device.session_start",
    "device.last_command_time",
    "device.last_command_seq",
    "device.u_applied",
    "device.motor_position",
    "device.armed",
    "device.failsafe",
    "device.bad_frames",
    "plant.theta",
    "plant.phi",
    "plant.psi",
    "plant.crashed",
];

impl Snapshot {
    /// The log row after `time` (absent values are NaN; Booleans 0/1).
    fn row(&self) -> [f64; 13] {
        [
            f64::from(self.sessions),
            self.session_start,
            self.last_command_time.unwrap_or(f64::NAN),
            self.last_command_seq.map_or(f64::NAN, f64::from),
            self.u_applied,
            self.motor_position,
            f64::from(u8::from(self.armed)),
            f64::from(u8::from(self.failsafe)),
            f64::from(self.bad_frames),
            self.theta,
            self.phi,
            self.psi,
            f64::from(u8::from(self.crashed)),
        ]
    }
}

/// What the handle and the thread share.
struct Shared {
    stop: AtomicBool,
    snapshot: Mutex<Snapshot>,
}

impl Shared {
    fn snapshot(&self) -> MutexGuard<'_, Snapshot> {
        self.snapshot.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The running simulator: ends and removes its link when stopped or dropped.
pub struct DeviceSimHandle {
    link: PathBuf,
    shared: Arc<Shared>,
    controls: mpsc::Sender<FaultCommand>,
    thread: Option<JoinHandle<()>>,
}

impl DeviceSimHandle {
    /// The link the host opens.
    pub fn link(&self) -> &Path {
        &self.link
    }

    /// The device's truth at the last tick.
    pub fn snapshot(&self) -> Snapshot {
        self.shared.snapshot().clone()
    }

    /// Adds a fault (in effect from the next tick).
    pub fn set_fault(&self, spec: FaultSpec) -> Result<(), DeviceSimError> {
        self.command(FaultCommand::Set(spec))
    }

    /// Polls the device until `done` holds of its snapshot, for at most `within`: the
    /// snapshot that did, or the last one seen when time ran out.
    pub fn wait_until(
        &self,
        within: std::time::Duration,
        done: impl Fn(&Snapshot) -> bool,
    ) -> Result<Snapshot, Box<Snapshot>> {
        let deadline = std::time::Instant::now() + within;
        loop {
            let snapshot = self.snapshot();
            if done(&snapshot) {
                return Ok(snapshot);
            }
            if std::time::Instant::now() >= deadline {
                return Err(Box::new(snapshot));
            }
            std::thread::yield_now();
        }
    }

    /// Removes every fault.
    pub fn clear_faults(&self) -> Result<(), DeviceSimError> {
        self.command(FaultCommand::Clear(None))
    }

    /// Sets or clears faults.
    pub fn command(&self, command: FaultCommand) -> Result<(), DeviceSimError> {
        if let FaultCommand::Set(spec) = &command {
            spec.validate()?;
        }
        self.controls
            .send(command)
            .map_err(|_| DeviceSimError::Stopped)
    }

    /// Serves until the process ends (the command line's way); returns only if the
    /// simulator's thread ended.
    pub fn wait(mut self) -> Result<(), DeviceSimError> {
        self.join()
    }

    /// Ends the simulator and removes the link.
    pub fn stop(mut self) -> Result<(), DeviceSimError> {
        self.shared.stop.store(true, Ordering::SeqCst);
        self.join()
    }

    /// Whether the simulator's thread is still serving.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    fn join(&mut self) -> Result<(), DeviceSimError> {
        match self.thread.take().map(JoinHandle::join) {
            Some(Err(_)) => Err(DeviceSimError::Thread("panicked".into())),
            _ => Ok(()),
        }
    }
}

impl Drop for DeviceSimHandle {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        let _ = self.join();
    }
}

/// The simulator's state, owned by its thread.
pub struct DeviceSim {
    options: SimOptions,
    shared: Arc<Shared>,
    controls: mpsc::Receiver<FaultCommand>,
    device: Device,
    motor: Motor,
    kite: Kite,
    pty: Option<Pty>,
    reconnect_failed: bool,
    reader: FrameReader,
    /// Received bytes and when the device sees them (latency).
    incoming: VecDeque<(f64, Vec<u8>)>,
    /// Frames and when they go out (latency).
    outgoing: VecDeque<(f64, Vec<u8>)>,
    faults: fault::FaultSet,
    active: ActiveFaults,
    noise: Stream,
    noise_credit: f64,
    drop: Stream,
    corrupt: Stream,
    /// The angles an encoder fault froze.
    frozen: Option<(f64, f64)>,
    /// The last State frame sent, for a replay.
    last_state: Option<Vec<u8>>,
    time: f64,
    session_start: f64,
    states: u64,
    log: Option<CsvRecorder>,
}

impl DeviceSim {
    /// Opens the pty, points `options.link` at it and serves it from a new thread.
    pub fn start(options: SimOptions) -> Result<DeviceSimHandle, DeviceSimError> {
        options.validate()?;
        let device = Device::new(options.device, 0.0)?;
        let log = match &options.log {
            Some(path) => {
                let columns: Vec<String> = LOG_COLUMNS.iter().map(|c| c.to_string()).collect();
                Some(CsvRecorder::create(path, &columns).map_err(DeviceSimError::Log)?)
            }
            None => None,
        };
        let pty = Pty::open()?;
        pty::point_link(&options.link, pty.path())?;
        let kite = Kite::parked(options.kite, 0.0);
        let (theta, phi, psi) = kite.true_angles();
        let mut faults = fault::FaultSet::default();
        for spec in &options.faults {
            faults.command(0.0, FaultCommand::Set(*spec));
        }
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            snapshot: Mutex::new(Snapshot {
                time: 0.0,
                sessions: 0,
                session_start: 0.0,
                last_command_time: None,
                last_command_seq: None,
                u_applied: 0.0,
                motor_position: 0.0,
                armed: false,
                failsafe: false,
                bad_frames: 0,
                theta,
                phi,
                psi,
                flight: Flight::Parked,
                crashed: false,
                states: 0,
                port: Some(pty.path().to_path_buf()),
                faults: ActiveFaults::default(),
            }),
        });
        let (sender, receiver) = mpsc::channel();
        let link = options.link.clone();
        if options.verbose {
            eprintln!(
                "device-sim: serving {} as {}",
                pty.path().display(),
                link.display()
            );
        }
        let seed = options.seed;
        let mut sim = DeviceSim {
            motor: Motor {
                lag: options.motor_lag,
                position: 0.0,
            },
            options,
            shared: Arc::clone(&shared),
            controls: receiver,
            device,
            kite,
            pty: Some(pty),
            reconnect_failed: false,
            reader: FrameReader::new(),
            incoming: VecDeque::new(),
            outgoing: VecDeque::new(),
            faults,
            active: ActiveFaults::default(),
            noise: Stream::new(seed, NOISE_STREAM),
            noise_credit: 0.0,
            drop: Stream::new(seed, DROP_STREAM),
            corrupt: Stream::new(seed, CORRUPT_STREAM),
            frozen: None,
            last_state: None,
            time: 0.0,
            session_start: 0.0,
            states: 0,
            log,
        };
        let thread = std::thread::Builder::new()
            .name("device-sim".into())
            .spawn(move || sim.serve())
            .map_err(|e| DeviceSimError::Thread(e.to_string()))?;
        Ok(DeviceSimHandle {
            link,
            shared,
            controls: sender,
            thread: Some(thread),
        })
    }

    /// Ticks on the wall clock until stopped: tick `k` runs at `k / rate` seconds after
    /// the start (missed ticks are skipped, the schedule does not drift).
    fn serve(&mut self) {
        let began = Instant::now();
        let period = 1.0 / self.options.rate;
        let mut k: u64 = 0;
        while !self.shared.stop.load(Ordering::SeqCst) {
            let due = began + Duration::from_secs_f64(k as f64 * period);
            let now = Instant::now();
            match due.checked_duration_since(now) {
                Some(wait) => std::thread::sleep(wait),
                None => {
                    let late = now.duration_since(due).as_secs_f64();
                    if late >= period {
                        k += (late / period) as u64;
                    }
                }
            }
            self.tick(k as f64 * period);
            k += 1;
        }
    }

    fn say(&self, message: &str) {
        if self.options.verbose {
            eprintln!("device-sim: t = {:.2} s: {message}", self.time);
        }
    }

    /// One tick at device time `t`.
    fn tick(&mut self, t: f64) {
        while let Ok(command) = self.controls.try_recv() {
            self.faults.command(t, command);
        }
        let h = (t - self.time).max(0.0);
        self.time = t;
        let active = self.faults.active(t, t - self.session_start);
        if active != self.active {
            self.say(&format!("faults: {}", active.describe()));
            self.active = active;
        }
        // The motor held the applied u since the last tick; the kite flew its mean.
        let u_mean = self.motor.advance(self.device.u_applied(), h);
        if let KiteEvent::Crashed(report) = self.kite.advance(h, u_mean) {
            self.say(&report);
        }
        self.connect(active.disconnect);
        if !active.stall {
            let failsafe = self.device.failsafe();
            self.receive(t, &active);
            self.device.update(t);
            if self.device.failsafe() != failsafe {
                self.say(if failsafe {
                    "fail-safe cleared"
                } else {
                    "fail-safe latched: no command within the watchdog"
                });
            }
            self.send(t, h, &active);
        }
        self.record();
    }

    /// Closes the pty for a disconnect, or opens a new one after it.
    fn connect(&mut self, disconnect: bool) {
        if disconnect {
            if let Some(pty) = self.pty.take() {
                pty::remove_link(&self.options.link, pty.path());
                drop(pty);
                self.outgoing.clear();
                self.reader = FrameReader::new();
                self.say("disconnected: pty closed, link removed");
            }
        } else if self.pty.is_none() {
            let opened = Pty::open().and_then(|pty| {
                pty::point_link(&self.options.link, pty.path())?;
                Ok(pty)
            });
            match opened {
                Ok(pty) => {
                    self.say(&format!(
                        "reconnected: serving {} as {}",
                        pty.path().display(),
                        self.options.link.display()
                    ));
                    self.pty = Some(pty);
                    self.reconnect_failed = false;
                }
                Err(e) if !self.reconnect_failed => {
                    self.say(&format!("cannot reconnect (retrying every tick): {e}"));
                    self.reconnect_failed = true;
                }
                Err(_) => {}
            }
        }
    }

    /// Reads the host's bytes and hands the frames that are due to the device.
    fn receive(&mut self, t: f64, active: &ActiveFaults) {
        if let Some(pty) = &mut self.pty {
            let mut bytes = Vec::new();
            pty.read_available(&mut bytes);
            // A deaf device's receiver drops what arrives.
            if !bytes.is_empty() && !active.deaf {
                self.incoming.push_back((t + active.latency, bytes));
            }
        }
        while self.incoming.front().is_some_and(|(due, _)| *due <= t) {
            if let Some((_, bytes)) = self.incoming.pop_front() {
                for frame in self.reader.push(&bytes) {
                    self.handle(t, frame, active);
                }
            }
        }
    }

    fn handle(&mut self, t: f64, frame: Result<Message, FrameError>, active: &ActiveFaults) {
        let sessions = self.device.sessions();
        let hello = match frame {
            Ok(Message::Hello { seq }) => Some(seq),
            _ => None,
        };
        let reply = self.device.receive(t, frame);
        if self.device.sessions() != sessions {
            self.session_start = t;
            self.kite = Kite::parked(self.options.kite, self.motor.position);
            self.frozen = None;
            self.say(&format!(
                "session {} (Hello seq {}): kite parked at its start",
                self.device.sessions(),
                hello.unwrap_or(0)
            ));
        }
        if self.device.armed() && self.kite.flight == Flight::Parked {
            self.kite.release(self.motor.position);
            self.say("armed: kite released");
        }
        if let Some(mut reply) = reply {
            if let Message::HelloAck { seq, .. } = &mut reply {
                *seq = seq.wrapping_add(active.hello_seq);
            }
            let bytes = match active.version {
                Some(v) => kite_protocol::encode_with_version(&reply, v),
                None => kite_protocol::encode(&reply),
            };
            self.outgoing.push_back((t + active.latency, bytes));
        }
    }

    /// Makes this tick's State frame (or replays the last one) and writes what is due,
    /// with any noise.
    fn send(&mut self, t: f64, h: f64, active: &ActiveFaults) {
        match (&self.last_state, active.replay) {
            (Some(frame), true) => self.outgoing.push_back((t + active.latency, frame.clone())),
            _ => self.send_state(t, active),
        }
        self.write_due(t, h, active);
    }

    /// Makes this tick's State frame.
    fn send_state(&mut self, t: f64, active: &ActiveFaults) {
        let measured = self.kite.measured();
        let (theta, phi) = if active.encoder_fault {
            *self.frozen.get_or_insert(measured)
        } else {
            self.frozen = None;
            measured
        };
        let (angle_1, angle_2) = self.options.encoders.read(theta, phi);
        let measurement = if active.implausible {
            Measurement {
                angle_1: 3e38,
                angle_2: -3e38,
                motor_position: 1e30,
                encoder_fault: false,
            }
        } else {
            Measurement {
                angle_1,
                angle_2,
                motor_position: self.motor.position,
                encoder_fault: active.encoder_fault,
            }
        };
        let mut state = self.device.state(t, &measurement);
        if active.implausible {
            // The device clamps its motor position: a broken one does not.
            state.motor_position = 1e30;
        }
        self.states += 1;
        let message = Message::State(state);
        self.last_state = Some(kite_protocol::encode(&message));
        if !(active.drop > 0.0 && self.drop.uniform() < active.drop) {
            let bytes = if active.corrupt > 0.0 && self.corrupt.uniform() < active.corrupt {
                let index = (self.corrupt.uniform() * 64.0) as usize;
                let bit = (self.corrupt.uniform() * 8.0) as u32;
                kite_protocol::encode_corrupted(&message, index, bit)
            } else {
                kite_protocol::encode(&message)
            };
            self.outgoing.push_back((t + active.latency, bytes));
        }
    }

    /// Writes what is due, with any noise.
    fn write_due(&mut self, t: f64, h: f64, active: &ActiveFaults) {
        let mut out = Vec::new();
        while self.outgoing.front().is_some_and(|(due, _)| *due <= t) {
            if let Some((_, bytes)) = self.outgoing.pop_front() {
                out.extend(bytes);
            }
        }
        self.noise_credit += active.noise * h;
        while self.noise_credit >= 1.0 {
            self.noise_credit -= 1.0;
            let at = ((self.noise.uniform() * (out.len() + 1) as f64) as usize).min(out.len());
            out.insert(at, (self.noise.uniform() * 256.0) as u8);
        }
        if let Some(pty) = &mut self.pty {
            pty.write(&out);
        }
    }

    /// Publishes the snapshot and logs it.
    fn record(&mut self) {
        let (theta, phi, psi) = self.kite.true_angles();
        let applied = self.device.applied();
        let snapshot = Snapshot {
            time: self.time,
            sessions: self.device.sessions(),
            session_start: self.session_start,
            last_command_time: applied.map(|a| a.time),
            last_command_seq: applied.map(|a| a.seq),
            u_applied: self.device.u_applied(),
            motor_position: self.motor.position,
            armed: self.device.armed(),
            failsafe: self.device.failsafe(),
            bad_frames: self.device.bad_frames(),
            theta,
            phi,
            psi,
            flight: self.kite.flight,
            crashed: self.kite.flight == Flight::Crashed,
            states: self.states,
            port: self.pty.as_ref().map(|p| p.path().to_path_buf()),
            faults: self.active,
        };
        if let Some(log) = &mut self.log {
            if let Err(e) = log.row(snapshot.time, &snapshot.row()) {
                self.log = None;
                self.say(&format!("log stopped: {e}"));
            }
        }
        *self.shared.snapshot() = snapshot;
    }
}

impl Drop for DeviceSim {
    /// Removes the link however the thread ends.
    fn drop(&mut self) {
        if let Some(pty) = &self.pty {
            pty::remove_link(&self.options.link, pty.path());
        }
    }
}

/// The command line's loop: serves `options` until Ctrl-C (which removes the link), taking
/// fault lines (`noise=200`, `stall@5+1`, `clear`, ...) from stdin as they come; a bad line
/// is reported and ignored. The end of stdin leaves the simulator serving.
pub fn serve_until_interrupted(options: SimOptions) -> Result<(), DeviceSimError> {
    let handle = DeviceSim::start(options)?;
    let (interrupted, interrupt) = mpsc::channel::<()>();
    ctrlc::set_handler(move || {
        let _ = interrupted.send(());
    })
    .map_err(|e| DeviceSimError::Signal(e.to_string()))?;
    let controls = handle.controls.clone();
    std::thread::Builder::new()
        .name("device-sim-stdin".into())
        .spawn(move || {
            for line in std::io::stdin().lines() {
                let Ok(line) = line else { break };
                if line.trim().is_empty() {
                    continue;
                }
                match line.parse::<FaultCommand>() {
                    Ok(command) => {
                        if controls.send(command).is_err() {
                            break;
                        }
                    }
                    Err(e) => eprintln!("device-sim: {e}"),
                }
            }
        })
        .map_err(|e| DeviceSimError::Thread(e.to_string()))?;
    loop {
        match interrupt.recv_timeout(Duration::from_millis(500)) {
            Ok(()) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) if !handle.is_running() => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
    }
    handle.stop()
}
