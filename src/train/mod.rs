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
//! Presets: [`TrainOptions::from_preset`] takes every setting from a
//! [`Preset`]; the model files record the preset's name and the settings as run
//! ([`TrainOptions::preset_settings`]) with the rows and epochs trained (the
//! seconds are in `metrics.jsonl`: wall-clock time in the model would make a
//! resumed run's bytes differ from an uninterrupted one's).
//! The learning rate of step `t` is the schedule's ([`crate::nn::adam::Schedule`])
//! over the run's `epochs · ⌈N/B⌉` steps, `epochs` as this call gives it: a run
//! resumed with more epochs goes on from its checkpoint under the longer horizon
//! (which equals a fresh run of that length only for the constant schedule). With
//! hard rays on, validation stays on Algorithm 1's rows, and each epoch also
//! reports accuracy on the validation rows in the 0.01-rad silhouette band.

pub mod checkpoint;
pub mod data;
pub mod hook;
pub mod metrics;
pub mod plots;

use crate::geometry::Ray;
use crate::metrics::Confusion;
use crate::nn::adam::{Adam, AdamConfig, Schedule};
use crate::nn::encoding::EncodingSpec;
use crate::nn::file::{self, ModelMetadata};
use crate::nn::loss::binary_cross_entropy;
use crate::nn::model::Model;
use crate::nn::network::Network;
use crate::nn::optimiser;
use crate::nn::preset::{Preset, PresetName};
use crate::nn::spec::Architecture;
use crate::nn::train_step::Workspace;
use crate::sampling::hard_rays::HardRays;
use crate::sampling::rng::Domain;
use crate::scene::{Normalisation, SamplingParams, Scene};
use crate::{Error, Result};
use checkpoint::CheckpointRecord;
use data::{Generator, Rows};
use metrics::EpochMetrics;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The best model's file name in the run directory.
const BEST_MODEL: &str = "best.safetensors";
/// Rows per generated chunk sent to the trainer (rounded to whole batches).
const CHUNK_ROWS: usize = 65_536;
/// Rows per validation task.
const VALIDATION_TASK_ROWS: usize = 4096;
/// Batches at least this large run their row blocks on the pool.
const PARALLEL_GEMM_ROWS: usize = 512;
/// The largest batch a run takes (its activations are `batch × width` floats
/// a layer).
pub const MAX_BATCH: usize = 1 << 20;
/// The most parameters a run trains (2²⁸: with their gradients and Adam's two
/// moments, 4 GiB).
pub const MAX_TRAINED_PARAMETERS: u64 = 1 << 28;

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

/// Every knob of a run; [`Default`] gives the thesis's values (Table 4.1, §4.2:
/// the `thesis` preset).
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOptions {
    /// Name of the preset the settings came from (recorded in the model files).
    pub preset: String,
    /// Epochs (30).
    pub epochs: u64,
    /// Training samples per epoch (8 × 10⁶).
    pub train_samples: u64,
    /// Validation samples (2 × 10⁶).
    pub val_samples: u64,
    /// Rows per batch (128).
    pub batch: usize,
    /// Adam (η = 0.001, β₁ = 0.9, β₂ = 0.999, ε = 1e-8).
    pub adam: AdamConfig,
    /// Hidden widths ([128, 128]).
    pub hidden: Vec<usize>,
    /// Batch normalisation after each hidden dense layer (on).
    pub batch_norm: bool,
    /// Input encoding (raw `(p, ω)`); its sphere radius is the scene's `r_min`.
    pub encoding: EncodingSpec,
    /// Learning-rate schedule (constant).
    pub schedule: Schedule,
    /// Hard-ray oversampling of generated training rows (none).
    pub hard_rays: Option<HardRays>,
    /// Seed of every random stream (0).
    pub seed: u64,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Train on one fixed set, shuffled each epoch, instead of fresh samples.
    pub fixed_set: bool,
    /// Ground-truth back end for generated labels (Embree).
    pub backend: crate::accel::Backend,
    /// Train on these files instead of generated data (sample counts then come from the files).
    pub data: Option<DataFiles>,
    /// Continue from the newest checkpoint in this run directory.
    pub resume: Option<PathBuf>,
    /// Show progress bars on stderr.
    pub progress: bool,
    /// Called with each trained epoch's model (see [`hook`]).
    pub epoch_hook: hook::EpochHook,
    /// Test hook: make the loss of this (1-based, global) step non-finite.
    #[doc(hidden)]
    pub inject_nan_at_step: Option<u64>,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions::from_preset(&Preset::builtin(PresetName::Thesis))
    }
}

impl TrainOptions {
    /// Every setting of `preset`, with seed 0, all cores, the build's ground truth
    /// for labels, fresh generated data and no progress output.
    pub fn from_preset(preset: &Preset) -> TrainOptions {
        TrainOptions {
            preset: preset.name.clone(),
            epochs: preset.epochs,
            train_samples: preset.train_samples,
            val_samples: preset.val_samples,
            batch: preset.batch,
            adam: preset.adam,
            hidden: preset.hidden.clone(),
            batch_norm: preset.batch_norm,
            encoding: preset.encoding,
            schedule: preset.schedule,
            hard_rays: preset.hard_rays,
            seed: 0,
            threads: 0,
            fixed_set: false,
            backend: crate::accel::Backend::ground_truth(),
            data: None,
            resume: None,
            progress: false,
            epoch_hook: hook::EpochHook::default(),
            inject_nan_at_step: None,
        }
    }

    /// The settings as this run uses them, as a preset record under the preset's
    /// name (what the model files record).
    pub fn preset_settings(&self) -> Preset {
        Preset {
            name: self.preset.clone(),
            hidden: self.hidden.clone(),
            batch_norm: self.batch_norm,
            encoding: self.encoding,
            adam: self.adam,
            schedule: self.schedule,
            batch: self.batch,
            epochs: self.epochs,
            train_samples: self.train_samples,
            val_samples: self.val_samples,
            hard_rays: self.hard_rays,
        }
    }

    /// Reject values no run can use (input errors naming the option).
    pub fn validate(&self) -> Result<()> {
        if self.batch < 2 {
            return Err(Error::input(format!(
                "--batch must be at least 2 (batch normalisation needs two rows), got {}",
                self.batch
            )));
        }
        if self.batch > MAX_BATCH {
            return Err(Error::input(format!(
                "--batch must be at most {MAX_BATCH} rows, got {}",
                self.batch
            )));
        }
        let rate = self.adam.learning_rate;
        if !rate.is_finite() || rate <= 0.0 {
            return Err(Error::input(format!(
                "--lr must be a finite number > 0, got {rate}"
            )));
        }
        if self.epochs == 0 {
            return Err(Error::input("--epochs must be at least 1"));
        }
        if self.data.is_none() {
            if self.train_samples < 2 {
                return Err(Error::input(format!(
                    "--train-samples must be at least 2, got {}",
                    self.train_samples
                )));
            }
            if self.val_samples == 0 {
                return Err(Error::input("--val-samples must be at least 1"));
            }
            data::check_fits_in_memory(self.val_samples, "--val-samples")?;
            if self.fixed_set {
                data::check_permutable(self.train_samples, "--train-samples with --fixed-set")?;
                data::check_fits_in_memory(
                    self.train_samples + self.val_samples,
                    "--train-samples with --fixed-set",
                )?;
            }
        }
        if let Some(hard_rays) = &self.hard_rays {
            hard_rays.validate()?;
        }
        self.encoding.validate()?;
        self.architecture().validate()?;
        self.check_network_size()
    }

    /// The network's parameter count (dense layers and a grid's table) must be
    /// at most [`MAX_TRAINED_PARAMETERS`]: an input error naming `--hidden` and
    /// the count, before anything that size is allocated.
    fn check_network_size(&self) -> Result<()> {
        let count = file::declared_floats(&self.architecture(), &self.encoding);
        match count {
            Some(count) if count <= MAX_TRAINED_PARAMETERS => Ok(()),
            _ => Err(Error::input(format!(
                "--hidden {:?} with the {} encoding: the network would have {} parameters, more \
                 than the {MAX_TRAINED_PARAMETERS} a run trains",
                self.hidden,
                self.encoding.name(),
                count.map_or("more than 2^64".to_string(), |n| n.to_string())
            ))),
        }
    }

    /// The network shape these options describe.
    pub fn architecture(&self) -> Architecture {
        Architecture {
            input: self.encoding.input_size(),
            hidden: self.hidden.clone(),
            batch_norm: self.batch_norm,
        }
    }

    /// What decides the result (everything but epochs, threads, progress, paths):
    /// `--data`/`--val` arrays enter by content (row counts and BLAKE3 hashes of
    /// their bytes), so a file regenerated under the same name is told apart and
    /// two spellings of one path are not.
    fn fingerprint(&self, scene_hash: &str, source: &DataSource) -> serde_json::Value {
        let data = match source {
            DataSource::Arrays { train, validation } => Some([
                data::content_fingerprint(train),
                data::content_fingerprint(validation),
            ]),
            DataSource::Generated(_) => None,
        };
        let generated = data.is_none();
        serde_json::json!({
            "seed": self.seed,
            "batch": self.batch,
            // Floats as their exact f32 text: a JSON round trip through f64 must not change them.
            "adam": format!("{:?}", self.adam),
            "architecture": self.architecture(),
            "encoding": self.encoding,
            "schedule": self.schedule,
            "hard_rays": self.hard_rays,
            "train_samples": generated.then_some(self.train_samples),
            "val_samples": generated.then_some(self.val_samples),
            "fixed_set": self.fixed_set || !generated,
            "backend": self.backend,
            "data": data,
            "scene_hash": scene_hash,
        })
    }
}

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
        options.encoding.sphere_radius = sampling.r_min;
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

impl Run<'_> {
    /// Model metadata for the weights of `epoch` (with their validation accuracy),
    /// the rows trained summed over the first `epoch` epochs of `history`. The
    /// wall-clock time stays out of the file (in `metrics.jsonl`), so that a
    /// resumed run writes the same bytes as one never stopped.
    fn metadata(
        &self,
        epoch: u64,
        accuracy: Option<f64>,
        history: &[EpochMetrics],
    ) -> ModelMetadata {
        ModelMetadata {
            architecture: self.options.architecture(),
            encoding: self.options.encoding,
            scene_hash: self.provenance.scene_hash.clone(),
            scene_name: self.provenance.scene_name.clone(),
            normalisation: self.provenance.normalisation,
            sampling: self.provenance.sampling,
            epoch,
            validation_accuracy: accuracy,
            preset: Some(self.options.preset.clone()),
            preset_settings: Some(self.options.preset_settings()),
            training_samples: Some(rows_trained(history, epoch)),
            training_epochs: Some(epoch),
            training_seconds: None,
        }
    }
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
            let network = Network::new(options.architecture(), options.encoding, options.seed)?;
            let adam = Adam::new(options.adam, network.layout.parameters);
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
    crate::support::interrupt::set_progress(None, true);
    trained?;
    if state.history.is_empty() {
        return Err(Error::runtime("no epoch was trained"));
    }
    write_reports(run_dir, &state.history, true, state.best_epoch)?;
    Ok(TrainSummary {
        history: state.history,
        best_epoch: state.best_epoch,
        best_model: run_dir.join("best.safetensors"),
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

/// Epochs `history.len() + 1 ..= options.epochs` on the current pool.
fn run_epochs(run: &Run, state: &mut RunState, throughput: &mut Throughput) -> Result<()> {
    let options = run.options;
    // The fixed sets: validation always, training rows in fixed-set mode.
    let generated_validation;
    let generated_train;
    let (validation, fixed_train): (&Rows, Option<&Rows>) = match run.source {
        DataSource::Arrays { train, validation } => (validation, Some(train)),
        DataSource::Generated(generator) => {
            let val_rows = options.val_samples as usize;
            generated_validation = generator.rows(Domain::Validation, 0, val_rows);
            generated_train = options.fixed_set.then(|| {
                generator.training_rows(
                    0,
                    options.train_samples as usize,
                    options.hard_rays.as_ref(),
                )
            });
            (&generated_validation, generated_train.as_ref())
        }
    };
    // Which validation rows lie in the silhouette band (generated data only).
    let band = match run.source {
        DataSource::Generated(generator) => {
            Some(generator.band_membership(validation, VALIDATION_BAND_ANGLE))
        }
        DataSource::Arrays { .. } => None,
    };
    let epoch_rows = fixed_train.map_or(options.train_samples, |t| t.len() as u64);
    state.total_steps = options.epochs * epoch_rows.div_ceil(options.batch as u64);
    for epoch in state.history.len() as u64 + 1..=options.epochs {
        let note = progress_note(run.run_dir, epoch, options.epochs);
        crate::support::interrupt::set_progress(Some(note), epoch > 1);
        let started = Instant::now();
        let tally = match (fixed_train, run.source) {
            (Some(rows), _) => train_epoch_fixed(state, rows, epoch, options, run.run_dir)?,
            (None, DataSource::Generated(generator)) => {
                train_epoch_generated(state, generator, epoch, epoch_rows, options, run.run_dir)?
            }
            (None, DataSource::Arrays { .. }) => unreachable!("arrays always give a fixed set"),
        };
        let seconds = started.elapsed().as_secs_f64();
        throughput.rows += tally.rows;
        throughput.seconds += seconds;
        let validation = Validation {
            rows: validation,
            band: band.as_deref(),
        };
        finish_epoch(run, state, epoch, &tally, seconds, &validation)?;
    }
    Ok(())
}

/// What the signal handler says while `epoch` runs: the last complete checkpoint.
fn progress_note(run_dir: &Path, epoch: u64, epochs: u64) -> String {
    let kept = if epoch > 1 {
        format!(
            "the last completed epoch, {}, is kept in {}",
            epoch - 1,
            checkpoint::path(run_dir, epoch - 1).display()
        )
    } else {
        "no epoch was completed, nothing was saved".to_string()
    };
    format!("epoch {epoch} of {epochs} was in progress; {kept}")
}

/// The validation rows, and which of them lie in the silhouette band.
struct Validation<'a> {
    rows: &'a Rows,
    band: Option<&'a [bool]>,
}

/// Validate the epoch's weights, record the metrics, write `best.safetensors` if
/// they improved, the checkpoint and the reports.
fn finish_epoch(
    run: &Run,
    state: &mut RunState,
    epoch: u64,
    tally: &EpochTally,
    seconds: f64,
    validation: &Validation,
) -> Result<()> {
    let model = Model::from_network(&state.network, run.metadata(epoch, None, &[]));
    run.options.epoch_hook.call(epoch, &model)?;
    let (val_loss, confusion, band_confusion) =
        validate_with_band(&model, validation.rows, validation.band);
    let per_row = |count: f64| count / tally.rows.max(1) as f64;
    let record = EpochMetrics {
        epoch,
        steps: state.adam.step,
        train_loss: per_row(tally.loss_sum),
        train_accuracy: per_row(tally.correct as f64),
        val_loss,
        val_accuracy: confusion.accuracy(),
        train_occluded_fraction: per_row(tally.occluded as f64),
        val_occluded_fraction: validation.rows.positive_fraction(),
        val_confusion: confusion,
        train_seconds: seconds,
        train_samples_per_s: tally.rows as f64 / seconds.max(1e-9),
        train_rows: tally.rows,
        hard_rows: tally.hard,
        val_band_rows: band_confusion.map_or(0, |c| c.total()),
        val_band_accuracy: band_confusion.map(|c| c.accuracy()),
    };
    if run.options.progress {
        eprintln!(
            "epoch {epoch}/{}: train loss {:.4} acc {:.4} | val loss {:.4} acc {:.4} band {:.4} | {:.0} samples/s",
            run.options.epochs,
            record.train_loss,
            record.train_accuracy,
            record.val_loss,
            record.val_accuracy,
            record.val_band_accuracy.unwrap_or(f64::NAN),
            record.train_samples_per_s
        );
    }
    let improved = state.best_epoch == 0
        || record.val_accuracy > state.history[state.best_epoch as usize - 1].val_accuracy;
    let accuracy = record.val_accuracy;
    state.history.push(record);
    let metadata = run.metadata(epoch, Some(accuracy), &state.history);
    if improved {
        state.best_epoch = epoch;
        let best = run.run_dir.join(BEST_MODEL);
        file::write(&best, &state.network, &metadata, &[], &[])?;
    }
    let checkpoint_record = CheckpointRecord {
        epoch,
        step: state.adam.step,
        adam: state.adam.config,
        best_epoch: state.best_epoch,
        history: state.history.clone(),
        fingerprint: run.fingerprint.clone(),
    };
    let path = checkpoint::path(run.run_dir, epoch);
    checkpoint::save(
        &path,
        &state.network,
        &state.adam,
        &checkpoint_record,
        &metadata,
    )?;
    write_reports(run.run_dir, &state.history, false, state.best_epoch)
}

/// The state saved in the newest checkpoint of `from`, after checking that it
/// was made with the same options, with `best.safetensors` of the run directory
/// restored to that checkpoint's best epoch ([`checkpoint::restore_best_model`]).
fn resume_state(run: &Run, from: &Path) -> Result<RunState> {
    let intact = checkpoint::newest_intact(from)?.ok_or_else(|| {
        Error::in_file(
            from,
            "no checkpoint to resume from (expected checkpoints/epoch-NNN.safetensors)",
        )
    })?;
    // Newer checkpoints that did not load are passed over, and said so.
    for (path, error) in &intact.skipped {
        eprintln!(
            "warning: {error}; passed over {}, resuming from {}",
            path.display(),
            intact.path.display()
        );
    }
    let (latest, loaded) = (intact.path, intact.checkpoint);
    checkpoint::check_fingerprint(&latest, &loaded.record.fingerprint, &run.fingerprint)?;
    let record = &loaded.record;
    let accuracy = (record.history.get(record.best_epoch.max(1) as usize - 1))
        .map(|metrics| metrics.val_accuracy);
    let metadata = run.metadata(record.best_epoch, accuracy, &record.history);
    checkpoint::restore_best_model(from, &run.run_dir.join(BEST_MODEL), record, &metadata)?;
    Ok(RunState {
        network: loaded.network,
        adam: loaded.adam,
        history: loaded.record.history,
        best_epoch: loaded.record.best_epoch,
        total_steps: 0,
    })
}

/// Sums over one epoch's batches.
#[derive(Default)]
struct EpochTally {
    rows: u64,
    loss_sum: f64,
    correct: u64,
    occluded: u64,
    /// Hard rows among the rows.
    hard: u64,
}

#[allow(clippy::too_many_arguments)] // the loop's state, passed explicitly
/// One optimiser step on `x`/`y`, with the divergence check.
fn step(
    state: &mut RunState,
    workspace: &mut Workspace,
    gradients: &mut [f32],
    x: &[f32],
    y: &[u8],
    epoch: u64,
    options: &TrainOptions,
    run_dir: &Path,
    tally: &mut EpochTally,
) -> Result<()> {
    let rows = y.len();
    if rows < 2 {
        return Ok(()); // batch norm cannot use a batch of one (module docs)
    }
    let threads = if rows >= PARALLEL_GEMM_ROWS {
        rayon::current_num_threads()
    } else {
        1
    };
    let mut result = state
        .network
        .train_step(workspace, x, y, gradients, true, threads);
    let step_number = state.adam.step + 1;
    if options.inject_nan_at_step == Some(step_number) {
        result.loss = f64::NAN;
    }
    if !result.loss.is_finite() || !optimiser::gradients_are_finite(gradients) {
        let last_good = if epoch > 1 {
            checkpoint::path(run_dir, epoch - 1).display().to_string()
        } else {
            "none (diverged in the first epoch)".into()
        };
        let step_in_epoch = tally.rows / options.batch as u64 + 1;
        return Err(Error::runtime(format!(
            "training diverged: non-finite loss or gradient at epoch {epoch}, step {step_in_epoch} of the epoch (global step {step_number}); last good checkpoint: {last_good}"
        )));
    }
    // The schedule's rate for this step, then dense Adam and lazy Adam on the grid.
    let rate = options
        .schedule
        .rate(options.adam.learning_rate, step_number, state.total_steps);
    optimiser::step(
        &mut state.adam,
        &mut state.network,
        gradients,
        workspace,
        rate,
        threads > 1,
    );
    tally.rows += rows as u64;
    tally.loss_sum += result.loss * rows as f64;
    tally.correct += result.correct as u64;
    tally.occluded += data::count_positive(y) as u64;
    Ok(())
}

fn progress_bar(options: &TrainOptions, epoch: u64, rows: u64) -> indicatif::ProgressBar {
    let label = format!("epoch {epoch}/{}", options.epochs);
    crate::support::progress::bar(&label, "rows", rows, options.progress)
}

/// An epoch of fresh rows `(e−1)·N … e·N − 1`, generated on a producer thread.
fn train_epoch_generated(
    state: &mut RunState,
    generator: &Generator,
    epoch: u64,
    rows: u64,
    options: &TrainOptions,
    run_dir: &Path,
) -> Result<EpochTally> {
    let chunk = CHUNK_ROWS.div_ceil(options.batch) * options.batch;
    let first_row = (epoch - 1) * rows;
    let bar = progress_bar(options, epoch, rows);
    let mut tally = EpochTally::default();
    let mut workspace = Workspace::default();
    let mut gradients = vec![0.0f32; state.network.layout.parameters];
    let pool_threads = rayon::current_num_threads();
    let result = std::thread::scope(|scope| -> Result<()> {
        let (sender, receiver) = std::sync::mpsc::sync_channel::<Rows>(2);
        let pool = crate::support::threads::pool(pool_threads)?;
        let hard_rays = options.hard_rays.as_ref();
        scope.spawn(move || {
            let mut offset = 0u64;
            while offset < rows {
                let count = (rows - offset).min(chunk as u64) as usize;
                let rows =
                    pool.install(|| generator.training_rows(first_row + offset, count, hard_rays));
                if sender.send(rows).is_err() {
                    return; // the trainer stopped (error): stop generating
                }
                offset += count as u64;
            }
        });
        for rows in receiver {
            for (x, y) in rows
                .x
                .chunks(options.batch * Ray::ROW)
                .zip(rows.y.chunks(options.batch))
            {
                step(
                    state,
                    &mut workspace,
                    &mut gradients,
                    x,
                    y,
                    epoch,
                    options,
                    run_dir,
                    &mut tally,
                )?;
            }
            bar.inc(rows.len() as u64);
        }
        Ok(())
    });
    bar.finish_and_clear();
    tally.hard = data::count_hard_rows(first_row, rows, options.hard_rays.as_ref());
    result.map(|_| tally)
}

/// An epoch over a fixed set in the order of `permutation(seed, epoch)`.
fn train_epoch_fixed(
    state: &mut RunState,
    rows: &Rows,
    epoch: u64,
    options: &TrainOptions,
    run_dir: &Path,
) -> Result<EpochTally> {
    let order = data::permutation(rows.len(), options.seed, epoch);
    let bar = progress_bar(options, epoch, rows.len() as u64);
    let mut tally = EpochTally::default();
    let mut workspace = Workspace::default();
    let mut gradients = vec![0.0f32; state.network.layout.parameters];
    let (mut x, mut y) = (
        Vec::with_capacity(options.batch * Ray::ROW),
        Vec::with_capacity(options.batch),
    );
    for (index, batch) in order.chunks(options.batch).enumerate() {
        x.clear();
        y.clear();
        for &row in batch {
            let row = row as usize;
            x.extend_from_slice(&rows.x[row * Ray::ROW..(row + 1) * Ray::ROW]);
            y.push(rows.y[row]);
        }
        step(
            state,
            &mut workspace,
            &mut gradients,
            &x,
            &y,
            epoch,
            options,
            run_dir,
            &mut tally,
        )?;
        if index % 64 == 0 {
            bar.set_position(tally.rows);
        }
    }
    bar.finish_and_clear();
    Ok(tally)
}

/// Mean loss and confusion of `model` on `rows`, in parallel, summed in a fixed order.
pub fn validate(model: &Model, rows: &Rows) -> (f64, Confusion) {
    let (loss, confusion, _) = validate_with_band(model, rows, None);
    (loss, confusion)
}

/// [`validate`], and the confusion over the rows flagged in `band` when given.
pub fn validate_with_band(
    model: &Model,
    rows: &Rows,
    band: Option<&[bool]>,
) -> (f64, Confusion, Option<Confusion>) {
    let no_flags = vec![false; VALIDATION_TASK_ROWS];
    let flags = |task: usize, len: usize| -> &[bool] {
        band.map_or(&no_flags[..len], |b| {
            &b[task * VALIDATION_TASK_ROWS..task * VALIDATION_TASK_ROWS + len]
        })
    };
    let parts: Vec<(f64, Confusion, Confusion)> = rows
        .x
        .par_chunks(VALIDATION_TASK_ROWS * Ray::ROW)
        .zip(rows.y.par_chunks(VALIDATION_TASK_ROWS))
        .enumerate()
        .map(|(task, (x, y))| {
            let mut logits = vec![0.0f32; y.len()];
            model.logits_batch(x, &mut logits);
            let (mut confusion, mut in_band) = (Confusion::default(), Confusion::default());
            let mut loss = 0.0f64;
            for ((&z, &label), &flag) in logits.iter().zip(y).zip(flags(task, y.len())) {
                loss += binary_cross_entropy(z, label as f32) as f64;
                confusion.add(label == 1, z > 0.0);
                if flag {
                    in_band.add(label == 1, z > 0.0);
                }
            }
            (loss, confusion, in_band)
        })
        .collect();
    let (loss, confusion, in_band) = parts.into_iter().fold(
        (0.0, Confusion::default(), Confusion::default()),
        |(l, c, b), (pl, pc, pb)| (l + pl, c.merged(pc), b.merged(pb)),
    );
    (
        loss / rows.len().max(1) as f64,
        confusion,
        band.map(|_| in_band),
    )
}

/// `metrics.jsonl` and the curves every epoch; the confusion matrix at the end.
fn write_reports(
    run_dir: &Path,
    history: &[EpochMetrics],
    finished: bool,
    best_epoch: u64,
) -> Result<()> {
    let jsonl = metrics::to_jsonl(history);
    let path = run_dir.join("metrics.jsonl");
    crate::support::output::write_atomically(&path, |file| {
        use std::io::Write;
        file.write_all(jsonl.as_bytes())
            .map_err(|e| Error::runtime(format!("{}: {e}", path.display())))
    })?;
    plots::training_curves(&run_dir.join("training_curves.png"), history)?;
    if finished && best_epoch > 0 {
        let best = &history[best_epoch as usize - 1];
        let confusion = best.val_confusion;
        let json = serde_json::json!({
            "epoch": best_epoch,
            "counts": confusion,
            "normalised": confusion.normalised(),
            "rows": ["true escapes (y = 0)", "true occluded (y = 1)"],
            "columns": ["predicted escapes", "predicted occluded"],
            "accuracy": confusion.accuracy(),
        });
        let path = run_dir.join("confusion_matrix.json");
        crate::support::output::write_atomically(&path, |file| {
            use std::io::Write;
            file.write_all(
                serde_json::to_string_pretty(&json)
                    .unwrap_or_default()
                    .as_bytes(),
            )
            .map_err(|e| Error::runtime(format!("{}: {e}", path.display())))
        })?;
        plots::confusion_matrix(
            &run_dir.join("confusion_matrix.png"),
            &confusion,
            &format!("best model (epoch {best_epoch}), validation, row-normalised"),
        )?;
    }
    Ok(())
}
