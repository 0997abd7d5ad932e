//! The reports of a run directory: `metrics.jsonl` and the training curves after
//! every epoch, the best model's confusion matrix (JSON and PNG) at the end.

use super::metrics::{self, EpochMetrics};
use super::plots;
use crate::{Error, Result};
use std::path::Path;

/// `metrics.jsonl` and the curves every epoch; the confusion matrix at the end.
pub(super) fn write_reports(
    run_dir: &Path,
    history: &[EpochMetrics],
    finished: bool,
    best_epoch: u64,
) -> Result<()> {
    let jsonl = metrics::to_jsonl(history);
    let path = run_dir.join("metrics.jsonl");
    crate::support::output::write_atomically(&path, |file| {
        use std::io::Write;
        file.write_all(jsonl.as_bytes())
            .map_err(|e| Error::runtime(format!("{}: {e}", path.display())))
    })?;
    plots::training_curves(&run_dir.join("training_curves.png"), history)?;
    if finished && best_epoch > 0 {
        let best = &history[best_epoch as usize - 1];
        let confusion = best.val_confusion;
        let json = serde_json::json!({
            "epoch": best_epoch,
            "counts": confusion,
            "normalised": confusion.normalised(),
            "rows": ["true escapes (y = 0)", "true occluded (y = 1)"],
            "columns": ["predicted escapes", "predicted occluded"],
            "accuracy": confusion.accuracy(),
        });
        let path = run_dir.join("confusion_matrix.json");
        crate::support::output::write_atomically(&path, |file| {
            use std::io::Write;
            file.write_all(
                serde_json::to_string_pretty(&json)
                    .unwrap_or_default()
                    .as_bytes(),
            )
            .map_err(|e| Error::runtime(format!("{}: {e}", path.display())))
        })?;
        plots::confusion_matrix(
            &run_dir.join("confusion_matrix.png"),
            &confusion,
            &format!("best model (epoch {best_epoch}), validation, row-normalised"),
        )?;
    }
    Ok(())
}
