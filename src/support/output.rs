//! Output files: the up-front check that an output path can be written, and the
//! atomic write that never leaves a partial file under a name a user would open.
//!
//! Contract of [`write_output`] (and [`write_atomically`], its replacing form):
//! - the output appears under its name only complete, written and `fsync`ed, and
//!   the directory entry is `fsync`ed after it appears (so it survives a power
//!   loss once the call returns);
//! - while it is being written it has **no name** on Linux file systems that offer
//!   `O_TMPFILE` (ext4, XFS, Btrfs, tmpfs): it is an anonymous inode in the
//!   output's directory, linked to its name with `linkat` when complete. SIGKILL or
//!   a power loss then leaves nothing (the kernel frees an unlinked inode). Where
//!   `O_TMPFILE` is refused, and always when the environment variable
//!   `RAYVIS_NAMED_PARTIALS=1` is set (tests use it), the partial is a hidden file
//!   `.rayvis-partial-<random>-<pid>@<host>` beside the output; a SIGKILL can
//!   leave one, and the next rayvis on the same host that writes into that
//!   directory removes every such file whose process is gone (Linux: `/proc/<pid>`
//!   absent; partials of other hosts are left alone);
//! - [`Existing::Refuse`] (what [`write_atomically`] uses for a name that is free
//!   when the write begins) never replaces a file that appeared after the up-front
//!   check ([`check_output_path`]): the name is taken with `linkat` or
//!   `renameat2(RENAME_NOREPLACE)` (or `link` + `unlink` where that flag is not
//!   supported), which fail if it exists; two writers racing for one name thus
//!   end with one complete file and one clear error. [`Existing::Replace`] swaps
//!   the complete file in with `rename` (readers see the old file or the new one);
//! - the file is created with mode `0666` less the process umask, as other tools do;
//! - a failed write (an error from the writer, a full disk, `ulimit -f`) leaves
//!   nothing behind, and the error names the output.
//!
//! A SIGINT/SIGTERM arriving while outputs are being written is handled by
//! [`crate::support::interrupt`]: it calls [`discard_partials_for_exit`], which
//! waits for a rename in progress, removes named partials and reports which
//! outputs were not written.

use crate::{Error, Result};
use std::fs::File;
use std::io;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// Prefix of partial-file names (the writer's PID and a random suffix follow).
pub const PARTIAL_PREFIX: &str = ".rayvis-partial-";

/// Check that `path`'s directory exists and is writable, and (unless `force`)
/// that `path` does not exist. Errors are input errors naming the path.
pub fn check_output_path(path: &Path, force: bool) -> Result<()> {
    let parent = directory_of(path);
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
    // Writability: create what the write will create, a partial file (nameless
    // where possible, so that even a SIGKILL here leaves nothing), and drop it.
    if open_anonymous(&parent).is_some() {
        return Ok(());
    }
    match create_named(&parent) {
        Ok((_, name)) => {
            let _ = std::fs::remove_file(name);
            Ok(())
        }
        Err(e) => Err(Error::in_file(
            path,
            format!("output directory is not writable ({e})"),
        )),
    }
}

/// What to do when the output's name is taken at the moment the complete file
/// is put in place.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Existing {
    /// Fail (the output that appeared is left untouched).
    Refuse,
    /// Replace it atomically.
    Replace,
}

impl Existing {
    /// `Replace` when `path` exists now, else `Refuse`: a file that was there when
    /// the write began (the caller's checks accepted it) is replaced, one that
    /// appears while the output is being written is not.
    pub fn as_found(path: &Path) -> Existing {
        if path.exists() {
            Existing::Replace
        } else {
            Existing::Refuse
        }
    }

    /// `Replace` when `force` (a `--force` flag), else `Refuse`.
    pub fn from_force(force: bool) -> Existing {
        if force {
            Existing::Replace
        } else {
            Existing::Refuse
        }
    }
}

/// Write a file atomically: [`write_output`] with [`Existing::as_found`] (a file
/// that existed when the write began is replaced; one that appeared meanwhile,
/// say from a second rayvis writing the same name, is kept and this write fails).
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> Result<()>,
) -> Result<()> {
    write_output(path, Existing::as_found(path), write)
}

/// Write `path`: `write` fills a partial file in `path`'s directory, which gets
/// the name `path` only when `write` succeeds (see the module docs).
pub fn write_output(
    path: &Path,
    existing: Existing,
    write: impl FnOnce(&mut std::fs::File) -> Result<()>,
) -> Result<()> {
    let mut partial = Partial::create(path)?;
    write(&mut partial.file).map_err(|error| name_the_output(path, error))?;
    partial.commit(existing)
}

/// A writer's error, naming the output when it does not, with the hint of
/// [`space_hint`] when an I/O error in it says the disk or the size limit is full.
fn name_the_output(path: &Path, error: Error) -> Error {
    let named = |message: &str| {
        let hint = [libc::ENOSPC, libc::EDQUOT, libc::EFBIG]
            .into_iter()
            .find(|code| message.contains(&format!("(os error {code})")))
            .map_or("", space_hint);
        if message.contains(&path.display().to_string()) {
            format!("{message}{hint}")
        } else {
            format!("{}: not written: {message}{hint}", path.display())
        }
    };
    match error {
        Error::Runtime(message) => Error::runtime(named(&message)),
        Error::Input(message) => Error::input(named(&message)),
    }
}

/// What to add to an error whose OS code is `code` (none for other codes).
fn space_hint(code: i32) -> &'static str {
    match code {
        libc::ENOSPC | libc::EDQUOT => " (the disk or the quota is full; nothing was left behind)",
        libc::EFBIG => " (the file-size limit, `ulimit -f`, was reached; nothing was left behind)",
        _ => "",
    }
}

/// The error for an I/O failure on output `path` while doing `what`: a run-time
/// error (exit 1), with a hint when the disk or the file-size limit is full.
fn io_failure(path: &Path, what: &str, error: &io::Error) -> Error {
    let hint = error.raw_os_error().map_or("", space_hint);
    match error.raw_os_error() {
        Some(libc::EACCES) | Some(libc::EPERM) | Some(libc::EROFS) => {
            Error::in_file(path, format!("{what}: {error}"))
        }
        _ => Error::runtime(format!("{}: {what}: {error}{hint}", path.display())),
    }
}

/// The directory an output is written into (`.` for a bare file name).
fn directory_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Outputs being written by this process, for the signal handler.
struct Registry {
    next_id: u64,
    /// `(id, output, named partial)`; the name is `None` for an anonymous file.
    live: Vec<(u64, PathBuf, Option<PathBuf>)>,
    /// Directories already swept for stale partials of dead processes.
    swept: Vec<PathBuf>,
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry {
    next_id: 0,
    live: Vec::new(),
    swept: Vec::new(),
});

/// The registry, also after a panic elsewhere while it was held.
fn registry() -> MutexGuard<'static, Registry> {
    REGISTRY
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// For the signal handler: wait until no output is being put in place, remove
/// every named partial, and return the outputs that were being written. The
/// registry stays locked afterwards, so no output appears after this returns
/// (the process is about to exit).
pub fn discard_partials_for_exit() -> Vec<PathBuf> {
    let guard = registry();
    let mut outputs = Vec::new();
    for (_, output, name) in &guard.live {
        if let Some(name) = name {
            let _ = std::fs::remove_file(name);
        }
        outputs.push(output.clone());
    }
    std::mem::forget(guard);
    outputs
}

/// True when partial files must be named (`RAYVIS_NAMED_PARTIALS` set and not `0`).
fn named_partials_forced() -> bool {
    std::env::var_os("RAYVIS_NAMED_PARTIALS").is_some_and(|v| !v.is_empty() && v != "0")
}

/// A partial output: an open file that has no name yet, or a hidden PID name.
struct Partial {
    file: File,
    output: PathBuf,
    directory: PathBuf,
    /// The hidden name of a named partial (None: anonymous `O_TMPFILE` inode).
    name: Option<PathBuf>,
    id: u64,
}

impl Partial {
    /// A partial for `output` in its directory, anonymous where possible.
    fn create(output: &Path) -> Result<Partial> {
        let directory = directory_of(output);
        sweep_stale_partials(&directory);
        let anonymous = if named_partials_forced() {
            None
        } else {
            open_anonymous(&directory)
        };
        let (file, name) = match anonymous {
            Some(file) => (file, None),
            None => {
                let (file, name) = create_named(&directory)
                    .map_err(|e| io_failure(output, "cannot create a partial file", &e))?;
                (file, Some(name))
            }
        };
        let mut registry = registry();
        let id = registry.next_id;
        registry.next_id += 1;
        registry.live.push((id, output.to_path_buf(), name.clone()));
        Ok(Partial {
            file,
            output: output.to_path_buf(),
            directory,
            name,
            id,
        })
    }

    /// Flush the file to disk, give it its name (see [`Existing`]), flush the
    /// directory entry.
    fn commit(self, existing: Existing) -> Result<()> {
        let output = self.output.clone();
        self.file
            .sync_all()
            .map_err(|e| io_failure(&output, "cannot flush the file to disk", &e))?;
        // Held until the name is in place: a signal handler waits for it.
        let mut registry = registry();
        let placed = match &self.name {
            None => self.link_anonymous(existing, &mut registry),
            Some(name) => place_named(name, &output, existing),
        };
        placed?;
        registry.live.retain(|(id, ..)| *id != self.id);
        drop(registry);
        sync_directory(&self.directory)
            .map_err(|e| io_failure(&output, "cannot flush the directory entry", &e))
    }

    /// Name the anonymous file `output`: `linkat` straight to it (refusing an
    /// existing name), or to a hidden name that `rename` then moves over it.
    fn link_anonymous(&self, existing: Existing, registry: &mut Registry) -> Result<()> {
        let source = format!("/proc/self/fd/{}", self.file.as_raw_fd());
        let link = |target: &Path| {
            rustix::fs::linkat(
                rustix::fs::CWD,
                source.as_str(),
                rustix::fs::CWD,
                target,
                rustix::fs::AtFlags::SYMLINK_FOLLOW,
            )
        };
        match existing {
            Existing::Refuse => link(&self.output).map_err(|e| refused_or_failed(&self.output, e)),
            Existing::Replace => {
                // The hidden name is registered so that a handler could remove it;
                // the registry is held, so none runs until it is renamed.
                let hidden = loop {
                    let candidate = self.directory.join(partial_name());
                    match link(&candidate) {
                        Ok(()) => break candidate,
                        Err(rustix::io::Errno::EXIST) => continue,
                        Err(e) => {
                            return Err(io_failure(&self.output, "cannot link the file", &e.into()))
                        }
                    }
                };
                if let Some(entry) = registry.live.iter_mut().find(|(id, ..)| *id == self.id) {
                    entry.2 = Some(hidden.clone());
                }
                std::fs::rename(&hidden, &self.output).map_err(|e| {
                    let _ = std::fs::remove_file(&hidden);
                    io_failure(&self.output, "cannot rename into place", &e)
                })
            }
        }
    }
}

impl Drop for Partial {
    fn drop(&mut self) {
        // A named partial still under its hidden name was not committed.
        if let Some(name) = &self.name {
            if name.exists() {
                let _ = std::fs::remove_file(name);
            }
        }
        registry().live.retain(|(id, ..)| *id != self.id);
    }
}

/// The error when the output's name was taken (`EEXIST`) or another failure.
fn refused_or_failed(output: &Path, error: rustix::io::Errno) -> Error {
    if error == rustix::io::Errno::EXIST {
        Error::in_file(
            output,
            "appeared while this run was writing it (another rayvis writing the same \
             file?); it was left as it is and this run's output was discarded (pass \
             --force to overwrite)",
        )
    } else {
        io_failure(output, "cannot put the file in place", &error.into())
    }
}

/// An `O_TMPFILE` inode in `directory`, mode 0666 less the umask, that
/// `/proc/self/fd` can name (for `linkat`); None where either is unavailable.
fn open_anonymous(directory: &Path) -> Option<File> {
    use rustix::fs::{Mode, OFlags};
    let descriptor = rustix::fs::openat(
        rustix::fs::CWD,
        directory,
        OFlags::TMPFILE | OFlags::RDWR | OFlags::CLOEXEC,
        Mode::from_raw_mode(0o666),
    )
    .ok()?;
    let file = File::from(descriptor);
    let named = Path::new(&format!("/proc/self/fd/{}", file.as_raw_fd())).exists();
    named.then_some(file)
}

/// A fresh hidden name: the prefix, 64 random bits, this process's PID and host
/// (`.rayvis-partial-<random>-<pid>@<host>`; the host keeps another machine's
/// writer into a shared directory safe from this one's sweep).
fn partial_name() -> String {
    use std::hash::{BuildHasher, Hasher};
    let random = std::collections::hash_map::RandomState::new()
        .build_hasher()
        .finish();
    partial_name_for(random, std::process::id())
}

/// The hidden name for `random` and `pid` on this host.
fn partial_name_for(random: u64, pid: u32) -> String {
    format!("{PARTIAL_PREFIX}{random:016x}-{pid}@{}", host_name())
}

/// This machine's host name (Linux: `/proc/sys/kernel/hostname`), with anything
/// but letters, digits, `.`, `_` and `-` replaced by `_`.
fn host_name() -> String {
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

/// Create a new hidden partial in `directory` (mode 0666 less the umask).
fn create_named(directory: &Path) -> io::Result<(File, PathBuf)> {
    use std::os::unix::fs::OpenOptionsExt;
    loop {
        let name = directory.join(partial_name());
        match std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .mode(0o666)
            .open(&name)
        {
            Ok(file) => return Ok((file, name)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// Move the complete named partial `name` to `output` (see [`Existing`]).
fn place_named(name: &Path, output: &Path, existing: Existing) -> Result<()> {
    if existing == Existing::Replace {
        return std::fs::rename(name, output)
            .map_err(|e| io_failure(output, "cannot rename into place", &e));
    }
    let no_replace = rustix::fs::renameat_with(
        rustix::fs::CWD,
        name,
        rustix::fs::CWD,
        output,
        rustix::fs::RenameFlags::NOREPLACE,
    );
    match no_replace {
        Ok(()) => Ok(()),
        // The file system does not support the flag: link (fails if the name is
        // taken), then drop the hidden name.
        Err(rustix::io::Errno::INVAL) | Err(rustix::io::Errno::NOSYS) => {
            std::fs::hard_link(name, output).map_err(|e| {
                refused_or_failed(
                    output,
                    rustix::io::Errno::from_io_error(&e).unwrap_or(rustix::io::Errno::IO),
                )
            })?;
            let _ = std::fs::remove_file(name);
            Ok(())
        }
        Err(e) => Err(refused_or_failed(output, e)),
    }
}

/// `fsync` a directory, so that a new entry in it survives a power loss. File
/// systems that cannot (`EINVAL`) are taken as having nothing to flush.
fn sync_directory(directory: &Path) -> io::Result<()> {
    match File::open(directory)?.sync_all() {
        Err(e) if e.raw_os_error() == Some(libc::EINVAL) => Ok(()),
        other => other,
    }
}

/// Remove, once per directory and process, the named partials of processes that
/// no longer exist (left by a SIGKILL or a power loss).
fn sweep_stale_partials(directory: &Path) {
    let key = directory
        .canonicalize()
        .unwrap_or_else(|_| directory.to_path_buf());
    {
        let mut registry = registry();
        if registry.swept.contains(&key) {
            return;
        }
        registry.swept.push(key);
    }
    let Ok(entries) = std::fs::read_dir(directory) else {
        return;
    };
    let host = host_name();
    for entry in entries.flatten() {
        let name = entry.file_name();
        // `<random>-<pid>@<host>`: only this host's partials can be checked.
        let Some((pid, owner)) = name
            .to_str()
            .and_then(|n| n.strip_prefix(PARTIAL_PREFIX))
            .and_then(|rest| rest.split_once('-'))
            .and_then(|(_, rest)| rest.split_once('@'))
        else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if owner == host && pid != std::process::id() && !process_exists(pid) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// True while a process with this PID exists (Linux: its `/proc` entry).
fn process_exists(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn names(directory: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(directory)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    fn write_text(path: &Path, existing: Existing, text: &str) -> Result<()> {
        write_output(path, existing, |file| {
            file.write_all(text.as_bytes()).map_err(Error::from)
        })
    }

    #[test]
    fn refuse_keeps_a_file_that_appeared_and_replace_swaps_it() {
        let directory = tempfile::tempdir().unwrap();
        let path = directory.path().join("out.txt");
        write_text(&path, Existing::Refuse, "first").unwrap();
        let error = write_text(&path, Existing::Refuse, "second").unwrap_err();
        assert!(error.to_string().contains("appeared while"), "{error}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "first");
        write_text(&path, Existing::Replace, "third").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "third");
        assert_eq!(names(directory.path()), ["out.txt"]);
    }

    #[test]
    fn a_failed_write_leaves_nothing_and_names_the_output() {
        let directory = tempfile::tempdir().unwrap();
        let path = directory.path().join("out.bin");
        let error = write_output(&path, Existing::Refuse, |file| {
            file.write_all(b"half").unwrap();
            Err(Error::runtime("the writer failed"))
        })
        .unwrap_err();
        assert!(error.to_string().contains("out.bin"), "{error}");
        assert_eq!(names(directory.path()), Vec::<String>::new());
    }

    #[test]
    fn the_umask_decides_the_mode() {
        use std::os::unix::fs::PermissionsExt;
        let directory = tempfile::tempdir().unwrap();
        let path = directory.path().join("out.txt");
        // The process's umask, read without changing it (Linux ≥ 4.7).
        let status = std::fs::read_to_string("/proc/self/status").unwrap();
        let mask = status
            .lines()
            .find_map(|line| line.strip_prefix("Umask:"))
            .map(|text| u32::from_str_radix(text.trim(), 8).unwrap())
            .unwrap();
        write_text(&path, Existing::Refuse, "x").unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o666 & !mask, "mode {mode:o}");
    }

    #[test]
    fn named_partials_have_no_output_name_until_complete_and_stale_ones_are_swept() {
        let directory = tempfile::tempdir().unwrap();
        // A partial left by a process that no longer exists, and one of ours.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = directory.path().join(partial_name_for(0, dead));
        std::fs::write(&stale, "stale").unwrap();
        // The same PID on another host may be alive there: kept.
        let elsewhere = directory
            .path()
            .join(format!("{PARTIAL_PREFIX}00-{dead}@elsewhere"));
        std::fs::write(&elsewhere, "elsewhere").unwrap();
        let path = directory.path().join("out.txt");
        let (file, name) = create_named(directory.path()).unwrap();
        drop(file);
        assert!(name
            .file_name()
            .unwrap()
            .to_str()
            .unwrap()
            .starts_with(PARTIAL_PREFIX));
        place_named(&name, &path, Existing::Refuse).unwrap();
        assert!(!name.exists() && path.exists());
        sweep_stale_partials(directory.path());
        assert!(!stale.exists() || process_exists(dead));
        assert!(elsewhere.exists());
        let (_, other) = create_named(directory.path()).unwrap();
        let error = place_named(&other, &path, Existing::Refuse).unwrap_err();
        assert!(error.to_string().contains("appeared while"), "{error}");
    }
}
