//! The leg as a control plant: its linearisation as a [`Mechanical`] and the default parameters
//! of the laws for it.
//!
//! # Defaults
//! - `lqr`: the N-joint defaults of [`JointsParams::defaults_for`], `Q = diag(1, 1, 0, 0)` (both
//!   angles, as the ankle's `CᵀC`) and `R = I₂`, at 30 Hz on the ZOH map. For the default
//!   geometry the gain is
//!   `K ≈ [[128.5, 36.90, 34.59, 11.14], [39.87, 35.27, 11.86, 5.953]]` and the closed-loop poles
//!   are `|z| = 0.884, 0.884, 0.687, 0.687` (Q is small next to the gravity stiffness, so LQR
//!   essentially mirrors the unstable poles `e^{+λh}` to `e^{−λh}`).
//! - `gains`: [`DEFAULT_GAINS_K`], that LQR gain rounded to two significant digits, so that the
//!   fixed gain is close to, but not equal to, the `lqr` one (a swap between them shows a small
//!   torque jump). Its closed-loop poles at 30 Hz are `|z| = 0.573, 0.884, 0.884, 0.772` under the
//!   ZOH, and it stays stable with one tick of delay and on the one-step semi-implicit Euler map
//!   (unit tests).

use nalgebra::DMatrix;

use super::{LegGeometry, LegGeometryError, LegLinearisation};
use crate::law::JointsParams;
use crate::mechanical::Mechanical;
use crate::model::ModelError;

/// The plant's name in `theory`'s output and in logs.
pub const PLANT_NAME: &str = "leg";

/// The fixed gain of the `gains` law for the leg, `τ = −K (x − x_target)`: rows
/// `[τ_ankle, τ_hip]` (N·m), columns `[q₁, q₂, q̇₁, q̇₂]` (N·m/rad, N·m·s/rad). The default
/// geometry's 30 Hz `lqr` gain rounded to two significant digits (module docs).
pub const DEFAULT_GAINS_K: [[f64; 4]; 2] = [[130.0, 37.0, 35.0, 11.0], [40.0, 35.0, 12.0, 6.0]];

impl LegLinearisation {
    /// `M q̈ = G q + τ` as the control laws' plant (no damping), named [`PLANT_NAME`].
    pub fn mechanical(&self) -> Result<Mechanical, ModelError> {
        let m = DMatrix::from_fn(2, 2, |i, j| self.mass_matrix[(i, j)]);
        let g = DMatrix::from_fn(2, 2, |i, j| self.gravity_stiffness[(i, j)]);
        Mechanical::from_mass(PLANT_NAME, &m, &g, None)
    }
}

impl LegGeometry {
    /// The law parameters for this leg under gravity `gravity_m_s2`: its linear plant, the
    /// N-joint defaults ([`JointsParams::defaults_for`]) and `K` = [`DEFAULT_GAINS_K`].
    pub fn law_params(&self, gravity_m_s2: f64) -> Result<JointsParams, LegGeometryError> {
        let plant = self.linearise(gravity_m_s2)?.mechanical()?;
        let mut p = JointsParams::defaults_for(plant);
        p.k = DMatrix::from_fn(2, 4, |i, j| DEFAULT_GAINS_K[i][j]);
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::{lqr_gain_joints, Law};
    use crate::model::{DesignModel, DEFAULT_PERIOD_S, STANDARD_GRAVITY_M_S2};
    use crate::theory::closed_loop_poles;

    fn params() -> JointsParams {
        LegGeometry::default()
            .law_params(STANDARD_GRAVITY_M_S2)
            .unwrap()
    }

    fn round2(x: f64) -> f64 {
        let scale = 10f64.powi(x.abs().log10().floor() as i32 - 1);
        (x / scale).round() * scale
    }

    fn spectral_radius(p: &JointsParams, delay_ticks: usize) -> f64 {
        let d = p
            .plant
            .discretise(p.period_s, p.design_model, p.design_substeps)
            .unwrap();
        closed_loop_poles(&d.a, &d.b, &p.k, delay_ticks)
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max)
    }

    #[test]
    fn plant_is_the_linearisation() {
        let p = params();
        let lin = LegGeometry::default()
            .linearise(STANDARD_GRAVITY_M_S2)
            .unwrap();
        let (a, b) = lin.continuous_ab();
        let c = p.plant.continuous();
        assert!((&c.a - a).amax() < 1e-12, "{}", c.a);
        assert!((&c.b - b).amax() < 1e-12, "{}", c.b);
        assert_eq!(p.plant.name, PLANT_NAME);
        assert_eq!(p.period_s, DEFAULT_PERIOD_S);
        p.validate(Law::Gains).unwrap();
        p.validate(Law::Lqr).unwrap();
    }

    #[test]
    fn default_gains_are_the_lqr_gain_rounded() {
        let lqr = lqr_gain_joints(&params()).unwrap();
        for (i, row) in DEFAULT_GAINS_K.iter().enumerate() {
            for (j, &k) in row.iter().enumerate() {
                assert_eq!(round2(lqr.k[(i, j)]), k, "K[{i},{j}]");
            }
        }
        let rho = lqr
            .closed_loop_eigenvalues
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        assert!(rho < 0.9, "lqr spectral radius {rho}");
    }

    #[test]
    fn default_gains_stabilise_the_leg_at_30_hz() {
        let mut p = params();
        for (design, substeps) in [(DesignModel::Zoh, 1), (DesignModel::Ode, 1)] {
            p.design_model = design;
            p.design_substeps = substeps;
            for delay in [0, 1] {
                let rho = spectral_radius(&p, delay);
                assert!(rho < 0.95, "{design}, delay {delay}: spectral radius {rho}");
            }
        }
        // And the test can fail: half the gain no longer holds the leg up.
        p.design_model = DesignModel::Zoh;
        p.k *= 0.5;
        assert!(spectral_radius(&p, 0) > 1.0);
    }
}
