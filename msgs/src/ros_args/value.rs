//! The value of `-p NAME:=VALUE`, typed the way rcl types it (`rcl_parse_yaml_value` and its
//! `get_value`): a YAML scalar or a flow list of scalars of one type.
//!
//! * quoted (`'1'`, `"x"`) → string;
//! * plain `true/True/TRUE/yes/Yes/YES/y/Y/on/On/ON` (and the `false` forms) → bool;
//! * plain integer as C `strtol(…, 0)` reads it (`42`, `-3`, `0x1f`, `017` is octal) → integer;
//! * plain float as `strtod` reads it (`1.0`, `1e3`, `inf`, `nan`) → double;
//! * anything else → string (so `.inf` is the string ".inf", as in rcl);
//! * `[a, b]` → an array whose elements all have one of those types (`[1, 2.0]` is refused,
//!   rcl says "Sequence should be of same type").
//!
//! An empty value (`-p name:=`) is refused, as rcl refuses it; the empty string is
//! `-p "name:=''"`. Mappings and nested lists are refused: no ROS parameter has that type.
//! Values come out as [`serde_yaml_ng::Value`], the type the params-file reader gives, so a
//! node handles both sources with one code path.

use serde_yaml_ng::Value;

/// Why a `-p` value was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ValueError {
    /// `name:=` with nothing after it.
    #[error("the value is empty (write name:=\"''\" for an empty string)")]
    Empty,
    /// An array mixing element types.
    #[error("array elements must all have one type, got {first} and {other}")]
    MixedArray {
        /// Type of the first element.
        first: &'static str,
        /// The first element of another type.
        other: &'static str,
    },
    /// `[]`: rcl cannot type an empty array either.
    #[error("an empty array has no type")]
    EmptyArray,
    /// `{...}` or `[[...]]`.
    #[error("mappings and nested arrays are not parameter values")]
    NotAParameterType,
    /// An unclosed quote or bracket.
    #[error("unclosed {0}")]
    Unclosed(&'static str),
}

/// Parse the text after `:=`.
pub fn parse_param_value(text: &str) -> Result<Value, ValueError> {
    let t = text.trim();
    if t.is_empty() {
        return Err(ValueError::Empty);
    }
    if t.starts_with('{') {
        return Err(ValueError::NotAParameterType);
    }
    let Some(inner) = t.strip_prefix('[') else {
        return scalar(t);
    };
    let inner = inner.strip_suffix(']').ok_or(ValueError::Unclosed("'['"))?;
    if inner.trim().is_empty() {
        return Err(ValueError::EmptyArray);
    }
    let items = split_list(inner)?
        .into_iter()
        .map(|item| {
            let item = item.trim();
            if item.starts_with('[') || item.starts_with('{') {
                Err(ValueError::NotAParameterType)
            } else if item.is_empty() {
                Err(ValueError::Empty)
            } else {
                scalar(item)
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    let first = type_name(&items[0]);
    if let Some(other) = items.iter().map(type_name).find(|t| *t != first) {
        return Err(ValueError::MixedArray { first, other });
    }
    Ok(Value::Sequence(items))
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Bool(_) => "bool",
        Value::Number(n) if n.is_f64() => "double",
        Value::Number(_) => "integer",
        _ => "string",
    }
}

/// Split a flow list's inside at top-level commas, keeping quoted commas.
fn split_list(inner: &str) -> Result<Vec<&str>, ValueError> {
    let mut out = Vec::new();
    let mut start = 0;
    let mut quote: Option<char> = None;
    for (i, c) in inner.char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '\'' | '"') => quote = Some(c),
            (None, ',') => {
                out.push(&inner[start..i]);
                start = i + 1;
            }
            (None, _) => {}
        }
    }
    if quote.is_some() {
        return Err(ValueError::Unclosed("quote"));
    }
    out.push(&inner[start..]);
    Ok(out)
}

fn scalar(t: &str) -> Result<Value, ValueError> {
    if let Some(s) = quoted(t, '\'')? {
        return Ok(Value::String(s.replace("''", "'")));
    }
    if let Some(s) = quoted(t, '"')? {
        return Ok(Value::String(unescape_double(s)));
    }
    match t {
        "Y" | "y" | "yes" | "Yes" | "YES" | "true" | "True" | "TRUE" | "on" | "On" | "ON" => {
            return Ok(Value::Bool(true))
        }
        "N" | "n" | "no" | "No" | "NO" | "false" | "False" | "FALSE" | "off" | "Off" | "OFF" => {
            return Ok(Value::Bool(false))
        }
        _ => {}
    }
    if let Some(i) = strtol(t) {
        return Ok(Value::Number(i.into()));
    }
    if let Ok(f) = t.parse::<f64>() {
        return Ok(Value::Number(f.into()));
    }
    Ok(Value::String(t.to_owned()))
}

/// The inside of `q…q`, or `None` when `t` does not start with `q`.
fn quoted(t: &str, q: char) -> Result<Option<&str>, ValueError> {
    let Some(rest) = t.strip_prefix(q) else {
        return Ok(None);
    };
    rest.strip_suffix(q)
        .map(Some)
        .ok_or(ValueError::Unclosed("quote"))
}

fn unescape_double(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some('n') => out.push('\n'),
            Some('t') => out.push('\t'),
            Some(other) => out.push(other),
            None => out.push('\\'),
        }
    }
    out
}

/// C `strtol(t, &end, 0)` accepting only a fully consumed, in-range `t`: optional sign, then
/// `0x` hex, `0` octal or decimal.
fn strtol(t: &str) -> Option<i64> {
    let (neg, body) = match t.as_bytes().first()? {
        b'-' => (true, &t[1..]),
        b'+' => (false, &t[1..]),
        _ => (false, t),
    };
    let (radix, digits) = if let Some(h) = body.strip_prefix("0x").or(body.strip_prefix("0X")) {
        (16, h)
    } else if body.len() > 1 && body.starts_with('0') {
        (8, &body[1..])
    } else {
        (10, body)
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_digit(radix)) {
        return None;
    }
    let magnitude = i128::from_str_radix(digits, radix).ok()?;
    i64::try_from(if neg { -magnitude } else { magnitude }).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(x: &str) -> Value {
        Value::String(x.to_owned())
    }
    fn i(x: i64) -> Value {
        Value::Number(x.into())
    }
    fn f(x: f64) -> Value {
        Value::Number(x.into())
    }

    #[test]
    fn scalars_are_typed_like_rcl() {
        let cases: Vec<(&str, Value)> = vec![
            ("1", i(1)),
            ("-3", i(-3)),
            ("+7", i(7)),
            ("0x1f", i(31)),
            ("017", i(15)),
            ("0", i(0)),
            ("1.0", f(1.0)),
            ("-0.5", f(-0.5)),
            ("1e3", f(1000.0)),
            ("true", Value::Bool(true)),
            ("Yes", Value::Bool(true)),
            ("off", Value::Bool(false)),
            ("lqr", s("lqr")),
            ("'1'", s("1")),
            ("\"true\"", s("true")),
            ("''", s("")),
            ("'it''s'", s("it's")),
            ("\"a\\\"b\"", s("a\"b")),
            (".inf", s(".inf")),
            ("08", f(8.0)),
            ("99999999999999999999", f(1e20)),
            ("  gains  ", s("gains")),
            ("a:=b", s("a:=b")),
        ];
        for (text, want) in cases {
            assert_eq!(parse_param_value(text), Ok(want), "{text}");
        }
        let inf = parse_param_value("inf").unwrap();
        assert_eq!(inf.as_f64(), Some(f64::INFINITY));
    }

    #[test]
    fn arrays_have_one_type() {
        assert_eq!(
            parse_param_value("[1.0, 0.0]"),
            Ok(Value::Sequence(vec![f(1.0), f(0.0)]))
        );
        assert_eq!(
            parse_param_value("[1,2]"),
            Ok(Value::Sequence(vec![i(1), i(2)]))
        );
        assert_eq!(
            parse_param_value("[a, 'b,c']"),
            Ok(Value::Sequence(vec![s("a"), s("b,c")]))
        );
        assert_eq!(
            parse_param_value("[true, no]"),
            Ok(Value::Sequence(vec![Value::Bool(true), Value::Bool(false)]))
        );
        assert_eq!(
            parse_param_value("[1, 2.0]"),
            Err(ValueError::MixedArray {
                first: "integer",
                other: "double"
            })
        );
    }

    #[test]
    fn refusals() {
        let cases = [
            ("", ValueError::Empty),
            ("   ", ValueError::Empty),
            ("[]", ValueError::EmptyArray),
            ("[1,]", ValueError::Empty),
            ("[[1]]", ValueError::NotAParameterType),
            ("{a: 1}", ValueError::NotAParameterType),
            ("[1, 2", ValueError::Unclosed("'['")),
            ("'abc", ValueError::Unclosed("quote")),
            ("['a, b]", ValueError::Unclosed("quote")),
        ];
        for (text, want) in cases {
            assert_eq!(parse_param_value(text), Err(want), "{text}");
        }
    }
}
