//! A learned multi-resolution feature grid sampled at points along the chord
//! (instant-ngp's encoding, Müller et al. 2022, fed as N-BVH feeds it: at points
//! of the ray's segment through the bounding volume).
//!
//! Contract. The grid covers the cube [−1, 1]³ around the unit bounding sphere in
//! `L` levels. Level `l` has `N_l = ⌊N₀·bˡ⌋` cells per axis and `(N_l + 1)³`
//! vertices, each holding `F` learned features. A level whose vertices fit in the
//! table size `T = 2^log2_table` stores them densely (index
//! `x + (N+1)(y + (N+1)z)`); a finer one hashes them into `T` entries
//! (`(x·1 ⊕ y·2654435761 ⊕ z·805459861) mod T`, instant-ngp's primes), letting
//! the MLP resolve the collisions. A point's features at a level are the
//! trilinear interpolation of its cell's eight vertices.
//!
//! The points: the chord's two canonical points `a`, `b` ([`chord_points`]) and
//! `x_k = a + t_k(b − a)` for `t_k = k/(P − 1)`, `k = 0 … P − 1` (one point: the
//! chord's midpoint). Because `a`, `b` are in canonical order, so are the points,
//! and a segment and its reverse get the same features. The encoding of a row is
//! `P·L·F` floats, point-major: `[x₀: level 0 (F), level 1, …][x₁: …]…`.
//!
//! Parameters: one table of `Σ_l entries_l · F` floats, level-major, entry-major
//! (`table[offset_l + e·F + f]`), initialised uniform in ±10⁻⁴ (instant-ngp,
//! [`GridPart`]).
//!
//! Backward: the encoding is linear in the table, so `∂L/∂table[e]` is the sum
//! over rows, points and the corners that read `e` of `w_corner · ∂L/∂feature`.
//! [`accumulate_level`] adds one level's sum in a fixed order — row by row
//! through the batch, points and corners in order — and lists the entries it
//! touched (first touch first), so that the gradient is the same bits whatever
//! the number of threads (levels are independent and may run in parallel), and
//! the optimiser can update just those entries.
//!
//! As a part of an encoding (its parameters, forward and backward passes, lazy
//! Adam over the touched entries, file tensors, inference): [`part`]. The
//! forward lookup across a block of points at once, the scalar lookup's bits:
//! [`lanes`]. The lookup of one level in two phases (corners, then gathers and
//! interpolation), the same bits, for the inference profile: [`split`].

pub mod lanes;
pub mod part;
pub mod split;

pub use part::GridPart;

use super::chord::chord_points;
use crate::geometry::Ray;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// instant-ngp's spatial-hash primes (the first is 1: x is not scrambled).
const PRIMES: [u32; 3] = [1, 2_654_435_761, 805_459_861];

/// A grid's shape.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Levels `L`.
    pub levels: u32,
    /// Features per vertex and level `F`.
    pub features: u32,
    /// Cells per axis at the coarsest level `N₀`.
    pub base_resolution: u32,
    /// Growth of the resolution from level to level `b`.
    pub growth: f32,
    /// log₂ of the most entries a level stores (`T`).
    pub log2_table: u32,
    /// Points along the chord `P`.
    pub points: u32,
}

/// Where one level sits and how it is indexed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridLevel {
    /// Cells per axis `N_l`.
    pub resolution: u32,
    /// Entries stored (`(N_l + 1)³`, or `T` when hashed).
    pub entries: usize,
    /// First float of the level in the table.
    pub offset: usize,
    /// Whether vertices are hashed into `T` entries.
    pub hashed: bool,
}

impl GridSpec {
    /// Every level, coarsest first.
    pub fn level_layout(&self) -> Vec<GridLevel> {
        let table = 1usize << self.log2_table;
        let mut offset = 0;
        (0..self.levels)
            .map(|l| {
                // N_l = ⌊N₀ bˡ⌋ in f64: the same integer on every machine.
                let scale = (self.growth as f64).powi(l as i32);
                let resolution = ((self.base_resolution as f64 * scale).floor() as u32).max(1);
                let vertices = (resolution as u64 + 1).pow(3);
                let hashed = vertices > table as u64;
                let entries = if hashed { table } else { vertices as usize };
                let level = GridLevel {
                    resolution,
                    entries,
                    offset,
                    hashed,
                };
                offset += entries * self.features as usize;
                level
            })
            .collect()
    }

    /// Floats in the table.
    pub fn parameter_count(&self) -> usize {
        self.level_layout()
            .last()
            .map_or(0, |l| l.offset + l.entries * self.features as usize)
    }

    /// Width of the encoding `P·L·F`.
    pub fn width(&self) -> usize {
        (self.points * self.levels * self.features) as usize
    }

    /// Check the shape is usable (an input error naming the field otherwise).
    pub fn validate(&self) -> crate::Result<()> {
        let checks: [(&str, bool, &str); 6] = [
            ("levels", (1..=32).contains(&self.levels), "1 … 32"),
            ("features", (1..=16).contains(&self.features), "1 … 16"),
            (
                "base_resolution",
                (1..=4096).contains(&self.base_resolution),
                "1 … 4096",
            ),
            (
                "growth",
                self.growth.is_finite() && (1.0..=4.0).contains(&self.growth),
                "1 … 4",
            ),
            ("log2_table", (4..=26).contains(&self.log2_table), "4 … 26"),
            ("points", (1..=32).contains(&self.points), "1 … 32"),
        ];
        for (field, ok, range) in checks {
            if !ok {
                return Err(crate::Error::input(format!(
                    "grid encoding: `{field}` must be in {range} ({self:?})"
                )));
            }
        }
        let finest = self.level_layout().last().map_or(0, |l| l.resolution);
        if finest > 1 << 20 {
            return Err(crate::Error::input(format!(
                "grid encoding: the finest level has {finest} cells per axis, more than 2^20"
            )));
        }
        Ok(())
    }

    /// The chord parameters `t_k` of the points.
    fn point_parameters(&self) -> impl Iterator<Item = f32> {
        let points = self.points;
        (0..points).map(move |k| {
            if points == 1 {
                0.5
            } else {
                k as f32 / (points - 1) as f32
            }
        })
    }
}

/// The eight vertices around `x` (unit coordinates) at `level` and their
/// trilinear weights, corner `c` = `(c & 1, c >> 1 & 1, c >> 2)` above the cell's
/// lowest vertex.
#[inline(always)]
fn corners(level: &GridLevel, x: Vec3) -> ([u32; 8], [f32; 8]) {
    // [−1, 1] → [0, N] grid coordinates, clamped onto the grid; the cell index
    // stops at N − 1 so that its far corner exists.
    let n = level.resolution as f32;
    let g = ((x + 1.0) * (0.5 * n)).clamp(Vec3::ZERO, Vec3::splat(n));
    let last = level.resolution - 1;
    let cell = [
        (g.x as u32).min(last),
        (g.y as u32).min(last),
        (g.z as u32).min(last),
    ];
    let fraction = [
        g.x - cell[0] as f32,
        g.y - cell[1] as f32,
        g.z - cell[2] as f32,
    ];
    let side = level.resolution + 1;
    let mut indices = [0u32; 8];
    let mut weights = [0.0f32; 8];
    for c in 0..8 {
        let offset = [c & 1, (c >> 1) & 1, c >> 2];
        let vertex = [
            cell[0] + offset[0] as u32,
            cell[1] + offset[1] as u32,
            cell[2] + offset[2] as u32,
        ];
        indices[c] = if level.hashed {
            // The table size is a power of two: mod T is a mask.
            let hash = (vertex[0].wrapping_mul(PRIMES[0]))
                ^ (vertex[1].wrapping_mul(PRIMES[1]))
                ^ (vertex[2].wrapping_mul(PRIMES[2]));
            hash & (level.entries as u32 - 1)
        } else {
            vertex[0] + side * (vertex[1] + side * vertex[2])
        };
        // Trilinear weight: f on the far side of each axis, 1 − f on the near.
        let mut weight = 1.0;
        for axis in 0..3 {
            weight *= if offset[axis] == 1 {
                fraction[axis]
            } else {
                1.0 - fraction[axis]
            };
        }
        weights[c] = weight;
    }
    (indices, weights)
}

/// The points along one row's chord, in unit coordinates.
fn row_points(spec: &GridSpec, row: &[f32], radius: f32, points: &mut [Vec3]) {
    let [a, b] = chord_points(row, radius);
    for (point, t) in points.iter_mut().zip(spec.point_parameters()) {
        *point = a + t * (b - a);
    }
}

/// The points along the chord of every raw row (`n × 6`) into `points` (`n × P`),
/// in unit coordinates: what [`encode_grid`] and [`accumulate_level`] sample the
/// grid at.
pub fn chord_point_rows(spec: &GridSpec, raw: &[f32], radius: f32, points: &mut [Vec3]) {
    let count = spec.points as usize;
    debug_assert_eq!(points.len(), raw.len() / Ray::ROW * count);
    for (row, row_points_out) in raw
        .chunks_exact(Ray::ROW)
        .zip(points.chunks_exact_mut(count))
    {
        row_points(spec, row, radius, row_points_out);
    }
}

/// Write the grid encoding of every row into columns `column … column + P·L·F − 1`
/// of `out` (`n × stride`), from the rows' chord points (`n × P`,
/// [`chord_point_rows`]).
///
/// Level-major: one level at a time over all rows, so that a level's table stays
/// in cache while it is read; for 1, 2, 4 or 8 features, [`LANES`](lanes::LANES)
/// points at a time ([`lanes`]: the same bits as the scalar lookup).
pub fn encode_grid(
    spec: &GridSpec,
    levels: &[GridLevel],
    points: &[Vec3],
    table: &[f32],
    out: &mut [f32],
    stride: usize,
    column: usize,
) {
    let count = spec.points as usize;
    let layout = Destination {
        stride,
        column,
        per_point: levels.len() * spec.features as usize,
        points: count,
    };
    if !lanes::encode_lanes(spec.features, levels, points, table, out, layout) {
        encode_levels_any(spec.features as usize, levels, points, table, out, layout);
    }
}

/// Where a row's grid features go: `out[row · stride + column + k·per_point + l·F + f]`.
#[derive(Clone, Copy)]
struct Destination {
    stride: usize,
    column: usize,
    /// `L·F`: the floats of one point.
    per_point: usize,
    /// `P`.
    points: usize,
}

/// `Σ_c w_c · table[vertex_c]` over a point's corners in order, from 0, one
/// multiply and one add per term (`level_table` is the level's entries, `F`
/// floats each): the scalar reference the lane lookup ([`lanes`]) is tested
/// against.
#[cfg(test)]
pub(crate) fn corner_sum<const F: usize>(
    level_table: &[f32],
    indices: &[u32],
    weights: &[f32],
) -> [f32; F] {
    let mut sums = [0.0f32; F];
    for (&index, &weight) in indices.iter().zip(weights) {
        let entry = &level_table[index as usize * F..index as usize * F + F];
        for f in 0..F {
            sums[f] += weight * entry[f];
        }
    }
    sums
}

/// [`corner_sum`] for `slot.len()` features without their own instance,
/// written into `slot`.
#[inline(always)]
pub(crate) fn corner_sum_into(
    level_table: &[f32],
    indices: &[u32],
    weights: &[f32],
    slot: &mut [f32],
) {
    let features = slot.len();
    slot.fill(0.0);
    for (&index, &weight) in indices.iter().zip(weights) {
        let start = index as usize * features;
        for (value, &entry) in slot.iter_mut().zip(&level_table[start..start + features]) {
            *value += weight * entry;
        }
    }
}

/// [`encode_levels`] for a feature count without its own instance.
fn encode_levels_any(
    features: usize,
    levels: &[GridLevel],
    points: &[Vec3],
    table: &[f32],
    out: &mut [f32],
    layout: Destination,
) {
    for (l, level) in levels.iter().enumerate() {
        for (row_points, encoded) in points
            .chunks_exact(layout.points)
            .zip(out.chunks_exact_mut(layout.stride))
        {
            for (k, &x) in row_points.iter().enumerate() {
                let (indices, weights) = corners(level, x);
                let first = layout.column + k * layout.per_point + l * features;
                let level_table = &table[level.offset..];
                corner_sum_into(
                    level_table,
                    &indices,
                    &weights,
                    &mut encoded[first..first + features],
                );
            }
        }
    }
}

/// A batch part for [`accumulate_level`]: `n` rows' chord points and the gradient
/// of the loss with respect to their encoded input, `n × stride`.
#[derive(Clone, Copy, Debug)]
pub struct GradientPart<'a> {
    /// The rows' chord points (`n × P`, [`chord_point_rows`]).
    pub points: &'a [Vec3],
    /// ∂L/∂(encoded row); the grid's columns start at `column`.
    pub d_encoded: &'a [f32],
}

/// Add level `level_index`'s share of `∂L/∂table` to `gradient` (that level's
/// slice of the table's gradient, `entries · F` floats), from the `parts` in
/// order (see the module docs), marking each entry touched in `flags` and listing
/// it in `touched` the first time.
#[allow(clippy::too_many_arguments)] // the spec, the level, the batch and the outputs
pub fn accumulate_level(
    spec: &GridSpec,
    levels: &[GridLevel],
    level_index: usize,
    parts: &[GradientPart<'_>],
    stride: usize,
    column: usize,
    gradient: &mut [f32],
    flags: &mut [bool],
    touched: &mut Vec<u32>,
) {
    let level = &levels[level_index];
    let run =
        |features: usize, gradient: &mut [f32], flags: &mut [bool], touched: &mut Vec<u32>| {
            let per_point = levels.len() * features;
            let place = (stride, column + level_index * features, per_point);
            accumulate_rows(
                spec, level, features, parts, place, gradient, flags, touched,
            )
        };
    // Literal feature counts: the inlined body's inner loops get fixed lengths.
    match spec.features {
        1 => run(1, gradient, flags, touched),
        2 => run(2, gradient, flags, touched),
        4 => run(4, gradient, flags, touched),
        features => run(features as usize, gradient, flags, touched),
    }
}

/// [`accumulate_level`]'s loop over the rows; a row's `∂L/∂features` of point `k`
/// at this level start at `column + k·per_point` of its `d_encoded` row, with
/// `(stride, column, per_point)` = `place`.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // accumulate_level's arguments, resolved
fn accumulate_rows(
    spec: &GridSpec,
    level: &GridLevel,
    features: usize,
    parts: &[GradientPart<'_>],
    (stride, column, per_point): (usize, usize, usize),
    gradient: &mut [f32],
    flags: &mut [bool],
    touched: &mut Vec<u32>,
) {
    let count = spec.points as usize;
    for part in parts {
        for (points, d_row) in part
            .points
            .chunks_exact(count)
            .zip(part.d_encoded.chunks_exact(stride))
        {
            for (k, &x) in points.iter().enumerate() {
                // ∂L/∂features of point k at this level (F values).
                let start = column + k * per_point;
                let d = &d_row[start..start + features];
                let (indices, weights) = corners(level, x);
                for (&index, &weight) in indices.iter().zip(&weights) {
                    let entry = index as usize;
                    if !flags[entry] {
                        flags[entry] = true;
                        touched.push(index);
                    }
                    let slot = &mut gradient[entry * features..(entry + 1) * features];
                    for (g, &d) in slot.iter_mut().zip(d) {
                        *g += weight * d;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

    fn spec(log2_table: u32) -> GridSpec {
        GridSpec {
            levels: 3,
            features: 2,
            base_resolution: 2,
            growth: 2.0,
            log2_table,
            points: 3,
        }
    }

    fn rows(count: usize) -> Vec<f32> {
        let mut rng = stream(4, Domain::Validation, 9);
        let mut raw = Vec::new();
        for _ in 0..count {
            let p = Vec3::new(
                3.0,
                2.0 * uniform_f32(&mut rng) - 1.0,
                1.5 * uniform_f32(&mut rng),
            );
            let target = Vec3::new(
                0.0,
                1.2 * uniform_f32(&mut rng) - 0.6,
                uniform_f32(&mut rng) - 0.5,
            );
            let omega = (target - p).normalize();
            raw.extend_from_slice(&[p.x, p.y, p.z, omega.x, omega.y, omega.z]);
        }
        raw
    }

    #[test]
    fn layout_is_dense_where_the_vertices_fit_and_hashed_beyond() {
        // Resolutions 2, 4, 8: 27, 125, 729 vertices; T = 2⁸ = 256.
        let levels = spec(8).level_layout();
        assert_eq!(
            levels
                .iter()
                .map(|l| (l.resolution, l.entries, l.hashed))
                .collect::<Vec<_>>(),
            vec![(2, 27, false), (4, 125, false), (8, 256, true)]
        );
        assert_eq!(levels[1].offset, 27 * 2);
        assert_eq!(spec(8).parameter_count(), (27 + 125 + 256) * 2);
        assert_eq!(spec(8).width(), 3 * 3 * 2);
    }

    #[test]
    fn a_dense_level_interpolates_a_linear_field_exactly() {
        // Table entries f(v) = v_x + 2 v_y − 3 v_z (feature 0) in grid units: trilinear
        // interpolation reproduces a linear field, at any point.
        let spec = GridSpec {
            levels: 1,
            features: 1,
            base_resolution: 4,
            growth: 1.0,
            log2_table: 10,
            points: 1,
        };
        let levels = spec.level_layout();
        let side = 5u32;
        let table: Vec<f32> = (0..side.pow(3))
            .map(|i| {
                let (x, y, z) = (i % side, i / side % side, i / side / side);
                x as f32 + 2.0 * y as f32 - 3.0 * z as f32
            })
            .collect();
        let raw = rows(50);
        let mut out = vec![0.0f32; 50];
        let mut points = vec![Vec3::ZERO; 50];
        chord_point_rows(&spec, &raw, 1.0, &mut points);
        encode_grid(&spec, &levels, &points, &table, &mut out, 1, 0);
        for (row, value) in raw.chunks_exact(6).zip(&out) {
            let [a, b] = chord_points(row, 1.0);
            let g = ((a + b) * 0.5 + 1.0) * 2.0; // midpoint in grid units (N/2 = 2)
            let expected = g.x + 2.0 * g.y - 3.0 * g.z;
            assert!((value - expected).abs() < 1e-4, "{value} vs {expected}");
        }
    }

    #[test]
    fn backward_matches_central_differences_of_the_table() {
        // Dense and hashed levels; the encoding is linear in the table, so central
        // differences are exact up to rounding for any step.
        for log2_table in [12, 5] {
            let spec = spec(log2_table);
            let levels = spec.level_layout();
            let mut rng = stream(1, Domain::WeightInit, 5);
            let table: Vec<f32> = (0..spec.parameter_count())
                .map(|_| uniform_f32(&mut rng) - 0.5)
                .collect();
            let raw = rows(20);
            let mut points = vec![Vec3::ZERO; 20 * 3];
            chord_point_rows(&spec, &raw, 1.0, &mut points);
            let width = spec.width() + 4; // two spare columns either side
            let weights: Vec<f32> = (0..20 * width)
                .map(|i| ((i * 11 % 19) as f32 - 9.0) / 9.0)
                .collect();
            let loss = |table: &[f32]| -> f64 {
                let mut out = vec![0.0; 20 * width];
                encode_grid(&spec, &levels, &points, table, &mut out, width, 2);
                out.chunks_exact(width)
                    .zip(weights.chunks_exact(width))
                    .map(|(o, w)| {
                        o[2..width - 2]
                            .iter()
                            .zip(&w[2..width - 2])
                            .map(|(o, w)| (o * w) as f64)
                            .sum::<f64>()
                    })
                    .sum()
            };
            let mut gradient = vec![0.0f32; spec.parameter_count()];
            let part = GradientPart {
                points: &points,
                d_encoded: &weights,
            };
            for (index, level) in levels.iter().enumerate() {
                let range = level.offset..level.offset + level.entries * 2;
                let mut flags = vec![false; level.entries];
                let mut touched = Vec::new();
                accumulate_level(
                    &spec,
                    &levels,
                    index,
                    &[part],
                    width,
                    2,
                    &mut gradient[range],
                    &mut flags,
                    &mut touched,
                );
                // Exactly the flagged entries are listed, once each.
                assert_eq!(touched.len(), flags.iter().filter(|&&f| f).count());
            }
            let h = 0.25f32;
            for index in 0..table.len() {
                let (mut plus, mut minus) = (table.clone(), table.clone());
                plus[index] += h;
                minus[index] -= h;
                let numeric = (loss(&plus) - loss(&minus)) / (2.0 * h as f64);
                assert!(
                    (numeric - gradient[index] as f64).abs() < 1e-4 * (1.0 + numeric.abs()),
                    "T = 2^{log2_table}, entry {index}: {numeric} vs {}",
                    gradient[index]
                );
            }
        }
    }
}
