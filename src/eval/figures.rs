//! The evaluation's figures that are drawn from measurements (plots, panels of
//! masks, the confusion matrix) and the figures copied from the model's run folder.
//!
//! Contract: every function writes PNGs into the report folder `dir` atomically
//! and returns the file names (relative to `dir`) that the report links.

use super::box_projection::{BoxProjectionSettings, WallProjection};
use super::crop::shadow_window;
use super::ground::{segments_to, DistanceIou, GroundSettings, Window};
use super::image::{grid, outline_over, upscale, Rgb8Image, MAGMA, VIRIDIS};
use super::learning::{answers, compare_colour};
use super::settings::ModelInfo;
use super::timing::{TimedBackend, TimingRow};
use crate::metrics::{iou, Confusion};
use crate::support::chart::{draw_chart, Chart, Series, SeriesStyle};
use crate::visibility::Visibility;
use crate::Result;
use glam::Vec3;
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

/// Samples along each side of the worst light's masks.
pub const WORST_LIGHT_RESOLUTION: u32 = 128;

/// File name of the worst light's figure in the report folder.
pub const WORST_LIGHT_FIGURE: &str = "worst_light.png";

/// The worst light's figure as the summary records it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct WorstLightFigure {
    /// File name in the report folder.
    pub file: String,
    /// The window of the plane it shows.
    pub window: Window,
    /// Samples along each side of the window.
    pub resolution: u32,
    /// IoU of the learned mask against the traced one on this window (finer
    /// pixels than the evaluation's square, so it differs from the light's IoU).
    pub window_iou: f64,
}

/// [`WORST_LIGHT_FIGURE`]: the ground masks of the point light at `light` on a
/// window fitted to its traced shadow ([`shadow_window`]), side by side: ray
/// traced, learned, and the two compared (dark grey shadow in both, orange a
/// light leak, blue a phantom).
pub fn worst_light_figure(
    ground: &GroundSettings,
    light: Vec3,
    truth: &dyn Visibility,
    learned: &dyn Visibility,
    dir: &Path,
) -> Result<WorstLightFigure> {
    let n = WORST_LIGHT_RESOLUTION;
    let window = shadow_window(ground, light, truth);
    let segments = segments_to(&ground.points_in(window, n), light);
    let (traced, answered) = (answers(truth, &segments), answers(learned, &segments));
    let tile = |colour: &dyn Fn(usize) -> [u8; 3]| {
        let mut image = Rgb8Image::filled(n, n, [255; 3]);
        for k in 0..segments.len() {
            image.set(k as u32 % n, k as u32 / n, colour(k));
        }
        upscale(&image, 2)
    };
    let tiles = [
        tile(&|k| compare_colour(traced[k], traced[k])),
        tile(&|k| compare_colour(answered[k], answered[k])),
        tile(&|k| compare_colour(traced[k], answered[k])),
    ];
    grid(&tiles, 3, 4).write_png(&dir.join(WORST_LIGHT_FIGURE))?;
    Ok(WorstLightFigure {
        file: WORST_LIGHT_FIGURE.to_string(),
        window,
        resolution: n,
        window_iou: iou(&traced, &answered),
    })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::eval::fixtures::analytic_sphere_scene;
    use crate::visibility::neural::classifiers::Constant;
    use crate::visibility::neural::NeuralVisibility;
    use std::sync::Arc;

    #[test]
    fn the_worst_light_figure_shows_truth_learned_and_their_errors() {
        let dir = tempfile::tempdir().unwrap();
        let scene = analytic_sphere_scene(16, 12);
        let truth: Arc<dyn Visibility> = Arc::new(BruteForce::new(&scene.geometry));
        let ground = GroundSettings::thesis(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        let light = Vec3::new(1.0, 0.5, 3.0);
        // A network that answers "visible" everywhere: every traced shadow pixel
        // is a light leak.
        let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
        let lit = NeuralVisibility::new(Arc::new(Constant(-10.0)), truth.clone(), r_min, r_max);
        let figure = worst_light_figure(&ground, light, truth.as_ref(), &lit, dir.path()).unwrap();
        assert_eq!(figure.window_iou, 0.0);
        let png = image::open(dir.path().join(figure.file)).unwrap().to_rgb8();
        let side = 2 * WORST_LIGHT_RESOLUTION;
        assert_eq!((png.width(), png.height()), (3 * side + 8, side));
        let colours = |tile: u32| -> Vec<[u8; 3]> {
            let x0 = tile * (side + 4);
            (x0..x0 + side)
                .flat_map(|x| (0..side).map(move |y| (x, y)))
                .map(|(x, y)| png.get_pixel(x, y).0)
                .collect()
        };
        let (shadow, leak) = (compare_colour(true, true), compare_colour(true, false));
        assert!(colours(0).contains(&shadow));
        assert!(!colours(1).contains(&shadow));
        assert!(colours(2).contains(&leak) && !colours(2).contains(&shadow));
        // The truth against itself: no error pixel at all.
        let figure =
            worst_light_figure(&ground, light, truth.as_ref(), truth.as_ref(), dir.path()).unwrap();
        assert_eq!(figure.window_iou, 1.0);
        let png = image::open(dir.path().join(WORST_LIGHT_FIGURE))
            .unwrap()
            .to_rgb8();
        let errors = [leak, compare_colour(false, true)];
        assert!(png.pixels().all(|p| !errors.contains(&p.0)));
    }
}
