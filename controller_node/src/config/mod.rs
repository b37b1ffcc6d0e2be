//! `controller_node`'s flags and params YAML, resolved into a
//! [`LawParams`]. Precedence: defaults < `--params-file` < flags. The same
//! parameter names are served over the rcl_interfaces parameter services, and
//! [`apply_parameter`] maps a set request onto a copy of the params.

use std::path::PathBuf;

use clap::Parser;
use control::law::{build, ControlError, Law, LawParams};
use control::model::Plant;
use msgs::param_table::{Choice, ParamError, ParamSpec};
use msgs::scenario::ScenarioKind;
use ros2_client::ParameterValue;

use crate::params::{Apply, LAW_NAMES, TABLE};

fn law_parser() -> impl clap::builder::TypedValueParser<Value = Law> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(LAW_NAMES)
        .map(|s| s.parse::<Law>().expect("LAW_NAMES are the laws"))
}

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
    #[arg(long, value_parser = law_parser())]
    pub law: Option<Law>,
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
    #[arg(long, value_parser = msgs::param_table::choice_parser::<ScenarioKind>())]
    pub scenario: Option<ScenarioKind>,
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

/// A bad configuration item, named; the model is the law, which may refuse
/// its parameters as a whole.
pub type ConfigError = msgs::params::ConfigError<ControlError>;

fn err(name: &str, m: impl Into<String>) -> ConfigError {
    ConfigError::param(name, m)
}

/// The resolved configuration of one controller.
#[derive(Clone, Debug)]
pub struct ControllerConfig {
    /// Node name and `frame_id` of the commands.
    pub name: String,
    /// The law.
    pub law: Law,
    /// Its parameters.
    pub params: LawParams,
    /// Only answer states of this joint.
    pub joint: Option<String>,
    /// The standard `use_sim_time` parameter (from the params file).
    pub use_sim_time: bool,
}

/// Parse "a,b,..." (the `--k` / `--q` flags) into the array parameter `field`,
/// checked by its spec.
pub fn parse_vec(field: &'static str, s: &str) -> Result<Vec<f64>, ConfigError> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    let v = v.map_err(|_| {
        err(
            field,
            format!(
                "'{}': expected comma-separated numbers",
                msgs::param_table::truncate(s, msgs::param_table::ECHO_LEN)
            ),
        )
    })?;
    let pv = ParameterValue::DoubleArray(v);
    TABLE.spec(field).check(&pv)?;
    let ParameterValue::DoubleArray(v) = pv else {
        unreachable!()
    };
    Ok(v)
}

fn q_from(v: &[f64]) -> [[f64; 2]; 2] {
    if v.len() == 2 {
        [[v[0], 0.0], [0.0, v[1]]]
    } else {
        [[v[0], v[1]], [v[2], v[3]]]
    }
}

fn as_f64(name: &str, v: &ParameterValue) -> Result<f64, ParamError> {
    match v {
        ParameterValue::Double(d) => Ok(*d),
        other => Err(ParamError::new(
            name,
            format!(
                "expected a double, got {}",
                msgs::param_table::describe_value(other)
            ),
        )),
    }
}

fn as_array(name: &str, v: &ParameterValue) -> Result<Vec<f64>, ParamError> {
    match v {
        ParameterValue::DoubleArray(a) => Ok(a.clone()),
        other => Err(ParamError::new(
            name,
            format!(
                "expected a double array, got {}",
                msgs::param_table::describe_value(other)
            ),
        )),
    }
}

/// Apply one run-time parameter set to a copy of `params`: the table's rule
/// first, then the law's own validation (building it), so a value the law
/// cannot use is refused with its reason.
pub fn apply_parameter(
    law: Law,
    params: &LawParams,
    name: &str,
    value: &ParameterValue,
) -> Result<LawParams, ConfigError> {
    TABLE.check_runtime(name, value)?;
    let p = set_field(law, params, name, value)?;
    build(law, &p).map_err(ConfigError::Model)?;
    Ok(p)
}

/// Write one run-time parameter into a copy of `params` (the law's own
/// validation happens when it is built).
fn set_field(
    law: Law,
    params: &LawParams,
    name: &str,
    value: &ParameterValue,
) -> Result<LawParams, ParamError> {
    let mut p = *params;
    match name {
        "k" => {
            if law == Law::Lqr {
                return Err(ParamError::new(
                    name,
                    "k of an lqr controller is computed by dlqr from q, r and the plant; set q or r",
                ));
            }
            let a = as_array(name, value)?;
            p.k = [a[0], a[1]];
        }
        "q" => p.q = q_from(&as_array(name, value)?),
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
                    return Err(ParamError::new(name, "applies to the ankle plant only"))
                }
            }
        }
        "b" => {
            let x = as_f64(name, value)?;
            match &mut p.plant {
                Plant::FallingBody { b } => *b = x,
                Plant::Ankle { .. } => {
                    return Err(ParamError::new(
                        name,
                        "applies to the falling_body plant only",
                    ))
                }
            }
        }
        other => return Err(ParamError::new(other, "read-only or unknown")),
    }
    Ok(p)
}

/// The parameters this controller declares, with their current values.
pub fn declared(
    cfg: &ControllerConfig,
    k_now: [f64; 2],
) -> Vec<(&'static ParamSpec<Apply>, ParameterValue)> {
    use ParameterValue::*;
    let p = &cfg.params;
    let (ankle, b) = match p.plant {
        Plant::Ankle {
            mass_kg,
            length_m,
            gravity_m_s2,
        } => (Some((mass_kg, length_m, gravity_m_s2)), None),
        Plant::FallingBody { b } => (None, Some(b)),
    };
    TABLE
        .declared()
        .filter_map(|spec| {
            let v = match spec.name {
                "law" => String(cfg.law.as_str().into()),
                "controller_name" => String(cfg.name.clone()),
                "period_s" => Double(p.period_s),
                "k" => DoubleArray(k_now.to_vec()),
                "q" => DoubleArray(vec![p.q[0][0], p.q[0][1], p.q[1][0], p.q[1][1]]),
                "r" => Double(p.r),
                "s" => Double(p.s_per_s),
                "servo_max_torque_nm" => Double(p.servo_max_torque_nm),
                "target_rad" => Double(p.target_rad),
                "torque_limit_nm" => Double(p.torque_limit_nm.unwrap_or(0.0)),
                "mass_kg" => Double(ankle?.0),
                "length_m" => Double(ankle?.1),
                "gravity" => Double(ankle?.2),
                "b" => Double(b?),
                other => unreachable!("declared parameter '{other}' has no value"),
            };
            Some((spec, v))
        })
        .collect()
}

/// The relative tolerance of a derived value given in a params file.
const DERIVED_TOLERANCE: f64 = 1e-9;

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= DERIVED_TOLERANCE * a.abs().max(b.abs()).max(1.0)
}

impl ControllerConfig {
    /// Merge defaults, params file and flags; check each value by its
    /// parameter's rule, then validate the whole by building the law.
    pub fn resolve(cli: &Cli) -> Result<Self, ConfigError> {
        if let Some(n) = &cli.name {
            TABLE
                .spec("controller_name")
                .check(&ParameterValue::String(n.clone()))?;
        }
        // The params-file section is the node's name, which defaults to the law.
        let file = match &cli.params_file {
            Some(path) => {
                let node = cli
                    .name
                    .clone()
                    .or_else(|| cli.law.map(|l| l.as_str().to_owned()))
                    .unwrap_or_default();
                msgs::params::read_params_file(path, &node)?
            }
            None => msgs::params::ParamMap::new(),
        };
        let use_sim_time = msgs::params::use_sim_time(&file)?.unwrap_or(false);
        let mut given = std::collections::BTreeMap::new();
        for (key, v) in &file {
            if key == msgs::params::USE_SIM_TIME {
                continue;
            }
            let spec = TABLE
                .get(key)
                .ok_or_else(|| err(key, "unknown parameter for controller_node"))?;
            given.insert(spec.name, spec.from_yaml(v)?);
        }
        let file_str = |k: &str| match given.get(k) {
            Some(ParameterValue::String(s)) => Some(s.clone()),
            _ => None,
        };
        let file_f64 = |k: &str| match given.get(k) {
            Some(ParameterValue::Double(d)) => Some(*d),
            _ => None,
        };
        let law = match (cli.law, file_str("law")) {
            (Some(l), _) => l,
            (None, Some(s)) => s.parse::<Law>().map_err(|e| err("law", e.to_string()))?,
            (None, None) => {
                return Err(err(
                    "law",
                    format!("--law is required ({})", LAW_NAMES.join(" | ")),
                ))
            }
        };
        let name = cli.name.clone().unwrap_or_else(|| law.as_str().to_owned());
        if let Some(n) = file_str("controller_name") {
            if n != name {
                return Err(err(
                    "controller_name",
                    format!("'{n}' in the params file does not match the node name '{name}' (use --name)"),
                ));
            }
        }
        if let (Some(l), Some(f)) = (cli.law, file_str("law")) {
            if l.as_str() != f {
                return Err(err(
                    "law",
                    format!("'{f}' in the params file does not match --law {l}"),
                ));
            }
        }

        let mut params = LawParams::default();
        let scenario = match (cli.scenario, given.get("scenario")) {
            (Some(k), _) => k,
            (None, Some(v)) => ScenarioKind::of("scenario", v)?,
            (None, None) => ScenarioKind::Ankle,
        };
        params.plant = match scenario {
            ScenarioKind::Ankle => Plant::default(),
            ScenarioKind::FallingBody => Plant::FallingBody { b: 1.0 },
        };
        let rate = cli.rate_hz.or(file_f64("rate_hz"));
        if let Some(r) = rate {
            TABLE.spec("rate_hz").check(&ParameterValue::Double(r))?;
            params.period_s = 1.0 / r;
        }
        if let Some(period) = file_f64("period_s") {
            if rate.is_some() && !same(period, params.period_s) {
                return Err(err(
                    "period_s",
                    format!(
                        "{period} does not match rate_hz (period {}); give one of them",
                        params.period_s
                    ),
                ));
            }
            params.period_s = period;
        }
        // Params file first (the same rules as `ros2 param set`), then the flags.
        let mut file_k = None;
        for (key, pv) in &given {
            match TABLE.spec(key).apply {
                Apply::StartUp => continue,
                Apply::Law if *key == "k" => file_k = Some(pv.clone()),
                Apply::Law => params = apply_unchecked(params, key, pv)?,
            }
        }
        if law != Law::Lqr {
            if let Some(k) = &file_k {
                params = apply_unchecked(params, "k", k)?;
            }
        }
        if let Some(k) = &cli.k {
            let v = parse_vec("k", k)?;
            params.k = [v[0], v[1]];
        }
        if let Some(q) = &cli.q {
            params.q = q_from(&parse_vec("q", q)?);
        }
        for (name, val) in [
            ("r", cli.r),
            ("s", cli.s),
            ("servo_max_torque_nm", cli.servo_max_torque_nm),
            ("target_rad", cli.target_rad),
            ("torque_limit_nm", cli.torque_limit_nm),
            ("mass_kg", cli.mass_kg),
            ("length_m", cli.length_m),
            ("gravity", cli.gravity),
            ("b", cli.b),
        ] {
            if let Some(x) = val {
                let pv = ParameterValue::Double(x);
                TABLE.spec(name).check(&pv)?;
                params = apply_unchecked(params, name, &pv)?;
            }
        }
        params.allow_unstable = cli.allow_unstable;
        let built = build(law, &params).map_err(ConfigError::Model)?;
        // An lqr's k is derived (dlqr); a dumped one must be the same gain.
        if let (Law::Lqr, Some(ParameterValue::DoubleArray(k))) = (law, &file_k) {
            let derived = built.gain().unwrap_or(params.k);
            if !(same(k[0], derived[0]) && same(k[1], derived[1])) {
                return Err(err(
                    "k",
                    format!(
                        "{k:?} does not match the lqr gain {derived:?} computed from q, r and the plant (it is derived; remove it or make it match)"
                    ),
                ));
            }
        }
        let joint = cli.joint.clone().or_else(|| file_str("joint"));
        if let Some(j) = &joint {
            TABLE
                .spec("joint")
                .check(&ParameterValue::String(j.clone()))?;
        }
        Ok(Self {
            name,
            law,
            params,
            joint,
            use_sim_time,
        })
    }
}

/// Start-up merge of one value: shape-checked, validated later as a whole
/// (`k` is accepted for every law so one params file can serve several).
fn apply_unchecked(p: LawParams, name: &str, v: &ParameterValue) -> Result<LawParams, ParamError> {
    set_field(Law::Gains, &p, name, v)
}

#[cfg(test)]
mod tests;
