//! The grid's lookup of one level in two phases, for the inference profile
//! (`crate::eval::inference_profile`): first every block's eight corner indices
//! (dense or hashed) and trilinear weights, then the table gathers and the
//! interpolation from them.
//!
//! Contract. [`point_blocks`], then [`level_corners`] and [`interpolate_level`]
//! for each level write exactly the floats, bit for bit, that
//! [`super::encode_grid`] writes: the same lane functions ([`super::lanes`]) on
//! the same blocks of points. The production path keeps the phases fused; this
//! split exists so that each phase can be timed on its own.

use super::lanes::{
    corners_of_blocks, interpolate_blocks, load_blocks, point_offsets, CornerLanes, PointLanes,
    LANES,
};
use super::{corner_sum_into, corners, Destination, GridLevel, GridSpec};
use glam::Vec3;

/// The points' blocks and output offsets the two phases share.
#[derive(Clone, Debug, Default)]
pub struct PointBlocks {
    /// The points in blocks of [`LANES`], the last padded.
    blocks: Vec<PointLanes>,
    /// Each point's first grid column in the encoded rows.
    offsets: Vec<usize>,
    /// Each block's corners at the level being looked up.
    corners: Vec<CornerLanes>,
}

/// The blocks of `points` (`n × P`, rows of `spec.points`) and where their
/// features go in `out` (`n × stride`, the grid's first column `column`).
pub fn point_blocks(
    spec: &GridSpec,
    levels: &[GridLevel],
    points: &[Vec3],
    (stride, column): (usize, usize),
    blocks: &mut PointBlocks,
) {
    let layout = destination(spec, levels, stride, column);
    load_blocks(points, &mut blocks.blocks);
    point_offsets(&layout, points.len(), &mut blocks.offsets);
    blocks
        .corners
        .resize(blocks.blocks.len(), CornerLanes::default());
}

/// Where encode_grid puts each point's features.
fn destination(spec: &GridSpec, levels: &[GridLevel], stride: usize, column: usize) -> Destination {
    Destination {
        stride,
        column,
        per_point: levels.len() * spec.features as usize,
        points: spec.points as usize,
    }
}

/// Every block's corner indices into `level`'s entries and trilinear weights
/// (the production [`corners_of_blocks`]).
pub fn level_corners(level: &GridLevel, blocks: &mut PointBlocks) {
    corners_of_blocks(level, &blocks.blocks, &mut blocks.corners);
}

/// Level `level_index`'s features of every point from the corners of
/// [`level_corners`]: the gathers from `table` (the whole grid's) and the
/// interpolation (the production [`interpolate_blocks`]), into the columns
/// [`super::encode_grid`] gives that level in `out`.
pub fn interpolate_level(
    spec: &GridSpec,
    levels: &[GridLevel],
    level_index: usize,
    blocks: &PointBlocks,
    table: &[f32],
    out: &mut [f32],
) {
    let level = &levels[level_index];
    let features = spec.features as usize;
    let level_table = &table[level.offset..level.offset + level.entries * features];
    let (corners, offsets) = (&blocks.corners[..], &blocks.offsets[..]);
    let column = level_index * features;
    // The feature counts encode_grid runs in lanes, alike.
    match features {
        1 => interpolate_blocks::<1>(level_table, corners, offsets, column, out),
        2 => interpolate_blocks::<2>(level_table, corners, offsets, column, out),
        4 => interpolate_blocks::<4>(level_table, corners, offsets, column, out),
        8 => interpolate_blocks::<8>(level_table, corners, offsets, column, out),
        _ => interpolate_any(features, level, level_index, blocks, table, out),
    }
}

/// [`interpolate_level`] for a feature count without a lane instance: the scalar
/// lookup encode_grid uses for it, from each point's own corners.
fn interpolate_any(
    features: usize,
    level: &GridLevel,
    l: usize,
    blocks: &PointBlocks,
    table: &[f32],
    out: &mut [f32],
) {
    for (points, offsets) in blocks.blocks.iter().zip(blocks.offsets.chunks(LANES)) {
        for (lane, &offset) in offsets.iter().enumerate() {
            let x = Vec3::new(points.x[lane], points.y[lane], points.z[lane]);
            let (indices, weights) = corners(level, x);
            let first = offset + l * features;
            corner_sum_into(
                &table[level.offset..],
                &indices,
                &weights,
                &mut out[first..first + features],
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::lanes::CORNERS;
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
            let mut blocks = PointBlocks::default();
            point_blocks(&spec, &levels, &points, (stride, 1), &mut blocks);
            for (index, level) in levels.iter().enumerate() {
                level_corners(level, &mut blocks);
                for (corners, points) in blocks.corners.iter().zip(&blocks.blocks) {
                    for c in 0..CORNERS {
                        assert!(corners.indices[c]
                            .iter()
                            .all(|&i| (i as usize) < level.entries));
                    }
                    for lane in 0..LANES {
                        let total: f32 = (0..CORNERS).map(|c| corners.weights[c][lane]).sum();
                        assert!(
                            (total - 1.0).abs() < 1e-5,
                            "{points:?}: weights sum to {total}"
                        );
                    }
                }
                interpolate_level(&spec, &levels, index, &blocks, &table, &mut split);
            }
            let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&split), bits(&fused), "F = {features}");
        }
    }
}
