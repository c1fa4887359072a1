//! Registers the bundled DejaVu Sans with plotters' ab_glyph text backend once.

use std::sync::Once;

use plotters::style::FontStyle;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static INIT: Once = Once::new();

pub(crate) fn ensure() {
    INIT.call_once(|| {
        for family in ["sans-serif", "serif", "monospace"] {
            for style in [FontStyle::Normal, FontStyle::Bold, FontStyle::Italic, FontStyle::Oblique] {
                // Registration only fails on unparsable font data, which the bundled file is not.
                let _ = plotters::style::register_font(family, style, FONT);
            }
        }
    });
}
