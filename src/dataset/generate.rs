//! Deterministic generation of Algorithm-1 rows by index.
//!
//! Row `i` of the dataset for `(seed, domain)` is a function of `i` alone: rows are
//! grouped in blocks of [`BLOCK_ROWS`]; block `b` draws from the five streams
//! `Lanes::new(seed, domain, b)` (lane `k` = `rng::stream(seed, domain, 8b + k)`)
//! and row `i` uses the uniforms at position `i mod BLOCK_ROWS` of each lane (a
//! range starting mid-block skips there with PCG's O(log n) `advance`). Any contiguous range of rows (a
//! shard, a training batch) can therefore be produced on its own, on any number
//! of threads, with the same bytes.
//!
//! Layout: `x` is row-major `len × 6` f32 (`p.x, p.y, p.z, ω.x, ω.y, ω.z`), `y` is
//! `len` u8 labels, **`1` = occluded (the ray hits the object), `0` = escapes**.
//! Rays are unbounded (`t_max = +∞`).
//!
//! Work is split into pieces of at most one block, run with rayon in the current
//! pool; inside a piece, rays are sampled as columns of [`CHUNK`] and each chunk
//! is one batched [`Visibility::occluded_columns`] call. Buffers live on the
//! stack: no allocation per row or per call.

use crate::geometry::Ray;
use crate::sampling::algorithm1::{sample_columns, sample_rays, Lanes, RayColumns, CHUNK};
use crate::sampling::rng::Domain;
use crate::scene::SamplingParams;
use crate::visibility::Visibility;
use rayon::prelude::*;

/// Rows per random stream block.
pub const BLOCK_ROWS: u64 = 4096;

/// The lanes positioned at row `row`.
pub fn lanes_at(seed: u64, domain: Domain, row: u64) -> Lanes {
    let mut lanes = Lanes::new(seed, domain, row / BLOCK_ROWS);
    lanes.skip(row % BLOCK_ROWS);
    lanes
}

/// Split `start .. start + count` at block boundaries: `(first_row, len)` pieces.
fn pieces(start: u64, count: u64) -> impl Iterator<Item = (u64, usize)> {
    let end = start + count;
    let mut row = start;
    std::iter::from_fn(move || {
        if row >= end {
            return None;
        }
        let block_end = ((row / BLOCK_ROWS + 1) * BLOCK_ROWS).min(end);
        let piece = (row, (block_end - row) as usize);
        row = block_end;
        Some(piece)
    })
}

/// The rays of rows `start .. start + rays.len()` (no labels). Single-threaded.
pub fn generate_rays(
    params: &SamplingParams,
    seed: u64,
    domain: Domain,
    start: u64,
    rays: &mut [Ray],
) {
    let mut offset = 0usize;
    for (row, len) in pieces(start, rays.len() as u64) {
        let mut lanes = lanes_at(seed, domain, row);
        sample_rays(params, &mut lanes, &mut rays[offset..offset + len]);
        offset += len;
    }
}

/// One piece (inside one block): sample in chunks of [`CHUNK`] rays as columns,
/// trace each chunk in one batch, write `x` and `y`. Stack buffers only.
fn generate_piece(
    params: &SamplingParams,
    visibility: &dyn Visibility,
    seed: u64,
    domain: Domain,
    row: u64,
    x: &mut [f32],
    y: &mut [u8],
) {
    let mut lanes = lanes_at(seed, domain, row);
    let mut columns = RayColumns::default();
    let mut occluded = [false; CHUNK];
    for (x, y) in x.chunks_mut(6 * CHUNK).zip(y.chunks_mut(CHUNK)) {
        let n = y.len();
        sample_columns(params, &mut lanes, n, &mut columns);
        visibility.occluded_columns(
            std::array::from_fn(|c| &columns[c][..n]),
            &mut occluded[..n],
        );
        interleave_dispatch(&columns, &occluded, x, y);
    }
}

/// Rows `x` (6 floats each) and labels `y` of the first `y.len()` rays of
/// `columns` and `occluded`: the columns transposed into the file's row order.
#[inline(always)]
fn interleave(columns: &RayColumns, occluded: &[bool; CHUNK], x: &mut [f32], y: &mut [u8]) {
    let write = |x: &mut [f32], y: &mut [u8]| {
        for (i, (row_x, label)) in x.chunks_exact_mut(6).zip(y.iter_mut()).enumerate() {
            for (c, value) in row_x.iter_mut().enumerate() {
                *value = columns[c][i];
            }
            *label = u8::from(occluded[i]);
        }
    };
    // A full chunk as fixed-length slices, so that the loop is unrolled into
    // vector shuffles; a partial chunk the plain way.
    match (
        <&mut [f32; 6 * CHUNK]>::try_from(&mut *x),
        <&mut [u8; CHUNK]>::try_from(&mut *y),
    ) {
        (Ok(x), Ok(y)) => write(x, y),
        _ => write(x, y),
    }
}

crate::multiversion! {
    /// [`interleave`] at the active instruction set level (integer and copy
    /// operations only, so the bytes are the same on every level; AVX-512 gives
    /// wider shuffles).
    fn interleave_dispatch(
        columns: &RayColumns,
        occluded: &[bool; CHUNK],
        x: &mut [f32],
        y: &mut [u8],
    ) => interleave
}

/// Fill rows `start .. start + y.len()`: `x.len()` must be `6 · y.len()`.
///
/// Deterministic: the bytes depend only on `(params, visibility's answers, seed,
/// domain, start, len)`, never on the thread count. Runs in parallel on the
/// current rayon pool (one task per block-aligned piece).
pub fn generate_rows(
    params: &SamplingParams,
    visibility: &dyn Visibility,
    seed: u64,
    domain: Domain,
    start: u64,
    x: &mut [f32],
    y: &mut [u8],
) {
    generate_rows_then(params, visibility, seed, domain, start, x, y, |_, _| ());
}

#[allow(clippy::too_many_arguments)] // generate_rows's arguments and the follow-up
/// [`generate_rows`], then `then(x_piece, y_piece)` on each finished piece by the
/// task that made it, while the piece is still in that core's cache (the dataset
/// writer counts its class balance this way). Returns the results in row order.
pub fn generate_rows_then<T, F>(
    params: &SamplingParams,
    visibility: &dyn Visibility,
    seed: u64,
    domain: Domain,
    start: u64,
    x: &mut [f32],
    y: &mut [u8],
    then: F,
) -> Vec<T>
where
    T: Send,
    F: Fn(&[f32], &[u8]) -> T + Sync + Send,
{
    assert_eq!(x.len(), 6 * y.len(), "x must hold 6 floats per row");
    // Pair each piece with its disjoint output slices, then run them in parallel.
    let mut work: Vec<(u64, &mut [f32], &mut [u8])> = Vec::new();
    let (mut x_rest, mut y_rest) = (x, y);
    for (row, len) in pieces(start, y_rest.len() as u64) {
        let (x_piece, x_tail) = std::mem::take(&mut x_rest).split_at_mut(6 * len);
        let (y_piece, y_tail) = std::mem::take(&mut y_rest).split_at_mut(len);
        work.push((row, x_piece, y_piece));
        x_rest = x_tail;
        y_rest = y_tail;
    }
    let task = |(row, x_piece, y_piece): (u64, &mut [f32], &mut [u8])| {
        generate_piece(params, visibility, seed, domain, row, x_piece, y_piece);
        then(x_piece, y_piece)
    };
    if work.len() == 1 {
        return work.into_iter().map(task).collect();
    }
    work.into_par_iter().map(task).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::algorithm1::ray_from_uniforms;
    use crate::scene::{DirectionSampler, RadialLaw};

    /// Occluded when the ray's line passes within 0.5 of the origin, ahead of it:
    /// an independent closed-form "object" (a sphere of radius 0.5).
    struct HalfSphere;
    impl Visibility for HalfSphere {
        fn name(&self) -> &str {
            "half-sphere"
        }
        fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
            for (ray, hit) in segments.iter().zip(occluded) {
                let t = -ray.origin.dot(ray.direction);
                *hit = t > 0.0 && (ray.origin + t * ray.direction).length_squared() <= 0.25;
            }
        }
    }

    fn params() -> SamplingParams {
        SamplingParams {
            alpha: 0.15,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        }
    }

    #[test]
    fn rows_match_a_plain_scalar_loop_over_block_lanes_at_every_level() {
        use crate::support::isa::{available_levels, with_isa};
        for level in available_levels() {
            // One thread, so that the forced level covers the pool's work too.
            crate::support::threads::with_threads(1, || {
                with_isa(level, rows_match_a_plain_scalar_loop)
            })
            .unwrap();
        }
    }

    fn rows_match_a_plain_scalar_loop() {
        let n = 2 * BLOCK_ROWS as usize + 77;
        let mut x = vec![0.0; 6 * n];
        let mut y = vec![0; n];
        generate_rows(
            &params(),
            &HalfSphere,
            5,
            Domain::Dataset,
            0,
            &mut x,
            &mut y,
        );
        let mut expected = Vec::new();
        for block in 0..3 {
            // Lane k of block b is stream(seed, domain, 8b + k), spelled out.
            let mut lanes: Vec<_> = (0..5)
                .map(|k| crate::sampling::rng::stream(5, Domain::Dataset, 8 * block + k))
                .collect();
            for _ in 0..BLOCK_ROWS {
                let u: [f32; 5] =
                    std::array::from_fn(|k| crate::sampling::rng::uniform_f32(&mut lanes[k]));
                expected.push(ray_from_uniforms(&params(), u));
            }
        }
        for (i, ray) in expected.iter().take(n).enumerate() {
            assert_eq!(&x[6 * i..6 * i + 3], &ray.origin.to_array());
            assert_eq!(&x[6 * i + 3..6 * i + 6], &ray.direction.to_array());
            let mut hit = [false];
            HalfSphere.occluded(std::slice::from_ref(ray), &mut hit);
            assert_eq!(y[i], hit[0] as u8);
        }
    }

    #[test]
    fn any_subrange_equals_the_slice_of_the_whole() {
        let n = 3 * BLOCK_ROWS as usize;
        let mut x = vec![0.0; 6 * n];
        let mut y = vec![0; n];
        generate_rows(
            &params(),
            &HalfSphere,
            11,
            Domain::Dataset,
            0,
            &mut x,
            &mut y,
        );
        for (start, len) in [
            (0usize, 1usize),
            (4095, 2),
            (1000, 5000),
            (8191, 4097),
            (12287, 1),
        ] {
            let mut xs = vec![0.0; 6 * len];
            let mut ys = vec![0; len];
            generate_rows(
                &params(),
                &HalfSphere,
                11,
                Domain::Dataset,
                start as u64,
                &mut xs,
                &mut ys,
            );
            assert_eq!(xs, x[6 * start..6 * (start + len)]);
            assert_eq!(ys, y[start..start + len]);
        }
    }
}
