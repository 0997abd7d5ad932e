//! One `rayvis sample` job as a library call: sampling-parameter overrides, the
//! metadata record, the write, and the raw-Embree reference rate.
//!
//! Overrides (`--alpha`, `--r-max`, `--radial`, `--sampler`) are applied to the
//! scene's [`SamplingParams`]. α is part of the normalisation (`(1 + α) ·
//! half_diagonal = r_min = 1`), so an α override re-normalises the occluder: its
//! geometry is scaled about the origin (the box centre) by `(1 + α_scene) / (1 +
//! α)`, `r_min` stays 1, and the file's metadata records the α used. Receivers,
//! lights and the camera do not enter a dataset and are left alone.
//!
//! The reference rate `raw_embree_rays_per_s` is Embree's plain occlusion, one
//! `rtcOccluded1` per ray (`QueryPath::Single`), in batches of 4096 on the same
//! rayon pool, on the first ≤ 2²¹ rays of the same rows, measured after the write
//! in the same run (best of 3 passes); `raw_embree_packet16_rays_per_s` is the
//! same for `rtcOccluded16` packets, a second reference (the generator's labels
//! use Embree's default path, `rtcOccluded1M` streams fed from the sampler's
//! columns).
//! `samples_per_s` counts the whole pipeline (sampling, tracing, writing, rename).

use crate::accel::{build_backend, Backend};
use crate::dataset::generate::{generate_rays, BLOCK_ROWS};
use crate::dataset::write::{write_dataset, ClassBalance, Shard};
use crate::geometry::Ray;
use crate::scene::{DirectionSampler, Geometry, RadialLaw, SamplingParams};
use crate::{Error, Result};
use glam::Vec3;
use rayon::prelude::*;
use std::path::PathBuf;

/// Version of the file layout recorded in the metadata (`format_version`).
pub const FORMAT_VERSION: u32 = 1;

/// The label convention, verbatim in every file's metadata.
pub const LABEL_CONVENTION: &str =
    "y = 1: the ray hits the object (occluded); y = 0: the ray escapes";

/// Command-line overrides of the scene's sampling parameters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SamplingOverrides {
    /// New α (re-normalises the occluder).
    pub alpha: Option<f32>,
    /// New outer radius.
    pub r_max: Option<f32>,
    /// New radial law.
    pub radial: Option<RadialLaw>,
    /// New direction sampler.
    pub sampler: Option<DirectionSampler>,
}

/// Apply `overrides` to `params` and (for α) rescale `geometry`. Errors name the flag.
pub fn apply_sampling_overrides(
    params: &mut SamplingParams,
    geometry: &mut Geometry,
    overrides: &SamplingOverrides,
) -> Result<()> {
    if let Some(alpha) = overrides.alpha {
        if !(alpha.is_finite() && (0.0..1.0).contains(&alpha)) {
            return Err(Error::input(format!(
                "--alpha: must be in [0, 1), got {alpha}"
            )));
        }
        let scale = (1.0 + params.alpha) / (1.0 + alpha);
        for position in &mut geometry.positions {
            *position *= scale;
        }
        for sphere in &mut geometry.spheres {
            sphere.center *= scale;
            sphere.radius *= scale;
        }
        params.alpha = alpha;
    }
    if let Some(r_max) = overrides.r_max {
        let limit = crate::scene::MAX_R_MAX;
        if !(r_max.is_finite() && r_max > params.r_min && r_max <= limit) {
            return Err(Error::input(format!(
                "--r-max: must be greater than r_min = {} and at most {limit}, got {r_max}",
                params.r_min
            )));
        }
        params.r_max = r_max;
    }
    if let Some(radial) = overrides.radial {
        params.radial = radial;
    }
    if let Some(sampler) = overrides.sampler {
        params.sampler = sampler;
    }
    Ok(())
}

/// Parse `uniform|volume` (for `--radial`).
pub fn parse_radial(text: &str) -> std::result::Result<RadialLaw, String> {
    match text {
        "uniform" => Ok(RadialLaw::Uniform),
        "volume" => Ok(RadialLaw::Volume),
        _ => Err(format!("expected uniform or volume, got {text:?}")),
    }
}

/// Parse `cone|naive` (for `--sampler`).
pub fn parse_sampler(text: &str) -> std::result::Result<DirectionSampler, String> {
    match text {
        "cone" => Ok(DirectionSampler::Cone),
        "naive" => Ok(DirectionSampler::Naive),
        _ => Err(format!("expected cone or naive, got {text:?}")),
    }
}

/// Everything a sampling job needs besides the geometry.
#[derive(Clone, Debug)]
pub struct SampleJob {
    /// Scene name (metadata).
    pub scene_name: String,
    /// Scene content hash (metadata).
    pub scene_hash: String,
    /// Algorithm-1 parameters after overrides.
    pub params: SamplingParams,
    /// Rows of the whole (unsharded) dataset, ≥ 1.
    pub total_samples: u64,
    /// Seed of the random streams.
    pub seed: u64,
    /// The slice to write.
    pub shard: Shard,
    /// Back end that labels the rows.
    pub backend: Backend,
    /// Measure Embree's raw rate on the same rays after writing.
    pub measure_raw: bool,
    /// Output path.
    pub out: PathBuf,
}

/// What a job did.
#[derive(Clone, Debug)]
pub struct SampleSummary {
    /// First row written (index in the unsharded dataset).
    pub first_row: u64,
    /// Rows written.
    pub samples: u64,
    /// Class balance of the written rows.
    pub balance: ClassBalance,
    /// Whole-pipeline rate.
    pub samples_per_s: f64,
    /// Embree's plain occlusion rate on the same rays (None when not measured or
    /// Embree is unavailable).
    pub raw_embree_rays_per_s: Option<f64>,
    /// Embree's `rtcOccluded16` packet rate on the same rays (the path the
    /// generator itself uses).
    pub raw_embree_packet16_rays_per_s: Option<f64>,
    /// Threads of the pool the job ran on.
    pub threads: usize,
}

/// The metadata object (before the class balance is added by the writer).
pub fn metadata(
    job: &SampleJob,
    first_row: u64,
    rows: u64,
) -> serde_json::Map<String, serde_json::Value> {
    let value = serde_json::json!({
        "format": "rayvis-visibility-dataset",
        "format_version": FORMAT_VERSION,
        "rayvis_version": env!("CARGO_PKG_VERSION"),
        "label_convention": LABEL_CONVENTION,
        "x_columns": ["p.x", "p.y", "p.z", "w.x", "w.y", "w.z"],
        "scene": job.scene_name,
        "scene_content_hash": job.scene_hash,
        "seed": job.seed,
        "stream": {"domain": "dataset", "block_rows": BLOCK_ROWS, "uniforms_per_row": 5},
        "sampling": {
            "algorithm": "thesis Algorithm 1 (SAMPLEVISIBILITY)",
            "alpha": job.params.alpha,
            "r_min": job.params.r_min,
            "r_max": job.params.r_max,
            "radial": job.params.radial,
            "sampler": job.params.sampler,
        },
        "backend": job.backend,
        "total_samples": job.total_samples,
        "shard": {
            "index": job.shard.index,
            "count": job.shard.count,
            "first_row": first_row,
            "end_row": first_row + rows,
            "rule": "rows [floor(I*N/K), floor((I+1)*N/K))",
        },
    });
    match value {
        serde_json::Value::Object(map) => map,
        _ => unreachable!("json! of an object literal"),
    }
}

/// Rays of rows `start .. start + rays.len()`, generated in parallel.
fn rays_of_rows(params: &SamplingParams, seed: u64, start: u64, rays: &mut [Ray]) {
    rays.par_chunks_mut(BLOCK_ROWS as usize)
        .enumerate()
        .for_each(|(i, chunk)| {
            let row = start + i as u64 * BLOCK_ROWS;
            generate_rays(
                params,
                seed,
                crate::sampling::rng::Domain::Dataset,
                row,
                chunk,
            );
        });
}

/// Embree's single-ray and 16-packet occlusion rates on `rays` (`None` when
/// Embree cannot be built, or in a build without it).
#[cfg(feature = "embree")]
fn raw_embree_rates(geometry: &Geometry, rays: &[Ray]) -> (Option<f64>, Option<f64>) {
    use crate::accel::embree::{Embree, EmbreeOptions, QueryPath};
    use crate::dataset::write::measure_occlusion_rate;
    use crate::visibility::Visibility;
    let rate = |queries: QueryPath| {
        let options = EmbreeOptions {
            queries,
            ..EmbreeOptions::default()
        };
        Embree::build_with(geometry, options)
            .ok()
            .map(|embree| measure_occlusion_rate(&embree as &dyn Visibility, rays, 3))
    };
    (rate(QueryPath::Single), rate(QueryPath::Packet16))
}

/// Without Embree there is no reference rate.
#[cfg(not(feature = "embree"))]
fn raw_embree_rates(_geometry: &Geometry, _rays: &[Ray]) -> (Option<f64>, Option<f64>) {
    (None, None)
}

/// Run `job` over `geometry` on the current rayon pool. `on_rows` receives
/// progress (rows written per chunk).
pub fn run_sample_job(
    job: &SampleJob,
    geometry: &Geometry,
    on_rows: &(dyn Fn(u64) + Sync),
) -> Result<SampleSummary> {
    if job.total_samples == 0 {
        return Err(Error::input("-n: the number of samples must be at least 1"));
    }
    let rows = job.shard.rows(job.total_samples);
    let tracer = build_backend(job.backend, geometry)?;
    let meta = metadata(job, rows.start, rows.end - rows.start);
    let report = write_dataset(
        &job.out,
        &job.params,
        tracer.as_ref(),
        job.seed,
        rows.clone(),
        meta,
        on_rows,
    )?;
    let samples = rows.end - rows.start;
    let (raw, raw_packet16) = if job.measure_raw && samples > 0 {
        let count = samples.min(1 << 21) as usize;
        let mut rays = vec![Ray::new(Vec3::ZERO, Vec3::Z); count];
        rays_of_rows(&job.params, job.seed, rows.start, &mut rays);
        raw_embree_rates(geometry, &rays)
    } else {
        (None, None)
    };
    Ok(SampleSummary {
        first_row: rows.start,
        samples,
        balance: report.balance,
        samples_per_s: samples as f64 / report.seconds.max(1e-9),
        raw_embree_rays_per_s: raw,
        raw_embree_packet16_rays_per_s: raw_packet16,
        threads: rayon::current_num_threads(),
    })
}
