//! Training curves (loss and accuracy, train and validation, like the thesis's
//! Fig. 5.1, plus the occluded fraction per epoch) and the confusion-matrix image.
//!
//! Text uses the font of [`crate::support::plot_font`] (DejaVu Sans where installed),
//! registered at run time; without that file the charts are drawn without text.

use super::metrics::EpochMetrics;
use crate::metrics::Confusion;
use crate::{Error, Result};
use plotters::prelude::*;
use std::path::Path;

const WIDE: (u32, u32) = (1500, 450);
const SQUARE: (u32, u32) = (520, 480);
/// Register the font once; `true` when text can be drawn (see [`crate::support::plot_font`]).
fn font_available() -> bool {
    crate::support::plot_font::register_plot_font()
}

fn plot_error(path: &Path, error: impl std::fmt::Display) -> Error {
    Error::runtime(format!("{}: cannot draw: {error}", path.display()))
}

/// Draw `training_curves.png`: three panels (loss, accuracy, occluded fraction).
pub fn training_curves(path: &Path, history: &[EpochMetrics]) -> Result<()> {
    let text = font_available();
    let mut pixels = vec![0u8; (WIDE.0 * WIDE.1 * 3) as usize];
    let mut draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::with_buffer(&mut pixels, (WIDE.0, WIDE.1)).into_drawing_area();
        root.fill(&WHITE)?;
        let panels = root.split_evenly((1, 3));
        let epochs = history.len().max(2) as f64;
        type Series<'a> = (&'a str, RGBColor, Box<dyn Fn(&EpochMetrics) -> f64>);
        let charts: [(&str, Vec<Series>); 3] = [
            (
                "loss (binary cross-entropy)",
                vec![
                    ("train", BLUE, Box::new(|m: &EpochMetrics| m.train_loss)),
                    ("validation", RED, Box::new(|m: &EpochMetrics| m.val_loss)),
                ],
            ),
            (
                "accuracy",
                vec![
                    ("train", BLUE, Box::new(|m: &EpochMetrics| m.train_accuracy)),
                    (
                        "validation",
                        RED,
                        Box::new(|m: &EpochMetrics| m.val_accuracy),
                    ),
                ],
            ),
            (
                "occluded fraction (class distribution)",
                vec![
                    (
                        "train",
                        BLUE,
                        Box::new(|m: &EpochMetrics| m.train_occluded_fraction),
                    ),
                    (
                        "validation",
                        RED,
                        Box::new(|m: &EpochMetrics| m.val_occluded_fraction),
                    ),
                ],
            ),
        ];
        for (panel, (title, series)) in panels.iter().zip(charts.iter()) {
            let values: Vec<f64> = series
                .iter()
                .flat_map(|(_, _, f)| history.iter().map(f))
                .filter(|v| v.is_finite())
                .collect();
            let low = values.iter().cloned().fold(f64::INFINITY, f64::min);
            let high = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let (low, high) = if low.is_finite() && high > low {
                (low, high)
            } else {
                (0.0, 1.0)
            };
            let margin = 0.05 * (high - low);
            let mut builder = ChartBuilder::on(panel);
            builder.margin(15);
            if text {
                builder
                    .caption(*title, ("sans-serif", 20))
                    .x_label_area_size(35)
                    .y_label_area_size(55);
            }
            let mut chart =
                builder.build_cartesian_2d(1.0..epochs, (low - margin)..(high + margin))?;
            let mut mesh = chart.configure_mesh();
            if text {
                mesh.x_desc("epoch");
            } else {
                mesh.disable_x_axis().disable_y_axis();
            }
            mesh.draw()?;
            for (name, color, value) in series {
                let points: Vec<(f64, f64)> =
                    history.iter().map(|m| (m.epoch as f64, value(m))).collect();
                let drawn =
                    chart.draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))?;
                if text {
                    let color = *color;
                    drawn
                        .label(*name)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
                }
                chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
            }
            if text {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()?;
            }
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| plot_error(path, e))?;
    save_png(path, WIDE, &pixels)
}

/// Draw the row-normalised confusion matrix as a 2 × 2 heat map.
pub fn confusion_matrix(path: &Path, confusion: &Confusion, title: &str) -> Result<()> {
    let text = font_available();
    let matrix = confusion.normalised();
    let mut pixels = vec![0u8; (SQUARE.0 * SQUARE.1 * 3) as usize];
    let mut draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root =
            BitMapBackend::with_buffer(&mut pixels, (SQUARE.0, SQUARE.1)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut builder = ChartBuilder::on(&root);
        builder.margin(20);
        if text {
            builder
                .caption(title, ("sans-serif", 20))
                .x_label_area_size(40)
                .y_label_area_size(90);
        }
        // Cell (predicted, true) is centred on (predicted, 1 − true).
        let mut chart = builder.build_cartesian_2d(-0.5..1.5f64, -0.5..1.5f64)?;
        let names = ["escapes (0)", "occluded (1)"];
        let name_at = |v: f64, flip: bool| -> String {
            let index = v.round();
            if (v - index).abs() > 1e-6 || !(0.0..=1.0).contains(&index) {
                return String::new();
            }
            let index = index as usize;
            names[if flip { 1 - index } else { index }].to_string()
        };
        let x_formatter = |v: &f64| name_at(*v, false);
        let y_formatter = |v: &f64| name_at(*v, true);
        let mut mesh = chart.configure_mesh();
        mesh.disable_mesh();
        if text {
            mesh.x_desc("predicted")
                .y_desc("true")
                .x_labels(5)
                .y_labels(5)
                .x_label_formatter(&x_formatter)
                .y_label_formatter(&y_formatter);
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw()?;
        for (true_class, row) in matrix.iter().enumerate() {
            for (predicted, &value) in row.iter().enumerate() {
                let (x, y) = (predicted as f64, 1.0 - true_class as f64);
                let shade = ViridisRGB::get_color(value);
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    shade.filled(),
                )))?;
                if text {
                    let colour = if value > 0.5 { BLACK } else { WHITE };
                    chart.draw_series(std::iter::once(Text::new(
                        format!("{value:.4}"),
                        (x - 0.15, y + 0.05),
                        ("sans-serif", 24).into_font().color(&colour),
                    )))?;
                }
            }
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| plot_error(path, e))?;
    save_png(path, SQUARE, &pixels)
}

/// Encode an RGB buffer as PNG and write it atomically.
fn save_png(path: &Path, size: (u32, u32), pixels: &[u8]) -> Result<()> {
    use image::ImageEncoder;
    crate::support::output::write_atomically(path, |file| {
        image::codecs::png::PngEncoder::new(std::io::BufWriter::new(file))
            .write_image(pixels, size.0, size.1, image::ExtendedColorType::Rgb8)
            .map_err(|e| plot_error(path, e))
    })
}
