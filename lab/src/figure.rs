//! A small declarative figure model and its `plotters` renderer (PNG via the bitmap backend,
//! SVG via the SVG backend).
//!
//! A [`Figure`] is a stack of [`Panel`]s sharing the x axis (time, s), each with line / dashed /
//! step / point [`Series`], shaded vertical [`Band`]s ("controller in charge") and a legend, plus
//! caption lines under the plot (used for the ODE − theory RMS / peak). Series are clipped to a
//! panel's fixed y range when one is given (so a diverging open-loop theory does not squash the
//! ODE trace). [`HeatMap`] draws the gain-sweep grid with a colour bar.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{LabError, Result};

mod heatmap;
pub use heatmap::{colormap, render_heatmap, HeatMap};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Solid polyline.
    Line,
    /// Dashed polyline.
    Dashed,
    /// Zero-order hold: value `y_k` held over `[x_k, x_{k+1})`.
    Step,
    /// Markers only.
    Points,
}

/// One data series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label (empty: not in the legend).
    pub label: String,
    /// `(x, y)` points in x order.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Style.
    pub style: Style,
    /// Stroke width (px).
    pub width: u32,
}

impl Series {
    /// A series with width 2.
    pub fn new(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        color: RGBColor,
        style: Style,
    ) -> Self {
        Series {
            label: label.into(),
            points,
            color,
            style,
            width: 2,
        }
    }
}

/// A shaded x interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Start x.
    pub from: f64,
    /// End x.
    pub to: f64,
    /// Label (legend, once per distinct label).
    pub label: String,
    /// Colour (drawn translucent).
    pub color: RGBColor,
}

/// A horizontal reference line.
#[derive(Debug, Clone, PartialEq)]
pub struct HLine {
    /// y value.
    pub y: f64,
    /// Legend label (empty: none).
    pub label: String,
    /// Colour.
    pub color: RGBColor,
}

/// One chart of a figure.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// y axis label with units.
    pub y_label: String,
    /// Data.
    pub series: Vec<Series>,
    /// Shaded intervals.
    pub bands: Vec<Band>,
    /// Reference lines.
    pub hlines: Vec<HLine>,
    /// Fixed y range (series are clipped to it); `None` = fit the data.
    pub y_range: Option<(f64, f64)>,
    /// Relative height (default 1 when 0).
    pub weight: u32,
    /// Title over the chart (empty: none). Used by the zoom panels, which have their own x axis.
    pub title: String,
    /// Fixed x range of this panel alone (zoom panels); `None` = the figure's shared x range.
    pub x_range: Option<(f64, f64)>,
}

/// A figure: panels stacked over a shared x axis, then an optional row of zoom panels side by
/// side (each with its own x range), and caption lines.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title.
    pub title: String,
    /// x axis label with units.
    pub x_label: String,
    /// Fixed x range; `None` = fit the data.
    pub x_range: Option<(f64, f64)>,
    /// Panels, top to bottom.
    pub panels: Vec<Panel>,
    /// Zoom panels, left to right in one row under the panels (each sets its own `x_range`).
    pub zooms: Vec<Panel>,
    /// Relative height of the zoom row against the panels' weights (default 2 when 0).
    pub zoom_weight: u32,
    /// Caption lines printed under the plot.
    pub caption: Vec<String>,
    /// Size in px.
    pub size: (u32, u32),
}

impl Figure {
    /// An empty figure, 1200 × 800.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>) -> Self {
        Figure {
            title: title.into(),
            x_label: x_label.into(),
            x_range: None,
            panels: Vec::new(),
            zooms: Vec::new(),
            zoom_weight: 0,
            caption: Vec::new(),
            size: (1200, 800),
        }
    }
}

/// Colours used across the figures.
pub mod colors {
    use plotters::style::RGBColor;
    /// ODE trace.
    pub const ODE: RGBColor = RGBColor(31, 119, 180);
    /// Theory.
    pub const THEORY: RGBColor = RGBColor(214, 39, 40);
    /// Torque.
    pub const TORQUE: RGBColor = RGBColor(44, 160, 44);
    /// Penetration.
    pub const PENETRATION: RGBColor = RGBColor(148, 103, 189);
    /// Extra series.
    pub const EXTRA: [RGBColor; 6] = [
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    /// Shading of the controllers in charge, cycled.
    pub const BANDS: [RGBColor; 5] = [
        RGBColor(255, 187, 120),
        RGBColor(152, 223, 138),
        RGBColor(174, 199, 232),
        RGBColor(197, 176, 213),
        RGBColor(255, 152, 150),
    ];
}

fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let mut r: Option<(f64, f64)> = None;
    for v in vals.filter(|v| v.is_finite()) {
        r = Some(match r {
            None => (v, v),
            Some((a, b)) => (a.min(v), b.max(v)),
        });
    }
    r
}

fn pad((a, b): (f64, f64)) -> (f64, f64) {
    let span = b - a;
    if span.abs() < 1e-300 {
        let d = if a.abs() > 0.0 { a.abs() * 0.1 } else { 1.0 };
        (a - d, b + d)
    } else {
        (a - 0.05 * span, b + 0.05 * span)
    }
}

/// Step transform: each `(x_k, y_k)` held until `x_{k+1}`.
fn steps(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(p.len() * 2);
    for (i, &(x, y)) in p.iter().enumerate() {
        out.push((x, y));
        if let Some(&(nx, _)) = p.get(i + 1) {
            out.push((nx, y));
        }
    }
    out
}

/// Split a polyline into the pieces inside `[lo, hi]` (interpolating the crossings); non-finite
/// points break the line.
pub fn clip(p: &[(f64, f64)], lo: f64, hi: f64) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let inside = |y: f64| y.is_finite() && y >= lo && y <= hi;
    let cross = |a: (f64, f64), b: (f64, f64), y: f64| {
        let f = (y - a.1) / (b.1 - a.1);
        (a.0 + f * (b.0 - a.0), y)
    };
    for (i, &pt) in p.iter().enumerate() {
        let prev = if i > 0 { Some(p[i - 1]) } else { None };
        match (prev, inside(pt.1)) {
            (_, true) => {
                if let Some(q) = prev {
                    if !inside(q.1) && q.1.is_finite() {
                        let y = if q.1 > hi { hi } else { lo };
                        cur.push(cross(q, pt, y));
                    }
                }
                cur.push(pt);
            }
            (Some(q), false) => {
                if inside(q.1) && pt.1.is_finite() {
                    let y = if pt.1 > hi { hi } else { lo };
                    cur.push(cross(q, pt, y));
                }
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
            (None, false) => {}
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn perr<E: std::fmt::Debug>(e: E) -> LabError {
    LabError::Plot(format!("{e:?}"))
}

/// Fill `root` white and write `caption` along its bottom, one line each; the area above
/// it is left for the plot.
fn with_caption<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    caption: &[String],
) -> Result<DrawingArea<DB, Shift>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(perr)?;
    let (_, h) = root.dim_in_pixel();
    let cap_h = (caption.len() as u32) * 22 + if caption.is_empty() { 0 } else { 12 };
    let (above, cap_area) = root.split_vertically(h.saturating_sub(cap_h).max(100));
    for (i, line) in caption.iter().enumerate() {
        cap_area
            .draw_text(
                line,
                &TextStyle::from(("sans-serif", 17)).color(&BLACK),
                (20, 6 + 22 * i as i32),
            )
            .map_err(perr)?;
    }
    Ok(above)
}

fn draw_figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let plot_area = with_caption(root, &fig.caption)?
        .titled(&fig.title, ("sans-serif", 26))
        .map_err(perr)?;
    let x_range = fig
        .x_range
        .or_else(|| {
            finite_range(
                fig.panels
                    .iter()
                    .flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0))),
            )
        })
        .unwrap_or((0.0, 1.0));
    let x_range = if x_range.1 > x_range.0 {
        x_range
    } else {
        pad(x_range)
    };
    let zoom_w = match (fig.zooms.is_empty(), fig.zoom_weight) {
        (true, _) => 0,
        (false, 0) => 2,
        (false, w) => w,
    };
    let weights: Vec<u32> = fig.panels.iter().map(|p| p.weight.max(1)).collect();
    let total: u32 = (weights.iter().sum::<u32>() + zoom_w).max(1);
    let (_, ph) = plot_area.dim_in_pixel();
    let (main, zoom_row) = if zoom_w == 0 {
        (plot_area, None)
    } else {
        let (a, b) = plot_area.split_vertically(ph * (total - zoom_w) / total);
        (a, Some(b))
    };
    let main_total = weights.iter().sum::<u32>().max(1);
    let (_, mh) = main.dim_in_pixel();
    let mut rest = main;
    let n = fig.panels.len();
    for (i, panel) in fig.panels.iter().enumerate() {
        let area = if i + 1 == n {
            rest.clone()
        } else {
            let hh = mh * weights[i] / main_total;
            let (a, b) = rest.split_vertically(hh);
            rest = b;
            a
        };
        let last = i + 1 == n;
        draw_panel(
            &area,
            panel,
            panel.x_range.unwrap_or(x_range),
            last.then_some(fig.x_label.as_str()),
        )?;
    }
    if let Some(row) = zoom_row {
        let (rw, _) = row.dim_in_pixel();
        let k = fig.zooms.len() as u32;
        let mut rest = row;
        for (i, z) in fig.zooms.iter().enumerate() {
            let area = if i as u32 + 1 == k {
                rest.clone()
            } else {
                let (a, b) = rest.split_horizontally(rw / k);
                rest = b;
                a
            };
            let zr = z.x_range.unwrap_or(x_range);
            draw_panel(&area, z, zr, Some(fig.x_label.as_str()))?;
        }
    }
    Ok(())
}

/// One chart on `area` over `x_range`; the x axis is labelled when `x_label` is given.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x_range: (f64, f64),
    x_label: Option<&str>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let titled;
    let area = if panel.title.is_empty() {
        area
    } else {
        titled = area
            .titled(&panel.title, ("sans-serif", 15))
            .map_err(perr)?;
        &titled
    };
    let y_range = panel
        .y_range
        .or_else(|| {
            finite_range(
                panel
                    .series
                    .iter()
                    .flat_map(|s| s.points.iter().map(|q| q.1))
                    .chain(panel.hlines.iter().map(|l| l.y)),
            )
            .map(pad)
        })
        .unwrap_or((-1.0, 1.0));
    let y_range = if y_range.1 > y_range.0 {
        y_range
    } else {
        pad(y_range)
    };
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .margin_right(24)
        .x_label_area_size(if x_label.is_some() { 45 } else { 25 })
        .y_label_area_size(85)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(perr)?;
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(WHITE.mix(0.0));
    if let Some(x) = x_label {
        mesh.x_desc(x);
    }
    mesh.draw().map_err(perr)?;
    let mut seen: Vec<String> = Vec::new();
    for b in panel
        .bands
        .iter()
        .filter(|b| b.to > x_range.0 && b.from < x_range.1)
    {
        let c = b.color;
        let fill = c.mix(0.35).filled();
        let r = chart
            .draw_series(std::iter::once(Rectangle::new(
                [
                    (b.from.max(x_range.0), y_range.0),
                    (b.to.min(x_range.1), y_range.1),
                ],
                fill,
            )))
            .map_err(perr)?;
        if !b.label.is_empty() && !seen.contains(&b.label) {
            seen.push(b.label.clone());
            r.label(b.label.as_str()).legend(move |(x, y)| {
                Rectangle::new([(x, y - 6), (x + 20, y + 6)], c.mix(0.5).filled())
            });
        }
    }
    for l in &panel.hlines {
        let c = l.color;
        let r = chart
            .draw_series(DashedLineSeries::new(
                vec![(x_range.0, l.y), (x_range.1, l.y)],
                6,
                4,
                c.stroke_width(1),
            ))
            .map_err(perr)?;
        if !l.label.is_empty() {
            r.label(l.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(1))
            });
        }
    }
    for s in &panel.series {
        let pts = if s.style == Style::Step {
            steps(&s.points)
        } else {
            s.points.clone()
        };
        let pieces = clip(&pts, y_range.0, y_range.1);
        let style = s.color.stroke_width(s.width);
        let mut labelled = s.label.is_empty();
        let c = s.color;
        let w = s.width;
        let st = s.style;
        for piece in pieces {
            let anno = match s.style {
                Style::Line | Style::Step => chart
                    .draw_series(LineSeries::new(piece, style))
                    .map_err(perr)?,
                Style::Dashed => chart
                    .draw_series(DashedLineSeries::new(piece, 8, 5, style))
                    .map_err(perr)?,
                Style::Points => chart
                    .draw_series(piece.into_iter().map(|p| Circle::new(p, 3, c.filled())))
                    .map_err(perr)?,
            };
            if !labelled {
                labelled = true;
                anno.label(s.label.as_str()).legend(move |(x, y)| {
                    if st == Style::Points {
                        PathElement::new(vec![(x + 8, y), (x + 12, y)], c.stroke_width(6))
                    } else {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(w))
                    }
                });
            }
        }
    }
    let has_legend = panel.series.iter().any(|s| !s.label.is_empty())
        || panel.bands.iter().any(|b| !b.label.is_empty())
        || panel.hlines.iter().any(|l| !l.label.is_empty());
    if has_legend {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(perr)?;
    }
    Ok(())
}

fn ensure_parent(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(crate::io_err(format!("create {}", dir.display())))?;
    }
    Ok(())
}

/// What the backends draw: a [`Figure`] or a [`HeatMap`], at its pixel size.
trait Drawable {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static;
}

impl Drawable for Figure {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw_figure(root, self)
    }
}

/// Render `d` to a PNG at `png`, and to an SVG at `svg` when given.
fn render_to(d: &impl Drawable, png: &Path, svg: Option<&Path>) -> Result<()> {
    ensure_parent(png)?;
    {
        let root = BitMapBackend::new(png, d.size()).into_drawing_area();
        d.draw(&root)?;
        root.present().map_err(perr)?;
    }
    if let Some(svg) = svg {
        ensure_parent(svg)?;
        let root = SVGBackend::new(svg, d.size()).into_drawing_area();
        d.draw(&root)?;
        root.present().map_err(perr)?;
    }
    Ok(())
}

/// Render `fig` to a PNG at `png`, and to an SVG at `svg` when given.
pub fn render(fig: &Figure, png: &Path, svg: Option<&Path>) -> Result<()> {
    render_to(fig, png, svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_splits_and_interpolates() {
        let p = [
            (0.0, 0.0),
            (1.0, 2.0),
            (2.0, 0.0),
            (3.0, f64::NAN),
            (4.0, 0.5),
        ];
        let c = clip(&p, -1.0, 1.0);
        assert_eq!(c.len(), 3);
        assert_eq!(c[0], vec![(0.0, 0.0), (0.5, 1.0)]);
        assert_eq!(c[1], vec![(1.5, 1.0), (2.0, 0.0)]);
        assert_eq!(c[2], vec![(4.0, 0.5)]);
    }

    #[test]
    fn steps_hold_values() {
        assert_eq!(
            steps(&[(0.0, 1.0), (1.0, 2.0)]),
            vec![(0.0, 1.0), (1.0, 1.0), (1.0, 2.0)]
        );
    }

    #[test]
    fn colormap_ends() {
        assert_eq!(colormap(0.0), RGBColor(68, 1, 84));
        assert_eq!(colormap(1.0), RGBColor(253, 231, 37));
        assert_eq!(colormap(f64::NAN), RGBColor(68, 1, 84));
    }
}
