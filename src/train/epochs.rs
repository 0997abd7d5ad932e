//! The epoch loop: fresh or fixed rows in batches, one optimiser step per batch
//! with the divergence check, then the epoch's evaluation, best model, checkpoint
//! and reports; and resuming from a checkpoint.

use super::checkpoint::{self, CheckpointRecord};
use super::data::{self, Generator, Rows};
use super::evaluate::evaluate_with_band;
use super::metrics::EpochMetrics;
use super::reports::write_reports;
use super::{
    rows_trained, DataSource, Run, RunState, Throughput, TrainOptions, BEST_MODEL,
    VALIDATION_BAND_ANGLE,
};
use crate::geometry::Ray;
use crate::nn::file::{self, ModelMetadata};
use crate::nn::model::Model;
use crate::nn::optimiser;
use crate::nn::train_step::Workspace;
use crate::sampling::rng::Domain;
use crate::{Error, Result};
use std::path::Path;
use std::time::Instant;

/// Rows per generated chunk sent to the trainer (rounded to whole batches).
const CHUNK_ROWS: usize = 65_536;
/// Batches at least this large run their row blocks on the pool.
const PARALLEL_GEMM_ROWS: usize = 512;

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
            encoding: self.options.preset.encoding,
            scene_hash: self.provenance.scene_hash.clone(),
            scene_name: self.provenance.scene_name.clone(),
            normalisation: self.provenance.normalisation,
            sampling: self.provenance.sampling,
            epoch,
            validation_accuracy: accuracy,
            preset: Some(self.options.preset.name.clone()),
            preset_settings: Some(self.options.preset.clone()),
            training_samples: Some(rows_trained(history, epoch)),
            training_epochs: Some(epoch),
            training_seconds: None,
            training_seed: Some(self.options.seed),
            exact_calibration: None,
        }
    }
}

/// Epochs `history.len() + 1 ..= options.preset.epochs` on the current pool.
pub(super) fn run_epochs(
    run: &Run,
    state: &mut RunState,
    throughput: &mut Throughput,
) -> Result<()> {
    let options = run.options;
    // The fixed sets: validation always, training rows in fixed-set mode.
    let generated_validation;
    let generated_train;
    let (validation, fixed_train): (&Rows, Option<&Rows>) = match run.source {
        DataSource::Arrays { train, validation } => (validation, Some(train)),
        DataSource::Generated(generator) => {
            let val_rows = options.preset.val_samples as usize;
            generated_validation = generator.rows(Domain::Validation, 0, val_rows);
            generated_train = options.fixed_set.then(|| {
                generator.training_rows(
                    0,
                    options.preset.train_samples as usize,
                    options.preset.hard_rays.as_ref(),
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
    let epoch_rows = fixed_train.map_or(options.preset.train_samples, |t| t.len() as u64);
    state.total_steps = options.preset.epochs * epoch_rows.div_ceil(options.preset.batch as u64);
    for epoch in state.history.len() as u64 + 1..=options.preset.epochs {
        let note = progress_note(run.run_dir, epoch, options.preset.epochs);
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

/// What the signal handler says once every epoch of the run is done and the
/// final reports are being written: the last checkpoint, which a resume finishes
/// from.
pub(super) fn finished_note(run_dir: &Path, epochs: u64) -> String {
    format!(
        "all {epochs} epochs were completed; the last completed epoch, {epochs}, is kept in {}; \
         the final reports were being written",
        checkpoint::path(run_dir, epochs).display()
    )
}

/// The validation rows, and which of them lie in the silhouette band.
struct Validation<'a> {
    rows: &'a Rows,
    band: Option<&'a [bool]>,
}

/// Evaluate the epoch's weights on the validation rows, record the metrics,
/// write `best.safetensors` if they improved, the checkpoint and the reports.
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
        evaluate_with_band(&model, validation.rows, validation.band);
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
            run.options.preset.epochs,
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
pub(super) fn resume_state(run: &Run, from: &Path) -> Result<RunState> {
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
        let step_in_epoch = tally.rows / options.preset.batch as u64 + 1;
        return Err(Error::runtime(format!(
            "training diverged: non-finite loss or gradient at epoch {epoch}, step {step_in_epoch} of the epoch (global step {step_number}); last good checkpoint: {last_good}"
        )));
    }
    // The schedule's rate for this step, then dense Adam and lazy Adam on the grid.
    let rate = options.preset.schedule.rate(
        options.preset.adam.learning_rate,
        step_number,
        state.total_steps,
    );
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
    let label = format!("epoch {epoch}/{}", options.preset.epochs);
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
    let chunk = CHUNK_ROWS.div_ceil(options.preset.batch) * options.preset.batch;
    let first_row = (epoch - 1) * rows;
    let bar = progress_bar(options, epoch, rows);
    let mut tally = EpochTally::default();
    let mut workspace = Workspace::default();
    let mut gradients = vec![0.0f32; state.network.layout.parameters];
    let pool_threads = rayon::current_num_threads();
    let result = std::thread::scope(|scope| -> Result<()> {
        let (sender, receiver) = std::sync::mpsc::sync_channel::<Rows>(2);
        let pool = crate::support::threads::pool(pool_threads)?;
        let hard_rays = options.preset.hard_rays.as_ref();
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
                .chunks(options.preset.batch * Ray::ROW)
                .zip(rows.y.chunks(options.preset.batch))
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
    tally.hard = data::count_hard_rows(first_row, rows, options.preset.hard_rays.as_ref());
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
        Vec::with_capacity(options.preset.batch * Ray::ROW),
        Vec::with_capacity(options.preset.batch),
    );
    for (index, batch) in order.chunks(options.preset.batch).enumerate() {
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
