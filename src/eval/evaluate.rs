//! `rayvis eval` as a library call: every measurement of the evaluation, its
//! figures, the report and the JSON summary, for one scene and one classifier.
//!
//! Contract. [`evaluate`] writes into an existing folder: `index.html`, the PNG
//! figures beside it and `summary.json` (the `--json` object). Ground truth is
//! `backends.truth` (Embree in the command); every other back end is timed on the
//! same segments in the same run. The learned back end answers receiver segments;
//! the occluder's own segments (self-shadowing) are always ray traced. Random
//! streams are keyed by `settings.seed` and what they sample, so a run is
//! reproducible on any thread count (timings aside).

use super::box_projection::{box_projection, BoxProjectionSettings, WallProjection};
use super::ground::{iou_by_distance, segments_to, GroundSettings};
use super::image::{grid, outline_over, upscale, Rgb8Image, MAGMA, VIRIDIS};
use super::per_ray::per_ray_accuracy;
use super::plot::{plot, PlotSpec, Series};
use super::report::Report;
use super::settings::{Backends, EvalSettings, ModelInfo};
use super::summary::{mean, query_ns, ConfusionSummary, EvalSummary};
use super::sweep::light_sweep;
use super::timing::{disagreement, time_queries, TimedBackend, TimingRow};
use crate::metrics::Confusion;
use crate::scene::{Receiver, Scene};
use crate::visibility::hybrid::HybridVisibility;
use crate::visibility::neural::NeuralVisibility;
use crate::visibility::Visibility;
use crate::{Error, Result};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Progress callback: one message per stage.
pub type Progress<'a> = &'a dyn Fn(&str);

/// Run the whole evaluation into `dir`; returns the `--json` summary.
pub fn evaluate(
    scene: &Scene,
    model: &ModelInfo,
    backends: &Backends,
    settings: &EvalSettings,
    dir: &Path,
    progress: Progress,
) -> Result<EvalSummary> {
    settings.validate()?;
    let mut scene = scene.clone();
    if let Some((w, h)) = settings.image_size {
        scene.camera.width = w;
        scene.camera.height = h;
    }
    let truth: Arc<dyn Visibility> = backends.truth.tracer.clone();
    let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
    let neural = NeuralVisibility::new(model.classifier.clone(), truth.clone(), r_min, r_max);
    let mut report = Report::new(format!("rayvis evaluation — {}", scene.name));

    progress("per-ray accuracy on fresh Algorithm-1 rays (silhouette band vs the rest)");
    let per_ray = per_ray_accuracy(
        &scene.sampling,
        truth.as_ref(),
        model.classifier.as_ref(),
        settings.seed,
        settings.per_ray_count,
        settings.band_angle,
    );

    progress("box projection on the six walls of the 5×5×5 box");
    let walls = box_projection(
        &scene.geometry.bounds(),
        &settings.box_projection,
        truth.as_ref(),
        Some(&neural),
    );
    let box_figures = box_figures(&walls, &settings.box_projection, dir)?;

    progress("shadow-mask IoU on the ground plane by light distance");
    let (plane_point, plane_normal) = ground_plane(&scene);
    let mut ground = GroundSettings::thesis(plane_point, plane_normal);
    ground.resolution = settings.ground_resolution;
    ground.distances = settings.distances.clone();
    let ious = iou_by_distance(&ground, r_min, truth.as_ref(), &neural);
    plot(
        &dir.join("iou_by_distance.png"),
        &PlotSpec {
            title: "Shadow-mask IoU by light distance",
            x_label: "light distance from the object's centre",
            y_label: "IoU (learned vs ray traced)",
            log_x: false,
            log_y: false,
        },
        &[Series {
            name: "mean over directions".into(),
            points: ious.iter().map(|r| (r.distance as f64, r.iou)).collect(),
            line: true,
        }],
        640,
        360,
    )?;

    progress("light sweep: ray traced vs learned renders (point light, then sphere light)");
    neural.reset_counts();
    let sweep = light_sweep(
        &scene,
        backends.truth.tracer.as_ref(),
        &neural,
        &settings.sweep,
        dir,
    )?;
    let sweep_counts = neural.counts();

    progress("timing every back end on the same shadow segments");
    let timing = timing_table(&scene, model, backends, settings, &ground)?;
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
    .filter(|&b| !time_points(b).is_empty())
    .map(|b| Series {
        name: b.name().to_string(),
        points: time_points(b),
        line: b == TimedBackend::Hybrid,
    })
    .collect();
    plot(
        &dir.join("error_vs_time.png"),
        &PlotSpec {
            title: "What accuracy costs in time",
            x_label: "ns per shadow query",
            y_label: "shadow-mask MSE vs Embree",
            log_x: true,
            log_y: false,
        },
        &series,
        640,
        400,
    )?;

    confusion_figure(&per_ray.confusion, &dir.join("confusion.png"))?;
    let copied = copy_model_figures(model, dir)?;

    // The summary (the `--json` object).
    let hard: Vec<f64> = sweep
        .rows
        .iter()
        .filter(|r| r.radius == 0.0)
        .map(|r| r.mse)
        .collect();
    let soft: Vec<&super::sweep::SweepRow> = sweep.rows.iter().filter(|r| r.radius > 0.0).collect();
    let soft_mse: Vec<f64> = soft.iter().map(|r| r.mse).collect();
    let flip_soft = mean(&soft.iter().map(|r| r.flip as f64).collect::<Vec<_>>());
    let report_path = dir.join("index.html");
    let summary = EvalSummary {
        scene: scene.name.clone(),
        model: model.path.display().to_string(),
        iou_by_distance: ious
            .iter()
            .map(|r| (format!("{}", r.distance), r.iou))
            .collect(),
        silhouette_accuracy: per_ray.band.accuracy(),
        other_accuracy: per_ray.other.accuracy(),
        false_negative_rate: per_ray.confusion.false_negative_rate(),
        false_positive_rate: per_ray.confusion.false_positive_rate(),
        flip_soft,
        mse: mean(&[mean(&hard), mean(&soft_mse)]),
        mse_hard: mean(&hard),
        mse_soft: mean(&soft_mse),
        confusion: ConfusionSummary::of(&per_ray.confusion),
        accuracy: per_ray.confusion.accuracy(),
        query_ns: query_ns(&timing),
        hybrid_confidence: settings.confidences[0],
        timing: timing.clone(),
        sweep: sweep.rows.clone(),
        sweep_query_counts: sweep_counts,
        report: report_path.display().to_string(),
    };

    super::report_text::fill(
        &mut report,
        &super::report_text::Measurements {
            scene: &scene,
            model,
            settings,
            per_ray: &per_ray,
            walls: &walls,
            box_figures: &box_figures,
            ious: &ious,
            sweep: &sweep,
            timing: &timing,
            model_figures: &copied,
            summary: &summary,
        },
    );
    report.write(dir)?;
    let text = serde_json::to_string_pretty(&summary.to_json()).unwrap_or_default();
    crate::support::output::write_atomically(&dir.join("summary.json"), |file| {
        use std::io::Write;
        file.write_all(text.as_bytes())
            .map_err(|e| Error::runtime(format!("cannot write summary.json: {e}")))
    })?;
    Ok(summary)
}

fn ground_plane(scene: &Scene) -> (Vec3, Vec3) {
    match scene.receivers.first() {
        Some(Receiver::Plane { point, normal }) => (*point, normal.normalize()),
        None => (Vec3::new(0.0, 0.0, -1.0), Vec3::Z),
    }
}

/// Per depth: one panel of two rows (raw σ in viridis; traced umbra grey with the
/// learned umbra outlined red), six walls each.
fn box_figures(
    walls: &[WallProjection],
    settings: &BoxProjectionSettings,
    dir: &Path,
) -> Result<Vec<(f32, String)>> {
    let n = settings.resolution;
    let factor = (192 / n.max(1)).max(1);
    let mut figures = Vec::new();
    for &depth in &settings.depths {
        let of_depth: Vec<&WallProjection> = walls.iter().filter(|w| w.depth == depth).collect();
        let mut tiles: Vec<Rgb8Image> = of_depth
            .iter()
            .map(|w| {
                upscale(
                    &VIRIDIS.apply(
                        n,
                        n,
                        w.raw
                            .as_deref()
                            .unwrap_or(&vec![f32::NAN; (n * n) as usize]),
                        0.0,
                        1.0,
                    ),
                    factor,
                )
            })
            .collect();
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

fn confusion_figure(confusion: &Confusion, path: &Path) -> Result<()> {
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

fn timing_table(
    scene: &Scene,
    model: &ModelInfo,
    backends: &Backends,
    settings: &EvalSettings,
    ground: &GroundSettings,
) -> Result<Vec<TimingRow>> {
    let mut grid_settings = ground.clone();
    grid_settings.resolution = settings.timing_resolution;
    let points = grid_settings.points();
    let segments: Vec<_> = settings
        .sweep
        .x_positions
        .iter()
        .flat_map(|&x| segments_to(&points, Vec3::new(x, settings.sweep.y, settings.sweep.z)))
        .collect();
    let repeats = settings.timing_repeats;
    let truth: Arc<dyn Visibility> = backends.truth.tracer.clone();
    let (ns, reference) = time_queries(truth.as_ref(), &segments, repeats);
    let mut rows = vec![TimingRow {
        backend: backends.truth.kind.into(),
        confidence: None,
        ns_per_query: ns,
        mask_mse: 0.0,
        traced_fraction: None,
    }];
    for other in &backends.others {
        let (ns, answers) = time_queries(other.tracer.as_ref(), &segments, repeats);
        rows.push(TimingRow {
            backend: other.kind.into(),
            confidence: None,
            ns_per_query: ns,
            mask_mse: disagreement(&reference, &answers),
            traced_fraction: None,
        });
    }
    let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
    let neural = NeuralVisibility::new(model.classifier.clone(), truth.clone(), r_min, r_max);
    let (ns, answers) = time_queries(&neural, &segments, repeats);
    let counts = neural.counts();
    rows.push(TimingRow {
        backend: TimedBackend::Neural,
        confidence: None,
        ns_per_query: ns,
        mask_mse: disagreement(&reference, &answers),
        traced_fraction: Some(counts.traced_fraction()),
    });
    let mut confidences = settings.confidences.clone();
    let first = confidences[0];
    confidences.sort_by(|a, b| a.total_cmp(b));
    confidences.dedup();
    // The first τ given comes first so that `query_ns.hybrid` is its time.
    confidences.retain(|&t| t != first);
    confidences.insert(0, first);
    for tau in confidences {
        let hybrid =
            HybridVisibility::new(model.classifier.clone(), truth.clone(), r_min, r_max, tau)?;
        let (ns, answers) = time_queries(&hybrid, &segments, repeats);
        let counts = hybrid.counts();
        rows.push(TimingRow {
            backend: TimedBackend::Hybrid,
            confidence: Some(tau),
            ns_per_query: ns,
            mask_mse: disagreement(&reference, &answers),
            traced_fraction: Some(counts.traced_fraction()),
        });
    }
    Ok(rows)
}

/// Copy the PNGs of the model's run folder (training curves, confusion matrix).
fn copy_model_figures(model: &ModelInfo, dir: &Path) -> Result<Vec<(String, String)>> {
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
