//! Discrete "theory" predictions: what the linear model says the loop does, tick by tick.
//!
//! # Model of a run
//! Tick `n` is at `t = n·h`. For the torque laws (`lqr`, `gains`, `open_loop`):
//!
//! `x[n+1] = A_d x[n] + B_d (u_law[n] + u_impulse[n])`,
//!
//! with `A_d, B_d` the plant's per-tick map of the parameters' design model ([`crate::model`]:
//! the ZOH by default, or the simulator's semi-implicit Euler steps). The impulse is an
//! extra torque (N·m) held for the one tick `n = 0`, on top of the law, exactly as the simulator
//! applies `/impulse` (its angular impulse is `torque × h`). `u_law[n]` is produced by the real
//! law code ([`crate::law::build`] then `update`), so the target and the torque limit are
//! honoured. With `delay_ticks = d`, `u_law[n]` is computed from `x[n−d]`, and `u_law[n] = 0` for
//! `n < d` (no command yet: the simulator's zero-torque fallback).
//!
//! `servo` is predicted with an ideal, unsaturated ODE joint motor that reaches the commanded
//! velocity within the tick: `θ̇[n+1] = v[n]`, `θ[n+1] = θ[n] + h·v[n]`, `v[n] = s·(q_d − θ[n−d])`.
//! Such a motor absorbs the impulse (its torque bound is not modelled), so a servo prediction is
//! only interesting with a non-zero initial angle or target; its pole is `1 − s·h`.
//!
//! # Poles
//! Linear closed-loop poles (limits ignored): with `d` ticks of delay the augmented state is
//! `[x[n]; u[n]; …; u[n+d−1]]` with matrix `[[A, B, 0…], [0, 0, I…], …, [−K, 0, …]]`, so for the
//! paper's `K = [320, 25]` on the physical ankle `max |λ|` is 0.5857 without delay and 1.1045
//! (unstable) with one tick (normalised ankle: 0.5868 and 1.1081).
//!
//! # N joints
//! [`predict_joints`] is the prediction for an N-joint [`crate::mechanical::Mechanical`] plant:
//! `x`, `u`, the impulse and `K` are per joint (`x = [q, q̇]`, an `N`-vector impulse, `K` `N × 2N`,
//! the delay states `N` inputs each). [`predict`] is its one-joint case, with the one-joint
//! [`Prediction`] layout.

use nalgebra::{Complex, DMatrix};
use serde::Serialize;

use crate::joints::{Joints, JointsCommand, JointsState};
use crate::law::{build_joints, lqr_gain_joints, ControlError, JointsParams, Law, LawParams};
use crate::lqr::eigenvalues;
use crate::model::{DesignModel, Plant};

/// Largest supported delay.
pub const MAX_DELAY_TICKS: usize = 100;
/// Largest number of predicted ticks.
pub const MAX_TICKS: usize = 10_000_000;

/// What to predict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PredictionSpec {
    /// The law.
    pub law: Law,
    /// Its parameters (plant, period, gains, …).
    pub params: LawParams,
    /// Impulse torque (N·m) applied during tick 0 only.
    pub impulse_nm: f64,
    /// Duration (s); `round(seconds / h)` ticks are predicted after tick 0.
    pub seconds: f64,
    /// Ticks between the state a command answers and the tick it is applied.
    pub delay_ticks: usize,
    /// Initial angle `θ[0]` (rad); `θ̇[0] = 0`.
    pub theta0_rad: f64,
}

impl Default for PredictionSpec {
    fn default() -> Self {
        Self {
            law: Law::Lqr,
            params: LawParams::default(),
            impulse_nm: 1.0,
            seconds: 3.0,
            delay_ticks: 0,
            theta0_rad: 0.0,
        }
    }
}

/// A pole with its modulus.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pole {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
    /// `|λ|`.
    pub abs: f64,
}

impl From<Complex<f64>> for Pole {
    fn from(z: Complex<f64>) -> Self {
        Pole {
            re: z.re,
            im: z.im,
            abs: z.norm(),
        }
    }
}

/// One predicted tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    /// Tick index n.
    pub tick: usize,
    /// `n·h` (s).
    pub t_s: f64,
    /// `θ[n]` (rad).
    pub theta_rad: f64,
    /// `θ̇[n]` (rad/s).
    pub velocity_rad_s: f64,
    /// Law torque applied during tick n (N·m); `None` for the servo.
    pub torque_nm: Option<f64>,
    /// Impulse torque applied during tick n (N·m).
    pub impulse_nm: f64,
    /// Motor target velocity applied during tick n (servo only).
    pub motor_velocity_rad_s: Option<f64>,
}

/// A full prediction: model, gain, poles and samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Prediction {
    /// `"ankle"` or `"falling_body"`.
    pub scenario: &'static str,
    /// The law.
    pub law: Law,
    /// Plant parameters.
    pub plant: Plant,
    /// Period h (s).
    pub period_s: f64,
    /// The per-tick map of the gain and the prediction; absent (`zoh`) by default.
    #[serde(skip_serializing_if = "is_zoh")]
    pub design_model: DesignModel,
    /// Semi-implicit Euler steps per period (`ode` design model only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub design_substeps: Option<u32>,
    /// Delay (ticks).
    pub delay_ticks: usize,
    /// Impulse (N·m, tick 0).
    pub impulse_nm: f64,
    /// Initial angle (rad).
    pub theta0_rad: f64,
    /// Continuous A (row-major).
    pub a_c: [[f64; 2]; 2],
    /// Continuous B.
    pub b_c: [f64; 2],
    /// Discrete A_d (row-major) of the design model.
    pub a_d: [[f64; 2]; 2],
    /// Discrete B_d of the design model.
    pub b_d: [f64; 2],
    /// Torque-feedback gain (`lqr`, `gains`), `[0, 0]` for `open_loop`, `None` for the servo.
    pub k: Option<[f64; 2]>,
    /// Servo gain s (1/s), servo only.
    pub s_per_s: Option<f64>,
    /// Linear closed-loop poles including the delay states.
    pub poles: Vec<Pole>,
    /// `max |λ|`.
    pub spectral_radius: f64,
    /// `spectral_radius < 1`.
    pub stable: bool,
    /// Per-tick prediction, ticks `0..=N`.
    pub samples: Vec<Sample>,
}

fn is_zoh(d: &DesignModel) -> bool {
    *d == DesignModel::Zoh
}

/// What to predict for an N-joint plant (the N-joint [`PredictionSpec`]).
#[derive(Debug, Clone, PartialEq)]
pub struct JointsPredictionSpec {
    /// The law.
    pub law: Law,
    /// Its parameters (plant, period, gains, …).
    pub params: JointsParams,
    /// Impulse torque per joint (N·m) applied during tick 0 only.
    pub impulse_nm: Joints,
    /// Duration (s); `round(seconds / h)` ticks are predicted after tick 0.
    pub seconds: f64,
    /// Ticks between the state a command answers and the tick it is applied.
    pub delay_ticks: usize,
    /// Initial angles `q[0]` (rad); `q̇[0] = 0`.
    pub theta0_rad: Joints,
}

/// One predicted tick of an N-joint plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JointsSample {
    /// Tick index n.
    pub tick: usize,
    /// `n·h` (s).
    pub t_s: f64,
    /// `q[n]` (rad).
    pub position_rad: Joints,
    /// `q̇[n]` (rad/s).
    pub velocity_rad_s: Joints,
    /// Law torques applied during tick n (N·m); `None` for the servo.
    pub torque_nm: Option<Joints>,
    /// Impulse torques applied during tick n (N·m).
    pub impulse_nm: Joints,
    /// Motor target velocities applied during tick n (servo only).
    pub motor_velocity_rad_s: Option<Joints>,
}

/// A full N-joint prediction: model, gain, poles and samples. Matrices are lists of rows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointsPrediction {
    /// The plant's name.
    pub plant: String,
    /// Number of joints N.
    pub joints: usize,
    /// The law.
    pub law: Law,
    /// Period h (s).
    pub period_s: f64,
    /// The per-tick map of the gain and the prediction.
    pub design_model: DesignModel,
    /// Semi-implicit Euler steps per period (1 for the ZOH).
    pub design_substeps: u32,
    /// Delay (ticks).
    pub delay_ticks: usize,
    /// Impulse per joint (N·m, tick 0).
    pub impulse_nm: Joints,
    /// Initial angles (rad).
    pub theta0_rad: Joints,
    /// Continuous A (`2N × 2N`).
    pub a_c: Vec<Vec<f64>>,
    /// Continuous B (`2N × N`).
    pub b_c: Vec<Vec<f64>>,
    /// Discrete A_d (`2N × 2N`).
    pub a_d: Vec<Vec<f64>>,
    /// Discrete B_d (`2N × N`).
    pub b_d: Vec<Vec<f64>>,
    /// Torque-feedback gain (`N × 2N`; zero for `open_loop`), `None` for the servo.
    pub k: Option<Vec<Vec<f64>>>,
    /// Servo gain per joint (1/s), servo only.
    pub s_per_s: Option<Joints>,
    /// Linear closed-loop poles including the delay states.
    pub poles: Vec<Pole>,
    /// `max |λ|`.
    pub spectral_radius: f64,
    /// `spectral_radius < 1`.
    pub stable: bool,
    /// Per-tick prediction, ticks `0..=N`.
    pub samples: Vec<JointsSample>,
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Poles of `x[n+1] = A x[n] + B u[n]`, `u[n] = −K x[n−d]` (augmented with `d` input vectors).
/// `a`: `n×n`, `b`: `n×m`, `k`: `m×n`.
pub fn closed_loop_poles(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    k: &DMatrix<f64>,
    delay_ticks: usize,
) -> Vec<Complex<f64>> {
    let n = a.nrows();
    let m = b.ncols();
    let d = delay_ticks;
    if d == 0 {
        return eigenvalues(&(a - b * k));
    }
    let size = n + m * d;
    let mut big = DMatrix::<f64>::zeros(size, size);
    big.view_mut((0, 0), (n, n)).copy_from(a);
    big.view_mut((0, n), (n, m)).copy_from(b);
    for j in 0..d - 1 {
        for i in 0..m {
            big[(n + j * m + i, n + (j + 1) * m + i)] = 1.0;
        }
    }
    big.view_mut((n + (d - 1) * m, 0), (m, n)).copy_from(&(-k));
    eigenvalues(&big)
}

fn spec_error(field: &'static str, reason: String) -> ControlError {
    ControlError::InvalidParameter { field, reason }
}

/// Predict the one-joint run described by `spec` (see the module docs): the `N = 1` case of
/// [`predict_joints`].
pub fn predict(spec: &PredictionSpec) -> Result<Prediction, ControlError> {
    let p = &spec.params;
    p.validate(spec.law)?;
    if !spec.impulse_nm.is_finite() {
        return Err(spec_error(
            "impulse_nm",
            format!("must be finite, got {}", spec.impulse_nm),
        ));
    }
    if !spec.theta0_rad.is_finite() {
        return Err(spec_error(
            "theta0_rad",
            format!("must be finite, got {}", spec.theta0_rad),
        ));
    }
    let pr = predict_joints(&JointsPredictionSpec {
        law: spec.law,
        params: p.to_joints(),
        impulse_nm: Joints::one(spec.impulse_nm),
        seconds: spec.seconds,
        delay_ticks: spec.delay_ticks,
        theta0_rad: Joints::one(spec.theta0_rad),
    })?;
    Ok(Prediction::from_joints(p.plant, &pr))
}

impl Prediction {
    /// The one-joint layout of the prediction `pr` of the one-joint `plant` (`pr.joints == 1`;
    /// a joint beyond the first is ignored).
    pub fn from_joints(plant: Plant, pr: &JointsPrediction) -> Self {
        let m22 = |m: &[Vec<f64>]| [[m[0][0], m[0][1]], [m[1][0], m[1][1]]];
        let col = |m: &[Vec<f64>]| [m[0][0], m[1][0]];
        Prediction {
            scenario: plant.name(),
            law: pr.law,
            plant,
            period_s: pr.period_s,
            design_model: pr.design_model,
            design_substeps: (pr.design_model == DesignModel::Ode).then_some(pr.design_substeps),
            delay_ticks: pr.delay_ticks,
            impulse_nm: pr.impulse_nm[0],
            theta0_rad: pr.theta0_rad[0],
            a_c: m22(&pr.a_c),
            b_c: col(&pr.b_c),
            a_d: m22(&pr.a_d),
            b_d: col(&pr.b_d),
            k: pr.k.as_ref().map(|k| [k[0][0], k[0][1]]),
            s_per_s: pr.s_per_s.map(|s| s[0]),
            poles: pr.poles.clone(),
            spectral_radius: pr.spectral_radius,
            stable: pr.stable,
            samples: pr
                .samples
                .iter()
                .map(|s| Sample {
                    tick: s.tick,
                    t_s: s.t_s,
                    theta_rad: s.position_rad[0],
                    velocity_rad_s: s.velocity_rad_s[0],
                    torque_nm: s.torque_nm.map(|t| t[0]),
                    impulse_nm: s.impulse_nm[0],
                    motor_velocity_rad_s: s.motor_velocity_rad_s.map(|v| v[0]),
                })
                .collect(),
        }
    }
}

/// Predict the N-joint run described by `spec` (see the module docs).
pub fn predict_joints(spec: &JointsPredictionSpec) -> Result<JointsPrediction, ControlError> {
    let p = &spec.params;
    p.validate(spec.law)?;
    let nj = p.joints();
    spec.impulse_nm.expect_len(nj)?;
    spec.theta0_rad.expect_len(nj)?;
    if !spec.impulse_nm.is_finite() {
        return Err(spec_error(
            "impulse_nm",
            format!("must be finite, got {:?}", spec.impulse_nm),
        ));
    }
    if !spec.theta0_rad.is_finite() {
        return Err(spec_error(
            "theta0_rad",
            format!("must be finite, got {:?}", spec.theta0_rad),
        ));
    }
    if !(spec.seconds.is_finite() && spec.seconds >= 0.0) {
        return Err(spec_error(
            "seconds",
            format!("must be finite and >= 0, got {}", spec.seconds),
        ));
    }
    if spec.delay_ticks > MAX_DELAY_TICKS {
        return Err(spec_error(
            "delay_ticks",
            format!("must be <= {MAX_DELAY_TICKS}, got {}", spec.delay_ticks),
        ));
    }
    let ticks_f = (spec.seconds / p.period_s).round();
    if ticks_f > MAX_TICKS as f64 {
        return Err(spec_error(
            "seconds",
            format!("{ticks_f} ticks is more than {MAX_TICKS}"),
        ));
    }
    let ticks = ticks_f as usize;
    let h = p.period_s;
    let cont = p.plant.continuous();
    let disc = p.plant.discretise(h, p.design_model, p.design_substeps)?;
    let d = spec.delay_ticks;

    let (k, s_per_s, poles) = match spec.law {
        Law::Servo => {
            let a = DMatrix::identity(nj, nj);
            let b = DMatrix::identity(nj, nj) * h;
            let kk =
                DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(p.s_per_s.as_slice()));
            (None, Some(p.s_per_s), closed_loop_poles(&a, &b, &kk, d))
        }
        Law::OpenLoop => (Some(DMatrix::zeros(nj, 2 * nj)), None, eigenvalues(&disc.a)),
        Law::Lqr | Law::Gains => {
            let k = if spec.law == Law::Lqr {
                lqr_gain_joints(p)?.k
            } else {
                p.k.clone()
            };
            let poles = closed_loop_poles(&disc.a, &disc.b, &k, d);
            (Some(k), None, poles)
        }
    };
    let poles: Vec<Pole> = poles.into_iter().map(Pole::from).collect();
    let spectral_radius = poles.iter().map(|z| z.abs).fold(0.0, f64::max);

    let mut law = build_joints(spec.law, p)?;
    let x0 = JointsState {
        stamp_s: 0.0,
        position_rad: spec.theta0_rad,
        velocity_rad_s: Joints::filled(nj, 0.0)?,
    };
    law.activate_joints(&x0);
    let zero = Joints::filled(nj, 0.0)?;
    let mut history: Vec<JointsState> = Vec::with_capacity(ticks + 1);
    let mut samples = Vec::with_capacity(ticks + 1);
    let mut x = x0;
    let mut next = [0.0; 2 * crate::joints::MAX_JOINTS];
    for n in 0..=ticks {
        x.stamp_s = n as f64 * h;
        if !(x.position_rad.is_finite() && x.velocity_rad_s.is_finite()) {
            return Err(spec_error(
                "seconds",
                format!("the prediction overflows at tick {n}; predict a shorter run"),
            ));
        }
        history.push(x);
        let impulse = if n == 0 { spec.impulse_nm } else { zero };
        let cmd = if n >= d {
            Some(law.update_joints(&history[n - d])?)
        } else {
            None
        };
        let (torque, motor) = match (spec.law, cmd) {
            (Law::Servo, Some(JointsCommand::Motor { velocity_rad_s, .. })) => {
                (None, Some(velocity_rad_s))
            }
            (Law::Servo, _) => (None, Some(zero)),
            (_, Some(JointsCommand::Torque { torque_nm })) => (Some(torque_nm), None),
            (_, _) => (Some(zero), None),
        };
        samples.push(JointsSample {
            tick: n,
            t_s: x.stamp_s,
            position_rad: x.position_rad,
            velocity_rad_s: x.velocity_rad_s,
            torque_nm: torque,
            impulse_nm: impulse,
            motor_velocity_rad_s: motor,
        });
        match motor {
            Some(v) => {
                for j in 0..nj {
                    x.position_rad[j] += h * v[j];
                }
                x.velocity_rad_s = v;
            }
            None => {
                let mut u = torque.unwrap_or(zero);
                for j in 0..nj {
                    u[j] += impulse[j];
                }
                let xi = |j: usize| {
                    if j < nj {
                        x.position_rad[j]
                    } else {
                        x.velocity_rad_s[j - nj]
                    }
                };
                // Summed in state then input order, so one joint is exactly
                // `a₁₁θ + a₁₂θ̇ + b₁u`.
                for (i, out) in next.iter_mut().enumerate().take(2 * nj) {
                    let mut acc = disc.a[(i, 0)] * xi(0);
                    for j in 1..2 * nj {
                        acc += disc.a[(i, j)] * xi(j);
                    }
                    for j in 0..nj {
                        acc += disc.b[(i, j)] * u[j];
                    }
                    *out = acc;
                }
                for j in 0..nj {
                    x.position_rad[j] = next[j];
                    x.velocity_rad_s[j] = next[nj + j];
                }
            }
        }
    }
    law.deactivate();

    Ok(JointsPrediction {
        plant: p.plant.name.clone(),
        joints: nj,
        law: spec.law,
        period_s: h,
        design_model: disc.design_model,
        design_substeps: disc.substeps,
        delay_ticks: d,
        impulse_nm: spec.impulse_nm,
        theta0_rad: spec.theta0_rad,
        a_c: rows(&cont.a),
        b_c: rows(&cont.b),
        a_d: rows(&disc.a),
        b_d: rows(&disc.b),
        k: k.as_ref().map(rows),
        s_per_s,
        stable: spectral_radius < 1.0,
        poles,
        spectral_radius,
        samples,
    })
}

#[cfg(test)]
mod tests;
