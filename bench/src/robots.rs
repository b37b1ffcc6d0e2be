//! `bench --robots 1,2,4,…`: how many robots this host holds on one domain.
//!
//! For each N of the list, on a fresh `ROS_DOMAIN_ID`: N robots in `/robot1 … /robotN`, each
//! an active `controller_node --law lqr`, a standby `controller_node --law gains` and a
//! `sim_node --mode realtime --rate-hz 30 --active lqr`, every one started with
//! `--ros-args -r __ns:=/robotK` (the sim also `-r /clock:=/robotK/clock`), as
//! `launch_scripts/launch.sh --robots N` starts them. Then:
//!
//! 1. **Discovery**: the bench's `/diagnostics` listener waits until every sim reports applied
//!    commands of its active controller (timeout [`discovery_timeout`]). Afterwards each robot's
//!    *loop closed* instant is exact: the sim's "up" log line plus its first in-time command's
//!    tick / rate (the latency CSV); `discovery_s` is from the first spawn to the last robot's.
//! 2. **Window** ([`WINDOW_QUICK_S`] / [`WINDOW_FULL_S`], or `--segment-s`, per robot; the
//!    bench measures two diagnostics periods longer), after a settle second: `/proc` of every
//!    process sampled every [`SAMPLE_MS`] ms (CPU, RSS, threads; open fds once, mid-window),
//!    the host's UDP datagram counters at both ends.
//! 3. **Stop**: the sims first (SIGINT: each prints its totals), then the controllers. Per
//!    robot the window starts at its sim's first diagnostics sample after the window began and
//!    ends at its first sample a window of ticks later (both before the stop): stale ticks
//!    (held + fallback) and latency from the CSV rows between those ticks, overruns from the
//!    difference of the two samples.
//!
//! N **held** when every robot closed its loop and had 0 stale ticks and 0 overruns in the
//! window. The run stops at the first N that did not hold (unless `--robots-all`). Results go
//! into the `robots` key of the JSON (the rest of the file is kept) and the README section
//! between [`BEGIN`] and [`END`].
//!
//! Robustness for large N: all children are spawned from the main thread (their parent-death
//! signal), each in its own process group; [`Fleet`]'s drop stops them all at once (SIGINT to
//! every group, one shared grace period, then SIGKILL), on success, error and Ctrl-C alike.
//! Domains stay at or below [`MAX_DOMAIN`] so that 3N + 1 participants' ports stay below the
//! Linux ephemeral range.

pub mod report;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context as _;

use crate::cli::{self, Cli};
use crate::dds::Env;
use crate::diag::{DiagListener, DiagSample};
use crate::logs::{self, Source};
use crate::procs::{self, check_interrupted, sample_proc, sleep_checked, Child, ProcSample, Sched};
pub use report::{KindUsage, RobotResult, RobotsResults, RobotsRun, UdpPhase, BEGIN, END};

/// The robot counts of `--only robots` without `--robots`.
pub const DEFAULT_COUNTS: [u32; 6] = [1, 2, 4, 8, 16, 32];
/// The largest N: 3 participants per robot and the bench's listener within RustDDS's 120
/// participant ids per domain and host.
pub const MAX_ROBOTS: u32 = 39;
/// Highest domain id used: RTPS ports are `7400 + 250·domain + 10 + 2·participant (+1)`, and
/// with 120 participants domain 90 still stays below 32768, where Linux's ephemeral ports begin.
pub const MAX_DOMAIN: u16 = 90;
// 3 participants per robot and the bench's listener fit RustDDS's 120 ids per domain, and the
// highest unicast port of the highest domain stays below the ephemeral range.
const _: () = assert!(3 * MAX_ROBOTS < 120);
const _: () = assert!(7400 + 250 * (MAX_DOMAIN as u32) + 10 + 2 * 119 + 1 < 32_768);

/// Control rate of every robot, Hz.
pub const RATE_HZ: f64 = 30.0;
/// The controller in charge of each robot, and its hot standby.
pub const ACTIVE: &str = "lqr";
/// See [`ACTIVE`].
pub const STANDBY: &str = "gains";
/// Measured window of a full run, s.
pub const WINDOW_FULL_S: f64 = 60.0;
/// Measured window of a `--quick` run, s.
pub const WINDOW_QUICK_S: f64 = 5.0;
/// Between all loops closed and the window's start, s.
pub const SETTLE_S: f64 = 1.0;
/// `/proc` sampling period over the window, ms.
pub const SAMPLE_MS: u64 = 250;

/// How long N robots may take to close every loop: 30 s, plus 2 s per robot.
pub fn discovery_timeout(n: u32) -> Duration {
    Duration::from_secs(30 + 2 * u64::from(n))
}

/// One robot's processes.
struct Robot {
    namespace: String,
    /// Diagnostics name of its sim (`robot3/sim`).
    sim_name: String,
    sim: Child,
    controllers: Vec<Child>,
    csv: PathBuf,
    spawned: SystemTime,
}

/// All the robots of one N; dropping it stops every child at once.
struct Fleet {
    robots: Vec<Robot>,
}

impl Fleet {
    fn children(&mut self) -> impl Iterator<Item = &mut Child> {
        self.robots
            .iter_mut()
            .flat_map(|r| std::iter::once(&mut r.sim).chain(r.controllers.iter_mut()))
    }

    /// SIGINT to every group in `which`, one shared grace period, then SIGKILL to the rest.
    fn stop_all<'a>(which: impl Iterator<Item = &'a mut Child>, grace: Duration) {
        let mut v: Vec<&mut Child> = which.collect();
        for c in v.iter_mut() {
            c.signal("INT");
        }
        let end = Instant::now() + grace;
        while Instant::now() < end && v.iter_mut().any(|c| c.alive()) {
            std::thread::sleep(Duration::from_millis(20));
        }
        for c in v.iter_mut() {
            c.signal("KILL");
        }
        for c in v.iter_mut() {
            c.wait_timeout(Duration::from_secs(2));
        }
    }

    /// The sims first (each prints its totals), so no controller goes missing in a window.
    fn stop_sims(&mut self) {
        Fleet::stop_all(
            self.robots.iter_mut().map(|r| &mut r.sim),
            Duration::from_secs(5),
        );
    }
}

impl Drop for Fleet {
    fn drop(&mut self) {
        Fleet::stop_all(self.children(), Duration::from_secs(3));
    }
}

/// Seconds since midnight UTC (the clock of the children's log lines).
fn day_s(t: SystemTime) -> f64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() % 86_400.0)
}

/// `b − a` for two times of day, across midnight.
fn day_diff(a: f64, b: f64) -> f64 {
    let d = b - a;
    if d < -43_200.0 {
        d + 86_400.0
    } else {
        d
    }
}

/// The host's UDP counters (`/proc/net/snmp`; the network namespace's, so every process on
/// the host counts, not only this run's): datagrams received + sent, and datagrams dropped
/// because a socket's receive buffer was full.
#[derive(Debug, Clone, Copy)]
struct HostUdp {
    datagrams: u64,
    rcvbuf_errors: u64,
}

fn host_udp() -> Option<HostUdp> {
    let s = std::fs::read_to_string("/proc/net/snmp").ok()?;
    let mut udp = s.lines().filter(|l| l.starts_with("Udp:"));
    let (head, vals) = (udp.next()?, udp.next()?);
    let col = |name: &str| -> Option<u64> {
        let i = head.split_whitespace().position(|h| h == name)?;
        vals.split_whitespace().nth(i)?.parse().ok()
    };
    Some(HostUdp {
        datagrams: col("InDatagrams")? + col("OutDatagrams")?,
        rcvbuf_errors: col("RcvbufErrors")?,
    })
}

/// The host's UDP traffic between two readings `dt_s` apart.
fn udp_phase(a: Option<HostUdp>, b: Option<HostUdp>, dt_s: f64) -> Option<UdpPhase> {
    let (a, b) = (a?, b?);
    let datagrams = b.datagrams.saturating_sub(a.datagrams);
    Some(UdpPhase {
        datagrams,
        per_s: (datagrams as f64 / dt_s.max(1e-3)).round(),
        rcvbuf_drops: b.rcvbuf_errors.saturating_sub(a.rcvbuf_errors),
    })
}

fn spawn_robot(env: &Env, domain: u16, dir: &Path, k: u32, sched: Sched) -> anyhow::Result<Robot> {
    let ns = format!("/robot{k}");
    let tag = format!("robot{k}");
    let child_env = env.child_env(domain);
    let scenario = env.scenario.name().to_owned();
    let rate = RATE_HZ.to_string();
    let ros = |extra: &[String]| -> Vec<String> {
        let mut v = vec![
            "--ros-args".to_owned(),
            "-r".to_owned(),
            format!("__ns:={ns}"),
        ];
        v.extend_from_slice(extra);
        v
    };
    let mut controllers = Vec::with_capacity(2);
    for law in [ACTIVE, STANDBY] {
        let mut args: Vec<String> = ["--law", law, "--rate-hz", &rate, "--scenario", &scenario]
            .map(String::from)
            .to_vec();
        args.extend(ros(&[]));
        controllers.push(Child::spawn(
            &format!("{tag}-{law}"),
            &env.bin_dir.join("controller_node"),
            &args,
            &child_env,
            dir,
            sched,
        )?);
    }
    let csv = dir.join(format!("{tag}-latency.csv"));
    // Ends by itself long after the window, should the bench lose track of it.
    let duration_s = 3600.0;
    let mut args: Vec<String> = [
        "--mode",
        "realtime",
        "--rate-hz",
        &rate,
        "--active",
        ACTIVE,
        "--scenario",
        &scenario,
        "--duration",
        &duration_s.to_string(),
        "--latency-log",
        &csv.display().to_string(),
    ]
    .map(String::from)
    .to_vec();
    if let Some(slack) = sched.timer_slack_ns {
        args.extend(["--timer-slack-ns".to_owned(), slack.to_string()]);
    }
    args.extend(ros(&["-r".to_owned(), format!("/clock:={ns}/clock")]));
    let spawned = SystemTime::now();
    let sim = Child::spawn(
        &format!("{tag}-sim"),
        &env.bin_dir.join("sim_node"),
        &args,
        &child_env,
        dir,
        sched,
    )?;
    Ok(Robot {
        sim_name: format!("{tag}/sim"),
        namespace: ns,
        sim,
        controllers,
        csv,
        spawned,
    })
}

/// Fail if a child of the fleet has exited.
fn check_alive(fleet: &mut Fleet) -> anyhow::Result<()> {
    for c in fleet.children() {
        if let Some(s) = c.try_status() {
            anyhow::bail!("{} exited ({s}):\n{}", c.name, c.tail(15));
        }
    }
    Ok(())
}

/// Per-process samples over the window, by node kind.
#[derive(Default)]
struct Samples {
    sim: Vec<Vec<ProcSample>>,
    controller: Vec<Vec<ProcSample>>,
    sim_fds: Vec<usize>,
    controller_fds: Vec<usize>,
}

/// Measure N robots (see the module docs). An error is a failure to run at all (a child that
/// dies, Ctrl-C); robots that do not close their loop in time are a result that did not hold.
/// `stagger_s` apart: the robots' starts (0: all at once, as `launch.sh --robots` starts them).
pub fn run_n(env: &mut Env, n: u32, window_s: f64, stagger_s: f64) -> anyhow::Result<RobotsRun> {
    let (domain, dir) = env.next(&format!("robots-{n}"));
    let domain = 1 + (domain - 1) % MAX_DOMAIN;
    let diag = DiagListener::start(domain)?;
    let udp0 = host_udp();
    let t0 = SystemTime::now();
    let t0_instant = Instant::now();
    let mut fleet = Fleet {
        robots: Vec::with_capacity(n as usize),
    };
    for k in 1..=n {
        check_interrupted()?;
        if k > 1 && stagger_s > 0.0 {
            sleep_checked(Duration::from_secs_f64(stagger_s))?;
        }
        fleet
            .robots
            .push(spawn_robot(env, domain, &dir, k, env.sched)?);
    }

    // 1. Every loop closed, as the sims' diagnostics say.
    let timeout = discovery_timeout(n) + Duration::from_secs_f64(stagger_s * f64::from(n));
    let closed_by_diag = |samples: &[DiagSample], r: &Robot| {
        samples.iter().any(|s| s.sim == r.sim_name && s.applied > 0)
    };
    let mut unclosed: Vec<String>;
    loop {
        check_interrupted()?;
        check_alive(&mut fleet)?;
        let snap = diag.snapshot();
        unclosed = fleet
            .robots
            .iter()
            .filter(|r| !closed_by_diag(&snap, r))
            .map(|r| r.namespace.clone())
            .collect();
        if unclosed.is_empty() || t0_instant.elapsed() > timeout {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let discovery_wait_s = t0_instant.elapsed().as_secs_f64();
    let udp1 = host_udp();
    // CPU of every process from its start to here: what discovery cost.
    let discovery_cpu_ticks: u64 = fleet
        .children()
        .filter_map(|c| sample_proc(c.pid()))
        .map(|p| p.cpu_ticks)
        .sum();

    // 2. The window (also when some loops never closed: their numbers say how it went).
    sleep_checked(Duration::from_secs_f64(SETTLE_S))?;
    let window_from = Instant::now();
    let udp2 = host_udp();
    let mut samples = Samples {
        sim: vec![Vec::new(); n as usize],
        controller: vec![Vec::new(); 2 * n as usize],
        ..Samples::default()
    };
    let mut fds_taken = false;
    // Two diagnostics periods longer: each robot's window starts at its sim's first sample
    // after `window_from`, up to a second later, and ends at its first sample `window_s` of
    // ticks after that, up to a second later again; so it lasts `window_s` and ends before
    // the stop (see `robot_result`).
    let window = Duration::from_secs_f64(window_s + 2.0);
    while window_from.elapsed() < window {
        check_interrupted()?;
        check_alive(&mut fleet)?;
        for (i, r) in fleet.robots.iter().enumerate() {
            samples.sim[i].extend(sample_proc(r.sim.pid()));
            for (j, c) in r.controllers.iter().enumerate() {
                samples.controller[2 * i + j].extend(sample_proc(c.pid()));
            }
        }
        if !fds_taken && window_from.elapsed() >= window / 2 {
            fds_taken = true;
            for r in &fleet.robots {
                samples.sim_fds.extend(procs::open_fds(r.sim.pid()));
                for c in &r.controllers {
                    samples.controller_fds.extend(procs::open_fds(c.pid()));
                }
            }
        }
        std::thread::sleep(Duration::from_millis(SAMPLE_MS));
    }
    let window_end = Instant::now();
    let udp3 = host_udp();

    // 3. Stop the sims (their totals), then read every robot's numbers.
    fleet.stop_sims();
    let diag_samples = diag.finish().unwrap_or_else(|e| {
        eprintln!("bench: warning: diagnostics listener on domain {domain}: {e:#}");
        Vec::new()
    });
    let mut per_robot = Vec::with_capacity(n as usize);
    let mut latencies: Vec<u32> = Vec::new();
    for r in &fleet.robots {
        let (res, lat) = robot_result(r, &diag_samples, (window_from, window_end), window_s, t0);
        latencies.extend(lat);
        per_robot.push(res);
    }
    drop(fleet);

    let window_len = window_end.duration_since(window_from).as_secs_f64();
    let mut run = RobotsRun {
        n,
        processes: 3 * n,
        domain,
        // The shortest window of a robot whose loop closed.
        window_s: (per_robot
            .iter()
            .filter(|r| r.closed)
            .map(|r| r.ticks as f64 / RATE_HZ)
            .fold(window_len, f64::min)
            * 10.0)
            .round()
            / 10.0,
        held: false,
        discovery_s: None,
        closed_after_s: None,
        discovery_wait_s: (discovery_wait_s * 100.0).round() / 100.0,
        discovery_cpu_pct: (discovery_cpu_ticks as f64
            / procs::clk_tck()
            / discovery_wait_s.max(1e-3)
            * 100.0)
            .round(),
        stagger_s,
        unclosed,
        stale: per_robot.iter().map(|r| r.stale).sum(),
        overruns: per_robot.iter().map(|r| r.overruns).sum(),
        worst_stale: per_robot.iter().map(|r| r.stale).max().unwrap_or(0),
        worst_overruns: per_robot.iter().map(|r| r.overruns).max().unwrap_or(0),
        latency_us: crate::stats::latency(&mut latencies),
        sim: KindUsage::of(&samples.sim, &samples.sim_fds, window_from),
        controller: KindUsage::of(&samples.controller, &samples.controller_fds, window_from),
        host_udp_discovery: udp_phase(udp0, udp1, discovery_wait_s),
        host_udp_window: udp_phase(udp2, udp3, window_len),
        robots: per_robot,
        logs: dir.display().to_string(),
        error: None,
    };
    run.derive();
    Ok(run)
}

/// One robot's numbers, and its window's latencies (µs).
fn robot_result(
    r: &Robot,
    diag: &[DiagSample],
    (window_from, window_end): (Instant, Instant),
    window_s: f64,
    t0: SystemTime,
) -> (RobotResult, Vec<u32>) {
    let log = r.sim.output();
    let totals = logs::totals(&log);
    let ticks = logs::read_csv(&r.csv).unwrap_or_default();
    let first_active = ticks
        .iter()
        .find(|t| t.source == Source::Active)
        .map(|t| t.tick);
    // Loop closed: the sim's "up" line (tick 0 follows it) plus the first in-time command's tick.
    let closed_at = logs::time_of(&log, "') up: ")
        .zip(first_active)
        .map(|(up, k)| up + k as f64 / RATE_HZ);
    let round = |x: f64| (x * 1000.0).round() / 1000.0;
    let window_ticks = (window_s * RATE_HZ).round() as u64;
    let (baseline, end) =
        window_samples(diag, &r.sim_name, (window_from, window_end), window_ticks);
    let mut res = RobotResult {
        namespace: r.namespace.clone(),
        closed: first_active.is_some(),
        closed_after_start_s: closed_at.map(|c| round(day_diff(day_s(t0), c))),
        closed_after_own_spawn_s: closed_at.map(|c| round(day_diff(day_s(r.spawned), c))),
        ticks: 0,
        stale: 0,
        fallback: 0,
        overruns: 0,
        exact: end.is_some(),
        total_ticks: totals.map_or(0, |t| t.ticks),
    };
    let mut lat = Vec::new();
    let Some(start_tick) = baseline.map(|b| b.ticks).or_else(|| {
        // No diagnostics sample in the window: from a second after the loop closed.
        first_active.map(|k| k + RATE_HZ as u64)
    }) else {
        // The loop never closed: the whole run is stale.
        res.stale = ticks.iter().filter(|t| t.source != Source::Active).count() as u64;
        res.ticks = ticks.len() as u64;
        res.overruns = totals.map_or(0, |t| t.overruns);
        return (res, lat);
    };
    let end_tick = end.map_or(u64::MAX, |e| e.ticks);
    for t in ticks
        .iter()
        .filter(|t| t.tick >= start_tick && t.tick < end_tick)
    {
        res.ticks += 1;
        match t.source {
            Source::Active => lat.extend(t.latency_us),
            Source::Held => res.stale += 1,
            Source::Fallback => {
                res.stale += 1;
                res.fallback += 1;
            }
        }
    }
    res.overruns = match (totals, baseline) {
        (_, Some(b)) if end.is_some() => end.map_or(0, |e| e.overruns.saturating_sub(b.overruns)),
        (Some(t), Some(b)) => t.overruns.saturating_sub(b.overruns),
        (Some(t), None) => t.overruns,
        (None, _) => 0,
    };
    (res, lat)
}

/// The diagnostics samples of `sim` that bound its window, in its own ticks: its first sample
/// in `[from, end)` and its first one `window_ticks` later (else its last one before `end`).
/// `end` is the stop: ticks after it are left out, since then 3N participants leave the domain
/// at once, which is not the load of robots running side by side.
fn window_samples<'a>(
    diag: &'a [DiagSample],
    sim: &str,
    (from, end): (Instant, Instant),
    window_ticks: u64,
) -> (Option<&'a DiagSample>, Option<&'a DiagSample>) {
    let own = || diag.iter().filter(|d| d.sim == sim && d.at < end);
    let first = own().find(|d| d.at >= from);
    let last = first.and_then(|b| {
        own()
            .find(|d| d.ticks >= b.ticks + window_ticks)
            .or_else(|| own().rfind(|d| d.ticks > b.ticks))
    });
    (first, last)
}

/// The robots measurement as `cli` asks (`counts` from [`Cli::robot_counts`]).
pub fn run(cli: &Cli, counts: &[u32]) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let out = cli.out_path();
    let readme = cli.readme_path();
    // Refuse before measuring if the JSON could not be merged into.
    report::read_json_object(&out)?;
    let log_dir = cli.log_dir_path();
    let sched = Sched {
        rt_prio: cli.rt_prio,
        timer_slack_ns: cli.timer_slack_ns,
    };
    let mut env = Env::new(
        cli::bin_dir(cli),
        PathBuf::new(),
        PathBuf::new(),
        log_dir.clone(),
        sched,
    )?;
    env.scenario = cli.scenario;
    let window_s = cli.segment_s.unwrap_or(if cli.quick {
        WINDOW_QUICK_S
    } else {
        WINDOW_FULL_S
    });
    let stagger_s = cli.robots_stagger_s;
    if !(stagger_s.is_finite() && (0.0..=10.0).contains(&stagger_s)) {
        anyhow::bail!("--robots-stagger-s must be 0..=10 s, got {stagger_s}");
    }
    let machine = crate::report::Machine::read();
    eprintln!(
        "bench: robots {counts:?} at {RATE_HZ} Hz, {window_s} s windows, on {} × {} (load {:.2}); logs in {}",
        machine.nproc,
        machine.cpu_model,
        machine.loadavg_start[0],
        log_dir.display()
    );
    let mut results = RobotsResults::new(cli.quick, window_s, counts, machine);
    results.stagger_s = stagger_s;
    for &n in counts {
        eprintln!("bench: robots: {n} robot(s), {} processes …", 3 * n);
        let run = match run_n(&mut env, n, window_s, stagger_s) {
            Ok(r) => r,
            Err(e) => {
                check_interrupted()?;
                RobotsRun::failed(n, format!("{e:#}"))
            }
        };
        eprintln!("bench: robots: {}", report::line(&run));
        let held = run.held;
        results.runs.push(run);
        if !held && !cli.robots_all {
            break;
        }
    }
    results.finish(t0.elapsed().as_secs_f64());
    report::write_json_key(&out, "robots", &serde_json::to_value(&results)?)
        .with_context(|| format!("writing {}", out.display()))?;
    let md = report::markdown(&results);
    if let Some(readme) = &readme {
        crate::report::write_section(readme, BEGIN, END, &md)?;
    }
    println!("{md}");
    eprintln!(
        "bench: wrote the robots key of {}",
        crate::report::wrote(&out, readme.as_deref(), t0)
    );
    Ok(())
}

/// The `robots` key of an existing results file, to keep when the rest is rewritten.
pub fn kept_from(out: &Path) -> Option<serde_json::Value> {
    report::read_json_object(out)
        .ok()
        .flatten()
        .and_then(|mut o| o.remove("robots"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_of_day_subtract_across_midnight() {
        assert_eq!(day_diff(10.0, 12.5), 2.5);
        assert_eq!(day_diff(86_399.0, 1.0), 2.0);
        assert_eq!(day_diff(5.0, 4.0), -1.0);
        let t = UNIX_EPOCH + Duration::from_secs(3 * 86_400 + 3_600);
        assert_eq!(day_s(t), 3_600.0);
    }

    #[test]
    fn a_window_is_bounded_by_its_own_samples_before_the_stop() {
        let t0 = Instant::now();
        let sample = |sim: &str, s: u64, ticks: u64| DiagSample {
            at: t0 + Duration::from_secs(s),
            sim: sim.into(),
            applied: 1,
            ticks,
            overruns: s,
            stale: 0,
            fallback: 0,
        };
        // One sample a second at 30 Hz; another robot's samples interleaved.
        let diag: Vec<DiagSample> = (0..10)
            .flat_map(|s| [sample("robot1/sim", s, 30 * s), sample("robot2/sim", s, 5)])
            .collect();
        let at = |s| t0 + Duration::from_secs(s);
        let ticks = |(a, b): (Option<&DiagSample>, Option<&DiagSample>)| {
            (a.map(|d| d.ticks), b.map(|d| d.ticks))
        };
        // From the first sample at or after the start to the first one 90 ticks later.
        let w = window_samples(&diag, "robot1/sim", (at(2), at(9)), 90);
        assert_eq!(ticks(w), (Some(60), Some(150)));
        // A window that does not fit before the stop ends at the last sample before it.
        let w = window_samples(&diag, "robot1/sim", (at(2), at(6)), 150);
        assert_eq!(ticks(w), (Some(60), Some(150)));
        // No sample after the start: no window; one sample only: no end.
        assert_eq!(
            ticks(window_samples(&diag, "robot1/sim", (at(20), at(30)), 30)),
            (None, None)
        );
        assert_eq!(
            ticks(window_samples(&diag, "robot1/sim", (at(9), at(30)), 30)),
            (Some(270), None)
        );
        assert_eq!(
            ticks(window_samples(&diag, "robot3/sim", (at(0), at(9)), 30)),
            (None, None)
        );
    }

    #[test]
    fn the_default_counts_are_allowed() {
        assert!(DEFAULT_COUNTS.iter().all(|n| (1..=MAX_ROBOTS).contains(n)));
    }

    #[test]
    fn the_host_udp_counters_are_read() {
        let a = host_udp().expect("/proc/net/snmp has a Udp line");
        let p = udp_phase(Some(a), host_udp(), 1.0).unwrap();
        assert!(p.per_s >= 0.0 && p.datagrams == p.per_s as u64);
    }
}
