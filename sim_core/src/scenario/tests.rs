//! Unit tests of `scenario`, beside it (`scenario.rs` declares `mod tests;`).

use super::*;

#[test]
fn wrap_and_unwrap() {
    assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
    assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
    let near_pi = PI - 0.01;
    assert!((unwrap(near_pi, -PI + 0.01) - (PI + 0.01)).abs() < 1e-12);
}

#[test]
fn rot_y_rotates_z_towards_x() {
    let v = mat_vec(rot_y(0.3), [0.0, 0.0, 1.0]);
    assert!((v[0] - 0.3f64.sin()).abs() < 1e-15 && (v[2] - 0.3f64.cos()).abs() < 1e-15);
}

#[test]
fn input_checks_name_the_field() {
    let bad = |a: Actuation, imp: [f64; 3]| {
        check_input(&TickInput {
            actuation: a,
            impulse_torque_nm: imp,
        })
        .unwrap_err()
    };
    let e = bad(
        Actuation::Torque {
            torque_nm: f64::NAN,
        },
        [0.0; 3],
    );
    assert!(matches!(
        e,
        SimError::InvalidInput {
            field: "actuation.torque_nm",
            ..
        }
    ));
    let e = bad(Actuation::Torque { torque_nm: 1e9 }, [0.0; 3]);
    assert!(matches!(
        e,
        SimError::InvalidInput {
            field: "actuation.torque_nm",
            ..
        }
    ));
    let e = bad(
        Actuation::Motor {
            velocity_rad_s: f64::INFINITY,
            max_torque_nm: 1.0,
        },
        [0.0; 3],
    );
    assert!(matches!(
        e,
        SimError::InvalidInput {
            field: "actuation.velocity_rad_s",
            ..
        }
    ));
    let e = bad(
        Actuation::Motor {
            velocity_rad_s: 1.0,
            max_torque_nm: -1.0,
        },
        [0.0; 3],
    );
    assert!(matches!(
        e,
        SimError::InvalidInput {
            field: "actuation.max_torque_nm",
            ..
        }
    ));
    let e = bad(Actuation::default(), [0.0, f64::NAN, 0.0]);
    assert!(matches!(
        e,
        SimError::InvalidInput {
            field: "impulse_torque_nm",
            ..
        }
    ));
}

#[test]
fn scenario_is_send_not_sync() {
    fn send<T: Send>() {}
    send::<Scenario>();
}
