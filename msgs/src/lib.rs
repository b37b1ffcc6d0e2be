//! The stack's ROS 2 contract in one place.
//!
//! * Message and service types — serde structs whose CDR encoding is byte-for-byte what rclpy /
//!   rclcpp put on the wire — for exactly the standard interfaces the stack uses
//!   ([`Time`], [`Header`], [`StringMsg`], [`JointState`], [`Vector3`], [`Wrench`],
//!   [`WrenchStamped`], [`Clock`], [`DiagnosticArray`], [`DiagnosticStatus`], [`KeyValue`],
//!   std_srvs [`Trigger`] and [`SetBool`]). No custom interface package: every ROS 2 install can
//!   echo every topic.
//! * Each type's ROS name ([`RosMessage`], [`RosService`]) and its full Kilted `.msg` text
//!   ([`definitions`]), from which [`definitions::ros2msg_schema`] builds the rosbag2 `ros2msg`
//!   schema exactly as `ros2 bag record` writes it.
//! * Topic names ([`topics`]), joint names ([`joints`]), QoS profiles ([`qos`]), a
//!   `ROS_DOMAIN_ID`-honouring context helper ([`ros_context`]), exact sim-time ↔ stamp
//!   conversion ([`time`]), CDR helpers ([`cdr`]) and bounded in-place decoding ([`seed`]: a
//!   `sensor_msgs/JointState` into a fixed-size view, the nodes' hot-path decoder), a message published every tick without being
//!   rebuilt ([`Reused`]), the ROS 2 params-file reader ([`params`]),
//!   the declarative parameter tables of the nodes ([`param_table`]), the scenario choice
//!   ([`scenario`]), the nodes' real-time scheduling ([`sched`]) and design-model choice ([`design_model`]), the `/diagnostics` key
//!   names ([`diagnostics`]), the nodes' log setup ([`logging`]), flag parsing ([`cli`]) and the
//!   standard ROS 2 arguments with rcl's name resolution ([`ros_args`]);
//!   input validation lives with its user, `sim_node::wire`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod cdr;
pub mod cli;
pub mod context;
pub mod definitions;
pub mod design_model;
pub mod diagnostics;
pub mod logging;
pub mod param_table;
pub mod params;
pub mod qos;
pub mod reused;
pub mod ros_args;
pub mod scenario;
pub mod sched;
pub mod seed;
pub mod time;
pub mod types;

pub use context::{
    domain_id_from_env, ros_context, ros_context_for_domain, ContextError, MAX_SAMPLE_BYTES,
};
pub use reused::Reused;
pub use types::*;

/// Topic names of the stack (their names in the root namespace) and how a node resolves them.
pub mod topics {
    /// `sensor_msgs/msg/JointState`, published by the sim every tick.
    pub const JOINT_STATES: &str = "/joint_states";
    /// `sensor_msgs/msg/JointState`, published by every controller once per state received.
    pub const JOINT_COMMAND: &str = "/joint_command";
    /// `geometry_msgs/msg/WrenchStamped`: a torque applied to the body for the next tick.
    pub const IMPULSE: &str = "/impulse";
    /// `std_msgs/msg/String`, transient local: the controller in charge.
    pub const ACTIVE_CONTROLLER: &str = "/active_controller";
    /// `diagnostic_msgs/msg/DiagnosticArray` at 1 Hz.
    pub const DIAGNOSTICS: &str = "/diagnostics";
    /// `rosgraph_msgs/msg/Clock`, published by the sim every tick.
    pub const CLOCK: &str = "/clock";

    /// Every topic of the stack with its ROS type name (`pkg/msg/Type`).
    pub const ALL: [(&str, &str); 6] = [
        (JOINT_STATES, "sensor_msgs/msg/JointState"),
        (JOINT_COMMAND, "sensor_msgs/msg/JointState"),
        (IMPULSE, "geometry_msgs/msg/WrenchStamped"),
        (ACTIVE_CONTROLLER, "std_msgs/msg/String"),
        (DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray"),
        (CLOCK, "rosgraph_msgs/msg/Clock"),
    ];

    /// The ROS type name (`pkg/msg/Type`) of one of the stack's topics.
    pub fn type_of(topic: &str) -> Option<&'static str> {
        ALL.iter().find(|(t, _)| *t == topic).map(|(_, ty)| *ty)
    }

    /// The stack topic (its root-namespace name, one of [`ALL`]) that a resolved topic name is
    /// in some namespace: `/robot2/active_controller` is [`ACTIVE_CONTROLLER`], and so is
    /// `active_controller`. Robot topics are recognised under any namespace, global ones only
    /// as themselves (`/clock`, `/diagnostics`) or under a namespace they were remapped into
    /// (`/robot1/clock`, as `launch.sh` gives each robot's sim its own clock). Type and QoS of
    /// such a topic are the stack's.
    pub fn stack_topic_of(name: &str) -> Option<&'static str> {
        let base = name.rsplit('/').next().unwrap_or(name);
        ALL.iter()
            .map(|(t, _)| *t)
            .find(|t| t.trim_start_matches('/') == base)
    }

    /// Parse a topic string (such as the constants above) into a ros2-client [`Name`](ros2_client::Name).
    pub fn name(topic: &str) -> Result<ros2_client::Name, ros2_client::names::NameError> {
        ros2_client::Name::parse(topic)
    }

    /// Whether a topic of the stack belongs to one robot (resolved under the node's namespace)
    /// or to the whole domain. The constants above are the names in the root namespace.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Scope {
        /// `joint_states`, `joint_command`, `impulse`, `active_controller`: relative names, so
        /// `/robot1/joint_states` under `__ns:=/robot1`.
        Robot,
        /// `/clock` (rclcpp's and rclpy's time source, and gz's clock bridge, use the absolute
        /// `/clock` whatever the namespace) and `/diagnostics` (the aggregator's global input).
        Global,
    }

    /// The scope of one of the stack's topics (the constants above).
    pub fn scope_of(topic: &str) -> Scope {
        if topic == CLOCK || topic == DIAGNOSTICS {
            Scope::Global
        } else {
            Scope::Robot
        }
    }

    /// The name a node uses for one of the stack's topics: a robot topic relative to the node's
    /// namespace, a global one absolute; then the `-r` remaps.
    pub fn resolve(
        node: &crate::ros_args::NodeArgs,
        topic: &str,
    ) -> Result<String, crate::ros_args::NameError> {
        match scope_of(topic) {
            Scope::Robot => node.topic(topic.trim_start_matches('/')),
            Scope::Global => node.topic(topic),
        }
    }

    /// The stack's topics as one node resolves them ([`resolve`]).
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct Resolved {
        /// [`JOINT_STATES`].
        pub joint_states: String,
        /// [`JOINT_COMMAND`].
        pub joint_command: String,
        /// [`IMPULSE`].
        pub impulse: String,
        /// [`ACTIVE_CONTROLLER`].
        pub active_controller: String,
        /// [`DIAGNOSTICS`].
        pub diagnostics: String,
        /// [`CLOCK`].
        pub clock: String,
    }

    impl Resolved {
        /// Resolve every topic for `node`.
        pub fn new(node: &crate::ros_args::NodeArgs) -> Result<Self, crate::ros_args::NameError> {
            Ok(Resolved {
                joint_states: resolve(node, JOINT_STATES)?,
                joint_command: resolve(node, JOINT_COMMAND)?,
                impulse: resolve(node, IMPULSE)?,
                active_controller: resolve(node, ACTIVE_CONTROLLER)?,
                diagnostics: resolve(node, DIAGNOSTICS)?,
                clock: resolve(node, CLOCK)?,
            })
        }
    }

    impl Default for Resolved {
        /// The names in the root namespace without remaps: the constants.
        fn default() -> Self {
            Resolved {
                joint_states: JOINT_STATES.to_owned(),
                joint_command: JOINT_COMMAND.to_owned(),
                impulse: IMPULSE.to_owned(),
                active_controller: ACTIVE_CONTROLLER.to_owned(),
                diagnostics: DIAGNOSTICS.to_owned(),
                clock: CLOCK.to_owned(),
            }
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;
        use crate::ros_args::{split_ros_args, NodeArgs};

        fn node(line: &str) -> NodeArgs {
            let s = split_ros_args(std::iter::once("p").chain(line.split_whitespace())).unwrap();
            NodeArgs::new(s.ros, "sim").unwrap()
        }

        #[test]
        fn robot_topics_go_under_the_namespace_global_ones_do_not() {
            assert_eq!(Resolved::new(&node("")).unwrap(), Resolved::default());
            let r = Resolved::new(&node("--ros-args -r __ns:=/robot1 -r impulse:=kick")).unwrap();
            assert_eq!(r.joint_states, "/robot1/joint_states");
            assert_eq!(r.joint_command, "/robot1/joint_command");
            assert_eq!(r.impulse, "/robot1/kick");
            assert_eq!(r.active_controller, "/robot1/active_controller");
            assert_eq!(r.diagnostics, "/diagnostics");
            assert_eq!(r.clock, "/clock");
            let r = Resolved::new(&node("--ros-args -r __ns:=/r2 -r /clock:=clock")).unwrap();
            assert_eq!(r.clock, "/r2/clock");
        }

        #[test]
        fn a_stack_topic_is_recognised_under_any_namespace() {
            for (t, _) in ALL {
                assert_eq!(stack_topic_of(t), Some(t));
                assert_eq!(stack_topic_of(t.trim_start_matches('/')), Some(t));
                assert_eq!(stack_topic_of(&format!("/fleet/robot1{t}")), Some(t));
            }
            assert_eq!(stack_topic_of("/robot1/joint_states_raw"), None);
            assert_eq!(stack_topic_of("/joint_states/extra"), None);
            assert_eq!(stack_topic_of("/chatter"), None);
        }
    }
}

/// Joint names (the entries of `JointState.name`; which a scenario publishes:
/// `ScenarioKind::joint_names`).
pub mod joints {
    /// The ankle: the inverted pendulum's joint, and the leg's lower hinge.
    pub const ANKLE: &str = control::leg::JOINT_NAMES[0];
    /// The hip: the falling body's joint, and the leg's upper hinge.
    pub const HIP: &str = control::leg::JOINT_NAMES[1];
    /// All joint names the sim can publish.
    pub const ALL: [&str; 2] = control::leg::JOINT_NAMES;
}

/// Default node names.
pub mod nodes {
    /// The simulator node (`sim_node`), unless `--node-name` says otherwise.
    pub const SIM: &str = "sim";
}
