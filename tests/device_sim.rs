//! The device simulator through a real pseudo-terminal, with the test as the host: it
//! opens the link with `serialport`, sends frames made by `kite_protocol::encode` and
//! reads the State frames with a `FrameReader`, as the hardware adapter does.
//!
//! Expected numbers come from the protocol's rules (watchdog 0.2 s, slew rate 10 /s,
//! 100 Hz) and the motor's first-order lag, not from the simulator's own outputs.

use kite_device_sim::{DeviceSim, DeviceSimError, DeviceSimHandle, FaultSpec, SimOptions};
use kite_protocol::{encode, Command, FrameError, FrameReader, Message, State};
use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A simulator serving through a link in a fresh folder.
fn start(configure: impl FnOnce(&mut SimOptions)) -> (tempfile::TempDir, DeviceSimHandle) {
    let dir = tempfile::tempdir().unwrap();
    let mut options = SimOptions::new(dir.path().join("station"));
    options.verbose = false;
    configure(&mut options);
    let handle = DeviceSim::start(options).unwrap();
    (dir, handle)
}

fn fault(spec: &str) -> FaultSpec {
    spec.parse().unwrap()
}

/// The test's side of the line.
struct Host {
    port: TTYPort,
    reader: FrameReader,
    /// Frames read but not yet looked at (after the one [`Host::until`] wanted).
    pending: VecDeque<Result<Message, FrameError>>,
    seq: u32,
}

impl Host {
    fn open(link: &Path) -> Host {
        let port = serialport::new(link.to_string_lossy(), 115_200)
            .timeout(Duration::from_millis(5))
            .open_native()
            .unwrap();
        // What the simulator sent before the host opened the port is not for this host.
        port.clear(ClearBuffer::Input).unwrap();
        Host {
            port,
            reader: FrameReader::new(),
            pending: VecDeque::new(),
            seq: 0,
        }
    }

    fn send(&mut self, message: &Message) {
        self.port.write_all(&encode(message)).unwrap();
    }

    fn command(&mut self, seq: u32, u: f32, arm: bool) {
        self.send(&Message::Command(Command {
            seq,
            u,
            arm,
            host_time_us: 0,
        }));
    }

    /// The next command: the host's own sequence number, incremented.
    fn next_command(&mut self, u: f32, arm: bool) -> u32 {
        self.seq += 1;
        self.command(self.seq, u, arm);
        self.seq
    }

    /// The frames that arrive within `wait` (at least one read).
    fn frames_for(&mut self, wait: Duration) -> Vec<Result<Message, FrameError>> {
        let deadline = Instant::now() + wait;
        let mut frames: Vec<_> = self.pending.drain(..).collect();
        let mut buffer = [0u8; 4096];
        loop {
            match self.port.read(&mut buffer) {
                Ok(n) => frames.extend(self.reader.push(&buffer[..n])),
                Err(e) if e.kind() == ErrorKind::TimedOut => {}
                Err(e) => panic!("read: {e}"),
            }
            if Instant::now() >= deadline {
                return frames;
            }
        }
    }

    fn states_for(&mut self, wait: Duration) -> Vec<State> {
        states(&self.frames_for(wait))
    }

    /// Reads until a frame satisfies `wanted` (panics after `timeout`).
    fn until(
        &mut self,
        timeout: Duration,
        mut wanted: impl FnMut(&Result<Message, FrameError>) -> bool,
    ) -> Result<Message, FrameError> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            let mut frames: VecDeque<_> = self.frames_for(Duration::ZERO).into();
            while let Some(frame) = frames.pop_front() {
                if wanted(&frame) {
                    self.pending = frames;
                    return frame;
                }
            }
        }
        panic!("no such frame within {timeout:?}");
    }

    fn handshake(&mut self, seq: u32) -> Message {
        self.send(&Message::Hello { seq });
        self.until(Duration::from_secs(1), |f| {
            matches!(f, Ok(Message::HelloAck { .. }))
        })
        .unwrap()
    }

    /// Reads until a State satisfies `wanted`.
    fn state_where(&mut self, mut wanted: impl FnMut(&State) -> bool) -> State {
        match self.until(
            Duration::from_secs(1),
            |f| matches!(f, Ok(Message::State(s)) if wanted(s)),
        ) {
            Ok(Message::State(s)) => s,
            other => unreachable!("{other:?}"),
        }
    }
}

fn states(frames: &[Result<Message, FrameError>]) -> Vec<State> {
    frames
        .iter()
        .filter_map(|f| match f {
            Ok(Message::State(s)) => Some(*s),
            _ => None,
        })
        .collect()
}

fn seconds(s: &State) -> f64 {
    s.device_time_us as f64 * 1e-6
}

/// Polls the simulator's snapshot until `wanted` holds (panics after a second).
fn wait_for(handle: &DeviceSimHandle, wanted: impl Fn(&kite_device_sim::Snapshot) -> bool) {
    if let Err(last) = handle.wait_until(Duration::from_secs(1), wanted) {
        panic!("{last:?}");
    }
}

#[test]
fn a_hello_is_acknowledged_and_states_run_at_the_rate() {
    let (_dir, sim) = start(|o| o.device.device_id = 0xfeed);
    let mut host = Host::open(sim.link());
    assert_eq!(
        host.handshake(77),
        Message::HelloAck {
            seq: 77,
            device_id: 0xfeed
        }
    );
    wait_for(&sim, |s| s.sessions == 1);
    host.state_where(|_| true);
    let began = Instant::now();
    let got = host.states_for(Duration::from_millis(1000));
    let rate = got.len() as f64 / began.elapsed().as_secs_f64();
    assert!((80.0..=120.0).contains(&rate), "{rate} Hz");
    // Consecutive frames: seq + 1, and 10 ms apart on the device's clock.
    let gaps = got
        .windows(2)
        .filter(|w| w[1].seq != w[0].seq + 1 || w[1].device_time_us - w[0].device_time_us != 10_000)
        .count();
    // A tick the machine was too busy for is skipped, not sent late: allow a few.
    assert!(gaps <= 10, "{gaps} irregular of {}", got.len());
    let s = got.last().unwrap();
    assert!(
        !s.status.armed && s.status.failsafe,
        "no command yet: fail-safe"
    );
    assert_eq!((s.u_applied, s.motor_position, s.bad_frames), (0.0, 0.0, 0));
    // The kite is parked at the engaged start until armed: the encoders read it.
    assert_eq!((s.angle_1, s.angle_2), (0.5, 0.0));
    sim.stop().unwrap();
}

#[test]
fn an_armed_command_is_slew_limited_and_the_motor_lags_it() {
    let (_dir, sim) = start(|_| {});
    let mut host = Host::open(sim.link());
    host.handshake(1);
    let mut got = Vec::new();
    let began = Instant::now();
    while began.elapsed() < Duration::from_millis(400) {
        host.next_command(0.8, true);
        got.extend(host.states_for(Duration::from_millis(10)));
    }
    let last = got.last().unwrap();
    assert!(last.status.armed && !last.status.failsafe);
    assert_eq!(last.u_applied, 0.8);
    assert!(
        last.command_seq > host.seq - 5,
        "{} of {}",
        last.command_seq,
        host.seq
    );
    // The ramp: 10 /s, from the samples strictly between 0 and 0.8.
    let ramp: Vec<&State> = got
        .iter()
        .filter(|s| s.u_applied > 0.0 && s.u_applied < 0.8)
        .collect();
    let (first, end) = (ramp[0], ramp[ramp.len() - 1]);
    let slope = f64::from(end.u_applied - first.u_applied) / (seconds(end) - seconds(first));
    assert!(
        (slope - 10.0).abs() < 0.5,
        "{slope} /s over {} samples",
        ramp.len()
    );
    assert!(
        ramp.len() >= 5,
        "0.8 at 10 /s takes 8 ticks: {}",
        ramp.len()
    );
    // The motor: m(t_k) = u_(k-1) + (m(t_(k-1)) - u_(k-1)) exp(-dt / 0.01), with the u
    // applied at the earlier tick held in between.
    let mut checked = 0;
    for w in got.windows(2).filter(|w| w[1].seq == w[0].seq + 1) {
        let dt = seconds(&w[1]) - seconds(&w[0]);
        let u = f64::from(w[0].u_applied);
        let expected = u + (f64::from(w[0].motor_position) - u) * (-dt / 0.01).exp();
        let m = f64::from(w[1].motor_position);
        assert!(
            (m - expected).abs() < 1e-5,
            "{m} vs {expected} at {}",
            seconds(&w[1])
        );
        checked += 1;
    }
    assert!(checked > 20, "{checked}");
    assert!(
        (f64::from(last.motor_position) - 0.8).abs() < 1e-3,
        "settled"
    );
    sim.stop().unwrap();
}

#[test]
fn the_watchdog_latches_neutral_and_only_a_fresh_armed_command_clears_it() {
    let (_dir, sim) = start(|_| {});
    let mut host = Host::open(sim.link());
    host.handshake(1);
    let mut got = Vec::new();
    let began = Instant::now();
    while began.elapsed() < Duration::from_millis(500) {
        host.next_command(0.3, true);
        got.extend(host.states_for(Duration::from_millis(10)));
    }
    let last_seq = host.seq;
    got.extend(host.states_for(Duration::from_millis(400)));
    let applied = got
        .iter()
        .find(|s| s.command_seq == last_seq)
        .expect("the last command applied");
    let latched = got
        .iter()
        .find(|s| s.status.failsafe)
        .expect("the fail-safe latched");
    let after = seconds(latched) - seconds(applied);
    assert!((0.19..=0.25).contains(&after), "latched {after} s after");
    assert_eq!(latched.u_applied, 0.0, "neutral at once");
    assert!(!latched.status.armed);
    let before: Vec<&State> = got
        .iter()
        .filter(|s| s.seq < latched.seq && s.seq > applied.seq)
        .collect();
    assert!(
        before
            .iter()
            .all(|s| s.u_applied == 0.3 && !s.status.failsafe),
        "held until then"
    );
    // A disarmed command is applied but does not clear the latch...
    let disarmed = host.next_command(0.3, false);
    let s = host.state_where(|s| s.command_seq == disarmed);
    assert!(s.status.failsafe && !s.status.armed);
    // ... nor does a stale armed one (it is not even applied) ...
    host.command(disarmed - 1, 0.3, true);
    host.command(disarmed, 0.3, true);
    let later = host.states_for(Duration::from_millis(100));
    assert!(later.len() > 5);
    assert!(later
        .iter()
        .all(|s| s.status.failsafe && s.command_seq == disarmed && s.u_applied == 0.0));
    // ... only a fresh armed one.
    let fresh = host.next_command(0.3, true);
    let s = host.state_where(|s| s.command_seq == fresh);
    assert!(!s.status.failsafe && s.status.armed);
    let s = host.state_where(|s| s.u_applied == 0.3);
    assert!(!s.status.failsafe);
    sim.stop().unwrap();
}

#[test]
fn corruption_and_noise_are_errors_while_valid_states_keep_arriving() {
    let (_dir, sim) = start(|o| o.faults = vec![fault("corrupt=0.2")]);
    let mut host = Host::open(sim.link());
    let frames = host.frames_for(Duration::from_millis(600));
    let crc = frames
        .iter()
        .filter(|f| **f == Err(FrameError::Crc))
        .count();
    let good = states(&frames).len();
    // About 60 frames, a fifth corrupted: 12 expected, standard deviation 3.1.
    assert!((3..=25).contains(&crc), "{crc} CRC errors, {good} states");
    assert_eq!(crc + good, frames.len(), "only CRC errors");
    assert!(good > 30, "{good}");
    sim.clear_faults().unwrap();
    sim.set_fault(fault("noise=40")).unwrap();
    wait_for(&sim, |s| s.faults.noise == 40.0);
    let frames = host.frames_for(Duration::from_millis(600));
    let errors = frames.iter().filter(|f| f.is_err()).count();
    let good = states(&frames).len();
    // 24 noise bytes, each spoiling the frame it lands in or before.
    assert!(errors >= 5, "{errors} errors, {good} states");
    assert!(good > 25, "{good}");
    sim.clear_faults().unwrap();
    sim.set_fault(fault("drop=0.5")).unwrap();
    wait_for(&sim, |s| s.faults.drop == 0.5);
    host.frames_for(Duration::from_millis(20));
    let got = host.states_for(Duration::from_millis(600));
    let made = got.last().unwrap().seq - got[0].seq + 1;
    let fraction = got.len() as f64 / f64::from(made);
    assert!((0.3..=0.7).contains(&fraction), "{} of {made}", got.len());
    sim.stop().unwrap();
}

#[test]
fn a_device_of_another_version_fails_the_handshake() {
    let (_dir, sim) = start(|o| o.faults = vec![fault("version=2")]);
    let mut host = Host::open(sim.link());
    host.send(&Message::Hello { seq: 5 });
    let reply = host.until(Duration::from_secs(1), |f| f.is_err());
    assert_eq!(reply, Err(FrameError::Version(2)));
    assert!(!host.states_for(Duration::from_millis(50)).is_empty());
    assert_eq!(sim.snapshot().sessions, 1, "the device took the Hello");
    sim.stop().unwrap();
}

#[test]
fn a_stalled_device_is_silent_and_resumes_where_it_was() {
    let (_dir, sim) = start(|_| {});
    let mut host = Host::open(sim.link());
    let first = host.state_where(|_| true);
    sim.set_fault(fault("stall")).unwrap();
    wait_for(&sim, |s| s.faults.stall);
    let before = host.states_for(Duration::from_millis(20));
    let last = *before.last().unwrap_or(&first);
    assert!(host.frames_for(Duration::from_millis(300)).is_empty());
    sim.clear_faults().unwrap();
    let next = host.state_where(|_| true);
    assert_eq!(next.seq, last.seq + 1, "a frozen device makes no states");
    assert!(seconds(&next) - seconds(&last) > 0.3, "its clock ran on");
    sim.stop().unwrap();
}

#[test]
fn encoders_report_the_calibration_and_freeze_on_a_fault() {
    let (_dir, sim) = start(|o| {
        o.encoders.sign_1 = -1.0;
        o.encoders.offset_1 = 0.25;
        o.encoders.offset_2 = -0.125;
    });
    let mut host = Host::open(sim.link());
    host.handshake(1);
    let s = host.state_where(|_| true);
    // Parked at theta = 0.5, phi = 0: angle_1 = -0.5 + 0.25, angle_2 = 0 - 0.125.
    assert_eq!((s.angle_1, s.angle_2), (-0.25, -0.125));
    assert!(!s.status.encoder_fault);
    // Flying (steering 0.1), then the encoders fail: the angles freeze, the kite flies on.
    let began = Instant::now();
    while began.elapsed() < Duration::from_millis(150) {
        host.next_command(0.1, true);
        host.frames_for(Duration::from_millis(10));
    }
    sim.set_fault(fault("encoder-fault")).unwrap();
    let faulty = host.state_where(|s| s.status.encoder_fault);
    let theta_then = sim.snapshot().theta;
    let began = Instant::now();
    let mut got = Vec::new();
    while began.elapsed() < Duration::from_millis(200) {
        host.next_command(0.1, true);
        got.extend(host.states_for(Duration::from_millis(10)));
    }
    assert!(got
        .iter()
        .all(|s| s.status.encoder_fault
            && (s.angle_1, s.angle_2) == (faulty.angle_1, faulty.angle_2)));
    let snapshot = sim.snapshot();
    assert!((snapshot.theta - theta_then).abs() > 1e-3, "the kite moved");
    assert!(snapshot.theta != 0.5 && !snapshot.crashed);
    sim.stop().unwrap();
}

#[test]
fn a_disconnect_hangs_up_and_a_new_pty_is_linked_after_it() {
    let (_dir, sim) = start(|_| {});
    let link = sim.link().to_path_buf();
    let first = std::fs::read_link(&link).unwrap();
    assert_eq!(Some(&first), sim.snapshot().port.as_ref());
    let mut host = Host::open(&link);
    host.state_where(|_| true);
    sim.set_fault(fault("disconnect")).unwrap();
    wait_for(&sim, |s| s.port.is_none());
    assert!(std::fs::symlink_metadata(&link).is_err(), "link removed");
    let deadline = Instant::now() + Duration::from_secs(1);
    let mut buffer = [0u8; 256];
    loop {
        match host.port.read(&mut buffer) {
            Err(e) if e.kind() != ErrorKind::TimedOut => break,
            _ => assert!(Instant::now() < deadline, "no hang-up"),
        }
    }
    drop(host);
    sim.clear_faults().unwrap();
    wait_for(&sim, |s| s.port.is_some());
    let second = std::fs::read_link(&link).unwrap();
    assert_eq!(Some(&second), sim.snapshot().port.as_ref());
    let mut host = Host::open(&link);
    assert!(matches!(
        host.handshake(9),
        Message::HelloAck { seq: 9, .. }
    ));
    sim.stop().unwrap();
}

#[test]
fn the_link_replaces_a_link_never_a_file_and_goes_on_stop() {
    let dir = tempfile::tempdir().unwrap();
    let link: PathBuf = dir.path().join("station");
    std::os::unix::fs::symlink("/nonexistent/old-station", &link).unwrap();
    let options = |link: &Path| SimOptions {
        verbose: false,
        ..SimOptions::new(link)
    };
    let sim = DeviceSim::start(options(&link)).unwrap();
    let target = std::fs::read_link(&link).unwrap();
    assert!(target.starts_with("/dev/pts"), "{}", target.display());
    sim.stop().unwrap();
    assert!(std::fs::symlink_metadata(&link).is_err(), "removed on stop");
    {
        let _dropped = DeviceSim::start(options(&link)).unwrap();
        assert!(std::fs::read_link(&link).is_ok());
    }
    assert!(std::fs::symlink_metadata(&link).is_err(), "removed on drop");
    std::fs::write(&link, "precious").unwrap();
    match DeviceSim::start(options(&link)) {
        Err(DeviceSimError::LinkOccupied(path)) => assert_eq!(path, link),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("replaced a file"),
    }
    assert_eq!(std::fs::read_to_string(link).unwrap(), "precious");
}

#[test]
fn the_log_holds_the_device_truth_tick_by_tick() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("device.csv");
    let (_d, sim) = start(|o| o.log = Some(log.clone()));
    let mut host = Host::open(sim.link());
    host.handshake(3);
    let began = Instant::now();
    while began.elapsed() < Duration::from_millis(300) {
        host.next_command(0.05, true);
        host.frames_for(Duration::from_millis(10));
    }
    sim.stop().unwrap();
    let table = cosim_master::record::Table::read(log).unwrap();
    let time = table.column("time").unwrap();
    assert!(time.windows(2).all(|w| w[1] > w[0]));
    let steps = time
        .windows(2)
        .filter(|w| (w[1] - w[0] - 0.01).abs() < 1e-9);
    assert!(steps.count() + 5 >= time.len(), "one row per 10 ms tick");
    let u = table.column("device.u_applied").unwrap();
    let theta = table.column("plant.theta").unwrap();
    let session = table.column("device.session").unwrap();
    let seq = table.column("device.last_command_seq").unwrap();
    assert_eq!(session.last(), Some(&1.0));
    assert!(seq[0].is_nan(), "no command at the start");
    assert_eq!(seq.last(), Some(&f64::from(host.seq)));
    assert!((u.last().unwrap() - f64::from(0.05f32)).abs() < 1e-12);
    assert_eq!(theta[0], 0.5);
    assert!(
        theta.last().unwrap() != &0.5,
        "flown since the first armed command"
    );
    for name in [
        "plant.phi",
        "plant.psi",
        "plant.crashed",
        "device.motor_position",
    ] {
        assert!(table.column(name).is_some(), "{name}");
    }
}
