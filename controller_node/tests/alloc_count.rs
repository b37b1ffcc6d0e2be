//! The controller's per-state wire work must not allocate once warm: a
//! global allocator counts this thread's allocations around a whole step,
//! from the state's CDR bytes to the command's — the state decoded in place
//! by the node's seed ([`state_seed`]) and read into the model's order
//! ([`state_from_msg`]), the law, the reused command message updated
//! ([`set_command`]) and serialized as its writer serializes it — for one
//! joint and two.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use control::{Joints, JointsCommand};
use controller_node::adapter::{set_command, state_from_msg, state_seed, JointNames};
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
    let seed = state_seed(Default::default());
    let mut total = 0;
    for k in 0..105u32 {
        state.header.stamp = Time { sec: 1, nanosec: k };
        msgs::cdr::encode_into(&state, &mut state_bytes).unwrap();
        let ((), a) = allocations(|| {
            let msg = msgs::seed::decode_seeded(seed.clone(), &state_bytes).expect("decodes");
            let s = state_from_msg(&msg, &mut model).expect("a valid state");
            let mut torque_nm = Joints::filled(n, 0.0).unwrap();
            for i in 0..n {
                torque_nm[i] = -30.0 * s.position_rad[i];
            }
            let cmd = JointsCommand::Torque { torque_nm };
            let m = command.get_mut();
            write_command_frame_id(&mut m.header.frame_id, "lqr", msg.frame_id());
            set_command(m, msg.stamp, model.names().unwrap(), &cmd);
            let published = command.share();
            msgs::cdr::encode_into(&published, &mut bytes).unwrap();
        });
        // The first five warm the buffers.
        if k >= 5 {
            total += a;
        }
    }
    let sent: JointState = msgs::cdr::decode(&bytes).unwrap();
    assert_eq!(sent.header.frame_id, format!("lqr@{INSTANCE}"));
    assert_eq!(sent.effort, vec![-0.3; n], "u = -30 q");
    assert_eq!(
        total, 0,
        "allocations answering 100 states of {n} joint(s), decode to serialized command"
    );
}

#[test]
fn a_warm_state_to_command_step_allocates_nothing() {
    per_state(&["ankle"]);
    per_state(&["ankle", "hip"]);
}
