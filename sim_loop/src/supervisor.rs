//! Command arbitration and the watchdog: which controller's command the sim
//! applies in each tick, and what happens when that controller goes quiet.
//!
//! This module is plain Rust (no ROS types) so that every rule below is tested
//! in isolation; [`crate::tick::TickCore`] runs it once per tick, fed with the
//! commands its [`crate::tick::TickIo`] offers (the node: those decoded from
//! `/joint_command`).
//!
//! Rules (the ros2_control controller-manager discipline, for any number of joints: a command commands them all):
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

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use control::{Joints, JointsCommand};

mod gate;
pub use gate::{SourceRecord, SwitchGate, MAX_SOURCES};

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
    /// Viscous damping `τᵢ = −gain·q̇ᵢ` on each joint, which bleeds energy
    /// without trying to hold any posture.
    Damp {
        /// The damping gain (N·m per rad/s).
        gain_nm_s_per_rad: f64,
    },
}

impl Fallback {
    /// The joint torques this fallback asks for at joint velocities
    /// `velocity_rad_s` (one per joint).
    pub fn actuation(&self, velocity_rad_s: &Joints) -> JointsCommand {
        let mut torque_nm = *velocity_rad_s;
        for t in torque_nm.as_mut_slice() {
            *t = match *self {
                Fallback::Zero => 0.0,
                Fallback::Damp { gain_nm_s_per_rad } => -gain_nm_s_per_rad * *t,
            };
        }
        JointsCommand::Torque { torque_nm }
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
    /// What the scenario applies during the tick (every joint).
    pub actuation: JointsCommand,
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

/// Per-tick arbitration. Owned by the tick loop.
#[derive(Debug)]
pub struct Supervisor {
    cfg: WatchdogConfig,
    gate: Arc<SwitchGate>,
    /// Local copy of the registry for lock-free lookups on the hot path.
    local_sources: Vec<Arc<SourceRecord>>,
    active: String,
    expected_stamp_ns: i64,
    this_tick: Option<JointsCommand>,
    /// Set by `decide`: the tick's command is fixed, later ones are late.
    decided: bool,
    last_active: Option<JointsCommand>,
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
    pub fn offer(&mut self, source: &str, stamp_ns: i64, actuation: JointsCommand) -> Offer {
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
    /// `velocity_rad_s` are the joint rates of the state this tick answers
    /// (the damping fallback's input).
    pub fn decide(&mut self, velocity_rad_s: &Joints) -> Decision {
        self.decided = true;
        let before = self.state;
        let fallback = self.cfg.fallback.actuation(velocity_rad_s);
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
mod tests;
