//! `rayvis demo [-o DIR]`, the README's main command: samples, trains a short run,
//! evaluates and writes the report for the bunny (see [`crate::eval::demo`]).

use super::common::{print_json, SceneArgs};
use crate::eval::demo::{run_demo, DemoOptions};
use crate::nn::preset::PresetName;
use crate::support::threads::with_threads;
use crate::{Error, Result};
use std::path::PathBuf;

/// Arguments of `rayvis demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder (created if missing).
    #[arg(
        short = 'o',
        long = "output",
        value_name = "DIR",
        default_value = "demo-out"
    )]
    pub output: PathBuf,
    /// Scene (default: the bunny shipped in scenes/).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Training preset (`rayvis train --help` lists them).
    #[arg(long, value_enum, default_value_t = PresetName::DEFAULT)]
    pub preset: PresetName,
    /// Training epochs.
    #[arg(long, default_value_t = 4)]
    pub epochs: u64,
    /// Fresh training samples per epoch.
    #[arg(long = "train-samples", default_value_t = 2_000_000)]
    pub train_samples: u64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Write into an output folder that holds files (an earlier demo's), replacing them.
    #[arg(long)]
    pub force: bool,
    /// Print one JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run `rayvis demo`.
pub fn run(args: &Args) -> Result<()> {
    crate::support::clobber::set_force(args.force);
    if args.epochs == 0 || args.train_samples == 0 {
        return Err(Error::input(
            "--epochs and --train-samples must be at least 1",
        ));
    }
    let scene_path = match &args.scene {
        Some(path) => path.clone(),
        None => {
            let local = PathBuf::from("scenes/bunny.toml");
            if local.is_file() {
                local
            } else {
                PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/bunny.toml")
            }
        }
    };
    crate::support::output::claim_folder(&args.output, args.force)?;
    let scene = args.scene_args.load(&scene_path)?;
    let mut options = DemoOptions {
        epochs: args.epochs,
        train_samples: args.train_samples,
        preset: args.preset,
        ..DemoOptions::default()
    };
    options.eval.command_line = std::env::args().collect::<Vec<_>>().join(" ");
    let start = std::time::Instant::now();
    let say = |line: &str| eprintln!("[{:6.1} s] {line}", start.elapsed().as_secs_f64());
    let summary = with_threads(args.threads, || {
        run_demo(&scene, &options, &args.output, &say)
    })??;
    let report = summary["report"].as_str().unwrap_or_default().to_string();
    if args.json {
        print_json(&summary);
    } else {
        println!("open {report}");
    }
    Ok(())
}
