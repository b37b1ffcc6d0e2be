//! Determinism, validation, refusal of bad inputs, reset, serde: the non-physics tests.
#![allow(clippy::field_reassign_with_default)] // nested configs read better edited in place

use sim_core::{
    Actuation, AnkleConfig, AnkleJoint, CommonConfig, FallingBodyConfig, Scenario, ScenarioConfig,
    SimError, Spring, Stepper, TickInput, TickOutput,
};

/// A varied input sequence: impulse, torques, motor phases.
fn input(i: u64) -> TickInput {
    let actuation = match i % 40 {
        0..=19 => Actuation::Torque {
            torque_nm: ((i as f64) * 0.37).sin() * 2.0,
        },
        _ => Actuation::Motor {
            velocity_rad_s: ((i as f64) * 0.11).cos(),
            max_torque_nm: 5.0,
        },
    };
    TickInput {
        actuation,
        impulse_torque_nm: if i == 0 { [0.3, 1.0, 0.0] } else { [0.0; 3] },
    }
}

fn bits(o: &TickOutput) -> [u64; 7] {
    [
        o.tick,
        o.sim_time_s.to_bits(),
        o.theta_rad.to_bits(),
        o.omega_rad_s.to_bits(),
        o.applied_torque_nm.to_bits(),
        o.contact as u64,
        o.penetration_m.to_bits(),
    ]
}

fn run(cfg: &ScenarioConfig, ticks: u64) -> Vec<[u64; 7]> {
    let mut sim = Scenario::new(cfg).unwrap();
    (0..ticks)
        .map(|i| bits(&sim.tick(&input(i)).unwrap()))
        .collect()
}

fn configs() -> Vec<ScenarioConfig> {
    let mut ball = AnkleConfig::default();
    ball.joint = AnkleJoint::Ball;
    ball.common.substeps = 5;
    let mut sub = AnkleConfig::default();
    sub.common.substeps = 33;
    let mut fb = FallingBodyConfig::default();
    fb.common.substeps = 3;
    vec![
        ScenarioConfig::Ankle(AnkleConfig::default()),
        ScenarioConfig::Ankle(ball),
        ScenarioConfig::Ankle(sub),
        ScenarioConfig::FallingBody(fb),
    ]
}

#[test]
fn same_inputs_same_bits() {
    for cfg in configs() {
        assert_eq!(run(&cfg, 300), run(&cfg, 300), "{cfg:?}");
    }
}

#[test]
fn quickstep_is_reproducible_in_one_thread() {
    let mut a = AnkleConfig::default();
    a.common.stepper = Stepper::QuickStep { iterations: 20 };
    a.common.substeps = 4;
    let cfg = ScenarioConfig::Ankle(a);
    assert_eq!(run(&cfg, 200), run(&cfg, 200));
}

#[test]
fn two_worlds_on_two_threads_at_once_match_a_lone_run() {
    for cfg in configs() {
        let reference = run(&cfg, 400);
        let handles: Vec<_> = (0..2)
            .map(|_| std::thread::spawn(move || run(&cfg, 400)))
            .collect();
        for h in handles {
            assert_eq!(h.join().unwrap(), reference, "{cfg:?}");
        }
    }
}

#[test]
fn scenario_moves_between_threads() {
    let cfg = ScenarioConfig::default();
    let reference = run(&cfg, 100);
    let mut sim = Scenario::new(&cfg).unwrap();
    let mut got: Vec<_> = (0..50)
        .map(|i| bits(&sim.tick(&input(i)).unwrap()))
        .collect();
    let (mut sim, rest) = std::thread::spawn(move || {
        let rest: Vec<_> = (50..100)
            .map(|i| bits(&sim.tick(&input(i)).unwrap()))
            .collect();
        (sim, rest)
    })
    .join()
    .unwrap();
    got.extend(rest);
    assert_eq!(got, reference);
    sim.reset();
    assert_eq!(sim.state().tick, 0);
}

fn field_of(cfg: ScenarioConfig) -> String {
    match Scenario::new(&cfg) {
        Err(SimError::InvalidConfig { field, .. }) => field,
        other => panic!("expected InvalidConfig for {cfg:?}, got {other:?}"),
    }
}

#[test]
fn bad_parameters_are_errors_naming_the_field() {
    type Edit = fn(&mut AnkleConfig);
    let ankle_cases: &[(Edit, &str)] = &[
        (|a| a.mass_kg = -1.0, "ankle.mass_kg"),
        (|a| a.mass_kg = f64::NAN, "ankle.mass_kg"),
        (|a| a.radius_m = 0.0, "ankle.radius_m"),
        (|a| a.radius_m = 2.0, "ankle.radius_m"),
        (|a| a.length_m = f64::INFINITY, "ankle.length_m"),
        (|a| a.gravity_m_s2 = f64::NAN, "ankle.gravity_m_s2"),
        (|a| a.anchor_height_m = -0.1, "ankle.anchor_height_m"),
        (
            |a| a.common.control_period_s = 0.0,
            "ankle.common.control_period_s",
        ),
        (
            |a| a.common.control_period_s = -0.1,
            "ankle.common.control_period_s",
        ),
        (
            |a| a.common.control_period_s = f64::NAN,
            "ankle.common.control_period_s",
        ),
        (|a| a.common.substeps = 0, "ankle.common.substeps"),
        (|a| a.common.erp = 1.5, "ankle.common.erp"),
        (|a| a.common.erp = -0.1, "ankle.common.erp"),
        (|a| a.common.erp = f64::NAN, "ankle.common.erp"),
        (|a| a.common.cfm = -1e-5, "ankle.common.cfm"),
        (
            |a| a.common.spring = Some(Spring { k: -1.0, d: 1.0 }),
            "ankle.common.spring.k",
        ),
        (
            |a| a.common.spring = Some(Spring { k: 0.0, d: 0.0 }),
            "ankle.common.spring",
        ),
        (|a| a.common.contact.mu = -1.0, "ankle.common.contact.mu"),
        (
            |a| a.common.contact.soft_erp = 2.0,
            "ankle.common.contact.soft_erp",
        ),
        (
            |a| a.common.contact.soft_cfm = f64::NAN,
            "ankle.common.contact.soft_cfm",
        ),
        (
            |a| a.common.contact.max_contacts = 0,
            "ankle.common.contact.max_contacts",
        ),
        (
            |a| a.common.contact.bounce = 1.5,
            "ankle.common.contact.bounce",
        ),
        (
            |a| {
                a.common.contact.spring = Some(Spring {
                    k: 1.0,
                    d: f64::NAN,
                })
            },
            "ankle.common.contact.spring.d",
        ),
        (
            |a| a.common.stepper = Stepper::QuickStep { iterations: 0 },
            "ankle.common.stepper.iterations",
        ),
        (
            |a| a.common.initial_angle_rad = f64::NAN,
            "ankle.common.initial_angle_rad",
        ),
        (
            |a| a.common.initial_angle_rad = 3.0,
            "ankle.common.initial_angle_rad",
        ),
        (
            |a| a.common.initial_rate_rad_s = f64::NEG_INFINITY,
            "ankle.common.initial_rate_rad_s",
        ),
    ];
    for (edit, field) in ankle_cases {
        let mut a = AnkleConfig::default();
        edit(&mut a);
        assert_eq!(field_of(ScenarioConfig::Ankle(a)), *field);
    }
    type EditF = fn(&mut FallingBodyConfig);
    let fb_cases: &[(EditF, &str)] = &[
        (|f| f.body_mass_kg = -5.0, "falling_body.body_mass_kg"),
        (|f| f.body_size_m[1] = 0.0, "falling_body.body_size_m[1]"),
        (|f| f.leg_mass_kg = f64::NAN, "falling_body.leg_mass_kg"),
        (|f| f.leg_length_m = 0.05, "falling_body.leg_length_m"),
        (|f| f.leg_radius_m = -0.05, "falling_body.leg_radius_m"),
        (|f| f.common.substeps = 0, "falling_body.common.substeps"),
    ];
    for (edit, field) in fb_cases {
        let mut f = FallingBodyConfig::default();
        edit(&mut f);
        assert_eq!(field_of(ScenarioConfig::FallingBody(f)), *field);
    }
    // The message is readable too.
    let mut a = AnkleConfig::default();
    a.mass_kg = -1.0;
    let msg = Scenario::new(&ScenarioConfig::Ankle(a))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("ankle.mass_kg") && msg.contains("-1"), "{msg}");
    // Hanging below the ground is fine without a ground.
    let mut a = AnkleConfig::default();
    a.common.initial_angle_rad = 3.0;
    a.ground = false;
    Scenario::new(&ScenarioConfig::Ankle(a)).unwrap();
}

#[test]
fn nan_torque_is_refused_without_touching_the_world() {
    for cfg in configs() {
        let reference = run(&cfg, 60);
        let mut sim = Scenario::new(&cfg).unwrap();
        let mut got = Vec::new();
        for i in 0..60 {
            if i == 30 {
                let before = sim.state();
                for bad in [
                    Actuation::Torque {
                        torque_nm: f64::NAN,
                    },
                    Actuation::Torque {
                        torque_nm: f64::INFINITY,
                    },
                    Actuation::Torque { torque_nm: 1e300 },
                    Actuation::Motor {
                        velocity_rad_s: f64::NAN,
                        max_torque_nm: 1.0,
                    },
                    Actuation::Motor {
                        velocity_rad_s: 1.0,
                        max_torque_nm: f64::NAN,
                    },
                ] {
                    let r = sim.tick(&TickInput {
                        actuation: bad,
                        impulse_torque_nm: [0.0; 3],
                    });
                    assert!(
                        matches!(r, Err(SimError::InvalidInput { .. })),
                        "{bad:?}: {r:?}"
                    );
                }
                let r = sim.tick(&TickInput {
                    actuation: Actuation::default(),
                    impulse_torque_nm: [0.0, 0.0, f64::NAN],
                });
                assert!(matches!(
                    r,
                    Err(SimError::InvalidInput {
                        field: "impulse_torque_nm",
                        ..
                    })
                ));
                assert_eq!(bits(&sim.state()), bits(&before));
            }
            got.push(bits(&sim.tick(&input(i)).unwrap()));
        }
        assert_eq!(got, reference, "{cfg:?}");
    }
}

#[test]
fn reset_is_bit_identical_to_fresh() {
    for cfg in configs() {
        let mut fresh = Scenario::new(&cfg).unwrap();
        let initial = fresh.state();
        assert_eq!(initial.tick, 0);
        assert_eq!(initial.sim_time_s, 0.0);
        let reference: Vec<_> = (0..150)
            .map(|i| bits(&fresh.tick(&input(i)).unwrap()))
            .collect();
        let mut sim = Scenario::new(&cfg).unwrap();
        for i in 0..77 {
            sim.tick(&input(i * 3)).unwrap();
        }
        sim.reset();
        assert_eq!(bits(&sim.state()), bits(&initial));
        let again: Vec<_> = (0..150)
            .map(|i| bits(&sim.tick(&input(i)).unwrap()))
            .collect();
        assert_eq!(again, reference, "{cfg:?}");
    }
}

#[test]
fn sim_time_comes_from_the_tick_count() {
    let mut sim = Scenario::new(&ScenarioConfig::default()).unwrap();
    let mut o = sim.state();
    for _ in 0..3000 {
        o = sim.tick(&TickInput::default()).unwrap();
    }
    assert_eq!(o.tick, 3000);
    assert_eq!(o.sim_time_s, 3000.0 * (1.0 / 30.0));
    assert_eq!(o.sim_time_s, 100.0);
}

#[test]
fn initial_state_and_metadata() {
    let mut a = AnkleConfig::default();
    a.common.initial_angle_rad = 0.2;
    a.common.initial_rate_rad_s = -0.3;
    let sim = Scenario::new(&ScenarioConfig::Ankle(a)).unwrap();
    let s = sim.state();
    assert!((s.theta_rad - 0.2).abs() < 1e-15, "{s:?}");
    assert!((s.omega_rad_s + 0.3).abs() < 1e-15, "{s:?}");
    assert_eq!(sim.joint_name(), "ankle");
    assert_eq!(sim.joint_axis_world(), [0.0, 1.0, 0.0]);
    assert_eq!(sim.body_poses().len(), 1);

    let mut f = FallingBodyConfig::default();
    f.common.initial_angle_rad = -0.4;
    f.common.initial_rate_rad_s = 0.25;
    let sim = Scenario::new(&ScenarioConfig::FallingBody(f)).unwrap();
    let s = sim.state();
    assert!((s.theta_rad + 0.4).abs() < 1e-12, "{s:?}");
    assert!((s.omega_rad_s - 0.25).abs() < 1e-12, "{s:?}");
    assert_eq!(sim.joint_name(), "hip");
    assert_eq!(sim.config(), &ScenarioConfig::FallingBody(f));
}

#[test]
fn spring_damper_sets_erp_cfm() {
    let mut c = CommonConfig::default();
    c.substeps = 10;
    c.spring = Some(Spring { k: 1000.0, d: 10.0 });
    let h = c.control_period_s / 10.0;
    let (erp, cfm) = c.world_erp_cfm();
    assert!((erp - h * 1000.0 / (h * 1000.0 + 10.0)).abs() < 1e-15);
    assert!((cfm - 1.0 / (h * 1000.0 + 10.0)).abs() < 1e-15);
    let mut a = AnkleConfig::default();
    a.common = c;
    Scenario::new(&ScenarioConfig::Ankle(a)).unwrap();
}

#[test]
fn config_serde_round_trip_and_strictness() {
    let cfg = ScenarioConfig::default();
    let json = serde_json::to_string(&cfg).unwrap();
    let back: ScenarioConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, cfg);
    // Defaults fill missing fields.
    let partial: ScenarioConfig =
        serde_json::from_str(r#"{"ankle": {"mass_kg": 2.0, "common": {"substeps": 33}}}"#).unwrap();
    let ScenarioConfig::Ankle(a) = partial else {
        panic!()
    };
    assert_eq!(a.mass_kg, 2.0);
    assert_eq!(a.common.substeps, 33);
    assert_eq!(a.length_m, 1.0);
    let qs: ScenarioConfig = serde_json::from_str(
        r#"{"falling_body": {"common": {"stepper": {"quick_step": {"iterations": 30}}}}}"#,
    )
    .unwrap();
    assert_eq!(qs.common().stepper, Stepper::QuickStep { iterations: 30 });
    // Unknown fields are errors.
    assert!(serde_json::from_str::<ScenarioConfig>(r#"{"ankle": {"mas_kg": 2.0}}"#).is_err());
    assert!(serde_json::from_str::<ScenarioConfig>(r#"{"ankle": {"common": {"x": 1}}}"#).is_err());
    let input: TickInput = serde_json::from_str(
        r#"{"actuation": {"motor": {"velocity_rad_s": 1.0, "max_torque_nm": 2.0}}}"#,
    )
    .unwrap();
    assert_eq!(input.impulse_torque_nm, [0.0; 3]);
}
