//! Loading the model under evaluation, with the checks `rayvis eval` owes its user:
//! a file that is not a model, or one whose network does not take the input its
//! encoding produces, is an input error (from [`Model::load`]); a model trained on
//! another scene (scene hash in its metadata) is refused unless `force`, and
//! warned about either way.
//!
//! How the model was trained ([`TrainingRecord`]: preset, samples, epochs,
//! seconds, seed, settings) is read from the file's safetensors metadata keys
//! `preset`, `training_samples`, `training_epochs`, `training_seconds`,
//! `training_seed` and `preset_settings` when present
//! (values as text, JSON strings and numbers accepted; the seconds, which the
//! trainer leaves out of the file, from the `metrics.jsonl` of the run folder the
//! model sits in); files that predate them give `None`, shown as "—".

use super::settings::{ModelInfo, TrainingRecord};
use crate::nn::model::Model;
use crate::scene::Scene;
use crate::{Error, Result};
use std::path::Path;
use std::sync::Arc;

/// Load `path` for evaluation on `scene`. `warn` receives the scene-hash warning.
pub fn load_model(
    path: &Path,
    scene: &Scene,
    force: bool,
    warn: &dyn Fn(&str),
) -> Result<ModelInfo> {
    if !path.exists() {
        return Err(Error::in_file(path, "--model: no such file"));
    }
    let model = Model::load(path)?;
    model.expect_input_size(model.encoding().input_size())?;
    let metadata = model.metadata().clone();
    if metadata.scene_hash != scene.content_hash {
        let message = format!(
            "the model was trained on scene {:?} (hash {}) but {} has hash {}",
            metadata.scene_name,
            short(&metadata.scene_hash),
            scene.name,
            short(&scene.content_hash)
        );
        if !force {
            return Err(Error::in_file(
                path,
                format!("{message}; pass --force to evaluate it anyway"),
            ));
        }
        warn(&format!("warning: {message} (evaluating anyway: --force)"));
    }
    let mut lines = vec![
        (
            "architecture".to_string(),
            format!("{:?}", metadata.architecture),
        ),
        ("encoding".to_string(), metadata.encoding.name().to_string()),
        ("trained on scene".to_string(), metadata.scene_name.clone()),
        ("scene hash".to_string(), metadata.scene_hash.clone()),
        ("epoch".to_string(), metadata.epoch.to_string()),
    ];
    let training = training_record(path)?;
    lines.extend(training.lines());
    if let Some(accuracy) = metadata.validation_accuracy {
        lines.push(("validation accuracy".to_string(), format!("{accuracy:.4}")));
    }
    Ok(ModelInfo {
        classifier: Arc::new(model),
        path: path.to_path_buf(),
        metadata: lines,
        run_dir: path.parent().map(Path::to_path_buf),
        training,
        exact_calibration: metadata.exact_calibration.clone(),
    })
}

/// The training record of the model file at `path` (see the module docs).
pub fn training_record(path: &Path) -> Result<TrainingRecord> {
    let bytes = crate::nn::file::read_bytes(path)?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
        .map_err(|e| Error::in_file(path, format!("not a safetensors file ({e})")))?;
    let info = header.metadata().clone().unwrap_or_default();
    // A value as plain text: a JSON string loses its quotes, anything else is kept.
    let text = |key: &str| {
        info.get(key)
            .map(|v| serde_json::from_str::<String>(v).unwrap_or_else(|_| v.trim().to_string()))
    };
    let number = |key: &str| text(key).and_then(|v| v.parse::<f64>().ok());
    let epochs = number("training_epochs").map(|v| v as u64);
    let seconds = number("training_seconds")
        .or_else(|| epochs.and_then(|epochs| seconds_from_run_folder(path, epochs)));
    Ok(TrainingRecord {
        preset: text("preset").filter(|p| !p.is_empty()),
        samples: number("training_samples").map(|v| v as u64),
        epochs,
        seconds,
        model_bytes: bytes.len() as u64,
        seed: number("training_seed").map(|v| v as u64),
        settings: info
            .get("preset_settings")
            .filter(|v| v.as_str() != "null")
            .cloned(),
    })
}

/// The training seconds of epochs `1 ..= epochs` from the `metrics.jsonl` beside
/// the model (a run folder's), when it lists every one of them.
fn seconds_from_run_folder(model: &Path, epochs: u64) -> Option<f64> {
    let text = std::fs::read_to_string(model.parent()?.join("metrics.jsonl")).ok()?;
    let mut total = 0.0;
    let mut counted = 0;
    for line in text.lines() {
        let record: serde_json::Value = serde_json::from_str(line).ok()?;
        if record["epoch"].as_u64()? <= epochs {
            total += record["train_seconds"].as_f64()?;
            counted += 1;
        }
    }
    (counted == epochs).then_some(total)
}

fn short(hash: &str) -> &str {
    &hash[..hash.len().min(12)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_come_from_the_run_folder_for_the_models_epochs_only() {
        let directory = tempfile::tempdir().unwrap();
        let model = directory.path().join("best.safetensors");
        let lines = [
            r#"{"epoch":1,"train_seconds":1.5}"#,
            r#"{"epoch":2,"train_seconds":2.25}"#,
            r#"{"epoch":3,"train_seconds":4.0}"#,
        ];
        std::fs::write(directory.path().join("metrics.jsonl"), lines.join("\n")).unwrap();
        // The best model of epoch 2: epochs 1 and 2, not 3.
        assert_eq!(seconds_from_run_folder(&model, 2), Some(3.75));
        assert_eq!(seconds_from_run_folder(&model, 3), Some(7.75));
        // An epoch the log does not reach, or no log at all: unknown.
        assert_eq!(seconds_from_run_folder(&model, 4), None);
        let elsewhere = tempfile::tempdir().unwrap();
        assert_eq!(
            seconds_from_run_folder(&elsewhere.path().join("m.safetensors"), 1),
            None
        );
    }
}
