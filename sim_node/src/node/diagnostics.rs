//! `/diagnostics`: the array built by a pure function ([`build`]) from the
//! counters and the tick loop's snapshot, and the thread that publishes it
//! at 1 Hz and at once on watchdog events.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use futures::future::Either;
use msgs::diagnostics as key;
use msgs::param_table::Choice;
use msgs::{qos, DiagnosticArray, DiagnosticStatus, Header, KeyValue, RosMessage};
use ros2_client::{Name, Node, Publisher};
use tracing::warn;

use super::{Shared, Snapshot};
use crate::config::{Mode, SimConfig};
use crate::params::FallbackKind;
use crate::stats::{get, Reject, Stats};
use crate::supervisor::{Fallback, WatchdogState};
use crate::wire::state_stamp;

fn kv(key: &str, v: impl ToString) -> KeyValue {
    KeyValue::new(key, v)
}

/// What a fallback does, for a status message.
fn fallback_text(f: &Fallback) -> String {
    match f {
        Fallback::Zero => "zero torque".to_owned(),
        Fallback::Damp { gain_nm_s_per_rad } => {
            format!("damping, {gain_nm_s_per_rad} N·m·s/rad")
        }
    }
}

/// Everything one diagnostics array is built from, copied out of the shared
/// state by the caller.
pub(super) struct DiagInput<'a> {
    /// The node name, prefix of every status name.
    pub node_name: &'a str,
    /// Loop mode.
    pub mode: Mode,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// The joints, comma-separated, for `hardware_id`.
    pub joint: &'a str,
    /// The counters.
    pub stats: &'a Stats,
    /// The tick loop's snapshot (watchdog, active controller, fallback).
    pub snap: &'a Snapshot,
    /// Sim time of the last tick, s.
    pub sim_time_s: f64,
    /// Controllers heard: (name, commands, last tick).
    pub heard: &'a [(String, u64, u64)],
    /// The status naming this sim's instance and any other sim publishing
    /// the state topic (built by [`super::sources::OtherSims::status`]).
    pub instance: DiagnosticStatus,
}

/// The watchdog status: level and message, from the watchdog's state.
fn watchdog_status(snap: &Snapshot) -> (u8, String) {
    let fb = &snap.fallback;
    match snap.watchdog {
        Some(WatchdogState::Lost) => (
            DiagnosticStatus::ERROR,
            format!(
                "active controller '{}' lost: fallback '{}' ({}) applied",
                snap.lost_controller.as_deref().unwrap_or(&snap.active),
                FallbackKind::of_fallback(fb).name(),
                fallback_text(fb)
            ),
        ),
        Some(WatchdogState::Stale(_)) => (
            DiagnosticStatus::WARN,
            format!(
                "active controller '{}' stale: holding its last command",
                snap.active
            ),
        ),
        Some(WatchdogState::WaitingFirstCommand) => (
            DiagnosticStatus::WARN,
            format!(
                "waiting for the first command of '{}': fallback ({}) applied",
                snap.active,
                fallback_text(fb)
            ),
        ),
        Some(WatchdogState::NoController) => (
            DiagnosticStatus::WARN,
            format!(
                "no active controller: fallback ({}) applied",
                fallback_text(fb)
            ),
        ),
        Some(WatchdogState::Ok) | None => {
            (DiagnosticStatus::OK, format!("'{}' in charge", snap.active))
        }
    }
}

/// Build the diagnostics array (pure: no locks, no DDS).
pub(super) fn build(d: &DiagInput) -> DiagnosticArray {
    let s = d.stats;
    let snap = d.snap;
    let lat = s.command_latency.quantiles();
    let jit = s.tick_jitter.quantiles();
    let hw = format!("ode:{}", d.joint);
    let status_name = |suffix: &str| format!("{}: {suffix}", d.node_name);
    let loop_level = if get(&s.overruns) > 0 {
        DiagnosticStatus::WARN
    } else {
        DiagnosticStatus::OK
    };
    let loop_status = DiagnosticStatus {
        level: loop_level,
        name: status_name(key::status::LOOP),
        message: format!(
            "{} at {} Hz{}",
            d.mode.name(),
            d.rate_hz,
            if snap.paused { ", paused" } else { "" }
        ),
        hardware_id: hw.clone(),
        values: vec![
            kv(key::TICKS, get(&s.ticks)),
            kv(key::SIM_TIME_S, format!("{:.6}", d.sim_time_s)),
            kv(key::OVERRUNS, get(&s.overruns)),
            kv(key::PUBLISH_FAILURES, get(&s.publish_failures)),
            kv(key::TICK_JITTER_P50_US, jit.p50_us),
            kv(key::TICK_JITTER_P99_US, jit.p99_us),
            kv(key::TICK_JITTER_MAX_US, jit.max_us),
            kv(key::PAUSED, snap.paused),
        ],
    };
    let mut cmd_values = vec![
        kv(key::COMMAND_LATENCY_P50_US, lat.p50_us),
        kv(key::COMMAND_LATENCY_P99_US, lat.p99_us),
        kv(key::COMMAND_LATENCY_MAX_US, lat.max_us),
        kv(key::COMMAND_LATENCY_SAMPLES, lat.count),
        kv(key::APPLIED_COMMANDS, get(&s.applied_commands)),
        kv(key::STANDBY_COMMANDS, get(&s.standby_commands)),
        kv(key::STALE_TICKS, get(&s.stale_ticks)),
        kv(key::FALLBACK_TICKS, get(&s.fallback_ticks)),
        kv(key::REJECTED_TOTAL, s.rejected_total()),
    ];
    for r in Reject::ALL {
        cmd_values.push(kv(
            &format!("{}{}", key::REJECTED_COMMAND_PREFIX, r.label()),
            s.rejected_commands(r),
        ));
    }
    for (name, count, _) in d.heard {
        cmd_values.push(kv(&format!("{}{name}", key::HEARD_PREFIX), count));
    }
    let rejected = s.rejected_total();
    let commands = DiagnosticStatus {
        level: DiagnosticStatus::OK,
        name: status_name(key::status::COMMANDS),
        message: if rejected > 0 {
            format!("{rejected} messages rejected")
        } else {
            "all commands valid".into()
        },
        hardware_id: hw.clone(),
        values: cmd_values,
    };
    let (wd_level, wd_message) = watchdog_status(snap);
    let watchdog = DiagnosticStatus {
        level: wd_level,
        name: status_name(key::status::WATCHDOG),
        message: wd_message,
        hardware_id: hw.clone(),
        values: vec![
            kv(key::ACTIVE_CONTROLLER, &snap.active),
            kv(key::STATE, snap.watchdog.map_or("", |w| w.label())),
            kv(
                key::LOST_CONTROLLER,
                snap.lost_controller.clone().unwrap_or_default(),
            ),
            kv(
                key::FALLBACK,
                FallbackKind::of_fallback(&snap.fallback).name(),
            ),
            kv(key::LOST_EVENTS, get(&s.lost_events)),
            kv(key::SWITCHES, get(&s.switches)),
            kv(key::LAST_EVENT, &snap.last_event),
        ],
    };
    let mut imp_values = vec![kv(key::APPLIED, get(&s.impulses_applied))];
    for r in Reject::ALL {
        imp_values.push(kv(
            &format!("{}{}", key::REJECTED_IMPULSE_PREFIX, r.label()),
            s.rejected_impulses(r),
        ));
    }
    let impulses = DiagnosticStatus {
        level: DiagnosticStatus::OK,
        name: status_name(key::status::IMPULSES),
        message: format!("{} applied", get(&s.impulses_applied)),
        hardware_id: hw.clone(),
        values: imp_values,
    };
    DiagnosticArray {
        header: Header::new(state_stamp(d.sim_time_s), ""),
        status: vec![
            loop_status,
            commands,
            watchdog,
            impulses,
            d.instance.clone(),
        ],
    }
}

/// Copy the shared state out and build the array.
fn diagnostics(cfg: &SimConfig, joint: &str, sh: &Shared) -> DiagnosticArray {
    let snap = sh
        .snapshot
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone();
    let heard = sh.gate.sources();
    let prefix = cfg.status_prefix();
    build(&DiagInput {
        node_name: &prefix,
        mode: cfg.mode,
        rate_hz: cfg.rate_hz,
        joint,
        stats: &sh.stats,
        snap: &snap,
        sim_time_s: f64::from_bits(sh.sim_time_bits.load(Ordering::Relaxed)),
        heard: &heard,
        instance: sh.other_sims.status(&prefix, &format!("ode:{joint}")),
    })
}

pub(super) fn start_diagnostics(
    node: &mut Node,
    cfg: &SimConfig,
    joints: &'static [&'static str],
    shared: Arc<Shared>,
    events: smol::channel::Receiver<()>,
) -> anyhow::Result<()> {
    let joint = joints.join(",");
    let n = Name::parse(&cfg.names.diagnostics).context("diagnostics topic name")?;
    let t = node
        .create_topic(&n, DiagnosticArray::type_name(), &qos::diagnostics())
        .context("diagnostics topic")?;
    let publisher: Publisher<DiagnosticArray> = node
        .create_publisher(&t, Some(qos::diagnostics()))
        .context("diagnostics publisher")?;
    let cfg = cfg.clone();
    msgs::sched::spawn_helper("sim-diagnostics", move || {
        smol::block_on(async {
            let mut next = Instant::now() + Duration::from_secs(1);
            loop {
                let timer = smol::Timer::at(next);
                match futures::future::select(Box::pin(events.recv()), timer).await {
                    Either::Left((Err(_), _)) => return,
                    Either::Left((Ok(()), _)) => {}
                    Either::Right(_) => next += Duration::from_secs(1),
                }
                if let Err(e) = publisher.publish(diagnostics(&cfg, &joint, &shared)) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::inc;

    fn snap(watchdog: WatchdogState, fallback: Fallback) -> Snapshot {
        Snapshot {
            active: "lqr".into(),
            watchdog: Some(watchdog),
            lost_controller: Some("lqr".into()),
            fallback,
            ..Snapshot::default()
        }
    }

    fn array(snap: &Snapshot, stats: &Stats) -> DiagnosticArray {
        build(&DiagInput {
            node_name: "sim",
            mode: Mode::Realtime,
            rate_hz: 30.0,
            joint: "ankle",
            stats,
            snap,
            sim_time_s: 1.5,
            heard: &[("lqr".into(), 7, 3)],
            instance: DiagnosticStatus {
                name: "sim: instance".into(),
                ..DiagnosticStatus::default()
            },
        })
    }

    fn status<'a>(a: &'a DiagnosticArray, suffix: &str) -> &'a DiagnosticStatus {
        a.status
            .iter()
            .find(|s| s.name == format!("sim: {suffix}"))
            .unwrap()
    }

    fn value<'a>(s: &'a DiagnosticStatus, k: &str) -> &'a str {
        &s.values.iter().find(|v| v.key == k).unwrap().value
    }

    #[test]
    fn the_lost_message_names_the_current_fallback() {
        let stats = Stats::default();
        let damp = Fallback::Damp {
            gain_nm_s_per_rad: 2.5,
        };
        let a = array(&snap(WatchdogState::Lost, damp), &stats);
        let w = status(&a, key::status::WATCHDOG);
        assert_eq!(w.level, DiagnosticStatus::ERROR);
        assert!(w.message.contains("fallback 'damp'"), "{}", w.message);
        assert!(w.message.contains("2.5"), "{}", w.message);
        assert_eq!(value(w, key::FALLBACK), "damp");
        assert_eq!(value(w, key::STATE), "lost");
        let a = array(&snap(WatchdogState::Lost, Fallback::Zero), &stats);
        assert!(status(&a, key::status::WATCHDOG)
            .message
            .contains("fallback 'zero' (zero torque)"));
    }

    #[test]
    fn waiting_and_no_controller_describe_the_fallback_applied() {
        let stats = Stats::default();
        let damp = Fallback::Damp {
            gain_nm_s_per_rad: 5.0,
        };
        for st in [
            WatchdogState::WaitingFirstCommand,
            WatchdogState::NoController,
        ] {
            let a = array(&snap(st, damp), &stats);
            let w = status(&a, key::status::WATCHDOG);
            assert_eq!(w.level, DiagnosticStatus::WARN);
            assert!(w.message.contains("damping"), "{}", w.message);
            assert!(!w.message.contains("zero torque"), "{}", w.message);
        }
        let a = array(&snap(WatchdogState::Stale(1), damp), &stats);
        assert_eq!(
            value(status(&a, key::status::WATCHDOG), key::STATE),
            "stale"
        );
        let a = array(&snap(WatchdogState::Ok, damp), &stats);
        assert_eq!(
            status(&a, key::status::WATCHDOG).level,
            DiagnosticStatus::OK
        );
    }

    #[test]
    fn counters_land_under_their_keys() {
        let stats = Stats::default();
        inc(&stats.ticks);
        inc(&stats.ticks);
        inc(&stats.overruns);
        stats.reject_command(Reject::Late);
        let a = array(&snap(WatchdogState::Ok, Fallback::Zero), &stats);
        let l = status(&a, key::status::LOOP);
        assert_eq!(value(l, key::TICKS), "2");
        assert_eq!(l.level, DiagnosticStatus::WARN, "an overrun warns");
        let c = status(&a, key::status::COMMANDS);
        assert_eq!(
            value(c, &format!("{}late", key::REJECTED_COMMAND_PREFIX)),
            "1"
        );
        assert_eq!(value(c, &format!("{}lqr", key::HEARD_PREFIX)), "7");
        assert_eq!(value(c, key::REJECTED_TOTAL), "1");
        assert_eq!(a.header.stamp, state_stamp(1.5));
    }
}
