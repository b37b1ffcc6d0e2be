//! One measurement over DDS: a real-time segment ([`run_segment`]) or a lockstep run
//! ([`run_lockstep`]), each on a fresh `ROS_DOMAIN_ID` with its own controller process.
//!
//! A real-time segment: start a `/diagnostics` listener and the controller (the rclpy one is
//! waited for until it prints `ready`), then `sim_node --mode realtime --duration W+D
//! --latency-log`. The measured window starts at the first diagnostics sample taken at least
//! 0.1 s after the controller's first in-time command (so discovery is left out); latency,
//! lateness, stale/fallback ticks come from the CSV rows of that window, overruns from the
//! sim's final total minus the diagnostics sample at the window start, CPU%/RSS from `/proc`
//! samples taken every 100 ms during the window.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};

use crate::diag::{DiagListener, DiagSample};
use crate::logs::{self, Source, Totals};
use crate::procs::{check_interrupted, sample_proc, sleep_checked, usage_since, Child, Sched};

/// Which controller answers the states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Ctrl {
    /// `controller_node --law gains --name rust`.
    Rust,
    /// `tests/harness/rclpy_controller.py --name rclpy`.
    Rclpy,
}

impl Ctrl {
    /// Its name (node name, `frame_id`, JSON key).
    pub fn name(self) -> &'static str {
        match self {
            Ctrl::Rust => "rust",
            Ctrl::Rclpy => "rclpy",
        }
    }
}

/// Where the binaries are and how children are started.
#[derive(Debug)]
pub struct Env {
    /// Directory with `sim_node` and `controller_node`.
    pub bin_dir: PathBuf,
    /// Python with rclpy.
    pub python: PathBuf,
    /// `tests/harness/rclpy_controller.py`.
    pub rclpy_script: PathBuf,
    /// Logs and CSVs go here, one subdirectory per run.
    pub log_dir: PathBuf,
    /// Scheduling of the children.
    pub sched: Sched,
    /// The scenario of the sim and of the Rust controller's model.
    pub scenario: control::ScenarioKind,
    seq: u32,
    pid: u32,
}

impl Env {
    /// A new environment (checks that the binaries and the script exist).
    pub fn new(
        bin_dir: PathBuf,
        python: PathBuf,
        rclpy_script: PathBuf,
        log_dir: PathBuf,
        sched: Sched,
    ) -> anyhow::Result<Self> {
        for b in ["sim_node", "controller_node"] {
            if !bin_dir.join(b).is_file() {
                bail!(
                    "{} is not built: run `cargo build --release --workspace` (or pass --bin-dir)",
                    bin_dir.join(b).display()
                );
            }
        }
        Ok(Self {
            bin_dir,
            python,
            rclpy_script,
            log_dir,
            sched,
            scenario: control::ScenarioKind::Ankle,
            seq: 0,
            pid: std::process::id(),
        })
    }

    /// A fresh domain id in 1..=101 (as the Python harness: above ~101 the RTPS ports reach the
    /// Linux ephemeral range) and a fresh log directory for run `label`.
    pub(crate) fn next(&mut self, label: &str) -> (u16, PathBuf) {
        let i = self.seq;
        self.seq += 1;
        let domain = 1 + ((self.pid.wrapping_mul(13).wrapping_add(i.wrapping_mul(7))) % 101) as u16;
        let dir = self.log_dir.join(format!("{i:03}-{label}-d{domain}"));
        (domain, dir)
    }

    pub(crate) fn child_env(&self, domain: u16) -> Vec<(String, String)> {
        vec![
            // Marks every child of this run (tests look for survivors by it).
            ("STACK_BENCH_RUN".into(), self.log_dir.display().to_string()),
            ("ROS_DOMAIN_ID".into(), domain.to_string()),
            ("ROS_DISTRO".into(), "kilted".into()),
            // The caller's `RUST_LOG` reaches the nodes (to look into RustDDS's discovery
            // during a run); without one, the nodes log what they log by default, and
            // ros2-client's warnings are kept out of the per-node logs.
            (
                "RUST_LOG".into(),
                std::env::var("RUST_LOG")
                    .ok()
                    .filter(|v| !v.trim().is_empty())
                    .unwrap_or_else(|| "info,rustdds=error,ros2_client=error".into()),
            ),
            ("PYTHONUNBUFFERED".into(), "1".into()),
        ]
    }

    /// Start `sim_node` on `domain` with `args` (see [`sim_args`]), its log in `dir`.
    pub(crate) fn start_sim(
        &self,
        domain: u16,
        dir: &Path,
        args: &[String],
    ) -> anyhow::Result<Child> {
        let mut args = args.to_vec();
        args.extend(["--scenario".to_owned(), self.scenario.name().to_owned()]);
        Child::spawn(
            "sim",
            &self.bin_dir.join("sim_node"),
            &args,
            &self.child_env(domain),
            dir,
            self.sched,
        )
    }

    pub(crate) fn start_controller(
        &self,
        ctrl: Ctrl,
        domain: u16,
        rate_hz: f64,
        dir: &Path,
    ) -> anyhow::Result<Child> {
        let env = self.child_env(domain);
        match ctrl {
            Ctrl::Rust => {
                let args = [
                    "--law",
                    "gains",
                    "--name",
                    ctrl.name(),
                    "--rate-hz",
                    &rate_hz.to_string(),
                    "--scenario",
                    self.scenario.name(),
                ]
                .map(String::from);
                let mut c = Child::spawn(
                    ctrl.name(),
                    &self.bin_dir.join("controller_node"),
                    &args,
                    &env,
                    dir,
                    self.sched,
                )?;
                c.wait_for_line("law gains", Duration::from_secs(10))?;
                Ok(c)
            }
            Ctrl::Rclpy => {
                if !self.python.is_file() {
                    bail!(
                        "python {} not found: pass --python or set STACK_PYTHON",
                        self.python.display()
                    );
                }
                let args = [
                    self.rclpy_script.display().to_string(),
                    "--name".into(),
                    ctrl.name().into(),
                ];
                let mut c = Child::spawn(ctrl.name(), &self.python, &args, &env, dir, self.sched)?;
                c.wait_for_line("ready", Duration::from_secs(30))?;
                Ok(c)
            }
        }
    }
}

/// The flags of a measured `sim_node` run: `mode` at `rate_hz`, stopping after `duration_s` of
/// sim time, with `active` in charge from the start.
pub(crate) fn sim_args(mode: &str, rate_hz: f64, duration_s: f64, active: Ctrl) -> Vec<String> {
    [
        "--mode",
        mode,
        "--rate-hz",
        &rate_hz.to_string(),
        "--duration",
        &duration_s.to_string(),
        "--active",
        active.name(),
    ]
    .map(String::from)
    .to_vec()
}

/// The result of one real-time segment.
#[derive(Debug, Clone)]
pub struct Segment {
    /// Controller.
    pub ctrl: Ctrl,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Domain used.
    pub domain: u16,
    /// Log directory.
    pub dir: PathBuf,
    /// Ticks in the measured window.
    pub window_ticks: u64,
    /// Latencies (µs) of the window's ticks answered in time.
    pub latencies: Vec<u32>,
    /// Lateness (µs) of every window tick.
    pub lateness: Vec<u32>,
    /// Window ticks that held the last command (no fresh one in time).
    pub held: u64,
    /// Window ticks that applied the fallback.
    pub fallback: u64,
    /// Overruns in the window (exact if `overruns_exact`, else the whole run's).
    pub overruns: u64,
    /// Whether a diagnostics sample gave the overrun count at the window start.
    pub overruns_exact: bool,
    /// The sim's totals for the whole run (warm-up included).
    pub totals: Totals,
    /// Tick of the first in-time command.
    pub first_active_tick: Option<u64>,
    /// (CPU %, max RSS kB) of sim_node over the window.
    pub sim_usage: Option<(f64, u64)>,
    /// (CPU %, max RSS kB) of the controller over the window.
    pub ctl_usage: Option<(f64, u64)>,
}

impl Segment {
    /// Stale ticks in the window: no fresh command in time (held + fallback).
    pub fn stale(&self) -> u64 {
        self.held + self.fallback
    }

    /// Whether the loop kept up: no overrun, no stale tick, some samples.
    pub fn sustained(&self) -> bool {
        self.overruns == 0 && self.stale() == 0 && !self.latencies.is_empty()
    }
}

/// Run one real-time segment of `measure_s` (+ `warmup_s`) seconds with `ctrl` at `rate_hz`.
pub fn run_segment(
    env: &mut Env,
    ctrl: Ctrl,
    rate_hz: f64,
    warmup_s: f64,
    measure_s: f64,
) -> anyhow::Result<Segment> {
    let (domain, dir) = env.next(&format!("rt-{}-{rate_hz}hz", ctrl.name()));
    let diag = DiagListener::start(domain)?;
    let mut ctl = env.start_controller(ctrl, domain, rate_hz, &dir)?;
    let csv = dir.join("latency.csv");
    let duration = warmup_s + measure_s;
    let mut args = sim_args("realtime", rate_hz, duration, ctrl);
    args.extend(["--latency-log".to_owned(), csv.display().to_string()]);
    if let Some(ns) = env.sched.timer_slack_ns {
        args.extend(["--timer-slack-ns".to_owned(), ns.to_string()]);
    }
    let mut sim = env.start_sim(domain, &dir, &args)?;
    let (sim_pid, ctl_pid) = (sim.pid(), ctl.pid());
    let started = Instant::now();
    let limit = Duration::from_secs_f64(duration * 1.5 + 20.0);
    let (mut sim_samples, mut ctl_samples) = (Vec::new(), Vec::new());
    let status = loop {
        check_interrupted()?;
        if let Some(s) = sim.try_status() {
            break s;
        }
        if !ctl.alive() {
            bail!("{} exited during the run:\n{}", ctl.name, ctl.tail(20));
        }
        if started.elapsed() > limit {
            bail!(
                "sim did not finish {duration} s within {limit:?}:\n{}",
                sim.tail(20)
            );
        }
        sim_samples.extend(sample_proc(sim_pid));
        ctl_samples.extend(sample_proc(ctl_pid));
        std::thread::sleep(Duration::from_millis(100));
    };
    ctl.stop(Duration::from_secs(3));
    let diag_samples = match diag.finish() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("bench: warning: diagnostics listener on domain {domain}: {e:#}");
            Vec::new()
        }
    };
    if !status.success() {
        bail!("sim_node failed ({status}):\n{}", sim.tail(30));
    }
    let totals = logs::totals(&sim.output())
        .with_context(|| format!("no final line in the sim log:\n{}", sim.tail(10)))?;
    let ticks = logs::read_csv(&csv)?;
    let first_active_tick = ticks
        .iter()
        .find(|t| t.source == Source::Active)
        .map(|t| t.tick);
    let per_s = rate_hz.max(1.0);
    let threshold = match first_active_tick {
        Some(t) => t + (0.1 * per_s).ceil() as u64,
        None => (warmup_s * per_s) as u64,
    };
    let baseline: Option<DiagSample> = diag_samples
        .iter()
        .find(|d| d.ticks >= threshold && d.ticks < totals.ticks)
        .cloned();
    let (start_tick, overruns, exact, window_from) = match baseline {
        Some(b) => (
            b.ticks,
            totals.overruns.saturating_sub(b.overruns),
            true,
            b.at,
        ),
        None => (
            threshold,
            totals.overruns,
            false,
            started + Duration::from_secs_f64(threshold as f64 / per_s),
        ),
    };
    let mut seg = Segment {
        ctrl,
        rate_hz,
        domain,
        dir,
        window_ticks: 0,
        latencies: Vec::new(),
        lateness: Vec::new(),
        held: 0,
        fallback: 0,
        overruns,
        overruns_exact: exact,
        totals,
        first_active_tick,
        sim_usage: usage_since(&sim_samples, window_from),
        ctl_usage: usage_since(&ctl_samples, window_from),
    };
    for t in ticks.iter().filter(|t| t.tick >= start_tick) {
        seg.window_ticks += 1;
        seg.lateness.push(t.lateness_us);
        match t.source {
            Source::Active => seg.latencies.extend(t.latency_us),
            Source::Held => seg.held += 1,
            Source::Fallback => seg.fallback += 1,
        }
    }
    Ok(seg)
}

/// The result of one lockstep run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Lockstep {
    /// Controller name.
    pub controller: &'static str,
    /// Ticks done after matching.
    pub ticks: u64,
    /// Wall time from matching to stop, s.
    pub seconds: f64,
    /// ticks / seconds.
    pub ticks_per_s: f64,
    /// Stale ticks (watchdog timeouts) in the run.
    pub stale: u64,
    /// Fallback ticks in the run.
    pub fallback: u64,
}

/// Lockstep sim ↔ `ctrl` across processes for about `seconds` after they matched.
pub fn run_lockstep(
    env: &mut Env,
    ctrl: Ctrl,
    rate_hz: f64,
    seconds: f64,
) -> anyhow::Result<Lockstep> {
    let (domain, dir) = env.next(&format!("lockstep-{}", ctrl.name()));
    let ctl = env.start_controller(ctrl, domain, rate_hz, &dir)?;
    // Bounded even if the stop signal were lost: at most 100k ticks per wall second asked.
    let max_sim_s = seconds * 100_000.0 / rate_hz;
    let args = sim_args("lockstep", rate_hz, max_sim_s, ctrl);
    let mut sim = env.start_sim(domain, &dir, &args)?;
    sim.wait_for_line("matched both ways", Duration::from_secs(30))?;
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < end && sim.alive() {
        sleep_checked(Duration::from_millis(50))?;
    }
    let status = sim.stop(Duration::from_secs(5));
    drop(ctl);
    if let Some(s) = status {
        if !s.success() && s.code() != Some(130) {
            bail!("sim_node (lockstep) failed ({s}):\n{}", sim.tail(30));
        }
    }
    let log = sim.output();
    let totals = logs::totals(&log)
        .with_context(|| format!("no final line in the sim log:\n{}", sim.tail(10)))?;
    let t0 = logs::time_of(&log, "matched both ways").context("no 'matched' timestamp")?;
    let t1 = logs::time_of(&log, "sim stopped after").context("no 'stopped' timestamp")?;
    let mut dt = t1 - t0;
    if dt < 0.0 {
        dt += 86_400.0;
    }
    if dt <= 0.0 {
        bail!("lockstep run too short to time ({dt} s)");
    }
    Ok(Lockstep {
        controller: ctrl.name(),
        ticks: totals.ticks,
        seconds: dt,
        ticks_per_s: (totals.ticks as f64 / dt).round(),
        stale: totals.stale,
        fallback: totals.fallback,
    })
}
