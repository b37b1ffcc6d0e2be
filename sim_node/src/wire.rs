//! Validation of what arrives on `/joint_command` and `/impulse`: every
//! message is either turned into a typed command or rejected with a
//! [`Reject`] reason that is counted in `/diagnostics`. Nothing unvalidated
//! reaches the physics.
//!
//! A command's `header.frame_id` names its sender and, optionally, the sim
//! instance whose state it answers: `<controller>` or
//! `<controller>@<instance>` (`@` cannot occur in a ROS name). The sim's
//! instance is the `header.frame_id` of its `/joint_states`.
//!
//! Neither direction allocates per tick once warm: a command is decoded in
//! place ([`Command`], by [`CommandSeed`]) and validated by the same rules as
//! a whole message ([`validate_command`]); the state message is built once
//! ([`state_message`]) and updated in place ([`update_state`]).

mod command;
mod decode;
mod state;

pub use command::{Command, CommandFields, CommandSeed};
pub use decode::{DecodeLimits, Overflow, OverflowCell, OverflowReject, WrenchStampedSeed};
pub use state::{state_message, state_stamp, update_state};

use control::{Joints, JointsCommand, NameMismatch};
use msgs::WrenchStamped;

use crate::stats::Reject;

/// Longest accepted controller name (the part of a command's frame_id
/// before `@`); longer ones are garbage.
pub const MAX_SOURCE_LEN: usize = 128;

/// What one `/joint_command` or `/impulse` sample may hold before it is
/// refused undecoded: a command needs one element per joint (at most
/// `MAX_JOINTS`) per sequence and a frame_id of a controller name plus a sim
/// instance.
pub const DECODE_LIMITS: DecodeLimits = DecodeLimits {
    max_elements: 64,
    max_string_bytes: 256,
};

// A command's frame_id and names are held in place ([`Command`]), so the bound is their
// capacity at most.
const _: () = assert!(
    DECODE_LIMITS.max_string_bytes <= msgs::seed::FRAME_ID_CAPACITY
        && DECODE_LIMITS.max_string_bytes <= msgs::seed::NAME_CAPACITY
);

/// Separates the controller name from the sim instance in a command's frame_id.
pub const INSTANCE_SEPARATOR: char = '@';

/// Split a command's frame_id into the controller name and the sim instance
/// it answers, if it names one.
pub fn split_source(frame_id: &str) -> (&str, Option<&str>) {
    match frame_id.split_once(INSTANCE_SEPARATOR) {
        Some((name, instance)) => (name, Some(instance)),
        None => (frame_id, None),
    }
}

/// Which sim is validating: its instance, and whether it knows of another
/// publisher of its state topic (then a command naming no instance is
/// ambiguous).
#[derive(Clone, Copy, Debug)]
pub struct Origin<'a> {
    /// This sim's instance (`<node name>#<8 hex>`, its states' frame_id).
    pub instance: &'a str,
    /// True while another publisher of the state topic is known.
    pub other_sims: bool,
}

/// A command that passed validation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValidCommand<'a> {
    /// The sending controller (header.frame_id up to any `@`).
    pub source: &'a str,
    /// header.stamp in ns: the stamp of the state it answers.
    pub stamp_ns: i64,
    /// What the command asks the joints to do, in the sim's joint order
    /// (whatever the order of the message's names).
    pub actuation: JointsCommand,
}

/// Limits applied to incoming commands.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Commands with |torque| above this are rejected, N·m.
    pub max_torque_nm: f64,
    /// Motor commands with |velocity| above this are rejected, rad/s.
    pub max_velocity_rad_s: f64,
}

fn finite_in(v: f64, max: f64) -> Result<f64, Reject> {
    if !v.is_finite() {
        Err(Reject::NonFinite)
    } else if v.abs() > max {
        Err(Reject::OutOfRange)
    } else {
        Ok(v)
    }
}

/// Check a `/joint_command` message against the contract: `name` = each of
/// the sim's `joints` once, in any order (`bad_length` for a missing or extra
/// entry, `wrong_joint` for an unknown or repeated name), `position = []`,
/// and per named joint either `effort = [τ…]` with `velocity = []` (torque)
/// or `velocity = [v…]`, `effort = [max τ ≥ 0 …]` (motor); answering
/// `origin`'s state: naming its instance, or naming none while `origin`
/// knows of no other sim. The values are matched to the joints by name.
/// The same rules for a whole [`msgs::JointState`] and for a [`Command`]
/// decoded in place (validated against the joints it was decoded for).
pub fn validate_command<'a, C: CommandFields + ?Sized>(
    msg: &'a C,
    joints: &[&str],
    limits: Limits,
    origin: Origin<'_>,
) -> Result<ValidCommand<'a>, Reject> {
    let (source, instance) = split_source(msg.frame_id());
    if source.is_empty() {
        return Err(Reject::NoSource);
    }
    if source.len() > MAX_SOURCE_LEN || source.chars().any(char::is_control) {
        return Err(Reject::NoSource);
    }
    match instance {
        Some(i) if i != origin.instance => return Err(Reject::OtherSim),
        None if origin.other_sims => return Err(Reject::AmbiguousSource),
        _ => {}
    }
    let stamp = msg.stamp();
    if !stamp.is_valid() {
        return Err(Reject::WrongStamp);
    }
    let n = joints.len();
    if msg.position_len() != 0 {
        return Err(Reject::BadLength);
    }
    // slot[k]: the sim's index of the message's k-th name.
    let slot = msg.slots(joints).map_err(|e| match e {
        NameMismatch::Count { .. } => Reject::BadLength,
        NameMismatch::Unknown { .. } => Reject::WrongJoint,
    })?;
    let ordered = |values: &[f64], max: f64, non_negative: bool| -> Result<Joints, Reject> {
        let mut out = Joints::filled(n, 0.0).map_err(|_| Reject::BadLength)?;
        for (k, v) in values.iter().enumerate() {
            let v = finite_in(*v, max)?;
            if non_negative && v < 0.0 {
                return Err(Reject::OutOfRange);
            }
            out[slot[k]] = v;
        }
        Ok(out)
    };
    let ((v, velocity), (e, effort)) = (msg.velocity(), msg.effort());
    let actuation = match (v, e) {
        (0, e) if e == n => JointsCommand::Torque {
            torque_nm: ordered(effort, limits.max_torque_nm, false)?,
        },
        (v, e) if v == n && e == n => JointsCommand::Motor {
            velocity_rad_s: ordered(velocity, limits.max_velocity_rad_s, false)?,
            max_torque_nm: ordered(effort, limits.max_torque_nm, true)?,
        },
        _ => return Err(Reject::BadLength),
    };
    Ok(ValidCommand {
        source,
        stamp_ns: stamp.to_nanos(),
        actuation,
    })
}

/// The `header.frame_id` values of an impulse that mean "the default link"
/// (the top of the chain): none, or the world frame the torque is given in.
pub const DEFAULT_LINK_FRAMES: [&str; 2] = ["", "world"];

/// Check an `/impulse` message: finite torque within the limit, zero force
/// (a force would need a point of application the contract does not carry),
/// a plausible stamp: zero ("now"), within ±1 s of sim time, or within
/// ±1 s of the wall clock (a publisher stamping with `get_clock().now()`
/// without sim time), and a frame_id bounded as a command's is, without
/// control characters, naming one of `links` (the body pushed) or one of
/// [`DEFAULT_LINK_FRAMES`] (the last of `links`). Returns the world-frame
/// torque vector, N·m, and the index of the link in `links`.
pub fn validate_impulse(
    msg: &WrenchStamped,
    sim_time_ns: i64,
    wall_time_ns: i64,
    max_torque_nm: f64,
    links: &[&str],
) -> Result<([f64; 3], usize), Reject> {
    let frame = &msg.header.frame_id;
    if frame.len() > DECODE_LIMITS.max_string_bytes || frame.chars().any(char::is_control) {
        return Err(Reject::BadFrameId);
    }
    let t = msg.wrench.torque;
    let f = msg.wrench.force;
    for v in [t.x, t.y, t.z, f.x, f.y, f.z] {
        if !v.is_finite() {
            return Err(Reject::NonFinite);
        }
    }
    if f.x != 0.0 || f.y != 0.0 || f.z != 0.0 {
        return Err(Reject::OutOfRange);
    }
    let torque = [t.x, t.y, t.z];
    if torque.iter().map(|c| c * c).sum::<f64>().sqrt() > max_torque_nm {
        return Err(Reject::OutOfRange);
    }
    if !msg.header.stamp.is_valid() {
        return Err(Reject::WrongStamp);
    }
    let stamp = msg.header.stamp.to_nanos();
    const WINDOW_NS: i64 = 1_000_000_000;
    let near = |reference: i64| (stamp - reference).abs() <= WINDOW_NS;
    if stamp != 0 && !near(sim_time_ns) && !near(wall_time_ns) {
        return Err(Reject::WrongStamp);
    }
    let link = if DEFAULT_LINK_FRAMES.contains(&frame.as_str()) {
        links.len().checked_sub(1)
    } else {
        links.iter().position(|l| l == frame)
    };
    Ok((torque, link.ok_or(Reject::BadFrameId)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{Header, JointState, Time, Vector3, Wrench};

    const LIM: Limits = Limits {
        max_torque_nm: 100.0,
        max_velocity_rad_s: 50.0,
    };
    const ONE_LINK: &[&str] = &["sphere"];
    const LEG: &[&str] = &["ankle", "hip"];
    const ALONE: Origin = Origin {
        instance: "sim#0123abcd",
        other_sims: false,
    };

    /// Validate `m` as a whole message and as the node decodes it off the
    /// wire ([`CommandSeed`]); both must agree.
    fn check<'a>(
        m: &'a JointState,
        joints: &'static [&'static str],
        limits: Limits,
        origin: Origin<'_>,
    ) -> Result<ValidCommand<'a>, Reject> {
        use ros2_client::dds::rustdds::serialization as ser;
        let whole = validate_command(m, joints, limits, origin);
        let bytes = msgs::cdr::encode(m).unwrap();
        let seed = CommandSeed {
            limits: DECODE_LIMITS,
            overflow: OverflowCell::default(),
        };
        let (decoded, _) = ser::deserialize_from_cdr_with_decoder_and_rep_id(
            &bytes[4..],
            ser::RepresentationIdentifier::CDR_LE,
            seed,
        )
        .unwrap();
        assert_eq!(
            validate_command(&decoded, joints, limits, origin),
            whole,
            "{m:?} decoded in place as {decoded:?}"
        );
        whole
    }

    fn cmd(frame: &str, name: &[&str], vel: &[f64], eff: &[f64]) -> JointState {
        JointState {
            header: Header::new(Time { sec: 1, nanosec: 5 }, frame),
            name: name.iter().map(|s| s.to_string()).collect(),
            position: vec![],
            velocity: vel.to_vec(),
            effort: eff.to_vec(),
        }
    }

    #[test]
    fn accepts_torque_and_motor_commands() {
        let m = cmd("lqr", &["ankle"], &[], &[2.5]);
        let c = check(&m, &["ankle"], LIM, ALONE).unwrap();
        assert_eq!(c.source, "lqr");
        assert_eq!(c.stamp_ns, 1_000_000_005);
        assert_eq!(
            c.actuation,
            JointsCommand::Torque {
                torque_nm: Joints::one(2.5)
            }
        );
        let m = cmd("servo", &["ankle"], &[0.3], &[10.0]);
        assert_eq!(
            check(&m, &["ankle"], LIM, ALONE).unwrap().actuation,
            JointsCommand::Motor {
                velocity_rad_s: Joints::one(0.3),
                max_torque_nm: Joints::one(10.0)
            }
        );
    }

    #[test]
    fn rejects_each_kind_of_bad_command() {
        let cases = [
            (cmd("", &["ankle"], &[], &[1.0]), Reject::NoSource),
            (cmd("a\u{7}b", &["ankle"], &[], &[1.0]), Reject::NoSource),
            (
                cmd(&"x".repeat(200), &["ankle"], &[], &[1.0]),
                Reject::NoSource,
            ),
            (cmd("c", &["hip"], &[], &[1.0]), Reject::WrongJoint),
            (cmd("c", &[], &[], &[1.0]), Reject::BadLength),
            (
                cmd("c", &["ankle", "ankle"], &[], &[1.0]),
                Reject::BadLength,
            ),
            (cmd("c", &["ankle"], &[], &[]), Reject::BadLength),
            (cmd("c", &["ankle"], &[], &[1.0, 2.0]), Reject::BadLength),
            (cmd("c", &["ankle"], &[], &[f64::NAN]), Reject::NonFinite),
            (
                cmd("c", &["ankle"], &[], &[f64::INFINITY]),
                Reject::NonFinite,
            ),
            (cmd("c", &["ankle"], &[], &[1e9]), Reject::OutOfRange),
            (cmd("c", &["ankle"], &[1e9], &[1.0]), Reject::OutOfRange),
            (cmd("c", &["ankle"], &[1.0], &[-1.0]), Reject::OutOfRange),
        ];
        for (m, want) in cases {
            assert_eq!(check(&m, &["ankle"], LIM, ALONE), Err(want), "{m:?}");
        }
        let mut m = cmd("c", &["ankle"], &[], &[1.0]);
        m.position = vec![0.0];
        assert_eq!(check(&m, &["ankle"], LIM, ALONE), Err(Reject::BadLength));
        m.position.clear();
        m.header.stamp.nanosec = 2_000_000_000;
        assert_eq!(check(&m, &["ankle"], LIM, ALONE), Err(Reject::WrongStamp));
    }

    #[test]
    fn a_command_answers_this_sim_or_no_named_one_while_alone() {
        let shared = Origin {
            other_sims: true,
            ..ALONE
        };
        let m = cmd("lqr@sim#0123abcd", &["ankle"], &[], &[2.5]);
        for origin in [ALONE, shared] {
            assert_eq!(check(&m, &["ankle"], LIM, origin).unwrap().source, "lqr");
        }
        let m = cmd("lqr@sim#ffffffff", &["ankle"], &[], &[2.5]);
        for origin in [ALONE, shared] {
            assert_eq!(check(&m, &["ankle"], LIM, origin), Err(Reject::OtherSim));
        }
        let m = cmd("lqr", &["ankle"], &[], &[2.5]);
        assert!(check(&m, &["ankle"], LIM, ALONE).is_ok());
        assert_eq!(
            check(&m, &["ankle"], LIM, shared),
            Err(Reject::AmbiguousSource)
        );
        let m = cmd("@sim#0123abcd", &["ankle"], &[], &[2.5]);
        assert_eq!(check(&m, &["ankle"], LIM, ALONE), Err(Reject::NoSource));
        assert_eq!(split_source("a@b@c"), ("a", Some("b@c")));
    }

    fn imp(tx: f64, fx: f64, sec: i32) -> WrenchStamped {
        WrenchStamped {
            header: Header::new(Time { sec, nanosec: 0 }, "world"),
            wrench: Wrench {
                force: Vector3::new(fx, 0.0, 0.0),
                torque: Vector3::new(tx, 0.0, 0.0),
            },
        }
    }

    #[test]
    fn impulses_are_checked() {
        let sim = 5_000_000_000;
        let wall = 1_700_000_000_000_000_000;
        assert_eq!(
            validate_impulse(&imp(1.0, 0.0, 0), sim, wall, 100.0, ONE_LINK),
            Ok(([1.0, 0.0, 0.0], 0))
        );
        assert!(validate_impulse(&imp(1.0, 0.0, 5), sim, wall, 100.0, ONE_LINK).is_ok());
        assert!(
            validate_impulse(&imp(1.0, 0.0, 1_700_000_000), sim, wall, 100.0, ONE_LINK).is_ok()
        );
        assert_eq!(
            validate_impulse(&imp(f64::NAN, 0.0, 0), sim, wall, 100.0, ONE_LINK),
            Err(Reject::NonFinite)
        );
        assert_eq!(
            validate_impulse(&imp(1e6, 0.0, 0), sim, wall, 100.0, ONE_LINK),
            Err(Reject::OutOfRange)
        );
        assert_eq!(
            validate_impulse(&imp(1.0, 1.0, 0), sim, wall, 100.0, ONE_LINK),
            Err(Reject::OutOfRange)
        );
        assert_eq!(
            validate_impulse(&imp(1.0, 0.0, 99_999), sim, wall, 100.0, ONE_LINK),
            Err(Reject::WrongStamp)
        );
        for frame in [
            "x".repeat(DECODE_LIMITS.max_string_bytes + 1),
            "a\nb".into(),
        ] {
            let mut m = imp(1.0, 0.0, 0);
            m.header.frame_id = frame;
            assert_eq!(
                validate_impulse(&m, sim, wall, 100.0, ONE_LINK),
                Err(Reject::BadFrameId)
            );
        }
        let mut m = imp(1.0, 0.0, 0);
        m.header.frame_id = String::new();
        assert!(validate_impulse(&m, sim, wall, 100.0, ONE_LINK).is_ok());
    }

    #[test]
    fn two_joint_commands_are_matched_by_name() {
        let m = cmd("lqr", &["ankle", "hip"], &[], &[1.0, -2.0]);
        let want = JointsCommand::Torque {
            torque_nm: Joints::new(&[1.0, -2.0]).unwrap(),
        };
        assert_eq!(check(&m, LEG, LIM, ALONE).unwrap().actuation, want);
        // The same command with its names in the other order.
        let m = cmd("lqr", &["hip", "ankle"], &[], &[-2.0, 1.0]);
        assert_eq!(check(&m, LEG, LIM, ALONE).unwrap().actuation, want);
        let m = cmd("servo", &["hip", "ankle"], &[0.5, -0.5], &[20.0, 10.0]);
        assert_eq!(
            check(&m, LEG, LIM, ALONE).unwrap().actuation,
            JointsCommand::Motor {
                velocity_rad_s: Joints::new(&[-0.5, 0.5]).unwrap(),
                max_torque_nm: Joints::new(&[10.0, 20.0]).unwrap(),
            }
        );
        let cases = [
            (cmd("c", &["ankle"], &[], &[1.0]), Reject::BadLength),
            (cmd("c", &[], &[], &[1.0, 2.0]), Reject::BadLength),
            (
                cmd("c", &["ankle", "hip", "knee"], &[], &[1.0, 2.0, 3.0]),
                Reject::BadLength,
            ),
            (
                cmd("c", &["ankle", "ankle"], &[], &[1.0, 2.0]),
                Reject::WrongJoint,
            ),
            (
                cmd("c", &["ankle", "knee"], &[], &[1.0, 2.0]),
                Reject::WrongJoint,
            ),
            (cmd("c", &["ankle", "hip"], &[], &[1.0]), Reject::BadLength),
            (
                cmd("c", &["ankle", "hip"], &[1.0], &[1.0, 2.0]),
                Reject::BadLength,
            ),
            (
                cmd("c", &["ankle", "hip"], &[], &[1.0, f64::NAN]),
                Reject::NonFinite,
            ),
            (
                cmd("c", &["hip", "ankle"], &[], &[1e9, 0.0]),
                Reject::OutOfRange,
            ),
            (
                cmd("c", &["ankle", "hip"], &[1.0, 1.0], &[1.0, -1.0]),
                Reject::OutOfRange,
            ),
        ];
        for (m, want) in cases {
            assert_eq!(check(&m, LEG, LIM, ALONE), Err(want), "{m:?}");
        }
    }

    #[test]
    fn an_impulse_names_the_link_it_pushes() {
        let sim = 5_000_000_000;
        let wall = 0;
        let links: &[&str] = &["lower", "upper"];
        for (frame, want) in [
            ("", Ok(1)),
            ("world", Ok(1)),
            ("upper", Ok(1)),
            ("lower", Ok(0)),
        ] {
            let mut m = imp(1.0, 0.0, 0);
            m.header.frame_id = frame.into();
            assert_eq!(
                validate_impulse(&m, sim, wall, 100.0, links).map(|(_, l)| l),
                want,
                "{frame:?}"
            );
        }
        let mut m = imp(1.0, 0.0, 0);
        m.header.frame_id = "sphere".into();
        assert_eq!(
            validate_impulse(&m, sim, wall, 100.0, links),
            Err(Reject::BadFrameId)
        );
        assert!(validate_impulse(&m, sim, wall, 100.0, ONE_LINK).is_ok());
    }
}
