//! The sim's ROS 2 parameters at run time: declared from the table with
//! their descriptors, each set checked by the table's rule and applied as
//! the table says (a switch request, or a watchdog change picked up at the
//! next tick boundary).

use std::sync::atomic::Ordering;
use std::sync::Arc;

use msgs::param_table::Choice;
use ros2_client::{NodeOptions, ParameterValue};

use super::{Shared, WatchdogParams};
use crate::config::SimConfig;
use crate::params::{Apply, FallbackKind, TABLE};

/// Declare every parameter of the table with its start-up value and its
/// descriptor.
pub(super) fn declare(
    mut opts: NodeOptions,
    cfg: &SimConfig,
    plant: Option<sim_core::Plant>,
) -> NodeOptions {
    for (spec, value) in cfg.declared_values(plant) {
        opts = opts.declare_parameter_with_descriptor(value, spec.descriptor());
    }
    opts
}

/// Install the parameter validator and set action. Both run on the spinner
/// thread for every set request, and once per declared value at start-up;
/// before `started` the values come from the already validated
/// configuration, so they pass as they are.
pub(super) fn handle_sets(opts: NodeOptions, shared: &Arc<Shared>) -> NodeOptions {
    type Handler = fn(&Shared, &str, &ParameterValue) -> Result<(), String>;
    let once_started = |handler: Handler| {
        let shared = Arc::clone(shared);
        Box::new(move |name: &str, value: &ParameterValue| {
            if shared.started.load(Ordering::Acquire) {
                handler(&shared, name, value)
            } else {
                Ok(())
            }
        })
    };
    opts.parameter_validator(once_started(validate_param))
        .parameter_set_action(once_started(apply_param))
}

/// The parameter validator: the table's rule, then the switch gate's.
fn validate_param(shared: &Shared, name: &str, value: &ParameterValue) -> Result<(), String> {
    let spec = TABLE
        .check_runtime(name, value)
        .map_err(|e| e.to_string())?;
    match (spec.apply, value) {
        (Apply::ActiveController, ParameterValue::String(s)) => {
            shared.gate.validate(s).map_err(String::from)
        }
        _ => Ok(()),
    }
}

/// Write one run-time watchdog parameter (already checked by the table).
pub(super) fn set_watchdog(w: &mut WatchdogParams, name: &str, value: &ParameterValue) {
    match (name, value) {
        ("fallback", v) => {
            if let Ok(kind) = FallbackKind::of(name, v) {
                w.cfg.fallback = kind.with_gain(w.damping_nm_s_per_rad);
            }
        }
        ("fallback_damping", ParameterValue::Double(g)) => {
            w.damping_nm_s_per_rad = *g;
            w.cfg.fallback = FallbackKind::of_fallback(&w.cfg.fallback).with_gain(*g);
        }
        ("failover", ParameterValue::String(s)) => {
            w.cfg.failover = (!s.is_empty()).then(|| s.clone());
        }
        ("command_timeout_ticks", ParameterValue::Integer(n)) => {
            // The table's rule (1..=1_000_000) makes the conversion exact.
            w.cfg.command_timeout_ticks = u32::try_from(*n).unwrap_or(u32::MAX);
        }
        _ => {}
    }
}

/// The parameter set action: apply as the table says.
fn apply_param(shared: &Shared, name: &str, value: &ParameterValue) -> Result<(), String> {
    let Some(spec) = TABLE.get(name) else {
        return Ok(());
    };
    match (spec.apply, value) {
        (Apply::ActiveController, ParameterValue::String(s)) => {
            shared.gate.request(s).map_err(String::from)
        }
        (Apply::Watchdog, v) => {
            set_watchdog(
                &mut shared.watchdog.lock().unwrap_or_else(|e| e.into_inner()),
                name,
                v,
            );
            shared.watchdog_dirty.store(true, Ordering::Release);
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::{Fallback, WatchdogConfig};

    fn params() -> WatchdogParams {
        WatchdogParams {
            cfg: WatchdogConfig::default(),
            damping_nm_s_per_rad: 5.0,
        }
    }

    #[test]
    fn fallback_and_damping_combine_in_either_order() {
        let mut w = params();
        set_watchdog(&mut w, "fallback_damping", &ParameterValue::Double(2.0));
        assert!(matches!(w.cfg.fallback, Fallback::Zero));
        set_watchdog(&mut w, "fallback", &ParameterValue::String("damp".into()));
        assert!(matches!(
            w.cfg.fallback,
            Fallback::Damp { gain_nm_s_per_rad } if gain_nm_s_per_rad == 2.0
        ));
        set_watchdog(&mut w, "fallback_damping", &ParameterValue::Double(3.0));
        assert!(matches!(
            w.cfg.fallback,
            Fallback::Damp { gain_nm_s_per_rad } if gain_nm_s_per_rad == 3.0
        ));
        set_watchdog(&mut w, "fallback", &ParameterValue::String("zero".into()));
        assert!(matches!(w.cfg.fallback, Fallback::Zero));
    }

    #[test]
    fn timeout_and_failover_are_written() {
        let mut w = params();
        set_watchdog(
            &mut w,
            "command_timeout_ticks",
            &ParameterValue::Integer(1_000_000),
        );
        assert_eq!(w.cfg.command_timeout_ticks, 1_000_000);
        set_watchdog(&mut w, "failover", &ParameterValue::String("gains".into()));
        assert_eq!(w.cfg.failover.as_deref(), Some("gains"));
        set_watchdog(&mut w, "failover", &ParameterValue::String(String::new()));
        assert_eq!(w.cfg.failover, None);
    }
}
