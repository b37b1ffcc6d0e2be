//! What viz serves: the channel table (topic, schema name, JSON schema) and the JSON encoding of
//! each message (pure: no DDS, no server).
//!
//! Every channel is JSON-encoded with a JSON schema, so both the Foxglove app (plots, raw
//! messages, the 3D panel) and the plain-JS page decode the same frames. The ROS messages are
//! encoded with the same serde derive that gives their CDR form, so the JSON field names are the
//! `.msg` field names (`/joint_states.position[0]` in a Foxglove plot is θ in rad). NaN and ±∞
//! have no JSON form and are written as `null`.

use serde::Serialize;
use serde_json::{json, Value};

/// The 3D scene's topic (not a ROS topic: viz builds it).
pub const SCENE_TOPIC: &str = "/viz/scene";

/// One channel viz advertises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Topic (the ROS topic it mirrors, or [`SCENE_TOPIC`]).
    pub topic: &'static str,
    /// Schema name (the ROS type, or the Foxglove well-known schema).
    pub schema_name: &'static str,
}

/// The joint state: θ rad, θ̇ rad/s, applied torque N·m.
pub const JOINT_STATES: ChannelSpec = ChannelSpec {
    topic: msgs::topics::JOINT_STATES,
    schema_name: "sensor_msgs/msg/JointState",
};
/// Every controller's command (`header.frame_id` names it, `<controller>[@<sim instance>]`); effort = τ N·m.
pub const JOINT_COMMAND: ChannelSpec = ChannelSpec {
    topic: msgs::topics::JOINT_COMMAND,
    schema_name: "sensor_msgs/msg/JointState",
};
/// The controller in charge.
pub const ACTIVE_CONTROLLER: ChannelSpec = ChannelSpec {
    topic: msgs::topics::ACTIVE_CONTROLLER,
    schema_name: "std_msgs/msg/String",
};
/// The sim's diagnostics.
pub const DIAGNOSTICS: ChannelSpec = ChannelSpec {
    topic: msgs::topics::DIAGNOSTICS,
    schema_name: "diagnostic_msgs/msg/DiagnosticArray",
};
/// The bodies, one update per state.
pub const SCENE: ChannelSpec = ChannelSpec {
    topic: SCENE_TOPIC,
    schema_name: "foxglove.SceneUpdate",
};

/// Every channel viz advertises.
pub const ALL: [ChannelSpec; 5] = [
    JOINT_STATES,
    JOINT_COMMAND,
    ACTIVE_CONTROLLER,
    DIAGNOSTICS,
    SCENE,
];

/// The message encoding of every channel.
pub const ENCODING: &str = "json";
/// The schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";

fn number_array() -> Value {
    json!({"type": "array", "items": {"type": ["number", "null"]}})
}

fn header() -> Value {
    json!({"type": "object", "properties": {
        "stamp": {"type": "object", "properties": {
            "sec": {"type": "integer"}, "nanosec": {"type": "integer"}}},
        "frame_id": {"type": "string"}}})
}

fn vector3() -> Value {
    json!({"type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
}

fn pose() -> Value {
    json!({"type": "object", "properties": {
        "position": vector3(),
        "orientation": {"type": "object", "properties": {
            "x": {"type": "number"}, "y": {"type": "number"},
            "z": {"type": "number"}, "w": {"type": "number"}}}}})
}

fn color() -> Value {
    json!({"type": "object", "properties": {
        "r": {"type": "number"}, "g": {"type": "number"},
        "b": {"type": "number"}, "a": {"type": "number"}}})
}

fn primitive(extra: Value) -> Value {
    let mut props = json!({"pose": pose(), "size": vector3(), "color": color()});
    if let (Some(p), Some(e)) = (props.as_object_mut(), extra.as_object()) {
        p.extend(e.clone());
    }
    json!({"type": "array", "items": {"type": "object", "properties": props}})
}

fn time() -> Value {
    json!({"type": "object", "properties": {
        "sec": {"type": "integer"}, "nsec": {"type": "integer"}}})
}

/// The JSON schema of a channel's messages.
pub fn json_schema(spec: &ChannelSpec) -> Value {
    match spec.schema_name {
        "sensor_msgs/msg/JointState" => json!({
            "title": spec.schema_name, "type": "object", "properties": {
                "header": header(),
                "name": {"type": "array", "items": {"type": "string"}},
                "position": number_array(),
                "velocity": number_array(),
                "effort": number_array()}}),
        "std_msgs/msg/String" => json!({
            "title": spec.schema_name, "type": "object",
            "properties": {"data": {"type": "string"}}}),
        "diagnostic_msgs/msg/DiagnosticArray" => json!({
            "title": spec.schema_name, "type": "object", "properties": {
                "header": header(),
                "status": {"type": "array", "items": {"type": "object", "properties": {
                    "level": {"type": "integer"},
                    "name": {"type": "string"},
                    "message": {"type": "string"},
                    "hardware_id": {"type": "string"},
                    "values": {"type": "array", "items": {"type": "object", "properties": {
                        "key": {"type": "string"}, "value": {"type": "string"}}}}}}}}}),
        // The fields of foxglove.SceneUpdate viz fills; the app reads it by schema name.
        _ => json!({
            "title": spec.schema_name, "type": "object", "properties": {
                "deletions": {"type": "array", "items": {"type": "object", "properties": {
                    "timestamp": time(), "type": {"type": "integer"}, "id": {"type": "string"}}}},
                "entities": {"type": "array", "items": {"type": "object", "properties": {
                    "timestamp": time(),
                    "frame_id": {"type": "string"},
                    "id": {"type": "string"},
                    "lifetime": time(),
                    "frame_locked": {"type": "boolean"},
                    "spheres": primitive(json!({})),
                    "cubes": primitive(json!({})),
                    "cylinders": primitive(json!({
                        "bottom_scale": {"type": "number"}, "top_scale": {"type": "number"}}))}}}}}),
    }
}

/// Encode a message as the JSON of its channel (serde_json writes non-finite floats as `null`).
pub fn to_json<T: Serialize>(msg: &T) -> Vec<u8> {
    // Serialising these plain structs cannot fail (no maps with non-string keys, no custom
    // serialisers that error); an empty object is still valid JSON should it ever happen.
    serde_json::to_vec(msg).unwrap_or_else(|_| b"{}".to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{Header, JointState, StringMsg, Time};

    #[test]
    fn joint_state_json_has_the_msg_field_names_and_values() {
        let s = JointState::single(
            Header::new(Time { sec: 3, nanosec: 5 }, ""),
            "ankle",
            0.25,
            -1.5,
            f64::NAN,
        );
        let v: Value = serde_json::from_slice(&to_json(&s)).unwrap();
        assert_eq!(v["header"]["stamp"]["sec"], 3);
        assert_eq!(v["header"]["stamp"]["nanosec"], 5);
        assert_eq!(v["name"][0], "ankle");
        assert_eq!(v["position"][0], 0.25);
        assert_eq!(v["velocity"][0], -1.5);
        assert!(v["effort"][0].is_null(), "NaN has no JSON form");
        let v: Value = serde_json::from_slice(&to_json(&StringMsg::new("lqr"))).unwrap();
        assert_eq!(v["data"], "lqr");
    }

    #[test]
    fn scene_json_is_what_the_schema_describes() {
        let u =
            crate::scene::scene_update(&crate::scene::Geometry::ankle(None), 0.1, 2_000_000_000);
        let v: Value = serde_json::from_slice(&to_json(&u)).unwrap();
        let e = &v["entities"][0];
        assert_eq!(e["frame_id"], crate::scene::FRAME_ID);
        assert_eq!(e["timestamp"]["sec"], 2);
        assert_eq!(e["timestamp"]["nsec"], 0);
        assert!(e["spheres"][0]["pose"]["position"]["x"].as_f64().unwrap() > 0.0);
        let schema = json_schema(&SCENE);
        let props = &schema["properties"]["entities"]["items"]["properties"];
        for key in e.as_object().unwrap().keys() {
            if [
                "metadata",
                "arrows",
                "lines",
                "triangles",
                "texts",
                "models",
            ]
            .contains(&key.as_str())
            {
                continue;
            }
            assert!(props.get(key).is_some(), "schema lacks {key}");
        }
    }

    #[test]
    fn every_channel_has_a_titled_object_schema() {
        for c in ALL {
            let s = json_schema(&c);
            assert_eq!(s["title"], c.schema_name);
            assert_eq!(s["type"], "object");
        }
        let topics: Vec<_> = ALL.iter().map(|c| c.topic).collect();
        let mut dedup = topics.clone();
        dedup.dedup();
        assert_eq!(topics, dedup);
    }
}
