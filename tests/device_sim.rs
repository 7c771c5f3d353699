//! The device simulator through a real pseudo-terminal, with the test as the host: it
//! opens the link with `serialport`, sends frames made by `kite_protocol::encode` and
//! reads the State frames with a `FrameReader`, as the hardware adapter does.
//!
//! Expected numbers come from the protocol's rules (watchdog 0.2 s, slew rate 10 /s,
//! 100 Hz) and the motor's first-order lag, not from the simulator's own outputs.
//!
//! No test asserts how fast anything happened on the wall clock: the device's own clock
//! (`device_time_us` of its States, `time` of its snapshot and log) and counts and orders
//! of frames are asserted; a machine too busy for a tick makes the device skip it, which
//! every rule here allows. The wall clock only stops a hung test ([`HUNG`]); the state
//! rate and the skipped ticks are measured by `harness bench`.

use kite_device_sim::{DeviceSim, DeviceSimError, DeviceSimHandle, FaultSpec, SimOptions};
use kite_protocol::{encode, Command, FrameError, FrameReader, Message, State};
use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A safety deadline, no bound on speed: a wait this long means the test hung.
const HUNG: Duration = Duration::from_secs(10);

/// The device's tick [us] at 100 Hz.
const TICK_US: u64 = 10_000;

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

type Frame = Result<Message, FrameError>;

/// The test's side of the line.
struct Host {
    port: TTYPort,
    reader: FrameReader,
    /// Frames read but not yet looked at (after the one [`Host::until`] wanted).
    pending: VecDeque<Frame>,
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

    /// The pending frames and those of one read (which waits at most 5 ms).
    fn read_once(&mut self) -> Vec<Frame> {
        let mut frames: Vec<_> = self.pending.drain(..).collect();
        let mut buffer = [0u8; 4096];
        match self.port.read(&mut buffer) {
            Ok(n) => frames.extend(self.reader.push(&buffer[..n])),
            Err(e) if e.kind() == ErrorKind::TimedOut => {}
            Err(e) => panic!("read: {e}"),
        }
        frames
    }

    /// Everything already on the line: reads until a read finds nothing.
    fn drain(&mut self) -> Vec<Frame> {
        let mut frames = Vec::new();
        loop {
            let more = self.read_once();
            if more.is_empty() {
                return frames;
            }
            frames.extend(more);
        }
    }

    /// Reads while `more` holds of the frames read so far (panics if that hangs).
    fn frames_while(&mut self, mut more: impl FnMut(&[Frame]) -> bool) -> Vec<Frame> {
        let deadline = Instant::now() + HUNG;
        let mut frames: Vec<_> = self.pending.drain(..).collect();
        while more(&frames) {
            assert!(Instant::now() < deadline, "hung: {} frames", frames.len());
            frames.extend(self.read_once());
        }
        frames
    }

    /// Reads while `more` holds of the States read so far (panics if that hangs).
    fn states_while(&mut self, mut more: impl FnMut(&[State]) -> bool) -> Vec<State> {
        let deadline = Instant::now() + HUNG;
        let mut got = states(&self.pending.drain(..).collect::<Vec<_>>());
        while more(&got) {
            assert!(Instant::now() < deadline, "hung: {} states", got.len());
            got.extend(states(&self.read_once()));
        }
        got
    }

    /// At least one more State.
    fn next_states(&mut self) -> Vec<State> {
        self.states_while(|got| got.is_empty())
    }

    /// Reads until a frame satisfies `wanted` (panics if that hangs).
    fn until(&mut self, mut wanted: impl FnMut(&Frame) -> bool) -> Frame {
        let deadline = Instant::now() + HUNG;
        loop {
            assert!(Instant::now() < deadline, "hung: no such frame");
            let mut frames: VecDeque<_> = self.read_once().into();
            while let Some(frame) = frames.pop_front() {
                if wanted(&frame) {
                    self.pending = frames;
                    return frame;
                }
            }
        }
    }

    fn handshake(&mut self, seq: u32) -> Message {
        self.send(&Message::Hello { seq });
        self.until(|f| matches!(f, Ok(Message::HelloAck { .. })))
            .unwrap()
    }

    /// Reads until a State satisfies `wanted`.
    fn state_where(&mut self, mut wanted: impl FnMut(&State) -> bool) -> State {
        match self.until(|f| matches!(f, Ok(Message::State(s)) if wanted(s))) {
            Ok(Message::State(s)) => s,
            other => unreachable!("{other:?}"),
        }
    }
}

fn states(frames: &[Frame]) -> Vec<State> {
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

/// Polls the simulator's snapshot until `wanted` holds (panics if that hangs); the
/// snapshot that did.
fn wait_for(
    handle: &DeviceSimHandle,
    wanted: impl Fn(&kite_device_sim::Snapshot) -> bool,
) -> kite_device_sim::Snapshot {
    handle
        .wait_until(HUNG, wanted)
        .unwrap_or_else(|last| panic!("hung: {last:?}"))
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
    let got = host.states_while(|got| got.len() < 100);
    // The rate on the device's clock: every State on the 10 ms grid, consecutive ones seq + 1
    // (none lost on the line) and one tick apart, or a whole number of ticks when the
    // machine was too busy for a tick (skipped, not sent late). How many ticks a busy
    // machine skips is measured by `harness bench`, not asserted.
    for w in got.windows(2) {
        assert_eq!(w[1].seq, w[0].seq.wrapping_add(1), "a State lost");
        let gap = w[1].device_time_us - w[0].device_time_us;
        assert!(
            gap >= TICK_US && gap % TICK_US == 0,
            "{gap} us between states {} and {}",
            w[0].seq,
            w[1].seq
        );
    }
    assert!(got.iter().all(|s| s.device_time_us % TICK_US == 0));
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
    // The watchdog is not under test here: 10 s, so that a host thread the machine holds
    // up cannot trip it between two commands.
    let (_dir, sim) = start(|o| o.device.watchdog = 10.0);
    let mut host = Host::open(sim.link());
    host.handshake(1);
    // One command per State received, for 60 States (at least 0.59 s of the device's clock).
    let mut got = Vec::new();
    while got.len() < 60 {
        host.next_command(0.8, true);
        got.extend(host.next_states());
    }
    // Then until the device echoes the last command: every command reaches it.
    let seq = host.seq;
    got.extend(host.states_while(|g| g.last().is_none_or(|s| s.command_seq != seq)));
    let last = got.last().unwrap();
    assert_eq!(last.command_seq, seq);
    assert!(last.status.armed && !last.status.failsafe);
    assert_eq!(last.u_applied, 0.8);
    assert!(
        got.windows(2).all(|w| w[1].command_seq >= w[0].command_seq),
        "commands applied in order"
    );
    // The slew limiter, tick by tick on the device's clock: u moves towards the target
    // (0.8 from the tick that applied the first command, 0 before) by at most 10 /s times
    // the ticks' interval, whatever it was.
    let mut limited = 0;
    for w in got.windows(2).filter(|w| w[1].seq == w[0].seq + 1) {
        let dt = seconds(&w[1]) - seconds(&w[0]);
        let target = if w[1].command_seq != 0 { 0.8 } else { 0.0 };
        let u = f64::from(w[0].u_applied);
        let step = 10.0 * dt;
        let expected = u + (target - u).clamp(-step, step);
        assert!(
            (f64::from(w[1].u_applied) - expected).abs() < 1e-6,
            "u {} after {u}, expected {expected} at {}",
            w[1].u_applied,
            seconds(&w[1])
        );
        limited += usize::from((target - u).abs() > step + 1e-6);
    }
    assert!(limited >= 1, "0.8 was never reached gradually");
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
    assert!(checked >= 59, "{checked}");
    // At least 0.59 s of the device's clock: the ramp (0.08 s) and seven lags are over.
    assert!(seconds(last) - seconds(&got[0]) >= 0.59);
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
    // Commands, one per echo, until one is applied while the device holds 0.3 armed.
    let applied = loop {
        let seq = host.next_command(0.3, true);
        let s = host.state_where(|s| s.command_seq == seq);
        if s.u_applied == 0.3 && s.status.armed && !s.status.failsafe {
            break s;
        }
    };
    let last_seq = applied.command_seq;
    // The host goes silent: States until the fail-safe latches.
    let mut got = vec![applied];
    got.extend(host.states_while(|g| !g.iter().any(|s| s.status.failsafe)));
    let latched = *got.iter().find(|s| s.status.failsafe).unwrap();
    // At the first tick at least 0.2 s after the command, on the device's clock.
    let previous = got
        .iter()
        .find(|s| s.seq == latched.seq - 1)
        .expect("the State before the latch");
    let age = |s: &State| s.device_time_us - applied.device_time_us;
    assert!(
        age(&latched) >= 200_000 && age(previous) < 200_000,
        "latched {} us after the command, the tick before at {} us",
        age(&latched),
        age(previous)
    );
    assert_eq!(latched.u_applied, 0.0, "neutral at once");
    assert!(!latched.status.armed);
    let before: Vec<&State> = got
        .iter()
        .filter(|s| s.seq < latched.seq && s.seq > applied.seq)
        .collect();
    assert!(
        before.iter().all(|s| s.u_applied == 0.3
            && s.status.armed
            && !s.status.failsafe
            && s.command_seq == last_seq),
        "held until then"
    );
    // A disarmed command is applied but does not clear the latch...
    let disarmed = host.next_command(0.3, false);
    let s = host.state_where(|s| s.command_seq == disarmed);
    assert!(s.status.failsafe && !s.status.armed);
    // ... nor does a stale armed one (it is not even applied, nor counted as bad) ...
    let bad = s.bad_frames;
    host.command(disarmed - 1, 0.3, true);
    host.command(disarmed, 0.3, true);
    // ... as the State that counts the next frame, a bad one sent after them, shows.
    host.send(&Message::HelloAck {
        seq: 0,
        device_id: 0,
    });
    let later = host.states_while(|g| !g.iter().any(|s| s.bad_frames > bad));
    let marked = later.iter().find(|s| s.bad_frames > bad).unwrap();
    assert_eq!(marked.bad_frames, bad + 1, "only the marker is bad");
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
    let frames = host.frames_while(|f| f.len() < 60);
    let crc = frames
        .iter()
        .filter(|f| **f == Err(FrameError::Crc))
        .count();
    let good = states(&frames).len();
    // 60 frames, a fifth corrupted: 12 expected, standard deviation 3.1.
    assert!((3..=25).contains(&crc), "{crc} CRC errors, {good} states");
    assert_eq!(crc + good, frames.len(), "only CRC errors");
    assert!(good > 30, "{good}");
    sim.clear_faults().unwrap();
    sim.set_fault(fault("noise=40")).unwrap();
    let from = wait_for(&sim, |s| s.faults.noise == 40.0).time;
    // 0.6 s of the device's clock from then: 24 noise bytes, each spoiling the frame it
    // lands in or before (a zero byte may split one in two).
    let frames = host.frames_while(|f| !states(f).last().is_some_and(|s| seconds(s) >= from + 0.6));
    let errors = frames.iter().filter(|f| f.is_err()).count();
    let got = states(&frames);
    let made = (got.last().unwrap().seq - got[0].seq + 1) as usize;
    let span = seconds(got.last().unwrap()) - seconds(&got[0]);
    let bytes = (40.0 * span).ceil() as usize + 1;
    assert!(errors >= 5, "{errors} errors, {} states", got.len());
    assert!(
        got.len() + errors >= made,
        "every State is received or an error"
    );
    assert!(
        got.len() + bytes >= made,
        "{} of {made} States whole with at most {bytes} noise bytes",
        got.len()
    );
    sim.clear_faults().unwrap();
    sim.set_fault(fault("drop=0.5")).unwrap();
    let from = wait_for(&sim, |s| s.faults.drop == 0.5).time;
    // The States of the ticks from then on, until 60 were made.
    let subject =
        |g: &[State]| -> Vec<State> { g.iter().filter(|s| seconds(s) >= from).copied().collect() };
    let made = |g: &[State]| g.last().map_or(0, |l| l.seq - g[0].seq + 1);
    let got = subject(&host.states_while(|g| made(&subject(g)) < 60));
    let fraction = got.len() as f64 / f64::from(made(&got));
    assert!(
        (0.3..=0.7).contains(&fraction),
        "{} of {}",
        got.len(),
        made(&got)
    );
    sim.stop().unwrap();
}

#[test]
fn a_device_of_another_version_fails_the_handshake() {
    let (_dir, sim) = start(|o| o.faults = vec![fault("version=2")]);
    let mut host = Host::open(sim.link());
    host.send(&Message::Hello { seq: 5 });
    let reply = host.until(|f| f.is_err());
    assert_eq!(reply, Err(FrameError::Version(2)));
    host.state_where(|_| true);
    wait_for(&sim, |s| s.sessions == 1);
    sim.stop().unwrap();
}

#[test]
fn a_stalled_device_is_silent_and_resumes_where_it_was() {
    let (_dir, sim) = start(|_| {});
    let mut host = Host::open(sim.link());
    let first = host.state_where(|_| true);
    sim.set_fault(fault("stall")).unwrap();
    let stalled = wait_for(&sim, |s| s.faults.stall);
    // The ticks before the stall wrote their States already.
    let before = states(&host.drain());
    let last = *before.last().unwrap_or(&first);
    // Silent for 0.3 s of the device's clock, which runs on.
    let deadline = Instant::now() + HUNG;
    let mut silent = Vec::new();
    while sim.snapshot().time < stalled.time + 0.3 {
        assert!(
            Instant::now() < deadline,
            "hung: the device's clock stopped"
        );
        silent.extend(host.read_once());
    }
    assert!(silent.is_empty(), "{silent:?}");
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
    // Flying (steering 0.1) for 15 States, then the encoders fail: the angles freeze, the
    // kite flies on.
    for _ in 0..15 {
        host.next_command(0.1, true);
        host.next_states();
    }
    sim.set_fault(fault("encoder-fault")).unwrap();
    let faulty = host.state_where(|s| s.status.encoder_fault);
    let theta_then = sim.snapshot().theta;
    // 0.2 s of the device's clock with the fault.
    let mut got: Vec<State> = Vec::new();
    while !got
        .last()
        .is_some_and(|s| seconds(s) >= seconds(&faulty) + 0.2)
    {
        host.next_command(0.1, true);
        got.extend(host.next_states());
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
    let deadline = Instant::now() + HUNG;
    let mut buffer = [0u8; 256];
    loop {
        match host.port.read(&mut buffer) {
            Err(e) if e.kind() != ErrorKind::TimedOut => break,
            _ => assert!(Instant::now() < deadline, "hung: no hang-up"),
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
    for _ in 0..30 {
        host.next_command(0.05, true);
        host.next_states();
    }
    let seq = host.seq;
    wait_for(&sim, |s| s.last_command_seq == Some(seq));
    sim.stop().unwrap();
    let table = cosim_master::record::Table::read(log).unwrap();
    let time = table.column("time").unwrap();
    // One row per tick, on the 10 ms grid of the device's clock (a tick the machine was
    // too busy for is skipped, a whole number of ticks).
    for w in time.windows(2) {
        let ticks = ((w[1] - w[0]) / 0.01).round();
        assert!(
            ticks >= 1.0 && (w[1] - w[0] - ticks * 0.01).abs() < 1e-9,
            "rows at {} and {}",
            w[0],
            w[1]
        );
    }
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
