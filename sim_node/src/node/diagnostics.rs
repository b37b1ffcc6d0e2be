//! `/diagnostics`: the array built from the counters and the snapshot, and
//! the thread that publishes it at 1 Hz and at once on watchdog events.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use futures::future::Either;
use msgs::{qos, topics, DiagnosticArray, DiagnosticStatus, Header, KeyValue, RosMessage};
use ros2_client::{Name, Node, Publisher};
use tracing::warn;

use super::{stamp_of, Shared};
use crate::config::SimConfig;
use crate::stats::{get, Reject};

fn kv(key: &str, v: impl ToString) -> KeyValue {
    KeyValue::new(key, v)
}

fn diagnostics(cfg: &SimConfig, joint: &str, sh: &Shared) -> DiagnosticArray {
    let s = &sh.stats;
    let snap = sh
        .snapshot
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone();
    let sim_time = f64::from_bits(sh.sim_time_bits.load(Ordering::Relaxed));
    let lat = s.command_latency.quantiles();
    let jit = s.tick_jitter.quantiles();
    let hw = format!("ode:{joint}");
    let loop_level = if get(&s.overruns) > 0 {
        DiagnosticStatus::WARN
    } else {
        DiagnosticStatus::OK
    };
    let loop_status = DiagnosticStatus {
        level: loop_level,
        name: format!("{}: loop", cfg.node_name),
        message: format!(
            "{} at {} Hz{}",
            cfg.mode.label(),
            cfg.rate_hz,
            if snap.paused { ", paused" } else { "" }
        ),
        hardware_id: hw.clone(),
        values: vec![
            kv("ticks", get(&s.ticks)),
            kv("sim_time_s", format!("{sim_time:.6}")),
            kv("overruns", get(&s.overruns)),
            kv("publish_failures", get(&s.publish_failures)),
            kv("tick_jitter_p50_us", jit.p50_us),
            kv("tick_jitter_p99_us", jit.p99_us),
            kv("tick_jitter_max_us", jit.max_us),
            kv("paused", snap.paused),
        ],
    };
    let mut cmd_values = vec![
        kv("command_latency_p50_us", lat.p50_us),
        kv("command_latency_p99_us", lat.p99_us),
        kv("command_latency_max_us", lat.max_us),
        kv("command_latency_samples", lat.count),
        kv("applied_commands", get(&s.applied_commands)),
        kv("standby_commands", get(&s.standby_commands)),
        kv("stale_ticks", get(&s.stale_ticks)),
        kv("fallback_ticks", get(&s.fallback_ticks)),
        kv("rejected_total", s.rejected_total()),
    ];
    for r in Reject::ALL {
        cmd_values.push(kv(
            &format!("rejected_command_{}", r.label()),
            s.rejected_commands(r),
        ));
    }
    for (name, count, _) in sh.gate.sources() {
        cmd_values.push(kv(&format!("heard_{name}"), count));
    }
    let rejected = s.rejected_total();
    let commands = DiagnosticStatus {
        level: DiagnosticStatus::OK,
        name: format!("{}: commands", cfg.node_name),
        message: if rejected > 0 {
            format!("{rejected} messages rejected")
        } else {
            "all commands valid".into()
        },
        hardware_id: hw.clone(),
        values: cmd_values,
    };
    let (wd_level, wd_message) = match snap.watchdog.as_str() {
        "lost" => (
            DiagnosticStatus::ERROR,
            format!(
                "active controller '{}' lost: fallback '{}' applied",
                snap.lost_controller.as_deref().unwrap_or(&snap.active),
                cfg.fallback_name
            ),
        ),
        "stale" => (
            DiagnosticStatus::WARN,
            format!(
                "active controller '{}' stale: holding its last command",
                snap.active
            ),
        ),
        "waiting_first_command" => (
            DiagnosticStatus::WARN,
            format!(
                "waiting for the first command of '{}': fallback (zero torque) applied",
                snap.active
            ),
        ),
        "no_controller" => (
            DiagnosticStatus::WARN,
            "no active controller: fallback applied".into(),
        ),
        _ => (DiagnosticStatus::OK, format!("'{}' in charge", snap.active)),
    };
    let watchdog = DiagnosticStatus {
        level: wd_level,
        name: format!("{}: watchdog", cfg.node_name),
        message: wd_message,
        hardware_id: hw.clone(),
        values: vec![
            kv("active_controller", &snap.active),
            kv("state", &snap.watchdog),
            kv(
                "lost_controller",
                snap.lost_controller.clone().unwrap_or_default(),
            ),
            kv("lost_events", get(&s.lost_events)),
            kv("switches", get(&s.switches)),
            kv("last_event", &snap.last_event),
        ],
    };
    let mut imp_values = vec![kv("applied", get(&s.impulses_applied))];
    for r in Reject::ALL {
        imp_values.push(kv(
            &format!("rejected_impulse_{}", r.label()),
            s.rejected_impulses(r),
        ));
    }
    let impulses = DiagnosticStatus {
        level: DiagnosticStatus::OK,
        name: format!("{}: impulses", cfg.node_name),
        message: format!("{} applied", get(&s.impulses_applied)),
        hardware_id: hw.clone(),
        values: imp_values,
    };
    let instance = sh.other_sims.status(&cfg.node_name, &hw);
    DiagnosticArray {
        header: Header::new(stamp_of(sim_time), ""),
        status: vec![loop_status, commands, watchdog, impulses, instance],
    }
}

pub(super) fn start_diagnostics(
    node: &mut Node,
    cfg: &SimConfig,
    joint: &'static str,
    shared: Arc<Shared>,
    events: smol::channel::Receiver<()>,
) -> anyhow::Result<()> {
    let n = Name::parse(topics::DIAGNOSTICS).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let t = node
        .create_topic(&n, DiagnosticArray::type_name(), &qos::diagnostics())
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let publisher: Publisher<DiagnosticArray> = node
        .create_publisher(&t, Some(qos::diagnostics()))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let cfg = cfg.clone();
    std::thread::Builder::new()
        .name("sim-diagnostics".into())
        .spawn(move || {
            smol::block_on(async {
                let mut next = Instant::now() + Duration::from_secs(1);
                loop {
                    let timer = smol::Timer::at(next);
                    match futures::future::select(Box::pin(events.recv()), timer).await {
                        Either::Left((Err(_), _)) => return,
                        Either::Left((Ok(()), _)) => {}
                        Either::Right(_) => next += Duration::from_secs(1),
                    }
                    if let Err(e) = publisher.publish(diagnostics(&cfg, joint, &shared)) {
                        warn!("publishing /diagnostics failed: {e:?}");
                    }
                    if shared.shutdown.load(Ordering::Relaxed) {
                        return;
                    }
                }
            })
        })
        .context("spawn diagnostics")?;
    Ok(())
}
