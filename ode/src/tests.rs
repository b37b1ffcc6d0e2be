//! Unit tests of the safe wrapper: lifetimes, validation, collision callback, threads.

use super::*;

fn pendulum(world: &mut World, z: f64) -> (BodyId, HingeJoint) {
    let b = world.create_body().unwrap();
    world
        .body_set_mass(b, &Mass::sphere(1.0, 0.05).unwrap())
        .unwrap();
    world.body_set_position(b, [0.0, 0.0, z]);
    let h = world.create_hinge(b, None).unwrap();
    world.hinge_set_anchor(h, [0.0, 0.0, 0.0]);
    world.hinge_set_axis(h, [0.0, 1.0, 0.0]).unwrap();
    (b, h)
}

#[test]
fn world_defaults_and_params() {
    let mut w = World::new().unwrap();
    assert_eq!(w.gravity(), [0.0; 3]);
    assert_eq!(w.erp(), 0.2);
    assert_eq!(w.cfm(), 1e-10);
    w.set_gravity([0.0, 0.0, -9.81]);
    assert_eq!(w.gravity(), [0.0, 0.0, -9.81]);
    assert!(w.set_erp(1.5).is_err());
    assert!(w.set_cfm(-1.0).is_err());
    assert!(w.set_cfm(f64::NAN).is_err());
    assert!(w.step(0.0, Stepper::Step).is_err());
    assert!(w.step(f64::NAN, Stepper::Step).is_err());
    w.step(0.01, Stepper::Step).unwrap();
}

#[test]
fn mass_validation() {
    assert!(Mass::sphere(-1.0, 0.05).is_err());
    assert!(Mass::sphere(1.0, 0.0).is_err());
    assert!(Mass::sphere(f64::NAN, 0.05).is_err());
    assert!(Mass::cuboid(1.0, [1.0, -1.0, 1.0]).is_err());
    let m = Mass::sphere(2.0, 0.1).unwrap();
    assert_eq!(m.mass(), 2.0);
    let i = m.inertia();
    assert!((i[1][1] - 0.4 * 2.0 * 0.01).abs() < 1e-15);
    let c = Mass::capsule(1.0, Axis::Z, 0.05, 1.0).unwrap();
    assert!(c.inertia()[0][0] > c.inertia()[2][2]);
}

#[test]
fn principal_mass_keeps_the_given_inertia() {
    let m = Mass::principal(3.0, [0.2, 0.25, 0.01]).unwrap();
    assert_eq!(m.mass(), 3.0);
    assert_eq!(m.center(), [0.0; 3]);
    let i = m.inertia();
    assert_eq!([i[0][0], i[1][1], i[2][2]], [0.2, 0.25, 0.01]);
    assert_eq!([i[0][1], i[0][2], i[1][2]], [0.0; 3]);
    assert!(Mass::principal(0.0, [1.0; 3]).is_err());
    assert!(Mass::principal(1.0, [1.0, f64::NAN, 1.0]).is_err());
    assert!(Mass::principal(1.0, [1.0, 0.0, 1.0]).is_err());
    let mut w = World::new().unwrap();
    let b = w.create_body().unwrap();
    w.body_set_mass(b, &m).unwrap();
    assert_eq!(w.body_mass(b).inertia()[1][1], 0.25);
}

#[test]
fn geom_offset_moves_the_collision_shape() {
    let mut w = World::new().unwrap();
    w.create_plane([0.0, 0.0, 1.0], 0.0).unwrap();
    let b = w.create_body().unwrap();
    w.body_set_position(b, [0.0, 0.0, 1.0]);
    let g = w.create_box([0.2, 0.2, 0.2]).unwrap();
    assert!(
        w.geom_set_offset_position(g, [0.0; 3]).is_err(),
        "no body yet"
    );
    w.geom_set_body(g, Some(b)).unwrap();
    assert_eq!(w.collide(4, |_| Some(Surface::default())).contacts, 0);
    w.clear_contacts();
    // Offset 0.95 down: the box's bottom face is 0.05 below the plane.
    w.geom_set_offset_position(g, [0.0, 0.0, -0.95]).unwrap();
    let stats = w.collide(4, |_| Some(Surface::default()));
    w.clear_contacts();
    assert!(stats.contacts > 0);
    assert!((stats.max_depth - 0.05).abs() < 1e-9, "{stats:?}");
}

#[test]
fn free_body_falls() {
    let mut w = World::new().unwrap();
    w.set_gravity([0.0, 0.0, -10.0]);
    let b = w.create_body().unwrap();
    for _ in 0..100 {
        w.step(0.01, Stepper::Step).unwrap();
    }
    let v = w.body_linear_vel(b);
    assert!((v[2] + 10.0).abs() < 1e-9, "{v:?}");
}

#[test]
fn hinge_torque_sign_and_feedback() {
    let mut w = World::new().unwrap();
    let (b, h) = pendulum(&mut w, 1.0);
    w.joint_enable_feedback(h);
    assert_eq!(w.joint_feedback(h), Some(JointFeedback::default()));
    w.hinge_add_torque(h, 1.0);
    w.step(0.01, Stepper::Step).unwrap();
    assert!(w.hinge_rate(h) > 0.0);
    assert!(w.body_angular_vel(b)[1] > 0.0);
    assert!(w.hinge_angle(h) > 0.0);
    // Motor: with a large FMax the velocity is reached within one step and the feedback torque
    // about the axis is what the motor exerted.
    w.hinge_set_param(h, JointParam::FMax, 100.0);
    w.hinge_set_param(h, JointParam::Vel, -0.5);
    w.step(0.01, Stepper::Step).unwrap();
    assert!((w.hinge_rate(h) + 0.5).abs() < 1e-6, "{}", w.hinge_rate(h));
    let fb = w.joint_feedback(h).unwrap();
    assert!(fb.torque1[1] < 0.0, "{fb:?}");
}

#[test]
fn contact_with_ground_and_callback_panic_is_reraised() {
    let mut w = World::new().unwrap();
    w.set_gravity([0.0, 0.0, -9.81]);
    let ground = w.create_plane([0.0, 0.0, 1.0], 0.0).unwrap();
    let b = w.create_body().unwrap();
    w.body_set_mass(b, &Mass::sphere(1.0, 0.05).unwrap())
        .unwrap();
    w.body_set_position(b, [0.0, 0.0, 0.04]);
    let s = w.create_sphere(0.05).unwrap();
    w.geom_set_body(s, Some(b)).unwrap();
    assert!(w.geom_set_body(ground, Some(b)).is_err());
    assert_eq!(w.geom_body(s), Some(b));
    assert_eq!(w.geom_body(ground), None);
    let mut seen = Vec::new();
    let stats = w.collide(4, |c| {
        seen.push(*c);
        Some(Surface::default())
    });
    assert_eq!(stats.contacts, 1);
    assert!((stats.max_depth - 0.01).abs() < 1e-12);
    let c = seen[0];
    let geoms = [c.geom1, c.geom2];
    assert!(geoms.contains(&ground) && geoms.contains(&s));
    assert!([c.body1, c.body2].contains(&Some(b)));
    w.step(0.01, Stepper::Step).unwrap();
    w.clear_contacts();
    assert!(
        w.body_linear_vel(b)[2] > 0.0,
        "contact pushed the sphere out"
    );

    let r = std::panic::catch_unwind(AssertUnwindSafe(|| {
        w.collide(4, |_| -> Option<Surface> {
            panic!("boom in near callback")
        })
    }));
    let msg = r.unwrap_err();
    assert_eq!(msg.downcast_ref::<&str>(), Some(&"boom in near callback"));
    // The world is still usable afterwards.
    w.clear_contacts();
    w.step(0.01, Stepper::Step).unwrap();
}

#[test]
#[should_panic(expected = "another World")]
fn foreign_id_panics() {
    let mut a = World::new().unwrap();
    let b = World::new().unwrap();
    let id = a.create_body().unwrap();
    let _ = b.body_position(id);
    drop(a);
}

#[test]
fn joint_to_itself_rejected() {
    let mut w = World::new().unwrap();
    let b = w.create_body().unwrap();
    assert!(w.create_hinge(b, Some(b)).is_err());
    let h = w.create_hinge(b, None).unwrap();
    assert!(w.hinge_set_axis(h, [0.0; 3]).is_err());
}

fn run_pendulum(steps: usize) -> Vec<u64> {
    let mut w = World::new().unwrap();
    w.set_gravity([0.0, 0.0, -9.81]);
    let (b, _h) = pendulum(&mut w, 1.0);
    w.body_add_torque(b, [0.0, 0.3, 0.0]);
    let mut bits = Vec::new();
    for _ in 0..steps {
        w.step(0.001, Stepper::Step).unwrap();
        bits.extend(w.body_position(b).map(f64::to_bits));
    }
    bits
}

#[test]
fn worlds_on_two_threads_are_deterministic() {
    let reference = run_pendulum(2000);
    let handles: Vec<_> = (0..2)
        .map(|_| std::thread::spawn(|| run_pendulum(2000)))
        .collect();
    for h in handles {
        assert_eq!(h.join().unwrap(), reference);
    }
}

#[test]
fn world_is_send_and_can_move_threads() {
    let mut w = World::new().unwrap();
    w.set_gravity([0.0, 0.0, -1.0]);
    let b = w.create_body().unwrap();
    let mut w = std::thread::spawn(move || {
        w.step(0.1, Stepper::Step).unwrap();
        w
    })
    .join()
    .unwrap();
    w.step(0.1, Stepper::Step).unwrap();
    assert!(w.body_linear_vel(b)[2] < 0.0);
}

#[test]
fn quickstep_with_reseed_is_reproducible() {
    let run = || {
        let mut w = World::new().unwrap();
        w.set_gravity([0.0, 0.0, -9.81]);
        let (b, _) = pendulum(&mut w, 1.0);
        w.body_add_torque(b, [0.0, 0.3, 0.0]);
        for _ in 0..200 {
            w.reset_rng(7);
            w.step(0.001, Stepper::QuickStep { iterations: 20 })
                .unwrap();
        }
        w.body_position(b).map(f64::to_bits)
    };
    assert_eq!(run(), run());
}
