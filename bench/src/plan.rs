//! The whole run: ODE cost, in-process lockstep, real-time segments at 30 Hz and 1 kHz
//! (Rust and rclpy alternating, ABBA order across rounds), the 1 kHz round trip's peers
//! (`ddsperf`, raw UDP), the max-rate search, segments at the
//! Rust max, DDS lockstep; then the JSON, the README section and the printed table.
//!
//! A part that fails is recorded in `errors` and the run goes on (the JSON is still written,
//! the exit status is then 1); SIGINT stops everything at once. A spinner on stderr shows the
//! part running and the time so far (hidden when stderr is not a terminal).

use std::collections::BTreeMap;
use std::sync::OnceLock;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::{self, Cli};
use crate::dds::{self, Ctrl, Env, Segment};
use crate::inproc;
use crate::peers::{self, Peer};
use crate::procs::{self, Sched};
use crate::report::{self, LockstepSummary, Machine, MaxRate, Probe, Results};
use crate::viz;

/// Rates tried above 1 kHz when the loop sustains 1 kHz, in order.
pub const UP: [f64; 4] = [2000.0, 5000.0, 10_000.0, 20_000.0];
/// Rates tried below 1 kHz when it does not.
pub const DOWN: [f64; 4] = [500.0, 200.0, 100.0, 30.0];
/// Rates of the live-view (`viz`) segments.
pub const VIZ_HZ: [f64; 2] = [30.0, 1000.0];

/// The run's spinner (on stderr; `ProgressBar::new_spinner` hides itself when stderr is not a
/// terminal, so logs and pipes get the plain lines only).
static BAR: OnceLock<ProgressBar> = OnceLock::new();

fn bar() -> &'static ProgressBar {
    BAR.get_or_init(|| {
        let b = ProgressBar::new_spinner();
        b.set_style(
            ProgressStyle::with_template("{spinner} bench [{elapsed_precise}] {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        b.enable_steady_tick(Duration::from_millis(200));
        b
    })
}

/// Show what runs now.
fn step(what: &str) {
    bar().set_message(what.to_owned());
}

fn probe_of(s: &Segment) -> Probe {
    let mut lat = s.latencies.clone();
    Probe {
        controller: s.ctrl.name(),
        rate_hz: s.rate_hz,
        window_s: (s.window_ticks as f64 / s.rate_hz * 100.0).round() / 100.0,
        overruns: s.overruns,
        stale: s.stale(),
        p99_us: crate::stats::latency(&mut lat).p99,
        pass: s.sustained(),
    }
}

/// What the `rust` and `rclpy` peers are.
const RUST_WHAT: &str =
    "our sim ↔ Rust `controller_node --law gains` (RustDDS, reliable, keep-last-10)";
const RCLPY_WHAT: &str =
    "our sim ↔ the rclpy controller (Fast DDS + Python, reliable, keep-last-10)";

fn peer_line(p: &Peer) -> String {
    match (p.latency_us, &p.skipped) {
        (_, Some(why)) => format!("peer {}: skipped: {why}", p.peer),
        (Some(l), None) => format!(
            "peer {}: round trip p50 {:.0} p99 {:.0} max {:.0} µs, {} samples",
            p.peer, l.p50, l.p99, l.max, p.samples
        ),
        (None, None) => format!("peer {}: no samples", p.peer),
    }
}

fn say(line: &str) {
    // Printed with the spinner out of the way (suspend also prints when the spinner is hidden).
    bar().suspend(|| eprintln!("bench: {line}"));
}

fn seg_line(s: &Segment) -> String {
    let mut lat = s.latencies.clone();
    let l = crate::stats::latency(&mut lat);
    format!(
        "{:>5} {:>7} Hz d{:<3}: p50 {:>5.0} p99 {:>6.0} max {:>6.0} µs, {} samples, {} stale, {} overruns{}",
        s.ctrl.name(),
        s.rate_hz,
        s.domain,
        l.p50,
        l.p99,
        l.max,
        s.latencies.len(),
        s.stale(),
        s.overruns,
        if s.overruns_exact { "" } else { " (incl. warm-up)" }
    )
}

/// Run the benchmark as `cli` asks.
pub fn run(cli: &Cli) -> anyhow::Result<()> {
    let counts = cli
        .robot_counts(&crate::robots::DEFAULT_COUNTS, crate::robots::MAX_ROBOTS)
        .map_err(anyhow::Error::msg)?;
    if let Some(counts) = counts {
        return crate::robots::run(cli, &counts);
    }
    let t0 = Instant::now();
    let d = cli.durations();
    let repo = cli::repo_root();
    let out = cli.out_path();
    let readme = cli.readme_path();
    let mut skipped: Vec<String> = Vec::new();
    // Without a Python with rclpy the run goes on with the Rust controller, saying so once.
    let python = if cli.no_rclpy {
        Err("--no-rclpy".to_owned())
    } else if cli.scenario.joints() != 1 {
        Err(format!(
            "the rclpy controller is a one-joint law; --scenario {} has {} joints",
            cli.scenario,
            cli.scenario.joints()
        ))
    } else {
        cli::find_python(cli)
    };
    let rclpy_skip = python.as_ref().err().cloned();
    if let Some(why) = rclpy_skip.as_ref().filter(|_| !cli.no_rclpy) {
        say(&format!("skipping the rclpy controller: {why}"));
        skipped.push(format!("rclpy controller: {why}"));
    }
    let python = python.unwrap_or_else(|_| {
        cli::python_candidates(cli)
            .into_iter()
            .next()
            .unwrap_or_default()
    });
    let bin_dir = cli::bin_dir(cli);
    let log_dir = cli.log_dir_path();
    let sched = Sched {
        rt_prio: cli.rt_prio,
        timer_slack_ns: cli.timer_slack_ns,
    };
    let mut env = Env::new(
        bin_dir.clone(),
        python.clone(),
        repo.join("tests")
            .join("harness")
            .join("rclpy_controller.py"),
        log_dir.clone(),
        sched,
    )?;
    env.scenario = cli.scenario;
    let ctrls: Vec<Ctrl> = if rclpy_skip.is_some() {
        vec![Ctrl::Rust]
    } else {
        vec![Ctrl::Rust, Ctrl::Rclpy]
    };
    let machine = Machine::read();
    say(&format!(
        "{} run on {} × {} (load {:.2}); logs in {}",
        if cli.quick { "quick" } else { "full" },
        machine.nproc,
        machine.cpu_model,
        machine.loadavg_start[0],
        log_dir.display()
    ));
    let mut errors: Vec<String> = Vec::new();
    // Record a failed part and go on, unless interrupted.
    let mut soft = |what: &str, e: anyhow::Error| -> anyhow::Result<()> {
        procs::check_interrupted()?;
        say(&format!("{what} FAILED: {e:#}"));
        errors.push(format!("{what}: {e:#}"));
        Ok(())
    };

    let mut ode = BTreeMap::new();
    if cli.wants("ode") {
        for n in [1u32, 10, 33] {
            step(&format!("ODE cost, {n} substeps"));
            match inproc::ode_cost(n, d.ode_s) {
                Ok(c) => {
                    say(&format!(
                        "ODE {n:>2} substeps: {:.2} µs/tick mean, p99 {:.2}",
                        c.mean_us, c.p99_us
                    ));
                    ode.insert(n.to_string(), c);
                }
                Err(e) => soft(&format!("ODE cost at {n} substeps"), e)?,
            }
        }
    }
    let mut lockstep = LockstepSummary::default();
    if cli.wants("inproc") {
        step("in-process lockstep");
        match inproc::lockstep_in_process(1000.0, d.inproc_s) {
            Ok(v) => {
                say(&format!("in-process lockstep: {v:.0} ticks/s"));
                lockstep.in_process = Some(v.round());
            }
            Err(e) => soft("in-process lockstep", e)?,
        }
    }

    // scenario label -> segments
    let mut segs: BTreeMap<&'static str, Vec<Segment>> = BTreeMap::new();
    let alternate = |env: &mut Env,
                     label: &'static str,
                     rate: f64,
                     seg_s: f64,
                     rounds: u32,
                     segs: &mut BTreeMap<&'static str, Vec<Segment>>,
                     soft: &mut dyn FnMut(&str, anyhow::Error) -> anyhow::Result<()>|
     -> anyhow::Result<()> {
        for round in 0..rounds {
            // ABBA: rust, rclpy, rclpy, rust, ... so slow drifts hit both alike.
            let mut order = ctrls.clone();
            if round % 2 == 1 {
                order.reverse();
            }
            for c in order {
                step(&format!(
                    "{label} {} segment, round {}/{rounds}",
                    c.name(),
                    round + 1
                ));
                match dds::run_segment(env, c, rate, d.warmup_s, seg_s) {
                    Ok(s) => {
                        say(&format!("{label:>5} {}", seg_line(&s)));
                        segs.entry(label).or_default().push(s);
                    }
                    Err(e) => soft(&format!("{label} {} segment", c.name()), e)?,
                }
            }
        }
        Ok(())
    };
    if cli.wants("30") {
        alternate(
            &mut env,
            "30hz",
            30.0,
            d.seg_30_s,
            d.rounds_30,
            &mut segs,
            &mut soft,
        )?;
    }
    if cli.wants("1k") {
        alternate(
            &mut env,
            "1khz",
            1000.0,
            d.seg_1k_s,
            d.rounds_1k,
            &mut segs,
            &mut soft,
        )?;
    }

    // The peers of the 1 kHz round trip, as long as the 1 kHz segments together.
    let mut peer_runs: Vec<Peer> = Vec::new();
    if cli.wants("peers") {
        let measure_s = d.seg_1k_s * f64::from(d.rounds_1k);
        step("peer: Cyclone DDS ddsperf ping/pong at 1 kHz");
        match peers::run_ddsperf(&mut env, d.warmup_s, measure_s) {
            Ok(p) => {
                say(&peer_line(&p));
                peer_runs.push(p);
            }
            Err(e) => soft("peer ddsperf", e)?,
        }
        step("peer: raw UDP ping-pong at 1 kHz");
        match peers::run_udp(&mut env, 0.5, measure_s) {
            Ok(p) => {
                say(&peer_line(&p));
                peer_runs.push(p);
            }
            Err(e) => soft("peer udp", e)?,
        }
    }

    let mut max = MaxRate::default();
    if cli.wants("search") {
        for &c in &ctrls {
            let at_1k: Vec<&Segment> = segs
                .get("1khz")
                .map(|v| v.iter().filter(|s| s.ctrl == c).collect())
                .unwrap_or_default();
            let ok_1k = if at_1k.is_empty() {
                match dds::run_segment(&mut env, c, 1000.0, d.warmup_s, d.probe_s) {
                    Ok(s) => {
                        say(&format!("probe {}", seg_line(&s)));
                        max.probes.push(probe_of(&s));
                        s.sustained()
                    }
                    Err(e) => {
                        soft(&format!("probe {} 1000 Hz", c.name()), e)?;
                        false
                    }
                }
            } else {
                for s in &at_1k {
                    max.probes.push(probe_of(s));
                }
                at_1k.iter().all(|s| s.sustained())
            };
            let mut best = ok_1k.then_some(1000.0);
            let ladder: &[f64] = if ok_1k { &UP } else { &DOWN };
            for &rate in ladder {
                step(&format!("max-rate search: {} at {rate} Hz", c.name()));
                let pass = match dds::run_segment(&mut env, c, rate, d.warmup_s, d.probe_s) {
                    Ok(s) => {
                        say(&format!("probe {}", seg_line(&s)));
                        max.probes.push(probe_of(&s));
                        s.sustained()
                    }
                    Err(e) => {
                        soft(&format!("probe {} {rate} Hz", c.name()), e)?;
                        false
                    }
                };
                if ok_1k {
                    if !pass {
                        break;
                    }
                    best = Some(rate);
                } else if pass {
                    best = Some(rate);
                    break;
                }
            }
            say(&format!(
                "max sustained rate, {}: {}",
                c.name(),
                best.map_or_else(
                    || "below the lowest probe".to_owned(),
                    |r| format!("{r} Hz")
                )
            ));
            match c {
                Ctrl::Rust => max.rust = best,
                Ctrl::Rclpy => max.rclpy = best,
            }
        }
    }
    if cli.wants("max") {
        if let Some(rate) = max.rust {
            alternate(
                &mut env,
                "max",
                rate,
                d.seg_max_s,
                d.rounds_max,
                &mut segs,
                &mut soft,
            )?;
            max.rust_confirmed = segs.get("max").map(|v| {
                v.iter()
                    .filter(|s| s.ctrl == Ctrl::Rust)
                    .all(|s| s.sustained())
            });
        } else if cli.wants("search") {
            say("no sustained Rust rate found: skipping the max-rate segments");
        }
    }
    if cli.wants("lockstep") {
        for &c in &ctrls {
            step(&format!("lockstep {}", c.name()));
            match dds::run_lockstep(&mut env, c, 1000.0, d.lockstep_s) {
                Ok(l) => {
                    say(&format!(
                        "lockstep {}: {:.0} ticks/s ({} ticks in {:.2} s, {} stale)",
                        l.controller, l.ticks_per_s, l.ticks, l.seconds, l.stale
                    ));
                    match c {
                        Ctrl::Rust => lockstep.dds = Some(l.ticks_per_s),
                        Ctrl::Rclpy => lockstep.dds_rclpy = Some(l.ticks_per_s),
                    }
                    lockstep.runs.push(l);
                }
                Err(e) => soft(&format!("lockstep {}", c.name()), e)?,
            }
        }
    }
    let mut viz_results = Vec::new();
    if cli.wants("viz") {
        for rate in VIZ_HZ {
            step(&format!("live view (viz) at {rate} Hz"));
            match viz::run_viz(&mut env, rate, d.warmup_s, d.viz_s) {
                Ok(v) => {
                    say(&format!(
                        "  viz {:>7} Hz: state → WebSocket frame p50 {:>5.0} p99 {:>6.0} max {:>6.0} µs, {} frames",
                        v.rate_hz, v.latency_us.p50, v.latency_us.p99, v.latency_us.max, v.samples
                    ));
                    viz_results.push(v);
                }
                Err(e) => soft(&format!("viz {rate} Hz"), e)?,
            }
        }
    }
    bar().finish_and_clear();

    let mut machine = machine;
    machine.loadavg_end = report::loadavg();
    let per = |c: Ctrl| -> Vec<report::RateResult> {
        ["30hz", "1khz", "max"]
            .iter()
            .filter_map(|scen| {
                let v: Vec<&Segment> = segs
                    .get(scen)
                    .map(|v| v.iter().filter(|s| s.ctrl == c).collect())
                    .unwrap_or_default();
                report::aggregate(scen, &v)
            })
            .collect()
    };
    let mut peer_list: Vec<Peer> = Vec::new();
    if cli.wants("peers") {
        let rust = per(Ctrl::Rust);
        let rclpy = per(Ctrl::Rclpy);
        let at_1k = |v: &[report::RateResult]| v.iter().find(|r| r.scenario == "1khz").cloned();
        peer_list.push(match at_1k(&rust) {
            Some(r) => peers::from_rate_result("rust", RUST_WHAT, &r),
            None => Peer::skipped("rust", RUST_WHAT, "the 1k section did not run".into()),
        });
        peer_list.extend(peer_runs);
        peer_list.push(match (at_1k(&rclpy), &rclpy_skip) {
            (Some(r), _) => peers::from_rate_result("rclpy", RCLPY_WHAT, &r),
            (None, Some(why)) => Peer::skipped("rclpy", RCLPY_WHAT, why.clone()),
            (None, None) => Peer::skipped("rclpy", RCLPY_WHAT, "the 1k section did not run".into()),
        });
        peers::ratios(&mut peer_list);
    }
    let mut results = Results {
        schema: 1,
        quick: cli.quick,
        created_unix_s: SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
        elapsed_s: (t0.elapsed().as_secs_f64() * 10.0).round() / 10.0,
        machine,
        settings: serde_json::json!({
            "durations": d,
            "sched": sched,
            "bin_dir": bin_dir.display().to_string(),
            "python": python.display().to_string(),
            "log_dir": log_dir.display().to_string(),
            "lockstep_rate_hz": 1000.0,
            "command_deadline": "sim_node default: half the period",
            "search_up_hz": UP,
            "search_down_hz": DOWN,
        }),
        rust: per(Ctrl::Rust),
        rclpy: per(Ctrl::Rclpy),
        ratio_p99_rclpy_over_rust: BTreeMap::new(),
        max_sustained_rate_hz: max,
        lockstep_ticks_per_s: lockstep,
        ode_us_per_tick: ode,
        resources: BTreeMap::new(),
        viz: viz_results,
        peers: peer_list,
        skipped,
        targets: Vec::new(),
        errors,
        robots: crate::robots::kept_from(&out),
    };
    results.derive();
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    }
    let json = serde_json::to_string_pretty(&results)?;
    std::fs::write(&out, json + "\n").with_context(|| format!("writing {}", out.display()))?;
    let md = report::markdown(&results);
    if let Some(readme) = &readme {
        report::write_readme_section(readme, &md)?;
    }
    println!("{md}");
    say(&format!(
        "wrote {}",
        report::wrote(&out, readme.as_deref(), t0)
    ));
    if !results.errors.is_empty() {
        anyhow::bail!(
            "{} part(s) failed: {}",
            results.errors.len(),
            results.errors.join("; ")
        );
    }
    Ok(())
}
