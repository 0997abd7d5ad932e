//! The grid's lookup of one level in two phases, for the inference profile
//! (`crate::eval::inference_profile`): first every point's eight corner indices
//! (dense or hashed) and trilinear weights, then the table gathers and the
//! interpolation from them.
//!
//! Contract. [`level_corners`] then [`interpolate_level`] for each level write
//! exactly the floats, bit for bit, that [`super::encode_grid`] writes: the same
//! corner computation ([`super::corners`]), the same sums `Σ_c w_c ·
//! table[vertex_c]` from 0 with the corners in order, one multiply and one add
//! per term. The production path keeps the phases fused; this split exists so
//! that each phase can be timed on its own.

use super::{corner_sum, corner_sum_into, corners, Destination, GridLevel, GridSpec};
use glam::Vec3;

/// Corners per point (a cell's eight vertices).
pub const CORNERS: usize = 8;

/// Every point's corner indices into `level`'s entries and its trilinear
/// weights, `CORNERS` of each per point, point after point (`indices` and
/// `weights` hold `CORNERS · points.len()` values).
pub fn level_corners(level: &GridLevel, points: &[Vec3], indices: &mut [u32], weights: &mut [f32]) {
    for ((&x, point_indices), point_weights) in points
        .iter()
        .zip(indices.chunks_exact_mut(CORNERS))
        .zip(weights.chunks_exact_mut(CORNERS))
    {
        let (corner_indices, corner_weights) = corners(level, x);
        point_indices.copy_from_slice(&corner_indices);
        point_weights.copy_from_slice(&corner_weights);
    }
}

/// Level `level_index`'s features of every row from the corners of
/// [`level_corners`] (rows of `spec.points` points each): the gathers from
/// `table` (the whole grid's) and the interpolation, into the columns
/// [`super::encode_grid`] gives that level in `out` (`n × stride`, the grid's
/// first column `column`).
#[allow(clippy::too_many_arguments)] // encode_grid's arguments, one level's corners
pub fn interpolate_level(
    spec: &GridSpec,
    levels: &[GridLevel],
    level_index: usize,
    indices: &[u32],
    weights: &[f32],
    table: &[f32],
    out: &mut [f32],
    stride: usize,
    column: usize,
) {
    let layout = Destination {
        stride,
        column,
        per_point: levels.len() * spec.features as usize,
        points: spec.points as usize,
    };
    let level = &levels[level_index];
    let corners = (indices, weights);
    // The feature counts encode_grid specialises, specialised alike.
    match spec.features {
        1 => interpolate::<1>(level, level_index, corners, table, out, layout),
        2 => interpolate::<2>(level, level_index, corners, table, out, layout),
        4 => interpolate::<4>(level, level_index, corners, table, out, layout),
        8 => interpolate::<8>(level, level_index, corners, table, out, layout),
        features => interpolate_any(
            features as usize,
            level,
            level_index,
            corners,
            table,
            out,
            layout,
        ),
    }
}

/// [`interpolate_level`] for `F` features.
fn interpolate<const F: usize>(
    level: &GridLevel,
    l: usize,
    (indices, weights): (&[u32], &[f32]),
    table: &[f32],
    out: &mut [f32],
    layout: Destination,
) {
    let level_table = &table[level.offset..level.offset + level.entries * F];
    let per_row = layout.points * CORNERS;
    for ((row_indices, row_weights), encoded) in indices
        .chunks_exact(per_row)
        .zip(weights.chunks_exact(per_row))
        .zip(out.chunks_exact_mut(layout.stride))
    {
        for (k, (point_indices, point_weights)) in row_indices
            .chunks_exact(CORNERS)
            .zip(row_weights.chunks_exact(CORNERS))
            .enumerate()
        {
            let first = layout.column + k * layout.per_point + l * F;
            encoded[first..first + F].copy_from_slice(&corner_sum::<F>(
                level_table,
                point_indices,
                point_weights,
            ));
        }
    }
}

/// [`interpolate`] for a feature count without its own instance.
fn interpolate_any(
    features: usize,
    level: &GridLevel,
    l: usize,
    (indices, weights): (&[u32], &[f32]),
    table: &[f32],
    out: &mut [f32],
    layout: Destination,
) {
    let per_row = layout.points * CORNERS;
    for ((row_indices, row_weights), encoded) in indices
        .chunks_exact(per_row)
        .zip(weights.chunks_exact(per_row))
        .zip(out.chunks_exact_mut(layout.stride))
    {
        for (k, (point_indices, point_weights)) in row_indices
            .chunks_exact(CORNERS)
            .zip(row_weights.chunks_exact(CORNERS))
            .enumerate()
        {
            let first = layout.column + k * layout.per_point + l * features;
            corner_sum_into(
                &table[level.offset..],
                point_indices,
                point_weights,
                &mut encoded[first..first + features],
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{chord_point_rows, encode_grid};
    use super::*;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

    /// Rows from points outside the unit sphere toward points inside it.
    fn rows(count: usize) -> Vec<f32> {
        let mut rng = stream(8, Domain::Validation, 2);
        let mut raw = Vec::new();
        for _ in 0..count {
            let mut draw = |scale: f32| scale * (2.0 * uniform_f32(&mut rng) - 1.0);
            let p = Vec3::new(3.0 + draw(0.5), draw(2.0), draw(2.0));
            let target = Vec3::new(draw(0.6), draw(0.6), draw(0.6));
            let omega = (target - p).normalize();
            raw.extend_from_slice(&[p.x, p.y, p.z, omega.x, omega.y, omega.z]);
        }
        raw
    }

    #[test]
    fn the_two_phases_write_the_fused_lookups_bits() {
        // Dense and hashed levels; specialised (2, 4) and general (3) feature counts.
        for (features, log2_table) in [(2, 6), (4, 7), (3, 8)] {
            let spec = GridSpec {
                levels: 3,
                features,
                base_resolution: 3,
                growth: 1.7,
                log2_table,
                points: 3,
            };
            let levels = spec.level_layout();
            assert!(levels.iter().any(|l| l.hashed) && levels.iter().any(|l| !l.hashed));
            let mut rng = stream(9, Domain::WeightInit, features as u64);
            let table: Vec<f32> = (0..spec.parameter_count())
                .map(|_| uniform_f32(&mut rng) - 0.5)
                .collect();
            let rows_count = 37;
            let raw = rows(rows_count);
            let mut points = vec![Vec3::ZERO; rows_count * 3];
            chord_point_rows(&spec, &raw, 1.0, &mut points);
            // The grid's columns sit after one spare column, before another.
            let stride = spec.width() + 2;
            let mut fused = vec![f32::NAN; rows_count * stride];
            encode_grid(&spec, &levels, &points, &table, &mut fused, stride, 1);
            let mut split = fused.clone();
            for column in split.chunks_exact_mut(stride) {
                column[1..stride - 1].fill(f32::NAN);
            }
            let mut indices = vec![0u32; points.len() * CORNERS];
            let mut weights = vec![0.0f32; points.len() * CORNERS];
            for (index, level) in levels.iter().enumerate() {
                level_corners(level, &points, &mut indices, &mut weights);
                assert!(indices.iter().all(|&i| (i as usize) < level.entries));
                for point_weights in weights.chunks_exact(CORNERS) {
                    let total: f32 = point_weights.iter().sum();
                    assert!((total - 1.0).abs() < 1e-5, "weights sum to {total}");
                }
                interpolate_level(
                    &spec, &levels, index, &indices, &weights, &table, &mut split, stride, 1,
                );
            }
            let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&split), bits(&fused), "F = {features}");
        }
    }
}
