//! Deterministic generation of Algorithm-1 rows by index.
//!
//! Row `i` of the dataset for `(seed, domain)` is a function of `i` alone: rows are
//! grouped in blocks of [`BLOCK_ROWS`]; block `b` draws from
//! `rng::stream(seed, domain, b)` and row `i` uses the uniforms of its position in
//! its block. Any contiguous range of rows (a shard, a training batch) can therefore
//! be produced on its own, on any number of threads, with the same bytes.
//!
//! Layout: `x` is row-major `len × 6` f32 (`p.x, p.y, p.z, ω.x, ω.y, ω.z`), `y` is
//! `len` u8 labels, `1` = occluded (hits the object), `0` = escapes.

use crate::geometry::Ray;
use crate::sampling::algorithm1::sample_ray;
use crate::sampling::rng::{stream, Domain};
use crate::scene::SamplingParams;
use crate::visibility::Visibility;
use rand::RngCore;

/// Rows per random stream block.
pub const BLOCK_ROWS: u64 = 4096;

/// Uniforms consumed per row by [`sample_ray`].
const UNIFORMS_PER_ROW: u64 = 5;

/// Fill rows `start .. start + y.len()`: `x.len()` must be `6 · y.len()`.
pub fn generate_rows(
    params: &SamplingParams,
    visibility: &dyn Visibility,
    seed: u64,
    domain: Domain,
    start: u64,
    x: &mut [f32],
    y: &mut [u8],
) {
    assert_eq!(x.len(), 6 * y.len(), "x must hold 6 floats per row");
    let count = y.len() as u64;
    let mut rays: Vec<Ray> = Vec::with_capacity(y.len());
    let mut row = start;
    while row < start + count {
        let block = row / BLOCK_ROWS;
        let mut rng = stream(seed, domain, block);
        // Skip the uniforms of the rows before `row` in this block.
        for _ in 0..(row % BLOCK_ROWS) * UNIFORMS_PER_ROW {
            rng.next_u32();
        }
        let block_end = ((block + 1) * BLOCK_ROWS).min(start + count);
        while row < block_end {
            rays.push(sample_ray(params, &mut rng));
            row += 1;
        }
    }
    let mut occluded = vec![false; rays.len()];
    visibility.occluded(&rays, &mut occluded);
    for (i, (ray, hit)) in rays.iter().zip(&occluded).enumerate() {
        x[6 * i..6 * i + 3].copy_from_slice(&ray.origin.to_array());
        x[6 * i + 3..6 * i + 6].copy_from_slice(&ray.direction.to_array());
        y[i] = *hit as u8;
    }
}
