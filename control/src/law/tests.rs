//! Unit tests of `law`, beside it (`law.rs` declares `mod tests;`).

use super::*;
use crate::joints::{JointCountError, Joints, JointsCommand, JointsState};

fn st(p: f64, v: f64) -> State {
    State {
        stamp_s: 0.0,
        position_rad: p,
        velocity_rad_s: v,
    }
}

#[test]
fn names_round_trip_and_unknown_lists_valid() {
    for l in Law::ALL {
        assert_eq!(l.as_str().parse::<Law>().unwrap(), l);
        assert_eq!(l.to_string(), l.as_str());
    }
    let e = "pid".parse::<Law>().unwrap_err().to_string();
    assert!(
        e.contains("pid") && e.contains("lqr, gains, servo, open_loop"),
        "{e}"
    );
    let l: Law = serde_json::from_str("\"open_loop\"").unwrap();
    assert_eq!(l, Law::OpenLoop);
}

#[test]
fn gains_law_sign_target_and_limit() {
    let mut c = build(Law::Gains, &LawParams::default()).unwrap();
    assert_eq!(c.gain(), Some(PAPER_K));
    assert_eq!(
        c.update(&st(0.01, -0.1)).unwrap(),
        Command::Torque {
            torque_nm: -(320.0 * 0.01 - 25.0 * 0.1)
        }
    );
    let p = LawParams {
        k: [2.0, 1.0],
        target_rad: 0.5,
        torque_limit_nm: Some(0.3),
        ..LawParams::default()
    };
    let mut c = build(Law::Gains, &p).unwrap();
    assert_eq!(c.update(&st(0.5, 0.0)).unwrap().torque_nm(), Some(0.0));
    assert!((c.update(&st(0.4, 0.0)).unwrap().torque_nm().unwrap() - 0.2).abs() < 1e-15);
    assert_eq!(c.update(&st(0.0, 0.0)).unwrap().torque_nm(), Some(0.3));
    assert_eq!(c.update(&st(1.0, 1.0)).unwrap().torque_nm(), Some(-0.3));
}

#[test]
fn lqr_law_recomputes_on_configure() {
    let mut p = LawParams {
        plant: Plant::ankle_normalised(),
        ..LawParams::default()
    };
    let mut c = build(Law::Lqr, &p).unwrap();
    let k = c.gain().unwrap();
    assert!(
        (k[0] - 2.36336).abs() < 5e-6 && (k[1] - 2.15780).abs() < 5e-6,
        "{k:?}"
    );
    p.plant = Plant::ankle_physical();
    c.configure(&p).unwrap();
    let k2 = c.gain().unwrap();
    assert!((k2[0] - 18.692_054_64).abs() < 1e-6, "{k2:?}");
    // A failed configure keeps the previous gains.
    p.r = -1.0;
    assert!(matches!(
        c.configure(&p),
        Err(ControlError::InvalidParameter { field: "r", .. })
    ));
    assert_eq!(c.gain().unwrap(), k2);
    assert!(c
        .describe()
        .iter()
        .any(|(key, _)| *key == "closed_loop_poles"));
}

#[test]
fn laws_never_emit_nan() {
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let p = LawParams {
        torque_limit_nm: Some(5.0),
        ..LawParams::default()
    };
    for law in Law::ALL {
        let mut c = build(law, &p).unwrap();
        c.activate(&st(0.0, 0.0));
        for &b in &bad {
            for s in [
                st(b, 0.0),
                st(0.0, b),
                State {
                    stamp_s: b,
                    ..st(0.0, 0.0)
                },
            ] {
                assert!(
                    matches!(c.update(&s), Err(ControlError::NonFiniteState { .. })),
                    "{law}"
                );
            }
        }
        // Huge but finite inputs: finite command or an error, never NaN.
        for s in [st(1e308, 1e308), st(-1e308, 1e308), st(1e300, -1e300)] {
            match c.update(&s) {
                Ok(Command::Torque { torque_nm }) => assert!(torque_nm.is_finite()),
                Ok(Command::Motor {
                    velocity_rad_s,
                    max_torque_nm,
                }) => assert!(velocity_rad_s.is_finite() && max_torque_nm.is_finite()),
                Err(e) => assert_eq!(e, ControlError::NonFiniteCommand),
            }
        }
        // Still works after errors.
        assert!(c.update(&st(0.01, 0.0)).is_ok());
        c.deactivate();
    }
    // Without a limit, overflow is reported rather than emitted.
    let mut c = build(Law::Gains, &LawParams::default()).unwrap();
    assert_eq!(
        c.update(&st(1e308, 1e308)),
        Err(ControlError::NonFiniteCommand)
    );
}

#[test]
fn servo_command_and_stability_boundary() {
    let p = LawParams {
        s_per_s: 10.0,
        target_rad: 0.2,
        ..LawParams::default()
    };
    let mut c = build(Law::Servo, &p).unwrap();
    match c.update(&st(0.1, 0.0)).unwrap() {
        Command::Motor {
            velocity_rad_s,
            max_torque_nm,
        } => {
            assert!((velocity_rad_s - 1.0).abs() < 1e-12);
            assert_eq!(max_torque_nm, 20.0);
        }
        other => panic!("{other:?}"),
    }
    let h = DEFAULT_PERIOD_S;
    for (s, ok) in [
        (59.9, true),
        (60.0, false),
        (60.1, false),
        (0.0, false),
        (-1.0, false),
        (1e-3, true),
    ] {
        let p = LawParams {
            s_per_s: s,
            ..LawParams::default()
        };
        let r = build(Law::Servo, &p);
        assert_eq!(r.is_ok(), ok, "s = {s}, s*h = {}", s * h);
        if !ok {
            assert!(matches!(
                r.err().unwrap(),
                ControlError::UnstableServo { .. }
            ));
            let p = LawParams {
                allow_unstable: true,
                ..p
            };
            assert!(build(Law::Servo, &p).is_ok());
        }
    }
    // The ideal-motor loop pole is 1 − s·h: |pole| < 1 exactly on (0, 2).
    for s in [1.0, 30.0, 59.0] {
        assert!((1.0 - s * h).abs() < 1.0);
    }
    assert!((1.0 - 60.5 * h).abs() > 1.0);
}

#[test]
fn validation_names_the_field() {
    let cases: Vec<(Law, LawParams, &str)> = vec![
        (
            Law::Gains,
            LawParams {
                period_s: -0.1,
                ..Default::default()
            },
            "period_s",
        ),
        (
            Law::Gains,
            LawParams {
                period_s: f64::NAN,
                ..Default::default()
            },
            "period_s",
        ),
        (
            Law::Lqr,
            LawParams {
                r: 0.0,
                ..Default::default()
            },
            "r",
        ),
        (
            Law::Lqr,
            LawParams {
                q: [[1.0, 0.0], [0.0, -1.0]],
                ..Default::default()
            },
            "q",
        ),
        (
            Law::Lqr,
            LawParams {
                q: [[1.0, 0.2], [0.0, 1.0]],
                ..Default::default()
            },
            "q",
        ),
        (
            Law::Gains,
            LawParams {
                k: [f64::NAN, 1.0],
                ..Default::default()
            },
            "k",
        ),
        (
            Law::Gains,
            LawParams {
                torque_limit_nm: Some(0.0),
                ..Default::default()
            },
            "torque_limit_nm",
        ),
        (
            Law::OpenLoop,
            LawParams {
                target_rad: f64::INFINITY,
                ..Default::default()
            },
            "target_rad",
        ),
        (
            Law::Servo,
            LawParams {
                servo_max_torque_nm: -1.0,
                ..Default::default()
            },
            "servo_max_torque_nm",
        ),
    ];
    for (law, p, field) in cases {
        match build(law, &p) {
            Err(ControlError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            Err(e) => panic!("{law} {field}: unexpected {e}"),
            Ok(_) => panic!("{law} {field}: accepted"),
        }
    }
    let p = LawParams {
        plant: Plant::Ankle {
            mass_kg: -1.0,
            length_m: 1.0,
            gravity_m_s2: 9.81,
        },
        ..Default::default()
    };
    assert!(matches!(
        build(Law::Gains, &p),
        Err(ControlError::Model(ModelError::InvalidParameter {
            field: "mass_kg",
            ..
        }))
    ));
}

#[test]
fn lqr_design_errors_surface() {
    // Q = 0 on the falling body: no stabilising solution.
    let p = LawParams {
        plant: Plant::FallingBody { b: 1.0 },
        q: [[0.0, 0.0], [0.0, 0.0]],
        ..Default::default()
    };
    assert!(matches!(build(Law::Lqr, &p), Err(ControlError::Lqr(_))));
}

#[test]
fn params_serde_defaults() {
    let p: LawParams = serde_json::from_str("{}").unwrap();
    assert_eq!(p, LawParams::default());
    let p: LawParams =
        serde_json::from_str(r#"{"r": 2, "k": [1, 2], "plant": {"kind": "falling_body", "b": 3}}"#)
            .unwrap();
    assert_eq!(p.r, 2.0);
    assert_eq!(p.k, [1.0, 2.0]);
    assert_eq!(p.plant, Plant::FallingBody { b: 3.0 });
    assert!(serde_json::from_str::<LawParams>(r#"{"rr": 2}"#).is_err());
}

/// A two-link plant (M SPD, gravity stiffness coupling both joints).
fn two_link() -> JointsParams {
    let m = DMatrix::from_row_slice(2, 2, &[3.2, 1.1, 1.1, 0.6]);
    let g = DMatrix::from_row_slice(2, 2, &[25.0, 6.0, 6.0, 6.0]);
    let plant = crate::mechanical::Mechanical::from_mass("two_link", &m, &g, None).unwrap();
    JointsParams::defaults_for(plant)
}

fn st2(q: [f64; 2], v: [f64; 2]) -> JointsState {
    JointsState {
        stamp_s: 0.0,
        position_rad: Joints::new(&q).unwrap(),
        velocity_rad_s: Joints::new(&v).unwrap(),
    }
}

#[test]
fn two_joint_gains_law_is_minus_k_times_error() {
    let mut p = two_link();
    p.k = DMatrix::from_row_slice(2, 4, &[40.0, 10.0, 8.0, 2.0, 5.0, 20.0, 1.0, 4.0]);
    p.target_rad = Joints::new(&[0.01, -0.02]).unwrap();
    let mut c = build_joints(Law::Gains, &p).unwrap();
    let s = st2([0.05, -0.1], [0.3, -0.4]);
    let x = nalgebra::DVector::from_column_slice(&[0.05 - 0.01, -0.1 + 0.02, 0.3, -0.4]);
    let want = -(&p.k * x);
    let Ok(JointsCommand::Torque { torque_nm }) = c.update_joints(&s) else {
        panic!("torque expected");
    };
    assert_eq!(torque_nm.len(), 2);
    for i in 0..2 {
        assert!(
            (torque_nm[i] - want[i]).abs() < 1e-14,
            "{torque_nm:?} vs {want}"
        );
    }
    assert_eq!(c.gain_matrix(), Some(&p.k));
    // No one-joint view of a two-joint gain.
    assert_eq!(c.gain(), None);
    // Per-joint limits clamp each joint on its own.
    p.torque_limit_nm = Some(Joints::new(&[0.5, 100.0]).unwrap());
    let mut c = build_joints(Law::Gains, &p).unwrap();
    let Ok(JointsCommand::Torque { torque_nm }) = c.update_joints(&s) else {
        panic!("torque expected");
    };
    assert_eq!(torque_nm[0], want[0].clamp(-0.5, 0.5));
    assert!((torque_nm[1] - want[1]).abs() < 1e-14);
}

#[test]
fn states_of_another_joint_count_are_refused() {
    for law in Law::ALL {
        let mut c = build_joints(law, &two_link()).unwrap();
        assert!(
            matches!(
                c.update(&st(0.0, 0.0)),
                Err(ControlError::Joints(JointCountError::Mismatch {
                    expected: 2,
                    got: 1
                }))
            ),
            "{law}"
        );
        let three = JointsState {
            stamp_s: 0.0,
            position_rad: Joints::filled(3, 0.0).unwrap(),
            velocity_rad_s: Joints::filled(3, 0.0).unwrap(),
        };
        assert!(matches!(
            c.update_joints(&three),
            Err(ControlError::Joints(_))
        ));
        // Positions and velocities of different lengths.
        let mixed = JointsState {
            velocity_rad_s: Joints::one(0.0),
            ..st2([0.0; 2], [0.0; 2])
        };
        assert!(matches!(
            c.update_joints(&mixed),
            Err(ControlError::Joints(_))
        ));
        assert!(c.update_joints(&st2([0.01, 0.0], [0.0, 0.0])).is_ok());
        // A one-joint controller refuses a two-joint state the same way.
        let mut one = build(law, &LawParams::default()).unwrap();
        assert!(matches!(
            one.update_joints(&st2([0.0; 2], [0.0; 2])),
            Err(ControlError::Joints(_))
        ));
    }
}

#[test]
fn two_joint_servo_open_loop_and_lqr() {
    let mut p = two_link();
    p.s_per_s = Joints::new(&[10.0, 20.0]).unwrap();
    p.target_rad = Joints::new(&[0.1, -0.1]).unwrap();
    p.servo_max_torque_nm = Joints::new(&[30.0, 10.0]).unwrap();
    let mut c = build_joints(Law::Servo, &p).unwrap();
    match c.update_joints(&st2([0.0, 0.0], [1.0, 1.0])).unwrap() {
        JointsCommand::Motor {
            velocity_rad_s,
            max_torque_nm,
        } => {
            assert!((velocity_rad_s[0] - 1.0).abs() < 1e-15);
            assert!((velocity_rad_s[1] + 2.0).abs() < 1e-15);
            assert_eq!(max_torque_nm, p.servo_max_torque_nm);
        }
        other => panic!("{other:?}"),
    }
    // One joint's unstable gain is enough to refuse.
    p.s_per_s = Joints::new(&[10.0, 70.0]).unwrap();
    assert!(matches!(
        build_joints(Law::Servo, &p),
        Err(ControlError::UnstableServo { s_per_s, .. }) if s_per_s == 70.0
    ));
    let mut c = build_joints(Law::OpenLoop, &two_link()).unwrap();
    assert_eq!(
        c.update_joints(&st2([0.3, 0.1], [0.0, 0.0])).unwrap(),
        JointsCommand::Torque {
            torque_nm: Joints::filled(2, 0.0).unwrap()
        }
    );
    // lqr: the closed loop A_d − B_d K of the 4-state model is Schur stable.
    let p = two_link();
    let c = build_joints(Law::Lqr, &p).unwrap();
    let k = c.gain_matrix().unwrap().clone();
    assert_eq!(k.shape(), (2, 4));
    let d = p
        .plant
        .discretise(p.period_s, p.design_model, p.design_substeps)
        .unwrap();
    assert!(crate::lqr::spectral_radius(&(&d.a - &d.b * &k)) < 1.0);
    let sol = lqr_gain_joints(&p).unwrap();
    assert!(sol.residual < 1e-12, "{}", sol.residual);
    assert!(c
        .describe()
        .iter()
        .any(|(key, v)| *key == "k" && v.starts_with("[[")));
}

#[test]
fn two_joint_params_validation_names_the_field() {
    let p = two_link();
    let cases: Vec<(Law, JointsParams, &str)> = vec![
        (
            Law::Lqr,
            JointsParams {
                q: DMatrix::identity(2, 2),
                ..p.clone()
            },
            "q",
        ),
        (
            Law::Lqr,
            JointsParams {
                r: DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]),
                ..p.clone()
            },
            "r",
        ),
        (
            Law::Gains,
            JointsParams {
                k: DMatrix::zeros(1, 2),
                ..p.clone()
            },
            "k",
        ),
        (
            Law::Gains,
            JointsParams {
                target_rad: Joints::one(0.0),
                ..p.clone()
            },
            "target_rad",
        ),
        (
            Law::Gains,
            JointsParams {
                torque_limit_nm: Some(Joints::new(&[1.0, -1.0]).unwrap()),
                ..p.clone()
            },
            "torque_limit_nm",
        ),
        (
            Law::Lqr,
            JointsParams {
                design_substeps: 0,
                ..p.clone()
            },
            "design_substeps",
        ),
    ];
    for (law, p, field) in cases {
        match build_joints(law, &p) {
            Err(ControlError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            Err(e) => panic!("{law} {field}: unexpected {e}"),
            Ok(_) => panic!("{law} {field}: accepted"),
        }
    }
}

/// The one-joint law through the N-joint code: the commands of the direct formulas
/// `u = −(K₁(θ − θ_d) + K₂θ̇)` and `v = s(θ_d − θ)`, bit for bit.
#[test]
fn one_joint_commands_are_the_direct_formulas_exactly() {
    let p = LawParams {
        k: [123.456, 7.891],
        target_rad: 0.0123,
        s_per_s: 13.7,
        ..LawParams::default()
    };
    let mut gains = build(Law::Gains, &p).unwrap();
    let mut servo = build(Law::Servo, &p).unwrap();
    let mut lqr = build(Law::Lqr, &p).unwrap();
    let kl = lqr.gain().unwrap();
    for i in 0..200 {
        let (th, om) = ((i as f64 * 0.37).sin() * 0.3, (i as f64 * 0.11).cos() * 2.0);
        let s = st(th, om);
        let e = th - p.target_rad;
        assert_eq!(
            gains.update(&s).unwrap().torque_nm(),
            Some(-(p.k[0] * e + p.k[1] * om))
        );
        assert_eq!(
            lqr.update(&s).unwrap().torque_nm(),
            Some(-(kl[0] * e + kl[1] * om))
        );
        assert_eq!(
            servo.update(&s).unwrap(),
            Command::Motor {
                velocity_rad_s: p.s_per_s * (p.target_rad - th),
                max_torque_nm: p.servo_max_torque_nm
            }
        );
    }
}

#[test]
fn ode_design_model_changes_the_lqr_gain() {
    let zoh = lqr_gain(&LawParams::default()).unwrap().0;
    let ode = lqr_gain(&LawParams {
        design_model: DesignModel::Ode,
        ..LawParams::default()
    })
    .unwrap()
    .0;
    // Mostly the damping gain: ODE's map has twice ZOH's position kick per torque.
    assert!((zoh[1] - ode[1]).abs() > 0.1, "{zoh:?} {ode:?}");
    // With many substeps the ODE map tends to the ZOH, and so does its gain.
    let fine = lqr_gain(&LawParams {
        design_model: DesignModel::Ode,
        design_substeps: 10_000,
        ..LawParams::default()
    })
    .unwrap()
    .0;
    assert!(
        (zoh[0] - fine[0]).abs() < 1e-3 * zoh[0].abs(),
        "{zoh:?} {fine:?}"
    );
}
