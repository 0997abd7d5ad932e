//! Advisory locks (`flock`) that say "a live process owns this": on a partial
//! output while it is written, and on a run directory while `rayvis train`
//! runs in it.
//!
//! Contract: a lock is held exactly as long as its holder keeps the file open
//! (the kernel drops it when the process ends, however it ends, SIGKILL and a
//! crash included), so "can the lock be taken" is the one liveness test; no
//! process id, host name or `/proc` entry is consulted. Locks are per open file:
//! two opens in one process exclude each other too. On a file system without
//! `flock` the answer is "unknown" ([`Taken::Unknown`]), which callers treat as
//! alive. NFS carries `flock` to the server (Linux ≥ 2.6.12); a mount with
//! client-local locks (`local_lock=flock`, `nolock`) does not, and concurrent
//! writers from two hosts are not safe there.

use crate::{Error, Result};
use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// Whether an exclusive lock could be taken without waiting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Taken {
    /// Taken: no other open file holds it (this file now does).
    Yes,
    /// Held by another open file (a live process).
    HeldElsewhere,
    /// The file system does not answer (`flock` unsupported).
    Unknown,
}

/// Try to take an exclusive `flock` on `file` without waiting.
pub fn try_lock(file: &File) -> Taken {
    // SAFETY: flock on a descriptor `file` owns for the duration of the call.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
        return Taken::Yes;
    }
    match std::io::Error::last_os_error().raw_os_error() {
        Some(libc::EWOULDBLOCK) => Taken::HeldElsewhere,
        _ => Taken::Unknown,
    }
}

/// The name of the lock file in a run directory.
pub const RUN_LOCK: &str = ".rayvis-lock";

/// An exclusive lock on a directory, held while this value lives: the file
/// [`RUN_LOCK`] in it, locked, holding the holder's process id, host and
/// command line (what a second run's error shows).
#[derive(Debug)]
pub struct DirectoryLock {
    _file: File,
}

impl DirectoryLock {
    /// Lock `directory` (which exists) for `activity` (e.g. "training");
    /// an input error naming the holder when another process holds it.
    pub fn acquire(directory: &Path, activity: &str) -> Result<DirectoryLock> {
        let path: PathBuf = directory.join(RUN_LOCK);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::in_file(&path, format!("cannot open the run's lock: {e}")))?;
        match try_lock(&file) {
            Taken::Yes => {}
            Taken::HeldElsewhere => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                let holder = if holder.is_empty() {
                    "another process"
                } else {
                    holder
                };
                return Err(Error::in_file(
                    directory,
                    format!(
                        "another rayvis is {activity} in this folder ({holder}); wait for it to \
                         end or choose another folder"
                    ),
                ));
            }
            // No locks here: nothing can be promised, nothing is refused.
            Taken::Unknown => return Ok(DirectoryLock { _file: file }),
        }
        let note = format!(
            "pid {} on {}: {}\n",
            std::process::id(),
            host_name(),
            std::env::args().collect::<Vec<_>>().join(" ")
        );
        // The note is for people; a failure to write it does not stop the run.
        let _ = file
            .set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| file.write_all(note.as_bytes()));
        Ok(DirectoryLock { _file: file })
    }
}

/// This machine's host name (Linux: `/proc/sys/kernel/hostname`), with anything
/// but letters, digits, `.`, `_` and `-` replaced by `_`: for people reading a
/// lock's note or a partial's name, never for deciding liveness.
pub fn host_name() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    name.trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || ".-_".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_directory_lock_names_its_holder_and_is_free_once_dropped() {
        let directory = tempfile::tempdir().unwrap();
        let first = DirectoryLock::acquire(directory.path(), "training").unwrap();
        let error = DirectoryLock::acquire(directory.path(), "training").unwrap_err();
        let message = error.to_string();
        assert!(
            matches!(error, Error::Input(_))
                && message.contains(&format!("pid {}", std::process::id())),
            "{message}"
        );
        drop(first);
        assert!(DirectoryLock::acquire(directory.path(), "training").is_ok());
    }
}
