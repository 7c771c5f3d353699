//! The ground station's behaviour as plain Rust: what its firmware does with the frames
//! it receives and what it reports, with time passed in (seconds, any origin) and no I/O.
//!
//! This is the reference that firmware is written against and that the device simulator
//! (`harness device-sim`) runs; `PROTOCOL.md` states the same rules with their numbers.
//!
//! - **Sessions**: every Hello is answered by a HelloAck with the same `seq` and starts a
//!   new session: the sequence numbers of the previous session are forgotten (the first
//!   command of a session is always accepted), the device disarms (neutral through the
//!   slew limiter) and the watchdog restarts. A latched fail-safe stays latched. Commands
//!   are accepted without a Hello too (a device that rebooted under a running host).
//! - **Commands** are applied only if their `seq` is newer than the last applied one in
//!   serial-number arithmetic (`(i32)(seq - last) > 0`, so the counter may wrap); a stale
//!   or repeated command is ignored and does not feed the watchdog. An armed command's `u`
//!   is clamped to [-1, 1] and becomes the target; a disarmed one sets the target to 0.
//! - **Slew limiter**: the applied `u` moves towards the target by at most
//!   `slew_rate · dt` per update; it protects the motor from the host's steps.
//! - **Watchdog**: at the first update at least `watchdog` seconds after the last applied
//!   command (or the session's start, or the boot; to within 1 ns) the device latches the
//!   fail-safe: disarmed, target 0, and the applied `u` set to 0 at once, bypassing the
//!   slew limiter (the fail-safe is the device's own action, not a host command to
//!   smooth). Only a fresh armed command clears the latch.
//! - **Bad frames**: every frame that fails to decode, and every decoded message a device
//!   does not take (State, HelloAck, a command with a non-finite `u`), is counted.

use crate::{FrameError, Message, State, Status};

/// The watchdog's default timeout \[s\].
pub const DEFAULT_WATCHDOG: f64 = 0.2;

/// The slew limiter's default rate [1/s]: full travel (-1 to 1) in 0.2 s.
pub const DEFAULT_SLEW_RATE: f64 = 10.0;

/// The applied `u` stays within ±this (the protocol's normalised steering).
pub const U_LIMIT: f64 = 1.0;

/// Times this close to the watchdog timeout count as reaching it (`0.7 - 0.5` is less
/// than `0.2` in floating point).
const TIME_TOLERANCE: f64 = 1e-9;

/// The device's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviceConfig {
    /// Seconds without an applied command after which the fail-safe latches.
    pub watchdog: f64,
    /// Largest rate of change of the applied `u` [1/s]; infinite: no limit.
    pub slew_rate: f64,
    /// The identifier the device answers a Hello with.
    pub device_id: u32,
}

impl Default for DeviceConfig {
    fn default() -> Self {
        DeviceConfig {
            watchdog: DEFAULT_WATCHDOG,
            slew_rate: DEFAULT_SLEW_RATE,
            device_id: 1,
        }
    }
}

/// A setting the device cannot run with.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The watchdog timeout is not a positive finite number of seconds.
    #[error("watchdog {0} s: must be positive and finite")]
    Watchdog(f64),
    /// The slew rate is not positive (infinity is allowed: no limit).
    #[error("slew rate {0} /s: must be positive (infinite for no limit)")]
    SlewRate(f64),
}

impl DeviceConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.watchdog.is_finite() && self.watchdog > 0.0) {
            return Err(ConfigError::Watchdog(self.watchdog));
        }
        if self.slew_rate.is_nan() || self.slew_rate <= 0.0 {
            return Err(ConfigError::SlewRate(self.slew_rate));
        }
        Ok(())
    }
}

/// The last command the device applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Applied {
    /// Its sequence number.
    pub seq: u32,
    /// When it was applied \[s\].
    pub time: f64,
}

/// What the device measures, for [`Device::state`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Measurement {
    /// Raw angle of the first encoder \[rad\].
    pub angle_1: f64,
    /// Raw angle of the second encoder \[rad\].
    pub angle_2: f64,
    /// Steering motor position [-1, 1].
    pub motor_position: f64,
    /// An encoder reports a fault.
    pub encoder_fault: bool,
}

/// The device's state.
#[derive(Clone, Debug, PartialEq)]
pub struct Device {
    config: DeviceConfig,
    sessions: u32,
    /// The last applied command of this session (`None`: the next is accepted).
    applied: Option<Applied>,
    /// The watchdog's reference time: the last applied command, session start or boot.
    heard: f64,
    armed: bool,
    failsafe: bool,
    target: f64,
    u_applied: f64,
    last_update: Option<f64>,
    bad_frames: u32,
    state_seq: u32,
}

use crate::seq_is_newer as is_newer;

/// A finite f64 as f32, or `None`.
fn finite_f32(x: f64) -> Option<f32> {
    let y = x as f32;
    y.is_finite().then_some(y)
}

impl Device {
    /// A device booted at `now`: disarmed, neutral, no session yet.
    pub fn new(config: DeviceConfig, now: f64) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Device {
            config,
            sessions: 0,
            applied: None,
            heard: now,
            armed: false,
            failsafe: false,
            target: 0.0,
            u_applied: 0.0,
            last_update: None,
            bad_frames: 0,
            state_seq: 0,
        })
    }

    /// Handles one received frame (decoded, or the reason it is not a frame) at `now`;
    /// returns the reply to send, if any (the HelloAck of a Hello).
    pub fn receive(&mut self, now: f64, frame: Result<Message, FrameError>) -> Option<Message> {
        match frame {
            Ok(Message::Hello { seq }) => {
                self.sessions = self.sessions.wrapping_add(1);
                self.applied = None;
                self.heard = now;
                self.armed = false;
                self.target = 0.0;
                Some(Message::HelloAck {
                    seq,
                    device_id: self.config.device_id,
                })
            }
            Ok(Message::Command(c)) if c.u.is_finite() => {
                if self.applied.is_some_and(|a| !is_newer(c.seq, a.seq)) {
                    return None;
                }
                self.applied = Some(Applied {
                    seq: c.seq,
                    time: now,
                });
                self.heard = now;
                self.armed = c.arm;
                if c.arm {
                    self.failsafe = false;
                    self.target = f64::from(c.u).clamp(-U_LIMIT, U_LIMIT);
                } else {
                    self.target = 0.0;
                }
                None
            }
            Ok(_) | Err(_) => {
                self.bad_frames = self.bad_frames.saturating_add(1);
                None
            }
        }
    }

    /// Advances the watchdog and the slew limiter to `now` (the limiter moves by
    /// `slew_rate` times the time since the previous update; nothing at the first).
    pub fn update(&mut self, now: f64) {
        if !self.failsafe && now - self.heard >= self.config.watchdog - TIME_TOLERANCE {
            self.failsafe = true;
            self.armed = false;
            self.target = 0.0;
            self.u_applied = 0.0;
        }
        let dt = self.last_update.map_or(0.0, |t| (now - t).max(0.0));
        self.last_update = Some(now);
        let step = if self.config.slew_rate.is_infinite() {
            f64::INFINITY
        } else {
            self.config.slew_rate * dt
        };
        let change = (self.target - self.u_applied).max(-step).min(step);
        if change.is_finite() {
            self.u_applied += change;
        }
    }

    /// The State message to send at `now` with `measurement`; each call takes the next
    /// sequence number. A non-finite angle is sent as 0 with the encoder fault set.
    pub fn state(&mut self, now: f64, measurement: &Measurement) -> State {
        let seq = self.state_seq;
        self.state_seq = self.state_seq.wrapping_add(1);
        let angle_1 = finite_f32(measurement.angle_1);
        let angle_2 = finite_f32(measurement.angle_2);
        State {
            seq,
            command_seq: self.applied.map_or(0, |a| a.seq),
            angle_1: angle_1.unwrap_or(0.0),
            angle_2: angle_2.unwrap_or(0.0),
            motor_position: finite_f32(measurement.motor_position.clamp(-U_LIMIT, U_LIMIT))
                .unwrap_or(0.0),
            u_applied: self.u_applied as f32,
            status: Status {
                armed: self.armed,
                failsafe: self.failsafe,
                encoder_fault: measurement.encoder_fault || angle_1.is_none() || angle_2.is_none(),
            },
            bad_frames: self.bad_frames,
            device_time_us: (now * 1e6).round() as u64,
        }
    }

    /// The settings.
    pub fn config(&self) -> &DeviceConfig {
        &self.config
    }

    /// Hellos received.
    pub fn sessions(&self) -> u32 {
        self.sessions
    }

    /// The last command applied in this session.
    pub fn applied(&self) -> Option<Applied> {
        self.applied
    }

    /// Whether the motor is armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Whether the fail-safe is latched.
    pub fn failsafe(&self) -> bool {
        self.failsafe
    }

    /// The target of the slew limiter (the clamped command, 0 when disarmed).
    pub fn target(&self) -> f64 {
        self.target
    }

    /// The applied `u`, after clamping and slew limiting.
    pub fn u_applied(&self) -> f64 {
        self.u_applied
    }

    /// Frames received that the device could not use.
    pub fn bad_frames(&self) -> u32 {
        self.bad_frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Command;

    fn command(seq: u32, u: f32, arm: bool) -> Result<Message, FrameError> {
        Ok(Message::Command(Command {
            seq,
            u,
            arm,
            host_time_us: 0,
        }))
    }

    fn device() -> Device {
        Device::new(DeviceConfig::default(), 0.0).unwrap()
    }

    /// Updates every 10 ms from `from` (exclusive) to `to` (inclusive), as k / 100 s.
    fn run(d: &mut Device, from: u32, to: u32) {
        for k in from + 1..=to {
            d.update(f64::from(k) / 100.0);
        }
    }

    #[test]
    fn the_slew_limiter_moves_ten_per_second() {
        let mut d = device();
        d.update(0.0);
        d.receive(0.0, command(1, 0.375, true));
        let mut seen = Vec::new();
        for k in 1..=5 {
            d.receive(f64::from(k) / 100.0, command(1 + k, 0.375, true));
            d.update(f64::from(k) / 100.0);
            seen.push(d.u_applied());
        }
        let expected = [0.1, 0.2, 0.3, 0.375, 0.375];
        for (got, want) in seen.iter().zip(expected) {
            assert!((got - want).abs() < 1e-12, "{seen:?}");
        }
        // Down to -0.375 at the same rate: 0.75 takes 8 updates of 10 ms (0.075 s).
        for k in 6..=13 {
            d.receive(f64::from(k) / 100.0, command(1 + k, -0.375, true));
            d.update(f64::from(k) / 100.0);
            if k < 13 {
                assert!(d.u_applied() > -0.375 + 0.02, "{k}: {}", d.u_applied());
            }
        }
        assert!((d.u_applied() + 0.375).abs() < 1e-12);
    }

    #[test]
    fn commands_are_clamped_to_the_unit_range() {
        let mut d = device();
        d.receive(0.0, command(1, 3.0, true));
        assert_eq!(d.target(), 1.0);
        d.receive(0.0, command(2, -7.5, true));
        assert_eq!(d.target(), -1.0);
        run(&mut d, 0, 15);
        assert!((d.u_applied() + 1.0).abs() < 1e-12, "{}", d.u_applied());
        let state = d.state(0.15, &Measurement::default());
        assert_eq!(state.u_applied, -1.0);
    }

    #[test]
    fn the_watchdog_latches_neutral_200_ms_after_the_last_command() {
        let mut d = device();
        d.update(0.0);
        for k in 0..=50 {
            d.receive(f64::from(k) / 100.0, command(k + 1, 0.5, true));
            d.update(f64::from(k) / 100.0);
        }
        assert!((d.u_applied() - 0.5).abs() < 1e-12);
        run(&mut d, 50, 69);
        assert!(!d.failsafe() && d.armed(), "0.19 s after the last command");
        assert!(
            (d.u_applied() - 0.5).abs() < 1e-12,
            "held until the watchdog fires"
        );
        d.update(0.70);
        assert!(d.failsafe() && !d.armed(), "0.20 s after");
        assert_eq!(d.u_applied(), 0.0, "at once, not through the slew limiter");
        let status = d.state(0.7, &Measurement::default()).status;
        assert!(status.failsafe && !status.armed);
    }

    #[test]
    fn a_booted_device_without_a_host_latches_too() {
        let mut d = Device::new(DeviceConfig::default(), 3.0).unwrap();
        d.update(3.19);
        assert!(!d.failsafe());
        d.update(3.2);
        assert!(d.failsafe());
    }

    #[test]
    fn only_a_fresh_armed_command_clears_the_latch() {
        let mut d = device();
        d.receive(0.0, command(10, 0.2, true));
        run(&mut d, 0, 30);
        assert!(d.failsafe());
        d.receive(0.31, command(11, 0.4, false));
        d.update(0.32);
        assert!(d.failsafe(), "a disarmed command does not clear it");
        d.receive(0.33, command(11, 0.4, true));
        d.receive(0.33, command(9, 0.4, true));
        d.update(0.34);
        assert!(d.failsafe(), "stale or repeated commands do not clear it");
        assert_eq!(d.u_applied(), 0.0);
        d.receive(0.35, command(12, 0.4, true));
        assert!(!d.failsafe() && d.armed());
        d.update(0.36);
        // Back through the limiter: 10 /s over the 20 ms since the update at 0.34 s.
        assert!((d.u_applied() - 0.2).abs() < 1e-9, "{}", d.u_applied());
    }

    #[test]
    fn stale_and_repeated_commands_are_ignored() {
        let mut d = device();
        d.receive(0.0, command(5, 0.3, true));
        d.receive(0.01, command(5, 0.9, true));
        d.receive(0.02, command(4, -0.9, true));
        assert_eq!(d.target(), f64::from(0.3f32));
        assert_eq!(d.applied(), Some(Applied { seq: 5, time: 0.0 }));
        d.update(0.0);
        d.update(0.19);
        assert!(!d.failsafe());
        d.update(0.2);
        assert!(d.failsafe(), "ignored commands do not feed the watchdog");
        d.receive(0.21, command(6, -0.2, true));
        assert_eq!(d.target(), f64::from(-0.2f32));
        assert_eq!(d.state(0.21, &Measurement::default()).command_seq, 6);
        // The counter may wrap: 0 is newer than u32::MAX, u32::MAX - 1 is not.
        d.receive(0.22, Ok(Message::Hello { seq: 1 }));
        d.receive(0.22, command(u32::MAX, 0.1, true));
        d.receive(0.23, command(0, 0.2, true));
        assert_eq!(d.applied().map(|a| a.seq), Some(0));
        d.receive(0.24, command(u32::MAX - 1, 0.3, true));
        assert_eq!(d.applied().map(|a| a.seq), Some(0));
    }

    #[test]
    fn a_disarmed_device_returns_to_neutral_through_the_limiter() {
        let mut d = device();
        d.receive(0.0, command(1, 0.5, true));
        run(&mut d, 0, 6);
        assert!((d.u_applied() - 0.5).abs() < 1e-12);
        d.receive(0.06, command(2, 0.8, false));
        assert!(!d.armed());
        assert_eq!(d.target(), 0.0);
        d.update(0.07);
        assert!((d.u_applied() - 0.4).abs() < 1e-12, "{}", d.u_applied());
        run(&mut d, 7, 12);
        assert_eq!(d.u_applied(), 0.0);
        assert!(!d.failsafe());
        assert!(!d.state(0.12, &Measurement::default()).status.armed);
    }

    #[test]
    fn a_hello_is_answered_and_starts_a_session() {
        let mut d = Device::new(
            DeviceConfig {
                device_id: 77,
                ..DeviceConfig::default()
            },
            0.0,
        )
        .unwrap();
        d.receive(0.0, command(100, 0.5, true));
        let reply = d.receive(0.05, Ok(Message::Hello { seq: 42 }));
        assert_eq!(
            reply,
            Some(Message::HelloAck {
                seq: 42,
                device_id: 77
            })
        );
        assert_eq!(d.sessions(), 1);
        assert!(
            !d.armed() && d.target() == 0.0,
            "a new session starts disarmed"
        );
        assert_eq!(d.applied(), None);
        d.receive(0.06, command(1, 0.2, true));
        assert_eq!(d.applied().map(|a| a.seq), Some(1), "first of a session");
        d.update(0.06);
        d.update(0.25);
        assert!(!d.failsafe(), "the command at 0.06 s feeds the watchdog");
        d.update(0.26);
        assert!(d.failsafe());
        d.receive(0.3, Ok(Message::Hello { seq: 43 }));
        d.update(0.31);
        assert!(d.failsafe(), "a Hello does not clear the latch");
        assert_eq!(d.sessions(), 2);
    }

    #[test]
    fn unusable_frames_are_counted_and_states_numbered() {
        let mut d = device();
        d.receive(0.0, Err(FrameError::Crc));
        d.receive(0.0, Err(FrameError::Version(2)));
        let state = d.state(0.0, &Measurement::default());
        d.receive(0.0, Ok(Message::State(state)));
        d.receive(0.0, command(1, f32::NAN, true));
        assert_eq!(d.bad_frames(), 4);
        assert_eq!(d.applied(), None);
        let m = Measurement {
            angle_1: 0.5,
            angle_2: -0.25,
            motor_position: 0.125,
            encoder_fault: false,
        };
        let s = d.state(1.234_567_4, &m);
        assert_eq!(s.seq, 1);
        assert_eq!(
            (s.angle_1, s.angle_2, s.motor_position),
            (0.5, -0.25, 0.125)
        );
        assert_eq!(s.bad_frames, 4);
        assert_eq!(s.device_time_us, 1_234_567);
        let s = d.state(
            2.0,
            &Measurement {
                angle_1: f64::NAN,
                ..m
            },
        );
        assert_eq!(s.seq, 2);
        assert!(s.status.encoder_fault && s.angle_1 == 0.0);
    }

    #[test]
    fn settings_are_checked() {
        let bad = |watchdog, slew_rate| {
            Device::new(
                DeviceConfig {
                    watchdog,
                    slew_rate,
                    device_id: 0,
                },
                0.0,
            )
            .err()
        };
        assert_eq!(bad(0.0, 10.0), Some(ConfigError::Watchdog(0.0)));
        assert!(matches!(
            bad(f64::NAN, 10.0),
            Some(ConfigError::Watchdog(_))
        ));
        assert_eq!(bad(0.2, -1.0), Some(ConfigError::SlewRate(-1.0)));
        assert!(matches!(bad(0.2, f64::NAN), Some(ConfigError::SlewRate(_))));
        assert_eq!(bad(0.2, f64::INFINITY), None);
        let mut d = Device::new(
            DeviceConfig {
                slew_rate: f64::INFINITY,
                ..DeviceConfig::default()
            },
            0.0,
        )
        .unwrap();
        d.receive(0.0, command(1, 0.7, true));
        d.update(0.0);
        assert_eq!(d.u_applied(), f64::from(0.7f32), "no limit");
    }
}
