//! Partial output files: the nameless `O_TMPFILE` inode, or the hidden named
//! file where that is refused, each locked by its writer for its whole life;
//! and the sweep that removes the named ones their writers left behind.
//!
//! Contract:
//! - a partial is created locked (`flock`, [`crate::support::lock`]) and stays
//!   locked until its writer closes it or ends; a named one is created under a
//!   name the sweep ignores (`.rayvis-creating-…`), locked, and only then given
//!   its partial name `.rayvis-partial-<random>-<pid>@<host>`, so no sweep ever
//!   sees an unlocked partial of a live writer (the process id and host in the
//!   name are for people; they decide nothing);
//! - [`remove_stale`] removes a partial only when its lock can be taken, which
//!   is the proof that no process holds it open (right under `hidepid=2`, in
//!   PID namespaces, and on network mounts whose locks reach the server); one
//!   whose lock cannot be asked about is kept. A SIGKILL within the
//!   microseconds between creating and locking a named partial leaves an empty
//!   `.rayvis-creating-…` file, which is never removed automatically;
//! - `RAYVIS_NAMED_PARTIALS=1` makes every partial named (tests use it), and
//!   `RAYVIS_PUBLISH_WITHOUT` (a comma-separated list of `tmpfile`,
//!   `noreplace`, `link`) makes this process behave as on a file system without
//!   `O_TMPFILE`, `renameat2(RENAME_NOREPLACE)` or hard links: the test hook for
//!   file systems the test machine does not have.

use super::lock::{try_lock, Taken};
use std::fs::File;
use std::io;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// Prefix of partial-file names (a random suffix, the writer's PID and host follow).
pub const PARTIAL_PREFIX: &str = ".rayvis-partial-";

/// Prefix of a named partial in the moment before it is locked.
const CREATING_PREFIX: &str = ".rayvis-creating-";

/// True when partial files must be named (`RAYVIS_NAMED_PARTIALS` set and not `0`).
pub fn named_partials_forced() -> bool {
    std::env::var_os("RAYVIS_NAMED_PARTIALS").is_some_and(|v| !v.is_empty() && v != "0")
}

/// True when `RAYVIS_PUBLISH_WITHOUT` lists `capability` (`tmpfile`,
/// `noreplace` or `link`): this process then acts as if the file system
/// refused it.
pub fn pretends_without(capability: &str) -> bool {
    std::env::var("RAYVIS_PUBLISH_WITHOUT")
        .is_ok_and(|list| list.split(',').any(|item| item.trim() == capability))
}

/// An `O_TMPFILE` inode in `directory`, mode 0666 less the umask, locked, that
/// `/proc/self/fd` can name (for `linkat`); None where either is unavailable.
pub fn open_anonymous(directory: &Path) -> Option<File> {
    use rustix::fs::{Mode, OFlags};
    if pretends_without("tmpfile") {
        return None;
    }
    let descriptor = rustix::fs::openat(
        rustix::fs::CWD,
        directory,
        OFlags::TMPFILE | OFlags::RDWR | OFlags::CLOEXEC,
        Mode::from_raw_mode(0o666),
    )
    .ok()?;
    let file = File::from(descriptor);
    let named = Path::new(&format!("/proc/self/fd/{}", file.as_raw_fd())).exists();
    // Locked like a named partial, so that a hidden name it is linked to for a
    // replacing rename is never taken for stale.
    let _ = try_lock(&file);
    named.then_some(file)
}

/// 64 random bits for a fresh name.
fn random() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    std::collections::hash_map::RandomState::new()
        .build_hasher()
        .finish()
}

/// A fresh hidden partial name for this process.
pub fn partial_name() -> String {
    partial_name_for(random(), std::process::id())
}

/// The hidden name for `random` and `pid` on this host.
pub fn partial_name_for(random: u64, pid: u32) -> String {
    format!(
        "{PARTIAL_PREFIX}{random:016x}-{pid}@{}",
        super::lock::host_name()
    )
}

/// Create a new hidden partial in `directory` (mode 0666 less the umask),
/// locked before it gets its partial name.
pub fn create_named(directory: &Path) -> io::Result<(File, PathBuf)> {
    use std::os::unix::fs::OpenOptionsExt;
    loop {
        let suffix = random();
        let creating = directory.join(format!("{CREATING_PREFIX}{suffix:016x}"));
        let file = match std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .mode(0o666)
            .open(&creating)
        {
            Ok(file) => file,
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        };
        let _ = try_lock(&file);
        let name = directory.join(partial_name_for(suffix, std::process::id()));
        match std::fs::rename(&creating, &name) {
            Ok(()) => return Ok((file, name)),
            Err(e) => {
                let _ = std::fs::remove_file(&creating);
                return Err(e);
            }
        }
    }
}

/// Remove the partials in `directory` whose writers are gone: those whose lock
/// can be taken (each checked to be the same file by name and descriptor
/// before it is unlinked).
pub fn remove_stale(directory: &Path) {
    let Ok(entries) = std::fs::read_dir(directory) else {
        return;
    };
    for entry in entries.flatten() {
        let is_partial = entry
            .file_name()
            .to_str()
            .is_some_and(|name| name.starts_with(PARTIAL_PREFIX));
        if !is_partial {
            continue;
        }
        // Unlinked while this process holds its lock.
        if let Some(_held) = lock_if_stale(&entry.path()) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The regular file at `path`, open and locked, when its lock could be taken
/// (no process holds it); None when it is held, cannot be opened or asked.
fn lock_if_stale(path: &Path) -> Option<File> {
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
        .open(path)
        .ok()?;
    let held = file.metadata().ok()?;
    let named = std::fs::symlink_metadata(path).ok()?;
    let same = held.is_file() && held.dev() == named.dev() && held.ino() == named.ino();
    (same && try_lock(&file) == Taken::Yes).then_some(file)
}
