//! The versioned TOML scene format.
//!
//! (Being written: see the module map in README.md.)

use crate::scene::Scene;
use crate::{Error, Result};
use std::path::Path;

/// Load a scene file (stub until the format lands).
pub fn load_scene_file(path: &Path) -> Result<Scene> {
    Err(Error::in_file(path, "scene loading is not implemented yet"))
}
