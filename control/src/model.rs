//! Continuous linear models and their zero-order-hold discretisation.
//!
//! # Conventions (used by the whole crate)
//! - State order `x = [θ, θ̇]`: angle in rad, angular velocity in rad/s. Output `y = θ` (`C = [1, 0]`).
//! - Input `u`: torque in N·m about the joint axis; positive `u` accelerates `θ` positively.
//! - Feedback is `u = −K·x` (MATLAB / python-control sign), see [`crate::lqr`] and [`crate::law`].
//! - Time in seconds; the control period `h` (default 1/30 s) is the ZOH sample time.
//!
//! # Models
//! - **ankle** (inverted pendulum linearised about upright, θ = 0 up):
//!   `θ̈ = (g/l)·θ + u/(m·l²)`, i.e. `A = [[0, 1], [g/l, 0]]`, `B = [0, 1/(m l²)]`. With
//!   `m = l = g = 1` this is the paper's normalised `A = [[0, 1], [1, 0]]`, `B = [0, 1]`.
//! - **falling_body** (free-fall leg angle, a double integrator): `θ̈ = b·u`, `A = [[0, 1], [0, 0]]`,
//!   `B = [0, b]`. The paper writes `B = [0, −1]`; here the sign and size of `b` come from the
//!   scenario (`b = 1/I₁ + 1/(I₂ + μd²)` in the simulator), so positive torque gives positive `θ̈`.
//!
//! # Discretisation
//! [`zoh`] computes `exp([[A, B], [0, 0]]·h) = [[A_d, B_d], [0, I]]` with [`crate::expm::expm`]
//! (scaling and squaring, Padé 13). For the ankle at `h = 1/30`:
//! normalised `A_d = [[1.000556, 0.033340], [0.033340, 1.000556]]`, `B_d = [0.000556, 0.033340]`;
//! physical (`m = l = 1`, `g = 9.81`) `A_d = [[1.00545, 0.03339], [0.32759, 1.00545]]`,
//! `B_d = [0.000556, 0.03339]`. The paper prints `B_d = [0.005, 0.033]`: its first entry is wrong,
//! ZOH gives ≈ `h²/2 = 0.000556`.
//!
//! # Design models
//! A law's gain can be designed on either per-tick map ([`DesignModel`]): `zoh` (the default,
//! the exact sampled continuous plant) or `ode`, the map of what the simulator really integrates:
//! `substeps` steps of semi-implicit Euler with `h = period / substeps` ([`semi_implicit_euler`]).
//! For the ankle with one step per tick that map has `B_d = [h²b, hb]` instead of ZOH's
//! `≈ [h²b/2, hb]`.
//!
//! The one-joint plants are the `N = 1` case of [`crate::mechanical::Mechanical`]
//! ([`Plant::mechanical`]); the N-joint conventions are in [`crate::joints`].

use nalgebra::{DMatrix, Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::expm::{expm, ExpmError};
use crate::mechanical::{LinearDiscrete, Mechanical};

/// Largest number of integrator steps per period of the [`DesignModel::Ode`] map (the
/// simulator's own bound on `substeps`).
pub const MAX_DESIGN_SUBSTEPS: u32 = 100_000;

/// Default control period: 30 Hz.
pub const DEFAULT_PERIOD_S: f64 = 1.0 / 30.0;
/// Standard gravity used by the physical ankle.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.81;

/// Errors from model construction and discretisation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A plant or discretisation parameter is out of range.
    #[error("invalid {field}: {reason}")]
    InvalidParameter {
        /// Name of the offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// Matrices of incompatible shapes.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// The matrix exponential failed.
    #[error(transparent)]
    Expm(#[from] ExpmError),
}

/// Which experiment: the paper's two one-joint scenarios or the two-link leg. The names are those
/// of every command line (`--scenario`), params file and parameter (`scenario`) of the stack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum ScenarioKind {
    /// The inverted pendulum on an actuated ankle.
    Ankle,
    /// The free-falling body with an actuated hip.
    FallingBody,
    /// The two-link leg (a double inverted pendulum on the `ankle` and `hip` hinges).
    Leg,
}

impl ScenarioKind {
    /// Every kind, in the order the help texts list them.
    pub const ALL: [ScenarioKind; 3] = [
        ScenarioKind::Ankle,
        ScenarioKind::FallingBody,
        ScenarioKind::Leg,
    ];

    /// The name on the command line and in parameters: `ankle`, `falling_body` or `leg`.
    pub fn name(self) -> &'static str {
        match self {
            ScenarioKind::Ankle => "ankle",
            ScenarioKind::FallingBody => "falling_body",
            ScenarioKind::Leg => crate::leg::PLANT_NAME,
        }
    }

    /// The joints the scenario's sim publishes, in the order of its states and of the laws'
    /// `x = [q, q̇]`: `[ankle]`, `[hip]` or `[ankle, hip]`.
    pub fn joint_names(self) -> &'static [&'static str] {
        match self {
            ScenarioKind::Ankle => &[crate::leg::JOINT_NAMES[0]],
            ScenarioKind::FallingBody => &[crate::leg::JOINT_NAMES[1]],
            ScenarioKind::Leg => &crate::leg::JOINT_NAMES,
        }
    }

    /// Number of joints ([`Self::joint_names`]).
    pub fn joints(self) -> usize {
        self.joint_names().len()
    }
}

impl std::fmt::Display for ScenarioKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A scenario name that is neither `ankle` nor `falling_body`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown scenario '{0}' (ankle | falling_body | leg)")]
pub struct UnknownScenario(pub String);

impl std::str::FromStr for ScenarioKind {
    type Err = UnknownScenario;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ScenarioKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownScenario(s.to_owned()))
    }
}

/// Which per-tick map a gain is designed on (and `theory` predicts with); see the module docs.
/// The names `zoh` / `ode` are those of every command line (`--design-model`) and parameter.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum DesignModel {
    /// Zero-order hold of the continuous plant.
    #[default]
    Zoh,
    /// `substeps` steps of semi-implicit Euler per period, as ODE integrates.
    Ode,
}

impl DesignModel {
    /// Both models, in the order the help texts list them.
    pub const ALL: [DesignModel; 2] = [DesignModel::Zoh, DesignModel::Ode];

    /// The name on the command line and in parameters: `zoh` or `ode`.
    pub fn name(self) -> &'static str {
        match self {
            DesignModel::Zoh => "zoh",
            DesignModel::Ode => "ode",
        }
    }
}

impl std::fmt::Display for DesignModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A design-model name that is neither `zoh` nor `ode`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown design model '{0}' (zoh | ode)")]
pub struct UnknownDesignModel(pub String);

impl std::str::FromStr for DesignModel {
    type Err = UnknownDesignModel;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        DesignModel::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownDesignModel(s.to_owned()))
    }
}

fn default_mass() -> f64 {
    1.0
}
fn default_length() -> f64 {
    1.0
}
fn default_gravity() -> f64 {
    STANDARD_GRAVITY_M_S2
}
fn default_b() -> f64 {
    1.0
}

/// A plant with a 2-state linear model `ẋ = A x + B u`, `x = [θ, θ̇]`, `u` in N·m.
///
/// Serialised with an internal tag: `{"kind": "ankle", "mass_kg": 1, "length_m": 1,
/// "gravity_m_s2": 9.81}` or `{"kind": "falling_body", "b": 2.5}`; missing fields take the
/// physical defaults (`m = l = 1`, `g = 9.81`, `b = 1`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Plant {
    /// Inverted pendulum on an actuated ankle, linearised about upright.
    Ankle {
        /// Point mass (kg).
        #[serde(default = "default_mass")]
        mass_kg: f64,
        /// Pivot-to-mass distance (m).
        #[serde(default = "default_length")]
        length_m: f64,
        /// Gravity (m/s², positive = pulling the mass down).
        #[serde(default = "default_gravity")]
        gravity_m_s2: f64,
    },
    /// Free-falling body: double integrator `θ̈ = b·u` (`b` in rad/s² per N·m).
    FallingBody {
        /// Input gain, rad/(s²·N·m).
        #[serde(default = "default_b")]
        b: f64,
    },
}

impl Default for Plant {
    /// The paper's physical ankle: `m = 1 kg`, `l = 1 m`, `g = 9.81 m/s²`.
    fn default() -> Self {
        Self::ankle_physical()
    }
}

/// A continuous model `ẋ = A x + B u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Continuous {
    /// System matrix.
    pub a: Matrix2<f64>,
    /// Input vector.
    pub b: Vector2<f64>,
}

/// A discrete model `x[n+1] = A_d x[n] + B_d u[n]` at period `period_s` (zero-order hold).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discrete {
    /// Discrete system matrix.
    pub a: Matrix2<f64>,
    /// Discrete input vector.
    pub b: Vector2<f64>,
    /// Sample period (s).
    pub period_s: f64,
}

impl Discrete {
    /// The one-joint (2-state, 1-input) discrete model of `d`.
    fn from_linear(d: &LinearDiscrete) -> Self {
        Discrete {
            a: Matrix2::from_iterator(d.a.iter().copied()),
            b: Vector2::new(d.b[(0, 0)], d.b[(1, 0)]),
            period_s: d.period_s,
        }
    }

    /// `A_d` as a dynamic matrix (for [`crate::lqr::dlqr`]).
    pub fn a_dyn(&self) -> DMatrix<f64> {
        DMatrix::from_iterator(2, 2, self.a.iter().copied())
    }
    /// `B_d` as a 2×1 dynamic matrix.
    pub fn b_dyn(&self) -> DMatrix<f64> {
        DMatrix::from_column_slice(2, 1, self.b.as_slice())
    }
}

impl Plant {
    /// The physical ankle of the paper's experiment (`m = l = 1`, `g = 9.81`).
    pub fn ankle_physical() -> Self {
        Plant::Ankle {
            mass_kg: 1.0,
            length_m: 1.0,
            gravity_m_s2: STANDARD_GRAVITY_M_S2,
        }
    }

    /// The paper's normalised ankle (`m = l = g = 1`): `A = [[0, 1], [1, 0]]`, `B = [0, 1]`.
    pub fn ankle_normalised() -> Self {
        Plant::Ankle {
            mass_kg: 1.0,
            length_m: 1.0,
            gravity_m_s2: 1.0,
        }
    }

    /// The scenario this plant models.
    pub fn kind(&self) -> ScenarioKind {
        match self {
            Plant::Ankle { .. } => ScenarioKind::Ankle,
            Plant::FallingBody { .. } => ScenarioKind::FallingBody,
        }
    }

    /// The default plant of a one-joint scenario: the physical ankle, or `b = 1` for the
    /// falling body; `None` for the leg, whose model is a [`crate::mechanical::Mechanical`]
    /// ([`crate::leg::LegGeometry::law_params`]).
    pub fn default_for(kind: ScenarioKind) -> Option<Self> {
        match kind {
            ScenarioKind::Ankle => Some(Plant::ankle_physical()),
            ScenarioKind::FallingBody => Some(Plant::FallingBody { b: default_b() }),
            ScenarioKind::Leg => None,
        }
    }

    /// Scenario name: `"ankle"` or `"falling_body"`.
    pub fn name(&self) -> &'static str {
        self.kind().name()
    }

    /// Check that every parameter is finite and physically meaningful.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |field: &'static str, reason: &str| {
            Err(ModelError::InvalidParameter {
                field,
                reason: reason.to_string(),
            })
        };
        match *self {
            Plant::Ankle {
                mass_kg,
                length_m,
                gravity_m_s2,
            } => {
                if !(mass_kg.is_finite() && mass_kg > 0.0) {
                    return bad("mass_kg", &format!("must be finite and > 0, got {mass_kg}"));
                }
                if !(length_m.is_finite() && length_m > 0.0) {
                    return bad(
                        "length_m",
                        &format!("must be finite and > 0, got {length_m}"),
                    );
                }
                if !gravity_m_s2.is_finite() {
                    return bad(
                        "gravity_m_s2",
                        &format!("must be finite, got {gravity_m_s2}"),
                    );
                }
            }
            Plant::FallingBody { b } => {
                if !(b.is_finite() && b != 0.0) {
                    return bad("b", &format!("must be finite and non-zero, got {b}"));
                }
            }
        }
        Ok(())
    }

    /// The plant as the `N = 1` case of the mechanical model: `θ̈ = a·θ + b·u` with
    /// `a = g/l, b = 1/(m l²)` (ankle) or `a = 0` (falling body), written directly so that the
    /// numbers are exactly those of the formulas in the module docs.
    pub fn mechanical(&self) -> Mechanical {
        let (a, b) = match *self {
            Plant::Ankle {
                mass_kg,
                length_m,
                gravity_m_s2,
            } => (
                gravity_m_s2 / length_m,
                1.0 / (mass_kg * length_m * length_m),
            ),
            Plant::FallingBody { b } => (0.0, b),
        };
        let one = |x: f64| DMatrix::from_element(1, 1, x);
        Mechanical {
            name: self.name().to_string(),
            stiffness: one(a),
            damping: one(0.0),
            input: one(b),
        }
    }

    /// The continuous model (see the module docs).
    pub fn continuous(&self) -> Continuous {
        let c = self.mechanical().continuous();
        Continuous {
            a: Matrix2::from_iterator(c.a.iter().copied()),
            b: Vector2::new(c.b[(0, 0)], c.b[(1, 0)]),
        }
    }

    /// Zero-order-hold discretisation at `period_s`.
    pub fn discretise(&self, period_s: f64) -> Result<Discrete, ModelError> {
        self.discretise_with(period_s, DesignModel::Zoh, 1)
    }

    /// The per-tick map of `design_model` at `period_s` (`substeps` semi-implicit Euler steps per
    /// period for [`DesignModel::Ode`]).
    pub fn discretise_with(
        &self,
        period_s: f64,
        design_model: DesignModel,
        substeps: u32,
    ) -> Result<Discrete, ModelError> {
        self.validate()?;
        let d = self
            .mechanical()
            .discretise(period_s, design_model, substeps)?;
        Ok(Discrete::from_linear(&d))
    }
}

/// Zero-order-hold discretisation of `ẋ = A x + B u` with sample time `h`:
/// `[[A_d, B_d], [0, I]] = exp([[A, B], [0, 0]]·h)` (Padé 13 scaling and squaring, see
/// [`crate::expm`]). Returns `(A_d, B_d)`.
pub fn zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    h: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), ModelError> {
    if !(h.is_finite() && h > 0.0) {
        return Err(ModelError::InvalidParameter {
            field: "period_s",
            reason: format!("must be finite and > 0, got {h}"),
        });
    }
    let n = a.nrows();
    if a.ncols() != n {
        return Err(ModelError::Dimension(format!(
            "A must be square, got {}x{}",
            a.nrows(),
            a.ncols()
        )));
    }
    if b.nrows() != n {
        return Err(ModelError::Dimension(format!(
            "B must have {n} rows like A, got {}x{}",
            b.nrows(),
            b.ncols()
        )));
    }
    let m = b.ncols();
    let mut big = DMatrix::<f64>::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    big.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = expm(&big)?;
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

/// The per-period map of `substeps` semi-implicit (symplectic) Euler steps of
/// `ẋ = A x + B u`, `x = [q, q̇]` (ODE's integrator, `u` held over the period): with
/// `h = period_s / substeps` each step is `q̇ ← q̇ + h·(A_q q + A_v q̇ + B_v u)`, then
/// `q ← q + h·q̇`, i.e. `Φ = [[I + h²A_q, hI + h²A_v], [hA_q, I + hA_v]]`,
/// `Γ = [[h²B_v], [hB_v]]`. Returns `(A_d, B_d) = (Φⁿ, Σₖ₌₀ⁿ⁻¹ ΦᵏΓ)`.
///
/// `A` must be `2N × 2N` of the mechanical form `[[0, I], [A_q, A_v]]` and `B` `2N × m` with zero
/// upper rows (see [`crate::mechanical`]); anything else is a [`ModelError::Dimension`].
pub fn semi_implicit_euler(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    period_s: f64,
    substeps: u32,
) -> Result<(DMatrix<f64>, DMatrix<f64>), ModelError> {
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(ModelError::InvalidParameter {
            field: "period_s",
            reason: format!("must be finite and > 0, got {period_s}"),
        });
    }
    if !(1..=MAX_DESIGN_SUBSTEPS).contains(&substeps) {
        return Err(ModelError::InvalidParameter {
            field: "substeps",
            reason: format!("must be in 1..={MAX_DESIGN_SUBSTEPS}, got {substeps}"),
        });
    }
    let nx = a.nrows();
    if a.ncols() != nx || !nx.is_multiple_of(2) || nx == 0 || b.nrows() != nx {
        return Err(ModelError::Dimension(format!(
            "semi-implicit Euler needs A 2Nx2N and B 2Nxm, got {}x{} and {}x{}",
            a.nrows(),
            a.ncols(),
            b.nrows(),
            b.ncols()
        )));
    }
    let n = nx / 2;
    let m = b.ncols();
    let mechanical = a.view((0, 0), (n, n)).iter().all(|&x| x == 0.0)
        && a.view((0, n), (n, n)) == DMatrix::<f64>::identity(n, n)
        && b.view((0, 0), (n, m)).iter().all(|&x| x == 0.0);
    if !mechanical {
        return Err(ModelError::Dimension(
            "semi-implicit Euler needs A = [[0, I], [A_q, A_v]] and B = [[0], [B_v]]".into(),
        ));
    }
    let h = period_s / f64::from(substeps);
    let aq = a.view((n, 0), (n, n));
    let av = a.view((n, n), (n, n));
    let bv = b.view((n, 0), (n, m));
    let ident = DMatrix::<f64>::identity(n, n);
    let mut phi = DMatrix::<f64>::zeros(nx, nx);
    phi.view_mut((0, 0), (n, n))
        .copy_from(&(&ident + aq * (h * h)));
    phi.view_mut((0, n), (n, n))
        .copy_from(&(&ident * h + av * (h * h)));
    phi.view_mut((n, 0), (n, n)).copy_from(&(aq * h));
    phi.view_mut((n, n), (n, n)).copy_from(&(&ident + av * h));
    let mut gamma = DMatrix::<f64>::zeros(nx, m);
    gamma.view_mut((0, 0), (n, m)).copy_from(&(bv * (h * h)));
    gamma.view_mut((n, 0), (n, m)).copy_from(&(bv * h));
    let mut ad = DMatrix::<f64>::identity(nx, nx);
    let mut bd = DMatrix::<f64>::zeros(nx, m);
    for _ in 0..substeps {
        bd = &phi * bd + &gamma;
        ad = &phi * ad;
    }
    Ok((ad, bd))
}

#[cfg(test)]
mod tests;
