//! What the `--ros-args` of a command line give one node: its name, the names it resolves, its
//! log level and the parameter layer they set. This is the one place where `-p` /
//! `--params-file` meet a node's own flags and its own `--params-file` flag:
//!
//! * the node's own `--params-file` flag is the base layer: every own flag overrides it, as
//!   without `--ros-args`;
//! * over it, the `--ros-args` parameter sources in command-line order (the last assignment
//!   wins, [`RosArgs::param_overrides`]);
//! * an own flag (`--rate-hz 50`) against a `-p rate_hz:=100` or a `--params-file` of a ROS
//!   section: the later on the command line wins ([`NodeArgs::beats_flag`]).

use std::collections::BTreeMap;

use super::{LogLevel, NameError, NodeIdentity, RosArgs};
use crate::params::{read_params_file, ParamMap, ParamsFileError};

/// Why a node's `--ros-args` cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum NodeArgsError {
    /// A name (the node's, or one the remaps produce) is not a ROS name.
    #[error("--ros-args: {0}")]
    Name(#[from] NameError),
    /// A `--params-file` of a ROS section could not be read.
    #[error("--ros-args: {0}")]
    ParamsFile(#[from] ParamsFileError),
}

/// The `--ros-args` as they apply to one node.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NodeArgs {
    /// Every rule of the command line (remaps are applied per name).
    pub ros: RosArgs,
    /// The node's namespace and name after `__ns` / `__node`.
    pub identity: NodeIdentity,
    /// The name the program gave before `__node`.
    pub default_name: String,
    /// The parameters the ROS sections set for this node, the last assignment of each.
    pub params: ParamMap,
    /// The argv index of the assignment kept in `params`, by name.
    params_at: BTreeMap<String, usize>,
}

impl Default for NodeIdentity {
    fn default() -> Self {
        NodeIdentity {
            namespace: "/".to_owned(),
            name: String::new(),
        }
    }
}

impl NodeArgs {
    /// Apply `ros` to the node the program would name `default_name` in the root namespace,
    /// reading the ROS sections' params files for its fully qualified name.
    pub fn new(ros: RosArgs, default_name: &str) -> Result<Self, NodeArgsError> {
        let identity = ros.node_identity("/", default_name)?;
        let mut params = ParamMap::new();
        let mut params_at = BTreeMap::new();
        for o in ros.param_overrides(&identity, read_params_file)? {
            params_at.insert(o.name.clone(), o.argv_index);
            params.insert(o.name, o.value);
        }
        Ok(NodeArgs {
            ros,
            identity,
            default_name: default_name.to_owned(),
            params,
            params_at,
        })
    }

    /// No `--ros-args`: the node `name` in the root namespace.
    pub fn root(name: &str) -> Self {
        NodeArgs {
            identity: NodeIdentity {
                namespace: "/".to_owned(),
                name: name.to_owned(),
            },
            default_name: name.to_owned(),
            ..NodeArgs::default()
        }
    }

    /// Whether `__node` gave the node another name than the program's.
    pub fn renamed(&self) -> bool {
        self.identity.name != self.default_name
    }

    /// `base` (the node's own `--params-file`) with the ROS sections' parameters over it.
    pub fn over(&self, mut base: ParamMap) -> ParamMap {
        base.extend(self.params.iter().map(|(k, v)| (k.clone(), v.clone())));
        base
    }

    /// Whether a ROS section's assignment of parameter `name` comes after the own flag given at
    /// argv index `flag_argv_index`, and so replaces it.
    pub fn beats_flag(&self, name: &str, flag_argv_index: usize) -> bool {
        self.params_at
            .get(name)
            .is_some_and(|&at| at > flag_argv_index)
    }

    /// The parameter names the ROS sections set, with the argv index of the kept assignment.
    pub fn param_positions(&self) -> impl Iterator<Item = (&str, usize)> {
        self.params_at.iter().map(|(k, &i)| (k.as_str(), i))
    }

    /// The fully qualified name of topic `name` (relative, absolute or `~/...`), remapped.
    pub fn topic(&self, name: &str) -> Result<String, NameError> {
        self.ros.resolve_topic(&self.identity, name)
    }

    /// The fully qualified name of service `name` (`~/pause`), remapped.
    pub fn service(&self, name: &str) -> Result<String, NameError> {
        self.ros.resolve_service(&self.identity, name)
    }

    /// The `tracing` filter the `--log-level` rules ask for, `None` when they set nothing: the
    /// node's own logger (`robot1.sim`) or the default level sets the base level, other named
    /// loggers (`rustdds`, `ros2_client.node`) become targets (`rustdds`, `ros2_client::node`).
    pub fn log_filter(&self) -> Option<String> {
        let own = self.identity.logger_name();
        let base = self
            .ros
            .logger_level(&own)
            .or(self.ros.default_log_level())
            .and_then(LogLevel::tracing_directive);
        let mut named: BTreeMap<&str, LogLevel> = BTreeMap::new();
        for r in &self.ros.log_levels {
            if let Some(l) = r.logger.as_deref().filter(|l| *l != own) {
                named.insert(l, r.level);
            }
        }
        if base.is_none() && named.is_empty() {
            return None;
        }
        let mut parts = vec![format!(
            "{},rustdds=error,ros2_client=warn",
            base.unwrap_or("info")
        )];
        for (logger, level) in named {
            if let Some(d) = level.tracing_directive() {
                parts.push(format!("{}={d}", logger.replace('.', "::")));
            }
        }
        Some(parts.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::super::split_ros_args;
    use super::*;

    fn args(line: &str, name: &str) -> NodeArgs {
        let s = split_ros_args(std::iter::once("prog").chain(line.split_whitespace())).unwrap();
        NodeArgs::new(s.ros, name).unwrap()
    }

    #[test]
    fn identity_names_and_layer() {
        let a = args(
            "--ros-args -r __ns:=/robot1 -r joint_states:=states -p rate_hz:=50 -p lqr:r:=2 \
             -p rate_hz:=60",
            "sim",
        );
        assert_eq!(a.identity.fqn(), "/robot1/sim");
        assert_eq!(a.topic("joint_states").unwrap(), "/robot1/states");
        assert_eq!(a.topic("/clock").unwrap(), "/clock");
        assert_eq!(a.service("~/pause").unwrap(), "/robot1/sim/pause");
        assert_eq!(a.params.len(), 1, "the lqr-only -p is not the sim's");
        assert_eq!(a.params["rate_hz"].as_i64(), Some(60));
        // `-p rate_hz:=60` is argv[10]: flags before it lose, flags after it win.
        assert!(a.beats_flag("rate_hz", 9));
        assert!(!a.beats_flag("rate_hz", 11));
        assert!(!a.beats_flag("mode", 0));
        let mut base = ParamMap::new();
        base.insert("rate_hz".into(), 10.into());
        base.insert("mode".into(), "lockstep".into());
        let merged = a.over(base);
        assert_eq!(merged["rate_hz"].as_i64(), Some(60));
        assert_eq!(merged["mode"].as_str(), Some("lockstep"));
    }

    #[test]
    fn params_files_of_a_ros_section_select_by_fqn() {
        let dir = std::env::temp_dir().join(format!("node_args_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters: {rate_hz: 1.0, substeps: 2}\n\
             /robot1/sim:\n  ros__parameters: {rate_hz: 2.0}\n\
             /robot2/sim:\n  ros__parameters: {rate_hz: 3.0}\n",
        )
        .unwrap();
        let line = format!("--ros-args -r __ns:=/robot1 --params-file {}", f.display());
        let a = args(&line, "sim");
        assert_eq!(a.params["rate_hz"].as_f64(), Some(2.0));
        assert_eq!(a.params["substeps"].as_i64(), Some(2));
        let root = args(&format!("--ros-args --params-file {}", f.display()), "sim");
        assert_eq!(root.params["rate_hz"].as_f64(), Some(1.0));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn log_filter() {
        assert_eq!(args("", "sim").log_filter(), None);
        assert_eq!(
            args(
                "--ros-args -r __ns:=/r1 --log-level warn --log-level r1.sim:=debug \
                 --log-level rustdds.discovery:=info",
                "sim"
            )
            .log_filter()
            .as_deref(),
            Some("debug,rustdds=error,ros2_client=warn,rustdds::discovery=info")
        );
    }
}
