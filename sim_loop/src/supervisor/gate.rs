//! The switch gate: the registry of heard command sources and the pending
//! switch, shared between the tick loop and the parameter-service thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use super::SwitchError;

/// A controller the sim has heard from on `/joint_command`.
#[derive(Debug)]
pub struct SourceRecord {
    /// The source's name (the command's `header.frame_id`).
    pub name: String,
    /// Tick counter value when a valid command from it last arrived.
    pub(super) last_heard_tick: AtomicU64,
    pub(super) commands: AtomicU64,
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
    pub(super) sources: Mutex<Vec<Arc<SourceRecord>>>,
    /// Monotonic tick counter (never reset by `~/reset`), for recency checks.
    pub(super) tick_counter: AtomicU64,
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

    pub(super) fn take_pending(&self) -> Option<String> {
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
