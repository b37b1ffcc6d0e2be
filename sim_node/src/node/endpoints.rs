//! The topic endpoints the tick loop owns and the publishing of state,
//! `/clock` and `/active_controller`; the topics are created with the names the
//! configuration resolved (namespace, remaps), always absolute.

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Context as _;

use msgs::{qos, topics, Clock, JointState, Reused, RosMessage, StringMsg, WrenchStamped};
use ros2_client::{Name, Node, Publisher, Subscription};
use tracing::warn;

use sim_core::SimState;

use super::Shared;
use crate::stats::Stats;
use crate::wire::{self, Command};

/// Endpoints owned by the tick loop.
pub(super) struct Endpoints {
    /// Publishes the one state message the tick loop updates in place.
    pub(super) states: Publisher<Reused<JointState>>,
    pub(super) clock: Publisher<Clock>,
    pub(super) active: Publisher<StringMsg>,
    pub(super) impulses: Subscription<WrenchStamped>,
}

pub(super) fn make_endpoints(
    node: &mut Node,
    names: &topics::Resolved,
    period: Duration,
) -> anyhow::Result<(Endpoints, Subscription<Command>)> {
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
        let n = Name::parse(name).with_context(|| format!("topic {name}"))?;
        node.create_topic(&n, M::type_name(), q)
            .with_context(|| format!("topic {name}"))
    }
    let t = topic::<JointState>(node, &names.joint_states, &qos::state())?;
    let states = node
        .create_publisher(&t, Some(on_tick(qos::state())))
        .context("/joint_states publisher")?;
    let t = topic::<Clock>(node, &names.clock, &qos::clock())?;
    let clock = node
        .create_publisher(&t, Some(on_tick(qos::clock())))
        .context("/clock publisher")?;
    let t = topic::<StringMsg>(node, &names.active_controller, &qos::active_controller())?;
    let active = node
        .create_publisher(&t, Some(qos::active_controller()))
        .context("/active_controller publisher")?;
    let t = topic::<JointState>(node, &names.joint_command, &qos::command())?;
    let commands: Subscription<Command> = node
        .create_subscription(&t, Some(qos::command_reader()))
        .context("/joint_command subscription")?;
    let t = topic::<WrenchStamped>(node, &names.impulse, &qos::impulse())?;
    let impulses = node
        .create_subscription(&t, Some(qos::impulse()))
        .context("/impulse subscription")?;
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

/// Count a failed publish; log the 1st, 2nd, 4th, 8th... so a slow
/// subscriber cannot flood the log from the tick loop.
fn publish_failed(stats: &Stats, topic: &str, e: impl std::fmt::Debug) {
    let n = stats.publish_failures.fetch_add(1, Ordering::Relaxed) + 1;
    if n.is_power_of_two() {
        warn!("publishing {topic} failed ({n} failures so far): {e:?}");
    }
}

/// Announce `name` on `/active_controller` (latched).
pub(super) fn publish_active(ep: &Endpoints, name: &str) {
    if let Err(e) = ep.active.publish(StringMsg::new(name)) {
        warn!("publishing /active_controller failed: {e:?}");
    }
}

/// Publish `st` on `/joint_states` (`msg`, the node's state message, updated
/// in place: the writer serializes it and drops its handle) and its time on
/// `/clock`.
pub(super) fn publish_state(
    ep: &Endpoints,
    shared: &Shared,
    msg: &mut Reused<JointState>,
    st: &SimState,
) {
    wire::update_state(msg.get_mut(), st);
    let stamp = msg.header.stamp;
    if let Err(e) = ep.states.publish(msg.share()) {
        publish_failed(&shared.stats, topics::JOINT_STATES, e);
    }
    if let Err(e) = ep.clock.publish(Clock { clock: stamp }) {
        publish_failed(&shared.stats, topics::CLOCK, e);
    }
}
