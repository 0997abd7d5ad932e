//! The evaluation summary: every headline number of one `rayvis eval` run as one
//! typed record.
//!
//! Contract. [`super::evaluate::evaluate`] returns an [`EvalSummary`]; the report
//! renders its numbers from it, `rayvis eval --json` prints it and `summary.json`
//! holds it. [`EvalSummary::to_json`] is the JSON form: serde's field names are the
//! keys, objects with their keys sorted (serde_json's map order), so the same run
//! prints the same bytes. A rate over an empty set is 0 (see
//! [`crate::metrics::Confusion`]); a value that could not be measured is `null`.

use super::exact::ExactSummary;
use super::figures::WorstLightFigure;
use super::hybrid_sweep::HybridPoint;
use super::per_light::{LightEntry, LightSet, MaskRates};
use super::per_ray::RadiusBand;
use super::query_end::QueryEndStudy;
use super::random_lights::RandomLightSettings;
use super::segment_cost::SegmentPricing;
use super::settings::TrainingRecord;
use super::sweep::SweepRow;
use super::timing::{TimedBackend, TimingRow};
use crate::metrics::Confusion;
use crate::visibility::neural::QueryCounts;
use serde::Serialize;
use std::collections::BTreeMap;

/// The `confusion` object: counts, the row-normalised matrix and the class shares.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConfusionSummary {
    /// Counts of the four outcomes over every evaluation ray.
    pub counts: Confusion,
    /// `[[TN, FP], [FN, TP]]` divided by the row sums (rows = truth).
    pub normalised: [[f64; 2]; 2],
    /// `[fraction visible, fraction occluded]` of the truth.
    pub class_distribution: [f64; 2],
}

impl ConfusionSummary {
    /// The summary of `confusion`.
    pub fn of(confusion: &Confusion) -> Self {
        ConfusionSummary {
            counts: *confusion,
            normalised: confusion.normalised(),
            class_distribution: confusion.class_distribution(),
        }
    }
}

/// Everything `rayvis eval --json` prints (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalSummary {
    /// Scene name.
    pub scene: String,
    /// Path of the model file.
    pub model: String,
    /// Mean ground-shadow IoU per nominal light distance (key: the distance as text).
    pub iou_by_distance: BTreeMap<String, f64>,
    /// Per-ray accuracy inside the silhouette band.
    pub silhouette_accuracy: f64,
    /// Per-ray accuracy outside the silhouette band.
    pub other_accuracy: f64,
    /// Per-ray false-negative (light leak) rate.
    pub false_negative_rate: f64,
    /// Per-ray false-positive (phantom shadow) rate.
    pub false_positive_rate: f64,
    /// Mean FLIP of the soft-shadow sweep renders.
    pub flip_soft: f64,
    /// Mean of `mse_hard` and `mse_soft`.
    pub mse: f64,
    /// Mean MSE of the point-light sweep renders.
    pub mse_hard: f64,
    /// Mean MSE of the sphere-light sweep renders.
    pub mse_soft: f64,
    /// The per-ray confusion matrix.
    pub confusion: ConfusionSummary,
    /// Per-ray accuracy over every evaluation ray.
    pub accuracy: f64,
    /// ns per query of each timed back end (the hybrid at the first τ given).
    pub query_ns: BTreeMap<TimedBackend, f64>,
    /// The τ of the `hybrid` entry of `query_ns`.
    pub hybrid_confidence: f32,
    /// Every timed back end (the hybrid once per τ).
    pub timing: Vec<TimingRow>,
    /// The light sweep's pairs of renders.
    pub sweep: Vec<SweepRow>,
    /// How the learned back end answered the sweep's receiver segments.
    pub sweep_query_counts: QueryCounts,
    /// Path of the report page.
    pub report: String,

    /// Image-space false-negative (light leak) rate of the ground shadow masks.
    pub mask_false_negative_rate: f64,
    /// Image-space false-positive (phantom shadow) rate of the ground shadow masks.
    pub mask_false_positive_rate: f64,
    /// ns per network query: the classifier alone, batched, on the crossing set.
    pub network_query_ns: f64,
    /// Silhouette-band accuracy per band width (key: the width in radians as text).
    pub band_accuracy: BTreeMap<String, f64>,
    /// Mean FLIP over the shadow regions of the soft-shadow sweep.
    pub flip_shadow: f64,
    /// The model's training preset, when its file records one.
    pub preset: Option<String>,

    /// Lowest mean IoU over the distances (each distance's IoU a mean over its
    /// directions, the bounding sphere's distance included).
    pub iou_min: f64,
    /// Mean IoU over the distances.
    pub iou_mean: f64,
    /// Every fixed light (distance × direction), one entry each.
    pub iou_by_light: Vec<LightEntry>,
    /// Lowest IoU of any fixed light outside the bounding sphere.
    pub iou_min_over_lights: f64,
    /// Mean IoU of the fixed lights outside the bounding sphere.
    pub iou_mean_over_lights: f64,
    /// The fixed light of lowest IoU outside the bounding sphere.
    pub worst_light: Option<LightEntry>,
    /// The worst fixed light's figure (truth, learned, compared) in the report
    /// folder, when there is a worst light.
    pub worst_light_figure: Option<WorstLightFigure>,
    /// Leak and phantom of the ground masks per nominal distance.
    pub mask_by_distance: BTreeMap<String, MaskRates>,
    /// Leak and phantom over the distances outside the bounding sphere.
    pub mask_outside_sphere: MaskRates,
    /// Phantom rate of the ground masks over the pixels whose segment the network
    /// is asked (beside `mask_false_positive_rate`, over every lit pixel).
    pub mask_false_positive_rate_asked: f64,
    /// The random lights ([`super::random_lights`]), measured like the fixed ones.
    pub random_lights: RandomLightsSummary,
    /// The sweep's errors over the shadow regions.
    pub shadow_region: ShadowRegionSummary,
    /// How the learned back end routed the ground segments, per distance.
    pub ground_routing: BTreeMap<String, QueryCounts>,
    /// Every back end on the crossing set (the segments the network answers).
    pub crossing: CrossingSummary,
    /// Per-ray accuracy by radius band of the ray's start.
    pub band_by_radius: Vec<RadiusBand>,
    /// Box-projection raw-output MSE, over every wall pixel and over those the
    /// network is asked.
    pub box_projection_mse: BoxProjectionMse,
    /// The hybrid swept over τ on the ground masks.
    pub hybrid_sweep: Vec<HybridPoint>,
    /// Mean ground-shadow IoU of the other geometric back ends against the truth.
    pub reference_iou: BTreeMap<TimedBackend, f64>,
    /// Lowest single-light IoU (outside the bounding sphere) of the other
    /// geometric back ends against the truth.
    pub reference_iou_min_over_lights: BTreeMap<TimedBackend, f64>,
    /// Querying the network from the light end against from the shading point.
    pub query_end: QueryEndStudy,
    /// How the model was trained (preset, samples, epochs, seconds, file size).
    pub training: TrainingRecord,
    /// The exact mode: its thresholds, and the sweep rendered with it against
    /// the truth (differing pixels, largest difference, traced fraction).
    pub exact: ExactSummary,
    /// Every back end priced on the shadow segments of the scene's own renders
    /// (`ns_per_segment` keyed by back end: the ground truth's name, `bvh`,
    /// `neural_model`, `hybrid_model`, `hybrid_model@τ`, `exact_model`).
    pub segments: SegmentPricing,
}

/// The `random_lights` object: how they were drawn, every light, and their
/// minimum, mean and worst.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RandomLightsSummary {
    /// Number of lights.
    pub count: usize,
    /// Largest sphere radius.
    pub max_radius: f32,
    /// Sample points per sphere light.
    pub samples_per_light: usize,
    /// Every light, in the order drawn.
    pub lights: Vec<LightEntry>,
    /// Lowest IoU.
    pub iou_min: f64,
    /// Mean IoU.
    pub iou_mean: f64,
    /// The light of lowest IoU.
    pub worst_light: Option<LightEntry>,
    /// Mean light leak over the lights.
    pub leak_mean: f64,
    /// Largest light leak of a light.
    pub leak_max: f64,
    /// Mean phantom rate over the asked pixels, over the lights.
    pub phantom_asked_mean: f64,
}

impl RandomLightsSummary {
    /// The summary of `set`, drawn with `settings`.
    pub fn of(set: &LightSet, settings: &RandomLightSettings) -> Self {
        let values = |f: fn(&LightEntry) -> f64| set.lights.iter().map(f).collect::<Vec<_>>();
        RandomLightsSummary {
            count: settings.count,
            max_radius: settings.max_radius,
            samples_per_light: settings.samples,
            lights: set.lights.clone(),
            iou_min: set.iou_min,
            iou_mean: set.iou_mean,
            worst_light: set.worst_light().cloned(),
            leak_mean: mean(&values(|l| l.leak)),
            leak_max: values(|l| l.leak).into_iter().fold(0.0, f64::max),
            phantom_asked_mean: mean(&values(|l| l.phantom_asked)),
        }
    }
}

/// The sweep's errors over the shadow regions (see [`super::shadow_region`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ShadowRegionSummary {
    /// Dilation of the region, pixels.
    pub dilation: u32,
    /// Mean region MSE of the point-light pairs.
    pub mse_hard: f64,
    /// Mean region MSE of the sphere-light pairs.
    pub mse_soft: f64,
    /// Mean region FLIP of the point-light pairs.
    pub flip_hard: f64,
    /// Mean region FLIP of the sphere-light pairs (= `flip_shadow`).
    pub flip_soft: f64,
}

/// The crossing set: how the timing set was routed, and every back end on the
/// part of it the network answers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CrossingSummary {
    /// How the learned back end routes the timing set.
    pub routing: QueryCounts,
    /// ns per query on the crossing set (the hybrid at the first τ).
    pub query_ns: BTreeMap<TimedBackend, f64>,
    /// Every back end on the crossing set.
    pub timing: Vec<TimingRow>,
}

/// Box-projection raw-output MSE against the traced umbra, mean over walls.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BoxProjectionMse {
    /// Over every wall pixel.
    pub all: f64,
    /// Over the wall pixels whose segment the network is asked.
    pub asked: f64,
    /// Fraction of wall pixels whose segment the network is asked.
    pub asked_fraction: f64,
}

impl EvalSummary {
    /// The JSON object (keys sorted at every level).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// Mean of `values` (0 for none).
pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        0.0
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}

/// ns per query of the first row of each back end in `timing` (the hybrid's first
/// row is its first τ).
pub fn query_ns(timing: &[TimingRow]) -> BTreeMap<TimedBackend, f64> {
    let mut map = BTreeMap::new();
    for row in timing {
        map.entry(row.backend).or_insert(row.ns_per_query);
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::Backend;

    fn row(backend: TimedBackend, ns: f64) -> TimingRow {
        TimingRow {
            backend,
            confidence: None,
            ns_per_query: ns,
            mask_mse: 0.0,
            traced_fraction: None,
        }
    }

    #[test]
    fn query_ns_keeps_the_first_row_of_each_back_end_and_prints_names() {
        let timing = [
            row(TimedBackend::from(Backend::Embree), 10.0),
            row(TimedBackend::Neural, 30.0),
            row(TimedBackend::Hybrid, 20.0),
            row(TimedBackend::Hybrid, 25.0),
        ];
        let map = query_ns(&timing);
        assert_eq!(map[&TimedBackend::Hybrid], 20.0);
        let json = serde_json::to_value(&map).unwrap();
        assert_eq!(
            json,
            serde_json::json!({"embree": 10.0, "neural": 30.0, "hybrid": 20.0})
        );
    }

    #[test]
    fn mean_of_nothing_is_zero() {
        assert_eq!(mean(&[]), 0.0);
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
    }
}
