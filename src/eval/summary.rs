//! The evaluation summary: every headline number of one `rayvis eval` run as one
//! typed record.
//!
//! Contract. [`super::evaluate::evaluate`] returns an [`EvalSummary`]; the report
//! renders its numbers from it, `rayvis eval --json` prints it and `summary.json`
//! holds it. [`EvalSummary::to_json`] is the JSON form: serde's field names are the
//! keys, objects with their keys sorted (serde_json's map order), so the same run
//! prints the same bytes. A rate over an empty set is 0 (see
//! [`crate::metrics::Confusion`]); a value that could not be measured is `null`.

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
