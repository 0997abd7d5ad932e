//! `rayvis demo` as a library call: sample → short training run → evaluation →
//! report, for the Stanford bunny, sized for a few minutes on 2 cores.
//!
//! Steps (each announced through `say`): (1) write a small Algorithm-1 dataset
//! (`sample.npz`, labels from the ground truth) to show the sampler; (2) train a
//! preset's network (the default preset unless told) for a few epochs on fresh
//! labelled data per epoch (the trainer samples in-process; the dataset of step 1
//! is not needed for it); (3) evaluate the best model against the ground truth
//! (and the BVH, when that is Embree) with the full set of measurements;
//! (4) print where the report is. Everything goes into `dir`.

use super::evaluate::evaluate;
use super::learning::LearningStrip;
use super::model_info::load_model;
use super::settings::{Backends, EvalSettings};
use crate::accel::Backend;
use crate::dataset::job::{run_sample_job, SampleJob};
use crate::dataset::write::Shard;
use crate::nn::preset::{Preset, PresetName};
use crate::scene::Scene;
use crate::train::{train, TrainOptions, TrainSummary};
use crate::Result;
use serde_json::{json, Value};
use std::path::Path;
use std::sync::Arc;

/// How much work the demo does.
#[derive(Clone, Debug)]
pub struct DemoOptions {
    /// Rows of the example dataset.
    pub sample_rows: u64,
    /// Training epochs.
    pub epochs: u64,
    /// Fresh training samples per epoch.
    pub train_samples: u64,
    /// Validation samples.
    pub val_samples: u64,
    /// The training preset (its network, encoding, optimiser and batch; the
    /// demo's own epochs and sample counts replace the preset's budget).
    pub preset: PresetName,
    /// Seed of everything.
    pub seed: u64,
    /// Evaluation settings.
    pub eval: EvalSettings,
}

impl Default for DemoOptions {
    fn default() -> Self {
        let mut eval = EvalSettings::standard();
        eval.per_ray_count = 100_000;
        DemoOptions {
            sample_rows: 100_000,
            epochs: 4,
            train_samples: 2_000_000,
            val_samples: 200_000,
            preset: PresetName::DEFAULT,
            seed: 1,
            eval,
        }
    }
}

/// Run the demo on `scene` into `dir` (created); returns the demo's JSON record
/// (`training`, `evaluation`, `report`).
pub fn run_demo(
    scene: &Scene,
    options: &DemoOptions,
    dir: &Path,
    say: &dyn Fn(&str),
) -> Result<Value> {
    std::fs::create_dir_all(dir)
        .map_err(|e| crate::Error::in_file(dir, format!("cannot create the folder: {e}")))?;
    sample_step(scene, options, dir, say)?;
    let training = train_step(scene, options, dir, say)?;
    say("step 3/4 — evaluating the learned shadows against Embree (light sweep, box projection, IoU by distance, per-ray accuracy, timing)");
    let model = load_model(&training.best_model, scene, false, &|m| say(m))?;
    let backends = Backends::standard(&scene.geometry)?;
    let report_dir = dir.join("report");
    std::fs::create_dir_all(&report_dir).map_err(|e| {
        crate::Error::in_file(&report_dir, format!("cannot create the folder: {e}"))
    })?;
    let summary = evaluate(
        scene,
        &model,
        &backends,
        &options.eval,
        &report_dir,
        &|stage| say(&format!("        {stage}")),
    )?;
    say(&format!("step 4/4 — report written: {}", summary.report));
    Ok(json!({
        "training": training.to_json(),
        "evaluation": summary.to_json(),
        "report": summary.report,
    }))
}

/// Step 1: a small Algorithm-1 dataset, `dir/sample.npz`, labelled by Embree.
fn sample_step(scene: &Scene, options: &DemoOptions, dir: &Path, say: &dyn Fn(&str)) -> Result<()> {
    say(&format!(
        "step 1/4 — sampling {} Algorithm-1 rays around {} (Embree labels) → {}",
        options.sample_rows,
        scene.name,
        dir.join("sample.npz").display()
    ));
    let sample = run_sample_job(
        &SampleJob {
            scene_name: scene.name.clone(),
            scene_hash: scene.content_hash.clone(),
            params: scene.sampling,
            total_samples: options.sample_rows,
            seed: options.seed,
            shard: Shard::WHOLE,
            backend: Backend::ground_truth(),
            measure_raw: false,
            out: dir.join("sample.npz"),
        },
        &scene.geometry,
        &|_| {},
    )?;
    say(&format!(
        "        {} rays at {:.0} rays/s",
        sample.samples, sample.samples_per_s
    ));
    Ok(())
}

/// Step 2: the preset's network trained on fresh samples per epoch into `dir/run`.
fn train_step(
    scene: &Scene,
    options: &DemoOptions,
    dir: &Path,
    say: &dyn Fn(&str),
) -> Result<TrainSummary> {
    say(&format!(
        "step 2/4 — training preset `{}` ({}) for {} epochs of {} fresh samples → {}",
        options.preset.as_str(),
        options.preset.description(),
        options.epochs,
        options.train_samples,
        dir.join("run").display()
    ));
    let run_dir = dir.join("run");
    let strip = Arc::new(LearningStrip::with_ground_truth(
        scene,
        options.epochs,
        &run_dir,
    )?);
    let training = train(
        scene,
        &TrainOptions {
            seed: options.seed,
            progress: true,
            epoch_hook: strip.hook(),
            ..TrainOptions::from_preset(&Preset {
                epochs: options.epochs,
                train_samples: options.train_samples,
                val_samples: options.val_samples,
                ..Preset::builtin(options.preset)
            })
        },
        &run_dir,
    )?;
    let best = training
        .history
        .iter()
        .map(|m| m.val_accuracy)
        .fold(f64::NAN, f64::max);
    say(&format!(
        "        best validation accuracy {best:.4} (epoch {}), {:.0} training samples/s",
        training.best_epoch, training.train_samples_per_s
    ));
    Ok(training)
}
