//! What a run's scenario means to the laws and the theory: the default scenarios of the
//! figures, the plant a scenario stands for, the parameters of its laws ([`joints_params`]) and
//! how an impulse on one of its links enters its joints ([`impulse_forces`]).

use control::law::{JointsParams, LawParams};
use control::leg::Link;
use control::model::Plant;
use control::Joints;
use nalgebra::DMatrix;
use sim_core::{AnkleConfig, FallingBodyConfig, Scenario, ScenarioConfig, SimError};

use crate::{LabError, Result};

/// The default ankle with `substeps` ODE steps per control period, on the ground or not.
pub fn ankle(substeps: u32, ground: bool) -> ScenarioConfig {
    let mut a = AnkleConfig {
        ground,
        ..AnkleConfig::default()
    };
    a.common.substeps = substeps;
    ScenarioConfig::Ankle(a)
}

/// The default falling body with `substeps` ODE steps per control period.
pub fn falling_body(substeps: u32) -> ScenarioConfig {
    let mut f = FallingBodyConfig::default();
    f.common.substeps = substeps;
    ScenarioConfig::FallingBody(f)
}

/// The linear plant a scenario stands for ([`Scenario::plant`], from the actual ODE masses).
pub fn plant_of(scenario: &ScenarioConfig) -> Result<Plant> {
    Ok(Scenario::new(scenario)?.plant())
}

/// The generalised force per joint of a scheduled impulse of 1 N·m (on the default link, about
/// the joint axis): how the theory enters an impulse, `impulse_forces(.., 1.0)` of the default
/// link ([`impulse_forces`]).
///
/// * ankle: `[1]` — the actuator torque and the impulse are both a torque on the sphere.
/// * falling body: the actuator is the hip's internal torque pair, `q̈ = b·u` with
///   `b = 1/I₁ + 1/J₂` (`J₂ = I₂ + μd²`), but the impulse is an *external* torque on the leg only,
///   which gives `q̈ = τ/J₂` (Lagrange with the system's centre of mass at rest:
///   `I₁φ̈₁ = −u`, `J₂φ̈₂ = u + τ`). The factor is `(1/J₂)/b = (b − 1/I₁)/b` with
///   `I₁ = m₁(s_x² + s_z²)/12` of the main body's box about the hinge axis (its centre of mass).
///   For the default body (5 kg, 0.3 × 0.3 × 0.5 m; 1 kg leg of 1 m) it is 0.3305.
/// * leg: `[1, 1]` — a torque on the upper link is the generalised force `[T, T]`
///   ([`Link::torque_to_joint_forces`]).
pub fn impulse_gain(scenario: &ScenarioConfig) -> Result<Joints> {
    impulse_forces(scenario, "", 1.0)?.ok_or_else(|| LabError::input("no default link"))
}

/// The generalised forces per joint (N·m) of an external torque `torque_nm` about the joint axis
/// on the link named `link` (an `/impulse`'s `header.frame_id`: `""` or `"world"` is the default
/// link, the top of the chain), or `None` when the scenario has no such link (the sim refuses
/// that impulse).
pub fn impulse_forces(
    scenario: &ScenarioConfig,
    link: &str,
    torque_nm: f64,
) -> Result<Option<Joints>> {
    let default = link.is_empty() || link == "world";
    Ok(match scenario {
        ScenarioConfig::Ankle(_) => (default || link == "sphere").then_some(Joints::one(torque_nm)),
        ScenarioConfig::Leg(_) => {
            let link = if default {
                Some(Link::default())
            } else {
                link.parse::<Link>().ok()
            };
            match link {
                Some(l) => Some(
                    Joints::new(l.torque_to_joint_forces(torque_nm).as_slice())
                        .map_err(control::ControlError::from)?,
                ),
                None => None,
            }
        }
        ScenarioConfig::FallingBody(f) => {
            if !(default || link == "leg") {
                return Ok(None);
            }
            let b = match plant_of(scenario)? {
                Plant::FallingBody { b } => b,
                Plant::Ankle { .. } => 1.0,
            };
            let [sx, _, sz] = f.body_size_m;
            let i1 = f.body_mass_kg * (sx * sx + sz * sz) / 12.0;
            Some(Joints::one(torque_nm * ((b - 1.0 / i1) / b)))
        }
    })
}

/// `params` with `period_s` set to the scenario's control period and `plant` to the
/// scenario's ideal plant — what a correctly configured `controller_node` uses.
pub fn matched(params: &LawParams, period_s: f64, plant: Plant) -> LawParams {
    LawParams {
        period_s,
        plant,
        ..*params
    }
}

/// The N-joint parameters of `params` for `scenario`'s plant at the control period `period_s`
/// (see the module docs: one joint is [`matched`], the leg its geometry's defaults with the same
/// knobs on every joint, as `controller_node` builds them). `gain_k`, when given, is the `gains`
/// law's K row-major (`N × 2N` numbers: 2 for one joint, 8 for the leg), replacing `params.k`
/// and the leg's default.
pub fn joints_params(
    params: &LawParams,
    scenario: &ScenarioConfig,
    period_s: f64,
    gain_k: Option<&[f64]>,
) -> Result<JointsParams> {
    let mut j = joints_defaults(params, scenario, period_s)?;
    if let Some(k) = gain_k {
        let n = j.joints();
        if k.len() != 2 * n * n || !k.iter().all(|x| x.is_finite()) {
            return Err(LabError::input(format!(
                "K needs {} finite numbers (N × 2N, row-major) for {n} joint{}, got {k:?}",
                2 * n * n,
                if n == 1 { "" } else { "s" }
            )));
        }
        j.k = DMatrix::from_row_slice(n, 2 * n, k);
    }
    Ok(j)
}

fn joints_defaults(
    params: &LawParams,
    scenario: &ScenarioConfig,
    period_s: f64,
) -> Result<JointsParams> {
    let ScenarioConfig::Leg(leg) = scenario else {
        return Ok(matched(params, period_s, plant_of(scenario)?).to_joints());
    };
    let mut j = leg
        .geometry
        .law_params(leg.gravity_m_s2)
        .map_err(SimError::from)?;
    let n = j.joints();
    let each = |x: f64| Joints::filled(n, x).map_err(control::ControlError::from);
    j.period_s = period_s;
    j.design_model = params.design_model;
    j.design_substeps = params.design_substeps;
    j.r = DMatrix::identity(n, n) * params.r;
    j.s_per_s = each(params.s_per_s)?;
    j.servo_max_torque_nm = each(params.servo_max_torque_nm)?;
    j.target_rad = each(params.target_rad)?;
    j.torque_limit_nm = params.torque_limit_nm.map(each).transpose()?;
    j.allow_unstable = params.allow_unstable;
    Ok(j)
}
