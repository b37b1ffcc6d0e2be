//! Tables of command lines and what they must give, checked against rcl's documented rules.

use super::*;
use serde_yaml_ng::Value;

fn split(line: &str) -> Result<SplitArgs, RosArgsError> {
    split_ros_args(std::iter::once("prog").chain(line.split_whitespace()))
}

fn ident(ns: &str, name: &str) -> NodeIdentity {
    NodeIdentity {
        namespace: ns.into(),
        name: name.into(),
    }
}

#[test]
fn own_args_and_sections() {
    // (command line, own arguments after the program name)
    let cases = [
        ("--rate-hz 50", vec!["--rate-hz", "50"]),
        ("--ros-args", vec![]),
        ("--rate-hz 50 --ros-args", vec!["--rate-hz", "50"]),
        ("--ros-args -r __ns:=/r1", vec![]),
        (
            "--ros-args -r __ns:=/r1 -- --rate-hz 5",
            vec!["--rate-hz", "5"],
        ),
        ("-- --ros-args -p a:=1", vec!["--"]),
        (
            "a --ros-args -p x:=1 -- b --ros-args -p y:=2 -- c",
            vec!["a", "b", "c"],
        ),
        ("--ros-args --ros-args -p x:=1 -- d", vec!["d"]),
        ("--ros-args -- -- e", vec!["--", "e"]),
    ];
    for (line, want) in cases {
        let s = split(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        assert_eq!(s.own[0], "prog");
        assert_eq!(&s.own[1..], want.as_slice(), "{line}");
        // Positions map back to the same strings.
        let argv: Vec<&str> = std::iter::once("prog")
            .chain(line.split_whitespace())
            .collect();
        for (k, arg) in s.own.iter().enumerate() {
            assert_eq!(argv[s.argv_index(k).unwrap()], arg, "{line}");
        }
    }
}

#[test]
fn two_sections_keep_order_and_positions() {
    let s = split("--ros-args -p a:=1 -- --x 2 --ros-args -p a:=2 --params-file f.yaml").unwrap();
    let idx: Vec<usize> = s
        .ros
        .params
        .iter()
        .map(|p| match p {
            ParamSource::Override { argv_index, .. } | ParamSource::File { argv_index, .. } => {
                *argv_index
            }
        })
        .collect();
    assert_eq!(idx, vec![2, 8, 10]);
    assert_eq!(s.own, vec!["prog", "--x", "2"]);
    assert_eq!(s.own_argv_index, vec![0, 5, 6]);
}

#[test]
fn remap_rules_parse() {
    let s = split(
        "--ros-args -r __ns:=/robot1 -r __node:=sim2 -r lqr:__ns:=/x -r a:=b \
         -r sim:joint_states:=/js --remap rostopic://c:=d -r rosservice://~/pause:=~/hold \
         -r __name:=n3",
    )
    .unwrap();
    let kinds: Vec<(Option<&str>, &RemapKind)> = s
        .ros
        .remaps
        .iter()
        .map(|r| (r.node.as_deref(), &r.kind))
        .collect();
    let name = |scope, from: &str, to: &str| RemapKind::Name {
        scope,
        from: from.into(),
        to: to.into(),
    };
    assert_eq!(
        kinds,
        vec![
            (None, &RemapKind::Namespace("/robot1".into())),
            (None, &RemapKind::NodeName("sim2".into())),
            (Some("lqr"), &RemapKind::Namespace("/x".into())),
            (None, &name(NameScope::Any, "a", "b")),
            (Some("sim"), &name(NameScope::Any, "joint_states", "/js")),
            (None, &name(NameScope::Topic, "c", "d")),
            (None, &name(NameScope::Service, "~/pause", "~/hold")),
            (None, &RemapKind::NodeName("n3".into())),
        ]
    );
}

#[test]
fn bad_command_lines_are_one_line_errors() {
    // (command line, the error)
    let cases: Vec<(&str, RosArgsError)> = vec![
        (
            "--ros-args --enclave /e",
            RosArgsError::Unsupported {
                flag: "--enclave".into(),
            },
        ),
        (
            "--ros-args -e /e",
            RosArgsError::Unsupported { flag: "-e".into() },
        ),
        (
            "--ros-args --disable-rosout-logs",
            RosArgsError::Unsupported {
                flag: "--disable-rosout-logs".into(),
            },
        ),
        (
            "--ros-args --log-config-file f",
            RosArgsError::Unsupported {
                flag: "--log-config-file".into(),
            },
        ),
        (
            "--ros-args --enclave=/e",
            RosArgsError::Unsupported {
                flag: "--enclave".into(),
            },
        ),
        (
            "--ros-args --rate-hz 5",
            RosArgsError::Unknown("--rate-hz".into()),
        ),
        (
            "--ros-args __ns:=/a",
            RosArgsError::Unknown("__ns:=/a".into()),
        ),
        (
            "--ros-args -r",
            RosArgsError::MissingValue { flag: "-r".into() },
        ),
        (
            "--ros-args -p -- x",
            RosArgsError::MissingValue { flag: "-p".into() },
        ),
        (
            "--ros-args --params-file",
            RosArgsError::MissingValue {
                flag: "--params-file".into(),
            },
        ),
        (
            "--ros-args --log-level loud",
            RosArgsError::BadLogLevel("loud".into()),
        ),
        (
            "--ros-args --log-level :=info",
            RosArgsError::BadLogLevel(":=info".into()),
        ),
    ];
    for (line, want) in cases {
        let got = split(line).unwrap_err();
        assert_eq!(got, want, "{line}");
        assert!(!got.to_string().contains('\n'), "{got}");
    }
    // Malformed rules: the rule is named and the reason given.
    let bad_rules = [
        (
            "--ros-args -r __ns:=robot1",
            "bad remap rule '__ns:=robot1'",
            "start with '/'",
        ),
        (
            "--ros-args -r __ns:=/robot1/",
            "'__ns:=/robot1/'",
            "ends with '/'",
        ),
        ("--ros-args -r __node:=2sim", "'__node:=2sim'", "digit"),
        ("--ros-args -r a=b", "'a=b'", "FROM:=TO"),
        ("--ros-args -r a:=b//c", "'a:=b//c'", "'//'"),
        ("--ros-args -r my-node:a:=b", "'my-node:a:=b'", "'-'"),
        ("--ros-args -p x", "bad parameter 'x'", "NAME:=VALUE"),
        ("--ros-args -p name:=", "'name:='", "empty"),
        ("--ros-args -p q:=[1,2.5]", "'q:=[1,2.5]'", "one type"),
        ("--ros-args -p a-b:=1", "'a-b:=1'", "not a parameter name"),
        ("--ros-args -p a..b:=1", "'a..b:=1'", "not a parameter name"),
    ];
    for (line, rule, reason) in bad_rules {
        let e = split(line).unwrap_err().to_string();
        assert!(e.starts_with("--ros-args: "), "{e}");
        assert!(e.contains(rule) && e.contains(reason), "{line}: {e}");
    }
}

#[test]
fn param_values_and_targets() {
    let argv = [
        "prog",
        "--ros-args",
        "-p",
        "q:=[1.0, 0.0]",
        "-p",
        "name:=''",
        "-p",
        "lqr:k:=5",
        "--param",
        "gains.k:=true",
    ];
    let s = split_ros_args(argv).unwrap();
    let got: Vec<(Option<&str>, &str, &Value)> = s
        .ros
        .params
        .iter()
        .map(|p| match p {
            ParamSource::Override {
                node, name, value, ..
            } => (node.as_deref(), name.as_str(), value),
            ParamSource::File { .. } => unreachable!(),
        })
        .collect();
    let q = Value::Sequence(vec![Value::Number(1.0.into()), Value::Number(0.0.into())]);
    assert_eq!(
        got,
        vec![
            (None, "q", &q),
            (None, "name", &Value::String(String::new())),
            (Some("lqr"), "k", &Value::Number(5.into())),
            (None, "gains.k", &Value::Bool(true)),
        ]
    );
}

#[test]
fn identity_from_ns_and_node_remaps() {
    // (command line, default name, expected namespace, expected name)
    let cases = [
        ("", "sim", "/", "sim"),
        ("--ros-args -r __ns:=/robot1", "sim", "/robot1", "sim"),
        ("--ros-args -r __ns:=/a -r __ns:=/b", "sim", "/a", "sim"),
        ("--ros-args -r lqr:__ns:=/x", "sim", "/", "sim"),
        ("--ros-args -r lqr:__ns:=/x -r __ns:=/y", "lqr", "/x", "lqr"),
        (
            "--ros-args -r __node:=sim2 -r __ns:=/r2",
            "sim",
            "/r2",
            "sim2",
        ),
        // A node target names the node as created, before its own __node rule.
        (
            "--ros-args -r __node:=sim2 -r sim:__ns:=/r3",
            "sim",
            "/r3",
            "sim2",
        ),
        ("--ros-args -r other:__node:=zzz", "sim", "/", "sim"),
    ];
    for (line, default, ns, name) in cases {
        let id = split(line)
            .unwrap()
            .ros
            .node_identity("/", default)
            .unwrap();
        assert_eq!(id, ident(ns, name), "{line}");
    }
    let id = ident("/robot1", "sim");
    assert_eq!(id.fqn(), "/robot1/sim");
    assert_eq!(id.logger_name(), "robot1.sim");
    assert!(RosArgs::default().node_identity("/", "bad name").is_err());
}

#[test]
fn names_resolve_with_expansion_then_remap() {
    let ros = split(
        "--ros-args -r impulse:=/shared/impulse -r joint_states:=a -r joint_states:=b \
         -r lqr:joint_command:=/lqr_only -r rostopic://~/pause:=/never \
         -r ~/step:=~/step_once -r /clock:=/clock2 -r {robot}/x:=y",
    )
    .unwrap()
    .ros;
    let sim = ident("/robot1", "sim");
    // (kind, node, name, expected)
    let cases = [
        (NameKind::Topic, &sim, "diagnostics", "/robot1/diagnostics"),
        (NameKind::Topic, &sim, "impulse", "/shared/impulse"),
        // First matching rule wins; the replacement is expanded under the namespace.
        (NameKind::Topic, &sim, "joint_states", "/robot1/a"),
        // The rule matches the expanded name, so the absolute spelling matches too.
        (NameKind::Topic, &sim, "/robot1/joint_states", "/robot1/a"),
        // A rule for another node is ignored.
        (
            NameKind::Topic,
            &sim,
            "joint_command",
            "/robot1/joint_command",
        ),
        // A topic-only rule does not touch the service of the same name.
        (NameKind::Service, &sim, "~/pause", "/robot1/sim/pause"),
        (NameKind::Topic, &sim, "~/pause", "/never"),
        (NameKind::Service, &sim, "~/step", "/robot1/sim/step_once"),
        (NameKind::Topic, &sim, "/clock", "/clock2"),
        (NameKind::Topic, &sim, "/other", "/other"),
    ];
    for (kind, node, name, want) in cases {
        assert_eq!(ros.resolve(kind, node, name).as_deref(), Ok(want), "{name}");
    }
    let lqr = ident("/robot1", "lqr");
    assert_eq!(
        ros.resolve_topic(&lqr, "joint_command").as_deref(),
        Ok("/lqr_only")
    );
    assert!(ros.resolve_topic(&sim, "bad//name").is_err());
}

#[test]
fn overrides_in_command_line_order_with_sources() {
    let s = split(
        "--ros-args --params-file one.yaml -p rate_hz:=50 -p lqr:k:=1 -p /**/sim:k:=2 \
         -p /robot2/sim:k:=3 --params-file two.yaml",
    )
    .unwrap();
    let id = ident("/robot1", "sim");
    let mut asked = Vec::new();
    let got = s
        .ros
        .param_overrides(&id, |path, fqn| {
            asked.push((path.to_path_buf(), fqn.to_owned()));
            let mut m = ParamMap::new();
            m.insert(
                "rate_hz".into(),
                Value::Number(if path.ends_with("one.yaml") { 10 } else { 20 }.into()),
            );
            Ok::<_, std::convert::Infallible>(m)
        })
        .unwrap();
    assert_eq!(
        asked,
        vec![
            (PathBuf::from("one.yaml"), "/robot1/sim".to_owned()),
            (PathBuf::from("two.yaml"), "/robot1/sim".to_owned())
        ]
    );
    let summary: Vec<(&str, i64, &OverrideSource, usize)> = got
        .iter()
        .map(|o| {
            (
                o.name.as_str(),
                o.value.as_i64().unwrap(),
                &o.source,
                o.argv_index,
            )
        })
        .collect();
    let one = OverrideSource::ParamsFile("one.yaml".into());
    let two = OverrideSource::ParamsFile("two.yaml".into());
    assert_eq!(
        summary,
        vec![
            ("rate_hz", 10, &one, 2),
            ("rate_hz", 50, &OverrideSource::CommandLine, 4),
            ("k", 2, &OverrideSource::CommandLine, 8),
            ("rate_hz", 20, &two, 12),
        ]
    );
    // A reader's error comes back unchanged.
    let e = s
        .ros
        .param_overrides(&id, |_, _| Err::<ParamMap, _>("unreadable"))
        .unwrap_err();
    assert_eq!(e, "unreadable");
}

#[test]
fn log_levels_last_wins() {
    let ros = split(
        "--ros-args --log-level WARN --log-level robot1.sim:=debug --log-level Info \
         --log-level robot1.sim:=ERROR",
    )
    .unwrap()
    .ros;
    assert_eq!(ros.default_log_level(), Some(LogLevel::Info));
    assert_eq!(ros.logger_level("robot1.sim"), Some(LogLevel::Error));
    assert_eq!(ros.logger_level("other"), None);
    assert_eq!(RosArgs::default().default_log_level(), None);
    assert_eq!(LogLevel::Fatal.tracing_directive(), Some("error"));
    assert_eq!(LogLevel::Unset.tracing_directive(), None);
}

#[test]
fn own_flag_against_param_later_wins() {
    // How a node decides between `--rate-hz` and `-p rate_hz:=`: compare argv indices.
    let s = split("--rate-hz 30 --ros-args -p rate_hz:=50 -- --rate-hz 40").unwrap();
    let last_flag_value_own_index = s.own.iter().rposition(|a| a == "40").unwrap();
    let flag_at = s.argv_index(last_flag_value_own_index).unwrap();
    let id = ident("/", "sim");
    let p = s
        .ros
        .param_overrides(&id, |_, _| Ok::<_, ()>(ParamMap::new()))
        .unwrap();
    assert_eq!(p.len(), 1);
    assert!(flag_at > p[0].argv_index, "the later --rate-hz 40 wins");
    let s = split("--rate-hz 30 --ros-args -p rate_hz:=50").unwrap();
    let p = s
        .ros
        .param_overrides(&id, |_, _| Ok::<_, ()>(ParamMap::new()))
        .unwrap();
    assert!(
        s.argv_index(2).unwrap() < p[0].argv_index,
        "the later -p wins"
    );
}

#[test]
fn resolved_names_map_to_the_rmw_dds_names_in_ros2_client() {
    // The nodes hand ros2-client absolute names; its DDS names must then be rmw's.
    use ros2_client::{Name, NodeName};
    let ros = split("--ros-args -r __ns:=/robot1").unwrap().ros;
    let id = ros.node_identity("/", "sim").unwrap();
    let node = NodeName::new(&id.namespace, &id.name).unwrap();
    assert_eq!(node.fully_qualified_name(), id.fqn());
    let cases = [
        ("rt", "joint_states", "", "rt/robot1/joint_states"),
        ("rt", "/clock", "", "rt/clock"),
        ("rq", "~/pause", "Request", "rq/robot1/sim/pauseRequest"),
        (
            "rr",
            "~/get_parameters",
            "Reply",
            "rr/robot1/sim/get_parametersReply",
        ),
    ];
    for (prefix, name, suffix, want) in cases {
        let full = ros.resolve_topic(&id, name).unwrap();
        let dds = Name::parse(&full)
            .unwrap()
            .to_dds_name(prefix, &node, suffix);
        assert_eq!(dds, want, "{name}");
    }
}
