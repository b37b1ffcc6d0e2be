//! Validation of untrusted input from the wire (pure functions, no I/O).
//!
//! The sim uses these to reject bad `/joint_command` and `/impulse` messages with a reason it can
//! count in `/diagnostics` ([`Rejection::kind`] gives a stable snake_case key).
//!
//! `/joint_command` rules (see issue 4):
//! * `header.frame_id` (the sender's controller name) must be non-empty;
//! * `name` must be exactly `[joint]`;
//! * torque control: `velocity` empty, `effort = [torque]`;
//! * servo: `velocity = [target rad/s]`, `effort = [max torque N·m]`, max torque ≥ 0;
//! * `position` is ignored but must be empty or of length 1;
//! * every number must be finite.

use crate::{JointState, Time, WrenchStamped};

/// A validated `/joint_command`.
#[derive(Clone, Debug, PartialEq)]
pub struct JointCommand {
    /// The sending controller (`header.frame_id`).
    pub controller: String,
    /// The state stamp this command answers (`header.stamp`).
    pub stamp: Time,
    /// What to apply.
    pub action: CommandAction,
}

/// The actuation a command asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CommandAction {
    /// Apply this torque (N·m).
    Torque(f64),
    /// Drive the joint motor to `velocity` (rad/s) with at most `max_torque` (N·m).
    Velocity {
        /// Target velocity.
        velocity: f64,
        /// Motor torque limit (≥ 0).
        max_torque: f64,
    },
}

/// Why a message was rejected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// `header.frame_id` is empty (the controller name is unknown).
    #[error("header.frame_id (controller name) is empty")]
    EmptyFrameId,
    /// `name` is empty, or its entry is the empty string.
    #[error("joint name is empty")]
    EmptyName,
    /// The joint name is not ours.
    #[error("wrong joint name {got:?} (expected {expected:?})")]
    WrongJointName {
        /// Ours.
        expected: String,
        /// Theirs.
        got: String,
    },
    /// An array has the wrong length.
    #[error("field {field} has length {got} (expected {expected})")]
    WrongLength {
        /// Field name.
        field: &'static str,
        /// Allowed lengths, e.g. "1" or "0 or 1".
        expected: &'static str,
        /// Actual length.
        got: usize,
    },
    /// A value is NaN or ±∞.
    #[error("field {field} is not finite ({value})")]
    NonFinite {
        /// Field name (e.g. `effort`, `wrench.torque.x`).
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// Servo max torque is negative.
    #[error("max torque (effort) {0} is negative")]
    NegativeMaxTorque(f64),
    /// `header.stamp.nanosec` ≥ 1e9.
    #[error("header.stamp.nanosec {0} is out of range")]
    InvalidStamp(u32),
}

impl Rejection {
    /// A stable key for counting rejections by reason.
    pub fn kind(&self) -> &'static str {
        match self {
            Rejection::EmptyFrameId => "empty_frame_id",
            Rejection::EmptyName => "empty_name",
            Rejection::WrongJointName { .. } => "wrong_joint_name",
            Rejection::WrongLength { .. } => "wrong_length",
            Rejection::NonFinite { .. } => "non_finite",
            Rejection::NegativeMaxTorque(_) => "negative_max_torque",
            Rejection::InvalidStamp(_) => "invalid_stamp",
        }
    }

    /// Every kind [`Self::kind`] can return (for zero-initialised counters).
    pub const KINDS: [&'static str; 7] = [
        "empty_frame_id",
        "empty_name",
        "wrong_joint_name",
        "wrong_length",
        "non_finite",
        "negative_max_torque",
        "invalid_stamp",
    ];
}

fn finite(field: &'static str, value: f64) -> Result<f64, Rejection> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Rejection::NonFinite { field, value })
    }
}

/// Check the single joint name of a `JointState`.
pub fn joint_name(msg: &JointState, joint: &str) -> Result<(), Rejection> {
    match msg.name.as_slice() {
        [] => Err(Rejection::EmptyName),
        [n] if n.is_empty() => Err(Rejection::EmptyName),
        [n] if n == joint => Ok(()),
        [n] => Err(Rejection::WrongJointName {
            expected: joint.to_string(),
            got: n.clone(),
        }),
        more => Err(Rejection::WrongLength {
            field: "name",
            expected: "1",
            got: more.len(),
        }),
    }
}

/// Validate a `/joint_command` for joint `joint`.
pub fn joint_command(msg: &JointState, joint: &str) -> Result<JointCommand, Rejection> {
    if !msg.header.stamp.is_valid() {
        return Err(Rejection::InvalidStamp(msg.header.stamp.nanosec));
    }
    if msg.header.frame_id.is_empty() {
        return Err(Rejection::EmptyFrameId);
    }
    joint_name(msg, joint)?;
    match msg.position.as_slice() {
        [] => {}
        [p] => {
            finite("position", *p)?;
        }
        more => {
            return Err(Rejection::WrongLength {
                field: "position",
                expected: "0 or 1",
                got: more.len(),
            })
        }
    }
    let effort = match msg.effort.as_slice() {
        [e] => finite("effort", *e)?,
        other => {
            return Err(Rejection::WrongLength {
                field: "effort",
                expected: "1",
                got: other.len(),
            })
        }
    };
    let action = match msg.velocity.as_slice() {
        [] => CommandAction::Torque(effort),
        [v] => {
            let velocity = finite("velocity", *v)?;
            if effort < 0.0 {
                return Err(Rejection::NegativeMaxTorque(effort));
            }
            CommandAction::Velocity {
                velocity,
                max_torque: effort,
            }
        }
        more => {
            return Err(Rejection::WrongLength {
                field: "velocity",
                expected: "0 or 1",
                got: more.len(),
            })
        }
    };
    Ok(JointCommand {
        controller: msg.header.frame_id.clone(),
        stamp: msg.header.stamp,
        action,
    })
}

/// Validate an `/impulse`; returns the torque `[x, y, z]` (N·m, world frame). Every component of
/// force and torque must be finite (the force is otherwise unused).
pub fn impulse(msg: &WrenchStamped) -> Result<[f64; 3], Rejection> {
    if !msg.header.stamp.is_valid() {
        return Err(Rejection::InvalidStamp(msg.header.stamp.nanosec));
    }
    let f = &msg.wrench.force;
    finite("wrench.force.x", f.x)?;
    finite("wrench.force.y", f.y)?;
    finite("wrench.force.z", f.z)?;
    let t = &msg.wrench.torque;
    Ok([
        finite("wrench.torque.x", t.x)?,
        finite("wrench.torque.y", t.y)?,
        finite("wrench.torque.z", t.z)?,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Header, Vector3, Wrench};

    fn hdr(frame: &str) -> Header {
        Header::new(Time { sec: 1, nanosec: 0 }, frame)
    }

    #[test]
    fn accepts_torque_and_servo_commands() {
        let c = joint_command(
            &JointState::torque_command(hdr("lqr"), "ankle", -3.0),
            "ankle",
        )
        .unwrap();
        assert_eq!(c.action, CommandAction::Torque(-3.0));
        assert_eq!(c.controller, "lqr");
        assert_eq!(c.stamp, Time { sec: 1, nanosec: 0 });
        let c = joint_command(
            &JointState::velocity_command(hdr("servo"), "ankle", 0.5, 10.0),
            "ankle",
        )
        .unwrap();
        assert_eq!(
            c.action,
            CommandAction::Velocity {
                velocity: 0.5,
                max_torque: 10.0
            }
        );
    }

    #[test]
    fn rejects_bad_commands_with_reasons() {
        let ok = JointState::torque_command(hdr("lqr"), "ankle", 1.0);
        let check = |m: JointState| joint_command(&m, "ankle").unwrap_err().kind();
        assert_eq!(
            check(JointState {
                effort: vec![f64::NAN],
                ..ok.clone()
            }),
            "non_finite"
        );
        assert_eq!(
            check(JointState {
                effort: vec![f64::INFINITY],
                ..ok.clone()
            }),
            "non_finite"
        );
        assert_eq!(
            check(JointState {
                effort: vec![],
                ..ok.clone()
            }),
            "wrong_length"
        );
        assert_eq!(
            check(JointState {
                effort: vec![1.0, 2.0],
                ..ok.clone()
            }),
            "wrong_length"
        );
        assert_eq!(
            check(JointState {
                velocity: vec![1.0, 2.0],
                ..ok.clone()
            }),
            "wrong_length"
        );
        assert_eq!(
            check(JointState {
                position: vec![1.0, 2.0],
                ..ok.clone()
            }),
            "wrong_length"
        );
        assert_eq!(
            check(JointState {
                position: vec![f64::NAN],
                ..ok.clone()
            }),
            "non_finite"
        );
        assert_eq!(
            check(JointState {
                velocity: vec![f64::NEG_INFINITY],
                ..ok.clone()
            }),
            "non_finite"
        );
        assert_eq!(
            check(JointState {
                name: vec!["hip".into()],
                ..ok.clone()
            }),
            "wrong_joint_name"
        );
        assert_eq!(
            check(JointState {
                name: vec![],
                ..ok.clone()
            }),
            "empty_name"
        );
        assert_eq!(
            check(JointState {
                name: vec!["".into()],
                ..ok.clone()
            }),
            "empty_name"
        );
        assert_eq!(
            check(JointState {
                name: vec!["ankle".into(); 2],
                ..ok.clone()
            }),
            "wrong_length"
        );
        assert_eq!(
            check(JointState {
                header: hdr(""),
                ..ok.clone()
            }),
            "empty_frame_id"
        );
        let mut bad_stamp = ok.clone();
        bad_stamp.header.stamp.nanosec = 1_000_000_000;
        assert_eq!(check(bad_stamp), "invalid_stamp");
        assert_eq!(
            check(JointState::velocity_command(hdr("s"), "ankle", 1.0, -1.0)),
            "negative_max_torque"
        );
        for k in Rejection::KINDS {
            assert!(!k.is_empty());
        }
    }

    #[test]
    fn impulses() {
        let mut w = WrenchStamped {
            header: hdr("world"),
            wrench: Wrench {
                force: Vector3::default(),
                torque: Vector3::new(1.0, 0.0, 0.0),
            },
        };
        assert_eq!(impulse(&w).unwrap(), [1.0, 0.0, 0.0]);
        w.wrench.torque.y = f64::NAN;
        assert_eq!(impulse(&w).unwrap_err().kind(), "non_finite");
        w.wrench.torque.y = 0.0;
        w.wrench.force.z = f64::INFINITY;
        assert_eq!(impulse(&w).unwrap_err().kind(), "non_finite");
    }
}
