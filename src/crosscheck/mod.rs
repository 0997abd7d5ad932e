//! Embree against the BVH on the same rays (`rayvis crosscheck`), and the
//! throughput measurements that `rayvis bench` and `benches/backends.rs` report.
//!
//! Rays: `rays` Algorithm-1 rays ([`crate::sampling::algorithm1::sample_ray`]), in
//! blocks of [`BLOCK`] drawn from `rng::stream(seed, Domain::Crosscheck, block)`, are
//! compared by occlusion; camera rays through pixel centres of the scene camera
//! (at most `rays` of them, spread evenly over the image) are compared by closest
//! hit (primitive and `t`).
//!
//! A *mismatch* is a different occlusion answer, a hit against a miss, a different
//! primitive, or `t` values further apart than [`T_TOLERANCE`]`·(t + scale)`, with
//! `scale` the half-diagonal of the geometry's box. Shared edges legitimately go
//! either way (Embree's robust test and ours break ties differently), so each
//! mismatch is classified by the distance from the hit point to the nearest edge of
//! the triangle hit (for a sphere: to its silhouette, `|radius − distance(centre,
//! ray line)|`). The *edge band* is `edge_band · scale` (default
//! [`DEFAULT_EDGE_BAND`] = 1e-5, a few hundred f32 ulps of the scene's size); a
//! mismatch farther than that from every edge is a bug. Two hits at the same `t` on
//! different primitives (coincident faces) are *ties*, not outside the band.

use crate::accel::bvh::Bvh;
#[cfg(feature = "embree")]
use crate::accel::embree::{Embree, EmbreeOptions, QueryPath};
use crate::accel::{Hit, Intersector, Tracer};
use crate::geometry::Ray;
use crate::render::camera::PinholeCamera;
use crate::sampling::algorithm1::sample_ray;
use crate::sampling::rng::{stream, Domain};
use crate::scene::{Camera, Geometry, SamplingParams, Scene};
use crate::visibility::Visibility;
use crate::Result;
use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Rays per random stream and per parallel work item.
pub const BLOCK: usize = 4096;
/// Default edge band, relative to the scene's half-diagonal.
pub const DEFAULT_EDGE_BAND: f32 = 1e-5;
/// Relative tolerance on closest-hit `t`.
pub const T_TOLERANCE: f32 = 1e-4;
/// Mismatches listed in the report.
const LISTED_MISMATCHES: usize = 10;

/// What to compare.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrosscheckOptions {
    /// Number of Algorithm-1 rays (and the cap on camera rays).
    pub rays: usize,
    /// Seed of the ray streams.
    pub seed: u64,
    /// Edge band relative to the scene's half-diagonal.
    pub edge_band: f32,
}

impl Default for CrosscheckOptions {
    fn default() -> Self {
        CrosscheckOptions {
            rays: 1_000_000,
            seed: 0,
            edge_band: DEFAULT_EDGE_BAND,
        }
    }
}

/// One disagreement, as listed in the report.
#[derive(Clone, Debug, Serialize)]
pub struct MismatchRecord {
    /// `"occlusion"` or `"closest_hit"`.
    pub query: &'static str,
    /// Ray origin.
    pub origin: [f32; 3],
    /// Ray direction.
    pub direction: [f32; 3],
    /// Embree's answer (`t` and primitive, or null).
    pub embree: Option<(f32, u32)>,
    /// The BVH's answer.
    pub bvh: Option<(f32, u32)>,
    /// Distance of the hit point to the nearest edge (or silhouette).
    pub edge_distance: f32,
}

/// Result of a cross-check (the `--json` summary).
#[derive(Clone, Debug, Serialize)]
pub struct CrosscheckReport {
    /// Rays compared in all (Algorithm-1 + camera).
    pub rays: usize,
    /// Algorithm-1 rays compared by occlusion.
    pub occlusion_rays: usize,
    /// Camera rays compared by closest hit.
    pub camera_rays: usize,
    /// Fraction of Algorithm-1 rays Embree found occluded.
    pub occluded_fraction: f64,
    /// Disagreements of any kind.
    pub mismatches: usize,
    /// Disagreements farther than the edge band from every edge (bugs).
    pub mismatches_outside_edge_band: usize,
    /// Occlusion disagreements.
    pub occlusion_mismatches: usize,
    /// Closest-hit disagreements.
    pub closest_hit_mismatches: usize,
    /// Same `t`, different primitive (coincident faces).
    pub ties: usize,
    /// Largest `|t_embree − t_bvh| / (t + scale)` over rays both hit on the same primitive.
    pub max_relative_t_difference: f32,
    /// The edge band in scene units.
    pub edge_band: f32,
    /// Embree occlusion throughput (default query path), millions of rays per second.
    pub embree_mrays_per_s: f64,
    /// BVH occlusion throughput, millions of rays per second.
    pub bvh_mrays_per_s: f64,
    /// BVH time per ray over Embree's, measured in the same run.
    pub bvh_over_embree_time: f64,
    /// Up to ten mismatches, those outside the band first.
    pub listed: Vec<MismatchRecord>,
}

/// `count` Algorithm-1 rays for `(seed, Domain::Crosscheck)`, the same on any thread count.
pub fn algorithm1_rays(params: &SamplingParams, seed: u64, count: usize) -> Vec<Ray> {
    let mut rays = vec![Ray::new(Vec3::ZERO, Vec3::Z); count];
    rays.par_chunks_mut(BLOCK)
        .enumerate()
        .for_each(|(block, chunk)| {
            let mut rng = stream(seed, Domain::Crosscheck, block as u64);
            for ray in chunk {
                *ray = sample_ray(params, &mut rng);
            }
        });
    rays
}

/// Camera rays through the centres of at most `max` pixels, spread evenly.
pub fn camera_rays(camera: &Camera, max: usize) -> Result<Vec<Ray>> {
    let camera = PinholeCamera::new(camera)?;
    let pixels = camera.width() as usize * camera.height() as usize;
    let count = pixels.min(max);
    Ok((0..count)
        .map(|k| {
            let pixel = k * pixels / count.max(1);
            let (x, y) = (
                pixel % camera.width() as usize,
                pixel / camera.width() as usize,
            );
            camera.ray(x as u32, y as u32, 0.5, 0.5)
        })
        .collect())
}

/// Occlusion of `rays` by `backend` in parallel blocks; returns answers and seconds.
pub fn timed_occlusion(backend: &dyn Visibility, rays: &[Ray]) -> (Vec<bool>, f64) {
    let mut answers = vec![false; rays.len()];
    let start = Instant::now();
    answers
        .par_chunks_mut(BLOCK)
        .zip(rays.par_chunks(BLOCK))
        .for_each(|(out, chunk)| backend.occluded(chunk, out));
    (answers, start.elapsed().as_secs_f64())
}

/// Distance from `point` to the segment `a`–`b`.
fn segment_distance(point: Vec3, a: Vec3, b: Vec3) -> f32 {
    let edge = b - a;
    let length_squared = edge.length_squared();
    let s = if length_squared > 0.0 {
        ((point - a).dot(edge) / length_squared).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (point - (a + s * edge)).length()
}

/// Distance of `hit` on `ray` to the nearest edge of its triangle, or for a sphere
/// to its silhouette seen along the ray.
pub fn edge_distance(geometry: &Geometry, ray: &Ray, hit: &Hit) -> f32 {
    let primitive = hit.primitive as usize;
    if primitive < geometry.triangles.len() {
        let [a, b, c] = geometry.triangle(primitive);
        let point = ray.at(hit.t);
        segment_distance(point, a, b)
            .min(segment_distance(point, b, c))
            .min(segment_distance(point, c, a))
    } else if let Some(sphere) = geometry.spheres.get(primitive - geometry.triangles.len()) {
        let direction = ray.direction.normalize_or_zero();
        let offset = sphere.center - ray.origin;
        let perpendicular = (offset - offset.dot(direction) * direction).length();
        (sphere.radius - perpendicular).abs()
    } else {
        f32::INFINITY
    }
}

/// Accumulates mismatches.
struct Tally {
    band: f32,
    mismatches: usize,
    outside: usize,
    ties: usize,
    listed: Vec<(bool, MismatchRecord)>,
}

impl Tally {
    fn record(
        &mut self,
        query: &'static str,
        ray: &Ray,
        embree: Option<Hit>,
        bvh: Option<Hit>,
        distance: f32,
    ) {
        self.mismatches += 1;
        let outside = distance > self.band || distance.is_nan();
        self.outside += outside as usize;
        self.listed.push((
            outside,
            MismatchRecord {
                query,
                origin: ray.origin.to_array(),
                direction: ray.direction.to_array(),
                embree: embree.map(|h| (h.t, h.primitive)),
                bvh: bvh.map(|h| (h.t, h.primitive)),
                edge_distance: distance,
            },
        ));
        // Keep the list short: those outside the band first.
        if self.listed.len() > 4 * LISTED_MISMATCHES {
            self.listed.sort_by_key(|(outside, _)| !outside);
            self.listed.truncate(LISTED_MISMATCHES);
        }
    }
}

/// Cross-check `embree` (the reference: Embree in `rayvis crosscheck`, any
/// back end in tests) against `bvh` over `geometry` with the scene's sampling
/// parameters and (optionally) its camera.
pub fn crosscheck_backends(
    geometry: &Geometry,
    embree: &dyn Tracer,
    bvh: &Bvh,
    sampling: &SamplingParams,
    camera: Option<&Camera>,
    options: &CrosscheckOptions,
) -> Result<CrosscheckReport> {
    let scale = geometry.bounds().half_diagonal().max(f32::MIN_POSITIVE);
    let mut tally = Tally {
        band: options.edge_band * scale,
        mismatches: 0,
        outside: 0,
        ties: 0,
        listed: Vec::new(),
    };
    let rays = algorithm1_rays(sampling, options.seed, options.rays);
    let occlusion = compare_occlusion(geometry, embree, bvh, &rays, &mut tally);
    let cameras = match camera {
        Some(camera) => camera_rays(camera, options.rays)?,
        None => Vec::new(),
    };
    let closest = compare_closest_hits(geometry, embree, bvh, &cameras, scale, &mut tally);
    tally.listed.sort_by_key(|(outside, _)| !outside);
    tally.listed.truncate(LISTED_MISMATCHES);
    let throughput = |seconds: f64| rays.len() as f64 / seconds.max(1e-12) / 1e6;
    Ok(CrosscheckReport {
        rays: rays.len() + cameras.len(),
        occlusion_rays: rays.len(),
        camera_rays: cameras.len(),
        occluded_fraction: occlusion.occluded as f64 / rays.len().max(1) as f64,
        mismatches: tally.mismatches,
        mismatches_outside_edge_band: tally.outside,
        occlusion_mismatches: occlusion.mismatches,
        closest_hit_mismatches: closest.mismatches,
        ties: tally.ties,
        max_relative_t_difference: closest.max_relative_t_difference,
        edge_band: tally.band,
        embree_mrays_per_s: throughput(occlusion.embree_seconds),
        bvh_mrays_per_s: throughput(occlusion.bvh_seconds),
        bvh_over_embree_time: occlusion.bvh_seconds / occlusion.embree_seconds.max(1e-12),
        listed: tally.listed.into_iter().map(|(_, record)| record).collect(),
    })
}

/// What the occlusion comparison found and how long each back end took.
struct OcclusionComparison {
    mismatches: usize,
    occluded: usize,
    embree_seconds: f64,
    bvh_seconds: f64,
}

/// Occlusion of the same rays through both back ends (each timed); every
/// disagreement is recorded with the witness hit's distance to an edge.
fn compare_occlusion(
    geometry: &Geometry,
    embree: &dyn Tracer,
    bvh: &Bvh,
    rays: &[Ray],
    tally: &mut Tally,
) -> OcclusionComparison {
    let (embree_answers, embree_seconds) = timed_occlusion(embree, rays);
    let (bvh_answers, bvh_seconds) = timed_occlusion(bvh, rays);
    let mut mismatches = 0;
    for (index, ray) in rays.iter().enumerate() {
        if embree_answers[index] == bvh_answers[index] {
            continue;
        }
        mismatches += 1;
        let (embree_hit, bvh_hit) = (embree.intersect(ray), bvh.intersect(ray));
        // The back end that says "occluded" found a hit: measure its distance to an edge.
        let witness = if embree_answers[index] {
            embree_hit
        } else {
            bvh_hit
        };
        let distance = witness.map_or(f32::INFINITY, |hit| edge_distance(geometry, ray, &hit));
        tally.record("occlusion", ray, embree_hit, bvh_hit, distance);
    }
    OcclusionComparison {
        mismatches,
        occluded: embree_answers.iter().filter(|&&a| a).count(),
        embree_seconds,
        bvh_seconds,
    }
}

/// What the closest-hit comparison found.
struct ClosestHitComparison {
    mismatches: usize,
    max_relative_t_difference: f32,
}

/// Closest hits of the same rays through both back ends. Hits on the same
/// primitive within [`T_TOLERANCE`] agree; the same point on another primitive far
/// from every edge is a tie (coincident faces); anything else is a mismatch,
/// recorded with its distance to the nearest edge.
fn compare_closest_hits(
    geometry: &Geometry,
    embree: &dyn Tracer,
    bvh: &Bvh,
    rays: &[Ray],
    scale: f32,
    tally: &mut Tally,
) -> ClosestHitComparison {
    let hits: Vec<(Option<Hit>, Option<Hit>)> = rays
        .par_iter()
        .map(|ray| (embree.intersect(ray), bvh.intersect(ray)))
        .collect();
    let mut found = ClosestHitComparison {
        mismatches: 0,
        max_relative_t_difference: 0.0,
    };
    for (ray, &(a, b)) in rays.iter().zip(&hits) {
        let distance = match (a, b) {
            (None, None) => continue,
            (Some(a), Some(b)) => {
                // t compared relative to its size plus the scene's, so t ≈ 0 is fair.
                let relative = (a.t - b.t).abs() / (a.t.min(b.t) + scale);
                if a.primitive == b.primitive && relative <= T_TOLERANCE {
                    found.max_relative_t_difference = found.max_relative_t_difference.max(relative);
                    continue;
                }
                if relative <= T_TOLERANCE {
                    // Same point, different primitive: a shared edge or coincident faces.
                    let near =
                        edge_distance(geometry, ray, &a).min(edge_distance(geometry, ray, &b));
                    if near > tally.band {
                        tally.ties += 1;
                        found.mismatches += 1;
                        tally.mismatches += 1;
                        continue;
                    }
                    near
                } else {
                    let nearer = if a.t < b.t { a } else { b };
                    edge_distance(geometry, ray, &nearer)
                }
            }
            (Some(hit), None) | (None, Some(hit)) => edge_distance(geometry, ray, &hit),
        };
        found.mismatches += 1;
        tally.record("closest_hit", ray, a, b, distance);
    }
    found
}

/// Build both back ends over the scene's occluder and cross-check them. In a build
/// without Embree this is an input error saying that the cross-check needs it.
pub fn crosscheck_scene(scene: &Scene, options: &CrosscheckOptions) -> Result<CrosscheckReport> {
    #[cfg(not(feature = "embree"))]
    {
        let _ = (scene, options);
        Err(crate::Error::input(format!(
            "crosscheck compares Embree with the BVH and needs Embree; {}",
            crate::accel::EMBREE_MISSING
        )))
    }
    #[cfg(feature = "embree")]
    crosscheck_embree_scene(scene, options)
}

/// [`crosscheck_scene`] with Embree.
#[cfg(feature = "embree")]
fn crosscheck_embree_scene(scene: &Scene, options: &CrosscheckOptions) -> Result<CrosscheckReport> {
    let embree = Embree::build(&scene.geometry)?;
    let bvh = Bvh::build(&scene.geometry)?;
    crosscheck_backends(
        &scene.geometry,
        &embree,
        &bvh,
        &scene.sampling,
        Some(&scene.camera),
        options,
    )
}

/// Single-thread occlusion throughput of every query path on one fixed query set.
/// The Embree fields are `None` (JSON `null`) in a build without Embree.
#[derive(Clone, Debug, Serialize)]
pub struct BackendThroughput {
    /// Query set size.
    pub rays: usize,
    /// Fraction of the rays that are occluded (by the ground truth).
    pub occluded_fraction: f64,
    /// Embree `rtcOccluded1`, millions of rays per second.
    pub embree_single_mrays_per_s: Option<f64>,
    /// Embree `rtcOccluded8` packets.
    pub embree_packet8_mrays_per_s: Option<f64>,
    /// Embree `rtcOccluded16` packets.
    pub embree_packet16_mrays_per_s: Option<f64>,
    /// Embree `rtcOccluded1M` streams (one per block).
    pub embree_stream_mrays_per_s: Option<f64>,
    /// Embree 16-packets with FTZ/DAZ set.
    pub embree_packet16_ftz_daz_mrays_per_s: Option<f64>,
    /// The BVH's batch path ([`Visibility::occluded`] on blocks of rays).
    pub bvh_mrays_per_s: f64,
    /// The BVH's single-ray path ([`Bvh::occluded1`], one call per ray).
    pub bvh_single_mrays_per_s: f64,
    /// BVH batch time per ray over Embree's default batch path (streams).
    pub bvh_over_embree_time: Option<f64>,
    /// BVH single-ray time over Embree's single rays (`rtcOccluded1`): one call
    /// per ray on both sides.
    pub bvh_over_embree_single_time: Option<f64>,
}

/// Seconds for one pass of `backend` over `rays` on the calling thread, best of `repeats`.
fn single_thread_seconds(backend: &dyn Visibility, rays: &[Ray], repeats: usize) -> f64 {
    let mut answers = vec![false; BLOCK];
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        for chunk in rays.chunks(BLOCK) {
            backend.occluded(chunk, &mut answers[..chunk.len()]);
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    best
}

/// Seconds for one pass of [`Bvh::occluded1`] over `rays` (one call per ray, as
/// Embree's `rtcOccluded1` loop is timed) on the calling thread, best of `repeats`.
fn bvh_single_ray_seconds(bvh: &Bvh, rays: &[Ray], repeats: usize) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        let hits = rays.iter().filter(|ray| bvh.occluded1(ray)).count();
        std::hint::black_box(hits);
        best = best.min(start.elapsed().as_secs_f64());
    }
    best
}

/// Seconds of Embree's single rays, 8- and 16-packets, streams and FTZ/DAZ
/// 16-packets on `queries`, and the occluded count.
#[cfg(feature = "embree")]
fn embree_seconds(
    geometry: &Geometry,
    queries: &[Ray],
    repeats: usize,
) -> Result<([f64; 5], usize)> {
    let embree = Embree::build_with(geometry, EmbreeOptions::default())?;
    let mut answers = vec![false; queries.len()];
    embree.occluded(queries, &mut answers);
    let occluded = answers.iter().filter(|&&a| a).count();
    let timed = |embree: Embree, path: QueryPath, flush: bool| {
        let embree = embree.with_query_path(path).with_flush_denormals(flush);
        let seconds = single_thread_seconds(&embree, queries, repeats);
        (embree, seconds)
    };
    let (embree, single) = timed(embree, QueryPath::Single, false);
    let (embree, packet8) = timed(embree, QueryPath::Packet8, false);
    let (embree, packet16) = timed(embree, QueryPath::Packet16, false);
    let (embree, stream) = timed(embree, QueryPath::Stream, false);
    let (_, packet16_ftz) = timed(embree, QueryPath::Packet16, true);
    Ok(([single, packet8, packet16, stream, packet16_ftz], occluded))
}

/// Measure every query path on the same `rays` Algorithm-1 rays (seeded), on the
/// calling thread, best of `repeats`: what `rayvis bench` reports. The BVH runs
/// after Embree on the same rays; without Embree only the BVH is measured.
pub fn measure_backends(
    geometry: &Geometry,
    sampling: &SamplingParams,
    rays: usize,
    seed: u64,
    repeats: usize,
) -> Result<BackendThroughput> {
    let queries = algorithm1_rays(sampling, seed, rays);
    let bvh = Bvh::build(geometry)?;
    #[cfg(feature = "embree")]
    let (embree, occluded) = {
        let (seconds, occluded) = embree_seconds(geometry, &queries, repeats)?;
        (Some(seconds), occluded)
    };
    #[cfg(not(feature = "embree"))]
    let (embree, occluded): (Option<[f64; 5]>, usize) = {
        let mut answers = vec![false; queries.len()];
        bvh.occluded(&queries, &mut answers);
        (None, answers.iter().filter(|&&a| a).count())
    };
    let bvh_seconds = single_thread_seconds(&bvh, &queries, repeats);
    let bvh_single_seconds = bvh_single_ray_seconds(&bvh, &queries, repeats);
    let mrays = |seconds: f64| queries.len() as f64 / seconds.max(1e-12) / 1e6;
    let path = |index: usize| embree.map(|seconds| mrays(seconds[index]));
    let ratio = |bvh: f64, index: usize| embree.map(|seconds| bvh / seconds[index].max(1e-12));
    Ok(BackendThroughput {
        rays: queries.len(),
        occluded_fraction: occluded as f64 / queries.len().max(1) as f64,
        embree_single_mrays_per_s: path(0),
        embree_packet8_mrays_per_s: path(1),
        embree_packet16_mrays_per_s: path(2),
        embree_stream_mrays_per_s: path(3),
        embree_packet16_ftz_daz_mrays_per_s: path(4),
        bvh_mrays_per_s: mrays(bvh_seconds),
        bvh_single_mrays_per_s: mrays(bvh_single_seconds),
        bvh_over_embree_time: ratio(bvh_seconds, 3),
        bvh_over_embree_single_time: ratio(bvh_single_seconds, 0),
    })
}
