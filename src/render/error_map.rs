//! Per-vertex error as colour (matplotlib's viridis, through plotters' colour maps:
//! readable by colour-blind people and in grey) and the legend that says what each
//! colour means in mm.

use image::RgbaImage;
use plotters::prelude::*;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};

/// The errors a colour map spans: 0 to `max_mm`, anything above drawn as `max_mm`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorScale {
    pub max_mm: f64,
}

impl ErrorScale {
    /// A scale that shows `errors_mm` well: its 95th percentile rounded up to 1, 2 or
    /// 5 times a power of ten (at least 0.1 mm), so a few far vertices do not wash the
    /// rest out and two fits of one kind usually share a scale.
    pub fn for_errors(errors_mm: &[f64]) -> ErrorScale {
        let mut e: Vec<f64> = errors_mm
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .collect();
        if e.is_empty() {
            return ErrorScale { max_mm: 1.0 };
        }
        let k = (e.len() * 95 / 100).min(e.len() - 1);
        let p95 = *e.select_nth_unstable_by(k, f64::total_cmp).1;
        let p95 = p95.max(0.1);
        let decade = 10f64.powf(p95.log10().floor());
        let max_mm = [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|m| m * decade)
            .find(|&m| m >= p95 * (1.0 - 1e-12))
            .unwrap_or(10.0 * decade);
        ErrorScale { max_mm }
    }
}

/// The colour of each error (RGB in 0..1) on `scale`.
pub fn error_colors(errors_mm: &[f64], scale: ErrorScale) -> Vec<[f32; 3]> {
    errors_mm
        .iter()
        .map(|&e| {
            let t = if e.is_finite() {
                (e / scale.max_mm).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let RGBColor(r, g, b) = ViridisRGB.get_color(t as f32);
            [r, g, b].map(|c| c as f32 / 255.0)
        })
        .collect()
}

/// A vertical colour bar `height` px tall, 0 at the bottom and `scale.max_mm` at the
/// top (labelled "≥" there: larger errors share its colour), with ticks in mm and
/// `title` above it. Without a font (see [`super::plot`]) the bar is drawn unlabelled.
pub fn error_legend(height: u32, scale: ErrorScale, title: &str) -> Result<RgbaImage, String> {
    let width = 150;
    super::plot::draw(width, height, |root, labels| {
        let (top, bottom) = (40i32, height as i32 - 20);
        let (x0, x1) = (20i32, 50i32);
        let span = (bottom - top).max(1);
        for y in top..=bottom {
            let t = f64::from(bottom - y) / f64::from(span);
            let c = ViridisRGB.get_color(t as f32);
            root.draw(&Rectangle::new([(x0, y), (x1, y + 1)], c.filled()))
                .map_err(|e| e.to_string())?;
        }
        root.draw(&Rectangle::new(
            [(x0, top), (x1, bottom)],
            BLACK.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?;
        if labels {
            let font = ("sans-serif", 14).into_font();
            root.draw(&Text::new(title.to_string(), (8, 10), font.clone()))
                .map_err(|e| e.to_string())?;
            for k in 0..=4 {
                let v = scale.max_mm * k as f64 / 4.0;
                let y = bottom - span * k / 4;
                root.draw(&PathElement::new([(x1, y), (x1 + 6, y)], BLACK))
                    .map_err(|e| e.to_string())?;
                let prefix = if k == 4 { "≥ " } else { "" };
                let text = format!("{prefix}{} mm", trim(v));
                root.draw(&Text::new(text, (x1 + 10, y - 7), font.clone()))
                    .map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    })
}

/// `v` with no more decimals than it needs (0.25, 1, 2.5).
fn trim(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_rounds_the_95th_percentile_up_to_one_two_or_five() {
        let scale = |p95: f64| {
            let mut e = vec![0.0; 95];
            e.extend([p95; 4]);
            e.push(1e6);
            ErrorScale::for_errors(&e).max_mm
        };
        for (p95, want) in [
            (0.3, 0.5),
            (0.9, 1.0),
            (1.0, 1.0),
            (1.7, 2.0),
            (3.2, 5.0),
            (7.0, 10.0),
            (0.01, 0.1),
        ] {
            assert!((scale(p95) - want).abs() < 1e-12, "{p95}: {}", scale(p95));
        }
    }

    #[test]
    fn colours_run_from_dark_to_bright_and_clamp_above_the_scale() {
        let s = ErrorScale { max_mm: 2.0 };
        let c = error_colors(&[0.0, 1.0, 2.0, 50.0, f64::NAN], s);
        let lum = |c: [f32; 3]| 0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2];
        assert!(lum(c[0]) < lum(c[1]) && lum(c[1]) < lum(c[2]));
        assert_eq!(c[2], c[3]);
        assert_eq!(c[2], c[4]);
    }

    #[test]
    fn the_legend_is_the_bar_from_dark_to_bright() {
        let img = error_legend(300, ErrorScale { max_mm: 5.0 }, "error").unwrap();
        assert_eq!(img.height(), 300);
        let at = |y: u32| {
            let p = img.get_pixel(35, y).0;
            p[0] as u32 + p[1] as u32 + p[2] as u32
        };
        // Top of the bar (the largest error) is brighter than its bottom.
        assert!(at(45) > at(275), "{} vs {}", at(45), at(275));
    }
}
