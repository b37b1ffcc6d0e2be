//! The robots measurement's results: JSON (the `robots` key of the results file, merged into
//! it), the one-line summary per N, and the Markdown table of its README section.

use std::fmt::Write as _;
use std::path::Path;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context as _;
use serde::Serialize;

use crate::procs::{usage_since, ProcSample};
use crate::report::Machine;
use crate::stats::Latency;

/// Marker lines around the robots section of the README.
pub const BEGIN: &str =
    "<!-- bench:robots:begin (written by `bench --robots`; edits here are overwritten) -->";
/// End marker.
pub const END: &str = "<!-- bench:robots:end -->";

/// One robot of one N.
#[derive(Debug, Clone, Serialize)]
pub struct RobotResult {
    /// `/robotK`.
    pub namespace: String,
    /// Whether its sim applied a command of its active controller in time at all.
    pub closed: bool,
    /// The bench's first spawn → its loop closed, s.
    pub closed_after_start_s: Option<f64>,
    /// Its own sim's spawn → its loop closed, s.
    pub closed_after_own_spawn_s: Option<f64>,
    /// Window ticks.
    pub ticks: u64,
    /// Window ticks without a fresh command in time (held + fallback).
    pub stale: u64,
    /// Of which the fallback was applied.
    pub fallback: u64,
    /// Overruns in the window.
    pub overruns: u64,
    /// Whether two diagnostics samples bounded the window exactly (else the window starts a
    /// second after the loop closed and runs to the stop, and overruns are the whole run's).
    pub exact: bool,
    /// The sim's ticks over the whole run.
    pub total_ticks: u64,
}

/// The host's UDP traffic over one phase of a run (every process of the host's network
/// namespace counts, not only this run's: on a quiet host it is the run's).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct UdpPhase {
    /// Datagrams received + sent.
    pub datagrams: u64,
    /// … per second.
    pub per_s: f64,
    /// Datagrams dropped because a socket's receive buffer was full (`RcvbufErrors`).
    pub rcvbuf_drops: u64,
}

/// CPU, memory, threads and fds of the processes of one kind (sims or controllers).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct KindUsage {
    /// Processes measured.
    pub processes: usize,
    /// Mean CPU % per process (100 = one core).
    pub cpu_pct_mean: f64,
    /// The busiest process's CPU %.
    pub cpu_pct_max: f64,
    /// All of them together, CPU %.
    pub cpu_pct_total: f64,
    /// Largest VmRSS of one process, kB.
    pub rss_kb_max: u64,
    /// Most threads of one process.
    pub threads_max: u32,
    /// Fewest threads of one process.
    pub threads_min: u32,
    /// Most open fds (sockets included) of one process, mid-window.
    pub fds_max: usize,
}

fn r1(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}

impl KindUsage {
    /// From each process's samples (and fd counts) over the window from `from`.
    pub(crate) fn of(per_proc: &[Vec<ProcSample>], fds: &[usize], from: Instant) -> KindUsage {
        let usage: Vec<(f64, u64)> = per_proc
            .iter()
            .filter_map(|s| usage_since(s, from))
            .collect();
        let threads = per_proc
            .iter()
            .filter_map(|s| s.iter().map(|x| x.threads).max());
        let total: f64 = usage.iter().map(|u| u.0).sum();
        KindUsage {
            processes: usage.len(),
            cpu_pct_mean: if usage.is_empty() {
                0.0
            } else {
                r1(total / usage.len() as f64)
            },
            cpu_pct_max: r1(usage.iter().map(|u| u.0).fold(0.0, f64::max)),
            cpu_pct_total: r1(total),
            rss_kb_max: usage.iter().map(|u| u.1).max().unwrap_or(0),
            threads_max: threads.clone().max().unwrap_or(0),
            threads_min: threads.min().unwrap_or(0),
            fds_max: fds.iter().copied().max().unwrap_or(0),
        }
    }
}

/// N robots on one domain.
#[derive(Debug, Clone, Serialize)]
pub struct RobotsRun {
    /// Robots.
    pub n: u32,
    /// Processes started (3 per robot).
    pub processes: u32,
    /// `ROS_DOMAIN_ID`.
    pub domain: u16,
    /// Measured window, s.
    pub window_s: f64,
    /// Every robot closed its loop, 0 stale ticks and 0 overruns in the window.
    pub held: bool,
    /// First spawn → the last robot's loop closed, s (None: not all closed).
    pub discovery_s: Option<f64>,
    /// The slowest robot's own sim spawn → its loop closed, s.
    pub closed_after_s: Option<f64>,
    /// How long the bench waited for every sim's diagnostics to report its loop closed, s.
    pub discovery_wait_s: f64,
    /// CPU of all the run's processes from their start to the end of that wait, % of one core
    /// (the host has `machine.nproc` × 100).
    pub discovery_cpu_pct: f64,
    /// Seconds between two robots' starts (0: all at once).
    pub stagger_s: f64,
    /// Robots whose loop the diagnostics never showed closed within the timeout.
    pub unclosed: Vec<String>,
    /// Stale ticks of all robots in the window.
    pub stale: u64,
    /// Overruns of all robots in the window.
    pub overruns: u64,
    /// The worst robot's stale ticks.
    pub worst_stale: u64,
    /// The worst robot's overruns.
    pub worst_overruns: u64,
    /// State → command latency, every robot's in-time ticks pooled, µs.
    pub latency_us: Latency,
    /// The sims.
    pub sim: KindUsage,
    /// The controllers (active and standby alike).
    pub controller: KindUsage,
    /// The host's UDP traffic from the first spawn until every loop closed (or the timeout).
    pub host_udp_discovery: Option<UdpPhase>,
    /// … and over the window.
    pub host_udp_window: Option<UdpPhase>,
    /// Each robot.
    pub robots: Vec<RobotResult>,
    /// Child logs and latency CSVs.
    pub logs: String,
    /// Why it could not be measured, if so.
    pub error: Option<String>,
}

impl RobotsRun {
    /// A run that could not be measured.
    pub fn failed(n: u32, error: String) -> RobotsRun {
        RobotsRun {
            n,
            processes: 3 * n,
            domain: 0,
            window_s: 0.0,
            held: false,
            discovery_s: None,
            closed_after_s: None,
            discovery_wait_s: 0.0,
            discovery_cpu_pct: 0.0,
            stagger_s: 0.0,
            unclosed: Vec::new(),
            stale: 0,
            overruns: 0,
            worst_stale: 0,
            worst_overruns: 0,
            latency_us: crate::stats::latency(&mut Vec::new()),
            sim: KindUsage::default(),
            controller: KindUsage::default(),
            host_udp_discovery: None,
            host_udp_window: None,
            robots: Vec::new(),
            logs: String::new(),
            error: Some(error),
        }
    }

    /// Fill `held`, `discovery_s` and `closed_after_s` from the robots.
    pub fn derive(&mut self) {
        let all_closed = !self.robots.is_empty()
            && self.robots.len() == self.n as usize
            && self.robots.iter().all(|r| r.closed);
        let max = |f: fn(&RobotResult) -> Option<f64>| {
            all_closed
                .then(|| self.robots.iter().filter_map(f).fold(f64::NAN, f64::max))
                .filter(|x| x.is_finite())
        };
        self.discovery_s = max(|r| r.closed_after_start_s);
        self.closed_after_s = max(|r| r.closed_after_own_spawn_s);
        self.held = all_closed
            && self.unclosed.is_empty()
            && self.error.is_none()
            && self.robots.iter().all(|r| r.ticks > 0)
            && self.stale == 0
            && self.overruns == 0;
    }
}

/// Everything `bench --robots` writes (the `robots` key).
#[derive(Debug, Clone, Serialize)]
pub struct RobotsResults {
    /// `--quick` run.
    pub quick: bool,
    /// When it was written (Unix time, s).
    pub created_unix_s: u64,
    /// Wall time of the whole measurement, s.
    pub elapsed_s: f64,
    /// The host.
    pub machine: Machine,
    /// Control rate of every robot, Hz.
    pub rate_hz: f64,
    /// Window asked per N, s.
    pub window_s: f64,
    /// The counts asked for, in order.
    pub asked: Vec<u32>,
    /// Seconds between two robots' starts (0: all at once).
    pub stagger_s: f64,
    /// What each robot runs.
    pub robot: String,
    /// The largest N that held (None: not even the first).
    pub held_up_to: Option<u32>,
    /// The first N that did not hold, if one did not.
    pub first_failure: Option<u32>,
    /// One entry per N measured.
    pub runs: Vec<RobotsRun>,
}

impl RobotsResults {
    /// Before the first run.
    pub fn new(quick: bool, window_s: f64, asked: &[u32], machine: Machine) -> Self {
        RobotsResults {
            quick,
            created_unix_s: 0,
            elapsed_s: 0.0,
            machine,
            rate_hz: super::RATE_HZ,
            window_s,
            asked: asked.to_vec(),
            stagger_s: 0.0,
            robot: format!(
                "sim_node --mode realtime --rate-hz {} --active {} + controller_node --law {} (active) + --law {} (standby), in /robotK",
                super::RATE_HZ,
                super::ACTIVE,
                super::ACTIVE,
                super::STANDBY
            ),
            held_up_to: None,
            first_failure: None,
            runs: Vec::new(),
        }
    }

    /// After the last run.
    pub fn finish(&mut self, elapsed_s: f64) {
        self.created_unix_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        self.elapsed_s = r1(elapsed_s);
        self.machine.loadavg_end = crate::report::loadavg();
        self.first_failure = self.runs.iter().find(|r| !r.held).map(|r| r.n);
        self.held_up_to = self.runs.iter().take_while(|r| r.held).map(|r| r.n).max();
    }
}

fn opt_s(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_owned(), |x| format!("{x:.2} s"))
}

/// One line per N for the console.
pub fn line(r: &RobotsRun) -> String {
    if let Some(e) = &r.error {
        return format!("{} robots: FAILED to run: {e}", r.n);
    }
    format!(
        "{} robots: {}; loops closed after {}{}; stale {} (worst robot {}), overruns {} (worst {}); \
         p99 {:.0} µs; sim CPU {:.1}% mean / {:.1}% max, controller {:.1}% mean; threads sim {} ctl {}",
        r.n,
        if r.held { "held" } else { "NOT held" },
        opt_s(r.discovery_s),
        if r.unclosed.is_empty() {
            String::new()
        } else {
            format!(" (never closed: {})", r.unclosed.join(", "))
        },
        r.stale,
        r.worst_stale,
        r.overruns,
        r.worst_overruns,
        r.latency_us.p99,
        r.sim.cpu_pct_mean,
        r.sim.cpu_pct_max,
        r.controller.cpu_pct_mean,
        r.sim.threads_max,
        r.controller.threads_max,
    )
}

fn robots(n: u32) -> &'static str {
    if n == 1 {
        "robot"
    } else {
        "robots"
    }
}

/// The README section.
pub fn markdown(r: &RobotsResults) -> String {
    let mut s = String::new();
    let m = &r.machine;
    let _ = writeln!(
        s,
        "Run: `bench --robots {}{}{}` ({}), {:.0} s. Machine: {} × {}, Linux {}, load average {:.2} at start, {:.2} at end. Each robot: {}, {} Hz.\n",
        r.asked.iter().map(u32::to_string).collect::<Vec<_>>().join(","),
        if r.quick { " --quick" } else { "" },
        if r.stagger_s > 0.0 {
            format!(" --robots-stagger-s {}", r.stagger_s)
        } else {
            String::new()
        },
        if r.quick { "quick: short windows, indicative only" } else { "full" },
        r.elapsed_s,
        m.nproc,
        m.cpu_model,
        m.kernel,
        m.loadavg_start[0],
        m.loadavg_end[0],
        r.robot,
        r.rate_hz,
    );
    let _ = writeln!(
        s,
        "| robots | held | loops closed after (CPU meanwhile) | stale (worst robot) | overruns (worst) | latency p50 / p99 / max µs | sim CPU mean / max | controller CPU mean / max | all CPU | RSS max sim / ctl | threads sim / ctl | fds sim / ctl | host UDP datagrams (drops): discovery, per s in the window | window |"
    );
    let _ = writeln!(
        s,
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for run in &r.runs {
        if let Some(e) = &run.error {
            let _ = writeln!(
                s,
                "| {} | **no** (did not run: {}) | | | | | | | | | | | | |",
                run.n,
                e.lines().next().unwrap_or("").replace('|', "\\|")
            );
            continue;
        }
        let udp = |v: Option<UdpPhase>, total: bool| {
            v.map_or_else(
                || "—".to_owned(),
                |p| {
                    format!(
                        "{:.0} ({})",
                        if total { p.datagrams as f64 } else { p.per_s },
                        p.rcvbuf_drops
                    )
                },
            )
        };
        let _ = writeln!(
            s,
            "| {} | {} | {}{} ({:.0}%) | {} ({}) | {} ({}) | {:.0} / {:.0} / {:.0} | {:.1}% / {:.1}% | {:.1}% / {:.1}% | {:.0}% | {:.1} / {:.1} MB | {} / {} | {} / {} | {}, {} | {:.1} s |",
            run.n,
            if run.held { "yes" } else { "**no**" },
            opt_s(run.discovery_s),
            if run.unclosed.is_empty() {
                String::new()
            } else {
                format!(" ({} never)", run.unclosed.len())
            },
            run.discovery_cpu_pct,
            run.stale,
            run.worst_stale,
            run.overruns,
            run.worst_overruns,
            run.latency_us.p50,
            run.latency_us.p99,
            run.latency_us.max,
            run.sim.cpu_pct_mean,
            run.sim.cpu_pct_max,
            run.controller.cpu_pct_mean,
            run.controller.cpu_pct_max,
            run.sim.cpu_pct_total + run.controller.cpu_pct_total,
            run.sim.rss_kb_max as f64 / 1024.0,
            run.controller.rss_kb_max as f64 / 1024.0,
            run.sim.threads_max,
            run.controller.threads_max,
            run.sim.fds_max,
            run.controller.fds_max,
            udp(run.host_udp_discovery, true),
            udp(run.host_udp_window, false),
            run.window_s,
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "Held (0 stale, 0 overruns, every loop closed): **{}**{}.\n",
        r.held_up_to
            .map_or_else(|| "none".to_owned(), |n| format!("up to {n} {}", robots(n))),
        r.first_failure
            .map_or_else(String::new, |n| format!("; {n} {} did not hold", robots(n))),
    );
    s
}

/// The JSON object in `path`: `None` if there is no file, an error if it is not a JSON object
/// (so a measurement never overwrites a file it cannot merge into).
pub fn read_json_object(
    path: &Path,
) -> anyhow::Result<Option<serde_json::Map<String, serde_json::Value>>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    match serde_json::from_str(&text) {
        Ok(serde_json::Value::Object(o)) => Ok(Some(o)),
        Ok(_) => anyhow::bail!(
            "{} is not a JSON object: not overwriting it",
            path.display()
        ),
        Err(e) => Err(e).with_context(|| {
            format!(
                "{} is not valid JSON: not overwriting it (pass another --out)",
                path.display()
            )
        }),
    }
}

/// Set `key` of the JSON object in `path` to `value`, keeping the other keys (a new file holds
/// only `key`).
pub fn write_json_key(path: &Path, key: &str, value: &serde_json::Value) -> anyhow::Result<()> {
    let mut obj = read_json_object(path)?.unwrap_or_default();
    obj.insert(key.to_owned(), value.clone());
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    }
    let json = serde_json::to_string_pretty(&serde_json::Value::Object(obj))?;
    std::fs::write(path, json + "\n").with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(k: u32, stale: u64, closed: bool) -> RobotResult {
        RobotResult {
            namespace: format!("/robot{k}"),
            closed,
            closed_after_start_s: closed.then_some(0.5 * f64::from(k)),
            closed_after_own_spawn_s: closed.then_some(0.4),
            ticks: 150,
            stale,
            fallback: 0,
            overruns: 0,
            exact: true,
            total_ticks: 200,
        }
    }

    fn run_of(robots: Vec<RobotResult>) -> RobotsRun {
        let mut r = RobotsRun::failed(robots.len() as u32, String::new());
        r.error = None;
        r.stale = robots.iter().map(|x| x.stale).sum();
        r.robots = robots;
        r.derive();
        r
    }

    #[test]
    fn n_holds_only_with_every_loop_closed_and_nothing_stale() {
        let ok = run_of(vec![robot(1, 0, true), robot(2, 0, true)]);
        assert!(ok.held);
        assert_eq!(ok.discovery_s, Some(1.0));
        assert_eq!(ok.closed_after_s, Some(0.4));
        let stale = run_of(vec![robot(1, 0, true), robot(2, 3, true)]);
        assert!(!stale.held);
        let open = run_of(vec![robot(1, 0, true), robot(2, 0, false)]);
        assert!(!open.held);
        assert_eq!(open.discovery_s, None);
        let mut missing = run_of(vec![robot(1, 0, true)]);
        missing.n = 2;
        missing.derive();
        assert!(!missing.held, "a robot without results does not hold");
        assert!(!RobotsRun::failed(4, "x".into()).held);
    }

    #[test]
    fn the_first_failure_ends_what_held() {
        let mut r = RobotsResults::new(true, 5.0, &[1, 2, 4], Machine::read());
        r.runs = vec![
            run_of(vec![robot(1, 0, true)]),
            run_of(vec![robot(1, 0, true), robot(2, 1, true)]),
        ];
        r.finish(1.0);
        assert_eq!((r.held_up_to, r.first_failure), (Some(1), Some(2)));
        let md = markdown(&r);
        assert!(md.contains("| robots | held |"), "{md}");
        assert!(md.contains("**up to 1 robot**;"), "{md}");
        assert!(md.contains("2 robots did not hold"), "{md}");
        assert_eq!(md.matches("\n| 1 | yes |").count(), 1, "{md}");
        assert_eq!(md.matches("\n| 2 | **no** |").count(), 1, "{md}");
    }

    #[test]
    fn the_robots_key_is_merged_into_the_results_file() {
        let dir = std::env::temp_dir().join(format!("bench_robots_json_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("results.json");
        write_json_key(&path, "robots", &serde_json::json!({"a": 1})).unwrap();
        assert_eq!(read_json_object(&path).unwrap().unwrap()["robots"]["a"], 1);
        std::fs::write(&path, r#"{"rust": [1, 2], "robots": {"old": true}}"#).unwrap();
        write_json_key(&path, "robots", &serde_json::json!({"new": true})).unwrap();
        let o = read_json_object(&path).unwrap().unwrap();
        assert_eq!(o["rust"], serde_json::json!([1, 2]));
        assert_eq!(o["robots"], serde_json::json!({"new": true}));
        assert_eq!(
            super::super::kept_from(&path),
            Some(serde_json::json!({"new": true}))
        );
        // A file that is not a JSON object is never overwritten.
        std::fs::write(&path, "not json").unwrap();
        assert!(write_json_key(&path, "robots", &serde_json::json!(1)).is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "not json");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
