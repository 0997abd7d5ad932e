//! `rayvis eval SCENE --model M -o DIR`: render and measure learned shadows against
//! ray tracing (thesis Chapter 5 and beyond) and write `DIR/index.html` with its
//! PNGs and `DIR/summary.json`. The work is [`crate::eval::evaluate::evaluate`].
//!
//! Bad input (exit 2, before any work): a file that is not a model or whose input
//! size does not match, a model for another scene unless `--force`, τ outside
//! [0, 0.5], an output path that is a file, a report folder that holds files
//! unless `--force` ([`crate::support::output::claim_folder`]).

use super::common::{model_file, print_json, SceneArgs};
use super::eval_args::EvalArgs;
use crate::eval::evaluate::evaluate;
use crate::eval::model_info::load_model;
use crate::eval::settings::Backends;
use crate::eval::summary::EvalSummary;
use crate::support::threads::with_threads;
use crate::{Error, Result};
use std::path::PathBuf;

/// Arguments of `rayvis eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (.toml).
    pub scene: PathBuf,
    /// Trained model: a .safetensors file, or a `rayvis train` run folder (its
    /// best.safetensors).
    #[arg(long, value_name = "M")]
    pub model: PathBuf,
    /// Report folder (created if missing).
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// What to measure.
    #[command(flatten)]
    pub eval: EvalArgs,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Evaluate a model trained on another scene (the mismatch is still warned
    /// about), and write into a report folder that holds files, replacing them.
    #[arg(long)]
    pub force: bool,
    /// Print one JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run `rayvis eval`.
pub fn run(args: &Args) -> Result<()> {
    let settings = args.eval.settings()?;
    crate::support::clobber::set_force(args.force);
    if args.output.exists() && !args.output.is_dir() {
        return Err(Error::in_file(
            &args.output,
            "-o: exists and is not a folder",
        ));
    }
    let scene = args.scene_args.load(&args.scene)?;
    let model = load_model(&model_file(&args.model)?, &scene, args.force, &|m| {
        eprintln!("{m}")
    })?;
    crate::support::output::claim_folder(&args.output, args.force)?;
    let summary = with_threads(args.threads, || -> Result<EvalSummary> {
        let backends = Backends::standard(&scene.geometry)?;
        let bar = crate::support::progress::spinner();
        let start = std::time::Instant::now();
        let progress = |stage: &str| {
            bar.println(format!("[{:6.1} s] {stage}", start.elapsed().as_secs_f64()));
            bar.set_message(stage.to_string());
        };
        let result = evaluate(
            &scene,
            &model,
            &backends,
            &settings,
            &args.output,
            &progress,
        );
        bar.finish_and_clear();
        result
    })??;
    eprintln!("report: {}", summary.report);
    if args.json {
        print_json(&summary.to_json());
    } else {
        println!("report written to {}", summary.report);
    }
    Ok(())
}
