//! `rayvis sample SCENE -n N -o OUT.npz`: write an Algorithm-1 visibility dataset.
//!
//! Thin: parses flags, loads the scene, runs [`crate::dataset::job::run_sample_job`]
//! in a pool of `--threads` threads with a progress bar on stderr, and prints the
//! summary (`--json`: one JSON object as the last stdout line). Label convention:
//! `y = 1` the ray hits the object (occluded), `y = 0` it escapes.

use crate::accel::Backend;
use crate::commands::common::{print_json, SceneArgs};
use crate::dataset::job::{
    apply_sampling_overrides, parse_radial, parse_sampler, run_sample_job, SampleJob,
    SampleSummary, SamplingOverrides,
};
use crate::dataset::write::Shard;
use crate::scene::{DirectionSampler, RadialLaw};
use crate::support::output::check_output_path;
use crate::support::threads::with_threads;
use crate::{Error, Result};
use std::path::PathBuf;

/// Arguments of `rayvis sample`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (.toml).
    pub scene: PathBuf,
    /// Number of samples of the whole (unsharded) dataset.
    #[arg(short = 'n', long = "samples", value_name = "N")]
    pub samples: u64,
    /// Output file (.npz).
    #[arg(short = 'o', long = "out", value_name = "OUT.npz")]
    pub out: PathBuf,
    /// Seed of the random streams.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Back end that computes the labels.
    #[arg(long, value_enum, default_value_t = Backend::ground_truth())]
    pub backend: Backend,
    /// Write only shard I of K (0 ≤ I < K): rows [⌊I·N/K⌋, ⌊(I+1)·N/K⌋).
    #[arg(long, value_name = "I/K")]
    pub shard: Option<String>,
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
    /// Print the occluded fraction by radius band.
    #[arg(long)]
    pub stats: bool,
    /// Skip the raw-Embree reference measurement.
    #[arg(long = "no-reference")]
    pub no_reference: bool,
    /// Override α (re-normalises the occluder; see docs/datasets.md).
    #[arg(long, value_name = "ALPHA")]
    pub alpha: Option<f32>,
    /// Override the outer sampling radius R_max.
    #[arg(long = "r-max", value_name = "R")]
    pub r_max: Option<f32>,
    /// Override the radial law: uniform (thesis) or volume.
    #[arg(long, value_name = "uniform|volume", value_parser = parse_radial)]
    pub radial: Option<RadialLaw>,
    /// Override the direction sampler: cone (Algorithm 1) or naive.
    #[arg(long, value_name = "cone|naive", value_parser = parse_sampler)]
    pub sampler: Option<DirectionSampler>,
    /// Print one JSON summary object as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run `rayvis sample`.
pub fn run(args: &Args) -> Result<()> {
    if args.samples == 0 {
        return Err(Error::input("-n: the number of samples must be at least 1"));
    }
    let shard = match &args.shard {
        Some(text) => Shard::parse(text)?,
        None => Shard::WHOLE,
    };
    crate::support::clobber::set_force(args.force);
    check_output_path(&args.out, args.force)?;
    check_free_space(
        &args.out,
        shard.rows(args.samples).end - shard.rows(args.samples).start,
    )?;
    let mut scene = args.scene_args.load(&args.scene)?;
    let overrides = SamplingOverrides {
        alpha: args.alpha,
        r_max: args.r_max,
        radial: args.radial,
        sampler: args.sampler,
    };
    apply_sampling_overrides(&mut scene.sampling, &mut scene.geometry, &overrides)?;
    let job = SampleJob {
        scene_name: scene.name.clone(),
        scene_hash: scene.content_hash.clone(),
        params: scene.sampling,
        total_samples: args.samples,
        seed: args.seed,
        shard,
        backend: args.backend,
        measure_raw: !args.no_reference,
        out: args.out.clone(),
    };
    let rows = shard.rows(args.samples);
    let bar = crate::support::progress::bar("sampling", "rows", rows.end - rows.start, true);
    let on_rows = |n: u64| bar.inc(n);
    let geometry = &scene.geometry;
    let summary = with_threads(args.threads, || run_sample_job(&job, geometry, &on_rows))??;
    bar.finish_and_clear();
    report(args, &job, &summary);
    Ok(())
}

/// Bytes a dataset of `rows` rows takes on disk while it is written: 24 bytes
/// of `x` and 1 of `y` a row in the archive, 1 a row in the label spill file
/// beside it, and headers.
fn dataset_bytes(rows: u64) -> u64 {
    rows.saturating_mul(26).saturating_add(64 << 10)
}

/// Refuse, before any work, a dataset that cannot fit in the free space of the
/// output's file system (`statvfs`: blocks available to this user); the error
/// names both sizes. Where the file system does not say, nothing is refused.
fn check_free_space(out: &std::path::Path, rows: u64) -> Result<()> {
    let directory = match out.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => std::path::Path::new("."),
    };
    let Ok(stats) = rustix::fs::statvfs(directory) else {
        return Ok(());
    };
    let free = stats.f_bavail.saturating_mul(stats.f_frsize);
    let needed = dataset_bytes(rows);
    if needed > free {
        let megabytes = |bytes: u64| bytes as f64 / 1e6;
        return Err(Error::in_file(
            out,
            format!(
                "{rows} rows need {:.1} MB while written, but its file system has {:.1} MB \
                 free: free some space, write elsewhere or sample fewer rows",
                megabytes(needed),
                megabytes(free)
            ),
        ));
    }
    Ok(())
}

fn report(args: &Args, job: &SampleJob, summary: &SampleSummary) {
    let fraction = summary.balance.occluded_fraction();
    println!(
        "wrote {} samples (rows {}..{} of {}) to {}",
        summary.samples,
        summary.first_row,
        summary.first_row + summary.samples,
        job.total_samples,
        args.out.display()
    );
    println!(
        "occluded fraction (y = 1): {fraction:.4}; {:.2} M samples/s on {} threads",
        summary.samples_per_s / 1e6,
        summary.threads
    );
    if let Some(raw) = summary.raw_embree_rays_per_s {
        println!(
            "raw Embree occlusion on the same rays: {:.2} M rays/s (ratio {:.2})",
            raw / 1e6,
            summary.samples_per_s / raw
        );
    }
    if args.stats {
        println!("radius band   samples      occluded fraction");
        for band in &summary.balance.bands {
            let f = if band.samples == 0 {
                0.0
            } else {
                band.occluded as f64 / band.samples as f64
            };
            println!(
                "{:>5.2}–{:<5.2} {:>12} {:>8.4}",
                band.lo, band.hi, band.samples, f
            );
        }
    }
    if args.json {
        let mut value = serde_json::json!({
            "samples": summary.samples,
            "total_samples": job.total_samples,
            "first_row": summary.first_row,
            "shard": format!("{}/{}", job.shard.index, job.shard.count),
            "occluded_fraction": fraction,
            "samples_per_s": summary.samples_per_s,
            "raw_embree_rays_per_s": summary.raw_embree_rays_per_s,
            "ratio_to_raw_embree": summary.raw_embree_rays_per_s.map(|raw| summary.samples_per_s / raw),
            "raw_embree_packet16_rays_per_s": summary.raw_embree_packet16_rays_per_s,
            "threads": summary.threads,
            "backend": job.backend,
            "seed": job.seed,
            "out": args.out.display().to_string(),
        });
        if args.stats {
            value["radius_bands"] = serde_json::json!(summary.balance.bands);
        }
        print_json(&value);
    }
}
