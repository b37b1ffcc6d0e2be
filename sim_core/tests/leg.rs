//! Tests of the two-link leg in ODE against its linearisation `M q̈ = G q + τ` (numbers printed
//! with `--nocapture`).

use control::leg::{LegGeometryError, LegLinearisation, Link};
use nalgebra::{Vector2, Vector4};
use sim_core::{Actuation, Leg, LegConfig, LegTickInput, LegTickOutput, SimError};

fn leg(f: impl FnOnce(&mut LegConfig)) -> Leg {
    let mut c = LegConfig::default();
    f(&mut c);
    Leg::new(&c).expect("valid config")
}

fn torques(t: [f64; 2]) -> LegTickInput {
    LegTickInput {
        actuation: t.map(|torque_nm| Actuation::Torque { torque_nm }),
        ..LegTickInput::default()
    }
}

/// 1 kHz ODE steps: 10 ms control period, 10 substeps, no ground.
fn fine(c: &mut LegConfig) {
    c.common.control_period_s = 0.01;
    c.common.substeps = 10;
    c.ground = false;
}

#[test]
fn ode_mass_is_the_geometry_exactly() {
    let sim = leg(|_| {});
    let geo = sim.config().geometry;
    for link in Link::ALL {
        let m = sim.link_mass(link);
        let g = geo.link(link);
        assert_eq!(m.mass(), g.mass_kg);
        assert_eq!(m.inertia()[1][1], g.inertia_kgm2());
        assert_eq!(m.inertia()[0][0], g.inertia_kgm2());
    }
    // Centres of mass where the geometry puts them (upright build pose).
    let poses = sim.body_poses();
    let z0 = sim.config().anchor_height_m;
    assert_eq!(poses[0].name, "lower");
    assert!((poses[0].position[2] - (z0 + geo.lower.com_m())).abs() < 1e-15);
    assert!((poses[1].position[2] - (z0 + geo.lower.length_m + geo.upper.com_m())).abs() < 1e-15);
}

#[test]
fn upright_leg_falls_without_torque() {
    for (tilt, name) in [([0.01, 0.0], "ankle"), ([0.0, -0.01], "hip")] {
        let mut sim = leg(|c| {
            c.common.substeps = 33;
            c.initial_angles_rad = tilt;
        });
        let mut out = sim.state();
        let mut touched = false;
        for _ in 0..90 {
            out = sim.tick(&torques([0.0; 2])).unwrap();
            touched |= out.contact;
            assert!(out
                .angles_rad
                .iter()
                .chain(&out.rates_rad_s)
                .all(|v| v.is_finite()));
        }
        let top = out.angles_rad[0] + out.angles_rad[1];
        eprintln!(
            "{name} tilt {tilt:?}: after 3 s angles {:?}, upper link at {top:.3} rad, contact {touched}",
            out.angles_rad
        );
        assert!(
            out.angles_rad[0].abs() > 0.5 || top.abs() > 0.5,
            "{:?}",
            out.angles_rad
        );
        assert!(touched, "the falling leg reaches the ground");
    }
}

/// `ẋ = f(x)` for `x = [q, q̇]` under the linear model with constant generalised force `tau`.
fn linear_rhs(lin: &LegLinearisation, x: Vector4<f64>, tau: Vector2<f64>) -> Vector4<f64> {
    let q = Vector2::new(x[0], x[1]);
    let a = lin.acceleration(q, tau);
    Vector4::new(x[2], x[3], a[0], a[1])
}

fn rk4(lin: &LegLinearisation, x: Vector4<f64>, tau: Vector2<f64>, dt: f64) -> Vector4<f64> {
    let k1 = linear_rhs(lin, x, tau);
    let k2 = linear_rhs(lin, x + k1 * (dt / 2.0), tau);
    let k3 = linear_rhs(lin, x + k2 * (dt / 2.0), tau);
    let k4 = linear_rhs(lin, x + k3 * dt, tau);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
}

/// Semi-implicit Euler (what one ODE step does): `q̇ += h·q̈(q)`, then `q += h·q̇`.
fn semi_implicit(
    lin: &LegLinearisation,
    x: Vector4<f64>,
    tau: Vector2<f64>,
    h: f64,
) -> Vector4<f64> {
    let a = lin.acceleration(Vector2::new(x[0], x[1]), tau);
    let v = Vector2::new(x[2] + h * a[0], x[3] + h * a[1]);
    Vector4::new(x[0] + h * v[0], x[1] + h * v[1], v[0], v[1])
}

/// Per joint, RMS(ODE − model) / peak |model| over the ticks.
fn relative_rms(ode: &[[f64; 2]], model: &[[f64; 2]]) -> [f64; 2] {
    [0, 1].map(|j| {
        let peak = model.iter().map(|m| m[j].abs()).fold(0.0, f64::max);
        let sq: f64 = ode
            .iter()
            .zip(model)
            .map(|(o, m)| (o[j] - m[j]).powi(2))
            .sum();
        (sq / ode.len() as f64).sqrt() / peak
    })
}

/// One tick of input `first` then `ticks − 1` ticks of nothing, in ODE and in the linear model
/// (RK4 at 0.1 ms, and semi-implicit Euler at ODE's step); returns the angle errors.
fn against_linear_model(
    cfg: impl Fn(&mut LegConfig),
    first: LegTickInput,
    ticks: usize,
) -> ([f64; 2], [f64; 2], f64) {
    against_model(&cfg, &cfg, first, ticks)
}

/// As [`against_linear_model`], with the sim built from `sim_cfg` and the model from
/// `model_cfg` (both on top of [`fine`]).
fn against_model(
    sim_cfg: impl FnOnce(&mut LegConfig),
    model_cfg: impl FnOnce(&mut LegConfig),
    first: LegTickInput,
    ticks: usize,
) -> ([f64; 2], [f64; 2], f64) {
    let mut sim = leg(|c| {
        fine(c);
        sim_cfg(c);
    });
    let lin = leg(|c| {
        fine(c);
        model_cfg(c);
    })
    .linearisation();
    let period = sim.config().common.control_period_s;
    let substeps = sim.config().common.substeps as usize;
    let h = sim.ode_step_s();
    let fine_steps = 100;
    let generalised = |input: &LegTickInput| {
        let joint = input.actuation.map(|a| match a {
            Actuation::Torque { torque_nm } => torque_nm,
            Actuation::Motor { .. } => unreachable!("torque inputs only"),
        });
        Vector2::from(joint)
            + input
                .impulse_link
                .torque_to_joint_forces(input.impulse_torque_nm[1])
    };
    let (mut x_rk, mut x_se) = (Vector4::zeros(), Vector4::zeros());
    let (mut ode, mut rk, mut se) = (Vec::new(), Vec::new(), Vec::new());
    let mut peak = 0.0f64;
    for k in 0..ticks {
        let input = if k == 0 {
            first
        } else {
            LegTickInput::default()
        };
        let tau = generalised(&input);
        let out = sim.tick(&input).unwrap();
        for _ in 0..fine_steps {
            x_rk = rk4(&lin, x_rk, tau, period / fine_steps as f64);
        }
        for _ in 0..substeps {
            x_se = semi_implicit(&lin, x_se, tau, h);
        }
        peak = peak
            .max(out.angles_rad[0].abs())
            .max(out.angles_rad[1].abs());
        ode.push(out.angles_rad);
        rk.push([x_rk[0], x_rk[1]]);
        se.push([x_se[0], x_se[1]]);
    }
    (relative_rms(&ode, &rk), relative_rms(&ode, &se), peak)
}

/// This is what proves M and G: the ODE response to small inputs over 0.3 s at 1 kHz steps
/// follows the linear model per joint, for every input channel (an impulse on either link,
/// either joint torque).
#[test]
fn small_responses_match_the_linear_model() {
    let impulse = |link, t| LegTickInput {
        impulse_torque_nm: [0.0, t, 0.0],
        impulse_link: link,
        ..LegTickInput::default()
    };
    let cases = [
        ("impulse on upper", impulse(Link::Upper, 0.5)),
        ("impulse on lower", impulse(Link::Lower, -1.0)),
        ("ankle torque", torques([0.7, 0.0])),
        ("hip torque", torques([0.0, -0.5])),
    ];
    for (name, input) in cases {
        let (vs_rk4, vs_euler, peak) = against_linear_model(|_| {}, input, 30);
        eprintln!(
            "{name}: peak {peak:.4} rad; RMS/peak vs RK4 [{:.3e}, {:.3e}], vs semi-implicit \
             Euler at h [{:.3e}, {:.3e}]",
            vs_rk4[0], vs_rk4[1], vs_euler[0], vs_euler[1]
        );
        assert!(
            peak > 0.005 && peak < 0.1,
            "{name}: small but visible, got {peak}"
        );
        for j in 0..2 {
            // Continuous model: ODE's first-order integrator at 1 kHz costs ~λ²·h·t/2 ≈ 2 % on
            // the fast unstable mode (λ ≈ 11 /s) by 0.3 s.
            assert!(vs_rk4[j] < 0.03, "{name}: joint {j} vs RK4 {}", vs_rk4[j]);
            // Same integrator as ODE: only the nonlinearity and constraint softness remain.
            assert!(
                vs_euler[j] < 2e-3,
                "{name}: joint {j} vs Euler {}",
                vs_euler[j]
            );
        }
    }
}

/// A non-uniform leg (centres of mass off the middle, inertias given): the ODE bodies put the
/// mass where the geometry says, so the response still follows the model built from it.
#[test]
fn non_uniform_links_match_their_linear_model() {
    let offset = |c: &mut LegConfig| {
        c.geometry.lower.com_m = Some(0.15);
        c.geometry.lower.inertia_kgm2 = Some(0.03);
        c.geometry.upper.length_m = 0.8;
        c.geometry.upper.com_m = Some(0.6);
        c.geometry.upper.inertia_kgm2 = Some(0.5);
    };
    let input = LegTickInput {
        impulse_torque_nm: [0.0, 0.3, 0.0],
        ..LegTickInput::default()
    };
    let (vs_rk4, vs_euler, peak) = against_linear_model(offset, input, 30);
    eprintln!(
        "non-uniform leg, impulse on upper: peak {peak:.4} rad; RMS/peak vs RK4 [{:.3e}, {:.3e}], \
         vs semi-implicit Euler [{:.3e}, {:.3e}]",
        vs_rk4[0], vs_rk4[1], vs_euler[0], vs_euler[1]
    );
    assert!(peak > 0.005 && peak < 0.1, "small but visible, got {peak}");
    for j in 0..2 {
        assert!(vs_rk4[j] < 0.01, "joint {j} vs RK4 {}", vs_rk4[j]);
        assert!(vs_euler[j] < 1e-3, "joint {j} vs Euler {}", vs_euler[j]);
    }
    // Against the model of the same leg with its centres of mass in the middle, the same
    // run is far off: the comparison sees where ODE put the mass.
    let middle = |c: &mut LegConfig| {
        offset(c);
        c.geometry.lower.com_m = None;
        c.geometry.upper.com_m = None;
    };
    let (_, wrong, _) = against_model(offset, middle, input, 30);
    eprintln!(
        "  vs the centred-mass model: [{:.3e}, {:.3e}]",
        wrong[0], wrong[1]
    );
    assert!(wrong[0] > 0.05 && wrong[1] > 0.05, "{wrong:?}");
}

#[test]
fn hip_angle_is_relative_to_the_lower_link() {
    let sim = leg(|c| c.initial_angles_rad = [0.0, 0.3]);
    let s = sim.state();
    assert!(
        s.angles_rad[0].abs() < 1e-12 && (s.angles_rad[1] - 0.3).abs() < 1e-12,
        "{s:?}"
    );

    // Dynamically: the ankle held by its motor, a torque on the hip turns only the upper link.
    let mut sim = leg(fine);
    let lin = sim.linearisation();
    let input = LegTickInput {
        actuation: [
            Actuation::Motor {
                velocity_rad_s: 0.0,
                max_torque_nm: 1e3,
            },
            Actuation::Torque { torque_nm: 2.0 },
        ],
        ..LegTickInput::default()
    };
    let first = sim.tick(&input).unwrap();
    // With q̈₁ = 0 the ankle must supply M₁₂/M₂₂·τ_hip (plus G terms of a still tiny q).
    let m = lin.mass_matrix;
    let expected = m[(0, 1)] / m[(1, 1)] * 2.0;
    eprintln!(
        "ankle motor holding against a 2 N·m hip torque: {:.4} N·m, model {expected:.4}",
        first.applied_torque_nm[0]
    );
    assert!((first.applied_torque_nm[0] - expected).abs() < 0.02 * expected);
    let mut out = first;
    for _ in 0..20 {
        out = sim.tick(&input).unwrap();
        check_angles_against_poses(&sim, &out);
    }
    assert!(
        out.angles_rad[0].abs() < 1e-4,
        "ankle held: {:?}",
        out.angles_rad
    );
    assert!(out.angles_rad[1] > 0.05, "hip turned: {:?}", out.angles_rad);
    let top = sim.body_poses()[1].position;
    let hip_z = sim.config().anchor_height_m + sim.config().geometry.lower.length_m;
    let absolute = top[0].atan2(top[2] - hip_z);
    assert!((absolute - out.angles_rad[1]).abs() < 1e-4);
}

/// The hinge angles equal the links' geometric angles computed from the body positions.
fn check_angles_against_poses(sim: &Leg, out: &LegTickOutput) {
    let cfg = sim.config();
    let poses = sim.body_poses();
    let ankle = [0.0, 0.0, cfg.anchor_height_m];
    let p1 = poses[0].position;
    let q1 = (p1[0] - ankle[0]).atan2(p1[2] - ankle[2]);
    let l1 = cfg.geometry.lower.length_m;
    let hip = [ankle[0] + l1 * q1.sin(), ankle[2] + l1 * q1.cos()];
    let p2 = poses[1].position;
    let phi2 = (p2[0] - hip[0]).atan2(p2[2] - hip[1]);
    assert!((out.angles_rad[0] - q1).abs() < 1e-6, "{out:?} vs {q1}");
    assert!(
        (out.angles_rad[1] - (phi2 - q1)).abs() < 1e-6,
        "{out:?} vs {}",
        phi2 - q1
    );
}

fn scripted_run(sim: &mut Leg) -> Vec<LegTickOutput> {
    (0..120)
        .map(|k| {
            let mut input = torques([0.3 * (k as f64 * 0.1).sin(), -0.2]);
            if k == 5 {
                input.impulse_torque_nm = [0.0, 2.0, 0.0];
            }
            if k >= 60 {
                input.actuation[1] = Actuation::Motor {
                    velocity_rad_s: 0.5,
                    max_torque_nm: 20.0,
                };
            }
            sim.tick(&input).unwrap()
        })
        .collect()
}

fn bits(outs: &[LegTickOutput]) -> Vec<u64> {
    outs.iter()
        .flat_map(|o| {
            [o.angles_rad, o.rates_rad_s, o.applied_torque_nm]
                .into_iter()
                .flatten()
                .chain([o.sim_time_s, o.penetration_m])
                .map(f64::to_bits)
                .chain([o.tick, u64::from(o.contact)])
        })
        .collect()
}

#[test]
fn identical_runs_and_reset_are_bit_identical() {
    let cfg = |c: &mut LegConfig| {
        c.common.substeps = 10;
        c.initial_angles_rad = [0.05, -0.1];
    };
    let (mut a, mut b) = (leg(cfg), leg(cfg));
    let run_a = scripted_run(&mut a);
    let run_b = scripted_run(&mut b);
    assert!(
        run_a.iter().any(|o| o.contact),
        "the scripted run reaches the ground"
    );
    assert_eq!(bits(&run_a), bits(&run_b));
    a.reset();
    assert_eq!(a.state(), leg(cfg).state());
    assert_eq!(bits(&scripted_run(&mut a)), bits(&run_a));
}

/// Computed-torque feedback from the model's own `M` and `G`,
/// `τ = −G q − M(ω² q + 2ζω q̇)`, makes the linearised closed loop `q̈ = −ω² q − 2ζω q̇`: the
/// ODE leg recovers from an impulse on the top link.
#[test]
fn model_based_feedback_holds_the_leg_upright() {
    let mut sim = leg(|c| {
        c.common.control_period_s = 0.01;
        c.common.substeps = 10;
    });
    let lin = sim.linearisation();
    let (w, zeta) = (8.0, 1.0);
    let mut out = sim.state();
    let mut worst = 0.0f64;
    for k in 0..300 {
        let q = Vector2::from(out.angles_rad);
        let qd = Vector2::from(out.rates_rad_s);
        let tau =
            -lin.gravity_stiffness * q - lin.mass_matrix * (q * (w * w) + qd * (2.0 * zeta * w));
        let mut input = torques([tau[0], tau[1]]);
        if k == 10 {
            // 5 N·m for 10 ms: an angular impulse of 0.05 N·m·s on the top link.
            input.impulse_torque_nm = [0.0, 5.0, 0.0];
        }
        out = sim.tick(&input).unwrap();
        worst = worst
            .max(out.angles_rad[0].abs())
            .max(out.angles_rad[1].abs());
        assert!(!out.contact);
    }
    eprintln!(
        "feedback after impulse: worst |q| {worst:.4} rad, final {:?}",
        out.angles_rad
    );
    assert!(worst > 1e-3, "the impulse moved the leg");
    assert!(worst < 0.1);
    assert!(
        out.angles_rad.iter().all(|q| q.abs() < 1e-4),
        "{:?}",
        out.angles_rad
    );
}

#[test]
fn bad_configs_are_refused_with_the_field() {
    let bad = |f: fn(&mut LegConfig)| {
        let mut c = LegConfig::default();
        f(&mut c);
        Leg::new(&c).unwrap_err()
    };
    let e = bad(|c| c.geometry.upper.mass_kg = f64::NAN);
    assert!(
        matches!(e, SimError::LegGeometry(LegGeometryError::NotFinite { .. })),
        "{e}"
    );
    assert!(e.to_string().contains("upper.mass_kg"), "{e}");
    let e = bad(|c| c.geometry.lower.com_m = Some(-0.1));
    assert!(matches!(
        e,
        SimError::LegGeometry(LegGeometryError::ComOutsideLink { .. })
    ));
    let field = |e: SimError| match e {
        SimError::InvalidConfig { field, .. } => field,
        e => panic!("unexpected {e}"),
    };
    assert_eq!(
        field(bad(|c| c.common.initial_angle_rad = 0.1)),
        "leg.common.initial_angle_rad"
    );
    assert_eq!(field(bad(|c| c.common.substeps = 0)), "leg.common.substeps");
    assert_eq!(field(bad(|c| c.gravity_m_s2 = -1.0)), "leg.gravity_m_s2");
    assert_eq!(
        field(bad(|c| c.initial_angles_rad = [f64::INFINITY, 0.0])),
        "leg.initial_angles_rad[0]"
    );
    assert_eq!(
        field(bad(|c| c.initial_angles_rad = [3.0, 0.0])),
        "leg.initial_angles_rad"
    );
    // Below the ground is fine without one.
    let c = LegConfig {
        initial_angles_rad: [3.0, 0.0],
        ground: false,
        ..LegConfig::default()
    };
    assert!(Leg::new(&c).is_ok());
}

#[test]
fn refused_input_leaves_the_state_untouched() {
    let mut sim = leg(|c| c.initial_angles_rad = [0.01, 0.0]);
    sim.tick(&torques([0.0; 2])).unwrap();
    let before = sim.state();
    assert!(sim.tick(&torques([0.0, f64::NAN])).is_err());
    assert_eq!(sim.state(), before);
    let mut twin = leg(|c| c.initial_angles_rad = [0.01, 0.0]);
    twin.tick(&torques([0.0; 2])).unwrap();
    assert_eq!(
        sim.tick(&torques([0.0; 2])).unwrap(),
        twin.tick(&torques([0.0; 2])).unwrap()
    );
}

#[test]
fn config_serde_defaults_and_rejects_unknown_fields() {
    let c: LegConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(c, LegConfig::default());
    let c: LegConfig =
        serde_json::from_str(r#"{"geometry": {"upper": {"length_m": 0.6, "mass_kg": 5, "width_m": 0.04}}, "ground": false}"#)
            .unwrap();
    assert_eq!(c.geometry.upper.mass_kg, 5.0);
    assert!(!c.ground);
    assert!(serde_json::from_str::<LegConfig>(r#"{"knee": 1}"#).is_err());
    let input: LegTickInput = serde_json::from_str(r#"{"impulse_link": "lower"}"#).unwrap();
    assert_eq!(input.impulse_link, Link::Lower);
}
