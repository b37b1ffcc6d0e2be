//! The live view's delay: a state on DDS → its Foxglove WebSocket frame.
//!
//! One segment on a fresh `ROS_DOMAIN_ID`: the Rust controller, `sim_node --mode realtime`, then
//! `viz --port 0 --http-port 0` (it prints `VIZ ws://… http://…` once it serves). A WebSocket
//! client here (`tungstenite`, blocking, the protocol's `foxglove.sdk.v1` subprotocol) reads the
//! advertised channels, subscribes to `/joint_states` and, for every binary message-data frame
//! (op 1: subscription id u32, log time u64 ns, payload), records its receive wall time minus its
//! log time. viz stamps each frame with the sim's DDS source timestamp (its publish wall time),
//! so the difference is DDS delivery to viz + viz's encoding + the WebSocket hop, on one clock.
//! Frames of the first `warmup_s` are left out (discovery, the client's subscribe).

use std::net::TcpStream;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Context as _};
use serde::Serialize;
use tungstenite::client::IntoClientRequest as _;
use tungstenite::{Message, WebSocket};

use crate::dds::{sim_args, Ctrl, Env};
use crate::procs::{check_interrupted, Child};
use crate::stats::{self, Latency};

/// The Foxglove SDK's WebSocket subprotocol (what the Foxglove app asks for).
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";
/// The channel measured.
pub const TOPIC: &str = "/joint_states";

/// The delays of one segment.
#[derive(Debug, Clone, Serialize)]
pub struct VizResult {
    /// Scenario label ("30hz", "1khz").
    pub scenario: String,
    /// Tick rate of the sim, Hz.
    pub rate_hz: f64,
    /// Receive wall time − frame log time (the sim's publish time), µs.
    pub latency_us: Latency,
    /// Frames measured.
    pub samples: u64,
    /// Frames whose log time was after their receive time (clock step), left out.
    pub negative: u64,
    /// Measured window, s.
    pub window_s: f64,
    /// Log directory of the segment.
    pub logs: String,
}

fn now_unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// `ws://HOST:PORT` from viz's `VIZ ws://… http://…` line.
pub fn ws_url(log: &str) -> Option<String> {
    log.lines().find_map(|l| {
        let mut w = l.strip_prefix("VIZ ")?.split_whitespace();
        w.next()
            .filter(|u| u.starts_with("ws://"))
            .map(str::to_owned)
    })
}

/// The id of `topic`'s channel in a Foxglove `advertise` text message.
pub fn channel_id(advertise: &str, topic: &str) -> Option<u64> {
    let v: serde_json::Value = serde_json::from_str(advertise).ok()?;
    if v.get("op")?.as_str()? != "advertise" {
        return None;
    }
    v.get("channels")?
        .as_array()?
        .iter()
        .find(|c| c.get("topic").and_then(|t| t.as_str()) == Some(topic))?
        .get("id")?
        .as_u64()
}

/// (subscription id, log time ns) of a message-data frame (op 1), else `None`.
pub fn message_header(frame: &[u8]) -> Option<(u32, u64)> {
    if frame.len() < 13 || frame[0] != 1 {
        return None;
    }
    let sub = u32::from_le_bytes(frame[1..5].try_into().ok()?);
    let t = u64::from_le_bytes(frame[5..13].try_into().ok()?);
    Some((sub, t))
}

/// A blocking WebSocket client of the Foxglove server at `addr` (`HOST:PORT`), asking for
/// [`SUBPROTOCOL`], its socket's reads timing out after `read_timeout`.
pub fn connect(addr: &str, read_timeout: Duration) -> anyhow::Result<WebSocket<TcpStream>> {
    let mut req = format!("ws://{addr}/").into_client_request()?;
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse()?);
    let stream = TcpStream::connect(addr).with_context(|| format!("connecting to {addr}"))?;
    stream.set_read_timeout(Some(read_timeout))?;
    let (ws, _) =
        tungstenite::client::client(req, stream).map_err(|e| anyhow!("handshake: {e}"))?;
    Ok(ws)
}

/// The client's `subscribe` message for `(subscription id, channel id)` pairs.
pub fn subscribe(subscriptions: &[(u32, u64)]) -> Message {
    let subs: Vec<_> = subscriptions
        .iter()
        .map(|(id, channel)| serde_json::json!({"id": id, "channelId": channel}))
        .collect();
    Message::text(serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string())
}

/// Run one segment at `rate_hz`: `warmup_s` left out, then `measure_s` of frames.
pub fn run_viz(
    env: &mut Env,
    rate_hz: f64,
    warmup_s: f64,
    measure_s: f64,
) -> anyhow::Result<VizResult> {
    let viz_bin = env.bin_dir.join("viz");
    if !viz_bin.is_file() {
        bail!(
            "{} is not built: run `cargo build --release -p viz`",
            viz_bin.display()
        );
    }
    let (domain, dir) = env.next(&format!("viz-{rate_hz}hz"));
    let child_env = env.child_env(domain);
    let _ctl = env.start_controller(Ctrl::Rust, domain, rate_hz, &dir)?;
    // viz reads the sim's parameters at start; the sim runs long enough for viz to come up,
    // the warm-up and the window, and is stopped once the window is over.
    let sim_s = warmup_s + measure_s + 30.0;
    let args = sim_args("realtime", rate_hz, sim_s, Ctrl::Rust);
    let mut sim = env.start_sim(domain, &dir, &args)?;
    let viz_args = ["--port", "0", "--http-port", "0"].map(String::from);
    let mut viz = Child::spawn("viz", &viz_bin, &viz_args, &child_env, &dir, env.sched)?;
    viz.wait_for_line("VIZ ws://", Duration::from_secs(30))?;
    let url = ws_url(&viz.output()).context("no ws:// address in viz's output")?;
    let addr = url.trim_start_matches("ws://").trim_end_matches('/');
    let mut ws = connect(addr, Duration::from_millis(200))?;
    let started = Instant::now();
    let limit = Duration::from_secs_f64(warmup_s + measure_s + 30.0);
    let mut sub: Option<(u32, Instant)> = None;
    let mut delays_us: Vec<u32> = Vec::new();
    let mut negative = 0u64;
    let window = Duration::from_secs_f64(measure_s);
    let warmup = Duration::from_secs_f64(warmup_s);
    loop {
        check_interrupted()?;
        if started.elapsed() > limit {
            bail!("no {measure_s} s of {TOPIC} frames within {limit:?}");
        }
        if !sim.alive() || !viz.alive() {
            bail!(
                "sim or viz exited during the viz segment:\n{}\n{}",
                sim.tail(10),
                viz.tail(10)
            );
        }
        if let Some((_, t0)) = sub {
            if t0.elapsed() >= warmup + window {
                break;
            }
        }
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(e) => return Err(e).context("reading viz's WebSocket"),
        };
        match (msg, sub) {
            (Message::Text(t), None) => {
                if let Some(id) = channel_id(t.as_str(), TOPIC) {
                    let sid = 1u32;
                    ws.send(subscribe(&[(sid, id)]))?;
                    sub = Some((sid, Instant::now()));
                }
            }
            (Message::Binary(b), Some((sid, t0))) => {
                let recv_ns = now_unix_ns();
                if let Some((s, log_ns)) = message_header(&b) {
                    if s == sid && t0.elapsed() >= warmup {
                        match recv_ns.checked_sub(log_ns) {
                            Some(d) => delays_us.push(u32::try_from(d / 1000).unwrap_or(u32::MAX)),
                            None => negative += 1,
                        }
                    }
                }
            }
            _ => {}
        }
    }
    let _ = ws.close(None);
    viz.stop(Duration::from_secs(3));
    sim.stop(Duration::from_secs(3));
    if delays_us.is_empty() {
        bail!("no {TOPIC} frames in the window");
    }
    let samples = delays_us.len() as u64;
    Ok(VizResult {
        scenario: scenario_label(rate_hz),
        rate_hz,
        latency_us: stats::latency(&mut delays_us),
        samples,
        negative,
        window_s: measure_s,
        logs: dir.display().to_string(),
    })
}

/// "30hz", "1khz", else "<rate>hz".
fn scenario_label(rate_hz: f64) -> String {
    if rate_hz == 1000.0 {
        "1khz".into()
    } else {
        format!("{rate_hz}hz")
    }
}

/// The README table of the viz segments (nothing when there are none).
pub fn markdown(v: &[VizResult], s: &mut String) {
    use std::fmt::Write as _;
    if v.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "Live view (`viz`): sim publishes a state → its `{TOPIC}` frame arrives at a WebSocket \
         client (the frame's log time is the sim's publish time), µs, Rust controller in charge.\n\n\
         | rate | p50 | p99 | p99.9 | max | samples | window |\n|---|---:|---:|---:|---:|---:|---:|"
    );
    for e in v {
        let _ = writeln!(
            s,
            "| {} Hz | {:.0} | {:.0} | {:.0} | {:.0} | {} | {:.1} s |",
            e.rate_hz,
            e.latency_us.p50,
            e.latency_us.p99,
            e.latency_us.p999,
            e.latency_us.max,
            e.samples,
            e.window_s
        );
    }
    let _ = writeln!(s);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_viz_line_the_advertise_and_a_frame() {
        let log = "INFO something\nVIZ ws://127.0.0.1:40001 http://127.0.0.1:40002/\n";
        assert_eq!(ws_url(log).as_deref(), Some("ws://127.0.0.1:40001"));
        assert_eq!(ws_url("INFO no address yet\n"), None);
        let adv = r#"{"op":"advertise","channels":[{"id":3,"topic":"/diagnostics"},{"id":7,"topic":"/joint_states"}]}"#;
        assert_eq!(channel_id(adv, TOPIC), Some(7));
        assert_eq!(channel_id(r#"{"op":"serverInfo"}"#, TOPIC), None);
        assert_eq!(channel_id("not json", TOPIC), None);
        let mut f = vec![1u8];
        f.extend(9u32.to_le_bytes());
        f.extend(1_234_567_890u64.to_le_bytes());
        f.extend(b"{}");
        assert_eq!(message_header(&f), Some((9, 1_234_567_890)));
        f[0] = 2;
        assert_eq!(message_header(&f), None);
        assert_eq!(message_header(&[1, 0, 0]), None);
    }

    #[test]
    fn the_table_lists_each_rate() {
        let mut s = String::new();
        markdown(&[], &mut s);
        assert!(s.is_empty());
        let r = VizResult {
            scenario: "30hz".into(),
            rate_hz: 30.0,
            latency_us: Latency {
                p50: 410.0,
                p99: 900.0,
                p999: 1000.0,
                max: 1200.0,
                mean: 450.0,
            },
            samples: 88,
            negative: 0,
            window_s: 3.0,
            logs: String::new(),
        };
        markdown(&[r], &mut s);
        assert!(
            s.contains("| 30 Hz | 410 | 900 | 1000 | 1200 | 88 | 3.0 s |"),
            "{s}"
        );
    }
}
