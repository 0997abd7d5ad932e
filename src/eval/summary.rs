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
use super::hybrid_sweep::HybridPoint;
use super::per_ray::RadiusBand;
use super::query_end::QueryEndStudy;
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

    /// Lowest mean IoU over the distances.
    pub iou_min: f64,
    /// Mean IoU over the distances.
    pub iou_mean: f64,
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
