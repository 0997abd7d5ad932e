//! Reading files named by the user (scenes, meshes, models, datasets): regular
//! files only, of bounded size.
//!
//! Contract: [`open_regular`] opens without blocking (`O_NONBLOCK`, so a FIFO
//! does not wait for a writer) and decides on the open file (no window between
//! a check and the open): a directory, device, FIFO or socket is an input error
//! saying the path must be a regular file, and so is a file larger than the
//! caller's cap, with the cap in the message. [`read_regular`] then reads at
//! most the cap, also when the file grows while it is read. The caps are the
//! constants below, far above any file rayvis writes or ships.

use crate::{Error, Result};
use std::fs::File;
use std::io::Read;
use std::path::Path;

/// The largest scene file (`.toml`) read: 16 MiB.
pub const SCENE_FILE_LIMIT: u64 = 16 << 20;
/// The largest mesh (`.obj`) read: 4 GiB.
pub const MESH_FILE_LIMIT: u64 = 4 << 30;
/// The largest model or checkpoint file (`.safetensors`) read: 8 GiB.
pub const MODEL_FILE_LIMIT: u64 = 8 << 30;

/// `bytes` for people: whole GiB or MiB where exact, else GiB to one decimal.
pub fn size_text(bytes: u64) -> String {
    const MIB: u64 = 1 << 20;
    const GIB: u64 = 1 << 30;
    if bytes >= GIB && bytes.is_multiple_of(GIB) {
        format!("{} GiB", bytes / GIB)
    } else if bytes < GIB && bytes.is_multiple_of(MIB) {
        format!("{} MiB", bytes / MIB)
    } else {
        format!("{:.1} GiB", bytes as f64 / GIB as f64)
    }
}

/// Open `path` for reading: a regular file of at most `limit` bytes (`what`
/// names it in the messages, e.g. "a mesh file"); returns it with its size.
pub fn open_regular(path: &Path, limit: u64, what: &str) -> Result<(File, u64)> {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => Error::in_file(path, "file not found"),
            _ => Error::in_file(path, format!("cannot open: {e}")),
        })?;
    let metadata = file
        .metadata()
        .map_err(|e| Error::in_file(path, format!("cannot read: {e}")))?;
    let kind = metadata.file_type();
    if kind.is_dir() {
        return Err(Error::in_file(path, "is a directory, not a file"));
    }
    if !kind.is_file() {
        let is = if kind.is_fifo() {
            "a FIFO"
        } else if kind.is_char_device() || kind.is_block_device() {
            "a device"
        } else {
            "not a file"
        };
        return Err(Error::in_file(
            path,
            format!("is {is}; {what} must be a regular file"),
        ));
    }
    if metadata.len() > limit {
        return Err(Error::in_file(
            path,
            format!(
                "is {} ({} bytes), more than the {} {what} may be",
                size_text(metadata.len()),
                metadata.len(),
                size_text(limit)
            ),
        ));
    }
    Ok((file, metadata.len()))
}

/// The bytes of `path`, a regular file of at most `limit` bytes (see
/// [`open_regular`]).
pub fn read_regular(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>> {
    let (file, size) = open_regular(path, limit, what)?;
    let mut bytes = Vec::new();
    bytes
        .try_reserve_exact(size as usize)
        .map_err(|_| Error::in_file(path, format!("cannot hold {} in memory", size_text(size))))?;
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::in_file(path, format!("cannot read file: {e}")))?;
    if bytes.len() as u64 > limit {
        return Err(Error::in_file(
            path,
            format!(
                "grew past the {} {what} may be while it was read",
                size_text(limit)
            ),
        ));
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_and_directories_are_refused_and_sizes_capped() {
        let directory = tempfile::tempdir().unwrap();
        let refused =
            |path: &Path, limit: u64| read_regular(path, limit, "a test file").unwrap_err();
        assert!(refused(Path::new("/dev/zero"), 10)
            .to_string()
            .contains("a device; a test file must be a regular file"));
        assert!(refused(directory.path(), 10)
            .to_string()
            .contains("directory"));
        let file = directory.path().join("eleven.txt");
        std::fs::write(&file, "eleven byte").unwrap();
        assert!(refused(&file, 10).to_string().contains("more than the"));
        assert_eq!(
            read_regular(&file, 11, "a test file").unwrap(),
            b"eleven byte"
        );
        assert_eq!(size_text(16 << 20), "16 MiB");
        assert_eq!(size_text(8 << 30), "8 GiB");
        assert_eq!(size_text(3 << 29), "1.5 GiB");
    }
}
