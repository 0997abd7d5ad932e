//! The one no-clobber rule every output of every command obeys.
//!
//! Contract: without `--force`, a file that exists at an output's name when the
//! output is published (put in place, [`crate::support::output`]) is never
//! replaced, whenever it appeared — before the run, during it, a moment before
//! the rename — unless it is this run's own: a file this process published, or
//! one it adopted ([`adopt`]: what `train --resume` does with the files of the
//! run it continues), and that nobody changed since. With `--force`
//! ([`set_force`], called once by the command before it writes), whatever is
//! at the name is replaced.
//!
//! A file is "the same" when its device, inode and change time (`st_ctime`, to
//! the nanosecond) are the ones recorded: an inode number reused by a new file,
//! or the recorded file rewritten in place (`echo precious > out.exr`), is not
//! this run's any more. The decision is made at the rename; a file swapped in
//! within the microseconds between that check and the rename is not caught.

use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// Whether the command was given `--force`.
static FORCE: AtomicBool = AtomicBool::new(false);

/// The files this process published or adopted.
static OWN: Mutex<Vec<Identity>> = Mutex::new(Vec::new());

/// What tells one file from another at the same name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Identity {
    device: u64,
    inode: u64,
    changed: (i64, i64),
}

impl Identity {
    /// The identity of what is at `path` itself (a link is not followed).
    fn of(path: &Path) -> Option<Identity> {
        let metadata = std::fs::symlink_metadata(path).ok()?;
        Some(Identity {
            device: metadata.dev(),
            inode: metadata.ino(),
            changed: (metadata.ctime(), metadata.ctime_nsec()),
        })
    }
}

fn own() -> std::sync::MutexGuard<'static, Vec<Identity>> {
    OWN.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Record the command's `--force` (false unless called).
pub fn set_force(force: bool) {
    FORCE.store(force, Ordering::SeqCst);
}

/// True when the command was given `--force`.
pub fn force() -> bool {
    FORCE.load(Ordering::SeqCst)
}

/// Take the regular file at `path`, as it is now, for this run's own (nothing
/// when there is none).
pub fn adopt(path: &Path) {
    let is_file = std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_file());
    if let (true, Some(identity)) = (is_file, Identity::of(path)) {
        let mut own = own();
        if !own.contains(&identity) {
            own.push(identity);
        }
    }
}

/// Record that this process just published the file at `path`.
pub fn published(path: &Path) {
    adopt(path);
}

/// True when the file at `path` is this run's own and unchanged since.
pub fn is_own(path: &Path) -> bool {
    Identity::of(path).is_some_and(|identity| own().contains(&identity))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_adopted_file_stops_being_own_once_rewritten_or_replaced() {
        let directory = tempfile::tempdir().unwrap();
        let path = directory.path().join("out.txt");
        assert!(!is_own(&path));
        std::fs::write(&path, "mine").unwrap();
        assert!(!is_own(&path));
        adopt(&path);
        assert!(is_own(&path));
        // Rewritten in place: same inode, new change time.
        std::thread::sleep(std::time::Duration::from_millis(20));
        std::fs::write(&path, "someone else's").unwrap();
        assert!(!is_own(&path));
        // Replaced by another file.
        adopt(&path);
        std::fs::remove_file(&path).unwrap();
        std::fs::write(&path, "a new file").unwrap();
        assert!(!is_own(&path));
    }
}
