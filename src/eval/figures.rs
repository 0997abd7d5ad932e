//! The evaluation's figures that are drawn from measurements (plots, panels of
//! masks, the confusion matrix) and the figures copied from the model's run folder.
//!
//! Contract: every function writes PNGs into the report folder `dir` atomically
//! and returns the file names (relative to `dir`) that the report links.

use super::box_projection::{BoxProjectionSettings, WallProjection};
use super::ground::DistanceIou;
use super::image::{grid, outline_over, upscale, Rgb8Image, MAGMA, VIRIDIS};
use super::settings::ModelInfo;
use super::timing::{TimedBackend, TimingRow};
use crate::metrics::Confusion;
use crate::support::chart::{draw_chart, Chart, Series, SeriesStyle};
use crate::Result;
use std::path::{Path, PathBuf};

/// `iou_by_distance.png`: the mean and the lowest IoU over directions against
/// light distance.
pub fn iou_plot(ious: &[DistanceIou], dir: &Path) -> Result<()> {
    let lowest = |r: &DistanceIou| {
        r.per_direction
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    };
    let chart = Chart {
        title: "Shadow-mask IoU by light distance".into(),
        x_label: "light distance from the object's centre".into(),
        y_label: "IoU (learned vs ray traced)".into(),
        log_x: false,
        log_y: false,
        series: vec![
            Series::new(
                "mean over directions",
                ious.iter().map(|r| (r.distance as f64, r.iou)).collect(),
                SeriesStyle::LineAndMarkers,
                0,
            ),
            Series::new(
                "lowest single light",
                ious.iter()
                    .map(|r| (r.distance as f64, lowest(r)))
                    .collect(),
                SeriesStyle::LineAndMarkers,
                1,
            ),
        ],
    };
    draw_chart(&dir.join("iou_by_distance.png"), &chart, 640, 360)
}

/// `error_vs_time.png`: shadow-mask MSE against ns per query (log x), one series
/// per back end, the hybrid's points joined over τ.
pub fn error_vs_time_plot(timing: &[TimingRow], dir: &Path) -> Result<()> {
    let time_points = |backend: TimedBackend| -> Vec<(f64, f64)> {
        timing
            .iter()
            .filter(|r| r.backend == backend)
            .map(|r| (r.ns_per_query, r.mask_mse))
            .collect()
    };
    let series: Vec<Series> = [
        TimedBackend::Embree,
        TimedBackend::Bvh,
        TimedBackend::Neural,
        TimedBackend::Hybrid,
    ]
    .into_iter()
    .enumerate()
    .filter(|&(_, b)| !time_points(b).is_empty())
    .map(|(colour, b)| {
        let style = if b == TimedBackend::Hybrid {
            SeriesStyle::LineAndMarkers
        } else {
            SeriesStyle::Markers
        };
        Series::new(b.name(), time_points(b), style, colour)
    })
    .collect();
    let chart = Chart {
        title: "What accuracy costs in time".into(),
        x_label: "ns per shadow query".into(),
        y_label: "shadow-mask MSE vs the ground truth".into(),
        log_x: true,
        log_y: false,
        series,
    };
    draw_chart(&dir.join("error_vs_time.png"), &chart, 640, 400)
}

/// The box-projection figures, `box_projection_delta{δ}.png`, one per depth: one
/// panel of three rows, six walls each: raw σ of every wall ray in viridis; σ of
/// the queries the neural back end makes (grey where it asks none); the traced
/// umbra grey with the learned umbra outlined red.
pub fn box_figures(
    walls: &[WallProjection],
    settings: &BoxProjectionSettings,
    dir: &Path,
) -> Result<Vec<(f32, String)>> {
    let n = settings.resolution;
    let factor = (192 / n.max(1)).max(1);
    let unknown = vec![f32::NAN; (n * n) as usize];
    let field = |values: &Option<Vec<f32>>| {
        upscale(
            &VIRIDIS.apply(n, n, values.as_deref().unwrap_or(&unknown), 0.0, 1.0),
            factor,
        )
    };
    let mut figures = Vec::new();
    for &depth in &settings.depths {
        let of_depth: Vec<&WallProjection> = walls.iter().filter(|w| w.depth == depth).collect();
        let mut tiles: Vec<Rgb8Image> = of_depth.iter().map(|w| field(&w.raw)).collect();
        tiles.extend(of_depth.iter().map(|w| field(&w.asked_raw)));
        for w in &of_depth {
            let learned = w
                .learned
                .clone()
                .unwrap_or_else(|| vec![false; w.traced.len()]);
            tiles.push(upscale(&outline_over(n, n, &w.traced, &learned), factor));
        }
        let name = format!("box_projection_delta{depth}.png");
        grid(&tiles, of_depth.len(), 6).write_png(&dir.join(&name))?;
        figures.push((depth, name));
    }
    Ok(figures)
}

/// The normalised confusion matrix as a 2 × 2 magma image (one cell per entry).
pub fn confusion_figure(confusion: &Confusion, path: &Path) -> Result<()> {
    let normalised = confusion.normalised();
    let mut image = Rgb8Image::filled(2, 2, [0; 3]);
    for (row, values) in normalised.iter().enumerate() {
        for (column, &value) in values.iter().enumerate() {
            image.set(
                column as u32,
                row as u32,
                MAGMA.colour(value as f32, 0.0, 1.0),
            );
        }
    }
    upscale(&image, 120).write_png(path)
}

/// Copy the PNGs of the model's run folder (training curves, confusion matrix).
pub fn copy_model_figures(model: &ModelInfo, dir: &Path) -> Result<Vec<(String, String)>> {
    let mut copied = Vec::new();
    let Some(run_dir) = &model.run_dir else {
        return Ok(copied);
    };
    let Ok(entries) = std::fs::read_dir(run_dir) else {
        return Ok(copied);
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect();
    paths.sort();
    for path in paths {
        let Some(stem) = path.file_stem().and_then(|s| s.to_str()) else {
            continue;
        };
        let clean: String = stem
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let name = format!("model_{clean}.png");
        if std::fs::copy(&path, dir.join(&name)).is_ok() && image::open(dir.join(&name)).is_ok() {
            copied.push((
                name,
                format!("From the model's training run: {}", path.display()),
            ));
        } else {
            let _ = std::fs::remove_file(dir.join(&name));
        }
    }
    Ok(copied)
}
