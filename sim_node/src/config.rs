//! `sim_node`'s configuration: command-line flags, a ROS 2 style parameters
//! YAML (`--params-file`, `sim: ros__parameters: {...}`), and their merge.
//! Precedence: built-in defaults < params file < explicit flags, as with
//! `ros2 run ... --ros-args --params-file f -p x:=y`.
//!
//! Every bad value ends up as one [`ConfigError`] line that names the field.

use std::path::PathBuf;

use clap::{Parser, ValueEnum};
use sim_core::{AnkleConfig, AnkleJoint, FallingBodyConfig, ScenarioConfig, Stepper};

use crate::supervisor::{Fallback, WatchdogConfig};

/// Loop mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// Tick on a fixed wall-clock grid at `--rate-hz`.
    Realtime,
    /// Tick k waits for the active controller's command stamped t_k.
    Lockstep,
}

impl Mode {
    pub fn label(&self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

/// Which experiment of the paper to simulate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ScenarioKind {
    Ankle,
    #[value(name = "falling_body")]
    FallingBody,
}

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
    #[arg(long, value_enum)]
    pub scenario: Option<ScenarioKind>,
    /// Loop mode.
    #[arg(long, value_enum)]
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
    #[arg(long)]
    pub fallback: Option<String>,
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
    #[arg(long)]
    pub joint: Option<String>,
    /// World ERP.
    #[arg(long)]
    pub erp: Option<f64>,
    /// World CFM.
    #[arg(long)]
    pub cfm: Option<f64>,
    /// ODE stepper: step (reproducible) | quick_step.
    #[arg(long)]
    pub stepper: Option<String>,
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

/// One bad configuration item.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{0}")]
    ParamsFile(String),
    #[error("parameter '{name}': {msg}")]
    Bad { name: String, msg: String },
    #[error("scenario: {0}")]
    Scenario(String),
}

fn bad(name: &str, msg: impl Into<String>) -> ConfigError {
    ConfigError::Bad {
        name: name.to_owned(),
        msg: msg.into(),
    }
}

/// The resolved configuration of one sim run.
#[derive(Clone, Debug)]
pub struct SimConfig {
    pub node_name: String,
    pub scenario_kind: ScenarioKind,
    pub scenario: ScenarioConfig,
    pub mode: Mode,
    pub rate_hz: f64,
    pub substeps: u32,
    pub command_deadline_s: f64,
    pub lockstep_timeout_s: f64,
    pub start_timeout_s: f64,
    pub retry_interval_s: f64,
    pub real_time_factor: f64,
    pub duration_s: Option<f64>,
    pub impulses: Vec<crate::schedule::ScheduledImpulse>,
    pub active: String,
    pub watchdog: WatchdogConfig,
    pub fallback_name: String,
    pub fallback_damping: f64,
    pub max_torque_nm: f64,
    pub max_velocity_rad_s: f64,
    pub latency_log: Option<PathBuf>,
    pub wait_subscribers: u32,
    pub timer_slack_ns: u64,
    pub busy_wait_us: u64,
}

impl SimConfig {
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

pub use msgs::params::{parse_params_yaml, ParamMap};

fn read_params_file(path: &std::path::Path, node: &str) -> Result<ParamMap, ConfigError> {
    msgs::params::read_params_file(path, node).map_err(ConfigError::ParamsFile)
}

/// Typed access to a params-file map; every getter names the key on error.
struct Params<'a>(&'a ParamMap, Vec<&'static str>);

impl<'a> Params<'a> {
    fn f64(&mut self, key: &'static str) -> Result<Option<f64>, ConfigError> {
        self.1.push(key);
        match self.0.get(key) {
            None => Ok(None),
            Some(v) => v
                .as_f64()
                .map(Some)
                .ok_or_else(|| bad(key, format!("expected a number, got {v:?}"))),
        }
    }
    fn u32(&mut self, key: &'static str) -> Result<Option<u32>, ConfigError> {
        self.1.push(key);
        match self.0.get(key) {
            None => Ok(None),
            Some(v) => v
                .as_u64()
                .and_then(|x| u32::try_from(x).ok())
                .map(Some)
                .ok_or_else(|| bad(key, format!("expected a non-negative integer, got {v:?}"))),
        }
    }
    fn string(&mut self, key: &'static str) -> Result<Option<String>, ConfigError> {
        self.1.push(key);
        match self.0.get(key) {
            None => Ok(None),
            Some(v) => v
                .as_str()
                .map(|s| Some(s.to_owned()))
                .ok_or_else(|| bad(key, format!("expected a string, got {v:?}"))),
        }
    }
    fn bool(&mut self, key: &'static str) -> Result<Option<bool>, ConfigError> {
        self.1.push(key);
        match self.0.get(key) {
            None => Ok(None),
            Some(v) => v
                .as_bool()
                .map(Some)
                .ok_or_else(|| bad(key, format!("expected true/false, got {v:?}"))),
        }
    }
}

fn finite_pos(name: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(bad(name, format!("must be finite and > 0, got {v}")))
    }
}

impl SimConfig {
    /// Merge defaults, the params file and the flags, and validate.
    pub fn resolve(cli: &Cli) -> Result<Self, ConfigError> {
        let node_name = cli.node_name.clone().unwrap_or_else(|| "sim".to_owned());
        let empty = ParamMap::new();
        let file = match &cli.params_file {
            Some(p) => read_params_file(p, &node_name)?,
            None => empty,
        };
        let mut f = Params(&file, Vec::new());

        let scenario_kind = match (cli.scenario, f.string("scenario")?) {
            (Some(k), _) => k,
            (None, Some(s)) => ScenarioKind::from_str(&s, false).map_err(|_| {
                bad(
                    "scenario",
                    format!("unknown scenario '{s}' (ankle | falling_body)"),
                )
            })?,
            (None, None) => ScenarioKind::Ankle,
        };
        let mode = match (cli.mode, f.string("mode")?) {
            (Some(m), _) => m,
            (None, Some(s)) => Mode::from_str(&s, false)
                .map_err(|_| bad("mode", format!("unknown mode '{s}' (realtime | lockstep)")))?,
            (None, None) => Mode::Realtime,
        };
        let rate_hz = finite_pos("rate_hz", cli.rate_hz.or(f.f64("rate_hz")?).unwrap_or(30.0))?;
        if rate_hz > 100_000.0 {
            return Err(bad(
                "rate_hz",
                format!("{rate_hz} Hz is above the 100 kHz limit"),
            ));
        }
        let period_s = 1.0 / rate_hz;
        let substeps = cli.substeps.or(f.u32("substeps")?).unwrap_or(1);
        if substeps == 0 || substeps > 100_000 {
            return Err(bad(
                "substeps",
                format!("must be in 1..=100000, got {substeps}"),
            ));
        }
        let deadline_ms = cli
            .command_deadline_ms
            .or(f.f64("command_deadline_ms")?)
            .unwrap_or(period_s * 500.0);
        if !(deadline_ms.is_finite() && deadline_ms >= 0.0 && deadline_ms < period_s * 1000.0) {
            return Err(bad(
                "command_deadline_ms",
                format!(
                    "must be in [0, period) = [0, {:.3}) ms, got {deadline_ms}",
                    period_s * 1000.0
                ),
            ));
        }
        let lockstep_timeout_ms = finite_pos(
            "lockstep_timeout_ms",
            cli.lockstep_timeout_ms
                .or(f.f64("lockstep_timeout_ms")?)
                .unwrap_or(500.0),
        )?;
        let start_timeout_s = finite_pos(
            "start_timeout_s",
            cli.start_timeout_s
                .or(f.f64("start_timeout_s")?)
                .unwrap_or(20.0),
        )?;
        let retry_interval_ms = finite_pos(
            "retry_interval_ms",
            cli.retry_interval_ms
                .or(f.f64("retry_interval_ms")?)
                .unwrap_or(50.0),
        )?;
        let real_time_factor = cli
            .real_time_factor
            .or(f.f64("real_time_factor")?)
            .unwrap_or(0.0);
        if !(real_time_factor.is_finite() && real_time_factor >= 0.0) {
            return Err(bad(
                "real_time_factor",
                "must be finite and >= 0 (0 = unpaced)",
            ));
        }
        let duration_s = cli.duration.or(f.f64("duration")?);
        if let Some(d) = duration_s {
            finite_pos("duration", d)?;
        }
        let impulse_spec = cli.impulse_at.clone().or(f.string("impulse_at")?);
        let impulses = match impulse_spec {
            Some(s) => crate::schedule::parse_impulses(&s).map_err(|m| bad("impulse_at", m))?,
            None => Vec::new(),
        };
        let active = cli
            .active
            .clone()
            .or(f.string("active_controller")?)
            .unwrap_or_default();
        let fallback_name = cli
            .fallback
            .clone()
            .or(f.string("fallback")?)
            .unwrap_or_else(|| "zero".to_owned());
        let fallback_damping = cli
            .fallback_damping
            .or(f.f64("fallback_damping")?)
            .unwrap_or(5.0);
        let fallback =
            Fallback::parse(&fallback_name, fallback_damping).map_err(|m| bad("fallback", m))?;
        let failover = cli
            .failover
            .clone()
            .or(f.string("failover")?)
            .filter(|s| !s.is_empty());
        let command_timeout_ticks = cli
            .command_timeout_ticks
            .or(f.u32("command_timeout_ticks")?)
            .unwrap_or(3);
        if command_timeout_ticks == 0 {
            return Err(bad("command_timeout_ticks", "must be >= 1"));
        }
        let max_torque_nm = finite_pos(
            "max_torque_nm",
            cli.max_torque_nm
                .or(f.f64("max_torque_nm")?)
                .unwrap_or(1000.0),
        )?;
        let max_velocity_rad_s = finite_pos(
            "max_velocity_rad_s",
            cli.max_velocity_rad_s
                .or(f.f64("max_velocity_rad_s")?)
                .unwrap_or(1000.0),
        )?;

        let timer_slack_ns = cli
            .timer_slack_ns
            .or(f.u32("timer_slack_ns")?.map(u64::from))
            .unwrap_or(1);
        let busy_wait_us = cli
            .busy_wait_us
            .or(f.u32("busy_wait_us")?.map(u64::from))
            .unwrap_or(0);
        if busy_wait_us as f64 >= period_s * 1e6 {
            return Err(bad("busy_wait_us", "must be shorter than the period"));
        }
        let wait_subscribers = cli
            .wait_subscribers
            .or(f.u32("wait_subscribers")?)
            .unwrap_or(0);

        // Scenario: start from the paper's defaults, override what was given.
        let mut scenario = match scenario_kind {
            ScenarioKind::Ankle => ScenarioConfig::Ankle(AnkleConfig::default()),
            ScenarioKind::FallingBody => ScenarioConfig::FallingBody(FallingBodyConfig::default()),
        };
        let erp = cli.erp.or(f.f64("erp")?);
        let cfm = cli.cfm.or(f.f64("cfm")?);
        let stepper = cli.stepper.clone().or(f.string("stepper")?);
        let init_angle = cli.initial_angle_rad.or(f.f64("initial_angle_rad")?);
        let init_rate = cli.initial_rate_rad_s.or(f.f64("initial_rate_rad_s")?);
        let mass = cli.mass_kg.or(f.f64("mass_kg")?);
        let length = cli.length_m.or(f.f64("length_m")?);
        let gravity = cli.gravity.or(f.f64("gravity")?);
        let joint = cli.joint.clone().or(f.string("joint")?);
        let ground = cli.ground.or(f.bool("ground")?);
        {
            let common = match &mut scenario {
                ScenarioConfig::Ankle(a) => &mut a.common,
                ScenarioConfig::FallingBody(b) => &mut b.common,
            };
            common.control_period_s = period_s;
            common.substeps = substeps;
            if let Some(v) = erp {
                common.erp = v;
            }
            if let Some(v) = cfm {
                common.cfm = v;
            }
            if let Some(s) = stepper {
                common.stepper = match s.as_str() {
                    "step" => Stepper::Step,
                    "quick_step" => Stepper::QuickStep { iterations: 20 },
                    other => {
                        return Err(bad(
                            "stepper",
                            format!("unknown stepper '{other}' (step | quick_step)"),
                        ))
                    }
                };
            }
            if let Some(v) = init_angle {
                common.initial_angle_rad = v;
            }
            if let Some(v) = init_rate {
                common.initial_rate_rad_s = v;
            }
        }
        match &mut scenario {
            ScenarioConfig::Ankle(a) => {
                if let Some(v) = mass {
                    a.mass_kg = v;
                }
                if let Some(v) = length {
                    a.length_m = v;
                }
                if let Some(v) = gravity {
                    a.gravity_m_s2 = v;
                }
                if let Some(j) = joint {
                    a.joint = match j.as_str() {
                        "hinge" => AnkleJoint::Hinge,
                        "ball" => AnkleJoint::Ball,
                        other => {
                            return Err(bad(
                                "joint",
                                format!("unknown joint '{other}' (hinge | ball)"),
                            ))
                        }
                    };
                }
                if let Some(g) = ground {
                    a.ground = g;
                }
            }
            ScenarioConfig::FallingBody(_) => {
                for (name, given) in [
                    ("mass_kg", mass.is_some()),
                    ("length_m", length.is_some()),
                    ("gravity", gravity.is_some()),
                    ("joint", joint.is_some()),
                    ("ground", ground.is_some()),
                ] {
                    if given {
                        return Err(bad(name, "applies to the ankle scenario only"));
                    }
                }
            }
        }
        // Unknown keys in the params file are errors, not silently ignored.
        let known = f.1.clone();
        if let Some(k) = file
            .keys()
            .find(|k| !known.contains(&k.as_str()) && !IGNORED.contains(&k.as_str()))
        {
            return Err(bad(k, "unknown parameter for sim_node"));
        }
        // Validate the scenario now (Scenario::new checks every field again).
        sim_core::Scenario::new(&scenario).map_err(|e| ConfigError::Scenario(e.to_string()))?;

        Ok(SimConfig {
            node_name,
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
            fallback_name,
            fallback_damping,
            max_torque_nm,
            max_velocity_rad_s,
            latency_log: cli.latency_log.clone(),
            wait_subscribers,
            timer_slack_ns,
            busy_wait_us,
        })
    }
}

/// Standard node parameters a params file may carry that we accept and ignore.
const IGNORED: [&str; 1] = ["use_sim_time"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_ankle_at_30_hz() {
        let c = SimConfig::resolve(&Cli::default()).unwrap();
        assert_eq!(c.node_name, "sim");
        assert_eq!(c.rate_hz, 30.0);
        assert_eq!(c.mode, Mode::Realtime);
        assert!((c.command_deadline_s - 1.0 / 60.0).abs() < 1e-12);
        assert_eq!(c.watchdog.command_timeout_ticks, 3);
    }

    #[test]
    fn params_file_then_flags() {
        let yaml = "sim:\n  ros__parameters:\n    rate_hz: 100.0\n    substeps: 10\n    active_controller: lqr\n";
        let map = parse_params_yaml(yaml, "sim").unwrap();
        assert_eq!(map.len(), 3);
        let dir = std::env::temp_dir().join(format!("simcfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("p.yaml");
        std::fs::write(&p, yaml).unwrap();
        let cli = Cli {
            params_file: Some(p.clone()),
            substeps: Some(33),
            ..Cli::default()
        };
        let c = SimConfig::resolve(&cli).unwrap();
        assert_eq!(c.rate_hz, 100.0);
        assert_eq!(c.substeps, 33, "flag beats file");
        assert_eq!(c.active, "lqr");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn bad_values_name_the_field() {
        let cases: Vec<(Cli, &str)> = vec![
            (
                Cli {
                    rate_hz: Some(0.0),
                    ..Cli::default()
                },
                "rate_hz",
            ),
            (
                Cli {
                    substeps: Some(0),
                    ..Cli::default()
                },
                "substeps",
            ),
            (
                Cli {
                    erp: Some(1.5),
                    ..Cli::default()
                },
                "erp",
            ),
            (
                Cli {
                    mass_kg: Some(-1.0),
                    ..Cli::default()
                },
                "mass",
            ),
            (
                Cli {
                    fallback: Some("brake".into()),
                    ..Cli::default()
                },
                "fallback",
            ),
            (
                Cli {
                    command_deadline_ms: Some(40.0),
                    ..Cli::default()
                },
                "command_deadline_ms",
            ),
            (
                Cli {
                    impulse_at: Some("x".into()),
                    ..Cli::default()
                },
                "impulse_at",
            ),
            (
                Cli {
                    joint: Some("slider".into()),
                    ..Cli::default()
                },
                "joint",
            ),
        ];
        for (cli, field) in cases {
            let e = SimConfig::resolve(&cli).unwrap_err().to_string();
            assert!(e.contains(field), "expected '{field}' in: {e}");
        }
    }

    #[test]
    fn malformed_and_unknown_params_are_errors() {
        assert!(parse_params_yaml("sim: [", "sim")
            .unwrap_err()
            .contains("malformed"));
        assert!(parse_params_yaml("sim: {x: 1}", "sim")
            .unwrap_err()
            .contains("ros__parameters"));
        let dir = std::env::temp_dir().join(format!("simcfg2-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("p.yaml");
        std::fs::write(&p, "sim:\n  ros__parameters:\n    rate_hzz: 1.0\n").unwrap();
        let e = SimConfig::resolve(&Cli {
            params_file: Some(p),
            ..Cli::default()
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("rate_hzz"), "{e}");
        std::fs::remove_dir_all(dir).ok();
    }
}
