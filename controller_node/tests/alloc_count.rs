//! The controller's per-state wire work, counted by a global allocator on
//! this thread: building and serializing the command allocates nothing once
//! warm (the message is reused, [`set_command`]); decoding the state into an
//! owned `sensor_msgs/JointState` (ros2-client's default decoder) does, and
//! is counted and printed, not asserted.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use control::{Joints, JointsCommand};
use controller_node::adapter::{set_command, state_from_msg, JointNames};
use controller_node::state_guard::write_command_frame_id;
use msgs::{Header, JointState, Reused, Time};

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

struct Counting;

// SAFETY: every call goes to the system allocator unchanged; allocations are
// only counted (a `const` thread-local never allocates itself).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCS.with(Cell::get);
    let r = f();
    (r, ALLOCS.with(Cell::get) - before)
}

fn per_state(joints: &[&str]) {
    const INSTANCE: &str = "sim#0123abcd";
    let n = joints.len();
    let mut state = JointState {
        header: Header::new(Time::ZERO, INSTANCE),
        name: joints.iter().map(|j| (*j).to_owned()).collect(),
        position: vec![0.01; n],
        velocity: vec![0.0; n],
        effort: vec![0.0; n],
    };
    let mut model = JointNames::fixed(joints);
    let mut command = Reused::new(JointState::default());
    let mut bytes = Vec::new();
    let mut state_bytes = Vec::new();
    let (mut decode, mut build) = (0, 0);
    for k in 0..105u32 {
        state.header.stamp = Time { sec: 1, nanosec: k };
        msgs::cdr::encode_into(&state, &mut state_bytes).unwrap();
        let (msg, d) = allocations(|| msgs::cdr::decode::<JointState>(&state_bytes).unwrap());
        let ((), b) = allocations(|| {
            let s = state_from_msg(&msg, &mut model).expect("a valid state");
            let mut torque_nm = Joints::filled(n, 0.0).unwrap();
            for i in 0..n {
                torque_nm[i] = -30.0 * s.position_rad[i];
            }
            let cmd = JointsCommand::Torque { torque_nm };
            let m = command.get_mut();
            write_command_frame_id(&mut m.header.frame_id, "lqr", &msg.header.frame_id);
            set_command(m, msg.header.stamp, model.names().unwrap(), &cmd);
            let published = command.share();
            msgs::cdr::encode_into(&published, &mut bytes).unwrap();
        });
        // The first five warm the buffers.
        if k >= 5 {
            decode += d;
            build += b;
        }
    }
    let sent: JointState = msgs::cdr::decode(&bytes).unwrap();
    assert_eq!(sent.header.frame_id, format!("lqr@{INSTANCE}"));
    assert_eq!(sent.effort, vec![-0.3; n], "u = -30 q");
    eprintln!(
        "controller, {n} joint(s), per state: decoding the state {:.1} allocations, \
         reading it and building + serializing the command {:.1}",
        decode as f64 / 100.0,
        build as f64 / 100.0
    );
    assert_eq!(build, 0, "allocations building 100 commands");
}

#[test]
fn the_controllers_wire_work_per_state_is_counted() {
    per_state(&["ankle"]);
    per_state(&["ankle", "hip"]);
}
