//! The monitor's hub: a thread of its own that takes the run's rows off the live feed,
//! keeps what the page shows (the last 10 s of track, cross-track statistics, laps, the
//! loop's jitter) and, 20 times a second, hands every client the new state. A client whose
//! queue is full is dropped: the hub never waits for one.

use super::Flight;
use cosim_master::live::{Applied, Forcing, LiveEvent, LiveReceiver};
use cosim_master::{Error, Result};
use kite_analysis::metrics::Tracker;
use kite_analysis::plot::azimuth_elevation;
use serde_json::{json, Value};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How often clients get the state.
pub const PUBLISH_EVERY: Duration = Duration::from_millis(50);
/// The track the page draws, and the window of the jitter percentiles \[s\].
pub const TRACK_SECONDS: f64 = 10.0;
/// Seconds after the start that the cross-track RMS leaves out (as `harness evaluate`).
pub const SETTLE_SECONDS: f64 = 10.0;
/// States a client may have queued before it counts as gone (0.4 s of updates).
const CLIENT_QUEUE: usize = 8;
/// The most jitter samples kept (10 s at 200 Hz).
const JITTER_SAMPLES: usize = 2000;
/// Points of the desired path sent to the page.
const PATH_POINTS: usize = 512;

/// The kite component's outputs the page shows (the plant has the first two, the
/// hardware adapter all of them), read by [`Hub::state_json`].
pub const KITE_SHOWN: [&str; 10] = [
    "theta",
    "phi",
    "u_applied",
    "link_ok",
    "state_age",
    "failsafe",
    "armed",
    "bad_frames",
    "device_bad_frames",
    "encoder_fault",
];
/// The controller's outputs the page shows.
pub const CONTROLLER_SHOWN: [&str; 6] = [
    "u",
    "theta_hat",
    "phi_hat",
    "s_vtp",
    "delay",
    "delay_confidence",
];

/// A control command of the page.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Neutral,
    Resume,
}

impl Action {
    pub fn name(self) -> &'static str {
        match self {
            Action::Neutral => "neutral",
            Action::Resume => "resume",
        }
    }
}

/// What became of a command.
#[derive(Debug, Clone, PartialEq)]
pub enum Fate {
    /// The master has not taken it up yet.
    Pending,
    /// In force from the step that starts at this time \[s\].
    InForce(f64),
    /// The master refused it (why).
    Refused(String),
    /// A later command replaced it before the master took it up.
    Superseded,
}

/// A control command and what the master did with it.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    pub action: Action,
    /// The client that sent it.
    pub by: SocketAddr,
    generation: u64,
    pub fate: Fate,
}

/// Commands kept for [`Hub::commands`].
const COMMANDS_KEPT: usize = 64;

/// What the hub shares with the clients' threads.
#[derive(Default)]
struct Shared {
    /// `[t, azimuth, elevation]` of the last [`TRACK_SECONDS`] \[s, deg, deg\].
    history: VecDeque<[f64; 3]>,
    clients: Vec<SyncSender<Arc<str>>>,
    latest: Option<Arc<str>>,
    ended: Option<String>,
    /// The commands, oldest first (the last [`COMMANDS_KEPT`]).
    commands: Vec<Command>,
    /// Neutral is in force.
    neutral: bool,
    dropped_clients: u64,
}

/// The monitor's state, shared by the hub thread and the server's threads.
pub struct Hub {
    flight: Flight,
    token_required: bool,
    forcing: Arc<Forcing>,
    setup: String,
    shared: Mutex<Shared>,
}

/// The columns the hub reads, by their place in the row.
#[derive(Debug, Default, Clone)]
struct Columns {
    names: Vec<String>,
}

impl Columns {
    fn find(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}

/// Rounds for the page: a thousandth of the unit is more than it draws.
fn round3(x: f64) -> Value {
    if x.is_finite() {
        json!((x * 1000.0).round() / 1000.0)
    } else {
        Value::Null
    }
}

/// What the hub thread alone keeps.
struct Tracking {
    columns: Columns,
    values: Vec<f64>,
    time: f64,
    steps: u64,
    tracker: Tracker,
    cross_track_deg: f64,
    sum_squares: f64,
    counted: u64,
    lateness: VecDeque<(f64, f64)>,
    overruns: u64,
    new_points: Vec<[f64; 3]>,
}

impl Hub {
    pub fn new(flight: Flight, token_required: bool, forcing: Arc<Forcing>) -> Arc<Hub> {
        let setup = setup_json(&flight, token_required).to_string();
        Arc::new(Hub {
            flight,
            token_required,
            forcing,
            setup,
            shared: Mutex::new(Shared::default()),
        })
    }

    fn shared(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Starts the hub thread on the run's feed.
    pub fn spawn(
        self: &Arc<Self>,
        receiver: LiveReceiver,
        stop: Arc<AtomicBool>,
    ) -> Result<std::thread::JoinHandle<()>> {
        let hub = Arc::clone(self);
        std::thread::Builder::new()
            .name("monitor-hub".into())
            .spawn(move || hub.run(receiver, &stop))
            .map_err(|e| Error::Usage(format!("monitor: cannot start its thread: {e}")))
    }

    fn run(&self, receiver: LiveReceiver, stop: &AtomicBool) {
        let mut tracking = Tracking {
            columns: Columns::default(),
            values: Vec::new(),
            time: f64::NAN,
            steps: 0,
            tracker: Tracker::default(),
            cross_track_deg: f64::NAN,
            sum_squares: 0.0,
            counted: 0,
            lateness: VecDeque::new(),
            overruns: 0,
            new_points: Vec::new(),
        };
        let mut next = Instant::now();
        let mut connected = true;
        while !stop.load(Ordering::Relaxed) {
            let wait = next.saturating_duration_since(Instant::now());
            if connected {
                match receiver.events.recv_timeout(wait) {
                    Ok(event) => self.take(&mut tracking, event),
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => connected = false,
                }
            } else {
                std::thread::sleep(wait);
            }
            let now = Instant::now();
            if now >= next {
                self.catch_the_end(&mut tracking, &receiver);
                self.publish(&mut tracking, receiver.dropped());
                next = (next + PUBLISH_EVERY).max(now);
            }
        }
        // Stopped (the run is over and the monitor dropped): the rows still queued, then
        // one last state, which the clients' threads write before they end.
        self.catch_the_end(&mut tracking, &receiver);
        // A monitor stopped without the run's end (a run that failed to start, say).
        self.shared()
            .ended
            .get_or_insert_with(|| "the harness stopped serving".into());
        self.publish(&mut tracking, receiver.dropped());
        // Dropping the clients' senders ends their threads.
        self.shared().clients.clear();
    }

    /// Once the run has ended: takes every row still queued, then the end itself, even if
    /// its event found the channel full.
    fn catch_the_end(&self, tracking: &mut Tracking, receiver: &LiveReceiver) {
        let Some(outcome) = receiver.ended() else {
            return;
        };
        while let Ok(event) = receiver.events.try_recv() {
            self.take(tracking, event);
        }
        self.shared().ended.get_or_insert(outcome);
    }

    fn take(&self, tracking: &mut Tracking, event: LiveEvent) {
        match event {
            LiveEvent::Columns(names) => tracking.columns = Columns { names },
            LiveEvent::Row(row) => {
                tracking.time = row.time;
                tracking.values = row.values;
                tracking.steps = row.steps as u64;
                tracking.overruns = row.overruns as u64;
                if let Some(late) = row.lateness {
                    tracking.lateness.push_back((row.time, late));
                }
                while tracking.lateness.len() > JITTER_SAMPLES
                    || tracking
                        .lateness
                        .front()
                        .is_some_and(|(t, _)| *t < row.time - TRACK_SECONDS)
                {
                    tracking.lateness.pop_front();
                }
                let kite = &self.flight.kite;
                let theta = value(tracking, &format!("{kite}.theta"));
                let phi = value(tracking, &format!("{kite}.phi"));
                if theta.is_finite() && phi.is_finite() {
                    let (az, el) = azimuth_elevation(theta, phi);
                    tracking.new_points.push([row.time, az, el]);
                    if let Some(path) = &self.flight.path {
                        let distance = tracking.tracker.add(path, theta, phi).to_degrees();
                        tracking.cross_track_deg = distance;
                        // As `harness evaluate` counts: from t = 10 s.
                        if row.time >= SETTLE_SECONDS {
                            tracking.sum_squares += distance * distance;
                            tracking.counted += 1;
                        }
                    }
                }
            }
            LiveEvent::Ended(outcome) => self.shared().ended = Some(outcome),
        }
    }

    fn publish(&self, tracking: &mut Tracking, dropped_rows: u64) {
        let mut shared = self.shared();
        self.follow_commands(&mut shared);
        let new_points = std::mem::take(&mut tracking.new_points);
        shared.history.extend(new_points.iter().copied());
        let now = tracking.time;
        while shared
            .history
            .front()
            .is_some_and(|p| p[0] < now - TRACK_SECONDS)
        {
            shared.history.pop_front();
        }
        let state = Arc::<str>::from(self.state_json(tracking, &shared, &new_points, dropped_rows));
        shared.latest = Some(Arc::clone(&state));
        let before = shared.clients.len();
        shared
            .clients
            .retain(|client| match client.try_send(Arc::clone(&state)) {
                Ok(()) => true,
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
            });
        shared.dropped_clients += (before - shared.clients.len()) as u64;
    }

    /// Follows the commands until the master has applied or refused them, and says so.
    fn follow_commands(&self, shared: &mut Shared) {
        let forcing = &self.forcing;
        let mut newest_taken = None;
        for (k, command) in shared.commands.iter_mut().enumerate().rev() {
            if command.fate != Fate::Pending {
                newest_taken.get_or_insert(k);
                continue;
            }
            let fate = match forcing.applied(command.generation) {
                Some(Applied::From { time }) => Fate::InForce(time),
                Some(Applied::Refused(why)) => Fate::Refused(why),
                None if newest_taken.is_some() => Fate::Superseded,
                // The master reports every set it took before it ends.
                None if shared.ended.is_some() => {
                    Fate::Refused("the run ended before its next step".into())
                }
                None => continue,
            };
            match &fate {
                Fate::InForce(time) => eprintln!(
                    "monitor: {} from {} in force from t = {time} s",
                    command.action.name(),
                    command.by
                ),
                Fate::Refused(why) => eprintln!(
                    "monitor: {} from {} refused by the master: {why}",
                    command.action.name(),
                    command.by
                ),
                _ => {}
            }
            command.fate = fate;
            newest_taken.get_or_insert(k);
        }
        // Neutral holds from a neutral in force until a resume in force.
        if let Some(last) = shared
            .commands
            .iter()
            .rev()
            .find(|c| matches!(c.fate, Fate::InForce(_)))
        {
            shared.neutral = last.action == Action::Neutral;
        }
    }

    /// Every command so far (the last 64), oldest first, with its fate.
    pub fn commands(&self) -> Vec<Command> {
        let mut shared = self.shared();
        self.follow_commands(&mut shared);
        shared.commands.clone()
    }

    fn state_json(
        &self,
        tracking: &Tracking,
        shared: &Shared,
        new_points: &[[f64; 3]],
        dropped_rows: u64,
    ) -> String {
        let kite = &self.flight.kite;
        let controller = self.flight.controller.as_deref().unwrap_or("controller");
        let of = |component: &str, name: &str| value(tracking, &format!("{component}.{name}"));
        let position = |theta: f64, phi: f64| {
            if theta.is_finite() && phi.is_finite() {
                let (az, el) = azimuth_elevation(theta, phi);
                json!([round3(az), round3(el)])
            } else {
                Value::Null
            }
        };
        let target = self.flight.path.as_ref().and_then(|path| {
            let s = of(controller, "s_vtp");
            s.is_finite().then(|| {
                let (theta, phi) = kite_core::sphere::angles(&path.point(s));
                position(theta, phi)
            })
        });
        let boolean = |x: f64| {
            if x.is_finite() {
                json!(x != 0.0)
            } else {
                Value::Null
            }
        };
        let mut late: Vec<f64> = tracking.lateness.iter().map(|(_, l)| *l).collect();
        late.sort_by(f64::total_cmp);
        // As the run's own loop timing counts them (nearest rank).
        let quantile_ms = |q: f64| {
            if late.is_empty() {
                Value::Null
            } else {
                round3(cosim_master::realtime::quantile(&late, q) * 1e3)
            }
        };
        let rms =
            (tracking.counted > 0).then(|| (tracking.sum_squares / tracking.counted as f64).sqrt());
        let command = shared.commands.last().map(|c| {
            json!({
                "action": c.action.name(),
                "by": c.by.to_string(),
                "in_force_from": match &c.fate { Fate::InForce(time) => json!(time), _ => Value::Null },
                "refused": match &c.fate {
                    Fate::Refused(why) => json!(why),
                    Fate::Superseded => json!("replaced by a later command"),
                    _ => Value::Null,
                },
            })
        });
        json!({
            "t": round3(tracking.time),
            "steps": tracking.steps,
            "ended": shared.ended,
            "kite": position(of(kite, "theta"), of(kite, "phi")),
            "predicted": position(of(controller, "theta_hat"), of(controller, "phi_hat")),
            "target": target,
            "track": track_json(new_points.iter()),
            "u": round3(of(controller, "u")),
            "u_applied": round3(of(kite, "u_applied")),
            "link_ok": boolean(of(kite, "link_ok")),
            "state_age_ms": round3(of(kite, "state_age") * 1e3),
            "failsafe": boolean(of(kite, "failsafe")),
            "armed": boolean(of(kite, "armed")),
            "bad_frames": round3(of(kite, "bad_frames")),
            "device_bad_frames": round3(of(kite, "device_bad_frames")),
            "encoder_fault": boolean(of(kite, "encoder_fault")),
            "delay": round3(of(controller, "delay")),
            "delay_confidence": round3(of(controller, "delay_confidence")),
            "laps": self.flight.path.as_ref().map(|p| tracking.tracker.laps(p)),
            "cross_track_deg": round3(tracking.cross_track_deg),
            "cross_track_rms_deg": rms.map_or(Value::Null, round3),
            "jitter_p50_ms": quantile_ms(0.5),
            "jitter_p99_ms": quantile_ms(0.99),
            "overruns": tracking.overruns,
            "dropped_rows": dropped_rows,
            "clients": shared.clients.len(),
            "dropped_clients": shared.dropped_clients,
            "control": {
                "neutral": shared.neutral,
                "token_required": self.token_required,
                "last": command,
            },
        })
        .to_string()
    }

    /// A new client: the setup and the track so far, then every state from the queue.
    pub fn subscribe(&self) -> (String, String, Receiver<Arc<str>>) {
        let (sender, receiver) = sync_channel(CLIENT_QUEUE);
        let mut shared = self.shared();
        let history = track_json(shared.history.iter()).to_string();
        shared.clients.push(sender);
        (self.setup.clone(), history, receiver)
    }

    /// The newest state (`{}` before the first).
    pub fn latest(&self) -> Arc<str> {
        self.shared()
            .latest
            .clone()
            .unwrap_or_else(|| Arc::from("{}"))
    }

    /// Puts `action` in force from the master's next step; `Err` with why not.
    pub fn command(&self, action: Action, by: SocketAddr) -> std::result::Result<u64, String> {
        let mut shared = self.shared();
        if let Some(outcome) = &shared.ended {
            return Err(format!("the run is over ({outcome})"));
        }
        let pins = match action {
            Action::Neutral => self.flight.neutral.clone(),
            Action::Resume => self.flight.resume.clone(),
        };
        let generation = self.forcing.set(pins);
        if shared.commands.len() >= COMMANDS_KEPT {
            shared.commands.remove(0);
        }
        shared.commands.push(Command {
            action,
            by,
            generation,
            fate: Fate::Pending,
        });
        eprintln!("monitor: {} requested by {by}", action.name());
        Ok(generation)
    }
}

/// Track points `[t, azimuth, elevation]` as the page reads them.
fn track_json<'a>(points: impl Iterator<Item = &'a [f64; 3]>) -> Value {
    points
        .map(|p| json!([round3(p[0]), round3(p[1]), round3(p[2])]))
        .collect()
}

fn value(tracking: &Tracking, name: &str) -> f64 {
    tracking
        .columns
        .find(name)
        .and_then(|i| tracking.values.get(i).copied())
        .unwrap_or(f64::NAN)
}

/// What the page needs once: names, the path, whether control needs a token.
fn setup_json(flight: &Flight, token_required: bool) -> Value {
    let path = flight.path.as_ref().map(|path| {
        let n = PATH_POINTS;
        (0..=n)
            .map(|k| {
                let s = path.length() * k as f64 / n as f64;
                let (theta, phi) = kite_core::sphere::angles(&path.point(s));
                let (az, el) = azimuth_elevation(theta, phi);
                json!([round3(az), round3(el)])
            })
            .collect::<Vec<_>>()
    });
    json!({
        "system": flight.system,
        "kite": flight.kite,
        "controller": flight.controller,
        "adapter": flight.neutral.iter().any(|p| p.variable == "arm"),
        "token_required": token_required,
        "path": path,
        "track_seconds": TRACK_SECONDS,
        "settle_seconds": SETTLE_SECONDS,
    })
}
