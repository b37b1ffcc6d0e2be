//! The message and service structs.
//!
//! Field order and Rust types follow the ROS 2 `.msg` definitions exactly (that is what makes the
//! serde/CDR encoding wire-compatible): `int32` → `i32`, `uint32` → `u32`, `float64` → `f64`,
//! `byte`/`uint8` → `u8`, `bool` → `bool`, `string` → `String`, `T[]` → `Vec<T>`, nested
//! messages → nested structs.

use ros2_client::{Message, MessageTypeName, ServiceTypeName};
use serde::{Deserialize, Serialize};

/// A ROS 2 message type of this crate: its ROS type name and `.msg` definition.
pub trait RosMessage: Message + Clone + std::fmt::Debug + PartialEq + 'static {
    /// Full ROS type name, `pkg/msg/Type` (what `ros2 topic list -t` prints).
    const TYPE: &'static str;

    /// The package, e.g. `sensor_msgs`.
    fn package() -> &'static str {
        split_type(Self::TYPE).0
    }

    /// The bare type name, e.g. `JointState`.
    fn name() -> &'static str {
        split_type(Self::TYPE).1
    }

    /// The ros2-client type name, e.g. `("sensor_msgs", "JointState")`.
    fn type_name() -> MessageTypeName {
        MessageTypeName::new(Self::package(), Self::name())
    }

    /// The `.msg` text of this type alone (as installed by ROS 2 Kilted).
    fn msg_definition() -> &'static str {
        crate::definitions::definition(Self::TYPE).unwrap_or("")
    }

    /// The full rosbag2 `ros2msg` schema: this definition followed by every dependency.
    fn ros2msg_schema() -> String {
        crate::definitions::ros2msg_schema(Self::TYPE).unwrap_or_default()
    }
}

/// A ROS 2 service type of this crate.
pub trait RosService {
    /// Request struct.
    type Request: Message + Clone + std::fmt::Debug + PartialEq + 'static;
    /// Response struct.
    type Response: Message + Clone + std::fmt::Debug + PartialEq + 'static;
    /// Full ROS type name, `pkg/srv/Type`.
    const TYPE: &'static str;

    /// The ros2-client service type name, e.g. `("std_srvs", "Trigger")`.
    fn type_name() -> ServiceTypeName {
        let (pkg, name) = split_type(Self::TYPE);
        ServiceTypeName::new(pkg, name)
    }
}

/// `"pkg/msg/Type"` → `("pkg", "Type")`.
fn split_type(full: &str) -> (&str, &str) {
    let pkg = full.split('/').next().unwrap_or(full);
    let name = full.rsplit('/').next().unwrap_or(full);
    (pkg, name)
}

macro_rules! ros_message {
    ($t:ty, $name:literal) => {
        impl Message for $t {}
        impl RosMessage for $t {
            const TYPE: &'static str = $name;
        }
    };
}

/// `builtin_interfaces/msg/Time`. See [`crate::time`] for exact conversions.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    /// Seconds, valid over all `i32` values.
    pub sec: i32,
    /// Nanoseconds, in `[0, 1e9)`.
    pub nanosec: u32,
}
ros_message!(Time, "builtin_interfaces/msg/Time");

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Time stamp.
    pub stamp: Time,
    /// Frame (for `/joint_command`: the sending controller's name).
    pub frame_id: String,
}
ros_message!(Header, "std_msgs/msg/Header");

impl Header {
    /// A header with the given stamp and frame id.
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Self {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

/// `std_msgs/msg/String` (named `StringMsg` so it does not shadow [`String`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}
ros_message!(StringMsg, "std_msgs/msg/String");

impl StringMsg {
    /// Wrap a string.
    pub fn new(data: impl Into<String>) -> Self {
        Self { data: data.into() }
    }
}

/// `sensor_msgs/msg/JointState`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad).
    pub position: Vec<f64>,
    /// Velocities (rad/s).
    pub velocity: Vec<f64>,
    /// Efforts (N·m).
    pub effort: Vec<f64>,
}
ros_message!(JointState, "sensor_msgs/msg/JointState");

impl JointState {
    /// A one-joint state as `/joint_states` carries it.
    pub fn single(
        header: Header,
        joint: impl Into<String>,
        position: f64,
        velocity: f64,
        effort: f64,
    ) -> Self {
        Self {
            header,
            name: vec![joint.into()],
            position: vec![position],
            velocity: vec![velocity],
            effort: vec![effort],
        }
    }

    /// A torque command as `/joint_command` carries it: `effort = [torque]`.
    pub fn torque_command(header: Header, joint: impl Into<String>, torque: f64) -> Self {
        Self {
            header,
            name: vec![joint.into()],
            position: vec![],
            velocity: vec![],
            effort: vec![torque],
        }
    }

    /// A servo command: `velocity = [target rad/s]`, `effort = [max torque N·m]`.
    pub fn velocity_command(
        header: Header,
        joint: impl Into<String>,
        velocity: f64,
        max_torque: f64,
    ) -> Self {
        Self {
            header,
            name: vec![joint.into()],
            position: vec![],
            velocity: vec![velocity],
            effort: vec![max_torque],
        }
    }
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}
ros_message!(Vector3, "geometry_msgs/msg/Vector3");

impl Vector3 {
    /// Construct from components.
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
}

/// `geometry_msgs/msg/Wrench`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force (N).
    pub force: Vector3,
    /// Torque (N·m).
    pub torque: Vector3,
}
ros_message!(Wrench, "geometry_msgs/msg/Wrench");

/// `geometry_msgs/msg/WrenchStamped` (`/impulse`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The wrench.
    pub wrench: Wrench,
}
ros_message!(WrenchStamped, "geometry_msgs/msg/WrenchStamped");

/// `rosgraph_msgs/msg/Clock` (`/clock`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clock {
    /// The current (sim) time.
    pub clock: Time,
}
ros_message!(Clock, "rosgraph_msgs/msg/Clock");

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValue {
    /// Label.
    pub key: String,
    /// Value.
    pub value: String,
}
ros_message!(KeyValue, "diagnostic_msgs/msg/KeyValue");

impl KeyValue {
    /// Construct from anything printable.
    pub fn new(key: impl Into<String>, value: impl ToString) -> Self {
        Self {
            key: key.into(),
            value: value.to_string(),
        }
    }
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// One of [`Self::OK`], [`Self::WARN`], [`Self::ERROR`], [`Self::STALE`] (a ROS `byte`).
    pub level: u8,
    /// Component name.
    pub name: String,
    /// Human-readable status.
    pub message: String,
    /// Hardware id.
    pub hardware_id: String,
    /// Values.
    pub values: Vec<KeyValue>,
}
ros_message!(DiagnosticStatus, "diagnostic_msgs/msg/DiagnosticStatus");

impl DiagnosticStatus {
    /// Level OK.
    pub const OK: u8 = 0;
    /// Level WARN.
    pub const WARN: u8 = 1;
    /// Level ERROR.
    pub const ERROR: u8 = 2;
    /// Level STALE.
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/msg/DiagnosticArray` (`/diagnostics`).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Stamp.
    pub header: Header,
    /// Statuses.
    pub status: Vec<DiagnosticStatus>,
}
ros_message!(DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray");

/// `std_srvs/srv/Trigger` request. ROS IDL gives empty structs one dummy `uint8` member, so
/// CDR carries one byte; it must be here for the encoding to match.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// Dummy member required by IDL for empty structs (always 0).
    pub structure_needs_at_least_one_member: u8,
}
impl Message for TriggerRequest {}

/// `std_srvs/srv/Trigger` response.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TriggerResponse {
    /// Whether the triggered action succeeded.
    pub success: bool,
    /// Informational message.
    pub message: String,
}
impl Message for TriggerResponse {}

/// `std_srvs/srv/SetBool` request.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetBoolRequest {
    /// The value to set.
    pub data: bool,
}
impl Message for SetBoolRequest {}

/// `std_srvs/srv/SetBool` response (same shape as [`TriggerResponse`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetBoolResponse {
    /// Whether setting succeeded.
    pub success: bool,
    /// Informational message.
    pub message: String,
}
impl Message for SetBoolResponse {}

/// Marker for the `std_srvs/srv/Trigger` service.
#[derive(Clone, Copy, Debug)]
pub enum Trigger {}
impl RosService for Trigger {
    type Request = TriggerRequest;
    type Response = TriggerResponse;
    const TYPE: &'static str = "std_srvs/srv/Trigger";
}

/// Marker for the `std_srvs/srv/SetBool` service.
#[derive(Clone, Copy, Debug)]
pub enum SetBool {}
impl RosService for SetBool {
    type Request = SetBoolRequest;
    type Response = SetBoolResponse;
    const TYPE: &'static str = "std_srvs/srv/SetBool";
}
