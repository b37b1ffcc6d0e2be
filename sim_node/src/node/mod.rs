//! The ROS 2 adapter of the sim: wires the ODE scenario ([`sim_core::Sim`]), the
//! [`Supervisor`] and the fixed-grid clock to DDS topics, parameters and
//! services. Everything that decides *what* to apply lives in the pure modules,
//! and the order of a tick is `sim_loop`'s [`TickCore::tick`] (the same for
//! the in-process runner and the benchmark); this module only moves data
//! between them and the wire (`io::NodeIo`).
//!
//! Threads: the tick loop (this module's [`run`], which owns the scenario and
//! the topic endpoints), the ros2-client spinner (parameter services), a
//! service thread (`~/pause`, `~/step`, `~/reset`), and a diagnostics thread
//! (`/diagnostics` at 1 Hz and at once on watchdog events). Only atomics and
//! channels cross between them, so services and parameters answer while the
//! loop runs flat out.

mod diagnostics;
mod endpoints;
mod intake;
mod io;
mod latency_log;
mod lockstep;
mod params;
mod park;
mod realtime;
mod services;
mod sources;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context as _};
use msgs::{JointState, Reused};
use ros2_client::{Node, NodeName, NodeOptions, Subscription, TopicCounter};
use sim_core::Sim as SimWorld;
use sim_loop::{TickCore, TickReport, Waited};
use tracing::{error, info, warn};

use crate::config::{Mode, SimConfig};
use crate::params::FallbackKind;
use crate::stats::{get, inc, Stats};
use crate::supervisor::{
    Decision, Fallback, Source, Supervisor, SwitchGate, WatchdogConfig, WatchdogState,
};
use crate::wire::{self, Command, Limits};
use msgs::param_table::Choice;

use endpoints::{make_endpoints, publish_active, Endpoints};
use intake::CommandStream;
use io::NodeIo;
use latency_log::TickRecord;
use services::{start_services, ControlRequest};

/// What the diagnostics thread shows besides the counters; written by the
/// tick loop only when something changes.
#[derive(Clone, Debug)]
struct Snapshot {
    active: String,
    /// `None` before the first tick.
    watchdog: Option<WatchdogState>,
    lost_controller: Option<String>,
    /// The fallback the watchdog applies now (follows `ros2 param set`).
    fallback: Fallback,
    paused: bool,
    last_event: String,
}

impl Default for Snapshot {
    fn default() -> Self {
        Self {
            active: String::new(),
            watchdog: None,
            lost_controller: None,
            fallback: Fallback::Zero,
            paused: false,
            last_event: String::new(),
        }
    }
}

/// The run-time watchdog parameters: the supervisor's configuration and the
/// `fallback_damping` value a later `fallback: damp` uses.
#[derive(Clone, Debug)]
struct WatchdogParams {
    cfg: WatchdogConfig,
    damping_nm_s_per_rad: f64,
}

struct Shared {
    stats: Stats,
    snapshot: Mutex<Snapshot>,
    sim_time_bits: AtomicU64,
    gate: Arc<SwitchGate>,
    /// Watchdog parameters changed over the parameter service; picked up at
    /// the next tick boundary.
    watchdog: Mutex<WatchdogParams>,
    watchdog_dirty: AtomicBool,
    started: AtomicBool,
    shutdown: Arc<AtomicBool>,
    /// This sim's instance and the other sims it sees.
    other_sims: sources::OtherSims,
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

/// The tick loop and everything it owns.
struct Sim {
    cfg: SimConfig,
    /// The scenario, the supervisor and the last state, run one tick at a
    /// time by the sequence every caller shares.
    core: TickCore,
    joints: &'static [&'static str],
    shared: Arc<Shared>,
    ep: Endpoints,
    node: Node,
    diag_events: smol::channel::Sender<()>,
    limits: Limits,
    log: Vec<TickRecord>,
    period: Duration,
    /// The watchdog label last shown in diagnostics.
    last_watchdog: Option<WatchdogState>,
    seeds: intake::Seeds,
    /// The `/joint_states` message, updated in place and published by handle.
    state_msg: Reused<JointState>,
    /// The writers discovery sees on the state topic (this sim's own too),
    /// counted between ticks without allocating.
    state_writers: TopicCounter,
}

/// How recently a controller must have been heard for a switch to it (s).
pub const SWITCH_RECENT_S: f64 = 0.5;

/// Run the sim node until `--duration`, SIGINT or SIGTERM.
pub fn run(cfg: SimConfig) -> anyhow::Result<()> {
    // Before any thread starts, so that every thread inherits it.
    msgs::sched::apply_thread_priority(cfg.thread_priority);
    let scenario = SimWorld::new(&cfg.scenario).context("scenario")?;
    let joints = scenario.joint_names();
    let plant = scenario.as_single().map(|s| s.plant());

    let shutdown = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&shutdown)).context("signal handler")?;
    }

    // A controller counts as alive for a switch if heard within the last
    // 0.5 s (at least 10 ticks). A hot-standby controller is heard every
    // tick; a longer window would accept a switch to one that has just gone
    // silent (a cable pulled a second ago), which the watchdog then declares
    // lost three ticks later, handing control straight back to the failover.
    let recent_ticks = (cfg.rate_hz * SWITCH_RECENT_S).ceil().max(10.0) as u64;
    let gate = SwitchGate::new(recent_ticks);
    let shared = Arc::new(Shared {
        stats: Stats::default(),
        snapshot: Mutex::new(Snapshot {
            active: cfg.active.clone(),
            fallback: cfg.watchdog.fallback,
            ..Snapshot::default()
        }),
        sim_time_bits: AtomicU64::new(0),
        gate: Arc::clone(&gate),
        watchdog: Mutex::new(WatchdogParams {
            cfg: cfg.watchdog.clone(),
            damping_nm_s_per_rad: cfg.fallback_damping,
        }),
        watchdog_dirty: AtomicBool::new(false),
        started: AtomicBool::new(false),
        shutdown: Arc::clone(&shutdown),
        other_sims: sources::OtherSims::new(sources::new_instance(&cfg.node_name)),
    });

    let ctx = msgs::ros_context().context("ROS context")?;
    let opts = params::declare(NodeOptions::new().enable_rosout(true), &cfg, plant);
    let opts = params::handle_sets(opts, &shared);
    let mut node = ctx
        .new_node(
            NodeName::new(&cfg.namespace, &cfg.node_name).with_context(|| {
                format!(
                    "bad node name '{}'",
                    msgs::param_table::truncate(
                        &msgs::ros_args::node_fqn(&cfg.namespace, &cfg.node_name),
                        msgs::param_table::ECHO_LEN
                    )
                )
            })?,
            opts,
        )
        .context("creating node")?;

    let (ep, commands) = make_endpoints(
        &mut node,
        &cfg.names,
        Duration::from_secs_f64(cfg.period_s()),
    )?;
    let (ctl_tx, ctl_rx) = smol::channel::bounded::<ControlRequest>(16);
    start_services(&mut node, &cfg.services, ctl_tx)?;
    let (diag_tx, diag_rx) = smol::channel::bounded::<()>(16);
    diagnostics::start_diagnostics(&mut node, &cfg, joints, Arc::clone(&shared), diag_rx)?;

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
    let core = TickCore::new(scenario, sup, cfg.impulses.clone());
    let state_msg = Reused::new(wire::state_message(shared.other_sims.instance(), joints));
    let state_writers = node.topic_counter(&cfg.names.joint_states);
    let mut sim = Sim {
        cfg,
        core,
        joints,
        shared,
        ep,
        node,
        diag_events: diag_tx,
        limits,
        log: Vec::with_capacity(log_capacity),
        period,
        last_watchdog: None,
        seeds: intake::Seeds::new(),
        state_msg,
        state_writers,
    };
    info!(
        "sim '{}' (instance '{}') up: {} scenario, joints '{}', {} mode at {} Hz, {} substeps, active '{}'",
        sim.cfg.node_name,
        sim.shared.other_sims.instance(),
        sim.cfg.scenario_kind.name(),
        joints.join(","),
        sim.cfg.mode.name(),
        sim.cfg.rate_hz,
        sim.cfg.substeps,
        sim.cfg.active
    );
    match plant {
        Some(p) => info!("plant: {p:?}"),
        None => info!("plant: {:?}", sim.cfg.scenario),
    }
    publish_active(&sim.ep, sim.core.supervisor().active());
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

impl Sim {
    fn note_decision(&mut self, d: &Decision) {
        let s = &self.shared.stats;
        let sup = self.core.supervisor();
        match d.source {
            Source::Active => {}
            Source::Held => inc(&s.stale_ticks),
            Source::Fallback => inc(&s.fallback_ticks),
        }
        // Compared locally by kind (stale 1, 2, ... is one state): the
        // snapshot mutex is taken only on a change.
        let state = d.watchdog;
        let changed = self.last_watchdog.map(|w| w.label()) != Some(state.label());
        self.last_watchdog = Some(state);
        if d.became_lost {
            inc(&s.lost_events);
            error!(
                "active controller '{}' lost after {} stale ticks: applying fallback '{}'",
                sup.active(),
                sup.config().command_timeout_ticks,
                FallbackKind::of_fallback(&sup.config().fallback).name()
            );
            let active = sup.active().to_owned();
            self.shared.snapshot(|snap| {
                snap.lost_controller = Some(active.clone());
                snap.last_event = format!("lost {active}");
            });
        }
        if d.recovered {
            info!("active controller '{}' is back", sup.active());
            let active = sup.active().to_owned();
            self.shared.snapshot(|snap| {
                snap.lost_controller = None;
                snap.last_event = format!("recovered {active}");
            });
        }
        if changed {
            self.shared.snapshot(|snap| snap.watchdog = Some(state));
            // Watchdog transitions are published at once, not at the next 1 Hz.
            let _ = self.diag_events.try_send(());
        }
    }

    /// Watchdog parameters set since the last tick take effect at this
    /// boundary.
    fn take_watchdog_params(&mut self) {
        if self.shared.watchdog_dirty.swap(false, Ordering::Acquire) {
            let cfg = self
                .shared
                .watchdog
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .cfg
                .clone();
            let fallback = cfg.fallback;
            self.core.supervisor_mut().set_config(cfg);
            self.shared.snapshot(|snap| snap.fallback = fallback);
        }
    }

    /// What the node does with a tick's report besides the decision: count
    /// it, log a refused input, publish the sim time.
    fn note_report(&self, r: &TickReport) {
        let s = &self.shared.stats;
        if r.scheduled_impulse_nm != 0.0 {
            inc(&s.impulses_applied);
        }
        if let Some(f) = &r.refused {
            // Validation upstream makes this unreachable in practice; the
            // tick was stepped with zero torque instead.
            warn!("tick refused ({}); stepping with zero torque", f.error);
            if let Some(e) = &f.zero_torque_error {
                error!("zero-torque tick refused too: {e}");
            }
        }
        inc(&s.ticks);
        self.shared
            .sim_time_bits
            .store(self.core.state().sim_time_s.to_bits(), Ordering::Relaxed);
    }

    fn done(&self) -> bool {
        if self.shared.shutdown.load(Ordering::Relaxed) {
            return true;
        }
        match self.cfg.duration_s {
            Some(d) => self.core.state().sim_time_s >= d - 1e-9,
            None => false,
        }
    }

    /// One whole tick ([`TickCore::tick`]) over DDS, then its bookkeeping.
    fn one_tick(
        &mut self,
        commands: &Subscription<Command>,
        stream: &mut impl CommandStream,
        wait_until: Instant,
        retry: Option<Duration>,
        lateness: Duration,
    ) -> Waited {
        self.take_watchdog_params();
        let mut io = NodeIo {
            ep: &self.ep,
            shared: &self.shared,
            node: &self.node,
            diag_events: &self.diag_events,
            joints: self.joints,
            links: self.core.scenario().link_names(),
            limits: self.limits,
            max_torque_nm: self.cfg.max_torque_nm,
            seeds: &self.seeds,
            state_msg: &mut self.state_msg,
            commands,
            stream,
            wait_until,
            retry,
            published: None,
            latency: None,
        };
        let r = self.core.tick(&mut io);
        let latency = io.latency;
        let Some(d) = r.decision else {
            return r.waited;
        };
        self.note_decision(&d);
        self.note_report(&r);
        self.watch_other_sims();
        self.record(r.tick, latency, lateness, &d);
        r.waited
    }

    fn run_loop(
        &mut self,
        ctl: &smol::channel::Receiver<ControlRequest>,
        commands: &Subscription<Command>,
    ) -> anyhow::Result<()> {
        self.wait_for_subscribers()?;
        if let Err(e) = crate::timing::set_main_thread_timer_slack_ns(self.cfg.timer_slack_ns) {
            warn!("could not set the tick thread's timer slack: {e}");
        }
        let spin = Duration::from_micros(self.cfg.busy_wait_us);
        let mut stream = intake::command_stream(commands, &self.seeds);
        let mut paused = false;
        match self.cfg.mode {
            Mode::Realtime => self.run_realtime(ctl, commands, &mut stream, &mut paused, spin),
            Mode::Lockstep => self.run_lockstep(ctl, commands, &mut stream, &mut paused),
        }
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
}
