//! `rayvis eval SCENE --model M -o DIR`: render and measure learned shadows against
//! ray tracing (thesis Chapter 5 and beyond) and write `DIR/index.html` with its
//! PNGs and `DIR/summary.json`. The work is [`crate::eval::evaluate::evaluate`].
//!
//! Bad input (exit 2, before any work): a file that is not a model or whose input
//! size does not match, a model for another scene unless `--force`, τ outside
//! [0, 0.5], an output path that is a file.

use super::common::{print_json, SceneArgs};
use crate::eval::evaluate::evaluate;
use crate::eval::model_info::load_model;
use crate::eval::settings::{Backends, EvalSettings};
use crate::eval::summary::EvalSummary;
use crate::support::threads::with_threads;
use crate::visibility::hybrid::validate_confidence;
use crate::{Error, Result};
use std::path::PathBuf;

/// Arguments of `rayvis eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (.toml).
    pub scene: PathBuf,
    /// Trained model (.safetensors from `rayvis train`).
    #[arg(long, value_name = "M")]
    pub model: PathBuf,
    /// Report folder (created if missing).
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Hybrid confidences τ ∈ [0, 0.5]; the first is the headline `hybrid` entry.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_values_t = EvalSettings::standard().confidences)]
    pub confidence: Vec<f32>,
    /// Fresh Algorithm-1 rays for per-ray accuracy.
    #[arg(long, default_value_t = EvalSettings::standard().per_ray_count)]
    pub rays: usize,
    /// Render size WxH (default: the scene camera's).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// A small, fast evaluation (smoke checks).
    #[arg(long)]
    pub quick: bool,
    /// Seed of every random stream.
    #[arg(long, default_value_t = EvalSettings::standard().seed)]
    pub seed: u64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Evaluate a model trained on another scene (the mismatch is still warned about).
    #[arg(long)]
    pub force: bool,
    /// Print one JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Parse `WxH`.
pub fn parse_size(text: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, got {text:?}"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("{w:?} is not a width"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("{h:?} is not a height"))?;
    if w == 0 || h == 0 || w > 4096 || h > 4096 {
        return Err(format!("size must be within 1x1 … 4096x4096, got {text}"));
    }
    Ok((w, h))
}

/// Run `rayvis eval`.
pub fn run(args: &Args) -> Result<()> {
    for &tau in &args.confidence {
        validate_confidence(tau)?;
    }
    if args.confidence.is_empty() {
        return Err(Error::input("--confidence: give at least one τ"));
    }
    if args.output.exists() && !args.output.is_dir() {
        return Err(Error::in_file(
            &args.output,
            "-o: exists and is not a folder",
        ));
    }
    let scene = args.scene_args.load(&args.scene)?;
    let model = load_model(&args.model, &scene, args.force, &|m| eprintln!("{m}"))?;
    let mut settings = if args.quick {
        EvalSettings::tiny()
    } else {
        EvalSettings::standard()
    };
    settings.seed = args.seed;
    settings.confidences = args.confidence.clone();
    if !args.quick {
        settings.per_ray_count = args.rays;
    }
    if args.size.is_some() {
        settings.image_size = args.size;
    }
    settings.command_line = std::env::args().collect::<Vec<_>>().join(" ");
    std::fs::create_dir_all(&args.output)
        .map_err(|e| Error::in_file(&args.output, format!("cannot create the folder: {e}")))?;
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
