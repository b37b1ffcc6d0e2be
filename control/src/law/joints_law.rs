//! The laws for N joints: their parameters ([`JointsParams`]), the LQR design and the three
//! controllers (state feedback for `lqr` / `gains`, the joint-motor `servo`, `open_loop`).
//! Conventions are those of [`crate::law`].

use nalgebra::DMatrix;

use super::{invalid, ControlError, Controller, Law, PAPER_K};
use crate::joints::{Joints, JointsCommand, JointsState};
use crate::lqr::{dlqr, Lqr};
use crate::mechanical::Mechanical;
use crate::model::{DesignModel, DEFAULT_PERIOD_S, MAX_DESIGN_SUBSTEPS};

/// Parameters of every law for an N-joint plant (each law reads the ones it needs). Matrices
/// are allocated here, at configuration time; the laws only read them per tick.
#[derive(Debug, Clone, PartialEq)]
pub struct JointsParams {
    /// The linearised plant (lqr design; theory).
    pub plant: Mechanical,
    /// Control period h (s).
    pub period_s: f64,
    /// The per-tick map `lqr` designs on.
    pub design_model: DesignModel,
    /// Semi-implicit Euler steps per period of the `ode` design model.
    pub design_substeps: u32,
    /// LQR state weight Q (`2N × 2N`, symmetric ≥ 0).
    pub q: DMatrix<f64>,
    /// LQR input weight R (`N × N`, symmetric > 0).
    pub r: DMatrix<f64>,
    /// Fixed gain K of the `gains` law (`N × 2N`).
    pub k: DMatrix<f64>,
    /// Servo gain s per joint (1/s).
    pub s_per_s: Joints,
    /// Servo motor max torque per joint (N·m, > 0).
    pub servo_max_torque_nm: Joints,
    /// Target angle per joint (rad).
    pub target_rad: Joints,
    /// Optional symmetric torque limit per joint (N·m, > 0) for the torque laws.
    pub torque_limit_nm: Option<Joints>,
    /// Accept a servo gain outside the stable range `0 < s·h < 2`.
    pub allow_unstable: bool,
}

impl JointsParams {
    /// The defaults of [`super::LawParams`] for `plant`'s N joints: `Q = diag(1…1, 0…0)` (the
    /// angles), `R = I`, `K` the paper's `[320, 25]` for one joint and zero otherwise (a fixed gain
    /// for several joints has to be chosen), `s = 10 /s`, 20 N·m, target 0, no limit.
    pub fn defaults_for(plant: Mechanical) -> Self {
        let n = plant.joints().max(1);
        let mut q = DMatrix::zeros(2 * n, 2 * n);
        for i in 0..n {
            q[(i, i)] = 1.0;
        }
        let k = if n == 1 {
            DMatrix::from_row_slice(1, 2, &PAPER_K)
        } else {
            DMatrix::zeros(n, 2 * n)
        };
        let each = |x: f64| Joints::filled(n, x).unwrap_or(Joints::one(x));
        Self {
            plant,
            period_s: DEFAULT_PERIOD_S,
            design_model: DesignModel::Zoh,
            design_substeps: 1,
            q,
            r: DMatrix::identity(n, n),
            k,
            s_per_s: each(10.0),
            servo_max_torque_nm: each(20.0),
            target_rad: each(0.0),
            torque_limit_nm: None,
            allow_unstable: false,
        }
    }

    /// Number of joints (of the plant).
    pub fn joints(&self) -> usize {
        self.plant.joints()
    }

    /// Validate every field (shapes and finiteness of all, ranges of the ones `law` uses).
    pub fn validate(&self, law: Law) -> Result<(), ControlError> {
        self.plant.validate()?;
        let n = self.joints();
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            return Err(invalid(
                "period_s",
                format!("must be finite and > 0, got {}", self.period_s),
            ));
        }
        let shape = |field: &'static str, m: &DMatrix<f64>, rows: usize, cols: usize| {
            if m.shape() != (rows, cols) {
                return Err(invalid(
                    field,
                    format!(
                        "must be {rows}x{cols} for {n} joints, got {}x{}",
                        m.nrows(),
                        m.ncols()
                    ),
                ));
            }
            match m.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                Some((i, v)) => Err(invalid(field, format!("entry {i} is {v}"))),
                None => Ok(()),
            }
        };
        shape("q", &self.q, 2 * n, 2 * n)?;
        shape("r", &self.r, n, n)?;
        shape("k", &self.k, n, 2 * n)?;
        let per_joint = |field: &'static str, j: &Joints| {
            if j.len() != n {
                return Err(invalid(
                    field,
                    format!("needs {n} values (one per joint), got {}", j.len()),
                ));
            }
            match j.as_slice().iter().find(|v| !v.is_finite()) {
                Some(v) => Err(invalid(field, format!("must be finite, got {v}"))),
                None => Ok(()),
            }
        };
        per_joint("s_per_s", &self.s_per_s)?;
        per_joint("servo_max_torque_nm", &self.servo_max_torque_nm)?;
        per_joint("target_rad", &self.target_rad)?;
        if let Some(l) = &self.torque_limit_nm {
            per_joint("torque_limit_nm", l)?;
            if let Some(v) = l.as_slice().iter().find(|v| **v <= 0.0) {
                return Err(invalid(
                    "torque_limit_nm",
                    format!("must be finite and > 0 when set, got {v}"),
                ));
            }
        }
        if !(1..=MAX_DESIGN_SUBSTEPS).contains(&self.design_substeps) {
            return Err(invalid(
                "design_substeps",
                format!(
                    "must be in 1..={MAX_DESIGN_SUBSTEPS}, got {}",
                    self.design_substeps
                ),
            ));
        }
        match law {
            Law::Lqr => {
                let sym_tol = |m: &DMatrix<f64>| 1e-12 * m.amax().max(1.0);
                if (&self.r - self.r.transpose()).amax() > sym_tol(&self.r) {
                    return Err(invalid("r", "must be symmetric"));
                }
                let min_r = min_eigenvalue(&self.r);
                if min_r <= 0.0 {
                    return Err(invalid(
                        "r",
                        format!("must be > 0 (positive definite), got min eigenvalue {min_r}"),
                    ));
                }
                if (&self.q - self.q.transpose()).amax() > sym_tol(&self.q) {
                    return Err(invalid("q", "must be symmetric"));
                }
                if min_eigenvalue(&self.q) < -sym_tol(&self.q) {
                    return Err(invalid("q", "must be positive semi-definite"));
                }
            }
            Law::Servo => {
                if let Some(v) = self
                    .servo_max_torque_nm
                    .as_slice()
                    .iter()
                    .find(|v| **v <= 0.0)
                {
                    return Err(invalid(
                        "servo_max_torque_nm",
                        format!("must be > 0, got {v}"),
                    ));
                }
                for &s in self.s_per_s.as_slice() {
                    let product = s * self.period_s;
                    let stable = product > 0.0 && product < 2.0;
                    if !(self.allow_unstable || stable) {
                        return Err(ControlError::UnstableServo {
                            s_per_s: s,
                            period_s: self.period_s,
                            product,
                        });
                    }
                }
            }
            Law::Gains | Law::OpenLoop => {}
        }
        Ok(())
    }
}

fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    let sym = (m + m.transpose()) * 0.5;
    sym.symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}

/// LQR gain for `params`: `dlqr` of the design-model map (`A_d`, `B_d`) with Q and R; `K` is
/// `N × 2N`.
pub fn lqr_gain_joints(params: &JointsParams) -> Result<Lqr, ControlError> {
    params.validate(Law::Lqr)?;
    let d =
        params
            .plant
            .discretise(params.period_s, params.design_model, params.design_substeps)?;
    Ok(dlqr(&d.a, &d.b, &params.q, &params.r, None)?)
}

#[inline]
fn check_state(state: &JointsState, joints: usize) -> Result<(), ControlError> {
    state.position_rad.expect_len(joints)?;
    state.velocity_rad_s.expect_len(joints)?;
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

/// A per-joint value for logs: the bare number for one joint, `[a, b, …]` for several.
fn joints_text(j: &Joints) -> String {
    match j.as_slice() {
        [x] => format!("{x}"),
        xs => format!(
            "[{}]",
            xs.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `K` for logs with 9 decimals: `[k1, k2]` for one joint, a list of rows for several.
fn gain_text(k: &DMatrix<f64>) -> String {
    let row = |i: usize| {
        let v: Vec<String> = (0..k.ncols())
            .map(|j| format!("{:.9}", k[(i, j)]))
            .collect();
        format!("[{}]", v.join(", "))
    };
    if k.nrows() == 1 {
        row(0)
    } else {
        let rows: Vec<String> = (0..k.nrows()).map(row).collect();
        format!("[{}]", rows.join(", "))
    }
}

/// `lqr` and `gains`: `u = −K·(x − [target, 0])`, optionally clamped per joint.
#[derive(Debug, Clone)]
pub struct StateFeedback {
    law: Law,
    params: JointsParams,
    k: DMatrix<f64>,
    poles: Vec<(f64, f64)>,
}

impl StateFeedback {
    fn new(law: Law, params: &JointsParams) -> Self {
        Self {
            law,
            params: params.clone(),
            k: DMatrix::zeros(params.joints(), 2 * params.joints()),
            poles: Vec::new(),
        }
    }
}

impl Controller for StateFeedback {
    fn law(&self) -> Law {
        self.law
    }

    fn configure_joints(&mut self, params: &JointsParams) -> Result<(), ControlError> {
        params.validate(self.law)?;
        let k = match self.law {
            Law::Lqr => lqr_gain_joints(params)?.k,
            _ => params.k.clone(),
        };
        let d = params.plant.discretise(
            params.period_s,
            params.design_model,
            params.design_substeps,
        )?;
        let cl = &d.a - &d.b * &k;
        let poles = crate::lqr::eigenvalues(&cl)
            .into_iter()
            .map(|z| (z.re, z.im))
            .collect();
        self.params = params.clone();
        self.k = k;
        self.poles = poles;
        Ok(())
    }

    /// Stateless: nothing to prepare, so the first command is already bumpless.
    fn activate_joints(&mut self, _state: &JointsState) {}

    #[inline]
    fn update_joints(&mut self, state: &JointsState) -> Result<JointsCommand, ControlError> {
        let n = self.k.nrows();
        check_state(state, n)?;
        let mut e = state.position_rad;
        for (ei, t) in e
            .as_mut_slice()
            .iter_mut()
            .zip(self.params.target_rad.as_slice())
        {
            *ei -= t;
        }
        let v = &state.velocity_rad_s;
        let mut u = e;
        for i in 0..n {
            // Summed in state order (q then q̇), so one joint is exactly −(K₁e + K₂θ̇).
            let mut acc = self.k[(i, 0)] * e[0];
            for j in 1..n {
                acc += self.k[(i, j)] * e[j];
            }
            for j in 0..n {
                acc += self.k[(i, n + j)] * v[j];
            }
            let mut ui = -acc;
            if let Some(l) = &self.params.torque_limit_nm {
                ui = ui.clamp(-l[i], l[i]);
            }
            if !ui.is_finite() {
                return Err(ControlError::NonFiniteCommand);
            }
            u[i] = ui;
        }
        Ok(JointsCommand::Torque { torque_nm: u })
    }

    fn deactivate(&mut self) {}

    fn gain_matrix(&self) -> Option<&DMatrix<f64>> {
        Some(&self.k)
    }

    fn describe(&self) -> Vec<(&'static str, String)> {
        let poles: Vec<String> = self
            .poles
            .iter()
            .map(|(re, im)| format!("{re:.9}{im:+.9}i (|{:.9}|)", re.hypot(*im)))
            .collect();
        vec![
            ("law", self.law.to_string()),
            ("k", gain_text(&self.k)),
            ("target_rad", joints_text(&self.params.target_rad)),
            (
                "torque_limit_nm",
                self.params
                    .torque_limit_nm
                    .as_ref()
                    .map_or("none".to_string(), joints_text),
            ),
            ("period_s", format!("{}", self.params.period_s)),
            ("plant", self.params.plant.name.clone()),
            ("closed_loop_poles", poles.join(", ")),
        ]
    }
}

/// `servo`: an ODE joint motor per joint with `vᵢ = sᵢ·(q_d,ᵢ − qᵢ)`.
#[derive(Debug, Clone)]
pub struct Servo {
    params: JointsParams,
}

impl Controller for Servo {
    fn law(&self) -> Law {
        Law::Servo
    }

    fn configure_joints(&mut self, params: &JointsParams) -> Result<(), ControlError> {
        params.validate(Law::Servo)?;
        self.params = params.clone();
        Ok(())
    }

    #[inline]
    fn update_joints(&mut self, state: &JointsState) -> Result<JointsCommand, ControlError> {
        let p = &self.params;
        check_state(state, p.target_rad.len())?;
        let mut v = state.position_rad;
        for (i, vi) in v.as_mut_slice().iter_mut().enumerate() {
            *vi = p.s_per_s[i] * (p.target_rad[i] - *vi);
        }
        if !v.is_finite() {
            return Err(ControlError::NonFiniteCommand);
        }
        Ok(JointsCommand::Motor {
            velocity_rad_s: v,
            max_torque_nm: p.servo_max_torque_nm,
        })
    }

    fn describe(&self) -> Vec<(&'static str, String)> {
        let p = &self.params;
        let mut sh = p.s_per_s;
        let mut pole = p.s_per_s;
        for i in 0..sh.len() {
            sh[i] = p.s_per_s[i] * p.period_s;
            pole[i] = 1.0 - sh[i];
        }
        vec![
            ("law", "servo".to_string()),
            ("s_per_s", joints_text(&p.s_per_s)),
            ("s_times_h", joints_text(&sh)),
            ("pole", joints_text(&pole)),
            ("max_torque_nm", joints_text(&p.servo_max_torque_nm)),
            ("target_rad", joints_text(&p.target_rad)),
        ]
    }
}

/// `open_loop`: zero torque on every joint.
#[derive(Debug, Clone)]
pub struct OpenLoop {
    joints: usize,
}

impl Controller for OpenLoop {
    fn law(&self) -> Law {
        Law::OpenLoop
    }

    fn configure_joints(&mut self, params: &JointsParams) -> Result<(), ControlError> {
        params.validate(Law::OpenLoop)?;
        self.joints = params.joints();
        Ok(())
    }

    #[inline]
    fn update_joints(&mut self, state: &JointsState) -> Result<JointsCommand, ControlError> {
        check_state(state, self.joints)?;
        Ok(JointsCommand::Torque {
            torque_nm: Joints::filled(self.joints, 0.0)?,
        })
    }
}

/// Create and configure the law `law` for N joints with `params` (validated).
pub fn build_joints(law: Law, params: &JointsParams) -> Result<Box<dyn Controller>, ControlError> {
    let mut c: Box<dyn Controller> = match law {
        Law::Lqr | Law::Gains => Box::new(StateFeedback::new(law, params)),
        Law::Servo => Box::new(Servo {
            params: params.clone(),
        }),
        Law::OpenLoop => Box::new(OpenLoop {
            joints: params.joints(),
        }),
    };
    c.configure_joints(params)?;
    Ok(c)
}
