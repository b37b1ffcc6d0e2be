//! ROS 2 parameter files (`--params-file`), read the way `ros2 run ... --ros-args
//! --params-file f.yaml` reads them: a mapping of node names or patterns (`sim`, `/sim`,
//! `/robot1/sim`, the wildcards `/**`, `/**/sim`, `/robot*/sim`: [`crate::ros_args::node_pattern_matches`])
//! to `ros__parameters` mappings. The node's own sections win over the wildcard ones (each
//! group in file order), so the file `ros2 param dump` writes (`/sim: ros__parameters: ...`)
//! is one.
//!
//! The file is bounded before it is parsed: at most [`MAX_FILE_BYTES`] are
//! read (so `/dev/zero` or a FIFO cannot exhaust memory), and nesting deeper
//! than [`MAX_DEPTH`] is refused by a linear pre-scan (the YAML parser's own
//! recursion limit is reached only after quadratic work). Every error is one
//! line naming the file and what is wrong.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Parameter values of one node, by name.
pub type ParamMap = BTreeMap<String, serde_yaml_ng::Value>;

/// The largest params file read, bytes (a real one is a few kB).
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// The deepest nesting (flow brackets, or indentation steps) accepted; a
/// params file needs about four levels.
pub const MAX_DEPTH: usize = 64;

/// Why a params file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ParamsFileError {
    /// The file could not be read.
    #[error("params file {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_FILE_BYTES`].
    #[error("params file {}: larger than the {max} byte limit", path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The limit, bytes.
        max: u64,
    },
    /// The text could not be used.
    #[error("params file {}: {source}", path.display())]
    Text {
        /// The file.
        path: PathBuf,
        /// What is wrong with its text.
        source: ParamsTextError,
    },
}

/// Why the text of a params file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ParamsTextError {
    /// Nested deeper than [`MAX_DEPTH`].
    #[error("malformed YAML: nested deeper than {max} levels at line {line}")]
    TooDeep {
        /// The first line past the limit (1-based).
        line: usize,
        /// The limit.
        max: usize,
    },
    /// Not YAML.
    #[error("malformed YAML: {0}")]
    Malformed(#[from] serde_yaml_ng::Error),
    /// YAML, but not a params file.
    #[error("{0}")]
    Shape(String),
}

/// A node's refused start-up configuration: the params file, one value
/// against its parameter's rule, or the node's own model (`E`: the control
/// law, the scenario) refusing the whole. Every node resolves its flags and
/// params file into this one error, so each message names its item the same way.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError<E: std::error::Error + 'static> {
    /// The params file could not be read or parsed.
    #[error(transparent)]
    ParamsFile(#[from] ParamsFileError),
    /// A value broke its parameter's rule.
    #[error(transparent)]
    Param(#[from] crate::param_table::ParamError),
    /// The node's model refused the configuration as a whole.
    #[error(transparent)]
    Model(E),
}

impl<E: std::error::Error + 'static> ConfigError<E> {
    /// The value of parameter `name` is refused for `reason`.
    pub fn param(name: &str, reason: impl Into<String>) -> Self {
        Self::Param(crate::param_table::ParamError::new(name, reason))
    }
}

/// Read the parameters for `node` (a name, or a fully qualified `/robot1/sim`) from a ROS 2
/// YAML file.
pub fn read_params_file(path: &Path, node: &str) -> Result<ParamMap, ParamsFileError> {
    let io = |source| ParamsFileError::Io {
        path: path.to_owned(),
        source,
    };
    let f = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    f.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(ParamsFileError::TooLarge {
            path: path.to_owned(),
            max: MAX_FILE_BYTES,
        });
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        io(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text ({e})"),
        ))
    })?;
    parse_params_yaml(&text, node).map_err(|source| ParamsFileError::Text {
        path: path.to_owned(),
        source,
    })
}

/// Refuse nesting deeper than `max`, in one pass over the text: flow
/// brackets outside quotes, and block indentation (each indented line
/// counts at most one level per column, so deep block nesting needs wide
/// indentation or many `- ` on one line).
fn check_depth(text: &str, max: usize) -> Result<(), ParamsTextError> {
    let mut flow = 0usize;
    for (i, line) in text.lines().enumerate() {
        let too_deep = || ParamsTextError::TooDeep { line: i + 1, max };
        let indent = line.len() - line.trim_start_matches([' ', '-', '?', ':']).len();
        if indent > max * 4 {
            return Err(too_deep());
        }
        let mut quote: Option<char> = None;
        for c in line.chars() {
            match (quote, c) {
                (Some(q), c) if c == q => quote = None,
                (Some(_), _) => {}
                (None, '\'' | '"') => quote = Some(c),
                (None, '#') => break,
                (None, '[' | '{') => {
                    flow += 1;
                    if flow > max {
                        return Err(too_deep());
                    }
                }
                (None, ']' | '}') => flow = flow.saturating_sub(1),
                _ => {}
            }
        }
    }
    Ok(())
}

/// Parse the text of a ROS 2 parameters YAML for `node` (`sim` or `/robot1/sim`).
pub fn parse_params_yaml(text: &str, node: &str) -> Result<ParamMap, ParamsTextError> {
    check_depth(text, MAX_DEPTH)?;
    let shape = |m: &str| ParamsTextError::Shape(m.to_owned());
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(text)?;
    let top = doc
        .as_mapping()
        .ok_or_else(|| shape("the top level must be a mapping of node names"))?;
    let fqn = format!("/{}", node.trim_start_matches('/'));
    // Wildcard sections first, then the node's own, each group in file order: the node's own
    // section is the more specific one and wins.
    let matching = |wild: bool| {
        let fqn = fqn.as_str();
        top.iter().filter_map(move |(k, section)| {
            let key = k.as_str()?;
            (key.contains('*') == wild && crate::ros_args::node_pattern_matches(key, fqn))
                .then_some((key, section))
        })
    };
    let mut out = ParamMap::new();
    for (key, section) in matching(true).chain(matching(false)) {
        let params = section
            .get("ros__parameters")
            .and_then(|p| p.as_mapping())
            .ok_or_else(|| {
                ParamsTextError::Shape(format!(
                    "'{}' needs a 'ros__parameters' mapping",
                    crate::param_table::truncate(key, crate::param_table::ECHO_LEN)
                ))
            })?;
        for (k, v) in params {
            let k = k
                .as_str()
                .ok_or_else(|| shape("parameter names must be strings"))?;
            out.insert(k.to_owned(), v.clone());
        }
    }
    Ok(out)
}

/// The standard `use_sim_time` parameter of a params file: `Some(b)` when
/// given as a bool, an error naming it when given as anything else.
pub fn use_sim_time(map: &ParamMap) -> Result<Option<bool>, crate::param_table::ParamError> {
    match map.get(USE_SIM_TIME) {
        None => Ok(None),
        Some(v) => v.as_bool().map(Some).ok_or_else(|| {
            crate::param_table::ParamError::new(USE_SIM_TIME, "expected true or false")
        }),
    }
}

/// The name of the standard parameter every ROS 2 node has.
pub const USE_SIM_TIME: &str = "use_sim_time";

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
        let dump = "/sim:\n  ros__parameters:\n    rate_hz: 30.0\n    use_sim_time: false\n";
        assert_eq!(parse_params_yaml(dump, "sim").unwrap().len(), 2);
    }

    #[test]
    fn errors_say_what_is_wrong() {
        let e = |y: &str| parse_params_yaml(y, "sim").unwrap_err().to_string();
        assert!(e("sim: [").contains("malformed"));
        assert!(e("- 1").contains("mapping"));
        assert!(e("sim: {x: 1}").contains("ros__parameters"));
        let e = read_params_file(Path::new("/nonexistent/p.yaml"), "sim")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/p.yaml"), "{e}");
    }

    #[test]
    fn an_endless_file_is_refused_after_the_limit() {
        let e = read_params_file(Path::new("/dev/zero"), "sim").unwrap_err();
        assert!(matches!(e, ParamsFileError::TooLarge { .. }), "{e}");
        assert!(e.to_string().contains("limit"), "{e}");
    }

    #[test]
    fn deep_nesting_is_refused_before_parsing() {
        let t = std::time::Instant::now();
        let flow = format!("sim: {}", "[".repeat(100_000));
        assert!(matches!(
            parse_params_yaml(&flow, "sim"),
            Err(ParamsTextError::TooDeep { .. })
        ));
        let block: String = (0..100_000).map(|_| "- ").collect::<String>() + "1";
        assert!(matches!(
            parse_params_yaml(&block, "sim"),
            Err(ParamsTextError::TooDeep { .. })
        ));
        let mut indented = String::new();
        for i in 0..2_000 {
            indented.push_str(&" ".repeat(i));
            indented.push_str("a:\n");
        }
        assert!(matches!(
            parse_params_yaml(&indented, "sim"),
            Err(ParamsTextError::TooDeep { .. })
        ));
        assert!(t.elapsed().as_secs_f64() < 1.0, "{:?}", t.elapsed());
        // Brackets in quoted strings and comments are text, not nesting.
        let ok = format!(
            "sim:\n  ros__parameters:\n    s: '{}' # {}\n",
            "[".repeat(200),
            "{".repeat(200)
        );
        assert!(parse_params_yaml(&ok, "sim").is_ok());
    }
}
