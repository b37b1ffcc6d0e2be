//! The `/joint_states` message: built once with the sim's joint names and
//! instance, then updated in place every tick (same buffers, no allocation:
//! the sequences keep their length, the number of joints).

use msgs::{Header, JointState, Time};
use sim_core::SimState;

/// The stamp of a state at `sim_time_s` (zero for a time ROS cannot carry).
pub fn state_stamp(sim_time_s: f64) -> Time {
    Time::from_secs_f64(sim_time_s).unwrap_or(Time::ZERO)
}

/// The state message of a sim whose states carry `instance` as frame_id,
/// for `joints`, before its first update (zero values).
pub fn state_message(instance: &str, joints: &[&str]) -> JointState {
    let zeros = vec![0.0; joints.len()];
    JointState {
        header: Header::new(Time::ZERO, instance),
        name: joints.iter().map(|j| (*j).to_owned()).collect(),
        position: zeros.clone(),
        velocity: zeros.clone(),
        effort: zeros,
    }
}

/// Set `msg` to `st`: its stamp, positions, velocities and applied torques
/// (name and frame_id stay). Allocates nothing while the joint count is
/// the one `msg` was built for.
pub fn update_state(msg: &mut JointState, st: &SimState) {
    msg.header.stamp = state_stamp(st.sim_time_s);
    for (field, values) in [
        (&mut msg.position, st.position_rad.as_slice()),
        (&mut msg.velocity, st.velocity_rad_s.as_slice()),
        (&mut msg.effort, st.applied_torque_nm.as_slice()),
    ] {
        field.clear();
        field.extend_from_slice(values);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_core::{ScenarioConfig, Sim};

    #[test]
    fn an_updated_message_is_the_state() {
        let sim = Sim::new(&ScenarioConfig::Leg(Default::default())).unwrap();
        let joints = sim.joint_names();
        let mut msg = state_message("sim#0123abcd", joints);
        let mut st = sim.state();
        st.sim_time_s = 1.25;
        update_state(&mut msg, &st);
        assert_eq!(
            msg.header,
            Header::new(
                Time {
                    sec: 1,
                    nanosec: 250_000_000
                },
                "sim#0123abcd"
            )
        );
        assert_eq!(msg.name, joints);
        assert_eq!(msg.position, st.position_rad.as_slice());
        assert_eq!(msg.velocity, st.velocity_rad_s.as_slice());
        assert_eq!(msg.effort, st.applied_torque_nm.as_slice());
    }
}
