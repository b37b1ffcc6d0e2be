//! Unit tests of `theory`, beside it (`theory.rs` declares `mod tests;`).

use super::*;
use crate::law::PAPER_K;
use crate::model::DesignModel;

fn gains(plant: Plant, delay: usize) -> Prediction {
    predict(&PredictionSpec {
        law: Law::Gains,
        params: LawParams {
            plant,
            k: PAPER_K,
            ..Default::default()
        },
        impulse_nm: 0.1,
        seconds: 3.0,
        delay_ticks: delay,
        theta0_rad: 0.0,
    })
    .unwrap()
}

#[test]
fn paper_gain_stable_without_delay_unstable_with_one_tick() {
    let p0 = gains(Plant::ankle_physical(), 0);
    assert!(
        (p0.spectral_radius - 0.585_739_93).abs() < 1e-7,
        "{}",
        p0.spectral_radius
    );
    assert!(p0.stable);
    assert_eq!(p0.poles.len(), 2);
    let p1 = gains(Plant::ankle_physical(), 1);
    assert!(
        (p1.spectral_radius - 1.104_491_07).abs() < 1e-7,
        "{}",
        p1.spectral_radius
    );
    assert!(!p1.stable);
    assert_eq!(p1.poles.len(), 3);
    // The rounded figures the README quotes.
    assert!((p0.spectral_radius - 0.586).abs() < 5e-4);
    assert!((p1.spectral_radius - 1.10).abs() < 5e-3);
    // Normalised ankle.
    let n0 = gains(Plant::ankle_normalised(), 0);
    let n1 = gains(Plant::ankle_normalised(), 1);
    assert!((n0.spectral_radius - 0.586_776_43).abs() < 1e-7);
    assert!((n1.spectral_radius - 1.108_067_34).abs() < 1e-7);
    // The response decays without delay and grows with it.
    let tail = |p: &Prediction| {
        p.samples[80..]
            .iter()
            .map(|s| s.theta_rad.abs())
            .fold(0.0, f64::max)
    };
    let peak = |p: &Prediction| {
        p.samples
            .iter()
            .map(|s| s.theta_rad.abs())
            .fold(0.0, f64::max)
    };
    assert!(tail(&p0) < 1e-12 * peak(&p0).max(1e-300) + 1e-15);
    assert!(tail(&p1) > 100.0 * p1.samples[1].theta_rad.abs());
}

#[test]
fn impulse_tick_matches_state_space_by_hand() {
    let pr = predict(&PredictionSpec {
        law: Law::OpenLoop,
        params: LawParams::default(),
        impulse_nm: 1.0,
        seconds: 1.0,
        ..Default::default()
    })
    .unwrap();
    assert_eq!(pr.samples.len(), 31);
    assert_eq!(pr.samples[0].theta_rad, 0.0);
    assert_eq!(pr.samples[0].impulse_nm, 1.0);
    assert_eq!(pr.samples[1].impulse_nm, 0.0);
    assert!((pr.samples[1].theta_rad - pr.b_d[0]).abs() < 1e-18);
    assert!((pr.samples[1].velocity_rad_s - pr.b_d[1]).abs() < 1e-18);
    // x[2] = A_d x[1]
    let a = pr.a_d;
    let s1 = pr.samples[1];
    let th2 = a[0][0] * s1.theta_rad + a[0][1] * s1.velocity_rad_s;
    assert!((pr.samples[2].theta_rad - th2).abs() < 1e-18);
    assert!(!pr.stable);
    assert!((pr.samples[30].t_s - 1.0).abs() < 1e-12);
}

#[test]
fn lqr_prediction_matches_closed_loop_matrix() {
    let params = LawParams {
        plant: Plant::ankle_normalised(),
        ..Default::default()
    };
    let pr = predict(&PredictionSpec {
        law: Law::Lqr,
        params,
        impulse_nm: 0.1,
        seconds: 2.0,
        ..Default::default()
    })
    .unwrap();
    let k = pr.k.unwrap();
    assert!((k[0] - 2.36336).abs() < 5e-6);
    for z in &pr.poles {
        assert!((z.abs - 0.964_040_04).abs() < 1e-8);
    }
    for w in pr.samples.windows(2) {
        let (s, t) = (w[0], w[1]);
        let u = -(k[0] * s.theta_rad + k[1] * s.velocity_rad_s);
        assert!((s.torque_nm.unwrap() - u).abs() < 1e-15);
        let want = pr.a_d[0][0] * s.theta_rad
            + pr.a_d[0][1] * s.velocity_rad_s
            + pr.b_d[0] * (u + s.impulse_nm);
        assert!((t.theta_rad - want).abs() < 1e-15);
    }
}

#[test]
fn delayed_prediction_uses_old_state_and_zero_first_command() {
    let pr = gains(Plant::ankle_physical(), 1);
    assert_eq!(pr.samples[0].torque_nm, Some(0.0));
    let s1 = pr.samples[1];
    let s2 = pr.samples[2];
    let u2 = -(320.0 * s1.theta_rad + 25.0 * s1.velocity_rad_s);
    assert!((s2.torque_nm.unwrap() - u2).abs() < 1e-12);
}

#[test]
fn servo_prediction_and_pole() {
    let h = 1.0 / 30.0;
    for (s, stable) in [(10.0, true), (59.0, true), (61.0, false)] {
        let pr = predict(&PredictionSpec {
            law: Law::Servo,
            params: LawParams {
                s_per_s: s,
                allow_unstable: true,
                ..Default::default()
            },
            theta0_rad: 0.1,
            impulse_nm: 0.0,
            seconds: 2.0,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(pr.stable, stable, "s = {s}");
        assert!((pr.poles[0].re - (1.0 - s * h)).abs() < 1e-12);
        let s2 = pr.samples[2].theta_rad;
        assert!((s2 - 0.1 * (1.0 - s * h).powi(2)).abs() < 1e-12);
        assert_eq!(pr.samples[0].torque_nm, None);
    }
}

#[test]
fn torque_limit_is_honoured_in_prediction() {
    let pr = predict(&PredictionSpec {
        law: Law::Gains,
        params: LawParams {
            torque_limit_nm: Some(0.5),
            ..Default::default()
        },
        theta0_rad: 0.05,
        impulse_nm: 0.0,
        ..Default::default()
    })
    .unwrap();
    assert!(pr.samples.iter().all(|s| s.torque_nm.unwrap().abs() <= 0.5));
    assert_eq!(pr.samples[0].torque_nm, Some(-0.5));
}

#[test]
fn bad_spec_is_rejected() {
    for spec in [
        PredictionSpec {
            impulse_nm: f64::NAN,
            ..Default::default()
        },
        PredictionSpec {
            seconds: -1.0,
            ..Default::default()
        },
        PredictionSpec {
            delay_ticks: 1000,
            ..Default::default()
        },
        PredictionSpec {
            seconds: 1e12,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            predict(&spec),
            Err(ControlError::InvalidParameter { .. })
        ));
    }
}

fn two_link_params() -> JointsParams {
    let m = DMatrix::from_row_slice(2, 2, &[3.2, 1.1, 1.1, 0.6]);
    let g = DMatrix::from_row_slice(2, 2, &[25.0, 6.0, 6.0, 6.0]);
    let plant = crate::mechanical::Mechanical::from_mass("two_link", &m, &g, None).unwrap();
    JointsParams::defaults_for(plant)
}

#[test]
fn two_joint_prediction_is_the_state_space_recursion() {
    for (design, substeps) in [
        (DesignModel::Zoh, 1),
        (DesignModel::Ode, 1),
        (DesignModel::Ode, 33),
    ] {
        let params = JointsParams {
            design_model: design,
            design_substeps: substeps,
            ..two_link_params()
        };
        let pr = predict_joints(&JointsPredictionSpec {
            law: Law::Lqr,
            params: params.clone(),
            impulse_nm: Joints::new(&[0.0, 0.2]).unwrap(),
            seconds: 2.0,
            delay_ticks: 0,
            theta0_rad: Joints::new(&[0.01, 0.0]).unwrap(),
        })
        .unwrap();
        assert_eq!(
            (pr.joints, pr.design_model, pr.design_substeps),
            (2, design, substeps)
        );
        let d = params
            .plant
            .discretise(params.period_s, design, substeps)
            .unwrap();
        let a = DMatrix::from_fn(4, 4, |i, j| pr.a_d[i][j]);
        let b = DMatrix::from_fn(4, 2, |i, j| pr.b_d[i][j]);
        assert_eq!((&a, &b), (&d.a, &d.b));
        let k = DMatrix::from_fn(2, 4, |i, j| pr.k.as_ref().unwrap()[i][j]);
        assert!(pr.stable && pr.poles.len() == 4);
        let rho = crate::lqr::spectral_radius(&(&a - &b * &k));
        assert!((pr.spectral_radius - rho).abs() < 1e-12);
        let mut x = nalgebra::DVector::from_column_slice(&[0.01, 0.0, 0.0, 0.0]);
        for s in &pr.samples {
            let got = [
                s.position_rad[0],
                s.position_rad[1],
                s.velocity_rad_s[0],
                s.velocity_rad_s[1],
            ];
            for i in 0..4 {
                assert!((got[i] - x[i]).abs() < 1e-13, "tick {} state {i}", s.tick);
            }
            let u = -(&k * &x);
            let t = s.torque_nm.unwrap();
            assert!((t[0] - u[0]).abs() < 1e-12 && (t[1] - u[1]).abs() < 1e-12);
            let imp = nalgebra::DVector::from_column_slice(s.impulse_nm.as_slice());
            x = &a * &x + &b * (u + imp);
        }
        // The impulse is recovered: both angles back near zero at the end.
        let last = pr.samples.last().unwrap();
        assert!(last.position_rad.as_slice().iter().all(|q| q.abs() < 0.01));
    }
}

#[test]
fn delay_poles_have_one_input_vector_per_tick() {
    let params = JointsParams {
        k: DMatrix::from_row_slice(2, 4, &[400.0, 100.0, 80.0, 20.0, 50.0, 120.0, 10.0, 25.0]),
        ..two_link_params()
    };
    for d in [0, 1, 2] {
        let pr = predict_joints(&JointsPredictionSpec {
            law: Law::Gains,
            params: params.clone(),
            impulse_nm: Joints::new(&[0.0, 0.1]).unwrap(),
            seconds: 0.5,
            delay_ticks: d,
            theta0_rad: Joints::filled(2, 0.0).unwrap(),
        })
        .unwrap();
        assert_eq!(pr.poles.len(), 4 + 2 * d);
        // No command before tick d.
        for s in &pr.samples[..d] {
            assert_eq!(s.torque_nm, Some(Joints::filled(2, 0.0).unwrap()));
        }
    }
    // The servo's poles: 1 − sᵢh per joint.
    let pr = predict_joints(&JointsPredictionSpec {
        law: Law::Servo,
        params: JointsParams {
            s_per_s: Joints::new(&[10.0, 20.0]).unwrap(),
            ..two_link_params()
        },
        impulse_nm: Joints::filled(2, 0.0).unwrap(),
        seconds: 0.2,
        delay_ticks: 0,
        theta0_rad: Joints::new(&[0.1, -0.1]).unwrap(),
    })
    .unwrap();
    let mut re: Vec<f64> = pr.poles.iter().map(|z| z.re).collect();
    re.sort_by(f64::total_cmp);
    let h = 1.0 / 30.0;
    assert!((re[0] - (1.0 - 20.0 * h)).abs() < 1e-12 && (re[1] - (1.0 - 10.0 * h)).abs() < 1e-12);
}

#[test]
fn joint_count_of_the_spec_is_checked() {
    let spec = JointsPredictionSpec {
        law: Law::OpenLoop,
        params: two_link_params(),
        impulse_nm: Joints::one(1.0),
        seconds: 0.1,
        delay_ticks: 0,
        theta0_rad: Joints::filled(2, 0.0).unwrap(),
    };
    assert!(matches!(
        predict_joints(&spec),
        Err(ControlError::Joints(_))
    ));
}

/// The one-joint prediction is the `N = 1` prediction, and an `ode` design changes both the gain
/// and the model the prediction steps.
#[test]
fn ode_design_model_in_the_one_joint_prediction() {
    let spec = |design_model| PredictionSpec {
        law: Law::Lqr,
        params: LawParams {
            design_model,
            ..Default::default()
        },
        impulse_nm: 0.1,
        seconds: 1.0,
        ..Default::default()
    };
    let z = predict(&spec(DesignModel::Zoh)).unwrap();
    let o = predict(&spec(DesignModel::Ode)).unwrap();
    let h = 1.0 / 30.0;
    assert_eq!(o.b_d, [h * h, h]);
    assert!((z.b_d[0] - h * h / 2.0).abs() < 1e-5);
    assert_ne!(z.k, o.k);
    assert_eq!(
        o.samples[1].theta_rad,
        o.b_d[0] * (o.samples[0].torque_nm.unwrap() + 0.1)
    );
    let json = serde_json::to_value(&o).unwrap();
    assert_eq!(json["design_model"], "ode");
    assert_eq!(json["design_substeps"], 1);
    let json = serde_json::to_value(&z).unwrap();
    assert!(json.get("design_model").is_none());
}
