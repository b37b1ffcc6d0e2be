//! Metrics of a θ(t) trace and the discrete-theory overlay, for one joint or several.
//!
//! A [`Trace`] is what both a bag and an in-process run reduce to: samples `q[k]` (every joint)
//! at `t_k`, the actuator torques held during `[t_k, t_k + h)`, who was in charge when, and the
//! impulses.
//!
//! # Definitions
//! Metrics are per joint ([`metrics_of`]; [`metrics`] is the first joint's).
//!
//! * **peak** — the largest `|θ|` at or after the first impulse, and when.
//! * **settle time** — measured from the first impulse: the earliest time after which `|θ|`
//!   stays below the threshold (default [`SETTLE_RAD`] = 0.01 rad) until the end of the trace;
//!   `None` if the last sample is still above it.
//! * **stable** — the run did not diverge and `|θ|` is below the threshold over the whole final
//!   second (or final 20 % of the trace when that is shorter).
//! * **theory overlay** — for each impulse, [`control::theory::predict_joints`] (the discrete
//!   model, MIMO for several joints) for the law in charge at the impulse tick, with that
//!   impulse at tick 0 and `q[0]` = the measured angles (the prediction assumes `q̇ = 0` there;
//!   the measured rates are reported). It covers the ticks until the next impulse, the next
//!   controller switch or the end. The deviation ODE − theory is taken tick by tick, per joint,
//!   over that window while every joint's theory `|θ|` ≤ [`LINEAR_LIMIT_RAD`]: RMS and peak
//!   `|Δθ|`. The impulse enters as its generalised forces [`TraceImpulse::joint_forces_nm`]
//!   ([`crate::run::impulse_forces`]: the torque for the ankle; for the falling body the impulse
//!   is an external torque on the leg, not the hip's torque pair; for the leg `[T, T]` on the
//!   upper link, `[T, 0]` on the lower).

use control::law::{JointsParams, Law};
use control::theory::{predict_joints, JointsPrediction, JointsPredictionSpec};
use control::Joints;

use crate::run::RunResult;

mod text;

pub use text::{gain_text, in_charge_text, summary, theta_label};

/// Default settle threshold (rad).
pub const SETTLE_RAD: f64 = 0.01;

/// The ODE − theory deviation is only taken while the theory's `|θ|` stays within this (rad):
/// beyond it the linearisation `sin θ ≈ θ` is off by more than 1.5 % and, for the ankle, the
/// ground is near (a diverging open-loop theory would otherwise dominate every number).
pub const LINEAR_LIMIT_RAD: f64 = 0.3;

/// One sample of a trace, every joint in [`Trace::joints`] order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceSample {
    /// Sim time t_k (s).
    pub t_s: f64,
    /// `q[k]` per joint (rad).
    pub position_rad: Joints,
    /// `q̇[k]` per joint (rad/s).
    pub velocity_rad_s: Joints,
    /// Actuator torques held during `[t_k, t_k + h)` (N·m); `None` if unknown (last bag sample).
    pub torque_nm: Option<Joints>,
    /// Ground penetration during the tick (m), if known.
    pub penetration_m: Option<f64>,
}

impl TraceSample {
    /// A one-joint sample at `t_s` with angle `theta_rad`, at rest otherwise.
    pub fn one(t_s: f64, theta_rad: f64) -> Self {
        TraceSample {
            t_s,
            position_rad: Joints::one(theta_rad),
            velocity_rad_s: Joints::one(0.0),
            torque_nm: None,
            penetration_m: None,
        }
    }

    /// `θ[k]` of the first joint (rad).
    pub fn theta_rad(&self) -> f64 {
        self.position_rad[0]
    }

    /// `θ̇[k]` of the first joint (rad/s).
    pub fn omega_rad_s(&self) -> f64 {
        self.velocity_rad_s[0]
    }
}

/// An impulse: a torque on a link for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceImpulse {
    /// When (s, the start of its tick).
    pub t_s: f64,
    /// The torque about the joint axis (N·m), as sent.
    pub torque_nm: f64,
    /// Its generalised force on each joint (N·m), what the theory adds to the law's torque
    /// ([`crate::run::impulse_forces`]).
    pub joint_forces_nm: Joints,
}

/// A controller in charge over `[from_s, to_s)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Span {
    /// Start (s).
    pub from_s: f64,
    /// End (s).
    pub to_s: f64,
    /// Name as published on `/active_controller`.
    pub name: String,
    /// The law, when the name is (or maps to) one; `None` → no theory for this span.
    pub law: Option<Law>,
    /// The parameters the theory uses for it (the trace's plant and period).
    pub params: JointsParams,
}

/// A θ(t) record of one or several joints from a bag or a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// What it is (bag path or run description), for titles.
    pub source: String,
    /// The robot's namespace when it comes from a bag of robots in namespaces (`/robot2`);
    /// `None` for the root namespace and in-process runs.
    pub robot: Option<String>,
    /// Joint names, in state order (`[ankle]`, `[hip]`, `[ankle, hip]`).
    pub joints: Vec<String>,
    /// Control period h (s).
    pub period_s: f64,
    /// Samples in time order.
    pub samples: Vec<TraceSample>,
    /// Controllers in charge, in time order.
    pub in_charge: Vec<Span>,
    /// Impulses, in time order.
    pub impulses: Vec<TraceImpulse>,
    /// Whether the impulses were inferred from the trace (no `/impulse`, no flag).
    pub impulses_inferred: bool,
    /// Set when the run diverged (stopped early).
    pub diverged: Option<String>,
    /// Generalised force per joint of 1 N·m on the default link ([`crate::run::impulse_gain`]).
    pub impulse_gain: Joints,
}

impl Trace {
    /// The trace of an in-process run.
    pub fn from_run(run: &RunResult, source: impl Into<String>) -> Trace {
        let h = run.period_s;
        let end = run.samples.last().map_or(0.0, |s| s.t_s);
        let in_charge = run
            .controllers
            .iter()
            .enumerate()
            .map(|(i, c)| Span {
                from_s: c.from_tick as f64 * h,
                to_s: run
                    .controllers
                    .get(i + 1)
                    .map_or(end, |n| n.from_tick as f64 * h),
                name: c.name.clone(),
                law: Some(c.law),
                params: c.params.clone(),
            })
            .filter(|s| s.from_s <= end)
            .collect();
        let n = run.samples.len();
        let gain = run.impulse_gain;
        Trace {
            source: source.into(),
            robot: None,
            joints: run.joint_names.clone(),
            period_s: h,
            samples: run
                .samples
                .iter()
                .enumerate()
                .map(|(i, s)| TraceSample {
                    t_s: s.t_s,
                    position_rad: s.position_rad,
                    velocity_rad_s: s.velocity_rad_s,
                    torque_nm: (i + 1 < n).then_some(s.applied_torque_nm),
                    penetration_m: Some(s.penetration_m),
                })
                .collect(),
            in_charge,
            impulses: run
                .impulses
                .iter()
                .map(|(k, v)| {
                    let mut f = gain;
                    for x in f.as_mut_slice() {
                        *x *= *v;
                    }
                    TraceImpulse {
                        t_s: *k as f64 * h,
                        torque_nm: *v,
                        joint_forces_nm: f,
                    }
                })
                .collect(),
            impulses_inferred: false,
            diverged: run.diverged.as_ref().map(|d| d.reason.clone()),
            impulse_gain: run.impulse_gain,
        }
    }

    /// The tick index of time `t` (`round(t / h)`).
    pub fn tick(&self, t_s: f64) -> i64 {
        (t_s / self.period_s).round() as i64
    }

    /// The span in charge at time `t`.
    pub fn in_charge_at(&self, t_s: f64) -> Option<&Span> {
        let eps = self.period_s * 0.25;
        self.in_charge
            .iter()
            .rev()
            .find(|s| s.from_s <= t_s + eps)
            .or(self.in_charge.first())
    }

    /// Time of the first impulse (or of the first sample).
    pub fn start_s(&self) -> f64 {
        self.impulses
            .first()
            .map(|i| i.t_s)
            .or(self.samples.first().map(|s| s.t_s))
            .unwrap_or(0.0)
    }
}

/// Peak, settle time and stability of a trace.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Metrics {
    /// Largest |θ| at or after the first impulse (rad).
    pub peak_abs_theta_rad: f64,
    /// When (s).
    pub peak_t_s: f64,
    /// Settle time after the first impulse (s), `None` if not settled by the end.
    pub settle_time_s: Option<f64>,
    /// |θ| at the last sample (rad).
    pub final_abs_theta_rad: f64,
    /// See the module docs.
    pub stable: bool,
    /// Threshold used (rad).
    pub settle_rad: f64,
}

/// Metrics with the settle threshold relative to the peak: `frac × peak |θ|` (the textbook
/// "2 % settling time" for `frac = 0.02`).
pub fn metrics_rel(trace: &Trace, frac: f64) -> Metrics {
    let peak = metrics(trace, f64::INFINITY).peak_abs_theta_rad;
    metrics(trace, (frac * peak).max(1e-12))
}

/// Metrics of the first joint of `trace` with settle threshold `settle_rad`.
pub fn metrics(trace: &Trace, settle_rad: f64) -> Metrics {
    metrics_of(trace, 0, settle_rad)
}

/// Metrics of joint `joint` of `trace` with settle threshold `settle_rad`.
pub fn metrics_of(trace: &Trace, joint: usize, settle_rad: f64) -> Metrics {
    let from = trace.start_s();
    let q = |s: &TraceSample| {
        s.position_rad
            .as_slice()
            .get(joint)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let eps = trace.period_s * 0.25;
    let after: Vec<&TraceSample> = trace
        .samples
        .iter()
        .filter(|s| s.t_s >= from - eps)
        .collect();
    let (mut peak, mut peak_t) = (0.0f64, from);
    for s in &after {
        if q(s).abs() > peak || !q(s).is_finite() {
            peak = q(s).abs();
            peak_t = s.t_s;
        }
    }
    let last = after.last().map_or(0.0, |s| q(s).abs());
    let settle = if last >= settle_rad || !last.is_finite() {
        None
    } else {
        // Earliest index after which everything stays below.
        let mut idx = after.len();
        for (i, s) in after.iter().enumerate().rev() {
            if q(s).abs() >= settle_rad {
                break;
            }
            idx = i;
        }
        after.get(idx).map(|s| (s.t_s - from).max(0.0))
    };
    let end = after.last().map_or(from, |s| s.t_s);
    let tail = 1.0f64.min(0.2 * (end - from));
    let stable = trace.diverged.is_none()
        && !after.is_empty()
        && after
            .iter()
            .filter(|s| s.t_s >= end - tail - eps)
            .all(|s| q(s).abs() < settle_rad);
    Metrics {
        peak_abs_theta_rad: peak,
        peak_t_s: peak_t,
        settle_time_s: settle,
        final_abs_theta_rad: last,
        stable,
        settle_rad,
    }
}

/// ODE − theory over a window.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Deviation {
    /// RMS of θ_ODE − θ_theory (rad).
    pub rms_rad: f64,
    /// Largest |θ_ODE − θ_theory| (rad).
    pub peak_rad: f64,
    /// When (s).
    pub peak_t_s: f64,
    /// Ticks compared.
    pub ticks: usize,
}

/// The theory prediction over one window of a trace.
#[derive(Debug, Clone, PartialEq)]
pub struct Overlay {
    /// Name of the controller in charge.
    pub name: String,
    /// Its law.
    pub law: Law,
    /// Window start (the impulse), s.
    pub from_s: f64,
    /// Window end, s.
    pub to_s: f64,
    /// End of the compared part (theory |θ| ≤ [`LINEAR_LIMIT_RAD`]), s.
    pub compared_to_s: f64,
    /// The impulse (N·m, held one tick).
    pub impulse_nm: f64,
    /// Measured q̇ per joint at the window start (the prediction assumes 0), rad/s.
    pub omega0_rad_s: Joints,
    /// The prediction (ticks from the window start).
    pub prediction: JointsPrediction,
    /// Per joint, `(t_s, θ_theory)` over the window, absolute time.
    pub points: Vec<Vec<(f64, f64)>>,
    /// Per joint, ODE − theory over the window.
    pub deviation: Vec<Deviation>,
}

/// Compare the first joint of `trace` against `theory` points `(t, θ)` tick by tick (matching
/// `round(t/h)`), only over `[from_s, to_s]`.
pub fn deviation(trace: &Trace, theory: &[(f64, f64)], from_s: f64, to_s: f64) -> Deviation {
    deviation_of(trace, 0, theory, from_s, to_s)
}

/// [`deviation`] of joint `joint`.
pub fn deviation_of(
    trace: &Trace,
    joint: usize,
    theory: &[(f64, f64)],
    from_s: f64,
    to_s: f64,
) -> Deviation {
    let base = trace.samples.first().map_or(0, |s| trace.tick(s.t_s));
    let mut by_tick: Vec<Option<f64>> = Vec::new();
    for s in &trace.samples {
        let k = (trace.tick(s.t_s) - base).max(0) as usize;
        if k >= by_tick.len() {
            by_tick.resize(k + 1, None);
        }
        by_tick[k] = s.position_rad.as_slice().get(joint).copied();
    }
    let eps = trace.period_s * 0.25;
    let (mut sum, mut n, mut peak, mut peak_t) = (0.0, 0usize, 0.0f64, from_s);
    for &(t, th) in theory {
        if t < from_s - eps || t > to_s + eps {
            continue;
        }
        let k = trace.tick(t) - base;
        let Some(Some(ode)) = (k >= 0).then(|| by_tick.get(k as usize).copied().flatten()) else {
            continue;
        };
        let d = ode - th;
        sum += d * d;
        n += 1;
        if d.abs() > peak {
            peak = d.abs();
            peak_t = t;
        }
    }
    Deviation {
        rms_rad: if n > 0 { (sum / n as f64).sqrt() } else { 0.0 },
        peak_rad: peak,
        peak_t_s: peak_t,
        ticks: n,
    }
}

/// The theory overlays of `trace` (see the module docs). Returns the overlays and notes about
/// windows without theory (unknown law, prediction failure).
pub fn overlays(trace: &Trace) -> (Vec<Overlay>, Vec<String>) {
    let mut out = Vec::new();
    let mut notes = Vec::new();
    let Some(last) = trace.samples.last() else {
        return (out, notes);
    };
    let end = last.t_s;
    let h = trace.period_s;
    let eps = h * 0.25;
    let nj = trace.joints.len();
    let mut starts: Vec<TraceImpulse> = trace.impulses.clone();
    if starts.is_empty() {
        if let (Some(first), Ok(zero)) = (trace.samples.first(), Joints::filled(nj, 0.0)) {
            starts.push(TraceImpulse {
                t_s: first.t_s,
                torque_nm: 0.0,
                joint_forces_nm: zero,
            });
        }
    }
    for (i, imp) in starts.iter().enumerate() {
        let t0 = imp.t_s;
        if t0 > end + eps {
            continue;
        }
        let next_imp = starts.get(i + 1).map_or(end, |n| n.t_s);
        let next_switch = trace
            .in_charge
            .iter()
            .map(|s| s.from_s)
            .find(|&f| f > t0 + eps)
            .unwrap_or(end);
        let to = next_imp.min(next_switch).min(end);
        let Some(span) = trace.in_charge_at(t0) else {
            notes.push(format!("no controller known at t = {t0:.3} s: no theory"));
            continue;
        };
        let Some(law) = span.law else {
            notes.push(format!(
                "controller '{}' at t = {t0:.3} s is not a known law: no theory (use --law-of {}=LAW)",
                span.name, span.name
            ));
            continue;
        };
        let k0 = trace.tick(t0);
        let at = trace.samples.iter().find(|s| trace.tick(s.t_s) == k0);
        let (theta0, omega0) = match at {
            Some(s) => (s.position_rad, s.velocity_rad_s),
            None => match Joints::filled(nj, 0.0) {
                Ok(z) => (z, z),
                Err(e) => {
                    notes.push(format!("no theory from t = {t0:.3} s: {e}"));
                    continue;
                }
            },
        };
        let params = JointsParams {
            period_s: h,
            ..span.params.clone()
        };
        let spec = JointsPredictionSpec {
            law,
            params,
            impulse_nm: imp.joint_forces_nm,
            seconds: (to - t0).max(0.0),
            delay_ticks: 0,
            theta0_rad: theta0,
        };
        match predict_joints(&spec) {
            Ok(prediction) => {
                let points: Vec<Vec<(f64, f64)>> = (0..prediction.joints)
                    .map(|j| {
                        prediction
                            .samples
                            .iter()
                            .map(|s| (k0 as f64 * h + s.t_s, s.position_rad[j]))
                            .collect()
                    })
                    .collect();
                let compared_to = prediction
                    .samples
                    .iter()
                    .find(|s| {
                        s.position_rad
                            .as_slice()
                            .iter()
                            .any(|q| q.abs() > LINEAR_LIMIT_RAD)
                    })
                    .map_or(to, |s| (k0 as f64 * h + s.t_s - h).max(t0));
                let deviation = points
                    .iter()
                    .enumerate()
                    .map(|(j, p)| deviation_of(trace, j, p, t0, compared_to.min(to)))
                    .collect();
                out.push(Overlay {
                    name: span.name.clone(),
                    law,
                    from_s: t0,
                    to_s: to,
                    compared_to_s: compared_to.min(to),
                    impulse_nm: imp.torque_nm,
                    omega0_rad_s: omega0,
                    prediction,
                    points,
                    deviation,
                });
            }
            Err(e) => notes.push(format!(
                "theory for '{}' from t = {t0:.3} s failed: {e}",
                span.name
            )),
        }
    }
    for sp in &trace.in_charge {
        let covered = starts.iter().any(|i| (i.t_s - sp.from_s).abs() < eps);
        let after_first = starts.first().is_some_and(|f| sp.from_s > f.t_s + eps);
        if after_first && !covered && sp.from_s < end - eps {
            notes.push(format!(
                "no theory from the switch to '{}' at t = {:.3} s (a prediction starts at an impulse, from rest)",
                sp.name, sp.from_s
            ));
        }
    }
    (out, notes)
}

/// Combined deviation of the first joint over all overlays (RMS over all compared ticks,
/// overall peak).
pub fn total_deviation(overlays: &[Overlay]) -> Deviation {
    total_deviation_of(overlays, 0)
}

/// [`total_deviation`] of joint `joint`.
pub fn total_deviation_of(overlays: &[Overlay], joint: usize) -> Deviation {
    let mut d = Deviation::default();
    let mut sum = 0.0;
    for od in overlays.iter().filter_map(|o| o.deviation.get(joint)) {
        sum += od.rms_rad.powi(2) * od.ticks as f64;
        d.ticks += od.ticks;
        if od.peak_rad > d.peak_rad {
            d.peak_rad = od.peak_rad;
            d.peak_t_s = od.peak_t_s;
        }
    }
    if d.ticks > 0 {
        d.rms_rad = (sum / d.ticks as f64).sqrt();
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(theta: &[f64]) -> Trace {
        Trace {
            source: "t".into(),
            robot: None,
            joints: vec!["ankle".into()],
            period_s: 0.1,
            samples: theta
                .iter()
                .enumerate()
                .map(|(i, &th)| TraceSample::one(i as f64 * 0.1, th))
                .collect(),
            in_charge: vec![],
            impulses: vec![TraceImpulse {
                t_s: 0.0,
                torque_nm: 1.0,
                joint_forces_nm: Joints::one(1.0),
            }],
            impulses_inferred: false,
            diverged: None,
            impulse_gain: Joints::one(1.0),
        }
    }

    #[test]
    fn settle_and_peak() {
        let mut th = vec![0.0, 0.05, 0.2, -0.1, 0.02, 0.005];
        th.extend(std::iter::repeat_n(0.001, 20));
        let m = metrics(&trace(&th), SETTLE_RAD);
        assert_eq!(m.peak_abs_theta_rad, 0.2);
        assert!((m.peak_t_s - 0.2).abs() < 1e-12);
        assert!((m.settle_time_s.unwrap() - 0.5).abs() < 1e-12);
        assert!(m.stable);
        let m = metrics(&trace(&[0.0, 0.1, 0.2, 0.3]), SETTLE_RAD);
        assert_eq!(m.settle_time_s, None);
        assert!(!m.stable);
    }

    #[test]
    fn deviation_matches_by_tick() {
        let t = trace(&[0.0, 1.0, 2.0, 3.0]);
        let th = [(0.0, 0.0), (0.1, 1.0), (0.2, 1.0), (0.3, 3.0)];
        let d = deviation(&t, &th, 0.0, 0.3);
        assert_eq!(d.ticks, 4);
        assert!((d.peak_rad - 1.0).abs() < 1e-12);
        assert!((d.rms_rad - 0.5).abs() < 1e-12);
        assert!((d.peak_t_s - 0.2).abs() < 1e-12);
    }
}
