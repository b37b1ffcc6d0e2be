//! The N-joint linearised mechanical plant, its continuous model and its discretisation.
//!
//! # Model
//! About an equilibrium, an N-joint mechanism with joint angles `q` (rad) and joint torques `τ`
//! (N·m) linearises to
//!
//! `M q̈ = G q − D q̇ + τ`,
//!
//! with `M` the (symmetric positive definite) mass matrix, `G` the gravity stiffness (N·m/rad;
//! positive entries push `q` away from the equilibrium, as for an inverted pendulum) and `D ≥ 0` an
//! optional viscous damping (N·m·s/rad). With `x = [q, q̇]` and `u = τ`:
//!
//! `A = [[0, I], [M⁻¹G, −M⁻¹D]]`, `B = [[0], [M⁻¹]]` (`2N × 2N` and `2N × N`).
//!
//! The plant is stored in that acceleration form (`M⁻¹G`, `−M⁻¹D`, `M⁻¹`) so that the one-joint
//! plants of [`crate::model::Plant`], whose models are written directly as `θ̈ = (g/l)θ + u/(ml²)`
//! or `θ̈ = b·u` (`b` of either sign), are the `N = 1` case of the same code with exactly today's
//! numbers. [`Mechanical::from_mass`] builds it from `M`, `G`, `D`.
//!
//! # Discretisation
//! [`Mechanical::discretise`] gives the per-tick map `x[n+1] = A_d x[n] + B_d u[n]` of the
//! [`DesignModel`]: the zero-order hold ([`crate::model::zoh`]) or ODE's integrator
//! ([`crate::model::semi_implicit_euler`]).

use nalgebra::DMatrix;

use crate::joints::MAX_JOINTS;
use crate::model::{semi_implicit_euler, zoh, DesignModel, ModelError};

/// An N-joint linear mechanical plant in acceleration form (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Mechanical {
    /// The plant's name in logs and `theory` output (e.g. `ankle`, `leg`).
    pub name: String,
    /// `M⁻¹G` (N×N, 1/s²).
    pub stiffness: DMatrix<f64>,
    /// `−M⁻¹D` (N×N, 1/s).
    pub damping: DMatrix<f64>,
    /// `M⁻¹` (N×N, rad/(s²·N·m)).
    pub input: DMatrix<f64>,
}

/// A continuous model `ẋ = A x + B u` of any size.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearContinuous {
    /// System matrix (`n × n`).
    pub a: DMatrix<f64>,
    /// Input matrix (`n × m`).
    pub b: DMatrix<f64>,
}

/// A discrete model `x[n+1] = A_d x[n] + B_d u[n]` of any size.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearDiscrete {
    /// Discrete system matrix (`n × n`).
    pub a: DMatrix<f64>,
    /// Discrete input matrix (`n × m`).
    pub b: DMatrix<f64>,
    /// Sample period (s).
    pub period_s: f64,
    /// Which per-tick map this is.
    pub design_model: DesignModel,
    /// Integrator steps per period ([`DesignModel::Ode`]; 1 for the ZOH).
    pub substeps: u32,
}

fn invalid(field: &'static str, reason: String) -> ModelError {
    ModelError::InvalidParameter { field, reason }
}

fn check_square(m: &DMatrix<f64>, n: usize, what: &str) -> Result<(), ModelError> {
    if m.shape() != (n, n) {
        return Err(ModelError::Dimension(format!(
            "{what} must be {n}x{n}, got {}x{}",
            m.nrows(),
            m.ncols()
        )));
    }
    Ok(())
}

impl Mechanical {
    /// A plant given directly in acceleration form; checked by [`Mechanical::validate`].
    pub fn from_accel(
        name: impl Into<String>,
        stiffness: DMatrix<f64>,
        damping: DMatrix<f64>,
        input: DMatrix<f64>,
    ) -> Result<Self, ModelError> {
        let p = Self {
            name: name.into(),
            stiffness,
            damping,
            input,
        };
        p.validate()?;
        Ok(p)
    }

    /// The plant `M q̈ = G q − D q̇ + τ`: `M` symmetric positive definite, `D` (zero when `None`)
    /// symmetric positive semi-definite, all `N × N`.
    pub fn from_mass(
        name: impl Into<String>,
        mass: &DMatrix<f64>,
        gravity_stiffness: &DMatrix<f64>,
        damping: Option<&DMatrix<f64>>,
    ) -> Result<Self, ModelError> {
        let n = mass.nrows();
        check_joint_count(n)?;
        check_square(mass, n, "M")?;
        check_square(gravity_stiffness, n, "G")?;
        let zero = DMatrix::zeros(n, n);
        let d = damping.unwrap_or(&zero);
        check_square(d, n, "D")?;
        for (m, f) in [
            (mass, "mass"),
            (gravity_stiffness, "gravity_stiffness"),
            (d, "damping"),
        ] {
            if !m.iter().all(|x| x.is_finite()) {
                return Err(invalid(f, "has NaN or infinite entries".into()));
            }
        }
        let sym_tol = |m: &DMatrix<f64>| 1e-12 * m.amax().max(1.0);
        if (mass - mass.transpose()).amax() > sym_tol(mass) {
            return Err(invalid("mass", "must be symmetric".into()));
        }
        if (d - d.transpose()).amax() > sym_tol(d) {
            return Err(invalid("damping", "must be symmetric".into()));
        }
        let chol = mass
            .clone()
            .cholesky()
            .ok_or_else(|| invalid("mass", "must be positive definite".into()))?;
        if n > 0 {
            let min_d = d
                .clone()
                .symmetric_eigenvalues()
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            if min_d < -sym_tol(d) {
                return Err(invalid(
                    "damping",
                    format!("must be positive semi-definite (min eigenvalue {min_d:e})"),
                ));
            }
        }
        let input = chol.inverse();
        let stiffness = chol.solve(gravity_stiffness);
        let damping = -chol.solve(d);
        Self::from_accel(name, stiffness, damping, input)
    }

    /// Number of joints `N`.
    pub fn joints(&self) -> usize {
        self.input.nrows()
    }

    /// Shapes `N × N` with `1 ≤ N ≤ MAX_JOINTS`, finite entries, invertible `M⁻¹`.
    pub fn validate(&self) -> Result<(), ModelError> {
        let n = self.input.nrows();
        check_joint_count(n)?;
        check_square(&self.input, n, "M⁻¹")?;
        check_square(&self.stiffness, n, "M⁻¹G")?;
        check_square(&self.damping, n, "M⁻¹D")?;
        for (m, f) in [
            (&self.stiffness, "stiffness"),
            (&self.damping, "damping"),
            (&self.input, "input"),
        ] {
            if !m.iter().all(|x| x.is_finite()) {
                return Err(invalid(f, "has NaN or infinite entries".into()));
            }
        }
        if self.input.clone().lu().determinant() == 0.0 {
            return Err(invalid(
                "input",
                "M⁻¹ must be invertible (every joint actuated)".into(),
            ));
        }
        Ok(())
    }

    /// `A = [[0, I], [M⁻¹G, −M⁻¹D]]`, `B = [[0], [M⁻¹]]`.
    pub fn continuous(&self) -> LinearContinuous {
        let n = self.joints();
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n))
            .copy_from(&DMatrix::identity(n, n));
        a.view_mut((n, 0), (n, n)).copy_from(&self.stiffness);
        a.view_mut((n, n), (n, n)).copy_from(&self.damping);
        let mut b = DMatrix::zeros(2 * n, n);
        b.view_mut((n, 0), (n, n)).copy_from(&self.input);
        LinearContinuous { a, b }
    }

    /// The per-tick map of `design_model` at `period_s` (`substeps` integrator steps per period
    /// for [`DesignModel::Ode`], ignored by the ZOH).
    pub fn discretise(
        &self,
        period_s: f64,
        design_model: DesignModel,
        substeps: u32,
    ) -> Result<LinearDiscrete, ModelError> {
        self.validate()?;
        let c = self.continuous();
        let (a, b, substeps) = match design_model {
            DesignModel::Zoh => {
                let (a, b) = zoh(&c.a, &c.b, period_s)?;
                (a, b, 1)
            }
            DesignModel::Ode => {
                let (a, b) = semi_implicit_euler(&c.a, &c.b, period_s, substeps)?;
                (a, b, substeps)
            }
        };
        Ok(LinearDiscrete {
            a,
            b,
            period_s,
            design_model,
            substeps,
        })
    }
}

fn check_joint_count(n: usize) -> Result<(), ModelError> {
    if !(1..=MAX_JOINTS).contains(&n) {
        return Err(ModelError::Dimension(format!(
            "a plant has 1..={MAX_JOINTS} joints, got {n}"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(r: usize, c: usize, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(r, c, v)
    }

    /// A two-link plant with plausible leg numbers (M SPD, G with gravity coupling).
    pub(crate) fn two_link() -> Mechanical {
        Mechanical::from_mass(
            "two_link",
            &m(2, 2, &[3.2, 1.1, 1.1, 0.6]),
            &m(2, 2, &[25.0, 6.0, 6.0, 6.0]),
            None,
        )
        .unwrap()
    }

    #[test]
    fn continuous_structure_from_mass() {
        let p = two_link();
        let c = p.continuous();
        let mass = m(2, 2, &[3.2, 1.1, 1.1, 0.6]);
        // M · (lower block of B) = I, M · (M⁻¹G) = G.
        let lower_b = c.b.view((2, 0), (2, 2)).into_owned();
        assert!((&mass * lower_b - DMatrix::<f64>::identity(2, 2)).amax() < 1e-14);
        let lower_a = c.a.view((2, 0), (2, 2)).into_owned();
        assert!((&mass * lower_a - m(2, 2, &[25.0, 6.0, 6.0, 6.0])).amax() < 1e-13);
        assert_eq!(c.a.view((0, 2), (2, 2)), DMatrix::<f64>::identity(2, 2));
        assert_eq!(c.a.view((0, 0), (2, 2)), DMatrix::<f64>::zeros(2, 2));
        assert_eq!(c.b.view((0, 0), (2, 2)), DMatrix::<f64>::zeros(2, 2));
        assert_eq!(p.damping, DMatrix::<f64>::zeros(2, 2));
    }

    #[test]
    fn damping_enters_the_velocity_block() {
        let d = m(2, 2, &[0.5, 0.0, 0.0, 0.2]);
        let mass = m(2, 2, &[2.0, 0.0, 0.0, 1.0]);
        let p = Mechanical::from_mass("damped", &mass, &DMatrix::zeros(2, 2), Some(&d)).unwrap();
        let c = p.continuous();
        assert!((c.a[(2, 2)] + 0.25).abs() < 1e-15 && (c.a[(3, 3)] + 0.2).abs() < 1e-15);
    }

    #[test]
    fn bad_plants_are_refused() {
        let g = DMatrix::zeros(2, 2);
        let not_spd = m(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(matches!(
            Mechanical::from_mass("x", &not_spd, &g, None),
            Err(ModelError::InvalidParameter { field: "mass", .. })
        ));
        let asym = m(2, 2, &[1.0, 0.1, 0.0, 1.0]);
        assert!(Mechanical::from_mass("x", &asym, &g, None).is_err());
        let mut nan = DMatrix::identity(2, 2);
        nan[(0, 0)] = f64::NAN;
        assert!(Mechanical::from_mass("x", &nan, &g, None).is_err());
        assert!(matches!(
            Mechanical::from_mass("x", &DMatrix::identity(2, 2), &DMatrix::zeros(3, 3), None),
            Err(ModelError::Dimension(_))
        ));
        let neg_d = m(2, 2, &[-1.0, 0.0, 0.0, 1.0]);
        assert!(Mechanical::from_mass("x", &DMatrix::identity(2, 2), &g, Some(&neg_d)).is_err());
        let big = DMatrix::identity(MAX_JOINTS + 1, MAX_JOINTS + 1);
        assert!(Mechanical::from_mass("x", &big, &big, None).is_err());
        let unactuated = Mechanical {
            name: "x".into(),
            stiffness: g.clone(),
            damping: g.clone(),
            input: m(2, 2, &[1.0, 0.0, 0.0, 0.0]),
        };
        assert!(unactuated.validate().is_err());
    }
}
