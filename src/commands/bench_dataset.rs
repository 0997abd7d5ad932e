//! The dataset section of `rayvis bench`: rows per second of dataset generation
//! (Algorithm 1 and the labels of the given tracer) on the current pool, the
//! reference's plain occlusion rate, and Embree's occlusion paths on the same
//! rows' rays (`crate::dataset::label_paths`), all timed side by side in rotated
//! rounds, so that the generator is set against the fastest path.

use crate::accel::Tracer;
use crate::dataset::write::measure_occlusion_rate;
use crate::dataset::{generate_rays, generate_rows};
use crate::geometry::Ray;
use crate::sampling::rng::Domain;
use crate::scene::Scene;
use crate::support::rounds::{median, rotated_rounds};
use crate::Result;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// The seed of the rows the generator makes and the Embree paths trace.
const SEED: u64 = 3;

/// The dataset section's rates, each the median of rotated rounds (its passes
/// side by side with one another, [`crate::support::rounds`]).
#[derive(Clone, Debug, Default)]
pub struct DatasetRates {
    /// Rows per second of dataset generation.
    pub samples_per_s: f64,
    /// The reference's plain occlusion of the raw query set, rays per second.
    pub raw_reference_rays_per_s: f64,
    /// Embree's paths on the generator's own rays, rays per second by entry
    /// point (empty without Embree).
    pub label_paths: BTreeMap<String, f64>,
    /// The fastest of them and its rate (`None` without Embree).
    pub fastest: Option<(String, f64)>,
}

/// Time, in `rounds` rotated rounds on the current pool: the generation of rows
/// `0 … rays − 1` labelled by `labels`, the `reference`'s plain occlusion of
/// `raw_queries`, and (with Embree) each of Embree's paths on the rays of the
/// same rows ([`crate::dataset::label_paths`]).
pub fn dataset_rates(
    scene: &Scene,
    labels: &dyn Tracer,
    raw_queries: &[Ray],
    rays: usize,
    rounds: usize,
) -> Result<DatasetRates> {
    let mut generated = vec![Ray::new(Vec3::ZERO, Vec3::Z); rays];
    generate_rays(&scene.sampling, SEED, Domain::Dataset, 0, &mut generated);
    #[cfg(feature = "embree")]
    let paths = crate::dataset::label_paths::LabelPaths::new(&scene.geometry, &generated)?;
    let mut generation = || generation_pass(scene, labels, rays);
    let mut raw = || {
        let rate = measure_occlusion_rate(labels, raw_queries, 1);
        raw_queries.len() as f64 / rate.max(1e-9)
    };
    let mut path_passes: Vec<Box<dyn FnMut() -> f64 + '_>> = Vec::new();
    #[cfg(feature = "embree")]
    for index in 0..crate::dataset::label_paths::LabelPaths::names().len() {
        let paths = &paths;
        path_passes.push(Box::new(move || paths.pass(index)));
    }
    let mut passes: Vec<&mut dyn FnMut() -> f64> = vec![&mut generation, &mut raw];
    passes.extend(
        path_passes
            .iter_mut()
            .map(|pass| pass.as_mut() as &mut dyn FnMut() -> f64),
    );
    let seconds = rotated_rounds(&mut passes, rounds);
    let rate = |count: usize, seconds: &[f64]| count as f64 / median(seconds).max(1e-9);
    let mut result = DatasetRates {
        samples_per_s: rate(rays, &seconds[0]),
        raw_reference_rays_per_s: rate(raw_queries.len(), &seconds[1]),
        ..DatasetRates::default()
    };
    #[cfg(feature = "embree")]
    for (name, seconds) in crate::dataset::label_paths::LabelPaths::names()
        .iter()
        .zip(&seconds[2..])
    {
        result
            .label_paths
            .insert(name.to_string(), rate(rays, seconds));
    }
    result.fastest = result
        .label_paths
        .iter()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(name, rate)| (name.clone(), *rate));
    Ok(result)
}

/// Seconds of one pass of dataset generation (sampling + `labels`' answers)
/// over rows `0 … rays − 1`, on the current pool.
fn generation_pass(scene: &Scene, labels: &dyn Tracer, rays: usize) -> f64 {
    const CHUNK: usize = 1 << 16;
    let started = Instant::now();
    let occluded: usize = (0..rays.div_ceil(CHUNK))
        .into_par_iter()
        .map_init(
            || (vec![0.0f32; Ray::ROW * CHUNK], vec![0u8; CHUNK]),
            |(x, y), chunk| {
                let start = chunk * CHUNK;
                let len = CHUNK.min(rays - start);
                generate_rows(
                    &scene.sampling,
                    labels,
                    SEED,
                    Domain::Dataset,
                    start as u64,
                    &mut x[..Ray::ROW * len],
                    &mut y[..len],
                );
                y[..len].iter().map(|&v| v as usize).sum::<usize>()
            },
        )
        .sum();
    std::hint::black_box(occluded);
    started.elapsed().as_secs_f64()
}

/// One line: each path's rate and the generator's rate over the fastest.
pub fn print_label_paths(rates: &DatasetRates) {
    let Some((fastest, rate)) = &rates.fastest else {
        return;
    };
    let listed: Vec<String> = rates
        .label_paths
        .iter()
        .map(|(path, rate)| format!("{path} {:.2}", rate / 1e6))
        .collect();
    eprintln!(
        "  Embree on the dataset's rays (M rays/s): {}; dataset / fastest ({fastest}) = {:.2}×",
        listed.join(", "),
        rates.samples_per_s / rate
    );
}
