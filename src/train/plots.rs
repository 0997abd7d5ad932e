//! Training curves (loss and accuracy, train and validation, like the thesis's
//! Fig. 5.1, plus the occluded fraction per epoch) and the confusion-matrix image.
//!
//! The curves are drawn by the crate's one chart builder ([`crate::support::chart`]);
//! the confusion matrix is a heat map drawn here. Text uses the font of
//! [`crate::support::plot_font`]; without it the images are drawn without text.

use super::metrics::EpochMetrics;
use crate::metrics::Confusion;
use crate::support::chart::{draw_charts, Chart, Series, SeriesStyle};
use crate::support::png::{write_png, PngPixels};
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

/// Draw `training_curves.png`: three panels (loss, accuracy, occluded fraction),
/// train in blue and validation in red, by epoch.
pub fn training_curves(path: &Path, history: &[EpochMetrics]) -> Result<()> {
    type Metric = fn(&EpochMetrics) -> f64;
    let panel = |title: &str, train: Metric, validation: Metric| {
        let series = |name: &str, metric: Metric, colour: usize| {
            let points = history
                .iter()
                .map(|m| (m.epoch as f64, metric(m)))
                .collect();
            Series::new(name, points, SeriesStyle::LineAndMarkers, colour)
        };
        Chart {
            title: title.to_string(),
            x_label: "epoch".into(),
            y_label: String::new(),
            log_x: false,
            log_y: false,
            series: vec![
                series("train", train, 0),
                series("validation", validation, 3),
            ],
        }
    };
    let charts = [
        panel(
            "loss (binary cross-entropy)",
            |m| m.train_loss,
            |m| m.val_loss,
        ),
        panel("accuracy", |m| m.train_accuracy, |m| m.val_accuracy),
        panel(
            "occluded fraction (class distribution)",
            |m| m.train_occluded_fraction,
            |m| m.val_occluded_fraction,
        ),
    ];
    draw_charts(path, &charts, WIDE.0, WIDE.1)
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
    write_png(path, SQUARE.0, SQUARE.1, &pixels, PngPixels::Rgb8)
}
