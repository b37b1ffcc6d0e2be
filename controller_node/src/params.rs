//! The controller's parameter table: every flag, params-file key and ROS 2
//! parameter of `controller_node`, with type, default, unit, rule and access.
//! [`crate::config`] resolves start-up values through it; the node declares
//! the parameters with their descriptors and checks every run-time set by
//! the same rule before the law itself validates the result.

use msgs::design_model::DesignModel;
use msgs::param_table::{spec, Access, Choice, Default, ParamKind, ParamTable, Rule};
use msgs::scenario::ScenarioKind;

/// How the node applies a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Apply {
    /// Read once at start-up.
    StartUp,
    /// Written into the law's parameters; the rebuilt law is swapped in at
    /// the next state.
    Law,
}

/// The names of the laws, in the order of `control::law::Law::ALL`.
pub const LAW_NAMES: &[&str] = &["lqr", "gains", "servo", "open_loop"];

pub use msgs::param_table::MAX_RATE_HZ;

const ANY: Rule = Rule::Any;
const POSITIVE: Rule = Rule::FloatRange {
    min: 0.0,
    max: f64::MAX,
    min_open: true,
};

use Access::{ReadOnly, Runtime};
use ParamKind::{Double, DoubleArray, Integer, String as Str};

/// Every parameter of `controller_node`.
pub const TABLE: ParamTable<Apply> = ParamTable(&[
    spec(
        "law",
        Str,
        Default::Unset,
        "",
        "the control law (flag --law, required)",
        Rule::OneOf(LAW_NAMES),
        ReadOnly,
        true,
        Apply::StartUp,
    ),
    spec(
        "controller_name",
        Str,
        Default::Derived("the law's name"),
        "",
        "node name and frame_id of the commands (flag --name)",
        Rule::Name { empty_ok: false },
        ReadOnly,
        true,
        Apply::StartUp,
    ),
    spec(
        "period_s",
        Double,
        Default::Derived("1 / rate_hz"),
        "s",
        "design period of the law; in a params file it must match rate_hz",
        POSITIVE,
        ReadOnly,
        true,
        Apply::StartUp,
    ),
    spec(
        "rate_hz",
        Double,
        Default::Double(30.0),
        "Hz",
        "control rate (the design period is 1/rate)",
        Rule::FloatRange {
            min: 0.0,
            max: MAX_RATE_HZ,
            min_open: true,
        },
        ReadOnly,
        false,
        Apply::StartUp,
    ),
    spec(
        "scenario",
        Str,
        Default::Str("ankle"),
        "",
        "plant model for the design: ankle, falling_body or the two-link leg",
        Rule::OneOf(ScenarioKind::NAMES),
        ReadOnly,
        true,
        Apply::StartUp,
    ),
    spec(
        "design_model",
        Str,
        Default::Str("zoh"),
        "",
        "the per-tick map the lqr gain is designed on: zoh (zero-order hold) or ode (design_substeps semi-implicit Euler steps, as ODE integrates)",
        Rule::OneOf(DesignModel::NAMES),
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "design_substeps",
        Integer,
        Default::Integer(1),
        "steps",
        "semi-implicit Euler steps per period of the ode design model (the sim's substeps)",
        Rule::IntRange { min: 1, max: 100_000 },
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "joint",
        Str,
        Default::Unset,
        "",
        "only answer states of this joint (unset: any one-joint state)",
        Rule::Name { empty_ok: false },
        ReadOnly,
        false,
        Apply::StartUp,
    ),
    msgs::sched::thread_priority_spec(Apply::StartUp),
    spec(
        "k",
        DoubleArray,
        Default::Derived("gains: 320, 25; lqr: computed by dlqr"),
        "N·m/rad, N·m·s/rad",
        "state-feedback gain K (u = -K·x): K1, K2; leg: the 2x4 matrix row-major; for lqr it is computed from q, r and the plant",
        Rule::ArrayLen(&[2, 8]),
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "q",
        DoubleArray,
        Default::Derived("the law's default"),
        "",
        "LQR state weight: q11, q22 (diagonal) or q11, q12, q21, q22; leg: 4 diagonal entries or the 4x4 matrix row-major",
        Rule::ArrayLen(&[2, 4, 16]),
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "r",
        Double,
        Default::Derived("the law's default"),
        "",
        "LQR input weight (> 0)",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "s",
        Double,
        Default::Derived("the law's default"),
        "1/s",
        "servo gain (v = s·(q_d - q)); stable only for s·h < 2",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "servo_max_torque_nm",
        Double,
        Default::Derived("the law's default"),
        "N·m",
        "servo motor max torque",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "target_rad",
        Double,
        Default::Double(0.0),
        "rad",
        "target angle",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "torque_limit_nm",
        Double,
        Default::Double(0.0),
        "N·m",
        "symmetric torque limit of the torque laws (0: none)",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "mass_kg",
        Double,
        Default::Derived("the ankle plant's default"),
        "kg",
        "ankle plant: mass",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "length_m",
        Double,
        Default::Derived("the ankle plant's default"),
        "m",
        "ankle plant: length",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "gravity",
        Double,
        Default::Derived("the ankle plant's default"),
        "m/s^2",
        "ankle plant: gravity",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
    spec(
        "b",
        Double,
        Default::Derived("1"),
        "rad/(s^2·N·m)",
        "falling_body plant: input gain",
        ANY,
        Runtime,
        true,
        Apply::Law,
    ),
]);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn law_names_are_the_laws() {
        let names: Vec<&str> = control::law::Law::ALL.iter().map(|l| l.as_str()).collect();
        assert_eq!(names, LAW_NAMES);
    }

    #[test]
    fn rate_has_a_range() {
        let e = TABLE
            .spec("rate_hz")
            .check(&ros2_client::ParameterValue::Double(1e9))
            .unwrap_err()
            .to_string();
        assert!(e.contains("rate_hz") && e.contains("100000"), "{e}");
    }
}
