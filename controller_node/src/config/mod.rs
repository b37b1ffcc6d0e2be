//! `controller_node`'s flags and params YAML, resolved into a [`Design`]
//! ([`LawParams`] and, for the leg, its N-joint weights and gain).
//! Precedence: defaults < `--params-file` < flags; a flag against a `-p` or a
//! ROS section's `--params-file` (`msgs::ros_args::NodeArgs`): the later on the
//! command line wins. The same parameter names
//! are served over the rcl_interfaces parameter services, and
//! [`apply_parameter`] maps a set request onto a copy of the design.

use std::path::PathBuf;

use clap::Parser;
use control::law::{build_joints, ControlError, Controller, Law, LawParams};
use control::model::{DesignModel, Plant};
use msgs::param_table::{Choice, ParamError, ParamSpec};
use msgs::ros_args::NodeArgs;
use msgs::scenario::ScenarioKind;
use ros2_client::ParameterValue;

use crate::design::{k_matrix, q_matrix, row_major, Design};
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
    /// Fixed gain K of the `gains` law, "K1,K2" (u = −K·x); N joints: the N × 2N matrix,
    /// row-major.
    #[arg(long)]
    pub k: Option<String>,
    /// LQR state weight: "q11,q22" (diagonal) or "q11,q12,q21,q22"; N joints: 2N diagonal
    /// entries or the 2N × 2N matrix, row-major.
    #[arg(long)]
    pub q: Option<String>,
    /// LQR input weight R (> 0; N joints: R = r·I).
    #[arg(long)]
    pub r: Option<f64>,
    /// The per-tick map the lqr gain is designed on: zoh | ode.
    #[arg(long, value_parser = msgs::param_table::choice_parser::<DesignModel>())]
    pub design_model: Option<DesignModel>,
    /// Semi-implicit Euler steps per period of the `ode` design model (the sim's substeps).
    #[arg(long)]
    pub design_substeps: Option<u32>,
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
    /// Plant model for the design: ankle | falling_body | leg.
    #[arg(long, value_parser = msgs::param_table::choice_parser::<ScenarioKind>())]
    pub scenario: Option<ScenarioKind>,
    /// Ankle mass, kg.
    #[arg(long)]
    pub mass_kg: Option<f64>,
    /// Ankle length, m.
    #[arg(long)]
    pub length_m: Option<f64>,
    /// Gravity of the ankle or leg plant, m/s².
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
    /// SCHED_FIFO priority of all the node's threads (1..99; 0: the default scheduler).
    #[arg(long, allow_negative_numbers = true)]
    pub thread_priority: Option<i64>,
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
    /// ROS namespace (`/`, `/robot1`).
    pub namespace: String,
    /// The topics, resolved in the namespace and remapped.
    pub names: msgs::topics::Resolved,
    /// The law.
    pub law: Law,
    /// Its one-joint parameters (the knobs every plant uses).
    pub params: LawParams,
    /// The leg's part of the design, for `--scenario leg`.
    pub leg: Option<crate::design::LegDesign>,
    /// The plant the law is designed for.
    pub scenario: ScenarioKind,
    /// Only answer states of this joint.
    pub joint: Option<String>,
    /// The standard `use_sim_time` parameter (from the params file).
    pub use_sim_time: bool,
    /// `SCHED_FIFO` priority of the node's threads (0: the default scheduler).
    pub thread_priority: u8,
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

impl ControllerConfig {
    /// The design its law is built from.
    pub fn design(&self) -> Design {
        Design {
            one: self.params,
            leg: self.leg.clone(),
        }
    }
}

/// Build `law` on `design` (validates it as a whole).
pub fn build_design(law: Law, design: &Design) -> Result<Box<dyn Controller>, ControlError> {
    build_joints(law, &design.law_params()?)
}

fn bad_len(name: &str, n: usize, what: &str) -> ParamError {
    ParamError::new(
        name,
        format!("has the wrong length for {n} joints: expected {what}"),
    )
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
    design: &Design,
    name: &str,
    value: &ParameterValue,
) -> Result<Design, ConfigError> {
    TABLE.check_runtime(name, value)?;
    let d = set_field(law, design, name, value)?;
    build_design(law, &d).map_err(ConfigError::Model)?;
    Ok(d)
}

/// Write one run-time parameter into a copy of `params` (the law's own
/// validation happens when it is built).
fn set_field(
    law: Law,
    design: &Design,
    name: &str,
    value: &ParameterValue,
) -> Result<Design, ParamError> {
    let mut d = design.clone();
    let n = d.joints();
    if let Some(leg) = &mut d.leg {
        match name {
            "k" if law != Law::Lqr => {
                leg.k = k_matrix(n, &as_array(name, value)?)
                    .ok_or_else(|| bad_len(name, n, "N × 2N entries"))?;
                return Ok(d);
            }
            "q" => {
                leg.q = q_matrix(n, &as_array(name, value)?)
                    .ok_or_else(|| bad_len(name, n, "2N (diagonal) or 4N² entries"))?;
                return Ok(d);
            }
            "gravity" => {
                leg.gravity_m_s2 = as_f64(name, value)?;
                return Ok(d);
            }
            "mass_kg" | "length_m" => {
                return Err(ParamError::new(name, "applies to the ankle plant only"))
            }
            "b" => {
                return Err(ParamError::new(
                    name,
                    "applies to the falling_body plant only",
                ))
            }
            _ => {}
        }
    }
    let p = &mut d.one;
    match name {
        "k" => {
            if law == Law::Lqr {
                return Err(ParamError::new(
                    name,
                    "k of an lqr controller is computed by dlqr from q, r and the plant; set q or r",
                ));
            }
            let a = as_array(name, value)?;
            if a.len() != 2 {
                return Err(bad_len(name, n, "2 entries"));
            }
            p.k = [a[0], a[1]];
        }
        "q" => {
            let a = as_array(name, value)?;
            if a.len() != 2 && a.len() != 4 {
                return Err(bad_len(name, n, "2 (diagonal) or 4 entries"));
            }
            p.q = q_from(&a);
        }
        "r" => p.r = as_f64(name, value)?,
        "design_model" => {
            p.design_model = match value {
                ParameterValue::String(s) => {
                    DesignModel::of(name, &ParameterValue::String(s.clone()))?
                }
                other => {
                    return Err(ParamError::new(
                        name,
                        format!(
                            "expected a string, got {}",
                            msgs::param_table::describe_value(other)
                        ),
                    ))
                }
            }
        }
        "design_substeps" => match value {
            ParameterValue::Integer(i) if (1..=100_000).contains(i) => {
                p.design_substeps = *i as u32
            }
            other => {
                return Err(ParamError::new(
                    name,
                    format!(
                        "expected an integer in 1..=100000, got {}",
                        msgs::param_table::describe_value(other)
                    ),
                ))
            }
        },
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
    Ok(d)
}

/// The parameters this controller declares, with their current values.
pub fn declared(
    cfg: &ControllerConfig,
    k_now: Vec<f64>,
) -> Vec<(&'static ParamSpec<Apply>, ParameterValue)> {
    use ParameterValue::*;
    let p = &cfg.params;
    let (mut ankle, mut b) = match p.plant {
        Plant::Ankle {
            mass_kg, length_m, ..
        } => (Some((mass_kg, length_m)), None),
        Plant::FallingBody { b } => (None, Some(b)),
    };
    let mut gravity = match p.plant {
        Plant::Ankle { gravity_m_s2, .. } => Some(gravity_m_s2),
        Plant::FallingBody { .. } => None,
    };
    let mut q = vec![p.q[0][0], p.q[0][1], p.q[1][0], p.q[1][1]];
    if let Some(leg) = &cfg.leg {
        (ankle, b, gravity) = (None, None, Some(leg.gravity_m_s2));
        q = row_major(&leg.q);
    }
    TABLE
        .declared()
        .filter_map(|spec| {
            let v = match spec.name {
                "law" => String(cfg.law.as_str().into()),
                "controller_name" => String(cfg.name.clone()),
                "period_s" => Double(p.period_s),
                "k" => DoubleArray(k_now.clone()),
                "q" => DoubleArray(q.clone()),
                "design_model" => String(p.design_model.name().into()),
                "design_substeps" => Integer(i64::from(p.design_substeps)),
                "scenario" => String(cfg.scenario.name().into()),
                "r" => Double(p.r),
                "s" => Double(p.s_per_s),
                "servo_max_torque_nm" => Double(p.servo_max_torque_nm),
                "target_rad" => Double(p.target_rad),
                "torque_limit_nm" => Double(p.torque_limit_nm.unwrap_or(0.0)),
                "mass_kg" => Double(ankle?.0),
                "length_m" => Double(ankle?.1),
                "gravity" => Double(gravity?),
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
    /// The node name the flags ask for (the default for `__node`): `--name`, else the law,
    /// else a placeholder until the params file names the law.
    pub fn default_node_name(cli: &Cli) -> String {
        cli.name
            .clone()
            .or_else(|| cli.law.map(|l| l.as_str().to_owned()))
            .unwrap_or_else(|| "controller".to_owned())
    }

    /// [`ControllerConfig::resolve_with`] without `--ros-args`.
    pub fn resolve(cli: &Cli) -> Result<Self, ConfigError> {
        Self::resolve_with(cli, &NodeArgs::root(&Self::default_node_name(cli)))
    }

    /// Merge defaults, params file, the `--ros-args` parameters and flags (`cli` already
    /// without the flags a later `-p` replaces); check each value by its parameter's rule,
    /// then validate the whole by building the law.
    pub fn resolve_with(cli: &Cli, node: &NodeArgs) -> Result<Self, ConfigError> {
        let renamed = node.renamed().then(|| node.identity.name.clone());
        for n in cli.name.iter().chain(&renamed) {
            TABLE
                .spec("controller_name")
                .check(&ParameterValue::String(n.clone()))?;
        }
        let namespace = node.identity.namespace.clone();
        let names =
            msgs::topics::Resolved::new(node).map_err(|e| err("--ros-args", e.to_string()))?;
        // The params-file section is the node's name, which defaults to the law.
        let file = match &cli.params_file {
            Some(path) => {
                let section = renamed
                    .clone()
                    .or_else(|| cli.name.clone())
                    .or_else(|| cli.law.map(|l| l.as_str().to_owned()))
                    .map(|n| msgs::ros_args::node_fqn(&namespace, &n))
                    .unwrap_or_default();
                msgs::params::read_params_file(path, &section)?
            }
            None => msgs::params::ParamMap::new(),
        };
        let file = node.over(file);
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
        let name = renamed
            .or_else(|| cli.name.clone())
            .unwrap_or_else(|| law.as_str().to_owned());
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
            ScenarioKind::Ankle | ScenarioKind::Leg => Plant::default(),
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
        let mut design = Design::for_scenario(scenario, params);
        // Params file first (the same rules as `ros2 param set`), then the flags.
        let mut file_k = None;
        for (key, pv) in &given {
            match TABLE.spec(key).apply {
                Apply::StartUp => continue,
                Apply::Law if *key == "k" => file_k = Some(pv.clone()),
                Apply::Law => design = apply_unchecked(&design, key, pv)?,
            }
        }
        if law != Law::Lqr {
            if let Some(k) = &file_k {
                design = apply_unchecked(&design, "k", k)?;
            }
        }
        if let Some(k) = &cli.k {
            let v = ParameterValue::DoubleArray(parse_vec("k", k)?);
            design = apply_unchecked(&design, "k", &v)?;
        }
        if let Some(q) = &cli.q {
            let v = ParameterValue::DoubleArray(parse_vec("q", q)?);
            design = apply_unchecked(&design, "q", &v)?;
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
                design = apply_unchecked(&design, name, &pv)?;
            }
        }
        if let Some(m) = cli.design_model {
            design.one.design_model = m;
        }
        if let Some(n) = cli.design_substeps {
            let pv = ParameterValue::Integer(i64::from(n));
            TABLE.spec("design_substeps").check(&pv)?;
            design = apply_unchecked(&design, "design_substeps", &pv)?;
        }
        design.one.allow_unstable = cli.allow_unstable;
        let built = build_design(law, &design).map_err(ConfigError::Model)?;
        // An lqr's k is derived (dlqr); a dumped one must be the same gain.
        if let (Law::Lqr, Some(ParameterValue::DoubleArray(k))) = (law, &file_k) {
            let derived = built.gain_matrix().map(row_major).unwrap_or_default();
            let matches =
                k.len() == derived.len() && k.iter().zip(&derived).all(|(a, b)| same(*a, *b));
            if !matches {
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
        if let (Some(j), ScenarioKind::Leg) = (&joint, scenario) {
            return Err(err(
                "joint",
                format!("'{j}' selects one joint; the leg's controller answers the states of all its joints"),
            ));
        }
        let priority_spec = TABLE.spec(msgs::sched::THREAD_PRIORITY);
        let thread_priority = match cli.thread_priority {
            Some(p) => ParameterValue::Integer(p),
            None => given
                .get(priority_spec.name)
                .cloned()
                .or_else(|| priority_spec.default_value())
                .expect("thread_priority has a default"),
        };
        priority_spec.check(&thread_priority)?;
        let ParameterValue::Integer(thread_priority) = thread_priority else {
            unreachable!("checked as an integer")
        };
        Ok(Self {
            name,
            namespace,
            names,
            law,
            params: design.one,
            leg: design.leg,
            scenario,
            joint,
            use_sim_time,
            // The table's rule (0..=99) makes the conversion exact.
            thread_priority: thread_priority as u8,
        })
    }
}

/// Start-up merge of one value: shape-checked, validated later as a whole
/// (`k` is accepted for every law so one params file can serve several).
fn apply_unchecked(d: &Design, name: &str, v: &ParameterValue) -> Result<Design, ParamError> {
    set_field(Law::Gains, d, name, v)
}

#[cfg(test)]
mod tests;
