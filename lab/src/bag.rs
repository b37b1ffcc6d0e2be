//! Reading a rosbag2 MCAP bag (as written by `record` or `ros2 bag record -s mcap`).
//!
//! The path is either a bag folder (every `*.mcap` in it is read, in name order; `metadata.yaml`
//! is not needed) or one `.mcap` file. Messages are decoded from CDR with [`msgs::cdr`]:
//! `joint_states` (`sensor_msgs/msg/JointState`), `active_controller` (`std_msgs/msg/String`)
//! and `impulse` (`geometry_msgs/msg/WrenchStamped`), per robot: a bag of several robots in
//! namespaces (`/robot1/joint_states`, `/robot2/joint_states`, …) is read robot by robot
//! ([`robots`]), and [`read_bag`] gives one of them, never a mix; other topics are counted only.
//! A file cut short (a killed recorder) is read up to the damage, with a warning.
//!
//! # From messages to a [`Trace`]
//! * The joints are the `name`s of the first `/joint_states` (`[ankle]`, `[hip]` or
//!   `[ankle, hip]`: the scenario, unless `--scenario` says otherwise); a message with another set
//!   of names is left out, one whose names are the same in another order is reordered.
//! * q, q̇ come from `/joint_states` `position`, `velocity`, time from the header stamp
//!   (sim time). Lockstep republishes a state when it retries, so duplicate stamps keep the last.
//! * The sim publishes in `effort` the torques applied during the tick that *led* to the state,
//!   so the torque held over `[t_k, t_k + h)` is the effort of the message stamped `t_{k+1}`.
//! * `/active_controller` carries no stamp: the sim publishes it just before the first state the
//!   new controller answers, so a change is placed at the stamp of the first `/joint_states`
//!   logged at or after it.
//! * `/impulse` is applied during the tick whose state was the last one logged before it; its
//!   torque about the joint axis is `torque.y` (the joints turn about +y), on the link its
//!   `header.frame_id` names (empty or `world`: the top link), entering the theory as that
//!   link's generalised forces ([`crate::run::impulse_forces`]); one naming no link of the
//!   scenario was refused by the sim and is left out.
//! * Without `/impulse` (impulses scheduled with `sim_node --impulse-at` are not published) and
//!   without `--impulse-at` given to `plot`, the first impulse of a one-joint trace is
//!   *inferred*: the first tick where a trace that starts at rest departs from rest, with the
//!   torque that explains the jump in θ̇ through the ZOH model
//!   (`Δθ̇ = B_d[1]·(u + gain·impulse)` plus the free response, with the gain of
//!   [`crate::run::impulse_gain`]). For several joints, the torque on the default link whose
//!   generalised forces best explain every joint's jump in q̇ ([`infer_impulse_joints`]).
//!   Inferring cannot tell which link was pushed: a push on another link gives the wrong
//!   forces; give `--impulse-at` or record `/impulse` then.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use control::law::{JointsParams, Law, LawParams};
use control::model::{DesignModel, Plant};
use control::{match_names, Joints, ScenarioKind};
use mcap::MessageStream;
use msgs::{JointState, StringMsg, WrenchStamped};
use sim_core::ScenarioConfig;

use crate::analysis::{Span, Trace, TraceImpulse, TraceSample};
use crate::run::{impulse_forces, joints_params, plant_of, Impulse};
use crate::{LabError, Result};

pub mod robots;

pub use robots::{normalize_namespace, Recording};

/// One `/joint_states` message.
#[derive(Debug, Clone, PartialEq)]
pub struct JointStateMsg {
    /// MCAP log time (ns, wall clock of the recorder).
    pub log_ns: u64,
    /// Header stamp (s, sim time).
    pub t_s: f64,
    /// Joint names.
    pub names: Vec<String>,
    /// q per joint (rad).
    pub position: Vec<f64>,
    /// q̇ per joint (rad/s; NaN where missing).
    pub velocity: Vec<f64>,
    /// Applied torque per joint of the tick that led here (N·m; 0 where missing).
    pub effort: Vec<f64>,
}

/// One `/active_controller` message.
#[derive(Debug, Clone, PartialEq)]
pub struct ActiveMsg {
    /// MCAP log time (ns).
    pub log_ns: u64,
    /// Controller name.
    pub name: String,
}

/// One `/impulse` message.
#[derive(Debug, Clone, PartialEq)]
pub struct ImpulseMsg {
    /// MCAP log time (ns).
    pub log_ns: u64,
    /// World-frame torque (N·m).
    pub torque: [f64; 3],
    /// `header.frame_id`: the link pushed (empty or `world`: the default link).
    pub link: String,
}

/// The decoded messages of one robot of a bag.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bag {
    /// Where it was read from.
    pub path: PathBuf,
    /// The robot's namespace (`/` for the root namespace, `/robot2` for `/robot2/joint_states`).
    pub namespace: String,
    /// `/joint_states`, in log order.
    pub joint_states: Vec<JointStateMsg>,
    /// `/active_controller`, in log order.
    pub active: Vec<ActiveMsg>,
    /// `/impulse`, in log order.
    pub impulses: Vec<ImpulseMsg>,
    /// Message count per topic (all topics of the bag, every robot's).
    pub counts: BTreeMap<String, usize>,
    /// Problems met while reading (truncation, undecodable messages).
    pub warnings: Vec<String>,
}

fn mcap_files(path: &Path) -> Result<Vec<PathBuf>> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    if !path.is_dir() {
        return Err(LabError::input(format!(
            "bag {} does not exist (give a rosbag2 folder or a .mcap file)",
            path.display()
        )));
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| LabError::input(format!("cannot read bag folder {}: {e}", path.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(LabError::input(format!(
            "bag folder {} has no .mcap file",
            path.display()
        )));
    }
    Ok(files)
}

/// Read and decode one robot of a bag: the one in `namespace` or, without one, the only robot
/// of the bag ([`Recording::robot`]; several robots without a namespace are an error listing
/// them).
pub fn read_bag(path: &Path, namespace: Option<&str>) -> Result<Bag> {
    read_recording(path)?.robot(namespace)
}

/// Read and decode every robot of a bag (see the module docs).
pub fn read_recording(path: &Path) -> Result<Recording> {
    let mut bag = Recording {
        path: path.to_path_buf(),
        ..Recording::default()
    };
    for file in mcap_files(path)? {
        let bytes = std::fs::read(&file)
            .map_err(|e| LabError::input(format!("cannot read {}: {e}", file.display())))?;
        let stream = MessageStream::new(&bytes)
            .map_err(|e| LabError::input(format!("{} is not an MCAP file: {e}", file.display())))?;
        let mut undecodable = 0usize;
        let mut read = 0usize;
        for m in stream {
            let m = match m {
                Ok(m) => {
                    read += 1;
                    m
                }
                Err(e) if read == 0 => {
                    return Err(LabError::input(format!(
                        "{} is not a readable MCAP file: {e}",
                        file.display()
                    )));
                }
                Err(e) => {
                    bag.warnings.push(format!(
                        "{}: stopped reading at a damaged record ({e}); using the messages before it",
                        file.display()
                    ));
                    break;
                }
            };
            let topic = m.channel.topic.as_str();
            *bag.counts.entry(topic.to_string()).or_default() += 1;
            if m.channel.message_encoding != "cdr" {
                continue;
            }
            let Some((namespace, stack_topic)) = robots::robot_topic(topic) else {
                continue;
            };
            let robot = bag.robots.entry(namespace.clone()).or_insert_with(|| Bag {
                namespace,
                ..Bag::default()
            });
            let ok = match stack_topic {
                msgs::topics::JOINT_STATES => match msgs::cdr::decode::<JointState>(&m.data) {
                    Ok(js) => {
                        // A state without positions or with mismatched lengths is not one
                        // the sim publishes: left out.
                        let n = js.name.len();
                        let well_formed = n > 0
                            && js.position.len() == n
                            && js.velocity.len() <= n
                            && js.effort.len() <= n;
                        if well_formed {
                            let per_joint = |v: &[f64], missing: f64| -> Vec<f64> {
                                (0..n)
                                    .map(|i| v.get(i).copied().unwrap_or(missing))
                                    .collect()
                            };
                            robot.joint_states.push(JointStateMsg {
                                log_ns: m.log_time,
                                t_s: js.header.stamp.as_secs_f64(),
                                velocity: per_joint(&js.velocity, f64::NAN),
                                effort: per_joint(&js.effort, 0.0),
                                names: js.name,
                                position: js.position,
                            });
                        }
                        true
                    }
                    Err(_) => false,
                },
                msgs::topics::ACTIVE_CONTROLLER => match msgs::cdr::decode::<StringMsg>(&m.data) {
                    Ok(s) => {
                        robot.active.push(ActiveMsg {
                            log_ns: m.log_time,
                            name: s.data,
                        });
                        true
                    }
                    Err(_) => false,
                },
                msgs::topics::IMPULSE => match msgs::cdr::decode::<WrenchStamped>(&m.data) {
                    Ok(w) => {
                        let t = w.wrench.torque;
                        robot.impulses.push(ImpulseMsg {
                            log_ns: m.log_time,
                            torque: [t.x, t.y, t.z],
                            link: w.header.frame_id,
                        });
                        true
                    }
                    Err(_) => false,
                },
                _ => true,
            };
            if !ok {
                undecodable += 1;
            }
        }
        if undecodable > 0 {
            bag.warnings.push(format!(
                "{}: {undecodable} message(s) could not be decoded and were skipped",
                file.display()
            ));
        }
    }
    for robot in bag.robots.values_mut() {
        robot.joint_states.sort_by_key(|m| m.log_ns);
        robot.active.sort_by_key(|m| m.log_ns);
        robot.impulses.sort_by_key(|m| m.log_ns);
    }
    Ok(bag)
}

/// How to interpret a bag for the theory.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TraceOptions {
    /// The scenario the bag was recorded from, whose plant the theory uses; `None` = the default
    /// scenario of the joint names (`[ankle]` → the physical ankle, `[hip]` → the default falling
    /// body's `b`, `[ankle, hip]` → the default leg).
    pub scenario: Option<ScenarioConfig>,
    /// Parameters for every law's theory (K of `gains`, Q/R of `lqr`, …).
    pub params: LawParams,
    /// K of `gains` row-major (`N × 2N`), replacing `params.k` and the leg's default.
    pub gain_k: Option<Vec<f64>>,
    /// Controller name → law, for names that are not law names.
    pub law_of: Vec<(String, Law)>,
    /// Use this law for every controller (overrides names).
    pub law: Option<Law>,
    /// Impulses to use instead of `/impulse` / inference.
    pub impulses: Option<Vec<Impulse>>,
    /// Joint to plot in a bag of one-joint states with several joint names (default: those of
    /// the first message).
    pub joint: Option<String>,
}

/// The default scenario of a set of joint names (in state order).
pub fn default_scenario(joints: &[String]) -> Result<ScenarioConfig> {
    ScenarioKind::ALL
        .into_iter()
        .find(|k| k.joint_names().iter().eq(joints.iter()))
        .map(ScenarioConfig::default_for)
        .ok_or_else(|| {
            LabError::input(format!(
                "unknown joints {joints:?}: pass --scenario ankle|falling_body|leg"
            ))
        })
}

/// The default plant for a one-joint name.
pub fn default_plant(joint: &str) -> Result<Plant> {
    plant_of(&default_scenario(&[joint.to_string()])?)
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite() && *x > 0.0);
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

impl Bag {
    /// The name of one of the stack's robot topics ([`msgs::topics::JOINT_STATES`], …) for this
    /// robot: `/robot2/joint_states` in `/robot2`, `/joint_states` in the root namespace.
    pub fn topic(&self, stack_topic: &str) -> String {
        match self.namespace.as_str() {
            "" | robots::ROOT => stack_topic.to_string(),
            ns => format!("{ns}{stack_topic}"),
        }
    }

    /// The namespace for titles and summaries: `None` in the root namespace.
    pub fn robot(&self) -> Option<String> {
        (!matches!(self.namespace.as_str(), "" | robots::ROOT)).then(|| self.namespace.clone())
    }

    /// Reduce to a [`Trace`] (see the module docs).
    pub fn to_trace(&self, opt: &TraceOptions) -> Result<Trace> {
        let joints: Vec<String> = match &opt.joint {
            Some(j) => vec![j.clone()],
            None => self
                .joint_states
                .first()
                .map(|m| m.names.clone())
                .ok_or_else(|| {
                    LabError::input(format!(
                        "bag {} has no {} messages",
                        self.path.display(),
                        self.topic(msgs::topics::JOINT_STATES)
                    ))
                })?,
        };
        let nj = joints.len();
        // Each message's values in `joints` order, when it has exactly these joints.
        let in_order = |m: &JointStateMsg| -> Option<JointStateMsg> {
            if m.names == joints {
                return Some(m.clone());
            }
            if opt.joint.is_some() {
                // The one-joint selection: the first name, as the sim publishes one joint.
                return (m.names.first() == joints.first()).then(|| JointStateMsg {
                    names: joints.clone(),
                    position: m.position[..1].to_vec(),
                    velocity: m.velocity[..1].to_vec(),
                    effort: m.effort[..1].to_vec(),
                    ..m.clone()
                });
            }
            // slot[k]: the trace's index of the message's k-th entry.
            let slot = match_names(&m.names, &joints).ok()?;
            let put = |v: &[f64]| {
                let mut out = vec![0.0; nj];
                for (k, x) in v.iter().enumerate() {
                    out[slot[k]] = *x;
                }
                out
            };
            Some(JointStateMsg {
                names: joints.clone(),
                position: put(&m.position),
                velocity: put(&m.velocity),
                effort: put(&m.effort),
                ..m.clone()
            })
        };
        let mut js: Vec<JointStateMsg> = self.joint_states.iter().filter_map(in_order).collect();
        if js.is_empty() {
            return Err(LabError::input(format!(
                "bag {} has no {} for joint '{}'",
                self.path.display(),
                self.topic(msgs::topics::JOINT_STATES),
                joints.join("', '")
            )));
        }
        // By stamp; duplicates (lockstep retries) keep the last logged.
        js.sort_by(|a, b| a.t_s.total_cmp(&b.t_s).then(a.log_ns.cmp(&b.log_ns)));
        let mut uniq: Vec<JointStateMsg> = Vec::with_capacity(js.len());
        for m in js {
            match uniq.last_mut() {
                Some(last) if (last.t_s - m.t_s).abs() < 1e-9 => *last = m,
                _ => uniq.push(m),
            }
        }
        let period_s =
            median(uniq.windows(2).map(|w| w[1].t_s - w[0].t_s).collect()).unwrap_or(1.0 / 30.0);
        let scenario = match opt.scenario {
            Some(s) => s,
            None => default_scenario(&joints)?,
        };
        let names = scenario.kind().joint_names();
        if !names.iter().eq(joints.iter()) {
            return Err(LabError::input(format!(
                "the bag's joints {joints:?} are not those of the scenario {} ({names:?})",
                scenario.kind()
            )));
        }
        let params = joints_params(&opt.params, &scenario, period_s, opt.gain_k.as_deref())?;
        let impulse_gain = crate::run::impulse_gain(&scenario)?;
        let joints_of = |v: &[f64]| Joints::new(v).map_err(control::ControlError::from);
        let tick = |t: f64| (t / period_s).round() as i64;
        let mut samples: Vec<TraceSample> = Vec::with_capacity(uniq.len());
        for (i, m) in uniq.iter().enumerate() {
            let torque_nm = match uniq.get(i + 1).filter(|n| tick(n.t_s) == tick(m.t_s) + 1) {
                Some(n) => Some(joints_of(&n.effort)?),
                None => None,
            };
            samples.push(TraceSample {
                t_s: m.t_s,
                position_rad: joints_of(&m.position)?,
                velocity_rad_s: joints_of(&m.velocity)?,
                torque_nm,
                penetration_m: None,
            });
        }
        let end = samples.last().map_or(0.0, |s| s.t_s);
        let start = samples.first().map_or(0.0, |s| s.t_s);

        // In charge: each /active_controller at the first state logged at or after it.
        let stamp_at_or_after = |log: u64| {
            uniq.iter()
                .filter(|m| m.log_ns >= log)
                .map(|m| m.t_s)
                .fold(f64::INFINITY, f64::min)
        };
        let mut changes: Vec<(f64, String)> = Vec::new();
        for a in &self.active {
            let t = stamp_at_or_after(a.log_ns);
            let t = if t.is_finite() { t.max(start) } else { end };
            if changes.last().is_some_and(|c| c.1 == a.name) {
                continue;
            }
            changes.push((t, a.name.clone()));
        }
        if changes.is_empty() {
            changes.push((start, "unknown".to_string()));
        }
        changes[0].0 = changes[0].0.min(start);
        let law_for = |name: &str| -> Option<Law> {
            opt.law.or_else(|| {
                opt.law_of
                    .iter()
                    .find(|(n, _)| n == name)
                    .map(|(_, l)| *l)
                    .or_else(|| name.parse().ok())
            })
        };
        let in_charge: Vec<Span> = changes
            .iter()
            .enumerate()
            .map(|(i, (t, name))| Span {
                from_s: *t,
                to_s: changes.get(i + 1).map_or(end, |n| n.0),
                name: name.clone(),
                law: law_for(name),
                params: params.clone(),
            })
            .collect();

        // Impulses.
        let mut inferred = false;
        let on_default = |t_s: f64, torque_nm: f64| -> Result<TraceImpulse> {
            let joint_forces_nm = impulse_forces(&scenario, "", torque_nm)?
                .ok_or_else(|| LabError::input("the scenario has no default link"))?;
            Ok(TraceImpulse {
                t_s,
                torque_nm,
                joint_forces_nm,
            })
        };
        let mut impulses: Vec<TraceImpulse> = Vec::new();
        if let Some(given) = &opt.impulses {
            for i in given {
                impulses.push(on_default(tick(i.at_s) as f64 * period_s, i.torque_nm)?);
            }
        } else if !self.impulses.is_empty() {
            for i in &self.impulses {
                let t = uniq
                    .iter()
                    .filter(|m| m.log_ns <= i.log_ns)
                    .map(|m| m.t_s)
                    .fold(start, f64::max);
                if let Some(f) = impulse_forces(&scenario, &i.link, i.torque[1])? {
                    impulses.push(TraceImpulse {
                        t_s: t,
                        torque_nm: i.torque[1],
                        joint_forces_nm: f,
                    });
                }
            }
        } else {
            let found = match (nj, plant_of(&scenario)) {
                (1, Ok(plant)) => infer_impulse(&samples, plant, period_s, impulse_gain[0]),
                _ => infer_impulse_joints(&samples, &params, impulse_gain),
            };
            if let Some((t, v)) = found {
                inferred = true;
                impulses.push(on_default(t, v)?);
            }
        }
        Ok(Trace {
            source: self.path.display().to_string(),
            robot: self.robot(),
            joints,
            period_s,
            samples,
            in_charge,
            impulses,
            impulses_inferred: inferred,
            diverged: None,
            impulse_gain,
        })
    }
}

/// [`infer_impulse`] for several joints: the first departure from rest, and the torque `T` on
/// the default link (generalised forces `T·gain`) that best explains the jump in every joint's
/// rate through the ZOH model of `params.plant` (least squares over the joints).
pub fn infer_impulse_joints(
    samples: &[TraceSample],
    params: &JointsParams,
    gain: Joints,
) -> Option<(f64, f64)> {
    let rest = |s: &TraceSample| {
        s.position_rad
            .as_slice()
            .iter()
            .chain(s.velocity_rad_s.as_slice())
            .all(|v| v.abs() < 1e-9)
    };
    if !rest(samples.first()?) {
        return None;
    }
    let n = params.joints();
    let d = params
        .plant
        .discretise(params.period_s, DesignModel::Zoh, 1)
        .ok()?;
    let i = samples.windows(2).position(|w| !rest(&w[1]))?;
    let (s, next) = (samples[i], samples[i + 1]);
    let (mut num, mut den) = (0.0, 0.0);
    for r in 0..n {
        let row = n + r;
        let mut free = 0.0;
        for j in 0..n {
            free += d.a[(row, j)] * s.position_rad[j] + d.a[(row, n + j)] * s.velocity_rad_s[j];
            free += d.b[(row, j)] * s.torque_nm.map_or(0.0, |u| u[j]);
        }
        let bg: f64 = (0..n).map(|j| d.b[(row, j)] * gain[j]).sum();
        num += bg * (next.velocity_rad_s[r] - free);
        den += bg * bg;
    }
    (den > 0.0).then(|| (s.t_s, num / den))
}

/// The first departure from rest of a trace that starts at rest, and the impulse that explains
/// it (see the module docs); `None` if the trace does not start at rest or never leaves it.
pub fn infer_impulse(
    samples: &[TraceSample],
    plant: Plant,
    period_s: f64,
    impulse_gain: f64,
) -> Option<(f64, f64)> {
    let first = samples.first()?;
    let rest = |s: &TraceSample| s.theta_rad().abs() < 1e-9 && s.omega_rad_s().abs() < 1e-9;
    if !rest(first) {
        return None;
    }
    let d = plant.discretise(period_s).ok()?;
    let i = samples.windows(2).position(|w| !rest(&w[1]))?;
    let (s, n) = (samples[i], samples[i + 1]);
    let u = s.torque_nm.map_or(0.0, |u| u[0]);
    let free = d.a[(1, 0)] * s.theta_rad() + d.a[(1, 1)] * s.omega_rad_s() + d.b[1] * u;
    let imp = (n.omega_rad_s() - free) / (d.b[1] * impulse_gain);
    Some((s.t_s, imp))
}

#[cfg(test)]
pub(crate) mod tests;
