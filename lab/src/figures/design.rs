//! `fig12`, beyond the paper: an `lqr` designed on the ZOH against one designed on what ODE
//! integrates (`DesignModel::Ode`, one semi-implicit Euler step per tick), at 30 Hz with one ODE
//! step per tick, for the ankle and the leg.
//!
//! Each design runs in process on ODE after a small impulse (1 N·m for one tick at t = 0: on the
//! sphere, on the leg's upper link) and is compared tick by tick with its own discrete
//! prediction (the same law on its design model's map, [`crate::analysis::overlays`]): the ZOH
//! design is off by what the ZOH misses of ODE's integrator, the `ode` design matches to rounding
//! of the linearisation. Both scenarios run without ground (the responses stay far from it).

use std::path::Path;

use control::law::{Law, LawParams};
use control::model::DesignModel;
use sim_core::{LegConfig, ScenarioConfig};

use super::{analyse, gain_text_of, save, Analysed, FigReport, UNIT_IMPULSE_NM};
use crate::analysis::{theta_label, total_deviation_of, Deviation};
use crate::figure::{colors, Figure, Panel, Series, Style};
use crate::run::{ankle, RunSpec};
use crate::Result;

/// Length of each run (s).
const SECONDS: f64 = 3.0;

/// The two design models, in the order drawn.
pub const DESIGNS: [DesignModel; 2] = [DesignModel::Zoh, DesignModel::Ode];

/// The ankle (no ground) at 30 Hz, one ODE step per tick.
fn ankle_scenario() -> ScenarioConfig {
    ankle(1, false)
}

/// The leg (no ground) at 30 Hz, one ODE step per tick.
fn leg_scenario() -> ScenarioConfig {
    let mut l = LegConfig {
        ground: false,
        ..LegConfig::default()
    };
    l.common.substeps = 1;
    ScenarioConfig::Leg(l)
}

/// One case: `lqr` designed on `design` (with the sim's substeps as design substeps) on
/// `scenario`, run after the unit impulse, with its own theory overlay.
pub struct Case {
    /// The design model of the law and its theory.
    pub design: DesignModel,
    /// The run and its overlay.
    analysed: Analysed,
    /// Per joint, ODE − theory over the run.
    pub deviation: Vec<Deviation>,
    /// Per joint, the theory's peak |θ| (rad).
    pub theory_peak_rad: Vec<f64>,
}

/// Run `lqr` designed on `design` on `scenario` (see [`Case`]).
pub fn case(scenario: ScenarioConfig, design: DesignModel) -> Result<Case> {
    let params = LawParams {
        design_model: design,
        design_substeps: scenario.common().substeps,
        ..LawParams::default()
    };
    let spec = RunSpec {
        params,
        ..RunSpec::new(scenario, Law::Lqr, UNIT_IMPULSE_NM, SECONDS)
    };
    let a = analyse(&spec, design.name())?;
    let joints = a.trace.joints.len();
    let deviation = (0..joints)
        .map(|j| total_deviation_of(&a.overlays, j))
        .collect();
    let theory_peak_rad = (0..joints)
        .map(|j| {
            a.overlays.first().map_or(0.0, |o| {
                o.points[j].iter().map(|p| p.1.abs()).fold(0.0, f64::max)
            })
        })
        .collect();
    Ok(Case {
        design,
        analysed: a,
        deviation,
        theory_peak_rad,
    })
}

/// Both designs on `scenario`, in [`DESIGNS`] order.
pub fn cases(scenario: fn() -> ScenarioConfig) -> Result<Vec<Case>> {
    DESIGNS.into_iter().map(|d| case(scenario(), d)).collect()
}

/// `(t, ODE − theory)` of joint `j` of a case.
fn residual(c: &Case, j: usize) -> Vec<(f64, f64)> {
    let Some(o) = c.analysed.overlays.first() else {
        return Vec::new();
    };
    c.analysed
        .trace
        .samples
        .iter()
        .zip(&o.points[j])
        .map(|(s, p)| (s.t_s, s.position_rad[j] - p.1))
        .collect()
}

/// The panels and numbers of one scenario's two cases.
fn scenario_part(
    name: &str,
    cs: &[Case],
    fig: &mut Figure,
    rep: &mut FigReport,
) -> Vec<(String, f64)> {
    let trace = &cs[0].analysed.trace;
    let joints = trace.joints.len();
    let ode_colors = [colors::ODE, colors::TORQUE];
    let theory_colors = [colors::THEORY, colors::EXTRA[0]];
    for j in 0..joints {
        let th = theta_label(trace, j);
        let mut p = Panel {
            y_label: format!("{name}: {th} (rad)"),
            weight: 2,
            ..Panel::default()
        };
        for (i, c) in cs.iter().enumerate() {
            let a = &c.analysed;
            p.series.push(Series::new(
                format!("{th} ODE, lqr designed on {}", c.design),
                a.trace
                    .samples
                    .iter()
                    .map(|s| (s.t_s, s.position_rad[j]))
                    .collect(),
                ode_colors[i],
                Style::Line,
            ));
            if let Some(o) = a.overlays.first() {
                p.series.push(Series::new(
                    format!("{th} theory of that design ({} map)", c.design),
                    o.points[j].clone(),
                    theory_colors[i],
                    Style::Dashed,
                ));
            }
        }
        fig.panels.push(p);
    }
    let mut res = Panel {
        y_label: format!("{name}: ODE − theory (rad)"),
        weight: 2,
        ..Panel::default()
    };
    let mut rms = Vec::new();
    for (i, c) in cs.iter().enumerate() {
        let o = c.analysed.overlays.first();
        rep.say(format!(
            "{name}, lqr designed on {}: K = {}, |λ|max = {:.4}",
            c.design,
            o.map_or("?".into(), gain_text_of),
            o.map_or(f64::NAN, |o| o.prediction.spectral_radius)
        ));
        for j in 0..joints {
            let th = theta_label(trace, j);
            let d = &c.deviation[j];
            let peak = c.theory_peak_rad[j].max(1e-300);
            rep.say(format!(
                "{name}, {} design, {th}: ODE − own theory RMS {:.3e} rad ({:.2e} of the theory peak {:.3e} rad), peak {:.3e} rad, over {} ticks",
                c.design,
                d.rms_rad,
                d.rms_rad / peak,
                c.theory_peak_rad[j],
                d.peak_rad,
                d.ticks
            ));
            let label = if joints == 1 {
                format!("{} design", c.design)
            } else {
                format!("{} design, {th}", c.design)
            };
            rms.push((label.clone(), d.rms_rad));
            let r = residual(c, j);
            if c.design == DesignModel::Ode {
                // In nrad: the axis labels have too few digits for 1e-7 rad.
                let nrad = r.iter().map(|&(t, v)| (t, v * 1e9)).collect();
                fig.zooms.push(Panel {
                    title: format!("{name}, {label}: ODE − theory, own scale"),
                    y_label: "nrad".into(),
                    x_range: Some((0.0, SECONDS)),
                    series: vec![Series::new("", nrad, theory_colors[j], Style::Line)],
                    ..Panel::default()
                });
            }
            res.series.push(Series::new(
                format!("{label}: RMS {:.2e} rad", d.rms_rad),
                r,
                [ode_colors, theory_colors][i][j],
                if c.design == DesignModel::Ode {
                    Style::Line
                } else {
                    Style::Dashed
                },
            ));
        }
    }
    for j in 0..joints {
        let th = theta_label(trace, j);
        let (z, o) = (&cs[0].deviation[j], &cs[1].deviation[j]);
        rep.say(format!(
            "{name}, {th}: the ode design's RMS is {:.2e} of the zoh design's",
            o.rms_rad / z.rms_rad.max(1e-300)
        ));
    }
    fig.panels.push(res);
    rms
}

/// `fig12`: see the module docs.
pub fn fig12(out: &Path) -> Result<FigReport> {
    let mut rep = FigReport::new("fig12");
    let mut fig = Figure::new(
        "Fig 12 — lqr designed on the ZOH vs on ODE's own integrator (1 step/tick, 30 Hz), each against its own discrete theory",
        "t (s)",
    );
    fig.size = (1400, 1600);
    fig.x_range = Some((0.0, SECONDS));
    let ankle = cases(ankle_scenario)?;
    let leg = cases(leg_scenario)?;
    let mut caption = Vec::new();
    for (name, cs) in [("ankle", &ankle), ("leg", &leg)] {
        let rms = scenario_part(name, cs, &mut fig, &mut rep);
        caption.push(format!(
            "{name}: ODE − theory RMS {}.",
            rms.iter()
                .map(|(l, r)| format!("{l} {r:.2e} rad"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    fig.caption = caption;
    fig.caption.push(
        "Impulse 1 N·m for one tick at t = 0 (leg: on the upper link); no ground. Bottom row: the ode design's residual at its own scale (nrad)."
            .into(),
    );
    save(&fig, out, "fig12", &mut rep)?;
    Ok(rep)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ode_design_matches_its_theory_better_than_the_zoh_design() {
        for scenario in [ankle_scenario as fn() -> ScenarioConfig, leg_scenario] {
            let cs = cases(scenario).unwrap();
            let joints = cs[0].deviation.len();
            assert_eq!(joints, scenario().kind().joints());
            for j in 0..joints {
                let (zoh, ode) = (&cs[0].deviation[j], &cs[1].deviation[j]);
                assert_eq!(
                    (cs[0].design, cs[1].design),
                    (DesignModel::Zoh, DesignModel::Ode)
                );
                assert!(zoh.ticks > 60 && ode.ticks == zoh.ticks, "{zoh:?} {ode:?}");
                assert!(
                    ode.rms_rad < zoh.rms_rad,
                    "{:?} joint {j}: ode {ode:?} vs zoh {zoh:?}",
                    scenario().kind()
                );
            }
        }
    }
}
