//! `rayvis frontier --scene SCENE… --model M… -o DIR`: every model on the scene it
//! was trained for, against Embree, the BVH and its own hybrid, on one set of
//! axes (accuracy against ns per query). The work is
//! [`crate::eval::frontier::run_frontier`]; each model also gets its full
//! evaluation report under `DIR/<scene>/<label>/`.
//!
//! A `--model` may be a model file or a training run folder (its
//! `best.safetensors`). Each model goes to the `--scene` whose content hash its
//! file records. Bad input (exit 2, before any work): a model that is missing or
//! not a model, a model trained on none of the scenes given, τ outside [0, 0.5],
//! an output path that is a file, an output folder that holds files unless
//! `--force`.

use super::common::{model_file, print_json};
use super::eval_args::EvalArgs;
use crate::eval::frontier::{match_scenes, run_frontier, FrontierModel};
use crate::eval::model_info::load_model;
use crate::eval::seeds::seed_groups;
use crate::nn::model::Model;
use crate::scene::{Scene, SceneOverrides};
use crate::support::threads::with_threads;
use crate::{Error, Result};
use std::path::PathBuf;

/// Arguments of `rayvis frontier`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenes the models were trained on (.toml), repeated.
    #[arg(long = "scene", value_name = "SCENE", required = true)]
    pub scenes: Vec<PathBuf>,
    /// Trained models (.safetensors) or run folders (their best.safetensors), repeated.
    #[arg(long = "model", value_name = "M", required = true)]
    pub models: Vec<PathBuf>,
    /// Output folder (created if missing).
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// What to measure.
    #[command(flatten)]
    pub eval: EvalArgs,
    /// Worker threads (0 = all cores); ns per query is measured on these.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Write into an output folder that holds files, replacing them.
    #[arg(long)]
    pub force: bool,
    /// Print one JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Every configuration (scene, preset, record as run) must be given with N
    /// models of distinct training seeds; each point is also reported as its mean
    /// and range over them (frontier_seeds.csv, the page's "Over training seeds").
    #[arg(long, value_name = "N")]
    pub seeds: Option<usize>,
}

/// Run `rayvis frontier`.
pub fn run(args: &Args) -> Result<()> {
    let settings = args.eval.settings()?;
    crate::support::clobber::set_force(args.force);
    if args.output.exists() && !args.output.is_dir() {
        return Err(Error::in_file(
            &args.output,
            "-o: exists and is not a folder",
        ));
    }
    let scenes: Vec<Scene> = args
        .scenes
        .iter()
        .map(|path| Scene::load(path, &SceneOverrides::default()))
        .collect::<Result<_>>()?;
    // Each model's scene, by the content hash its file records.
    let files: Vec<PathBuf> = args
        .models
        .iter()
        .map(|p| model_file(p))
        .collect::<Result<_>>()?;
    let hashes: Vec<(PathBuf, String)> = files
        .iter()
        .map(|file| {
            Ok((
                file.clone(),
                Model::load(file)?.metadata().scene_hash.clone(),
            ))
        })
        .collect::<Result<_>>()?;
    let matched = match_scenes(&scenes, &hashes)?;
    let models: Vec<FrontierModel> = files
        .iter()
        .zip(matched)
        .map(|(file, scene)| {
            let model = load_model(file, scene, false, &|m| eprintln!("{m}"))?;
            Ok(FrontierModel { scene, model })
        })
        .collect::<Result<_>>()?;
    let groups = match args.seeds {
        Some(required) => Some(seed_groups(&models, required)?),
        None => None,
    };
    crate::support::output::claim_folder(&args.output, args.force)?;
    let result = with_threads(args.threads, || {
        let bar = crate::support::progress::spinner();
        let start = std::time::Instant::now();
        let progress = |stage: &str| {
            bar.println(format!("[{:6.1} s] {stage}", start.elapsed().as_secs_f64()));
            bar.set_message(stage.to_string());
        };
        let result = run_frontier(&models, groups.as_ref(), &settings, &args.output, &progress);
        bar.finish_and_clear();
        result
    })??;
    eprintln!("frontier: {} points; {}", result.rows.len(), result.report);
    if args.json {
        print_json(&serde_json::to_value(&result).unwrap_or_default());
    } else {
        println!(
            "frontier written to {} ({}, {})",
            result.report, result.csv, result.json
        );
    }
    Ok(())
}
