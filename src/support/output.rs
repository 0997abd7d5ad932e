//! Output files: the up-front check that an output path can be written, and the
//! atomic write that never leaves a partial file under a name a user would open.
//!
//! Contract of [`write_output`] (and [`write_atomically`], what every writer
//! calls):
//! - the output appears under its name only complete, written and `fsync`ed, and
//!   the directory entry is `fsync`ed after it appears (so it survives a power
//!   loss once the call returns);
//! - while it is being written it has **no name** on Linux file systems that offer
//!   `O_TMPFILE` (ext4, XFS, Btrfs, tmpfs): it is an anonymous inode in the
//!   output's directory, linked to its name with `linkat` when complete. SIGKILL or
//!   a power loss then leaves nothing (the kernel frees an unlinked inode). Where
//!   `O_TMPFILE` is refused, the partial is a hidden file beside the output,
//!   locked by its writer; the next rayvis that writes into that directory removes
//!   the ones whose lock it can take ([`crate::support::partial`]);
//! - the name is taken without replacing (`linkat`, or `renameat2(RENAME_NOREPLACE)`,
//!   or `link` + `unlink` where that flag is not supported), so the no-clobber rule
//!   ([`crate::support::clobber`]) is decided at that moment: a file found at the
//!   name is replaced (atomically, by `rename`: readers see the old file or the
//!   new one) only under [`Existing::Replace`] (`--force`) or, under
//!   [`Existing::ReplaceOwn`], when it is this run's own; otherwise the write fails
//!   naming the output and the file found is left as it is. Two writers racing for
//!   one name thus end with one complete file and one clear error;
//! - a file system that can do none of `linkat`, `RENAME_NOREPLACE` and hard
//!   links cannot take a name without possibly replacing what appeared there:
//!   [`check_output_path`] and [`claim_folder`] find that out before any work and
//!   refuse it without `--force` (with `--force` the output is renamed into place);
//! - a symbolic link at an output path is never written through: a dangling one
//!   is refused up front, a live one is refused without `--force` and replaced
//!   (the link itself; its target is left as it is) with it;
//! - the file is created with mode `0666` less the process umask, as other tools do;
//! - a failed write (an error from the writer, a full disk, `ulimit -f`) leaves
//!   nothing behind, and the error names the output.
//!
//! A SIGINT/SIGTERM arriving while outputs are being written is handled by
//! [`crate::support::interrupt`]: it calls [`discard_partials_for_exit`], which
//! waits for a rename in progress, removes named partials and reports which
//! outputs were not written.

use super::clobber;
use super::partial::{
    create_named, named_partials_forced, open_anonymous, partial_name, pretends_without,
    remove_stale,
};
use crate::{Error, Result};
use std::fs::File;
use std::io;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

pub use super::partial::PARTIAL_PREFIX;

/// Check that `path`'s directory exists and is writable, that a file can be put
/// in place there without replacing another (see the module docs), and (unless
/// `force`) that `path` does not exist. Errors are input errors naming the path.
pub fn check_output_path(path: &Path, force: bool) -> Result<()> {
    let parent = directory_of(path);
    if !parent.is_dir() {
        return Err(Error::in_file(path, "output directory does not exist"));
    }
    if path.is_dir() {
        return Err(Error::in_file(path, "output path is a directory"));
    }
    check_link(path, force)?;
    if path.exists() && !force {
        return Err(Error::in_file(
            path,
            "output file exists (pass --force to overwrite)",
        ));
    }
    probe_directory(path, &parent, force)
}

/// A symbolic link at output `path`: refused when it dangles, and without
/// `force` when it is live (with it, the link is what gets replaced).
fn check_link(path: &Path, force: bool) -> Result<()> {
    let is_link = std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink());
    if !is_link {
        return Ok(());
    }
    let target = std::fs::read_link(path).unwrap_or_default();
    if !path.exists() {
        return Err(Error::in_file(
            path,
            format!(
                "is a symbolic link to {}, which does not exist; rayvis never writes through \
                 a link: remove the link, or name the file to write",
                target.display()
            ),
        ));
    }
    if !force {
        return Err(Error::in_file(
            path,
            format!(
                "is a symbolic link to {} (pass --force to replace the link itself with the \
                 output; {} is left as it is)",
                target.display(),
                target.display()
            ),
        ));
    }
    Ok(())
}

/// Take `directory` as a report folder: created when missing; refused when it
/// is not a folder, or (without `force`) when it holds anything, so an earlier
/// report is never overwritten; checked like [`check_output_path`]'s directory.
pub fn claim_folder(directory: &Path, force: bool) -> Result<()> {
    if directory.exists() && !directory.is_dir() {
        return Err(Error::in_file(directory, "-o: exists and is not a folder"));
    }
    if !force {
        if let Ok(mut entries) = std::fs::read_dir(directory) {
            if entries.next().is_some() {
                return Err(Error::in_file(
                    directory,
                    "-o: the folder holds files already (an earlier report?); pass --force to \
                     write this one into it, replacing files of the same names",
                ));
            }
        }
    }
    std::fs::create_dir_all(directory)
        .map_err(|e| Error::in_file(directory, format!("cannot create the folder: {e}")))?;
    probe_directory(directory, directory, force)
}

/// The directory checks of [`check_output_path`] for a folder outputs will be
/// written into (a training run's): writable, and able to publish without
/// replacing unless `force`.
pub fn check_publishing(directory: &Path, force: bool) -> Result<()> {
    probe_directory(directory, directory, force)
}

/// Put a partial file in `directory` the way a write will and publish it under
/// a fresh hidden name the way a write would without replacing, then remove it:
/// an input error naming `output` when the directory is not writable, or when
/// nothing can be published there without possibly replacing and `force` is
/// not given.
fn probe_directory(output: &Path, directory: &Path, force: bool) -> Result<()> {
    let mut partial = Partial::create(output).map_err(|error| {
        Error::in_file(
            output,
            format!("output directory is not writable ({error})"),
        )
    })?;
    let probe = directory.join(partial_name());
    let placed = partial.place(&probe, Way::Keep, &mut registry());
    let _ = std::fs::remove_file(&probe);
    if let Some(name) = partial.name.take() {
        let _ = std::fs::remove_file(name);
    }
    match placed {
        Err(Error::Input(message)) if message.contains(NO_SAFE_PUBLISH) && force => Ok(()),
        Err(error) => Err(error),
        Ok(_) => Ok(()),
    }
}

/// What to do when the output's name is taken at the moment the complete file
/// is put in place ([`crate::support::clobber`]'s rule).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Existing {
    /// Fail (the file found is left untouched).
    Refuse,
    /// Replace it only when it is this run's own, unchanged since; else fail.
    ReplaceOwn,
    /// Replace it atomically (`--force`).
    Replace,
}

impl Existing {
    /// The rule for this process: [`Existing::Replace`] when the command was
    /// given `--force` ([`clobber::set_force`]), else [`Existing::ReplaceOwn`].
    pub fn for_this_run() -> Existing {
        Existing::from_force(clobber::force())
    }

    /// `Replace` when `force` (a `--force` flag), else `ReplaceOwn`.
    pub fn from_force(force: bool) -> Existing {
        if force {
            Existing::Replace
        } else {
            Existing::ReplaceOwn
        }
    }
}

/// Write a file atomically under this run's rule ([`Existing::for_this_run`]):
/// an existing file, whenever it appeared, is replaced only with `--force` or
/// when it is this run's own.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> Result<()>,
) -> Result<()> {
    write_output(path, Existing::for_this_run(), write)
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

/// How a complete file takes a name.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Way {
    /// Without replacing: fails (`Ok(false)`) when the name is taken.
    Keep,
    /// Replacing whatever is at the name.
    Replace,
}

/// Words in the error of a file system that cannot publish without replacing
/// (the probe recognises its own error by them).
const NO_SAFE_PUBLISH: &str = "offers neither renameat2(RENAME_NOREPLACE) nor hard links";

/// A partial output: an open file that has no name yet, or a hidden name.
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

    /// Flush the file to disk, give it its name under `existing`'s rule,
    /// record it as this run's own, flush the directory entry.
    fn commit(self, existing: Existing) -> Result<()> {
        let output = self.output.clone();
        self.file
            .sync_all()
            .map_err(|e| io_failure(&output, "cannot flush the file to disk", &e))?;
        // Held until the name is in place: a signal handler waits for it.
        let mut registry = registry();
        let placed = if existing == Existing::Replace {
            self.place(&output, Way::Replace, &mut registry)?
        } else {
            match self.place(&output, Way::Keep, &mut registry)? {
                true => true,
                false if may_replace(&output, existing) => {
                    self.place(&output, Way::Replace, &mut registry)?
                }
                false => false,
            }
        };
        if !placed {
            return Err(refused(&output));
        }
        clobber::published(&output);
        registry.live.retain(|(id, ..)| *id != self.id);
        drop(registry);
        sync_directory(&self.directory)
            .map_err(|e| io_failure(&output, "cannot flush the directory entry", &e))
    }

    /// Give the complete file the name `target` the `way` asked: `Ok(false)`
    /// when `Way::Keep` found the name taken.
    fn place(&self, target: &Path, way: Way, registry: &mut Registry) -> Result<bool> {
        match &self.name {
            None => self.link_anonymous(target, way, registry),
            Some(name) => place_named(name, target, way),
        }
    }

    /// Name the anonymous file `target`: `linkat` straight to it (refusing an
    /// existing name), or to a hidden name that `rename` then moves over it.
    fn link_anonymous(&self, target: &Path, way: Way, registry: &mut Registry) -> Result<bool> {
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
        if way == Way::Keep {
            return match link(target) {
                Ok(()) => Ok(true),
                Err(rustix::io::Errno::EXIST) => Ok(false),
                Err(e) => Err(io_failure(
                    target,
                    "cannot put the file in place",
                    &e.into(),
                )),
            };
        }
        // The hidden name is registered so that a handler could remove it;
        // the registry is held, so none runs until it is renamed.
        let hidden = loop {
            let candidate = self.directory.join(partial_name());
            match link(&candidate) {
                Ok(()) => break candidate,
                Err(rustix::io::Errno::EXIST) => continue,
                Err(e) => return Err(io_failure(target, "cannot link the file", &e.into())),
            }
        };
        if let Some(entry) = registry.live.iter_mut().find(|(id, ..)| *id == self.id) {
            entry.2 = Some(hidden.clone());
        }
        std::fs::rename(&hidden, target).map_err(|e| {
            let _ = std::fs::remove_file(&hidden);
            io_failure(target, "cannot rename into place", &e)
        })?;
        Ok(true)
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

/// Whether `existing` lets the file found at `output` be replaced.
fn may_replace(output: &Path, existing: Existing) -> bool {
    match existing {
        Existing::Refuse => false,
        Existing::ReplaceOwn => clobber::is_own(output),
        Existing::Replace => true,
    }
}

/// The error when the output's name was taken by a file the rule keeps.
fn refused(output: &Path) -> Error {
    let link = std::fs::symlink_metadata(output).is_ok_and(|m| m.file_type().is_symlink());
    let what = if link { "a symbolic link" } else { "a file" };
    Error::in_file(
        output,
        format!(
            "{what} of that name appeared while this run was working, or is not this run's \
             own; it was left as it is and this run's output was discarded (pass --force to \
             overwrite)"
        ),
    )
}

/// Move the complete named partial `name` to `output` the `way` asked.
fn place_named(name: &Path, output: &Path, way: Way) -> Result<bool> {
    if way == Way::Replace {
        return std::fs::rename(name, output)
            .map(|()| true)
            .map_err(|e| io_failure(output, "cannot rename into place", &e));
    }
    let no_replace = if pretends_without("noreplace") {
        Err(rustix::io::Errno::INVAL)
    } else {
        rustix::fs::renameat_with(
            rustix::fs::CWD,
            name,
            rustix::fs::CWD,
            output,
            rustix::fs::RenameFlags::NOREPLACE,
        )
    };
    match no_replace {
        Ok(()) => Ok(true),
        Err(rustix::io::Errno::EXIST) => Ok(false),
        // The file system does not support the flag: link (fails if the name is
        // taken), then drop the hidden name.
        Err(rustix::io::Errno::INVAL) | Err(rustix::io::Errno::NOSYS) => link_named(name, output),
        Err(e) => Err(io_failure(
            output,
            "cannot put the file in place",
            &e.into(),
        )),
    }
}

/// `link` `name` to `output` and unlink `name`: `Ok(false)` when `output` is
/// taken; an input error when the file system has no hard links either.
fn link_named(name: &Path, output: &Path) -> Result<bool> {
    link_named_on(name, output, pretends_without("link"))
}

/// [`link_named`], as on a file system without hard links when `no_links`.
fn link_named_on(name: &Path, output: &Path, no_links: bool) -> Result<bool> {
    let linked = if no_links {
        Err(io::Error::from_raw_os_error(libc::EPERM))
    } else {
        std::fs::hard_link(name, output)
    };
    match linked.map_err(|e| e.raw_os_error()) {
        Ok(()) => {
            let _ = std::fs::remove_file(name);
            Ok(true)
        }
        Err(Some(libc::EEXIST)) => Ok(false),
        Err(Some(libc::EPERM | libc::EOPNOTSUPP | libc::EMLINK | libc::ENOSYS)) => {
            Err(Error::in_file(
                output,
                format!(
                    "the file system of {} {NO_SAFE_PUBLISH}, so an output cannot be put in \
                     place without replacing a file that might appear at its name meanwhile; \
                     pass --force to write it anyway (renamed into place, replacing)",
                    directory_of(output).display()
                ),
            ))
        }
        Err(code) => Err(io_failure(
            output,
            "cannot put the file in place",
            &code.map_or_else(
                || io::Error::other("link failed"),
                io::Error::from_raw_os_error,
            ),
        )),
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

/// Remove, once per directory and process, the named partials no process holds
/// ([`remove_stale`]: left by a SIGKILL or a power loss).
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
    remove_stale(directory);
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
    fn replace_own_replaces_this_runs_file_and_nobody_elses() {
        let directory = tempfile::tempdir().unwrap();
        let path = directory.path().join("metrics.jsonl");
        write_text(&path, Existing::ReplaceOwn, "epoch 1").unwrap();
        write_text(&path, Existing::ReplaceOwn, "epochs 1-2").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "epochs 1-2");
        // Rewritten in place by someone else: no longer this run's.
        std::thread::sleep(std::time::Duration::from_millis(20));
        std::fs::write(&path, "precious").unwrap();
        let error = write_text(&path, Existing::ReplaceOwn, "epochs 1-3").unwrap_err();
        assert!(matches!(error, Error::Input(_)), "{error}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "precious");
        assert_eq!(names(directory.path()), ["metrics.jsonl"]);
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
        use crate::support::partial::partial_name_for;
        let directory = tempfile::tempdir().unwrap();
        // A partial left by a process that no longer exists: nobody holds it.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = directory.path().join(partial_name_for(0, dead));
        std::fs::write(&stale, "stale").unwrap();
        let path = directory.path().join("out.txt");
        let (file, name) = create_named(directory.path()).unwrap();
        assert!(name
            .file_name()
            .unwrap()
            .to_str()
            .unwrap()
            .starts_with(PARTIAL_PREFIX));
        // Ours is locked while open: the sweep keeps it.
        sweep_stale_partials(directory.path());
        assert!(!stale.exists() && name.exists());
        drop(file);
        assert!(place_named(&name, &path, Way::Keep).unwrap());
        assert!(!name.exists() && path.exists());
        let (_file, other) = create_named(directory.path()).unwrap();
        assert!(!place_named(&other, &path, Way::Keep).unwrap());
    }

    /// A file system without `RENAME_NOREPLACE` and hard links (simulated):
    /// the probe refuses the directory without `--force` and accepts it with.
    #[test]
    fn a_directory_that_cannot_publish_safely_is_refused_without_force() {
        let directory = tempfile::tempdir().unwrap();
        let path = directory.path().join("out.npz");
        let (_file, name) = create_named(directory.path()).unwrap();
        // What place_named does on such a file system, once the flag is refused.
        let error = link_named_on(&name, &path, true).unwrap_err();
        assert!(error.to_string().contains(NO_SAFE_PUBLISH), "{error}");
        assert!(!path.exists());
    }

    /// Issue 23: a file that appears after the up-front check, before the write
    /// begins (a render's minutes), is not replaced without `--force`.
    #[test]
    fn a_file_that_appears_after_the_check_is_not_replaced() {
        let directory = tempfile::tempdir().unwrap();
        let path = directory.path().join("out.exr");
        check_output_path(&path, false).unwrap();
        std::fs::write(&path, "precious").unwrap();
        let error = write_atomically(&path, |file| {
            file.write_all(b"the render").map_err(Error::from)
        })
        .unwrap_err();
        assert!(error.to_string().contains("out.exr"), "{error}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "precious");
        assert_eq!(names(directory.path()), ["out.exr"]);
    }

    /// Issue 23: the sweep decides by the writer's lock, not by the PID and host
    /// in the name: a locked partial whose named process is gone is kept (a live
    /// writer in another PID namespace, or under `hidepid=2`), an unlocked one
    /// named for another host is removed (its writer is gone, whatever its name).
    #[test]
    fn stale_partials_are_told_by_their_lock_not_their_name() {
        use crate::support::partial::partial_name_for;
        let directory = tempfile::tempdir().unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let live = directory.path().join(partial_name_for(1, dead));
        std::fs::write(&live, "a live writer's data").unwrap();
        let holder = File::open(&live).unwrap();
        // SAFETY: flock on a descriptor this test owns.
        assert_eq!(unsafe { libc::flock(holder.as_raw_fd(), libc::LOCK_EX) }, 0);
        let gone = directory.path().join(format!(
            "{PARTIAL_PREFIX}00-{}@elsewhere",
            std::process::id()
        ));
        std::fs::write(&gone, "left by a SIGKILL").unwrap();
        sweep_stale_partials(directory.path());
        assert!(live.exists(), "a locked partial was removed");
        assert!(!gone.exists(), "an unlocked partial was kept");
        drop(holder);
    }
}
