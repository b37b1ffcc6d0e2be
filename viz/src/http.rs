//! The page's HTTP server (std only, HTTP/1.1, one short-lived thread per connection):
//!
//! | request | answer |
//! |---|---|
//! | `GET /` | the page (`page/index.html`, embedded in the binary) |
//! | `GET /app.js` | its script (`page/app.js`, embedded) |
//! | `GET /config.json` | `{"ws_port", "allow_publish", "impulse_topic", "max_impulse_nm"}` |
//! | `POST /api/active_controller` with `{"name": "gains"}` (`Content-Type: application/json`) | the sim's answer `{"successful", "reason"}` (200), a refused name (400), a non-JSON or cross-site POST (415, 403), no answer from the sim (504) |
//!
//! The Foxglove server owns its port and speaks only WebSocket, hence a second port. Requests are
//! bounded (head 8 KiB, body 1 KiB, 5 s to send them, 32 connections at once); anything else gets
//! a 4xx and is logged, never a crash.

use std::{
    io::{BufRead, BufReader, Read, Write},
    net::{Shutdown, TcpListener, TcpStream},
    sync::{
        atomic::{AtomicUsize, Ordering},
        Arc,
    },
    time::Duration,
};

use serde::Deserialize;
use serde_json::json;
use tracing::{info, warn};

use crate::{dds::Request, input};

const INDEX_HTML: &str = include_str!("page/index.html");
const APP_JS: &str = include_str!("page/app.js");
const MAX_HEAD_BYTES: usize = 8 * 1024;
const MAX_BODY_BYTES: usize = 1024;
const MAX_CONNECTIONS: usize = 32;
const IO_TIMEOUT: Duration = Duration::from_secs(5);
/// How long and how much a closing connection keeps reading what the client
/// still sends (see `linger_close`).
const LINGER_TIMEOUT: Duration = Duration::from_secs(1);
const MAX_LINGER_BYTES: usize = 4 * 1024 * 1024;

/// What the page needs to know about the server it came from.
#[derive(Clone, Debug)]
pub struct PageConfig {
    /// The Foxglove WebSocket port.
    pub ws_port: u16,
    /// Whether impulses may be published.
    pub allow_publish: bool,
    /// viz's bound on an impulse's |τ| (N·m).
    pub max_impulse_nm: f64,
}

/// A finished response.
#[derive(Debug, PartialEq)]
struct Response {
    status: u16,
    content_type: &'static str,
    body: Vec<u8>,
}

impl Response {
    fn json(status: u16, v: serde_json::Value) -> Response {
        Response {
            status,
            content_type: "application/json",
            body: v.to_string().into_bytes(),
        }
    }

    fn error(status: u16, message: impl std::fmt::Display) -> Response {
        Response::json(status, json!({"error": message.to_string()}))
    }
}

fn reason_phrase(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        413 => "Payload Too Large",
        415 => "Unsupported Media Type",
        503 => "Service Unavailable",
        504 => "Gateway Timeout",
        _ => "Error",
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SwitchBody {
    name: String,
}

/// Answer one parsed request (pure except for the controller switch, which goes to `requests`).
fn route(
    method: &str,
    path: &str,
    body: &[u8],
    config: &PageConfig,
    requests: &smol::channel::Sender<Request>,
) -> Response {
    let path = path.split('?').next().unwrap_or(path);
    match (method, path) {
        ("GET", "/") | ("GET", "/index.html") => Response {
            status: 200,
            content_type: "text/html; charset=utf-8",
            body: INDEX_HTML.as_bytes().to_vec(),
        },
        ("GET", "/app.js") => Response {
            status: 200,
            content_type: "text/javascript; charset=utf-8",
            body: APP_JS.as_bytes().to_vec(),
        },
        ("GET", "/config.json") => Response::json(
            200,
            json!({
                "ws_port": config.ws_port,
                "allow_publish": config.allow_publish,
                "impulse_topic": input::IMPULSE_TOPIC,
                "max_impulse_nm": config.max_impulse_nm,
            }),
        ),
        ("POST", "/api/active_controller") => switch_controller(body, requests),
        (_, "/" | "/index.html" | "/app.js" | "/config.json" | "/api/active_controller") => {
            Response::error(405, format!("{method} not allowed on {path}"))
        }
        _ => Response::error(404, "not found"),
    }
}

fn switch_controller(body: &[u8], requests: &smol::channel::Sender<Request>) -> Response {
    let name = match serde_json::from_slice::<SwitchBody>(body) {
        Ok(b) => b.name,
        Err(e) => return Response::error(400, format!("expected {{\"name\": \"...\"}}: {e}")),
    };
    if let Err(r) = input::controller_name(&name) {
        return Response::error(400, r);
    }
    let (reply, answer) = smol::channel::bounded(1);
    if requests
        .send_blocking(Request::SetController {
            name: name.clone(),
            reply,
        })
        .is_err()
    {
        return Response::error(503, "viz's DDS thread has stopped");
    }
    match answer.recv_blocking() {
        Ok(Ok(outcome)) => Response::json(
            200,
            json!({"name": name, "successful": outcome.successful, "reason": outcome.reason}),
        ),
        Ok(Err(e @ crate::dds::CallError::Timeout { .. })) => Response::error(504, e),
        Ok(Err(e)) => Response::error(503, e),
        Err(_) => Response::error(503, "viz's DDS thread has stopped"),
    }
}

/// Whether a POST may act: its body must be declared JSON and, when the browser says where the
/// page that sends it came from (`Origin`), that page must be viz's own. A JSON POST from another
/// site needs a CORS preflight, which viz never grants, so no foreign web page can switch the
/// controller through a visitor's browser.
fn post_allowed(
    content_type: Option<&str>,
    origin: Option<&str>,
    host: Option<&str>,
) -> Result<(), Response> {
    let is_json = content_type
        .and_then(|c| c.split(';').next())
        .is_some_and(|c| c.trim().eq_ignore_ascii_case("application/json"));
    if !is_json {
        return Err(Response::error(
            415,
            "POST bodies must be Content-Type: application/json",
        ));
    }
    match (origin, host) {
        (None, _) => Ok(()),
        (Some(o), Some(h)) if o.strip_prefix("http://") == Some(h) => Ok(()),
        (Some(o), _) => Err(Response::error(
            403,
            format!("cross-site POST from {o:?} refused"),
        )),
    }
}

/// Read one request (head and body, both bounded) and write its response.
fn serve_connection(
    stream: TcpStream,
    config: &PageConfig,
    requests: &smol::channel::Sender<Request>,
) -> std::io::Result<()> {
    stream.set_read_timeout(Some(IO_TIMEOUT))?;
    stream.set_write_timeout(Some(IO_TIMEOUT))?;
    let mut reader = BufReader::new(stream.try_clone()?).take(MAX_HEAD_BYTES as u64);
    let mut request_line = String::new();
    reader.read_line(&mut request_line)?;
    let mut content_length = 0usize;
    let (mut content_type, mut origin, mut host) = (None, None, None);
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line)? == 0 {
            return respond(
                stream,
                &Response::error(400, "request head incomplete or over 8 KiB"),
            );
        }
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some((k, v)) = line.split_once(':') {
            let v_owned = || Some(v.trim().to_owned());
            if k.eq_ignore_ascii_case("content-type") {
                content_type = v_owned();
            } else if k.eq_ignore_ascii_case("origin") {
                origin = v_owned();
            } else if k.eq_ignore_ascii_case("host") {
                host = v_owned();
            }
            if k.eq_ignore_ascii_case("content-length") {
                match v.trim().parse() {
                    Ok(n) => content_length = n,
                    Err(_) => return respond(stream, &Response::error(400, "bad Content-Length")),
                }
            }
        }
    }
    let mut parts = request_line.split_whitespace();
    let (Some(method), Some(path)) = (parts.next(), parts.next()) else {
        return respond(stream, &Response::error(400, "bad request line"));
    };
    if content_length > MAX_BODY_BYTES {
        return respond(stream, &Response::error(413, "body over 1 KiB"));
    }
    let mut body = vec![0u8; content_length];
    let mut reader = reader.into_inner();
    reader.read_exact(&mut body)?;
    let response = match (
        method,
        post_allowed(content_type.as_deref(), origin.as_deref(), host.as_deref()),
    ) {
        ("POST", Err(refused)) => refused,
        _ => route(method, path, &body, config, requests),
    };
    if response.status >= 400 {
        warn!(%method, %path, status = response.status, "HTTP request refused: {}", String::from_utf8_lossy(&response.body));
    }
    respond(stream, &response)
}

fn respond(mut stream: TcpStream, r: &Response) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        r.status,
        reason_phrase(r.status),
        r.content_type,
        r.body.len()
    );
    stream.write_all(head.as_bytes())?;
    stream.write_all(&r.body)?;
    stream.flush()?;
    linger_close(stream);
    Ok(())
}

/// Close after a response the way HTTP servers must when the request may not
/// have been read to its end (a refused body, a head over its bound): end our
/// side, then read and discard what the client still sends, bounded in bytes
/// and time. Closing a socket with unread input makes the kernel send a reset,
/// which can reach the client before it has read the response: it would see
/// "connection reset" instead of our 413.
fn linger_close(mut stream: TcpStream) {
    if stream.shutdown(Shutdown::Write).is_err()
        || stream.set_read_timeout(Some(LINGER_TIMEOUT)).is_err()
    {
        return;
    }
    let mut scratch = [0u8; 8192];
    let mut drained = 0usize;
    while drained < MAX_LINGER_BYTES {
        match stream.read(&mut scratch) {
            Ok(0) | Err(_) => return,
            Ok(n) => drained += n,
        }
    }
}

/// Bind `host:port` and serve the page on a background thread.
pub fn spawn(
    host: &str,
    port: u16,
    config: PageConfig,
    requests: smol::channel::Sender<Request>,
) -> std::io::Result<std::net::SocketAddr> {
    let listener = TcpListener::bind((host, port))?;
    let addr = listener.local_addr()?;
    let config = Arc::new(config);
    let open = Arc::new(AtomicUsize::new(0));
    std::thread::Builder::new()
        .name("viz-http".into())
        .spawn(move || {
            for stream in listener.incoming() {
                let Ok(stream) = stream else { continue };
                if open.fetch_add(1, Ordering::AcqRel) >= MAX_CONNECTIONS {
                    open.fetch_sub(1, Ordering::AcqRel);
                    warn!("HTTP connection refused: {MAX_CONNECTIONS} already open");
                    let _ = respond(stream, &Response::error(503, "too many connections"));
                    continue;
                }
                let (config, requests, open) =
                    (Arc::clone(&config), requests.clone(), Arc::clone(&open));
                let spawned = std::thread::Builder::new()
                    .name("viz-http-conn".into())
                    .spawn(move || {
                        if let Err(e) = serve_connection(stream, &config, &requests) {
                            info!("HTTP connection ended: {e}");
                        }
                        open.fetch_sub(1, Ordering::AcqRel);
                    });
                if spawned.is_err() {
                    warn!("could not start an HTTP connection thread");
                }
            }
        })?;
    Ok(addr)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> PageConfig {
        PageConfig {
            ws_port: 8765,
            allow_publish: false,
            max_impulse_nm: 20.0,
        }
    }

    #[test]
    fn serves_the_embedded_page_and_its_config() {
        let (tx, _rx) = smol::channel::bounded(1);
        let r = route("GET", "/", b"", &cfg(), &tx);
        assert_eq!(r.status, 200);
        assert!(String::from_utf8_lossy(&r.body).contains("app.js"));
        assert!(
            !String::from_utf8_lossy(&r.body).contains("http"),
            "no external resources"
        );
        assert_eq!(route("GET", "/app.js", b"", &cfg(), &tx).status, 200);
        let r = route("GET", "/config.json?x=1", b"", &cfg(), &tx);
        let v: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
        assert_eq!(v["ws_port"], 8765);
        assert_eq!(v["allow_publish"], false);
        assert_eq!(route("GET", "/nope", b"", &cfg(), &tx).status, 404);
        assert_eq!(route("DELETE", "/", b"", &cfg(), &tx).status, 405);
    }

    #[test]
    fn bad_switch_requests_are_refused_before_reaching_dds() {
        let (tx, rx) = smol::channel::bounded(1);
        for body in [
            &b"garbage"[..],
            br#"{"name": 3}"#,
            br#"{"name":"a b"}"#,
            br#"{"name":"x","y":1}"#,
        ] {
            assert_eq!(
                route("POST", "/api/active_controller", body, &cfg(), &tx).status,
                400
            );
        }
        assert!(rx.try_recv().is_err());
    }

    #[test]
    fn posts_must_be_json_from_viz_own_page() {
        let json = Some("application/json; charset=utf-8");
        assert!(post_allowed(json, None, Some("127.0.0.1:8080")).is_ok());
        assert!(post_allowed(json, Some("http://127.0.0.1:8080"), Some("127.0.0.1:8080")).is_ok());
        assert_eq!(post_allowed(None, None, None).unwrap_err().status, 415);
        assert_eq!(
            post_allowed(Some("text/plain"), None, None)
                .unwrap_err()
                .status,
            415
        );
        for origin in ["http://evil.example", "null", "http://127.0.0.1:9999"] {
            let r = post_allowed(json, Some(origin), Some("127.0.0.1:8080")).unwrap_err();
            assert_eq!(r.status, 403, "{origin}");
        }
        assert_eq!(
            post_allowed(json, Some("http://x"), None)
                .unwrap_err()
                .status,
            403
        );
    }

    #[test]
    fn a_switch_returns_the_sims_answer() {
        let (tx, rx) = smol::channel::bounded(1);
        let sim = std::thread::spawn(move || {
            let Ok(Request::SetController { name, reply }) = rx.recv_blocking() else {
                panic!()
            };
            reply
                .send_blocking(Ok(crate::dds::SetOutcome {
                    successful: false,
                    reason: format!("'{name}' not heard"),
                }))
                .unwrap();
        });
        let r = route(
            "POST",
            "/api/active_controller",
            br#"{"name":"ghost"}"#,
            &cfg(),
            &tx,
        );
        sim.join().unwrap();
        let v: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
        assert_eq!(r.status, 200);
        assert_eq!(v["successful"], false);
        assert_eq!(v["reason"], "'ghost' not heard");
    }
}
