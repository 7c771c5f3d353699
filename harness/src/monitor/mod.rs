//! The live monitor of a flight (`harness fly --monitor ADDR`, `harness simulate
//! --real-time --monitor ADDR`): one web page, served from this process with every asset
//! embedded, that shows the kite on the wind window against the desired path, what the
//! controller commands, the link's health and the loop's timing, updated 20 times a second
//! over server-sent events, with a **neutral** control (steering to neutral, the adapter
//! disarmed) and **resume**.
//!
//! The loop never waits on it. The master offers every step's row to a bounded channel
//! ([`cosim_master::live`]) and picks the pins of neutral up with a `try_lock`; a hub
//! thread turns the rows into the page's state; each client has a thread of its own with
//! bounded writes, and a client that falls behind or stops reading is dropped.
//!
//! Control moves a motor, so: a bind address beyond loopback needs a token
//! ([`MonitorOptions::token`]) that every control request carries in its
//! `X-Monitor-Token` header; without a token (loopback only) the header must still be
//! there (a cross-site page cannot send it) and the `Host` must be a loopback name (no DNS
//! rebinding). The page shows who gave the last command and when it took effect.

mod http;
mod hub;

pub use hub::{Action, Command, Fate};

use cosim_master::live::{live_feed, Forcing, LiveFeed, LiveReceiver, Pin};
use cosim_master::master::{ParamOverride, Simulation};
use cosim_master::{Error, Result, RunOptions};
use kite_core::path::Path;
use std::net::{SocketAddr, TcpListener, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Where the monitor listens and how control is guarded.
#[derive(Debug, Clone, PartialEq)]
pub struct MonitorOptions {
    /// `HOST:PORT` (`127.0.0.1:8080`, `localhost:8080`, `0.0.0.0:8080`), or a port alone
    /// (on 127.0.0.1); port 0 picks a free one.
    pub addr: String,
    /// The token control requests must carry; required for a bind beyond loopback.
    pub token: Option<String>,
}

/// The address the monitor listens on when `--monitor` is given without one.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";

/// The fewest characters a token may have.
pub const MIN_TOKEN_CHARS: usize = 8;

/// What the monitor shows of a run and how it puts the kite to neutral.
#[derive(Debug, Clone)]
pub struct Flight {
    /// The system's name.
    pub system: String,
    /// The component with the kite's position (`theta`, `phi` outputs) and the `u` input:
    /// the hardware adapter or the plant.
    pub kite: String,
    /// The controller component, if any.
    pub controller: Option<String>,
    /// The desired path (from the controller's parameters).
    pub path: Option<Arc<Path>>,
    /// The pins of neutral: `u` = 0 and, with an `arm` input, `arm` = false.
    pub neutral: Vec<Pin>,
    /// The pins of resume: `u` released and `arm` released if connected, else back to its
    /// value at the start.
    pub resume: Vec<Pin>,
}

impl Flight {
    /// The flight of `kite` in `simulation` run with the overrides `params`.
    pub fn of(simulation: &Simulation, kite: &str, params: &[ParamOverride]) -> Result<Flight> {
        let fmu = simulation.fmu_of(kite).ok_or_else(|| {
            Error::Usage(format!("--monitor: the system has no component {kite}"))
        })?;
        let is_input = |name: &str| {
            fmu.model_description
                .variable(name)
                .is_some_and(|v| v.causality == "input")
        };
        if !is_input("u") {
            return Err(Error::Usage(format!(
                "--monitor: {kite} has no input u to put to neutral"
            )));
        }
        let mut neutral = vec![Pin::new(kite, "u", "0")];
        let mut resume = Vec::new();
        if is_input("arm") {
            neutral.push(Pin::new(kite, "arm", "false"));
            let connected = simulation
                .system()
                .connections
                .iter()
                .any(|c| c.end_element == kite && c.end_connector == "arm");
            // A connected arm comes back with its connection; one nothing else sets is
            // held at its start value (which releasing would not restore).
            if !connected {
                let armed = simulation
                    .parameter(kite, "arm", params)
                    .unwrap_or_else(|| "true".into());
                resume.push(Pin::new(kite, "arm", &armed));
            }
        }
        let path = match kite_analysis::metrics::path_of(simulation, params) {
            Some(path) => Some(Arc::new(path?)),
            None => None,
        };
        Ok(Flight {
            system: simulation.system().name.clone(),
            kite: kite.to_string(),
            controller: simulation.component_of("kite_controller").map(String::from),
            path,
            neutral,
            resume,
        })
    }

    /// The columns the page shows when the run records them (those its FMUs have).
    pub fn shown_columns(&self, simulation: &Simulation) -> Vec<String> {
        let kite = hub::KITE_SHOWN.iter().map(|v| format!("{}.{v}", self.kite));
        let controller = self.controller.iter().flat_map(|c| {
            hub::CONTROLLER_SHOWN
                .iter()
                .map(move |v| format!("{c}.{v}"))
        });
        kite.chain(controller)
            .filter(|column| {
                column.split_once('.').is_some_and(|(component, variable)| {
                    simulation
                        .fmu_of(component)
                        .and_then(|fmu| fmu.model_description.variable(variable))
                        .is_some_and(|v| v.causality == "output")
                })
            })
            .collect()
    }
}

/// A running monitor. Dropping it stops its threads.
pub struct Monitor {
    hub: Arc<hub::Hub>,
    hub_thread: Option<std::thread::JoinHandle<()>>,
    /// Event streams being served.
    event_streams: Arc<std::sync::atomic::AtomicUsize>,
    addr: SocketAddr,
    token: Option<String>,
    feed: LiveFeed,
    forcing: Arc<Forcing>,
    stop: Arc<AtomicBool>,
}

/// The socket address of `text` (see [`MonitorOptions::addr`]).
pub fn parse_addr(text: &str) -> Result<SocketAddr> {
    let text = text.trim();
    if let Ok(port) = text.parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    let mut addrs = text.to_socket_addrs().map_err(|e| {
        Error::Usage(format!(
            "--monitor {text}: not HOST:PORT ({e}); e.g. 127.0.0.1:8080"
        ))
    })?;
    addrs
        .next()
        .ok_or_else(|| Error::Usage(format!("--monitor {text}: the name has no address")))
}

impl Monitor {
    /// Binds the address and starts serving; the run is attached with [`Monitor::attach`].
    pub fn start(options: &MonitorOptions, flight: Flight) -> Result<Monitor> {
        let addr = parse_addr(&options.addr)?;
        let token = options.token.clone().filter(|t| !t.is_empty());
        if let Some(token) = &token {
            if token.chars().count() < MIN_TOKEN_CHARS
                || !token.chars().all(|c| c.is_ascii_graphic())
            {
                return Err(Error::Usage(format!(
                    "--monitor-token: at least {MIN_TOKEN_CHARS} printable ASCII characters, \
                     no spaces"
                )));
            }
        }
        if !addr.ip().is_loopback() && token.is_none() {
            return Err(Error::Usage(format!(
                "--monitor {addr} is reachable from other machines and its page can move the \
                 steering motor: give --monitor-token TOKEN (every control request must carry \
                 it), or bind to 127.0.0.1"
            )));
        }
        let listener =
            TcpListener::bind(addr).map_err(|e| Error::Usage(format!("--monitor {addr}: {e}")))?;
        let addr = listener
            .local_addr()
            .map_err(|e| Error::Usage(format!("--monitor {addr}: {e}")))?;
        // Two seconds of rows at 33 Hz before the hub must have taken them.
        let (feed, receiver): (LiveFeed, LiveReceiver) = live_feed(64);
        let forcing = Forcing::new();
        let stop = Arc::new(AtomicBool::new(false));
        let hub = hub::Hub::new(flight, token.is_some(), Arc::clone(&forcing));
        let hub_thread = hub.spawn(receiver, Arc::clone(&stop))?;
        let event_streams =
            http::serve(listener, Arc::clone(&hub), token.clone(), Arc::clone(&stop))?;
        Ok(Monitor {
            hub,
            hub_thread: Some(hub_thread),
            event_streams,
            addr,
            token,
            feed,
            forcing,
            stop,
        })
    }

    /// Feeds the run of `options` to the monitor and lets the monitor pin its inputs.
    pub fn attach(&self, options: &mut RunOptions) {
        options.live = Some(self.feed.clone());
        options.forcing = Some(Arc::clone(&self.forcing));
    }

    /// Starts a monitor of the run of `simulation` with `options` (the kite component
    /// `kite`) and attaches it to `options`: what `--monitor` does.
    pub fn watch(
        simulation: &Simulation,
        kite: &str,
        options: &mut RunOptions,
        monitor: &MonitorOptions,
    ) -> Result<Monitor> {
        if !options.real_time {
            return Err(Error::Usage(
                "--monitor watches a run on the wall clock: add --real-time".into(),
            ));
        }
        let flight = Flight::of(simulation, kite, &options.params)?;
        let shown = flight.shown_columns(simulation);
        let monitor = Monitor::start(monitor, flight)?;
        if let Some(recorded) = &options.record {
            let missing: Vec<String> = shown
                .into_iter()
                .filter(|c| !recorded.contains(c))
                .collect();
            if !missing.is_empty() {
                eprintln!(
                    "monitor: --record leaves out {}: the page shows \"–\" for them",
                    missing.join(", ")
                );
            }
        }
        monitor.attach(options);
        Ok(monitor)
    }

    /// The control commands so far, oldest first, with what became of each.
    pub fn commands(&self) -> Vec<Command> {
        self.hub.commands()
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's address (on this machine, for a bind to every interface). Without the
    /// token: open it as `URL#token=TOKEN` to control (the fragment is never sent).
    pub fn url(&self) -> String {
        format!("http://{}/", self.local_reach())
    }

    /// The address that reaches it from this machine.
    fn local_reach(&self) -> SocketAddr {
        match self.addr {
            SocketAddr::V4(a) if a.ip().is_unspecified() => {
                SocketAddr::from(([127, 0, 0, 1], a.port()))
            }
            SocketAddr::V6(a) if a.ip().is_unspecified() => {
                SocketAddr::from((std::net::Ipv6Addr::LOCALHOST, a.port()))
            }
            a => a,
        }
    }

    /// Whether control requests need the token.
    pub fn token_required(&self) -> bool {
        self.token.is_some()
    }
}

impl Drop for Monitor {
    /// Stops the monitor: the hub publishes the run's last state and end, the pages get
    /// them (within [`FAREWELL`]), then every thread ends.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(hub) = self.hub_thread.take() {
            let _ = hub.join();
        }
        let until = std::time::Instant::now() + FAREWELL;
        while self.event_streams.load(Ordering::Acquire) > 0 && std::time::Instant::now() < until {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        // Wake the accepting thread so that it sees the flag.
        let _ = std::net::TcpStream::connect_timeout(
            &self.local_reach(),
            std::time::Duration::from_millis(100),
        );
    }
}

/// How long a stopping monitor lets its pages take the last state.
pub const FAREWELL: std::time::Duration = std::time::Duration::from_millis(500);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_with_loopback_for_a_bare_port() {
        assert_eq!(
            parse_addr("8080").unwrap(),
            SocketAddr::from(([127, 0, 0, 1], 8080))
        );
        assert_eq!(
            parse_addr("0.0.0.0:81").unwrap(),
            SocketAddr::from(([0, 0, 0, 0], 81))
        );
        assert!(parse_addr("localhost:8080").unwrap().ip().is_loopback());
        assert!(parse_addr("no port").is_err());
        assert!(parse_addr("127.0.0.1:99999").is_err());
    }
}
