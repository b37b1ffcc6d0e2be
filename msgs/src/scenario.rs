//! The scenario choice (`--scenario`, the `scenario` parameter) as a
//! parameter-table [`Choice`] (the joints each publishes: `ScenarioKind::joint_names`). The enum
//! itself is `control::ScenarioKind`, the one definition shared with the
//! laws, the scenarios and the lab tools.

use crate::param_table::Choice;

pub use control::ScenarioKind;

impl Choice for ScenarioKind {
    const ALL: &'static [Self] = &ScenarioKind::ALL;
    const NAMES: &'static [&'static str] = &["ankle", "falling_body", "leg"];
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
