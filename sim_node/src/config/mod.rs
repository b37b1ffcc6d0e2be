//! `sim_node`'s configuration: command-line flags, a ROS 2 style parameters
//! YAML (`--params-file`, `sim: ros__parameters: {...}`), the `--ros-args`
//! (`msgs::ros_args::NodeArgs`: name, namespace, remaps, `-p`), and their merge.
//! Precedence: built-in defaults < params file < explicit flags, as with
//! `ros2 run ... --ros-args --params-file f -p x:=y`; a flag against a `-p` or a
//! ROS section's `--params-file`: the later on the command line wins.
//!
//! Every bad value ends up as one [`ConfigError`] line that names the field.

use std::path::PathBuf;

use clap::Parser;
use msgs::param_table::{choice_parser, Choice, ParamError, ParamSpec};
use msgs::params::ParamMap;
use msgs::ros_args::NodeArgs;
use ros2_client::ParameterValue;
use sim_core::{AnkleJoint, ScenarioConfig, Stepper};

use crate::params::{Apply, TABLE};
pub use crate::params::{FallbackKind, JointKind, Mode, ScenarioKind, StepperKind};
use crate::supervisor::WatchdogConfig;

/// Command-line flags. Every scenario/loop flag is optional so that a params
/// file can set it; [`SimConfig::resolve`] applies the defaults.
#[derive(Parser, Debug, Default, Clone)]
#[command(
    name = "sim_node",
    version,
    allow_negative_numbers = true,
    about = "ODE simulation of the paper's ankle / falling-body experiments as a ROS 2 node"
)]
pub struct Cli {
    /// ROS node name.
    #[arg(long)]
    pub node_name: Option<String>,
    /// Scenario: the ankle (inverted pendulum) or the falling body.
    #[arg(long, value_parser = choice_parser::<ScenarioKind>())]
    pub scenario: Option<ScenarioKind>,
    /// Loop mode.
    #[arg(long, value_parser = choice_parser::<Mode>())]
    pub mode: Option<Mode>,
    /// Control rate, Hz (one tick = one control period; ODE substeps inside it).
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// ODE steps per control period.
    #[arg(long)]
    pub substeps: Option<u32>,
    /// Real-time mode: how long into the period to wait for the active
    /// controller's command, ms (default: half the period).
    #[arg(long)]
    pub command_deadline_ms: Option<f64>,
    /// Lockstep: how long to wait for the active command before the watchdog acts, ms.
    #[arg(long)]
    pub lockstep_timeout_ms: Option<f64>,
    /// Lockstep: fail if the active controller has not answered within this time, s.
    #[arg(long)]
    pub start_timeout_s: Option<f64>,
    /// Lockstep: republish the current state at this interval while waiting, ms.
    #[arg(long)]
    pub retry_interval_ms: Option<f64>,
    /// Lockstep: pace at this multiple of real time (0 or absent: as fast as possible).
    #[arg(long)]
    pub real_time_factor: Option<f64>,
    /// Stop after this many seconds of sim time, then exit 0.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Scheduled impulses: `T:TORQUE[,T:TORQUE...]` (sim time s : N·m about the joint axis).
    #[arg(long)]
    pub impulse_at: Option<String>,
    /// The controller in charge at start (may not have been heard yet).
    #[arg(long)]
    pub active: Option<String>,
    /// What to apply when the active controller is lost: zero | damp.
    #[arg(long, value_parser = choice_parser::<FallbackKind>())]
    pub fallback: Option<FallbackKind>,
    /// Damping gain of the `damp` fallback, N·m per rad/s.
    #[arg(long)]
    pub fallback_damping: Option<f64>,
    /// Standby controller to make active when the active one is lost.
    #[arg(long)]
    pub failover: Option<String>,
    /// Consecutive stale ticks before the active controller counts as lost.
    #[arg(long)]
    pub command_timeout_ticks: Option<u32>,
    /// Commands with |torque| above this are rejected, N·m.
    #[arg(long)]
    pub max_torque_nm: Option<f64>,
    /// Motor commands with |velocity| above this are rejected, rad/s.
    #[arg(long)]
    pub max_velocity_rad_s: Option<f64>,
    /// ROS 2 parameters YAML (`<node>: ros__parameters: {...}`).
    #[arg(long)]
    pub params_file: Option<PathBuf>,
    /// Before the first tick, wait until /joint_states has this many matched
    /// subscribers (controllers, recorders, observers), at most --start-timeout-s.
    #[arg(long)]
    pub wait_subscribers: Option<u32>,
    /// Write per-tick timing (latency, lateness, source) as CSV at exit.
    #[arg(long)]
    pub latency_log: Option<PathBuf>,
    /// Timer slack of the tick thread, ns (Linux default 50000; 1 = wake on time).
    #[arg(long)]
    pub timer_slack_ns: Option<u64>,
    /// Busy-wait the last N µs before each tick instead of sleeping (real-time mode).
    #[arg(long)]
    pub busy_wait_us: Option<u64>,
    /// SCHED_FIFO priority of all the node's threads (1..99; 0: the default scheduler).
    #[arg(long, allow_negative_numbers = true)]
    pub thread_priority: Option<i64>,

    // Scenario parameters.
    /// Ankle: sphere mass, kg.
    #[arg(long)]
    pub mass_kg: Option<f64>,
    /// Ankle: joint-to-sphere-centre distance, m.
    #[arg(long)]
    pub length_m: Option<f64>,
    /// Ankle: gravity, m/s².
    #[arg(long)]
    pub gravity: Option<f64>,
    /// Ankle joint: hinge (about +y) or ball (as in the paper).
    #[arg(long, value_parser = choice_parser::<JointKind>())]
    pub joint: Option<JointKind>,
    /// World ERP.
    #[arg(long)]
    pub erp: Option<f64>,
    /// World CFM.
    #[arg(long)]
    pub cfm: Option<f64>,
    /// ODE stepper: step (reproducible) | quick_step.
    #[arg(long, value_parser = choice_parser::<StepperKind>())]
    pub stepper: Option<StepperKind>,
    /// Initial joint angle, rad.
    #[arg(long)]
    pub initial_angle_rad: Option<f64>,
    /// Initial joint rate, rad/s.
    #[arg(long)]
    pub initial_rate_rad_s: Option<f64>,
    /// Ground plane with contacts (ankle).
    #[arg(long)]
    pub ground: Option<bool>,
}

/// One bad configuration item; every variant names the parameter or file,
/// and the model is the scenario.
pub type ConfigError = msgs::params::ConfigError<ScenarioRefused>;

/// The scenario refused its configuration.
#[derive(Debug, thiserror::Error)]
#[error("scenario: {0}")]
pub struct ScenarioRefused(#[from] pub sim_core::SimError);

fn refused(e: sim_core::SimError) -> ConfigError {
    ConfigError::Model(e.into())
}

fn bad(name: &str, msg: impl Into<String>) -> ConfigError {
    ConfigError::param(name, msg)
}

/// The flags whose parameter has another name (`-p active_controller:=` replaces `--active`).
pub const FLAG_ALIASES: &[(&str, &str)] = &[("active_controller", "active")];

/// The sim's services, as the node resolves `~/pause`, `~/step`, `~/reset`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceNames {
    /// SetBool: stop / resume ticking.
    pub pause: String,
    /// Trigger: one tick while paused.
    pub step: String,
    /// Trigger: back to the initial state.
    pub reset: String,
}

impl ServiceNames {
    fn new(node: &NodeArgs) -> Result<Self, msgs::ros_args::NameError> {
        Ok(ServiceNames {
            pause: node.service("~/pause")?,
            step: node.service("~/step")?,
            reset: node.service("~/reset")?,
        })
    }
}

/// The resolved configuration of one sim run.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// ROS node name.
    pub node_name: String,
    /// ROS namespace (`/`, `/robot1`).
    pub namespace: String,
    /// The topics, resolved in the namespace and remapped.
    pub names: msgs::topics::Resolved,
    /// The services, resolved under the node and remapped.
    pub services: ServiceNames,
    /// Which scenario.
    pub scenario_kind: ScenarioKind,
    /// The scenario's full configuration.
    pub scenario: ScenarioConfig,
    /// Loop mode.
    pub mode: Mode,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// ODE steps per tick.
    pub substeps: u32,
    /// Real-time mode: command deadline into the period, s.
    pub command_deadline_s: f64,
    /// Lockstep: per-tick wait for the active command, s.
    pub lockstep_timeout_s: f64,
    /// Start-up wait (first answer, subscribers), s.
    pub start_timeout_s: f64,
    /// Lockstep: state republish interval while waiting, s.
    pub retry_interval_s: f64,
    /// Lockstep pacing (0: unpaced).
    pub real_time_factor: f64,
    /// Stop after this much sim time, s.
    pub duration_s: Option<f64>,
    /// `--impulse-at`.
    pub impulses: Vec<crate::schedule::ScheduledImpulse>,
    /// The controller in charge at start.
    pub active: String,
    /// The watchdog at start (timeout, fallback, failover).
    pub watchdog: WatchdogConfig,
    /// The `fallback_damping` parameter, N·m·s/rad (used by `damp`).
    pub fallback_damping: f64,
    /// Commands above this torque are rejected, N·m.
    pub max_torque_nm: f64,
    /// Motor commands above this velocity are rejected, rad/s.
    pub max_velocity_rad_s: f64,
    /// `--latency-log` CSV path.
    pub latency_log: Option<PathBuf>,
    /// `--wait-subscribers`.
    pub wait_subscribers: u32,
    /// Tick-thread timer slack, ns.
    pub timer_slack_ns: u64,
    /// Busy-wait before each tick, µs.
    pub busy_wait_us: u64,
    /// `SCHED_FIFO` priority of the node's threads (0: the default scheduler).
    pub thread_priority: u8,
}

impl SimConfig {
    /// One control period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// The node's name as `/diagnostics` statuses carry it: the base name in the root
    /// namespace (`sim`), otherwise the FQN without its leading `/` (`robot1/sim`), so the
    /// robots on one domain are told apart on the global topic.
    pub fn status_prefix(&self) -> String {
        msgs::ros_args::node_fqn(&self.namespace, &self.node_name)[1..].to_owned()
    }

    /// The declared parameters with their start-up values; `plant` is the
    /// built one-joint scenario's plant model (for `plant_b`).
    pub fn declared_values(
        &self,
        plant: Option<sim_core::Plant>,
    ) -> Vec<(&'static ParamSpec<Apply>, ParameterValue)> {
        use ParameterValue::{Double, Integer, String as S};
        let common = self.scenario.common();
        let ankle = match &self.scenario {
            ScenarioConfig::Ankle(a) => Some(a),
            _ => None,
        };
        let leg = match &self.scenario {
            ScenarioConfig::Leg(l) => Some(l),
            _ => None,
        };
        let gravity = match &self.scenario {
            ScenarioConfig::Ankle(a) => Some(a.gravity_m_s2),
            ScenarioConfig::Leg(l) => Some(l.gravity_m_s2),
            ScenarioConfig::FallingBody(_) => None,
        };
        let plant_b = match plant {
            Some(sim_core::Plant::FallingBody { b }) => Some(b),
            _ => None,
        };
        TABLE
            .declared()
            .filter_map(|spec| {
                let v = match spec.name {
                    "active_controller" => S(self.active.clone()),
                    "fallback" => S(FallbackKind::of_fallback(&self.watchdog.fallback)
                        .name()
                        .into()),
                    "fallback_damping" => Double(self.fallback_damping),
                    "failover" => S(self.watchdog.failover.clone().unwrap_or_default()),
                    "command_timeout_ticks" => {
                        Integer(i64::from(self.watchdog.command_timeout_ticks))
                    }
                    "scenario" => S(self.scenario_kind.name().into()),
                    "mode" => S(self.mode.name().into()),
                    "rate_hz" => Double(self.rate_hz),
                    "substeps" => Integer(i64::from(self.substeps)),
                    "command_deadline_ms" => Double(self.command_deadline_s * 1000.0),
                    "lockstep_timeout_ms" => Double(self.lockstep_timeout_s * 1000.0),
                    "joint_name" => S(self.scenario_kind.joint_names().join(",")),
                    "erp" => Double(common.erp),
                    "cfm" => Double(common.cfm),
                    "stepper" => S(match common.stepper {
                        Stepper::Step => StepperKind::Step.name().into(),
                        Stepper::QuickStep { .. } => StepperKind::QuickStep.name().into(),
                    }),
                    "max_torque_nm" => Double(self.max_torque_nm),
                    "max_velocity_rad_s" => Double(self.max_velocity_rad_s),
                    "plant_b" => Double(plant_b?),
                    "mass_kg" => Double(ankle?.mass_kg),
                    "length_m" => Double(ankle?.length_m),
                    "gravity" => Double(gravity?),
                    "lower_length_m" => Double(leg?.geometry.lower.length_m),
                    "lower_mass_kg" => Double(leg?.geometry.lower.mass_kg),
                    "upper_length_m" => Double(leg?.geometry.upper.length_m),
                    "upper_mass_kg" => Double(leg?.geometry.upper.mass_kg),
                    "link_width_m" => Double(leg?.geometry.lower.width_m),
                    other => unreachable!("declared parameter '{other}' has no value"),
                };
                Some((spec, v))
            })
            .collect()
    }
}

/// The values given on the command line and in the params file, each read
/// through its spec (the flag wins).
struct Sources<'a> {
    cli: Vec<(&'static str, ParameterValue)>,
    file: &'a ParamMap,
}

impl Sources<'_> {
    fn value(&self, name: &'static str) -> Result<Option<ParameterValue>, ParamError> {
        let spec = TABLE.spec(name);
        if let Some((_, v)) = self.cli.iter().find(|(n, _)| *n == name) {
            spec.check(v)?;
            return Ok(Some(v.clone()));
        }
        self.file.get(name).map(|y| spec.from_yaml(y)).transpose()
    }

    fn given(&self, name: &'static str) -> bool {
        self.cli.iter().any(|(n, _)| *n == name) || self.file.contains_key(name)
    }

    fn f64(&self, name: &'static str) -> Result<Option<f64>, ParamError> {
        Ok(match self.value(name)? {
            Some(ParameterValue::Double(d)) => Some(d),
            _ => None,
        })
    }

    fn f64_or_default(&self, name: &'static str) -> Result<f64, ParamError> {
        let d = match TABLE.spec(name).default_value() {
            Some(ParameterValue::Double(d)) => d,
            _ => unreachable!("'{name}' has a double default"),
        };
        Ok(self.f64(name)?.unwrap_or(d))
    }

    fn int_or_default(&self, name: &'static str) -> Result<i64, ParamError> {
        Ok(
            match self.value(name)?.or(TABLE.spec(name).default_value()) {
                Some(ParameterValue::Integer(i)) => i,
                _ => unreachable!("'{name}' has an integer default"),
            },
        )
    }

    fn string(&self, name: &'static str) -> Result<Option<String>, ParamError> {
        Ok(match self.value(name)? {
            Some(ParameterValue::String(s)) => Some(s),
            _ => None,
        })
    }

    fn choice<T: Choice>(&self, name: &'static str) -> Result<Option<T>, ParamError> {
        self.value(name)?.map(|v| T::of(name, &v)).transpose()
    }

    fn choice_or_default<T: Choice>(&self, name: &'static str) -> Result<T, ParamError> {
        let v = self
            .value(name)?
            .or(TABLE.spec(name).default_value())
            .expect("a choice with a default");
        T::of(name, &v)
    }

    fn bool(&self, name: &'static str) -> Result<Option<bool>, ParamError> {
        Ok(match self.value(name)? {
            Some(ParameterValue::Boolean(b)) => Some(b),
            _ => None,
        })
    }
}

/// The flags, as the parameters they set.
fn cli_values(cli: &Cli) -> Result<Vec<(&'static str, ParameterValue)>, ConfigError> {
    use ParameterValue::{Boolean, Double, Integer, String as S};
    let mut v: Vec<(&'static str, ParameterValue)> = Vec::new();
    let mut f = |name: &'static str, x: Option<ParameterValue>| {
        if let Some(x) = x {
            v.push((name, x));
        }
    };
    let choice = |c: Option<&'static str>| c.map(|n| S(n.to_owned()));
    let int = |name: &'static str, x: Option<u64>| -> Result<Option<ParameterValue>, ConfigError> {
        x.map(|x| {
            i64::try_from(x)
                .map(Integer)
                .map_err(|_| bad(name, format!("{x} is too large")))
        })
        .transpose()
    };
    f("scenario", choice(cli.scenario.map(Choice::name)));
    f("mode", choice(cli.mode.map(Choice::name)));
    f("rate_hz", cli.rate_hz.map(Double));
    f("substeps", cli.substeps.map(|x| Integer(x.into())));
    f("command_deadline_ms", cli.command_deadline_ms.map(Double));
    f("lockstep_timeout_ms", cli.lockstep_timeout_ms.map(Double));
    f("start_timeout_s", cli.start_timeout_s.map(Double));
    f("retry_interval_ms", cli.retry_interval_ms.map(Double));
    f("real_time_factor", cli.real_time_factor.map(Double));
    f("duration", cli.duration.map(Double));
    f("impulse_at", cli.impulse_at.clone().map(S));
    f("active_controller", cli.active.clone().map(S));
    f("fallback", choice(cli.fallback.map(Choice::name)));
    f("fallback_damping", cli.fallback_damping.map(Double));
    f("failover", cli.failover.clone().map(S));
    f(
        "command_timeout_ticks",
        cli.command_timeout_ticks.map(|x| Integer(x.into())),
    );
    f("max_torque_nm", cli.max_torque_nm.map(Double));
    f("max_velocity_rad_s", cli.max_velocity_rad_s.map(Double));
    f(
        "wait_subscribers",
        cli.wait_subscribers.map(|x| Integer(x.into())),
    );
    f("timer_slack_ns", int("timer_slack_ns", cli.timer_slack_ns)?);
    f("busy_wait_us", int("busy_wait_us", cli.busy_wait_us)?);
    f(
        msgs::sched::THREAD_PRIORITY,
        cli.thread_priority.map(Integer),
    );
    f("mass_kg", cli.mass_kg.map(Double));
    f("length_m", cli.length_m.map(Double));
    f("gravity", cli.gravity.map(Double));
    f("joint", choice(cli.joint.map(Choice::name)));
    f("erp", cli.erp.map(Double));
    f("cfm", cli.cfm.map(Double));
    f("stepper", choice(cli.stepper.map(Choice::name)));
    f("initial_angle_rad", cli.initial_angle_rad.map(Double));
    f("initial_rate_rad_s", cli.initial_rate_rad_s.map(Double));
    f("ground", cli.ground.map(Boolean));
    Ok(v)
}

/// Derived values in a params file (what `ros2 param dump` writes) must
/// agree with what the sim derives itself.
fn check_derived(
    src: &Sources,
    kind: ScenarioKind,
    scenario: &ScenarioConfig,
) -> Result<(), ConfigError> {
    if let Some(j) = src.string("joint_name")? {
        let names = kind.joint_names().join(",");
        if j != names {
            return Err(bad(
                "joint_name",
                format!(
                    "'{j}' does not match the {} scenario's joints '{names}' (it is derived; remove it or make it match)",
                    kind.name(),
                ),
            ));
        }
    }
    if let Some(b) = src.f64("plant_b")? {
        let built = sim_core::Scenario::new(scenario).map_err(refused)?;
        let sim_core::Plant::FallingBody { b: derived } = built.plant() else {
            unreachable!("plant_b is refused for the ankle before this check")
        };
        if (b - derived).abs() > 1e-9 * derived.abs().max(1.0) {
            return Err(bad(
                "plant_b",
                format!("{b} does not match the falling body's b = {derived} (it is derived; remove it or make it match)"),
            ));
        }
    }
    Ok(())
}

impl SimConfig {
    /// The node name the flags ask for (the default for `__node`).
    pub fn default_node_name(cli: &Cli) -> &str {
        cli.node_name.as_deref().unwrap_or(msgs::nodes::SIM)
    }

    /// [`SimConfig::resolve_with`] without `--ros-args`.
    pub fn resolve(cli: &Cli) -> Result<Self, ConfigError> {
        Self::resolve_with(cli, &NodeArgs::root(Self::default_node_name(cli)))
    }

    /// Merge defaults, the params file, the `--ros-args` parameters and the flags (`cli`
    /// already without the flags a later `-p` replaces), and validate each value by its
    /// parameter's rule.
    pub fn resolve_with(cli: &Cli, node: &NodeArgs) -> Result<Self, ConfigError> {
        let node_name = node.identity.name.clone();
        let names =
            msgs::topics::Resolved::new(node).map_err(|e| bad("--ros-args", e.to_string()))?;
        let services = ServiceNames::new(node).map_err(|e| bad("--ros-args", e.to_string()))?;
        let file = match &cli.params_file {
            Some(p) => msgs::params::read_params_file(p, &node.identity.fqn())?,
            None => ParamMap::new(),
        };
        let file = node.over(file);
        // Unknown keys in the params file or `-p` are errors, not silently ignored.
        if let Some(k) = file
            .keys()
            .find(|k| TABLE.get(k).is_none() && k.as_str() != msgs::params::USE_SIM_TIME)
        {
            return Err(bad(k, "unknown parameter for sim_node"));
        }
        if msgs::params::use_sim_time(&file)? == Some(true) {
            return Err(bad(
                msgs::params::USE_SIM_TIME,
                "true is not supported: sim_node is the /clock source and always runs on its own sim time",
            ));
        }
        let src = Sources {
            cli: cli_values(cli)?,
            file: &file,
        };

        let scenario_kind: ScenarioKind = src.choice_or_default("scenario")?;
        for spec in TABLE.0 {
            if let Some(only) = crate::params::scenario_only(spec.name) {
                if !only.contains(&scenario_kind) && src.given(spec.name) {
                    let names: Vec<&str> = only.iter().map(|k| k.name()).collect();
                    return Err(bad(
                        spec.name,
                        format!("applies to the {} scenario only", names.join(" and ")),
                    ));
                }
            }
        }
        let mode: Mode = src.choice_or_default("mode")?;
        let rate_hz = src.f64_or_default("rate_hz")?;
        let period_s = 1.0 / rate_hz;
        let substeps = src.int_or_default("substeps")? as u32;
        let deadline_ms = src.f64("command_deadline_ms")?.unwrap_or(period_s * 500.0);
        if deadline_ms >= period_s * 1000.0 {
            return Err(bad(
                "command_deadline_ms",
                format!(
                    "must be in [0, period) = [0, {:.3}) ms, got {deadline_ms}",
                    period_s * 1000.0
                ),
            ));
        }
        let lockstep_timeout_ms = src.f64_or_default("lockstep_timeout_ms")?;
        let start_timeout_s = src.f64_or_default("start_timeout_s")?;
        let retry_interval_ms = src.f64_or_default("retry_interval_ms")?;
        let real_time_factor = src.f64_or_default("real_time_factor")?;
        let duration_s = src.f64("duration")?;
        let impulses = match src.string("impulse_at")? {
            Some(s) => crate::schedule::parse_impulses(&s).map_err(|m| {
                bad(
                    "impulse_at",
                    msgs::param_table::truncate(&m.to_string(), 200).into_owned(),
                )
            })?,
            None => Vec::new(),
        };
        let active = src.string("active_controller")?.unwrap_or_default();
        let fallback_damping = src.f64_or_default("fallback_damping")?;
        let fallback = src
            .choice_or_default::<FallbackKind>("fallback")?
            .with_gain(fallback_damping);
        let failover = src.string("failover")?.filter(|s| !s.is_empty());
        let command_timeout_ticks = src.int_or_default("command_timeout_ticks")? as u32;
        let max_torque_nm = src.f64_or_default("max_torque_nm")?;
        let max_velocity_rad_s = src.f64_or_default("max_velocity_rad_s")?;
        let timer_slack_ns = src.int_or_default("timer_slack_ns")? as u64;
        let busy_wait_us = src.int_or_default("busy_wait_us")? as u64;
        if busy_wait_us as f64 >= period_s * 1e6 {
            return Err(bad("busy_wait_us", "must be shorter than the period"));
        }
        let wait_subscribers = src.int_or_default("wait_subscribers")? as u32;
        // The table's rule (0..=99) makes the conversion exact.
        let thread_priority = src.int_or_default(msgs::sched::THREAD_PRIORITY)? as u8;

        // Scenario: start from its own defaults, override what was given.
        let mut scenario = ScenarioConfig::default_for(scenario_kind);
        let initial_angle_rad = src.f64("initial_angle_rad")?;
        let initial_rate_rad_s = src.f64("initial_rate_rad_s")?;
        {
            let common = scenario.common_mut();
            common.control_period_s = period_s;
            common.substeps = substeps;
            if let Some(v) = src.f64("erp")? {
                common.erp = v;
            }
            if let Some(v) = src.f64("cfm")? {
                common.cfm = v;
            }
            if let Some(s) = src.choice::<StepperKind>("stepper")? {
                common.stepper = match s {
                    StepperKind::Step => Stepper::Step,
                    StepperKind::QuickStep => Stepper::QuickStep { iterations: 20 },
                };
            }
            if scenario_kind != ScenarioKind::Leg {
                if let Some(v) = initial_angle_rad {
                    common.initial_angle_rad = v;
                }
                if let Some(v) = initial_rate_rad_s {
                    common.initial_rate_rad_s = v;
                }
            }
        }
        if let ScenarioConfig::Leg(l) = &mut scenario {
            let width = src.f64_or_default("link_width_m")?;
            l.geometry.lower = control::leg::LinkGeometry::uniform(
                src.f64_or_default("lower_length_m")?,
                src.f64_or_default("lower_mass_kg")?,
                width,
            );
            l.geometry.upper = control::leg::LinkGeometry::uniform(
                src.f64_or_default("upper_length_m")?,
                src.f64_or_default("upper_mass_kg")?,
                width,
            );
            if let Some(v) = src.f64("gravity")? {
                l.gravity_m_s2 = v;
            }
            if let Some(g) = src.bool("ground")? {
                l.ground = g;
            }
            l.initial_angles_rad = [
                initial_angle_rad.unwrap_or(0.0),
                src.f64_or_default("initial_hip_angle_rad")?,
            ];
            l.initial_rates_rad_s = [
                initial_rate_rad_s.unwrap_or(0.0),
                src.f64_or_default("initial_hip_rate_rad_s")?,
            ];
        }
        if let ScenarioConfig::Ankle(a) = &mut scenario {
            if let Some(v) = src.f64("mass_kg")? {
                a.mass_kg = v;
            }
            if let Some(v) = src.f64("length_m")? {
                a.length_m = v;
            }
            if let Some(v) = src.f64("gravity")? {
                a.gravity_m_s2 = v;
            }
            if let Some(j) = src.choice::<JointKind>("joint")? {
                a.joint = match j {
                    JointKind::Hinge => AnkleJoint::Hinge,
                    JointKind::Ball => AnkleJoint::Ball,
                };
            }
            if let Some(g) = src.bool("ground")? {
                a.ground = g;
            }
        }
        // Validate the scenario now (Sim::new checks every field again).
        sim_core::Sim::new(&scenario).map_err(refused)?;
        check_derived(&src, scenario_kind, &scenario)?;

        Ok(SimConfig {
            node_name,
            namespace: node.identity.namespace.clone(),
            names,
            services,
            scenario_kind,
            scenario,
            mode,
            rate_hz,
            substeps,
            command_deadline_s: deadline_ms / 1000.0,
            lockstep_timeout_s: lockstep_timeout_ms / 1000.0,
            start_timeout_s,
            retry_interval_s: retry_interval_ms / 1000.0,
            real_time_factor,
            duration_s,
            impulses,
            active,
            watchdog: WatchdogConfig {
                command_timeout_ticks,
                fallback,
                failover,
            },
            fallback_damping,
            max_torque_nm,
            max_velocity_rad_s,
            latency_log: cli.latency_log.clone(),
            wait_subscribers,
            timer_slack_ns,
            busy_wait_us,
            thread_priority,
        })
    }
}

#[cfg(test)]
mod tests;
