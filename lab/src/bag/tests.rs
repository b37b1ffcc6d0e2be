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
    std::fs::create_dir_all(dir).unwrap();
    let name = dir.file_name().unwrap().to_string_lossy().to_string();
    let file = std::fs::File::create(dir.join(format!("{name}_0.mcap"))).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(file))
        .unwrap();
    let mut chan = |topic: &str, ty: &str| {
        let schema = msgs::definitions::ros2msg_schema(ty).unwrap();
        let sid = w.add_schema(ty, "ros2msg", schema.as_bytes()).unwrap();
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), String::new());
        w.add_channel(sid, topic, "cdr", &meta).unwrap()
    };
    let js = chan("/joint_states", "sensor_msgs/msg/JointState");
    let ac = chan("/active_controller", "std_msgs/msg/String");
    let im = chan("/impulse", "geometry_msgs/msg/WrenchStamped");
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
    for (i, st) in states.iter().enumerate() {
        let log = 1_000_000_000 + i as u64 * 1000;
        for (k, n) in active {
            if *k == i {
                put(
                    &mut w,
                    ac,
                    log - 10,
                    msgs::cdr::encode(&StringMsg::new(*n)).unwrap(),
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
        if let Some((k, tau, link)) = impulse {
            if k == i {
                let m = WrenchStamped {
                    header: Header::new(Time { sec: 0, nanosec: 0 }, link),
                    wrench: Wrench {
                        force: Vector3::new(0.0, 0.0, 0.0),
                        torque: Vector3::new(0.0, tau, 0.0),
                    },
                };
                put(&mut w, im, log + 10, msgs::cdr::encode(&m).unwrap());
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
    let bag = read_bag(&dir).unwrap();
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
    assert_eq!(read_bag(&file).unwrap().joint_states.len(), 10);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_or_empty_bags_are_input_errors() {
    let e = read_bag(Path::new("/nonexistent/bag")).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    let dir = tmp("empty");
    std::fs::create_dir_all(&dir).unwrap();
    assert!(read_bag(&dir).unwrap_err().to_string().contains("no .mcap"));
    std::fs::write(dir.join("x.mcap"), b"not an mcap").unwrap();
    assert_eq!(read_bag(&dir).unwrap_err().exit_code(), 2);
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
