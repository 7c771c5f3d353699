//! The hardware-adapter FMU (`kite_hardware`): the variable table and its binding to the
//! serial [`link::Link`] to the ground station. It has the kite plant's `u` input and its
//! `theta`/`phi` outputs, so a system file flies a real kite by swapping the plant for it.
//!
//! The port is opened, locked and handshaken in `fmi2ExitInitializationMode` (a tool that
//! only instantiates must not grab the device) and released in `fmi2Terminate`, `fmi2Reset`
//! and `fmi2FreeInstance`, always with neutral steering and the motor disarmed first.

pub mod link;
pub mod pacing;

use fmi2_cosim::{DefaultExperiment, Model, ModelError, ModelInfo, StepOutcome, Values, VarDecl};
use link::{Calibration, Link, LinkConfig, Received, Shared};
use pacing::Pacer;
use std::sync::Arc;
use std::time::{Duration, Instant};

fmi2_cosim::variables! {
    pub static VARIABLES;
    pub U: RealVar = VarDecl::real("u").input().start(0.0).min(-1.0).max(1.0)
        .unit("1").describe("Steering command sent to the device each step (it clamps and rate-limits it)");
    pub ARM: BooleanVar = VarDecl::boolean("arm").input().start_boolean(true)
        .describe("Arm the steering motor; false: the device holds neutral");
    pub PORT: StringVar = VarDecl::string("port").parameter().start_string("/dev/ttyUSB0")
        .describe("Serial port of the ground station, e.g. /dev/ttyUSB0 or /dev/serial/by-id/...");
    pub BAUD: IntegerVar = VarDecl::integer("baud").parameter().start_integer(115200).min(1200.0).max(4000000.0)
        .describe("Baud rate");
    pub LINK_TIMEOUT: RealVar = VarDecl::real("link_timeout").parameter().start(0.5).min(0.01).max(60.0).unit("s")
        .describe("The link is lost when the newest trusted state is older than this (by the device's clock) or the device has applied none of the commands sent for this long: checked inside long steps too, the step fails at once, steering neutral and disarmed");
    pub STALE_AFTER: RealVar = VarDecl::real("stale_after").parameter().start(0.05).min(0.001).max(60.0).unit("s")
        .describe("A step warns (fmi2Warning) when the newest trusted state is older than this, or the device has not applied the commands of this long");
    pub HANDSHAKE_TIMEOUT: RealVar = VarDecl::real("handshake_timeout").parameter().start(1.0).min(0.01).max(60.0).unit("s")
        .describe("Time the device has to answer the handshake and send its first state");
    pub THETA_OFFSET: RealVar = VarDecl::real("theta_offset").parameter().start(0.0).min(-7.0).max(7.0).unit("rad")
        .describe("Encoder calibration: theta = theta_sign (angle_1 - theta_offset)");
    pub THETA_SIGN: IntegerVar = VarDecl::integer("theta_sign").parameter().start_integer(1).min(-1.0).max(1.0)
        .describe("Encoder calibration: +1 or -1, the sign of the first line angle");
    pub PHI_OFFSET: RealVar = VarDecl::real("phi_offset").parameter().start(0.0).min(-7.0).max(7.0).unit("rad")
        .describe("Encoder calibration: phi = phi_sign (angle_2 - phi_offset)");
    pub PHI_SIGN: IntegerVar = VarDecl::integer("phi_sign").parameter().start_integer(1).min(-1.0).max(1.0)
        .describe("Encoder calibration: +1 or -1, the sign of the second line angle");
    pub REAL_TIME: BooleanVar = VarDecl::boolean("real_time").parameter().start_boolean(true)
        .describe("Pace fmi2DoStep to the wall clock: a step from t by h returns at t + h (false: return at once with the newest state)");
    pub THETA: RealVar = VarDecl::real("theta").output().unit("rad")
        .initial_depends_on(&[]).describe("Calibrated first line angle (Eq. 18) of the newest trusted state");
    pub PHI: RealVar = VarDecl::real("phi").output().unit("rad")
        .initial_depends_on(&[]).describe("Calibrated second line angle (Eq. 18) of the newest trusted state");
    pub MOTOR_POSITION: RealVar = VarDecl::real("motor_position").output()
        .unit("1").initial_depends_on(&[]).describe("Steering motor position reported by the device [-1, 1]");
    pub U_APPLIED: RealVar = VarDecl::real("u_applied").output()
        .unit("1").initial_depends_on(&[]).describe("The u the device reports it applied, after its clamp and rate limit");
    pub LINK_OK: BooleanVar = VarDecl::boolean("link_ok").output()
        .initial_depends_on(&[]).describe("The newest trusted state is at most stale_after old by the device's clock, the device applies the commands, and the port works");
    pub STATE_AGE: RealVar = VarDecl::real("state_age").output().unit("s")
        .initial_depends_on(&[]).describe("Age of the newest trusted state when the step ended, by the device's clock (at least the time since it arrived)");
    pub FAILSAFE: BooleanVar = VarDecl::boolean("failsafe").output()
        .initial_depends_on(&[]).describe("The device's watchdog fired: neutral steering, latched until a fresh armed command");
    pub BAD_FRAMES: IntegerVar = VarDecl::integer("bad_frames").output()
        .initial_depends_on(&[]).describe("Frames from the device that failed to decode (noise, CRC, version, length) or were refused (implausible values, a repeated or older state, a clock that stood still or jumped)");
    pub DEVICE_BAD_FRAMES: IntegerVar = VarDecl::integer("device_bad_frames").output()
        .initial_depends_on(&[]).describe("Frames from the host that the device reports it dropped");
    pub ARMED: BooleanVar = VarDecl::boolean("armed").output()
        .initial_depends_on(&[]).describe("The device reports the motor armed");
    pub ENCODER_FAULT: BooleanVar = VarDecl::boolean("encoder_fault").output()
        .initial_depends_on(&[]).describe("The device reports an encoder fault (theta and phi hold the last trusted values)");
    pub OVERRUNS: IntegerVar = VarDecl::integer("overruns").output()
        .initial_depends_on(&[]).describe("With real_time: steps that started after their end was due");
    pub DEVICE_TIME: RealVar = VarDecl::real("device_time").output().unit("s")
        .initial_depends_on(&[]).describe("The device's clock in the newest state");
}

const DOCUMENTATION: &str = r#"
<h2>Hardware adapter</h2>
<p>Connects the controller to the ground station over a serial port with the kitefmu
ground-station protocol (kite-protocol/PROTOCOL.md: COBS frames with CRC-16, versioned
Command, State and handshake messages). It replaces the kite plant in a system file: input
<code>u</code>, outputs <code>theta</code> and <code>phi</code> (no heading: the controller
estimates it from the position).</p>
<ul>
<li><b>fmi2ExitInitializationMode</b> opens and locks the port (a second instance fails
with "busy"), sends Hello and waits up to <code>handshake_timeout</code> for the device's
answer and its first state. A missing port, a busy port, a device that does not answer
and a device of another protocol version each fail with fmi2Error and a message that says
which. Instantiating and setting parameters never touch the port.</li>
<li><b>fmi2DoStep(t, h)</b> sends one command (u, arm), then with <code>real_time</code>
waits until the wall clock reaches t + h on the schedule of the first step, repeating the
command every 50 ms, and copies the newest state a reader thread decoded. It never blocks
on the device: a stale state (older than <code>stale_after</code>) gives fmi2Warning;
older than <code>link_timeout</code>, or no command applied by the device for that long,
is fmi2Error at once, inside a long step too: neutral, disarmed and the port released,
the last trusted values kept in the outputs.</li>
<li><b>Freshness</b> comes from the device's own counters: a state is taken only if its
sequence number is newer and its clock later than the last one's (a frozen device that
replays a frame is stale), and it is aged by the device's clock (a late device is old).
A state with implausible values (angles off the sphere after calibration, steering
outside [-1, 1], an acknowledged command that was never sent) is a bad frame and changes
no output.</li>
<li><b>fmi2Terminate</b>, fmi2Reset and fmi2FreeInstance send neutral, disarmed commands,
stop the reader and close the port. If the host dies instead, the device's watchdog goes
to neutral by itself.</li>
<li>Calibration: theta = theta_sign (angle_1 - theta_offset), phi = phi_sign (angle_2 -
phi_offset). A state with an encoder fault does not update theta and phi.</li>
<li>Hardware cannot roll back: canGetAndSetFMUstate is false.</li>
</ul>
"#;

/// The adapter's settings, read from its parameters.
#[derive(Clone, Debug, PartialEq)]
struct Settings {
    link: LinkConfig,
    link_timeout: f64,
    stale_after: f64,
    real_time: bool,
}

fn sign(values: &Values, var: fmi2_cosim::IntegerVar, name: &str) -> Result<f64, ModelError> {
    match values.integer(var) {
        1 => Ok(1.0),
        -1 => Ok(-1.0),
        other => Err(ModelError(format!("{name} = {other}: must be +1 or -1"))),
    }
}

impl Settings {
    fn read(values: &Values) -> Result<Self, ModelError> {
        let port = values.string(PORT);
        if port.trim().is_empty() {
            return Err(ModelError::new(
                "port is empty: set it to the ground station's serial port, e.g. /dev/ttyUSB0",
            ));
        }
        let baud = u32::try_from(values.integer(BAUD))
            .map_err(|_| ModelError::new("baud must be positive"))?;
        let (link_timeout, stale_after) = (values.real(LINK_TIMEOUT), values.real(STALE_AFTER));
        if stale_after > link_timeout {
            return Err(ModelError(format!(
                "stale_after = {stale_after} s is longer than link_timeout = {link_timeout} s"
            )));
        }
        Ok(Settings {
            link: LinkConfig {
                port,
                baud,
                handshake_timeout: Duration::from_secs_f64(values.real(HANDSHAKE_TIMEOUT)),
                calibration: Calibration {
                    theta: (
                        values.real(THETA_OFFSET),
                        sign(values, THETA_SIGN, "theta_sign")?,
                    ),
                    phi: (values.real(PHI_OFFSET), sign(values, PHI_SIGN, "phi_sign")?),
                },
            },
            link_timeout,
            stale_after,
            real_time: values.boolean(REAL_TIME),
        })
    }
}

/// The hardware adapter. It has no FMU state (canGetAndSetFMUstate = false): hardware
/// does not roll back, so the model is never copied.
#[derive(Debug)]
pub struct KiteHardware {
    settings: Settings,
    link: Option<Arc<Link>>,
    pacer: Pacer,
}

/// With `real_time`, the command is repeated this often during a step, well inside the
/// device's watchdog (0.2 s), so that a long communication step does not trip it.
const RESEND_INTERVAL: Duration = Duration::from_millis(50);
/// A step waiting for its end wakes this long after the link would pass `link_timeout`,
/// so that the check then finds it past.
const EXPIRY_SLACK: Duration = Duration::from_millis(1);

fn as_i32(n: u64) -> i32 {
    i32::try_from(n).unwrap_or(i32::MAX)
}

impl KiteHardware {
    /// Commands neutral, disarms and closes the port at once after a failed step: FMI
    /// forbids fmi2Terminate in the error state, and the device should not wait for the
    /// master's Reset or FreeInstance (or its own watchdog) to be released.
    fn release(&mut self) {
        if let Some(link) = self.link.take() {
            let _ = link.close();
        }
    }

    /// Copies what the reader has seen into the outputs; returns the trusted state's age
    /// and how long the device has gone without applying a command.
    fn write_outputs(
        &self,
        values: &mut Values,
        link: &Link,
        seen: &Shared,
        now: Instant,
    ) -> (f64, f64) {
        let age = link.state_age(seen, now);
        let commands = link.command_age(seen, now);
        if let Some(Received { state, .. }) = seen.newest {
            values.set_real(MOTOR_POSITION, f64::from(state.motor_position));
            values.set_real(U_APPLIED, f64::from(state.u_applied));
            values.set_boolean(FAILSAFE, state.status.failsafe);
            values.set_boolean(ARMED, state.status.armed);
            values.set_boolean(ENCODER_FAULT, state.status.encoder_fault);
            values.set_integer(DEVICE_BAD_FRAMES, as_i32(u64::from(state.bad_frames)));
            values.set_real(DEVICE_TIME, state.device_time_us as f64 * 1e-6);
        }
        let stale_after = self.settings.stale_after;
        values.set_boolean(
            LINK_OK,
            age <= stale_after && commands <= stale_after && seen.failure.is_none(),
        );
        values.set_integer(BAD_FRAMES, as_i32(seen.bad_frames));
        values.set_integer(
            OVERRUNS,
            i32::try_from(self.pacer.overruns).unwrap_or(i32::MAX),
        );
        if let Some(trusted) = seen.newest_trusted {
            values.set_real(THETA, trusted.theta);
            values.set_real(PHI, trusted.phi);
            values.set_real(STATE_AGE, age);
        }
        (age, commands)
    }

    /// Ends a step on a lost link: neutral, disarmed and the port released at once (the
    /// master may not call fmi2Terminate after the error), theta and phi kept.
    /// The link is lost: the outputs say so (read in the error state, for diagnosis:
    /// `link_ok` false, the true `state_age`, theta and phi the last trusted), then the
    /// device is released.
    fn lose(&mut self, values: &mut Values, link: &Link, why: &str) -> ModelError {
        self.write_outputs(values, link, &link.snapshot(), Instant::now());
        values.set_boolean(LINK_OK, false);
        let port = link.port().to_string();
        self.release();
        ModelError(format!(
            "the link to \"{port}\" is lost: {why}; steering neutral and disarmed, the port \
             released; theta and phi keep the last trusted values"
        ))
    }
}

/// Whether the device has applied a command of this session: its newest State reports one
/// (the device forgets its last command at the session's Hello and reports 0 until then).
fn echoed(seen: &Shared) -> bool {
    seen.newest.is_some_and(|r| r.state.command_seq != 0)
}

impl Model for KiteHardware {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "kite_hardware",
        model_name: "kite_hardware",
        description: "Hardware adapter: the ground station's steering motor and line-angle encoders over a serial link",
        version: env!("CARGO_PKG_VERSION"),
        variables: VARIABLES,
        default_experiment: DefaultExperiment {
            start_time: 0.0,
            stop_time: 60.0,
            step_size: 0.03,
        },
        can_get_and_set_fmu_state: false,
        documentation_html: DOCUMENTATION,
    };

    fn initialize(values: &mut Values, _context: &fmi2_cosim::Context) -> Result<Self, ModelError> {
        let settings = Settings::read(values)?;
        values.set_boolean(LINK_OK, false);
        Ok(KiteHardware {
            settings,
            link: None,
            pacer: Pacer::default(),
        })
    }

    fn exit_initialization(
        &mut self,
        values: &mut Values,
        context: &fmi2_cosim::Context,
    ) -> Result<(), ModelError> {
        let link = Link::open(&self.settings.link).map_err(|e| ModelError(e.to_string()))?;
        context.log(
            fmi2_cosim::ffi::Status::Ok,
            &format!(
                "the ground station at \"{}\" answered the handshake; commands go out \
                 disarmed until a state echoes one",
                link.port()
            ),
        );
        self.write_outputs(values, &link, &link.snapshot(), Instant::now());
        self.link = Some(Arc::new(link));
        Ok(())
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        _context: &fmi2_cosim::Context,
        time: f64,
        step: f64,
    ) -> Result<StepOutcome, ModelError> {
        let link =
            Arc::clone(self.link.as_ref().ok_or_else(|| {
                ModelError::new("the link is not open: initialization did not end")
            })?);
        let link_timeout = self.settings.link_timeout;
        // No armed command goes out on information older than link_timeout.
        if let Some(why) = link.lost(&link.snapshot(), Instant::now(), link_timeout) {
            return Err(self.lose(values, &link, &why));
        }
        // Until a State of this session echoes a command, nothing bounds the age of the
        // states (their transit is unknown: a device late from the start looks fresh by its
        // own clock), so the commands go out disarmed; after it, the echo check does.
        let (u, arm) = (values.real(U), values.boolean(ARM));
        let armed = |seen: &Shared| arm && echoed(seen);
        let mut sent = link.send(u, armed(&link.snapshot()));
        if self.settings.real_time {
            // A step longer than the device's watchdog must not trip it: the command is
            // repeated every RESEND_INTERVAL while the step waits. The link is checked at
            // each wake-up, and the wake-ups come no later than the moment the newest
            // state or the oldest unapplied command would pass link_timeout: the step
            // fails then, not at its end.
            let due = self.pacer.due(Instant::now(), time, step);
            let mut next_send = Instant::now() + RESEND_INTERVAL;
            loop {
                let now = Instant::now();
                let seen = link.snapshot();
                if let Some(why) = link.lost(&seen, now, link_timeout) {
                    return Err(self.lose(values, &link, &why));
                }
                if now >= due {
                    break;
                }
                if now >= next_send {
                    sent = sent.and(link.send(u, armed(&seen)));
                    next_send = now + RESEND_INTERVAL;
                }
                let margin =
                    link_timeout - link.state_age(&seen, now).max(link.command_age(&seen, now));
                let expiry = now + Duration::from_secs_f64(margin.max(0.0)) + EXPIRY_SLACK;
                std::thread::sleep(
                    due.min(next_send)
                        .min(expiry)
                        .saturating_duration_since(now),
                );
            }
        }
        let seen = link.snapshot();
        let now = Instant::now();
        let (age, commands) = self.write_outputs(values, &link, &seen, now);
        if let Some(why) = link.lost(&seen, now, link_timeout) {
            return Err(self.lose(values, &link, &why));
        }
        let why = || {
            let mut why = Vec::new();
            if let Err(e) = &sent {
                why.push(e.to_string());
            }
            if seen.newest.is_some_and(|r| r.state.status.encoder_fault) {
                why.push("the device reports an encoder fault".into());
            }
            if let Some(refused) = &seen.refused {
                why.push(format!("the last state refused: {refused}"));
            }
            if why.is_empty() {
                String::new()
            } else {
                format!(" ({})", why.join("; "))
            }
        };
        let stale_after = self.settings.stale_after;
        if age > stale_after {
            return Ok(StepOutcome::Warning(format!(
                "the newest trusted state is {age:.3} s old (stale_after = {stale_after} s){}",
                why()
            )));
        }
        if commands > stale_after {
            return Ok(StepOutcome::Warning(format!(
                "the device has not applied the commands of the last {commands:.3} s \
                 (stale_after = {stale_after} s){}",
                why()
            )));
        }
        if let Err(e) = sent {
            return Ok(StepOutcome::Warning(e.to_string()));
        }
        // Fail-safe after the device applied one of this link's commands (command_seq 0:
        // none yet, e.g. latched at boot and not yet cleared by the first command).
        if arm
            && seen
                .newest
                .is_some_and(|r| r.state.status.failsafe && r.state.command_seq != 0)
        {
            return Ok(StepOutcome::Warning(
                "the device reports fail-safe (its watchdog fired): steering neutral until a fresh armed command".into(),
            ));
        }
        Ok(StepOutcome::Complete)
    }

    fn terminate(
        &mut self,
        values: &mut Values,
        _context: &fmi2_cosim::Context,
    ) -> Result<(), ModelError> {
        let result = match self.link.take() {
            Some(link) => link.close().map_err(|e| ModelError(e.to_string())),
            None => Ok(()),
        };
        values.set_boolean(LINK_OK, false);
        result
    }
}

fmi2_cosim::export_fmu!(KiteHardware);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_one_declaration_is_valid_and_equals_the_committed_model_description() {
        let committed = include_str!("../../modelDescription/kite_hardware.xml");
        fmi2_cosim::xml::check_declaration(&KiteHardware::INFO, committed).unwrap();
        let page = include_str!("../../docs/fmu/kite_hardware.html");
        fmi2_cosim::xml::check_documentation(&KiteHardware::INFO, page).unwrap();
    }

    #[test]
    fn initialization_checks_the_settings_without_touching_the_port() {
        let mut values = Values::from_start(VARIABLES);
        values.set_string(PORT, "/dev/kitefmu-no-such-port");
        let model = KiteHardware::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap();
        assert!(model.link.is_none());
        values.set_integer(THETA_SIGN, 0);
        let err = KiteHardware::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap_err();
        assert!(err.0.contains("theta_sign = 0"), "{err}");
        values.set_integer(THETA_SIGN, -1);
        values.set_real(STALE_AFTER, 2.0);
        let err = KiteHardware::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap_err();
        assert!(err.0.contains("stale_after"), "{err}");
    }

    #[test]
    fn the_calibration_is_read_from_the_parameters() {
        let mut values = Values::from_start(VARIABLES);
        values.set_real(THETA_OFFSET, 0.25);
        values.set_integer(PHI_SIGN, -1);
        values.set_real(PHI_OFFSET, -0.5);
        let model = KiteHardware::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap();
        let c = model.settings.link.calibration;
        assert_eq!((c.theta, c.phi), ((0.25, 1.0), (-0.5, -1.0)));
    }
}
