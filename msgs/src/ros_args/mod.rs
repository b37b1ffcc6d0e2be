//! The standard ROS 2 command-line arguments (`--ros-args ... --`) for the stack's binaries,
//! parsed and applied with rcl's semantics, as plain functions without DDS.
//!
//! **Why not the `ros2args` crate** (crates.io 0.5.4, jazi007/oxidros): its licence is fine
//! (the crate ships the Apache-2.0 text as `license-file`, which is why `cargo info` shows
//! "unknown"), but it does not do what this stack needs: it merges all sections and drops the
//! argv positions, so "the later of `--rate-hz` and `-p rate_hz:=` wins" cannot be decided; it
//! accepts `--enclave` and the logging switches silently instead of refusing them; it neither
//! validates remap rules nor treats `__ns`/`__node` specially nor applies remaps to names; it
//! types `-p` values with YAML 1.2 rules (rcl uses its own: `yes` is a bool, `0x10` an
//! integer); and it brings a second YAML library and `regex`. What is needed is a few hundred
//! lines, written here.
//!
//! * [`split_ros_args`] splits argv into the program's own arguments (for clap) and a
//!   [`RosArgs`]: remap rules, parameter sources and log levels, each with its argv index.
//! * [`RosArgs::node_identity`] applies `__node` / `__ns`; [`RosArgs::resolve_topic`] and
//!   [`RosArgs::resolve_service`] expand a name ([`names::expand_name`]) and apply the first
//!   matching remap rule, as rcl does.
//! * [`RosArgs::param_overrides`] lists the parameter assignments that apply to a node, in
//!   command-line order, reading params files through a reader the caller passes.
//! * [`NodeArgs`] is all of that for one node, as the binaries use it: identity, resolved
//!   names, log filter, and the parameter layer with its precedence against the own flags.
//!
//! # Precedence
//! * Remaps: the **first** matching rule wins (rcl: "`__ns:=/foo __ns:=/bar` gives `/foo`").
//! * Parameters: rcl parses `--params-file` and `-p` into one table in command-line order, so
//!   the **last** assignment on the command line wins, whichever of the two it comes from;
//!   inside one file, the wildcard sections apply first and the node's own sections after
//!   them, each group in file order (`msgs::params::parse_params_yaml`). [`RosArgs::param_overrides`]
//!   returns them in that order, each with the argv index of its `-p` / `--params-file`.
//! * The program's own flags (`--rate-hz 50`) against `-p rate_hz:=100`: **whatever comes later
//!   on the command line wins** ([`NodeArgs`] and `msgs::cli::CommandLine::flags_for` apply it). [`SplitArgs::own_argv_index`] maps each own argument back to
//!   its argv index, so a node compares clap's `ArgMatches::index_of` (an index into
//!   [`SplitArgs::own`]) mapped through it with [`ParamOverride::argv_index`].
//! * Log levels: the last `--log-level LEVEL` sets the default; the last `NAME:=LEVEL` per name.
//!
//! (rclcpp keeps one quirk this module does not copy: a `-p` after a file whose own node
//! section sets the same name loses to that section, because rcl stores per-node tables in
//! order of first appearance. Here the later assignment always wins.)

pub mod names;
pub mod node_args;
mod parse;
pub mod value;

use std::path::{Path, PathBuf};

pub use names::{expand_name, node_fqn, node_pattern_matches, NameError};
pub use node_args::{NodeArgs, NodeArgsError};
pub use parse::split_ros_args;
pub use value::{parse_param_value, ValueError};

use crate::params::ParamMap;

/// A refused ROS argument: one line naming it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RosArgsError {
    /// An rcl argument this stack does not implement (`--enclave`, logging switches, ...).
    #[error("--ros-args: {flag} is not supported by this node")]
    Unsupported {
        /// The flag as rcl spells it.
        flag: String,
    },
    /// Not a ROS argument at all.
    #[error("--ros-args: unknown ROS argument '{0}' (end the ROS section with '--' before the node's own flags)")]
    Unknown(String),
    /// A flag at the end of the line or before `--`.
    #[error("--ros-args: {flag} needs a value")]
    MissingValue {
        /// The flag.
        flag: String,
    },
    /// A malformed `-r` rule.
    #[error("--ros-args: bad remap rule '{rule}': {reason}")]
    BadRemap {
        /// The rule as given.
        rule: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A malformed `-p` rule.
    #[error("--ros-args: bad parameter '{rule}': {reason}")]
    BadParam {
        /// The rule as given.
        rule: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Not `LEVEL` or `NAME:=LEVEL` with a known level.
    #[error("--ros-args: bad log level '{0}' (expected LEVEL or NAME:=LEVEL, LEVEL one of debug, info, warn, error, fatal, unset)")]
    BadLogLevel(String),
}

/// The command line, split.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SplitArgs {
    /// The program's own arguments, program name first: give these to clap.
    pub own: Vec<String>,
    /// `own_argv_index[k]` is the argv index of `own[k]`.
    pub own_argv_index: Vec<usize>,
    /// Everything from the `--ros-args` sections.
    pub ros: RosArgs,
}

impl SplitArgs {
    /// The argv index of `own[own_index]` (clap's `index_of` counts in `own`).
    pub fn argv_index(&self, own_index: usize) -> Option<usize> {
        self.own_argv_index.get(own_index).copied()
    }
}

/// The `--ros-args` sections of a command line, every item in command-line order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosArgs {
    /// `-r` rules.
    pub remaps: Vec<RemapRule>,
    /// `-p` assignments and `--params-file` files.
    pub params: Vec<ParamSource>,
    /// `--log-level` rules.
    pub log_levels: Vec<LogLevelRule>,
}

/// One `-r [node:]FROM:=TO`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RemapRule {
    /// Only for the node with this (original) base name; `None` for every node.
    pub node: Option<String>,
    /// What is remapped.
    pub kind: RemapKind,
    /// argv index of the `-r`.
    pub argv_index: usize,
}

/// What a remap rule changes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RemapKind {
    /// `__ns:=/robot1`.
    Namespace(String),
    /// `__node:=NAME` (rcl also spells it `__name`).
    NodeName(String),
    /// A topic and/or service name, both sides unexpanded as written.
    Name {
        /// Which kind of name it applies to.
        scope: NameScope,
        /// The name to match (expanded before comparing).
        from: String,
        /// Its replacement (expanded when applied).
        to: String,
    },
}

/// rcl's `rostopic://` / `rosservice://` prefixes on the match side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameScope {
    /// No prefix: topics and services.
    Any,
    /// `rostopic://`.
    Topic,
    /// `rosservice://`.
    Service,
}

/// A topic or a service name being resolved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameKind {
    /// A topic.
    Topic,
    /// A service.
    Service,
}

/// One parameter source, in command-line order.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamSource {
    /// `-p [node:]name:=value`.
    Override {
        /// Node target as written (`sim`, `/robot1/sim`, `/**`); matched against the node's
        /// FQN like a params-file key ([`node_pattern_matches`]).
        node: Option<String>,
        /// Parameter name (`k`, `gains.k`).
        name: String,
        /// The typed value.
        value: serde_yaml_ng::Value,
        /// argv index of the `-p`.
        argv_index: usize,
    },
    /// `--params-file FILE`.
    File {
        /// The file.
        path: PathBuf,
        /// argv index of the `--params-file`.
        argv_index: usize,
    },
}

/// Where a parameter override came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OverrideSource {
    /// `-p` on the command line.
    CommandLine,
    /// A `--params-file`.
    ParamsFile(PathBuf),
}

/// One parameter assignment that applies to a node.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamOverride {
    /// Parameter name.
    pub name: String,
    /// Value as YAML, the same type the params-file reader gives.
    pub value: serde_yaml_ng::Value,
    /// `-p` or which file.
    pub source: OverrideSource,
    /// argv index of the `-p` / `--params-file`: compare with own flags' argv indices.
    pub argv_index: usize,
}

/// A `--log-level` severity, as rcutils names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LogLevel {
    /// `unset`: inherit.
    Unset,
    /// `debug`.
    Debug,
    /// `info`.
    Info,
    /// `warn`.
    Warn,
    /// `error`.
    Error,
    /// `fatal` (tracing has no fatal: maps to error).
    Fatal,
}

impl LogLevel {
    /// The `tracing` filter directive for this level (`None` for `Unset`).
    pub fn tracing_directive(self) -> Option<&'static str> {
        match self {
            LogLevel::Unset => None,
            LogLevel::Debug => Some("debug"),
            LogLevel::Info => Some("info"),
            LogLevel::Warn => Some("warn"),
            LogLevel::Error | LogLevel::Fatal => Some("error"),
        }
    }
}

/// One `--log-level [NAME:=]LEVEL`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLevelRule {
    /// Logger name (`robot1.sim`), `None` for the default level.
    pub logger: Option<String>,
    /// The level.
    pub level: LogLevel,
    /// argv index of the `--log-level`.
    pub argv_index: usize,
}

/// A node's resolved name: namespace and base name after `__ns` / `__node`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeIdentity {
    /// `/` or `/robot1`.
    pub namespace: String,
    /// `sim`.
    pub name: String,
}

impl NodeIdentity {
    /// `/robot1/sim`.
    pub fn fqn(&self) -> String {
        node_fqn(&self.namespace, &self.name)
    }

    /// rcl's logger name: the FQN without the leading `/`, `.` for `/` (`robot1.sim`).
    pub fn logger_name(&self) -> String {
        self.fqn()[1..].replace('/', ".")
    }
}

impl RosArgs {
    /// The node's namespace and name: the first `__node` rule for it (untargeted, or targeted
    /// at `default_name`) replaces the name, the first such `__ns` rule the namespace; node
    /// targets match the name the node was created with, as in rcl's `rcl_node_init`.
    pub fn node_identity(
        &self,
        default_namespace: &str,
        default_name: &str,
    ) -> Result<NodeIdentity, NameError> {
        names::validate_node_name(default_name)?;
        names::validate_namespace(default_namespace)?;
        let for_us = |r: &&RemapRule| r.node.as_deref().is_none_or(|n| n == default_name);
        let name = self
            .remaps
            .iter()
            .filter(for_us)
            .find_map(|r| match &r.kind {
                RemapKind::NodeName(n) => Some(n.clone()),
                _ => None,
            });
        let namespace = self
            .remaps
            .iter()
            .filter(for_us)
            .find_map(|r| match &r.kind {
                RemapKind::Namespace(ns) => Some(ns.clone()),
                _ => None,
            });
        Ok(NodeIdentity {
            namespace: namespace.unwrap_or_else(|| default_namespace.to_owned()),
            name: name.unwrap_or_else(|| default_name.to_owned()),
        })
    }

    /// The fully qualified name a node uses for topic `name`.
    pub fn resolve_topic(&self, node: &NodeIdentity, name: &str) -> Result<String, NameError> {
        self.resolve(NameKind::Topic, node, name)
    }

    /// The fully qualified name a node uses for service `name` (`~/pause`).
    pub fn resolve_service(&self, node: &NodeIdentity, name: &str) -> Result<String, NameError> {
        self.resolve(NameKind::Service, node, name)
    }

    /// Expand `name`, then apply the first remap rule (for this kind and node) whose expanded
    /// match equals it, as `rcl_remap_topic_name` does: a rule whose match cannot be expanded
    /// is skipped; node targets match the node's (resolved) name.
    pub fn resolve(
        &self,
        kind: NameKind,
        node: &NodeIdentity,
        name: &str,
    ) -> Result<String, NameError> {
        let expanded = expand_name(name, &node.name, &node.namespace)?;
        for rule in &self.remaps {
            let RemapKind::Name { scope, from, to } = &rule.kind else {
                continue;
            };
            let kind_ok = match scope {
                NameScope::Any => true,
                NameScope::Topic => kind == NameKind::Topic,
                NameScope::Service => kind == NameKind::Service,
            };
            if !kind_ok || rule.node.as_deref().is_some_and(|n| n != node.name) {
                continue;
            }
            if expand_name(from, &node.name, &node.namespace).ok().as_ref() == Some(&expanded) {
                return expand_name(to, &node.name, &node.namespace);
            }
        }
        Ok(expanded)
    }

    /// The parameter assignments that apply to `node`, in command-line order (so the last one
    /// for a name wins). `read_file(path, fqn)` reads one params file for the node with that
    /// fully qualified name, e.g. `msgs::params::read_params_file`.
    pub fn param_overrides<E>(
        &self,
        node: &NodeIdentity,
        mut read_file: impl FnMut(&Path, &str) -> Result<ParamMap, E>,
    ) -> Result<Vec<ParamOverride>, E> {
        let fqn = node.fqn();
        let mut out = Vec::new();
        for source in &self.params {
            match source {
                ParamSource::Override {
                    node: target,
                    name,
                    value,
                    argv_index,
                } => {
                    if target
                        .as_deref()
                        .is_none_or(|t| node_pattern_matches(t, &fqn))
                    {
                        out.push(ParamOverride {
                            name: name.clone(),
                            value: value.clone(),
                            source: OverrideSource::CommandLine,
                            argv_index: *argv_index,
                        });
                    }
                }
                ParamSource::File { path, argv_index } => {
                    for (name, value) in read_file(path, &fqn)? {
                        out.push(ParamOverride {
                            name,
                            value,
                            source: OverrideSource::ParamsFile(path.clone()),
                            argv_index: *argv_index,
                        });
                    }
                }
            }
        }
        Ok(out)
    }

    /// The default level: the last untargeted `--log-level`.
    pub fn default_log_level(&self) -> Option<LogLevel> {
        self.log_levels
            .iter()
            .rev()
            .find(|r| r.logger.is_none())
            .map(|r| r.level)
    }

    /// The level set for `logger` (`robot1.sim`) by the last `--log-level logger:=LEVEL`.
    pub fn logger_level(&self, logger: &str) -> Option<LogLevel> {
        self.log_levels
            .iter()
            .rev()
            .find(|r| r.logger.as_deref() == Some(logger))
            .map(|r| r.level)
    }
}

#[cfg(test)]
mod tests;
