//! Flags + params YAML → law → answering a state on the wire, without DDS.

use control::law::{build, Law};
use controller_node::adapter::{command_msg, state_from_msg};
use controller_node::config::{apply_parameter, Cli, ControllerConfig};
use msgs::{Header, JointState, Time};
use ros2_client::ParameterValue;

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
    let mut law = build(cfg.law, &cfg.params).unwrap();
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
    let state = state_from_msg(&msg, Some("ankle")).unwrap();
    let cmd = command_msg(&msg, &cfg.name, law.update(&state).unwrap());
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
    let k0 = build(cfg.law, &cfg.params).unwrap().gain().unwrap();
    let p = apply_parameter(
        cfg.law,
        &cfg.params,
        "q",
        &ParameterValue::DoubleArray(vec![100.0, 0.0, 0.0, 1.0]),
    )
    .unwrap();
    let k1 = build(cfg.law, &p).unwrap().gain().unwrap();
    assert!(
        k1[0] > k0[0],
        "heavier θ weight gives a stiffer K: {k0:?} -> {k1:?}"
    );
    let e = apply_parameter(cfg.law, &cfg.params, "r", &ParameterValue::Double(-1.0)).unwrap_err();
    assert!(e.to_string().to_lowercase().contains("r"), "{e}");
}
