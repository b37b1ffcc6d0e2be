//! Unit tests of the configuration: defaults, precedence, the table's rules at start-up, params files.

use super::*;
use msgs::params::parse_params_yaml;

fn with_file(yaml: &str, tag: &str) -> Result<SimConfig, ConfigError> {
    let dir = std::env::temp_dir().join(format!("simcfg-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("p.yaml");
    std::fs::write(&p, yaml).unwrap();
    let r = SimConfig::resolve(&Cli {
        params_file: Some(p),
        ..Cli::default()
    });
    std::fs::remove_dir_all(dir).ok();
    r
}

#[test]
fn command_timeout_ticks_has_the_run_time_rule_at_start_up() {
    for bad in [0u32, 1_000_001, u32::MAX] {
        let e = SimConfig::resolve(&Cli {
            command_timeout_ticks: Some(bad),
            ..Cli::default()
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("command_timeout_ticks") && e.contains("1..=1000000"),
            "{e}"
        );
    }
    let e = with_file(
        "sim:\n  ros__parameters:\n    command_timeout_ticks: 4294967296\n",
        "ctt",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("command_timeout_ticks"), "{e}");
}

#[test]
fn a_dump_of_the_declared_parameters_is_accepted() {
    for scenario in ["ankle", "falling_body", "leg"] {
        let kind = ScenarioKind::parse(scenario).unwrap();
        let c = SimConfig::resolve(&Cli {
            scenario: Some(kind),
            ..Cli::default()
        })
        .unwrap();
        let sim = sim_core::Sim::new(&c.scenario).unwrap();
        let plant = sim.as_single().map(|s| s.plant());
        let mut yaml = String::from("/sim:\n  ros__parameters:\n    use_sim_time: false\n");
        for (spec, v) in c.declared_values(plant) {
            let v = match v {
                ParameterValue::Double(d) => format!("{d:?}"),
                ParameterValue::Integer(i) => i.to_string(),
                ParameterValue::String(s) => format!("'{s}'"),
                other => panic!("{other:?}"),
            };
            yaml.push_str(&format!("    {}: {v}\n", spec.name));
        }
        let back = with_file(&yaml, scenario).unwrap_or_else(|e| panic!("{yaml}\n{e}"));
        assert_eq!(back.rate_hz, c.rate_hz);
        assert_eq!(back.scenario_kind, kind);
    }
    let e = with_file("sim:\n  ros__parameters:\n    joint_name: hip\n", "jn")
        .unwrap_err()
        .to_string();
    assert!(e.contains("joint_name") && e.contains("derived"), "{e}");
    let e = with_file(
        "sim:\n  ros__parameters:\n    scenario: falling_body\n    plant_b: 123.0\n",
        "pb",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("plant_b") && e.contains("derived"), "{e}");
}

#[test]
fn use_sim_time_true_is_refused_not_ignored() {
    let e = with_file("sim:\n  ros__parameters:\n    use_sim_time: true\n", "ust")
        .unwrap_err()
        .to_string();
    assert!(e.contains("use_sim_time"), "{e}");
    assert!(with_file(
        "sim:\n  ros__parameters:\n    use_sim_time: false\n",
        "ustf"
    )
    .is_ok());
}

#[test]
fn names_are_bounded() {
    let e = SimConfig::resolve(&Cli {
        failover: Some("x".repeat(60_000)),
        ..Cli::default()
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("failover") && e.len() < 300, "{} bytes", e.len());
    assert!(SimConfig::resolve(&Cli {
        active: Some("bad name".into()),
        ..Cli::default()
    })
    .is_err());
}

#[test]
fn defaults_are_the_papers_ankle_at_30_hz() {
    let c = SimConfig::resolve(&Cli::default()).unwrap();
    assert_eq!(c.node_name, "sim");
    assert_eq!(c.rate_hz, 30.0);
    assert_eq!(c.mode, Mode::Realtime);
    assert!((c.command_deadline_s - 1.0 / 60.0).abs() < 1e-12);
    assert_eq!(c.watchdog.command_timeout_ticks, 3);
}

#[test]
fn params_file_then_flags() {
    let yaml = "sim:\n  ros__parameters:\n    rate_hz: 100.0\n    substeps: 10\n    active_controller: lqr\n";
    let map = parse_params_yaml(yaml, "sim").unwrap();
    assert_eq!(map.len(), 3);
    let dir = std::env::temp_dir().join(format!("simcfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("p.yaml");
    std::fs::write(&p, yaml).unwrap();
    let cli = Cli {
        params_file: Some(p.clone()),
        substeps: Some(33),
        ..Cli::default()
    };
    let c = SimConfig::resolve(&cli).unwrap();
    assert_eq!(c.rate_hz, 100.0);
    assert_eq!(c.substeps, 33, "flag beats file");
    assert_eq!(c.active, "lqr");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_values_name_the_field() {
    let cases: Vec<(Cli, &str)> = vec![
        (
            Cli {
                rate_hz: Some(0.0),
                ..Cli::default()
            },
            "rate_hz",
        ),
        (
            Cli {
                substeps: Some(0),
                ..Cli::default()
            },
            "substeps",
        ),
        (
            Cli {
                erp: Some(1.5),
                ..Cli::default()
            },
            "erp",
        ),
        (
            Cli {
                mass_kg: Some(-1.0),
                ..Cli::default()
            },
            "mass",
        ),
        (
            Cli {
                command_deadline_ms: Some(40.0),
                ..Cli::default()
            },
            "command_deadline_ms",
        ),
        (
            Cli {
                impulse_at: Some("x".into()),
                ..Cli::default()
            },
            "impulse_at",
        ),
        (
            Cli {
                scenario: Some(ScenarioKind::FallingBody),
                joint: Some(JointKind::Ball),
                ..Cli::default()
            },
            "joint",
        ),
    ];
    for (cli, field) in cases {
        let e = SimConfig::resolve(&cli).unwrap_err().to_string();
        assert!(e.contains(field), "expected '{field}' in: {e}");
    }
}

#[test]
fn malformed_and_unknown_params_are_errors() {
    assert!(parse_params_yaml("sim: [", "sim")
        .unwrap_err()
        .to_string()
        .contains("malformed"));
    assert!(parse_params_yaml("sim: {x: 1}", "sim")
        .unwrap_err()
        .to_string()
        .contains("ros__parameters"));
    let dir = std::env::temp_dir().join(format!("simcfg2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("p.yaml");
    std::fs::write(&p, "sim:\n  ros__parameters:\n    rate_hzz: 1.0\n").unwrap();
    let e = SimConfig::resolve(&Cli {
        params_file: Some(p),
        ..Cli::default()
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("rate_hzz"), "{e}");
    std::fs::remove_dir_all(dir).ok();
}

/// Resolve a whole command line the way `main` does.
fn from_line(line: &str) -> Result<SimConfig, ConfigError> {
    let parsed = msgs::cli::parse_node::<Cli, _, _>(line.split_whitespace()).unwrap();
    let node = NodeArgs::new(
        parsed.split.ros.clone(),
        SimConfig::default_node_name(&parsed.cli),
    )
    .unwrap();
    let cli = parsed.flags_for(&node, FLAG_ALIASES).unwrap();
    SimConfig::resolve_with(&cli, &node)
}

#[test]
fn ros_args_name_the_node_its_topics_and_services() {
    let c = from_line("sim_node --ros-args -r __ns:=/robot1 -r impulse:=kick").unwrap();
    assert_eq!(
        (c.namespace.as_str(), c.node_name.as_str()),
        ("/robot1", "sim")
    );
    assert_eq!(c.names.joint_states, "/robot1/joint_states");
    assert_eq!(c.names.impulse, "/robot1/kick");
    assert_eq!(c.names.clock, "/clock");
    assert_eq!(c.names.diagnostics, "/diagnostics");
    assert_eq!(c.services.pause, "/robot1/sim/pause");
    assert_eq!(c.status_prefix(), "robot1/sim");
    let c = from_line("sim_node --node-name plant --ros-args -r __node:=arm").unwrap();
    assert_eq!((c.namespace.as_str(), c.node_name.as_str()), ("/", "arm"));
    assert_eq!(c.services.step, "/arm/step");
    assert_eq!(c.status_prefix(), "arm");
    // Without --ros-args: today's names.
    let c = from_line("sim_node").unwrap();
    assert_eq!(c.names, msgs::topics::Resolved::default());
    assert_eq!(c.services.reset, "/sim/reset");
}

#[test]
fn a_flag_and_a_ros_param_the_later_wins() {
    let rate = |line: &str| from_line(line).unwrap().rate_hz;
    assert_eq!(
        rate("sim_node --rate-hz 20 --ros-args -p rate_hz:=50.0"),
        50.0
    );
    assert_eq!(
        rate("sim_node --ros-args -p rate_hz:=50.0 -- --rate-hz 20"),
        20.0
    );
    // An integer is accepted for a double, as from a params file.
    assert_eq!(rate("sim_node --ros-args -p rate_hz:=40"), 40.0);
    // `--active` is the flag of `active_controller`.
    let c = from_line("sim_node --active lqr --ros-args -p active_controller:=gains").unwrap();
    assert_eq!(c.active, "gains");
    let c = from_line("sim_node --ros-args -p active_controller:=gains -- --active lqr").unwrap();
    assert_eq!(c.active, "lqr");
    // Another node's -p does not apply.
    assert_eq!(rate("sim_node --ros-args -p lqr:rate_hz:=50.0"), 30.0);
}

#[test]
fn ros_params_are_checked_like_the_params_file() {
    let e = |line: &str| from_line(line).unwrap_err().to_string();
    assert!(e("sim_node --ros-args -p bogus:=1").contains("unknown parameter"));
    assert!(e("sim_node --ros-args -p rate_hz:=fast").contains("rate_hz"));
    assert!(e("sim_node --ros-args -p use_sim_time:=true").contains("use_sim_time"));
}

#[test]
fn the_own_params_file_is_below_ros_params_and_flags() {
    let dir = std::env::temp_dir().join(format!("simcfg-layers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let own = dir.join("own.yaml");
    std::fs::write(
        &own,
        "/robot1/sim:\n  ros__parameters: {rate_hz: 10.0, substeps: 3, fallback: damp}\n",
    )
    .unwrap();
    let ros = dir.join("ros.yaml");
    std::fs::write(
        &ros,
        "/**:\n  ros__parameters: {substeps: 4}\n/robot2/sim:\n  ros__parameters: {substeps: 9}\n",
    )
    .unwrap();
    let c = from_line(&format!(
        "sim_node --params-file {} --rate-hz 20 --ros-args -r __ns:=/robot1 --params-file {}",
        own.display(),
        ros.display()
    ))
    .unwrap();
    // The own file's node section is found by the FQN; the flag beats it; the ROS file
    // beats it too (and its /robot2 section is not ours).
    assert_eq!(c.rate_hz, 20.0);
    assert_eq!(c.substeps, 4);
    assert_eq!(
        FallbackKind::of_fallback(&c.watchdog.fallback),
        FallbackKind::Damp
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn thread_priority_comes_from_the_flag_ros_params_or_file_by_one_rule() {
    let prio = |line: &str| from_line(line).map(|c| c.thread_priority);
    assert_eq!(prio("sim_node").unwrap(), 0);
    assert_eq!(prio("sim_node --thread-priority 50").unwrap(), 50);
    assert_eq!(
        prio("sim_node --thread-priority 5 --ros-args -p thread_priority:=60").unwrap(),
        60
    );
    assert_eq!(
        with_file(
            "sim:\n  ros__parameters:\n    thread_priority: 99\n",
            "prio"
        )
        .unwrap()
        .thread_priority,
        99
    );
    for bad in [
        "--thread-priority 100",
        "--thread-priority -1",
        "--ros-args -p thread_priority:=high",
    ] {
        let e = prio(&format!("sim_node {bad}")).unwrap_err().to_string();
        assert!(e.contains("thread_priority"), "{bad}: {e}");
    }
}
