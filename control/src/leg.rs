//! The two-link leg (a double inverted pendulum): its geometry, written once and used both to
//! build the simulator's ODE bodies and to linearise, and its linearisation about upright.
//!
//! # The leg
//! A lower link stands on the `ankle` hinge, anchored to the static world; an upper link stands
//! on the `hip` hinge at the top of the lower link (`length_m` of the lower link above the
//! ankle). Both hinges turn about +y; at rest both links point straight up (+z), which is an
//! unstable equilibrium under gravity (−z). Each link is a rigid body described by
//! [`LinkGeometry`]: its length `l`, mass `m`, the distance `c` of its centre of mass from its
//! *lower* hinge along the link, and its moment of inertia `I` about its centre of mass around y.
//!
//! # Coordinates and inputs
//! Joint coordinates `q = [q₁, q₂]` (rad): `q₁ = θ_ankle`, the lower link's angle from vertical;
//! `q₂ = θ_hip`, the upper link's angle *relative to the lower link* (so the upper link's
//! absolute angle is `q₁ + q₂`). A positive angle rotates the link about +y, which moves its top
//! towards +x (same sign as the ankle scenario's `θ = atan2(dx, dz)`). Joint torques
//! `τ = [τ_ankle, τ_hip]` (N·m): `τ_ankle` acts on the lower link from the world, `τ_hip` acts on
//! the upper link from the lower one (and `−τ_hip` on the lower link). Their virtual work is
//! `τ_ankle·δq₁ + τ_hip·δq₂`, so they are exactly the generalised forces of `q`. An *external*
//! torque `T` about +y on one link (an impulse) is the generalised force `[T, 0]` on the lower
//! link and `[T, T]` on the upper link (its virtual work is `T·δ(q₁+q₂)`), see
//! [`Link::torque_to_joint_forces`].
//!
//! # Linearisation (Lagrangian)
//! With `x` horizontal and `z` up, the centres of mass are
//! `p₁ = c₁·(sin q₁, cos q₁)` and `p₂ = l₁·(sin q₁, cos q₁) + c₂·(sin(q₁+q₂), cos(q₁+q₂))`.
//! Kinetic energy `T = ½(I₁ + m₁c₁²)q̇₁² + ½m₂|ṗ₂|² + ½I₂(q̇₁+q̇₂)²` with
//! `|ṗ₂|² = l₁²q̇₁² + c₂²(q̇₁+q̇₂)² + 2l₁c₂·cos q₂·q̇₁(q̇₁+q̇₂)` gives `T = ½q̇ᵀM(q)q̇`:
//!
//! ```text
//! M₁₁ = I₁ + m₁c₁² + I₂ + m₂(l₁² + c₂² + 2l₁c₂ cos q₂)
//! M₁₂ = M₂₁ = I₂ + m₂(c₂² + l₁c₂ cos q₂)
//! M₂₂ = I₂ + m₂c₂²
//! ```
//!
//! Potential energy `V = g[(m₁c₁ + m₂l₁)cos q₁ + m₂c₂ cos(q₁+q₂)]`. Lagrange's equations are
//! `M(q)q̈ + C(q, q̇)q̇ + ∂V/∂q = τ`. About `q = q̇ = 0` the Coriolis term is second order,
//! `cos → 1` in `M`, and `−∂V/∂q = g[(m₁c₁ + m₂l₁)sin q₁ + m₂c₂ sin(q₁+q₂), m₂c₂ sin(q₁+q₂)]`
//! linearises to `G·q`, so near upright
//!
//! ```text
//! M q̈ = G q + τ,   G = g·[[m₁c₁ + m₂l₁ + m₂c₂, m₂c₂],
//!                         [m₂c₂,              m₂c₂]]
//! ```
//!
//! `M` (at `q₂ = 0`) is symmetric positive definite and `G` is symmetric positive definite for
//! `g > 0`: both modes are unstable. The state-space form with `x = [q₁, q₂, q̇₁, q̇₂]`,
//! `u = τ` is `A = [[0, I], [M⁻¹G, 0]]`, `B = [[0], [M⁻¹]]` ([`LegLinearisation::continuous_ab`]).
//!
//! At the defaults (`g = 9.81`) `M = [[5.0025, 1.668333], [1.668333, 0.668333]]` kg·m² and
//! `G = [[68.67, 19.62], [19.62, 19.62]]` N·m/rad (see the unit tests).
//!
//! # Control
//! [`LegGeometry::law_params`] is the leg as the control laws' plant with its default `lqr`
//! weights and `gains` gain ([`DEFAULT_GAINS_K`]); see [`design`].

use nalgebra::{DMatrix, Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::model::ModelError;

pub mod design;

pub use design::{DEFAULT_GAINS_K, PLANT_NAME};

/// The joint names, in state order (`q = [θ_ankle, θ_hip]`).
pub const JOINT_NAMES: [&str; 2] = ["ankle", "hip"];

/// One of the leg's two links.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Link {
    /// The link on the ankle hinge.
    Lower,
    /// The link on the hip hinge (the top link; the default target of an impulse).
    #[default]
    Upper,
}

/// A link name that is neither `lower` nor `upper`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown link `{0}` (expected `lower` or `upper`)")]
pub struct UnknownLink(pub String);

impl Link {
    /// Both links, lower first.
    pub const ALL: [Link; 2] = [Link::Lower, Link::Upper];

    /// `"lower"` or `"upper"`.
    pub const fn name(self) -> &'static str {
        match self {
            Link::Lower => "lower",
            Link::Upper => "upper",
        }
    }

    /// The generalised forces `[τ₁, τ₂]` of an external torque `torque_nm` about +y on this
    /// link: `[T, 0]` on the lower link, `[T, T]` on the upper one (module docs).
    pub fn torque_to_joint_forces(self, torque_nm: f64) -> Vector2<f64> {
        match self {
            Link::Lower => Vector2::new(torque_nm, 0.0),
            Link::Upper => Vector2::new(torque_nm, torque_nm),
        }
    }
}

impl std::str::FromStr for Link {
    type Err = UnknownLink;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Link::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| UnknownLink(s.to_owned()))
    }
}

impl std::fmt::Display for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One rigid link. In the simulator it is a box `width_m × width_m × length_m` (long side along
/// the link) whose mass parameters are set from these numbers exactly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkGeometry {
    /// Length `l` from the link's lower hinge to its top (m), > 0.
    pub length_m: f64,
    /// Mass `m` (kg), > 0.
    pub mass_kg: f64,
    /// Side of the square cross-section of the box (m), > 0; enters only the default inertia
    /// and the collision box.
    pub width_m: f64,
    /// Distance `c` of the centre of mass from the link's lower hinge, along the link (m), in
    /// `[0, length_m]`. `None` (the default): the middle, `length_m / 2` (a uniform link).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub com_m: Option<f64>,
    /// Moment of inertia `I` about the centre of mass around y (kg·m²), > 0. `None` (the
    /// default): the uniform box's `m·(l² + w²)/12`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_kgm2: Option<f64>,
}

impl LinkGeometry {
    /// A uniform box link: centre of mass in the middle, inertia `m·(l² + w²)/12`.
    pub fn uniform(length_m: f64, mass_kg: f64, width_m: f64) -> LinkGeometry {
        LinkGeometry {
            length_m,
            mass_kg,
            width_m,
            com_m: None,
            inertia_kgm2: None,
        }
    }

    /// `c`: the given centre of mass, or `length_m / 2`.
    pub fn com_m(&self) -> f64 {
        self.com_m.unwrap_or(self.length_m / 2.0)
    }

    /// `I`: the given inertia about the centre of mass, or the uniform box's
    /// `m·(l² + w²)/12`.
    pub fn inertia_kgm2(&self) -> f64 {
        self.inertia_kgm2.unwrap_or(
            self.mass_kg * (self.length_m * self.length_m + self.width_m * self.width_m) / 12.0,
        )
    }

    fn validate(&self, link: Link) -> Result<(), LegGeometryError> {
        let field = |name: &'static str| LinkField { link, name };
        positive(field("length_m"), self.length_m, MAX_LENGTH_M)?;
        positive(field("mass_kg"), self.mass_kg, MAX_MASS_KG)?;
        positive(field("width_m"), self.width_m, MAX_LENGTH_M)?;
        if let Some(c) = self.com_m {
            finite(field("com_m"), c)?;
            if !(0.0..=self.length_m).contains(&c) {
                return Err(LegGeometryError::ComOutsideLink {
                    link,
                    com_m: c,
                    length_m: self.length_m,
                });
            }
        }
        if let Some(i) = self.inertia_kgm2 {
            positive(field("inertia_kgm2"), i, MAX_INERTIA_KGM2)?;
        }
        Ok(())
    }
}

/// The leg's two links. Defaults: lower link 0.5 m, 4 kg; upper link 0.5 m, 8 kg (the heavier
/// "trunk" on top); both 0.05 m wide, uniform (centre of mass 0.25 m above its lower hinge,
/// inertia about it `m(l² + w²)/12` = 0.0841667 and 0.1683333 kg·m²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LegGeometry {
    /// The link on the ankle (default 0.5 m, 4 kg, 0.05 m wide, uniform).
    pub lower: LinkGeometry,
    /// The link on the hip (default 0.5 m, 8 kg, 0.05 m wide, uniform).
    pub upper: LinkGeometry,
}

impl Default for LegGeometry {
    fn default() -> Self {
        LegGeometry {
            lower: LinkGeometry::uniform(0.5, 4.0, 0.05),
            upper: LinkGeometry::uniform(0.5, 8.0, 0.05),
        }
    }
}

/// Largest accepted link length / width (m).
const MAX_LENGTH_M: f64 = 1e3;
/// Largest accepted link mass (kg).
const MAX_MASS_KG: f64 = 1e6;
/// Largest accepted inertia (kg·m²).
const MAX_INERTIA_KGM2: f64 = 1e9;

/// A field of one link, e.g. `upper.mass_kg`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkField {
    /// Which link.
    pub link: Link,
    /// The field's name in [`LinkGeometry`].
    pub name: &'static str,
}

impl std::fmt::Display for LinkField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.link, self.name)
    }
}

/// Why a [`LegGeometry`] is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LegGeometryError {
    /// NaN or ±∞.
    #[error("leg geometry: `{field}` must be finite, got {value}")]
    NotFinite {
        /// The offending field.
        field: LinkField,
        /// Its value.
        value: f64,
    },
    /// Not in `(0, max]`.
    #[error("leg geometry: `{field}` must be > 0 and <= {max}, got {value}")]
    NotPositive {
        /// The offending field.
        field: LinkField,
        /// Its value.
        value: f64,
        /// The largest accepted value.
        max: f64,
    },
    /// The centre of mass is not on the link.
    #[error("leg geometry: `{link}.com_m` = {com_m} is outside the link [0, {length_m}]")]
    ComOutsideLink {
        /// Which link.
        link: Link,
        /// The given centre of mass distance (m).
        com_m: f64,
        /// The link's length (m).
        length_m: f64,
    },
    /// Gravity is NaN, ∞ or negative.
    #[error("leg linearisation: gravity must be finite and >= 0, got {0} m/s²")]
    Gravity(f64),
    /// The linearisation was refused as a control plant ([`crate::mechanical::Mechanical`]).
    #[error(transparent)]
    Model(#[from] ModelError),
}

fn finite(field: LinkField, value: f64) -> Result<(), LegGeometryError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(LegGeometryError::NotFinite { field, value })
    }
}

fn positive(field: LinkField, value: f64, max: f64) -> Result<(), LegGeometryError> {
    finite(field, value)?;
    if value > 0.0 && value <= max {
        Ok(())
    } else {
        Err(LegGeometryError::NotPositive { field, value, max })
    }
}

/// `M q̈ = G q + τ`: the leg linearised about upright (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegLinearisation {
    /// Mass matrix `M` at `q₂ = 0` (kg·m²), symmetric positive definite.
    pub mass_matrix: Matrix2<f64>,
    /// Gravity stiffness `G` (N·m/rad), symmetric.
    pub gravity_stiffness: Matrix2<f64>,
}

impl LegGeometry {
    /// The link `link`.
    pub fn link(&self, link: Link) -> &LinkGeometry {
        match link {
            Link::Lower => &self.lower,
            Link::Upper => &self.upper,
        }
    }

    /// Check every field: finite, lengths / masses / widths / inertias > 0 (and not absurd),
    /// centres of mass on their link. The error names the first offending field.
    pub fn validate(&self) -> Result<(), LegGeometryError> {
        for link in Link::ALL {
            self.link(link).validate(link)?;
        }
        Ok(())
    }

    /// `M` and `G` about upright under gravity `gravity_m_s2` (along −z), after [`Self::validate`].
    pub fn linearise(&self, gravity_m_s2: f64) -> Result<LegLinearisation, LegGeometryError> {
        self.validate()?;
        if !(gravity_m_s2.is_finite() && gravity_m_s2 >= 0.0) {
            return Err(LegGeometryError::Gravity(gravity_m_s2));
        }
        let (l1, m1, c1, i1) = (
            self.lower.length_m,
            self.lower.mass_kg,
            self.lower.com_m(),
            self.lower.inertia_kgm2(),
        );
        let (m2, c2, i2) = (
            self.upper.mass_kg,
            self.upper.com_m(),
            self.upper.inertia_kgm2(),
        );
        let m11 = i1 + m1 * c1 * c1 + i2 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2);
        let m12 = i2 + m2 * (c2 * c2 + l1 * c2);
        let m22 = i2 + m2 * c2 * c2;
        let g = gravity_m_s2;
        let g12 = g * m2 * c2;
        let g11 = g * (m1 * c1 + m2 * l1) + g12;
        Ok(LegLinearisation {
            mass_matrix: Matrix2::new(m11, m12, m12, m22),
            gravity_stiffness: Matrix2::new(g11, g12, g12, g12),
        })
    }
}

impl LegLinearisation {
    /// `M⁻¹` (exists: `M` is positive definite for a valid geometry).
    pub fn mass_matrix_inverse(&self) -> Matrix2<f64> {
        self.mass_matrix
            .try_inverse()
            .expect("the mass matrix of a valid leg is positive definite")
    }

    /// `q̈ = M⁻¹(G q + τ)`.
    pub fn acceleration(&self, q: Vector2<f64>, tau: Vector2<f64>) -> Vector2<f64> {
        self.mass_matrix_inverse() * (self.gravity_stiffness * q + tau)
    }

    /// Continuous state space for `x = [q₁, q₂, q̇₁, q̇₂]`, `u = [τ_ankle, τ_hip]`:
    /// `A = [[0, I], [M⁻¹G, 0]]` (4×4), `B = [[0], [M⁻¹]]` (4×2).
    pub fn continuous_ab(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let minv = self.mass_matrix_inverse();
        let stiff = minv * self.gravity_stiffness;
        let mut a = DMatrix::zeros(4, 4);
        let mut b = DMatrix::zeros(4, 2);
        for i in 0..2 {
            a[(i, i + 2)] = 1.0;
            for j in 0..2 {
                a[(i + 2, j)] = stiff[(i, j)];
                b[(i + 2, j)] = minv[(i, j)];
            }
        }
        (a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    #[test]
    fn defaults_match_the_documented_numbers() {
        let geo = LegGeometry::default();
        assert!(close(geo.lower.com_m(), 0.25, 1e-15));
        assert!(close(geo.lower.inertia_kgm2(), 4.0 * 0.2525 / 12.0, 1e-15));
        assert!(close(geo.upper.inertia_kgm2(), 8.0 * 0.2525 / 12.0, 1e-15));
        let lin = geo.linearise(9.81).unwrap();
        let m = lin.mass_matrix;
        assert!(close(m[(0, 0)], 5.0025, 1e-12), "{m}");
        assert!(close(m[(0, 1)], 1.5 + 8.0 * 0.2525 / 12.0, 1e-12), "{m}");
        assert_eq!(m[(0, 1)], m[(1, 0)]);
        assert!(close(m[(1, 1)], 0.5 + 8.0 * 0.2525 / 12.0, 1e-12), "{m}");
        let g = lin.gravity_stiffness;
        assert!(close(g[(0, 0)], 7.0 * 9.81, 1e-12), "{g}");
        assert!(close(g[(0, 1)], 2.0 * 9.81, 1e-12) && g[(0, 1)] == g[(1, 0)]);
        assert!(close(g[(1, 1)], 2.0 * 9.81, 1e-12), "{g}");
    }

    /// The linearisation against a finite-difference Jacobian of the full nonlinear equations
    /// of motion written independently (Newton–Euler on each link).
    #[test]
    fn linearisation_matches_newton_euler_finite_differences() {
        let geo = LegGeometry {
            lower: LinkGeometry {
                length_m: 0.7,
                mass_kg: 3.0,
                width_m: 0.1,
                com_m: Some(0.3),
                inertia_kgm2: Some(0.2),
            },
            upper: LinkGeometry {
                length_m: 0.4,
                mass_kg: 6.0,
                width_m: 0.1,
                com_m: Some(0.15),
                inertia_kgm2: Some(0.05),
            },
        };
        let g = 9.81;
        let lin = geo.linearise(g).unwrap();
        // Joint accelerations at rest (q̇ = 0) from Newton–Euler: unknown q̈, solve by
        // evaluating the residual `r(q̈) = M q̈ − gravity − τ` via the links' equations.
        let accel = |q: Vector2<f64>, tau: Vector2<f64>| -> Vector2<f64> {
            let (l1, m1, c1, i1) = (0.7, 3.0, 0.3, 0.2);
            let (m2, c2, i2) = (6.0, 0.15, 0.05);
            // Residual of the equations of motion for a trial acceleration `a` (q̇ = 0, so only
            // tangential accelerations): upper link moments about the hip, whole leg about the
            // ankle.
            let residual = |a: Vector2<f64>| -> Vector2<f64> {
                let phi2 = q[0] + q[1];
                let (s1, co1) = q[0].sin_cos();
                let (s2, co2) = phi2.sin_cos();
                // Centre of mass accelerations (x, z) with q̇ = 0.
                let a1 = [c1 * co1 * a[0], -c1 * s1 * a[0]];
                let hip = [l1 * co1 * a[0], -l1 * s1 * a[0]];
                let a2 = [
                    hip[0] + c2 * co2 * (a[0] + a[1]),
                    hip[1] - c2 * s2 * (a[0] + a[1]),
                ];
                let p1 = [c1 * s1, c1 * co1];
                let hp = [l1 * s1, l1 * co1];
                let p2 = [hp[0] + c2 * s2, hp[1] + c2 * co2];
                // Moment about +y of a force (fx, fz) at r (x, z): r_z f_x − r_x f_z.
                let moment = |r: [f64; 2], f: [f64; 2]| r[1] * f[0] - r[0] * f[1];
                // Upper link about the hip: τ_hip + gravity moment = I₂φ̈₂ + r × m₂a₂.
                let r2 = [p2[0] - hp[0], p2[1] - hp[1]];
                let hip_eq = tau[1] + moment(r2, [0.0, -m2 * g])
                    - i2 * (a[0] + a[1])
                    - moment(r2, [m2 * a2[0], m2 * a2[1]]);
                // Whole leg about the ankle: τ_ankle + gravity moments = Σ(Iφ̈ + r × m a).
                let ankle_eq = tau[0] + moment(p1, [0.0, -m1 * g]) + moment(p2, [0.0, -m2 * g])
                    - i1 * a[0]
                    - i2 * (a[0] + a[1])
                    - moment(p1, [m1 * a1[0], m1 * a1[1]])
                    - moment(p2, [m2 * a2[0], m2 * a2[1]]);
                Vector2::new(ankle_eq, hip_eq)
            };
            // The residual is affine in `a`: solve it exactly from three evaluations.
            let r0 = residual(Vector2::zeros());
            let j = Matrix2::from_columns(&[
                residual(Vector2::new(1.0, 0.0)) - r0,
                residual(Vector2::new(0.0, 1.0)) - r0,
            ]);
            j.try_inverse().unwrap() * (-r0)
        };
        let (a, b) = lin.continuous_ab();
        let eps = 1e-6;
        for k in 0..2 {
            let mut dq = Vector2::zeros();
            dq[k] = eps;
            let col = (accel(dq, Vector2::zeros()) - accel(-dq, Vector2::zeros())) / (2.0 * eps);
            let mut du = Vector2::zeros();
            du[k] = 1.0;
            let bcol = accel(Vector2::zeros(), du) - accel(Vector2::zeros(), Vector2::zeros());
            for i in 0..2 {
                assert!(close(a[(i + 2, k)], col[i], 1e-7), "A[{},{k}]", i + 2);
                assert!(close(b[(i + 2, k)], bcol[i], 1e-9), "B[{},{k}]", i + 2);
            }
        }
    }

    #[test]
    fn validation_names_the_field() {
        let mut geo = LegGeometry::default();
        geo.upper.mass_kg = f64::NAN;
        let e = geo.validate().unwrap_err();
        assert!(matches!(
            e,
            LegGeometryError::NotFinite {
                field: LinkField {
                    link: Link::Upper,
                    name: "mass_kg"
                },
                ..
            }
        ));
        assert!(e.to_string().contains("upper.mass_kg"), "{e}");
        let mut geo = LegGeometry::default();
        geo.lower.length_m = 0.0;
        assert!(matches!(
            geo.validate(),
            Err(LegGeometryError::NotPositive { .. })
        ));
        let mut geo = LegGeometry::default();
        geo.lower.com_m = Some(0.6);
        assert!(matches!(
            geo.validate(),
            Err(LegGeometryError::ComOutsideLink {
                link: Link::Lower,
                ..
            })
        ));
        let mut geo = LegGeometry::default();
        geo.upper.inertia_kgm2 = Some(-1.0);
        assert!(geo.validate().is_err());
        assert!(matches!(
            LegGeometry::default().linearise(f64::NAN),
            Err(LegGeometryError::Gravity(_))
        ));
    }

    #[test]
    fn link_names_round_trip() {
        for l in Link::ALL {
            assert_eq!(l.name().parse::<Link>().unwrap(), l);
        }
        assert!("foot".parse::<Link>().is_err());
        assert_eq!(Link::default(), Link::Upper);
    }

    #[test]
    fn geometry_serde_defaults_and_rejects_unknown_fields() {
        let geo: LegGeometry = serde_json::from_str("{}").unwrap();
        assert_eq!(geo, LegGeometry::default());
        let geo: LegGeometry =
            serde_json::from_str(r#"{"upper": {"length_m": 1.0, "mass_kg": 2.0, "width_m": 0.1}}"#)
                .unwrap();
        assert_eq!(geo.upper.com_m(), 0.5);
        assert!(serde_json::from_str::<LegGeometry>(r#"{"foot": {}}"#).is_err());
    }
}
