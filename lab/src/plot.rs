//! The `plot` command's logic: a [`Trace`] (from a bag or an in-process run) → a figure with
//! θ(t) from ODE, the discrete-theory overlay, the applied torque, the controller in charge
//! shaded, the penetration when there was ground contact, and the deviation ODE − theory (RMS,
//! peak) in the caption; plus the text summary. Several joints get one θ panel and one torque
//! panel each (all θ panels first), their theory from the MIMO discrete model, a zoom panel per
//! impulse and joint, and a caption line per joint.

use std::path::Path;

use plotters::style::RGBColor;

use control::model::DesignModel;

use crate::analysis::{
    metrics_of, overlays, summary, theta_label, total_deviation_of, Metrics, Overlay, Trace,
};
use crate::figure::{colors, render, Band, Figure, HLine, Panel, Series, Style};
use crate::Result;

/// Options of [`trace_figure`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    /// Title (default: derived from the trace).
    pub title: Option<String>,
    /// Settle threshold (rad), drawn as a ±band.
    pub settle_rad: f64,
    /// Fixed θ range (rad).
    pub theta_range: Option<(f64, f64)>,
    /// Image size (px).
    pub size: (u32, u32),
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions {
            title: None,
            settle_rad: crate::analysis::SETTLE_RAD,
            theta_range: None,
            size: (1400, 1200),
        }
    }
}

/// Shaded spans of the controllers in charge.
pub fn bands(trace: &Trace) -> Vec<Band> {
    let mut names: Vec<&str> = Vec::new();
    trace
        .in_charge
        .iter()
        .map(|s| {
            let idx = names.iter().position(|n| *n == s.name).unwrap_or_else(|| {
                names.push(&s.name);
                names.len() - 1
            });
            Band {
                from: s.from_s,
                to: s.to_s,
                label: format!("{} in charge", s.name),
                color: colors::BANDS[idx % colors::BANDS.len()],
            }
        })
        .collect()
}

/// A θ range that shows the ODE trace and the theory, unless the theory runs away (then the
/// theory is clipped to a range around the ODE trace).
pub fn theta_range(ode: &[(f64, f64)], theory: &[(f64, f64)]) -> (f64, f64) {
    let range = |p: &[(f64, f64)]| {
        p.iter()
            .map(|q| q.1)
            .filter(|v| v.is_finite())
            .fold(None, |r: Option<(f64, f64)>, v| {
                Some(r.map_or((v, v), |(a, b)| (a.min(v), b.max(v))))
            })
    };
    let r = range(ode).unwrap_or((-1.0, 1.0));
    let span = (r.1 - r.0).max(1e-6);
    let (lo, hi) = match range(theory) {
        Some(t) if t.0 >= r.0 - 1.0 * span && t.1 <= r.1 + 1.0 * span => {
            (r.0.min(t.0), r.1.max(t.1))
        }
        _ => (r.0 - 0.3 * span, r.1 + 0.3 * span),
    };
    let s = (hi - lo).max(1e-6);
    (lo - 0.06 * s, hi + 0.06 * s)
}

/// Zoom window around an impulse: from just before it to this long after, s.
pub const ZOOM_BEFORE_S: f64 = 0.2;
/// See [`ZOOM_BEFORE_S`].
pub const ZOOM_AFTER_S: f64 = 1.5;

/// A source's name for a title: the last path component of a bag path (a label as it is).
pub fn display_name(source: &str) -> &str {
    Path::new(source)
        .file_name()
        .and_then(|n| n.to_str())
        .filter(|n| !n.is_empty())
        .unwrap_or(source)
}

/// The points of `p` with `lo ≤ t ≤ hi`.
fn window(p: &[(f64, f64)], lo: f64, hi: f64) -> Vec<(f64, f64)> {
    p.iter()
        .copied()
        .filter(|q| q.0 >= lo && q.0 <= hi)
        .collect()
}

/// The zoom window of an overlay: [`ZOOM_BEFORE_S`] before its impulse to [`ZOOM_AFTER_S`]
/// after, ending earlier where the window ends (next impulse or switch) or where the linear
/// theory stops being compared (a fall), so the small response sets the scale.
pub fn zoom_window(o: &Overlay) -> (f64, f64) {
    let mut hi = (o.from_s + ZOOM_AFTER_S).min(o.to_s);
    if o.compared_to_s > o.from_s {
        hi = hi.min(o.compared_to_s + 0.1);
    }
    (o.from_s - ZOOM_BEFORE_S, hi.max(o.from_s + 0.1))
}

/// A panel with joint `joint`'s θ ODE and theory over the [`zoom_window`] of `o`, scaled to
/// them.
fn zoom_panel(
    trace: &Trace,
    ode: &[(f64, f64)],
    o: &Overlay,
    joint: usize,
    bands: &[Band],
) -> Panel {
    let (lo, hi) = zoom_window(o);
    let ode_w = window(ode, lo, hi);
    let th_w = window(&o.points[joint], lo, hi);
    let th = theta_label(trace, joint);
    // Several joints put several zooms side by side: a shorter title.
    let title = if trace.joints.len() > 1 {
        format!(
            "{th}, {} at {:.2} s: RMS {:.1e} rad",
            o.name, o.from_s, o.deviation[joint].rms_rad
        )
    } else {
        format!(
            "{}: {:.2} N·m at {:.2} s, ODE − theory RMS {:.1e} rad",
            o.name, o.impulse_nm, o.from_s, o.deviation[joint].rms_rad
        )
    };
    Panel {
        title,
        y_label: format!("{th} (rad)"),
        y_range: Some(theta_range(&ode_w, &th_w)),
        x_range: Some((lo, hi)),
        bands: bands
            .iter()
            .filter(|b| b.to > lo && b.from < hi)
            .map(|b| Band {
                label: String::new(),
                ..b.clone()
            })
            .collect(),
        series: vec![
            Series::new("", ode_w, colors::ODE, Style::Line),
            Series::new("", th_w, colors::THEORY, Style::Dashed),
        ],
        ..Panel::default()
    }
}

/// The figure of a trace with its overlays and the metrics of each joint (`m[j]`).
pub fn trace_figure(trace: &Trace, ov: &[Overlay], m: &[Metrics], opt: &PlotOptions) -> Figure {
    let nj = trace.joints.len();
    let several = nj > 1;
    let title = opt.title.clone().unwrap_or_else(|| {
        let joints = match trace.joints.as_slice() {
            [one] => format!("joint '{one}'"),
            many => format!("joints {}", many.join(", ")),
        };
        let robot = trace
            .robot
            .as_deref()
            .map_or(String::new(), |ns| format!(" {ns}"));
        format!(
            "{}{robot} — {joints}, {:.0} Hz",
            display_name(&trace.source),
            1.0 / trace.period_s
        )
    });
    let mut fig = Figure::new(title, "sim time t (s)");
    fig.size = opt.size;
    if several {
        // Room for the extra panels: the one-joint layout's height per joint.
        fig.size.1 = opt.size.1 * nj as u32 * 4 / 5;
    }
    let bands = bands(trace);
    let design = ov
        .first()
        .map_or(DesignModel::Zoh, |o| o.prediction.design_model);
    let model = match design {
        DesignModel::Zoh => "ZOH",
        DesignModel::Ode => "ODE's semi-implicit Euler map",
    };
    let mut odes = Vec::with_capacity(nj);
    for j in 0..nj {
        let th = theta_label(trace, j);
        let ode: Vec<(f64, f64)> = trace
            .samples
            .iter()
            .map(|s| (s.t_s, s.position_rad[j]))
            .collect();
        let all_theory: Vec<(f64, f64)> = ov
            .iter()
            .flat_map(|o| o.points[j].iter().copied())
            .collect();
        let mut theta = Panel {
            y_label: format!("{th} (rad)"),
            bands: bands.clone(),
            y_range: Some(
                opt.theta_range
                    .unwrap_or_else(|| theta_range(&ode, &all_theory)),
            ),
            weight: 3,
            ..Panel::default()
        };
        theta.hlines.push(HLine {
            y: opt.settle_rad,
            label: format!("±{} rad settle band", opt.settle_rad),
            color: RGBColor(120, 120, 120),
        });
        theta.hlines.push(HLine {
            y: -opt.settle_rad,
            label: String::new(),
            color: RGBColor(120, 120, 120),
        });
        theta.series.push(Series::new(
            format!("{th} ODE"),
            ode.clone(),
            colors::ODE,
            Style::Line,
        ));
        // One legend entry for all overlays: they mean the same (the law in charge, from each
        // impulse); which law is where is in the zoom panels' titles.
        for (i, o) in ov.iter().enumerate() {
            let label = if i == 0 {
                format!("{th} theory ({model}, law in charge, from each impulse)")
            } else {
                String::new()
            };
            theta.series.push(Series::new(
                label,
                o.points[j].clone(),
                colors::THEORY,
                Style::Dashed,
            ));
        }
        fig.panels.push(theta);
        odes.push(ode);
    }
    fig.zooms = ov
        .iter()
        .flat_map(|o| (0..nj).map(move |j| (o, j)))
        .map(|(o, j)| zoom_panel(trace, &odes[j], o, j, &bands))
        .collect();

    for j in 0..nj {
        let torque: Vec<(f64, f64)> = trace
            .samples
            .iter()
            .filter_map(|s| s.torque_nm.map(|u| (s.t_s, u[j])))
            .collect();
        let mut tp = Panel {
            y_label: if several {
                format!("torque {} (N·m)", trace.joints[j])
            } else {
                "torque (N·m)".into()
            },
            bands: bands.clone(),
            weight: 2,
            ..Panel::default()
        };
        if let Some(last) = trace.samples.last() {
            let mut t = torque.clone();
            if let Some(&(_, u)) = t.last() {
                t.push((last.t_s, u));
            }
            tp.series.push(Series::new(
                "applied torque (held per tick)",
                t,
                colors::TORQUE,
                Style::Step,
            ));
        }
        if !trace.impulses.is_empty() {
            let imp: Vec<(f64, f64)> = trace
                .impulses
                .iter()
                .map(|i| (i.t_s, i.torque_nm))
                .collect();
            tp.series.push(Series::new(
                if trace.impulses_inferred {
                    "impulse (inferred)"
                } else {
                    "impulse (one tick)"
                },
                imp,
                colors::EXTRA[0],
                Style::Points,
            ));
        }
        fig.panels.push(tp);
    }

    let pen: Vec<(f64, f64)> = trace
        .samples
        .iter()
        .filter_map(|s| s.penetration_m.map(|p| (s.t_s, p * 1000.0)))
        .collect();
    if pen.iter().any(|p| p.1 > 0.0) {
        fig.panels.push(Panel {
            y_label: "penetration (mm)".into(),
            series: vec![Series::new(
                "ground penetration",
                pen,
                colors::PENETRATION,
                Style::Step,
            )],
            weight: 1,
            ..Panel::default()
        });
    }

    for (j, m) in m.iter().enumerate() {
        let th = theta_label(trace, j);
        let who = if several {
            format!("{}: ", trace.joints[j])
        } else {
            String::new()
        };
        let d = total_deviation_of(ov, j);
        if !ov.is_empty() {
            fig.caption.push(format!(
                "{who}ODE − theory: RMS {:.3e} rad, peak {:.3e} rad at t = {:.3} s (over {} ticks).",
                d.rms_rad, d.peak_rad, d.peak_t_s, d.ticks
            ));
        }
        fig.caption.push(format!(
            "{who}peak |{th}| {:.4} rad at t = {:.3} s; settle (|{th}| < {} rad): {}; stable: {}.",
            m.peak_abs_theta_rad,
            m.peak_t_s,
            m.settle_rad,
            m.settle_time_s
                .map_or("not settled".to_string(), |t| format!(
                    "{t:.3} s after the impulse"
                )),
            if m.stable { "yes" } else { "no" }
        ));
    }
    fig
}

/// The metrics of every joint of `trace` with the settle threshold `settle_rad`.
pub fn joint_metrics(trace: &Trace, settle_rad: f64) -> Vec<Metrics> {
    (0..trace.joints.len())
        .map(|j| metrics_of(trace, j, settle_rad))
        .collect()
}

/// Analyse `trace`, render it to `png` (and `svg`), and return the text summary.
pub fn plot_trace(
    trace: &Trace,
    png: &Path,
    svg: Option<&Path>,
    opt: &PlotOptions,
) -> Result<String> {
    let m = joint_metrics(trace, opt.settle_rad);
    let (ov, notes) = overlays(trace);
    let fig = trace_figure(trace, &ov, &m, opt);
    render(&fig, png, svg)?;
    let mut s = summary(trace, &m, &ov, &notes);
    s.push_str(&format!("  figure:       {}", png.display()));
    if let Some(svg) = svg {
        s.push_str(&format!(" and {}", svg.display()));
    }
    s.push('\n');
    Ok(s)
}

#[cfg(test)]
mod tests;
