//! The scenario choice (`--scenario`, the `scenario` parameter) shared by the
//! sim and the controllers: its names and the joint each one publishes.

use crate::param_table::Choice;

/// Which experiment of the paper: the sim simulates it, a controller designs
/// for its plant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScenarioKind {
    /// The inverted-pendulum ankle; joint `ankle`.
    Ankle,
    /// The falling body; joint `hip`.
    FallingBody,
}

impl Choice for ScenarioKind {
    const ALL: &'static [Self] = &[ScenarioKind::Ankle, ScenarioKind::FallingBody];
    const NAMES: &'static [&'static str] = &["ankle", "falling_body"];
}

impl ScenarioKind {
    /// The joint the scenario publishes (the sim's `joint_name`).
    pub fn joint_name(self) -> &'static str {
        match self {
            ScenarioKind::Ankle => crate::joints::ANKLE,
            ScenarioKind::FallingBody => crate::joints::HIP,
        }
    }
}
