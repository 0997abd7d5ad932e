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

use super::box_projection::{box_projection, WallProjection};
use super::figures::{
    box_figures, confusion_figure, copy_model_figures, error_vs_time_plot, iou_plot,
};
use super::ground::{iou_by_distance, DistanceIou, GroundSettings};
use super::per_ray::{per_ray_accuracy, PerRayAccuracy};
use super::report::Report;
use super::report_text::{fill, Measurements};
use super::settings::{Backends, EvalSettings, ModelInfo};
use super::summary::{mean, query_ns, ConfusionSummary, EvalSummary};
use super::sweep::{light_sweep, SweepResult};
use super::timing::{timing_table, TimingRow};
use crate::scene::{Receiver, Scene};
use crate::visibility::neural::{NeuralVisibility, QueryCounts};
use crate::visibility::Visibility;
use crate::{Error, Result};
use glam::Vec3;
use std::path::Path;
use std::sync::Arc;

/// Progress callback: one message per stage.
pub type Progress<'a> = &'a dyn Fn(&str);

/// Everything measured, before it is summarised and reported.
struct Measured {
    per_ray: PerRayAccuracy,
    walls: Vec<WallProjection>,
    box_figures: Vec<(f32, String)>,
    ious: Vec<DistanceIou>,
    sweep: SweepResult,
    sweep_counts: QueryCounts,
    timing: Vec<TimingRow>,
    model_figures: Vec<(String, String)>,
}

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
    let scene = sized_scene(scene, settings);
    let measured = measure(&scene, model, backends, settings, dir, progress)?;
    let summary = summarise(&scene, model, settings, &measured, dir);
    let mut report = Report::new(format!("rayvis evaluation — {}", scene.name));
    fill(
        &mut report,
        &Measurements {
            scene: &scene,
            model,
            settings,
            per_ray: &measured.per_ray,
            walls: &measured.walls,
            box_figures: &measured.box_figures,
            ious: &measured.ious,
            sweep: &measured.sweep,
            timing: &measured.timing,
            model_figures: &measured.model_figures,
            summary: &summary,
        },
    );
    report.write(dir)?;
    write_summary(&summary, dir)?;
    Ok(summary)
}

/// The scene with the camera resized to `settings.image_size` when one is given.
fn sized_scene(scene: &Scene, settings: &EvalSettings) -> Scene {
    let mut scene = scene.clone();
    if let Some((width, height)) = settings.image_size {
        scene.camera.width = width;
        scene.camera.height = height;
    }
    scene
}

/// Every measurement, in the order the progress messages announce, with its figures.
fn measure(
    scene: &Scene,
    model: &ModelInfo,
    backends: &Backends,
    settings: &EvalSettings,
    dir: &Path,
    progress: Progress,
) -> Result<Measured> {
    let truth: Arc<dyn Visibility> = backends.truth.tracer.clone();
    let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
    let neural = NeuralVisibility::new(model.classifier.clone(), truth.clone(), r_min, r_max);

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
    let ground = ground_settings(scene, settings);
    let ious = iou_by_distance(&ground, r_min, truth.as_ref(), &neural);
    iou_plot(&ious, dir)?;

    progress("light sweep: ray traced vs learned renders (point light, then sphere light)");
    neural.reset_counts();
    let tracer = backends.truth.tracer.as_ref();
    let sweep = light_sweep(scene, tracer, &neural, &settings.sweep, dir)?;
    let sweep_counts = neural.counts();

    progress("timing every back end on the same shadow segments");
    let timing = timing_table(scene, model, backends, settings, &ground)?;
    error_vs_time_plot(&timing, dir)?;

    confusion_figure(&per_ray.confusion, &dir.join("confusion.png"))?;
    let model_figures = copy_model_figures(model, dir)?;
    Ok(Measured {
        per_ray,
        walls,
        box_figures,
        ious,
        sweep,
        sweep_counts,
        timing,
        model_figures,
    })
}

/// The ground-plane masks of the thesis set-up at the settings' resolution and
/// distances, on the scene's first receiver.
fn ground_settings(scene: &Scene, settings: &EvalSettings) -> GroundSettings {
    let (plane_point, plane_normal) = ground_plane(scene);
    let mut ground = GroundSettings::thesis(plane_point, plane_normal);
    ground.resolution = settings.ground_resolution;
    ground.distances = settings.distances.clone();
    ground
}

fn ground_plane(scene: &Scene) -> (Vec3, Vec3) {
    match scene.receivers.first() {
        Some(Receiver::Plane { point, normal }) => (*point, normal.normalize()),
        None => (Vec3::new(0.0, 0.0, -1.0), Vec3::Z),
    }
}

/// The `--json` record of the measurements.
fn summarise(
    scene: &Scene,
    model: &ModelInfo,
    settings: &EvalSettings,
    measured: &Measured,
    dir: &Path,
) -> EvalSummary {
    let (per_ray, sweep) = (&measured.per_ray, &measured.sweep);
    // Sweep errors by light type: point lights have radius 0.
    let of_type = |soft: bool, value: fn(&super::sweep::SweepRow) -> f64| -> Vec<f64> {
        sweep
            .rows
            .iter()
            .filter(|r| (r.radius > 0.0) == soft)
            .map(value)
            .collect()
    };
    let mse_hard = mean(&of_type(false, |r| r.mse));
    let mse_soft = mean(&of_type(true, |r| r.mse));
    EvalSummary {
        scene: scene.name.clone(),
        model: model.path.display().to_string(),
        iou_by_distance: measured
            .ious
            .iter()
            .map(|r| (format!("{}", r.distance), r.iou))
            .collect(),
        silhouette_accuracy: per_ray.band.accuracy(),
        other_accuracy: per_ray.other.accuracy(),
        false_negative_rate: per_ray.confusion.false_negative_rate(),
        false_positive_rate: per_ray.confusion.false_positive_rate(),
        flip_soft: mean(&of_type(true, |r| r.flip as f64)),
        mse: mean(&[mse_hard, mse_soft]),
        mse_hard,
        mse_soft,
        confusion: ConfusionSummary::of(&per_ray.confusion),
        accuracy: per_ray.confusion.accuracy(),
        query_ns: query_ns(&measured.timing),
        hybrid_confidence: settings.confidences[0],
        timing: measured.timing.clone(),
        sweep: sweep.rows.clone(),
        sweep_query_counts: measured.sweep_counts,
        report: dir.join("index.html").display().to_string(),
    }
}

/// `dir/summary.json`, pretty-printed, written atomically.
fn write_summary(summary: &EvalSummary, dir: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(&summary.to_json()).unwrap_or_default();
    crate::support::output::write_atomically(&dir.join("summary.json"), |file| {
        use std::io::Write;
        file.write_all(text.as_bytes())
            .map_err(|e| Error::runtime(format!("cannot write summary.json: {e}")))
    })
}
