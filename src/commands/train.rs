//! `rayvis train SCENE -o RUN_DIR`: train the thesis's visibility classifier.
//!
//! Thin: parses flags into [`crate::train::TrainOptions`] and calls
//! [`crate::train::train`]. Defaults are the thesis's (Table 4.1, §4.2).

use super::common::{print_json, SceneArgs};
use crate::eval::learning::LearningStrip;
use crate::nn::adam::AdamConfig;
use crate::nn::encoding::Encoding;
use crate::train::{self, DataFiles, TrainOptions};
use crate::{Error, Result};
use std::path::PathBuf;

/// Arguments of `rayvis train`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (.toml).
    pub scene: PathBuf,
    /// Everything else (boxed: keeps the CLI's command enum small).
    #[command(flatten)]
    pub flags: Box<Flags>,
}

/// The options of `rayvis train`.
#[derive(Debug, clap::Args)]
pub struct Flags {
    /// Run directory (checkpoints, best.safetensors, metrics.jsonl, plots). Defaults to --resume's.
    #[arg(short = 'o', long = "output", value_name = "RUN_DIR")]
    pub output: Option<PathBuf>,
    /// Epochs.
    #[arg(long, default_value_t = 30)]
    pub epochs: u64,
    /// Training samples per epoch.
    #[arg(long = "train-samples", default_value_t = 8_000_000)]
    pub train_samples: u64,
    /// Validation samples (one fixed set).
    #[arg(long = "val-samples", default_value_t = 2_000_000)]
    pub val_samples: u64,
    /// Rows per batch (≥ 2).
    #[arg(long, default_value_t = 128)]
    pub batch: usize,
    /// Adam learning rate η.
    #[arg(long = "lr", default_value_t = 1e-3)]
    pub learning_rate: f32,
    /// Hidden layer widths, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "128,128")]
    pub hidden: Vec<usize>,
    /// Leave out batch normalisation.
    #[arg(long = "no-batch-norm")]
    pub no_batch_norm: bool,
    /// Input encoding.
    #[arg(long, value_enum, default_value_t = Encoding::Raw)]
    pub encoding: Encoding,
    /// Seed of every random stream.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Ground-truth back end for the labels.
    #[arg(long, value_enum, default_value_t = crate::accel::Backend::ground_truth())]
    pub backend: crate::accel::Backend,
    /// Continue the run in RUN_DIR from its newest checkpoint.
    #[arg(long, value_name = "RUN_DIR")]
    pub resume: Option<PathBuf>,
    /// Train on one fixed set (shuffled each epoch) instead of fresh samples every epoch.
    #[arg(long = "fixed-set")]
    pub fixed_set: bool,
    /// Train on this `rayvis sample` file instead of generating (needs --val).
    #[arg(long, value_name = "TRAIN.npz", requires = "val")]
    pub data: Option<PathBuf>,
    /// Validation file for --data.
    #[arg(long, value_name = "VAL.npz", requires = "data")]
    pub val: Option<PathBuf>,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run `rayvis train`.
pub fn run(args: &Args) -> Result<()> {
    let scene_path = &args.scene;
    let args = &*args.flags;
    let run_dir = args
        .output
        .clone()
        .or_else(|| args.resume.clone())
        .ok_or_else(|| {
            Error::input("give the run directory with -o RUN_DIR (or --resume RUN_DIR)")
        })?;
    if run_dir.exists() && !run_dir.is_dir() {
        return Err(Error::in_file(&run_dir, "run directory is a file"));
    }
    if args.resume.is_none() && super::super::train::checkpoint::latest(&run_dir)?.is_some() {
        return Err(Error::in_file(
            &run_dir,
            "already holds checkpoints: pass --resume to continue it, or choose another -o",
        ));
    }
    let restart = crate::support::interrupt::shell_line(&std::env::args().collect::<Vec<_>>());
    crate::support::interrupt::set_resume_hint(
        resume_command(&run_dir, args.resume.is_some()),
        restart,
    );
    let mut options = TrainOptions {
        epochs: args.epochs,
        train_samples: args.train_samples,
        val_samples: args.val_samples,
        batch: args.batch,
        adam: AdamConfig {
            learning_rate: args.learning_rate,
            ..AdamConfig::default()
        },
        hidden: args.hidden.clone(),
        batch_norm: !args.no_batch_norm,
        encoding: args.encoding,
        seed: args.seed,
        threads: args.threads,
        fixed_set: args.fixed_set,
        backend: args.backend,
        data: match (&args.data, &args.val) {
            (Some(train), Some(validation)) => Some(DataFiles {
                train: train.clone(),
                validation: validation.clone(),
            }),
            _ => None,
        },
        resume: args.resume.clone(),
        progress: true,
        epoch_hook: Default::default(),
        inject_nan_at_step: None,
    };
    options.validate()?;
    let scene = args.scene_args.load(scene_path)?;
    // The learning-process strip (the model's ground shadows every few epochs).
    let strip = LearningStrip::with_ground_truth(&scene, options.epochs, &run_dir)?;
    options.epoch_hook = std::sync::Arc::new(strip).hook();
    let summary = train::train(&scene, &options, &run_dir)?;
    if args.json {
        print_json(&summary.to_json());
    } else {
        let best = &summary.history[summary.best_epoch as usize - 1];
        println!(
            "best epoch {} (validation accuracy {:.4}); model {}; {:.0} training samples/s",
            summary.best_epoch,
            best.val_accuracy,
            summary.best_model.display(),
            summary.train_samples_per_s
        );
    }
    Ok(())
}

/// This process's command line, with `--resume RUN_DIR` added when it has none:
/// the command that continues this run after a stop.
fn resume_command(run_dir: &std::path::Path, resuming: bool) -> String {
    let mut arguments: Vec<String> = std::env::args().collect();
    if !resuming {
        arguments.extend(["--resume".to_string(), run_dir.display().to_string()]);
    }
    crate::support::interrupt::shell_line(&arguments)
}
