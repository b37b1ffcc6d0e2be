//! What a controller designs on: [`Design`] = the law's one-joint knobs ([`LawParams`]: period,
//! design model, `r`, servo gain, target, limit — and, for one joint, the plant, `q` and `k`)
//! plus, for the two-link leg, its gravity and its N-joint `q` and `k` ([`LegDesign`]).
//! [`Design::joints`] turns it into the N-joint law parameters every law is built from.
//!
//! For the leg the per-joint knobs apply to every joint alike (`R = r·I`, the same servo gain,
//! target and torque limit on both), `q` is `2N` diagonal entries or the full `2N × 2N` matrix
//! (row-major) and `k` the `N × 2N` gain (row-major); the plant is the leg of the default geometry
//! ([`control::leg::LegGeometry::default`]) under the given gravity.

use control::law::{ControlError, JointsParams, LawParams};
use control::leg::{LegGeometry, DEFAULT_GAINS_K};
use control::model::STANDARD_GRAVITY_M_S2;
use control::{Joints, ScenarioKind};
use nalgebra::DMatrix;

/// The leg's part of a [`Design`].
#[derive(Clone, Debug, PartialEq)]
pub struct LegDesign {
    /// Gravity g of the plant model (m/s²).
    pub gravity_m_s2: f64,
    /// LQR state weight Q (`4 × 4`).
    pub q: DMatrix<f64>,
    /// Fixed gain K of the `gains` law (`2 × 4`; default [`DEFAULT_GAINS_K`]).
    pub k: DMatrix<f64>,
}

impl Default for LegDesign {
    fn default() -> Self {
        let base = LegGeometry::default()
            .law_params(STANDARD_GRAVITY_M_S2)
            .expect("the default leg is valid");
        LegDesign {
            gravity_m_s2: STANDARD_GRAVITY_M_S2,
            q: base.q,
            k: DMatrix::from_fn(2, 4, |i, j| DEFAULT_GAINS_K[i][j]),
        }
    }
}

/// Everything a controller's law is built from.
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    /// The one-joint knobs (and the one-joint plant, `q`, `k`).
    pub one: LawParams,
    /// Set for the leg.
    pub leg: Option<LegDesign>,
}

impl Design {
    /// The defaults for `scenario`'s plant.
    pub fn for_scenario(scenario: ScenarioKind, one: LawParams) -> Self {
        Design {
            one,
            leg: (scenario == ScenarioKind::Leg).then(LegDesign::default),
        }
    }

    /// Number of joints of the plant.
    pub fn joints(&self) -> usize {
        if self.leg.is_some() {
            2
        } else {
            1
        }
    }

    /// The N-joint law parameters (the rest is validated when the law is built).
    pub fn law_params(&self) -> Result<JointsParams, ControlError> {
        let Some(leg) = &self.leg else {
            self.one.plant.validate()?;
            return Ok(self.one.to_joints());
        };
        let p = &self.one;
        let mut j = LegGeometry::default()
            .law_params(leg.gravity_m_s2)
            .map_err(|e| ControlError::InvalidParameter {
                field: "gravity",
                reason: e.to_string(),
            })?;
        let n = 2;
        let each = |x: f64| Joints::filled(n, x).expect("two joints");
        j.period_s = p.period_s;
        j.design_model = p.design_model;
        j.design_substeps = p.design_substeps;
        j.q = leg.q.clone();
        j.r = DMatrix::identity(n, n) * p.r;
        j.k = leg.k.clone();
        j.s_per_s = each(p.s_per_s);
        j.servo_max_torque_nm = each(p.servo_max_torque_nm);
        j.target_rad = each(p.target_rad);
        j.torque_limit_nm = p.torque_limit_nm.map(each);
        j.allow_unstable = p.allow_unstable;
        Ok(j)
    }
}

/// `q` of an N-joint design from its parameter value: `2N` diagonal entries or `4N²` row-major.
pub fn q_matrix(n: usize, v: &[f64]) -> Option<DMatrix<f64>> {
    let m = 2 * n;
    if v.len() == m {
        Some(DMatrix::from_diagonal(
            &nalgebra::DVector::from_column_slice(v),
        ))
    } else if v.len() == m * m {
        Some(DMatrix::from_row_slice(m, m, v))
    } else {
        None
    }
}

/// `k` of an N-joint design from its parameter value: `N × 2N` row-major.
pub fn k_matrix(n: usize, v: &[f64]) -> Option<DMatrix<f64>> {
    (v.len() == 2 * n * n).then(|| DMatrix::from_row_slice(n, 2 * n, v))
}

/// A matrix as its parameter value (row-major).
pub fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().iter().copied().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use control::law::{build_joints, Law};

    #[test]
    fn one_joint_is_the_law_params_unchanged() {
        let d = Design::for_scenario(ScenarioKind::Ankle, LawParams::default());
        assert_eq!(d.joints(), 1);
        let j = d.law_params().unwrap();
        let o = LawParams::default().to_joints();
        assert_eq!((j.q, j.k, j.r), (o.q, o.k, o.r));
    }

    #[test]
    fn the_leg_designs_on_two_joints() {
        let d = Design::for_scenario(ScenarioKind::Leg, LawParams::default());
        assert_eq!(d.joints(), 2);
        let j = d.law_params().unwrap();
        assert_eq!(j.joints(), 2);
        assert_eq!(j.k[(1, 0)], DEFAULT_GAINS_K[1][0]);
        let lqr = build_joints(Law::Lqr, &j).unwrap();
        assert_eq!(lqr.gain_matrix().unwrap().shape(), (2, 4));
        assert!(build_joints(Law::Gains, &j).is_ok());
        assert_eq!(q_matrix(2, &[1.0; 4]).unwrap(), DMatrix::identity(4, 4));
        assert!(q_matrix(2, &[1.0; 3]).is_none());
        let k = k_matrix(2, &[1., 2., 3., 4., 5., 6., 7., 8.]).unwrap();
        assert_eq!(k[(1, 0)], 5.0);
        assert_eq!(row_major(&k), vec![1., 2., 3., 4., 5., 6., 7., 8.]);
    }
}
