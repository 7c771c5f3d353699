//! The live monitor (`--monitor`) in a real headless Chromium over WebDriver
//! (tests/python/monitor_check.py: Debian's chromium and chromedriver), during flights on
//! the wall clock: the hardware adapter against the device simulator, and the simulated
//! kite. Nothing here asserts wall-clock timing: what the page shows, what the device
//! logged on its own clock, and the rows of the flight.

use cosim_master::master::ParamOverride;
use cosim_master::record::Table;
use cosim_master::{Outcome, RunOptions, Simulation, SystemDef};
use harness::monitor::{Action, Fate, Monitor, MonitorOptions};
use kite_device_sim::{DeviceSim, SimOptions};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

const STEP: f64 = 0.03;

/// A request on a fresh connection: the status and the body.
fn http(addr: SocketAddr, request: &str) -> (u16, String) {
    let mut stream = TcpStream::connect(addr).expect("connect to the monitor");
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    stream.write_all(request.as_bytes()).unwrap();
    let mut answer = String::new();
    let _ = stream.read_to_string(&mut answer);
    let status = answer
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let body = answer
        .split_once("\r\n\r\n")
        .map_or(String::new(), |(_, b)| b.to_string());
    (status, body)
}

fn control(addr: SocketAddr, action: &str, token: Option<&str>) -> (u16, String) {
    let header = token.map_or(String::new(), |t| format!("X-Monitor-Token: {t}\r\n"));
    http(
        addr,
        &format!(
            "POST /control/{action} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n{header}Content-Length: 0\r\n\r\n",
            addr.port()
        ),
    )
}

/// Opens an event stream and reads past its status line, which must be 200: the
/// stream then holds its place at the monitor.
fn events(addr: SocketAddr) -> BufReader<TcpStream> {
    let (reader, status) = open_stream(addr);
    assert!(
        status.starts_with("HTTP/1.1 200"),
        "the event stream: {status}"
    );
    reader
}

/// Reads the event stream until a state satisfies `done` (at most 400 states: 20 s).
fn state_until(addr: SocketAddr, done: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    state_in(events(addr), done)
}

/// Reads an open event stream until a state satisfies `done` (at most 400 states: 20 s).
fn state_in(
    reader: BufReader<TcpStream>,
    done: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let mut seen = 0;
    let mut last = serde_json::Value::Null;
    for line in reader.lines() {
        let line = line.expect("the event stream goes on");
        // Unnamed events are states; setup and history come first, named.
        if let Some(data) = line.strip_prefix("data: ") {
            let value: serde_json::Value = serde_json::from_str(data).expect("JSON");
            if value.get("t").is_some() {
                if done(&value) {
                    return value;
                }
                last = value;
                seen += 1;
                assert!(seen < 400, "no such state in 20 s; the last: {last}");
            }
        }
    }
    panic!("the event stream ended; the last state: {last}");
}

/// The monitor of the run of `options`, on a free port of 127.0.0.1, without a token.
fn watch_on_loopback(simulation: &Simulation, kite: &str, options: &mut RunOptions) -> Monitor {
    let on_loopback = MonitorOptions {
        addr: "127.0.0.1:0".into(),
        token: None,
    };
    Monitor::watch(simulation, kite, options, &on_loopback).expect("monitor")
}

fn loopback(addr: SocketAddr) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], addr.port()))
}

fn column(table: &Table, name: &str) -> Vec<f64> {
    table
        .column(name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

#[test]
fn a_flight_watched_in_a_browser_goes_to_neutral_within_two_steps_and_resumes() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    let device_log = dir.path().join("device.csv");
    let mut sim_options = SimOptions::new(dir.path().join("station"));
    sim_options.verbose = false;
    sim_options.log = Some(device_log.clone());
    let sim = DeviceSim::start(sim_options).expect("device simulator");
    let simulation =
        Simulation::load(SystemDef::load(harness::fly_system()).unwrap()).expect("FMUs load");
    let mut options = RunOptions::new(dir.path().join("fly.csv"));
    // Time for Chromium to start and the page to go through its checks on a busy machine.
    let stop = 15.9;
    options.stop = Some(stop);
    options.real_time = true;
    options.params =
        vec![ParamOverride::parse(&format!("hardware.port={}", sim.link().display())).unwrap()];
    let monitor = watch_on_loopback(&simulation, "hardware", &mut options);
    let (url, addr) = (monitor.url(), monitor.local_addr());
    let page = std::thread::spawn(move || {
        let seen =
            kitefmu_tests::run_python("monitor_check.py", &["flight".as_ref(), url.as_ref()]);
        // The page is closed: the only client left is this one.
        let after = state_until(addr, |s| s["clients"] == 1);
        (seen, after)
    });
    let report = simulation.run(&options).expect("flight");
    let (seen, after) = page.join().expect("the page test");
    let seen: serde_json::Value = serde_json::from_str(seen.trim()).expect("the page's JSON");

    // Closing the page changed nothing: the flight went on to its end.
    assert_eq!(report.outcome, Outcome::Completed);
    assert_eq!(report.steps, (stop / STEP).round() as usize);
    assert!(after["t"].as_f64().unwrap() < stop, "{after}");

    // The page: a growing track, a changing status, the device's answers.
    // The newest point moves on; within the first 10 s the track gets longer too.
    let (before, after_) = (&seen["track_grew"][0], &seen["track_grew"][1]);
    if before[1].as_f64().unwrap() < 9.0 {
        assert!(after_[0].as_u64() > before[0].as_u64(), "{seen}");
    }
    assert!(
        after_[1].as_f64().unwrap() >= before[1].as_f64().unwrap() + 0.6,
        "{seen}"
    );
    assert!(
        seen["track_span"].as_f64().unwrap() <= 10.0 + 1e-9,
        "{seen}"
    );
    assert_ne!(seen["time_text"][0], seen["time_text"][1], "{seen}");
    assert_eq!(seen["adapter"], true);
    assert_eq!(seen["link_before"], "OK", "{seen}");
    assert_eq!(seen["armed_before"], "yes", "{seen}");
    assert_eq!(seen["armed_in_neutral"], "no", "{seen}");
    assert_eq!(seen["u_applied_in_neutral"], "0.000", "{seen}");
    assert!(
        seen["u_in_neutral"]
            .as_str()
            .unwrap()
            .starts_with("0.000 (controller "),
        "{seen}"
    );
    assert_eq!(seen["armed_after"], "yes", "{seen}");

    let commands = monitor.commands();
    let in_force = |action: Action| {
        commands
            .iter()
            .find_map(|c| match c.fate {
                Fate::InForce(t) if c.action == action => Some(t),
                _ => None,
            })
            .unwrap_or_else(|| panic!("no {action:?} in force: {commands:?}"))
    };
    let (neutral_at, resume_at) = (in_force(Action::Neutral), in_force(Action::Resume));
    assert!(neutral_at < resume_at, "{commands:?}");

    // The host's rows: the device reports the motor disarmed and neutral within two steps
    // of the neutral's first step, and armed again after the resume.
    let table = Table::read(dir.path().join("fly.csv")).unwrap();
    let (time, armed, applied, device_time) = (
        column(&table, "time"),
        column(&table, "hardware.armed"),
        column(&table, "hardware.u_applied"),
        column(&table, "hardware.device_time"),
    );
    let row = |t: f64| {
        time.iter()
            .position(|x| (x - t).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no row at {t}"))
    };
    let (k_neutral, k_resume) = (row(neutral_at), row(resume_at));
    let disarmed = (k_neutral..k_resume)
        .find(|&k| armed[k] == 0.0)
        .expect("the device reports the disarm");
    assert!(
        disarmed <= k_neutral + 2,
        "disarmed at row {disarmed}, neutral from row {k_neutral}"
    );
    let rows = |from: usize, to: usize| -> Vec<(f64, f64, f64, f64)> {
        (from..=to.min(time.len() - 1))
            .map(|k| (time[k], armed[k], applied[k], device_time[k]))
            .collect()
    };
    // Disarmed at once; the applied command returns to neutral through the device's slew
    // limiter (PROTOCOL.md: a disarmed command sets the target to 0), from at most 1 in
    // 1 / slew rate, and stays there until the resume.
    let settle =
        disarmed + (1.0 / (kite_protocol::device::DEFAULT_SLEW_RATE * STEP)).ceil() as usize + 1;
    let at_neutral = (disarmed..=k_resume).find(|&k| applied[k] == 0.0);
    let held = (disarmed..=k_resume).all(|k| armed[k] == 0.0)
        && (disarmed + 1..=k_resume).all(|k| applied[k].abs() <= applied[k - 1].abs())
        && at_neutral.is_some_and(|k| k <= settle);
    assert!(
        held,
        "neutral held until the resume: rows (time, armed, u_applied, device_time) from the \
         neutral's {:?}",
        rows(k_neutral.saturating_sub(1), k_resume + 1)
    );
    assert!(
        (k_resume..time.len()).any(|k| armed[k] == 1.0),
        "the device re-armed after the resume"
    );

    // The device's own log, on its clock: the disarm within two steps of the newest state
    // the host had when the neutral went out.
    sim.stop().expect("device simulator stops");
    let device = Table::read(&device_log).unwrap();
    let (device_clock, device_armed) = (column(&device, "time"), column(&device, "device.armed"));
    let sent_after = device_time[k_neutral];
    let off = device_clock
        .iter()
        .zip(&device_armed)
        .find(|(t, a)| **t > sent_after && **a == 0.0)
        .map(|(t, _)| *t)
        .expect("the device log shows the disarm");
    assert!(
        off - sent_after <= 2.0 * STEP + 1e-9,
        "the device disarmed at {off} s on its clock, {:.3} s after the state of {sent_after} s",
        off - sent_after
    );
}

#[test]
fn control_beyond_localhost_needs_the_token_and_the_page_says_when_it_is_refused() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    let simulation =
        Simulation::load(SystemDef::load(harness::default_system()).unwrap()).expect("FMUs load");
    let mut options = RunOptions::new(dir.path().join("closed_loop.csv"));
    options.stop = Some(14.0);
    options.real_time = true;
    let open = MonitorOptions {
        addr: "0.0.0.0:0".into(),
        token: None,
    };
    let refused = Monitor::watch(&simulation, "plant", &mut options.clone(), &open)
        .err()
        .expect("no token beyond localhost");
    assert!(refused.to_string().contains("--monitor-token"), "{refused}");
    let short = MonitorOptions {
        token: Some("short".into()),
        ..open.clone()
    };
    assert!(Monitor::watch(&simulation, "plant", &mut options.clone(), &short).is_err());

    let token = "s3cret-token-1";
    let guarded = MonitorOptions {
        token: Some(token.into()),
        ..open
    };
    let monitor = Monitor::watch(&simulation, "plant", &mut options, &guarded).expect("monitor");
    let addr = loopback(monitor.local_addr());
    let page = std::thread::spawn(move || {
        let without = control(addr, "neutral", None);
        let wrong = control(addr, "neutral", Some("s3cret-token-2"));
        // The page opened without the token in its address.
        let url = format!("http://{addr}/");
        let seen =
            kitefmu_tests::run_python("monitor_check.py", &["refused".as_ref(), url.as_ref()]);
        let right = control(addr, "neutral", Some(token));
        let neutral = state_until(addr, |s| s["control"]["neutral"] == true);
        // Back to the controller after a few steps: a kite flying straight for long
        // enough reaches the ground.
        let from = neutral["control"]["last"]["in_force_from"]
            .as_f64()
            .unwrap();
        state_until(addr, |s| s["t"].as_f64().unwrap() >= from + 0.15);
        let resume = control(addr, "resume", Some(token));
        (without, wrong, seen, right, neutral, resume)
    });
    let report = simulation.run(&options).expect("run");
    let (without, wrong, seen, right, neutral, resume) = page.join().expect("the page test");
    assert_eq!(without.0, 403, "{without:?}");
    assert_eq!(wrong.0, 403, "{wrong:?}");
    assert_eq!(right.0, 202, "{right:?}");
    assert_eq!(resume.0, 202, "{resume:?}");
    let seen: serde_json::Value = serde_json::from_str(seen.trim()).expect("the page's JSON");
    assert!(
        seen["message"]
            .as_str()
            .unwrap()
            .contains("wrong or missing monitor token"),
        "{seen}"
    );
    assert_eq!(seen["token_field_shown"], true, "{seen}");
    assert_eq!(neutral["control"]["token_required"], true);
    assert_eq!(report.outcome, Outcome::Completed);
    // Only the requests with the token reached the master.
    let commands = monitor.commands();
    assert_eq!(commands.len(), 2, "{commands:?}");
    let (Fate::InForce(from), Fate::InForce(to)) = (&commands[0].fate, &commands[1].fate) else {
        panic!("{commands:?}")
    };
    // In between, the plant's input was neutral, one delay later, whatever the
    // controller commanded; before, it was the controller's.
    let table = Table::read(dir.path().join("closed_loop.csv")).unwrap();
    let (time, u_delayed, u) = (
        column(&table, "time"),
        column(&table, "plant.u_delayed"),
        column(&table, "controller.u"),
    );
    let tau = 0.18;
    let held: Vec<(f64, f64, f64)> = (0..time.len())
        .filter(|&k| time[k] >= from + tau + STEP && time[k] <= to + tau - STEP)
        .map(|k| (time[k], u_delayed[k], u[k]))
        .collect();
    assert!(held.len() >= 2, "{held:?}");
    assert!(
        held.iter().all(|(_, delayed, _)| *delayed == 0.0),
        "{held:?}"
    );
    assert!(
        held.iter().any(|(_, _, commanded)| *commanded != 0.0),
        "{held:?}"
    );
}

/// Sends `head` a byte at a time, a pause between bytes (the slow client's input, not a
/// wait for a result), until the monitor answers; the answer and the bytes it took.
fn trickle(addr: SocketAddr, head: &[u8], pause: Duration) -> (String, usize) {
    let mut stream = TcpStream::connect(addr).unwrap();
    let mut sent = 0;
    for byte in head {
        if stream.write_all(&[*byte]).is_err() {
            break;
        }
        sent += 1;
        std::thread::sleep(pause);
        stream.set_nonblocking(true).unwrap();
        let mut probe = [0u8; 1];
        let answered = !matches!(
            stream.peek(&mut probe),
            Err(ref e) if e.kind() == std::io::ErrorKind::WouldBlock
        );
        stream.set_nonblocking(false).unwrap();
        if answered {
            break;
        }
    }
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut answer = String::new();
    let _ = stream.read_to_string(&mut answer);
    (answer, sent)
}

/// Opens an event stream and returns it past its status line, and the line (the stream
/// stays open).
fn open_stream(addr: SocketAddr) -> (BufReader<TcpStream>, String) {
    let mut stream = TcpStream::connect(addr).expect("connect to the monitor");
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    write!(stream, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let mut reader = BufReader::new(stream);
    let mut status = String::new();
    let _ = reader.read_line(&mut status);
    (reader, status)
}

#[test]
fn hostile_and_idle_clients_never_stop_the_run() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    let simulation =
        Simulation::load(SystemDef::load(harness::default_system()).unwrap()).expect("FMUs load");
    let mut options = RunOptions::new(dir.path().join("closed_loop.csv"));
    let stop = 9.0;
    options.stop = Some(stop);
    options.real_time = true;
    let monitor = watch_on_loopback(&simulation, "plant", &mut options);
    let addr = monitor.local_addr();
    // A page that stays to the end sees it. It holds its place before the others come.
    let watching = events(addr);
    let watcher = std::thread::spawn(move || state_in(watching, |s| !s["ended"].is_null()));
    let clients =
        std::thread::spawn(move || {
            let mut seen = std::collections::BTreeMap::<&str, String>::new();
            // A reader of events that never reads.
            let mut deaf = TcpStream::connect(addr).unwrap();
            write!(deaf, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
            // Connections that send nothing fill every place; the next is turned away.
            let idle: Vec<TcpStream> = (0..40).map(|_| TcpStream::connect(addr).unwrap()).collect();
            let mut last = idle.last().unwrap().try_clone().unwrap();
            last.set_read_timeout(Some(Duration::from_secs(10)))
                .unwrap();
            let mut busy = String::new();
            let _ = last.read_to_string(&mut busy);
            seen.insert("busy", busy);
            // An idle connection is answered and closed after the request's time.
            let mut first = idle[0].try_clone().unwrap();
            first
                .set_read_timeout(Some(Duration::from_secs(10)))
                .unwrap();
            let mut timed_out = String::new();
            let _ = first.read_to_string(&mut timed_out);
            seen.insert("timed_out", timed_out);
            drop(idle);
            // A client that trickles its head gets no more time than one that sends nothing:
            // at 0.25 s a byte, 60 bytes would take 15 s.
            // The idle connections' places come back as their handlers see them closed:
            // a trickler turned away (503) before that tries again.
            let (trickled, sent) = (0..10)
                .map(|_| trickle(addr, &[b'G'; 60], Duration::from_millis(250)))
                .find(|(answer, _)| !answer.starts_with("HTTP/1.1 503"))
                .unwrap_or_else(|| ("turned away ten times".into(), 0));
            seen.insert("trickled", format!("{sent} {trickled}"));
            // Pages take at most 16 places (the deaf one and the watcher are two); control
            // still gets through.
            let streams: Vec<(BufReader<TcpStream>, String)> =
                (0..14).map(|_| open_stream(addr)).collect();
            seen.insert(
                "streams",
                streams
                    .iter()
                    .filter(|(_, s)| s.starts_with("HTTP/1.1 200"))
                    .count()
                    .to_string(),
            );
            seen.insert("seventeenth", open_stream(addr).1);
            let resume = control(addr, "resume", Some(""));
            seen.insert("control_with_16_pages", resume.0.to_string());
            drop(streams);
            let requests = [
            ("garbage", "\x16\x03\x01\x02\x00 not http\r\n\r\n".to_string()),
            ("long", format!("GET / HTTP/1.1\r\nX-Long: {}\r\n\r\n", "a".repeat(9000))),
            ("page", "GET / HTTP/1.1\r\nHost: x\r\n\r\n".into()),
            ("script", "GET /monitor.js HTTP/1.1\r\nHost: x\r\n\r\n".into()),
            ("wrong_method", "DELETE /events HTTP/1.1\r\nHost: x\r\n\r\n".into()),
            ("unknown", "GET /etc/passwd HTTP/1.1\r\nHost: x\r\n\r\n".into()),
            (
                "rebound",
                "POST /control/neutral HTTP/1.1\r\nHost: evil.example\r\nX-Monitor-Token: \r\n\r\n"
                    .into(),
            ),
        ];
            for (name, request) in requests {
                let (status, body) = http(addr, &request);
                seen.insert(name, format!("{status} {body}"));
            }
            drop(deaf);
            seen
        });
    let report = simulation.run(&options).expect("run");
    let seen = clients.join().expect("the clients");
    let last = watcher.join().expect("the watching page");
    assert_eq!(report.outcome, Outcome::Completed);
    assert_eq!(report.steps, (stop / STEP).round() as usize);
    let starts = |name: &str, prefix: &str| {
        assert!(seen[name].starts_with(prefix), "{name}: {}", seen[name]);
    };
    starts("busy", "HTTP/1.1 503");
    starts("timed_out", "HTTP/1.1 408");
    let (sent, trickled) = seen["trickled"].split_once(' ').unwrap();
    assert!(trickled.starts_with("HTTP/1.1 408"), "{trickled}");
    assert!(
        sent.parse::<usize>().unwrap() < 60,
        "answered only after {sent} bytes"
    );
    assert_eq!(seen["streams"], "14");
    starts("seventeenth", "HTTP/1.1 503");
    assert_eq!(seen["control_with_16_pages"], "202");
    starts("garbage", "400");
    starts("long", "431");
    starts("page", "200");
    assert!(seen["page"].contains("NEUTRAL") && seen["page"].contains("/monitor.js"));
    starts("script", "200");
    assert!(seen["script"].contains("EventSource"));
    starts("wrong_method", "405");
    starts("unknown", "404");
    starts("rebound", "403");
    // Only the resume (which releases nothing on the plant) reached the master.
    let commands = monitor.commands();
    assert_eq!(commands.len(), 1, "{commands:?}");
    assert!(matches!(commands[0].fate, Fate::InForce(_)), "{commands:?}");
    assert_eq!(last["ended"], "completed", "{last}");
    assert_eq!(last["t"].as_f64(), Some(stop), "{last}");
}
