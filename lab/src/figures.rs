//! `reproduce figN`: the paper's figures from the theory and from in-process lockstep runs.
//!
//! One file on purpose (~900 lines): one function per figure of the paper, each next to the
//! shared setup (scenarios, the unit impulse, the settle rule) it must agree with, so a reader
//! checks a figure against the paper in one place.
//!
//! Every run uses the paper's setup (ODE defaults of `sim_core`: m = l = 1, g = 9.81, 30 Hz,
//! one ODE step per tick unless stated) and the paper's excitation: a unit impulse, 1 N·m held
//! for the one tick at t = 0. Settle times use the textbook 2 % band (`|θ|` < 2 % of the run's
//! peak) because a unit impulse under K = [320, 25] only moves the ankle by ~1 mrad.
//!
//! | id | what |
//! |----|------|
//! | fig2 | open-loop theory impulse response (normalised plant as in the paper, physical plant, and the paper's printed A_d/B_d) |
//! | fig4 | closed-loop theory, K = [320, 25] and the dlqr K of Q = CᵀC, R = 1 |
//! | fig7 | ODE open loop with ground contact (30 Hz single step vs 33 substeps ≈ 1 kHz) and the penetration depth |
//! | fig8 | ODE closed loop K = [320, 25] at 1/10/33 substeps vs ZOH theory and the semi-implicit Euler model |
//! | fig9 | falling body open loop, ODE vs theory |
//! | fig10 | falling body closed loop (K = [320, 25]/b, the paper's normalised loop) vs theory |
//! | fig11 | the gain sweep K₁ × K₂ (heat map of the 2 % settle time, CSV next to it) |
//! | fig12 | beyond the paper: `lqr` designed on the ZOH vs on ODE's integrator, each against its own theory, ankle and leg ([`design`]) |

use std::path::{Path, PathBuf};
use std::time::Instant;

use plotters::style::RGBColor;

use control::law::{lqr_gain, Law, LawParams, PAPER_K};
use control::model::Plant;
use control::theory::{predict, Prediction, PredictionSpec};
use sim_core::{AnkleConfig, ScenarioConfig};

use crate::analysis::{metrics_rel, overlays, total_deviation, Deviation, Overlay, Trace};
use crate::figure::{colors, render, render_heatmap, Figure, HLine, Panel, Series, Style};
use crate::run::{ankle, falling_body, run_in_process, RunResult, RunSpec};
use crate::sweep::{heatmap, run_sweep, write_csv, HeatValue, SweepSpec};
use crate::{LabError, Result};

pub mod design;

/// The figure ids, in order.
pub const FIGURES: [&str; 8] = [
    "fig2", "fig4", "fig7", "fig8", "fig9", "fig10", "fig11", "fig12",
];

/// The paper's excitation: 1 N·m for one tick at t = 0.
pub const UNIT_IMPULSE_NM: f64 = 1.0;
/// Settle band used by the figures (fraction of the peak).
pub const SETTLE_FRAC: f64 = 0.02;
/// Control period (s).
const H: f64 = 1.0 / 30.0;

/// What one figure produced.
#[derive(Debug, Clone, PartialEq)]
pub struct FigReport {
    /// `figN`.
    pub id: String,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// The numbers behind it, one per line: a function of the code alone, so the same on every
    /// run and machine (they go into `numbers.txt`, which a test compares with the committed one).
    pub lines: Vec<String>,
    /// What this run cost (wall times, threads): printed, but not part of the numbers.
    pub timing: Vec<String>,
}

impl FigReport {
    fn new(id: &str) -> Self {
        FigReport {
            id: id.to_string(),
            files: Vec::new(),
            lines: Vec::new(),
            timing: Vec::new(),
        }
    }
    fn say(&mut self, s: impl Into<String>) {
        self.lines.push(s.into());
    }
}

/// A run with its trace, overlays and combined deviation.
struct Analysed {
    run: RunResult,
    trace: Trace,
    overlays: Vec<Overlay>,
    dev: Deviation,
}

fn analyse(spec: &RunSpec, label: &str) -> Result<Analysed> {
    let run = run_in_process(spec)?;
    let trace = Trace::from_run(&run, label);
    let (ov, _) = overlays(&trace);
    let dev = total_deviation(&ov);
    Ok(Analysed {
        run,
        trace,
        overlays: ov,
        dev,
    })
}

/// The one-joint plant of a run of the ankle or the falling body.
fn one_plant(run: &RunResult) -> Result<Plant> {
    run.plant
        .ok_or_else(|| LabError::input("a one-joint figure was given a run of several joints"))
}

/// The gain of an overlay's prediction as text (`[k₁, k₂]`, or rows for several joints).
fn gain_text_of(o: &Overlay) -> String {
    o.prediction
        .k
        .as_deref()
        .map_or("none".into(), crate::analysis::gain_text)
}

/// The first row of the gain of an overlay's prediction (`[0, 0]` without one).
fn gain_of(o: &Overlay) -> [f64; 2] {
    o.prediction
        .k
        .as_ref()
        .and_then(|k| k.first())
        .map_or([0.0; 2], |r| [r[0], r.get(1).copied().unwrap_or(0.0)])
}

fn theta(a: &Analysed) -> Vec<(f64, f64)> {
    a.trace
        .samples
        .iter()
        .map(|s| (s.t_s, s.theta_rad()))
        .collect()
}

fn pred(plant: Plant, law: Law, k: [f64; 2], seconds: f64) -> Result<Prediction> {
    Ok(predict(&PredictionSpec {
        law,
        params: LawParams {
            plant,
            period_s: H,
            k,
            ..LawParams::default()
        },
        impulse_nm: UNIT_IMPULSE_NM,
        seconds,
        delay_ticks: 0,
        theta0_rad: 0.0,
    })?)
}

fn pts(p: &Prediction) -> Vec<(f64, f64)> {
    p.samples.iter().map(|s| (s.t_s, s.theta_rad)).collect()
}

fn theta_at(p: &[(f64, f64)], t: f64) -> f64 {
    p.iter()
        .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
        .map_or(f64::NAN, |q| q.1)
}

/// Peak |θ|, when, and the 2 % settle time of a theory response.
fn resp_stats(p: &[(f64, f64)]) -> (f64, f64, Option<f64>) {
    let (mut peak, mut at) = (0.0f64, 0.0);
    for &(t, v) in p {
        if v.abs() > peak {
            peak = v.abs();
            at = t;
        }
    }
    let thr = SETTLE_FRAC * peak;
    let settle = if p.last().is_some_and(|q| q.1.abs() < thr) {
        let mut t_s = p.last().map_or(0.0, |q| q.0);
        for &(t, v) in p.iter().rev() {
            if v.abs() >= thr {
                break;
            }
            t_s = t;
        }
        Some(t_s)
    } else {
        None
    };
    (peak, at, settle)
}

fn fmt_settle(s: Option<f64>) -> String {
    s.map_or("not settled".into(), |t| format!("{t:.3} s"))
}

fn dev_line(what: &str, d: &Deviation, peak: f64) -> String {
    format!(
        "{what}: ODE − theory RMS {:.3e} rad ({:.2} % of peak |θ|), peak {:.3e} rad ({:.1} %) at t = {:.3} s",
        d.rms_rad,
        100.0 * d.rms_rad / peak,
        d.peak_rad,
        100.0 * d.peak_rad / peak,
        d.peak_t_s
    )
}

/// The paper's printed discrete matrices for the normalised ankle, propagated open loop.
fn paper_printed_open_loop(ticks: usize) -> Vec<(f64, f64)> {
    let (a, b) = ([[1.0, 0.033], [0.033, 1.0]], [0.005, 0.033]);
    let mut x = [0.0f64, 0.0];
    let mut out = Vec::with_capacity(ticks + 1);
    for n in 0..=ticks {
        out.push((n as f64 * H, x[0]));
        let u = if n == 0 { UNIT_IMPULSE_NM } else { 0.0 };
        x = [
            a[0][0] * x[0] + a[0][1] * x[1] + b[0] * u,
            a[1][0] * x[0] + a[1][1] * x[1] + b[1] * u,
        ];
    }
    out
}

/// The linearised semi-implicit Euler step ODE takes with one step per tick:
/// `θ̇' = θ̇ + h(a θ + b u)`, `θ' = θ + h θ̇'` (so `B = [h² b, h b]`, not ZOH's `[h² b/2, h b]`).
pub fn euler_response(
    plant: Plant,
    h: f64,
    k: [f64; 2],
    impulse: f64,
    ticks: usize,
) -> Vec<(f64, f64)> {
    let c = plant.continuous();
    let (a, b) = (c.a[(1, 0)], c.b[1]);
    let (mut th, mut om) = (0.0f64, 0.0f64);
    let mut out = Vec::with_capacity(ticks + 1);
    for n in 0..=ticks {
        out.push((n as f64 * h, th));
        let u = -(k[0] * th + k[1] * om) + if n == 0 { impulse } else { 0.0 };
        om += h * (a * th + b * u);
        th += h * om;
    }
    out
}

fn save(fig: &Figure, out: &Path, id: &str, rep: &mut FigReport) -> Result<()> {
    let png = out.join(format!("{id}.png"));
    render(fig, &png, None)?;
    rep.files.push(png);
    Ok(())
}

fn fig2(out: &Path) -> Result<FigReport> {
    let mut rep = FigReport::new("fig2");
    let secs = 3.0;
    let norm = pred(Plant::ankle_normalised(), Law::OpenLoop, [0.0; 2], secs)?;
    let phys = pred(Plant::ankle_physical(), Law::OpenLoop, [0.0; 2], secs)?;
    let printed = paper_printed_open_loop((secs / H).round() as usize);
    let mut fig = Figure::new(
        "Fig 2 — open-loop theory: impulse response (1 N·m for one tick at t = 0), 30 Hz ZOH",
        "t (s)",
    );
    fig.panels.push(Panel {
        y_label: "θ (rad), normalised plant".into(),
        series: vec![
            Series::new(
                "ZOH theory, normalised A = [[0,1],[1,0]], B = [0,1]",
                pts(&norm),
                colors::THEORY,
                Style::Line,
            ),
            Series::new(
                "paper's printed A_d, B_d = [0.005, 0.033]",
                printed.clone(),
                colors::EXTRA[0],
                Style::Dashed,
            ),
        ],
        weight: 1,
        ..Panel::default()
    });
    fig.panels.push(Panel {
        y_label: "θ (rad), physical plant".into(),
        series: vec![Series::new(
            "ZOH theory, physical m = l = 1, g = 9.81 (the ODE scenario)",
            pts(&phys),
            colors::ODE,
            Style::Line,
        )],
        weight: 1,
        ..Panel::default()
    });
    let bn = norm.b_d;
    fig.caption.push(format!(
        "ZOH B_d = [{:.6}, {:.6}] (h²/2 = {:.6}); the paper prints B_d = [0.005, 0.033]. Both plants are unstable: |λ|max = {:.4} (normalised), {:.4} (physical).",
        bn[0], bn[1], H * H / 2.0, norm.spectral_radius, phys.spectral_radius
    ));
    save(&fig, out, "fig2", &mut rep)?;
    rep.say(format!(
        "normalised ZOH: A_d = [[{:.6}, {:.6}], [{:.6}, {:.6}]], B_d = [{:.6}, {:.6}]",
        norm.a_d[0][0], norm.a_d[0][1], norm.a_d[1][0], norm.a_d[1][1], bn[0], bn[1]
    ));
    rep.say(format!(
        "paper prints B_d = [0.005, 0.033]: its first entry is 9x the ZOH value h²/2 = {:.6} (h = 1/30)",
        H * H / 2.0
    ));
    rep.say(format!(
        "physical ZOH: A_d = [[{:.6}, {:.6}], [{:.6}, {:.6}]], B_d = [{:.6}, {:.6}]",
        phys.a_d[0][0], phys.a_d[0][1], phys.a_d[1][0], phys.a_d[1][1], phys.b_d[0], phys.b_d[1]
    ));
    for t in [1.0, 2.0, 3.0] {
        rep.say(format!(
            "θ({t:.0} s): normalised {:.5} rad, paper's printed matrices {:.5} rad, physical {:.4} rad",
            theta_at(&pts(&norm), t),
            theta_at(&printed, t),
            theta_at(&pts(&phys), t)
        ));
    }
    rep.say(format!(
        "open-loop poles: normalised |λ|max = {:.6} (= e^h), physical {:.6} (= e^(h·√g))",
        norm.spectral_radius, phys.spectral_radius
    ));
    Ok(rep)
}

fn fig4(out: &Path) -> Result<FigReport> {
    let mut rep = FigReport::new("fig4");
    let secs = 3.0;
    let mut fig = Figure::new(
        "Fig 4 — closed-loop theory: impulse response under u = −K·x, 30 Hz ZOH",
        "t (s)",
    );
    let mut th = Panel {
        y_label: "θ (rad)".into(),
        weight: 3,
        ..Panel::default()
    };
    let mut tq = Panel {
        y_label: "torque u (N·m)".into(),
        weight: 2,
        ..Panel::default()
    };
    for (i, (plant, name)) in [
        (Plant::ankle_normalised(), "normalised"),
        (Plant::ankle_physical(), "physical"),
    ]
    .into_iter()
    .enumerate()
    {
        let p = pred(plant, Law::Gains, PAPER_K, secs)?;
        let (peak, at, settle) = resp_stats(&pts(&p));
        rep.say(format!(
            "{name} plant, K = [320, 25]: poles {}, |λ|max = {:.4}; peak θ {:.3e} rad at {:.3} s, 2 % settle {}",
            p.poles
                .iter()
                .map(|z| format!("{:.4}{:+.4}i", z.re, z.im))
                .collect::<Vec<_>>()
                .join(", "),
            p.spectral_radius,
            peak,
            at,
            fmt_settle(settle)
        ));
        let c = [colors::THEORY, colors::ODE][i];
        th.series.push(Series::new(
            format!(
                "K = [320, 25], {name} plant (|λ|max {:.3})",
                p.spectral_radius
            ),
            pts(&p),
            c,
            Style::Line,
        ));
        tq.series.push(Series::new(
            format!("u, K = [320, 25], {name}"),
            p.samples
                .iter()
                .map(|s| (s.t_s, s.torque_nm.unwrap_or(0.0) + s.impulse_nm))
                .collect(),
            c,
            Style::Step,
        ));
        let params = LawParams {
            plant,
            period_s: H,
            ..LawParams::default()
        };
        let (k_lqr, _) = lqr_gain(&params)?;
        let pl = pred(plant, Law::Lqr, PAPER_K, secs)?;
        let (pk, pat, ps) = resp_stats(&pts(&pl));
        rep.say(format!(
            "{name} plant, dlqr(Q = CᵀC, R = 1): K = [{:.4}, {:.4}] (not [320, 25]), |λ|max = {:.4}; peak θ {:.3e} rad at {:.3} s, 2 % settle {}",
            k_lqr[0], k_lqr[1], pl.spectral_radius, pk, pat, fmt_settle(ps)
        ));
        th.series.push(Series::new(
            format!("dlqr K = [{:.2}, {:.2}], {name}", k_lqr[0], k_lqr[1]),
            pts(&pl),
            [colors::EXTRA[0], colors::EXTRA[1]][i],
            Style::Dashed,
        ));
    }
    fig.panels.push(th);
    fig.panels.push(tq);
    fig.caption.push(
        "The paper's K = [320, 25] is not the dlqr gain of Q = CᵀC, R = 1 (that gain is ~100x smaller and the loop far slower)."
            .into(),
    );
    save(&fig, out, "fig4", &mut rep)?;
    Ok(rep)
}

/// θ where the sphere touches the ground: `h_a + l cos θ = r`.
fn contact_angle(a: &AnkleConfig) -> f64 {
    ((a.radius_m - a.anchor_height_m) / a.length_m)
        .clamp(-1.0, 1.0)
        .acos()
}

fn fig7(out: &Path) -> Result<FigReport> {
    let mut rep = FigReport::new("fig7");
    let secs = 4.0;
    let mut fig = Figure::new(
        "Fig 7 — ODE open loop with ground contact (impulse 1 N·m for one tick at t = 0)",
        "t (s)",
    );
    let cfg = AnkleConfig::default();
    let theta_c = contact_angle(&cfg);
    let mut th = Panel {
        y_label: "θ (rad)".into(),
        weight: 3,
        y_range: Some((-0.1, 1.9)),
        ..Panel::default()
    };
    th.hlines.push(HLine {
        y: theta_c,
        label: format!("ground contact θ = {theta_c:.4} rad"),
        color: RGBColor(0, 0, 0),
    });
    let mut pen = Panel {
        y_label: "penetration (mm)".into(),
        weight: 2,
        ..Panel::default()
    };
    let mut theory_drawn = false;
    for (i, (sub, label)) in [(1u32, "30 Hz, 1 step/tick"), (33, "33 substeps (≈1 kHz)")]
        .into_iter()
        .enumerate()
    {
        let a = analyse(
            &RunSpec::new(ankle(sub, true), Law::OpenLoop, UNIT_IMPULSE_NM, secs),
            label,
        )?;
        let c = [colors::ODE, colors::PENETRATION][i];
        th.series.push(Series::new(
            format!("θ ODE, {label}"),
            theta(&a),
            c,
            Style::Line,
        ));
        if !theory_drawn {
            if let Some(o) = a.overlays.first() {
                th.series.push(Series::new(
                    "θ theory (ZOH, linear, no ground)",
                    o.points[0].clone(),
                    colors::THEORY,
                    Style::Dashed,
                ));
                theory_drawn = true;
            }
        }
        let pens: Vec<(f64, f64)> = a
            .run
            .samples
            .iter()
            .map(|s| (s.t_s, s.penetration_m * 1e3))
            .collect();
        pen.series.push(Series::new(
            format!("penetration, {label}"),
            pens,
            c,
            Style::Step,
        ));
        let first = a.run.samples.iter().find(|s| s.contact);
        let max = a
            .run
            .samples
            .iter()
            .map(|s| s.penetration_m)
            .fold(0.0, f64::max);
        let last = a.run.samples.last().copied().unwrap_or_default();
        let peak = a
            .run
            .samples
            .iter()
            .map(|s| s.theta_rad())
            .fold(0.0, f64::max);
        rep.say(format!(
            "{label}: first contact at t = {}, peak θ {:.4} rad, rests at θ = {:.4} rad (contact angle {:.4} rad = π/2 + {:.4}); max penetration {:.2} mm, at rest {:.3} mm",
            first.map_or("never".into(), |s| format!("{:.3} s", s.t_s)),
            peak,
            last.theta_rad(),
            theta_c,
            theta_c - std::f64::consts::FRAC_PI_2,
            max * 1e3,
            last.penetration_m * 1e3
        ));
        let o = a.overlays.first();
        rep.say(format!(
            "{label}: {} (while |θ_theory| <= 0.3 rad, i.e. until t = {:.3} s)",
            dev_line("linear range", &a.dev, 0.3),
            o.map_or(0.0, |o| o.compared_to_s)
        ));
    }
    fig.panels.push(th);
    fig.panels.push(pen);
    fig.caption.push(
        "The flat part is the sphere resting on the ground; it first sinks in (ERP/CFM sponginess), far deeper at 30 Hz than with 1 kHz substeps."
            .into(),
    );
    save(&fig, out, "fig7", &mut rep)?;
    Ok(rep)
}

fn closed_loop_fig(
    out: &Path,
    id: &str,
    title: &str,
    scenario: fn(u32) -> ScenarioConfig,
    k: [f64; 2],
    secs: f64,
    euler: bool,
) -> Result<FigReport> {
    let mut rep = FigReport::new(id);
    let mut fig = Figure::new(title, "t (s)");
    let mut th = Panel {
        y_label: "θ (rad)".into(),
        weight: 3,
        ..Panel::default()
    };
    let mut tq = Panel {
        y_label: "applied torque (N·m)".into(),
        weight: 2,
        ..Panel::default()
    };
    let mut theory_peak = 0.0;
    for (i, sub) in [1u32, 10, 33].into_iter().enumerate() {
        let label = format!("{sub} substep{}", if sub == 1 { "" } else { "s" });
        let spec = RunSpec::new(scenario(sub), Law::Gains, UNIT_IMPULSE_NM, secs).with_gains(k);
        let a = analyse(&spec, &label)?;
        let c = [colors::ODE, colors::TORQUE, colors::PENETRATION][i];
        if i == 0 {
            if let Some(o) = a.overlays.first() {
                th.series.push(Series::new(
                    format!("θ theory (ZOH, |λ|max {:.3})", o.prediction.spectral_radius),
                    o.points[0].clone(),
                    colors::THEORY,
                    Style::Dashed,
                ));
                theory_peak = resp_stats(&o.points[0]).0;
                let (pk, at, st) = resp_stats(&o.points[0]);
                rep.say(format!(
                    "theory: K = [{:.4}, {:.4}], |λ|max = {:.4}, peak θ {:.3e} rad at {:.3} s, 2 % settle {}",
                    gain_of(o)[0],
                    gain_of(o)[1],
                    o.prediction.spectral_radius,
                    pk,
                    at,
                    fmt_settle(st)
                ));
            }
            if euler {
                let e = euler_response(
                    one_plant(&a.run)?,
                    H,
                    k,
                    UNIT_IMPULSE_NM * a.run.impulse_gain[0],
                    a.run.samples.len() - 1,
                );
                let d = crate::analysis::deviation(&a.trace, &e, 0.0, secs);
                rep.say(format!(
                    "semi-implicit Euler model (B = [h²b, hb]) vs ODE at 1 substep: RMS {:.3e} rad, peak {:.3e} rad — ODE's single step is this integrator",
                    d.rms_rad, d.peak_rad
                ));
                th.series.push(Series::new(
                    "θ semi-implicit Euler model (1 step/tick)",
                    e,
                    colors::EXTRA[0],
                    Style::Points,
                ));
            }
        }
        th.series.push(Series::new(
            format!("θ ODE, {label}"),
            theta(&a),
            c,
            Style::Line,
        ));
        tq.series.push(Series::new(
            format!("torque, {label}"),
            a.run
                .samples
                .iter()
                .map(|s| (s.t_s, s.torque_nm()))
                .collect(),
            c,
            Style::Step,
        ));
        let m = metrics_rel(&a.trace, SETTLE_FRAC);
        rep.say(format!(
            "ODE {label}: peak θ {:.3e} rad at {:.3} s, 2 % settle {}; {}",
            m.peak_abs_theta_rad,
            m.peak_t_s,
            fmt_settle(m.settle_time_s),
            dev_line("vs theory", &a.dev, theory_peak.max(1e-300))
        ));
        if i == 0 {
            fig.caption.push(format!(
                "30 Hz single step: ODE − theory RMS {:.3e} rad, peak {:.3e} rad ({:.0} % of the theory peak).",
                a.dev.rms_rad,
                a.dev.peak_rad,
                100.0 * a.dev.peak_rad / theory_peak.max(1e-300)
            ));
        } else if i == 1 {
            fig.caption.push(format!(
                "Substeps close the gap: {label}: RMS {:.2e}, peak {:.2e} rad.",
                a.dev.rms_rad, a.dev.peak_rad
            ));
        } else if let Some(last) = fig.caption.last_mut() {
            last.push_str(&format!(
                " {label}: RMS {:.2e}, peak {:.2e} rad.",
                a.dev.rms_rad, a.dev.peak_rad
            ));
        }
    }
    fig.x_range = Some((0.0, secs));
    fig.panels.push(th);
    fig.panels.push(tq);
    save(&fig, out, id, &mut rep)?;
    Ok(rep)
}

fn fig8(out: &Path) -> Result<FigReport> {
    closed_loop_fig(
        out,
        "fig8",
        "Fig 8 — ODE closed loop, K = [320, 25], vs ZOH theory (impulse 1 N·m for one tick at t = 0)",
        |s| ankle(s, true),
        PAPER_K,
        1.0,
        true,
    )
}

fn fig9(out: &Path) -> Result<FigReport> {
    let mut rep = FigReport::new("fig9");
    let secs = 5.0;
    let mut fig = Figure::new(
        "Fig 9 — falling body, open loop: ODE vs theory (impulse 1 N·m on the leg for one tick)",
        "t (s)",
    );
    let mut th = Panel {
        y_label: "θ hip (rad)".into(),
        ..Panel::default()
    };
    for (i, sub) in [1u32, 33].into_iter().enumerate() {
        let label = format!("{sub} substep{}", if sub == 1 { "" } else { "s" });
        let a = analyse(
            &RunSpec::new(falling_body(sub), Law::OpenLoop, UNIT_IMPULSE_NM, secs),
            &label,
        )?;
        if i == 0 {
            if let Some(o) = a.overlays.first() {
                th.series.push(Series::new(
                    "θ theory (double integrator, ZOH)",
                    o.points[0].clone(),
                    colors::THEORY,
                    Style::Dashed,
                ));
                let b = match one_plant(&a.run)? {
                    Plant::FallingBody { b } => b,
                    Plant::Ankle { .. } => f64::NAN,
                };
                rep.say(format!(
                    "plant b = {b:.4} rad/(s²·N·m) from the ODE masses; the impulse is an external torque on the leg, gain 1/J₂ = {:.4} = {:.4}·b",
                    b * a.run.impulse_gain[0],
                    a.run.impulse_gain[0]
                ));
                let last = o.points[0].last().copied().unwrap_or_default();
                rep.say(format!(
                    "theory: θ̇ after the impulse {:.5} rad/s, θ(5 s) = {:.5} rad",
                    last.1 / last.0.max(1e-9),
                    last.1
                ));
            }
        }
        let c = [colors::ODE, colors::PENETRATION][i];
        th.series.push(Series::new(
            format!("θ ODE, {label}"),
            theta(&a),
            c,
            Style::Line,
        ));
        let last = a.run.samples.last().copied().unwrap_or_default();
        rep.say(format!(
            "ODE {label}: θ(5 s) = {:.5} rad, θ̇ = {:.5} rad/s; {}",
            last.theta_rad(),
            last.omega_rad_s(),
            dev_line("vs theory", &a.dev, last.theta_rad().abs().max(1e-300))
        ));
        if i == 0 {
            fig.caption.push(format!(
                "Linear, as in theory. 1 substep: ODE − theory RMS {:.2e} rad, peak {:.2e} rad.",
                a.dev.rms_rad, a.dev.peak_rad
            ));
        } else if let Some(c) = fig.caption.last_mut() {
            c.push_str(&format!(
                " 33 substeps: RMS {:.2e}, peak {:.2e}.",
                a.dev.rms_rad, a.dev.peak_rad
            ));
        }
    }
    fig.panels.push(th);
    save(&fig, out, "fig9", &mut rep)?;
    Ok(rep)
}

fn fig10(out: &Path) -> Result<FigReport> {
    let b = match crate::run::plant_of(&falling_body(1))? {
        Plant::FallingBody { b } => b,
        Plant::Ankle { .. } => 1.0,
    };
    let k = [PAPER_K[0] / b, PAPER_K[1] / b];
    let mut rep = closed_loop_fig(
        out,
        "fig10",
        "Fig 10 — falling body, closed loop K = [320, 25]/b (the paper's normalised loop), vs ZOH theory",
        falling_body,
        k,
        1.0,
        false,
    )?;
    let direct = pred(Plant::FallingBody { b }, Law::Gains, PAPER_K, 1.0)?;
    let run = run_in_process(
        &RunSpec::new(falling_body(1), Law::Gains, UNIT_IMPULSE_NM, 2.0).with_gains(PAPER_K),
    )?;
    rep.lines.insert(
        0,
        format!(
            "b = {b:.4}: the paper's K = [320, 25] applied to this plant has |λ|max = {:.3} (unstable) and the ODE run {}; so K/b = [{:.3}, {:.3}] is used, which gives the paper's normalised loop (b = 1)",
            direct.spectral_radius,
            run.diverged.as_ref().map_or("did not diverge".into(), |d| format!("diverged at tick {} ({})", d.tick, d.reason)),
            k[0],
            k[1]
        ),
    );
    Ok(rep)
}

/// The sweep of Fig 11 (also used by the `sweep` binary's defaults).
pub fn fig11_spec() -> SweepSpec {
    SweepSpec {
        scenario: ankle(1, true),
        k1: crate::sweep::parse_range("0:640:10").expect("static range"),
        k2: crate::sweep::parse_range("0:50:10").expect("static range"),
        substeps: vec![1],
        erp: vec![0.2],
        cfm: vec![1e-10],
        impulse_nm: UNIT_IMPULSE_NM,
        duration_s: 5.0,
        settle_rad: f64::NAN,
        threads: 0,
    }
}

fn fig11(out: &Path) -> Result<FigReport> {
    let mut rep = FigReport::new("fig11");
    let spec = fig11_spec();
    let t0 = Instant::now();
    let res = run_sweep(&spec, |_| {})?;
    let csv = out.join("fig11_sweep.csv");
    write_csv(&res.rows, &csv)?;
    let mut hm = heatmap(&res.rows, (1, 0.2, 1e-10), HeatValue::SettleTime);
    hm.title = "Fig 11 — gain sweep, ODE 30 Hz single step: 2 % settle time over K₁ × K₂".into();
    let png = out.join("fig11.png");
    render_heatmap(&hm, &png, None)?;
    rep.files.push(png);
    rep.files.push(csv);
    let n = res.rows.len();
    let stable = res.rows.iter().filter(|r| r.stable).count();
    let th = res.rows.iter().filter(|r| r.theory_stable).count();
    let th_not_ode: Vec<String> = res
        .rows
        .iter()
        .filter(|r| r.theory_stable && !r.stable)
        .map(|r| format!("[{:.0}, {:.1}]", r.k1, r.k2))
        .collect();
    let ode_not_th: Vec<String> = res
        .rows
        .iter()
        .filter(|r| !r.theory_stable && r.stable)
        .map(|r| format!("[{:.0}, {:.1}]", r.k1, r.k2))
        .collect();
    rep.timing.push(format!(
        "{n} runs × {} s sim in {:.3} s wall ({} threads, {:.3} s including the analysis)",
        res.duration_s,
        res.wall_s,
        res.threads,
        t0.elapsed().as_secs_f64()
    ));
    rep.say(format!("ODE stable: {stable}/{n}; theory stable: {th}/{n}"));
    rep.say(format!(
        "theory stable but ODE not: {}",
        if th_not_ode.is_empty() {
            "none".into()
        } else {
            th_not_ode.join(" ")
        }
    ));
    rep.say(format!(
        "ODE stable but theory not: {}",
        if ode_not_th.is_empty() {
            "none".into()
        } else {
            ode_not_th.join(" ")
        }
    ));
    if let Some(best) = res
        .rows
        .iter()
        .filter(|r| r.stable && r.settle_time_s.is_some())
        .min_by(|a, b| {
            a.settle_time_s
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.settle_time_s.unwrap_or(f64::INFINITY))
        })
    {
        rep.say(format!(
            "fastest 2 % settle: K = [{:.0}, {:.1}] in {:.3} s (RMS vs theory {:.2e} rad)",
            best.k1,
            best.k2,
            best.settle_time_s.unwrap_or(f64::NAN),
            best.rms_vs_theory_rad
        ));
    }
    Ok(rep)
}

/// The file next to the figures that holds their numbers ([`numbers_text`]).
pub const NUMBERS_FILE: &str = "numbers.txt";

/// The numbers of `reports` as one text: each figure's id, then its lines indented. Only
/// [`FigReport::lines`], never the timing, so the text is the same on every run.
pub fn numbers_text(reports: &[FigReport]) -> String {
    let mut s = String::new();
    for r in reports {
        s.push_str(&r.id);
        s.push('\n');
        for l in &r.lines {
            s.push_str("  ");
            s.push_str(l);
            s.push('\n');
        }
    }
    s
}

/// Write [`numbers_text`] of `reports` to `out/numbers.txt`; returns its path.
pub fn write_numbers(reports: &[FigReport], out: &Path) -> Result<PathBuf> {
    let path = out.join(NUMBERS_FILE);
    std::fs::write(&path, numbers_text(reports))
        .map_err(crate::io_err(format!("write {}", path.display())))?;
    Ok(path)
}

/// Produce figure `id` (one of [`FIGURES`]) into `out`.
pub fn reproduce(id: &str, out: &Path) -> Result<FigReport> {
    std::fs::create_dir_all(out).map_err(crate::io_err(format!("create {}", out.display())))?;
    match id {
        "fig2" => fig2(out),
        "fig4" => fig4(out),
        "fig7" => fig7(out),
        "fig8" => fig8(out),
        "fig9" => fig9(out),
        "fig10" => fig10(out),
        "fig11" => fig11(out),
        "fig12" => design::fig12(out),
        other => Err(LabError::input(format!(
            "unknown figure '{other}'; valid: {}, all",
            FIGURES.join(", ")
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_model_has_the_h_squared_input() {
        let e = euler_response(Plant::ankle_physical(), H, [0.0; 2], 1.0, 2);
        assert!((e[1].1 - H * H).abs() < 1e-15);
    }

    #[test]
    fn unknown_figure_is_an_input_error() {
        let e = reproduce("fig3", &std::env::temp_dir()).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("fig2"));
    }

    #[test]
    fn contact_angle_is_just_past_half_pi() {
        let c = contact_angle(&AnkleConfig::default());
        assert!((c - (-0.05f64).acos()).abs() < 1e-12 && c > std::f64::consts::FRAC_PI_2);
    }
}
