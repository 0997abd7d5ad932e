//! What each epoch measured, the confusion matrix, and `metrics.jsonl`.
//!
//! Accuracy and the confusion matrix use the threshold `σ(z) > 0.5` ⇔ `z > 0`;
//! "positive" is the occluded class (`y = 1`). The normalised confusion matrix
//! divides each row (true class) by its count, as in the thesis's Fig. 5.x.

use serde::{Deserialize, Serialize};

use crate::metrics::Confusion;

/// One line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    /// 1-based epoch.
    pub epoch: u64,
    /// Optimiser steps taken so far.
    pub steps: u64,
    /// Mean training loss over the epoch's batches (weighted by rows).
    pub train_loss: f64,
    /// Training accuracy (batch-statistics mode, as the batches were seen).
    pub train_accuracy: f64,
    /// Validation loss (inference mode).
    pub val_loss: f64,
    /// Validation accuracy (inference mode).
    pub val_accuracy: f64,
    /// Fraction of this epoch's training rows that are occluded (class distribution).
    pub train_occluded_fraction: f64,
    /// Fraction of validation rows that are occluded.
    pub val_occluded_fraction: f64,
    /// Validation confusion counts.
    pub val_confusion: Confusion,
    /// Seconds spent training this epoch (excluding validation).
    pub train_seconds: f64,
    /// Training rows per second this epoch.
    pub train_samples_per_s: f64,
    /// Training rows this epoch.
    #[serde(default)]
    pub train_rows: u64,
    /// Hard (near-silhouette) rows among them.
    #[serde(default)]
    pub hard_rows: u64,
    /// Validation rows in the silhouette band (0.01 rad; 0 when not measured).
    #[serde(default)]
    pub val_band_rows: u64,
    /// Validation accuracy on those rows (inference mode), when measured.
    #[serde(default)]
    pub val_band_accuracy: Option<f64>,
}

/// `metrics.jsonl`: one JSON object per epoch.
pub fn to_jsonl(history: &[EpochMetrics]) -> String {
    history
        .iter()
        .map(|m| serde_json::to_string(m).unwrap_or_default() + "\n")
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confusion_normalises_rows() {
        let mut confusion = Confusion::default();
        for _ in 0..3 {
            confusion.add(false, false);
        }
        confusion.add(false, true);
        confusion.add(true, true);
        confusion.add(true, false);
        assert_eq!(confusion.total(), 6);
        assert!((confusion.accuracy() - 4.0 / 6.0).abs() < 1e-12);
        assert_eq!(confusion.normalised(), [[0.75, 0.25], [0.5, 0.5]]);
    }
}
