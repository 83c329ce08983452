//! The convergence plot (the paper's Fig. 7): best and mean E per generation, drawn with
//! plotters. Labels need a TrueType font: the first of `FACEMORPH_FONT` and a few usual
//! system paths that exists; without one the plot is drawn without text.

use std::sync::OnceLock;

use image::{RgbImage, RgbaImage};
use plotters::prelude::*;

use crate::ga::GenerationStats;

/// Where fonts usually are (Debian, Fedora and Arch, macOS, Windows).
const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Registers a font for plotters once; `false` when none was found.
pub(super) fn font() -> bool {
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(|| {
        let env = std::env::var("FACEMORPH_FONT").ok();
        let paths = env
            .iter()
            .map(String::as_str)
            .chain(FONT_PATHS.iter().copied());
        for p in paths {
            if let Ok(bytes) = std::fs::read(p) {
                // The font lives as long as the process: plotters keeps a reference.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

/// Draws with `f` on a white `width` × `height` bitmap (told whether a font for labels
/// was found) and returns the picture.
pub(super) fn draw(
    width: u32,
    height: u32,
    f: impl FnOnce(&DrawingArea<BitMapBackend, plotters::coord::Shift>, bool) -> Result<(), String>,
) -> Result<RgbaImage, String> {
    let mut buf = vec![255u8; (width * height * 3) as usize];
    let labels = font();
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        f(&root, labels)?;
        root.present().map_err(|e| e.to_string())?;
    }
    let rgb = RgbImage::from_raw(width, height, buf).ok_or("plot buffer of the wrong size")?;
    Ok(image::DynamicImage::ImageRgb8(rgb).to_rgba8())
}

/// Best and mean E against generation, `width` × `height` pixels; a log scale on E.
///
/// # Errors
/// A message when plotters fails (it should not for finite data).
pub fn convergence_plot(
    history: &[GenerationStats],
    title: &str,
    width: u32,
    height: u32,
) -> Result<RgbaImage, String> {
    draw(width, height, |root, labels| {
        let finite: Vec<&GenerationStats> = history
            .iter()
            .filter(|g| g.best.is_finite() && g.mean.is_finite() && g.best > 0.0)
            .collect();
        let (lo, hi) = finite.iter().fold((f64::MAX, f64::MIN), |(lo, hi), g| {
            (lo.min(g.best), hi.max(g.mean))
        });
        let last = finite.last().map_or(1, |g| g.generation.max(1));
        let (lo, hi) = log_range(lo, hi, (0.5, 2.0));
        let mut chart = chart_builder(root, title, labels)
            .build_cartesian_2d(
                0..last,
                (lo..hi).log_scale().with_key_points(log_ticks(lo, hi)),
            )
            .map_err(|e| e.to_string())?;
        let label = |v: &f64| format!("{}", (v * 1e6).round() / 1e6);
        let mut mesh = chart.configure_mesh();
        if labels {
            mesh.x_desc("generation")
                .y_desc("E")
                .y_label_formatter(&label);
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(|e| e.to_string())?;
        let line = |f: fn(&GenerationStats) -> f64| {
            finite
                .iter()
                .map(move |g| (g.generation, f(g)))
                .collect::<Vec<_>>()
        };
        for (f, color, name) in [
            (
                (|g: &GenerationStats| g.best) as fn(&GenerationStats) -> f64,
                RED,
                "best E",
            ),
            (|g: &GenerationStats| g.mean, BLUE, "mean E"),
        ] {
            let series = chart
                .draw_series(LineSeries::new(line(f), color.stroke_width(2)))
                .map_err(|e| e.to_string())?;
            if labels {
                series.label(name).legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2))
                });
            }
        }
        if labels {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

/// One curve of [`lines_plot`]: its legend, colour and points.
pub struct Curve {
    pub label: String,
    pub color: (u8, u8, u8),
    pub points: Vec<(f64, f64)>,
}

/// Curves on log–log axes (x and y must be positive): the sweep's convergence curves and
/// final-error plot.
///
/// # Errors
/// A message when plotters fails.
pub fn lines_plot(
    curves: &[Curve],
    title: &str,
    x_desc: &str,
    y_desc: &str,
    width: u32,
    height: u32,
) -> Result<RgbaImage, String> {
    draw(width, height, |root, labels| {
        let pts = curves
            .iter()
            .flat_map(|c| c.points.iter())
            .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite());
        let (x0, x1, y0, y1) = pts.fold(
            (f64::MAX, f64::MIN, f64::MAX, f64::MIN),
            |(a, b, c, d), (x, y)| (a.min(*x), b.max(*x), c.min(*y), d.max(*y)),
        );
        let (x0, x1) = if x0 < x1 { (x0, x1) } else { (1.0, 10.0) };
        let (y0, y1) = log_range(y0, y1, (0.5, 2.0));
        let mut chart = chart_builder(root, title, labels)
            .build_cartesian_2d(
                (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
                (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
            )
            .map_err(|e| e.to_string())?;
        let label = |v: &f64| format!("{}", (v * 1e6).round() / 1e6);
        let mut mesh = chart.configure_mesh();
        if labels {
            mesh.x_desc(x_desc)
                .y_desc(y_desc)
                .x_label_formatter(&label)
                .y_label_formatter(&label);
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(|e| e.to_string())?;
        for c in curves {
            let color = RGBColor(c.color.0, c.color.1, c.color.2);
            let points: Vec<(f64, f64)> = c
                .points
                .iter()
                .copied()
                .filter(|(x, y)| *x > 0.0 && *y > 0.0)
                .collect();
            let series = chart
                .draw_series(LineSeries::new(points, color.stroke_width(2)))
                .map_err(|e| e.to_string())?;
            if labels && !c.label.is_empty() {
                series.label(c.label.clone()).legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2))
                });
            }
        }
        if labels {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

/// [lo, hi] widened by 10% each way for a log axis, or `empty` when it holds no range.
fn log_range(lo: f64, hi: f64, empty: (f64, f64)) -> (f64, f64) {
    if lo < hi { (lo * 0.9, hi * 1.1) } else { empty }
}

/// A chart on `root` with the house margins, and a caption and label areas when there is
/// a font for them.
fn chart_builder<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    title: &str,
    labels: bool,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut builder = ChartBuilder::on(root);
    builder.margin(12);
    if labels {
        builder
            .caption(title, ("sans-serif", 18))
            .x_label_area_size(36)
            .y_label_area_size(56);
    }
    builder
}

/// Tick values for a log axis over [lo, hi]: 1, 2, 5 times powers of ten, or every
/// digit where that leaves fewer than three (plotters' own log ticks are powers of ten
/// only, none at all on a range like 18–60).
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let within = |mantissas: &[f64]| -> Vec<f64> {
        let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (d0..=d1)
            .flat_map(|d| mantissas.iter().map(move |m| m * 10f64.powi(d)))
            .filter(|v| *v >= lo && *v <= hi)
            .collect()
    };
    let coarse = within(&[1.0, 2.0, 5.0]);
    if coarse.len() >= 3 {
        coarse
    } else {
        within(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    }
}

#[cfg(test)]
mod tests {
    use super::log_ticks;

    #[test]
    fn log_ticks_label_narrow_and_wide_ranges() {
        assert_eq!(log_ticks(18.0, 60.0), vec![20.0, 30.0, 40.0, 50.0, 60.0]);
        assert_eq!(log_ticks(16.0, 256.0), vec![20.0, 50.0, 100.0, 200.0]);
        assert_eq!(log_ticks(0.9, 1100.0).len(), 10);
    }
}
