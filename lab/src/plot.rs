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
        format!(
            "{} — {joints}, {:.0} Hz",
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
mod tests {
    use super::*;
    use crate::run::{run_in_process, RunSpec};
    use control::law::Law;
    use sim_core::{AnkleConfig, ScenarioConfig};

    #[test]
    fn plot_of_a_run_writes_png_and_svg() {
        let spec = RunSpec::new(
            ScenarioConfig::Ankle(AnkleConfig::default()),
            Law::Gains,
            5.0,
            3.0,
        );
        let r = run_in_process(&spec).unwrap();
        let tr = Trace::from_run(&r, "test run");
        let dir = std::env::temp_dir().join(format!("lab_plot_{}", std::process::id()));
        let png = dir.join("p.png");
        let svg = dir.join("p.svg");
        let s = plot_trace(&tr, &png, Some(&svg), &PlotOptions::default()).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert!(bytes.len() > 10_000, "{}", bytes.len());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(svg_text.contains("<svg") && svg_text.contains("θ (rad)"));
        assert!(
            s.contains("peak |θ|") && s.contains("theory:") && s.contains("gains"),
            "{s}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn plot_of_a_bag_with_a_switch() {
        use crate::bag::{read_bag, tests::write_bag, TraceOptions};
        // A real run written as a bag: open loop, impulse at tick 3, gains from tick 15.
        let spec = RunSpec {
            impulses: vec![crate::run::Impulse {
                at_s: 0.1,
                torque_nm: 3.0,
            }],
            switches: crate::run::parse_switches("0.5:gains", &Default::default()).unwrap(),
            ..RunSpec::new(
                ScenarioConfig::Ankle(AnkleConfig::default()),
                Law::OpenLoop,
                0.0,
                2.0,
            )
        };
        let r = run_in_process(&spec).unwrap();
        // effort of message k = torque applied during tick k − 1.
        let states: Vec<(f64, f64, f64, f64)> = r
            .samples
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let eff = if k == 0 {
                    0.0
                } else {
                    r.samples[k - 1].torque_nm()
                };
                (s.t_s, s.theta_rad(), s.omega_rad_s(), eff)
            })
            .collect();
        let dir = std::env::temp_dir().join(format!("lab_plotbag_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        write_bag(&dir, &states, &[(0, "open_loop"), (15, "gains")], None);
        let tr = read_bag(&dir)
            .unwrap()
            .to_trace(&TraceOptions::default())
            .unwrap();
        assert!(tr.impulses_inferred);
        assert!((tr.impulses[0].t_s - 0.1).abs() < 1e-9);
        assert!(
            (tr.impulses[0].torque_nm - 3.0).abs() < 0.1,
            "{:?}",
            tr.impulses
        );
        let png = dir.with_extension("png");
        let s = plot_trace(&tr, &png, None, &PlotOptions::default()).unwrap();
        assert!(s.contains("gains 0.500–2.000 s"), "{s}");
        assert!(s.contains("inferred"), "{s}");
        assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_file(&png);
    }

    #[test]
    fn plot_of_a_two_joint_bag() {
        use crate::bag::tests::{write_joints_bag, BagState};
        use crate::bag::{read_bag, TraceOptions};
        use sim_core::LegConfig;
        // The leg (33 substeps, no ground) under lqr, 1 N·m on the upper link at tick 3, written
        // as the sim publishes it: effort of message k = torques of tick k − 1.
        let mut leg = LegConfig {
            ground: false,
            ..LegConfig::default()
        };
        leg.common.substeps = 33;
        let spec = RunSpec {
            impulses: vec![crate::run::Impulse {
                at_s: 0.1,
                torque_nm: 1.0,
            }],
            ..RunSpec::new(ScenarioConfig::Leg(leg), Law::Lqr, 0.0, 2.0)
        };
        let r = run_in_process(&spec).unwrap();
        assert_eq!(r.joint_names, ["ankle", "hip"]);
        let mut states: Vec<BagState> = r
            .samples
            .iter()
            .enumerate()
            .map(|(k, s)| BagState {
                t_s: s.t_s,
                names: vec!["ankle", "hip"],
                position: s.position_rad.as_slice().to_vec(),
                velocity: s.velocity_rad_s.as_slice().to_vec(),
                effort: if k == 0 {
                    vec![0.0; 2]
                } else {
                    r.samples[k - 1].applied_torque_nm.as_slice().to_vec()
                },
            })
            .collect();
        // A state with the right names in another order is read by name.
        let s = &mut states[8];
        s.names.reverse();
        s.position.reverse();
        s.velocity.reverse();
        s.effort.reverse();
        let dir = std::env::temp_dir().join(format!("lab_plotleg_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        write_joints_bag(&dir, &states, &[(0, "lqr")], Some((3, 1.0, "upper")));
        let tr = read_bag(&dir)
            .unwrap()
            .to_trace(&TraceOptions::default())
            .unwrap();
        assert_eq!(tr.joints, ["ankle", "hip"]);
        assert_eq!(tr.samples.len(), r.samples.len());
        assert_eq!(tr.samples[8].position_rad, r.samples[8].position_rad);
        assert_eq!(
            tr.samples[8].torque_nm,
            Some(r.samples[8].applied_torque_nm)
        );
        assert!((tr.impulses[0].t_s - 0.1).abs() < 1e-9, "{:?}", tr.impulses);
        assert_eq!(tr.impulses[0].joint_forces_nm.as_slice(), [1.0, 1.0]);

        // The MIMO theory per joint: the bag and the run give the same deviations, small next
        // to each joint's response (the impulse enters both joints).
        let (ov, notes) = overlays(&tr);
        assert!(notes.is_empty(), "{notes:?}");
        assert_eq!(ov.len(), 1);
        let (run_ov, _) = overlays(&Trace::from_run(&r, "run"));
        for j in 0..2 {
            let peak = ov[0].points[j]
                .iter()
                .map(|p| p.1.abs())
                .fold(0.0, f64::max);
            let d = ov[0].deviation[j];
            assert!(peak > 1e-3, "joint {j}: theory peak {peak}");
            assert!(
                d.ticks > 50 && d.rms_rad < 0.02 * peak,
                "joint {j}: {d:?}, peak {peak}"
            );
            let rd = run_ov[0].deviation[j];
            assert_eq!(d.ticks, rd.ticks);
            // The bag's period is the median of its nanosecond stamps: 1/30 s to 1e-9 s.
            assert!(
                (d.rms_rad - rd.rms_rad).abs() <= 1e-5 * rd.rms_rad,
                "{d:?} vs {rd:?}"
            );
        }

        // One θ and one torque panel per joint, a zoom per impulse and joint.
        let m = joint_metrics(&tr, crate::analysis::SETTLE_RAD);
        let fig = trace_figure(&tr, &ov, &m, &PlotOptions::default());
        let labels: Vec<&str> = fig.panels.iter().map(|p| p.y_label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "θ_ankle (rad)",
                "θ_hip (rad)",
                "torque ankle (N·m)",
                "torque hip (N·m)"
            ]
        );
        assert_eq!(fig.panels[1].series[1].points, ov[0].points[1]);
        assert_eq!(fig.zooms.len(), 2);
        let png = dir.with_extension("png");
        let summary = plot_trace(&tr, &png, None, &PlotOptions::default()).unwrap();
        assert!(
            summary.contains("joints 'ankle', 'hip'") && summary.contains("; hip RMS"),
            "{summary}"
        );
        assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_file(&png);
    }

    #[test]
    fn one_zoom_per_impulse_and_one_theory_legend_entry() {
        let spec = RunSpec {
            impulses: vec![
                crate::run::Impulse {
                    at_s: 0.5,
                    torque_nm: 3.0,
                },
                crate::run::Impulse {
                    at_s: 3.0,
                    torque_nm: 3.0,
                },
            ],
            ..RunSpec::new(
                ScenarioConfig::Ankle(AnkleConfig::default()),
                Law::Gains,
                0.0,
                6.0,
            )
        };
        let r = run_in_process(&spec).unwrap();
        let tr = Trace::from_run(&r, "/some/where/run_bag");
        let (ov, _) = overlays(&tr);
        let m = joint_metrics(&tr, crate::analysis::SETTLE_RAD);
        let fig = trace_figure(&tr, &ov, &m, &PlotOptions::default());
        assert!(fig.title.starts_with("run_bag — "), "{}", fig.title);
        let theory_labels = fig.panels[0]
            .series
            .iter()
            .filter(|s| s.label.contains("theory"))
            .count();
        assert_eq!(theory_labels, 1, "one legend entry for all overlays");
        assert_eq!(fig.zooms.len(), ov.len());
        assert!(ov.len() >= 2, "{}", ov.len());
        for (z, o) in fig.zooms.iter().zip(&ov) {
            let (lo, hi) = z.x_range.unwrap();
            assert!(
                lo < o.from_s && o.from_s < hi && hi - lo <= 1.8,
                "{lo}..{hi}"
            );
            // Scaled to the response, not to the whole run: the span is a few times the peak.
            let (ylo, yhi) = z.y_range.unwrap();
            let peak = z.series[0]
                .points
                .iter()
                .map(|p| p.1.abs())
                .fold(0.0, f64::max);
            assert!(
                peak > 0.0 && yhi - ylo < 5.0 * peak,
                "{ylo}..{yhi} vs {peak}"
            );
            assert!(z.series[0].points.iter().all(|p| p.0 >= lo && p.0 <= hi));
        }
    }

    #[test]
    fn runaway_theory_is_clipped_to_the_ode_range() {
        let ode = [(0.0, 0.0), (1.0, 1.5)];
        let th = [(0.0, 0.0), (1.0, 1e6)];
        let (lo, hi) = theta_range(&ode, &th);
        assert!(lo < 0.0 && hi < 3.0, "{lo} {hi}");
        let (lo, hi) = theta_range(&ode, &[(0.0, 0.0), (1.0, 1.6)]);
        assert!(lo < 0.0 && hi > 1.6);
    }
}
