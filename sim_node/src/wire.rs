//! Validation of what arrives on `/joint_command` and `/impulse`: every
//! message is either turned into a typed command or rejected with a
//! [`Reject`] reason that is counted in `/diagnostics`. Nothing unvalidated
//! reaches the physics.

use msgs::{JointState, WrenchStamped};
use sim_core::Actuation;

use crate::stats::Reject;

/// Longest accepted controller name (frame_id); longer ones are garbage.
pub const MAX_SOURCE_LEN: usize = 128;

/// A command that passed validation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValidCommand<'a> {
    /// The sending controller (header.frame_id).
    pub source: &'a str,
    /// header.stamp in ns: the stamp of the state it answers.
    pub stamp_ns: i64,
    pub actuation: Actuation,
}

/// Limits applied to incoming commands.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    pub max_torque_nm: f64,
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

/// Check a `/joint_command` message against the contract:
/// `name = [joint]`, `position = []`, and either `effort = [τ]` with
/// `velocity = []` (torque) or `velocity = [v]`, `effort = [max τ ≥ 0]` (motor).
pub fn validate_command<'a>(
    msg: &'a JointState,
    joint: &str,
    limits: Limits,
) -> Result<ValidCommand<'a>, Reject> {
    let source = msg.header.frame_id.as_str();
    if source.is_empty() {
        return Err(Reject::NoSource);
    }
    if source.len() > MAX_SOURCE_LEN || source.chars().any(char::is_control) {
        return Err(Reject::NoSource);
    }
    if !msg.header.stamp.is_valid() {
        return Err(Reject::WrongStamp);
    }
    if msg.name.len() != 1 || !msg.position.is_empty() {
        return Err(Reject::BadLength);
    }
    if msg.name[0] != joint {
        return Err(Reject::WrongJoint);
    }
    let actuation = match (msg.velocity.len(), msg.effort.len()) {
        (0, 1) => Actuation::Torque {
            torque_nm: finite_in(msg.effort[0], limits.max_torque_nm)?,
        },
        (1, 1) => {
            let velocity_rad_s = finite_in(msg.velocity[0], limits.max_velocity_rad_s)?;
            let max_torque_nm = finite_in(msg.effort[0], limits.max_torque_nm)?;
            if max_torque_nm < 0.0 {
                return Err(Reject::OutOfRange);
            }
            Actuation::Motor {
                velocity_rad_s,
                max_torque_nm,
            }
        }
        _ => return Err(Reject::BadLength),
    };
    Ok(ValidCommand {
        source,
        stamp_ns: msg.header.stamp.to_nanos(),
        actuation,
    })
}

/// Check an `/impulse` message: finite torque within the limit, zero force
/// (a force would need a point of application the contract does not carry),
/// and a plausible stamp: zero ("now"), within ±1 s of sim time, or within
/// ±1 s of the wall clock (a publisher stamping with `get_clock().now()`
/// without sim time). Returns the world-frame torque vector, N·m.
pub fn validate_impulse(
    msg: &WrenchStamped,
    sim_time_ns: i64,
    wall_time_ns: i64,
    max_torque_nm: f64,
) -> Result<[f64; 3], Reject> {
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
    Ok(torque)
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{Header, Time, Vector3, Wrench};

    const LIM: Limits = Limits {
        max_torque_nm: 100.0,
        max_velocity_rad_s: 50.0,
    };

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
        let c = validate_command(&m, "ankle", LIM).unwrap();
        assert_eq!(c.source, "lqr");
        assert_eq!(c.stamp_ns, 1_000_000_005);
        assert_eq!(c.actuation, Actuation::Torque { torque_nm: 2.5 });
        let m = cmd("servo", &["ankle"], &[0.3], &[10.0]);
        assert_eq!(
            validate_command(&m, "ankle", LIM).unwrap().actuation,
            Actuation::Motor {
                velocity_rad_s: 0.3,
                max_torque_nm: 10.0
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
            assert_eq!(validate_command(&m, "ankle", LIM), Err(want), "{m:?}");
        }
        let mut m = cmd("c", &["ankle"], &[], &[1.0]);
        m.position = vec![0.0];
        assert_eq!(validate_command(&m, "ankle", LIM), Err(Reject::BadLength));
        m.position.clear();
        m.header.stamp.nanosec = 2_000_000_000;
        assert_eq!(validate_command(&m, "ankle", LIM), Err(Reject::WrongStamp));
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
            validate_impulse(&imp(1.0, 0.0, 0), sim, wall, 100.0),
            Ok([1.0, 0.0, 0.0])
        );
        assert!(validate_impulse(&imp(1.0, 0.0, 5), sim, wall, 100.0).is_ok());
        assert!(validate_impulse(&imp(1.0, 0.0, 1_700_000_000), sim, wall, 100.0).is_ok());
        assert_eq!(
            validate_impulse(&imp(f64::NAN, 0.0, 0), sim, wall, 100.0),
            Err(Reject::NonFinite)
        );
        assert_eq!(
            validate_impulse(&imp(1e6, 0.0, 0), sim, wall, 100.0),
            Err(Reject::OutOfRange)
        );
        assert_eq!(
            validate_impulse(&imp(1.0, 1.0, 0), sim, wall, 100.0),
            Err(Reject::OutOfRange)
        );
        assert_eq!(
            validate_impulse(&imp(1.0, 0.0, 99_999), sim, wall, 100.0),
            Err(Reject::WrongStamp)
        );
    }
}
