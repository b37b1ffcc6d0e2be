//! Command arbitration and the watchdog: which controller's command the sim
//! applies in each tick, and what happens when that controller goes quiet.
//!
//! This module is plain Rust (no ROS types) so that every rule below is tested
//! in isolation; [`crate::tick::TickCore`] runs it once per tick, fed with the
//! commands its [`crate::tick::TickIo`] offers (the node: those decoded from
//! `/joint_command`).
//!
//! Rules (the ros2_control controller-manager discipline, adapted to one joint):
//! - Exactly one controller is *active*; only its command for the current tick
//!   (header.stamp == the stamp of the state published in this tick) is applied.
//!   Commands from other sources are counted as standby traffic. Two
//!   controllers therefore never command the joint in the same tick.
//! - A switch is *prepared* off the loop ([`SwitchGate::request`], called from
//!   the parameter service thread, validates the name) and *flipped* here at a
//!   tick boundary ([`Supervisor::begin_tick`]), so tick k is wholly one
//!   controller's. Standby controllers answer every state (hot standby), so the
//!   newly active one already has a command for the current state: the swap is
//!   bumpless up to the difference of the two laws.
//! - Watchdog: the active controller is **stale** in a tick whose command did
//!   not arrive by the deadline (the previous command is held: zero-order
//!   hold) and **lost** after `command_timeout_ticks` consecutive stale ticks
//!   (the fallback is applied; with `failover` set, the standby takes over at
//!   the next tick boundary). When its commands return it resumes at once.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use sim_core::Actuation;

/// A `fallback` / `fallback_damping` value the sim cannot use.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FallbackError {
    /// Neither `zero` nor `damp`.
    #[error("unknown fallback '{0}' (expected 'zero' or 'damp')")]
    Unknown(String),
    /// A damping gain that is negative, NaN or infinite.
    #[error("fallback_damping must be finite and >= 0, got {0}")]
    Damping(f64),
}

/// A switch of the active controller that is refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SwitchError {
    /// No command from this source has arrived since start.
    #[error("controller '{name}' has not been heard on /joint_command (heard: [{}])", .heard.join(", "))]
    NotHeard {
        /// The requested controller.
        name: String,
        /// The sources heard so far, sorted.
        heard: Vec<String>,
    },
    /// Heard once, but not within the recency window.
    #[error("controller '{name}' has been silent for {silent_ticks} ticks")]
    Silent {
        /// The requested controller.
        name: String,
        /// Ticks since its last command.
        silent_ticks: u64,
    },
}

/// The parameter services answer a refused set with a text reason.
impl From<FallbackError> for String {
    fn from(e: FallbackError) -> Self {
        e.to_string()
    }
}

/// The parameter services answer a refused set with a text reason.
impl From<SwitchError> for String {
    fn from(e: SwitchError) -> Self {
        e.to_string()
    }
}

/// What the sim applies when the active controller is lost (or not heard yet).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fallback {
    /// Zero torque: the safe default for a plant that rests on the ground.
    Zero,
    /// Viscous damping `τ = −gain·θ̇`, which bleeds energy without trying to
    /// hold any posture.
    Damp {
        /// The damping gain (N·m per rad/s).
        gain_nm_s_per_rad: f64,
    },
}

impl Fallback {
    /// The torque this fallback asks for at joint velocity `omega_rad_s`.
    pub fn actuation(&self, omega_rad_s: f64) -> Actuation {
        match *self {
            Fallback::Zero => Actuation::Torque { torque_nm: 0.0 },
            Fallback::Damp { gain_nm_s_per_rad } => Actuation::Torque {
                torque_nm: -gain_nm_s_per_rad * omega_rad_s,
            },
        }
    }

    /// Parse the `fallback` parameter (`zero` or `damp`) with the damping gain.
    pub fn parse(name: &str, damping_gain_nm_s_per_rad: f64) -> Result<Self, FallbackError> {
        match name {
            "zero" => Ok(Fallback::Zero),
            "damp" => {
                if damping_gain_nm_s_per_rad.is_finite() && damping_gain_nm_s_per_rad >= 0.0 {
                    Ok(Fallback::Damp {
                        gain_nm_s_per_rad: damping_gain_nm_s_per_rad,
                    })
                } else {
                    Err(FallbackError::Damping(damping_gain_nm_s_per_rad))
                }
            }
            other => Err(FallbackError::Unknown(other.to_owned())),
        }
    }

    /// The parameter's name for this fallback: `zero` or `damp`.
    pub fn name(&self) -> &'static str {
        match self {
            Fallback::Zero => "zero",
            Fallback::Damp { .. } => "damp",
        }
    }
}

/// Watchdog configuration (the `command_timeout_ticks`, `fallback` and
/// `failover` parameters of `sim`).
#[derive(Clone, Debug)]
pub struct WatchdogConfig {
    /// Consecutive stale ticks after which the active controller is lost.
    pub command_timeout_ticks: u32,
    /// What is applied while no usable command is there.
    pub fallback: Fallback,
    /// Standby controller to make active when the active one is lost.
    pub failover: Option<String>,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            command_timeout_ticks: 3,
            fallback: Fallback::Zero,
            failover: None,
        }
    }
}

/// The watchdog's view of the active controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WatchdogState {
    /// No controller is active (empty name): the fallback is applied.
    NoController,
    /// Named active but never heard from since it became active: fallback.
    WaitingFirstCommand,
    /// Its command for this tick arrived in time.
    Ok,
    /// Its command was late for `n` consecutive ticks (`n < timeout`): hold.
    Stale(u32),
    /// Late for `timeout` ticks or more: fallback.
    Lost,
}

impl WatchdogState {
    /// Short lower-case label for diagnostics and logs.
    pub fn label(&self) -> &'static str {
        match self {
            WatchdogState::NoController => "no_controller",
            WatchdogState::WaitingFirstCommand => "waiting_first_command",
            WatchdogState::Ok => "ok",
            WatchdogState::Stale(_) => "stale",
            WatchdogState::Lost => "lost",
        }
    }
}

/// Where the command applied in a tick came from (the `source` column of the
/// sim's `--latency-log`, by [`Source::label`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Source {
    /// The active controller's command for this very tick.
    Active,
    /// The active controller's previous command, held (stale tick).
    Held,
    /// The sim's own fallback.
    Fallback,
}

impl Source {
    /// All sources, in the order of their codes.
    pub const ALL: [Source; 3] = [Source::Active, Source::Held, Source::Fallback];

    /// Lower-case label: `active`, `held` or `fallback`.
    pub fn label(self) -> &'static str {
        match self {
            Source::Active => "active",
            Source::Held => "held",
            Source::Fallback => "fallback",
        }
    }
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

/// A label that is none of [`Source::label`]'s.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown command source '{0}' (active | held | fallback)")]
pub struct UnknownSource(pub String);

impl std::str::FromStr for Source {
    type Err = UnknownSource;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Source::ALL
            .into_iter()
            .find(|x| x.label() == s)
            .ok_or_else(|| UnknownSource(s.to_owned()))
    }
}

/// The outcome of one tick's arbitration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// What the scenario applies during the tick.
    pub actuation: Actuation,
    /// Where it came from.
    pub source: Source,
    /// The watchdog's state after this tick's decision.
    pub watchdog: WatchdogState,
    /// Set in the tick where the active controller became lost.
    pub became_lost: bool,
    /// Set in the tick where a lost/waiting controller's commands came back.
    pub recovered: bool,
}

/// What [`Supervisor::offer`] did with a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Offer {
    /// The active controller's command for this tick: it will be applied.
    Accepted,
    /// From a standby controller: counted, not applied.
    Standby,
    /// The active controller sent a second command for this tick: ignored.
    Duplicate,
    /// The active controller's command answers another tick's state.
    WrongStamp,
    /// The active controller's command for this tick, after the tick was decided.
    Late,
    /// More distinct sources than the registry holds: ignored.
    TooManySources,
}

/// A controller the sim has heard from on `/joint_command`.
#[derive(Debug)]
pub struct SourceRecord {
    /// The source's name (the command's `header.frame_id`).
    pub name: String,
    /// Tick counter value when a valid command from it last arrived.
    last_heard_tick: AtomicU64,
    commands: AtomicU64,
}

impl SourceRecord {
    /// The gate's tick counter when its last valid command arrived.
    pub fn last_heard_tick(&self) -> u64 {
        self.last_heard_tick.load(Ordering::Relaxed)
    }
    /// Valid commands received from it.
    pub fn commands(&self) -> u64 {
        self.commands.load(Ordering::Relaxed)
    }
}

/// Upper bound on distinct command sources kept, so garbage frame_ids cannot
/// grow memory without bound.
pub const MAX_SOURCES: usize = 64;

/// State shared between the tick loop and the parameter-service thread: the
/// registry of heard sources (read by the validator of `active_controller`)
/// and the pending switch. The tick loop never blocks on it in steady state:
/// it locks only when a new source appears or a switch is pending.
#[derive(Debug, Default)]
pub struct SwitchGate {
    sources: Mutex<Vec<Arc<SourceRecord>>>,
    /// Monotonic tick counter (never reset by `~/reset`), for recency checks.
    tick_counter: AtomicU64,
    pending: Mutex<Option<String>>,
    has_pending: AtomicBool,
    /// Controllers heard within this many ticks count as alive for a switch.
    recent_ticks: AtomicU64,
}

impl SwitchGate {
    /// A gate for which controllers heard within `recent_ticks` ticks count as
    /// alive (may be switched to).
    pub fn new(recent_ticks: u64) -> Arc<Self> {
        let gate = Self::default();
        gate.recent_ticks.store(recent_ticks, Ordering::Relaxed);
        Arc::new(gate)
    }

    /// Validate a switch request without queuing it (the parameter validator).
    pub fn validate(&self, name: &str) -> Result<(), SwitchError> {
        if name.is_empty() {
            // An empty name deliberately hands control to the fallback.
            return Ok(());
        }
        let sources = self.sources.lock().unwrap_or_else(|e| e.into_inner());
        let now = self.tick_counter.load(Ordering::Relaxed);
        let recent = self.recent_ticks.load(Ordering::Relaxed);
        match sources.iter().find(|s| s.name == name) {
            None => {
                let mut heard: Vec<String> = sources.iter().map(|s| s.name.clone()).collect();
                heard.sort_unstable();
                Err(SwitchError::NotHeard {
                    name: name.to_owned(),
                    heard,
                })
            }
            Some(s) if now.saturating_sub(s.last_heard_tick()) > recent => {
                Err(SwitchError::Silent {
                    name: name.to_owned(),
                    silent_ticks: now.saturating_sub(s.last_heard_tick()),
                })
            }
            Some(_) => Ok(()),
        }
    }

    /// Validate and queue a switch; it takes effect at the next tick boundary.
    pub fn request(&self, name: &str) -> Result<(), SwitchError> {
        self.validate(name)?;
        *self.pending.lock().unwrap_or_else(|e| e.into_inner()) = Some(name.to_owned());
        self.has_pending.store(true, Ordering::Release);
        Ok(())
    }

    fn take_pending(&self) -> Option<String> {
        if !self.has_pending.swap(false, Ordering::Acquire) {
            return None;
        }
        self.pending
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
    }

    /// `(name, commands, last heard tick)` of every source heard so far.
    pub fn sources(&self) -> Vec<(String, u64, u64)> {
        self.sources
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .map(|s| (s.name.clone(), s.commands(), s.last_heard_tick()))
            .collect()
    }

    /// Ticks begun since start (never reset by `~/reset`).
    pub fn tick_counter(&self) -> u64 {
        self.tick_counter.load(Ordering::Relaxed)
    }
}

/// Per-tick arbitration. Owned by the tick loop.
#[derive(Debug)]
pub struct Supervisor {
    cfg: WatchdogConfig,
    gate: Arc<SwitchGate>,
    /// Local copy of the registry for lock-free lookups on the hot path.
    local_sources: Vec<Arc<SourceRecord>>,
    active: String,
    expected_stamp_ns: i64,
    this_tick: Option<Actuation>,
    /// Set by `decide`: the tick's command is fixed, later ones are late.
    decided: bool,
    last_active: Option<Actuation>,
    consecutive_stale: u32,
    state: WatchdogState,
    /// A switch the tick loop itself scheduled ([`Supervisor::switch_next_tick`]).
    own_switch: Option<String>,
}

/// A change of the active controller made at a tick boundary.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SwitchEvent {
    /// The controller in charge until this boundary.
    pub from: String,
    /// The controller in charge from this tick on.
    pub to: String,
    /// True when the watchdog's failover made the switch.
    pub failover: bool,
}

impl Supervisor {
    /// A supervisor with `active` in charge (empty: none, the fallback
    /// applies), sharing its registry and pending switch with `gate`.
    pub fn new(cfg: WatchdogConfig, gate: Arc<SwitchGate>, active: &str) -> Self {
        let state = if active.is_empty() {
            WatchdogState::NoController
        } else {
            WatchdogState::WaitingFirstCommand
        };
        Self {
            cfg,
            gate,
            local_sources: Vec::with_capacity(MAX_SOURCES),
            active: active.to_owned(),
            expected_stamp_ns: 0,
            this_tick: None,
            decided: false,
            last_active: None,
            consecutive_stale: 0,
            state,
            own_switch: None,
        }
    }

    /// The controller in charge (empty: none).
    pub fn active(&self) -> &str {
        &self.active
    }

    /// The watchdog's state after the last decision.
    pub fn watchdog(&self) -> WatchdogState {
        self.state
    }

    /// The watchdog configuration in use.
    pub fn config(&self) -> &WatchdogConfig {
        &self.cfg
    }

    /// Use `cfg` from now on (the node calls it before a tick boundary).
    pub fn set_config(&mut self, cfg: WatchdogConfig) {
        self.cfg = cfg;
    }

    /// Hand control to `name` at the next tick boundary, without the registry
    /// check of [`SwitchGate::request`]: for a loop that owns its controllers
    /// and switches them on its own schedule (the in-process runner), where a
    /// controller in cold standby has never sent a command. A request through
    /// the gate for the same boundary wins over it.
    pub fn switch_next_tick(&mut self, name: &str) {
        self.own_switch = Some(name.to_owned());
    }

    /// Start a tick: flip a pending switch (or a failover) at this boundary
    /// and set the stamp that commands must answer.
    pub fn begin_tick(&mut self, stamp_ns: i64) -> Option<SwitchEvent> {
        self.gate.tick_counter.fetch_add(1, Ordering::Relaxed);
        self.expected_stamp_ns = stamp_ns;
        self.this_tick = None;
        self.decided = false;

        let mut event = None;
        if self.state == WatchdogState::Lost {
            if let Some(f) = self.cfg.failover.clone() {
                if f != self.active && self.gate.validate(&f).is_ok() {
                    event = Some(self.switch_to(&f, true));
                }
            }
        }
        if let Some(name) = self.own_switch.take() {
            if name != self.active {
                event = Some(self.switch_to(&name, false));
            }
        }
        if let Some(name) = self.gate.take_pending() {
            if name != self.active {
                event = Some(self.switch_to(&name, false));
            }
        }
        event
    }

    fn switch_to(&mut self, name: &str, failover: bool) -> SwitchEvent {
        let from = std::mem::replace(&mut self.active, name.to_owned());
        // The new controller has not answered this tick yet; its first command
        // (normally already queued: hot standby) moves the state to Ok.
        self.state = if name.is_empty() {
            WatchdogState::NoController
        } else {
            WatchdogState::WaitingFirstCommand
        };
        self.consecutive_stale = 0;
        self.last_active = None;
        SwitchEvent {
            from,
            to: name.to_owned(),
            failover,
        }
    }

    /// Reset for `~/reset`: the active controller stays, its history goes.
    pub fn reset(&mut self) {
        self.this_tick = None;
        self.last_active = None;
        self.consecutive_stale = 0;
        if !self.active.is_empty() {
            self.state = WatchdogState::WaitingFirstCommand;
        }
    }

    fn record_source(&mut self, name: &str) -> Option<&Arc<SourceRecord>> {
        let idx = match self.local_sources.iter().position(|s| s.name == name) {
            Some(i) => i,
            None => {
                if self.local_sources.len() >= MAX_SOURCES && !self.evict_one() {
                    return None;
                }
                let rec = Arc::new(SourceRecord {
                    name: name.to_owned(),
                    last_heard_tick: AtomicU64::new(0),
                    commands: AtomicU64::new(0),
                });
                self.gate
                    .sources
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(Arc::clone(&rec));
                self.local_sources.push(rec);
                self.local_sources.len() - 1
            }
        };
        let rec = &self.local_sources[idx];
        rec.last_heard_tick
            .store(self.gate.tick_counter(), Ordering::Relaxed);
        rec.commands.fetch_add(1, Ordering::Relaxed);
        Some(rec)
    }

    /// Make room in a full registry: drop the least recently heard source that
    /// is neither active nor the failover target, so names spoofed in bulk
    /// cannot lock real controllers out (they are re-added when next heard).
    fn evict_one(&mut self) -> bool {
        let protected = |n: &str| n == self.active || self.cfg.failover.as_deref() == Some(n);
        let Some(victim) = self
            .local_sources
            .iter()
            .enumerate()
            .filter(|(_, s)| !protected(&s.name))
            .min_by_key(|(_, s)| s.last_heard_tick())
            .map(|(i, _)| i)
        else {
            return false;
        };
        let rec = self.local_sources.swap_remove(victim);
        self.gate
            .sources
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|s| !Arc::ptr_eq(s, &rec));
        true
    }

    /// Offer a command that already passed validation (finite numbers, right
    /// joint, right lengths). `stamp_ns` is the stamp of the state it answers.
    pub fn offer(&mut self, source: &str, stamp_ns: i64, actuation: Actuation) -> Offer {
        if self.record_source(source).is_none() {
            return Offer::TooManySources;
        }
        if source != self.active || self.active.is_empty() {
            return Offer::Standby;
        }
        if stamp_ns != self.expected_stamp_ns {
            return Offer::WrongStamp;
        }
        if self.decided {
            return Offer::Late;
        }
        if self.this_tick.is_some() {
            return Offer::Duplicate;
        }
        self.this_tick = Some(actuation);
        Offer::Accepted
    }

    /// True once the active controller's command for this tick is in.
    pub fn has_command(&self) -> bool {
        self.this_tick.is_some()
    }

    /// End of the waiting window: decide what to apply in this tick.
    pub fn decide(&mut self, omega_rad_s: f64) -> Decision {
        self.decided = true;
        let before = self.state;
        let fallback = self.cfg.fallback.actuation(omega_rad_s);
        if self.active.is_empty() {
            self.state = WatchdogState::NoController;
            return Decision {
                actuation: fallback,
                source: Source::Fallback,
                watchdog: self.state,
                became_lost: false,
                recovered: false,
            };
        }
        if let Some(a) = self.this_tick.take() {
            self.last_active = Some(a);
            self.consecutive_stale = 0;
            self.state = WatchdogState::Ok;
            return Decision {
                actuation: a,
                source: Source::Active,
                watchdog: self.state,
                became_lost: false,
                recovered: matches!(before, WatchdogState::Lost),
            };
        }
        self.consecutive_stale = self.consecutive_stale.saturating_add(1);
        // A controller heard at some point (before a switch to it, or before
        // it went quiet) escalates to lost; one never heard at all since start
        // (`--active` named before discovery) just waits, with the fallback on.
        let heard_ever =
            self.last_active.is_some() || self.local_sources.iter().any(|s| s.name == self.active);
        self.state = if before == WatchdogState::Lost
            || (heard_ever && self.consecutive_stale >= self.cfg.command_timeout_ticks)
        {
            WatchdogState::Lost
        } else if self.last_active.is_some() {
            WatchdogState::Stale(self.consecutive_stale)
        } else {
            WatchdogState::WaitingFirstCommand
        };
        let (actuation, source) = match (self.state, self.last_active) {
            (WatchdogState::Stale(_), Some(held)) => (held, Source::Held),
            _ => (fallback, Source::Fallback),
        };
        Decision {
            actuation,
            source,
            watchdog: self.state,
            became_lost: self.state == WatchdogState::Lost && before != WatchdogState::Lost,
            recovered: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn torque(t: f64) -> Actuation {
        Actuation::Torque { torque_nm: t }
    }

    fn sup(active: &str) -> (Supervisor, Arc<SwitchGate>) {
        let gate = SwitchGate::new(30);
        (
            Supervisor::new(WatchdogConfig::default(), Arc::clone(&gate), active),
            gate,
        )
    }

    /// `lqr` active, `failover` set, both controllers heard in tick 0.
    fn both_heard_with_failover(failover: &str) -> (Supervisor, Arc<SwitchGate>) {
        let gate = SwitchGate::new(30);
        let cfg = WatchdogConfig {
            failover: Some(failover.into()),
            ..WatchdogConfig::default()
        };
        let mut s = Supervisor::new(cfg, Arc::clone(&gate), "lqr");
        s.begin_tick(0);
        s.offer("lqr", 0, torque(1.0));
        s.offer("gains", 0, torque(2.0));
        s.decide(0.0);
        (s, gate)
    }

    #[test]
    fn only_the_active_controllers_stamp_matched_command_is_applied() {
        let (mut s, _g) = sup("lqr");
        s.begin_tick(100);
        assert_eq!(s.offer("gains", 100, torque(5.0)), Offer::Standby);
        assert_eq!(s.offer("lqr", 99, torque(7.0)), Offer::WrongStamp);
        assert!(!s.has_command());
        assert_eq!(s.offer("lqr", 100, torque(1.0)), Offer::Accepted);
        assert_eq!(s.offer("lqr", 100, torque(2.0)), Offer::Duplicate);
        let d = s.decide(0.0);
        assert_eq!(d.actuation, torque(1.0));
        assert_eq!(d.source, Source::Active);
        assert_eq!(d.watchdog, WatchdogState::Ok);
    }

    #[test]
    fn stale_holds_then_lost_applies_fallback_then_recovers() {
        let (mut s, _g) = sup("lqr");
        s.begin_tick(0);
        s.offer("lqr", 0, torque(3.0));
        assert_eq!(s.decide(0.0).source, Source::Active);
        for k in 1..=2 {
            s.begin_tick(k);
            let d = s.decide(0.0);
            assert_eq!(d.source, Source::Held, "tick {k}");
            assert_eq!(d.actuation, torque(3.0));
            assert_eq!(d.watchdog, WatchdogState::Stale(k as u32));
        }
        s.begin_tick(3);
        let d = s.decide(2.0);
        assert_eq!(d.source, Source::Fallback);
        assert!(d.became_lost);
        assert_eq!(d.watchdog, WatchdogState::Lost);
        assert_eq!(d.actuation, torque(0.0));
        s.begin_tick(4);
        assert!(!s.decide(0.0).became_lost, "lost is reported once");
        s.begin_tick(5);
        s.offer("lqr", 5, torque(-1.0));
        let d = s.decide(0.0);
        assert!(d.recovered);
        assert_eq!(d.actuation, torque(-1.0));
    }

    #[test]
    fn a_command_after_the_decision_is_late_not_applied() {
        let (mut s, _g) = sup("lqr");
        s.begin_tick(7);
        assert_eq!(s.decide(0.0).source, Source::Fallback);
        assert_eq!(s.offer("lqr", 7, torque(1.0)), Offer::Late);
        assert!(!s.has_command());
        s.begin_tick(8);
        assert_eq!(s.offer("lqr", 8, torque(1.0)), Offer::Accepted);
    }

    #[test]
    fn damp_fallback_opposes_velocity() {
        let f = Fallback::parse("damp", 2.0).unwrap();
        assert_eq!(f.actuation(1.5), torque(-3.0));
        assert_eq!(
            Fallback::parse("brake", 1.0),
            Err(FallbackError::Unknown("brake".into()))
        );
        assert!(matches!(
            Fallback::parse("damp", f64::NAN),
            Err(FallbackError::Damping(g)) if g.is_nan()
        ));
        assert_eq!(Fallback::parse("zero", f64::NAN), Ok(Fallback::Zero));
        assert_eq!(f.name(), "damp");
    }

    #[test]
    fn switch_flips_at_the_tick_boundary_and_rejects_unknown_names() {
        let (mut s, g) = sup("lqr");
        s.begin_tick(0);
        s.offer("lqr", 0, torque(1.0));
        s.offer("gains", 0, torque(2.0));
        s.decide(0.0);
        let err = g.request("nope").unwrap_err();
        assert!(
            matches!(&err, SwitchError::NotHeard { name, heard } if name == "nope" && heard == &["gains", "lqr"]),
            "{err}"
        );
        assert!(err.to_string().contains("heard: [gains, lqr]"), "{err}");
        g.request("gains").unwrap();
        // Until the boundary the old controller is still in charge.
        assert_eq!(s.active(), "lqr");
        let ev = s.begin_tick(1).unwrap();
        assert_eq!(ev.from, "lqr");
        assert_eq!(ev.to, "gains");
        assert_eq!(s.offer("lqr", 1, torque(1.0)), Offer::Standby);
        assert_eq!(s.offer("gains", 1, torque(2.5)), Offer::Accepted);
        assert_eq!(s.decide(0.0).actuation, torque(2.5));
    }

    #[test]
    fn failover_takes_over_after_loss() {
        let (mut s, _gate) = both_heard_with_failover("gains");
        for k in 1..=3 {
            s.begin_tick(k);
            s.offer("gains", k, torque(2.0));
            s.decide(0.0);
        }
        assert_eq!(s.watchdog(), WatchdogState::Lost);
        let ev = s.begin_tick(4).unwrap();
        assert!(ev.failover);
        assert_eq!(s.active(), "gains");
        s.offer("gains", 4, torque(2.0));
        assert_eq!(s.decide(0.0).source, Source::Active);
    }

    #[test]
    fn source_labels_round_trip() {
        for s in Source::ALL {
            assert_eq!(s.label().parse::<Source>(), Ok(s));
        }
        assert!("stale".parse::<Source>().is_err());
    }

    #[test]
    fn an_own_switch_needs_no_registry_entry_and_flips_at_the_boundary() {
        let (mut s, _g) = sup("lqr");
        s.begin_tick(0);
        s.offer("lqr", 0, torque(1.0));
        s.decide(0.0);
        s.switch_next_tick("cold");
        assert_eq!(s.active(), "lqr");
        let ev = s.begin_tick(1).unwrap();
        assert_eq!(
            (ev.from.as_str(), ev.to.as_str(), ev.failover),
            ("lqr", "cold", false)
        );
        assert_eq!(s.offer("cold", 1, torque(4.0)), Offer::Accepted);
        assert_eq!(s.decide(0.0).actuation, torque(4.0));
        assert!(s.begin_tick(2).is_none(), "the switch is made once");
    }

    #[test]
    fn waiting_for_first_command_applies_fallback() {
        let (mut s, _g) = sup("lqr");
        for k in 0..10 {
            s.begin_tick(k);
            let d = s.decide(0.0);
            assert_eq!(d.source, Source::Fallback);
            assert_eq!(d.watchdog, WatchdogState::WaitingFirstCommand);
        }
    }

    #[test]
    fn a_dead_switch_target_escalates_to_lost_and_fails_over() {
        let (mut s, gate) = both_heard_with_failover("lqr");
        gate.request("gains").unwrap();
        s.begin_tick(1); // flips to gains, which then dies
        s.offer("lqr", 1, torque(1.0));
        let mut lost_at = None;
        for k in 1..6 {
            if k > 1 {
                s.begin_tick(k);
                s.offer("lqr", k, torque(1.0));
            }
            let d = s.decide(0.0);
            assert_eq!(d.source, Source::Fallback);
            if d.became_lost {
                lost_at = Some(k);
                break;
            }
        }
        assert_eq!(
            lost_at,
            Some(3),
            "lost after command_timeout_ticks stale ticks"
        );
        let ev = s.begin_tick(4).unwrap();
        assert!(ev.failover && ev.to == "lqr");
    }

    #[test]
    fn source_registry_is_bounded_and_spoofed_names_cannot_lock_controllers_out() {
        let (mut s, g) = sup("lqr");
        s.begin_tick(0);
        s.offer("lqr", 0, torque(0.0));
        for k in 1..5 {
            s.begin_tick(k);
            for i in 0..(MAX_SOURCES + 10) {
                s.offer(&format!("fake{k}_{i}"), k, torque(0.0));
            }
        }
        assert_eq!(g.sources().len(), MAX_SOURCES, "bounded");
        assert!(
            g.sources().iter().any(|(n, _, _)| n == "lqr"),
            "the active one is kept"
        );
        // A real controller arriving after the flood is heard and can be switched to.
        s.begin_tick(5);
        assert_eq!(s.offer("gains", 5, torque(0.0)), Offer::Standby);
        g.request("gains").unwrap();
        assert_eq!(s.begin_tick(6).unwrap().to, "gains");
    }

    #[test]
    fn silent_controllers_cannot_be_switched_to() {
        let (mut s, g) = sup("lqr");
        s.begin_tick(0);
        s.offer("gains", 0, torque(0.0));
        for k in 1..100 {
            s.begin_tick(k);
        }
        let err = g.request("gains").unwrap_err();
        assert!(
            matches!(
                err,
                SwitchError::Silent {
                    silent_ticks: 99,
                    ..
                }
            ),
            "{err}"
        );
    }
}
