//! Flags + params YAML → law → answering a state on the wire, without DDS.

use control::law::Law;
use control::ScenarioKind;
use controller_node::adapter::{command_msg, state_from_msg, state_seed, JointNames};
use controller_node::config::{apply_parameter, build_design, Cli, ControllerConfig};
use msgs::{Header, JointState, Time};
use ros2_client::ParameterValue;

/// The state as the node decodes it off the wire.
fn on_the_wire(msg: &JointState) -> msgs::seed::JointStateView {
    let bytes = msgs::cdr::encode(msg).unwrap();
    msgs::seed::decode_seeded(state_seed(Default::default()), &bytes).unwrap()
}

fn yaml(text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "ctrl-pipeline-{}-{}",
        std::process::id(),
        text.len()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("params.yaml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn params_file_then_flags_then_a_state_answered_with_the_same_stamp() {
    let p = yaml("stiff:\n  ros__parameters:\n    k: [500.0, 40.0]\n    target_rad: 0.1\n");
    let cli = Cli {
        law: Some(Law::Gains),
        name: Some("stiff".into()),
        params_file: Some(p),
        ..Cli::default()
    };
    let cfg = ControllerConfig::resolve(&cli).unwrap();
    assert_eq!(cfg.params.k, [500.0, 40.0]);
    let mut law = build_design(cfg.law, &cfg.design()).unwrap();
    let msg = JointState::single(
        Header::new(
            Time {
                sec: 3,
                nanosec: 33_333_333,
            },
            "",
        ),
        "ankle",
        0.2,
        -0.5,
        0.0,
    );
    let mut model = JointNames::fixed(&["ankle"]);
    let state = state_from_msg(&on_the_wire(&msg), &mut model).unwrap();
    let names = model.names().unwrap();
    let cmd = command_msg(
        msg.header.stamp,
        &cfg.name,
        names,
        &law.update_joints(&state).unwrap(),
    );
    assert_eq!(cmd.header.stamp, msg.header.stamp);
    assert_eq!(cmd.header.frame_id, "stiff");
    // u = −K·(x − [target, 0]) = −(500·0.1 + 40·(−0.5)) = −30.
    assert!((cmd.effort[0] + 30.0).abs() < 1e-12, "{:?}", cmd.effort);
}

#[test]
fn malformed_or_unknown_params_are_one_clear_error() {
    for (text, needle) in [
        ("gains: [", "malformed"),
        ("gains:\n  ros__parameters:\n    kk: [1.0, 2.0]\n", "kk"),
        ("gains:\n  ros__parameters:\n    k: [1.0]\n", "k"),
    ] {
        let cli = Cli {
            law: Some(Law::Gains),
            params_file: Some(yaml(text)),
            ..Cli::default()
        };
        let e = ControllerConfig::resolve(&cli).unwrap_err().to_string();
        assert!(e.contains(needle), "{text:?}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

#[test]
fn lqr_retunes_over_parameters_and_refuses_bad_weights() {
    let cfg = ControllerConfig::resolve(&Cli {
        law: Some(Law::Lqr),
        ..Cli::default()
    })
    .unwrap();
    let k0 = build_design(cfg.law, &cfg.design())
        .unwrap()
        .gain()
        .unwrap();
    let p = apply_parameter(
        cfg.law,
        &cfg.design(),
        "q",
        &ParameterValue::DoubleArray(vec![100.0, 0.0, 0.0, 1.0]),
    )
    .unwrap();
    let k1 = build_design(cfg.law, &p).unwrap().gain().unwrap();
    assert!(
        k1[0] > k0[0],
        "heavier θ weight gives a stiffer K: {k0:?} -> {k1:?}"
    );
    let e =
        apply_parameter(cfg.law, &cfg.design(), "r", &ParameterValue::Double(-1.0)).unwrap_err();
    assert!(e.to_string().to_lowercase().contains("r"), "{e}");
}

#[test]
fn a_leg_controller_answers_both_joints_by_name() {
    for law in [Law::Lqr, Law::Gains] {
        let cfg = ControllerConfig::resolve(&Cli {
            law: Some(law),
            scenario: Some(ScenarioKind::Leg),
            ..Cli::default()
        })
        .unwrap();
        let mut c = build_design(cfg.law, &cfg.design()).unwrap();
        let mut model = JointNames::fixed(ScenarioKind::Leg.joint_names());
        let mut msg = JointState::single(
            Header::new(Time { sec: 1, nanosec: 0 }, ""),
            "hip",
            0.0,
            0.0,
            0.0,
        );
        // Names in the other order than the model's: matched by name.
        msg.name = vec!["hip".into(), "ankle".into()];
        msg.position = vec![-0.02, 0.01];
        msg.velocity = vec![0.0, 0.0];
        msg.effort = vec![0.0, 0.0];
        let state = state_from_msg(&on_the_wire(&msg), &mut model).unwrap();
        assert_eq!(state.position_rad.as_slice(), [0.01, -0.02]);
        let cmd = command_msg(
            msg.header.stamp,
            "x",
            model.names().unwrap(),
            &c.update_joints(&state).unwrap(),
        );
        assert_eq!(cmd.name, ["ankle", "hip"]);
        assert_eq!(cmd.effort.len(), 2);
        let k = c.gain_matrix().unwrap();
        let want = -(k[(0, 0)] * 0.01 + k[(0, 1)] * -0.02);
        assert!((cmd.effort[0] - want).abs() < 1e-12, "{law:?}");
    }
    // The leg's k and q have their N-joint shapes.
    let cfg = ControllerConfig::resolve(&Cli {
        law: Some(Law::Gains),
        scenario: Some(ScenarioKind::Leg),
        k: Some("1,2,3,4,5,6,7,8".into()),
        ..Cli::default()
    })
    .unwrap();
    assert_eq!(cfg.leg.unwrap().k[(1, 0)], 5.0);
    let e = ControllerConfig::resolve(&Cli {
        law: Some(Law::Gains),
        scenario: Some(ScenarioKind::Leg),
        k: Some("320,25".into()),
        ..Cli::default()
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("2 joints"), "{e}");
}
