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
//!   conversion ([`time`]), CDR helpers ([`cdr`]), the ROS 2 params-file reader ([`params`]),
//!   the declarative parameter tables of the nodes ([`param_table`]), the scenario choice
//!   ([`scenario`]) and design-model choice ([`design_model`]), the `/diagnostics` key
//!   names ([`diagnostics`]), the nodes' log setup ([`logging`]) and flag parsing ([`cli`]);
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
pub mod ros_args;
pub mod scenario;
pub mod time;
pub mod types;

pub use context::{
    domain_id_from_env, ros_context, ros_context_for_domain, ContextError, MAX_SAMPLE_BYTES,
};
pub use types::*;

/// Topic names of the stack (absolute ROS names).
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

    /// Parse a topic string (such as the constants above) into a ros2-client [`Name`](ros2_client::Name).
    pub fn name(topic: &str) -> Result<ros2_client::Name, ros2_client::names::NameError> {
        ros2_client::Name::parse(topic)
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
