//! `controller_node`'s flags and params YAML, resolved into a
//! [`LawParams`]. Precedence: defaults < `--params-file` < flags. The same
//! parameter names are served over the rcl_interfaces parameter services, and
//! [`apply_parameter`] maps a set request onto a copy of the params.

use std::path::PathBuf;

use clap::Parser;
use control::law::{build, Law, LawParams};
use control::model::Plant;
use ros2_client::ParameterValue;

/// Command-line flags.
#[derive(Parser, Debug, Default, Clone)]
#[command(
    name = "controller_node",
    version,
    allow_negative_numbers = true,
    about = "One control law for the ODE sim, as a ROS 2 node"
)]
pub struct Cli {
    /// The law: lqr | gains | servo | open_loop.
    #[arg(long)]
    pub law: Option<String>,
    /// Node name and frame_id of the commands (default: the law's name).
    #[arg(long)]
    pub name: Option<String>,
    /// Fixed gain K of the `gains` law, "K1,K2" (u = −K·x).
    #[arg(long)]
    pub k: Option<String>,
    /// LQR state weight: "q11,q22" (diagonal) or "q11,q12,q21,q22".
    #[arg(long)]
    pub q: Option<String>,
    /// LQR input weight R (> 0).
    #[arg(long)]
    pub r: Option<f64>,
    /// Servo gain s, 1/s (v = s·(q_d − q)); stable only for s·h < 2.
    #[arg(long)]
    pub s: Option<f64>,
    /// Servo motor max torque, N·m.
    #[arg(long)]
    pub servo_max_torque_nm: Option<f64>,
    /// Accept a servo gain outside the stable range.
    #[arg(long)]
    pub allow_unstable: bool,
    /// Target angle θ_d, rad.
    #[arg(long)]
    pub target_rad: Option<f64>,
    /// Symmetric torque limit, N·m (torque laws).
    #[arg(long)]
    pub torque_limit_nm: Option<f64>,
    /// Plant model for the LQR design: ankle | falling_body.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Ankle mass, kg.
    #[arg(long)]
    pub mass_kg: Option<f64>,
    /// Ankle length, m.
    #[arg(long)]
    pub length_m: Option<f64>,
    /// Ankle gravity, m/s².
    #[arg(long)]
    pub gravity: Option<f64>,
    /// Falling body input gain b, rad/(s²·N·m).
    #[arg(long)]
    pub b: Option<f64>,
    /// Control rate, Hz (the design period is 1/rate).
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Only answer states of this joint (default: any one-joint state).
    #[arg(long)]
    pub joint: Option<String>,
    /// ROS 2 parameters YAML (`<name>: ros__parameters: {...}`).
    #[arg(long)]
    pub params_file: Option<PathBuf>,
}

/// A bad configuration item, named.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{0}")]
    Msg(String),
}

fn err(m: impl Into<String>) -> ConfigError {
    ConfigError::Msg(m.into())
}

/// The resolved configuration of one controller.
#[derive(Clone, Debug)]
pub struct ControllerConfig {
    pub name: String,
    pub law: Law,
    pub params: LawParams,
    pub joint: Option<String>,
}

/// Parse "a,b,..." into exactly `n` finite numbers.
pub fn parse_vec(field: &str, s: &str, lens: &[usize]) -> Result<Vec<f64>, ConfigError> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    let v = v.map_err(|_| err(format!("--{field} '{s}': expected comma-separated numbers")))?;
    if !lens.contains(&v.len()) {
        return Err(err(format!(
            "--{field} '{s}': expected {} numbers, got {}",
            lens.iter()
                .map(|l| l.to_string())
                .collect::<Vec<_>>()
                .join(" or "),
            v.len()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(err(format!("--{field} '{s}': numbers must be finite")));
    }
    Ok(v)
}

fn q_from(v: &[f64]) -> [[f64; 2]; 2] {
    if v.len() == 2 {
        [[v[0], 0.0], [0.0, v[1]]]
    } else {
        [[v[0], v[1]], [v[2], v[3]]]
    }
}

type Map = msgs::params::ParamMap;

fn read_params(path: &std::path::Path, node: &str) -> Result<Map, ConfigError> {
    msgs::params::read_params_file(path, node).map_err(err)
}

/// Convert a YAML value to the ROS parameter value it denotes.
fn yaml_to_param(v: &serde_yaml_ng::Value) -> Option<ParameterValue> {
    use serde_yaml_ng::Value as Y;
    Some(match v {
        Y::Bool(b) => ParameterValue::Boolean(*b),
        Y::Number(n) if n.is_i64() => ParameterValue::Integer(n.as_i64()?),
        Y::Number(n) => ParameterValue::Double(n.as_f64()?),
        Y::String(s) => ParameterValue::String(s.clone()),
        Y::Sequence(items) => ParameterValue::DoubleArray(
            items
                .iter()
                .map(|i| i.as_f64())
                .collect::<Option<Vec<f64>>>()?,
        ),
        _ => return None,
    })
}

fn as_f64(name: &str, v: &ParameterValue) -> Result<f64, String> {
    match v {
        ParameterValue::Double(d) => Ok(*d),
        ParameterValue::Integer(i) => Ok(*i as f64),
        other => Err(format!(
            "parameter '{name}' must be a number, got {other:?}"
        )),
    }
}

fn as_array(name: &str, v: &ParameterValue, lens: &[usize]) -> Result<Vec<f64>, String> {
    let a = match v {
        ParameterValue::DoubleArray(a) => a.clone(),
        ParameterValue::IntegerArray(a) => a.iter().map(|x| *x as f64).collect(),
        other => {
            return Err(format!(
                "parameter '{name}' must be a number array, got {other:?}"
            ))
        }
    };
    if !lens.contains(&a.len()) {
        return Err(format!(
            "parameter '{name}' needs {:?} numbers, got {}",
            lens,
            a.len()
        ));
    }
    Ok(a)
}

/// Names of the tunable parameters (the rest are read-only).
pub const TUNABLE: &[&str] = &[
    "k",
    "q",
    "r",
    "s",
    "servo_max_torque_nm",
    "target_rad",
    "torque_limit_nm",
    "mass_kg",
    "length_m",
    "gravity",
    "b",
];

/// Apply one parameter to a copy of `params`; the result is validated by
/// building the law, so a value the law cannot use is refused with its
/// reason (the SetParametersResult the caller sees).
pub fn apply_parameter(
    law: Law,
    params: &LawParams,
    name: &str,
    value: &ParameterValue,
) -> Result<LawParams, String> {
    let p = set_field(law, params, name, value)?;
    build(law, &p).map_err(|e| e.to_string())?;
    Ok(p)
}

/// Write one parameter into a copy of `params`, checking only its type and
/// shape (the law's own validation happens when it is built).
fn set_field(
    law: Law,
    params: &LawParams,
    name: &str,
    value: &ParameterValue,
) -> Result<LawParams, String> {
    let mut p = *params;
    match name {
        "k" => {
            if law == Law::Lqr {
                return Err("k of an lqr controller is computed by dlqr from q, r and the plant; set q or r".into());
            }
            let a = as_array(name, value, &[2])?;
            p.k = [a[0], a[1]];
        }
        "q" => p.q = q_from(&as_array(name, value, &[2, 4])?),
        "r" => p.r = as_f64(name, value)?,
        "s" => p.s_per_s = as_f64(name, value)?,
        "servo_max_torque_nm" => p.servo_max_torque_nm = as_f64(name, value)?,
        "target_rad" => p.target_rad = as_f64(name, value)?,
        "torque_limit_nm" => {
            let t = as_f64(name, value)?;
            p.torque_limit_nm = (t != 0.0).then_some(t);
        }
        "mass_kg" | "length_m" | "gravity" => {
            let x = as_f64(name, value)?;
            match &mut p.plant {
                Plant::Ankle {
                    mass_kg,
                    length_m,
                    gravity_m_s2,
                } => match name {
                    "mass_kg" => *mass_kg = x,
                    "length_m" => *length_m = x,
                    _ => *gravity_m_s2 = x,
                },
                Plant::FallingBody { .. } => {
                    return Err(format!("'{name}' applies to the ankle plant only"))
                }
            }
        }
        "b" => {
            let x = as_f64(name, value)?;
            match &mut p.plant {
                Plant::FallingBody { b } => *b = x,
                Plant::Ankle { .. } => {
                    return Err("'b' applies to the falling_body plant only".into())
                }
            }
        }
        other => return Err(format!("parameter '{other}' is read-only or unknown")),
    }
    Ok(p)
}

/// The parameters this controller declares, with their current values.
pub fn declared(cfg: &ControllerConfig, k_now: [f64; 2]) -> Vec<(&'static str, ParameterValue)> {
    use ParameterValue::*;
    let p = &cfg.params;
    let mut v = vec![
        ("law", String(cfg.law.as_str().into())),
        ("controller_name", String(cfg.name.clone())),
        ("period_s", Double(p.period_s)),
        ("k", DoubleArray(k_now.to_vec())),
        (
            "q",
            DoubleArray(vec![p.q[0][0], p.q[0][1], p.q[1][0], p.q[1][1]]),
        ),
        ("r", Double(p.r)),
        ("s", Double(p.s_per_s)),
        ("servo_max_torque_nm", Double(p.servo_max_torque_nm)),
        ("target_rad", Double(p.target_rad)),
        ("torque_limit_nm", Double(p.torque_limit_nm.unwrap_or(0.0))),
    ];
    match p.plant {
        Plant::Ankle {
            mass_kg,
            length_m,
            gravity_m_s2,
        } => {
            v.push(("mass_kg", Double(mass_kg)));
            v.push(("length_m", Double(length_m)));
            v.push(("gravity", Double(gravity_m_s2)));
        }
        Plant::FallingBody { b } => v.push(("b", Double(b))),
    }
    v
}

impl ControllerConfig {
    /// Merge defaults, params file and flags; validate by building the law.
    pub fn resolve(cli: &Cli) -> Result<Self, ConfigError> {
        // The law must be known before the node name (which defaults to it).
        let pre_name = cli.name.clone();
        let law_flag = cli.law.clone();
        let file = match &cli.params_file {
            Some(path) => {
                let node = pre_name
                    .clone()
                    .or_else(|| law_flag.clone())
                    .unwrap_or_default();
                read_params(path, &node)?
            }
            None => Map::new(),
        };
        let law_s = law_flag
            .or_else(|| file.get("law").and_then(|v| v.as_str()).map(str::to_owned))
            .ok_or_else(|| err("--law is required (lqr | gains | servo | open_loop)"))?;
        let law: Law = law_s
            .parse()
            .map_err(|e: control::law::ControlError| err(e.to_string()))?;
        let name = pre_name.unwrap_or_else(|| law.as_str().to_owned());
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(err(format!(
                "--name '{name}': a ROS node name needs letters, digits and '_' only"
            )));
        }
        if !name.starts_with(|c: char| c.is_ascii_alphabetic()) {
            return Err(err(format!("--name '{name}': must start with a letter")));
        }

        let mut params = LawParams::default();
        let scenario = cli
            .scenario
            .clone()
            .or_else(|| {
                file.get("scenario")
                    .and_then(|v| v.as_str())
                    .map(str::to_owned)
            })
            .unwrap_or_else(|| "ankle".into());
        params.plant = match scenario.as_str() {
            "ankle" => Plant::default(),
            "falling_body" => Plant::FallingBody { b: 1.0 },
            other => {
                return Err(err(format!(
                    "--scenario '{other}': expected ankle or falling_body"
                )))
            }
        };
        if let Some(r) = cli
            .rate_hz
            .or_else(|| file.get("rate_hz").and_then(|v| v.as_f64()))
        {
            if !(r.is_finite() && r > 0.0) {
                return Err(err(format!("--rate-hz {r}: must be finite and > 0")));
            }
            params.period_s = 1.0 / r;
        }
        // Params file first (every tunable goes through apply_parameter so
        // the same rules hold as for `ros2 param set`), then the flags.
        for (key, v) in &file {
            if [
                "law",
                "scenario",
                "rate_hz",
                "controller_name",
                "use_sim_time",
                "joint",
            ]
            .contains(&key.as_str())
            {
                continue;
            }
            if !TUNABLE.contains(&key.as_str()) {
                return Err(err(format!("params file: unknown parameter '{key}'")));
            }
            let pv = yaml_to_param(v).ok_or_else(|| {
                err(format!(
                    "params file: parameter '{key}' has an unusable value"
                ))
            })?;
            params = apply_unchecked(params, key, &pv).map_err(err)?;
        }
        if let Some(k) = &cli.k {
            let v = parse_vec("k", k, &[2])?;
            params.k = [v[0], v[1]];
        }
        if let Some(q) = &cli.q {
            params.q = q_from(&parse_vec("q", q, &[2, 4])?);
        }
        if let Some(r) = cli.r {
            params.r = r;
        }
        if let Some(s) = cli.s {
            params.s_per_s = s;
        }
        if let Some(t) = cli.servo_max_torque_nm {
            params.servo_max_torque_nm = t;
        }
        if let Some(t) = cli.target_rad {
            params.target_rad = t;
        }
        if let Some(t) = cli.torque_limit_nm {
            params.torque_limit_nm = Some(t);
        }
        params.allow_unstable = cli.allow_unstable;
        for (flag, val) in [
            ("mass_kg", cli.mass_kg),
            ("length_m", cli.length_m),
            ("gravity", cli.gravity),
            ("b", cli.b),
        ] {
            if let Some(x) = val {
                params = apply_unchecked(params, flag, &ParameterValue::Double(x)).map_err(err)?;
            }
        }
        build(law, &params).map_err(|e| err(e.to_string()))?;
        let joint = cli.joint.clone().or_else(|| {
            file.get("joint")
                .and_then(|v| v.as_str())
                .map(str::to_owned)
        });
        Ok(Self {
            name,
            law,
            params,
            joint,
        })
    }
}

/// Start-up merge of one value: shape-checked, validated later as a whole
/// (`k` is accepted for every law so one params file can serve several).
fn apply_unchecked(p: LawParams, name: &str, v: &ParameterValue) -> Result<LawParams, String> {
    set_field(Law::Gains, &p, name, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cli(law: &str) -> Cli {
        Cli {
            law: Some(law.into()),
            ..Cli::default()
        }
    }

    #[test]
    fn defaults_name_after_the_law() {
        let c = ControllerConfig::resolve(&cli("gains")).unwrap();
        assert_eq!(c.name, "gains");
        assert_eq!(c.params.k, [320.0, 25.0]);
        assert!((c.params.period_s - 1.0 / 30.0).abs() < 1e-15);
    }

    #[test]
    fn unknown_law_lists_the_valid_ones() {
        let e = ControllerConfig::resolve(&cli("pid"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("lqr") && e.contains("open_loop"), "{e}");
    }

    #[test]
    fn flags_are_validated() {
        let mut c = cli("gains");
        c.k = Some("1,2,3".into());
        assert!(ControllerConfig::resolve(&c)
            .unwrap_err()
            .to_string()
            .contains("--k"));
        let mut c = cli("lqr");
        c.r = Some(-1.0);
        assert!(ControllerConfig::resolve(&c).is_err());
        let mut c = cli("servo");
        c.s = Some(90.0);
        assert!(
            ControllerConfig::resolve(&c).is_err(),
            "s·h ≥ 2 must be refused"
        );
        let mut c = cli("gains");
        c.name = Some("bad name".into());
        assert!(ControllerConfig::resolve(&c).is_err());
    }

    #[test]
    fn parameter_sets_are_validated_by_building_the_law() {
        let c = ControllerConfig::resolve(&cli("gains")).unwrap();
        let p = apply_parameter(
            Law::Gains,
            &c.params,
            "k",
            &ParameterValue::DoubleArray(vec![100.0, 20.0]),
        )
        .unwrap();
        assert_eq!(p.k, [100.0, 20.0]);
        assert!(apply_parameter(
            Law::Gains,
            &c.params,
            "k",
            &ParameterValue::DoubleArray(vec![1.0])
        )
        .is_err());
        assert!(apply_parameter(
            Law::Gains,
            &c.params,
            "k",
            &ParameterValue::DoubleArray(vec![f64::NAN, 1.0])
        )
        .is_err());
        assert!(apply_parameter(
            Law::Lqr,
            &c.params,
            "k",
            &ParameterValue::DoubleArray(vec![1.0, 1.0])
        )
        .is_err());
        assert!(apply_parameter(Law::Lqr, &c.params, "r", &ParameterValue::Double(0.0)).is_err());
        assert!(apply_parameter(
            Law::Gains,
            &c.params,
            "law",
            &ParameterValue::String("lqr".into())
        )
        .is_err());
    }
}
