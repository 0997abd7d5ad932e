//! Output files: the up-front check that an output path can be written, and the
//! atomic write that never leaves a half-written file under the output's name.

use crate::{Error, Result};
use std::path::{Path, PathBuf};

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
