//! The controller's per-state work must not allocate once warm: a global
//! allocator counts this thread's allocations around a whole step, from the
//! state's CDR bytes to the command's — the state decoded in place by the
//! node's seed ([`state_seed`]), then the node's [`Step`] (pending-law check,
//! sim instance guard, the state read into the model's order, the law, the
//! reused command message updated) and the command serialized as its writer
//! serializes it — for one joint and two, with a plain `u = −30·q` law and
//! with the real laws.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;
use std::time::{Duration, Instant};

use control::law::{Controller, Law};
use control::{ControlError, Joints, JointsCommand, JointsParams, JointsState, ScenarioKind};
use controller_node::adapter::{state_seed, JointNames};
use controller_node::config::{build_design, Cli, ControllerConfig};
use controller_node::step::{PublishError, Step};
use msgs::seed::OverflowCell;
use msgs::{Header, JointState, Time};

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

/// `u = −30·q` on every joint.
struct Stiff;

impl Controller for Stiff {
    fn law(&self) -> Law {
        Law::Gains
    }
    fn configure_joints(&mut self, _: &JointsParams) -> Result<(), ControlError> {
        Ok(())
    }
    fn update_joints(&mut self, s: &JointsState) -> Result<JointsCommand, ControlError> {
        let n = s.position_rad.len();
        let mut torque_nm = Joints::filled(n, 0.0)?;
        for i in 0..n {
            torque_nm[i] = -30.0 * s.position_rad[i];
        }
        Ok(JointsCommand::Torque { torque_nm })
    }
}

/// 105 states through a step running `law`; the last command's bytes.
fn per_state(joints: &[&str], law: Box<dyn Controller>) -> JointState {
    const INSTANCE: &str = "sim#0123abcd";
    let n = joints.len();
    let mut state = JointState {
        header: Header::new(Time::ZERO, INSTANCE),
        name: joints.iter().map(|j| (*j).to_owned()).collect(),
        position: vec![0.01; n],
        velocity: vec![0.0; n],
        effort: vec![0.0; n],
    };
    let overflow = OverflowCell::default();
    let mut step = Step::new(
        "lqr",
        law,
        Arc::default(),
        JointNames::fixed(joints),
        overflow.clone(),
        Duration::from_secs(1),
    );
    // The standby → active hook once, as `/active_controller` would.
    step.follow_active_controller("lqr");
    let seed = state_seed(overflow);
    let mut bytes = Vec::new();
    let mut state_bytes = Vec::new();
    let mut total = 0;
    for k in 0..105u32 {
        state.header.stamp = Time { sec: 1, nanosec: k };
        msgs::cdr::encode_into(&state, &mut state_bytes).unwrap();
        let ((), a) = allocations(|| {
            let sample = msgs::seed::decode_seeded(seed.clone(), &state_bytes);
            step.answer(sample, Instant::now(), |command| {
                msgs::cdr::encode_into(&command, &mut bytes).map_err(PublishError::Other)
            });
        });
        // The first five warm the buffers.
        if k >= 5 {
            total += a;
        }
    }
    let c = step.counters();
    assert_eq!((c.states, c.commands), (105, 105), "{c:?}");
    assert_eq!(
        total, 0,
        "allocations answering 100 states of {n} joint(s), decode to serialized command"
    );
    let sent: JointState = msgs::cdr::decode(&bytes).unwrap();
    assert_eq!(sent.header.frame_id, format!("lqr@{INSTANCE}"));
    assert_eq!(
        sent.header.stamp,
        Time {
            sec: 1,
            nanosec: 104
        }
    );
    sent
}

#[test]
fn a_warm_state_to_command_step_allocates_nothing() {
    for joints in [&["ankle"][..], &["ankle", "hip"]] {
        let sent = per_state(joints, Box::new(Stiff));
        assert_eq!(sent.effort, vec![-0.3; joints.len()], "u = -30 q");
    }
    for law in [Law::Lqr, Law::Gains] {
        for scenario in [ScenarioKind::Ankle, ScenarioKind::Leg] {
            let cfg = ControllerConfig::resolve(&Cli {
                law: Some(law),
                scenario: Some(scenario),
                ..Cli::default()
            })
            .unwrap();
            let c = build_design(cfg.law, &cfg.design()).unwrap();
            let sent = per_state(scenario.joint_names(), c);
            assert!(
                sent.effort.iter().all(|u| u.is_finite() && *u != 0.0),
                "{law:?} {scenario:?}: {:?}",
                sent.effort
            );
        }
    }
}
