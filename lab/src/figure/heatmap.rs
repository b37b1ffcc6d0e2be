//! The gain-sweep heat map: a grid of values over K₁ × K₂ with a colour bar
//! (fig 11, `sweep`), drawn with the same backends as the figures.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{finite_range, pad, perr, with_caption};
use crate::Result;

/// A grid of values over `xs × ys` (cell centres), e.g. settle time over K₁ × K₂.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatMap {
    /// Title.
    pub title: String,
    /// x label with units.
    pub x_label: String,
    /// y label with units.
    pub y_label: String,
    /// Colour-bar label with units.
    pub value_label: String,
    /// Cell centres along x (ascending).
    pub xs: Vec<f64>,
    /// Cell centres along y (ascending).
    pub ys: Vec<f64>,
    /// `values[iy][ix]`; `None` = no value (drawn grey with a cross: unstable / diverged).
    pub values: Vec<Vec<Option<f64>>>,
    /// Colour on a log10 scale.
    pub log: bool,
    /// Points to mark `(x, y, label)` (e.g. the paper's K).
    pub marks: Vec<(f64, f64, String)>,
    /// Caption lines.
    pub caption: Vec<String>,
    /// Size in px.
    pub size: (u32, u32),
}

/// A viridis-like colour for `f ∈ [0, 1]`.
pub fn colormap(f: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let f = if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = f * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let t = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + t * (q - p)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn edges(c: &[f64]) -> Vec<f64> {
    match c.len() {
        0 => vec![0.0, 1.0],
        1 => vec![
            c[0] - 0.5 * c[0].abs().max(1.0),
            c[0] + 0.5 * c[0].abs().max(1.0),
        ],
        n => {
            let mut e = Vec::with_capacity(n + 1);
            e.push(c[0] - (c[1] - c[0]) / 2.0);
            for i in 0..n - 1 {
                e.push((c[i] + c[i + 1]) / 2.0);
            }
            e.push(c[n - 1] + (c[n - 1] - c[n - 2]) / 2.0);
            e
        }
    }
}

fn draw_heatmap<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, hm: &HeatMap) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (w, _) = root.dim_in_pixel();
    let top = with_caption(root, &hm.caption)?
        .titled(&hm.title, ("sans-serif", 24))
        .map_err(perr)?;
    let (main, bar) = top.split_horizontally(w.saturating_sub(150));
    let xe = edges(&hm.xs);
    let ye = edges(&hm.ys);
    let tf = |v: f64| if hm.log { v.max(1e-300).log10() } else { v };
    let vr =
        finite_range(hm.values.iter().flatten().flatten().map(|v| tf(*v))).unwrap_or((0.0, 1.0));
    let vr = if vr.1 > vr.0 { vr } else { pad(vr) };
    let norm = |v: f64| (tf(v) - vr.0) / (vr.1 - vr.0);
    let mut chart = ChartBuilder::on(&main)
        .margin(10)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(xe[0]..xe[xe.len() - 1], ye[0]..ye[ye.len() - 1])
        .map_err(perr)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(hm.x_label.as_str())
        .y_desc(hm.y_label.as_str())
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()
        .map_err(perr)?;
    let mut cells = Vec::new();
    let mut crosses = Vec::new();
    for (iy, row) in hm.values.iter().enumerate().take(hm.ys.len()) {
        for (ix, v) in row.iter().enumerate().take(hm.xs.len()) {
            let r = [(xe[ix], ye[iy]), (xe[ix + 1], ye[iy + 1])];
            match v {
                Some(v) if v.is_finite() => {
                    cells.push(Rectangle::new(r, colormap(norm(*v)).filled()))
                }
                _ => {
                    cells.push(Rectangle::new(r, RGBColor(200, 200, 200).filled()));
                    crosses.push((hm.xs[ix], hm.ys[iy]));
                }
            }
        }
    }
    chart.draw_series(cells).map_err(perr)?;
    chart
        .draw_series(
            crosses
                .into_iter()
                .map(|p| Cross::new(p, 5, BLACK.stroke_width(1))),
        )
        .map_err(perr)?;
    for (x, y, label) in &hm.marks {
        chart
            .draw_series(std::iter::once(Circle::new(
                (*x, *y),
                7,
                RED.stroke_width(3),
            )))
            .map_err(perr)?;
        chart
            .draw_series(std::iter::once(Text::new(
                label.clone(),
                (*x, *y),
                TextStyle::from(("sans-serif", 16)).color(&RED),
            )))
            .map_err(perr)?;
    }
    // Colour bar.
    let mut cb = ChartBuilder::on(&bar)
        .margin(10)
        .margin_top(30)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, vr.0..vr.1)
        .map_err(perr)?;
    let desc = if hm.log {
        format!("log10 {}", hm.value_label)
    } else {
        hm.value_label.clone()
    };
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(desc.as_str())
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .draw()
        .map_err(perr)?;
    let nseg = 100;
    cb.draw_series((0..nseg).map(|i| {
        let a = vr.0 + (vr.1 - vr.0) * i as f64 / nseg as f64;
        let b = vr.0 + (vr.1 - vr.0) * (i + 1) as f64 / nseg as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            colormap((i as f64 + 0.5) / nseg as f64).filled(),
        )
    }))
    .map_err(perr)?;
    Ok(())
}

impl super::Drawable for HeatMap {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw_heatmap(root, self)
    }
}

/// Render a heat map to PNG (and SVG).
pub fn render_heatmap(hm: &HeatMap, png: &Path, svg: Option<&Path>) -> Result<()> {
    super::render_to(hm, png, svg)
}
