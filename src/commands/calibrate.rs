//! `rayvis calibrate MODEL --scene SCENE`: fit the exact mode's thresholds
//! ([`crate::train::calibrate`]) on fresh Algorithm-1 rays labelled by the
//! scene's ground truth, and store them in the model file.
//!
//! The model file is the one output, rewritten in place (atomically): its
//! weights and other metadata stay as they were, the key `exact_calibration` is
//! added. A model that already holds a calibration made otherwise (other scene,
//! seed or ray counts) keeps it unless `--force`; the same calibration again
//! leaves the file as it is. Bad input (exit 2, before any work): a missing file
//! or one that is not a model, a model trained on another scene unless
//! `--force`, zero rays.

use super::common::{model_file, print_json, SceneArgs};
use crate::accel::{build_backend, Backend};
use crate::eval::model_info::load_model;
use crate::nn::calibration::ExactCalibration;
use crate::nn::model::Model;
use crate::support::threads::with_threads;
use crate::train::calibrate::{calibrate, store_calibration, CalibrationSettings};
use crate::visibility::neural::sigmoid;
use crate::{Error, Result};
use std::path::PathBuf;

/// Arguments of `rayvis calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The model file, or a training run folder (its best.safetensors).
    pub model: PathBuf,
    /// The scene whose ray tracer labels the calibration rays (.toml).
    #[arg(long)]
    pub scene: PathBuf,
    /// Calibration rays.
    #[arg(long, default_value_t = CalibrationSettings::default().rays)]
    pub rays: u64,
    /// Held-out rays that check the thresholds.
    #[arg(long, default_value_t = CalibrationSettings::default().held_out_rays)]
    pub held_out_rays: u64,
    /// Seed of the calibration streams.
    #[arg(long, default_value_t = CalibrationSettings::default().seed)]
    pub seed: u64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Calibrate a model trained on another scene, or replace a calibration made
    /// otherwise.
    #[arg(long)]
    pub force: bool,
    /// Print the calibration as one JSON object on the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run `rayvis calibrate`.
pub fn run(args: &Args) -> Result<()> {
    let path = model_file(&args.model)?;
    if args.rays == 0 {
        return Err(Error::input(
            "--rays: the calibration needs at least one ray",
        ));
    }
    let scene = args.scene_args.load(&args.scene)?;
    let model = load_model(&path, &scene, args.force, &|m| eprintln!("{m}"))?;
    let settings = CalibrationSettings {
        rays: args.rays,
        held_out_rays: args.held_out_rays,
        seed: args.seed,
    };
    let existing = Model::load(&path)?.metadata().exact_calibration.clone();
    if let Some(existing) = &existing {
        let same_run = existing.scene_hash == scene.content_hash
            && existing.seed == settings.seed
            && existing.calibration_rays == settings.rays
            && existing.held_out_rays == settings.held_out_rays;
        if !same_run && !args.force {
            return Err(Error::in_file(
                &path,
                "already holds an exact-mode calibration made with other settings or on \
                 another scene; pass --force to replace it",
            ));
        }
    }
    let started = std::time::Instant::now();
    let calibration = with_threads(args.threads, || -> Result<ExactCalibration> {
        let truth = build_backend(Backend::ground_truth(), &scene.geometry)?;
        calibrate(&scene, model.classifier.as_ref(), truth.as_ref(), &settings)
    })??;
    if existing.as_ref() != Some(&calibration) {
        store_calibration(&path, &calibration)?;
    }
    describe(&calibration, started.elapsed().as_secs_f64());
    eprintln!("calibration stored in {}", path.display());
    if args.json {
        print_json(&serde_json::to_value(&calibration).unwrap_or_default());
    }
    Ok(())
}

/// The calibration in words, on stderr.
fn describe(calibration: &ExactCalibration, seconds: f64) {
    let t = calibration.thresholds;
    eprintln!(
        "exact mode: visible where the logit ≤ {:.4} (σ ≤ {:.3e}), occluded where ≥ {:.4} \
         (σ ≥ 1 − {:.3e}), traced between",
        t.visible_at_most,
        sigmoid(t.visible_at_most),
        t.occluded_at_least,
        sigmoid(-t.occluded_at_least)
    );
    eprintln!(
        "  {} calibration rays: 0 errors by construction, {:.2} % traced; {} held-out rays: {} \
         errors, {:.2} % traced ({seconds:.1} s)",
        calibration.calibration_rays,
        100.0 * calibration.calibration_traced_fraction,
        calibration.held_out_rays,
        calibration.held_out_errors,
        100.0 * calibration.held_out_traced_fraction
    );
}
