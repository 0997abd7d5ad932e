//! The dataset section of `rayvis bench`: rows per second of dataset generation
//! (Algorithm 1 and the labels of the given tracer) on the current pool.

use crate::accel::Tracer;
use crate::dataset::generate_rows;
use crate::geometry::Ray;
use crate::sampling::rng::Domain;
use crate::scene::Scene;
use rayon::prelude::*;
use std::time::Instant;

/// Rows per second of dataset generation (sampling + `labels`' answers) on the
/// current pool, best of `repeats`.
pub fn generation_rate(scene: &Scene, labels: &dyn Tracer, rays: usize, repeats: usize) -> f64 {
    const CHUNK: usize = 1 << 16;
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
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
                        3,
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
        best = best.min(started.elapsed().as_secs_f64());
    }
    rays as f64 / best.max(1e-9)
}
