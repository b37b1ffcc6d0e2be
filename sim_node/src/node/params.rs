//! The sim's ROS 2 parameters: which are declared, which are read-only
//! once the loop runs, and how a run-time set is validated and queued for the
//! tick loop.

use std::sync::atomic::Ordering;
use std::sync::Mutex;

use ros2_client::ParameterValue;

use super::Shared;
use crate::config::SimConfig;
use crate::supervisor::Fallback;

/// Parameters that describe the run and cannot change once it started.
const READ_ONLY: &[&str] = &[
    "scenario",
    "mode",
    "rate_hz",
    "substeps",
    "command_deadline_ms",
    "lockstep_timeout_ms",
    "joint_name",
    "mass_kg",
    "length_m",
    "gravity",
    "erp",
    "cfm",
    "stepper",
    "max_torque_nm",
    "max_velocity_rad_s",
    "plant_b",
];

pub(super) fn declared_parameters(
    cfg: &SimConfig,
    joint: &str,
    plant: sim_core::Plant,
) -> Vec<(&'static str, ParameterValue)> {
    use ParameterValue::*;
    let common = match &cfg.scenario {
        sim_core::ScenarioConfig::Ankle(a) => &a.common,
        sim_core::ScenarioConfig::FallingBody(b) => &b.common,
    };
    let mut p = vec![
        ("active_controller", String(cfg.active.clone())),
        ("fallback", String(cfg.fallback_name.clone())),
        ("fallback_damping", Double(cfg.fallback_damping)),
        (
            "failover",
            String(cfg.watchdog.failover.clone().unwrap_or_default()),
        ),
        (
            "command_timeout_ticks",
            Integer(i64::from(cfg.watchdog.command_timeout_ticks)),
        ),
        (
            "scenario",
            String(
                match cfg.scenario_kind {
                    crate::config::ScenarioKind::Ankle => "ankle",
                    crate::config::ScenarioKind::FallingBody => "falling_body",
                }
                .into(),
            ),
        ),
        ("mode", String(cfg.mode.label().into())),
        ("rate_hz", Double(cfg.rate_hz)),
        ("substeps", Integer(i64::from(cfg.substeps))),
        (
            "command_deadline_ms",
            Double(cfg.command_deadline_s * 1000.0),
        ),
        (
            "lockstep_timeout_ms",
            Double(cfg.lockstep_timeout_s * 1000.0),
        ),
        ("joint_name", String(joint.into())),
        ("erp", Double(common.erp)),
        ("cfm", Double(common.cfm)),
        (
            "stepper",
            String(
                match common.stepper {
                    sim_core::Stepper::Step => "step",
                    sim_core::Stepper::QuickStep { .. } => "quick_step",
                }
                .into(),
            ),
        ),
        ("max_torque_nm", Double(cfg.max_torque_nm)),
        ("max_velocity_rad_s", Double(cfg.max_velocity_rad_s)),
    ];
    if let sim_core::Plant::FallingBody { b } = plant {
        // What `controller_node --scenario falling_body --b B` needs.
        p.push(("plant_b", Double(b)));
    }
    if let sim_core::ScenarioConfig::Ankle(a) = &cfg.scenario {
        p.push(("mass_kg", Double(a.mass_kg)));
        p.push(("length_m", Double(a.length_m)));
        p.push(("gravity", Double(a.gravity_m_s2)));
    }
    p
}

/// The parameter validator: runs on the spinner thread for every set request
/// (and once per declared value at start-up, before `started`).
pub(super) fn validate_param(
    shared: &Shared,
    name: &str,
    value: &ParameterValue,
) -> Result<(), String> {
    if !shared.started.load(Ordering::Acquire) {
        return Ok(());
    }
    if READ_ONLY.contains(&name) {
        return Err(format!("parameter '{name}' is read-only after start"));
    }
    let cfg = shared
        .watchdog_cfg
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone();
    match (name, value) {
        ("active_controller", ParameterValue::String(s)) => {
            shared.gate.validate(s).map_err(String::from)
        }
        ("fallback", ParameterValue::String(s)) => {
            let gain = match cfg.fallback {
                Fallback::Damp { gain_nm_s_per_rad } => gain_nm_s_per_rad,
                Fallback::Zero => 5.0,
            };
            Fallback::parse(s, gain).map(|_| ()).map_err(String::from)
        }
        ("fallback_damping", ParameterValue::Double(g)) => Fallback::parse("damp", *g)
            .map(|_| ())
            .map_err(String::from),
        ("failover", ParameterValue::String(_)) => Ok(()),
        ("command_timeout_ticks", ParameterValue::Integer(n)) => {
            if (1..=1_000_000).contains(n) {
                Ok(())
            } else {
                Err(format!(
                    "command_timeout_ticks must be in 1..=1000000, got {n}"
                ))
            }
        }
        _ => Ok(()),
    }
}

/// The parameter set action: queue what the tick loop must pick up.
pub(super) fn apply_param(
    shared: &Shared,
    damping: &Mutex<f64>,
    name: &str,
    value: &ParameterValue,
) -> Result<(), String> {
    let started = shared.started.load(Ordering::Acquire);
    match (name, value) {
        ("active_controller", ParameterValue::String(s)) if started => {
            shared.gate.request(s)?;
        }
        ("fallback", ParameterValue::String(s)) if started => {
            let g = *damping.lock().unwrap_or_else(|e| e.into_inner());
            let fb = Fallback::parse(s, g)?;
            shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .fallback = fb;
            shared.watchdog_dirty.store(true, Ordering::Release);
        }
        ("fallback_damping", ParameterValue::Double(g)) if started => {
            *damping.lock().unwrap_or_else(|e| e.into_inner()) = *g;
            let mut w = shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner());
            if let Fallback::Damp { .. } = w.fallback {
                w.fallback = Fallback::Damp {
                    gain_nm_s_per_rad: *g,
                };
            }
            shared.watchdog_dirty.store(true, Ordering::Release);
        }
        ("failover", ParameterValue::String(s)) if started => {
            shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .failover = (!s.is_empty()).then(|| s.clone());
            shared.watchdog_dirty.store(true, Ordering::Release);
        }
        ("command_timeout_ticks", ParameterValue::Integer(n)) if started => {
            shared
                .watchdog_cfg
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .command_timeout_ticks = *n as u32;
            shared.watchdog_dirty.store(true, Ordering::Release);
        }
        _ => {}
    }
    Ok(())
}
