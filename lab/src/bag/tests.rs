//! Unit tests of `bag`, beside it (`bag.rs` declares `mod tests;`), and the bag writers the
//! other modules' tests use.

use super::*;

use msgs::{Header, Time, Vector3, Wrench};

/// Write a small rosbag2-layout one-joint (`ankle`) bag: `dir/<name>_0.mcap` +
/// `metadata.yaml`; states are `(t, θ, θ̇, effort)`.
pub(crate) fn write_bag(
    dir: &Path,
    states: &[(f64, f64, f64, f64)],
    active: &[(usize, &str)],
    impulse: Option<(usize, f64)>,
) {
    let states: Vec<BagState> = states
        .iter()
        .map(|&(t, th, om, eff)| BagState {
            t_s: t,
            names: vec!["ankle"],
            position: vec![th],
            velocity: vec![om],
            effort: vec![eff],
        })
        .collect();
    write_joints_bag(
        dir,
        &states,
        active,
        impulse.map(|(k, tau)| (k, tau, "world")),
    );
}

/// One `/joint_states` message of [`write_joints_bag`].
#[derive(Clone)]
pub(crate) struct BagState {
    pub t_s: f64,
    pub names: Vec<&'static str>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// Write a rosbag2-layout bag of any joints: the states, `/active_controller` before state
/// `active[i].0`, and an `/impulse` `(state index, torque.y, frame_id)` after that state.
pub(crate) fn write_joints_bag(
    dir: &Path,
    states: &[BagState],
    active: &[(usize, &str)],
    impulse: Option<(usize, f64, &str)>,
) {
    write_robots_bag(
        dir,
        &[BagRobot {
            namespace: "/",
            states: states.to_vec(),
            active: active.iter().map(|(k, n)| (*k, n.to_string())).collect(),
            impulse: impulse.map(|(k, t, l)| (k, t, l.to_string())),
        }],
        &[],
    );
}

/// One robot of [`write_robots_bag`]: its topics are the stack's resolved in `namespace`.
#[derive(Clone)]
pub(crate) struct BagRobot {
    pub namespace: &'static str,
    pub states: Vec<BagState>,
    pub active: Vec<(usize, String)>,
    pub impulse: Option<(usize, f64, String)>,
}

/// Write a rosbag2-layout bag of several robots, each as [`write_joints_bag`] writes one, on
/// its own channels (`<namespace>/joint_states`, …; the root namespace: `/joint_states`), their
/// messages interleaved in log order (robot `r`'s state `i` logged at `1 s + i µs + r ns`), and
/// `extra` channels (name, type) with one empty-payload message each, to be counted.
pub(crate) fn write_robots_bag(dir: &Path, robots: &[BagRobot], extra: &[(&str, &str)]) {
    std::fs::create_dir_all(dir).unwrap();
    let name = dir.file_name().unwrap().to_string_lossy().to_string();
    let file = std::fs::File::create(dir.join(format!("{name}_0.mcap"))).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(file))
        .unwrap();
    let mut schemas: BTreeMap<String, u16> = BTreeMap::new();
    let mut chan = |w: &mut mcap::Writer<_>, topic: &str, ty: &str| {
        let sid = *schemas.entry(ty.to_string()).or_insert_with(|| {
            let schema = msgs::definitions::ros2msg_schema(ty).unwrap();
            w.add_schema(ty, "ros2msg", schema.as_bytes()).unwrap()
        });
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), String::new());
        w.add_channel(sid, topic, "cdr", &meta).unwrap()
    };
    let topic = |ns: &str, t: &str| {
        if ns == "/" {
            t.to_string()
        } else {
            format!("{ns}{t}")
        }
    };
    let chans: Vec<(u16, u16, u16)> = robots
        .iter()
        .map(|r| {
            (
                chan(
                    &mut w,
                    &topic(r.namespace, "/joint_states"),
                    "sensor_msgs/msg/JointState",
                ),
                chan(
                    &mut w,
                    &topic(r.namespace, "/active_controller"),
                    "std_msgs/msg/String",
                ),
                chan(
                    &mut w,
                    &topic(r.namespace, "/impulse"),
                    "geometry_msgs/msg/WrenchStamped",
                ),
            )
        })
        .collect();
    let extra: Vec<u16> = extra.iter().map(|(t, ty)| chan(&mut w, t, ty)).collect();
    let mut seq = 0u32;
    let mut put = |w: &mut mcap::Writer<_>, ch: u16, log: u64, data: Vec<u8>| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: log,
                publish_time: log,
            },
            &data,
        )
        .unwrap();
    };
    for ch in extra {
        put(&mut w, ch, 999_000_000, Vec::new());
    }
    let most = robots.iter().map(|r| r.states.len()).max().unwrap_or(0);
    for i in 0..most {
        for (r, (robot, &(js, ac, im))) in robots.iter().zip(&chans).enumerate() {
            let Some(st) = robot.states.get(i) else {
                continue;
            };
            let log = 1_000_000_000 + i as u64 * 1000 + r as u64;
            for (k, n) in &robot.active {
                if *k == i {
                    put(
                        &mut w,
                        ac,
                        log - 10,
                        msgs::cdr::encode(&StringMsg::new(n)).unwrap(),
                    );
                }
            }
            let msg = JointState {
                header: Header::new(Time::from_secs_f64(st.t_s).unwrap(), ""),
                name: st.names.iter().map(|n| n.to_string()).collect(),
                position: st.position.clone(),
                velocity: st.velocity.clone(),
                effort: st.effort.clone(),
            };
            put(&mut w, js, log, msgs::cdr::encode(&msg).unwrap());
            if let Some((k, tau, link)) = &robot.impulse {
                if *k == i {
                    let m = WrenchStamped {
                        header: Header::new(Time { sec: 0, nanosec: 0 }, link),
                        wrench: Wrench {
                            force: Vector3::new(0.0, 0.0, 0.0),
                            torque: Vector3::new(0.0, *tau, 0.0),
                        },
                    };
                    put(&mut w, im, log + 10, msgs::cdr::encode(&m).unwrap());
                }
            }
        }
    }
    w.finish().unwrap();
    std::fs::write(
        dir.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n",
    )
    .unwrap();
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lab_bag_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn reads_a_rosbag2_mcap_folder() {
    let h = 1.0 / 30.0;
    let states: Vec<(f64, f64, f64, f64)> = (0..10)
        .map(|k| (k as f64 * h, 0.01 * k as f64, 0.3, -(k as f64)))
        .collect();
    let dir = tmp("rb");
    write_bag(
        &dir,
        &states,
        &[(0, "open_loop"), (5, "gains")],
        Some((2, 1.5)),
    );
    let bag = read_bag(&dir, None).unwrap();
    assert_eq!(bag.joint_states.len(), 10);
    assert_eq!(bag.active.len(), 2);
    assert_eq!(bag.impulses.len(), 1);
    assert_eq!(bag.counts["/joint_states"], 10);
    assert!(bag.warnings.is_empty(), "{:?}", bag.warnings);
    let tr = bag.to_trace(&TraceOptions::default()).unwrap();
    assert!((tr.period_s - h).abs() < 1e-9);
    assert_eq!(tr.joints, ["ankle"]);
    assert_eq!(tr.in_charge.len(), 2);
    assert_eq!(tr.in_charge[0].law, Some(Law::OpenLoop));
    assert!((tr.in_charge[1].from_s - 5.0 * h).abs() < 1e-9);
    assert_eq!(tr.impulses.len(), 1);
    assert!((tr.impulses[0].t_s - 2.0 * h).abs() < 1e-9);
    assert_eq!(tr.impulses[0].torque_nm, 1.5);
    // Torque over [t_k, t_k+h) is the effort of message k+1.
    assert_eq!(tr.samples[3].torque_nm, Some(Joints::one(-4.0)));
    assert_eq!(tr.samples[9].torque_nm, None);
    // Also readable as the file itself.
    let file = dir.join(format!(
        "{}_0.mcap",
        dir.file_name().unwrap().to_string_lossy()
    ));
    assert_eq!(read_bag(&file, None).unwrap().joint_states.len(), 10);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_or_empty_bags_are_input_errors() {
    let e = read_bag(Path::new("/nonexistent/bag"), None).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    let dir = tmp("empty");
    std::fs::create_dir_all(&dir).unwrap();
    assert!(read_bag(&dir, None)
        .unwrap_err()
        .to_string()
        .contains("no .mcap"));
    std::fs::write(dir.join("x.mcap"), b"not an mcap").unwrap();
    assert_eq!(read_bag(&dir, None).unwrap_err().exit_code(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn infers_the_impulse_of_a_run() {
    use crate::run::{run_in_process, RunSpec};
    use sim_core::AnkleConfig;
    let spec = RunSpec {
        impulses: vec![Impulse {
            at_s: 0.5,
            torque_nm: 2.0,
        }],
        ..RunSpec::new(
            ScenarioConfig::Ankle(AnkleConfig {
                ground: false,
                ..AnkleConfig::default()
            }),
            Law::Gains,
            0.0,
            2.0,
        )
    };
    let r = run_in_process(&spec).unwrap();
    let tr = Trace::from_run(&r, "run");
    let plant = r.plant.unwrap();
    let (t, imp) = infer_impulse(&tr.samples, plant, tr.period_s, 1.0).unwrap();
    assert!((t - 0.5).abs() < 1e-9, "{t}");
    assert!((imp - 2.0).abs() < 0.05, "{imp}");
}

fn ankle_states(n: usize, theta: impl Fn(usize) -> f64) -> Vec<BagState> {
    let h = 1.0 / 30.0;
    (0..n)
        .map(|k| BagState {
            t_s: k as f64 * h,
            names: vec!["ankle"],
            position: vec![theta(k)],
            velocity: vec![0.0],
            effort: vec![0.0],
        })
        .collect()
}

/// Robot 1 at rest with `lqr` in charge, robot 2 pushed at state 3 and moving, with `gains`;
/// plus the global topics and a remapped clock.
fn two_robots(dir: &Path) {
    write_robots_bag(
        dir,
        &[
            BagRobot {
                namespace: "/robot1",
                states: ankle_states(10, |_| 0.0),
                active: vec![(0, "lqr".into())],
                impulse: None,
            },
            BagRobot {
                namespace: "/robot2",
                states: ankle_states(12, |k| if k > 3 { 0.01 * k as f64 } else { 0.0 }),
                active: vec![(0, "gains".into())],
                impulse: Some((3, 2.5, "world".into())),
            },
        ],
        &[
            ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
            ("/clock", "rosgraph_msgs/msg/Clock"),
            ("/robot1/clock", "rosgraph_msgs/msg/Clock"),
        ],
    );
}

#[test]
fn the_robot_of_a_topic_is_its_namespace_as_rcl_resolves_it() {
    use msgs::topics::{ACTIVE_CONTROLLER, IMPULSE, JOINT_COMMAND, JOINT_STATES};
    use robots::robot_topic;
    let got = |t: &str| robot_topic(t).map(|(ns, s)| (ns, s.to_string()));
    let want = |ns: &str, s: &str| Some((ns.to_string(), s.to_string()));
    assert_eq!(got("/joint_states"), want("/", JOINT_STATES));
    assert_eq!(got("/robot2/joint_command"), want("/robot2", JOINT_COMMAND));
    assert_eq!(got("/fleet/robot1/impulse"), want("/fleet/robot1", IMPULSE));
    assert_eq!(got("/r/active_controller"), want("/r", ACTIVE_CONTROLLER));
    // Global topics, remapped clocks and names that are no robot's topic belong to no robot.
    for t in [
        "/diagnostics",
        "/clock",
        "/robot1/clock",
        "/robot1/diagnostics",
        "/robot1/joint_states_raw",
        "/robot1_joint_states",
        "/9robot/joint_states",
        "/robot1//joint_states",
    ] {
        assert_eq!(got(t), None, "{t}");
    }
}

#[test]
fn namespaces_are_taken_with_or_without_their_slashes() {
    for given in ["robot2", "/robot2", "/robot2/", " /robot2 "] {
        assert_eq!(normalize_namespace(given).unwrap(), "/robot2", "{given:?}");
    }
    assert_eq!(normalize_namespace("/").unwrap(), "/");
    assert_eq!(normalize_namespace("fleet/r1").unwrap(), "/fleet/r1");
    for bad in ["/9robot", "/robot 2", "/a//b", "robot-2"] {
        let e = normalize_namespace(bad).unwrap_err();
        assert_eq!(e.exit_code(), 2, "{bad}: {e}");
        assert!(e.to_string().contains("namespace"), "{e}");
    }
}

#[test]
fn a_bag_of_two_robots_gives_each_robot_alone() {
    let dir = tmp("two");
    two_robots(&dir);
    let rec = read_recording(&dir).unwrap();
    assert_eq!(rec.namespaces(), ["/robot1", "/robot2"]);
    assert_eq!(rec.counts["/robot1/joint_states"], 10);
    assert_eq!(rec.counts["/robot2/joint_states"], 12);
    assert_eq!(rec.counts["/diagnostics"], 1);
    assert_eq!(rec.counts["/robot1/clock"], 1);

    let r2 = read_bag(&dir, Some("robot2")).unwrap();
    assert_eq!(r2.namespace, "/robot2");
    assert_eq!(r2.topic(msgs::topics::JOINT_STATES), "/robot2/joint_states");
    assert_eq!(r2.joint_states.len(), 12);
    assert_eq!(r2.active.len(), 1);
    assert_eq!(r2.active[0].name, "gains");
    assert_eq!(r2.impulses.len(), 1);
    let tr = r2.to_trace(&TraceOptions::default()).unwrap();
    assert_eq!(tr.robot.as_deref(), Some("/robot2"));
    assert_eq!(tr.samples.len(), 12);
    assert_eq!(tr.in_charge[0].name, "gains");
    assert_eq!(tr.impulses.len(), 1);
    assert_eq!(tr.impulses[0].torque_nm, 2.5);
    assert!(tr.samples.iter().any(|s| s.theta_rad() > 0.05));

    // Robot 1: none of robot 2's states, switches or pushes.
    let r1 = read_bag(&dir, Some("/robot1/")).unwrap();
    assert_eq!(r1.joint_states.len(), 10);
    assert!(r1.impulses.is_empty());
    let tr = r1.to_trace(&TraceOptions::default()).unwrap();
    assert_eq!(tr.robot.as_deref(), Some("/robot1"));
    assert!(tr.samples.iter().all(|s| s.theta_rad() == 0.0));
    assert_eq!(tr.in_charge.len(), 1);
    assert_eq!(tr.in_charge[0].name, "lqr");
    assert!(tr.impulses.is_empty(), "{:?}", tr.impulses);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bag_of_several_robots_needs_a_namespace_it_holds() {
    let dir = tmp("pick");
    two_robots(&dir);
    let e = read_bag(&dir, None).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    let msg = e.to_string();
    assert!(
        msg.contains("2 robots") && msg.contains("/robot1, /robot2"),
        "{msg}"
    );
    assert!(msg.contains("--namespace"), "{msg}");
    let e = read_bag(&dir, Some("/robot3")).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("/robot3") && e.to_string().contains("/robot1, /robot2"));
    // The root namespace is a namespace like the others: this bag has no robot there.
    assert!(read_bag(&dir, Some("/")).is_err());
    assert_eq!(read_bag(&dir, Some("/9x")).unwrap_err().exit_code(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bag_of_one_robot_needs_no_namespace_whichever_it_is() {
    let dir = tmp("one_ns");
    write_robots_bag(
        &dir,
        &[BagRobot {
            namespace: "/fleet/robot7",
            states: ankle_states(5, |k| 0.001 * k as f64),
            active: vec![],
            impulse: None,
        }],
        &[("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")],
    );
    let bag = read_bag(&dir, None).unwrap();
    assert_eq!(bag.namespace, "/fleet/robot7");
    assert_eq!(bag.joint_states.len(), 5);
    assert_eq!(bag.robot().as_deref(), Some("/fleet/robot7"));
    // A root-namespace bag has no robot label.
    let root = tmp("root");
    write_bag(
        &root,
        &[(0.0, 0.0, 0.0, 0.0), (0.1, 0.0, 0.0, 0.0)],
        &[],
        None,
    );
    let bag = read_bag(&root, None).unwrap();
    assert_eq!((bag.namespace.as_str(), bag.robot()), ("/", None));
    assert_eq!(read_bag(&root, Some("/")).unwrap().joint_states.len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&root);
}
