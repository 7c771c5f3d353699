//! The monitor's HTTP/1.1 server: a small, bounded subset on `std::net`, one thread per
//! connection (at most [`MAX_CONNECTIONS`]), every read and write with a timeout, one
//! request per connection.
//!
//! - `GET /`: the page; `GET /monitor.js`: its script (both embedded in the binary);
//! - `GET /events`: server-sent events: `setup` (names, the path), `history` (the track
//!   so far), then the state 20 times a second;
//! - `GET /state.json`: the newest state;
//! - `POST /control/neutral`, `POST /control/resume`: with the `X-Monitor-Token` header.

use super::hub::{Action, Hub};
use cosim_master::{Error, Result};
use std::io::{Read, Write};
use std::net::{IpAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::Arc;
use std::time::Duration;

/// Connections served at once; more are answered 503 and closed.
pub const MAX_CONNECTIONS: usize = 32;
/// Connections served at once from one other machine.
pub const MAX_PER_PEER: usize = 8;
/// Event streams (open pages) served at once, so that pages never take the places of
/// control requests; more are answered 503.
pub const MAX_EVENT_STREAMS: usize = 16;
/// The longest request head read.
const MAX_HEAD_BYTES: usize = 8192;
/// The longest request body read (control requests need none).
const MAX_BODY_BYTES: usize = 1024;
/// The time a client has to send its whole request, and each write's timeout: a slower
/// client is answered 408 or dropped.
const IO_TIMEOUT: Duration = Duration::from_secs(2);
/// A comment line on an idle event stream, so that a vanished client is noticed.
const KEEPALIVE: Duration = Duration::from_secs(5);

const PAGE: &str = include_str!("page.html");
const SCRIPT: &str = include_str!("monitor.js");

/// The token header of control requests.
pub const TOKEN_HEADER: &str = "x-monitor-token";

/// The places of connections being served: at most [`MAX_CONNECTIONS`] in all and
/// [`MAX_PER_PEER`] for each other machine, so that one machine on the field's network
/// cannot take every place (this machine's own clients are trusted with all of them).
#[derive(Debug, Default)]
pub struct Places {
    taken: std::sync::Mutex<(usize, std::collections::BTreeMap<IpAddr, usize>)>,
}

impl Places {
    /// Takes a place for a connection from `peer`; `false`: none left for it.
    pub fn take(&self, peer: IpAddr) -> bool {
        let mut taken = self.taken.lock().unwrap_or_else(|e| e.into_inner());
        let (total, per_peer) = &mut *taken;
        let of_peer = per_peer.get(&peer).copied().unwrap_or(0);
        if *total >= MAX_CONNECTIONS || (!peer.is_loopback() && of_peer >= MAX_PER_PEER) {
            return false;
        }
        *total += 1;
        per_peer.insert(peer, of_peer + 1);
        true
    }

    /// Gives back a place `peer` took.
    pub fn give_back(&self, peer: IpAddr) {
        let mut taken = self.taken.lock().unwrap_or_else(|e| e.into_inner());
        let (total, per_peer) = &mut *taken;
        *total = total.saturating_sub(1);
        if let Some(count) = per_peer.get_mut(&peer) {
            *count -= 1;
            if *count == 0 {
                per_peer.remove(&peer);
            }
        }
    }
}

/// Starts accepting on `listener`; returns the count of event streams being served.
pub fn serve(
    listener: TcpListener,
    hub: Arc<Hub>,
    token: Option<String>,
    stop: Arc<AtomicBool>,
) -> Result<Arc<AtomicUsize>> {
    let places = Arc::new(Places::default());
    let streams = Arc::new(AtomicUsize::new(0));
    let event_streams = Arc::clone(&streams);
    let token = Arc::new(token);
    std::thread::Builder::new()
        .name("monitor-accept".into())
        .spawn(move || {
            for stream in listener.incoming() {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let Ok(stream) = stream else { continue };
                let Ok(peer) = stream.peer_addr().map(|a| a.ip()) else {
                    continue;
                };
                if !places.take(peer) {
                    turn_away(stream);
                    continue;
                }
                let (hub, token, places_then, streams, stop) = (
                    Arc::clone(&hub),
                    Arc::clone(&token),
                    Arc::clone(&places),
                    Arc::clone(&streams),
                    Arc::clone(&stop),
                );
                let spawned = std::thread::Builder::new()
                    .name("monitor-client".into())
                    .spawn(move || {
                        let server = Server {
                            hub: &hub,
                            token: token.as_deref(),
                            streams: &streams,
                            stop: &stop,
                        };
                        server.handle(stream);
                        places_then.give_back(peer);
                    });
                if spawned.is_err() {
                    // The closure went with the failed spawn: its connection is closed.
                    places.give_back(peer);
                }
            }
        })
        .map(|_| event_streams)
        .map_err(|e| Error::Usage(format!("monitor: cannot start its thread: {e}")))
}

/// Answers 503 on the accepting thread without ever waiting: what the client sent is read
/// first (so that closing does not reset the answer away), as much as has arrived.
fn turn_away(mut stream: TcpStream) {
    if stream.set_nonblocking(true).is_err() {
        return;
    }
    let mut sink = [0u8; 4096];
    let drain = |stream: &mut TcpStream, sink: &mut [u8]| {
        for _ in 0..16 {
            match stream.read(sink) {
                Ok(n) if n > 0 => {}
                _ => break,
            }
        }
    };
    drain(&mut stream, &mut sink);
    let _ = respond(&mut stream, 503, "text/plain", b"busy\n");
    let _ = stream.shutdown(std::net::Shutdown::Write);
    drain(&mut stream, &mut sink);
}

/// What a connection's thread serves with.
struct Server<'a> {
    hub: &'a Hub,
    token: Option<&'a str>,
    streams: &'a AtomicUsize,
    stop: &'a AtomicBool,
}

/// A parsed request head.
#[derive(Debug, Clone, PartialEq)]
struct Request {
    method: String,
    path: String,
    headers: Vec<(String, String)>,
    /// Bytes of the body already read with the head.
    body_read: usize,
    content_length: usize,
}

impl Request {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// Why a request head was refused: the status and a message.
type Refusal = (u16, &'static str);

/// Parses the head in `buffer`: `Ok(None)` while it is incomplete.
fn parse_head(buffer: &[u8]) -> std::result::Result<Option<Request>, Refusal> {
    let mut headers = [httparse::EMPTY_HEADER; 32];
    let mut request = httparse::Request::new(&mut headers);
    match request.parse(buffer) {
        Ok(httparse::Status::Partial) => Ok(None),
        Ok(httparse::Status::Complete(head)) => {
            if head > MAX_HEAD_BYTES {
                return Err((431, "the request head is too long"));
            }
            let headers: Vec<(String, String)> = request
                .headers
                .iter()
                .map(|h| {
                    (
                        h.name.to_string(),
                        String::from_utf8_lossy(h.value).trim().to_string(),
                    )
                })
                .collect();
            let content_length = match headers
                .iter()
                .find(|(n, _)| n.eq_ignore_ascii_case("content-length"))
            {
                Some((_, v)) => v
                    .parse::<usize>()
                    .map_err(|_| (400, "bad Content-Length"))?,
                None => 0,
            };
            if headers
                .iter()
                .any(|(n, _)| n.eq_ignore_ascii_case("transfer-encoding"))
            {
                return Err((411, "a body needs a Content-Length"));
            }
            if content_length > MAX_BODY_BYTES {
                return Err((413, "the body is too long"));
            }
            Ok(Some(Request {
                method: request.method.unwrap_or("").to_string(),
                path: request.path.unwrap_or("").to_string(),
                headers,
                body_read: buffer.len() - head,
                content_length,
            }))
        }
        Err(httparse::Error::TooManyHeaders) => Err((431, "too many headers")),
        Err(_) => Err((400, "not an HTTP request")),
    }
}

/// Reads one request within [`IO_TIMEOUT`] from its first byte's wait on: a client that
/// trickles its bytes gets no more time than one that sends nothing.
fn read_request(stream: &mut TcpStream) -> std::result::Result<Request, Refusal> {
    let deadline = std::time::Instant::now() + IO_TIMEOUT;
    let read = |stream: &mut TcpStream, into: &mut [u8]| {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() || stream.set_read_timeout(Some(left)).is_err() {
            return Err((408, "the request took too long"));
        }
        match stream.read(into) {
            Ok(0) => Err((400, "incomplete request")),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Err((408, "the request took too long"))
            }
            Err(_) => Err((400, "incomplete request")),
        }
    };
    let mut buffer = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        let n = read(stream, &mut chunk)?;
        buffer.extend_from_slice(&chunk[..n]);
        if let Some(request) = parse_head(&buffer)? {
            // Read what is left of a (bounded) body so that the answer is not reset.
            let mut rest = request.content_length.saturating_sub(request.body_read);
            while rest > 0 {
                rest -= read(stream, &mut chunk[..rest.min(1024)])?;
            }
            return Ok(request);
        }
        if buffer.len() > MAX_HEAD_BYTES {
            return Err((431, "the request head is too long"));
        }
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        202 => "Accepted",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        409 => "Conflict",
        411 => "Length Required",
        413 => "Content Too Large",
        431 => "Request Header Fields Too Large",
        503 => "Service Unavailable",
        _ => "Error",
    }
}

/// Headers every answer carries: no caching, no sniffing, no framing, scripts from here.
const COMMON_HEADERS: &str = "Cache-Control: no-store\r\n\
    X-Content-Type-Options: nosniff\r\n\
    Referrer-Policy: no-referrer\r\n\
    Content-Security-Policy: default-src 'none'; script-src 'self'; style-src 'unsafe-inline'; \
    connect-src 'self'; img-src 'self' data:; frame-ancestors 'none'\r\n";

fn respond(
    stream: &mut TcpStream,
    status: u16,
    content_type: &str,
    body: &[u8],
) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {status} {}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         {COMMON_HEADERS}Connection: close\r\n\r\n",
        reason(status),
        body.len()
    );
    stream.write_all(head.as_bytes())?;
    stream.write_all(body)?;
    stream.flush()
}

fn respond_json(stream: &mut TcpStream, status: u16, value: serde_json::Value) {
    let _ = respond(
        stream,
        status,
        "application/json",
        value.to_string().as_bytes(),
    );
}

impl Server<'_> {
    fn handle(&self, mut stream: TcpStream) {
        let hub = self.hub;
        let _ = stream.set_read_timeout(Some(IO_TIMEOUT));
        let _ = stream.set_write_timeout(Some(IO_TIMEOUT));
        let _ = stream.set_nodelay(true);
        let peer = match stream.peer_addr() {
            Ok(peer) => peer,
            Err(_) => return,
        };
        let request = match read_request(&mut stream) {
            Ok(request) => request,
            Err((status, message)) => {
                let _ = respond(&mut stream, status, "text/plain", message.as_bytes());
                linger_close(stream);
                return;
            }
        };
        let path = request.path.split('?').next().unwrap_or("");
        let mut ok = |content_type: &str, body: &[u8]| {
            let _ = respond(&mut stream, 200, content_type, body);
        };
        match (request.method.as_str(), path) {
            ("GET", "/" | "/index.html") => ok("text/html; charset=utf-8", PAGE.as_bytes()),
            ("GET", "/monitor.js") => ok("text/javascript; charset=utf-8", SCRIPT.as_bytes()),
            ("GET", "/state.json") => ok("application/json", hub.latest().as_bytes()),
            ("GET", "/events") => self.events(stream),
            ("POST", "/control/neutral") | ("POST", "/control/resume") => {
                let action = if path.ends_with("neutral") {
                    Action::Neutral
                } else {
                    Action::Resume
                };
                if let Err(why) = authorize(&request, self.token) {
                    eprintln!("monitor: {} from {peer} refused: {why}", action.name());
                    respond_json(&mut stream, 403, serde_json::json!({ "error": why }));
                    return;
                }
                match hub.command(action, peer) {
                    Ok(generation) => respond_json(
                        &mut stream,
                        202,
                        serde_json::json!({ "accepted": action.name(), "generation": generation }),
                    ),
                    Err(why) => respond_json(&mut stream, 409, serde_json::json!({ "error": why })),
                }
            }
            (_, "/" | "/index.html" | "/monitor.js" | "/state.json" | "/events") => {
                let _ = respond(&mut stream, 405, "text/plain", b"GET only\n");
            }
            (_, "/control/neutral" | "/control/resume") => {
                let _ = respond(&mut stream, 405, "text/plain", b"POST only\n");
            }
            _ => {
                let _ = respond(&mut stream, 404, "text/plain", b"not found\n");
            }
        }
    }
}

/// How long a refused request's connection is drained before it closes.
const LINGER: Duration = Duration::from_millis(300);

/// Closes after an answer to a request not read whole: our side first, then what the
/// client still sends is read and dropped for at most [`LINGER`] and 64 KiB, so that the
/// answer is not lost to a reset.
fn linger_close(mut stream: TcpStream) {
    let _ = stream.shutdown(std::net::Shutdown::Write);
    let until = std::time::Instant::now() + LINGER;
    let mut sink = [0u8; 4096];
    let mut left: usize = 64 * 1024;
    while left > 0 {
        let time_left = until.saturating_duration_since(std::time::Instant::now());
        if time_left.is_zero() || stream.set_read_timeout(Some(time_left)).is_err() {
            break;
        }
        match stream.read(&mut sink) {
            Ok(0) | Err(_) => break,
            Ok(n) => left = left.saturating_sub(n),
        }
    }
}

/// Equal strings, in a time that does not depend on where they differ.
fn same_secret(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

/// Whether a control request may move the motor.
fn authorize(request: &Request, token: Option<&str>) -> std::result::Result<(), String> {
    let given = request.header(TOKEN_HEADER).ok_or_else(|| {
        format!("a control request must carry the {TOKEN_HEADER} header (the page sends it)")
    })?;
    match token {
        Some(token) => {
            if same_secret(given, token) {
                Ok(())
            } else {
                Err("wrong or missing monitor token".into())
            }
        }
        None => {
            // Loopback only: a page on another site that resolves its name to 127.0.0.1
            // reaches us with its own name as the Host.
            let host = request.header("host").unwrap_or("");
            let name = match host.rsplit_once(':') {
                Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) => name,
                _ => host,
            };
            // A name must be `localhost`; an address, a loopback one (any of 127/8, or
            // [::1]). A rebinding site's Host is its own name.
            let literal = match name.strip_prefix('[') {
                Some(v6) => v6
                    .strip_suffix(']')
                    .and_then(|v6| v6.parse::<std::net::Ipv6Addr>().ok())
                    .map(IpAddr::V6),
                None => name.parse::<std::net::Ipv4Addr>().ok().map(IpAddr::V4),
            };
            if name.eq_ignore_ascii_case("localhost") || literal.is_some_and(|ip| ip.is_loopback())
            {
                Ok(())
            } else {
                Err(format!(
                    "the Host \"{host}\" is not this machine's loopback"
                ))
            }
        }
    }
}

impl Server<'_> {
    fn events(&self, mut stream: TcpStream) {
        if self.streams.fetch_add(1, Ordering::AcqRel) >= MAX_EVENT_STREAMS {
            self.streams.fetch_sub(1, Ordering::AcqRel);
            let _ = respond(&mut stream, 503, "text/plain", b"too many pages watching\n");
            return;
        }
        // Counted down however the stream ends.
        struct Counted<'a>(&'a AtomicUsize);
        impl Drop for Counted<'_> {
            fn drop(&mut self) {
                self.0.fetch_sub(1, Ordering::AcqRel);
            }
        }
        let _counted = Counted(self.streams);
        let (hub, stop) = (self.hub, self.stop);
        let (setup, history, states) = hub.subscribe();
        let opening = format!(
            "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\n{COMMON_HEADERS}\
             Connection: keep-alive\r\n\r\n\
             retry: 1000\n\nevent: setup\ndata: {setup}\n\nevent: history\ndata: {history}\n\n"
        );
        if stream.write_all(opening.as_bytes()).is_err() {
            return;
        }
        // Until the hub lets go of us: it does after its last state (the run's end), so a
        // stopping monitor's last state is written; or when it dropped us (too slow).
        loop {
            let written = match states.recv_timeout(KEEPALIVE) {
                Ok(state) => {
                    let mut message = String::with_capacity(state.len() + 8);
                    message.push_str("data: ");
                    message.push_str(&state);
                    message.push_str("\n\n");
                    stream.write_all(message.as_bytes())
                }
                // A hub that stopped without letting go (it cannot: it lets go last).
                Err(RecvTimeoutError::Timeout) if stop.load(Ordering::Relaxed) => return,
                Err(RecvTimeoutError::Timeout) => stream.write_all(b": keep-alive\n\n"),
                // The hub dropped us (too slow) or stopped.
                Err(RecvTimeoutError::Disconnected) => return,
            };
            if written.is_err() {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_are_capped_in_all_and_per_other_machine() {
        let places = Places::default();
        let other: IpAddr = "192.168.1.20".parse().unwrap();
        let another: IpAddr = "192.168.1.21".parse().unwrap();
        let this: IpAddr = "127.0.0.1".parse().unwrap();
        assert!((0..MAX_PER_PEER).all(|_| places.take(other)));
        assert!(!places.take(other), "one machine has MAX_PER_PEER places");
        assert!(places.take(another));
        places.give_back(other);
        assert!(places.take(other), "a place given back is free again");
        let used = MAX_PER_PEER + 1;
        assert!((used..MAX_CONNECTIONS).all(|_| places.take(this)));
        assert!(!places.take(this), "MAX_CONNECTIONS in all");
        places.give_back(this);
        assert!(places.take(this));
    }

    fn request(text: &str) -> Request {
        parse_head(text.as_bytes()).unwrap().unwrap()
    }

    #[test]
    fn heads_parse_and_bad_ones_are_refused() {
        let r =
            request("POST /control/neutral HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n\r\nabc");
        assert_eq!(
            (r.method.as_str(), r.path.as_str()),
            ("POST", "/control/neutral")
        );
        assert_eq!((r.content_length, r.body_read), (3, 3));
        assert_eq!(parse_head(b"GET / HTTP/1.1\r\nHost: x\r\n").unwrap(), None);
        assert_eq!(parse_head(b"\x16\x03\x01 tls").unwrap_err().0, 400);
        let long = format!(
            "POST / HTTP/1.1\r\nContent-Length: {}\r\n\r\n",
            MAX_BODY_BYTES + 1
        );
        assert_eq!(parse_head(long.as_bytes()).unwrap_err().0, 413);
        let chunked = "POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n";
        assert_eq!(parse_head(chunked.as_bytes()).unwrap_err().0, 411);
        let many: String = (0..40).map(|k| format!("H{k}: v\r\n")).collect();
        let many = format!("GET / HTTP/1.1\r\n{many}\r\n");
        assert_eq!(parse_head(many.as_bytes()).unwrap_err().0, 431);
    }

    #[test]
    fn control_needs_the_header_the_token_and_on_loopback_a_loopback_host() {
        let with = |host: &str, token: Option<&str>| {
            let token = token.map_or(String::new(), |t| format!("X-Monitor-Token: {t}\r\n"));
            request(&format!(
                "POST /control/neutral HTTP/1.1\r\nHost: {host}\r\n{token}\r\n"
            ))
        };
        // Loopback without a token: the header, and a loopback Host.
        assert!(authorize(&with("127.0.0.2:8080", Some("")), None).is_ok());
        assert!(authorize(&with("127.0.1.1:8080", Some("")), None).is_ok());
        assert!(authorize(&with("LOCALHOST", Some("")), None).is_ok());
        assert!(authorize(&with("10.0.0.2:8080", Some("")), None).is_err());
        assert!(authorize(&with("[127.0.0.1]:8080", Some("")), None).is_err());
        assert!(authorize(&with("127.0.0.1]:8080", Some("")), None).is_err());
        assert!(authorize(&with("[::1", Some("")), None).is_err());
        assert!(authorize(&with("127.0.0.1:8080", Some("")), None).is_ok());
        assert!(authorize(&with("localhost:8080", Some("x")), None).is_ok());
        assert!(authorize(&with("[::1]:8080", Some("")), None).is_ok());
        assert!(authorize(&with("127.0.0.1:8080", None), None).is_err());
        assert!(authorize(&with("evil.example:8080", Some("")), None).is_err());
        // With a token: exactly it, whatever the Host.
        let token = Some("s3cret-token");
        assert!(authorize(&with("10.0.0.2:8080", Some("s3cret-token")), token).is_ok());
        assert!(authorize(&with("10.0.0.2:8080", Some("s3cret-tokem")), token).is_err());
        assert!(authorize(&with("10.0.0.2:8080", Some("s3cret")), token).is_err());
        assert!(authorize(&with("127.0.0.1:8080", Some("")), token).is_err());
        assert!(authorize(&with("127.0.0.1:8080", None), token).is_err());
    }
}
