//! The results: JSON schema (serde structs), per-rate aggregation of segments, target checks,
//! the Markdown table (printed and written into the README between markers).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;
use serde::Serialize;

use crate::dds::{Lockstep, Segment};
use crate::inproc::OdeCost;
use crate::stats::{self, Jitter, Latency};

/// Marker lines around the generated section of the README.
pub const BEGIN: &str =
    "<!-- bench:results:begin (written by `bench`; edits here are overwritten) -->";
/// End marker.
pub const END: &str = "<!-- bench:results:end -->";

/// CPU and memory of one process over a measured window.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Usage {
    /// CPU time / wall time × 100 (100 = one core busy).
    pub cpu_pct: f64,
    /// Largest VmRSS seen, kB.
    pub rss_kb: u64,
}

/// One controller at one rate, aggregated over its segments.
#[derive(Debug, Clone, Serialize)]
pub struct RateResult {
    /// "30hz", "1khz", "max" (the highest rate the Rust loop sustained).
    pub scenario: String,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// State publish → stamp-matched command received, over the ticks answered in time.
    pub latency_us: Latency,
    /// The same percentiles over *all* window ticks, a tick without a command in time counting
    /// as +∞ (`null`: the percentile is beyond the command deadline).
    pub latency_incl_missed_us: stats::Censored,
    /// Tick start after its fixed-grid time (real-time jitter), over all window ticks.
    pub lateness_us: Jitter,
    /// Ticks whose work ended after the next tick's grid time (the sim's own count, window).
    pub overruns: u64,
    /// Window ticks without a fresh command in time (`held + fallback`).
    pub stale: u64,
    /// Of which: the last command held.
    pub held: u64,
    /// Of which: the fallback applied (controller counted as lost).
    pub fallback: u64,
    /// Latency samples (window ticks answered in time).
    pub samples: u64,
    /// Window ticks.
    pub ticks: u64,
    /// Window length, s (ticks / rate).
    pub window_s: f64,
    /// `stale / ticks`.
    pub miss_fraction: f64,
    /// Alternating segments aggregated.
    pub segments: usize,
    /// Whether every segment had a diagnostics sample at its window start (else `overruns`
    /// includes the discovery warm-up).
    pub overruns_exact: bool,
    /// `overruns == 0 && stale == 0`.
    pub sustained: bool,
    /// sim_node over the window (time-weighted CPU, max RSS).
    pub sim_node: Option<Usage>,
    /// The controller process over the window.
    pub controller: Option<Usage>,
    /// Per-segment log directories (CSV + logs), for digging.
    pub logs: Vec<String>,
}

fn usage(segs: &[&Segment], f: impl Fn(&Segment) -> Option<(f64, u64)>) -> Option<Usage> {
    let mut wsum = 0.0;
    let mut w = 0.0;
    let mut rss = 0;
    for s in segs {
        if let Some((cpu, r)) = f(s) {
            let weight = s.window_ticks as f64;
            wsum += cpu * weight;
            w += weight;
            rss = rss.max(r);
        }
    }
    (w > 0.0).then(|| Usage {
        cpu_pct: (wsum / w * 10.0).round() / 10.0,
        rss_kb: rss,
    })
}

/// Aggregate the segments of one controller at one rate.
pub fn aggregate(scenario: &str, segs: &[&Segment]) -> Option<RateResult> {
    let first = segs.first()?;
    let mut lat: Vec<u32> = segs
        .iter()
        .flat_map(|s| s.latencies.iter().copied())
        .collect();
    let mut late: Vec<u32> = segs
        .iter()
        .flat_map(|s| s.lateness.iter().copied())
        .collect();
    let ticks: u64 = segs.iter().map(|s| s.window_ticks).sum();
    let held: u64 = segs.iter().map(|s| s.held).sum();
    let fallback: u64 = segs.iter().map(|s| s.fallback).sum();
    let overruns: u64 = segs.iter().map(|s| s.overruns).sum();
    let stale = held + fallback;
    Some(RateResult {
        scenario: scenario.to_owned(),
        rate_hz: first.rate_hz,
        samples: lat.len() as u64,
        latency_us: stats::latency(&mut lat),
        latency_incl_missed_us: stats::censored(&lat, stale),
        lateness_us: stats::jitter(&mut late),
        overruns,
        stale,
        held,
        fallback,
        ticks,
        window_s: (ticks as f64 / first.rate_hz * 100.0).round() / 100.0,
        miss_fraction: if ticks > 0 {
            (stale as f64 / ticks as f64 * 1e5).round() / 1e5
        } else {
            1.0
        },
        segments: segs.len(),
        overruns_exact: segs.iter().all(|s| s.overruns_exact),
        sustained: overruns == 0 && stale == 0 && ticks > 0,
        sim_node: usage(segs, |s| s.sim_usage),
        controller: usage(segs, |s| s.ctl_usage),
        logs: segs.iter().map(|s| s.dir.display().to_string()).collect(),
    })
}

/// The host.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// Logical CPUs.
    pub nproc: usize,
    /// `model name` from /proc/cpuinfo.
    pub cpu_model: String,
    /// Kernel release.
    pub kernel: String,
    /// /proc/loadavg (1, 5, 15 min) when the run started.
    pub loadavg_start: [f64; 3],
    /// … and when it ended.
    pub loadavg_end: [f64; 3],
}

/// /proc/loadavg.
pub fn loadavg() -> [f64; 3] {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut it = s.split_whitespace().map(|v| v.parse().unwrap_or(0.0));
    [
        it.next().unwrap_or(0.0),
        it.next().unwrap_or(0.0),
        it.next().unwrap_or(0.0),
    ]
}

impl Machine {
    /// Read the host description.
    pub fn read() -> Self {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        Machine {
            nproc: std::thread::available_parallelism().map_or(0, |n| n.get()),
            cpu_model: cpuinfo
                .lines()
                .find_map(|l| l.strip_prefix("model name"))
                .and_then(|l| l.split_once(':'))
                .map_or_else(|| "unknown".to_owned(), |(_, v)| v.trim().to_owned()),
            kernel: std::fs::read_to_string("/proc/sys/kernel/osrelease")
                .unwrap_or_default()
                .trim()
                .to_owned(),
            loadavg_start: loadavg(),
            loadavg_end: [0.0; 3],
        }
    }
}

/// One probe of the max-rate search.
#[derive(Debug, Clone, Serialize)]
pub struct Probe {
    /// Controller.
    pub controller: &'static str,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Window length, s.
    pub window_s: f64,
    /// Overruns in the window.
    pub overruns: u64,
    /// Stale ticks in the window.
    pub stale: u64,
    /// p99 latency, µs.
    pub p99_us: f64,
    /// 0 overruns and 0 stale.
    pub pass: bool,
}

/// Maximum sustained real-time rate.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MaxRate {
    /// Highest probed rate the Rust loop sustained (None: not even the lowest).
    pub rust: Option<f64>,
    /// Same with the rclpy controller.
    pub rclpy: Option<f64>,
    /// Whether the longer run at the Rust max (scenario "max") sustained it too.
    pub rust_confirmed: Option<bool>,
    /// Every probe, in order.
    pub probes: Vec<Probe>,
}

/// Lockstep throughput.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LockstepSummary {
    /// sim_node ↔ controller_node (Rust) over DDS, ticks/s.
    pub dds: Option<f64>,
    /// sim_node ↔ the rclpy controller over DDS, ticks/s.
    pub dds_rclpy: Option<f64>,
    /// The same loop in one thread without DDS (sim_core + control), ticks/s.
    pub in_process: Option<f64>,
    /// The DDS runs.
    pub runs: Vec<Lockstep>,
}

/// A performance target of the stack (README "Performance") and where this run stands.
#[derive(Debug, Clone, Serialize)]
pub struct Target {
    /// What.
    pub name: String,
    /// The goal, in words.
    pub goal: String,
    /// The measured value (None: not measured in this run).
    pub value: Option<f64>,
    /// Whether it is met.
    pub met: Option<bool>,
    /// Caveat.
    pub note: String,
}

/// Everything a run writes.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// Schema version of this file.
    pub schema: u32,
    /// `--quick` run.
    pub quick: bool,
    /// When it was written (Unix time, s).
    pub created_unix_s: u64,
    /// Wall time of the whole run, s.
    pub elapsed_s: f64,
    /// The host.
    pub machine: Machine,
    /// Durations, scheduling, paths.
    pub settings: serde_json::Value,
    /// Rust controller, one entry per rate.
    pub rust: Vec<RateResult>,
    /// rclpy controller, one entry per rate.
    pub rclpy: Vec<RateResult>,
    /// rclpy p99 / Rust p99 per scenario ("30hz", "1khz", "max").
    pub ratio_p99_rclpy_over_rust: BTreeMap<String, f64>,
    /// Maximum sustained real-time rate.
    pub max_sustained_rate_hz: MaxRate,
    /// Lockstep throughput.
    pub lockstep_ticks_per_s: LockstepSummary,
    /// ODE cost per control tick, by substeps ("1", "10", "33").
    pub ode_us_per_tick: BTreeMap<String, OdeCost>,
    /// RSS / CPU% per scenario ("30hz", "1khz") and controller.
    pub resources: BTreeMap<String, BTreeMap<String, serde_json::Value>>,
    /// The live view's delay (state on DDS → `viz` WebSocket frame), one entry per rate.
    pub viz: Vec<crate::viz::VizResult>,
    /// The 1 kHz round trip's peers measured in this run (`rust`, `cyclone_ddsperf`, `udp`,
    /// `rclpy`), each with Rust's ratio to it.
    pub peers: Vec<crate::peers::Peer>,
    /// Parts not run, and why (e.g. no Python with rclpy).
    pub skipped: Vec<String>,
    /// The performance targets and where this run stands.
    pub targets: Vec<Target>,
    /// Parts that failed (the rest still ran).
    pub errors: Vec<String>,
    /// The robots scale measurement (`bench --robots`), kept from the file this run replaces:
    /// it is measured on its own ([`crate::robots`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robots: Option<serde_json::Value>,
}

impl Results {
    /// The entry of `controller` for `scenario`.
    pub fn entry(&self, controller: &str, scenario: &str) -> Option<&RateResult> {
        let v = if controller == "rust" {
            &self.rust
        } else {
            &self.rclpy
        };
        v.iter().find(|r| r.scenario == scenario)
    }

    /// Fill `ratio_p99_rclpy_over_rust`, `resources` and `targets` from the measurements.
    pub fn derive(&mut self) {
        for r in &self.rust {
            if let Some(p) = self.rclpy.iter().find(|p| p.scenario == r.scenario) {
                if r.latency_us.p99 > 0.0 && p.samples > 0 {
                    self.ratio_p99_rclpy_over_rust.insert(
                        r.scenario.clone(),
                        (p.latency_us.p99 / r.latency_us.p99 * 100.0).round() / 100.0,
                    );
                }
            }
        }
        for scen in ["30hz", "1khz"] {
            let mut m = BTreeMap::new();
            for ctl in ["rust", "rclpy"] {
                if let Some(e) = self.entry(ctl, scen) {
                    m.insert(
                        ctl.to_owned(),
                        serde_json::json!({ "sim_node": e.sim_node, "controller": e.controller }),
                    );
                }
            }
            if !m.is_empty() {
                self.resources.insert(scen.to_owned(), m);
            }
        }
        let full_note = if self.quick {
            "quick run: short window, not the 60 s the target asks for"
        } else {
            ""
        };
        let k = self.entry("rust", "1khz").cloned();
        let cyclone = self
            .peers
            .iter()
            .find(|p| p.peer == "cyclone_ddsperf")
            .cloned();
        let cyclone_note = cyclone
            .as_ref()
            .and_then(|p| p.skipped.clone())
            .unwrap_or_else(|| "round trips, same run, same rate and ~size".into());
        let mut targets = vec![
            Target {
                name: "rust_vs_cyclone_p50_1khz".into(),
                goal: "Rust round trip p50 <= 2x Cyclone ddsperf's (1 kHz, same run)".into(),
                value: cyclone.as_ref().and_then(|p| p.rust_over_p50),
                met: cyclone
                    .as_ref()
                    .and_then(|p| p.rust_over_p50)
                    .map(|r| r <= 2.0),
                note: cyclone_note.clone(),
            },
            {
                // Our answered-only p99 leaves out the ticks without a command in time, while
                // ddsperf's p99 covers every pong however late; so the comparison counts those
                // ticks as late (`latency_incl_missed_us`), which has no p99 once 1 % missed.
                let incl = k.as_ref().and_then(|e| e.latency_incl_missed_us.p99);
                let peer_p99 = cyclone.as_ref().and_then(|p| p.latency_us).map(|l| l.p99);
                let value = incl
                    .zip(peer_p99)
                    .and_then(|(r, c)| (c > 0.0).then(|| (r / c * 100.0).round() / 100.0));
                Target {
                    name: "rust_vs_cyclone_p99_1khz".into(),
                    goal: "Rust round trip p99 <= 1.5x Cyclone ddsperf's (1 kHz, same run)".into(),
                    value,
                    met: match (k.as_ref(), peer_p99) {
                        (Some(_), Some(_)) => Some(value.is_some_and(|r| r <= 1.5)),
                        _ => None,
                    },
                    note: match (k.as_ref(), cyclone.as_ref().and_then(|p| p.rust_over_p99)) {
                        (Some(e), Some(answered)) => format!(
                            "Rust's {:.2}% ticks without a command in time counted as late \
                             (over answered ticks only: {answered:.2})",
                            100.0 * e.miss_fraction
                        ),
                        _ => cyclone_note,
                    },
                }
            },
        ];
        if cyclone.is_none() {
            targets.clear();
        }
        targets.extend([
            Target {
                name: "rust_1khz_p99".into(),
                goal: "Rust at 1 kHz: p99 state->command < 500 us".into(),
                value: k.as_ref().map(|e| e.latency_us.p99),
                met: k
                    .as_ref()
                    .map(|e| e.latency_us.p99 < 500.0 && e.samples > 0),
                note: k
                    .as_ref()
                    .map(|e| {
                        format!(
                            "p99 over answered ticks; {} of {} ticks had no command in time",
                            e.stale, e.ticks
                        )
                    })
                    .unwrap_or_default(),
            },
            Target {
                name: "rust_1khz_overruns".into(),
                goal: "Rust at 1 kHz: 0 overruns over 60 s".into(),
                value: k.as_ref().map(|e| e.overruns as f64),
                met: k.as_ref().map(|e| e.overruns == 0 && e.window_s >= 59.0),
                note: k
                    .as_ref()
                    .map(|e| format!("{} s measured; {full_note}", e.window_s))
                    .unwrap_or_default(),
            },
            Target {
                name: "rust_1khz_stale".into(),
                goal: "Rust at 1 kHz: ticks without a command in time <= 0.1 % over 60 s".into(),
                value: k.as_ref().map(|e| (e.miss_fraction * 1e5).round() / 1e3),
                met: k
                    .as_ref()
                    .map(|e| e.miss_fraction <= 0.001 && e.window_s >= 59.0),
                note: k
                    .as_ref()
                    .map(|e| format!("{} of {} ticks; {full_note}", e.stale, e.ticks))
                    .unwrap_or_default(),
            },
            Target {
                name: "rust_vs_rclpy_p99_1khz".into(),
                goal: "rclpy p99 / Rust p99 >= 5 (same run, 1 kHz)".into(),
                value: self.ratio_p99_rclpy_over_rust.get("1khz").copied(),
                met: self
                    .ratio_p99_rclpy_over_rust
                    .get("1khz")
                    .map(|r| *r >= 5.0),
                note: self
                    .entry("rclpy", "1khz")
                    .map(|e| {
                        format!(
                            "rclpy answered only {:.1}% of ticks in time (its p99 is over those)",
                            100.0 * (1.0 - e.miss_fraction)
                        )
                    })
                    .unwrap_or_default(),
            },
            Target {
                name: "rust_vs_rclpy_p99_30hz".into(),
                goal: "rclpy p99 / Rust p99 >= 5 (same run, 30 Hz)".into(),
                value: self.ratio_p99_rclpy_over_rust.get("30hz").copied(),
                met: self
                    .ratio_p99_rclpy_over_rust
                    .get("30hz")
                    .map(|r| *r >= 5.0),
                note: String::new(),
            },
            Target {
                name: "lockstep_dds".into(),
                goal: "lockstep >= 10000 ticks/s across processes".into(),
                value: self.lockstep_ticks_per_s.dds,
                met: self.lockstep_ticks_per_s.dds.map(|v| v >= 10_000.0),
                note: String::new(),
            },
        ]);
        self.targets = targets;
    }
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "—".to_owned(), |x| format!("{x:.0}{unit}"))
}

fn usage_cell(u: Option<Usage>) -> String {
    u.map_or_else(
        || "—".to_owned(),
        |u| format!("{:.1}% / {:.1} MB", u.cpu_pct, u.rss_kb as f64 / 1024.0),
    )
}

/// The Markdown report (also what the bench prints).
pub fn markdown(r: &Results) -> String {
    let mut s = String::new();
    let m = &r.machine;
    let _ = writeln!(
        s,
        "Run: `{}` ({}), {:.0} s. Machine: {} × {}, Linux {}, load average {:.2} at start, {:.2} at end.\n",
        if r.quick { "bench --quick" } else { "bench" },
        if r.quick { "quick: short windows, indicative only" } else { "full" },
        r.elapsed_s,
        m.nproc,
        m.cpu_model,
        m.kernel,
        m.loadavg_start[0],
        m.loadavg_end[0],
    );
    let _ = writeln!(
        s,
        "State→command latency and real-time tick lateness, µs. p50…max are over the ticks \
         answered in time (the sim waits until half the period); \"p99 all ticks\" counts a tick \
         without a command in time as infinite. stale = ticks without a fresh command.\n"
    );
    let _ = writeln!(
        s,
        "| rate | controller | p50 | p99 | p99.9 | max | p99 all ticks | samples | stale | overruns | lateness p50 / p99 / max | window | sim_node CPU / RSS | controller CPU / RSS |"
    );
    let _ = writeln!(
        s,
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    let mut scenarios: Vec<&str> = Vec::new();
    for e in r.rust.iter().chain(r.rclpy.iter()) {
        if !scenarios.contains(&e.scenario.as_str()) {
            scenarios.push(&e.scenario);
        }
    }
    for scen in &scenarios {
        for ctl in ["rust", "rclpy"] {
            if let Some(e) = r.entry(ctl, scen) {
                let rate = if *scen == "max" {
                    format!("{} Hz (max)", e.rate_hz)
                } else {
                    format!("{} Hz", e.rate_hz)
                };
                let _ = writeln!(
                    s,
                    "| {rate} | {ctl} | {:.0} | {:.0} | {:.0} | {:.0} | {} | {} | {} ({:.2}%) | {}{} | {:.0} / {:.0} / {:.0} | {:.1} s × {} | {} | {} |",
                    e.latency_us.p50,
                    e.latency_us.p99,
                    e.latency_us.p999,
                    e.latency_us.max,
                    e.latency_incl_missed_us
                        .p99
                        .map_or_else(|| "> deadline".to_owned(), |v| format!("{v:.0}")),
                    e.samples,
                    e.stale,
                    e.miss_fraction * 100.0,
                    e.overruns,
                    if e.overruns_exact { "" } else { "*" },
                    e.lateness_us.p50,
                    e.lateness_us.p99,
                    e.lateness_us.max,
                    e.window_s,
                    e.segments,
                    usage_cell(e.sim_node),
                    usage_cell(e.controller),
                );
            }
        }
        if let Some(x) = r.ratio_p99_rclpy_over_rust.get(*scen) {
            let _ = writeln!(
                s,
                "| | **rclpy / rust p99** | | **{x:.2}×** | | | | | | | | | | |"
            );
        }
    }
    let _ = writeln!(s);
    if r.rust
        .iter()
        .chain(r.rclpy.iter())
        .any(|e| !e.overruns_exact)
    {
        let _ = writeln!(s, "\\* overruns include the discovery warm-up (no diagnostics sample at the window start).\n");
    }
    let mx = &r.max_sustained_rate_hz;
    if !mx.probes.is_empty() {
        let _ = writeln!(
            s,
            "Max sustained real-time rate (0 overruns, 0 stale): **rust {}**, rclpy {}{}. Probes: {}.\n",
            opt(mx.rust, " Hz"),
            opt(mx.rclpy, " Hz"),
            match mx.rust_confirmed {
                Some(true) => " (Rust confirmed by the longer run)",
                Some(false) => " (Rust NOT confirmed by the longer run)",
                None => "",
            },
            mx.probes
                .iter()
                .map(|p| format!(
                    "{} {} Hz {} ({} overruns, {} stale, p99 {:.0} µs)",
                    p.controller,
                    p.rate_hz,
                    if p.pass { "ok" } else { "FAIL" },
                    p.overruns,
                    p.stale,
                    p.p99_us
                ))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    let l = &r.lockstep_ticks_per_s;
    if l.dds.is_some() || l.in_process.is_some() {
        let _ = writeln!(
            s,
            "Lockstep ticks/s: **across processes (Rust) {}**, across processes (rclpy) {}, in-process (no DDS) {}.\n",
            opt(l.dds, ""),
            opt(l.dds_rclpy, ""),
            opt(l.in_process, "")
        );
    }
    if !r.ode_us_per_tick.is_empty() {
        let _ = writeln!(
            s,
            "ODE cost per control tick (ankle, hinge, ground on, `Scenario::tick`):\n\n\
             | substeps | mean µs | p50 µs | p99 µs |\n|---|---:|---:|---:|"
        );
        let mut v: Vec<&OdeCost> = r.ode_us_per_tick.values().collect();
        v.sort_by_key(|c| c.substeps);
        for c in v {
            let _ = writeln!(
                s,
                "| {} | {:.2} | {:.2} | {:.2} |",
                c.substeps, c.mean_us, c.p50_us, c.p99_us
            );
        }
        let _ = writeln!(s);
    }
    crate::peers::markdown(&r.peers, &mut s);
    crate::viz::markdown(&r.viz, &mut s);
    if !r.targets.is_empty() {
        let _ = writeln!(s, "| target | value | met | note |\n|---|---:|---|---|");
        for t in &r.targets {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                t.goal,
                t.value.map_or_else(|| "—".into(), |v| format!("{v:.2}")),
                match t.met {
                    Some(true) => "yes",
                    Some(false) => "**no**",
                    None => "—",
                },
                t.note
            );
        }
        let _ = writeln!(s);
    }
    for e in &r.skipped {
        let _ = writeln!(s, "Skipped: {e}\n");
    }
    for e in &r.errors {
        let _ = writeln!(s, "ERROR: {e}\n");
    }
    s
}

/// Replace the section between [`BEGIN`] and [`END`] of `path` (append it, or create the file,
/// if there is none).
pub fn write_readme_section(path: &Path, body: &str) -> anyhow::Result<()> {
    write_section(path, BEGIN, END, body)
}

/// Replace the section between the lines `begin` and `end` of `path` (append it, or create the
/// file, if there is none); the rest of the file is kept as it is.
pub fn write_section(path: &Path, begin: &str, end: &str, body: &str) -> anyhow::Result<()> {
    let section = format!("{begin}\n{body}{end}\n");
    let old = std::fs::read_to_string(path).unwrap_or_default();
    let new = match (old.find(begin), old.find(end)) {
        (Some(b), Some(e)) if e > b => {
            let after = &old[e + end.len()..];
            format!(
                "{}{section}{}",
                &old[..b],
                after.strip_prefix('\n').unwrap_or(after)
            )
        }
        _ if old.is_empty() => format!("# Benchmarks\n\n{section}"),
        _ => format!("{old}\n{section}"),
    };
    std::fs::write(path, new).with_context(|| format!("writing {}", path.display()))
}

/// "`out` and `readme` in N s": what a run wrote, for its last line.
pub fn wrote(
    out: &std::path::Path,
    readme: Option<&std::path::Path>,
    t0: std::time::Instant,
) -> String {
    format!(
        "{}{} in {:.0} s",
        out.display(),
        readme
            .map(|p| format!(" and {}", p.display()))
            .unwrap_or_default(),
        t0.elapsed().as_secs_f64()
    )
}
