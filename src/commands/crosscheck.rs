//! `rayvis crosscheck SCENE --rays N [--seed S] [--edge-band B] [--json] [--threads T]`:
//! Embree against the BVH on the same seeded rays (see [`crate::crosscheck`]).
//! Exit 1 when any disagreement lies outside the edge band.

use crate::commands::common::{print_json, SceneArgs};
use crate::crosscheck::{crosscheck_scene, CrosscheckOptions, DEFAULT_EDGE_BAND};
use crate::support::threads::with_threads;
use crate::{Error, Result};
use std::path::PathBuf;

/// Arguments of `rayvis crosscheck`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (.toml).
    pub scene: PathBuf,
    /// Number of Algorithm-1 rays (also caps the camera rays).
    #[arg(long, default_value_t = 1_000_000)]
    pub rays: usize,
    /// Seed of the ray streams.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Edge band relative to the scene's half-diagonal.
    #[arg(long = "edge-band", default_value_t = DEFAULT_EDGE_BAND)]
    pub edge_band: f32,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print a JSON summary as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run `rayvis crosscheck`.
pub fn run(args: &Args) -> Result<()> {
    if args.rays == 0 {
        return Err(Error::input("--rays: must be at least 1"));
    }
    if !(args.edge_band.is_finite() && args.edge_band >= 0.0) {
        return Err(Error::input(format!(
            "--edge-band: must be a finite number ≥ 0, got {}",
            args.edge_band
        )));
    }
    let scene = args.scene_args.load(&args.scene)?;
    let options = CrosscheckOptions {
        rays: args.rays,
        seed: args.seed,
        edge_band: args.edge_band,
    };
    let report = with_threads(args.threads, || crosscheck_scene(&scene, &options))??;
    eprintln!(
        "{}: {} rays ({} Algorithm-1, {} camera), {} mismatches, {} outside the edge band ({:.3e}); \
         Embree {:.2} Mrays/s, BVH {:.2} Mrays/s, BVH/Embree time {:.2}",
        scene.name,
        report.rays,
        report.occlusion_rays,
        report.camera_rays,
        report.mismatches,
        report.mismatches_outside_edge_band,
        report.edge_band,
        report.embree_mrays_per_s,
        report.bvh_mrays_per_s,
        report.bvh_over_embree_time
    );
    for record in report.listed.iter().take(5) {
        eprintln!("  {record:?}");
    }
    if args.json {
        let mut value = serde_json::to_value(&report)
            .map_err(|e| Error::runtime(format!("could not encode the report: {e}")))?;
        value["scene"] = serde_json::Value::from(scene.name.clone());
        print_json(&value);
    }
    if report.mismatches_outside_edge_band > 0 {
        return Err(Error::runtime(format!(
            "{} disagreement(s) between Embree and the BVH outside the edge band",
            report.mismatches_outside_edge_band
        )));
    }
    Ok(())
}
