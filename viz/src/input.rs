//! Validation of what a client sends: an impulse published on the `/impulse` client channel,
//! and a controller name to switch to (pure: no DDS, no server). Everything else is refused.
//!
//! The impulse checks are the sim's own (`sim_node::wire::validate_impulse`: finite torque,
//! zero force, plausible stamp) plus viz's tighter bound on |τ| and on the payload and
//! `frame_id` sizes; viz forwards the stamp as 0 ("now").

use msgs::{Header, Time, Vector3, Wrench, WrenchStamped};
use serde::Deserialize;

/// The only topic a client may publish on (with `--allow-publish`).
pub const IMPULSE_TOPIC: &str = msgs::topics::IMPULSE;
/// Largest accepted client payload (bytes); an impulse is well under 200.
pub const MAX_PAYLOAD_BYTES: usize = 4096;
/// Longest accepted `frame_id` of a forwarded impulse (the sim's limit for a source name).
pub const MAX_FRAME_ID_LEN: usize = sim_node::wire::MAX_SOURCE_LEN;
/// Longest accepted controller name.
pub const MAX_CONTROLLER_NAME_LEN: usize = sim_node::wire::MAX_SOURCE_LEN;
/// The `frame_id` of an impulse whose client gave none: the world frame, which the sim reads as
/// its default link (the top of the chain).
pub const DEFAULT_FRAME_ID: &str = "world";

/// Why client input was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Refusal {
    /// Publishing is off (`--allow-publish` not given).
    #[error("client publishing is disabled (start viz with --allow-publish)")]
    PublishDisabled,
    /// A client channel on another topic than `/impulse`.
    #[error("clients may publish on {IMPULSE_TOPIC} only, not {0:?}")]
    WrongTopic(String),
    /// A client channel with another encoding than JSON.
    #[error("client channel encoding must be \"json\", got {0:?}")]
    WrongEncoding(String),
    /// The payload is larger than [`MAX_PAYLOAD_BYTES`].
    #[error("payload of {0} bytes exceeds {MAX_PAYLOAD_BYTES}")]
    TooLarge(usize),
    /// The payload is not the JSON of a WrenchStamped.
    #[error("payload is not a geometry_msgs/msg/WrenchStamped in JSON: {0}")]
    NotJson(String),
    /// `header.frame_id` longer than [`MAX_FRAME_ID_LEN`].
    #[error("frame_id longer than {MAX_FRAME_ID_LEN} bytes")]
    FrameIdTooLong,
    /// |τ| above the bound, non-finite, a force, or a stamp the sim would refuse.
    #[error("impulse refused ({reason}; |torque| must be finite and at most {max_torque_nm} N·m, force zero)")]
    BadImpulse {
        /// The sim's rejection label.
        reason: &'static str,
        /// viz's bound.
        max_torque_nm: f64,
    },
    /// A controller name that is not a ROS name.
    #[error("controller name {0:?} is not a ROS node name ([A-Za-z0-9_], not starting with a digit, at most {MAX_CONTROLLER_NAME_LEN} bytes; \"\" hands control to the fallback)")]
    BadControllerName(String),
}

/// The JSON a client publishes: a WrenchStamped, every field optional (absent = 0 / "world").
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct ImpulseJson {
    header: HeaderJson,
    wrench: WrenchJson,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct HeaderJson {
    stamp: Option<serde_json::Value>,
    frame_id: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct WrenchJson {
    force: VectorJson,
    torque: VectorJson,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct VectorJson {
    x: f64,
    y: f64,
    z: f64,
}

impl From<VectorJson> for Vector3 {
    fn from(v: VectorJson) -> Self {
        Vector3::new(v.x, v.y, v.z)
    }
}

/// Check a client channel before accepting its messages.
pub fn check_channel(allow_publish: bool, topic: &str, encoding: &str) -> Result<(), Refusal> {
    if !allow_publish {
        return Err(Refusal::PublishDisabled);
    }
    if topic != IMPULSE_TOPIC {
        return Err(Refusal::WrongTopic(topic.chars().take(200).collect()));
    }
    if encoding != "json" {
        return Err(Refusal::WrongEncoding(encoding.chars().take(50).collect()));
    }
    Ok(())
}

/// Turn a client's `/impulse` payload into the WrenchStamped viz forwards (stamp 0: "now").
pub fn impulse(payload: &[u8], max_torque_nm: f64) -> Result<WrenchStamped, Refusal> {
    if payload.len() > MAX_PAYLOAD_BYTES {
        return Err(Refusal::TooLarge(payload.len()));
    }
    let j: ImpulseJson =
        serde_json::from_slice(payload).map_err(|e| Refusal::NotJson(e.to_string()))?;
    let frame_id = j.header.frame_id.unwrap_or_else(|| DEFAULT_FRAME_ID.into());
    if frame_id.len() > MAX_FRAME_ID_LEN {
        return Err(Refusal::FrameIdTooLong);
    }
    let msg = WrenchStamped {
        header: Header::new(
            Time::ZERO,
            if frame_id.is_empty() {
                DEFAULT_FRAME_ID.into()
            } else {
                frame_id
            },
        ),
        wrench: Wrench {
            force: j.wrench.force.into(),
            torque: j.wrench.torque.into(),
        },
    };
    // The stamp the client sent is ignored (viz stamps 0); the rest is the sim's own check, with
    // every scenario's links (the sim checks the link against its own).
    let _ = j.header.stamp;
    sim_node::wire::validate_impulse(&msg, 0, 0, max_torque_nm, &sim_core::ALL_LINKS).map_err(
        |r| Refusal::BadImpulse {
            reason: r.label(),
            max_torque_nm,
        },
    )?;
    Ok(msg)
}

/// Check a controller name to switch to: `""` (hand control to the fallback) or a ROS node
/// name. Whether such a controller runs is the sim's decision, with its reason.
pub fn controller_name(name: &str) -> Result<&str, Refusal> {
    let refuse = || Refusal::BadControllerName(name.chars().take(64).collect());
    if name.is_empty() {
        return Ok(name);
    }
    if name.len() > MAX_CONTROLLER_NAME_LEN
        || name.starts_with(|c: char| c.is_ascii_digit())
        || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return Err(refuse());
    }
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_a_torque_impulse_and_stamps_it_now() {
        let m = impulse(br#"{"wrench":{"torque":{"y":3.0}}}"#, 10.0).unwrap();
        assert_eq!(m.wrench.torque, Vector3::new(0.0, 3.0, 0.0));
        assert_eq!(m.header.stamp, Time::ZERO);
        assert_eq!(m.header.frame_id, DEFAULT_FRAME_ID);
        let m = impulse(
            br#"{"header":{"frame_id":"lower","stamp":{"sec":1,"nanosec":2}},"wrench":{"torque":{"x":0,"y":-1,"z":0}}}"#,
            10.0,
        )
        .unwrap();
        assert_eq!(m.header.frame_id, "lower");
        assert_eq!(m.header.stamp, Time::ZERO);
        // A frame that is no scenario's link is refused here, as the sim would.
        assert!(impulse(
            br#"{"header":{"frame_id":"page"},"wrench":{"torque":{"y":1}}}"#,
            10.0
        )
        .is_err());
    }

    #[test]
    fn refuses_each_kind_of_bad_impulse() {
        let big = vec![b' '; MAX_PAYLOAD_BYTES + 1];
        assert_eq!(
            impulse(&big, 10.0),
            Err(Refusal::TooLarge(MAX_PAYLOAD_BYTES + 1))
        );
        assert!(matches!(
            impulse(b"\xff\x00garbage", 10.0),
            Err(Refusal::NotJson(_))
        ));
        assert!(matches!(impulse(b"[1,2]", 10.0), Err(Refusal::NotJson(_))));
        assert!(matches!(
            impulse(br#"{"bogus":1}"#, 10.0),
            Err(Refusal::NotJson(_))
        ));
        // JSON has no NaN literal; a string is not a number.
        assert!(matches!(
            impulse(br#"{"wrench":{"torque":{"y":NaN}}}"#, 10.0),
            Err(Refusal::NotJson(_))
        ));
        assert!(matches!(
            impulse(br#"{"wrench":{"torque":{"y":"1"}}}"#, 10.0),
            Err(Refusal::NotJson(_))
        ));
        // 1e999 overflows to ∞ in some parsers; serde_json refuses it.
        assert!(impulse(br#"{"wrench":{"torque":{"y":1e999}}}"#, 10.0).is_err());
        assert!(matches!(
            impulse(br#"{"wrench":{"torque":{"y":10.5}}}"#, 10.0),
            Err(Refusal::BadImpulse {
                reason: "out_of_range",
                ..
            })
        ));
        assert!(matches!(
            impulse(br#"{"wrench":{"force":{"x":1},"torque":{"y":1}}}"#, 10.0),
            Err(Refusal::BadImpulse { .. })
        ));
        let long = format!(
            r#"{{"header":{{"frame_id":"{}"}}}}"#,
            "a".repeat(MAX_FRAME_ID_LEN + 1)
        );
        assert_eq!(impulse(long.as_bytes(), 10.0), Err(Refusal::FrameIdTooLong));
    }

    #[test]
    fn channels_other_than_a_json_impulse_are_refused() {
        assert_eq!(
            check_channel(false, IMPULSE_TOPIC, "json"),
            Err(Refusal::PublishDisabled)
        );
        assert!(matches!(
            check_channel(true, "/joint_command", "json"),
            Err(Refusal::WrongTopic(_))
        ));
        assert!(matches!(
            check_channel(true, IMPULSE_TOPIC, "cdr"),
            Err(Refusal::WrongEncoding(_))
        ));
        assert_eq!(check_channel(true, IMPULSE_TOPIC, "json"), Ok(()));
    }

    #[test]
    fn controller_names_are_ros_names_or_empty() {
        for ok in ["", "lqr", "open_loop", "gains2"] {
            assert_eq!(controller_name(ok), Ok(ok));
        }
        for bad in [
            "2x",
            "a b",
            "../x",
            "lqr;rm",
            "é",
            &"a".repeat(MAX_CONTROLLER_NAME_LEN + 1),
        ] {
            assert!(controller_name(bad).is_err(), "{bad}");
        }
    }
}
