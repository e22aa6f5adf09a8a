//! The sweep as one PNG figure: error vs particle count (left) and wall time vs particle
//! count (right), each with the median over the seeds as a line with markers, the min–max
//! range as a shaded band and every run as a dot; both axes logarithmic.
//!
//! Text is drawn with DejaVu Sans bundled in `assets/` (Bitstream Vera licence, see
//! `assets/DejaVuSans-LICENSE.txt`) through plotters' `ab_glyph` renderer, so no system font
//! library is needed.

use super::export::{sorted, Exporter};
use super::run::RunRecord;
use super::summary::{Spread, Summary};
use super::SweepError;
use image::{codecs::png::PngEncoder, ExtendedColorType, ImageEncoder};
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::sync::OnceLock;

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";
/// Smallest value put on a log axis (a value of 0 is drawn there).
const FLOOR: f64 = 1e-6;

/// The PNG plot exporter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotPng {
    /// Width of the figure, pixels.
    pub width_px: u32,
    /// Height of the figure, pixels.
    pub height_px: u32,
}

impl Default for PlotPng {
    fn default() -> Self {
        PlotPng {
            width_px: 1200,
            height_px: 500,
        }
    }
}

fn register() -> Result<(), SweepError> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        register_font(FAMILY, FontStyle::Normal, FONT)
            .map_err(|_| "the bundled font assets/DejaVuSans.ttf is not a valid font".to_string())
    })
    .clone()
    .map_err(|message| SweepError::Export {
        format: "PNG",
        message,
    })
}

/// One panel: what to plot per particle count and per run.
struct Panel<'a> {
    caption: String,
    y_label: String,
    medians: Vec<(f64, Spread)>,
    runs: Vec<(f64, f64)>,
    colour: &'a RGBColor,
    legend: SeriesLabelPosition,
}

impl Exporter for PlotPng {
    fn export(&self, records: &[RunRecord], summary: &Summary) -> Result<Vec<u8>, SweepError> {
        if records.is_empty() {
            return Err(plot_error("no runs to plot"));
        }
        if self.width_px < 200 || self.height_px < 150 {
            return Err(plot_error("the figure must be at least 200×150 pixels"));
        }
        register()?;
        let records = sorted(records);
        let error_panel = summary.metric.map(|m| Panel {
            caption: format!("Error vs particles ({})", summary.sweep.log_name),
            y_label: m.label().to_string(),
            medians: summary
                .rows
                .iter()
                .filter_map(|r| r.error.map(|e| (r.particles as f64, e)))
                .collect(),
            runs: records
                .iter()
                .filter_map(|r| m.of(r).map(|e| (r.particles as f64, e)))
                .collect(),
            colour: &BLUE,
            // Errors fall with more particles: the upper right is free.
            legend: SeriesLabelPosition::UpperRight,
        });
        let time_panel = Panel {
            caption: format!("Wall time vs particles ({})", summary.sweep.log_name),
            y_label: "wall time per run (s)".to_string(),
            medians: summary
                .rows
                .iter()
                .filter_map(|r| r.wall_s.map(|e| (r.particles as f64, e)))
                .collect(),
            runs: records
                .iter()
                .map(|r| (r.particles as f64, r.wall_s))
                .collect(),
            colour: &RED,
            // Time grows with more particles: the lower right is free.
            legend: SeriesLabelPosition::LowerRight,
        };
        let (w, h) = (self.width_px, self.height_px);
        let mut pixels = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(draw_error)?;
            let title = format!(
                "Particle sweep of {}: median over {} seed(s), band = min–max",
                summary.sweep.log_name,
                summary.sweep.seeds.len()
            );
            let root = root.titled(&title, (FAMILY, 22)).map_err(draw_error)?;
            let (panels, footer) = root.split_vertically(root.dim_in_pixel().1 - 28);
            footer
                .draw_text(
                    &summary.line(),
                    &(FAMILY, 14).into_font().color(&BLACK),
                    (12, 6),
                )
                .map_err(draw_error)?;
            let (left, right) = panels.split_horizontally(w / 2);
            match &error_panel {
                Some(p) => draw_panel(&left, p)?,
                None => {
                    left.draw_text(
                        "no error metric: the sweep had no relations or ground truth",
                        &(FAMILY, 16).into_font().color(&BLACK),
                        (20, h as i32 / 2),
                    )
                    .map_err(draw_error)?;
                }
            }
            draw_panel(&right, &time_panel)?;
            root.present().map_err(draw_error)?;
        }
        let mut png = Vec::new();
        PngEncoder::new(&mut png)
            .write_image(&pixels, w, h, ExtendedColorType::Rgb8)
            .map_err(|e| plot_error(&format!("PNG encoding failed: {e}")))?;
        Ok(png)
    }

    fn extension(&self) -> &str {
        "png"
    }
}

fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v.max(FLOOR)), hi.max(v.max(FLOOR)))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return 0.1..10.0;
    }
    (lo / 1.5)..(hi * 1.5)
}

/// Tick values inside `range` (both ends positive): 1, 2 and 5 times the powers of ten, or
/// finer steps when that gives fewer than 3 ticks.
fn log_ticks(range: &std::ops::Range<f64>) -> Vec<f64> {
    let first = range.start.log10().floor() as i32;
    let last = range.end.log10().ceil() as i32;
    let with = |mantissas: &[f64]| -> Vec<f64> {
        (first..=last)
            .flat_map(|e| mantissas.iter().map(move |m| m * 10f64.powi(e)))
            .filter(|v| *v >= range.start && *v <= range.end)
            .collect()
    };
    let coarse = with(&[1.0, 2.0, 5.0]);
    if coarse.len() >= 3 {
        return coarse;
    }
    with(&[1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
}

/// A tick value with the decimals it needs and no trailing zeros: 0.05, 0.025, 2, 500.
fn tick_label(v: f64) -> String {
    let decimals = if v > 0.0 {
        (-(v.log10().floor())).max(0.0) as usize + 2
    } else {
        0
    };
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<(), SweepError> {
    let x_range = log_range(panel.medians.iter().map(|(x, _)| *x));
    let y_range = log_range(
        panel
            .medians
            .iter()
            .flat_map(|(_, s)| [s.min, s.max])
            .chain(panel.runs.iter().map(|(_, y)| *y)),
    );
    let mut x_ticks: Vec<f64> = panel.medians.iter().map(|(x, _)| *x).collect();
    x_ticks.dedup();
    let y_ticks = log_ticks(&y_range);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.caption, (FAMILY, 17))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(
            x_range.log_scale().with_key_points(x_ticks),
            y_range.clone().log_scale().with_key_points(y_ticks),
        )
        .map_err(draw_error)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.12))
        .x_desc("particles (log scale)")
        .y_desc(format!("{} (log scale)", panel.y_label))
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 15))
        .draw()
        .map_err(draw_error)?;
    let clamp = |v: f64| v.max(FLOOR);
    let colour = *panel.colour;
    let band: Vec<(f64, f64)> = panel
        .medians
        .iter()
        .map(|(x, s)| (*x, clamp(s.max)))
        .chain(panel.medians.iter().rev().map(|(x, s)| (*x, clamp(s.min))))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(band, panel.colour.mix(0.18))))
        .map_err(draw_error)?
        .label("min–max over seeds")
        .legend(move |(x, y)| {
            Rectangle::new([(x, y - 5), (x + 18, y + 5)], colour.mix(0.18).filled())
        });
    let medians: Vec<(f64, f64)> = panel
        .medians
        .iter()
        .map(|(x, s)| (*x, clamp(s.median)))
        .collect();
    chart
        .draw_series(LineSeries::new(medians.clone(), colour.stroke_width(2)))
        .map_err(draw_error)?
        .label("median")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
    chart
        .draw_series(medians.iter().map(|p| Circle::new(*p, 4, colour.filled())))
        .map_err(draw_error)?;
    chart
        .draw_series(
            panel
                .runs
                .iter()
                .map(|(x, y)| Circle::new((*x, clamp(*y)), 2, BLACK.mix(0.45).filled())),
        )
        .map_err(draw_error)?
        .label("one run")
        .legend(|(x, y)| Circle::new((x + 9, y), 2, BLACK.mix(0.45).filled()));
    chart
        .configure_series_labels()
        .position(panel.legend.clone())
        .label_font((FAMILY, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(draw_error)?;
    Ok(())
}

fn plot_error(message: &str) -> SweepError {
    SweepError::Export {
        format: "PNG",
        message: message.to_string(),
    }
}

fn draw_error<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> SweepError {
    plot_error(&format!("drawing failed: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::fixtures::{fake_info, fake_records};

    fn decode(png: &[u8]) -> image::RgbImage {
        image::load_from_memory_with_format(png, image::ImageFormat::Png)
            .unwrap()
            .to_rgb8()
    }

    #[test]
    fn plot_is_a_png_of_the_requested_size_with_ink_in_both_panels() {
        let records = fake_records();
        let summary = Summary::new(fake_info(), &records);
        let png = PlotPng::default().export(&records, &summary).unwrap();
        let img = decode(&png);
        assert_eq!(img.dimensions(), (1200, 500));
        let coloured = |x0: u32, x1: u32, want: fn(&image::Rgb<u8>) -> bool| {
            (x0..x1)
                .flat_map(|x| (0..500).map(move |y| (x, y)))
                .filter(|&(x, y)| want(img.get_pixel(x, y)))
                .count()
        };
        let blue = |p: &image::Rgb<u8>| p[2] > 200 && p[0] < 80 && p[1] < 80;
        let red = |p: &image::Rgb<u8>| p[0] > 200 && p[1] < 80 && p[2] < 80;
        assert!(
            coloured(0, 600, blue) > 50,
            "no median line in the error panel"
        );
        assert!(
            coloured(600, 1200, red) > 50,
            "no median line in the time panel"
        );
        assert_eq!(coloured(600, 1200, blue), 0);
    }

    #[test]
    fn plot_without_error_metric_still_shows_time() {
        let mut records = fake_records();
        for r in &mut records {
            r.relations_translation_mean_m = None;
        }
        let summary = Summary::new(fake_info(), &records);
        let png = PlotPng {
            width_px: 800,
            height_px: 300,
        }
        .export(&records, &summary)
        .unwrap();
        assert_eq!(decode(&png).dimensions(), (800, 300));
    }

    #[test]
    fn ticks_are_1_2_5_steps_with_short_labels_and_finer_on_narrow_ranges() {
        let labels = |r| {
            log_ticks(&r)
                .into_iter()
                .map(tick_label)
                .collect::<Vec<_>>()
        };
        assert_eq!(
            labels(0.03..6.0),
            ["0.05", "0.1", "0.2", "0.5", "1", "2", "5"]
        );
        assert_eq!(labels(0.0155..0.037), ["0.02", "0.025", "0.03"]);
        assert_eq!(tick_label(200.0), "200");
    }

    #[test]
    fn plot_of_no_runs_is_an_error() {
        let summary = Summary::new(fake_info(), &[]);
        let err = PlotPng::default().export(&[], &summary).unwrap_err();
        assert!(err.to_string().contains("no runs"), "{err}");
    }
}
