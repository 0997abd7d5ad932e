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
use super::exact::ExactSummary;
use super::figures::{
    box_figures, confusion_figure, copy_model_figures, error_vs_time_plot, iou_plot,
    worst_light_figure, WorstLightFigure,
};
use super::ground::{iou_by_distance, mask_confusion, DistanceIou, GroundSettings};
use super::hybrid_sweep::{hybrid_flip, hybrid_sweep, HybridPoint};
use super::per_light::{
    asked_phantom, fixed_clippings, fixed_light_set, mask_by_distance, mask_outside_sphere,
    LightSet,
};
use super::per_ray::{per_ray_accuracy, PerRayAccuracy};
use super::query_end::{query_end_study, QueryEndStudy};
use super::random_lights::{draw_random_lights, random_light_set};
use super::renderer_cost::measure_renderer_cost;
use super::report::Report;
use super::report_text::{fill, Measurements};
use super::segment_cost::SegmentPricing;
use super::settings::{Backends, EvalSettings, ModelInfo};
use super::summary::{
    mean, query_ns, BoxProjectionMse, ConfusionSummary, CrossingSummary, EvalSummary,
    RandomLightsSummary, ShadowRegionSummary,
};
use super::sweep::{light_sweep, sweep_mean, SweepResult};
use super::timing::{
    crossing_segments, ordered_confidences, time_classifier, timing_segments, timing_table,
    TimedBackend, TimingRow, MIN_TIMED_ROWS,
};
use crate::scene::{Receiver, Scene};
use crate::visibility::neural::{NeuralVisibility, QueryCounts};
use crate::visibility::Visibility;
use crate::{Error, Result};
use glam::Vec3;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// Progress callback: one message per stage.
pub type Progress<'a> = &'a dyn Fn(&str);

/// Everything measured, before it is summarised and reported.
pub(crate) struct Measured {
    pub(crate) per_ray: PerRayAccuracy,
    pub(crate) walls: Vec<WallProjection>,
    pub(crate) box_figures: Vec<(f32, String)>,
    pub(crate) ground: GroundMeasures,
    pub(crate) worst_light_figure: Option<WorstLightFigure>,
    pub(crate) sweep: SweepResult,
    pub(crate) sweep_counts: QueryCounts,
    pub(crate) timing: Vec<TimingRow>,
    pub(crate) crossing: CrossingSummary,
    pub(crate) network_query_ns: f64,
    pub(crate) model_figures: Vec<(String, String)>,
    pub(crate) exact: ExactSummary,
    pub(crate) segments: SegmentPricing,
}

/// The measurements on the ground masks.
pub(crate) struct GroundMeasures {
    pub(crate) ious: Vec<DistanceIou>,
    pub(crate) lights: LightSet,
    pub(crate) random: LightSet,
    pub(crate) hybrid: Vec<HybridPoint>,
    pub(crate) reference_iou: BTreeMap<TimedBackend, f64>,
    pub(crate) reference_iou_min_over_lights: BTreeMap<TimedBackend, f64>,
    pub(crate) query_end: QueryEndStudy,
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
            ious: &measured.ground.ious,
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

    progress("per-ray accuracy on fresh Algorithm-1 rays (silhouette bands vs the rest)");
    let per_ray = per_ray_accuracy(
        &scene.sampling,
        truth.as_ref(),
        model.classifier.as_ref(),
        (settings.seed, settings.per_ray_count),
        (settings.band_angle, &settings.band_widths),
        &ordered_confidences(&settings.confidences),
    );

    progress("box projection on the six walls of the 5×5×5 box");
    let walls = box_projection(
        &scene.geometry.bounds(),
        &settings.box_projection,
        truth.as_ref(),
        Some(&neural),
    );
    let box_figures = box_figures(&walls, &settings.box_projection, dir)?;

    let ground = ground_settings(scene, settings);
    let ground_measures = measure_ground(scene, model, backends, settings, &ground, progress)?;
    iou_plot(&ground_measures.ious, dir)?;
    let worst_light_figure = ground_measures
        .lights
        .worst_light()
        .map(|light| {
            let position = Vec3::from(light.position);
            worst_light_figure(&ground, position, truth.as_ref(), &neural, dir)
        })
        .transpose()?;

    progress("light sweep: ray traced vs learned renders (point light, then sphere light)");
    neural.reset_counts();
    let tracer = backends.truth.tracer.as_ref();
    let sweep = light_sweep(scene, tracer, &neural, &settings.sweep, dir)?;
    let sweep_counts = neural.counts();

    progress(
        "timing every back end on the same shadow segments, then on those the network answers",
    );
    let segments = timing_segments(&ground, settings);
    let timing = timing_table(scene, model, backends, settings, &segments)?;
    error_vs_time_plot(&timing, dir)?;
    let (crossing, network_query_ns) =
        measure_crossing(scene, model, backends, settings, &segments)?;
    let (exact, segments) =
        measure_renderer_cost(scene, model, backends, settings, &ground, progress)?;

    confusion_figure(&per_ray.confusion, &dir.join("confusion.png"))?;
    let model_figures = copy_model_figures(model, dir)?;
    Ok(Measured {
        per_ray,
        walls,
        box_figures,
        ground: ground_measures,
        worst_light_figure,
        sweep,
        sweep_counts,
        timing,
        crossing,
        network_query_ns,
        model_figures,
        exact,
        segments,
    })
}

/// IoU by distance for the learned back end, the hybrid at every τ, the other
/// geometric back ends, and both query ends.
fn measure_ground(
    scene: &Scene,
    model: &ModelInfo,
    backends: &Backends,
    settings: &EvalSettings,
    ground: &GroundSettings,
    progress: Progress,
) -> Result<GroundMeasures> {
    let truth: Arc<dyn Visibility> = backends.truth.tracer.clone();
    let radii = (scene.normalisation.r_min, scene.sampling.r_max);
    let classifier = model.classifier.clone();
    progress("shadow-mask IoU on the ground plane by light distance");
    let neural = NeuralVisibility::new(classifier.clone(), truth.clone(), radii.0, radii.1);
    let ious = iou_by_distance(ground, radii, truth.as_ref(), &neural);
    let (lights, random) = measure_lights(scene, settings, ground, &ious, truth.as_ref(), &neural);
    progress("the same masks with the hybrid at every τ and with the other back ends");
    let confidences = ordered_confidences(&settings.confidences);
    let mut hybrid = hybrid_sweep(
        ground,
        radii,
        truth.clone(),
        classifier.clone(),
        &confidences,
    )?;
    progress("the light sweep rendered with the hybrid at every τ (its FLIP)");
    let tracer = backends.truth.tracer.as_ref();
    let learned = (truth.clone(), classifier.clone());
    hybrid_flip(scene, tracer, learned, &settings.sweep, &mut hybrid)?;
    // Each other back end: its mean IoU and its lowest single light.
    let references: Vec<(TimedBackend, f64, f64)> = backends
        .others
        .iter()
        .map(|other| {
            let rows = iou_by_distance(ground, radii, truth.as_ref(), other.tracer.as_ref());
            let iou = mean(&rows.iter().map(|r| r.iou).collect::<Vec<_>>());
            let lowest = fixed_light_set(&rows, &[], radii.0).iou_min;
            (TimedBackend::from(other.kind), iou, lowest)
        })
        .collect();
    let reference_iou = references.iter().map(|r| (r.0, r.1)).collect();
    let reference_iou_min_over_lights = references.iter().map(|r| (r.0, r.2)).collect();
    progress("the network asked from the light end against from the shading point");
    let query_end = query_end_study(ground, radii, truth, classifier);
    Ok(GroundMeasures {
        ious,
        lights,
        random,
        hybrid,
        reference_iou,
        reference_iou_min_over_lights,
        query_end,
    })
}

/// The fixed lights one by one (with their clipped shares) and the random lights,
/// `learned` against `truth`.
fn measure_lights(
    scene: &Scene,
    settings: &EvalSettings,
    ground: &GroundSettings,
    ious: &[DistanceIou],
    truth: &dyn Visibility,
    learned: &dyn Visibility,
) -> (LightSet, LightSet) {
    let radii = (scene.normalisation.r_min, scene.sampling.r_max);
    let clippings = fixed_clippings(ground, radii.0, truth);
    let fixed = fixed_light_set(ious, &clippings, radii.0);
    let drawn = draw_random_lights(settings.seed, &settings.random_lights, radii, ground);
    let samples = settings.random_lights.samples;
    let random = random_light_set(ground, &drawn, samples, radii, truth, learned);
    (fixed, random)
}

/// Every back end on the crossing set of `segments`, and the classifier alone;
/// the set is repeated to at least [`MIN_TIMED_ROWS`] segments so that every back
/// end runs the same large, batched workload.
fn measure_crossing(
    scene: &Scene,
    model: &ModelInfo,
    backends: &Backends,
    settings: &EvalSettings,
    segments: &[crate::geometry::Ray],
) -> Result<(CrossingSummary, f64)> {
    let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
    let (crossing, inputs) = crossing_segments(segments, r_min, r_max);
    let routing = super::ground::routing(segments, r_min, r_max);
    let copies = MIN_TIMED_ROWS.div_ceil(crossing.len().max(1));
    let timing = timing_table(scene, model, backends, settings, &crossing.repeat(copies))?;
    let network = time_classifier(model.classifier.as_ref(), &inputs, settings.timing_repeats);
    let summary = CrossingSummary {
        routing,
        query_ns: query_ns(&timing),
        timing,
    };
    Ok((summary, network))
}

/// The ground-plane masks of the thesis set-up at the settings' resolution,
/// extent, distances and directions, on the scene's first receiver.
fn ground_settings(scene: &Scene, settings: &EvalSettings) -> GroundSettings {
    let (plane_point, plane_normal) = ground_plane(scene);
    let mut ground = GroundSettings::thesis(plane_point, plane_normal);
    ground.resolution = settings.ground_resolution;
    ground.extent = settings.ground_extent;
    ground.distances = settings.distances.clone();
    ground.directions = settings.directions.clone();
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
    let (per_ray, rows) = (&measured.per_ray, &measured.sweep.rows);
    let ious = &measured.ground.ious;
    let (mse_hard, mse_soft) = (
        sweep_mean(rows, false, |r| r.mse),
        sweep_mean(rows, true, |r| r.mse),
    );
    let masks = mask_confusion(ious);
    let iou_values: Vec<f64> = ious.iter().map(|r| r.iou).collect();
    let distance_key = |r: &DistanceIou| format!("{}", r.distance);
    EvalSummary {
        scene: scene.name.clone(),
        model: model.path.display().to_string(),
        iou_by_distance: ious.iter().map(|r| (distance_key(r), r.iou)).collect(),
        silhouette_accuracy: per_ray.band.accuracy(),
        other_accuracy: per_ray.other.accuracy(),
        false_negative_rate: per_ray.confusion.false_negative_rate(),
        false_positive_rate: per_ray.confusion.false_positive_rate(),
        flip_soft: sweep_mean(rows, true, |r| r.flip as f64),
        mse: mean(&[mse_hard, mse_soft]),
        mse_hard,
        mse_soft,
        confusion: ConfusionSummary::of(&per_ray.confusion),
        accuracy: per_ray.confusion.accuracy(),
        query_ns: query_ns(&measured.timing),
        hybrid_confidence: settings.confidences[0],
        timing: measured.timing.clone(),
        sweep: rows.clone(),
        sweep_query_counts: measured.sweep_counts,
        report: dir.join("index.html").display().to_string(),
        mask_false_negative_rate: masks.false_negative_rate(),
        mask_false_positive_rate: masks.false_positive_rate(),
        network_query_ns: measured.network_query_ns,
        band_accuracy: per_ray
            .widths
            .iter()
            .map(|w| (format!("{}", w.angle), w.band.accuracy()))
            .collect(),
        flip_shadow: sweep_mean(rows, true, |r| r.flip_shadow),
        preset: model.training.preset.clone(),
        iou_min: iou_values.iter().copied().fold(f64::INFINITY, f64::min),
        iou_mean: mean(&iou_values),
        iou_by_light: measured.ground.lights.lights.clone(),
        iou_min_over_lights: measured.ground.lights.iou_min,
        iou_mean_over_lights: measured.ground.lights.iou_mean,
        worst_light: measured.ground.lights.worst_light().cloned(),
        worst_light_figure: measured.worst_light_figure.clone(),
        mask_by_distance: mask_by_distance(ious),
        mask_outside_sphere: mask_outside_sphere(ious, scene.normalisation.r_min),
        mask_false_positive_rate_asked: asked_phantom(ious),
        random_lights: RandomLightsSummary::of(&measured.ground.random, &settings.random_lights),
        shadow_region: ShadowRegionSummary {
            dilation: settings.sweep.shadow_dilation,
            mse_hard: sweep_mean(rows, false, |r| r.mse_shadow),
            mse_soft: sweep_mean(rows, true, |r| r.mse_shadow),
            flip_hard: sweep_mean(rows, false, |r| r.flip_shadow),
            flip_soft: sweep_mean(rows, true, |r| r.flip_shadow),
        },
        ground_routing: ious.iter().map(|r| (distance_key(r), r.routing)).collect(),
        crossing: measured.crossing.clone(),
        band_by_radius: per_ray.by_radius.clone(),
        box_projection_mse: box_projection_mse(&measured.walls),
        hybrid_sweep: completed_points(&measured.ground.hybrid, &measured.crossing.timing, per_ray),
        reference_iou: measured.ground.reference_iou.clone(),
        reference_iou_min_over_lights: measured.ground.reference_iou_min_over_lights.clone(),
        query_end: measured.ground.query_end.clone(),
        training: model.training.clone(),
        exact: measured.exact.clone(),
        segments: measured.segments.clone(),
    }
}

/// Mean raw-output MSE over the walls, over all pixels and over the asked ones.
fn box_projection_mse(walls: &[WallProjection]) -> BoxProjectionMse {
    let of = |f: fn(&WallProjection) -> Option<f64>| -> f64 {
        mean(&walls.iter().filter_map(f).collect::<Vec<_>>())
    };
    let pixels: u64 = walls.iter().map(|w| w.traced.len() as u64).sum();
    let asked: u64 = walls.iter().filter_map(WallProjection::asked_pixels).sum();
    BoxProjectionMse {
        all: of(WallProjection::raw_mse),
        asked: of(WallProjection::asked_mse),
        asked_fraction: asked as f64 / pixels.max(1) as f64,
    }
}

/// The hybrid points with each τ's ns per query on the crossing set and its
/// silhouette-band accuracy at every band width of the per-ray rays.
fn completed_points(
    points: &[HybridPoint],
    crossing: &[TimingRow],
    per_ray: &PerRayAccuracy,
) -> Vec<HybridPoint> {
    let widths: Vec<f32> = per_ray.widths.iter().map(|w| w.angle).collect();
    points
        .iter()
        .map(|point| {
            let row = crossing.iter().find(|r| {
                r.backend == TimedBackend::Hybrid && r.confidence == Some(point.confidence)
            });
            let bands = per_ray
                .hybrid
                .iter()
                .find(|h| h.confidence == point.confidence);
            // The widths of `band_accuracy` (the main angle is listed first).
            let band_accuracy = bands.map_or_else(Default::default, |h| {
                h.bands
                    .iter()
                    .skip(1)
                    .filter(|(angle, _)| widths.contains(angle))
                    .map(|(angle, band)| (format!("{angle}"), band.accuracy()))
                    .collect()
            });
            HybridPoint {
                crossing_ns: row.map(|r| r.ns_per_query),
                band_accuracy,
                ..point.clone()
            }
        })
        .collect()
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
