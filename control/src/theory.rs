//! Discrete "theory" predictions: what the linear model says the loop does, tick by tick.
//!
//! # Model of a run
//! Tick `n` is at `t = n·h`. For the torque laws (`lqr`, `gains`, `open_loop`):
//!
//! `x[n+1] = A_d x[n] + B_d (u_law[n] + u_impulse[n])`,
//!
//! with `A_d, B_d` the ZOH discretisation of the plant ([`crate::model`]). The impulse is an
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

use nalgebra::{Complex, DMatrix};
use serde::Serialize;

use crate::law::{build, lqr_gain, Command, ControlError, Law, LawParams, State};
use crate::lqr::eigenvalues;
use crate::model::Plant;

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
    /// ZOH A_d (row-major).
    pub a_d: [[f64; 2]; 2],
    /// ZOH B_d.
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

/// Poles of `x[n+1] = A x[n] + B u[n]`, `u[n] = −K x[n−d]` (augmented with `d` input states).
/// `a`: `n×n`, `b`: `n×1`, `k`: `1×n`.
pub fn closed_loop_poles(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    k: &DMatrix<f64>,
    delay_ticks: usize,
) -> Vec<Complex<f64>> {
    let n = a.nrows();
    let d = delay_ticks;
    if d == 0 {
        return eigenvalues(&(a - b * k));
    }
    let size = n + d;
    let mut m = DMatrix::<f64>::zeros(size, size);
    m.view_mut((0, 0), (n, n)).copy_from(a);
    m.view_mut((0, n), (n, 1)).copy_from(b);
    for j in 0..d - 1 {
        m[(n + j, n + j + 1)] = 1.0;
    }
    m.view_mut((n + d - 1, 0), (1, n)).copy_from(&(-k));
    eigenvalues(&m)
}

fn spec_error(field: &'static str, reason: String) -> ControlError {
    ControlError::InvalidParameter { field, reason }
}

/// Predict the run described by `spec` (see the module docs).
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
    let disc = p.plant.discretise(h)?;
    let d = spec.delay_ticks;

    let (k, s_per_s, poles) = match spec.law {
        Law::Servo => {
            let a = DMatrix::from_element(1, 1, 1.0);
            let b = DMatrix::from_element(1, 1, h);
            let kk = DMatrix::from_element(1, 1, p.s_per_s);
            (None, Some(p.s_per_s), closed_loop_poles(&a, &b, &kk, d))
        }
        Law::OpenLoop => (Some([0.0, 0.0]), None, eigenvalues(&disc.a_dyn())),
        Law::Lqr | Law::Gains => {
            let k = if spec.law == Law::Lqr {
                lqr_gain(p)?.0
            } else {
                p.k
            };
            let kk = DMatrix::from_row_slice(1, 2, &k);
            (
                Some(k),
                None,
                closed_loop_poles(&disc.a_dyn(), &disc.b_dyn(), &kk, d),
            )
        }
    };
    let poles: Vec<Pole> = poles.into_iter().map(Pole::from).collect();
    let spectral_radius = poles.iter().map(|z| z.abs).fold(0.0, f64::max);

    let mut law = build(spec.law, p)?;
    let x0 = State {
        stamp_s: 0.0,
        position_rad: spec.theta0_rad,
        velocity_rad_s: 0.0,
    };
    law.activate(&x0);
    let mut history: Vec<State> = Vec::with_capacity(ticks + 1);
    let mut samples = Vec::with_capacity(ticks + 1);
    let mut x = x0;
    for n in 0..=ticks {
        x.stamp_s = n as f64 * h;
        if !(x.position_rad.is_finite() && x.velocity_rad_s.is_finite()) {
            return Err(spec_error(
                "seconds",
                format!("the prediction overflows at tick {n}; predict a shorter run"),
            ));
        }
        history.push(x);
        let impulse = if n == 0 { spec.impulse_nm } else { 0.0 };
        let cmd = if n >= d {
            Some(law.update(&history[n - d])?)
        } else {
            None
        };
        let (torque, motor) = match (spec.law, cmd) {
            (Law::Servo, Some(Command::Motor { velocity_rad_s, .. })) => {
                (None, Some(velocity_rad_s))
            }
            (Law::Servo, _) => (None, Some(0.0)),
            (_, Some(Command::Torque { torque_nm })) => (Some(torque_nm), None),
            (_, _) => (Some(0.0), None),
        };
        samples.push(Sample {
            tick: n,
            t_s: x.stamp_s,
            theta_rad: x.position_rad,
            velocity_rad_s: x.velocity_rad_s,
            torque_nm: torque,
            impulse_nm: impulse,
            motor_velocity_rad_s: motor,
        });
        let (th, om) = (x.position_rad, x.velocity_rad_s);
        let (th1, om1) = match motor {
            Some(v) => (th + h * v, v),
            None => {
                let u = torque.unwrap_or(0.0) + impulse;
                (
                    disc.a[(0, 0)] * th + disc.a[(0, 1)] * om + disc.b[0] * u,
                    disc.a[(1, 0)] * th + disc.a[(1, 1)] * om + disc.b[1] * u,
                )
            }
        };
        x.position_rad = th1;
        x.velocity_rad_s = om1;
    }
    law.deactivate();

    Ok(Prediction {
        scenario: p.plant.name(),
        law: spec.law,
        plant: p.plant,
        period_s: h,
        delay_ticks: d,
        impulse_nm: spec.impulse_nm,
        theta0_rad: spec.theta0_rad,
        a_c: [
            [cont.a[(0, 0)], cont.a[(0, 1)]],
            [cont.a[(1, 0)], cont.a[(1, 1)]],
        ],
        b_c: [cont.b[0], cont.b[1]],
        a_d: [
            [disc.a[(0, 0)], disc.a[(0, 1)]],
            [disc.a[(1, 0)], disc.a[(1, 1)]],
        ],
        b_d: [disc.b[0], disc.b[1]],
        k,
        s_per_s,
        stable: spectral_radius < 1.0,
        poles,
        spectral_radius,
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::PAPER_K;

    fn gains(plant: Plant, delay: usize) -> Prediction {
        predict(&PredictionSpec {
            law: Law::Gains,
            params: LawParams {
                plant,
                k: PAPER_K,
                ..Default::default()
            },
            impulse_nm: 0.1,
            seconds: 3.0,
            delay_ticks: delay,
            theta0_rad: 0.0,
        })
        .unwrap()
    }

    #[test]
    fn paper_gain_stable_without_delay_unstable_with_one_tick() {
        let p0 = gains(Plant::ankle_physical(), 0);
        assert!(
            (p0.spectral_radius - 0.585_739_93).abs() < 1e-7,
            "{}",
            p0.spectral_radius
        );
        assert!(p0.stable);
        assert_eq!(p0.poles.len(), 2);
        let p1 = gains(Plant::ankle_physical(), 1);
        assert!(
            (p1.spectral_radius - 1.104_491_07).abs() < 1e-7,
            "{}",
            p1.spectral_radius
        );
        assert!(!p1.stable);
        assert_eq!(p1.poles.len(), 3);
        // The rounded figures the README quotes.
        assert!((p0.spectral_radius - 0.586).abs() < 5e-4);
        assert!((p1.spectral_radius - 1.10).abs() < 5e-3);
        // Normalised ankle.
        let n0 = gains(Plant::ankle_normalised(), 0);
        let n1 = gains(Plant::ankle_normalised(), 1);
        assert!((n0.spectral_radius - 0.586_776_43).abs() < 1e-7);
        assert!((n1.spectral_radius - 1.108_067_34).abs() < 1e-7);
        // The response decays without delay and grows with it.
        let tail = |p: &Prediction| {
            p.samples[80..]
                .iter()
                .map(|s| s.theta_rad.abs())
                .fold(0.0, f64::max)
        };
        let peak = |p: &Prediction| {
            p.samples
                .iter()
                .map(|s| s.theta_rad.abs())
                .fold(0.0, f64::max)
        };
        assert!(tail(&p0) < 1e-12 * peak(&p0).max(1e-300) + 1e-15);
        assert!(tail(&p1) > 100.0 * p1.samples[1].theta_rad.abs());
    }

    #[test]
    fn impulse_tick_matches_state_space_by_hand() {
        let pr = predict(&PredictionSpec {
            law: Law::OpenLoop,
            params: LawParams::default(),
            impulse_nm: 1.0,
            seconds: 1.0,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(pr.samples.len(), 31);
        assert_eq!(pr.samples[0].theta_rad, 0.0);
        assert_eq!(pr.samples[0].impulse_nm, 1.0);
        assert_eq!(pr.samples[1].impulse_nm, 0.0);
        assert!((pr.samples[1].theta_rad - pr.b_d[0]).abs() < 1e-18);
        assert!((pr.samples[1].velocity_rad_s - pr.b_d[1]).abs() < 1e-18);
        // x[2] = A_d x[1]
        let a = pr.a_d;
        let s1 = pr.samples[1];
        let th2 = a[0][0] * s1.theta_rad + a[0][1] * s1.velocity_rad_s;
        assert!((pr.samples[2].theta_rad - th2).abs() < 1e-18);
        assert!(!pr.stable);
        assert!((pr.samples[30].t_s - 1.0).abs() < 1e-12);
    }

    #[test]
    fn lqr_prediction_matches_closed_loop_matrix() {
        let params = LawParams {
            plant: Plant::ankle_normalised(),
            ..Default::default()
        };
        let pr = predict(&PredictionSpec {
            law: Law::Lqr,
            params,
            impulse_nm: 0.1,
            seconds: 2.0,
            ..Default::default()
        })
        .unwrap();
        let k = pr.k.unwrap();
        assert!((k[0] - 2.36336).abs() < 5e-6);
        for z in &pr.poles {
            assert!((z.abs - 0.964_040_04).abs() < 1e-8);
        }
        for w in pr.samples.windows(2) {
            let (s, t) = (w[0], w[1]);
            let u = -(k[0] * s.theta_rad + k[1] * s.velocity_rad_s);
            assert!((s.torque_nm.unwrap() - u).abs() < 1e-15);
            let want = pr.a_d[0][0] * s.theta_rad
                + pr.a_d[0][1] * s.velocity_rad_s
                + pr.b_d[0] * (u + s.impulse_nm);
            assert!((t.theta_rad - want).abs() < 1e-15);
        }
    }

    #[test]
    fn delayed_prediction_uses_old_state_and_zero_first_command() {
        let pr = gains(Plant::ankle_physical(), 1);
        assert_eq!(pr.samples[0].torque_nm, Some(0.0));
        let s1 = pr.samples[1];
        let s2 = pr.samples[2];
        let u2 = -(320.0 * s1.theta_rad + 25.0 * s1.velocity_rad_s);
        assert!((s2.torque_nm.unwrap() - u2).abs() < 1e-12);
    }

    #[test]
    fn servo_prediction_and_pole() {
        let h = 1.0 / 30.0;
        for (s, stable) in [(10.0, true), (59.0, true), (61.0, false)] {
            let pr = predict(&PredictionSpec {
                law: Law::Servo,
                params: LawParams {
                    s_per_s: s,
                    allow_unstable: true,
                    ..Default::default()
                },
                theta0_rad: 0.1,
                impulse_nm: 0.0,
                seconds: 2.0,
                ..Default::default()
            })
            .unwrap();
            assert_eq!(pr.stable, stable, "s = {s}");
            assert!((pr.poles[0].re - (1.0 - s * h)).abs() < 1e-12);
            let s2 = pr.samples[2].theta_rad;
            assert!((s2 - 0.1 * (1.0 - s * h).powi(2)).abs() < 1e-12);
            assert_eq!(pr.samples[0].torque_nm, None);
        }
    }

    #[test]
    fn torque_limit_is_honoured_in_prediction() {
        let pr = predict(&PredictionSpec {
            law: Law::Gains,
            params: LawParams {
                torque_limit_nm: Some(0.5),
                ..Default::default()
            },
            theta0_rad: 0.05,
            impulse_nm: 0.0,
            ..Default::default()
        })
        .unwrap();
        assert!(pr.samples.iter().all(|s| s.torque_nm.unwrap().abs() <= 0.5));
        assert_eq!(pr.samples[0].torque_nm, Some(-0.5));
    }

    #[test]
    fn bad_spec_is_rejected() {
        for spec in [
            PredictionSpec {
                impulse_nm: f64::NAN,
                ..Default::default()
            },
            PredictionSpec {
                seconds: -1.0,
                ..Default::default()
            },
            PredictionSpec {
                delay_ticks: 1000,
                ..Default::default()
            },
            PredictionSpec {
                seconds: 1e12,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                predict(&spec),
                Err(ControlError::InvalidParameter { .. })
            ));
        }
    }
}
