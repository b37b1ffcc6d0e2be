//! Control core of the stack: linear models, zero-order-hold discretisation, the discrete
//! Riccati equation / LQR, the real-time control laws and the discrete "theory" predictions.
//! Pure Rust, no ROS dependency.
//!
//! Conventions are stated once, where they live: state order, units and the sign of `u` in
//! [`model`] (one joint) and [`joints`] / [`mechanical`] (N joints); the LQR sign convention `u = −K·x` in [`lqr`]; the law lifecycle and the torque /
//! motor commands in [`law`]; the per-tick prediction (impulse, delay) in [`theory`].
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod expm;
pub mod joints;
pub mod law;
pub mod leg;
pub mod lqr;
pub mod mechanical;
pub mod model;
pub mod theory;

pub use joints::{match_names, Joints, JointsCommand, JointsState, NameMismatch, MAX_JOINTS};
pub use law::{build, Command, ControlError, Controller, Law, LawParams, State};
pub use law::{build_joints, JointsParams};
pub use lqr::{dlqr, Lqr, LqrError};
pub use mechanical::Mechanical;
pub use model::{zoh, DesignModel, Plant, ScenarioKind, UnknownScenario};
