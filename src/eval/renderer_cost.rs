//! The evaluation's measurements on the renderer's own work: every back end
//! priced on the shadow segments of the scene's renders
//! ([`super::segment_cost`]), and the exact mode rendered against the truth
//! ([`super::exact`]).
//!
//! Contract. The model is priced under the name `model`: `neural_model`,
//! `hybrid_model` (the first τ of the settings; the others as
//! `hybrid_model@τ`) and `exact_model`, beside the ground truth and the other
//! geometric back ends by their names. The exact mode uses the model file's
//! calibration when it was made on this scene, else one made with the settings'
//! calibration counts (reported as such).

use super::exact::{exact_sweep, ExactSummary};
use super::ground::{iou_by_distance, mask_confusion, GroundSettings};
use super::per_light::fixed_light_set;
use super::segment_cost::{price_segments, PricedModel, PricingSettings, SegmentPricing};
use super::segment_workload::SegmentWorkload;
use super::settings::{Backends, EvalSettings, ModelInfo};
use crate::scene::Scene;
use crate::train::calibrate::calibration_for;
use crate::visibility::hybrid::HybridVisibility;
use crate::visibility::Visibility;
use crate::Result;
use std::sync::Arc;

/// The name the evaluated model's keys carry.
pub const MODEL_KEY: &str = "model";

/// The exact mode on the sweep and the ground masks, then every back end on
/// the scene's segments.
pub fn measure_renderer_cost(
    scene: &Scene,
    model: &ModelInfo,
    backends: &Backends,
    settings: &EvalSettings,
    ground: &GroundSettings,
    progress: &dyn Fn(&str),
) -> Result<(ExactSummary, SegmentPricing)> {
    let truth: Arc<dyn Visibility> = backends.truth.tracer.clone();
    let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
    progress("the exact mode: its calibration, then the sweep rendered with it against the truth");
    let (calibration, source) = calibration_for(
        scene,
        model.exact_calibration.as_ref(),
        model.classifier.as_ref(),
        truth.as_ref(),
        &settings.calibration,
        progress,
    )?;
    let exact = HybridVisibility::with_thresholds(
        model.classifier.clone(),
        truth.clone(),
        r_min,
        r_max,
        calibration.thresholds,
    );
    let tracer = backends.truth.tracer.as_ref();
    let ious = iou_by_distance(ground, (r_min, r_max), truth.as_ref(), &exact);
    let masks = mask_confusion(&ious);
    let (difference, routing) = exact_sweep(scene, tracer, &exact, &settings.sweep)?;
    let exact_summary = ExactSummary {
        thresholds: calibration.thresholds,
        calibration: calibration.clone(),
        calibration_source: source,
        renders: difference.renders,
        pixels: difference.pixels,
        differing_pixels: difference.differing,
        max_pixel_difference: difference.largest,
        traced_fraction: routing.traced_fraction(),
        routing,
        iou_min: ious.iter().map(|r| r.iou).fold(f64::INFINITY, f64::min),
        iou_min_over_lights: fixed_light_set(&ious, &[], r_min).iou_min,
        mask_false_negative_rate: masks.false_negative_rate(),
        mask_false_positive_rate: masks.false_positive_rate(),
    };
    progress("every back end on the shadow segments of the scene's own renders");
    let workload = SegmentWorkload::record(scene, tracer)?;
    let others = backends
        .others
        .iter()
        .map(|other| {
            let backend: Arc<dyn Visibility> = other.tracer.clone();
            (other.kind.name().to_string(), backend)
        })
        .collect();
    let priced = PricedModel {
        name: MODEL_KEY.to_string(),
        classifier: model.classifier.clone(),
        exact: Some(calibration.thresholds),
    };
    let pricing_settings = PricingSettings {
        rounds: settings.segment_rounds,
        min_segments: settings.segment_min,
        hybrid_confidences: settings.confidences.clone(),
        ..PricingSettings::standard(r_min, r_max)
    };
    let pricing = price_segments(
        &workload,
        (backends.truth.kind.name(), truth),
        others,
        &[priced],
        &pricing_settings,
    )?;
    Ok((exact_summary, pricing))
}
