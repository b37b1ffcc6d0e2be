//! The design-model choice (`--design-model`, the `design_model` parameter) as a
//! parameter-table [`Choice`]. The enum itself is `control::DesignModel`, the one
//! definition shared with the laws and `theory`.

use crate::param_table::Choice;

pub use control::DesignModel;

impl Choice for DesignModel {
    const ALL: &'static [Self] = &DesignModel::ALL;
    const NAMES: &'static [&'static str] = &["zoh", "ode"];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choice_names_are_the_enum_names() {
        assert_eq!(<DesignModel as Choice>::ALL.len(), DesignModel::ALL.len());
        for d in DesignModel::ALL {
            assert_eq!(<DesignModel as Choice>::name(d), d.name());
            assert_eq!(<DesignModel as Choice>::parse(d.name()), Some(d));
        }
        assert_eq!(<DesignModel as Choice>::parse("rk4"), None);
    }
}
