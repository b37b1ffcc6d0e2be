//! The state → command step of a controller: one decoded `/joint_states`
//! sample in, at most one `/joint_command` out, with every rejection counted
//! and logged, and the `/active_controller` hooks of the same law.
//!
//! [`Step`] owns what answering needs (the law, the model's joint names, the
//! sim instance followed, the last state, the reused command message, the
//! counters); the node keeps it behind one mutex shared by the thread that
//! receives the states and the one that follows `/active_controller`. It
//! knows nothing of DDS: the node hands it each sample as its reader decoded
//! it and a sink that publishes the command, so a warm step is checked for
//! allocations without DDS (`tests/alloc_count.rs`).
//!
//! A reconfigured law is built elsewhere (the parameter-service thread) and
//! offered through [`PendingLaw`]; the step swaps it in at the next state, so
//! it never waits for the build and `update` stays allocation-free.

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use control::law::Controller;
use control::JointsState;
use msgs::seed::{JointStateView, OverflowCell};
use msgs::{JointState, Reused};
use tracing::{debug, info, warn};

use crate::adapter::{overflow_reject, set_command, state_from_msg, JointNames};
use crate::design::row_major;
use crate::state_guard::{write_command_frame_id, Admit, StateGuard};

/// Rejections of one kind logged before the rest are only counted.
const LOGGED_PER_KIND: u64 = 5;

/// A reconfigured law waiting to be swapped in at the next state.
#[derive(Default)]
pub struct PendingLaw {
    ready: AtomicBool,
    law: Mutex<Option<Box<dyn Controller>>>,
}

impl PendingLaw {
    /// Offer a built and configured law (replacing one not swapped in yet).
    pub fn offer(&self, law: Box<dyn Controller>) {
        *self.law.lock().unwrap_or_else(|e| e.into_inner()) = Some(law);
        self.ready.store(true, Ordering::Release);
    }

    /// The law offered since the last call, if any (one atomic load if none).
    fn take(&self) -> Option<Box<dyn Controller>> {
        if !self.ready.swap(false, Ordering::Acquire) {
            return None;
        }
        self.law.lock().unwrap_or_else(|e| e.into_inner()).take()
    }
}

/// What a controller did with the states it received.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// States decoded (or refused for a field over the decode limits).
    pub states: u64,
    /// Commands published.
    pub commands: u64,
    /// States not answered: undecodable, malformed or not the model's joints.
    pub rejected_states: u64,
    /// States of another sim instance while the followed one is alive.
    pub refused_states: u64,
    /// States the law refused.
    pub law_errors: u64,
    /// Commands dropped because the command writer's window was full.
    pub full_publishes: u64,
}

impl Counters {
    /// Count a state not answered; whether it is among the first of its
    /// count that get logged.
    fn reject(&mut self) -> bool {
        self.rejected_states += 1;
        self.rejected_states <= LOGGED_PER_KIND
    }
}

/// Why a command was not published.
#[derive(Debug)]
pub enum PublishError<E> {
    /// The writer's reliable window is full of unacknowledged commands (a
    /// reader that stopped acknowledging): the command is dropped, not
    /// waited for.
    Full,
    /// Any other failure of the writer.
    Other(E),
}

/// The state → command step (see the module docs).
pub struct Step {
    name: String,
    controller: Box<dyn Controller>,
    pending: Arc<PendingLaw>,
    model: JointNames,
    guard: StateGuard,
    last_state: Option<JointsState>,
    is_active: bool,
    command: Reused<JointState>,
    overflow: OverflowCell,
    counters: Counters,
    /// The last command was dropped on a full writer.
    dropping: bool,
}

impl Step {
    /// A standby step of controller `name` running `controller` on `model`'s
    /// joints. `overflow` is the cell of the seed its states are decoded with
    /// (`adapter::state_seed`); a new sim instance is followed after
    /// `silence` without a state from the followed one.
    pub fn new(
        name: &str,
        controller: Box<dyn Controller>,
        pending: Arc<PendingLaw>,
        model: JointNames,
        overflow: OverflowCell,
        silence: Duration,
    ) -> Self {
        Step {
            name: name.to_owned(),
            controller,
            pending,
            model,
            guard: StateGuard::new(silence),
            last_state: None,
            is_active: false,
            command: Reused::new(JointState::default()),
            overflow,
            counters: Counters::default(),
            dropping: false,
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Answer one `/joint_states` sample as the reader decoded it, arrived at
    /// `now`: `publish` gets the command, or is not called when the state is
    /// rejected, refused or the law fails.
    pub fn answer<D: Debug, P: Debug>(
        &mut self,
        sample: Result<JointStateView, D>,
        now: Instant,
        publish: impl FnOnce(Reused<JointState>) -> Result<(), PublishError<P>>,
    ) {
        let c = &mut self.counters;
        let msg = match sample {
            Ok(msg) => msg,
            Err(e) => {
                let Some(o) = self.overflow.take() else {
                    c.rejected_states += 1;
                    debug!("undecodable /joint_states sample: {e:?}");
                    return;
                };
                // A state with a field over the decode limits: rejected as that
                // field would be after a full decode.
                c.states += 1;
                if c.reject() {
                    match overflow_reject(o) {
                        None => warn!("state rejected (malformed frame_id): not answered"),
                        Some(r) => warn!(
                            "state rejected ({r:?}): joints over the decode limits ({o:?}) do not match the model's {:?}; not answered",
                            self.model.names()
                        ),
                    }
                }
                return;
            }
        };
        c.states += 1;
        if let Some(mut law) = self.pending.take() {
            if let (true, Some(s)) = (self.is_active, &self.last_state) {
                law.activate_joints(s);
            }
            self.controller = law;
            if let Some(k) = self.controller.gain_matrix() {
                info!("law swapped in; K = {:?}", row_major(k));
            }
        }
        match self.guard.admit(msg.frame_id(), now) {
            Admit::Answer => {}
            Admit::Follow { from } => {
                self.model.forget_learned();
                match from {
                    None => info!("following sim instance '{}'", msg.frame_id()),
                    Some(f) => info!("following sim instance '{}' ('{f}' silent)", msg.frame_id()),
                }
            }
            Admit::Refuse { first } => {
                c.refused_states += 1;
                if first {
                    warn!(
                        "another sim on this domain: refusing states of instance '{}' while following '{}'",
                        msg.frame_id(),
                        self.guard.followed().unwrap_or_default()
                    );
                }
                return;
            }
            Admit::Malformed => {
                if c.reject() {
                    warn!("state rejected (malformed frame_id): not answered");
                }
                return;
            }
        }
        let state = match state_from_msg(&msg, &mut self.model) {
            Ok(s) => s,
            Err(r) => {
                if c.reject() {
                    warn!(
                        "state rejected ({r:?}): joints {:?} do not match the model's {:?}; not answered",
                        msgs::param_table::truncate(&format!("{:?}", msg.names()), 120),
                        self.model.names()
                    );
                }
                return;
            }
        };
        self.last_state = Some(state);
        let cmd = match self.controller.update_joints(&state) {
            Ok(cmd) => cmd,
            Err(e) => {
                c.law_errors += 1;
                if c.law_errors <= LOGGED_PER_KIND {
                    warn!("law refused the state: {e}");
                }
                return;
            }
        };
        let names = self.model.names().unwrap_or_default();
        let m = self.command.get_mut();
        write_command_frame_id(&mut m.header.frame_id, &self.name, msg.frame_id());
        set_command(m, msg.stamp, names, &cmd);
        match publish(self.command.share()) {
            Ok(()) => {
                c.commands += 1;
                self.dropping = false;
            }
            Err(PublishError::Full) => {
                c.full_publishes += 1;
                // Once per episode of drops, and every 1000th within one.
                if !std::mem::replace(&mut self.dropping, true)
                    || c.full_publishes.is_multiple_of(1000)
                {
                    warn!(
                        "/joint_command not published: the writer's window is full (a reader does not acknowledge); {} commands dropped so far",
                        c.full_publishes
                    );
                }
            }
            Err(PublishError::Other(e)) => warn!("publishing /joint_command failed: {e:?}"),
        }
    }

    /// Follow `/active_controller` naming `active`: run the law's activate
    /// hook (from the last state) when it names this controller and it was
    /// standby, the deactivate hook when it names another one.
    pub fn follow_active_controller(&mut self, active: &str) {
        let now_active = active == self.name;
        if now_active && !self.is_active {
            if let Some(s) = &self.last_state {
                self.controller.activate_joints(s);
            }
            info!("now active");
        } else if !now_active && self.is_active {
            self.controller.deactivate();
            info!("now standby ('{active}' is active)");
        }
        self.is_active = now_active;
    }
}
