//! QoS profiles of the stack, built explicitly (never rely on ros2-client's defaults: its
//! default *subscription* QoS is BestEffort depth 1).
//!
//! The functions return [`QosProfile`], which is what ros2-client 0.12's `create_topic`,
//! `create_publisher`, `create_subscription`, `create_server` take; [`to_dds`] gives the
//! equivalent [`rustdds::QosPolicies`] for code that talks to RustDDS directly.
//!
//! | topic                | reliability | durability      | history     |
//! |----------------------|-------------|-----------------|-------------|
//! | `/joint_states`      | reliable    | volatile        | keep last 10|
//! | `/joint_command`     | reliable    | volatile        | keep last 10|
//! | `/impulse`           | reliable    | volatile        | keep last 10|
//! | `/diagnostics`       | reliable    | volatile        | keep last 10|
//! | `/active_controller` | reliable    | transient local | keep last 1 |
//! | `/clock` (publisher) | reliable    | volatile        | keep last 1 |
//! | `/clock` (subscriber)| best effort | volatile        | keep last 1 |
//!
//! `/clock`: rclpy's and rclcpp's time source subscribe best effort, keep last 1 (ROS
//! `ClockQoS`). A reliable writer matches both best-effort and reliable readers, so the sim
//! publishes reliable; subscribers should use [`clock_subscription`], which matches any writer.

use std::time::Duration;

use ros2_client::qos::{Durability, History, Liveliness, QosProfile, Reliability, WhenFull};

/// How long a reliable `publish` may block when RustDDS's send window is full before it returns
/// `WouldBlock` (the sample is then dropped and the caller should count it). Short, because the
/// sim must not miss its 33 ms tick for a slow subscriber.
pub const PUBLISH_WHEN_FULL: WhenFull = WhenFull::Wait(Duration::from_millis(5));

const fn base(reliability: Reliability, durability: Durability, depth: usize) -> QosProfile {
    QosProfile {
        reliability,
        durability,
        history: History::KeepLast { depth },
        deadline: None,
        lifespan: None,
        liveliness: Liveliness::Automatic,
        liveliness_lease: None,
    }
}

const RELIABLE: Reliability = Reliability::Reliable {
    when_full: PUBLISH_WHEN_FULL,
};

/// Reliable, volatile, keep last 10 (the stack's default for streaming topics).
pub const fn reliable_volatile_10() -> QosProfile {
    base(RELIABLE, Durability::Volatile, 10)
}

/// `/joint_states`: reliable, volatile, keep last 10.
pub const fn state() -> QosProfile {
    reliable_volatile_10()
}

/// `/joint_command`: reliable, volatile, keep last 10.
pub const fn command() -> QosProfile {
    reliable_volatile_10()
}

/// Depth of the sim's `/joint_command` reader history. Keep-last depth is
/// local to the reader (it does not take part in matching), and one
/// instance holds every sender's commands: at 10, a burst of a few dozen
/// samples from anyone would evict the active controller's command before
/// the tick reads it. Samples are small and the tick drains them every
/// period, so a deep history costs little.
pub const COMMAND_READER_DEPTH: usize = 1000;

/// The sim's `/joint_command` reader: [`command`] with a deeper local history
/// ([`COMMAND_READER_DEPTH`]); matches exactly what [`command`] matches.
pub const fn command_reader() -> QosProfile {
    base(RELIABLE, Durability::Volatile, COMMAND_READER_DEPTH)
}

/// `/impulse`: reliable, volatile, keep last 10.
pub const fn impulse() -> QosProfile {
    reliable_volatile_10()
}

/// `/diagnostics`: reliable, volatile, keep last 10.
pub const fn diagnostics() -> QosProfile {
    reliable_volatile_10()
}

/// `/active_controller`: reliable, transient local, keep last 1 (latched; needed on both ends).
pub const fn active_controller() -> QosProfile {
    base(RELIABLE, Durability::TransientLocal, 1)
}

/// `/clock` publisher: reliable, volatile, keep last 1.
pub const fn clock() -> QosProfile {
    base(RELIABLE, Durability::Volatile, 1)
}

/// `/clock` subscriber: best effort, volatile, keep last 1 (ROS `ClockQoS`).
pub const fn clock_subscription() -> QosProfile {
    base(Reliability::BestEffort, Durability::Volatile, 1)
}

/// Services (request and response topics): reliable, volatile, keep last 10 — the rmw
/// services default.
pub const fn service() -> QosProfile {
    reliable_volatile_10()
}

/// The profile for one of the stack's topics (publisher side), `None` for unknown topics.
pub fn for_topic(topic: &str) -> Option<QosProfile> {
    use crate::topics::*;
    Some(match topic {
        JOINT_STATES => state(),
        JOINT_COMMAND => command(),
        IMPULSE => impulse(),
        DIAGNOSTICS => diagnostics(),
        ACTIVE_CONTROLLER => active_controller(),
        CLOCK => clock(),
        _ => return None,
    })
}

/// The equivalent RustDDS policies.
pub fn to_dds(profile: &QosProfile) -> rustdds::QosPolicies {
    profile.into()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustdds::policy;

    #[test]
    fn profiles_are_explicit() {
        let q = to_dds(&state());
        assert!(matches!(
            q.reliability(),
            Some(policy::Reliability::Reliable { .. })
        ));
        assert_eq!(q.durability(), Some(policy::Durability::Volatile));
        assert_eq!(q.history(), Some(policy::History::KeepLast { depth: 10 }));
        let q = to_dds(&active_controller());
        assert_eq!(q.durability(), Some(policy::Durability::TransientLocal));
        assert_eq!(q.history(), Some(policy::History::KeepLast { depth: 1 }));
        let q = to_dds(&clock_subscription());
        assert_eq!(q.reliability(), Some(policy::Reliability::BestEffort));
        assert_eq!(for_topic("/active_controller"), Some(active_controller()));
        assert_eq!(for_topic("/nope"), None);
        for (t, _) in crate::topics::ALL {
            assert!(for_topic(t).is_some(), "{t}");
        }
    }
}
