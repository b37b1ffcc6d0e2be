//! Declarative parameter tables: one [`ParamSpec`] per parameter of a node,
//! with its name, type, default, unit, description, allowed range or set,
//! whether it is read-only (fixed at start-up) or settable at run time, and
//! how the node applies it.
//!
//! Every path a value can take goes through the same spec: the command-line
//! flag and the params-file key at start-up ([`ParamSpec::check`],
//! [`ParamSpec::from_yaml`]), a `set_parameters` request at run time (the
//! same [`ParamSpec::check`]), and the `rcl_interfaces` declaration
//! ([`ParamSpec::descriptor`], what `describe_parameters` answers).
//!
//! Enumerated parameters are typed through [`Choice`]: the names a value may
//! take are written once, on the enum, and used for the flag parser, the
//! params file, the run-time check and the descriptor.

use ros2_client::parameters::{NumericRange, ParameterDescriptor, ParameterType};
use ros2_client::ParameterValue;

/// The longest name (controller, joint, node) a parameter accepts, bytes.
///
/// ROS names have no hard limit, but every name of this stack is a node name
/// or a `frame_id` echoed in logs and diagnostics; 64 keeps those readable and
/// bounds what a refusal can echo.
pub const MAX_NAME_LEN: usize = 64;

/// The longest free-text parameter value (such as `impulse_at`), bytes.
pub const MAX_TEXT_LEN: usize = 4096;

/// At most this many characters of a refused value are echoed in a reason.
pub const ECHO_LEN: usize = 40;

/// A refused parameter value, with what the rule says.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter '{name}': {reason}")]
pub struct ParamError {
    /// The parameter's name.
    pub name: String,
    /// Why the value was refused (bounded: input is echoed truncated).
    pub reason: String,
}

impl ParamError {
    /// A refusal of `name` for `reason`.
    pub fn new(name: &str, reason: impl Into<String>) -> Self {
        Self {
            name: truncate(name, MAX_NAME_LEN).into_owned(),
            reason: reason.into(),
        }
    }
}

/// `s` cut to at most `max` characters, with `…` when cut, for echoing input.
pub fn truncate(s: &str, max: usize) -> std::borrow::Cow<'_, str> {
    match s.char_indices().nth(max) {
        None => s.into(),
        Some((i, _)) => format!("{}…", &s[..i]).into(),
    }
}

/// The ROS type of a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// `bool`
    Bool,
    /// `integer` (i64)
    Integer,
    /// `double` (f64)
    Double,
    /// `string`
    String,
    /// `double[]`
    DoubleArray,
}

impl ParamKind {
    fn ros_type(self) -> ParameterType {
        match self {
            ParamKind::Bool => ParameterType::Bool,
            ParamKind::Integer => ParameterType::Integer,
            ParamKind::Double => ParameterType::Double,
            ParamKind::String => ParameterType::String,
            ParamKind::DoubleArray => ParameterType::DoubleArray,
        }
    }

    fn label(self) -> &'static str {
        match self {
            ParamKind::Bool => "a bool",
            ParamKind::Integer => "an integer",
            ParamKind::Double => "a double",
            ParamKind::String => "a string",
            ParamKind::DoubleArray => "a double array",
        }
    }
}

/// A parameter's default value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Default {
    /// A boolean.
    Bool(bool),
    /// An integer.
    Integer(i64),
    /// A double.
    Double(f64),
    /// A string.
    Str(&'static str),
    /// A double array.
    DoubleArray(&'static [f64]),
    /// No value unless given (an optional flag).
    Unset,
    /// Computed from other parameters; the text says how.
    Derived(&'static str),
}

/// What values a parameter accepts, beyond its type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    /// Any value of the type (doubles must still be finite).
    Any,
    /// An integer in `min..=max`.
    IntRange {
        /// Smallest allowed value.
        min: i64,
        /// Largest allowed value.
        max: i64,
    },
    /// A finite double in `[min, max]`, or `(min, max]` when `min_open`.
    FloatRange {
        /// Lower bound.
        min: f64,
        /// Upper bound (inclusive).
        max: f64,
        /// Whether `min` itself is excluded.
        min_open: bool,
    },
    /// One of these names (see [`Choice`]).
    OneOf(&'static [&'static str]),
    /// A ROS-name-like string: ASCII letter first, then letters, digits or
    /// `_`, at most [`MAX_NAME_LEN`] bytes; empty allowed when `empty_ok`.
    Name {
        /// Whether the empty string is allowed (meaning "none").
        empty_ok: bool,
    },
    /// Free text of at most [`MAX_TEXT_LEN`] bytes.
    Text,
    /// A double array of one of these lengths, all finite.
    ArrayLen(&'static [usize]),
}

/// Whether a parameter may change once the node runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Fixed at start-up (flag or params file); `read_only` in the descriptor.
    ReadOnly,
    /// Settable at run time with `ros2 param set`.
    Runtime,
}

/// One parameter of a node. `A` says how the node applies a value.
#[derive(Debug, Clone, Copy)]
pub struct ParamSpec<A: 'static> {
    /// The parameter name, also its params-file key.
    pub name: &'static str,
    /// Its ROS type.
    pub kind: ParamKind,
    /// Its default.
    pub default: Default,
    /// Its unit (`""` for none), shown in the description.
    pub unit: &'static str,
    /// What it means.
    pub description: &'static str,
    /// Allowed values.
    pub rule: Rule,
    /// Read-only or run-time.
    pub access: Access,
    /// Whether it is declared on the node's parameter services (otherwise a
    /// start-up flag / params-file key only).
    pub declared: bool,
    /// How the node applies a value.
    pub apply: A,
}

/// A table row, one argument per column in the column order of
/// [`ParamSpec`] (so each table reads as a table).
#[allow(clippy::too_many_arguments)]
pub const fn spec<A>(
    name: &'static str,
    kind: ParamKind,
    default: Default,
    unit: &'static str,
    description: &'static str,
    rule: Rule,
    access: Access,
    declared: bool,
    apply: A,
) -> ParamSpec<A> {
    ParamSpec {
        name,
        kind,
        default,
        unit,
        description,
        rule,
        access,
        declared,
        apply,
    }
}

/// The largest control rate a node accepts, Hz (the sim's `rate_hz` and a
/// controller's design rate share the limit).
pub const MAX_RATE_HZ: f64 = 100_000.0;

fn is_name(s: &str) -> bool {
    s.len() <= MAX_NAME_LEN
        && s.starts_with(|c: char| c.is_ascii_alphabetic())
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

impl<A> ParamSpec<A> {
    fn err(&self, reason: impl Into<String>) -> ParamError {
        ParamError::new(self.name, reason)
    }

    /// Check `value` against the type and rule (the one rule for the flag,
    /// the params file and a run-time set).
    pub fn check(&self, value: &ParameterValue) -> Result<(), ParamError> {
        use ParameterValue as V;
        let type_ok = matches!(
            (self.kind, value),
            (ParamKind::Bool, V::Boolean(_))
                | (ParamKind::Integer, V::Integer(_))
                | (ParamKind::Double, V::Double(_))
                | (ParamKind::String, V::String(_))
                | (ParamKind::DoubleArray, V::DoubleArray(_))
        );
        if !type_ok {
            return Err(self.err(format!(
                "expected {}, got {}",
                self.kind.label(),
                describe_value(value)
            )));
        }
        match (self.rule, value) {
            (_, V::Double(d)) if !d.is_finite() => {
                Err(self.err(format!("must be finite, got {d}")))
            }
            (Rule::IntRange { min, max }, V::Integer(n)) if !(min..=max).contains(n) => {
                Err(self.err(format!("must be in {min}..={max}, got {n}")))
            }
            (Rule::FloatRange { min, max, min_open }, V::Double(d))
                if *d > max || *d < min || (min_open && *d == min) =>
            {
                Err(self.err(format!("must be {}, got {d}", range_text(min, max, min_open))))
            }
            (Rule::OneOf(names), V::String(s)) if !names.contains(&s.as_str()) => {
                Err(self.err(format!(
                    "unknown value '{}' (expected {})",
                    truncate(s, ECHO_LEN),
                    names.join(" | ")
                )))
            }
            (Rule::Name { empty_ok }, V::String(s)) if !(s.is_empty() && empty_ok || is_name(s)) => {
                Err(self.err(format!(
                    "'{}' is not a name (an ASCII letter, then letters, digits or '_', at most {MAX_NAME_LEN} bytes{})",
                    truncate(s, ECHO_LEN),
                    if empty_ok { "; empty for none" } else { "" }
                )))
            }
            (Rule::Text, V::String(s)) if s.len() > MAX_TEXT_LEN => Err(self.err(format!(
                "{} bytes is over the {MAX_TEXT_LEN}-byte limit",
                s.len()
            ))),
            (Rule::ArrayLen(lens), V::DoubleArray(a)) if !lens.contains(&a.len()) => {
                Err(self.err(format!(
                    "needs {} numbers, got {}",
                    lens.iter()
                        .map(|l| l.to_string())
                        .collect::<Vec<_>>()
                        .join(" or "),
                    a.len()
                )))
            }
            (Rule::ArrayLen(_) | Rule::Any, V::DoubleArray(a))
                if a.iter().any(|x| !x.is_finite()) =>
            {
                Err(self.err("numbers must be finite"))
            }
            _ => Ok(()),
        }
    }

    /// The value of a params-file entry, converted to the spec's type (an
    /// integer is accepted for a double, as `ros2 param load` does) and
    /// checked.
    pub fn from_yaml(&self, v: &serde_yaml_ng::Value) -> Result<ParameterValue, ParamError> {
        use serde_yaml_ng::Value as Y;
        let pv = match (self.kind, v) {
            (ParamKind::Bool, Y::Bool(b)) => ParameterValue::Boolean(*b),
            (ParamKind::Integer, Y::Number(n)) if n.is_i64() || n.is_u64() => n
                .as_i64()
                .map(ParameterValue::Integer)
                .ok_or_else(|| self.err(format!("{n} does not fit an integer")))?,
            (ParamKind::Double, Y::Number(n)) => {
                ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN))
            }
            (ParamKind::String, Y::String(s)) => ParameterValue::String(s.clone()),
            (ParamKind::DoubleArray, Y::Sequence(items)) => ParameterValue::DoubleArray(
                items
                    .iter()
                    .map(|i| i.as_f64())
                    .collect::<Option<Vec<f64>>>()
                    .ok_or_else(|| self.err("expected a list of numbers"))?,
            ),
            _ => {
                return Err(self.err(format!(
                    "expected {}, got {}",
                    self.kind.label(),
                    truncate(&format!("{v:?}"), ECHO_LEN)
                )))
            }
        };
        self.check(&pv)?;
        Ok(pv)
    }

    /// The default as a parameter value, if it has a fixed one.
    pub fn default_value(&self) -> Option<ParameterValue> {
        Some(match self.default {
            Default::Bool(b) => ParameterValue::Boolean(b),
            Default::Integer(i) => ParameterValue::Integer(i),
            Default::Double(d) => ParameterValue::Double(d),
            Default::Str(s) => ParameterValue::String(s.to_owned()),
            Default::DoubleArray(a) => ParameterValue::DoubleArray(a.to_vec()),
            Default::Unset | Default::Derived(_) => return None,
        })
    }

    /// The description served by `describe_parameters`: what it means, its
    /// unit, its default and its rule.
    pub fn description(&self) -> String {
        let mut d = self.description.to_owned();
        if !self.unit.is_empty() {
            d.push_str(&format!(" [{}]", self.unit));
        }
        match self.default {
            Default::Unset => {}
            Default::Derived(how) => d.push_str(&format!("; default: {how}")),
            _ => {
                if let Some(v) = self.default_value() {
                    d.push_str(&format!("; default: {}", describe_value(&v)));
                }
            }
        }
        if self.access == Access::ReadOnly {
            d.push_str("; read-only: set at start-up (flag or params file)");
        }
        d
    }

    /// The `rcl_interfaces/ParameterDescriptor` of this parameter.
    pub fn descriptor(&self) -> ParameterDescriptor {
        let (range, constraints) = match self.rule {
            Rule::IntRange { min, max } => (
                NumericRange::IntegerRange {
                    from_value: min,
                    to_value: max,
                    step: 0,
                },
                String::new(),
            ),
            Rule::FloatRange { min, max, min_open } => (
                NumericRange::FloatingPointRange {
                    from_value: min,
                    to_value: max,
                    step: 0.0,
                },
                format!("must be {}", range_text(min, max, min_open)),
            ),
            Rule::OneOf(names) => (
                NumericRange::NotSpecified,
                format!("one of: {}", names.join(", ")),
            ),
            Rule::Name { empty_ok } => (
                NumericRange::NotSpecified,
                format!(
                    "ASCII letter, then letters, digits or '_', at most {MAX_NAME_LEN} bytes{}",
                    if empty_ok { "; empty for none" } else { "" }
                ),
            ),
            Rule::Text => (
                NumericRange::NotSpecified,
                format!("at most {MAX_TEXT_LEN} bytes"),
            ),
            Rule::ArrayLen(lens) => (
                NumericRange::NotSpecified,
                format!(
                    "{} finite numbers",
                    lens.iter()
                        .map(|l| l.to_string())
                        .collect::<Vec<_>>()
                        .join(" or ")
                ),
            ),
            Rule::Any => (NumericRange::NotSpecified, String::new()),
        };
        ParameterDescriptor {
            name: self.name.to_owned(),
            param_type: self.kind.ros_type(),
            description: self.description(),
            additional_constraints: constraints,
            read_only: self.access == Access::ReadOnly,
            dynamic_typing: false,
            range,
        }
    }
}

/// `[min, max]`, `(min, max]`, `>= min` or `> min` (no upper limit).
fn range_text(min: f64, max: f64, min_open: bool) -> String {
    match (max == f64::MAX, min_open) {
        (true, true) => format!("> {min}"),
        (true, false) => format!(">= {min}"),
        (false, true) => format!("in ({min}, {max}]"),
        (false, false) => format!("in [{min}, {max}]"),
    }
}

/// A short, bounded rendering of a value for messages.
pub fn describe_value(v: &ParameterValue) -> String {
    let s = match v {
        ParameterValue::NotSet => "nothing".to_owned(),
        ParameterValue::Boolean(b) => b.to_string(),
        ParameterValue::Integer(i) => i.to_string(),
        ParameterValue::Double(d) => d.to_string(),
        ParameterValue::String(s) => format!("'{s}'"),
        ParameterValue::DoubleArray(a) => format!("{a:?}"),
        other => format!("{other:?}"),
    };
    truncate(&s, ECHO_LEN).into_owned()
}

/// A node's parameter table.
#[derive(Debug, Clone, Copy)]
pub struct ParamTable<A: 'static>(pub &'static [ParamSpec<A>]);

impl<A> ParamTable<A> {
    /// The spec of `name`.
    pub fn get(&self, name: &str) -> Option<&'static ParamSpec<A>> {
        self.0.iter().find(|s| s.name == name)
    }

    /// The spec of `name`; a name missing from the table is a programming
    /// error of the node, so this panics with the name.
    pub fn spec(&self, name: &str) -> &'static ParamSpec<A> {
        self.get(name)
            .unwrap_or_else(|| panic!("parameter '{name}' is not in the table"))
    }

    /// The run-time rule: the parameter exists, is settable and the value
    /// passes its check.
    pub fn check_runtime(
        &self,
        name: &str,
        value: &ParameterValue,
    ) -> Result<&'static ParamSpec<A>, ParamError> {
        let spec = self
            .get(name)
            .filter(|s| s.declared)
            .ok_or_else(|| ParamError::new(name, "unknown parameter"))?;
        if spec.access == Access::ReadOnly {
            return Err(ParamError::new(name, "read-only after start"));
        }
        spec.check(value)?;
        Ok(spec)
    }

    /// The declared specs.
    pub fn declared(&self) -> impl Iterator<Item = &'static ParamSpec<A>> {
        self.0.iter().filter(|s| s.declared)
    }
}

/// An enumerated parameter value (`mode`, `fallback`, `law`, ...): its
/// variants and their names, written once.
pub trait Choice: Copy + PartialEq + Send + Sync + 'static {
    /// Every variant, in the order of [`Choice::NAMES`].
    const ALL: &'static [Self];
    /// The parameter / flag spelling of each variant.
    const NAMES: &'static [&'static str];

    /// This variant's name.
    fn name(self) -> &'static str {
        let i = Self::ALL
            .iter()
            .position(|v| *v == self)
            .expect("ALL lists every variant");
        Self::NAMES[i]
    }

    /// The variant named `s`.
    fn parse(s: &str) -> Option<Self> {
        Self::NAMES
            .iter()
            .position(|n| *n == s)
            .map(|i| Self::ALL[i])
    }

    /// The variant of a parameter value already checked against
    /// `Rule::OneOf(Self::NAMES)`.
    fn of(spec_name: &str, v: &ParameterValue) -> Result<Self, ParamError> {
        match v {
            ParameterValue::String(s) => Self::parse(s).ok_or_else(|| {
                ParamError::new(
                    spec_name,
                    format!(
                        "unknown value '{}' (expected {})",
                        truncate(s, ECHO_LEN),
                        Self::NAMES.join(" | ")
                    ),
                )
            }),
            other => Err(ParamError::new(
                spec_name,
                format!("expected a string, got {}", describe_value(other)),
            )),
        }
    }
}

/// A clap value parser for a [`Choice`] flag: the same names, and clap's
/// usual "possible values" error.
pub fn choice_parser<T: Choice + Clone>() -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(T::NAMES)
        .map(|s| T::parse(&s).expect("the parser accepts only NAMES"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(rule: Rule, kind: ParamKind) -> ParamSpec<()> {
        ParamSpec {
            name: "p",
            kind,
            default: Default::Unset,
            unit: "Hz",
            description: "a rate",
            rule,
            access: Access::ReadOnly,
            declared: true,
            apply: (),
        }
    }

    #[test]
    fn rules_refuse_what_they_say() {
        let r = spec(Rule::IntRange { min: 1, max: 10 }, ParamKind::Integer);
        assert!(r.check(&ParameterValue::Integer(1)).is_ok());
        assert!(r.check(&ParameterValue::Integer(0)).is_err());
        assert!(r.check(&ParameterValue::Integer(11)).is_err());
        assert!(r.check(&ParameterValue::Double(2.0)).is_err());
        let f = spec(
            Rule::FloatRange {
                min: 0.0,
                max: 5.0,
                min_open: true,
            },
            ParamKind::Double,
        );
        assert!(f.check(&ParameterValue::Double(5.0)).is_ok());
        assert!(f.check(&ParameterValue::Double(0.0)).is_err());
        assert!(f.check(&ParameterValue::Double(f64::NAN)).is_err());
        let n = spec(Rule::Name { empty_ok: true }, ParamKind::String);
        assert!(n.check(&ParameterValue::String(String::new())).is_ok());
        assert!(n.check(&ParameterValue::String("lqr_2".into())).is_ok());
        assert!(n.check(&ParameterValue::String("2lqr".into())).is_err());
        let long = "x".repeat(MAX_NAME_LEN + 1);
        let e = n.check(&ParameterValue::String(long)).unwrap_err();
        assert!(e.to_string().len() < 300, "{e}");
    }

    #[test]
    fn refusals_never_echo_unbounded_input() {
        let n = spec(Rule::OneOf(&["a", "b"]), ParamKind::String);
        let e = n
            .check(&ParameterValue::String("y".repeat(100_000)))
            .unwrap_err()
            .to_string();
        assert!(e.len() < 200, "{} bytes", e.len());
        let e = ParamError::new(&"n".repeat(10_000), "x").to_string();
        assert!(e.len() < 200);
    }

    #[test]
    fn descriptor_carries_type_unit_range_and_read_only() {
        let d = spec(Rule::IntRange { min: 1, max: 10 }, ParamKind::Integer).descriptor();
        assert!(d.read_only);
        assert!(d.description.contains("Hz"), "{}", d.description);
        assert!(matches!(d.param_type, ParameterType::Integer));
        assert!(matches!(
            d.range,
            NumericRange::IntegerRange {
                from_value: 1,
                to_value: 10,
                ..
            }
        ));
    }

    #[test]
    fn yaml_values_are_converted_and_checked() {
        let f = spec(Rule::Any, ParamKind::Double);
        let y: serde_yaml_ng::Value = serde_yaml_ng::from_str("3").unwrap();
        assert_eq!(f.from_yaml(&y).unwrap(), ParameterValue::Double(3.0));
        let y: serde_yaml_ng::Value = serde_yaml_ng::from_str("'x'").unwrap();
        assert!(f.from_yaml(&y).is_err());
    }

    #[derive(Clone, Copy, PartialEq, Debug)]
    enum Ab {
        A,
        B,
    }
    impl Choice for Ab {
        const ALL: &'static [Self] = &[Ab::A, Ab::B];
        const NAMES: &'static [&'static str] = &["a", "b_b"];
    }

    #[test]
    fn choices_round_trip() {
        for v in Ab::ALL {
            assert_eq!(Ab::parse(v.name()), Some(*v));
        }
        assert_eq!(Ab::parse("c"), None);
        assert_eq!(Ab::B.name(), "b_b");
    }
}
