//! ROS 2 parameter files (`--params-file`), read the way `ros2 run ... --ros-args
//! --params-file f.yaml` reads them: a mapping of node names (`sim`, `/sim` or
//! the wildcard `/**`) to `ros__parameters` mappings. Later sections win
//! (`/**` first, then the node's own). Every error is one line naming the
//! file and what is wrong.

use std::collections::BTreeMap;
use std::path::Path;

/// Parameter values of one node, by name.
pub type ParamMap = BTreeMap<String, serde_yaml_ng::Value>;

/// Read the parameters for `node` from a ROS 2 YAML file.
pub fn read_params_file(path: &Path, node: &str) -> Result<ParamMap, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("params file {}: {e}", path.display()))?;
    parse_params_yaml(&text, node).map_err(|e| format!("params file {}: {e}", path.display()))
}

/// Parse the text of a ROS 2 parameters YAML for `node`.
pub fn parse_params_yaml(text: &str, node: &str) -> Result<ParamMap, String> {
    let doc: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(text).map_err(|e| format!("malformed YAML: {e}"))?;
    let top = doc
        .as_mapping()
        .ok_or("the top level must be a mapping of node names")?;
    let bare = node.trim_start_matches('/');
    let mut out = ParamMap::new();
    for key in ["/**".to_owned(), bare.to_owned(), format!("/{bare}")] {
        let Some(section) = top.get(key.as_str()) else {
            continue;
        };
        let params = section
            .get("ros__parameters")
            .and_then(|p| p.as_mapping())
            .ok_or_else(|| format!("'{key}' needs a 'ros__parameters' mapping"))?;
        for (k, v) in params {
            let k = k.as_str().ok_or("parameter names must be strings")?;
            out.insert(k.to_owned(), v.clone());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_section_overrides_the_wildcard() {
        let y =
            "/**:\n  ros__parameters:\n    a: 1\n    b: 2\nsim:\n  ros__parameters:\n    b: 3\n";
        let m = parse_params_yaml(y, "sim").unwrap();
        assert_eq!(m["a"].as_i64(), Some(1));
        assert_eq!(m["b"].as_i64(), Some(3));
        assert!(parse_params_yaml(y, "other").unwrap().contains_key("a"));
    }

    #[test]
    fn errors_say_what_is_wrong() {
        assert!(parse_params_yaml("sim: [", "sim")
            .unwrap_err()
            .contains("malformed"));
        assert!(parse_params_yaml("- 1", "sim")
            .unwrap_err()
            .contains("mapping"));
        assert!(parse_params_yaml("sim: {x: 1}", "sim")
            .unwrap_err()
            .contains("ros__parameters"));
        let e = read_params_file(Path::new("/nonexistent/p.yaml"), "sim").unwrap_err();
        assert!(e.contains("/nonexistent/p.yaml"), "{e}");
    }
}
