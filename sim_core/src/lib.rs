//! The paper's two ODE experiments as plain library code (no ROS), driven one control tick at a
//! time:
//!
//! * **ankle** — an inverted pendulum: a sphere on a massless rod, hinge (about +y) or ball joint
//!   anchored to the static world, gravity, and a ground plane it falls onto and rests on;
//! * **falling_body** — no gravity: a main body and a leg joined at the hip by a hinge; a double
//!   integrator `q̈ = b·τ` with `b = 1/I₁ + 1/(I₂ + μd²)`.
//!
//! [`config`] holds the serde configuration (defaults = the paper's setup) and its validation;
//! [`scenario`] holds [`Scenario`], which owns an [`ode::World`] and advances it by
//! `substeps` ODE steps per [`Scenario::tick`].
//!
//! [`leg`] holds [`Leg`], a two-joint scenario (a double inverted pendulum: `ankle` and `hip`)
//! with the same tick sequence, built from the geometry that [`control::leg`] linearises.
//!
//! [`sim`] holds [`Sim`], either of them behind one N-joint tick ([`SimInput`] → [`SimState`]):
//! what the sim loop and the nodes drive.
//!
//! Sign convention: θ = `atan2(dx, dz)` of the sphere centre relative to the anchor (ankle) or
//! the hinge angle of the leg relative to the main body (falling body); θ is unwrapped
//! (continuous across ±π). A positive torque about +y increases θ.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod config;
pub mod leg;
pub mod scenario;
pub mod sim;

pub use config::{
    AnkleConfig, AnkleJoint, CommonConfig, ContactConfig, FallingBodyConfig, ScenarioConfig,
    Spring, Stepper,
};
/// The ideal linear model of a scenario ([`Scenario::plant`]) and the scenario names: the
/// control crate's types, so that a controller is designed for exactly what the sim reports.
pub use control::{Plant, ScenarioKind};
pub use leg::{Leg, LegConfig, LegTickInput, LegTickOutput};
pub use scenario::{
    Actuation, BodyPose, Scenario, TickInput, TickOutput, MAX_ABS_TORQUE_NM, MAX_ABS_VELOCITY_RAD_S,
};
pub use sim::{LinkTorques, Sim, SimInput, SimState, ALL_LINKS, MAX_LINKS};

/// Errors of this crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A configuration field is out of range; `field` is its path, e.g.
    /// `ankle.common.control_period_s`.
    #[error("invalid configuration: `{field}` {reason}")]
    InvalidConfig {
        /// Path of the offending field.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A tick input was refused (the world was not touched); `field` names it, e.g.
    /// `actuation.torque_nm`.
    #[error("invalid tick input: `{field}` {reason}")]
    InvalidInput {
        /// Name of the offending input.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The leg's geometry is refused (the error names the link field).
    #[error(transparent)]
    LegGeometry(#[from] control::leg::LegGeometryError),
    /// ODE itself failed (allocation / step failure).
    #[error("ODE error: {0}")]
    Ode(String),
}

impl From<ode::OdeError> for SimError {
    fn from(e: ode::OdeError) -> Self {
        SimError::Ode(e.to_string())
    }
}
