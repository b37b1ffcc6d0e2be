//! Control laws behind one real-time-safe trait.
//!
//! # Conventions
//! - [`State`] carries `x = [θ, θ̇]` (rad, rad/s) and the stamp (s) of the measurement.
//! - Torque laws (`lqr`, `gains`) command `u = −K·(x − x_target)` with `x_target = [target_rad, 0]`,
//!   in N·m, positive along `+θ` (same sign as [`crate::model`] and [`crate::lqr`]); with
//!   `torque_limit_nm = Some(L)` the torque is clamped to `[−L, L]`.
//! - `servo` is the paper's ODE joint-motor servo: [`Command::Motor`] with target velocity
//!   `v = s·(q_d − q_c)` (rad/s) and the motor's max torque (N·m). With an ideal motor the
//!   discrete loop is `θ[n+1] = (1 − s·h)·θ[n] + s·h·q_d`, stable only for `0 < s·h < 2`
//!   (`s < 60 /s` at 30 Hz); [`build`] / [`Controller::configure`] reject `s·h ∉ (0, 2)` unless
//!   `allow_unstable` is set.
//! - `open_loop` commands zero torque (the paper's open-loop figures).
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

use crate::lqr::{dlqr, LqrError};
use crate::model::{ModelError, Plant, DEFAULT_PERIOD_S};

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

impl Command {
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

fn finite(field: &'static str, v: f64) -> Result<(), ControlError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, format!("must be finite, got {v}")))
    }
}

impl LawParams {
    /// Validate every field (finiteness of all, ranges of the ones `law` uses).
    pub fn validate(&self, law: Law) -> Result<(), ControlError> {
        self.plant.validate()?;
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            return Err(invalid(
                "period_s",
                format!("must be finite and > 0, got {}", self.period_s),
            ));
        }
        for (i, v) in self.q.iter().flatten().enumerate() {
            if !v.is_finite() {
                return Err(invalid("q", format!("entry {i} is {v}")));
            }
        }
        finite("r", self.r)?;
        finite("k", self.k[0])?;
        finite("k", self.k[1])?;
        finite("s_per_s", self.s_per_s)?;
        finite("servo_max_torque_nm", self.servo_max_torque_nm)?;
        finite("target_rad", self.target_rad)?;
        if let Some(l) = self.torque_limit_nm {
            if !(l.is_finite() && l > 0.0) {
                return Err(invalid(
                    "torque_limit_nm",
                    format!("must be finite and > 0 when set, got {l}"),
                ));
            }
        }
        match law {
            Law::Lqr => {
                if self.r <= 0.0 {
                    return Err(invalid("r", format!("must be > 0, got {}", self.r)));
                }
                let q = self.q;
                if (q[0][1] - q[1][0]).abs() > 1e-12 * (q[0][1].abs() + q[1][0].abs()).max(1.0) {
                    return Err(invalid("q", "must be symmetric"));
                }
                // 2×2 symmetric PSD: diagonal ≥ 0 and determinant ≥ 0.
                let det = q[0][0] * q[1][1] - q[0][1] * q[1][0];
                let scale = q.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
                if q[0][0] < 0.0 || q[1][1] < 0.0 || det < -1e-12 * scale * scale {
                    return Err(invalid("q", "must be positive semi-definite"));
                }
            }
            Law::Servo => {
                if self.servo_max_torque_nm <= 0.0 {
                    return Err(invalid(
                        "servo_max_torque_nm",
                        format!("must be > 0, got {}", self.servo_max_torque_nm),
                    ));
                }
                let product = self.s_per_s * self.period_s;
                let stable = product > 0.0 && product < 2.0;
                if !(self.allow_unstable || stable) {
                    return Err(ControlError::UnstableServo {
                        s_per_s: self.s_per_s,
                        period_s: self.period_s,
                        product,
                    });
                }
            }
            Law::Gains | Law::OpenLoop => {}
        }
        Ok(())
    }

    /// Q as a dynamic matrix.
    pub fn q_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(
            2,
            2,
            &[self.q[0][0], self.q[0][1], self.q[1][0], self.q[1][1]],
        )
    }
}

/// LQR gain for `params`: `dlqr(zoh(plant, period), Q, R)`, returned as `[K₁, K₂]` with the
/// closed-loop eigenvalues.
pub fn lqr_gain(params: &LawParams) -> Result<([f64; 2], crate::lqr::Lqr), ControlError> {
    params.validate(Law::Lqr)?;
    let d = params.plant.discretise(params.period_s)?;
    let sol = dlqr(
        &d.a_dyn(),
        &d.b_dyn(),
        &params.q_matrix(),
        &DMatrix::from_element(1, 1, params.r),
        None,
    )?;
    Ok(([sol.k[(0, 0)], sol.k[(0, 1)]], sol))
}

/// A control law with a small lifecycle; see the module docs.
pub trait Controller: Send {
    /// Which law this is.
    fn law(&self) -> Law;

    /// Validate `params` and recompute gains (may allocate; not real-time). On error the previous
    /// configuration stays in force.
    fn configure(&mut self, params: &LawParams) -> Result<(), ControlError> {
        let _ = params;
        Ok(())
    }

    /// Called when the law becomes the active one, with the current state (bumpless switch).
    fn activate(&mut self, state: &State) {
        let _ = state;
    }

    /// One tick: the command answering `state`. Real-time safe (no allocation, locks or
    /// blocking). Non-finite input → `Err` for that tick; never returns a non-finite command.
    fn update(&mut self, state: &State) -> Result<Command, ControlError>;

    /// Called when the law stops being the active one.
    fn deactivate(&mut self) {}

    /// The torque-feedback gain `K` in `u = −K·(x − x_target)`, if the law has one.
    fn gain(&self) -> Option<[f64; 2]> {
        None
    }

    /// Key/value description (law, gains, target, limits, poles) for logs and diagnostics.
    fn describe(&self) -> Vec<(&'static str, String)> {
        vec![("law", self.law().to_string())]
    }
}

#[inline]
fn check_state(state: &State) -> Result<(), ControlError> {
    if !state.stamp_s.is_finite() {
        return Err(ControlError::NonFiniteState { field: "stamp_s" });
    }
    if !state.position_rad.is_finite() {
        return Err(ControlError::NonFiniteState {
            field: "position_rad",
        });
    }
    if !state.velocity_rad_s.is_finite() {
        return Err(ControlError::NonFiniteState {
            field: "velocity_rad_s",
        });
    }
    Ok(())
}

/// `lqr` and `gains`: `u = −K·(x − [target, 0])`, optionally clamped.
#[derive(Debug, Clone)]
pub struct StateFeedback {
    law: Law,
    params: LawParams,
    k: [f64; 2],
    poles: Vec<(f64, f64)>,
}

impl StateFeedback {
    fn new(law: Law) -> Self {
        Self {
            law,
            params: LawParams::default(),
            k: [0.0, 0.0],
            poles: Vec::new(),
        }
    }
}

impl Controller for StateFeedback {
    fn law(&self) -> Law {
        self.law
    }

    fn configure(&mut self, params: &LawParams) -> Result<(), ControlError> {
        params.validate(self.law)?;
        let k = match self.law {
            Law::Lqr => lqr_gain(params)?.0,
            _ => params.k,
        };
        let d = params.plant.discretise(params.period_s)?;
        let kd = DMatrix::from_row_slice(1, 2, &k);
        let cl = d.a_dyn() - d.b_dyn() * kd;
        let poles = crate::lqr::eigenvalues(&cl)
            .into_iter()
            .map(|z| (z.re, z.im))
            .collect();
        self.params = *params;
        self.k = k;
        self.poles = poles;
        Ok(())
    }

    /// Stateless: nothing to prepare, so the first command is already bumpless.
    fn activate(&mut self, _state: &State) {}

    #[inline]
    fn update(&mut self, state: &State) -> Result<Command, ControlError> {
        check_state(state)?;
        let e = state.position_rad - self.params.target_rad;
        let mut u = -(self.k[0] * e + self.k[1] * state.velocity_rad_s);
        if let Some(l) = self.params.torque_limit_nm {
            u = u.clamp(-l, l);
        }
        if !u.is_finite() {
            return Err(ControlError::NonFiniteCommand);
        }
        Ok(Command::Torque { torque_nm: u })
    }

    fn deactivate(&mut self) {}

    fn gain(&self) -> Option<[f64; 2]> {
        Some(self.k)
    }

    fn describe(&self) -> Vec<(&'static str, String)> {
        let poles: Vec<String> = self
            .poles
            .iter()
            .map(|(re, im)| format!("{re:.9}{im:+.9}i (|{:.9}|)", re.hypot(*im)))
            .collect();
        vec![
            ("law", self.law.to_string()),
            ("k", format!("[{:.9}, {:.9}]", self.k[0], self.k[1])),
            ("target_rad", format!("{}", self.params.target_rad)),
            (
                "torque_limit_nm",
                self.params
                    .torque_limit_nm
                    .map_or("none".to_string(), |l| l.to_string()),
            ),
            ("period_s", format!("{}", self.params.period_s)),
            ("plant", self.params.plant.name().to_string()),
            ("closed_loop_poles", poles.join(", ")),
        ]
    }
}

/// `servo`: ODE joint motor with `v = s·(q_d − q_c)`.
#[derive(Debug, Clone)]
pub struct Servo {
    params: LawParams,
}

impl Controller for Servo {
    fn law(&self) -> Law {
        Law::Servo
    }

    fn configure(&mut self, params: &LawParams) -> Result<(), ControlError> {
        params.validate(Law::Servo)?;
        self.params = *params;
        Ok(())
    }

    #[inline]
    fn update(&mut self, state: &State) -> Result<Command, ControlError> {
        check_state(state)?;
        let v = self.params.s_per_s * (self.params.target_rad - state.position_rad);
        if !v.is_finite() {
            return Err(ControlError::NonFiniteCommand);
        }
        Ok(Command::Motor {
            velocity_rad_s: v,
            max_torque_nm: self.params.servo_max_torque_nm,
        })
    }

    fn describe(&self) -> Vec<(&'static str, String)> {
        let p = &self.params;
        vec![
            ("law", "servo".to_string()),
            ("s_per_s", format!("{}", p.s_per_s)),
            ("s_times_h", format!("{}", p.s_per_s * p.period_s)),
            ("pole", format!("{}", 1.0 - p.s_per_s * p.period_s)),
            ("max_torque_nm", format!("{}", p.servo_max_torque_nm)),
            ("target_rad", format!("{}", p.target_rad)),
        ]
    }
}

/// `open_loop`: zero torque.
#[derive(Debug, Clone, Default)]
pub struct OpenLoop;

impl Controller for OpenLoop {
    fn law(&self) -> Law {
        Law::OpenLoop
    }

    fn configure(&mut self, params: &LawParams) -> Result<(), ControlError> {
        params.validate(Law::OpenLoop)
    }

    #[inline]
    fn update(&mut self, state: &State) -> Result<Command, ControlError> {
        check_state(state)?;
        Ok(Command::Torque { torque_nm: 0.0 })
    }
}

/// Create and configure the law `law` with `params` (validated).
pub fn build(law: Law, params: &LawParams) -> Result<Box<dyn Controller>, ControlError> {
    let mut c: Box<dyn Controller> = match law {
        Law::Lqr | Law::Gains => Box::new(StateFeedback::new(law)),
        Law::Servo => Box::new(Servo { params: *params }),
        Law::OpenLoop => Box::new(OpenLoop),
    };
    c.configure(params)?;
    Ok(c)
}

#[cfg(test)]
mod tests;
