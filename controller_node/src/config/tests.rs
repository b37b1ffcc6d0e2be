//! Unit tests of the configuration: defaults, precedence, the table's rules at start-up, params files.

use super::*;

fn cli(law: &str) -> Cli {
    Cli {
        law: Some(law.parse().unwrap()),
        ..Cli::default()
    }
}

#[test]
fn defaults_name_after_the_law() {
    let c = ControllerConfig::resolve(&cli("gains")).unwrap();
    assert_eq!(c.name, "gains");
    assert_eq!(c.params.k, [320.0, 25.0]);
    assert!((c.params.period_s - 1.0 / 30.0).abs() < 1e-15);
}

#[test]
fn unknown_law_lists_the_valid_ones() {
    let e = Cli::try_parse_from(["controller_node", "--law", "pid"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("lqr") && e.contains("open_loop"), "{e}");
}

#[test]
fn an_lqr_rate_out_of_range_says_so() {
    let mut c = cli("lqr");
    c.rate_hz = Some(1e9);
    let e = ControllerConfig::resolve(&c).unwrap_err().to_string();
    assert!(e.contains("rate_hz") && e.contains("must be in"), "{e}");
    assert!(!e.contains("stabilis"), "{e}");
}

fn with_file(c: Cli, yaml: &str, tag: &str) -> Result<ControllerConfig, ConfigError> {
    let dir = std::env::temp_dir().join(format!("ctlcfg-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("p.yaml");
    std::fs::write(&p, yaml).unwrap();
    let r = ControllerConfig::resolve(&Cli {
        params_file: Some(p),
        ..c
    });
    std::fs::remove_dir_all(dir).ok();
    r
}

#[test]
fn a_dump_of_the_declared_parameters_is_accepted() {
    for (law, scenario) in [
        ("lqr", "ankle"),
        ("gains", "ankle"),
        ("servo", "ankle"),
        ("open_loop", "ankle"),
        ("lqr", "leg"),
        ("gains", "leg"),
    ] {
        let mut flags = cli(law);
        flags.scenario = Some(ScenarioKind::parse(scenario).unwrap());
        let c = ControllerConfig::resolve(&flags).unwrap();
        let built = build_design(c.law, &c.design()).unwrap();
        let k = built
            .gain_matrix()
            .map(row_major)
            .unwrap_or_else(|| row_major(&c.design().law_params().unwrap().k));
        let mut yaml = format!("/{law}:\n  ros__parameters:\n    use_sim_time: false\n");
        for (spec, v) in declared(&c, k) {
            let v = match v {
                ParameterValue::Double(d) => format!("{d:?}"),
                ParameterValue::String(s) => format!("'{s}'"),
                ParameterValue::DoubleArray(a) => format!("{a:?}"),
                ParameterValue::Integer(i) => i.to_string(),
                other => panic!("{other:?}"),
            };
            yaml.push_str(&format!("    {}: {v}\n", spec.name));
        }
        let back = with_file(cli(law), &yaml, &format!("{law}-{scenario}"))
            .unwrap_or_else(|e| panic!("{yaml}\n{e}"));
        assert_eq!(back.design(), c.design(), "{law} {scenario}");
        assert_eq!(back.params.period_s, c.params.period_s);
        assert!(!back.use_sim_time);
    }
    let e = with_file(
        cli("lqr"),
        "lqr:\n  ros__parameters:\n    k: [1.0, 2.0]\n",
        "lqrk",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("derived"), "{e}");
    let c = with_file(
        cli("gains"),
        "gains:\n  ros__parameters:\n    use_sim_time: true\n",
        "ust",
    )
    .unwrap();
    assert!(c.use_sim_time);
}

#[test]
fn flags_are_validated() {
    let mut c = cli("gains");
    c.k = Some("1,2,3".into());
    assert!(ControllerConfig::resolve(&c)
        .unwrap_err()
        .to_string()
        .contains("'k'"));
    let mut c = cli("lqr");
    c.r = Some(-1.0);
    assert!(ControllerConfig::resolve(&c).is_err());
    let mut c = cli("servo");
    c.s = Some(90.0);
    assert!(
        ControllerConfig::resolve(&c).is_err(),
        "s·h ≥ 2 must be refused"
    );
    let mut c = cli("gains");
    c.name = Some("bad name".into());
    assert!(ControllerConfig::resolve(&c).is_err());
}

#[test]
fn parameter_sets_are_validated_by_building_the_law() {
    let c = ControllerConfig::resolve(&cli("gains")).unwrap();
    let p = apply_parameter(
        Law::Gains,
        &c.design(),
        "k",
        &ParameterValue::DoubleArray(vec![100.0, 20.0]),
    )
    .unwrap();
    assert_eq!(p.one.k, [100.0, 20.0]);
    assert!(apply_parameter(
        Law::Gains,
        &c.design(),
        "k",
        &ParameterValue::DoubleArray(vec![1.0])
    )
    .is_err());
    assert!(apply_parameter(
        Law::Gains,
        &c.design(),
        "k",
        &ParameterValue::DoubleArray(vec![f64::NAN, 1.0])
    )
    .is_err());
    assert!(apply_parameter(
        Law::Lqr,
        &c.design(),
        "k",
        &ParameterValue::DoubleArray(vec![1.0, 1.0])
    )
    .is_err());
    assert!(apply_parameter(Law::Lqr, &c.design(), "r", &ParameterValue::Double(0.0)).is_err());
    assert!(apply_parameter(
        Law::Gains,
        &c.design(),
        "law",
        &ParameterValue::String("lqr".into())
    )
    .is_err());
}

fn from_line(line: &str) -> Result<ControllerConfig, ConfigError> {
    let parsed = msgs::cli::parse_node::<Cli, _, _>(line.split_whitespace()).unwrap();
    let node = NodeArgs::new(
        parsed.split.ros.clone(),
        &ControllerConfig::default_node_name(&parsed.cli),
    )
    .unwrap();
    let cli = parsed.flags_for(&node, &[]).unwrap();
    ControllerConfig::resolve_with(&cli, &node)
}

#[test]
fn ros_args_name_the_controller_and_set_its_parameters() {
    let c = from_line("controller_node --law lqr --ros-args -r __ns:=/robot2").unwrap();
    assert_eq!((c.namespace.as_str(), c.name.as_str()), ("/robot2", "lqr"));
    assert_eq!(c.names.joint_command, "/robot2/joint_command");
    assert_eq!(c.names.active_controller, "/robot2/active_controller");
    // `__node` renames the node, and so the frame_id of its commands.
    let c = from_line("controller_node --law lqr --name a --ros-args -r __node:=b").unwrap();
    assert_eq!(c.name, "b");
    // A later -p beats the flag, an earlier one loses to it.
    let c = from_line("controller_node --law gains --k 1,2 --ros-args -p k:=[3.0,4.0]").unwrap();
    assert_eq!(c.params.k, [3.0, 4.0]);
    let c = from_line("controller_node --law gains --ros-args -p k:=[3.0,4.0] -- --k 1,2").unwrap();
    assert_eq!(c.params.k, [1.0, 2.0]);
    let c =
        from_line("controller_node --law lqr --ros-args -p lqr:r:=2.0 -p gains:r:=9.0").unwrap();
    assert_eq!(c.params.r, 2.0);
    // The law's own refusal still comes through.
    let e = from_line("controller_node --law lqr --ros-args -p r:=-1.0").unwrap_err();
    assert!(e.to_string().contains('r'), "{e}");
    let long = "a".repeat(70);
    let e = from_line(&format!(
        "controller_node --law lqr --ros-args -r __node:={long}"
    ))
    .unwrap_err();
    assert!(e.to_string().contains("controller_name"), "{e}");
}

#[test]
fn thread_priority_comes_from_the_flag_ros_params_or_file_by_one_rule() {
    let prio = |line: &str| from_line(line).map(|c| c.thread_priority);
    assert_eq!(prio("controller_node --law lqr").unwrap(), 0);
    assert_eq!(
        prio("controller_node --law lqr --thread-priority 50").unwrap(),
        50
    );
    assert_eq!(
        prio("controller_node --law lqr --thread-priority 5 --ros-args -p thread_priority:=60")
            .unwrap(),
        60
    );
    let c = with_file(
        cli("lqr"),
        "lqr:\n  ros__parameters:\n    thread_priority: 99\n",
        "prio",
    )
    .unwrap();
    assert_eq!(c.thread_priority, 99);
    for bad in [
        "--thread-priority 100",
        "--thread-priority -1",
        "--ros-args -p thread_priority:=2.5",
    ] {
        let e = prio(&format!("controller_node --law lqr {bad}"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("thread_priority"), "{bad}: {e}");
    }
}
