//! Unit tests of `model`, beside it (`model.rs` declares `mod tests;`).

use super::*;

const H: f64 = 1.0 / 30.0;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn normalised_ankle_known_values() {
    let d = Plant::ankle_normalised().discretise(H).unwrap();
    // Closed forms: A_d = [[cosh h, sinh h], [sinh h, cosh h]], B_d = [cosh h − 1, sinh h].
    assert!(close(d.a[(0, 0)], H.cosh(), 1e-15));
    assert!(close(d.a[(0, 1)], H.sinh(), 1e-15));
    assert!(close(d.a[(1, 0)], H.sinh(), 1e-15));
    assert!(close(d.a[(1, 1)], H.cosh(), 1e-15));
    assert!(close(d.b[0], H.cosh() - 1.0, 1e-15));
    assert!(close(d.b[1], H.sinh(), 1e-15));
    // The rounded values the module docs quote.
    assert!(close(d.a[(0, 0)], 1.000556, 5e-7));
    assert!(close(d.a[(0, 1)], 0.033340, 5e-7));
    assert!(close(d.b[0], 0.000556, 5e-7));
    assert!(close(d.b[1], 0.033340, 5e-7));
    // The paper's B_d[0] = 0.005 is off by ~10x: ZOH gives h²/2 to leading order.
    assert!(close(d.b[0], H * H / 2.0, 1e-7));
    assert!((d.b[0] - 0.005).abs() > 0.004);
}

#[test]
fn physical_ankle_known_values() {
    let d = Plant::ankle_physical().discretise(H).unwrap();
    let w = 9.81f64.sqrt();
    assert!(close(d.a[(0, 0)], (w * H).cosh(), 1e-15));
    assert!(close(d.a[(0, 1)], (w * H).sinh() / w, 1e-15));
    assert!(close(d.a[(1, 0)], (w * H).sinh() * w, 1e-14));
    assert!(close(d.b[0], ((w * H).cosh() - 1.0) / 9.81, 1e-15));
    assert!(close(d.a[(0, 0)], 1.00545, 5e-6));
    assert!(close(d.a[(0, 1)], 0.03339, 5e-6));
    assert!(close(d.a[(1, 0)], 0.32759, 5e-6));
    assert!(close(d.a[(1, 1)], 1.00545, 5e-6));
    assert!(close(d.b[0], 0.000556, 5e-7));
    assert!(close(d.b[1], 0.03339, 5e-6));
}

#[test]
fn falling_body_is_exact_double_integrator() {
    let b = -2.5;
    let d = Plant::FallingBody { b }.discretise(H).unwrap();
    assert_eq!(d.a[(1, 0)], 0.0);
    assert!(close(d.a[(0, 0)], 1.0, 1e-15));
    assert!(close(d.a[(0, 1)], H, 1e-15));
    assert!(close(d.b[0], b * H * H / 2.0, 1e-15));
    assert!(close(d.b[1], b * H, 1e-15));
}

#[test]
fn scaled_ankle_mass_and_length() {
    let (m, l, g) = (2.0, 0.5, 9.81);
    let p = Plant::Ankle {
        mass_kg: m,
        length_m: l,
        gravity_m_s2: g,
    };
    let c = p.continuous();
    assert_eq!(c.a[(1, 0)], g / l);
    assert_eq!(c.b[1], 1.0 / (m * l * l));
}

#[test]
fn validation_and_zoh_errors() {
    assert!(Plant::Ankle {
        mass_kg: 0.0,
        length_m: 1.0,
        gravity_m_s2: 9.81
    }
    .validate()
    .is_err());
    assert!(Plant::FallingBody { b: f64::NAN }.validate().is_err());
    let p = Plant::default();
    assert!(matches!(
        p.discretise(-1.0),
        Err(ModelError::InvalidParameter {
            field: "period_s",
            ..
        })
    ));
    assert!(p.discretise(f64::NAN).is_err());
    let a = DMatrix::<f64>::zeros(2, 2);
    assert!(matches!(
        zoh(&a, &DMatrix::zeros(3, 1), 0.1),
        Err(ModelError::Dimension(_))
    ));
}

#[test]
fn scenario_kind_names_round_trip() {
    for k in ScenarioKind::ALL {
        assert_eq!(k.to_string().parse::<ScenarioKind>().unwrap(), k);
        if let Some(p) = Plant::default_for(k) {
            assert_eq!(p.kind(), k);
            assert_eq!(k.joints(), 1);
        }
        let json = serde_json::to_string(&k).unwrap();
        assert_eq!(json, format!("\"{k}\""));
        use clap::ValueEnum;
        assert_eq!(ScenarioKind::from_str(k.name(), false).unwrap(), k);
    }
    assert_eq!(Plant::default_for(ScenarioKind::Leg), None);
    assert_eq!(ScenarioKind::Leg.joint_names(), ["ankle", "hip"]);
    let e = "hip".parse::<ScenarioKind>().unwrap_err();
    assert!(e.to_string().contains("'hip'"), "{e}");
}

#[test]
fn serde_defaults() {
    let p: Plant = serde_json::from_str(r#"{"kind":"ankle"}"#).unwrap();
    assert_eq!(p, Plant::ankle_physical());
    let p: Plant = serde_json::from_str(r#"{"kind":"falling_body","b":3.0}"#).unwrap();
    assert_eq!(p, Plant::FallingBody { b: 3.0 });
    let s = serde_json::to_string(&Plant::default()).unwrap();
    assert_eq!(serde_json::from_str::<Plant>(&s).unwrap(), Plant::default());
}

#[test]
fn ode_map_one_substep_is_semi_implicit_euler() {
    for plant in [Plant::ankle_physical(), Plant::FallingBody { b: -2.5 }] {
        let c = plant.mechanical();
        let (w2, b) = (c.stiffness[(0, 0)], c.input[(0, 0)]);
        let d = plant.discretise_with(H, DesignModel::Ode, 1).unwrap();
        // The README's input vector of one ODE step per tick: [h²b, hb].
        assert_eq!(d.b[0], H * H * b);
        assert_eq!(d.b[1], H * b);
        assert_eq!(d.a[(0, 0)], 1.0 + H * H * w2);
        assert_eq!(d.a[(0, 1)], H);
        assert_eq!(d.a[(1, 0)], H * w2);
        assert_eq!(d.a[(1, 1)], 1.0);
        // ZOH's first entry is about half of it.
        let z = plant.discretise(H).unwrap();
        assert!((z.b[0] / d.b[0] - 0.5).abs() < 1e-2);
    }
}

#[test]
fn ode_map_substeps_compose_and_converge_to_zoh() {
    let p = Plant::ankle_physical();
    let one = p.discretise_with(H / 3.0, DesignModel::Ode, 1).unwrap();
    let three = p.discretise_with(H, DesignModel::Ode, 3).unwrap();
    // Three steps of h/3 = the one-step map applied three times.
    let a3 = one.a * one.a * one.a;
    let b3 = one.a * one.a * one.b + one.a * one.b + one.b;
    assert!((three.a - a3).amax() < 1e-15 && (three.b - b3).amax() < 1e-17);
    let zoh = p.discretise(H).unwrap();
    let fine = p.discretise_with(H, DesignModel::Ode, 10_000).unwrap();
    assert!(
        (fine.a - zoh.a).amax() < 1e-5,
        "{}",
        (fine.a - zoh.a).amax()
    );
    assert!((fine.b - zoh.b).amax() < 1e-6);
    assert!(matches!(
        p.discretise_with(H, DesignModel::Ode, 0),
        Err(ModelError::InvalidParameter {
            field: "substeps",
            ..
        })
    ));
    let not_mech = DMatrix::from_element(2, 2, 1.0);
    assert!(matches!(
        semi_implicit_euler(&not_mech, &DMatrix::zeros(2, 1), H, 1),
        Err(ModelError::Dimension(_))
    ));
}

#[test]
fn design_model_names_round_trip() {
    for k in DesignModel::ALL {
        assert_eq!(k.to_string().parse::<DesignModel>().unwrap(), k);
        assert_eq!(serde_json::to_string(&k).unwrap(), format!("\"{k}\""));
        use clap::ValueEnum;
        assert_eq!(DesignModel::from_str(k.name(), false).unwrap(), k);
    }
    assert_eq!(DesignModel::default(), DesignModel::Zoh);
    let e = "rk4".parse::<DesignModel>().unwrap_err();
    assert!(e.to_string().contains("'rk4'"), "{e}");
}

/// The one-joint plants through the N-joint code give the numbers of the direct 2×2
/// formulas: `A = [[0, 1], [a, 0]]`, `B = [0, b]` and the ZOH of exactly those matrices.
#[test]
fn one_joint_plants_are_the_n1_case_exactly() {
    let plants = [
        Plant::ankle_physical(),
        Plant::ankle_normalised(),
        Plant::Ankle {
            mass_kg: 2.0,
            length_m: 0.5,
            gravity_m_s2: 9.81,
        },
        Plant::FallingBody { b: -2.5 },
        Plant::FallingBody { b: 3.0 },
    ];
    for p in plants {
        let (a21, b2) = match p {
            Plant::Ankle {
                mass_kg,
                length_m,
                gravity_m_s2,
            } => (
                gravity_m_s2 / length_m,
                1.0 / (mass_kg * length_m * length_m),
            ),
            Plant::FallingBody { b } => (0.0, b),
        };
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, a21, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, b2]);
        let c = p.continuous();
        assert_eq!(c.a, Matrix2::from_iterator(a.iter().copied()));
        assert_eq!(c.b, Vector2::new(0.0, b2));
        for h in [H, 0.01, 0.1] {
            let (ad, bd) = zoh(&a, &b, h).unwrap();
            let d = p.discretise(h).unwrap();
            assert_eq!(d.a_dyn(), ad, "{p:?} h={h}");
            assert_eq!(d.b_dyn(), bd, "{p:?} h={h}");
        }
    }
}
