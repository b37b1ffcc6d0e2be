//! Splitting a command line into the program's own arguments and its `--ros-args` sections,
//! with rcl's rules (`rcl_parse_arguments`): a section starts at `--ros-args` and runs to the
//! next `--` (which is consumed) or the end of the line; several sections may appear; a `--`
//! outside a section belongs to the program; a `--ros-args` inside a section is a no-op.

use std::path::PathBuf;

use super::names::{validate_namespace, validate_node_name, validate_topic_name};
use super::value::parse_param_value;
use super::{
    LogLevel, LogLevelRule, NameScope, ParamSource, RemapKind, RemapRule, RosArgs, RosArgsError,
    SplitArgs,
};

const ROS_ARGS: &str = "--ros-args";
const END: &str = "--";

/// rcl flags this stack does not implement: refused by name rather than half-honoured.
/// The bool says whether the flag takes a value (so the error can name it either way).
const UNSUPPORTED: [(&str, bool); 11] = [
    ("--enclave", true),
    ("-e", true),
    ("--log-config-file", true),
    ("--log-file-name", true),
    ("--enable-rosout-logs", false),
    ("--disable-rosout-logs", false),
    ("--enable-stdout-logs", false),
    ("--disable-stdout-logs", false),
    ("--enable-external-lib-logs", false),
    ("--disable-external-lib-logs", false),
    ("--remap-file", true),
];

/// Split `argv` (program name first, as `std::env::args()` gives it).
pub fn split_ros_args<I, S>(argv: I) -> Result<SplitArgs, RosArgsError>
where
    I: IntoIterator<Item = S>,
    S: Into<String>,
{
    let argv: Vec<String> = argv.into_iter().map(Into::into).collect();
    let mut own = Vec::new();
    let mut own_argv_index = Vec::new();
    let mut ros = RosArgs::default();
    let mut in_section = false;
    let mut i = 0;
    while i < argv.len() {
        let arg = argv[i].as_str();
        if i == 0 || !in_section {
            if i > 0 && arg == ROS_ARGS {
                in_section = true;
            } else {
                own.push(argv[i].clone());
                own_argv_index.push(i);
            }
            i += 1;
            continue;
        }
        match arg {
            END => in_section = false,
            ROS_ARGS => {}
            "-r" | "--remap" => {
                let rule = value_of(&argv, i)?;
                ros.remaps.push(parse_remap(rule, i)?);
                i += 1;
            }
            "-p" | "--param" => {
                let rule = value_of(&argv, i)?;
                ros.params.push(parse_param(rule, i)?);
                i += 1;
            }
            "--params-file" => {
                let path = value_of(&argv, i)?;
                ros.params.push(ParamSource::File {
                    path: PathBuf::from(path),
                    argv_index: i,
                });
                i += 1;
            }
            "--log-level" => {
                let rule = value_of(&argv, i)?;
                ros.log_levels.push(parse_log_level(rule, i)?);
                i += 1;
            }
            other => {
                let name = other.split_once('=').map_or(other, |(flag, _)| flag);
                return Err(match UNSUPPORTED.iter().find(|(f, _)| *f == name) {
                    Some((flag, _)) => RosArgsError::Unsupported {
                        flag: (*flag).to_owned(),
                    },
                    None => RosArgsError::Unknown(other.to_owned()),
                });
            }
        }
        i += 1;
    }
    Ok(SplitArgs {
        own,
        own_argv_index,
        ros,
    })
}

/// The argument after the flag at `i`, which must exist and not be `--`.
fn value_of(argv: &[String], i: usize) -> Result<&str, RosArgsError> {
    match argv.get(i + 1).map(String::as_str) {
        Some(v) if v != END && v != ROS_ARGS => Ok(v),
        _ => Err(RosArgsError::MissingValue {
            flag: argv[i].clone(),
        }),
    }
}

/// `[node:]match:=replacement`, where the node prefix is one node-name token. The match may
/// carry rcl's `rostopic://` / `rosservice://` scheme to apply to one kind of name only.
fn parse_remap(rule: &str, argv_index: usize) -> Result<RemapRule, RosArgsError> {
    let bad = |reason: String| RosArgsError::BadRemap {
        rule: rule.to_owned(),
        reason,
    };
    let (lhs, replacement) = rule
        .split_once(":=")
        .ok_or_else(|| bad("expected FROM:=TO or NODE:FROM:=TO".to_owned()))?;
    let (node, from) = split_node_prefix(lhs).map_err(|e| bad(e.to_string()))?;
    let kind = match from {
        "__ns" => {
            validate_namespace(replacement).map_err(|e| bad(e.to_string()))?;
            RemapKind::Namespace(replacement.to_owned())
        }
        "__node" | "__name" => {
            validate_node_name(replacement).map_err(|e| bad(e.to_string()))?;
            RemapKind::NodeName(replacement.to_owned())
        }
        _ => {
            let (scope, from) = if let Some(f) = from.strip_prefix("rostopic://") {
                (NameScope::Topic, f)
            } else if let Some(f) = from.strip_prefix("rosservice://") {
                (NameScope::Service, f)
            } else {
                (NameScope::Any, from)
            };
            validate_topic_name(from).map_err(|e| bad(e.to_string()))?;
            validate_topic_name(replacement).map_err(|e| bad(e.to_string()))?;
            RemapKind::Name {
                scope,
                from: from.to_owned(),
                to: replacement.to_owned(),
            }
        }
    };
    Ok(RemapRule {
        node,
        kind,
        argv_index,
    })
}

/// Split `node:rest` when `rest` is not a URL scheme (`rostopic://x`); the node is validated.
fn split_node_prefix(lhs: &str) -> Result<(Option<String>, &str), super::names::NameError> {
    match lhs.split_once(':') {
        Some((node, rest)) if !rest.starts_with("//") => {
            validate_node_name(node)?;
            Ok((Some(node.to_owned()), rest))
        }
        _ => Ok((None, lhs)),
    }
}

/// `[node:]name:=value`: parameter names are `.`-separated tokens of `[A-Za-z0-9_]`.
fn parse_param(rule: &str, argv_index: usize) -> Result<ParamSource, RosArgsError> {
    let bad = |reason: String| RosArgsError::BadParam {
        rule: rule.to_owned(),
        reason,
    };
    let (lhs, text) = rule
        .split_once(":=")
        .ok_or_else(|| bad("expected NAME:=VALUE or NODE:NAME:=VALUE".to_owned()))?;
    let (node, name) = match lhs.split_once(':') {
        Some((node, name)) => (Some(node.to_owned()), name),
        None => (None, lhs),
    };
    let token_ok =
        |t: &str| !t.is_empty() && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !name.split('.').all(token_ok) {
        return Err(bad(format!(
            "'{name}' is not a parameter name (tokens of [A-Za-z0-9_] separated by '.')"
        )));
    }
    if let Some(node) = &node {
        // A node target is a node name or a params-file style pattern (`/robot1/sim`, `/**`).
        if !node
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '/' | '*'))
            || node.is_empty()
        {
            return Err(bad(format!("'{node}' is not a node name")));
        }
    }
    let value = parse_param_value(text).map_err(|e| bad(e.to_string()))?;
    Ok(ParamSource::Override {
        node,
        name: name.to_owned(),
        value,
        argv_index,
    })
}

/// `LEVEL` or `LOGGER:=LEVEL`, levels case-insensitive as in rcutils.
fn parse_log_level(rule: &str, argv_index: usize) -> Result<LogLevelRule, RosArgsError> {
    let (logger, level) = match rule.split_once(":=") {
        Some((logger, level)) if !logger.is_empty() => (Some(logger.to_owned()), level),
        Some(_) => return Err(RosArgsError::BadLogLevel(rule.to_owned())),
        None => (None, rule),
    };
    let level = match level.to_ascii_lowercase().as_str() {
        "unset" => LogLevel::Unset,
        "debug" => LogLevel::Debug,
        "info" => LogLevel::Info,
        "warn" | "warning" => LogLevel::Warn,
        "error" => LogLevel::Error,
        "fatal" => LogLevel::Fatal,
        _ => return Err(RosArgsError::BadLogLevel(rule.to_owned())),
    };
    Ok(LogLevelRule {
        logger,
        level,
        argv_index,
    })
}
