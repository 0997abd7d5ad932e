//! Per-epoch checkpoints: everything needed to continue a run exactly.
//!
//! `RUN_DIR/checkpoints/epoch-NNN.safetensors` is a model file ([`crate::nn::file`])
//! plus Adam's moments (`optimizer.first_moment`, `optimizer.second_moment`) and the
//! metadata key `checkpoint` (JSON of [`CheckpointRecord`]: step count, the epoch,
//! the best epoch so far, the metrics history and the run's fingerprint). Because
//! every random stream is keyed by (seed, epoch), that is the whole state: resuming
//! from epoch `e` gives the same bytes as never stopping. Files get their name only
//! when complete ([`crate::support::output`]), so a checkpoint on disk is always
//! whole; each carries a content checksum ([`file::CHECKSUM_KEY`]), so one
//! damaged later is refused, and [`newest_intact`] passes over such files to the
//! newest that loads. Resuming restores `best.safetensors` from the checkpoint of the best
//! epoch ([`restore_best_model`]) rather than copying it onto itself.

use super::metrics::EpochMetrics;
use crate::nn::adam::{Adam, AdamConfig};
use crate::nn::file::{self, ModelMetadata};
use crate::nn::network::Network;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Sub-directory of the run directory that holds checkpoints.
pub const DIRECTORY: &str = "checkpoints";

/// The non-tensor part of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointRecord {
    /// Epochs completed (1-based index of the last one).
    pub epoch: u64,
    /// Adam steps taken.
    pub step: u64,
    /// Adam hyper-parameters.
    pub adam: AdamConfig,
    /// Best epoch by validation accuracy so far.
    pub best_epoch: u64,
    /// Every epoch's metrics so far.
    pub history: Vec<EpochMetrics>,
    /// The options that determine the result (must match to resume).
    pub fingerprint: serde_json::Value,
}

/// A loaded checkpoint.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// Network state.
    pub network: Network,
    /// Optimiser state.
    pub adam: Adam,
    /// Bookkeeping.
    pub record: CheckpointRecord,
    /// Model metadata (scene hash …).
    pub metadata: ModelMetadata,
}

/// Path of epoch `epoch`'s checkpoint.
pub fn path(run_dir: &Path, epoch: u64) -> PathBuf {
    run_dir
        .join(DIRECTORY)
        .join(format!("epoch-{epoch:03}.safetensors"))
}

/// Write a checkpoint atomically.
pub fn save(
    path: &Path,
    network: &Network,
    adam: &Adam,
    record: &CheckpointRecord,
    metadata: &ModelMetadata,
) -> Result<()> {
    let record_json = serde_json::to_string(record)
        .map_err(|e| Error::runtime(format!("cannot encode checkpoint: {e}")))?;
    file::write_with_checksum(
        path,
        network,
        metadata,
        &[("checkpoint".to_string(), record_json)],
        &[
            ("optimizer.first_moment", &adam.first_moment),
            ("optimizer.second_moment", &adam.second_moment),
        ],
    )
}

/// The newest checkpoint in `run_dir` (highest epoch), if any.
pub fn latest(run_dir: &Path) -> Result<Option<PathBuf>> {
    let directory = run_dir.join(DIRECTORY);
    let Ok(entries) = std::fs::read_dir(&directory) else {
        return Ok(None);
    };
    let mut best: Option<(u64, PathBuf)> = None;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        let Some(number) = name
            .strip_prefix("epoch-")
            .and_then(|n| n.strip_suffix(".safetensors"))
        else {
            continue;
        };
        if let Ok(epoch) = number.parse::<u64>() {
            if best.as_ref().is_none_or(|(e, _)| epoch > *e) {
                best = Some((epoch, entry.path()));
            }
        }
    }
    Ok(best.map(|(_, p)| p))
}

/// The newest checkpoint of `run_dir` that loads, with the newer ones that did
/// not and why (damaged, cut short, hostile); `Ok(None)` when there are no
/// checkpoints; an input error listing every failure when none loads.
pub fn newest_intact(run_dir: &Path) -> Result<Option<IntactCheckpoint>> {
    let directory = run_dir.join(DIRECTORY);
    let Ok(entries) = std::fs::read_dir(&directory) else {
        return Ok(None);
    };
    let mut epochs: Vec<(u64, PathBuf)> = entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name().to_string_lossy().to_string();
            let number = name.strip_prefix("epoch-")?.strip_suffix(".safetensors")?;
            Some((number.parse::<u64>().ok()?, entry.path()))
        })
        .collect();
    if epochs.is_empty() {
        return Ok(None);
    }
    epochs.sort_by_key(|(epoch, _)| std::cmp::Reverse(*epoch));
    let mut skipped = Vec::new();
    for (_, path) in epochs {
        match load(&path) {
            Ok(checkpoint) => {
                return Ok(Some(IntactCheckpoint {
                    path,
                    checkpoint,
                    skipped,
                }))
            }
            Err(error) => skipped.push((path, error)),
        }
    }
    let reasons: Vec<String> = skipped.iter().map(|(_, e)| e.to_string()).collect();
    Err(Error::input(format!(
        "no intact checkpoint to resume from: {}",
        reasons.join("; ")
    )))
}

/// What [`newest_intact`] found.
#[derive(Debug)]
pub struct IntactCheckpoint {
    /// Its file.
    pub path: PathBuf,
    /// What it holds.
    pub checkpoint: Checkpoint,
    /// Newer checkpoints that did not load, newest first, with their errors.
    pub skipped: Vec<(PathBuf, Error)>,
}

/// Read a checkpoint written by [`save`].
pub fn load(path: &Path) -> Result<Checkpoint> {
    parse(path, &file::read_bytes(path)?)
}

/// [`load`] on the bytes of a file (`path` names it in errors).
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Checkpoint> {
    let contents = file::parse(path, bytes)?;
    let record: CheckpointRecord = contents
        .extra_metadata
        .get("checkpoint")
        .ok_or_else(|| {
            Error::in_file(
                path,
                "a model but not a training checkpoint (no `checkpoint` metadata)",
            )
        })
        .and_then(|json| {
            serde_json::from_str(json)
                .map_err(|e| Error::in_file(path, format!("bad `checkpoint` metadata: {e}")))
        })?;
    let moment = |name: &str| -> Result<Vec<f32>> {
        let values = contents
            .extra_tensors
            .get(name)
            .cloned()
            .ok_or_else(|| Error::in_file(path, format!("tensor `{name}` is missing")))?;
        if values.len() != contents.network.layout.parameters {
            return Err(Error::in_file(
                path,
                format!("tensor `{name}` has the wrong length"),
            ));
        }
        Ok(values)
    };
    let adam = Adam {
        config: record.adam,
        first_moment: moment("optimizer.first_moment")?,
        second_moment: moment("optimizer.second_moment")?,
        step: record.step,
    };
    Ok(Checkpoint {
        network: contents.network,
        adam,
        record,
        metadata: contents.metadata,
    })
}

/// Ok when a checkpoint's fingerprint `saved` equals `now`; else an input error
/// naming every option whose value differs from the checkpoint's.
pub fn check_fingerprint(
    checkpoint: &Path,
    saved: &serde_json::Value,
    now: &serde_json::Value,
) -> Result<()> {
    if saved == now {
        return Ok(());
    }
    let differing: Vec<String> = match (saved, now) {
        (serde_json::Value::Object(old), serde_json::Value::Object(new)) => new
            .iter()
            .filter(|(k, v)| old.get(*k) != Some(*v))
            .map(|(k, v)| {
                let old = old.get(k).cloned().unwrap_or_default();
                format!("{k} (checkpoint {old}, now {v})")
            })
            .collect(),
        _ => vec!["everything".into()],
    };
    Err(Error::in_file(
        checkpoint,
        format!(
            "cannot resume: the options differ: {}",
            differing.join(", ")
        ),
    ))
}

/// Make `target` (the run directory's `best.safetensors`) the model of
/// `record`'s best epoch, rewritten atomically from that epoch's checkpoint in
/// `from` with `metadata`: the bytes an unbroken run wrote, whatever a stopped run
/// left and however `from` and the run directory are spelled (one directory or
/// two). Without that checkpoint, the `best.safetensors` of `from` is copied when
/// it is another file than `target`; else `target` is left as it is. Never
/// truncates: every write goes to a new file renamed into place.
pub fn restore_best_model(
    from: &Path,
    target: &Path,
    record: &CheckpointRecord,
    metadata: &ModelMetadata,
) -> Result<()> {
    if record.best_epoch == 0 {
        return Ok(());
    }
    let source = path(from, record.best_epoch);
    // A damaged checkpoint of the best epoch falls back to the folder's model.
    if let Ok(best) = load(&source) {
        return file::write(target, &best.network, metadata, &[], &[]);
    }
    let previous = from.join(super::BEST_MODEL);
    if previous.is_file() && !same_file(&previous, target) {
        let bytes = file::read_bytes(&previous)?;
        crate::support::output::write_atomically(target, |file| {
            use std::io::Write;
            file.write_all(&bytes).map_err(Error::from)
        })?;
    }
    Ok(())
}

/// Take the run directory's files for this run before it writes any: a resumed
/// run (`resuming`) adopts every file of `run_dir` and its checkpoints (they
/// are the run it continues, [`crate::support::clobber::adopt`]); a fresh one
/// refuses a folder that holds any, unless `--force`
/// ([`crate::support::clobber::force`]), which removes the earlier run's
/// checkpoints (a later `--resume` must not find them) and adopts the rest, to
/// be replaced as the new run writes them. Also checks that outputs can be
/// published there ([`crate::support::output::check_publishing`]).
pub fn claim_run_files(run_dir: &Path, resuming: bool) -> Result<()> {
    use crate::support::clobber;
    let force = clobber::force();
    crate::support::output::check_publishing(run_dir, force)?;
    let checkpoints = run_dir.join(DIRECTORY);
    let files: Vec<PathBuf> = [run_dir, checkpoints.as_path()]
        .iter()
        .filter_map(|directory| std::fs::read_dir(directory).ok())
        .flat_map(|entries| entries.flatten())
        .filter(|entry| entry.file_type().is_ok_and(|kind| kind.is_file()))
        .filter(|entry| !entry.file_name().to_string_lossy().starts_with('.'))
        .map(|entry| entry.path())
        .collect();
    if !resuming && !files.is_empty() {
        if !force {
            let mut names: Vec<String> = files
                .iter()
                .filter_map(|p| p.strip_prefix(run_dir).ok())
                .map(|p| p.display().to_string())
                .collect();
            names.sort();
            let shown = names.iter().take(3).cloned().collect::<Vec<_>>().join(", ");
            let more = names.len().saturating_sub(3);
            let more = if more > 0 {
                format!(" and {more} more")
            } else {
                String::new()
            };
            return Err(Error::in_file(
                run_dir,
                format!(
                    "holds an earlier run's files ({shown}{more}): pass --resume to continue \
                     it, --force to start it again here, or choose another -o"
                ),
            ));
        }
        for file in files
            .iter()
            .filter(|f| f.parent() == Some(checkpoints.as_path()))
        {
            std::fs::remove_file(file).map_err(|e| {
                Error::in_file(
                    file,
                    format!("cannot remove the earlier run's checkpoint: {e}"),
                )
            })?;
        }
    }
    files.iter().for_each(|file| clobber::adopt(file));
    Ok(())
}

/// True when `a` and `b` name one file (same device and inode), however spelled.
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}
