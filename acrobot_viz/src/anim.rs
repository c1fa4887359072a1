//! GIF animation of the Acrobot: links, joints and a fading tip trace on the left,
//! θ1(t) and θ2(t) drawn up to the current frame on the right.

use std::path::Path;

use acrobot_sim::model::{link_positions, State};
use acrobot_sim::AcrobotParams;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{draw_err, font, VizError};

/// Animation settings.
#[derive(Clone, Debug)]
pub struct AnimOptions {
    /// Frames per second of the GIF (frames are sampled at this rate in simulated time).
    pub fps: u32,
    /// Length of the fading tip trace [s].
    pub trail_s: f64,
    /// Pixel size of the whole GIF.
    pub size: (u32, u32),
    pub title: String,
    /// Optional label per sample (e.g. the controller mode), shown on each frame.
    pub labels: Option<Vec<String>>,
    /// At most this many frames (the frame rate is lowered to fit).
    pub max_frames: usize,
}

impl Default for AnimOptions {
    fn default() -> Self {
        Self { fps: 20, trail_s: 2.0, size: (720, 320), title: "Acrobot".into(), labels: None, max_frames: 240 }
    }
}

/// Write a GIF of the run (t[k], x[k]) to `path`.
pub fn animate_acrobot(
    path: &Path,
    params: &AcrobotParams,
    t: &[f64],
    x: &[State],
    opts: &AnimOptions,
) -> Result<(), VizError> {
    font::ensure();
    if t.len() != x.len() || t.is_empty() {
        return Err(VizError::Data(format!(
            "animation needs matching non-empty t and x (got {} and {})",
            t.len(),
            x.len()
        )));
    }
    if let Some(l) = &opts.labels {
        if l.len() != t.len() {
            return Err(VizError::Data(format!("{} labels for {} samples", l.len(), t.len())));
        }
    }
    if opts.fps == 0 || opts.max_frames == 0 {
        return Err(VizError::Data("fps and max_frames must be > 0".into()));
    }
    if path.extension().and_then(|e| e.to_str()) != Some("gif") {
        return Err(VizError::Extension(path.display().to_string()));
    }
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            std::fs::create_dir_all(parent).map_err(draw_err(path))?;
        }
    }
    let (t0, t1) = (t[0], *t.last().expect("non-empty"));
    let mut dt_frame = 1.0 / opts.fps as f64;
    let span = (t1 - t0).max(0.0);
    if span / dt_frame > opts.max_frames as f64 {
        dt_frame = span / opts.max_frames as f64;
    }
    let n_frames = ((span / dt_frame).floor() as usize + 1).min(opts.max_frames.max(1));
    let delay_ms = (dt_frame * 1000.0).round().max(20.0) as u32;
    // Sample index for each frame time (the last sample at or before it).
    let frames: Vec<usize> = (0..n_frames)
        .map(|f| {
            let tf = t0 + f as f64 * dt_frame;
            t.partition_point(|&ti| ti <= tf + 1e-12).saturating_sub(1)
        })
        .collect();
    let tips: Vec<(f64, f64)> = x.iter().map(|s| link_positions(params, s)[1]).collect();
    let reach = (params.l1 + params.l2) * 1.15;
    let angle_range = x
        .iter()
        .flat_map(|s| [s[0], s[1]])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let angle_range = if angle_range.0.is_finite() { (angle_range.0 - 0.3, angle_range.1 + 0.3) } else { (-4.0, 4.0) };

    let root = BitMapBackend::gif(path, opts.size, delay_ms).map_err(draw_err(path))?.into_drawing_area();
    for &k in &frames {
        draw_frame(&root, params, t, x, &tips, k, reach, angle_range, opts).map_err(draw_err(path))?;
        root.present().map_err(draw_err(path))?;
    }
    Ok(())
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

#[allow(clippy::too_many_arguments)]
fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    params: &AcrobotParams,
    t: &[f64],
    x: &[State],
    tips: &[(f64, f64)],
    k: usize,
    reach: f64,
    angle_range: (f64, f64),
    opts: &AnimOptions,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let mut caption = format!("{}   t = {:.2} s", opts.title, t[k]);
    if let Some(l) = &opts.labels {
        caption.push_str(&format!("   mode: {}", l[k]));
    }
    let area = root.titled(&caption, ("sans-serif", 20))?;
    let (left, right) = area.split_horizontally(opts.size.0 * 45 / 100);

    let mut c = ChartBuilder::on(&left).margin(10).build_cartesian_2d(-reach..reach, -reach..reach)?;
    c.configure_mesh().disable_mesh().draw()?;
    // Fading tip trace over the last `trail_s` seconds.
    let start = t.partition_point(|&ti| ti < t[k] - opts.trail_s);
    let n = k.saturating_sub(start).max(1);
    for i in start..k {
        let alpha = 0.1 + 0.8 * ((i - start) as f64 / n as f64);
        c.draw_series(std::iter::once(PathElement::new(
            vec![tips[i], tips[i + 1]],
            ShapeStyle::from(&RGBColor(0, 158, 115).mix(alpha)).stroke_width(2),
        )))?;
    }
    let [(x1, y1), (x2, y2)] = link_positions(params, &x[k]);
    c.draw_series(std::iter::once(PathElement::new(
        vec![(0.0, 0.0), (x1, y1)],
        ShapeStyle::from(&RGBColor(0, 114, 178)).stroke_width(6),
    )))?;
    c.draw_series(std::iter::once(PathElement::new(
        vec![(x1, y1), (x2, y2)],
        ShapeStyle::from(&RGBColor(213, 94, 0)).stroke_width(6),
    )))?;
    c.draw_series([(0.0, 0.0), (x1, y1)].into_iter().map(|p| Circle::new(p, 6, BLACK.filled())))?;
    c.draw_series(std::iter::once(Circle::new((x2, y2), 7, RGBColor(0, 158, 115).filled())))?;
    let top = params.l1 + params.l2;
    c.draw_series(DashedLineSeries::new(
        vec![(-reach, top), (reach, top)],
        5,
        4,
        ShapeStyle::from(&RGBColor(200, 30, 30).mix(0.5)),
    ))?;

    let t_end = t.last().copied().unwrap_or(1.0).max(t[0] + 1e-9);
    let mut ch = ChartBuilder::on(&right)
        .margin(10)
        .caption("joint angles", ("sans-serif", 16))
        .x_label_area_size(30)
        .y_label_area_size(44)
        .build_cartesian_2d(t[0]..t_end, angle_range.0..angle_range.1)?;
    ch.configure_mesh()
        .light_line_style(WHITE)
        .x_desc("time [s]")
        .y_desc("angle [rad]")
        .label_style(("sans-serif", 12))
        .draw()?;
    // At most ~400 points per curve: the history is thinned, the current sample kept.
    let stride = (k / 400).max(1);
    let idx = || (0..=k).step_by(stride).chain(std::iter::once(k));
    let th1: Vec<(f64, f64)> = idx().map(|i| (t[i], x[i][0])).collect();
    let th2: Vec<(f64, f64)> = idx().map(|i| (t[i], x[i][1])).collect();
    ch.draw_series(LineSeries::new(th1, ShapeStyle::from(&RGBColor(0, 114, 178)).stroke_width(2)))?
        .label("θ1")
        .legend(|(a, b)| PathElement::new(vec![(a, b), (a + 16, b)], RGBColor(0, 114, 178)));
    ch.draw_series(LineSeries::new(th2, ShapeStyle::from(&RGBColor(213, 94, 0)).stroke_width(2)))?
        .label("θ2")
        .legend(|(a, b)| PathElement::new(vec![(a, b), (a + 16, b)], RGBColor(213, 94, 0)));
    ch.configure_series_labels().background_style(WHITE.mix(0.8)).label_font(("sans-serif", 12)).draw()?;
    Ok(())
}
