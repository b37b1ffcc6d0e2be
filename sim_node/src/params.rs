//! The sim's parameter table: every flag, params-file key and ROS 2
//! parameter of `sim_node`, with its type, default, unit, rule, access and
//! how the node applies it. [`crate::config`] resolves the start-up values
//! through it, and the node declares, validates and applies run-time sets
//! through it (`node/params.rs`).

use msgs::param_table::{spec, Access, Choice, Default, ParamKind, ParamTable, Rule};

/// How the node applies a value of a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Apply {
    /// Read once at start-up into [`crate::config::SimConfig`].
    StartUp,
    /// Queued on the switch gate; the active controller changes at the next
    /// tick boundary.
    ActiveController,
    /// Written into the watchdog configuration; the tick loop picks it up at
    /// the next tick boundary.
    Watchdog,
}

/// Loop mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Tick on a fixed wall-clock grid at `--rate-hz`.
    Realtime,
    /// Tick k waits for the active controller's command stamped t_k.
    Lockstep,
}

impl Choice for Mode {
    const ALL: &'static [Self] = &[Mode::Realtime, Mode::Lockstep];
    const NAMES: &'static [&'static str] = &["realtime", "lockstep"];
}

pub use msgs::scenario::ScenarioKind;

/// What the sim applies when the active controller is lost.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FallbackKind {
    /// Zero torque.
    Zero,
    /// Viscous damping with `fallback_damping`.
    Damp,
}

impl Choice for FallbackKind {
    const ALL: &'static [Self] = &[FallbackKind::Zero, FallbackKind::Damp];
    const NAMES: &'static [&'static str] = &["zero", "damp"];
}

impl FallbackKind {
    /// The supervisor's fallback for this kind and damping gain (N·m·s/rad).
    pub fn with_gain(self, gain_nm_s_per_rad: f64) -> crate::supervisor::Fallback {
        match self {
            FallbackKind::Zero => crate::supervisor::Fallback::Zero,
            FallbackKind::Damp => crate::supervisor::Fallback::Damp { gain_nm_s_per_rad },
        }
    }

    /// The kind of a supervisor fallback.
    pub fn of_fallback(f: &crate::supervisor::Fallback) -> Self {
        match f {
            crate::supervisor::Fallback::Zero => FallbackKind::Zero,
            crate::supervisor::Fallback::Damp { .. } => FallbackKind::Damp,
        }
    }
}

/// The ODE stepper.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepperKind {
    /// `dWorldStep`: exact, reproducible.
    Step,
    /// `dWorldQuickStep` with 20 iterations.
    QuickStep,
}

impl Choice for StepperKind {
    const ALL: &'static [Self] = &[StepperKind::Step, StepperKind::QuickStep];
    const NAMES: &'static [&'static str] = &["step", "quick_step"];
}

/// The ankle joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// A hinge about +y.
    Hinge,
    /// A ball joint, as in the paper.
    Ball,
}

impl Choice for JointKind {
    const ALL: &'static [Self] = &[JointKind::Hinge, JointKind::Ball];
    const NAMES: &'static [&'static str] = &["hinge", "ball"];
}

/// "No upper limit" of a floating-point range.
const NO_MAX: f64 = f64::MAX;

pub use msgs::param_table::MAX_RATE_HZ;

const fn positive(max: f64) -> Rule {
    Rule::FloatRange {
        min: 0.0,
        max,
        min_open: true,
    }
}

const fn non_negative(max: f64) -> Rule {
    Rule::FloatRange {
        min: 0.0,
        max,
        min_open: false,
    }
}

use Access::{ReadOnly, Runtime};
use Apply::StartUp;
use ParamKind::{Bool, Double, Integer, String as Str};

/// Every parameter of `sim_node`.
pub const TABLE: ParamTable<Apply> = ParamTable(&[
    spec("active_controller", Str, Default::Str(""), "",
        "controller whose commands are applied (flag --active); empty: none, the fallback applies",
        Rule::Name { empty_ok: true }, Runtime, true, Apply::ActiveController),
    spec("fallback", Str, Default::Str("zero"), "",
        "what to apply when the active controller is lost: zero torque, or damping with fallback_damping",
        Rule::OneOf(FallbackKind::NAMES), Runtime, true, Apply::Watchdog),
    spec("fallback_damping", Double, Default::Double(5.0), "N·m·s/rad",
        "damping gain of the damp fallback (torque = -gain * joint rate)",
        non_negative(NO_MAX), Runtime, true, Apply::Watchdog),
    spec("failover", Str, Default::Str(""), "",
        "standby controller made active when the active one is lost; empty: none",
        Rule::Name { empty_ok: true }, Runtime, true, Apply::Watchdog),
    spec("command_timeout_ticks", Integer, Default::Integer(3), "ticks",
        "consecutive stale ticks before the active controller counts as lost",
        Rule::IntRange { min: 1, max: 1_000_000 }, Runtime, true, Apply::Watchdog),
    spec("scenario", Str, Default::Str("ankle"), "",
        "which experiment: the ankle (inverted pendulum), the falling body or the two-link leg",
        Rule::OneOf(ScenarioKind::NAMES), ReadOnly, true, StartUp),
    spec("mode", Str, Default::Str("realtime"), "",
        "loop mode: a fixed wall-clock grid, or each tick waits for the active command",
        Rule::OneOf(Mode::NAMES), ReadOnly, true, StartUp),
    spec("rate_hz", Double, Default::Double(30.0), "Hz",
        "control rate (one tick = one control period)",
        positive(MAX_RATE_HZ), ReadOnly, true, StartUp),
    spec("substeps", Integer, Default::Integer(1), "steps",
        "ODE steps per control period",
        Rule::IntRange { min: 1, max: 100_000 }, ReadOnly, true, StartUp),
    spec("command_deadline_ms", Double, Default::Derived("half the period"), "ms",
        "real-time mode: how long into the period to wait for the active command (less than the period)",
        non_negative(NO_MAX), ReadOnly, true, StartUp),
    spec("lockstep_timeout_ms", Double, Default::Double(500.0), "ms",
        "lockstep: how long to wait for the active command before the watchdog acts",
        positive(NO_MAX), ReadOnly, true, StartUp),
    spec("joint_name", Str, Default::Derived("from the scenario: ankle -> 'ankle', falling_body -> 'hip', leg -> 'ankle,hip'"), "",
        "the joints in /joint_states, comma-separated in state order; in a params file it must match the scenario",
        Rule::Text, ReadOnly, true, StartUp),
    spec("mass_kg", Double, Default::Derived("the ankle scenario's default"), "kg",
        "ankle: sphere mass", positive(NO_MAX), ReadOnly, true, StartUp),
    spec("length_m", Double, Default::Derived("the ankle scenario's default"), "m",
        "ankle: joint-to-sphere-centre distance", positive(NO_MAX), ReadOnly, true, StartUp),
    spec("gravity", Double, Default::Derived("the scenario's default (9.81)"), "m/s^2",
        "ankle, leg: gravity", Rule::Any, ReadOnly, true, StartUp),
    spec("lower_length_m", Double, Default::Double(0.5), "m",
        "leg: length of the lower link (ankle to hip)", positive(1e3), ReadOnly, true, StartUp),
    spec("lower_mass_kg", Double, Default::Double(4.0), "kg",
        "leg: mass of the lower link (uniform box)", positive(1e6), ReadOnly, true, StartUp),
    spec("upper_length_m", Double, Default::Double(0.5), "m",
        "leg: length of the upper link (hip to top)", positive(1e3), ReadOnly, true, StartUp),
    spec("upper_mass_kg", Double, Default::Double(8.0), "kg",
        "leg: mass of the upper link (uniform box)", positive(1e6), ReadOnly, true, StartUp),
    spec("link_width_m", Double, Default::Double(0.05), "m",
        "leg: side of both links' square cross-section", positive(1e3), ReadOnly, true, StartUp),
    spec("erp", Double, Default::Derived("the scenario's default"), "",
        "ODE world error reduction parameter", non_negative(1.0), ReadOnly, true, StartUp),
    spec("cfm", Double, Default::Derived("the scenario's default"), "",
        "ODE world constraint force mixing", non_negative(NO_MAX), ReadOnly, true, StartUp),
    spec("stepper", Str, Default::Derived("the scenario's default"), "",
        "ODE stepper: step (exact, reproducible) or quick_step (iterative)",
        Rule::OneOf(StepperKind::NAMES), ReadOnly, true, StartUp),
    spec("max_torque_nm", Double, Default::Double(1000.0), "N·m",
        "commands and impulses with |torque| above this are rejected",
        positive(NO_MAX), ReadOnly, true, StartUp),
    spec("max_velocity_rad_s", Double, Default::Double(1000.0), "rad/s",
        "motor commands with |velocity| above this are rejected",
        positive(NO_MAX), ReadOnly, true, StartUp),
    spec("plant_b", Double, Default::Derived("from the falling body's masses and sizes"), "rad/(s^2·N·m)",
        "falling_body: the input gain b of the plant model (what controller_node --b needs); in a params file it must match",
        Rule::Any, ReadOnly, true, StartUp),
    spec("start_timeout_s", Double, Default::Double(20.0), "s",
        "how long to wait for the first answer (lockstep) or for --wait-subscribers",
        positive(NO_MAX), ReadOnly, false, StartUp),
    spec("retry_interval_ms", Double, Default::Double(50.0), "ms",
        "lockstep: republish the current state at this interval while waiting",
        positive(NO_MAX), ReadOnly, false, StartUp),
    spec("real_time_factor", Double, Default::Double(0.0), "",
        "lockstep: pace at this multiple of real time (0: as fast as possible)",
        non_negative(NO_MAX), ReadOnly, false, StartUp),
    spec("duration", Double, Default::Unset, "s",
        "stop after this much sim time, then exit 0 (unset: run until stopped)",
        positive(NO_MAX), ReadOnly, false, StartUp),
    spec("impulse_at", Str, Default::Unset, "s:N·m",
        "scheduled impulses T:TORQUE[,T:TORQUE...] (sim time : torque about the joint axis)",
        Rule::Text, ReadOnly, false, StartUp),
    spec("timer_slack_ns", Integer, Default::Integer(1), "ns",
        "timer slack of the tick thread (Linux default 50000; 1: wake on time)",
        Rule::IntRange { min: 0, max: u32::MAX as i64 }, ReadOnly, false, StartUp),
    spec("busy_wait_us", Integer, Default::Integer(0), "µs",
        "real-time mode: busy-wait the last N µs before each tick (shorter than the period)",
        Rule::IntRange { min: 0, max: u32::MAX as i64 }, ReadOnly, false, StartUp),
    msgs::sched::thread_priority_spec(StartUp),
    spec("wait_subscribers", Integer, Default::Integer(0), "subscribers",
        "before the first tick, wait until /joint_states has this many matched subscribers",
        Rule::IntRange { min: 0, max: u32::MAX as i64 }, ReadOnly, false, StartUp),
    spec("joint", Str, Default::Derived("the ankle scenario's default"), "",
        "ankle joint: hinge (about +y) or ball (as in the paper)",
        Rule::OneOf(JointKind::NAMES), ReadOnly, false, StartUp),
    spec("initial_angle_rad", Double, Default::Derived("the scenario's default"), "rad",
        "initial joint angle (leg: the ankle's)", Rule::Any, ReadOnly, false, StartUp),
    spec("initial_rate_rad_s", Double, Default::Derived("the scenario's default"), "rad/s",
        "initial joint rate (leg: the ankle's)", Rule::Any, ReadOnly, false, StartUp),
    spec("initial_hip_angle_rad", Double, Default::Double(0.0), "rad",
        "leg: initial hip angle (relative to the lower link)", Rule::Any, ReadOnly, false, StartUp),
    spec("initial_hip_rate_rad_s", Double, Default::Double(0.0), "rad/s",
        "leg: initial hip rate", Rule::Any, ReadOnly, false, StartUp),
    spec("ground", Bool, Default::Derived("the scenario's default (on)"), "",
        "ankle, leg: a ground plane with contacts", Rule::Any, ReadOnly, false, StartUp),
]);

/// The scenarios a parameter applies to, if not all.
pub fn scenario_only(name: &str) -> Option<&'static [ScenarioKind]> {
    use ScenarioKind::{Ankle, FallingBody, Leg};
    match name {
        "mass_kg" | "length_m" | "joint" => Some(&[Ankle]),
        "gravity" | "ground" => Some(&[Ankle, Leg]),
        "plant_b" => Some(&[FallingBody]),
        "lower_length_m"
        | "lower_mass_kg"
        | "upper_length_m"
        | "upper_mass_kg"
        | "link_width_m"
        | "initial_hip_angle_rad"
        | "initial_hip_rate_rad_s" => Some(&[Leg]),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::ParameterValue;

    #[test]
    fn every_spec_is_consistent() {
        let mut names: Vec<_> = TABLE.0.iter().map(|s| s.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), TABLE.0.len(), "duplicate names");
        for s in TABLE.0 {
            assert!(!s.description.is_empty(), "{}", s.name);
            assert_eq!(
                s.access == Access::Runtime,
                s.apply != Apply::StartUp,
                "{}",
                s.name
            );
            if let Some(v) = s.default_value() {
                s.check(&v)
                    .unwrap_or_else(|e| panic!("default of {}: {e}", s.name));
            }
        }
    }

    #[test]
    fn command_timeout_ticks_has_one_rule() {
        let s = TABLE.spec("command_timeout_ticks");
        assert!(s.check(&ParameterValue::Integer(1_000_000)).is_ok());
        assert!(s.check(&ParameterValue::Integer(1_000_001)).is_err());
        assert!(s.check(&ParameterValue::Integer(0)).is_err());
        assert!(TABLE
            .check_runtime("command_timeout_ticks", &ParameterValue::Integer(1 << 40))
            .is_err());
    }
}
