//! The scenario choice (`--scenario`, the `scenario` parameter) as a
//! parameter-table [`Choice`], and the joint each scenario publishes. The enum
//! itself is `control::ScenarioKind`, the one definition shared with the
//! laws, the scenarios and the lab tools.

use crate::param_table::Choice;

pub use control::ScenarioKind;

impl Choice for ScenarioKind {
    const ALL: &'static [Self] = &ScenarioKind::ALL;
    const NAMES: &'static [&'static str] = &["ankle", "falling_body"];
}

/// The joint a scenario publishes (the sim's `joint_name`).
pub fn joint_name(kind: ScenarioKind) -> &'static str {
    match kind {
        ScenarioKind::Ankle => crate::joints::ANKLE,
        ScenarioKind::FallingBody => crate::joints::HIP,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choice_names_are_the_enum_names() {
        for k in ScenarioKind::ALL {
            assert_eq!(<ScenarioKind as Choice>::name(k), k.name());
            assert_eq!(<ScenarioKind as Choice>::parse(k.name()), Some(k));
        }
    }
}
