//! Physics tests of the two scenarios (numbers printed with `--nocapture`).
#![allow(clippy::field_reassign_with_default)] // nested configs read better edited in place

use std::f64::consts::PI;

use sim_core::{
    Actuation, AnkleConfig, AnkleJoint, FallingBodyConfig, Plant, Scenario, ScenarioConfig,
    TickInput, TickOutput,
};

fn torque(t: f64) -> TickInput {
    TickInput {
        actuation: Actuation::Torque { torque_nm: t },
        impulse_torque_nm: [0.0; 3],
    }
}

fn ankle(f: impl FnOnce(&mut AnkleConfig)) -> Scenario {
    let mut a = AnkleConfig::default();
    f(&mut a);
    Scenario::new(&ScenarioConfig::Ankle(a)).expect("valid config")
}

/// Period from upward zero crossings of `x(t)` (linear interpolation between samples).
fn period(samples: &[(f64, f64)]) -> f64 {
    let mut crossings = Vec::new();
    for w in samples.windows(2) {
        let ((t0, x0), (t1, x1)) = (w[0], w[1]);
        if x0 < 0.0 && x1 >= 0.0 {
            crossings.push(t0 + (t1 - t0) * (-x0) / (x1 - x0));
        }
    }
    assert!(crossings.len() >= 3, "too few oscillations: {crossings:?}");
    (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
}

fn hanging_period(joint: AnkleJoint) -> f64 {
    // Hanging (θ = π + 0.05), no ground, 30 Hz control with 33 substeps → 990 Hz ODE steps.
    let mut sim = ankle(|a| {
        a.ground = false;
        a.joint = joint;
        a.common.control_period_s = 0.001;
        a.common.substeps = 1;
        a.common.initial_angle_rad = PI + 0.05;
    });
    let mut samples = vec![(0.0, sim.state().theta_rad - PI)];
    for _ in 0..10_000 {
        let o = sim.tick(&torque(0.0)).unwrap();
        samples.push((o.sim_time_s, o.theta_rad - PI));
    }
    period(&samples)
}

#[test]
fn hanging_pendulum_period_matches_theory() {
    let expected = 2.0 * PI * (1.0f64 / 9.81).sqrt();
    for joint in [AnkleJoint::Hinge, AnkleJoint::Ball] {
        let p = hanging_period(joint);
        let err = (p - expected) / expected;
        eprintln!("hanging pendulum ({joint:?}, 1 kHz): period {p:.5} s, theory {expected:.5} s, error {:.4} %", err * 100.0);
        assert!(err.abs() < 0.005, "{joint:?}: period {p} vs {expected}");
    }
}

/// Open loop from the upright with a small impulse; returns (trace, first contact index).
fn open_loop_fall(substeps: u32, period_s: f64, seconds: f64) -> (Vec<TickOutput>, usize) {
    let mut sim = ankle(|a| {
        a.common.substeps = substeps;
        a.common.control_period_s = period_s;
    });
    let ticks = (seconds / period_s).round() as usize;
    let mut out = Vec::with_capacity(ticks);
    for i in 0..ticks {
        let mut input = torque(0.0);
        if i == 0 {
            // 1 N·m about +y for the first tick (the paper's destabilising impulse).
            input.impulse_torque_nm = [0.0, 1.0 / (30.0 * period_s), 0.0];
        }
        out.push(sim.tick(&input).unwrap());
    }
    let first = out
        .iter()
        .position(|o| o.contact)
        .expect("never touched ground");
    (out, first)
}

#[test]
fn inverted_open_loop_falls_and_rests_on_ground() {
    for (substeps, period_s, label) in [
        (1, 1.0 / 30.0, "30 Hz, 1 step"),
        (33, 1.0 / 30.0, "30 Hz × 33 substeps"),
    ] {
        let (trace, first) = open_loop_fall(substeps, period_s, 8.0);
        // Monotonic growth until the first contact.
        for w in trace[..first].windows(2) {
            assert!(
                w[1].theta_rad > w[0].theta_rad,
                "{label}: not monotonic: {w:?}"
            );
        }
        let hit = trace[first];
        // Sphere (r = 0.05) touches z = 0 with the anchor at 0.1: cos θ = −0.05 → θ ≈ 1.621.
        let touch = (-0.05f64).acos();
        assert!(
            (hit.theta_rad - touch).abs() < 0.1,
            "{label}: first contact at {}",
            hit.theta_rad
        );
        assert!((hit.theta_rad - PI / 2.0).abs() < 0.15);
        let max_pen = trace.iter().map(|o| o.penetration_m).fold(0.0, f64::max);
        let last = trace.last().unwrap();
        eprintln!(
            "open-loop fall ({label}): first contact t = {:.3} s θ = {:.4} rad; max penetration {:.4} mm; rest θ = {:.4} rad, θ̇ = {:.2e}, penetration {:.4} mm",
            hit.sim_time_s, hit.theta_rad, max_pen * 1e3, last.theta_rad, last.omega_rad_s, last.penetration_m * 1e3
        );
        // At rest on the ground.
        for o in &trace[trace.len() - 30..] {
            assert!(o.contact, "{label}: left the ground at {o:?}");
            assert!(o.omega_rad_s.abs() < 1e-2, "{label}: still moving {o:?}");
            assert!(
                (o.theta_rad - touch).abs() < 0.05,
                "{label}: rest angle {o:?}"
            );
        }
    }
}

#[test]
fn falling_body_is_a_double_integrator() {
    let mut f = FallingBodyConfig::default();
    f.common.substeps = 33;
    let mut sim = Scenario::new(&ScenarioConfig::FallingBody(f)).unwrap();
    let Plant::FallingBody { b } = sim.plant() else {
        panic!("wrong plant")
    };
    let tau = 0.1;
    let mut last = sim.state();
    let mut worst: f64 = 0.0;
    for _ in 0..30 {
        last = sim.tick(&torque(tau)).unwrap();
        let l = sim.angular_momentum_world();
        let n = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
        worst = worst.max(n);
    }
    // Each body alone carries ~ q̇ (I₂ + μd²) ≈ 0.3 kg·m²/s at the end; the pair must carry 0.
    eprintln!("falling body: largest |L| of the pair over 1 s = {worst:.2e} kg·m²/s");
    assert!(worst < 1e-7, "angular momentum not conserved: {worst}");
    let t = last.sim_time_s;
    assert!((t - 1.0).abs() < 1e-12);
    let expected = b * tau * t;
    let err = (last.omega_rad_s - expected) / expected;
    eprintln!(
        "falling body: b = {b:.5}, q̇(1 s) = {:.6} vs b·τ·t = {expected:.6} (error {:.2e}), q = {:.6} vs {:.6}",
        last.omega_rad_s,
        err,
        last.theta_rad,
        0.5 * expected * t
    );
    assert!(err.abs() < 1e-3);
    assert!((last.applied_torque_nm - tau).abs() < 1e-15);
    assert!((last.theta_rad - 0.5 * expected * t).abs() / (0.5 * expected * t) < 0.01);
}

/// Servo with the joint motor, v = s (q_d − q), one ODE step per tick (dt = 1/30 s): the
/// discrete loop is e⁺ = (1 − s·dt) e. Returns e₆ / e₀. Small angles keep ODE's linear position
/// update (the sphere moves along the tangent) from distorting the map.
fn servo_error_ratio(s_dt: f64, on_falling_body: bool) -> f64 {
    let dt = 1.0 / 30.0;
    let s = s_dt / dt;
    let mut sim = if on_falling_body {
        Scenario::new(&ScenarioConfig::FallingBody(FallingBodyConfig::default())).unwrap()
    } else {
        ankle(|a| a.ground = false)
    };
    let qd = 0.001;
    let e0 = qd - sim.state().theta_rad;
    let mut last = e0;
    for _ in 0..6 {
        let e = qd - sim.state().theta_rad;
        let v = s * e;
        let o = sim
            .tick(&TickInput {
                actuation: Actuation::Motor {
                    velocity_rad_s: v,
                    max_torque_nm: 1e5,
                },
                impulse_torque_nm: [0.0; 3],
            })
            .unwrap();
        last = qd - o.theta_rad;
        // The motor reaches its target velocity within the step and reports a torque.
        assert!(
            (o.omega_rad_s - v).abs() < 3e-2 * v.abs() + 1e-6,
            "{o:?} vs target {v}"
        );
        assert!(o.applied_torque_nm != 0.0);
    }
    last / e0
}

#[test]
fn motor_servo_converges_below_s_dt_2_and_diverges_above() {
    for body in [false, true] {
        for s_dt in [0.5, 1.0, 1.5, 1.9, 2.1, 2.5, 3.0] {
            let ratio = servo_error_ratio(s_dt, body);
            let theory = (1.0f64 - s_dt).powi(6);
            eprintln!("servo (falling body: {body}) s·dt = {s_dt}: e6/e0 = {ratio:.5} (theory {theory:.5})");
            assert!(
                (ratio - theory).abs() < 0.01 * theory.abs().max(1.0),
                "s·dt = {s_dt}: {ratio} vs {theory}"
            );
            if s_dt < 2.0 {
                assert!(ratio.abs() < 1.0, "s·dt = {s_dt} should converge: {ratio}");
            } else {
                assert!(ratio.abs() > 1.0, "s·dt = {s_dt} should diverge: {ratio}");
            }
        }
    }
}

#[test]
fn motor_reports_the_torque_it_exerted() {
    // Hanging at rest horizontally is not an equilibrium: holding θ = π/2 (rod horizontal, no
    // ground) with a zero-velocity motor needs m g l = 9.81 N·m.
    let mut sim = ankle(|a| {
        a.ground = false;
        a.common.initial_angle_rad = PI / 2.0;
        a.common.substeps = 10;
    });
    let hold = TickInput {
        actuation: Actuation::Motor {
            velocity_rad_s: 0.0,
            max_torque_nm: 100.0,
        },
        impulse_torque_nm: [0.0; 3],
    };
    let mut o = sim.state();
    for _ in 0..30 {
        o = sim.tick(&hold).unwrap();
    }
    eprintln!(
        "motor holding the horizontal pendulum: {:.5} N·m (m g l = 9.81)",
        o.applied_torque_nm
    );
    // Gravity pulls θ towards π (positive torque direction), so the motor pushes negative.
    assert!((o.applied_torque_nm + 9.81).abs() < 0.01 * 9.81, "{o:?}");
    // A saturated motor exerts exactly its limit.
    let weak = TickInput {
        actuation: Actuation::Motor {
            velocity_rad_s: 0.0,
            max_torque_nm: 2.0,
        },
        impulse_torque_nm: [0.0; 3],
    };
    let o = sim.tick(&weak).unwrap();
    assert!((o.applied_torque_nm + 2.0).abs() < 1e-6, "{o:?}");
}

#[test]
fn ball_joint_ankle_falls_in_plane_like_the_hinge() {
    let run = |joint| {
        let mut sim = ankle(|a| {
            a.joint = joint;
            a.common.substeps = 10;
        });
        let mut input = torque(0.0);
        input.impulse_torque_nm = [0.0, 1.0, 0.0];
        sim.tick(&input).unwrap();
        let mut o = sim.state();
        for _ in 0..20 {
            o = sim.tick(&torque(0.0)).unwrap();
        }
        o
    };
    let h = run(AnkleJoint::Hinge);
    let b = run(AnkleJoint::Ball);
    assert!(h.theta_rad > 0.0 && b.theta_rad > 0.0);
    assert!((h.theta_rad - b.theta_rad).abs() < 1e-6, "{h:?} vs {b:?}");
}

#[test]
fn positive_torque_increases_theta() {
    for cfg in [
        ScenarioConfig::Ankle(AnkleConfig::default()),
        ScenarioConfig::FallingBody(FallingBodyConfig::default()),
    ] {
        let mut sim = Scenario::new(&cfg).unwrap();
        let o = sim.tick(&torque(0.5)).unwrap();
        assert!(o.theta_rad > 0.0 && o.omega_rad_s > 0.0, "{cfg:?}: {o:?}");
        assert_eq!(sim.joint_axis_world(), [0.0, 1.0, 0.0]);
    }
}
