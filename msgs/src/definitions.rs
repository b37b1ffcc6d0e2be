//! `.msg` definitions (verbatim from the ROS 2 Kilted packages) and the rosbag2 `ros2msg` schema.
//!
//! [`ros2msg_schema`] reproduces `rosbag2_cpp::LocalMessageDefinitionSource::get_full_text`, which
//! is what `ros2 bag record` stores as the MCAP schema: the top-level `.msg` text, then for each
//! dependency (sorted by name, depth first, each type once) a newline, a line of 80 `=`, a line
//! `MSG: <name as written in the referencing .msg, with the package added if it was omitted>`
//! and that type's text.

use std::collections::BTreeSet;

/// `(full type name, .msg text)` for every message type of this crate.
pub const DEFINITIONS: [(&str, &str); 11] = [
    (
        "builtin_interfaces/msg/Time",
        include_str!("../defs/builtin_interfaces/msg/Time.msg"),
    ),
    (
        "std_msgs/msg/Header",
        include_str!("../defs/std_msgs/msg/Header.msg"),
    ),
    (
        "std_msgs/msg/String",
        include_str!("../defs/std_msgs/msg/String.msg"),
    ),
    (
        "sensor_msgs/msg/JointState",
        include_str!("../defs/sensor_msgs/msg/JointState.msg"),
    ),
    (
        "geometry_msgs/msg/Vector3",
        include_str!("../defs/geometry_msgs/msg/Vector3.msg"),
    ),
    (
        "geometry_msgs/msg/Wrench",
        include_str!("../defs/geometry_msgs/msg/Wrench.msg"),
    ),
    (
        "geometry_msgs/msg/WrenchStamped",
        include_str!("../defs/geometry_msgs/msg/WrenchStamped.msg"),
    ),
    (
        "rosgraph_msgs/msg/Clock",
        include_str!("../defs/rosgraph_msgs/msg/Clock.msg"),
    ),
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        include_str!("../defs/diagnostic_msgs/msg/DiagnosticArray.msg"),
    ),
    (
        "diagnostic_msgs/msg/DiagnosticStatus",
        include_str!("../defs/diagnostic_msgs/msg/DiagnosticStatus.msg"),
    ),
    (
        "diagnostic_msgs/msg/KeyValue",
        include_str!("../defs/diagnostic_msgs/msg/KeyValue.msg"),
    ),
];

/// `.srv` texts of the services of this crate.
pub const SERVICE_DEFINITIONS: [(&str, &str); 2] = [
    (
        "std_srvs/srv/Trigger",
        include_str!("../defs/std_srvs/srv/Trigger.srv"),
    ),
    (
        "std_srvs/srv/SetBool",
        include_str!("../defs/std_srvs/srv/SetBool.srv"),
    ),
];

/// The line that separates definitions in a `ros2msg` schema (80 `=`).
pub const SEPARATOR: &str =
    "================================================================================";

const PRIMITIVES: [&str; 14] = [
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string",
];

/// Error building a schema.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SchemaError {
    /// A type (or one of its dependencies) has no definition in this crate.
    #[error("no .msg definition known for {0:?}")]
    UnknownType(String),
}

/// Normalise `pkg/Type` or `pkg/msg/Type` to `pkg/msg/Type`.
pub fn normalize(type_name: &str) -> String {
    let parts: Vec<&str> = type_name.split('/').collect();
    match parts.as_slice() {
        [pkg, name] => format!("{pkg}/msg/{name}"),
        _ => type_name.to_string(),
    }
}

/// The `.msg` text of a type (`pkg/msg/Type` or `pkg/Type`), if this crate knows it.
pub fn definition(type_name: &str) -> Option<&'static str> {
    let full = normalize(type_name);
    DEFINITIONS
        .iter()
        .find(|(n, _)| *n == full)
        .map(|(_, text)| *text)
}

/// The dependencies of one `.msg` text, as rosbag2 parses them: the non-primitive field types,
/// with `package` prepended where the text omits it; sorted, unique.
pub fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
    let mut deps = BTreeSet::new();
    for line in text.lines() {
        let line = line.trim_start();
        let end = line
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '/'))
            .unwrap_or(line.len());
        let (ty, rest) = line.split_at(end);
        if ty.is_empty() || PRIMITIVES.contains(&ty) {
            continue;
        }
        // Optional array suffix, then mandatory whitespace (a field or constant follows).
        let rest = match rest.strip_prefix('[') {
            Some(r) => match r.find(']') {
                Some(i) => &r[i + 1..],
                None => continue,
            },
            None => rest,
        };
        if !rest.starts_with(char::is_whitespace) {
            continue;
        }
        if ty.contains('/') {
            deps.insert(ty.to_string());
        } else {
            deps.insert(format!("{package}/{ty}"));
        }
    }
    deps
}

/// The complete rosbag2 `ros2msg` schema text for `type_name`.
pub fn ros2msg_schema(type_name: &str) -> Result<String, SchemaError> {
    fn append(name: &str, seen: &mut BTreeSet<String>, depth: u32) -> Result<String, SchemaError> {
        let text = definition(name).ok_or_else(|| SchemaError::UnknownType(name.to_string()))?;
        if depth == 0 {
            return Err(SchemaError::UnknownType(name.to_string()));
        }
        let package = name.split('/').next().unwrap_or_default();
        let mut out = text.to_string();
        for dep in dependencies(text, package) {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(SEPARATOR);
                out.push_str("\nMSG: ");
                out.push_str(&dep);
                out.push('\n');
                out.push_str(&append(&dep, seen, depth - 1)?);
            }
        }
        Ok(out)
    }
    append(type_name, &mut BTreeSet::new(), 50)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_definition_has_a_schema() {
        for (name, text) in DEFINITIONS {
            let schema = ros2msg_schema(name).unwrap();
            assert!(schema.starts_with(text), "{name}");
        }
    }

    #[test]
    fn joint_state_schema_is_what_rosbag2_writes() {
        let s = ros2msg_schema("sensor_msgs/msg/JointState").unwrap();
        let sep = format!("\n{SEPARATOR}\n");
        let parts: Vec<&str> = s.split(&sep).collect();
        assert_eq!(parts.len(), 3);
        assert!(parts[1].starts_with("MSG: std_msgs/Header\n"));
        assert!(parts[2].starts_with("MSG: builtin_interfaces/Time\n"));
    }

    #[test]
    fn dependencies_sorted_and_unique() {
        let deps: Vec<String> = dependencies(
            definition("geometry_msgs/msg/Wrench").unwrap(),
            "geometry_msgs",
        )
        .into_iter()
        .collect();
        assert_eq!(deps, vec!["geometry_msgs/Vector3".to_string()]);
        let s = ros2msg_schema("diagnostic_msgs/msg/DiagnosticArray").unwrap();
        let headers: Vec<&str> = s.lines().filter(|l| l.starts_with("MSG: ")).collect();
        assert_eq!(
            headers,
            vec![
                "MSG: diagnostic_msgs/DiagnosticStatus",
                "MSG: diagnostic_msgs/KeyValue",
                "MSG: std_msgs/Header",
                "MSG: builtin_interfaces/Time",
            ]
        );
        let s = ros2msg_schema("geometry_msgs/msg/WrenchStamped").unwrap();
        let headers: Vec<&str> = s.lines().filter(|l| l.starts_with("MSG: ")).collect();
        assert_eq!(
            headers,
            vec![
                "MSG: geometry_msgs/Wrench",
                "MSG: geometry_msgs/Vector3",
                "MSG: std_msgs/Header",
                "MSG: builtin_interfaces/Time",
            ]
        );
    }

    #[test]
    fn unknown_type_is_an_error() {
        assert!(ros2msg_schema("foo_msgs/msg/Bar").is_err());
        assert_eq!(
            definition("std_msgs/String"),
            definition("std_msgs/msg/String")
        );
    }
}
