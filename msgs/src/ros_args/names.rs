//! ROS 2 names the way rcl checks and resolves them: validation of node names, namespaces and
//! topic/service names (rmw's `rmw_validate_node_name` / `rmw_validate_namespace` /
//! `rmw_validate_full_topic_name` and rcl's `rcl_validate_topic_name`), expansion of relative,
//! private (`~`) and substituted (`{node}`, `{ns}`, `{namespace}`) names into fully qualified
//! ones (`rcl_expand_topic_name`), and the node-name patterns of parameter files (`/**`,
//! `/robot1/*`, `/**/sim`).
//!
//! Rules, from the ROS 2 design article "Topic and Service name mapping to DDS" and rcl:
//! * a name is made of tokens separated by `/`; a token has only `[A-Za-z0-9_]` and does not
//!   start with a digit; no empty token (so no `//`), no trailing `/`;
//! * a node name is one token (at most 255 characters);
//! * a namespace is `/` or `/tok/tok...`;
//! * before expansion a name may start with `~` (then `~` alone or `~/...`) and may hold
//!   balanced `{sub}` substitutions.
//!
//! The design article also forbids repeated underscores, but rcl does not check it, so neither
//! does this module (ros2-client's `Name::parse` does, and refuses such a name on its own).

use std::fmt;

/// What kind of name failed a check (for the error line).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameKind {
    /// A node's base name (`sim`).
    Node,
    /// A node namespace (`/robot1`).
    Namespace,
    /// A topic or service name, before or after expansion.
    Topic,
}

impl fmt::Display for NameKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            NameKind::Node => "node name",
            NameKind::Namespace => "namespace",
            NameKind::Topic => "topic or service name",
        })
    }
}

/// Why a name is invalid.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NameProblem {
    /// The name is empty.
    Empty,
    /// A character outside `[A-Za-z0-9_/]` (plus `~{}` where allowed).
    BadChar(char),
    /// A token starts with a digit.
    TokenStartsWithDigit,
    /// `//` somewhere.
    RepeatedSlash,
    /// Ends with `/`.
    TrailingSlash,
    /// Must start with `/`.
    NotAbsolute,
    /// `~` not at the start, or not followed by `/`.
    MisplacedTilde,
    /// `{` without `}` or the reverse, or a nested brace.
    UnbalancedBrace,
    /// A `{sub}` other than `{node}`, `{ns}`, `{namespace}`.
    UnknownSubstitution(String),
    /// Longer than the limit.
    TooLong(usize),
}

impl fmt::Display for NameProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NameProblem::Empty => write!(f, "it is empty"),
            NameProblem::BadChar(c) => write!(f, "character {c:?} is not allowed"),
            NameProblem::TokenStartsWithDigit => write!(f, "a token starts with a digit"),
            NameProblem::RepeatedSlash => write!(f, "it contains '//'"),
            NameProblem::TrailingSlash => write!(f, "it ends with '/'"),
            NameProblem::NotAbsolute => write!(f, "it must start with '/'"),
            NameProblem::MisplacedTilde => {
                write!(f, "'~' may only start the name, as '~' or '~/...'")
            }
            NameProblem::UnbalancedBrace => write!(f, "its braces are unbalanced"),
            NameProblem::UnknownSubstitution(s) => {
                write!(
                    f,
                    "unknown substitution '{{{s}}}' (known: node, ns, namespace)"
                )
            }
            NameProblem::TooLong(max) => write!(f, "it is longer than {max} characters"),
        }
    }
}

/// An invalid ROS name: which kind, the name, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid {kind} '{name}': {problem}")]
pub struct NameError {
    /// What the name was meant to be.
    pub kind: NameKind,
    /// The offending name.
    pub name: String,
    /// The rule it breaks.
    pub problem: NameProblem,
}

/// rmw's limit for node names.
pub const NODE_NAME_MAX_LEN: usize = 255;

fn err(kind: NameKind, name: &str, problem: NameProblem) -> NameError {
    NameError {
        kind,
        name: name.to_owned(),
        problem,
    }
}

fn is_token_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Check `/`-separated tokens of an already absolute name (`rest` is the part after the
/// leading `/`).
fn check_tokens(kind: NameKind, name: &str, rest: &str) -> Result<(), NameError> {
    if let Some(c) = rest.chars().find(|c| !(is_token_char(*c) || *c == '/')) {
        return Err(err(kind, name, NameProblem::BadChar(c)));
    }
    if rest.ends_with('/') {
        return Err(err(kind, name, NameProblem::TrailingSlash));
    }
    for tok in rest.split('/') {
        if tok.is_empty() {
            return Err(err(kind, name, NameProblem::RepeatedSlash));
        }
        if tok.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(err(kind, name, NameProblem::TokenStartsWithDigit));
        }
    }
    Ok(())
}

/// A node base name: one token, `[A-Za-z0-9_]`, not starting with a digit.
pub fn validate_node_name(name: &str) -> Result<(), NameError> {
    let kind = NameKind::Node;
    if name.is_empty() {
        return Err(err(kind, name, NameProblem::Empty));
    }
    if let Some(c) = name.chars().find(|c| !is_token_char(*c)) {
        return Err(err(kind, name, NameProblem::BadChar(c)));
    }
    if name.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(err(kind, name, NameProblem::TokenStartsWithDigit));
    }
    if name.len() > NODE_NAME_MAX_LEN {
        return Err(err(kind, name, NameProblem::TooLong(NODE_NAME_MAX_LEN)));
    }
    Ok(())
}

/// A node namespace: `/` or absolute tokens (`/robot1`, `/fleet/robot1`).
pub fn validate_namespace(ns: &str) -> Result<(), NameError> {
    let kind = NameKind::Namespace;
    match ns.strip_prefix('/') {
        None if ns.is_empty() => Err(err(kind, ns, NameProblem::Empty)),
        None => Err(err(kind, ns, NameProblem::NotAbsolute)),
        Some("") => Ok(()),
        Some(rest) => check_tokens(kind, ns, rest),
    }
}

/// A fully qualified (expanded) topic or service name: `/tok/.../tok`, not `/` alone.
pub fn validate_full_name(name: &str) -> Result<(), NameError> {
    let kind = NameKind::Topic;
    match name.strip_prefix('/') {
        None if name.is_empty() => Err(err(kind, name, NameProblem::Empty)),
        None => Err(err(kind, name, NameProblem::NotAbsolute)),
        Some("") => Err(err(kind, name, NameProblem::Empty)),
        Some(rest) => check_tokens(kind, name, rest),
    }
}

/// A topic or service name as a user writes it (relative, absolute, `~/...`, `{sub}`),
/// before expansion (`rcl_validate_topic_name`).
pub fn validate_topic_name(name: &str) -> Result<(), NameError> {
    let kind = NameKind::Topic;
    if name.is_empty() {
        return Err(err(kind, name, NameProblem::Empty));
    }
    let mut in_brace = false;
    for (i, c) in name.char_indices() {
        match c {
            '~' if i != 0 => return Err(err(kind, name, NameProblem::MisplacedTilde)),
            '~' => {}
            '{' if in_brace => return Err(err(kind, name, NameProblem::UnbalancedBrace)),
            '{' => in_brace = true,
            '}' if !in_brace => return Err(err(kind, name, NameProblem::UnbalancedBrace)),
            '}' => in_brace = false,
            '/' if in_brace => return Err(err(kind, name, NameProblem::BadChar('/'))),
            c if is_token_char(c) || c == '/' => {}
            c => return Err(err(kind, name, NameProblem::BadChar(c))),
        }
    }
    if in_brace {
        return Err(err(kind, name, NameProblem::UnbalancedBrace));
    }
    if name.len() > 1 && name.starts_with('~') && !name.starts_with("~/") {
        return Err(err(kind, name, NameProblem::MisplacedTilde));
    }
    if name.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(err(kind, name, NameProblem::TokenStartsWithDigit));
    }
    if name.ends_with('/') {
        return Err(err(kind, name, NameProblem::TrailingSlash));
    }
    if name.contains("//") {
        return Err(err(kind, name, NameProblem::RepeatedSlash));
    }
    Ok(())
}

/// The fully qualified name of a node: `/ns/name` (`/name` in the root namespace).
pub fn node_fqn(namespace: &str, node_name: &str) -> String {
    if namespace == "/" {
        format!("/{node_name}")
    } else {
        format!("{namespace}/{node_name}")
    }
}

/// Expand a topic or service name into a fully qualified one (`rcl_expand_topic_name`):
/// `~` becomes the node's FQN, `{node}` its name, `{ns}`/`{namespace}` its namespace, and a
/// relative result goes under the namespace. The result is validated.
///
/// `joint_states` in `/robot1` → `/robot1/joint_states`; `/clock` → `/clock`;
/// `~/pause` for `/robot1/sim` → `/robot1/sim/pause`.
pub fn expand_name(name: &str, node_name: &str, namespace: &str) -> Result<String, NameError> {
    validate_topic_name(name)?;
    let fqn = node_fqn(namespace, node_name);
    let mut out = match name.strip_prefix('~') {
        Some(rest) => format!("{fqn}{rest}"),
        None => name.to_owned(),
    };
    while let Some(open) = out.find('{') {
        // validate_topic_name guarantees the matching '}'.
        let close = open + out[open..].find('}').unwrap_or(out.len() - open);
        let key = &out[open + 1..close];
        let value = match key {
            "node" => node_name,
            "ns" | "namespace" => namespace,
            other => {
                return Err(err(
                    NameKind::Topic,
                    name,
                    NameProblem::UnknownSubstitution(other.to_owned()),
                ))
            }
        };
        out.replace_range(open..=close, value);
    }
    if !out.starts_with('/') {
        out = if namespace == "/" {
            format!("/{out}")
        } else {
            format!("{namespace}/{out}")
        };
    }
    validate_full_name(&out).map_err(|e| NameError {
        name: if out == name {
            e.name
        } else {
            format!("{name}' (expanded to '{out}")
        },
        ..e
    })?;
    Ok(out)
}

/// Does a parameter-file node key (`sim`, `/robot1/sim`, `/**`, `/**/sim`, `/robot1/*`,
/// `/robot*/sim`) select the node with fully qualified name `fqn`? As in rclcpp: a key without
/// a leading `/` gets one (so `sim` selects only `/sim`, not `/robot1/sim`), a `**` token
/// matches any number of tokens (also none), a `*` inside a token matches any run of token
/// characters.
pub fn node_pattern_matches(pattern: &str, fqn: &str) -> bool {
    let pattern = pattern.strip_prefix('/').unwrap_or(pattern);
    let fqn = fqn.strip_prefix('/').unwrap_or(fqn);
    let pat: Vec<&str> = pattern.split('/').collect();
    let name: Vec<&str> = fqn.split('/').collect();
    tokens_match(&pat, &name)
}

fn tokens_match(pat: &[&str], name: &[&str]) -> bool {
    match pat.split_first() {
        None => name.is_empty(),
        Some((&"**", rest)) => (0..=name.len()).any(|skip| tokens_match(rest, &name[skip..])),
        Some((p, rest)) => match name.split_first() {
            Some((n, name_rest)) => glob_token(p, n) && tokens_match(rest, name_rest),
            None => false,
        },
    }
}

/// `*` within one token: any run of characters.
fn glob_token(pat: &str, tok: &str) -> bool {
    match pat.split_once('*') {
        None => pat == tok,
        Some((head, tail)) => {
            let Some(after) = tok.strip_prefix(head) else {
                return false;
            };
            (0..=after.len())
                .filter(|i| after.is_char_boundary(*i))
                .any(|i| glob_token(tail, &after[i..]))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_names() {
        for ok in ["sim", "_sim", "sim2", "a_b"] {
            assert_eq!(validate_node_name(ok), Ok(()), "{ok}");
        }
        let cases: [(&str, NameProblem); 5] = [
            ("", NameProblem::Empty),
            ("2sim", NameProblem::TokenStartsWithDigit),
            ("a/b", NameProblem::BadChar('/')),
            ("a-b", NameProblem::BadChar('-')),
            ("~", NameProblem::BadChar('~')),
        ];
        for (name, problem) in cases {
            assert_eq!(
                validate_node_name(name).unwrap_err().problem,
                problem,
                "{name}"
            );
        }
        let long = "a".repeat(NODE_NAME_MAX_LEN + 1);
        assert!(validate_node_name(&long).is_err());
    }

    #[test]
    fn namespaces() {
        for ok in ["/", "/robot1", "/fleet/robot_1", "/_a"] {
            assert_eq!(validate_namespace(ok), Ok(()), "{ok}");
        }
        let cases: [(&str, NameProblem); 7] = [
            ("", NameProblem::Empty),
            ("robot1", NameProblem::NotAbsolute),
            ("/robot1/", NameProblem::TrailingSlash),
            ("//robot1", NameProblem::RepeatedSlash),
            ("/a//b", NameProblem::RepeatedSlash),
            ("/1robot", NameProblem::TokenStartsWithDigit),
            ("/ro-bot", NameProblem::BadChar('-')),
        ];
        for (ns, problem) in cases {
            assert_eq!(validate_namespace(ns).unwrap_err().problem, problem, "{ns}");
        }
        assert_eq!(
            validate_namespace("/robot1/").unwrap_err().to_string(),
            "invalid namespace '/robot1/': it ends with '/'"
        );
    }

    #[test]
    fn user_topic_names() {
        for ok in ["a", "/a", "~", "~/a", "a/b", "{node}/a", "/a/{ns}"] {
            assert_eq!(validate_topic_name(ok), Ok(()), "{ok}");
        }
        let cases: [(&str, NameProblem); 9] = [
            ("", NameProblem::Empty),
            ("a~", NameProblem::MisplacedTilde),
            ("~a", NameProblem::MisplacedTilde),
            ("{a", NameProblem::UnbalancedBrace),
            ("a}", NameProblem::UnbalancedBrace),
            ("1a", NameProblem::TokenStartsWithDigit),
            ("a/", NameProblem::TrailingSlash),
            ("a//b", NameProblem::RepeatedSlash),
            ("a b", NameProblem::BadChar(' ')),
        ];
        for (name, problem) in cases {
            assert_eq!(
                validate_topic_name(name).unwrap_err().problem,
                problem,
                "{name}"
            );
        }
    }

    #[test]
    fn expansion_follows_rcl() {
        let cases = [
            ("joint_states", "sim", "/robot1", "/robot1/joint_states"),
            ("joint_states", "sim", "/", "/joint_states"),
            ("/clock", "sim", "/robot1", "/clock"),
            ("~/pause", "sim", "/robot1", "/robot1/sim/pause"),
            ("~/pause", "sim", "/", "/sim/pause"),
            ("~", "sim", "/robot1", "/robot1/sim"),
            ("a/b", "sim", "/fleet/r1", "/fleet/r1/a/b"),
            ("{node}/state", "lqr", "/robot1", "/robot1/lqr/state"),
            ("{ns}/x", "lqr", "/robot1", "/robot1/x"),
            ("/{namespace}_x/y", "lqr", "/", "//_x/y"),
        ];
        for (name, node, ns, want) in cases {
            let got = expand_name(name, node, ns);
            if want.contains("//") {
                assert!(got.is_err(), "{name} in {ns} -> {got:?}");
            } else {
                assert_eq!(got.as_deref(), Ok(want), "{name} in {ns}");
            }
        }
        let e = expand_name("{robot}/x", "sim", "/").unwrap_err();
        assert_eq!(e.problem, NameProblem::UnknownSubstitution("robot".into()));
        // A relative name whose token starts with a digit after a namespace is still invalid.
        assert!(expand_name("a/2b", "sim", "/robot1").is_err());
    }

    #[test]
    fn fqn() {
        assert_eq!(node_fqn("/", "sim"), "/sim");
        assert_eq!(node_fqn("/robot1", "sim"), "/robot1/sim");
    }

    #[test]
    fn params_file_node_patterns() {
        let cases = [
            ("/**", "/sim", true),
            ("/**", "/robot1/sim", true),
            ("sim", "/sim", true),
            ("sim", "/robot1/sim", false),
            ("/sim", "/robot1/sim", false),
            ("/robot1/sim", "/robot1/sim", true),
            ("robot1/sim", "/robot1/sim", true),
            ("/robot2/sim", "/robot1/sim", false),
            ("/**/sim", "/sim", true),
            ("/**/sim", "/fleet/robot1/sim", true),
            ("/**/sim", "/robot1/lqr", false),
            ("/robot1/*", "/robot1/lqr", true),
            ("/robot1/*", "/robot1/x/lqr", false),
            ("/robot*/sim", "/robot12/sim", true),
            ("/robot*/sim", "/fleet/sim", false),
            ("/robot1/**", "/robot1/sim", true),
        ];
        for (pattern, fqn, want) in cases {
            assert_eq!(
                node_pattern_matches(pattern, fqn),
                want,
                "{pattern} vs {fqn}"
            );
        }
    }
}
