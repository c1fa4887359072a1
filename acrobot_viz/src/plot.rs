//! Multi-panel line plots.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{draw_err, font, VizError};

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LineStyle {
    #[default]
    Solid,
    Dashed,
    Points,
}

/// One named (x, y) curve.
#[derive(Clone, Debug, Default)]
pub struct Series {
    pub name: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Palette index or explicit RGB; `None` takes the next palette colour.
    pub color: Option<(u8, u8, u8)>,
    pub style: LineStyle,
}

impl Series {
    pub fn line(name: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self { name: name.into(), x, y, ..Default::default() }
    }
    pub fn dashed(name: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self { style: LineStyle::Dashed, ..Self::line(name, x, y) }
    }
    pub fn points(name: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self { style: LineStyle::Points, ..Self::line(name, x, y) }
    }
    pub fn with_color(mut self, rgb: (u8, u8, u8)) -> Self {
        self.color = Some(rgb);
        self
    }
}

/// A horizontal reference line (e.g. the upright height, torque limits).
#[derive(Clone, Debug)]
pub struct HLine {
    pub y: f64,
    pub label: String,
    pub color: (u8, u8, u8),
}

impl HLine {
    pub fn new(y: f64, label: impl Into<String>) -> Self {
        Self { y, label: label.into(), color: (200, 30, 30) }
    }
}

/// A shaded x-interval (e.g. a controller mode).
#[derive(Clone, Debug)]
pub struct Shade {
    pub x0: f64,
    pub x1: f64,
    pub label: String,
    pub color: (u8, u8, u8),
}

/// One subplot.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub hlines: Vec<HLine>,
    pub shades: Vec<Shade>,
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
}

impl Panel {
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self { title: title.into(), x_label: x_label.into(), y_label: y_label.into(), ..Default::default() }
    }
    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }
    pub fn hline(mut self, h: HLine) -> Self {
        self.hlines.push(h);
        self
    }
    pub fn shade(mut self, s: Shade) -> Self {
        self.shades.push(s);
        self
    }
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }
}

/// A colour-blind-friendly palette (Okabe–Ito order).
pub fn palette(i: usize) -> (u8, u8, u8) {
    const P: [(u8, u8, u8); 8] = [
        (0, 114, 178),
        (213, 94, 0),
        (0, 158, 115),
        (204, 121, 167),
        (230, 159, 0),
        (86, 180, 233),
        (120, 120, 120),
        (240, 228, 66),
    ];
    P[i % P.len()]
}

/// Draw `panels` on a grid with `columns` columns into `path` (.svg or .png).
pub fn save_panels(path: &Path, title: &str, panels: &[Panel], columns: usize) -> Result<(), VizError> {
    font::ensure();
    if panels.is_empty() {
        return Err(VizError::Data("no panels to draw".into()));
    }
    for p in panels {
        for s in &p.series {
            if s.x.len() != s.y.len() {
                return Err(VizError::Data(format!(
                    "series `{}` has {} x and {} y values",
                    s.name,
                    s.x.len(),
                    s.y.len()
                )));
            }
        }
    }
    let columns = columns.clamp(1, panels.len());
    let rows = panels.len().div_ceil(columns);
    let size = (560 * columns as u32, 360 * rows as u32 + if title.is_empty() { 0 } else { 40 });
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            std::fs::create_dir_all(parent).map_err(draw_err(path))?;
        }
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some("svg") => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw_grid(&root, title, panels, rows, columns).map_err(draw_err(path))?;
            root.present().map_err(draw_err(path))
        }
        Some("png") => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw_grid(&root, title, panels, rows, columns).map_err(draw_err(path))?;
            root.present().map_err(draw_err(path))
        }
        _ => Err(VizError::Extension(path.display().to_string())),
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw_grid<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    rows: usize,
    columns: usize,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let area = if title.is_empty() { root.clone() } else { root.titled(title, ("sans-serif", 26))? };
    let cells = area.split_evenly((rows, columns));
    for (panel, cell) in panels.iter().zip(cells.iter()) {
        draw_panel(cell, panel)?;
    }
    Ok(())
}

fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        None
    } else if hi - lo < 1e-12 {
        Some((lo - 0.5, hi + 0.5))
    } else {
        Some((lo, hi))
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> DrawResult<DB> {
    let xr =
        p.x_range.or_else(|| finite_range(p.series.iter().flat_map(|s| s.x.iter().copied()))).unwrap_or((0.0, 1.0));
    let yr = p
        .y_range
        .or_else(|| {
            finite_range(p.series.iter().flat_map(|s| s.y.iter().copied()).chain(p.hlines.iter().map(|h| h.y))).map(
                |(lo, hi)| {
                    let pad = 0.05 * (hi - lo);
                    (lo - pad, hi + pad)
                },
            )
        })
        .unwrap_or((0.0, 1.0));
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for s in &p.shades {
        let c = RGBColor(s.color.0, s.color.1, s.color.2);
        let r =
            chart.draw_series(std::iter::once(Rectangle::new([(s.x0, yr.0), (s.x1, yr.1)], c.mix(0.15).filled())))?;
        if !s.label.is_empty() {
            r.label(s.label.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], c.mix(0.3).filled()));
        }
    }
    let mut has_legend = p.shades.iter().any(|s| !s.label.is_empty());
    for h in &p.hlines {
        let c = RGBColor(h.color.0, h.color.1, h.color.2);
        let style = ShapeStyle::from(&c.mix(0.8)).stroke_width(1);
        let r = chart.draw_series(DashedLineSeries::new(vec![(xr.0, h.y), (xr.1, h.y)], 6, 4, style))?;
        if !h.label.is_empty() {
            has_legend = true;
            r.label(h.label.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
        }
    }
    for (i, s) in p.series.iter().enumerate() {
        let rgb = s.color.unwrap_or_else(|| palette(i));
        let c = RGBColor(rgb.0, rgb.1, rgb.2);
        let pts: Vec<(f64, f64)> =
            s.x.iter().zip(&s.y).filter(|(x, y)| x.is_finite() && y.is_finite()).map(|(x, y)| (*x, *y)).collect();
        let style = ShapeStyle::from(&c).stroke_width(2);
        let r = match s.style {
            LineStyle::Solid => chart.draw_series(LineSeries::new(pts, style))?,
            LineStyle::Dashed => chart.draw_series(DashedLineSeries::new(pts, 8, 5, style))?,
            LineStyle::Points => chart.draw_series(pts.into_iter().map(|pt| Circle::new(pt, 2, c.filled())))?,
        };
        if !s.name.is_empty() {
            has_legend = true;
            r.label(s.name.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], ShapeStyle::from(&c).stroke_width(2))
            });
        }
    }
    if has_legend {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 12))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}
