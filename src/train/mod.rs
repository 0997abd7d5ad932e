//! Training the visibility classifier (thesis §4.2): the epoch loop, validation,
//! checkpoints, metrics and plots.
//!
//! Contract of [`train`] / [`train_from`]: with the same options and seed the run
//! produces the same bytes on any thread count, and a run resumed from its epoch-`e`
//! checkpoint ends with the same weights as one never stopped. Every epoch writes
//! into the run directory:
//! - `checkpoints/epoch-NNN.safetensors` (model + Adam moments + bookkeeping),
//! - `best.safetensors` (the model with the best validation accuracy so far),
//! - `metrics.jsonl` (one [`metrics::EpochMetrics`] per line),
//! - `training_curves.png`; at the end `confusion_matrix.png` / `.json` of the best model.
//!
//! A non-finite loss or gradient stops the run with an error naming the epoch and
//! step; checkpoints already written (the last good one) are kept.
//!
//! The run directory is locked for the run's life ([`crate::support::lock`]):
//! a second run into it fails at once naming the first. A fresh run refuses a
//! directory that holds an earlier run's files unless `--force`; a resumed one
//! takes them for its own ([`checkpoint::claim_run_files`]).
//!
//! Batch size: batches of at least two rows (batch norm's unbiased running variance
//! needs two); a final remainder of one row is skipped. Small batches use one
//! thread for the network's GEMMs, leaving the other threads to data generation;
//! batches of 512 rows or more run their row blocks on the pool
//! ([`crate::nn::train_step`]).
//!
//! Presets: the [`crate::nn::preset::Preset`] record in [`TrainOptions::preset`]
//! is the one source of every training hyper-parameter; the model files record
//! its name and the whole record as run (`preset_settings`) with the rows and
//! epochs trained (the seconds are in `metrics.jsonl`: wall-clock time in the
//! model would make a resumed run's bytes differ from an uninterrupted one's), and
//! the resume fingerprint is computed from the whole record ([`options`]).
//! The learning rate of step `t` is the schedule's ([`crate::nn::adam::Schedule`])
//! over the run's `epochs · ⌈N/B⌉` steps, `epochs` as this call gives it: a run
//! resumed with more epochs goes on from its checkpoint under the longer horizon
//! (which equals a fresh run of that length only for the constant schedule). With
//! hard rays on, validation stays on Algorithm 1's rows, and each epoch also
//! reports accuracy on the validation rows in the 0.01-rad silhouette band.
//!
//! Files: [`options`] (the settings of a run and its resume fingerprint), the
//! epoch loop and its steps (`epochs`), [`evaluate`] (a model on labelled rows),
//! the reports written after each epoch (`reports`), [`checkpoint`], [`data`],
//! [`hook`], [`metrics`], [`plots`].

pub mod calibrate;
pub mod checkpoint;
pub mod data;
mod epochs;
pub mod evaluate;
pub mod hook;
pub mod metrics;
pub mod options;
pub mod plots;
mod reports;

pub use evaluate::{evaluate, evaluate_with_band};
pub use options::TrainOptions;

use crate::nn::adam::Adam;
use crate::nn::network::Network;
use crate::scene::{Normalisation, SamplingParams, Scene};
use crate::{Error, Result};
use data::{Generator, Rows};
use epochs::{resume_state, run_epochs};
use metrics::EpochMetrics;
use reports::write_reports;
use std::path::{Path, PathBuf};

/// The best model's file name in the run directory.
pub const BEST_MODEL: &str = "best.safetensors";

/// Training data read from files instead of generated.
#[derive(Clone, Debug, PartialEq)]
pub struct DataFiles {
    /// Training `.npz` (`x` N×6 f32, `y` N u8).
    pub train: PathBuf,
    /// Validation `.npz`.
    pub validation: PathBuf,
}

/// Half-width of the silhouette band of the per-epoch band accuracy, radians.
pub const VALIDATION_BAND_ANGLE: f32 = 0.01;

/// Where the training data comes from.
#[derive(Clone)]
pub enum DataSource {
    /// Algorithm-1 rows labelled by a back end.
    Generated(Generator),
    /// Fixed arrays (from `--data` / `--val` files).
    Arrays {
        /// Training rows.
        train: Rows,
        /// Validation rows.
        validation: Rows,
    },
}

/// What the model records about the scene it learned.
#[derive(Clone, Debug, PartialEq)]
pub struct Provenance {
    /// Scene content hash.
    pub scene_hash: String,
    /// Scene name.
    pub scene_name: String,
    /// Object normalisation.
    pub normalisation: Option<Normalisation>,
    /// Algorithm-1 parameters.
    pub sampling: Option<SamplingParams>,
}

/// The result of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSummary {
    /// Every epoch's metrics (including epochs of a resumed-from run).
    pub history: Vec<EpochMetrics>,
    /// Best epoch by validation accuracy (1-based).
    pub best_epoch: u64,
    /// `RUN_DIR/best.safetensors`.
    pub best_model: PathBuf,
    /// Training rows per second over the epochs trained in this call (0 if none).
    pub train_samples_per_s: f64,
    /// The run directory.
    pub run_dir: PathBuf,
}

impl TrainSummary {
    /// The `--json` object of `rayvis train`.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "epochs": self.history.len(),
            "val_accuracy": self.history.iter().map(|m| m.val_accuracy).collect::<Vec<_>>(),
            "val_loss": self.history.iter().map(|m| m.val_loss).collect::<Vec<_>>(),
            "train_accuracy": self.history.iter().map(|m| m.train_accuracy).collect::<Vec<_>>(),
            "train_loss": self.history.iter().map(|m| m.train_loss).collect::<Vec<_>>(),
            "best_epoch": self.best_epoch,
            "train_samples_per_s": self.train_samples_per_s,
            "model": self.best_model.display().to_string(),
            "run_dir": self.run_dir.display().to_string(),
        })
    }
}

/// Train on `scene` (labels from `options.backend`, or `options.data` files) into `run_dir`.
pub fn train(scene: &Scene, options: &TrainOptions, run_dir: &Path) -> Result<TrainSummary> {
    options.validate()?;
    let source = match &options.data {
        Some(files) => DataSource::Arrays {
            train: data::read_npz(&files.train)?,
            validation: data::read_npz(&files.validation)?,
        },
        None => DataSource::Generated(Generator {
            sampling: scene.sampling,
            visibility: {
                let tracer = crate::accel::build_backend(options.backend, &scene.geometry)?;
                tracer as std::sync::Arc<dyn crate::visibility::Visibility>
            },
            seed: options.seed,
        }),
    };
    let provenance = Provenance {
        scene_hash: scene.content_hash.clone(),
        scene_name: scene.name.clone(),
        normalisation: Some(scene.normalisation),
        sampling: Some(scene.sampling),
    };
    train_from(&source, &provenance, options, run_dir)
}

/// The state carried from epoch to epoch.
struct RunState {
    network: Network,
    adam: Adam,
    history: Vec<EpochMetrics>,
    best_epoch: u64,
    /// Steps of the whole run (the learning-rate schedule's horizon).
    total_steps: u64,
}

/// `options` with the encoding's sphere radius set to the scene's `r_min`.
fn for_scene(options: &TrainOptions, provenance: &Provenance) -> TrainOptions {
    let mut options = options.clone();
    if let Some(sampling) = &provenance.sampling {
        options.preset.encoding.sphere_radius = sampling.r_min;
    }
    options
}

/// The training rows of the first `epoch` epochs of `history`.
fn rows_trained(history: &[EpochMetrics], epoch: u64) -> u64 {
    let epochs = &history[..(epoch as usize).min(history.len())];
    epochs.iter().map(|m| m.train_rows).sum()
}

/// What every epoch of one call needs besides the state.
struct Run<'a> {
    source: &'a DataSource,
    provenance: &'a Provenance,
    options: &'a TrainOptions,
    run_dir: &'a Path,
    fingerprint: serde_json::Value,
}

/// Rows and seconds trained in this call.
#[derive(Default)]
struct Throughput {
    rows: u64,
    seconds: f64,
}

/// Train from an explicit data source (what [`train`] calls; tests use it directly).
pub fn train_from(
    source: &DataSource,
    provenance: &Provenance,
    options: &TrainOptions,
    run_dir: &Path,
) -> Result<TrainSummary> {
    options.validate()?;
    let options = &for_scene(options, provenance);
    check_arrays(source)?;
    std::fs::create_dir_all(run_dir.join(checkpoint::DIRECTORY))
        .map_err(|e| Error::in_file(run_dir, format!("cannot create the run directory: {e}")))?;
    // Held until the run ends: a second run into this folder fails at once.
    let _lock = crate::support::lock::DirectoryLock::acquire(run_dir, "training")?;
    checkpoint::claim_run_files(run_dir, options.resume.is_some())?;
    let pool = crate::support::threads::pool(options.threads)?;
    let run = Run {
        source,
        provenance,
        options,
        run_dir,
        fingerprint: options.fingerprint(&provenance.scene_hash, source),
    };
    let mut state = match &options.resume {
        Some(from) => resume_state(&run, from)?,
        None => {
            let network = Network::new(
                options.architecture(),
                options.preset.encoding,
                options.seed,
            )?;
            let adam = Adam::new(options.preset.adam, network.layout.parameters);
            RunState {
                network,
                adam,
                history: Vec::new(),
                best_epoch: 0,
                total_steps: 0,
            }
        }
    };
    let mut throughput = Throughput::default();
    let trained = pool.install(|| run_epochs(&run, &mut state, &mut throughput));
    // From here a stop leaves every epoch's checkpoint: say which one a resume uses.
    let completed = state.history.len() as u64;
    let note = (completed > 0).then(|| epochs::finished_note(run_dir, completed));
    crate::support::interrupt::set_progress(note, true);
    trained?;
    if state.history.is_empty() {
        return Err(Error::runtime("no epoch was trained"));
    }
    write_reports(run_dir, &state.history, true, state.best_epoch)?;
    Ok(TrainSummary {
        history: state.history,
        best_epoch: state.best_epoch,
        best_model: run_dir.join(BEST_MODEL),
        train_samples_per_s: if throughput.seconds > 0.0 {
            throughput.rows as f64 / throughput.seconds
        } else {
            0.0
        },
        run_dir: run_dir.to_path_buf(),
    })
}

/// `--data`/`--val` arrays must hold at least 2 training rows and 1 validation
/// row, and a fixed set at most 2³² rows (the shuffle's indices are `u32`).
fn check_arrays(source: &DataSource) -> Result<()> {
    let DataSource::Arrays { train, validation } = source else {
        return Ok(());
    };
    if train.len() < 2 || validation.is_empty() {
        return Err(Error::input(format!(
            "--data needs at least 2 training rows and --val at least 1 (got {} and {})",
            train.len(),
            validation.len()
        )));
    }
    data::check_permutable(train.len() as u64, "--data")
}
