//! Conversions between the wire (`sensor_msgs/JointState`) and the law's
//! [`JointsState`] / [`JointsCommand`], matched by joint name. Pure: the node
//! calls them per message.
//!
//! A state is decoded in place ([`JointStateView`], by the seed of
//! [`state_seed`], within [`STATE_DECODE_LIMITS`]) and read from there, so
//! answering one allocates nothing once warm. A state the bounded decoder
//! refuses is rejected for what its oversized field would have earned after
//! a full decode ([`overflow_reject`]).
//!
//! A controller's model has N joints. [`JointNames`] holds their names in the
//! model's order: the scenario's (`[ankle, hip]` for the leg), the one given
//! with `joint`, or — for a one-joint model without `joint` — the name of
//! the first state answered (learned). A state is answered only if its names
//! are exactly that set (in any order); its values are put into the model's
//! order by name, and the command names every joint in the model's order.

use control::{match_names, Joints, JointsCommand, JointsState, NameMismatch, MAX_JOINTS};
use msgs::seed::{DecodeLimits, JointStateSeed, JointStateView, Overflow, OverflowCell};
use msgs::{JointState, Time};

// A frame_id the decoder refuses cannot be an instance either.
const _: () = assert!(crate::state_guard::MAX_INSTANCE_LEN < STATE_DECODE_LIMITS.max_string_bytes);

/// What one `/joint_states` sample may hold before it is refused undecoded:
/// a state has one element per joint (at most [`MAX_JOINTS`]) per sequence;
/// a frame_id longer than an instance can be is refused later, by the state
/// guard, so the string bound is the view's capacity.
pub const STATE_DECODE_LIMITS: DecodeLimits = DecodeLimits {
    max_elements: 64,
    max_string_bytes: msgs::seed::FRAME_ID_CAPACITY,
};

/// The seed the node decodes each state with; `overflow` says which bound a
/// refused sample broke.
pub fn state_seed(overflow: OverflowCell) -> JointStateSeed {
    JointStateSeed {
        limits: STATE_DECODE_LIMITS,
        overflow,
    }
}

/// Why a state the bounded decoder refused is not answered, by the bound it
/// broke: what that field earns after a full decode. `None` for a frame_id
/// too long to be an instance (the state guard's malformed frame_id).
pub fn overflow_reject(o: Overflow) -> Option<StateReject> {
    match o {
        Overflow::FrameId => None,
        Overflow::Sequence => Some(StateReject::BadLength),
        Overflow::Name => Some(StateReject::WrongJoint),
    }
}

/// Why an incoming state was not answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StateReject {
    /// name/position/velocity lengths do not describe the model's joints.
    BadLength,
    /// A name that is not one of the model's joints, or one given twice.
    WrongJoint,
    /// NaN or ±∞ in position or velocity, or an invalid stamp.
    NonFinite,
}

/// The model's joint names (see the module docs).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JointNames {
    joints: usize,
    names: Option<Vec<String>>,
    fixed: bool,
}

impl JointNames {
    /// Fixed names, in the model's order.
    pub fn fixed(names: &[&str]) -> Self {
        JointNames {
            joints: names.len(),
            names: Some(names.iter().map(|n| (*n).to_owned()).collect()),
            fixed: true,
        }
    }

    /// `joints` joints whose names the first answered state gives.
    pub fn learned(joints: usize) -> Self {
        JointNames {
            joints,
            names: None,
            fixed: false,
        }
    }

    /// Forget learned names (a new sim instance is followed: it names its
    /// joint afresh). Fixed names stay.
    pub fn forget_learned(&mut self) {
        if !self.fixed {
            self.names = None;
        }
    }

    /// The names, once known.
    pub fn names(&self) -> Option<&[String]> {
        self.names.as_deref()
    }
}

/// Read a state the sim publishes on `/joint_states`, decoded in place, into
/// the model's joint order (learning the names on the first valid one if
/// they are not fixed). Allocates nothing once the names are known.
pub fn state_from_msg(
    msg: &JointStateView,
    model: &mut JointNames,
) -> Result<JointsState, StateReject> {
    let n = model.joints;
    if n == 0 || n > MAX_JOINTS {
        return Err(StateReject::BadLength);
    }
    if msg.names_len() != n || msg.position.len() != n || msg.velocity.len() != n {
        return Err(StateReject::BadLength);
    }
    // n <= MAX_JOINTS: the view holds every name and value.
    let (names, position, velocity) = (
        msg.names(),
        msg.position.as_slice(),
        msg.velocity.as_slice(),
    );
    let slot = match &model.names {
        Some(model_names) => match_names(names, model_names).map_err(|e| match e {
            NameMismatch::Count { .. } => StateReject::BadLength,
            NameMismatch::Unknown { .. } => StateReject::WrongJoint,
        })?,
        // Learning: any names, each once, become the model's in this order.
        None => match_names(names, names).map_err(|_| StateReject::WrongJoint)?,
    };
    let finite = position.iter().chain(velocity).all(|v| v.is_finite());
    if !finite || !msg.stamp.is_valid() {
        return Err(StateReject::NonFinite);
    }
    let mut position_rad = Joints::filled(n, 0.0).map_err(|_| StateReject::BadLength)?;
    let mut velocity_rad_s = position_rad;
    for k in 0..n {
        position_rad[slot[k]] = position[k];
        velocity_rad_s[slot[k]] = velocity[k];
    }
    if model.names.is_none() {
        model.names = Some(names.iter().map(|n| n.as_str().to_owned()).collect());
    }
    Ok(JointsState {
        stamp_s: msg.stamp.as_secs_f64(),
        position_rad,
        velocity_rad_s,
    })
}

/// The `/joint_command` answering the state stamped `stamp` from `frame_id`:
/// one entry per joint of `names` (the model's order), `effort = [τ…]` for a
/// torque command, `velocity = [v…]` with `effort = [max τ…]` for the servo.
pub fn command_msg(
    stamp: Time,
    frame_id: &str,
    names: &[String],
    cmd: &JointsCommand,
) -> JointState {
    let mut msg = JointState::default();
    msg.header.frame_id.push_str(frame_id);
    set_command(&mut msg, stamp, names, cmd);
    msg
}

/// Set `msg`, a command message reused from state to state, to `cmd`
/// answering the state stamped `stamp`, as [`command_msg`] builds it (the
/// frame_id is the caller's:
/// [`write_command_frame_id`](crate::state_guard::write_command_frame_id)).
/// Reuses `msg`'s buffers: allocates nothing while the names and the kind
/// of command stay.
pub fn set_command(msg: &mut JointState, stamp: Time, names: &[String], cmd: &JointsCommand) {
    msg.header.stamp = stamp;
    if msg.name != names {
        msg.name.clear();
        msg.name.extend(names.iter().cloned());
    }
    msg.position.clear();
    let (velocity, effort): (&[f64], &[f64]) = match cmd {
        JointsCommand::Torque { torque_nm } => (&[], torque_nm.as_slice()),
        JointsCommand::Motor {
            velocity_rad_s,
            max_torque_nm,
        } => (velocity_rad_s.as_slice(), max_torque_nm.as_slice()),
    };
    for (field, values) in [(&mut msg.velocity, velocity), (&mut msg.effort, effort)] {
        field.clear();
        field.extend_from_slice(values);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::Header;

    fn st_msg(names: &[&str], p: &[f64], v: &[f64]) -> JointState {
        JointState {
            header: Header::new(
                Time {
                    sec: 2,
                    nanosec: 500_000_000,
                },
                "",
            ),
            name: names.iter().map(|s| s.to_string()).collect(),
            position: p.to_vec(),
            velocity: v.to_vec(),
            effort: vec![0.0; p.len()],
        }
    }

    /// Decode a message as the node does.
    fn view(m: &JointState) -> Result<JointStateView, Option<Overflow>> {
        let seed = state_seed(OverflowCell::default());
        let cell = seed.overflow.clone();
        msgs::seed::decode_seeded(seed, &msgs::cdr::encode(m).unwrap()).map_err(|_| cell.take())
    }

    fn st(names: &[&str], p: &[f64], v: &[f64]) -> JointStateView {
        view(&st_msg(names, p, v)).unwrap()
    }

    #[test]
    fn a_reused_command_message_is_the_one_built_afresh() {
        let names: Vec<String> = vec!["ankle".into(), "hip".into()];
        let torque = JointsCommand::Torque {
            torque_nm: Joints::new(&[1.0, -2.0]).unwrap(),
        };
        let motor = JointsCommand::Motor {
            velocity_rad_s: Joints::new(&[0.5, 0.25]).unwrap(),
            max_torque_nm: Joints::new(&[20.0, 10.0]).unwrap(),
        };
        let mut reused = JointState::default();
        for (k, cmd) in [&torque, &motor, &torque, &motor].into_iter().enumerate() {
            let stamp = Time {
                sec: k as i32,
                nanosec: 0,
            };
            let frame = crate::state_guard::command_frame_id("lqr", "sim#1");
            crate::state_guard::write_command_frame_id(&mut reused.header.frame_id, "lqr", "sim#1");
            set_command(&mut reused, stamp, &names, cmd);
            assert_eq!(reused, command_msg(stamp, &frame, &names, cmd), "{k}");
        }
    }

    #[test]
    fn reads_state_and_answers_with_the_same_stamp() {
        let m = st(&["ankle"], &[0.1], &[-0.2]);
        let mut model = JointNames::learned(1);
        let s = state_from_msg(&m, &mut model).unwrap();
        assert_eq!(s.stamp_s, 2.5);
        assert_eq!((s.position_rad[0], s.velocity_rad_s[0]), (0.1, -0.2));
        assert_eq!(model.names().unwrap(), ["ankle"]);
        let names = model.names().unwrap().to_vec();
        let torque = JointsCommand::Torque {
            torque_nm: Joints::one(-1.5),
        };
        let c = command_msg(m.stamp, "lqr", &names, &torque);
        assert_eq!(c.header.stamp, m.stamp);
        assert_eq!(c.header.frame_id, "lqr");
        assert_eq!(c.name, vec!["ankle".to_string()]);
        assert_eq!((c.effort.clone(), c.velocity.len()), (vec![-1.5], 0));
        let motor = JointsCommand::Motor {
            velocity_rad_s: Joints::one(0.5),
            max_torque_nm: Joints::one(20.0),
        };
        let c = command_msg(m.stamp, "servo", &names, &motor);
        assert_eq!((c.velocity, c.effort), (vec![0.5], vec![20.0]));
        // Learned: another joint is refused from now on.
        let other = st(&["hip"], &[0.0], &[0.0]);
        assert_eq!(
            state_from_msg(&other, &mut model),
            Err(StateReject::WrongJoint)
        );
    }

    #[test]
    fn two_joints_are_put_in_the_models_order_by_name() {
        let mut model = JointNames::fixed(&["ankle", "hip"]);
        let a =
            state_from_msg(&st(&["ankle", "hip"], &[0.1, 0.2], &[1.0, 2.0]), &mut model).unwrap();
        let b =
            state_from_msg(&st(&["hip", "ankle"], &[0.2, 0.1], &[2.0, 1.0]), &mut model).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.position_rad.as_slice(), [0.1, 0.2]);
        for (bad, why) in [
            (st(&["ankle"], &[0.1], &[1.0]), StateReject::BadLength),
            (
                st(&["ankle", "hip", "knee"], &[0.0; 3], &[0.0; 3]),
                StateReject::BadLength,
            ),
            (
                st(&["ankle", "ankle"], &[0.0; 2], &[0.0; 2]),
                StateReject::WrongJoint,
            ),
            (
                st(&["ankle", "knee"], &[0.0; 2], &[0.0; 2]),
                StateReject::WrongJoint,
            ),
            (
                st(&["ankle", "hip"], &[0.0, f64::NAN], &[0.0; 2]),
                StateReject::NonFinite,
            ),
            (
                st(&["ankle", "hip"], &[0.0; 2], &[0.0]),
                StateReject::BadLength,
            ),
        ] {
            assert_eq!(state_from_msg(&bad, &mut model), Err(why), "{bad:?}");
        }
    }

    #[test]
    fn rejects_bad_one_joint_states() {
        let mut model = JointNames::learned(1);
        assert_eq!(
            state_from_msg(&st(&["ankle"], &[f64::NAN], &[0.0]), &mut model),
            Err(StateReject::NonFinite)
        );
        assert_eq!(model.names(), None, "nothing learned from a refused state");
        let mut fixed = JointNames::fixed(&["ankle"]);
        assert_eq!(
            state_from_msg(&st(&["hip"], &[0.0], &[0.0]), &mut fixed),
            Err(StateReject::WrongJoint)
        );
        let m = st(&["ankle"], &[0.0], &[]);
        assert_eq!(state_from_msg(&m, &mut model), Err(StateReject::BadLength));
    }

    /// What a state over the decode limits is rejected for: what its field
    /// earns when the whole message is read (a long name is not the
    /// model's; a long joint list not its count; a long frame_id not an
    /// instance: `state_guard`'s malformed).
    #[test]
    fn a_state_over_the_decode_limits_is_rejected_as_its_field_earns() {
        let mut model = JointNames::fixed(&["ankle"]);
        let long = "x".repeat(STATE_DECODE_LIMITS.max_string_bytes + 1);
        let mut m = st_msg(&[&long], &[0.0], &[0.0]);
        assert_eq!(
            view(&m).unwrap_err().and_then(overflow_reject),
            Some(StateReject::WrongJoint)
        );
        let n = STATE_DECODE_LIMITS.max_elements + 1;
        m = st_msg(&vec!["ankle"; n], &vec![0.0; n], &vec![0.0; n]);
        assert_eq!(
            view(&m).unwrap_err().and_then(overflow_reject),
            Some(StateReject::BadLength)
        );
        m = st_msg(&["ankle"], &[0.0], &[0.0]);
        m.header.frame_id = long;
        assert_eq!(view(&m).unwrap_err(), Some(Overflow::FrameId));
        assert_eq!(overflow_reject(Overflow::FrameId), None);
        // Truncated CDR: undecodable, no bound broken.
        let bytes = msgs::cdr::encode(&st_msg(&["ankle"], &[0.0], &[0.0])).unwrap();
        let seed = state_seed(OverflowCell::default());
        assert!(msgs::seed::decode_seeded(seed.clone(), &bytes[..bytes.len() - 3]).is_err());
        assert_eq!(seed.overflow.take(), None);
        // Within the limits, the same state is answered.
        assert!(state_from_msg(&st(&["ankle"], &[0.1], &[0.0]), &mut model).is_ok());
    }
}
