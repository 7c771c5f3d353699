//! Faults the simulator injects, their text form (`noise=200@5+2`) and which of them are
//! active at a time.
//!
//! A fault given without `@START` starts when it is set; with `@START` it is active from
//! `START` seconds after the start of every session (the last Hello), so a host's run
//! meets it at the same moment each time. `+DURATION` ends it that many seconds after its
//! start; without it the fault lasts until cleared. When several faults of one kind are
//! active, the one set last wins (`noise=200`, then `noise=0+5`: five quiet seconds).

use std::fmt;
use std::str::FromStr;

/// One fault.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// Random bytes (zeros included) inserted into the outgoing stream [bytes/s].
    Noise(f64),
    /// Fraction of State frames not sent (their sequence numbers are used: a gap).
    Drop(f64),
    /// Fraction of State frames sent with one bit flipped (the host's CRC check fails).
    Corrupt(f64),
    /// Added latency of outgoing frames and of incoming bytes \[s\].
    Latency(f64),
    /// A frozen device: nothing read, nothing written, no watchdog, `u` held (the motor
    /// and the kite keep going).
    Stall,
    /// The pty is closed (the host's port hangs up) and the link removed; afterwards a
    /// new pty is served and the link points to it.
    Disconnect,
    /// The encoder-fault status bit is set and the angles are frozen.
    EncoderFault,
    /// The HelloAck is sent in this protocol version (a device of another version).
    Version(u8),
    /// The last State frame is sent again, byte for byte, at every tick (a frozen device
    /// that replays one frame: the same `seq`, the same device time).
    Replay,
    /// Commands are not read (the device's receiver broke): its watchdog fires, and its
    /// States report no newer command.
    Deaf,
    /// State frames carry physically impossible values: angles of 3e38 rad and a motor
    /// position of 1e30.
    Implausible,
    /// The HelloAck answers with the Hello's sequence number plus this (a device that
    /// does not echo it, or another host's session).
    HelloSeq(u32),
}

/// The kinds of [`Fault`], without their values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// [`Fault::Noise`].
    Noise,
    /// [`Fault::Drop`].
    Drop,
    /// [`Fault::Corrupt`].
    Corrupt,
    /// [`Fault::Latency`].
    Latency,
    /// [`Fault::Stall`].
    Stall,
    /// [`Fault::Disconnect`].
    Disconnect,
    /// [`Fault::EncoderFault`].
    EncoderFault,
    /// [`Fault::Version`].
    Version,
    /// [`Fault::Replay`].
    Replay,
    /// [`Fault::Deaf`].
    Deaf,
    /// [`Fault::Implausible`].
    Implausible,
    /// [`Fault::HelloSeq`].
    HelloSeq,
}

impl FaultKind {
    /// The name in fault specs.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Noise => "noise",
            FaultKind::Drop => "drop",
            FaultKind::Corrupt => "corrupt",
            FaultKind::Latency => "latency",
            FaultKind::Stall => "stall",
            FaultKind::Disconnect => "disconnect",
            FaultKind::EncoderFault => "encoder-fault",
            FaultKind::Version => "version",
            FaultKind::Replay => "replay",
            FaultKind::Deaf => "deaf",
            FaultKind::Implausible => "implausible",
            FaultKind::HelloSeq => "hello-seq",
        }
    }

    fn parse(name: &str) -> Result<Self, FaultError> {
        Ok(match name {
            "noise" => FaultKind::Noise,
            "drop" => FaultKind::Drop,
            "corrupt" => FaultKind::Corrupt,
            "latency" => FaultKind::Latency,
            "stall" => FaultKind::Stall,
            "disconnect" => FaultKind::Disconnect,
            "encoder-fault" | "encoder" => FaultKind::EncoderFault,
            "version" => FaultKind::Version,
            "replay" => FaultKind::Replay,
            "deaf" => FaultKind::Deaf,
            "implausible" => FaultKind::Implausible,
            "hello-seq" => FaultKind::HelloSeq,
            _ => return Err(FaultError::Kind(name.to_string())),
        })
    }
}

impl Fault {
    /// Its kind.
    pub fn kind(&self) -> FaultKind {
        match self {
            Fault::Noise(_) => FaultKind::Noise,
            Fault::Drop(_) => FaultKind::Drop,
            Fault::Corrupt(_) => FaultKind::Corrupt,
            Fault::Latency(_) => FaultKind::Latency,
            Fault::Stall => FaultKind::Stall,
            Fault::Disconnect => FaultKind::Disconnect,
            Fault::EncoderFault => FaultKind::EncoderFault,
            Fault::Version(_) => FaultKind::Version,
            Fault::Replay => FaultKind::Replay,
            Fault::Deaf => FaultKind::Deaf,
            Fault::Implausible => FaultKind::Implausible,
            Fault::HelloSeq(_) => FaultKind::HelloSeq,
        }
    }

    /// Checks the value's range.
    pub fn validate(&self) -> Result<(), FaultError> {
        let bad = |why: &str| Err(FaultError::Value(format!("{self}: {why}")));
        match *self {
            Fault::Noise(r) if !(r.is_finite() && r >= 0.0) => bad("bytes per second >= 0"),
            Fault::Drop(f) | Fault::Corrupt(f) if !(0.0..=1.0).contains(&f) => {
                bad("a fraction in [0, 1]")
            }
            Fault::Latency(s) if !(0.0..=10.0).contains(&s) => bad("seconds in [0, 10]"),
            _ => Ok(()),
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = self.kind().name();
        match self {
            Fault::Noise(x) | Fault::Drop(x) | Fault::Corrupt(x) | Fault::Latency(x) => {
                write!(f, "{name}={x}")
            }
            Fault::Version(v) => write!(f, "{name}={v}"),
            Fault::HelloSeq(d) => write!(f, "{name}={d}"),
            Fault::Stall
            | Fault::Disconnect
            | Fault::EncoderFault
            | Fault::Replay
            | Fault::Deaf
            | Fault::Implausible => f.write_str(name),
        }
    }
}

/// A fault and when it acts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultSpec {
    /// The fault.
    pub fault: Fault,
    /// Seconds after each session's start at which it begins; `None`: when it is set.
    pub start: Option<f64>,
    /// How long it lasts \[s\]; `None`: until cleared.
    pub duration: Option<f64>,
}

impl FaultSpec {
    /// The fault from now until cleared.
    pub fn now(fault: Fault) -> Self {
        FaultSpec {
            fault,
            start: None,
            duration: None,
        }
    }

    /// Checks the value and the times.
    pub fn validate(&self) -> Result<(), FaultError> {
        self.fault.validate()?;
        if let Some(s) = self.start.filter(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err(FaultError::Value(format!("start {s}: seconds >= 0")));
        }
        if let Some(d) = self.duration.filter(|d| !(d.is_finite() && *d > 0.0)) {
            return Err(FaultError::Value(format!("duration {d}: seconds > 0")));
        }
        Ok(())
    }
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.fault)?;
        if let Some(s) = self.start {
            write!(f, "@{s}")?;
        }
        if let Some(d) = self.duration {
            write!(f, "+{d}")?;
        }
        Ok(())
    }
}

/// A fault spec that cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// Not `KIND[=VALUE][@START][+DURATION]`.
    #[error("fault {0:?}: expected KIND[=VALUE][@START][+DURATION] or clear[=KIND]")]
    Syntax(String),
    /// An unknown kind.
    #[error(
        "unknown fault {0:?}: one of noise=BYTES_PER_S, drop=FRACTION, corrupt=FRACTION, \
         latency=S, stall, disconnect, encoder-fault, version=N, replay, deaf, implausible, \
         hello-seq=N"
    )]
    Kind(String),
    /// A value out of range.
    #[error("fault {0}")]
    Value(String),
}

/// `text` as a number, or a syntax error naming `spec`.
fn number(text: &str, spec: &str) -> Result<f64, FaultError> {
    text.trim()
        .parse::<f64>()
        .map_err(|_| FaultError::Syntax(spec.to_string()))
}

impl FromStr for FaultSpec {
    type Err = FaultError;

    /// `KIND[=VALUE][@START][+DURATION]`, e.g. `noise=200`, `stall@5+0.5`, `version=2`.
    fn from_str(spec: &str) -> Result<Self, FaultError> {
        let spec = spec.trim();
        let syntax = || FaultError::Syntax(spec.to_string());
        let head_end = spec.find(['@', '+']).unwrap_or(spec.len());
        let (head, mut tail) = spec.split_at(head_end);
        let (name, value) = match head.split_once('=') {
            Some((n, v)) => (n.trim(), Some(v.trim())),
            None => (head.trim(), None),
        };
        let kind = FaultKind::parse(name)?;
        let number_value = || value.ok_or_else(syntax).and_then(|v| number(v, spec));
        let fault = match kind {
            FaultKind::Noise => Fault::Noise(number_value()?),
            FaultKind::Drop => Fault::Drop(number_value()?),
            FaultKind::Corrupt => Fault::Corrupt(number_value()?),
            FaultKind::Latency => Fault::Latency(number_value()?),
            FaultKind::Version => Fault::Version(
                value
                    .and_then(|v| v.parse::<u8>().ok())
                    .ok_or_else(syntax)?,
            ),
            FaultKind::HelloSeq => Fault::HelloSeq(
                value
                    .and_then(|v| v.parse::<u32>().ok())
                    .ok_or_else(syntax)?,
            ),
            FaultKind::Stall if value.is_none() => Fault::Stall,
            FaultKind::Disconnect if value.is_none() => Fault::Disconnect,
            FaultKind::EncoderFault if value.is_none() => Fault::EncoderFault,
            FaultKind::Replay if value.is_none() => Fault::Replay,
            FaultKind::Deaf if value.is_none() => Fault::Deaf,
            FaultKind::Implausible if value.is_none() => Fault::Implausible,
            FaultKind::Stall
            | FaultKind::Disconnect
            | FaultKind::EncoderFault
            | FaultKind::Replay
            | FaultKind::Deaf
            | FaultKind::Implausible => return Err(syntax()),
        };
        let (mut start, mut duration) = (None, None);
        while let Some(marker) = tail.chars().next() {
            let rest = &tail[1..];
            let end = rest.find(['@', '+']).unwrap_or(rest.len());
            let x = number(&rest[..end], spec)?;
            let slot = if marker == '@' {
                &mut start
            } else {
                &mut duration
            };
            if slot.replace(x).is_some() {
                return Err(syntax());
            }
            tail = &rest[end..];
        }
        let spec = FaultSpec {
            fault,
            start,
            duration,
        };
        spec.validate()?;
        Ok(spec)
    }
}

/// A line of fault control: set a fault or clear some.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultCommand {
    /// Add a fault.
    Set(FaultSpec),
    /// Remove every fault (`None`) or those of one kind.
    Clear(Option<FaultKind>),
}

impl FromStr for FaultCommand {
    type Err = FaultError;

    /// A [`FaultSpec`], `clear`, or `clear=KIND`.
    fn from_str(line: &str) -> Result<Self, FaultError> {
        let line = line.trim();
        if line == "clear" {
            return Ok(FaultCommand::Clear(None));
        }
        if let Some(kind) = line.strip_prefix("clear=") {
            return Ok(FaultCommand::Clear(Some(FaultKind::parse(kind.trim())?)));
        }
        line.parse().map(FaultCommand::Set)
    }
}

/// What the faults active at a time add up to.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ActiveFaults {
    /// Noise [bytes/s].
    pub noise: f64,
    /// Fraction of State frames dropped.
    pub drop: f64,
    /// Fraction of State frames corrupted.
    pub corrupt: f64,
    /// Added latency \[s\].
    pub latency: f64,
    /// The device is frozen.
    pub stall: bool,
    /// The pty is closed.
    pub disconnect: bool,
    /// The encoders report a fault.
    pub encoder_fault: bool,
    /// The HelloAck's protocol version, if not this crate's.
    pub version: Option<u8>,
    /// The last State frame is replayed.
    pub replay: bool,
    /// Commands are not read.
    pub deaf: bool,
    /// States carry impossible values.
    pub implausible: bool,
    /// Added to the HelloAck's sequence number.
    pub hello_seq: u32,
}

impl ActiveFaults {
    fn apply(&mut self, fault: Fault) {
        match fault {
            Fault::Noise(x) => self.noise = x,
            Fault::Drop(x) => self.drop = x,
            Fault::Corrupt(x) => self.corrupt = x,
            Fault::Latency(x) => self.latency = x,
            Fault::Stall => self.stall = true,
            Fault::Disconnect => self.disconnect = true,
            Fault::EncoderFault => self.encoder_fault = true,
            Fault::Version(v) => self.version = Some(v),
            Fault::Replay => self.replay = true,
            Fault::Deaf => self.deaf = true,
            Fault::Implausible => self.implausible = true,
            Fault::HelloSeq(d) => self.hello_seq = d,
        }
    }

    /// The active faults as specs, for messages (`none` when there are none).
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        for (x, kind) in [
            (self.noise, FaultKind::Noise),
            (self.drop, FaultKind::Drop),
            (self.corrupt, FaultKind::Corrupt),
            (self.latency, FaultKind::Latency),
        ] {
            if x != 0.0 {
                parts.push(format!("{}={x}", kind.name()));
            }
        }
        for (on, kind) in [
            (self.stall, FaultKind::Stall),
            (self.disconnect, FaultKind::Disconnect),
            (self.encoder_fault, FaultKind::EncoderFault),
            (self.replay, FaultKind::Replay),
            (self.deaf, FaultKind::Deaf),
            (self.implausible, FaultKind::Implausible),
        ] {
            if on {
                parts.push(kind.name().to_string());
            }
        }
        if let Some(v) = self.version {
            parts.push(format!("version={v}"));
        }
        if self.hello_seq != 0 {
            parts.push(format!("hello-seq={}", self.hello_seq));
        }
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(" ")
        }
    }
}

/// When a set fault acts.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Window {
    /// In device time `[start, end)`.
    Absolute { start: f64, end: f64 },
    /// In session time `[start, end)`.
    Session { start: f64, end: f64 },
}

/// The faults set so far.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultSet {
    entries: Vec<(Fault, Window)>,
}

impl FaultSet {
    /// Applies a command given at device time `now`.
    pub fn command(&mut self, now: f64, command: FaultCommand) {
        match command {
            FaultCommand::Set(spec) => {
                let length = spec.duration.unwrap_or(f64::INFINITY);
                let window = match spec.start {
                    Some(start) => Window::Session {
                        start,
                        end: start + length,
                    },
                    None => Window::Absolute {
                        start: now,
                        end: now + length,
                    },
                };
                self.entries.push((spec.fault, window));
            }
            FaultCommand::Clear(None) => self.entries.clear(),
            FaultCommand::Clear(Some(kind)) => self.entries.retain(|(f, _)| f.kind() != kind),
        }
    }

    /// The faults active at device time `now`, `session_time` into the session; forgets
    /// faults that have ended for good.
    pub fn active(&mut self, now: f64, session_time: f64) -> ActiveFaults {
        self.entries
            .retain(|(_, w)| !matches!(w, Window::Absolute { end, .. } if *end <= now));
        let mut active = ActiveFaults::default();
        for (fault, window) in &self.entries {
            let on = match *window {
                Window::Absolute { start, end } => (start..end).contains(&now),
                Window::Session { start, end } => (start..end).contains(&session_time),
            };
            if on {
                active.apply(*fault);
            }
        }
        active
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_print_back() {
        for (text, fault, start, duration) in [
            ("noise=200", Fault::Noise(200.0), None, None),
            ("corrupt=0.05", Fault::Corrupt(0.05), None, None),
            ("drop=0.1@3", Fault::Drop(0.1), Some(3.0), None),
            ("latency=0.05+2", Fault::Latency(0.05), None, Some(2.0)),
            ("stall@5+0.5", Fault::Stall, Some(5.0), Some(0.5)),
            ("disconnect", Fault::Disconnect, None, None),
            ("encoder-fault@1", Fault::EncoderFault, Some(1.0), None),
            ("version=2", Fault::Version(2), None, None),
            ("replay@1+2", Fault::Replay, Some(1.0), Some(2.0)),
            ("deaf", Fault::Deaf, None, None),
            ("implausible", Fault::Implausible, None, None),
            ("hello-seq=7", Fault::HelloSeq(7), None, None),
        ] {
            let spec: FaultSpec = text.parse().unwrap();
            assert_eq!(
                spec,
                FaultSpec {
                    fault,
                    start,
                    duration
                },
                "{text}"
            );
            assert_eq!(spec.to_string(), text);
        }
        assert_eq!(
            " stall +1 @2 ".parse::<FaultSpec>().unwrap().to_string(),
            "stall@2+1"
        );
        assert_eq!("clear".parse(), Ok(FaultCommand::Clear(None)));
        assert_eq!(
            "clear=noise".parse(),
            Ok(FaultCommand::Clear(Some(FaultKind::Noise)))
        );
    }

    #[test]
    fn bad_specs_are_errors() {
        for text in [
            "",
            "noise",
            "noise=",
            "noise=x",
            "stall=1",
            "version=300",
            "version=-1",
            "drop=0.1@",
            "drop=0.1@1@2",
            "drop=0.1+1+2",
        ] {
            assert!(
                matches!(
                    text.parse::<FaultSpec>(),
                    Err(FaultError::Syntax(_) | FaultError::Kind(_))
                ),
                "{text:?}"
            );
        }
        for text in [
            "drop=1.5",
            "corrupt=-0.1",
            "noise=-3",
            "noise=inf",
            "latency=20",
            "stall@-1",
            "stall+0",
        ] {
            assert!(
                matches!(text.parse::<FaultSpec>(), Err(FaultError::Value(_))),
                "{text:?}"
            );
        }
        assert!(matches!(
            "flood=3".parse::<FaultSpec>(),
            Err(FaultError::Kind(_))
        ));
    }

    #[test]
    fn windows_in_device_and_session_time() {
        let mut set = FaultSet::default();
        let cmd = |s: &str| s.parse::<FaultCommand>().unwrap();
        set.command(10.0, cmd("noise=200"));
        set.command(10.0, cmd("noise=0+5"));
        set.command(10.0, cmd("stall@2+1"));
        assert_eq!(set.active(10.0, 0.0).noise, 0.0, "the later one wins");
        assert_eq!(set.active(14.999, 0.0).noise, 0.0);
        assert_eq!(set.active(15.0, 0.0).noise, 200.0, "then the first again");
        assert_eq!(set.entries.len(), 2, "the ended one is forgotten");
        assert!(!set.active(15.0, 1.999).stall);
        assert!(set.active(15.0, 2.0).stall, "session time 2 s");
        assert!(!set.active(15.0, 3.0).stall);
        assert!(set.active(99.0, 2.5).stall, "in every session");
        set.command(20.0, cmd("clear=stall"));
        assert!(!set.active(99.0, 2.5).stall);
        assert_eq!(set.active(99.0, 2.5).noise, 200.0);
        set.command(20.0, cmd("clear"));
        assert_eq!(set.active(99.0, 2.5), ActiveFaults::default());
        assert_eq!(ActiveFaults::default().describe(), "none");
    }
}
