//! Unit tests of `law`, beside it (`law.rs` declares `mod tests;`).

use super::*;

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
