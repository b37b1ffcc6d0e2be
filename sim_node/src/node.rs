//! The ROS 2 adapter of the sim: wires the ODE [`Scenario`], the
//! [`Supervisor`] and the fixed-grid clock to DDS topics, parameters and
//! services. Everything that decides *what* to apply lives in the pure modules;
//! this file only moves data between them and the wire.
//!
//! Threads: the tick loop (this module's [`run`], which owns the scenario and
//! the topic endpoints), the ros2-client spinner (parameter services), a
//! service thread (`~/pause`, `~/step`, `~/reset`), and a diagnostics thread
//! (`/diagnostics` at 1 Hz and at once on watchdog events). Only atomics and
//! channels cross between them, so services and parameters answer while the
//! loop runs flat out.

use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context as _};
use futures::{future::Either, StreamExt};
use msgs::{
    qos, topics, Clock, DiagnosticArray, DiagnosticStatus, Header, JointState, KeyValue,
    RosMessage, RosService, SetBool, StringMsg, Time, Trigger, TriggerResponse, WrenchStamped,
};
use ros2_client::{
    Name, Node, NodeName, NodeOptions, ParameterValue, Publisher, ServiceMapping, Subscription,
};
use sim_core::{Actuation, Scenario, TickInput, TickOutput};
use tracing::{error, info, warn};

use crate::config::{Mode, SimConfig};
use crate::schedule;
use crate::stats::{get, inc, Reject, Stats};
use crate::supervisor::{Decision, Fallback, Source, Supervisor, SwitchGate, WatchdogConfig};
use crate::timing::{sleep_until, Grid};
use crate::wire::{self, Limits};

/// Parameters that describe the run and cannot change once it started.
const READ_ONLY: &[&str] = &[
    "scenario",
    "mode",
    "rate_hz",
    "substeps",
    "command_deadline_ms",
    "lockstep_timeout_ms",
    "joint_name",
    "mass_kg",
    "length_m",
    "gravity",
    "erp",
    "cfm",
    "stepper",
    "max_torque_nm",
    "max_velocity_rad_s",
    "plant_b",
];

/// A request from a service to the tick loop.
enum Control {
    Pause(bool),
    Step,
    Reset,
}

struct ControlRequest {
    what: Control,
    reply: smol::channel::Sender<(bool, String)>,
}

/// What the diagnostics thread shows besides the counters; written by the
/// tick loop only when something changes.
#[derive(Clone, Debug, Default)]
struct Snapshot {
    active: String,
    watchdog: String,
    lost_controller: Option<String>,
    paused: bool,
    last_event: String,
}

struct Shared {
    stats: Stats,
    snapshot: Mutex<Snapshot>,
    sim_time_bits: AtomicU64,
    gate: Arc<SwitchGate>,
    /// Watchdog parameters changed over the parameter service; picked up at
    /// the next tick boundary.
    watchdog_cfg: Mutex<WatchdogConfig>,
    watchdog_dirty: AtomicBool,
    started: AtomicBool,
    shutdown: Arc<AtomicBool>,
}

impl Shared {
    fn snapshot(&self, f: impl FnOnce(&mut Snapshot)) {
        f(&mut self.snapshot.lock().unwrap_or_else(|e| e.into_inner()));
    }
}

fn wall_now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

fn stamp_of(sim_time_s: f64) -> Time {
    Time::from_secs_f64(sim_time_s).unwrap_or(Time::ZERO)
}

fn declared_parameters(
    cfg: &SimConfig,
    joint: &str,
    plant: sim_core::Plant,
) -> Vec<(&'static str, ParameterValue)> {
    use ParameterValue::*;
    let common = match &cfg.scenario {
        sim_core::ScenarioConfig::Ankle(a) => &a.common,
        sim_core::ScenarioConfig::FallingBody(b) => &b.common,
    };
    let mut p = vec![
        ("active_controller", String(cfg.active.clone())),
        ("fallback", String(cfg.fallback_name.clone())),
        ("fallback_damping", Double(cfg.fallback_damping)),
        (
            "failover",
            String(cfg.watchdog.failover.clone().unwrap_or_default()),
        ),
        (
            "command_timeout_ticks",
            Integer(i64::from(cfg.watchdog.command_timeout_ticks)),
        ),
        (
            "scenario",
            String(
                match cfg.scenario_kind {
                    crate::config::ScenarioKind::Ankle => "ankle",
                    crate::config::ScenarioKind::FallingBody => "falling_body",
                }
                .into(),
            ),
        ),
        ("mode", String(cfg.mode.label().into())),
        ("rate_hz", Double(cfg.rate_hz)),
        ("substeps", Integer(i64::from(cfg.substeps))),
        (
            "command_deadline_ms",
            Double(cfg.command_deadline_s * 1000.0),
        ),
        (
            "lockstep_timeout_ms",
            Double(cfg.lockstep_timeout_s * 1000.0),
        ),
        ("joint_name", String(joint.into())),
        ("erp", Double(common.erp)),
        ("cfm", Double(common.cfm)),
        (
            "stepper",
            String(
                match common.stepper {
                    sim_core::Stepper::Step => "step",
                    sim_core::Stepper::QuickStep { .. } => "quick_step",
                }
                .into(),
            ),
        ),
        ("max_torque_nm", Double(cfg.max_torque_nm)),
        ("max_velocity_rad_s", Double(cfg.max_velocity_rad_s)),
    ];
    if let sim_core::Plant::FallingBody { b } = plant {
        // What `controller_node --scenario falling_body --b B` needs.
        p.push(("plant_b", Double(b)));
    }
    if let sim_core::ScenarioConfig::Ankle(a) = &cfg.scenario {
        p.push(("mass_kg", Double(a.mass_kg)));
        p.push(("length_m", Double(a.length_m)));
        p.push(("gravity", Double(a.gravity_m_s2)));
    }
    p
}

/// The parameter validator: runs on the spinner thread for every set request
/// (and once per declared value at start-up, before `started`).
fn validate_param(shared: &Shared, name: &str, value: &ParameterValue) -> Result<(), String> {
    if !shared.started.load(Ordering::Acquire) {
        return Ok(());
    }
    if READ_ONLY.contains(&name) {
        return Err(format!("parameter '{name}' is read-only after start"));
    }
    let cfg = shared
        .watchdog_cfg
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone();
    match (name, value) {
        ("active_controller", ParameterValue::String(s)) => {
            shared.gate.validate(s).map_err(String::from)
        }
        ("fallback", ParameterValue::String(s)) => {
            let gain = match cfg.fallback {
                Fallback::Damp { gain_nm_s_per_rad } => gain_nm_s_per_rad,
                Fallback::Zero => 5.0,
            };
            Fallback::parse(s, gain).map(|_| ()).map_err(String::from)
        }
        ("fallback_damping", ParameterValue::Double(g)) => Fallback::parse("damp", *g)
            .map(|_| ())
            .map_err(String::from),
        ("failover", ParameterValue::String(_)) => Ok(()),
        ("command_timeout_ticks", ParameterValue::Integer(n)) => {
            if (1..=1_000_000).contains(n) {
                Ok(())
            } else {
                Err(format!(
                    "command_timeout_ticks must be in 1..=1000000, got {n}"
                ))
            }
        }
        _ => Ok(()),
    }
}

/// The parameter set action: queue what the tick loop must pick up.
fn apply_param(
    shared: &Shared,
    damping: &Mutex<f64>,
    name: &str,
    value: &ParameterValue,
) -> Result<(), String> {
    let started = shared.started.load(Ordering::Acquire);
    match (name, value) {
        ("active_controller", ParameterValue::String(s)) if started => {
            shared.gate.request(s)?;
        }
        ("fallback", ParameterValue::String(s)) if started => {
            let g = *damping.lock().unwrap_or_else(|e| e.into_inner());
            let fb = Fallback::parse(s, g)?;
            shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .fallback = fb;
            shared.watchdog_dirty.store(true, Ordering::Release);
        }
        ("fallback_damping", ParameterValue::Double(g)) if started => {
            *damping.lock().unwrap_or_else(|e| e.into_inner()) = *g;
            let mut w = shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner());
            if let Fallback::Damp { .. } = w.fallback {
                w.fallback = Fallback::Damp {
                    gain_nm_s_per_rad: *g,
                };
            }
            shared.watchdog_dirty.store(true, Ordering::Release);
        }
        ("failover", ParameterValue::String(s)) if started => {
            shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .failover = (!s.is_empty()).then(|| s.clone());
            shared.watchdog_dirty.store(true, Ordering::Release);
        }
        ("command_timeout_ticks", ParameterValue::Integer(n)) if started => {
            shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .command_timeout_ticks = *n as u32;
            shared.watchdog_dirty.store(true, Ordering::Release);
        }
        _ => {}
    }
    Ok(())
}

/// Endpoints owned by the tick loop.
struct Endpoints {
    states: Publisher<JointState>,
    clock: Publisher<Clock>,
    active: Publisher<StringMsg>,
    impulses: Subscription<WrenchStamped>,
}

/// One row of the optional `--latency-log` CSV.
#[derive(Clone, Copy)]
struct TickRecord {
    tick: u64,
    /// State publish → accepted active command, µs (`u32::MAX`: none in time).
    latency_us: u32,
    /// Tick start after its grid time, µs (real-time mode).
    lateness_us: u32,
    source: u8,
}

/// The tick loop and everything it owns.
struct Sim {
    cfg: SimConfig,
    scenario: Scenario,
    joint: &'static str,
    sup: Supervisor,
    shared: Arc<Shared>,
    ep: Endpoints,
    node: Node,
    diag_events: smol::channel::Sender<()>,
    limits: Limits,
    last_state: TickOutput,
    log: Vec<TickRecord>,
    period: Duration,
    /// The watchdog label last shown in diagnostics.
    last_watchdog: Option<&'static str>,
}

/// Run the sim node until `--duration`, SIGINT or SIGTERM.
pub fn run(cfg: SimConfig) -> anyhow::Result<()> {
    let scenario = Scenario::new(&cfg.scenario).context("scenario")?;
    let joint = scenario.joint_name();

    let shutdown = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&shutdown)).context("signal handler")?;
    }

    // A controller counts as alive for a switch if heard within the last 2 s.
    let recent_ticks = (cfg.rate_hz * 2.0).ceil().max(10.0) as u64;
    let gate = SwitchGate::new(recent_ticks);
    let shared = Arc::new(Shared {
        stats: Stats::default(),
        snapshot: Mutex::new(Snapshot {
            active: cfg.active.clone(),
            ..Snapshot::default()
        }),
        sim_time_bits: AtomicU64::new(0),
        gate: Arc::clone(&gate),
        watchdog_cfg: Mutex::new(cfg.watchdog.clone()),
        watchdog_dirty: AtomicBool::new(false),
        started: AtomicBool::new(false),
        shutdown: Arc::clone(&shutdown),
    });

    let ctx = msgs::ros_context().context("ROS context")?;
    let mut opts = NodeOptions::new().enable_rosout(true);
    for (name, value) in declared_parameters(&cfg, joint, scenario.plant()) {
        opts = opts.declare_parameter(name, value);
    }
    let v_shared = Arc::clone(&shared);
    let a_shared = Arc::clone(&shared);
    let damping = Arc::new(Mutex::new(cfg.fallback_damping));
    let opts = opts
        .parameter_validator(Box::new(move |n, v| validate_param(&v_shared, n, v)))
        .parameter_set_action(Box::new(move |n, v| apply_param(&a_shared, &damping, n, v)));
    let mut node = ctx
        .new_node(
            NodeName::new("/", &cfg.node_name)
                .map_err(|e| anyhow::anyhow!("bad node name '{}': {e:?}", cfg.node_name))?,
            opts,
        )
        .map_err(|e| anyhow::anyhow!("creating node: {e}"))?;

    let (ep, commands) = make_endpoints(&mut node, Duration::from_secs_f64(cfg.period_s()))?;
    let (ctl_tx, ctl_rx) = smol::channel::bounded::<ControlRequest>(16);
    start_services(&mut node, &cfg.node_name, ctl_tx)?;
    let (diag_tx, diag_rx) = smol::channel::bounded::<()>(16);
    start_diagnostics(&mut node, &cfg, joint, Arc::clone(&shared), diag_rx)?;

    msgs::context::spawn_spinner(&mut node)?;
    shared.started.store(true, Ordering::Release);

    let period = Duration::from_secs_f64(cfg.period_s());
    let log_capacity = if cfg.latency_log.is_some() {
        cfg.duration_s
            .map(|d| (d * cfg.rate_hz) as usize + 16)
            .unwrap_or(1 << 20)
            .min(1 << 24)
    } else {
        0
    };
    let sup = Supervisor::new(cfg.watchdog.clone(), gate, &cfg.active);
    let limits = Limits {
        max_torque_nm: cfg.max_torque_nm,
        max_velocity_rad_s: cfg.max_velocity_rad_s,
    };
    let last_state = scenario.state();
    let mut sim = Sim {
        cfg,
        scenario,
        joint,
        sup,
        shared,
        ep,
        node,
        diag_events: diag_tx,
        limits,
        last_state,
        log: Vec::with_capacity(log_capacity),
        period,
        last_watchdog: None,
    };
    info!(
        "sim '{}' up: {} scenario, joint '{}', {} mode at {} Hz, {} substeps, active '{}'",
        sim.cfg.node_name,
        match sim.cfg.scenario_kind {
            crate::config::ScenarioKind::Ankle => "ankle",
            crate::config::ScenarioKind::FallingBody => "falling_body",
        },
        joint,
        sim.cfg.mode.label(),
        sim.cfg.rate_hz,
        sim.cfg.substeps,
        sim.cfg.active
    );
    info!("plant: {:?}", sim.scenario.plant());
    sim.publish_active();
    let result = sim.run_loop(&ctl_rx, &commands);
    sim.write_log()?;
    let s = &sim.shared.stats;
    info!(
        "sim stopped after {} ticks: {} overruns, {} stale, {} fallback, {} rejected",
        get(&s.ticks),
        get(&s.overruns),
        get(&s.stale_ticks),
        get(&s.fallback_ticks),
        s.rejected_total()
    );
    result
}

fn make_endpoints(
    node: &mut Node,
    period: Duration,
) -> anyhow::Result<(Endpoints, Subscription<JointState>)> {
    // The tick loop's reliable writers may block at most a tenth of a period
    // when a slow reader fills their window (then the sample is dropped and
    // counted), never msgs' default 5 ms (5 ticks at 1 kHz). Same QoS policy
    // otherwise: how long to block is local and does not affect matching.
    let on_tick = |q: ros2_client::QosProfile| {
        q.reliability_reliable(ros2_client::qos::WhenFull::Wait(period / 10))
    };
    fn topic<M: RosMessage>(
        node: &mut Node,
        name: &str,
        q: &ros2_client::QosProfile,
    ) -> anyhow::Result<ros2_client::dds::rustdds::Topic> {
        let n = Name::parse(name).map_err(|e| anyhow::anyhow!("topic {name}: {e:?}"))?;
        node.create_topic(&n, M::type_name(), q)
            .map_err(|e| anyhow::anyhow!("topic {name}: {e:?}"))
    }
    let t = topic::<JointState>(node, topics::JOINT_STATES, &qos::state())?;
    let states = node
        .create_publisher(&t, Some(on_tick(qos::state())))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let t = topic::<Clock>(node, topics::CLOCK, &qos::clock())?;
    let clock = node
        .create_publisher(&t, Some(on_tick(qos::clock())))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let t = topic::<StringMsg>(node, topics::ACTIVE_CONTROLLER, &qos::active_controller())?;
    let active = node
        .create_publisher(&t, Some(qos::active_controller()))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let t = topic::<JointState>(node, topics::JOINT_COMMAND, &qos::command())?;
    let commands: Subscription<JointState> = node
        .create_subscription(&t, Some(qos::command()))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let t = topic::<WrenchStamped>(node, topics::IMPULSE, &qos::impulse())?;
    let impulses = node
        .create_subscription(&t, Some(qos::impulse()))
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    Ok((
        Endpoints {
            states,
            clock,
            active,
            impulses,
        },
        commands,
    ))
}

/// `~/pause` (SetBool), `~/step` and `~/reset` (Trigger), served on a thread
/// of their own; each request is forwarded to the tick loop and answered with
/// what the loop did (or an error after 5 s, so a client never hangs).
fn start_services(
    node: &mut Node,
    node_name: &str,
    ctl: smol::channel::Sender<ControlRequest>,
) -> anyhow::Result<()> {
    let sname = |s: &str| {
        Name::new(&format!("/{node_name}"), s).map_err(|e| anyhow::anyhow!("service {s}: {e:?}"))
    };
    let pause = node
        .create_server::<<SetBool as RosService>::Request, <SetBool as RosService>::Response>(
            ServiceMapping::Enhanced,
            &sname("pause")?,
            &SetBool::type_name(),
            qos::service(),
            qos::service(),
        )
        .map_err(|e| anyhow::anyhow!("pause service: {e:?}"))?;
    let step = node
        .create_server::<<Trigger as RosService>::Request, TriggerResponse>(
            ServiceMapping::Enhanced,
            &sname("step")?,
            &Trigger::type_name(),
            qos::service(),
            qos::service(),
        )
        .map_err(|e| anyhow::anyhow!("step service: {e:?}"))?;
    let reset = node
        .create_server::<<Trigger as RosService>::Request, TriggerResponse>(
            ServiceMapping::Enhanced,
            &sname("reset")?,
            &Trigger::type_name(),
            qos::service(),
            qos::service(),
        )
        .map_err(|e| anyhow::anyhow!("reset service: {e:?}"))?;

    std::thread::Builder::new()
        .name("sim-services".into())
        .spawn(move || {
            async fn ask(
                ctl: &smol::channel::Sender<ControlRequest>,
                what: Control,
            ) -> (bool, String) {
                let (tx, rx) = smol::channel::bounded(1);
                if ctl.send(ControlRequest { what, reply: tx }).await.is_err() {
                    return (false, "sim is shutting down".into());
                }
                let timeout = smol::Timer::after(Duration::from_secs(5));
                match futures::future::select(Box::pin(rx.recv()), timeout).await {
                    Either::Left((Ok(r), _)) => r,
                    Either::Left((Err(_), _)) => (false, "sim is shutting down".into()),
                    Either::Right(_) => (false, "sim did not answer within 5 s".into()),
                }
            }
            let pause_loop = async {
                let mut s = std::pin::pin!(pause.receive_request_stream());
                while let Some(r) = s.next().await {
                    if let Ok((id, req)) = r {
                        let (success, message) = ask(&ctl, Control::Pause(req.data)).await;
                        let _ = pause
                            .async_send_response(id, msgs::SetBoolResponse { success, message })
                            .await;
                    }
                }
            };
            let step_loop = async {
                let mut s = std::pin::pin!(step.receive_request_stream());
                while let Some(r) = s.next().await {
                    if let Ok((id, _)) = r {
                        let (success, message) = ask(&ctl, Control::Step).await;
                        let _ = step
                            .async_send_response(id, TriggerResponse { success, message })
                            .await;
                    }
                }
            };
            let reset_loop = async {
                let mut s = std::pin::pin!(reset.receive_request_stream());
                while let Some(r) = s.next().await {
                    if let Ok((id, _)) = r {
                        let (success, message) = ask(&ctl, Control::Reset).await;
                        let _ = reset
                            .async_send_response(id, TriggerResponse { success, message })
                            .await;
                    }
                }
            };
            smol::block_on(futures::future::join3(pause_loop, step_loop, reset_loop));
        })
        .context("spawn services")?;
    Ok(())
}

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
        hardware_id: hw,
        values: imp_values,
    };
    DiagnosticArray {
        header: Header::new(stamp_of(sim_time), ""),
        status: vec![loop_status, commands, watchdog, impulses],
    }
}

fn start_diagnostics(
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

/// The async stream of `/joint_command` samples.
trait CommandStream:
    futures::Stream<Item = ros2_client::ReadResult<(JointState, ros2_client::MessageInfo)>> + Unpin
{
}
impl<T> CommandStream for T where
    T: futures::Stream<Item = ros2_client::ReadResult<(JointState, ros2_client::MessageInfo)>>
        + Unpin
{
}

/// What a service request asks the loop to do next.
enum After {
    Nothing,
    Resumed,
    Step(smol::channel::Sender<(bool, String)>),
    Reset,
}

/// Outcome of waiting for the active command.
enum Waited {
    Got,
    Timeout,
    Shutdown,
}

/// Count a failed publish; log the 1st, 2nd, 4th, 8th... so a slow
/// subscriber cannot flood the log from the tick loop.
fn publish_failed(stats: &Stats, topic: &str, e: impl std::fmt::Debug) {
    let n = stats.publish_failures.fetch_add(1, Ordering::Relaxed) + 1;
    if n.is_power_of_two() {
        warn!("publishing {topic} failed ({n} failures so far): {e:?}");
    }
}

impl Sim {
    fn publish_active(&self) {
        if let Err(e) = self.ep.active.publish(StringMsg::new(self.sup.active())) {
            warn!("publishing /active_controller failed: {e:?}");
        }
    }

    fn publish_state(&self) {
        let st = &self.last_state;
        let stamp = stamp_of(st.sim_time_s);
        let msg = JointState::single(
            Header::new(stamp, ""),
            self.joint,
            st.theta_rad,
            st.omega_rad_s,
            st.applied_torque_nm,
        );
        if let Err(e) = self.ep.states.publish(msg) {
            publish_failed(&self.shared.stats, topics::JOINT_STATES, e);
        }
        if let Err(e) = self.ep.clock.publish(Clock { clock: stamp }) {
            publish_failed(&self.shared.stats, topics::CLOCK, e);
        }
    }

    /// Validate one decoded command and hand it to the supervisor.
    fn handle_command(&mut self, msg: &JointState) {
        let s = &self.shared.stats;
        match wire::validate_command(msg, self.joint, self.limits) {
            Err(r) => s.reject_command(r),
            Ok(c) => match self.sup.offer(c.source, c.stamp_ns, c.actuation) {
                crate::supervisor::Offer::Accepted => inc(&s.applied_commands),
                crate::supervisor::Offer::Standby => inc(&s.standby_commands),
                crate::supervisor::Offer::Duplicate => s.reject_command(Reject::Duplicate),
                crate::supervisor::Offer::WrongStamp => s.reject_command(Reject::WrongStamp),
                crate::supervisor::Offer::Late => s.reject_command(Reject::Late),
                crate::supervisor::Offer::TooManySources => {
                    s.reject_command(Reject::TooManySources)
                }
            },
        }
    }

    /// Wait for the active controller's command until `deadline`, calling
    /// `on_retry` every `retry` (lockstep republishes the state there).
    fn wait_for_command(
        &mut self,
        stream: &mut impl CommandStream,
        deadline: Instant,
        retry: Option<Duration>,
    ) -> Waited {
        if self.sup.active().is_empty() {
            return Waited::Timeout;
        }
        let mut next_retry = retry.map(|r| Instant::now() + r);
        while !self.sup.has_command() {
            if self.shared.shutdown.load(Ordering::Relaxed) {
                return Waited::Shutdown;
            }
            let now = Instant::now();
            if now >= deadline {
                return Waited::Timeout;
            }
            // Wake at least every 100 ms to notice SIGINT.
            let mut wake = deadline.min(now + Duration::from_millis(100));
            if let Some(r) = next_retry {
                wake = wake.min(r);
            }
            let got = smol::block_on(futures::future::select(
                stream.next(),
                smol::Timer::at(wake),
            ));
            match got {
                Either::Left((Some(Ok((msg, _info))), _)) => self.handle_command(&msg),
                Either::Left((Some(Err(e)), _)) => {
                    self.shared.stats.reject_command(Reject::Undecodable);
                    tracing::debug!("undecodable /joint_command sample: {e:?}");
                }
                Either::Left((None, _)) => return Waited::Timeout,
                Either::Right(_) => {
                    if let (Some(r), Some(at)) = (retry, next_retry) {
                        if Instant::now() >= at {
                            self.publish_state();
                            next_retry = Some(Instant::now() + r);
                        }
                    }
                }
            }
        }
        Waited::Got
    }

    /// Drain what is already queued on `/joint_command` without waiting, so
    /// standby traffic never piles up (bounded per tick).
    fn drain_commands(&mut self, commands: &Subscription<JointState>) {
        for _ in 0..256 {
            match commands.take() {
                Ok(Some((msg, _))) => self.handle_command(&msg),
                Ok(None) => break,
                Err(_) => self.shared.stats.reject_command(Reject::Undecodable),
            }
        }
    }

    /// World-frame impulse torque for this tick: the topic plus the schedule.
    fn collect_impulses(&mut self, tick: u64) -> [f64; 3] {
        let mut total = [0.0; 3];
        let sim_ns = stamp_of(self.last_state.sim_time_s).to_nanos();
        let wall_ns = wall_now_ns();
        for _ in 0..256 {
            match self.ep.impulses.take() {
                Ok(Some((msg, _))) => {
                    match wire::validate_impulse(&msg, sim_ns, wall_ns, self.cfg.max_torque_nm) {
                        Ok(t) => {
                            for i in 0..3 {
                                total[i] += t[i];
                            }
                            inc(&self.shared.stats.impulses_applied);
                        }
                        Err(r) => self.shared.stats.reject_impulse(r),
                    }
                }
                Ok(None) => break,
                Err(_) => self.shared.stats.reject_impulse(Reject::Undecodable),
            }
        }
        let scheduled = schedule::torque_at_tick(&self.cfg.impulses, tick, self.cfg.period_s());
        if scheduled != 0.0 {
            let axis = self.scenario.joint_axis_world();
            for i in 0..3 {
                total[i] += scheduled * axis[i];
            }
            inc(&self.shared.stats.impulses_applied);
        }
        total
    }

    fn note_decision(&mut self, d: &Decision) {
        let s = &self.shared.stats;
        match d.source {
            Source::Active => {}
            Source::Held => inc(&s.stale_ticks),
            Source::Fallback => inc(&s.fallback_ticks),
        }
        let label = d.watchdog.label();
        // Compared locally: the snapshot mutex is taken only on a change.
        let changed = self.last_watchdog != Some(label);
        self.last_watchdog = Some(label);
        if d.became_lost {
            inc(&s.lost_events);
            let fb = self.cfg.fallback_name.clone();
            error!(
                "active controller '{}' lost after {} stale ticks: applying fallback '{}'",
                self.sup.active(),
                self.sup.config().command_timeout_ticks,
                fb
            );
            let active = self.sup.active().to_owned();
            self.shared.snapshot(|snap| {
                snap.lost_controller = Some(active.clone());
                snap.last_event = format!("lost {active}");
            });
        }
        if d.recovered {
            info!("active controller '{}' is back", self.sup.active());
            let active = self.sup.active().to_owned();
            self.shared.snapshot(|snap| {
                snap.lost_controller = None;
                snap.last_event = format!("recovered {active}");
            });
        }
        if changed {
            self.shared
                .snapshot(|snap| snap.watchdog = label.to_owned());
            // Watchdog transitions are published at once, not at the next 1 Hz.
            let _ = self.diag_events.try_send(());
        }
    }

    fn begin_tick(&mut self) {
        if self.shared.watchdog_dirty.swap(false, Ordering::Acquire) {
            let cfg = self
                .shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .clone();
            self.sup.set_config(cfg);
        }
        let stamp_ns = stamp_of(self.last_state.sim_time_s).to_nanos();
        if let Some(ev) = self.sup.begin_tick(stamp_ns) {
            inc(&self.shared.stats.switches);
            info!(
                "active controller: '{}' -> '{}'{} at t = {:.6} s",
                ev.from,
                ev.to,
                if ev.failover { " (failover)" } else { "" },
                self.last_state.sim_time_s
            );
            self.publish_active();
            let to = ev.to.clone();
            self.shared.snapshot(|snap| {
                snap.active = to.clone();
                snap.last_event = format!(
                    "{} {} -> {}",
                    if ev.failover { "failover" } else { "switch" },
                    ev.from,
                    to
                );
            });
            if ev.failover {
                // Keep the parameter truthful; the set action re-queues the
                // same name, which the supervisor ignores.
                if let Err(e) = self
                    .node
                    .set_parameter("active_controller", ParameterValue::String(ev.to.clone()))
                {
                    warn!("could not update parameter active_controller: {e}");
                }
            }
            let _ = self.diag_events.try_send(());
        }
    }

    /// Apply the decision and step ODE by one control period.
    fn step_physics(&mut self, decision: &Decision) {
        let tick = self.last_state.tick;
        let impulse = self.collect_impulses(tick);
        let input = TickInput {
            actuation: decision.actuation,
            impulse_torque_nm: impulse,
        };
        match self.scenario.tick(&input) {
            Ok(out) => self.last_state = out,
            Err(e) => {
                // Validation upstream makes this unreachable in practice; if it
                // happens the world is untouched, so step with zero torque.
                warn!("tick refused ({e}); stepping with zero torque");
                let safe = TickInput {
                    actuation: Actuation::Torque { torque_nm: 0.0 },
                    impulse_torque_nm: [0.0; 3],
                };
                match self.scenario.tick(&safe) {
                    Ok(out) => self.last_state = out,
                    Err(e) => error!("zero-torque tick refused too: {e}"),
                }
            }
        }
        inc(&self.shared.stats.ticks);
        self.shared
            .sim_time_bits
            .store(self.last_state.sim_time_s.to_bits(), Ordering::Relaxed);
    }

    fn record(&mut self, tick: u64, latency: Option<Duration>, lateness: Duration, d: &Decision) {
        if let Some(l) = latency {
            self.shared
                .stats
                .command_latency
                .record_us(l.as_micros() as u64);
        }
        if self.log.len() < self.log.capacity() {
            self.log.push(TickRecord {
                tick,
                latency_us: latency
                    .map_or(u32::MAX, |l| l.as_micros().min(u32::MAX as u128 - 1) as u32),
                lateness_us: lateness.as_micros().min(u32::MAX as u128) as u32,
                source: match d.source {
                    Source::Active => 0,
                    Source::Held => 1,
                    Source::Fallback => 2,
                },
            });
        }
    }

    fn done(&self) -> bool {
        if self.shared.shutdown.load(Ordering::Relaxed) {
            return true;
        }
        match self.cfg.duration_s {
            Some(d) => self.last_state.sim_time_s >= d - 1e-9,
            None => false,
        }
    }

    /// One whole tick: boundary, publish, wait, decide, step.
    fn one_tick(
        &mut self,
        commands: &Subscription<JointState>,
        stream: &mut impl CommandStream,
        wait_until: Instant,
        retry: Option<Duration>,
        lateness: Duration,
    ) -> Waited {
        self.begin_tick();
        self.publish_state();
        let published = Instant::now();
        let waited = self.wait_for_command(stream, wait_until, retry);
        if let Waited::Shutdown = waited {
            return waited;
        }
        let latency = matches!(waited, Waited::Got).then(|| published.elapsed());
        let decision = self.sup.decide(self.last_state.omega_rad_s);
        self.note_decision(&decision);
        let tick = self.last_state.tick;
        self.step_physics(&decision);
        self.drain_commands(commands);
        self.record(tick, latency, lateness, &decision);
        waited
    }

    fn handle_control(&mut self, req: ControlRequest, paused: &mut bool) -> After {
        match req.what {
            Control::Pause(p) => {
                let was = *paused;
                *paused = p;
                self.shared.snapshot(|s| s.paused = p);
                let _ = self.diag_events.try_send(());
                info!("{}", if p { "paused" } else { "resumed" });
                let _ = req.reply.try_send((
                    true,
                    format!(
                        "{} at t = {:.6} s",
                        if p { "paused" } else { "running" },
                        self.last_state.sim_time_s
                    ),
                ));
                if was && !p {
                    After::Resumed
                } else {
                    After::Nothing
                }
            }
            Control::Step if !*paused => {
                let _ = req.reply.try_send((
                    false,
                    "not paused: call ~/pause with data: true first".to_owned(),
                ));
                After::Nothing
            }
            Control::Step => After::Step(req.reply),
            Control::Reset => {
                self.scenario.reset();
                self.last_state = self.scenario.state();
                self.sup.reset();
                self.shared
                    .sim_time_bits
                    .store(0f64.to_bits(), Ordering::Relaxed);
                info!("reset to the initial state, t = 0");
                let _ = req
                    .reply
                    .try_send((true, "reset: t = 0.000000 s".to_owned()));
                After::Reset
            }
        }
    }

    /// Serve queued service requests; while paused, block here (waking every
    /// 100 ms for SIGINT). Returns false when the loop must stop.
    fn serve_controls(
        &mut self,
        ctl: &smol::channel::Receiver<ControlRequest>,
        commands: &Subscription<JointState>,
        stream: &mut impl CommandStream,
        paused: &mut bool,
        grid: &mut Option<(Grid, u64)>,
    ) -> bool {
        loop {
            let req = if *paused {
                let timer = smol::Timer::after(Duration::from_millis(100));
                match smol::block_on(futures::future::select(Box::pin(ctl.recv()), timer)) {
                    Either::Left((Ok(r), _)) => Some(r),
                    Either::Left((Err(_), _)) => return false,
                    Either::Right(_) => None,
                }
            } else {
                ctl.try_recv().ok()
            };
            if self.shared.shutdown.load(Ordering::Relaxed) {
                return false;
            }
            match req.map(|r| self.handle_control(r, paused)) {
                None if !*paused => return true,
                None | Some(After::Nothing) => {}
                Some(After::Resumed) | Some(After::Reset) => {
                    if let Some((g, k)) = grid.as_mut() {
                        g.reanchor(*k, Instant::now());
                    }
                }
                Some(After::Step(reply)) => {
                    let wait = match self.cfg.mode {
                        Mode::Realtime => self.cfg.command_deadline_s,
                        Mode::Lockstep => self.cfg.lockstep_timeout_s,
                    };
                    let retry = (self.cfg.mode == Mode::Lockstep)
                        .then(|| Duration::from_secs_f64(self.cfg.retry_interval_s));
                    let until = Instant::now() + Duration::from_secs_f64(wait);
                    // The tick publishes the state (and /clock) at this time,
                    // then steps physics one period further.
                    let published = self.last_state.sim_time_s;
                    self.one_tick(commands, stream, until, retry, Duration::ZERO);
                    let _ = reply.try_send((
                        true,
                        format!("stepped: t = {published:.6} s (state and /clock published)"),
                    ));
                }
            }
            if !*paused {
                return true;
            }
        }
    }

    fn run_loop(
        &mut self,
        ctl: &smol::channel::Receiver<ControlRequest>,
        commands: &Subscription<JointState>,
    ) -> anyhow::Result<()> {
        self.wait_for_subscribers()?;
        if let Err(e) = crate::timing::set_main_thread_timer_slack_ns(self.cfg.timer_slack_ns) {
            warn!("could not set the tick thread's timer slack: {e}");
        }
        let spin = Duration::from_micros(self.cfg.busy_wait_us);
        let stream = commands.async_stream();
        let mut stream = std::pin::pin!(stream);
        let mut paused = false;
        match self.cfg.mode {
            Mode::Realtime => {
                let deadline = Duration::from_secs_f64(self.cfg.command_deadline_s);
                let mut grid = Some((Grid::new(Instant::now(), self.period), 0u64));
                loop {
                    if !self.serve_controls(ctl, commands, &mut stream, &mut paused, &mut grid) {
                        break;
                    }
                    if self.done() {
                        break;
                    }
                    let (g, k) = grid.as_mut().expect("real-time grid");
                    let due = g.due(*k);
                    sleep_until(due, spin);
                    let lateness = g.lateness(*k, Instant::now());
                    self.shared
                        .stats
                        .tick_jitter
                        .record_us(lateness.as_micros() as u64);
                    self.shared
                        .stats
                        .max_tick_lateness_us
                        .fetch_max(lateness.as_micros() as u64, Ordering::Relaxed);
                    let w = self.one_tick(commands, &mut stream, due + deadline, None, lateness);
                    if let Waited::Shutdown = w {
                        break;
                    }
                    let (g, k) = grid.as_mut().expect("real-time grid");
                    *k += 1;
                    if Instant::now() > g.due(*k) {
                        inc(&self.shared.stats.overruns);
                    }
                }
            }
            Mode::Lockstep => {
                let timeout = Duration::from_secs_f64(self.cfg.lockstep_timeout_s);
                let retry = Duration::from_secs_f64(self.cfg.retry_interval_s);
                let mut pace = (self.cfg.real_time_factor > 0.0).then(|| {
                    (
                        Grid::new(
                            Instant::now(),
                            self.period.div_f64(self.cfg.real_time_factor),
                        ),
                        0u64,
                    )
                });
                let mut first = !self.sup.active().is_empty();
                let started = Instant::now();
                loop {
                    if !self.serve_controls(ctl, commands, &mut stream, &mut paused, &mut pace) {
                        break;
                    }
                    if self.done() {
                        break;
                    }
                    let until = if first {
                        started + Duration::from_secs_f64(self.cfg.start_timeout_s)
                    } else {
                        Instant::now() + timeout
                    };
                    let w =
                        self.one_tick(commands, &mut stream, until, Some(retry), Duration::ZERO);
                    match w {
                        Waited::Shutdown => break,
                        Waited::Timeout if first => bail!(
                            "lockstep: active controller '{}' did not answer the state at t = 0 within {} s \
                             (is it running, with the same ROS_DOMAIN_ID = {}?)",
                            self.sup.active(),
                            self.cfg.start_timeout_s,
                            self.node.domain_id()
                        ),
                        _ => {}
                    }
                    if first {
                        info!(
                            "lockstep: '{}' matched both ways after {:.3} s; running",
                            self.sup.active(),
                            started.elapsed().as_secs_f64()
                        );
                        first = false;
                    }
                    if let Some((g, k)) = pace.as_mut() {
                        *k += 1;
                        sleep_until(g.due(*k), Duration::ZERO);
                    }
                }
            }
        }
        Ok(())
    }

    /// `--wait-subscribers N`: hold the first tick until N readers matched.
    fn wait_for_subscribers(&self) -> anyhow::Result<()> {
        let want = self.cfg.wait_subscribers as usize;
        if want == 0 {
            return Ok(());
        }
        let start = Instant::now();
        let limit = Duration::from_secs_f64(self.cfg.start_timeout_s);
        loop {
            let n = self.ep.states.get_subscription_count(&self.node);
            if n >= want {
                info!(
                    "{n} subscribers on /joint_states after {:.3} s",
                    start.elapsed().as_secs_f64()
                );
                return Ok(());
            }
            if self.shared.shutdown.load(Ordering::Relaxed) {
                return Ok(());
            }
            if start.elapsed() > limit {
                bail!(
                    "only {n} of {want} subscribers on /joint_states after {} s (--wait-subscribers)",
                    self.cfg.start_timeout_s
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn write_log(&self) -> anyhow::Result<()> {
        let Some(path) = &self.cfg.latency_log else {
            return Ok(());
        };
        let f = std::fs::File::create(path)
            .with_context(|| format!("latency log {}", path.display()))?;
        let mut w = std::io::BufWriter::new(f);
        writeln!(w, "tick,latency_us,lateness_us,source")?;
        for r in &self.log {
            let lat = if r.latency_us == u32::MAX {
                String::new()
            } else {
                r.latency_us.to_string()
            };
            let src = ["active", "held", "fallback"][r.source as usize];
            writeln!(w, "{},{},{},{}", r.tick, lat, r.lateness_us, src)?;
        }
        w.flush()?;
        Ok(())
    }
}
