//! Control laws behind one real-time-safe trait, for one joint or N.
//!
//! # Conventions
//! - [`JointsState`] carries `x = [q, q̇]` of N joints (rad, rad/s, [`crate::joints`]) and the
//!   stamp (s) of the measurement; [`State`] is the one-joint state `x = [θ, θ̇]`, the `N = 1`
//!   case, with [`LawParams`] / [`Command`] its one-joint parameters and command. Each law is
//!   written once, for N joints ([`JointsParams`], [`Controller::update_joints`]); the one-joint
//!   methods convert (without allocating) and call it. A state with another joint count than the
//!   configured plant is refused ([`ControlError::Joints`]).
//! - Torque laws (`lqr`, `gains`) command `u = −K·(x − x_target)` with `x_target = [target_rad, 0]`
//!   (`K` is `N × 2N`), in N·m, positive along `+q` (same sign as [`crate::model`] and
//!   [`crate::lqr`]); with `torque_limit_nm = Some(L)` joint `i`'s torque is clamped to
//!   `[−Lᵢ, Lᵢ]`. `lqr` designs `K` on the [`DesignModel`] map (ZOH by default).
//! - `servo` is the paper's ODE joint-motor servo: [`Command::Motor`] with target velocity
//!   `v = s·(q_d − q_c)` (rad/s) and the motor's max torque (N·m), per joint. With an ideal motor the
//!   discrete loop is `θ[n+1] = (1 − s·h)·θ[n] + s·h·q_d`, stable only for `0 < s·h < 2`
//!   (`s < 60 /s` at 30 Hz); [`build`] / [`Controller::configure`] reject `s·h ∉ (0, 2)` unless
//!   `allow_unstable` is set.
//! - `open_loop` commands zero torque on every joint (the paper's open-loop figures).
//!
//! # Lifecycle
//! `configure(params)` (validates, recomputes gains, may allocate; on error the previous
//! configuration is kept) → `activate(state)` → `update(state)` once per tick → `deactivate()`.
//! All laws here are static state feedback without internal memory, so switching between them is
//! bumpless by construction: the first command after `activate` depends only on the state it
//! answers. [`Controller::update`] is real-time safe: no allocation, no locks, no blocking (an
//! integration test counts allocations). A NaN/∞ in the state makes `update` return
//! [`ControlError::NonFiniteState`] for that tick; no law ever returns a non-finite command.

use std::fmt;
use std::str::FromStr;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::joints::{JointCountError, Joints, JointsCommand, JointsState};
use crate::lqr::LqrError;
use crate::model::{DesignModel, ModelError, Plant, DEFAULT_PERIOD_S};

mod joints_law;

pub use joints_law::{build_joints, lqr_gain_joints, JointsParams, OpenLoop, Servo, StateFeedback};

/// A measured joint state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct State {
    /// Measurement time (s, sim time).
    pub stamp_s: f64,
    /// θ (rad).
    pub position_rad: f64,
    /// θ̇ (rad/s).
    pub velocity_rad_s: f64,
}

/// What a law asks the actuator to do for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Command {
    /// Apply a joint torque (N·m) for the tick.
    Torque {
        /// Torque, N·m, positive along +θ.
        torque_nm: f64,
    },
    /// Drive the joint motor at a target velocity with a torque bound.
    Motor {
        /// Motor target velocity (rad/s).
        velocity_rad_s: f64,
        /// Motor max torque (N·m, > 0).
        max_torque_nm: f64,
    },
}

impl State {
    /// The same state as a one-joint [`JointsState`].
    pub fn to_joints(&self) -> JointsState {
        JointsState {
            stamp_s: self.stamp_s,
            position_rad: Joints::one(self.position_rad),
            velocity_rad_s: Joints::one(self.velocity_rad_s),
        }
    }
}

impl From<Command> for JointsCommand {
    /// The same command as a one-joint [`JointsCommand`].
    fn from(c: Command) -> Self {
        match c {
            Command::Torque { torque_nm } => JointsCommand::Torque {
                torque_nm: Joints::one(torque_nm),
            },
            Command::Motor {
                velocity_rad_s,
                max_torque_nm,
            } => JointsCommand::Motor {
                velocity_rad_s: Joints::one(velocity_rad_s),
                max_torque_nm: Joints::one(max_torque_nm),
            },
        }
    }
}

impl Command {
    /// The one-joint command of a one-joint [`JointsCommand`]; another joint count is a
    /// [`ControlError::Joints`].
    pub fn from_joints(c: &JointsCommand) -> Result<Self, ControlError> {
        Ok(match c {
            JointsCommand::Torque { torque_nm } => {
                torque_nm.expect_len(1)?;
                Command::Torque {
                    torque_nm: torque_nm[0],
                }
            }
            JointsCommand::Motor {
                velocity_rad_s,
                max_torque_nm,
            } => {
                velocity_rad_s.expect_len(1)?;
                max_torque_nm.expect_len(1)?;
                Command::Motor {
                    velocity_rad_s: velocity_rad_s[0],
                    max_torque_nm: max_torque_nm[0],
                }
            }
        })
    }

    /// The torque of a [`Command::Torque`], `None` for a motor command.
    pub fn torque_nm(&self) -> Option<f64> {
        match *self {
            Command::Torque { torque_nm } => Some(torque_nm),
            Command::Motor { .. } => None,
        }
    }
}

/// The available laws. `FromStr`/`Display` use `"lqr" | "gains" | "servo" | "open_loop"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// LQR gain from the discretised plant, period, Q and R.
    Lqr,
    /// Fixed state-feedback gain K.
    Gains,
    /// ODE joint-motor velocity servo.
    Servo,
    /// Zero torque.
    OpenLoop,
}

impl Law {
    /// All laws, in documentation order.
    pub const ALL: [Law; 4] = [Law::Lqr, Law::Gains, Law::Servo, Law::OpenLoop];

    /// The law's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Law::Lqr => "lqr",
            Law::Gains => "gains",
            Law::Servo => "servo",
            Law::OpenLoop => "open_loop",
        }
    }
}

impl fmt::Display for Law {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Law {
    type Err = ControlError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Law::ALL
            .into_iter()
            .find(|l| l.as_str() == s)
            .ok_or_else(|| ControlError::UnknownLaw {
                name: s.to_string(),
            })
    }
}

/// Errors of configuration and of a tick.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A parameter is out of range; `field` is its [`LawParams`] name.
    #[error("invalid {field}: {reason}")]
    InvalidParameter {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// Unknown law name.
    #[error("unknown law \"{name}\"; valid laws: lqr, gains, servo, open_loop")]
    UnknownLaw {
        /// The name given.
        name: String,
    },
    /// Servo gain outside the discrete stability range `0 < s·h < 2`.
    #[error(
        "servo unstable: s_per_s * period_s = {product} is outside (0, 2) (s_per_s = {s_per_s}, \
         period_s = {period_s}); set allow_unstable to run it anyway"
    )]
    UnstableServo {
        /// Servo gain (1/s).
        s_per_s: f64,
        /// Period (s).
        period_s: f64,
        /// `s·h`.
        product: f64,
    },
    /// The state given to `update` has a NaN/∞ (`stamp_s`, `position_rad` or `velocity_rad_s`).
    #[error("non-finite {field} in state")]
    NonFiniteState {
        /// The field.
        field: &'static str,
    },
    /// The state, a per-joint parameter or a command has another joint count than the plant.
    #[error("joint count: {0}")]
    Joints(#[from] JointCountError),
    /// The law computed a non-finite command (e.g. overflow); nothing is emitted.
    #[error("law produced a non-finite command")]
    NonFiniteCommand,
    /// Plant / discretisation error.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// LQR design error.
    #[error("LQR design failed: {0}")]
    Lqr(#[from] LqrError),
}

/// Parameters of every law (each law reads the ones it needs). Serde with defaults for every
/// missing field; unknown fields are rejected.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LawParams {
    /// Plant model (lqr design; theory). Default: physical ankle m = l = 1, g = 9.81.
    pub plant: Plant,
    /// Control period h (s). Default 1/30.
    pub period_s: f64,
    /// The per-tick map `lqr` designs on (and `theory` predicts with). Default `zoh`.
    pub design_model: DesignModel,
    /// Semi-implicit Euler steps per period of the `ode` design model (the simulator's
    /// `substeps`, 1..=100000). Default 1.
    pub design_substeps: u32,
    /// LQR state weight Q (row-major 2×2, symmetric ≥ 0). Default CᵀC = diag(1, 0).
    pub q: [[f64; 2]; 2],
    /// LQR input weight R (> 0). Default 1.
    pub r: f64,
    /// Fixed gain K of the `gains` law. Default the paper's [320, 25].
    pub k: [f64; 2],
    /// Servo gain s (1/s). Default 10 (s·h = 1/3 at 30 Hz).
    pub s_per_s: f64,
    /// Servo motor max torque (N·m, > 0). Default 20.
    pub servo_max_torque_nm: f64,
    /// Target angle θ_d (rad). Default 0 (upright).
    pub target_rad: f64,
    /// Optional symmetric torque limit (N·m, > 0) for the torque laws.
    pub torque_limit_nm: Option<f64>,
    /// Accept a servo gain outside the stable range `0 < s·h < 2`.
    pub allow_unstable: bool,
}

/// The paper's tuned preset K = [320, 25].
pub const PAPER_K: [f64; 2] = [320.0, 25.0];

impl Default for LawParams {
    fn default() -> Self {
        Self {
            plant: Plant::default(),
            period_s: DEFAULT_PERIOD_S,
            design_model: DesignModel::Zoh,
            design_substeps: 1,
            q: [[1.0, 0.0], [0.0, 0.0]],
            r: 1.0,
            k: PAPER_K,
            s_per_s: 10.0,
            servo_max_torque_nm: 20.0,
            target_rad: 0.0,
            torque_limit_nm: None,
            allow_unstable: false,
        }
    }
}

fn invalid(field: &'static str, reason: impl Into<String>) -> ControlError {
    ControlError::InvalidParameter {
        field,
        reason: reason.into(),
    }
}

impl LawParams {
    /// Validate every field (finiteness of all, ranges of the ones `law` uses): the rules of
    /// [`JointsParams::validate`] for the `N = 1` case.
    pub fn validate(&self, law: Law) -> Result<(), ControlError> {
        self.plant.validate()?;
        self.to_joints().validate(law)
    }

    /// Q as a dynamic matrix.
    pub fn q_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(
            2,
            2,
            &[self.q[0][0], self.q[0][1], self.q[1][0], self.q[1][1]],
        )
    }

    /// The same parameters for the N-joint laws (`N = 1`). Not validated: see
    /// [`LawParams::validate`].
    pub fn to_joints(&self) -> JointsParams {
        JointsParams {
            plant: self.plant.mechanical(),
            period_s: self.period_s,
            design_model: self.design_model,
            design_substeps: self.design_substeps,
            q: self.q_matrix(),
            r: DMatrix::from_element(1, 1, self.r),
            k: DMatrix::from_row_slice(1, 2, &self.k),
            s_per_s: Joints::one(self.s_per_s),
            servo_max_torque_nm: Joints::one(self.servo_max_torque_nm),
            target_rad: Joints::one(self.target_rad),
            torque_limit_nm: self.torque_limit_nm.map(Joints::one),
            allow_unstable: self.allow_unstable,
        }
    }
}

/// LQR gain for `params`: `dlqr` of the design-model map of (plant, period), Q, R, returned as
/// `[K₁, K₂]` with the closed-loop eigenvalues (the `N = 1` case of [`lqr_gain_joints`]).
pub fn lqr_gain(params: &LawParams) -> Result<([f64; 2], crate::lqr::Lqr), ControlError> {
    params.plant.validate()?;
    let sol = lqr_gain_joints(&params.to_joints())?;
    Ok(([sol.k[(0, 0)], sol.k[(0, 1)]], sol))
}

/// A control law with a small lifecycle; see the module docs. Each law implements the N-joint
/// methods; the one-joint ones (`configure`, `activate`, `update`, `gain`) are the `N = 1` case.
pub trait Controller: Send {
    /// Which law this is.
    fn law(&self) -> Law;

    /// One-joint [`Controller::configure_joints`].
    fn configure(&mut self, params: &LawParams) -> Result<(), ControlError> {
        params.plant.validate()?;
        self.configure_joints(&params.to_joints())
    }

    /// Validate `params` and recompute gains (may allocate; not real-time). On error the previous
    /// configuration stays in force.
    fn configure_joints(&mut self, params: &JointsParams) -> Result<(), ControlError>;

    /// One-joint [`Controller::activate_joints`].
    fn activate(&mut self, state: &State) {
        self.activate_joints(&state.to_joints());
    }

    /// Called when the law becomes the active one, with the current state (bumpless switch).
    fn activate_joints(&mut self, state: &JointsState) {
        let _ = state;
    }

    /// One-joint [`Controller::update_joints`] (real-time safe as well).
    fn update(&mut self, state: &State) -> Result<Command, ControlError> {
        Command::from_joints(&self.update_joints(&state.to_joints())?)
    }

    /// One tick: the command answering `state`. Real-time safe (no allocation, locks or
    /// blocking). Non-finite input → `Err` for that tick; a state with another joint count than
    /// the plant → [`ControlError::Joints`]; never returns a non-finite command.
    fn update_joints(&mut self, state: &JointsState) -> Result<JointsCommand, ControlError>;

    /// Called when the law stops being the active one.
    fn deactivate(&mut self) {}

    /// The one-joint torque-feedback gain `[K₁, K₂]`, if the law has one and has one joint.
    fn gain(&self) -> Option<[f64; 2]> {
        self.gain_matrix()
            .filter(|k| k.shape() == (1, 2))
            .map(|k| [k[(0, 0)], k[(0, 1)]])
    }

    /// The torque-feedback gain `K` (`N × 2N`) in `u = −K·(x − x_target)`, if the law has one.
    fn gain_matrix(&self) -> Option<&DMatrix<f64>> {
        None
    }

    /// Key/value description (law, gains, target, limits, poles) for logs and diagnostics.
    fn describe(&self) -> Vec<(&'static str, String)> {
        vec![("law", self.law().to_string())]
    }
}

/// Create and configure the law `law` with the one-joint `params` (validated).
pub fn build(law: Law, params: &LawParams) -> Result<Box<dyn Controller>, ControlError> {
    params.plant.validate()?;
    build_joints(law, &params.to_joints())
}

#[cfg(test)]
mod tests;
