//! Robots in namespaces: which robot a bag's topic belongs to, and picking one robot out of a
//! bag that holds several.
//!
//! Names are resolved as rcl resolves them (the contract in the README): the robot's topics
//! (`joint_states`, `joint_command`, `impulse`, `active_controller`) are relative, so robot
//! `/robot2`'s states are `/robot2/joint_states` and the root namespace's are `/joint_states`;
//! `/diagnostics` and `/clock` are global and belong to no robot (a `/clock` remapped to
//! `/robot2/clock`, as `launch.sh --robots` does, is not a robot topic either: only counted). A
//! channel is a robot's when its name is a robot topic expanded in some namespace
//! ([`msgs::ros_args::expand_name`] run backwards); any valid namespace counts, nested ones
//! (`/fleet/robot1`) too.

use std::collections::BTreeMap;
use std::path::PathBuf;

use msgs::ros_args::names::validate_namespace;
use msgs::topics::{self, Scope};

use super::Bag;
use crate::{LabError, Result};

/// The root namespace.
pub const ROOT: &str = "/";

/// The robot a channel belongs to: its namespace and the stack topic it is (the root-namespace
/// name, e.g. [`topics::JOINT_STATES`]); `None` for global topics and others.
pub fn robot_topic(channel: &str) -> Option<(String, &'static str)> {
    topics::ALL
        .iter()
        .map(|(t, _)| *t)
        .filter(|t| topics::scope_of(t) == Scope::Robot)
        .find_map(|t| {
            // `t` is `/<relative name>`: the channel is `<namespace>` + `t` (root: `t` alone).
            let ns = channel.strip_suffix(t)?;
            let ns = if ns.is_empty() { ROOT } else { ns };
            validate_namespace(ns).ok()?;
            Some((ns.to_string(), t))
        })
}

/// A namespace as a user gives it, in the form topics are resolved with: `robot2`, `/robot2`
/// and `/robot2/` are all `/robot2`; `/` (or empty) is the root namespace.
pub fn normalize_namespace(given: &str) -> Result<String> {
    let t = given.trim().trim_end_matches('/');
    let ns = match t {
        "" => ROOT.to_string(),
        t if t.starts_with('/') => t.to_string(),
        t => format!("/{t}"),
    };
    validate_namespace(&ns)?;
    Ok(ns)
}

/// Everything a bag holds, robot by robot.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recording {
    /// Where it was read from.
    pub path: PathBuf,
    /// Each robot's messages, by namespace (`/` for the root namespace).
    pub robots: BTreeMap<String, Bag>,
    /// Message count per topic (all topics of the bag).
    pub counts: BTreeMap<String, usize>,
    /// Problems met while reading (truncation, undecodable messages).
    pub warnings: Vec<String>,
}

impl Recording {
    /// The namespaces of the robots in the bag, sorted.
    pub fn namespaces(&self) -> Vec<&str> {
        self.robots.keys().map(String::as_str).collect()
    }

    fn listed(&self) -> String {
        self.namespaces().join(", ")
    }

    /// The messages of one robot: the one in `namespace` (see [`normalize_namespace`]), or,
    /// without one, the only robot of the bag. A bag of several robots without a namespace, or a
    /// namespace the bag does not hold, is an input error naming the namespaces found: robots are
    /// never mixed into one trace.
    pub fn robot(mut self, namespace: Option<&str>) -> Result<Bag> {
        let ns = match namespace {
            Some(given) => {
                let ns = normalize_namespace(given)?;
                if !self.robots.contains_key(&ns) {
                    return Err(LabError::input(if self.robots.is_empty() {
                        format!(
                            "bag {} has no robot topics (no {}) in any namespace",
                            self.path.display(),
                            topics::JOINT_STATES
                        )
                    } else {
                        format!(
                            "bag {} has no robot in namespace {ns}; it has: {}",
                            self.path.display(),
                            self.listed()
                        )
                    }));
                }
                ns
            }
            None => match self.robots.len() {
                0 => ROOT.to_string(),
                1 => self.robots.keys().next().cloned().unwrap_or_default(),
                n => {
                    return Err(LabError::input(format!(
                        "bag {} holds {n} robots (namespaces {}): choose one with --namespace",
                        self.path.display(),
                        self.listed()
                    )))
                }
            },
        };
        let mut bag = self.robots.remove(&ns).unwrap_or_else(|| Bag {
            namespace: ns.clone(),
            ..Bag::default()
        });
        bag.path = self.path;
        bag.counts = self.counts;
        bag.warnings = self.warnings;
        Ok(bag)
    }
}
