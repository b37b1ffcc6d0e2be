//! Conversions between the wire (`sensor_msgs/JointState`) and the law's
//! [`State`] / [`Command`]. Pure functions: the node calls them per message.

use control::law::{Command, State};
use msgs::{Header, JointState};

/// Why an incoming state was not answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StateReject {
    /// name/position/velocity lengths do not describe one joint.
    BadLength,
    /// Not the joint this controller is configured for.
    WrongJoint,
    /// NaN or ±∞ in position or velocity, or an invalid stamp.
    NonFinite,
}

/// Read the one-joint state the sim publishes on `/joint_states`.
/// `joint`: only accept this joint name (None: whatever the sim names).
pub fn state_from_msg(msg: &JointState, joint: Option<&str>) -> Result<State, StateReject> {
    if msg.name.len() != 1 || msg.position.len() != 1 || msg.velocity.len() != 1 {
        return Err(StateReject::BadLength);
    }
    if let Some(j) = joint {
        if msg.name[0] != j {
            return Err(StateReject::WrongJoint);
        }
    }
    let (p, v) = (msg.position[0], msg.velocity[0]);
    if !p.is_finite() || !v.is_finite() || !msg.header.stamp.is_valid() {
        return Err(StateReject::NonFinite);
    }
    Ok(State {
        stamp_s: msg.header.stamp.as_secs_f64(),
        position_rad: p,
        velocity_rad_s: v,
    })
}

/// The `/joint_command` answering `state_msg`: same stamp, same joint name,
/// the given frame_id (see [`crate::state_guard::command_frame_id`]).
pub fn command_msg(state_msg: &JointState, frame_id: &str, cmd: Command) -> JointState {
    let header = Header::new(state_msg.header.stamp, frame_id);
    let joint = state_msg.name.first().cloned().unwrap_or_default();
    match cmd {
        Command::Torque { torque_nm } => JointState::torque_command(header, joint, torque_nm),
        Command::Motor {
            velocity_rad_s,
            max_torque_nm,
        } => JointState::velocity_command(header, joint, velocity_rad_s, max_torque_nm),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::Time;

    fn st(name: &str, p: f64, v: f64) -> JointState {
        JointState::single(
            Header::new(
                Time {
                    sec: 2,
                    nanosec: 500_000_000,
                },
                "",
            ),
            name,
            p,
            v,
            0.0,
        )
    }

    #[test]
    fn reads_state_and_answers_with_the_same_stamp() {
        let m = st("ankle", 0.1, -0.2);
        let s = state_from_msg(&m, Some("ankle")).unwrap();
        assert_eq!(s.stamp_s, 2.5);
        assert_eq!((s.position_rad, s.velocity_rad_s), (0.1, -0.2));
        let c = command_msg(&m, "lqr", Command::Torque { torque_nm: -1.5 });
        assert_eq!(c.header.stamp, m.header.stamp);
        assert_eq!(c.header.frame_id, "lqr");
        assert_eq!(c.name, vec!["ankle".to_string()]);
        assert_eq!((c.effort.clone(), c.velocity.len()), (vec![-1.5], 0));
        let c = command_msg(
            &m,
            "servo",
            Command::Motor {
                velocity_rad_s: 0.5,
                max_torque_nm: 20.0,
            },
        );
        assert_eq!((c.velocity, c.effort), (vec![0.5], vec![20.0]));
    }

    #[test]
    fn rejects_bad_states() {
        assert_eq!(
            state_from_msg(&st("ankle", f64::NAN, 0.0), None),
            Err(StateReject::NonFinite)
        );
        assert_eq!(
            state_from_msg(&st("hip", 0.0, 0.0), Some("ankle")),
            Err(StateReject::WrongJoint)
        );
        let mut m = st("ankle", 0.0, 0.0);
        m.velocity.clear();
        assert_eq!(state_from_msg(&m, None), Err(StateReject::BadLength));
    }
}
