//! What every figure shares: the embedded font, the colours, the two output formats.
//!
//! Text is laid out and rasterised by `ab_glyph` from a DejaVu Sans subset compiled into the
//! binary (`orchestrator/fonts/`, licence beside it), so plotting needs no system font library.
//! A figure is a [`Figure`]: one `draw` generic over the plotters backend, run once into an SVG
//! file and once into an RGB buffer (text drawn by the `crisp` wrapper) that the
//! `png` crate encodes.

use super::crisp::Crisp;
use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// The font family name the figures ask for.
pub const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../../fonts/DejaVuSans-subset.ttf");

/// Registers the embedded font with plotters (once per process).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The bytes are compiled in and checked by a test, so this cannot fail at run time.
            let _ = plotters::style::register_font(FONT, style, FONT_BYTES);
        }
    });
}

/// The fire (uav 0).
pub const TARGET: RGBColor = RGBColor(214, 39, 40);
/// Radio links.
pub const LINK: RGBColor = RGBColor(60, 60, 60);
/// Marks of scheduled switches.
pub const SWITCH: RGBColor = RGBColor(31, 119, 180);
/// Departed UAVs.
pub const GONE: RGBColor = RGBColor(190, 190, 190);
/// Marks of rejoins (a kill's are the fire's red).
pub const REJOIN: RGBColor = RGBColor(0, 120, 60);

/// A tick label: whole numbers without a decimal (`-40`, not `-40.0`), others with the digits
/// they need (`0.25`).
pub fn tick(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        let r = v.round();
        // No "-0".
        return format!("{}", if r == 0.0 { 0.0 } else { r });
    }
    let s = format!("{v:.3}");
    s.trim_end_matches('0').to_string()
}

/// UAV k's colour (tab10 without its red, which is the fire's).
pub fn uav_colour(uav: u16) -> RGBColor {
    const P: [RGBColor; 9] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    P[(uav.max(1) as usize - 1) % P.len()]
}

/// Text of a size, in the embedded font.
pub fn text(size: u32) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).color(&BLACK)
}

/// Legends list at most this many UAVs (ring128 would fill the figure).
pub const LEGEND_UAVS: u16 = 12;

/// A figure drawn the same way into any backend.
pub trait Figure {
    /// Pixel size.
    fn size(&self) -> (u32, u32);
    /// Draws onto a filled root area.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static;
}

/// Writes `DIR/STEM.svg` and `DIR/STEM.png`; returns both paths.
pub fn save(fig: &impl Figure, dir: &Path, stem: &str) -> Result<Vec<PathBuf>> {
    register_font();
    let (w, h) = fig.size();
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        fig.draw(&root).with_context(|| format!("drawing {}", svg.display()))?;
        root.present().with_context(|| format!("cannot write {}", svg.display()))?;
    }
    let png = dir.join(format!("{stem}.png"));
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let font = ab_glyph::FontRef::try_from_slice(FONT_BYTES).context("the embedded font")?;
        let backend = Crisp { inner: BitMapBackend::with_buffer(&mut buf, (w, h)), font };
        let root = backend.into_drawing_area();
        root.fill(&WHITE)?;
        fig.draw(&root).with_context(|| format!("drawing {}", png.display()))?;
        root.present()?;
    }
    write_png(&png, w, h, &buf).with_context(|| format!("cannot write {}", png.display()))?;
    Ok(vec![svg, png])
}

fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    let mut writer = enc.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(())
}

/// At most about `max` points of a series, keeping each bucket's extremes (spikes survive).
pub fn thin(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    let k = points.len().div_ceil(max.max(2) / 2).max(1);
    if k <= 1 {
        return points.to_vec();
    }
    let mut out = Vec::with_capacity(2 * points.len() / k + 2);
    for chunk in points.chunks(k) {
        let lo = chunk.iter().enumerate().min_by(|a, b| a.1 .1.total_cmp(&b.1 .1)).map(|x| x.0).unwrap_or(0);
        let hi = chunk.iter().enumerate().max_by(|a, b| a.1 .1.total_cmp(&b.1 .1)).map(|x| x.0).unwrap_or(0);
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out
}

/// A log axis range covering the positive values of `ys` (clamped below at `floor`).
pub fn log_range(ys: impl Iterator<Item = f64>, floor: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for y in ys.filter(|y| y.is_finite() && *y > 0.0) {
        lo = lo.min(y);
        hi = hi.max(y);
    }
    if hi <= 0.0 {
        return (floor, 1.0);
    }
    let lo = (lo * 0.8).max(floor);
    (lo, (hi * 1.5).max(lo * 10.0))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_embedded_font_parses() {
        let ok = plotters::style::register_font(
            "embedded-font-check",
            plotters::style::FontStyle::Normal,
            super::FONT_BYTES,
        );
        assert!(ok.is_ok(), "orchestrator/fonts/DejaVuSans-subset.ttf is not a font ab_glyph reads");
    }

    #[test]
    fn ticks_read_whole_numbers_without_a_decimal() {
        assert_eq!(super::tick(&-40.0), "-40");
        assert_eq!(super::tick(&-0.0), "0");
        assert_eq!(super::tick(&0.25), "0.25");
        assert_eq!(super::tick(&12.5), "12.5");
    }

    #[test]
    fn thinning_keeps_the_extremes_of_each_bucket() {
        let pts: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, if i == 4321 { 99.0 } else { 1.0 })).collect();
        let thin = super::thin(&pts, 500);
        assert!(thin.len() <= 520, "{}", thin.len());
        assert!(thin.contains(&(4321.0, 99.0)), "the spike was dropped");
    }
}
