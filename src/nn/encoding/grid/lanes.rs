//! The grid lookup across [`LANES`] points at once: the production inference
//! and training forward pass of [`super::encode_grid`] for the specialised
//! feature counts.
//!
//! Contract. For every point, [`corner_lanes`] gives the eight corner indices and
//! trilinear weights that [`super::corners`] gives, bit for bit, and
//! [`interpolate_lanes`] the sums `Σ_c w_c · table[vertex_c]` from 0 with the
//! corners in order, one multiply and one add per term, as the scalar
//! [`super::corner_sum`] does: so the encoding is the same bits as the scalar
//! lookup, at every instruction set level (plain loops of correctly rounded
//! operations, compiled per level by [`crate::multiversion!`]).
//!
//! Why lanes. The scalar lookup computes one point's corners, then reads them:
//! the hash arithmetic of one point and the table reads of the next wait on each
//! other. Here the points are first laid out by coordinate ([`PointLanes`], once
//! for all levels), each step of the corner computation runs over a block of
//! [`LANES`] points (vector lanes), and the block's `8 · LANES` table reads are
//! independent of one another, so they overlap in the memory system.

use super::{Destination, GridLevel, PRIMES};
use glam::Vec3;
use std::cell::RefCell;

/// Points per block: one AVX2 register of f32.
pub const LANES: usize = 8;

/// Corners of a grid cell.
pub const CORNERS: usize = 8;

/// A block of up to [`LANES`] points, by coordinate; lanes past the block's
/// points hold the origin (their results are computed and dropped).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PointLanes {
    /// The points' x coordinates.
    pub x: [f32; LANES],
    /// Their y coordinates.
    pub y: [f32; LANES],
    /// Their z coordinates.
    pub z: [f32; LANES],
}

impl PointLanes {
    /// The block of `points` (at most [`LANES`]).
    pub fn load(points: &[Vec3]) -> PointLanes {
        debug_assert!(points.len() <= LANES);
        let mut block = PointLanes::default();
        for (lane, point) in points.iter().enumerate() {
            block.x[lane] = point.x;
            block.y[lane] = point.y;
            block.z[lane] = point.z;
        }
        block
    }
}

/// `points` in blocks of [`LANES`] into `blocks` (resized), the last block padded.
pub fn load_blocks(points: &[Vec3], blocks: &mut Vec<PointLanes>) {
    blocks.clear();
    blocks.extend(points.chunks(LANES).map(PointLanes::load));
}

/// A block's corners at one level: `indices[c][lane]` and `weights[c][lane]` for
/// corner `c` = `(c & 1, c >> 1 & 1, c >> 2)` above the cell's lowest vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CornerLanes {
    /// Entry index of each corner in the level.
    pub indices: [[u32; LANES]; CORNERS],
    /// Trilinear weight of each corner.
    pub weights: [[f32; LANES]; CORNERS],
}

impl Default for CornerLanes {
    fn default() -> CornerLanes {
        CornerLanes {
            indices: [[0; LANES]; CORNERS],
            weights: [[0.0; LANES]; CORNERS],
        }
    }
}

/// One axis of a block at one level: each lane's cell coordinate and its two
/// linear weights (`1 − f` for the near vertex, `f` for the far one).
#[inline(always)]
fn axis_lanes(level: &GridLevel, coordinates: &[f32; LANES]) -> ([u32; LANES], [[f32; LANES]; 2]) {
    let n = level.resolution as f32;
    let half = 0.5 * n;
    let last = level.resolution as i32 - 1;
    let mut cells = [0u32; LANES];
    let mut weights = [[0.0f32; LANES]; 2];
    for lane in 0..LANES {
        // [−1, 1] → [0, N], clamped as glam's `clamp` does (`max` then `min`,
        // each a compare-and-select, so NaN goes to 0).
        let g = (coordinates[lane] + 1.0) * half;
        let g = if g > 0.0 { g } else { 0.0 };
        let g = if g < n { g } else { n };
        // The cell stops at N − 1 so that its far corner exists; g ∈ [0, N] with
        // N ≤ 2²⁰, so the signed conversion is the scalar path's unsigned one.
        let cell = (g as i32).min(last);
        cells[lane] = cell as u32;
        let fraction = g - cell as f32;
        weights[0][lane] = 1.0 - fraction;
        weights[1][lane] = fraction;
    }
    (cells, weights)
}

/// The corners of every lane of `points` at `level` (module contract).
#[inline(always)]
pub fn corner_lanes(level: &GridLevel, points: &PointLanes) -> CornerLanes {
    let (cell_x, weight_x) = axis_lanes(level, &points.x);
    let (cell_y, weight_y) = axis_lanes(level, &points.y);
    let (cell_z, weight_z) = axis_lanes(level, &points.z);
    // Per axis and offset o ∈ {0, 1}, the term the vertex `cell + o` adds to the
    // index: hashed, `(cell + o) · prime` (combined by xor, then masked);
    // dense, `(cell + o) · side^axis` (combined by sums, which never overflow:
    // a dense level has fewer than 2²⁶ entries).
    let side = level.resolution + 1;
    let factors = if level.hashed {
        PRIMES
    } else {
        [1, side, side.wrapping_mul(side)]
    };
    let mut terms = [[[0u32; LANES]; 2]; 3];
    for ((axis_terms, cells), factor) in terms.iter_mut().zip([cell_x, cell_y, cell_z]).zip(factors)
    {
        for (offset, offset_terms) in axis_terms.iter_mut().enumerate() {
            for (term, cell) in offset_terms.iter_mut().zip(cells) {
                *term = (cell + offset as u32).wrapping_mul(factor);
            }
        }
    }
    let mask = (level.entries as u32).wrapping_sub(1);
    let mut corners = CornerLanes::default();
    for c in 0..CORNERS {
        let (ox, oy, oz) = (c & 1, (c >> 1) & 1, c >> 2);
        for lane in 0..LANES {
            let (tx, ty, tz) = (terms[0][ox][lane], terms[1][oy][lane], terms[2][oz][lane]);
            corners.indices[c][lane] = if level.hashed {
                (tx ^ ty ^ tz) & mask
            } else {
                tx.wrapping_add(ty).wrapping_add(tz)
            };
            // The scalar path's 1 · w_x · w_y · w_z, whose first product is exact.
            corners.weights[c][lane] = weight_x[ox][lane] * weight_y[oy][lane] * weight_z[oz][lane];
        }
    }
    corners
}

/// Each lane's `F` features at one level: `Σ_c w_c · level_table[vertex_c]`
/// (module contract), `sums[f][lane]`.
#[inline(always)]
pub fn interpolate_lanes<const F: usize>(
    level_table: &[f32],
    corners: &CornerLanes,
) -> [[f32; LANES]; F] {
    let mut sums = [[0.0f32; LANES]; F];
    for (indices, weights) in corners.indices.iter().zip(&corners.weights) {
        for lane in 0..LANES {
            let start = indices[lane] as usize * F;
            let entry = &level_table[start..start + F];
            for f in 0..F {
                sums[f][lane] += weights[lane] * entry[f];
            }
        }
    }
    sums
}

/// Where each point's grid features start in the encoded rows (before the
/// level's `l · F`): `row · stride + column + k · per_point` for point `k` of
/// `row`, for `count` points.
pub(super) fn point_offsets(layout: &Destination, count: usize, offsets: &mut Vec<usize>) {
    offsets.clear();
    let rows = count / layout.points.max(1);
    for row in 0..rows {
        let first = row * layout.stride + layout.column;
        offsets.extend((0..layout.points).map(|k| first + k * layout.per_point));
    }
    debug_assert_eq!(offsets.len(), count);
}

/// Write a block's sums into `out` at `offsets` (the block's points' offsets,
/// [`point_offsets`], plus the level's first column), for its live lanes.
#[inline(always)]
pub fn write_lanes<const F: usize>(
    sums: &[[f32; LANES]; F],
    offsets: &[usize],
    level_column: usize,
    out: &mut [f32],
) {
    for (lane, &offset) in offsets.iter().enumerate() {
        let first = offset + level_column;
        for f in 0..F {
            out[first + f] = sums[f][lane];
        }
    }
}

/// Every block's corners at `level` into `corners` (one per block): the AVX2
/// kernel where the active instruction set level has it, else the plain loop.
pub fn corners_of_blocks(level: &GridLevel, blocks: &[PointLanes], corners: &mut [CornerLanes]) {
    debug_assert_eq!(blocks.len(), corners.len());
    #[cfg(target_arch = "x86_64")]
    if avx2::available() {
        // SAFETY: the active level has AVX2 and FMA.
        unsafe { avx2::corners_of_blocks(level, blocks, corners) };
        return;
    }
    for (block_corners, block) in corners.iter_mut().zip(blocks) {
        *block_corners = corner_lanes(level, block);
    }
}

/// Every block's features at one level from its corners, written into `out` at
/// the blocks' point `offsets` plus `level_column` (the level's `l · F`): the
/// AVX2 kernel where the active level has it, else the plain loop; the same
/// bits either way.
pub fn interpolate_blocks<const F: usize>(
    level_table: &[f32],
    corners: &[CornerLanes],
    offsets: &[usize],
    level_column: usize,
    out: &mut [f32],
) {
    debug_assert_eq!(corners.len(), offsets.len().div_ceil(LANES));
    #[cfg(target_arch = "x86_64")]
    if avx2::available() {
        // SAFETY: the active level has AVX2 and FMA.
        unsafe { avx2::interpolate_blocks::<F>(level_table, corners, offsets, level_column, out) };
        return;
    }
    for (block_corners, block_offsets) in corners.iter().zip(offsets.chunks(LANES)) {
        let sums = interpolate_lanes::<F>(level_table, block_corners);
        write_lanes::<F>(&sums, block_offsets, level_column, out);
    }
}

/// The buffers of one lookup: the points' blocks, each point's output offset
/// and one level's corners of every block.
#[derive(Default)]
struct Scratch {
    blocks: Vec<PointLanes>,
    offsets: Vec<usize>,
    corners: Vec<CornerLanes>,
}

thread_local! {
    /// [`encode_lanes`]'s buffers, kept between calls (no allocation in steady
    /// state).
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// [`super::encode_grid`] in lanes for `features` ∈ {1, 2, 4, 8}: `false`, and
/// nothing written, for any other count. Level-major (a level's table stays in
/// cache while it is read); per level, first every block's corners, then the
/// reads and sums, so that the reads of many blocks are in flight together.
pub(super) fn encode_lanes(
    features: u32,
    levels: &[GridLevel],
    points: &[Vec3],
    table: &[f32],
    out: &mut [f32],
    layout: Destination,
) -> bool {
    let run = match features {
        1 => interpolate_blocks::<1>,
        2 => interpolate_blocks::<2>,
        4 => interpolate_blocks::<4>,
        8 => interpolate_blocks::<8>,
        _ => return false,
    };
    let features = features as usize;
    SCRATCH.with(|scratch| {
        let Scratch {
            blocks,
            offsets,
            corners,
        } = &mut *scratch.borrow_mut();
        load_blocks(points, blocks);
        point_offsets(&layout, points.len(), offsets);
        corners.resize(blocks.len(), CornerLanes::default());
        for (l, level) in levels.iter().enumerate() {
            let level_table = &table[level.offset..level.offset + level.entries * features];
            corners_of_blocks(level, blocks, corners);
            run(level_table, corners, offsets, l * features, out);
        }
    });
    true
}

/// The AVX2 kernels of [`corner_lanes`] and [`interpolate_lanes`]: the same
/// operations in the same order, one lane per point, so the same bits (no fused
/// multiply-adds; the gathers read what the plain loads read).
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{write_lanes, CornerLanes, GridLevel, PointLanes, CORNERS, LANES, PRIMES};
    use std::arch::x86_64::*;

    /// Whether the active instruction set level has AVX2 and FMA.
    pub fn available() -> bool {
        crate::support::isa::active() >= crate::support::isa::Isa::Avx2
    }

    /// One axis: the lanes' cells and their near and far weights (the plain
    /// `axis_lanes`, step for step: `maxps`/`minps` are its compare-and-selects).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn axis(level: &GridLevel, coordinates: &[f32; LANES]) -> (__m256i, [__m256; 2]) {
        let n = _mm256_set1_ps(level.resolution as f32);
        let half = _mm256_set1_ps(0.5 * level.resolution as f32);
        let last = _mm256_set1_epi32(level.resolution as i32 - 1);
        let one = _mm256_set1_ps(1.0);
        let g = _mm256_mul_ps(
            _mm256_add_ps(_mm256_loadu_ps(coordinates.as_ptr()), one),
            half,
        );
        let g = _mm256_min_ps(_mm256_max_ps(g, _mm256_setzero_ps()), n);
        let cell = _mm256_min_epi32(_mm256_cvttps_epi32(g), last);
        let fraction = _mm256_sub_ps(g, _mm256_cvtepi32_ps(cell));
        (cell, [_mm256_sub_ps(one, fraction), fraction])
    }

    /// [`super::corner_lanes`] in AVX2.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn corner_lanes(level: &GridLevel, points: &PointLanes) -> CornerLanes {
        let cells = [
            axis(level, &points.x),
            axis(level, &points.y),
            axis(level, &points.z),
        ];
        let side = level.resolution + 1;
        let factors = if level.hashed {
            PRIMES
        } else {
            [1, side, side.wrapping_mul(side)]
        };
        let mut terms = [[_mm256_setzero_si256(); 2]; 3];
        for axis in 0..3 {
            for offset in 0..2 {
                let vertex = _mm256_add_epi32(cells[axis].0, _mm256_set1_epi32(offset));
                terms[axis][offset as usize] =
                    _mm256_mullo_epi32(vertex, _mm256_set1_epi32(factors[axis] as i32));
            }
        }
        let mask = _mm256_set1_epi32((level.entries as u32).wrapping_sub(1) as i32);
        let mut corners = CornerLanes::default();
        for c in 0..CORNERS {
            let (ox, oy, oz) = (c & 1, (c >> 1) & 1, c >> 2);
            let (tx, ty, tz) = (terms[0][ox], terms[1][oy], terms[2][oz]);
            let index = if level.hashed {
                _mm256_and_si256(_mm256_xor_si256(_mm256_xor_si256(tx, ty), tz), mask)
            } else {
                _mm256_add_epi32(_mm256_add_epi32(tx, ty), tz)
            };
            let weight = _mm256_mul_ps(
                _mm256_mul_ps(cells[0].1[ox], cells[1].1[oy]),
                cells[2].1[oz],
            );
            _mm256_storeu_si256(corners.indices[c].as_mut_ptr().cast(), index);
            _mm256_storeu_ps(corners.weights[c].as_mut_ptr(), weight);
        }
        corners
    }

    /// [`super::corners_of_blocks`] in AVX2.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn corners_of_blocks(
        level: &GridLevel,
        blocks: &[PointLanes],
        corners: &mut [CornerLanes],
    ) {
        for (block_corners, block) in corners.iter_mut().zip(blocks) {
            *block_corners = corner_lanes(level, block);
        }
    }

    /// [`super::interpolate_lanes`] in AVX2: per corner, the lanes' `F` floats
    /// gathered, times the weights, added to the sums.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn interpolate_lanes<const F: usize>(
        level_table: &[f32],
        corners: &CornerLanes,
    ) -> [[f32; LANES]; F] {
        // Indices are clamped onto the level's entries (a no-op for the corners
        // `corner_lanes` gives), so no gather reads outside `level_table`.
        let entries = level_table.len() / F;
        let limit = _mm256_set1_epi32(entries.saturating_sub(1) as i32);
        let width = _mm256_set1_epi32(F as i32);
        if F == 2 {
            let [first, second] = interpolate_pairs(level_table, corners, limit);
            let mut out = [[0.0f32; LANES]; F];
            _mm256_storeu_ps(out[0].as_mut_ptr(), first);
            _mm256_storeu_ps(out[1].as_mut_ptr(), second);
            return out;
        }
        let mut sums = [_mm256_setzero_ps(); F];
        for c in 0..CORNERS {
            let index = _mm256_min_epu32(
                _mm256_loadu_si256(corners.indices[c].as_ptr().cast()),
                limit,
            );
            let start = _mm256_mullo_epi32(index, width);
            let weight = _mm256_loadu_ps(corners.weights[c].as_ptr());
            for (f, sum) in sums.iter_mut().enumerate() {
                let values = _mm256_i32gather_ps::<4>(level_table.as_ptr().add(f), start);
                *sum = _mm256_add_ps(*sum, _mm256_mul_ps(weight, values));
            }
        }
        let mut out = [[0.0f32; LANES]; F];
        for (row, sum) in out.iter_mut().zip(sums) {
            _mm256_storeu_ps(row.as_mut_ptr(), sum);
        }
        out
    }

    /// [`interpolate_lanes`] for two features: each entry's pair loaded as one
    /// 64-bit element, two lanes to a 128-bit half (eight plain loads per corner:
    /// on Zen 4 they beat the microcoded gathers 2 to 1), then split into the
    /// features' lanes. One register takes lanes 0, 1, 4, 5 and the other 2, 3,
    /// 6, 7, so that one `shufps` per feature puts every lane back in place.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn interpolate_pairs(
        level_table: &[f32],
        corners: &CornerLanes,
        limit: __m256i,
    ) -> [__m256; 2] {
        let base = level_table.as_ptr().cast::<i64>();
        let mut sums = [_mm256_setzero_ps(); 2];
        for c in 0..CORNERS {
            let index = _mm256_min_epu32(
                _mm256_loadu_si256(corners.indices[c].as_ptr().cast()),
                limit,
            );
            let mut lanes = [0u32; LANES];
            _mm256_storeu_si256(lanes.as_mut_ptr().cast(), index);
            let pair = |lane: usize| base.add(lanes[lane] as usize).cast::<f64>();
            let two = |a: usize, b: usize| _mm_loadh_pd(_mm_load_sd(pair(a)), pair(b));
            let low = _mm256_set_m128d(two(4, 5), two(0, 1));
            let high = _mm256_set_m128d(two(6, 7), two(2, 3));
            let (low, high) = (_mm256_castpd_ps(low), _mm256_castpd_ps(high));
            let values = [
                _mm256_shuffle_ps::<0b10_00_10_00>(low, high),
                _mm256_shuffle_ps::<0b11_01_11_01>(low, high),
            ];
            let weight = _mm256_loadu_ps(corners.weights[c].as_ptr());
            for (sum, value) in sums.iter_mut().zip(values) {
                *sum = _mm256_add_ps(*sum, _mm256_mul_ps(weight, value));
            }
        }
        sums
    }

    /// [`super::interpolate_blocks`] in AVX2.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA, and `level_table` must hold at least one
    /// entry (`F` floats) with fewer than 2³¹ floats in all.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn interpolate_blocks<const F: usize>(
        level_table: &[f32],
        corners: &[CornerLanes],
        offsets: &[usize],
        level_column: usize,
        out: &mut [f32],
    ) {
        assert!(level_table.len() >= F && level_table.len() < 1 << 31);
        for (block_corners, block_offsets) in corners.iter().zip(offsets.chunks(LANES)) {
            let sums = interpolate_lanes::<F>(level_table, block_corners);
            write_lanes::<F>(&sums, block_offsets, level_column, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{corner_sum, corners, GridSpec};
    use super::*;
    use crate::sampling::rng::{stream, uniform_f32, Domain};
    use crate::support::isa::{available_levels, with_isa};

    /// Points inside, outside and on the grid's faces, and a NaN.
    fn hard_points() -> Vec<Vec3> {
        let mut rng = stream(5, Domain::Validation, 31);
        let mut points: Vec<Vec3> = (0..203)
            .map(|_| {
                let mut draw = || 2.6 * uniform_f32(&mut rng) - 1.3;
                Vec3::new(draw(), draw(), draw())
            })
            .collect();
        points.extend([
            Vec3::splat(-1.0),
            Vec3::splat(1.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(-0.0, 0.0, 0.999_999_9),
            Vec3::new(f32::NAN, 0.5, -2.0),
        ]);
        points
    }

    fn levels() -> Vec<GridLevel> {
        let spec = GridSpec {
            levels: 4,
            features: 2,
            base_resolution: 3,
            growth: 2.3,
            log2_table: 9,
            points: 1,
        };
        let levels = spec.level_layout();
        assert!(levels.iter().any(|l| l.hashed) && levels.iter().any(|l| !l.hashed));
        levels
    }

    /// `points` in blocks, and each block's corners at `level` by
    /// [`corners_of_blocks`] at the active instruction set level.
    fn block_corners(level: &GridLevel, points: &[Vec3]) -> Vec<CornerLanes> {
        let mut blocks = Vec::new();
        load_blocks(points, &mut blocks);
        let mut corners = vec![CornerLanes::default(); blocks.len()];
        corners_of_blocks(level, &blocks, &mut corners);
        corners
    }

    #[test]
    fn every_lane_gets_the_scalar_corners_bit_for_bit_at_every_instruction_set_level() {
        let points = hard_points();
        for isa in available_levels() {
            for level in levels() {
                let computed = with_isa(isa, || block_corners(&level, &points));
                for (block, chunk) in computed.iter().zip(points.chunks(LANES)) {
                    assert_eq!(*block, corner_lanes(&level, &PointLanes::load(chunk)));
                    for (lane, &x) in chunk.iter().enumerate() {
                        let (indices, weights) = corners(&level, x);
                        for c in 0..CORNERS {
                            assert_eq!(block.indices[c][lane], indices[c], "{isa:?} {level:?} {x}");
                            assert_eq!(
                                block.weights[c][lane].to_bits(),
                                weights[c].to_bits(),
                                "{isa:?} {level:?} {x} corner {c}"
                            );
                        }
                    }
                }
            }
        }
    }

    /// [`interpolate_blocks`] for `F` features against the scalar sums, at
    /// every instruction set level.
    fn check_sums<const F: usize>() {
        let points = hard_points();
        let mut rng = stream(6, Domain::WeightInit, F as u64);
        for level in levels() {
            let table: Vec<f32> = (0..level.entries * F)
                .map(|_| uniform_f32(&mut rng) - 0.5)
                .collect();
            let computed = block_corners(&level, &points);
            // Point p's F features at out[(F + 1)p + 1 …]: a gap column before each.
            let width = F + 1;
            let offsets: Vec<usize> = (0..points.len()).map(|p| width * p).collect();
            for isa in available_levels() {
                let mut out = vec![f32::NAN; width * points.len()];
                with_isa(isa, || {
                    interpolate_blocks::<F>(&table, &computed, &offsets, 1, &mut out)
                });
                for (p, &x) in points.iter().enumerate() {
                    let (indices, weights) = corners(&level, x);
                    let expected = corner_sum::<F>(&table, &indices, &weights);
                    let got = &out[width * p + 1..width * p + width];
                    assert!(
                        out[width * p].is_nan(),
                        "{isa:?}: the gap column was written"
                    );
                    for f in 0..F {
                        assert_eq!(got[f].to_bits(), expected[f].to_bits(), "{isa:?} F={F} {x}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_lane_sums_are_the_scalar_sums_at_every_instruction_set_level() {
        // 2: the paired loads; 1 and 4: the gathers.
        check_sums::<1>();
        check_sums::<2>();
        check_sums::<4>();
    }

    #[test]
    fn the_dispatched_lookup_writes_the_scalar_lookups_bits_at_every_instruction_set_level() {
        // Rows of 3 points (the last block partly padded), the grid's columns
        // between a spare column either side.
        let points = hard_points();
        let points = &points[..points.len() / 3 * 3];
        let level_list = levels();
        let features = 2;
        let per_point = level_list.len() * features;
        let layout = Destination {
            stride: 3 * per_point + 2,
            column: 1,
            per_point,
            points: 3,
        };
        let table: Vec<f32> = (0..level_list.last().map_or(0, |l| l.offset + l.entries * 2))
            .map(|i| ((i * 7 % 23) as f32 - 11.0) / 13.0)
            .collect();
        let rows = points.len() / 3;
        let mut expected = vec![f32::NAN; rows * layout.stride];
        for (p, &x) in points.iter().enumerate() {
            let (row, k) = (p / 3, p % 3);
            for (l, level) in level_list.iter().enumerate() {
                let (indices, weights) = corners(level, x);
                let sums = corner_sum::<2>(&table[level.offset..], &indices, &weights);
                let first = row * layout.stride + 1 + k * per_point + l * features;
                expected[first..first + 2].copy_from_slice(&sums);
            }
        }
        let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        for isa in available_levels() {
            let mut out = vec![f32::NAN; rows * layout.stride];
            let handled = with_isa(isa, || {
                encode_lanes(2, &level_list, points, &table, &mut out, layout)
            });
            assert!(handled);
            assert_eq!(bits(&out), bits(&expected), "{isa:?}");
        }
        // A feature count without lanes is left to the caller.
        let mut out = vec![0.0; rows * layout.stride];
        assert!(!encode_lanes(
            3,
            &level_list,
            points,
            &table,
            &mut out,
            layout
        ));
    }
}
