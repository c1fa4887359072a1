//! Figures for the Acrobot study, drawn with plotters.
//!
//! * [`save_panels`]: a grid of line-plot panels ([`Panel`] of [`Series`]) with
//!   reference lines and shaded intervals, as SVG or PNG (by file extension).
//! * [`animate_acrobot`]: a GIF of the two links with a fading tip trace, next to
//!   θ1(t), θ2(t) drawn up to the current frame (like the course notebook's animation).
//!
//! Text uses the bundled DejaVu Sans (no system fonts needed).

mod anim;
mod font;
mod plot;

pub use anim::{animate_acrobot, AnimOptions};
pub use plot::{palette, save_panels, HLine, LineStyle, Panel, Series, Shade};

use thiserror::Error;

/// Why a figure could not be written.
#[derive(Debug, Error)]
pub enum VizError {
    #[error("cannot draw {path}: {reason}")]
    Draw { path: String, reason: String },
    #[error("unsupported figure extension for {0} (use .svg, .png or .gif)")]
    Extension(String),
    #[error("invalid figure data: {0}")]
    Data(String),
}

pub(crate) fn draw_err<E: std::fmt::Display>(path: &std::path::Path) -> impl Fn(E) -> VizError + '_ {
    move |e| VizError::Draw { path: path.display().to_string(), reason: e.to_string() }
}
