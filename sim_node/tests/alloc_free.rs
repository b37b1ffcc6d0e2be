//! The node's per-tick handling of an arrived command must not allocate once
//! the sample is decoded: validating it against the contract
//! ([`sim_node::wire::validate_command`]) and offering it to the supervisor
//! run on the tick thread at up to kHz rates. A global allocator counts this
//! thread's allocations around whole rounds of that work.
//!
//! Decoding the sample and building / encoding the state do allocate (owned
//! `String`s and `Vec`s of `msgs::JointState`, the encoder's buffer); that part
//! is counted by [`the_wire_work_of_a_tick_is_counted`] so the number is visible.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;

use msgs::{Header, JointState, Time};
use sim_loop::{Supervisor, SwitchGate, WatchdogConfig};
use sim_node::wire::{self, JointStateSeed, Limits, Origin, OverflowCell};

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

const JOINT: &str = "ankle";
const INSTANCE: &str = "sim#0123abcd";
const LIMITS: Limits = Limits {
    max_torque_nm: 100.0,
    max_velocity_rad_s: 50.0,
};

fn allocations<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCS.with(Cell::get);
    let r = f();
    (r, ALLOCS.with(Cell::get) - before)
}

/// Decode header-prefixed CDR bytes with the node's bounded seed.
fn decode(bytes: &[u8]) -> JointState {
    use ros2_client::dds::rustdds::serialization as ser;
    let seed = JointStateSeed {
        limits: wire::DECODE_LIMITS,
        overflow: OverflowCell::default(),
    };
    ser::deserialize_from_cdr_with_decoder_and_rep_id(
        &bytes[4..],
        ser::RepresentationIdentifier::CDR_LE,
        seed,
    )
    .map(|(v, _)| v)
    .expect("a valid command decodes")
}

fn command(k: u32, name: &str) -> Vec<u8> {
    let m = JointState::torque_command(
        Header::new(Time { sec: 1, nanosec: k }, format!("{name}@{INSTANCE}")),
        JOINT,
        0.01 * f64::from(k),
    );
    msgs::cdr::encode(&m).expect("encodes")
}

#[test]
fn validating_and_offering_a_decoded_command_does_not_allocate() {
    let gate = SwitchGate::new(30);
    let mut sup = Supervisor::new(WatchdogConfig::default(), Arc::clone(&gate), "pd");
    let origin = Origin {
        instance: INSTANCE,
        other_sims: false,
    };
    // The samples of 300 ticks, the active controller's and a standby's, decoded beforehand.
    let decoded: Vec<(JointState, JointState)> = (0..300)
        .map(|k| (decode(&command(k, "pd")), decode(&command(k, "standby"))))
        .collect();
    // Warm-up: both sources get their registry entry.
    for (a, b) in decoded.iter().take(5) {
        for m in [a, b] {
            let c = wire::validate_command(m, &[JOINT], LIMITS, origin).expect("valid");
            sup.offer(c.source, c.stamp_ns, c.actuation);
        }
    }
    let (accepted, n) = allocations(|| {
        let mut accepted = 0;
        for (a, b) in &decoded[5..] {
            for m in [a, b] {
                let c = wire::validate_command(m, &[JOINT], LIMITS, origin).expect("valid");
                sup.offer(c.source, c.stamp_ns, c.actuation);
                accepted += 1;
            }
        }
        accepted
    });
    assert_eq!(accepted, 590);
    assert_eq!(
        n, 0,
        "allocations while validating and offering 590 commands"
    );
}

#[test]
fn the_wire_work_of_a_tick_is_counted() {
    let bytes = command(7, "pd");
    // Per tick: the state message built and encoded, one command decoded.
    let tick = || {
        let (state, build) = allocations(|| {
            JointState::single(
                Header::new(Time { sec: 1, nanosec: 7 }, INSTANCE),
                JOINT,
                0.1,
                0.2,
                0.3,
            )
        });
        let (_, encode) = allocations(|| msgs::cdr::encode(&state).expect("encodes"));
        let (_, dec) = allocations(|| decode(&bytes));
        (build, encode, dec)
    };
    let first = tick();
    for _ in 0..100 {
        tick();
    }
    // The count is per sample, not growing with the ticks.
    let later = tick();
    assert_eq!(first, later);
    eprintln!(
        "allocations per tick: state built {}, encoded {}, command decoded {}",
        later.0, later.1, later.2
    );
    assert!(later.2 > 0, "decoding into an owned JointState allocates");
}
