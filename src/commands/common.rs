//! Arguments and helpers shared by the commands: scene overrides, model paths
//! and JSON output.

use crate::scene::{Scene, SceneOverrides};
use crate::{Error, Result};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// Scene overrides accepted by every command that loads a scene.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct SceneArgs {
    /// Move the light to X,Y,Z.
    #[arg(long = "light-pos", value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub light_pos: Option<Vec3>,
    /// Light radius; 0 makes it a point light, > 0 a sphere light of equal power.
    #[arg(long = "light-radius", value_name = "R", allow_hyphen_values = true)]
    pub light_radius: Option<f32>,
}

impl SceneArgs {
    /// The overrides as a library record.
    pub fn overrides(&self) -> SceneOverrides {
        SceneOverrides {
            light_position: self.light_pos,
            light_radius: self.light_radius,
        }
    }

    /// Load `path` with these overrides.
    pub fn load(&self, path: &Path) -> Result<Scene> {
        Scene::load(path, &self.overrides())
    }
}

/// Parse `X,Y,Z` into a vector (finite components).
pub fn parse_vec3(text: &str) -> std::result::Result<Vec3, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z, got {text:?}"));
    }
    let mut values = [0.0f32; 3];
    for (value, part) in values.iter_mut().zip(&parts) {
        *value = part
            .parse::<f32>()
            .map_err(|_| format!("{part:?} is not a number"))?;
        if !value.is_finite() {
            return Err(format!("{part:?} is not finite"));
        }
    }
    Ok(Vec3::from_array(values))
}

/// Print `value` as the last line of stdout (the `--json` contract).
pub fn print_json(value: &serde_json::Value) {
    println!(
        "{}",
        serde_json::to_string(value).unwrap_or_else(|_| "{}".into())
    );
}

/// A `--model` path: the file itself, or a run folder's `best.safetensors`.
pub fn model_file(path: &Path) -> Result<PathBuf> {
    if path.is_dir() {
        let best = path.join(crate::train::BEST_MODEL);
        if !best.is_file() {
            return Err(Error::in_file(
                path,
                "--model: a folder without best.safetensors (not a training run)",
            ));
        }
        return Ok(best);
    }
    if !path.exists() {
        return Err(Error::in_file(path, "--model: no such file or folder"));
    }
    // Anything else that exists (a FIFO, a device) goes to the bounded reader,
    // which names what is wrong with it.
    Ok(path.to_path_buf())
}
