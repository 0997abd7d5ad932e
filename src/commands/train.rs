//! `rayvis train SCENE -o RUN_DIR`: train a visibility classifier.
//!
//! Thin: starts from the `--preset` record ([`crate::nn::preset`]; the default is
//! [`PresetName::DEFAULT`], `--preset thesis` is Table 4.1 of the thesis), applies
//! the `--set` overrides and then the explicit flags, and calls
//! [`crate::train::train`].

use super::common::{print_json, SceneArgs};
use crate::eval::learning::LearningStrip;
use crate::nn::encoding::Encoding;
use crate::nn::preset::{Preset, PresetName};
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
    /// Training preset: every setting below comes from it unless given.
    #[arg(long, value_enum, default_value_t = PresetName::DEFAULT)]
    pub preset: PresetName,
    /// Override one field of the preset record, as PATH=JSON (repeatable), e.g.
    /// `--set encoding.grid.points=6` or `--set schedule='{"kind":"constant"}'`.
    #[arg(long = "set", value_name = "PATH=JSON")]
    pub set: Vec<String>,
    /// Epochs [preset].
    #[arg(long)]
    pub epochs: Option<u64>,
    /// Training samples per epoch [preset].
    #[arg(long = "train-samples")]
    pub train_samples: Option<u64>,
    /// Validation samples (one fixed set) [preset].
    #[arg(long = "val-samples")]
    pub val_samples: Option<u64>,
    /// Rows per batch (≥ 2) [preset].
    #[arg(long)]
    pub batch: Option<usize>,
    /// Adam's base learning rate η [preset].
    #[arg(long = "lr")]
    pub learning_rate: Option<f32>,
    /// Hidden layer widths, comma-separated [preset].
    #[arg(long, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// Leave out batch normalisation.
    #[arg(long = "no-batch-norm")]
    pub no_batch_norm: bool,
    /// The encoding's base parameterisation [preset].
    #[arg(long, value_enum)]
    pub encoding: Option<Encoding>,
    /// Fraction of training rows drawn near silhouettes, 0 for none [preset].
    #[arg(long = "hard-rays", value_name = "FRACTION")]
    pub hard_rays: Option<f32>,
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
    /// Start the run again in a RUN_DIR that holds an earlier run's files (its
    /// checkpoints are removed, its other files replaced as they are rewritten),
    /// and train on --data/--val sampled for another scene.
    #[arg(long)]
    pub force: bool,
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
    crate::support::clobber::set_force(args.force);
    // Starting again replaces what the stopped run wrote: that takes --force.
    let mut restart: Vec<String> = std::env::args().collect();
    if !args.force {
        restart.push("--force".into());
    }
    let restart = crate::support::interrupt::shell_line(&restart);
    crate::support::interrupt::set_resume_hint(
        resume_command(&run_dir, args.resume.is_some()),
        restart,
    );
    let preset = preset_with_overrides(args)?;
    let mut options = TrainOptions {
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
        ..TrainOptions::from_preset(&preset)
    };
    options.validate()?;
    let scene = args.scene_args.load(scene_path)?;
    // --data/--val must have been sampled for this scene (their metadata says).
    for path in args.data.iter().chain(&args.val) {
        let checked = crate::train::data::check_dataset_scene(
            path,
            &scene.name,
            &scene.content_hash,
            args.force,
        )?;
        if let Some(warning) = checked {
            eprintln!("{warning}");
        }
    }
    // The learning-process strip (the model's ground shadows every few epochs).
    let strip = LearningStrip::with_ground_truth(&scene, options.preset.epochs, &run_dir)?;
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

/// The `--preset` record with the `--set` overrides, then the explicit flags.
fn preset_with_overrides(args: &Flags) -> Result<Preset> {
    let mut preset = Preset::builtin(args.preset);
    if !args.set.is_empty() {
        preset = apply_settings(&preset, &args.set)?;
    }
    let apply = |value: &mut u64, flag: Option<u64>| *value = flag.unwrap_or(*value);
    apply(&mut preset.epochs, args.epochs);
    apply(&mut preset.train_samples, args.train_samples);
    apply(&mut preset.val_samples, args.val_samples);
    preset.batch = args.batch.unwrap_or(preset.batch);
    preset.adam.learning_rate = args.learning_rate.unwrap_or(preset.adam.learning_rate);
    if let Some(hidden) = &args.hidden {
        preset.hidden = hidden.clone();
    }
    if args.no_batch_norm {
        preset.batch_norm = false;
    }
    if let Some(base) = args.encoding {
        preset.encoding.base = base;
    }
    match args.hard_rays {
        Some(fraction) if fraction > 0.0 => {
            let band_angle = preset.hard_rays.map_or(0.01, |h| h.band_angle);
            preset.hard_rays = Some(crate::sampling::hard_rays::HardRays {
                fraction,
                band_angle,
            });
        }
        Some(_) => preset.hard_rays = None,
        None => {}
    }
    Ok(preset)
}

/// `preset` with each `PATH=JSON` of `settings` assigned into its JSON form
/// (`PATH` dot-separated field names), read back as a preset record: an unknown
/// field or a value of the wrong type is an input error naming the setting.
fn apply_settings(preset: &Preset, settings: &[String]) -> Result<Preset> {
    let mut record = serde_json::to_value(preset)
        .map_err(|e| Error::runtime(format!("cannot encode the preset: {e}")))?;
    for setting in settings {
        let bad = |why: String| Error::input(format!("--set {setting}: {why}"));
        let (path, text) = setting
            .split_once('=')
            .ok_or_else(|| bad("expected PATH=JSON".into()))?;
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| bad(format!("the value is not JSON ({e})")))?;
        let mut slot = &mut record;
        for field in path.split('.') {
            let object = slot
                .as_object_mut()
                .ok_or_else(|| bad(format!("`{field}` is inside a value that has no fields")))?;
            slot = object
                .get_mut(field)
                .ok_or_else(|| bad(format!("the preset has no field `{field}`")))?;
        }
        *slot = value;
        serde_json::from_value::<Preset>(record.clone()).map_err(|e| bad(e.to_string()))?;
    }
    serde_json::from_value(record).map_err(|e| Error::input(format!("--set: {e}")))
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
