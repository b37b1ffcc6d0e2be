//! The peers a user compares our round trip with, measured in the same run on the same message
//! size and rate: Cyclone DDS's `ddsperf` ping/pong ([`run_ddsperf`]) and a raw UDP ping-pong
//! between two processes, the floor ([`run_udp`]). The Rust and rclpy controllers' entries come
//! from the 1 kHz segments ([`from_rate_result`]).
//!
//! Every entry is a **round trip**: ours is state publish → stamp-matched command received by
//! the sim; `ddsperf ping` prints *half* the round trip (`(t_now − t_sent) / 2` in its source,
//! confirmed here by a free-running ping: the rate it reaches is 1 / (2 × its mean)), so its
//! numbers are doubled; the UDP ping-pong times `send` → reply received on one clock.
//!
//! `ddsperf` prints only a summary per second (min, p50, p90, p99, max, count), not its samples.
//! Its p50 / p99 over the whole window are those of the mixture of those per-second
//! distributions, each taken as piecewise linear between its printed quantiles
//! ([`mixture_quantile`]); `max` is exact; p99.9 is not printed, so it is `null`.

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use serde::Serialize;

use crate::dds::Env;
use crate::procs::{check_interrupted, Child};
use crate::report::RateResult;

/// Payload bytes of the peers' messages: about our `/joint_states` sample's CDR size.
pub const SIZE_BYTES: usize = 96;
/// Rate of the peers' round trips, Hz (the 1 kHz scenario's).
pub const RATE_HZ: f64 = 1000.0;
/// Echo processes exit after this long without a datagram (they are also killed by the bench).
const ECHO_IDLE: Duration = Duration::from_secs(10);
/// The line the echo process prints once bound: `udp-echo bound <addr>`.
const ECHO_BOUND: &str = "udp-echo bound ";

/// Round-trip percentiles, µs (`p999` is `null` when the peer does not give it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PeerLatency {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: Option<f64>,
    /// Largest.
    pub max: f64,
}

/// One peer's round trip at [`RATE_HZ`].
#[derive(Debug, Clone, Serialize)]
pub struct Peer {
    /// `rust`, `rclpy`, `cyclone_ddsperf`, `udp`.
    pub peer: String,
    /// What runs, in words.
    pub what: String,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Payload, bytes (ours: the `/joint_states` sample, about this size).
    pub size_bytes: usize,
    /// Which interval the percentiles are of.
    pub quantity: String,
    /// Round trip, µs (None when skipped).
    pub latency_us: Option<PeerLatency>,
    /// Round trips measured.
    pub samples: u64,
    /// Share of the round trips asked that are not among `samples`: for our controllers the
    /// stale ticks (no command within the half-period deadline); for ddsperf the pings
    /// without a pong in their second; for UDP the pings without an echo within 100 ms.
    pub unanswered_fraction: Option<f64>,
    /// Rust p50 / this peer's p50 (None for Rust itself or when either is missing).
    pub rust_over_p50: Option<f64>,
    /// Rust p99 / this peer's p99.
    pub rust_over_p99: Option<f64>,
    /// Why it was not measured.
    pub skipped: Option<String>,
}

impl Peer {
    fn new(peer: &str, what: &str, quantity: &str) -> Self {
        Peer {
            peer: peer.to_owned(),
            what: what.to_owned(),
            rate_hz: RATE_HZ,
            size_bytes: SIZE_BYTES,
            quantity: quantity.to_owned(),
            latency_us: None,
            samples: 0,
            unanswered_fraction: None,
            rust_over_p50: None,
            rust_over_p99: None,
            skipped: None,
        }
    }

    /// An entry that was not measured, and why.
    pub fn skipped(peer: &str, what: &str, why: String) -> Self {
        let mut p = Peer::new(peer, what, "");
        p.skipped = Some(why);
        p
    }
}

/// A controller's 1 kHz entry as a peer (latency over the ticks answered in time).
pub fn from_rate_result(peer: &str, what: &str, r: &RateResult) -> Peer {
    let mut p = Peer::new(
        peer,
        what,
        "round trip: sim publishes the state → receives the stamp-matched command (ticks \
         answered within the half-period deadline)",
    );
    p.rate_hz = r.rate_hz;
    p.samples = r.samples;
    p.unanswered_fraction = Some(r.miss_fraction);
    p.latency_us = (r.samples > 0).then_some(PeerLatency {
        p50: r.latency_us.p50,
        p99: r.latency_us.p99,
        p999: Some(r.latency_us.p999),
        max: r.latency_us.max,
    });
    p
}

/// Fill every peer's `rust_over_*` from the `rust` entry.
pub fn ratios(peers: &mut [Peer]) {
    let rust = peers
        .iter()
        .find(|p| p.peer == "rust")
        .and_then(|p| p.latency_us);
    let ratio = |a: f64, b: f64| (b > 0.0).then(|| (a / b * 100.0).round() / 100.0);
    for p in peers.iter_mut().filter(|p| p.peer != "rust") {
        if let (Some(r), Some(l)) = (rust, p.latency_us) {
            p.rust_over_p50 = ratio(r.p50, l.p50);
            p.rust_over_p99 = ratio(r.p99, l.p99);
        }
    }
}

/// `part / whole` in 0..=1, rounded to 1e-5 (0 when `whole` is 0).
fn fraction(part: f64, whole: f64) -> f64 {
    if whole > 0.0 {
        ((part / whole).clamp(0.0, 1.0) * 1e5).round() / 1e5
    } else {
        0.0
    }
}

/// Whether `program` is an executable file on `PATH`.
pub fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|paths| {
        std::env::split_paths(&paths).any(|d| {
            std::fs::metadata(d.join(program)).is_ok_and(|m| {
                use std::os::unix::fs::PermissionsExt as _;
                m.is_file() && m.permissions().mode() & 0o111 != 0
            })
        })
    })
}

/// One per-second summary line of `ddsperf ping`, µs as printed (half round trips).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Seconds since ddsperf started (end of the interval).
    pub t_s: f64,
    /// min, p50, p90, p99, max.
    pub q: [f64; 5],
    /// Pongs received in the interval.
    pub cnt: u64,
}

/// The quantile levels of [`Interval::q`].
const LEVELS: [f64; 5] = [0.0, 0.5, 0.9, 0.99, 1.0];

/// Parse `[pid] T  host:pid size S mean Xus min Xus 50% Xus 90% Xus 99% Xus max Xus cnt N`.
pub fn parse_interval(line: &str) -> Option<Interval> {
    let mut it = line.split_whitespace();
    it.next().filter(|p| p.starts_with('['))?;
    let t_s: f64 = it.next()?.parse().ok()?;
    let rest: Vec<&str> = it.collect();
    let val = |key: &str| -> Option<f64> {
        let i = rest.iter().position(|w| *w == key)?;
        rest.get(i + 1)?.strip_suffix("us")?.parse().ok()
    };
    let cnt_i = rest.iter().position(|w| *w == "cnt")?;
    let cnt: u64 = rest.get(cnt_i + 1)?.parse().ok()?;
    Some(Interval {
        t_s,
        q: [
            val("min")?,
            val("50%")?,
            val("90%")?,
            val("99%")?,
            val("max")?,
        ],
        cnt,
    })
}

/// CDF at `x` of one interval, linear between its printed quantiles.
fn interval_cdf(iv: &Interval, x: f64) -> f64 {
    if x <= iv.q[0] {
        return 0.0;
    }
    for k in 1..5 {
        if x <= iv.q[k] {
            let (x0, x1) = (iv.q[k - 1], iv.q[k]);
            let f = if x1 > x0 { (x - x0) / (x1 - x0) } else { 1.0 };
            return LEVELS[k - 1] + f * (LEVELS[k] - LEVELS[k - 1]);
        }
    }
    1.0
}

/// The `q` quantile of the count-weighted mixture of `ivs` (each piecewise linear between its
/// printed quantiles), by bisection; None if there are no samples.
pub fn mixture_quantile(ivs: &[Interval], q: f64) -> Option<f64> {
    let n: u64 = ivs.iter().map(|i| i.cnt).sum();
    if n == 0 {
        return None;
    }
    let cdf = |x: f64| -> f64 {
        ivs.iter()
            .map(|i| i.cnt as f64 * interval_cdf(i, x))
            .sum::<f64>()
            / n as f64
    };
    let with = || ivs.iter().filter(|i| i.cnt > 0);
    let (mut lo, mut hi) = (
        with().map(|i| i.q[0]).fold(f64::INFINITY, f64::min),
        with().map(|i| i.q[4]).fold(f64::NEG_INFINITY, f64::max),
    );
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < q {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(hi)
}

/// Round trip, µs, from `ddsperf ping` intervals (which print half of it), over `ivs`.
pub fn ddsperf_round_trip(ivs: &[Interval]) -> Option<(PeerLatency, u64)> {
    let samples = ivs.iter().map(|i| i.cnt).sum();
    let r = |x: f64| (2.0 * x).round();
    Some((
        PeerLatency {
            p50: r(mixture_quantile(ivs, 0.5)?),
            p99: r(mixture_quantile(ivs, 0.99)?),
            p999: None,
            max: r(ivs
                .iter()
                .filter(|i| i.cnt > 0)
                .map(|i| i.q[4])
                .fold(0.0, f64::max)),
        },
        samples,
    ))
}

const DDSPERF_WHAT: &str = "Cyclone DDS `ddsperf ping 1000Hz size 96` ↔ `ddsperf pong` (reliable, \
                            keep-last-1, listener), two processes";

/// `ddsperf pong` and `ddsperf ping 1000Hz size 96` on a fresh domain for `warmup_s + measure_s`;
/// the first `warmup_s` (at least the first printed second: discovery) are left out.
pub fn run_ddsperf(env: &mut Env, warmup_s: f64, measure_s: f64) -> anyhow::Result<Peer> {
    if !on_path("ddsperf") {
        return Ok(Peer::skipped(
            "cyclone_ddsperf",
            DDSPERF_WHAT,
            "ddsperf not on PATH (Debian package cyclonedds-tools; launch_scripts/setup.sh \
             installs it)"
                .into(),
        ));
    }
    let (domain, dir) = env.next("ddsperf");
    let skip_s = warmup_s.max(1.0);
    let ping_s = (skip_s + measure_s).ceil();
    let vars = env.child_env(domain);
    let program = Path::new("ddsperf");
    let dom = domain.to_string();
    let pong_args = ["-i", &dom, "-D", &(ping_s + 5.0).to_string(), "pong"].map(String::from);
    let mut pong = Child::spawn("ddsperf-pong", program, &pong_args, &vars, &dir, env.sched)?;
    let ping_args = [
        "-i",
        &dom,
        "-D",
        &ping_s.to_string(),
        "ping",
        &format!("{RATE_HZ}Hz"),
        "size",
        &SIZE_BYTES.to_string(),
    ]
    .map(String::from);
    let mut ping = Child::spawn("ddsperf-ping", program, &ping_args, &vars, &dir, env.sched)?;
    let end = Instant::now() + Duration::from_secs_f64(ping_s + 20.0);
    let status = loop {
        check_interrupted()?;
        if let Some(s) = ping.try_status() {
            break s;
        }
        if Instant::now() > end {
            bail!(
                "ddsperf ping did not stop after -D {ping_s}:\n{}",
                ping.tail(20)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    pong.stop(Duration::from_secs(2));
    if !status.success() {
        bail!("ddsperf ping failed ({status}):\n{}", ping.tail(20));
    }
    let ivs: Vec<Interval> = ping
        .output()
        .lines()
        .filter_map(parse_interval)
        .filter(|i| i.t_s > skip_s + 1e-6)
        .collect();
    let (lat, samples) = ddsperf_round_trip(&ivs)
        .with_context(|| format!("no ping statistics from ddsperf:\n{}", ping.tail(20)))?;
    let mut p = Peer::new(
        "cyclone_ddsperf",
        DDSPERF_WHAT,
        "round trip: ping written → its pong taken (ddsperf prints half of it; doubled here); \
         p50/p99 of the mixture of its per-second summaries",
    );
    p.latency_us = Some(lat);
    p.samples = samples;
    let asked = ivs.len() as f64 * RATE_HZ;
    p.unanswered_fraction = Some(fraction(asked - samples as f64, asked));
    Ok(p)
}

/// The echo side of the UDP ping-pong (`bench --udp-echo`): bind 127.0.0.1, print the address,
/// send every datagram back to its sender; exit after [`ECHO_IDLE`] without one.
pub fn udp_echo() -> anyhow::Result<()> {
    let sock = UdpSocket::bind("127.0.0.1:0").context("binding the echo socket")?;
    sock.set_read_timeout(Some(ECHO_IDLE))?;
    println!("{ECHO_BOUND}{}", sock.local_addr()?);
    let mut buf = [0u8; 2048];
    loop {
        match sock.recv_from(&mut buf) {
            Ok((n, from)) => {
                sock.send_to(&buf[..n], from)?;
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Ok(());
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e).context("echo receive"),
        }
    }
}

const UDP_WHAT: &str = "raw UDP ping-pong over 127.0.0.1 between the bench and a `bench \
                        --udp-echo` process (blocking sockets), the floor";

/// UDP ping-pong with a `bench --udp-echo` child: a [`SIZE_BYTES`] datagram every
/// 1/[`RATE_HZ`] s on a fixed grid, each timed from `send` to its echo's arrival; the first
/// `warmup_s` are left out; a reply later than 100 ms counts as lost.
pub fn run_udp(env: &mut Env, warmup_s: f64, measure_s: f64) -> anyhow::Result<Peer> {
    let (domain, dir) = env.next("udp");
    let exe = std::env::current_exe().context("the bench's own path")?;
    let mut echo = Child::spawn(
        "udp-echo",
        &exe,
        &["--udp-echo".to_owned()],
        &env.child_env(domain),
        &dir,
        env.sched,
    )?;
    echo.wait_for_line(ECHO_BOUND, Duration::from_secs(10))?;
    let out = echo.output();
    let addr: SocketAddr = out
        .lines()
        .find_map(|l| l.strip_prefix(ECHO_BOUND))
        .context("no address from the echo process")?
        .trim()
        .parse()
        .context("the echo process's address")?;
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    sock.connect(addr)?;
    sock.set_read_timeout(Some(Duration::from_millis(100)))?;
    let period = Duration::from_secs_f64(1.0 / RATE_HZ);
    let total = Duration::from_secs_f64(warmup_s + measure_s);
    let warm = Duration::from_secs_f64(warmup_s);
    let mut msg = [0u8; SIZE_BYTES];
    let mut buf = [0u8; 2048];
    let mut rtt_ns: Vec<u32> = Vec::new();
    let (mut lost, mut seq) = (0u64, 0u64);
    let start = Instant::now();
    let mut next = start;
    while next.duration_since(start) < total {
        check_interrupted()?;
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        seq += 1;
        msg[..8].copy_from_slice(&seq.to_le_bytes());
        let t = Instant::now();
        sock.send(&msg)?;
        let got = loop {
            match sock.recv(&mut buf) {
                Ok(n) if n >= 8 && buf[..8] == seq.to_le_bytes() => break true,
                Ok(_) => {} // a late echo of an earlier ping
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(_) => break false,
            }
        };
        let rtt = t.elapsed();
        if next.duration_since(start) >= warm {
            if got {
                rtt_ns.push(rtt.as_nanos().min(u128::from(u32::MAX)) as u32);
            } else {
                lost += 1;
            }
        }
        next += period;
        // Behind by more than a period (preempted): restart the grid instead of bursting.
        let now = Instant::now();
        if now > next + period {
            next = now;
        }
    }
    echo.stop(Duration::from_secs(2));
    if rtt_ns.is_empty() {
        bail!("no UDP echo came back ({lost} lost):\n{}", echo.tail(10));
    }
    let mut p = Peer::new(
        "udp",
        UDP_WHAT,
        "round trip: send → echo received, one clock",
    );
    let l = crate::stats::latency(&mut rtt_ns);
    let us = |ns: f64| (ns / 100.0).round() / 10.0;
    p.samples = rtt_ns.len() as u64;
    p.unanswered_fraction = Some(fraction(lost as f64, (lost + p.samples) as f64));
    p.latency_us = Some(PeerLatency {
        p50: us(l.p50),
        p99: us(l.p99),
        p999: Some(us(l.p999)),
        max: us(l.max),
    });
    if lost > 0 {
        p.what = format!("{UDP_WHAT}; {lost} pings without an echo within 100 ms");
    }
    Ok(p)
}

/// The Markdown table of the peers.
pub fn markdown(peers: &[Peer], s: &mut String) {
    use std::fmt::Write as _;
    if peers.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "Round trip at {RATE_HZ} Hz, ~{SIZE_BYTES} B, reliable, the peers measured in this run, µs \
         (ours: state publish → command received by the sim; `ddsperf` prints half a round \
         trip, doubled here; its p50/p99 are of the mixture of its per-second summaries and it \
         gives no p99.9). Our controllers' percentiles are over the ticks answered within the \
         half-period deadline (500 µs), ddsperf's over every pong however late: compare the \
         p99s only when `unanswered` is ~0.\n\n\
         | peer | p50 | p99 | p99.9 | max | samples | unanswered | Rust / peer p50 | Rust / peer p99 | what |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---|"
    );
    let f = |v: Option<f64>| v.map_or_else(|| "—".to_owned(), |x| format!("{x:.0}"));
    let x = |v: Option<f64>| v.map_or_else(|| "—".to_owned(), |x| format!("**{x:.2}×**"));
    for p in peers {
        match (&p.skipped, p.latency_us) {
            (Some(why), _) => {
                let _ = writeln!(
                    s,
                    "| {} | — | — | — | — | 0 | — | — | — | skipped: {why} |",
                    p.peer
                );
            }
            (None, Some(l)) => {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    p.peer,
                    f(Some(l.p50)),
                    f(Some(l.p99)),
                    f(l.p999),
                    f(Some(l.max)),
                    p.samples,
                    p.unanswered_fraction
                        .map_or_else(|| "—".to_owned(), |u| format!("{:.2}%", 100.0 * u)),
                    x(p.rust_over_p50),
                    x(p.rust_over_p99),
                    p.what
                );
            }
            (None, None) => {
                let _ = writeln!(
                    s,
                    "| {} | — | — | — | — | 0 | — | — | — | no samples |",
                    p.peer
                );
            }
        }
    }
    let _ = writeln!(s);
}

#[cfg(test)]
mod tests {
    use super::*;

    const LINE: &str = "[21063] 2.000  vm:21052 size 96 mean 94.391us min 38.592us 50% \
                        82.109us 90% 131.206us 99% 362.840us max 1083.862us cnt 991";

    #[test]
    fn parses_a_ddsperf_ping_line_and_ignores_others() {
        let i = parse_interval(LINE).expect("parsed");
        assert_eq!(i.t_s, 2.0);
        assert_eq!(i.q, [38.592, 82.109, 131.206, 362.840, 1083.862]);
        assert_eq!(i.cnt, 991);
        for other in [
            "[21063] 2.000  rss:7.4MB vcsw:1994 ivcsw:351 ddsperf:3%+7% recvUC:3%+1%",
            "[21063] participant vm:21052: new",
            "[21063] ping timed out (total 22 times) ... sending new ping",
            "",
        ] {
            assert_eq!(parse_interval(other), None, "{other}");
        }
    }

    #[test]
    fn mixture_of_one_interval_returns_its_quantiles_doubled() {
        let i = parse_interval(LINE).unwrap();
        let (l, n) = ddsperf_round_trip(&[i]).unwrap();
        assert_eq!(n, 991);
        assert_eq!(l.p50, (2.0 * 82.109_f64).round());
        assert_eq!(l.p99, (2.0 * 362.840_f64).round());
        assert_eq!(l.max, (2.0 * 1083.862_f64).round());
        assert_eq!(l.p999, None);
    }

    #[test]
    fn mixture_weights_intervals_by_count() {
        let a = Interval {
            t_s: 2.0,
            q: [10.0, 20.0, 30.0, 40.0, 50.0],
            cnt: 900,
        };
        let b = Interval {
            t_s: 3.0,
            q: [100.0, 200.0, 300.0, 400.0, 500.0],
            cnt: 100,
        };
        // 90 % of the mass is in `a`: the median is a's, the p99 lies inside b (its p90).
        let p50 = mixture_quantile(&[a, b], 0.5).unwrap();
        assert!((p50 - a_quantile(0.5 / 0.9)).abs() < 1e-6, "{p50}");
        let p99 = mixture_quantile(&[a, b], 0.99).unwrap();
        assert!((p99 - 300.0).abs() < 1e-6, "{p99}");
        assert_eq!(mixture_quantile(&[], 0.5), None);

        fn a_quantile(f: f64) -> f64 {
            // a's CDF is 0.5 at 20 and 0.9 at 30, linear between.
            20.0 + (f - 0.5) / 0.4 * 10.0
        }
    }

    #[test]
    fn ratios_are_rust_over_peer() {
        let mut rust = Peer::new("rust", "", "");
        rust.latency_us = Some(PeerLatency {
            p50: 200.0,
            p99: 400.0,
            p999: None,
            max: 900.0,
        });
        let mut udp = Peer::new("udp", "", "");
        udp.latency_us = Some(PeerLatency {
            p50: 10.0,
            p99: 50.0,
            p999: None,
            max: 90.0,
        });
        let skipped = Peer::skipped("cyclone_ddsperf", "", "absent".into());
        let mut v = vec![rust, udp, skipped];
        ratios(&mut v);
        assert_eq!(
            (v[1].rust_over_p50, v[1].rust_over_p99),
            (Some(20.0), Some(8.0))
        );
        assert_eq!((v[2].rust_over_p50, v[0].rust_over_p50), (None, None));
    }
}
