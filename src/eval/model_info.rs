//! Loading the model under evaluation, with the checks `rayvis eval` owes its user:
//! a file that is not a model, or one whose network does not take the input its
//! encoding produces, is an input error (from [`Model::load`]); a model trained on
//! another scene (scene hash in its metadata) is refused unless `force`, and
//! warned about either way.

use super::settings::ModelInfo;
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
    if !path.is_file() {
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
    if let Some(accuracy) = metadata.validation_accuracy {
        lines.push(("validation accuracy".to_string(), format!("{accuracy:.4}")));
    }
    Ok(ModelInfo {
        classifier: Arc::new(model),
        path: path.to_path_buf(),
        metadata: lines,
        run_dir: path.parent().map(Path::to_path_buf),
    })
}

fn short(hash: &str) -> &str {
    &hash[..hash.len().min(12)]
}
