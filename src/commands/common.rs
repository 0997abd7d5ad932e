//! Arguments and helpers shared by the commands: scene overrides, thread count,
//! JSON output, atomic file writes.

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

/// Build the rayon pool for `threads` (0 = all cores) and run `work` in it.
pub fn with_threads<T: Send>(threads: usize, work: impl FnOnce() -> T + Send) -> Result<T> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::runtime(format!("could not start {threads} threads: {e}")))?;
    Ok(pool.install(work))
}

/// Print `value` as the last line of stdout (the `--json` contract).
pub fn print_json(value: &serde_json::Value) {
    println!(
        "{}",
        serde_json::to_string(value).unwrap_or_else(|_| "{}".into())
    );
}

/// Check that `path`'s directory exists and is writable, and (unless `force`)
/// that `path` does not exist. Errors are input errors naming the path.
pub fn check_output_path(path: &Path, force: bool) -> Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(Error::in_file(path, "output directory does not exist"));
    }
    if path.is_dir() {
        return Err(Error::in_file(path, "output path is a directory"));
    }
    if path.exists() && !force {
        return Err(Error::in_file(
            path,
            "output file exists (pass --force to overwrite)",
        ));
    }
    let probe = parent.join(format!(".rayvis-write-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(Error::in_file(
            path,
            format!("output directory is not writable ({e})"),
        )),
    }
}

/// Write a file atomically: `write` fills a temporary file beside `path`, which is
/// renamed onto `path` only when `write` succeeds (never a half-written output).
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> Result<()>,
) -> Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut temporary = tempfile::Builder::new()
        .prefix(".rayvis-partial-")
        .tempfile_in(&parent)
        .map_err(|e| Error::in_file(path, format!("cannot create a temporary file: {e}")))?;
    write(temporary.as_file_mut())?;
    temporary
        .as_file()
        .sync_all()
        .map_err(|e| Error::in_file(path, format!("cannot flush: {e}")))?;
    temporary
        .persist(path)
        .map_err(|e| Error::in_file(path, format!("cannot rename into place: {e}")))?;
    Ok(())
}
