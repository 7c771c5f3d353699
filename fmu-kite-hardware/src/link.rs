//! The serial link to the ground station (no FMI here): open and lock the port, the
//! handshake, a reader thread that keeps only the newest state, and commands.
//!
//! The reader thread owns a duplicate of the port's descriptor and decodes every byte that
//! arrives; the FMU's step only copies the newest state out of [`Shared`], so a step never
//! waits for the device longer than the port's write timeout.

use kite_protocol::{encode, Command, FrameError, FrameReader, Message, State, VERSION};
use serialport::{ClearBuffer, ErrorKind, SerialPort, TTYPort};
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

/// What the link needs to open.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkConfig {
    /// The port's path, e.g. `/dev/ttyUSB0` or a `/dev/serial/by-id/...` link.
    pub port: String,
    /// Baud rate.
    pub baud: u32,
    /// How long the device has to answer the handshake and send its first state.
    pub handshake_timeout: Duration,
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
    #[error("the link to \"{port}\" failed: {detail}")]
    Failed { port: String, detail: String },
}

/// A state and when the reader decoded it (host clock).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Received {
    pub state: State,
    pub at: Instant,
}

/// What the reader thread has seen, shared with the FMU.
#[derive(Clone, Debug, Default)]
pub struct Shared {
    /// The newest valid state frame.
    pub newest: Option<Received>,
    /// The newest state whose angles the device trusts (no encoder fault).
    pub newest_trusted: Option<Received>,
    /// Frames that failed to decode (COBS, CRC, version, type, length, field).
    pub bad_frames: u64,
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
        let reader = {
            let shared = Arc::clone(&shared);
            let stop = Arc::clone(&stop);
            std::thread::Builder::new()
                .name(format!("kite_hardware reader {port}"))
                .spawn(move || read_loop(reader_port, &shared, &stop))
                .map_err(|e| LinkError::Failed {
                    port: port.clone(),
                    detail: format!("cannot start the reader thread: {e}"),
                })?
        };
        let link = Link {
            port_name: port.clone(),
            writer: Mutex::new(Some(writer)),
            shared,
            stop,
            reader: Mutex::new(Some(reader)),
            next_seq: Mutex::new(1),
            started: Instant::now(),
        };
        link.handshake(config)?;
        Ok(link)
    }

    fn handshake(&self, config: &LinkConfig) -> Result<(), LinkError> {
        let deadline = Instant::now() + config.handshake_timeout;
        let hello_seq = NEXT_HELLO.fetch_add(1, Ordering::Relaxed);
        let mut write_error = None;
        let mut next_hello = Instant::now();
        let mut shared = lock(&self.shared);
        loop {
            if let Some(found) = shared.foreign_version {
                return Err(LinkError::Version {
                    port: self.port_name.clone(),
                    found,
                });
            }
            if shared.hello_ack.is_some_and(|(seq, _)| seq == hello_seq) {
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
                return Err(if shared.newest.is_some() {
                    LinkError::EncoderFault {
                        port: self.port_name.clone(),
                        timeout_s,
                    }
                } else if shared.hello_ack.is_some() {
                    LinkError::NoState {
                        port: self.port_name.clone(),
                        timeout_s,
                    }
                } else {
                    LinkError::NoAnswer {
                        port: self.port_name.clone(),
                        timeout_s,
                        bytes: shared.bytes,
                        bad_frames: shared.bad_frames,
                        baud: config.baud,
                    }
                });
            }
            let wake = deadline.min(next_hello).max(now);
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
            *next = next.wrapping_add(1);
            seq
        };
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
fn read_loop(mut port: TTYPort, cell: &(Mutex<Shared>, Condvar), stop: &AtomicBool) -> TTYPort {
    let mut frames = FrameReader::new();
    let mut buffer = [0u8; 512];
    // The input was cleared at open, maybe inside a frame: start at the first delimiter,
    // so that a clean link counts no bad frame.
    let mut synchronised = false;
    while !stop.load(Ordering::Acquire) {
        match port.read(&mut buffer) {
            Ok(0) => {
                // End of file on a tty: the other side is gone.
                lock(cell).failure = Some("the port reached end of file (device gone)".into());
                break;
            }
            Ok(n) => {
                let at = Instant::now();
                let mut bytes = &buffer[..n];
                if !synchronised {
                    match bytes.iter().position(|&b| b == 0) {
                        Some(zero) => {
                            synchronised = true;
                            bytes = &bytes[zero + 1..];
                        }
                        None => bytes = &[],
                    }
                }
                let decoded = frames.push(bytes);
                let mut shared = lock(cell);
                shared.bytes += n as u64;
                for frame in decoded {
                    take_frame(&mut shared, frame, at);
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

fn take_frame(shared: &mut Shared, frame: Result<Message, FrameError>, at: Instant) {
    match frame {
        Ok(Message::State(state)) => {
            let received = Received { state, at };
            shared.newest = Some(received);
            if !state.status.encoder_fault {
                shared.newest_trusted = Some(received);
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

    fn state(encoder_fault: bool) -> State {
        State {
            seq: 1,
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
            device_time_us: 10,
        }
    }

    #[test]
    fn an_encoder_fault_keeps_the_last_trusted_state() {
        let mut shared = Shared::default();
        let t0 = Instant::now();
        take_frame(&mut shared, Ok(Message::State(state(false))), t0);
        let t1 = t0 + Duration::from_millis(10);
        take_frame(&mut shared, Ok(Message::State(state(true))), t1);
        assert_eq!(shared.newest.map(|r| r.at), Some(t1));
        assert_eq!(shared.newest_trusted.map(|r| r.at), Some(t0));
    }

    #[test]
    fn bad_and_foreign_frames_are_counted() {
        let mut shared = Shared::default();
        let now = Instant::now();
        take_frame(&mut shared, Err(FrameError::Crc), now);
        take_frame(&mut shared, Err(FrameError::Version(2)), now);
        take_frame(&mut shared, Ok(Message::Hello { seq: 3 }), now);
        assert_eq!(shared.bad_frames, 3);
        assert_eq!(shared.foreign_version, Some(2));
        assert!(shared.newest.is_none());
    }

    #[test]
    fn a_missing_port_says_so() {
        let config = LinkConfig {
            port: "/dev/kitefmu-no-such-port".into(),
            baud: 115_200,
            handshake_timeout: Duration::from_millis(100),
        };
        let err = Link::open(&config).unwrap_err();
        assert!(matches!(err, LinkError::Missing { .. }), "{err}");
        assert!(err.to_string().contains("/dev/kitefmu-no-such-port"));
    }
}
