//! The serial link to the ground station (no FMI here): open and lock the port, the
//! handshake, a reader thread that keeps only the newest state, and commands.
//!
//! The reader thread owns a duplicate of the port's descriptor and decodes every byte that
//! arrives; the FMU's step only copies the newest state out of [`Shared`], so a step never
//! waits for the device longer than the port's write timeout.
//!
//! **What counts as fresh.** A state is taken only if it is newer than the last one by
//! the device's own counters (its `seq` newer, its clock later, and not further ahead than
//! the host's clock allows), and if every field is plausible (calibrated angles on the
//! sphere, steering in [-1, 1], no command acknowledged that was never sent); anything else
//! is a bad frame. A state's age comes from the device's clock: the host maps it with the
//! least transit offset seen ([`DeviceClock`]), so states that arrive later than before
//! are older than their receipt says. The commands' side is checked by their echo: every
//! State reports the last command the device applied, and a device that applies none of
//! the commands sent for a while (it stopped reading, or the link is late both ways) is
//! found from the send times.

use kite_protocol::{
    encode, seq_is_newer, Command, FrameError, FrameReader, Message, State, VERSION,
};
use serialport::{ClearBuffer, ErrorKind, SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long the reader waits for bytes before it looks at its stop flag again.
const READ_TIMEOUT: Duration = Duration::from_millis(20);
/// How long sending one command may block when the device does not read: a step must not
/// hang on a frozen device.
const WRITE_TIMEOUT: Duration = Duration::from_millis(5);
/// The Hello is repeated at this interval until the device answers (a device that booted
/// while the first one was on the line still gets one).
const HELLO_INTERVAL: Duration = Duration::from_millis(100);
/// The neutral, disarmed command is sent this many times when the link closes, so that one
/// corrupted frame does not leave the motor armed until its watchdog fires.
const FAREWELL_COMMANDS: usize = 3;
/// How long closing waits for the farewell to leave the port. Then pending output is
/// discarded: closing a tty with output pending can block for its `closing_wait` (30 s by
/// default) on a USB device whose firmware stopped reading.
const DRAIN_TIMEOUT: Duration = Duration::from_millis(100);

/// Each open's Hello has its own sequence number, so an answer to an earlier session's
/// Hello is never taken for this one's.
static NEXT_HELLO: AtomicU32 = AtomicU32::new(1);
/// Commands not yet applied whose send times are kept, to age the device's echo: one per
/// [`SENT_GRANULARITY`] at most, so that they cover the longest `link_timeout` (60 s)
/// whatever the master's rate. Applied ones are dropped; an unapplied one never is.
const SENT_KEPT: usize = 16_384;
/// Commands sent closer together than this share the first one's entry (its send time
/// ages them: at most this much younger than they are).
const SENT_GRANULARITY: Duration = Duration::from_millis(5);
/// How fast the device's clock may run slow against the host's [s/s]: 0.5 %, a ceramic
/// resonator's tolerance (a clock that runs fast needs no allowance). A state that
/// arrives later than before is seen late until the offset has crept that far (60 s for
/// 0.3 s).
const CLOCK_DRIFT: f64 = 5e-3;
/// How far the device's clock may run ahead of the host's between two states \[s\]: more
/// would make the states after it look older than they are.
const CLOCK_JUMP: f64 = 0.1;
/// Calibrated angles this far outside the sphere's ranges (θ in [0, π], φ in [-π, π])
/// are still plausible \[rad\]: a kite parked downwind with zeroed encoders reads θ
/// slightly below 0 with noise and a small offset error.
const ANGLE_MARGIN: f64 = 0.1;

/// The encoder calibration: `theta = theta_sign (angle_1 - theta_offset)`, likewise φ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    /// `(theta_offset, theta_sign)`.
    pub theta: (f64, f64),
    /// `(phi_offset, phi_sign)`.
    pub phi: (f64, f64),
}

impl Calibration {
    /// The calibrated `(θ, φ)` of a state.
    pub fn angles(&self, state: &State) -> (f64, f64) {
        let (theta_offset, theta_sign) = self.theta;
        let (phi_offset, phi_sign) = self.phi;
        (
            theta_sign * (f64::from(state.angle_1) - theta_offset),
            phi_sign * (f64::from(state.angle_2) - phi_offset),
        )
    }
}

/// What the link needs to open.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkConfig {
    /// The port's path, e.g. `/dev/ttyUSB0` or a `/dev/serial/by-id/...` link.
    pub port: String,
    /// Baud rate.
    pub baud: u32,
    /// How long the device has to answer the handshake and send its first state.
    pub handshake_timeout: Duration,
    /// The encoders' calibration (states whose calibrated angles are off the sphere are
    /// refused).
    pub calibration: Calibration,
}

/// Why the link could not be opened or used. Every message names the port and says what
/// to check.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LinkError {
    #[error("no serial port at \"{port}\" ({detail}): is the ground station plugged in, and is the path right?")]
    Missing { port: String, detail: String },
    #[error("serial port \"{port}\" is busy ({detail}): another program or another instance of this FMU has it open")]
    Busy { port: String, detail: String },
    #[error("no permission to open \"{port}\" ({detail}): add the user to the port's group (often dialout)")]
    Permission { port: String, detail: String },
    #[error("cannot open serial port \"{port}\": {detail}")]
    Open { port: String, detail: String },
    #[error("the device at \"{port}\" did not answer the handshake within {timeout_s} s ({bytes} bytes received, {bad_frames} bad frames): check the baud rate ({baud}) and that it runs the kitefmu ground-station firmware")]
    NoAnswer {
        port: String,
        timeout_s: f64,
        bytes: u64,
        bad_frames: u64,
        baud: u32,
    },
    #[error("the device at \"{port}\" speaks protocol version {found}, this FMU speaks version {VERSION}: update the firmware or the FMU")]
    Version { port: String, found: u8 },
    #[error(
        "the device at \"{port}\" answered the handshake but sent no state within {timeout_s} s"
    )]
    NoState { port: String, timeout_s: f64 },
    #[error("the device at \"{port}\" answered the handshake, but every state it sent within {timeout_s} s reports an encoder fault")]
    EncoderFault { port: String, timeout_s: f64 },
    #[error("the device at \"{port}\" answered the handshake for sequence number {got}, not for this Hello's {expected} (another host's session, or a firmware that does not echo it)")]
    HelloMismatch {
        port: String,
        expected: u32,
        got: u32,
    },
    #[error("the device at \"{port}\" sends states but did not answer the Hello within {timeout_s} s: its firmware does not do the handshake of protocol version {VERSION}")]
    NoHelloAck { port: String, timeout_s: f64 },
    #[error("every state the device at \"{port}\" sent within {timeout_s} s was refused ({count} of them), the last because {why}: check the encoder calibration (theta_offset, theta_sign, phi_offset, phi_sign) and the firmware")]
    Refused {
        port: String,
        timeout_s: f64,
        count: u64,
        why: String,
    },
    #[error("the link to \"{port}\" failed: {detail}")]
    Failed { port: String, detail: String },
}

/// A state, when the reader decoded it (host clock) and its calibrated angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Received {
    pub state: State,
    pub at: Instant,
    /// `at` in host seconds since the link's start.
    pub received: f64,
    /// Calibrated θ \[rad\].
    pub theta: f64,
    /// Calibrated φ \[rad\].
    pub phi: f64,
}

/// The device's clock mapped to the host's: `host = device + offset`, with the least
/// transit offset seen (the state that travelled fastest), allowed to creep up at the
/// crystal drift `CLOCK_DRIFT`. A state that arrives later than that is older than its
/// receipt says.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DeviceClock {
    /// `host - device` \[s\], host seconds counted from the link's start.
    offset: Option<f64>,
    /// When the offset was last lowered or crept [host s].
    updated: f64,
}

impl DeviceClock {
    /// Takes a state of device time `device` received at host time `received`.
    fn observe(&mut self, device: f64, received: f64) {
        let transit = received - device;
        self.offset = Some(match self.offset {
            Some(offset) => {
                let crept = offset + CLOCK_DRIFT * (received - self.updated).max(0.0);
                crept.min(transit)
            }
            None => transit,
        });
        self.updated = received;
    }

    /// The host time of device time `device` [host s], if a state was seen.
    fn host_time(&self, device: f64) -> Option<f64> {
        self.offset.map(|offset| device + offset)
    }
}

/// What the reader thread has seen, shared with the FMU.
#[derive(Clone, Debug, Default)]
pub struct Shared {
    /// The newest valid state frame.
    pub newest: Option<Received>,
    /// The newest state whose angles the device trusts (no encoder fault).
    pub newest_trusted: Option<Received>,
    /// Frames that failed to decode (COBS, CRC, version, type, length, field), and states
    /// refused (implausible, repeated, older than the last).
    pub bad_frames: u64,
    /// Why the last state was refused, if no state was taken since.
    pub refused: Option<String>,
    /// States refused since the handshake began its session (or, before, since the open).
    pub refused_count: u64,
    /// The device's clock against the host's.
    pub clock: DeviceClock,
    /// The newest command sent: its sequence number.
    pub last_sent: Option<u32>,
    /// Bytes received.
    pub bytes: u64,
    /// The handshake's answer: the Hello's sequence number and the device identifier.
    pub hello_ack: Option<(u32, u32)>,
    /// A well-formed frame of another protocol version arrived.
    pub foreign_version: Option<u8>,
    /// Why the reader stopped (the port hung up or failed); `None` while it runs.
    pub failure: Option<String>,
}

type SharedCell = Arc<(Mutex<Shared>, Condvar)>;

fn lock(cell: &(Mutex<Shared>, Condvar)) -> MutexGuard<'_, Shared> {
    // A reader that panicked leaves consistent plain data: keep using it.
    cell.0.lock().unwrap_or_else(PoisonError::into_inner)
}

/// An open link: the port, its reader thread, and the command sequence.
pub struct Link {
    port_name: String,
    writer: Mutex<Option<TTYPort>>,
    shared: SharedCell,
    /// The recent commands' sequence numbers and send times, oldest first.
    sent: Mutex<VecDeque<(u32, Instant)>>,
    stop: Arc<AtomicBool>,
    /// The reader returns its duplicate of the port, kept open until the link closes:
    /// closing one descriptor clears the port's `TIOCEXCL` for all of them.
    reader: Mutex<Option<JoinHandle<TTYPort>>>,
    next_seq: Mutex<u32>,
    started: Instant,
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link")
            .field("port", &self.port_name)
            .finish()
    }
}

fn open_error(port: &str, e: serialport::Error) -> LinkError {
    let port = port.to_string();
    let detail = e.description.clone();
    match e.kind {
        ErrorKind::NoDevice => LinkError::Busy { port, detail },
        ErrorKind::Io(io::ErrorKind::NotFound) => LinkError::Missing { port, detail },
        ErrorKind::Io(io::ErrorKind::PermissionDenied) => LinkError::Permission { port, detail },
        _ => LinkError::Open { port, detail },
    }
}

impl Link {
    /// Opens and locks the port (exclusive: `TIOCEXCL` and `flock`, so a second opener fails
    /// even as root), starts the reader, and does the handshake: Hello until a HelloAck of
    /// this protocol version answers, then waits for the first trusted state.
    pub fn open(config: &LinkConfig) -> Result<Link, LinkError> {
        let port = &config.port;
        if !std::path::Path::new(port).exists() {
            return Err(LinkError::Missing {
                port: port.clone(),
                detail: "the path does not exist".into(),
            });
        }
        let writer = serialport::new(port, config.baud)
            .timeout(WRITE_TIMEOUT)
            .exclusive(true)
            .open_native()
            .map_err(|e| open_error(port, e))?;
        let failed = |e: serialport::Error| LinkError::Failed {
            port: port.clone(),
            detail: e.description,
        };
        // Whatever the device sent before we listened is stale.
        writer.clear(ClearBuffer::All).map_err(failed)?;
        let mut reader_port = writer.try_clone_native().map_err(failed)?;
        reader_port.set_timeout(READ_TIMEOUT).map_err(failed)?;

        let shared: SharedCell = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let started = Instant::now();
        let reader = {
            let shared = Arc::clone(&shared);
            let stop = Arc::clone(&stop);
            let calibration = config.calibration;
            std::thread::Builder::new()
                .name(format!("kite_hardware reader {port}"))
                .spawn(move || read_loop(reader_port, &shared, &stop, calibration, started))
                .map_err(|e| LinkError::Failed {
                    port: port.clone(),
                    detail: format!("cannot start the reader thread: {e}"),
                })?
        };
        let link = Link {
            port_name: port.clone(),
            writer: Mutex::new(Some(writer)),
            shared,
            sent: Mutex::new(VecDeque::with_capacity(SENT_KEPT)),
            stop,
            reader: Mutex::new(Some(reader)),
            next_seq: Mutex::new(1),
            started,
        };
        link.handshake(config)?;
        Ok(link)
    }

    fn handshake(&self, config: &LinkConfig) -> Result<(), LinkError> {
        let deadline = Instant::now() + config.handshake_timeout;
        let hello_seq = NEXT_HELLO.fetch_add(1, Ordering::Relaxed);
        let mut write_error = None;
        let mut next_hello = Instant::now();
        let mut session_started = false;
        let mut shared = lock(&self.shared);
        loop {
            if let Some(found) = shared.foreign_version {
                return Err(LinkError::Version {
                    port: self.port_name.clone(),
                    found,
                });
            }
            if shared.hello_ack.is_some_and(|(seq, _)| seq == hello_seq) {
                if !session_started {
                    // The device's session starts at the HelloAck: what came before (states
                    // a USB serial chip kept while the port was closed, a previous session's)
                    // is no baseline for seq, clock or freshness.
                    session_started = true;
                    shared.newest = None;
                    shared.newest_trusted = None;
                    shared.clock = DeviceClock::default();
                    shared.refused = None;
                    shared.refused_count = 0;
                    shared.bad_frames = 0;
                }
                if shared.newest_trusted.is_some() {
                    return Ok(());
                }
            } else if Instant::now() >= next_hello {
                drop(shared);
                // A board that resets when the port opens may not read yet: retry until
                // the deadline, and say so if it never took a Hello.
                write_error = self.write(&Message::Hello { seq: hello_seq }).err();
                next_hello = Instant::now() + HELLO_INTERVAL;
                shared = lock(&self.shared);
                continue;
            }
            if let Some(detail) = &shared.failure {
                return Err(LinkError::Failed {
                    port: self.port_name.clone(),
                    detail: detail.clone(),
                });
            }
            let now = Instant::now();
            if now >= deadline {
                let timeout_s = config.handshake_timeout.as_secs_f64();
                if let (Some(e), None) = (write_error, shared.hello_ack) {
                    return Err(e);
                }
                let port = self.port_name.clone();
                if let (Some(why), true) = (&shared.refused, shared.newest_trusted.is_none()) {
                    return Err(LinkError::Refused {
                        port,
                        timeout_s,
                        count: shared.refused_count,
                        why: why.clone(),
                    });
                }
                return Err(match shared.hello_ack {
                    Some((got, _)) if got != hello_seq => LinkError::HelloMismatch {
                        port,
                        expected: hello_seq,
                        got,
                    },
                    Some(_) if shared.newest.is_some() => {
                        LinkError::EncoderFault { port, timeout_s }
                    }
                    Some(_) => LinkError::NoState { port, timeout_s },
                    None if shared.newest.is_some() => LinkError::NoHelloAck { port, timeout_s },
                    None => LinkError::NoAnswer {
                        port,
                        timeout_s,
                        bytes: shared.bytes,
                        bad_frames: shared.bad_frames,
                        baud: config.baud,
                    },
                });
            }
            // Once answered, no more Hellos are due: wait for the first state or the deadline.
            let wake = if session_started {
                deadline
            } else {
                deadline.min(next_hello).max(now)
            };
            shared = self
                .shared
                .1
                .wait_timeout(shared, wake - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }

    fn write(&self, message: &Message) -> Result<(), LinkError> {
        let frame = encode(message);
        let mut writer = self.writer.lock().unwrap_or_else(PoisonError::into_inner);
        let port = writer.as_mut().ok_or_else(|| LinkError::Failed {
            port: self.port_name.clone(),
            detail: "the link is closed".into(),
        })?;
        port.write_all(&frame).map_err(|e| LinkError::Failed {
            port: self.port_name.clone(),
            detail: if e.kind() == io::ErrorKind::TimedOut {
                "the device does not read its commands (write timed out)".into()
            } else {
                format!("writing a command: {e}")
            },
        })
    }

    /// Sends one command with the next sequence number.
    pub fn send(&self, u: f64, arm: bool) -> Result<(), LinkError> {
        let seq = {
            let mut next = self.next_seq.lock().unwrap_or_else(PoisonError::into_inner);
            let seq = *next;
            // 0 means "no command yet" in a State: never send it.
            *next = next.wrapping_add(1).max(1);
            seq
        };
        let applied = {
            let mut shared = lock(&self.shared);
            shared.last_sent = Some(seq);
            shared.newest.map_or(0, |r| r.state.command_seq)
        };
        {
            let now = Instant::now();
            let mut sent = self.sent.lock().unwrap_or_else(PoisonError::into_inner);
            forget_applied(&mut sent, applied);
            let recent = sent
                .back()
                .is_some_and(|(_, at)| now.saturating_duration_since(*at) < SENT_GRANULARITY);
            if !recent && sent.len() < SENT_KEPT {
                sent.push_back((seq, now));
            }
        }
        let host_time_us = u64::try_from(self.started.elapsed().as_micros()).unwrap_or(u64::MAX);
        self.write(&Message::Command(Command {
            seq,
            u: u as f32,
            arm,
            host_time_us,
        }))
    }

    /// A copy of what the reader has seen.
    pub fn snapshot(&self) -> Shared {
        lock(&self.shared).clone()
    }

    /// The age at `now` of the newest trusted state by the device's clock \[s\] (infinite
    /// before one): at least the time since it was received.
    pub fn state_age(&self, seen: &Shared, now: Instant) -> f64 {
        state_age(
            seen,
            now.saturating_duration_since(self.started).as_secs_f64(),
        )
    }

    /// How long the device has gone without applying a command sent to it \[s\]: the time
    /// since the oldest command newer than the one its newest state reports (0 when it
    /// has applied the last one sent).
    pub fn command_age(&self, seen: &Shared, now: Instant) -> f64 {
        let applied = seen.newest.map_or(0, |r| r.state.command_seq);
        let mut sent = self.sent.lock().unwrap_or_else(PoisonError::into_inner);
        forget_applied(&mut sent, applied);
        oldest_unapplied(&sent, applied)
            .map_or(0.0, |at| now.saturating_duration_since(at).as_secs_f64())
    }

    /// Why the link cannot be trusted at `now` after `link_timeout` seconds, if it cannot:
    /// the reader stopped, the newest trusted state is older than that, or the device has
    /// applied none of the commands of that long.
    pub fn lost(&self, seen: &Shared, now: Instant, link_timeout: f64) -> Option<String> {
        if let Some(failure) = &seen.failure {
            return Some(format!("the serial port failed: {failure}"));
        }
        let age = self.state_age(seen, now);
        if age > link_timeout {
            let faulted = seen.newest.is_some_and(|r| {
                r.state.status.encoder_fault
                    && seen
                        .newest_trusted
                        .is_none_or(|t| t.state.seq != r.state.seq)
            });
            let why = match (&seen.refused, faulted) {
                (Some(r), _) => format!("; the last state refused: {r}"),
                (None, true) => "; the device reports an encoder fault".into(),
                (None, false) => String::new(),
            };
            return Some(format!(
                "no trusted state for {age:.3} s, past link_timeout = {link_timeout} s{why}"
            ));
        }
        let commands = self.command_age(seen, now);
        (commands > link_timeout).then(|| {
            format!(
                "the device has applied none of the commands sent in the last {commands:.3} s, \
                 past link_timeout = {link_timeout} s (it reports command {}): it does not \
                 read them, or the link is late",
                seen.newest.map_or(0, |r| r.state.command_seq)
            )
        })
    }

    /// Whether the reader stopped because the port failed (cheaper than a snapshot).
    pub fn failed(&self) -> bool {
        lock(&self.shared).failure.is_some()
    }

    /// The port's path.
    pub fn port(&self) -> &str {
        &self.port_name
    }

    /// Commands neutral and disarms, stops the reader and closes the port (which releases
    /// its lock). Idempotent; also run on drop, so a freed or crashed instance lets go too.
    pub fn close(&self) -> Result<(), LinkError> {
        let mut result = Ok(());
        if self
            .writer
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .is_some()
        {
            for _ in 0..FAREWELL_COMMANDS {
                if let Err(e) = self.send(0.0, false) {
                    result = Err(e);
                }
            }
            if let Some(port) = self
                .writer
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .as_mut()
            {
                let pending = |port: &TTYPort| port.bytes_to_write().is_ok_and(|n| n > 0);
                let deadline = Instant::now() + DRAIN_TIMEOUT;
                while pending(port) && Instant::now() < deadline {
                    std::thread::sleep(Duration::from_millis(1));
                }
                // Only output stuck past the deadline is discarded: flushing at once would
                // throw away the farewell itself (a pty reports nothing pending while the
                // device has not read it yet).
                if pending(port) {
                    let _ = port.clear(ClearBuffer::Output);
                }
            }
        }
        self.stop.store(true, Ordering::Release);
        let reader = self
            .reader
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        if let Some(reader) = reader {
            // Its port closes here, after the last write.
            drop(reader.join());
        }
        *self.writer.lock().unwrap_or_else(PoisonError::into_inner) = None;
        result
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        let _ = self.close();
    }
}

/// Decodes everything that arrives until stopped or the port fails; returns the port.
fn read_loop(
    mut port: TTYPort,
    cell: &(Mutex<Shared>, Condvar),
    stop: &AtomicBool,
    calibration: Calibration,
    started: Instant,
) -> TTYPort {
    let mut frames = FrameReader::new();
    let mut buffer = [0u8; 512];
    // The input was cleared at open, maybe inside a frame: the first frame is decoded (it
    // may be whole, as the first HelloAck often is) but not counted as bad if it fails.
    let mut first = true;
    while !stop.load(Ordering::Acquire) {
        match port.read(&mut buffer) {
            Ok(0) => {
                // End of file on a tty: the other side is gone.
                lock(cell).failure = Some("the port reached end of file (device gone)".into());
                break;
            }
            Ok(n) => {
                let at = Instant::now();
                let decoded = frames.push(&buffer[..n]);
                let mut shared = lock(cell);
                shared.bytes += n as u64;
                for frame in decoded {
                    if std::mem::replace(&mut first, false) && frame.is_err() {
                        continue;
                    }
                    let received = at.saturating_duration_since(started).as_secs_f64();
                    take_frame(&mut shared, frame, at, received, &calibration);
                }
                drop(shared);
                cell.1.notify_all();
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut
                        | io::ErrorKind::WouldBlock
                        | io::ErrorKind::Interrupted
                ) => {}
            Err(e) => {
                lock(cell).failure = Some(format!("reading the port failed: {e}"));
                break;
            }
        }
    }
    cell.1.notify_all();
    port
}

/// The age of `seen`'s newest trusted state at host time `now` [s since the link's start]
/// by the device's clock, and at least since its receipt; infinite before one.
fn state_age(seen: &Shared, now: f64) -> f64 {
    let Some(trusted) = seen.newest_trusted else {
        return f64::INFINITY;
    };
    let received = now - trusted.received;
    let device = trusted.state.device_time_us as f64 * 1e-6;
    let by_clock = seen
        .clock
        .host_time(device)
        .map_or(received, |host| now - host);
    by_clock.max(received)
}

/// Drops the commands the device has applied (`applied` and older) from the front.
fn forget_applied(sent: &mut VecDeque<(u32, Instant)>, applied: u32) {
    while sent
        .front()
        .is_some_and(|(seq, _)| applied != 0 && !seq_is_newer(*seq, applied))
    {
        sent.pop_front();
    }
}

/// When the oldest command the device has not applied was sent: the first of `sent`
/// newer than `applied` (every one when `applied` is 0, none yet).
fn oldest_unapplied(sent: &VecDeque<(u32, Instant)>, applied: u32) -> Option<Instant> {
    sent.iter()
        .find(|(seq, _)| applied == 0 || seq_is_newer(*seq, applied))
        .map(|(_, at)| *at)
}

/// Why a decoded state cannot be taken after `shared`'s newest, if it cannot.
fn refusal(
    shared: &Shared,
    state: &State,
    received: f64,
    calibration: &Calibration,
) -> Option<String> {
    if let Some(why) = state.implausible() {
        return Some(why.into());
    }
    if !state.status.encoder_fault {
        let (theta, phi) = calibration.angles(state);
        let (pi, margin) = (std::f64::consts::PI, ANGLE_MARGIN);
        if !((-margin..=pi + margin).contains(&theta)
            && (-pi - margin..=pi + margin).contains(&phi))
        {
            return Some(format!(
                "calibrated angles theta = {theta}, phi = {phi} rad are off the sphere"
            ));
        }
    }
    // Before this link's first command the device may still report the previous
    // session's (states already on the line when it took the Hello).
    if state.command_seq != 0
        && shared
            .last_sent
            .is_some_and(|sent| seq_is_newer(state.command_seq, sent))
    {
        return Some(format!(
            "it acknowledges command {}, which was never sent",
            state.command_seq
        ));
    }
    if let Some(last) = shared.newest {
        if !seq_is_newer(state.seq, last.state.seq) {
            if state.seq != last.state.seq && state.device_time_us < last.state.device_time_us {
                return Some(format!(
                    "its sequence number and clock went back (state {} at {} us after state {} \
                     at {} us): the device restarted, which needs a new handshake",
                    state.seq, state.device_time_us, last.state.seq, last.state.device_time_us
                ));
            }
            return Some(format!(
                "state {} repeats or precedes state {} (a replayed or frozen device)",
                state.seq, last.state.seq
            ));
        }
        let device = |us: u64| us as f64 * 1e-6;
        let ahead = device(state.device_time_us) - device(last.state.device_time_us);
        let host = received - last.received;
        if !(ahead > 0.0 && ahead <= host.max(0.0) + CLOCK_JUMP) {
            return Some(format!(
                "its clock moved {ahead:.6} s in {host:.6} s of the host's"
            ));
        }
    }
    None
}

fn take_frame(
    shared: &mut Shared,
    frame: Result<Message, FrameError>,
    at: Instant,
    received: f64,
    calibration: &Calibration,
) {
    match frame {
        Ok(Message::State(state)) => {
            if let Some(why) = refusal(shared, &state, received, calibration) {
                shared.bad_frames += 1;
                shared.refused_count += 1;
                shared.refused = Some(why);
                return;
            }
            shared.refused = None;
            let (theta, phi) = calibration.angles(&state);
            let taken = Received {
                state,
                at,
                received,
                theta,
                phi,
            };
            shared
                .clock
                .observe(state.device_time_us as f64 * 1e-6, received);
            shared.newest = Some(taken);
            if !state.status.encoder_fault {
                shared.newest_trusted = Some(taken);
            }
        }
        Ok(Message::HelloAck { seq, device_id }) => shared.hello_ack = Some((seq, device_id)),
        // Host-to-device messages echoed back are not the device's: count them as bad.
        Ok(Message::Command(_) | Message::Hello { .. }) => shared.bad_frames += 1,
        Err(FrameError::Version(found)) => {
            shared.foreign_version = Some(found);
            shared.bad_frames += 1;
        }
        Err(_) => shared.bad_frames += 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kite_protocol::Status;

    const IDENTITY: Calibration = Calibration {
        theta: (0.0, 1.0),
        phi: (0.0, 1.0),
    };

    fn state(seq: u32, device_s: f64, encoder_fault: bool) -> State {
        State {
            seq,
            command_seq: 0,
            angle_1: 0.5,
            angle_2: 0.1,
            motor_position: 0.0,
            u_applied: 0.0,
            status: Status {
                armed: true,
                failsafe: false,
                encoder_fault,
            },
            bad_frames: 0,
            device_time_us: (device_s * 1e6).round() as u64,
        }
    }

    /// Takes `state` at host time `host` \[s\] after `t0`.
    fn take(shared: &mut Shared, t0: Instant, host: f64, state: State) {
        let at = t0 + Duration::from_secs_f64(host);
        take_frame(shared, Ok(Message::State(state)), at, host, &IDENTITY);
    }

    #[test]
    fn an_encoder_fault_keeps_the_last_trusted_state() {
        let mut shared = Shared::default();
        let t0 = Instant::now();
        take(&mut shared, t0, 0.0, state(1, 0.0, false));
        take(&mut shared, t0, 0.01, state(2, 0.01, true));
        assert_eq!(shared.newest.map(|r| r.state.seq), Some(2));
        assert_eq!(shared.newest_trusted.map(|r| r.state.seq), Some(1));
    }

    #[test]
    fn bad_and_foreign_frames_are_counted() {
        let mut shared = Shared::default();
        let now = Instant::now();
        take_frame(&mut shared, Err(FrameError::Crc), now, 0.0, &IDENTITY);
        take_frame(
            &mut shared,
            Err(FrameError::Version(2)),
            now,
            0.0,
            &IDENTITY,
        );
        take_frame(
            &mut shared,
            Ok(Message::Hello { seq: 3 }),
            now,
            0.0,
            &IDENTITY,
        );
        assert_eq!(shared.bad_frames, 3);
        assert_eq!(shared.foreign_version, Some(2));
        assert!(shared.newest.is_none());
    }

    #[test]
    fn replayed_older_and_implausible_states_are_refused() {
        let t0 = Instant::now();
        let mut shared = Shared::default();
        take(&mut shared, t0, 0.0, state(10, 5.0, false));
        let refused = |shared: &mut Shared, host: f64, s: State, why: &str| {
            let bad = shared.bad_frames;
            take(shared, t0, host, s);
            assert_eq!(shared.bad_frames, bad + 1, "{why}: not refused");
            assert_eq!(shared.newest.map(|r| r.state.seq), Some(10), "{why}");
            let reason = shared.refused.clone().unwrap();
            assert!(reason.contains(why), "{reason} (expected {why})");
        };
        // The same frame again (a frozen device), an older one, a clock that stood still
        // or jumped.
        refused(
            &mut shared,
            0.01,
            state(10, 5.0, false),
            "repeats or precedes",
        );
        refused(
            &mut shared,
            0.01,
            state(9, 5.01, false),
            "repeats or precedes",
        );
        refused(&mut shared, 0.01, state(11, 5.0, false), "its clock moved");
        refused(&mut shared, 0.01, state(11, 50.0, false), "its clock moved");
        // Physically impossible values.
        let mut s = state(11, 5.01, false);
        s.motor_position = 1e30;
        refused(&mut shared, 0.01, s, "motor position");
        let mut s = state(11, 5.01, false);
        s.angle_1 = -2.0;
        refused(&mut shared, 0.01, s, "off the sphere");
        let mut s = state(11, 5.01, false);
        s.angle_2 = 4.0;
        refused(&mut shared, 0.01, s, "off the sphere");
        let mut s = state(11, 5.01, false);
        s.command_seq = 3;
        shared.last_sent = Some(2);
        refused(&mut shared, 0.01, s, "never sent");
        // A good next state is taken (a gap in seq is a lost frame, not a fault).
        take(&mut shared, t0, 0.02, state(13, 5.02, false));
        assert_eq!(shared.newest.map(|r| r.state.seq), Some(13));
        // With an encoder fault the angles are not checked (they are not used).
        let mut s = state(14, 5.03, true);
        s.angle_1 = -2.0;
        take(&mut shared, t0, 0.03, s);
        assert_eq!(shared.newest.map(|r| r.state.seq), Some(14));
    }

    /// One field of a state replaced by a hostile value.
    #[derive(Clone, Debug)]
    enum Mutation {
        Seq(u32),
        CommandSeq(u32),
        Angle1(f32),
        Angle2(f32),
        Motor(f32),
        Applied(f32),
        Status(u8),
        DeviceTime(u64),
    }

    fn hostile_f32() -> impl Strategy<Value = f32> {
        prop_oneof![
            any::<u32>().prop_map(f32::from_bits),
            Just(f32::NAN),
            Just(f32::INFINITY),
            Just(3e38f32),
            -4.0f32..4.0,
        ]
    }

    fn mutation() -> impl Strategy<Value = Mutation> {
        prop_oneof![
            any::<u32>().prop_map(Mutation::Seq),
            any::<u32>().prop_map(Mutation::CommandSeq),
            hostile_f32().prop_map(Mutation::Angle1),
            hostile_f32().prop_map(Mutation::Angle2),
            hostile_f32().prop_map(Mutation::Motor),
            hostile_f32().prop_map(Mutation::Applied),
            (0u8..8).prop_map(Mutation::Status),
            prop_oneof![any::<u64>(), 0u64..20_000_000].prop_map(Mutation::DeviceTime),
        ]
    }

    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// A stream of genuine states (each the newest's successor, 10 ms on) with hostile
        /// ones among them (one field of a successor replaced). Whatever is taken is
        /// plausible and newer than what it replaced by the device's counters; whatever is
        /// refused is one bad frame and changes nothing; a genuine successor is always taken.
        #[test]
        fn hostile_states_are_refused_and_never_stop_genuine_ones(
            stream in proptest::collection::vec(proptest::option::of(mutation()), 1..40),
            last_sent in proptest::option::of(0u32..50),
        ) {
            let t0 = Instant::now();
            let mut shared = Shared { last_sent, ..Shared::default() };
            take(&mut shared, t0, 0.0, state(1, 10.0, false));
            for (k, mutation) in stream.into_iter().enumerate() {
                let host = 0.01 * (k + 1) as f64;
                let before = shared.clone();
                let last = before.newest.expect("a first state");
                let newest = last.state;
                let mut s = state(newest.seq.wrapping_add(1), newest.device_time_us as f64 * 1e-6 + 0.01, false);
                let genuine = mutation.is_none();
                match mutation {
                    None => {}
                    Some(Mutation::Seq(x)) => s.seq = x,
                    Some(Mutation::CommandSeq(x)) => s.command_seq = x,
                    Some(Mutation::Angle1(x)) => s.angle_1 = x,
                    Some(Mutation::Angle2(x)) => s.angle_2 = x,
                    Some(Mutation::Motor(x)) => s.motor_position = x,
                    Some(Mutation::Applied(x)) => s.u_applied = x,
                    Some(Mutation::Status(x)) => {
                        s.status = Status { armed: x & 1 != 0, failsafe: x & 2 != 0, encoder_fault: x & 4 != 0 }
                    }
                    Some(Mutation::DeviceTime(x)) => s.device_time_us = x,
                }
                take(&mut shared, t0, host, s);
                let taken = shared.newest.map(|r| r.state) != Some(newest);
                prop_assert!(taken || !genuine, "a genuine successor refused: {:?}", shared.refused);
                if taken {
                    let now = shared.newest.unwrap();
                    prop_assert_eq!((now.state.seq, now.state.device_time_us), (s.seq, s.device_time_us));
                    prop_assert!(seq_is_newer(s.seq, newest.seq));
                    let ahead = (s.device_time_us as f64 - newest.device_time_us as f64) * 1e-6;
                    prop_assert!(ahead > 0.0 && ahead <= host - last.received + CLOCK_JUMP + 1e-9, "clock moved {}", ahead);
                    prop_assert!(s.implausible().is_none());
                    prop_assert!(!last_sent.is_some_and(|sent| seq_is_newer(s.command_seq, sent)));
                    let trusted = shared.newest_trusted.unwrap();
                    prop_assert!(trusted.theta.is_finite() && trusted.phi.is_finite());
                    prop_assert!(trusted.theta.abs() <= std::f64::consts::PI + ANGLE_MARGIN);
                    prop_assert!(trusted.phi.abs() <= std::f64::consts::PI + ANGLE_MARGIN);
                    prop_assert_eq!(shared.bad_frames, before.bad_frames);
                } else {
                    prop_assert_eq!(shared.bad_frames, before.bad_frames + 1);
                    prop_assert_eq!(shared.newest_trusted, before.newest_trusted);
                    prop_assert!(shared.refused.is_some());
                }
            }
        }
    }

    #[test]
    fn a_state_that_arrives_late_is_aged_by_the_device_clock() {
        let t0 = Instant::now();
        let mut shared = Shared::default();
        // A hundred states, 10 ms apart, each 2 ms in transit.
        for k in 0..100 {
            let device = 1.0 + 0.01 * k as f64;
            take(&mut shared, t0, device - 0.998, state(k + 1, device, false));
        }
        let host = 0.99 + 0.002;
        assert!((state_age(&shared, host) - 0.0).abs() < 1e-6);
        assert!((state_age(&shared, host + 0.1) - 0.1).abs() < 1e-6);
        // Then a state 0.3 s in transit: received now, but 0.3 s old.
        take(&mut shared, t0, 1.3 + 0.002, state(101, 2.0, false));
        // (The offset crept 0.5 % of the 0.31 s since the last state.)
        let age = state_age(&shared, 1.3 + 0.002);
        assert!((age - 0.3).abs() < 0.005, "{age}");
    }

    #[test]
    fn the_oldest_unapplied_command_ages_the_link() {
        let t0 = Instant::now();
        let sent: VecDeque<(u32, Instant)> = (1..=5)
            .map(|seq| (seq, t0 + Duration::from_millis(30 * u64::from(seq))))
            .collect();
        assert_eq!(oldest_unapplied(&sent, 5), None, "all applied");
        assert_eq!(oldest_unapplied(&sent, 3), Some(sent[3].1));
        assert_eq!(
            oldest_unapplied(&sent, 0),
            Some(sent[0].1),
            "none applied yet"
        );
    }

    #[test]
    fn applied_commands_are_forgotten_and_unapplied_ones_kept() {
        let t0 = Instant::now();
        let mut sent: VecDeque<(u32, Instant)> = (1..=5).map(|seq| (seq, t0)).collect();
        forget_applied(&mut sent, 0);
        assert_eq!(sent.len(), 5, "nothing applied yet");
        forget_applied(&mut sent, 3);
        assert_eq!(sent.iter().map(|s| s.0).collect::<Vec<_>>(), [4, 5]);
        // Across the wrap of the 32-bit counter.
        let mut sent: VecDeque<(u32, Instant)> = [u32::MAX - 1, u32::MAX, 1, 2]
            .iter()
            .map(|&s| (s, t0))
            .collect();
        forget_applied(&mut sent, u32::MAX);
        assert_eq!(sent.iter().map(|s| s.0).collect::<Vec<_>>(), [1, 2]);
    }

    #[test]
    fn a_restarted_device_is_named_as_such() {
        let t0 = Instant::now();
        let mut shared = Shared::default();
        take(&mut shared, t0, 0.0, state(5000, 50.0, false));
        take(&mut shared, t0, 0.01, state(1, 0.01, false));
        assert!(shared.refused.unwrap().contains("restarted"));
    }

    #[test]
    fn the_clock_offset_creeps_at_the_drift_and_drops_at_once() {
        let mut clock = DeviceClock::default();
        clock.observe(10.0, 1.0);
        assert_eq!(clock.host_time(10.0), Some(1.0));
        // 1000 s later a state with 0.05 s more transit: the offset crept (by 5 s) past
        // it, so the state's transit is the new least.
        clock.observe(1010.0, 1001.05);
        assert!((clock.host_time(1010.0).unwrap() - 1001.05).abs() < 1e-9);
        clock.observe(1020.0, 1011.0);
        assert!(
            (clock.host_time(1020.0).unwrap() - 1011.0).abs() < 1e-9,
            "lower: taken"
        );
    }

    #[test]
    fn calibration_undoes_offsets_and_signs() {
        let calibration = Calibration {
            theta: (0.25, 1.0),
            phi: (-0.5, -1.0),
        };
        let mut s = state(1, 0.0, false);
        s.angle_1 = 0.75;
        s.angle_2 = -0.25;
        assert_eq!(calibration.angles(&s), (0.5, -0.25));
    }

    #[test]
    fn a_missing_port_says_so() {
        let config = LinkConfig {
            port: "/dev/kitefmu-no-such-port".into(),
            baud: 115_200,
            handshake_timeout: Duration::from_millis(100),
            calibration: IDENTITY,
        };
        let err = Link::open(&config).unwrap_err();
        assert!(matches!(err, LinkError::Missing { .. }), "{err}");
        assert!(err.to_string().contains("/dev/kitefmu-no-such-port"));
    }
}
