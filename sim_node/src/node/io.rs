//! The node's side of the tick sequence: [`NodeIo`] implements
//! [`sim_loop::TickIo`] over DDS, so the sequence itself ([`TickCore::tick`])
//! is the same one the in-process runner and the benchmark run.
//!
//! [`TickCore::tick`]: sim_loop::TickCore::tick

use std::time::{Duration, Instant};

use msgs::{JointState, Reused};
use ros2_client::{Node, ParameterValue, Subscription};
use sim_core::{LinkTorques, SimState};
use sim_loop::{SwitchEvent, TickIo, Waited};
use tracing::{info, warn};

use super::endpoints::{publish_active, publish_state, Endpoints};
use super::intake::{CommandStream, Seeds};
use super::Shared;
use crate::stats::inc;
use crate::supervisor::Supervisor;
use crate::wire::{Command, Limits};

/// What one tick borrows from the node: the endpoints, the receive path and
/// the timing of this tick's wait.
pub(super) struct NodeIo<'a, S> {
    pub(super) ep: &'a Endpoints,
    pub(super) shared: &'a Shared,
    pub(super) node: &'a Node,
    pub(super) diag_events: &'a smol::channel::Sender<()>,
    pub(super) joints: &'static [&'static str],
    /// The links an `/impulse` can push (its frame_id).
    pub(super) links: &'static [&'static str],
    pub(super) limits: Limits,
    pub(super) max_torque_nm: f64,
    pub(super) seeds: &'a Seeds,
    /// The `/joint_states` message, updated in place each publish.
    pub(super) state_msg: &'a mut Reused<JointState>,
    pub(super) commands: &'a Subscription<Command>,
    pub(super) stream: &'a mut S,
    /// The wait for the active command ends here.
    pub(super) wait_until: Instant,
    /// Lockstep: republish the state this often while waiting.
    pub(super) retry: Option<Duration>,
    /// When this tick's state was first published.
    pub(super) published: Option<Instant>,
    /// State publish → the active command, when it came in time.
    pub(super) latency: Option<Duration>,
}

impl<S: CommandStream> TickIo for NodeIo<'_, S> {
    fn on_switch(&mut self, ev: &SwitchEvent, state: &SimState) {
        inc(&self.shared.stats.switches);
        info!(
            "active controller: '{}' -> '{}'{} at t = {:.6} s",
            ev.from,
            ev.to,
            if ev.failover { " (failover)" } else { "" },
            state.sim_time_s
        );
        publish_active(self.ep, &ev.to);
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

    fn publish_state(&mut self, state: &SimState, _stamp_ns: i64) {
        publish_state(self.ep, self.shared, self.state_msg, state);
        self.published = Some(Instant::now());
    }

    fn offer_commands(
        &mut self,
        supervisor: &mut Supervisor,
        state: &SimState,
        _stamp_ns: i64,
    ) -> Waited {
        let waited = self.wait_for_command(supervisor, state);
        if waited == Waited::Got {
            self.latency = self.published.map(|p| p.elapsed());
        }
        waited
    }

    fn topic_impulse_nm(&mut self, _state: &SimState, stamp_ns: i64) -> LinkTorques {
        self.take_impulses(stamp_ns)
    }

    fn after_step(&mut self, supervisor: &mut Supervisor) {
        self.drain_commands(supervisor);
    }
}
