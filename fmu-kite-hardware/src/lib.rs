//! The hardware-adapter FMU (`kite_hardware`): the variable table and its binding to the
//! serial [`link::Link`] to the ground station. It has the kite plant's `u` input and its
//! `theta`/`phi` outputs, so a system file flies a real kite by swapping the plant for it.
//!
//! The port is opened, locked and handshaken in `fmi2ExitInitializationMode` (a tool that
//! only instantiates must not grab the device) and released in `fmi2Terminate`, `fmi2Reset`
//! and `fmi2FreeInstance`, always with neutral steering and the motor disarmed first.

pub mod link;
pub mod pacing;

use fmi2_cosim::{
    CodecError, DefaultExperiment, Model, ModelError, ModelInfo, StateReader, StateWriter,
    StepOutcome, Values, VarDecl,
};
use link::{Link, LinkConfig, Received, Shared};
use pacing::Pacer;
use std::sync::Arc;
use std::time::{Duration, Instant};

fmi2_cosim::variables! {
    pub static VARIABLES;
    pub U: RealVar = VarDecl::real(0, "u").input().start(0.0).min(-1.0).max(1.0)
        .describe("Steering command sent to the device each step (it clamps and rate-limits it)");
    pub ARM: BooleanVar = VarDecl::boolean(1, "arm").input().start_boolean(true)
        .describe("Arm the steering motor; false: the device holds neutral");
    pub PORT: StringVar = VarDecl::string(2, "port").parameter().start_string("/dev/ttyUSB0")
        .describe("Serial port of the ground station, e.g. /dev/ttyUSB0 or /dev/serial/by-id/...");
    pub BAUD: IntegerVar = VarDecl::integer(3, "baud").parameter().start_integer(115200).min(1200.0).max(4000000.0)
        .describe("Baud rate");
    pub LINK_TIMEOUT: RealVar = VarDecl::real(4, "link_timeout").parameter().start(0.5).min(0.01).max(60.0).unit("s")
        .describe("A step fails (fmi2Error) when the newest trusted state is older than this");
    pub STALE_AFTER: RealVar = VarDecl::real(5, "stale_after").parameter().start(0.05).min(0.001).max(60.0).unit("s")
        .describe("A step warns (fmi2Warning) when the newest trusted state is older than this");
    pub HANDSHAKE_TIMEOUT: RealVar = VarDecl::real(6, "handshake_timeout").parameter().start(1.0).min(0.01).max(60.0).unit("s")
        .describe("Time the device has to answer the handshake and send its first state");
    pub THETA_OFFSET: RealVar = VarDecl::real(7, "theta_offset").parameter().start(0.0).min(-7.0).max(7.0).unit("rad")
        .describe("Encoder calibration: theta = theta_sign (angle_1 - theta_offset)");
    pub THETA_SIGN: IntegerVar = VarDecl::integer(8, "theta_sign").parameter().start_integer(1).min(-1.0).max(1.0)
        .describe("Encoder calibration: +1 or -1, the sign of the first line angle");
    pub PHI_OFFSET: RealVar = VarDecl::real(9, "phi_offset").parameter().start(0.0).min(-7.0).max(7.0).unit("rad")
        .describe("Encoder calibration: phi = phi_sign (angle_2 - phi_offset)");
    pub PHI_SIGN: IntegerVar = VarDecl::integer(10, "phi_sign").parameter().start_integer(1).min(-1.0).max(1.0)
        .describe("Encoder calibration: +1 or -1, the sign of the second line angle");
    pub REAL_TIME: BooleanVar = VarDecl::boolean(11, "real_time").parameter().start_boolean(true)
        .describe("Pace fmi2DoStep to the wall clock: a step from t by h returns at t + h (false: return at once with the newest state)");
    pub THETA: RealVar = VarDecl::real(12, "theta").output().unit("rad")
        .describe("Calibrated first line angle (Eq. 18) of the newest trusted state");
    pub PHI: RealVar = VarDecl::real(13, "phi").output().unit("rad")
        .describe("Calibrated second line angle (Eq. 18) of the newest trusted state");
    pub MOTOR_POSITION: RealVar = VarDecl::real(14, "motor_position").output()
        .describe("Steering motor position reported by the device [-1, 1]");
    pub U_APPLIED: RealVar = VarDecl::real(15, "u_applied").output()
        .describe("The u the device reports it applied, after its clamp and rate limit");
    pub LINK_OK: BooleanVar = VarDecl::boolean(16, "link_ok").output()
        .describe("A valid state frame arrived within stale_after");
    pub STATE_AGE: RealVar = VarDecl::real(17, "state_age").output().unit("s")
        .describe("Age of the newest trusted state when the step ended");
    pub FAILSAFE: BooleanVar = VarDecl::boolean(18, "failsafe").output()
        .describe("The device's watchdog fired: neutral steering, latched until a fresh armed command");
    pub BAD_FRAMES: IntegerVar = VarDecl::integer(19, "bad_frames").output()
        .describe("Frames from the device that failed to decode (noise, CRC, version, length)");
    pub DEVICE_BAD_FRAMES: IntegerVar = VarDecl::integer(20, "device_bad_frames").output()
        .describe("Frames from the host that the device reports it dropped");
    pub ARMED: BooleanVar = VarDecl::boolean(21, "armed").output()
        .describe("The device reports the motor armed");
    pub ENCODER_FAULT: BooleanVar = VarDecl::boolean(22, "encoder_fault").output()
        .describe("The device reports an encoder fault (theta and phi hold the last trusted values)");
    pub OVERRUNS: IntegerVar = VarDecl::integer(23, "overruns").output()
        .describe("With real_time: steps that started after their end was due");
    pub DEVICE_TIME: RealVar = VarDecl::real(24, "device_time").output().unit("s")
        .describe("The device's clock in the newest state");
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
waits until the wall clock reaches t + h on the schedule of the first step, and copies the
newest state a reader thread decoded. It never blocks on the device: a stale state
(older than <code>stale_after</code>) gives fmi2Warning; older than
<code>link_timeout</code>, fmi2Error, with the last trusted values kept in the outputs.</li>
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
    theta: (f64, f64),
    phi: (f64, f64),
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
            },
            link_timeout,
            stale_after,
            theta: (
                values.real(THETA_OFFSET),
                sign(values, THETA_SIGN, "theta_sign")?,
            ),
            phi: (values.real(PHI_OFFSET), sign(values, PHI_SIGN, "phi_sign")?),
            real_time: values.boolean(REAL_TIME),
        })
    }
}

/// The hardware adapter. `Clone` only because the layer requires it of every model: the
/// state cannot be saved (canGetAndSetFMUstate = false), so no copy is ever made.
#[derive(Clone, Debug)]
pub struct KiteHardware {
    settings: Settings,
    link: Option<Arc<Link>>,
    pacer: Pacer,
}

/// With `real_time`, the command is repeated this often during a step, well inside the
/// device's watchdog (0.2 s), so that a long communication step does not trip it.
const RESEND_INTERVAL: Duration = Duration::from_millis(50);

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

    /// Copies what the reader has seen into the outputs; returns the trusted state's age.
    fn write_outputs(&self, values: &mut Values, seen: &Shared, now: Instant) -> Option<f64> {
        if let Some(Received { state, at }) = seen.newest {
            values.set_real(MOTOR_POSITION, f64::from(state.motor_position));
            values.set_real(U_APPLIED, f64::from(state.u_applied));
            values.set_boolean(FAILSAFE, state.status.failsafe);
            values.set_boolean(ARMED, state.status.armed);
            values.set_boolean(ENCODER_FAULT, state.status.encoder_fault);
            values.set_integer(DEVICE_BAD_FRAMES, as_i32(u64::from(state.bad_frames)));
            values.set_real(DEVICE_TIME, state.device_time_us as f64 * 1e-6);
            let age = now.saturating_duration_since(at).as_secs_f64();
            values.set_boolean(
                LINK_OK,
                age <= self.settings.stale_after && seen.failure.is_none(),
            );
        } else {
            values.set_boolean(LINK_OK, false);
        }
        values.set_integer(BAD_FRAMES, as_i32(seen.bad_frames));
        values.set_integer(
            OVERRUNS,
            i32::try_from(self.pacer.overruns).unwrap_or(i32::MAX),
        );
        let trusted = seen.newest_trusted?;
        let (theta_offset, theta_sign) = self.settings.theta;
        let (phi_offset, phi_sign) = self.settings.phi;
        values.set_real(
            THETA,
            theta_sign * (f64::from(trusted.state.angle_1) - theta_offset),
        );
        values.set_real(
            PHI,
            phi_sign * (f64::from(trusted.state.angle_2) - phi_offset),
        );
        let age = now.saturating_duration_since(trusted.at).as_secs_f64();
        values.set_real(STATE_AGE, age);
        Some(age)
    }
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

    fn initialize(values: &mut Values, _start_time: f64) -> Result<Self, ModelError> {
        let settings = Settings::read(values)?;
        values.set_boolean(LINK_OK, false);
        Ok(KiteHardware {
            settings,
            link: None,
            pacer: Pacer::default(),
        })
    }

    fn exit_initialization(&mut self, values: &mut Values) -> Result<(), ModelError> {
        let link = Link::open(&self.settings.link).map_err(|e| ModelError(e.to_string()))?;
        self.write_outputs(values, &link.snapshot(), Instant::now());
        self.link = Some(Arc::new(link));
        Ok(())
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        time: f64,
        step: f64,
    ) -> Result<StepOutcome, ModelError> {
        let link =
            Arc::clone(self.link.as_ref().ok_or_else(|| {
                ModelError::new("the link is not open: initialization did not end")
            })?);
        let (u, arm) = (values.real(U), values.boolean(ARM));
        let mut sent = link.send(u, arm);
        if self.settings.real_time {
            // A step longer than the device's watchdog must not trip it: the command is
            // repeated every RESEND_INTERVAL while the step waits, and a failed port ends
            // the wait.
            let due = self.pacer.due(Instant::now(), time, step);
            while Instant::now() < due && !link.failed() {
                std::thread::sleep(
                    due.saturating_duration_since(Instant::now())
                        .min(RESEND_INTERVAL),
                );
                if Instant::now() < due {
                    sent = sent.and(link.send(u, arm));
                }
            }
        }
        let seen = link.snapshot();
        let now = Instant::now();
        let port = link.port().to_string();
        let age = self
            .write_outputs(values, &seen, now)
            .unwrap_or(f64::INFINITY);
        let why = || {
            let mut why = Vec::new();
            if let Some(failure) = &seen.failure {
                why.push(failure.clone());
            }
            if let Err(e) = &sent {
                why.push(e.to_string());
            }
            if seen.newest.is_some_and(|r| r.state.status.encoder_fault) {
                why.push("the device reports an encoder fault".into());
            }
            if why.is_empty() {
                String::new()
            } else {
                format!(" ({})", why.join("; "))
            }
        };
        if let Some(failure) = &seen.failure {
            // The port is gone (unplugged, hung up): no state will come; release it now.
            self.release();
            return Err(ModelError(format!(
                "the serial port \"{port}\" failed: {failure}; theta and phi keep the last trusted values"
            )));
        }
        if age > self.settings.link_timeout {
            self.release();
            return Err(ModelError(format!(
                "no trusted state from the device at \"{port}\" for {age:.3} s, past link_timeout = {} s{}: theta and phi keep the last trusted values",
                self.settings.link_timeout,
                why()
            )));
        }
        if age > self.settings.stale_after {
            return Ok(StepOutcome::Warning(format!(
                "the newest trusted state is {age:.3} s old (stale_after = {} s){}",
                self.settings.stale_after,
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

    fn terminate(&mut self, values: &mut Values) -> Result<(), ModelError> {
        let result = match self.link.take() {
            Some(link) => link.close().map_err(|e| ModelError(e.to_string())),
            None => Ok(()),
        };
        values.set_boolean(LINK_OK, false);
        result
    }

    fn save_state(&self, _writer: &mut StateWriter) {}

    fn load_state(_reader: &mut StateReader) -> Result<Self, CodecError> {
        Err(CodecError::Invalid(
            "kite_hardware cannot restore a state: hardware does not roll back".into(),
        ))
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
    }

    #[test]
    fn initialization_checks_the_settings_without_touching_the_port() {
        let mut values = Values::from_start(VARIABLES);
        values.set_string(PORT, "/dev/kitefmu-no-such-port");
        let model = KiteHardware::initialize(&mut values, 0.0).unwrap();
        assert!(model.link.is_none());
        values.set_integer(THETA_SIGN, 0);
        let err = KiteHardware::initialize(&mut values, 0.0).unwrap_err();
        assert!(err.0.contains("theta_sign = 0"), "{err}");
        values.set_integer(THETA_SIGN, -1);
        values.set_real(STALE_AFTER, 2.0);
        let err = KiteHardware::initialize(&mut values, 0.0).unwrap_err();
        assert!(err.0.contains("stale_after"), "{err}");
    }

    #[test]
    fn calibration_undoes_offsets_and_signs() {
        let mut values = Values::from_start(VARIABLES);
        values.set_real(THETA_OFFSET, 0.25);
        values.set_integer(PHI_SIGN, -1);
        values.set_real(PHI_OFFSET, -0.5);
        let model = KiteHardware::initialize(&mut values, 0.0).unwrap();
        let now = Instant::now();
        let state = kite_protocol::State {
            seq: 1,
            command_seq: 1,
            angle_1: 0.75,
            angle_2: -0.25,
            motor_position: 0.125,
            u_applied: 0.25,
            status: kite_protocol::Status::default(),
            bad_frames: 4,
            device_time_us: 2_500_000,
        };
        let received = Received { state, at: now };
        let seen = Shared {
            newest: Some(received),
            newest_trusted: Some(received),
            bad_frames: 7,
            ..Shared::default()
        };
        assert_eq!(model.write_outputs(&mut values, &seen, now), Some(0.0));
        assert_eq!(values.real(THETA), 0.5);
        assert_eq!(values.real(PHI), -0.25);
        assert_eq!(values.real(U_APPLIED), 0.25);
        assert_eq!(values.integer(BAD_FRAMES), 7);
        assert_eq!(values.integer(DEVICE_BAD_FRAMES), 4);
        assert_eq!(values.real(DEVICE_TIME), 2.5);
        assert!(values.boolean(LINK_OK));
    }
}
