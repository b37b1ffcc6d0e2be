//! `TickCore::tick` must not allocate in steady state (the node runs it at up
//! to kHz rates): a global allocator that counts this thread's allocations
//! checks whole ticks — boundary, offers, decision, scheduled impulse, step.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;

use control::{Joints, JointsCommand};
use sim_core::{AnkleConfig, LegConfig, LinkTorques, ScenarioConfig, Sim, SimState};
use sim_loop::{Supervisor, SwitchGate, TickCore, TickIo, Waited, WatchdogConfig};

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

/// Two controllers in hot standby, the standby one silent every third tick.
struct Pd {
    k: u64,
}

impl TickIo for Pd {
    fn publish_state(&mut self, _state: &SimState, _stamp_ns: i64) {}

    fn offer_commands(&mut self, sup: &mut Supervisor, s: &SimState, stamp: i64) -> Waited {
        // u = −K·x with a stabilising K: [30, 10] for one joint, the leg's
        // documented gains for two.
        let n = s.position_rad.len();
        let mut torque_nm = Joints::filled(n, 0.0).unwrap();
        for i in 0..n {
            let k: &[f64] = if n == 1 {
                &[30.0, 10.0]
            } else {
                &control::leg::DEFAULT_GAINS_K[i]
            };
            for j in 0..n {
                torque_nm[i] -= k[j] * s.position_rad[j] + k[n + j] * s.velocity_rad_s[j];
            }
        }
        sup.offer("pd", stamp, JointsCommand::Torque { torque_nm });
        if !self.k.is_multiple_of(3) {
            let zero = Joints::filled(s.position_rad.len(), 0.0).unwrap();
            sup.offer("standby", stamp, JointsCommand::Torque { torque_nm: zero });
        }
        self.k += 1;
        Waited::Got
    }

    fn topic_impulse_nm(&mut self, _state: &SimState, _stamp_ns: i64) -> LinkTorques {
        [[0.0, 0.01, 0.0], [0.0; 3]]
    }
}

#[test]
fn a_tick_does_not_allocate() {
    let mut a = AnkleConfig::default();
    a.common.initial_angle_rad = 0.05;
    ticks_do_not_allocate(ScenarioConfig::Ankle(a));
}

#[test]
fn a_leg_tick_does_not_allocate() {
    let leg = LegConfig {
        initial_angles_rad: [0.02, -0.01],
        ..LegConfig::default()
    };
    ticks_do_not_allocate(ScenarioConfig::Leg(leg));
}

fn ticks_do_not_allocate(cfg: ScenarioConfig) {
    let scenario = Sim::new(&cfg).unwrap();
    let gate = SwitchGate::new(30);
    let sup = Supervisor::new(WatchdogConfig::default(), Arc::clone(&gate), "pd");
    let schedule = sim_loop::parse_impulses("0.5:1, 1:-1, 2:0.5").unwrap();
    let mut core = TickCore::new(scenario, sup, schedule);
    let mut io = Pd { k: 0 };
    // Warm-up: both sources get their registry entry.
    for _ in 0..5 {
        core.tick(&mut io);
    }
    let before = ALLOCS.with(Cell::get);
    let mut scheduled = 0.0;
    for _ in 0..300 {
        let r = core.tick(&mut io);
        assert!(r.decision.is_some() && r.refused.is_none(), "{r:?}");
        scheduled += r.scheduled_impulse_nm;
    }
    let allocations = ALLOCS.with(Cell::get) - before;
    assert_eq!(allocations, 0, "allocations in 300 ticks");
    assert_eq!(scheduled, 0.5, "the schedule was applied");
    assert_eq!(core.state().tick, 305);
}
