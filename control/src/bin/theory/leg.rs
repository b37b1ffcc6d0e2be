//! `--scenario leg`: the leg's law parameters from `--leg-geometry` and `--gravity`.

use control::law::JointsParams;
use control::leg::LegGeometry;
use control::model::STANDARD_GRAVITY_M_S2;

use super::print::g;
use super::PredictArgs;

/// The leg's law parameters and header text for `--scenario leg`.
pub fn leg_params(a: &PredictArgs) -> Result<(JointsParams, String), String> {
    for (set, flag) in [
        (a.mass_kg.is_some(), "--mass-kg"),
        (a.length_m.is_some(), "--length-m"),
        (a.b.is_some(), "--b"),
        (a.normalised, "--normalised"),
    ] {
        if set {
            return Err(format!(
                "{flag} does not apply to --scenario leg (use --leg-geometry)"
            ));
        }
    }
    let geometry: LegGeometry = match &a.leg_geometry {
        Some(json) => {
            serde_json::from_str(json).map_err(|e| format!("--leg-geometry JSON: {e}"))?
        }
        None => LegGeometry::default(),
    };
    let gravity = a.gravity.unwrap_or(STANDARD_GRAVITY_M_S2);
    let params = geometry.law_params(gravity).map_err(|e| e.to_string())?;
    let link = |l: &control::leg::LinkGeometry| {
        format!(
            "length_m={} mass_kg={} com_m={} inertia_kgm2={}",
            g(l.length_m),
            g(l.mass_kg),
            g(l.com_m()),
            g(l.inertia_kgm2())
        )
    };
    let text = format!(
        "leg (2 joints: {}) lower {} upper {} gravity_m_s2={}",
        control::leg::JOINT_NAMES.join(", "),
        link(&geometry.lower),
        link(&geometry.upper),
        g(gravity)
    );
    Ok((params, text))
}
