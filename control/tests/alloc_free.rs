//! `Controller::update` / `update_joints` must not allocate: a counting global allocator checks
//! every law, for one joint and for two.
//!
//! The count is per thread (a `const` thread-local, which itself never allocates), so the test
//! harness's other threads do not disturb it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use control::joints::{Joints, JointsCommand, JointsState};
use control::law::{build, build_joints, Command, JointsParams, Law, LawParams, State};
use control::mechanical::Mechanical;
use nalgebra::DMatrix;

struct Counting;

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn bump() {
    // `try_with` so that allocations during thread teardown are ignored instead of panicking.
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCS.with(|c| c.get())
}

#[test]
fn update_is_allocation_free_for_every_law() {
    let params = LawParams {
        torque_limit_nm: Some(50.0),
        target_rad: 0.01,
        ..LawParams::default()
    };
    let states: Vec<State> = (0..1000)
        .map(|i| State {
            stamp_s: i as f64 / 30.0,
            position_rad: (i as f64 * 0.1).sin() * 0.2,
            velocity_rad_s: (i as f64 * 0.07).cos(),
        })
        .chain([
            State {
                stamp_s: 0.0,
                position_rad: f64::NAN,
                velocity_rad_s: 0.0,
            },
            State {
                stamp_s: f64::INFINITY,
                position_rad: 0.0,
                velocity_rad_s: 0.0,
            },
            State {
                stamp_s: 0.0,
                position_rad: 1e308,
                velocity_rad_s: 1e308,
            },
        ])
        .collect();
    // A sanity check that the counter works at all.
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    drop(v);
    assert!(
        allocations() > before,
        "the counting allocator is not installed"
    );

    for law in Law::ALL {
        let mut c = build(law, &params).unwrap();
        c.activate(&states[0]);
        let before = allocations();
        let mut acc = 0.0;
        let mut errors = 0usize;
        for s in &states {
            match c.update(s) {
                Ok(Command::Torque { torque_nm }) => acc += torque_nm,
                Ok(Command::Motor { velocity_rad_s, .. }) => acc += velocity_rad_s,
                Err(_) => errors += 1,
            }
        }
        let after = allocations();
        c.deactivate();
        std::hint::black_box(acc);
        assert!(errors >= 2, "{law}: NaN/inf states must be errors");
        assert_eq!(
            after - before,
            0,
            "{law}: update allocated {} times",
            after - before
        );
    }
}

#[test]
fn update_joints_is_allocation_free_for_two_joints() {
    let m = DMatrix::from_row_slice(2, 2, &[3.2, 1.1, 1.1, 0.6]);
    let g = DMatrix::from_row_slice(2, 2, &[25.0, 6.0, 6.0, 6.0]);
    let plant = Mechanical::from_mass("two_link", &m, &g, None).unwrap();
    let mut params = JointsParams::defaults_for(plant);
    params.k = DMatrix::from_row_slice(2, 4, &[40.0, 10.0, 8.0, 2.0, 5.0, 20.0, 1.0, 4.0]);
    params.torque_limit_nm = Some(Joints::new(&[50.0, 20.0]).unwrap());
    let two = |a: f64, b: f64| Joints::new(&[a, b]).unwrap();
    let states: Vec<JointsState> = (0..1000)
        .map(|i| JointsState {
            stamp_s: i as f64 / 30.0,
            position_rad: two((i as f64 * 0.1).sin() * 0.2, (i as f64 * 0.05).cos() * 0.1),
            velocity_rad_s: two((i as f64 * 0.07).cos(), -(i as f64 * 0.03).sin()),
        })
        .chain([
            JointsState {
                stamp_s: 0.0,
                position_rad: two(0.0, f64::NAN),
                velocity_rad_s: two(0.0, 0.0),
            },
            JointsState {
                stamp_s: 0.0,
                position_rad: Joints::one(0.0),
                velocity_rad_s: Joints::one(0.0),
            },
        ])
        .collect();
    for law in Law::ALL {
        let mut c = build_joints(law, &params).unwrap();
        c.activate_joints(&states[0]);
        let before = allocations();
        let mut acc = 0.0;
        let mut errors = 0usize;
        for s in &states {
            match c.update_joints(s) {
                Ok(JointsCommand::Torque { torque_nm }) => acc += torque_nm[1],
                Ok(JointsCommand::Motor { velocity_rad_s, .. }) => acc += velocity_rad_s[1],
                Err(_) => errors += 1,
            }
        }
        let after = allocations();
        c.deactivate();
        std::hint::black_box(acc);
        assert_eq!(
            errors, 2,
            "{law}: the NaN and the one-joint state must be errors"
        );
        assert_eq!(
            after - before,
            0,
            "{law}: update_joints allocated {} times",
            after - before
        );
    }
}
