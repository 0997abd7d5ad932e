//! The grid as a part of an encoding ([`EncodingPart`]): its table is its
//! parameters, initialised uniform in ±10⁻⁴; the training forward pass keeps the
//! rows' chord points; the backward pass adds `∂L/∂table` level by level
//! ([`accumulate_level`], levels in parallel) and lists the entries the batch
//! read; the optimiser step is lazy Adam over exactly those entries
//! ([`StepFactors::apply_touched`]); the model file holds one tensor per level,
//! `encoding.grid.levels.{l}` `[entries, features]`; inference is the training
//! forward pass on the trained table.

use super::{accumulate_level, chord_point_rows, encode_grid, GradientPart, GridLevel, GridSpec};
use crate::geometry::Ray;
use crate::nn::adam::{StepFactors, TouchedEntries};
use crate::nn::encoding::part::{
    AdamSlices, BlockGradient, Columns, EncodingPart, InferencePart, PartTensor,
};
use crate::sampling::rng::{uniform_f32, Pcg32};
use glam::Vec3;
use rayon::prelude::*;

/// A grid of shape `spec` along the chords of the sphere of radius `radius`.
#[derive(Clone, Debug, PartialEq)]
pub struct GridPart {
    /// The grid's shape.
    pub spec: GridSpec,
    /// The bounding sphere's radius (the chord's).
    pub radius: f32,
    /// Its levels, coarsest first ([`GridSpec::level_layout`]).
    levels: Vec<GridLevel>,
}

impl GridPart {
    /// The part for `spec` in a sphere of radius `radius`.
    pub fn new(spec: GridSpec, radius: f32) -> GridPart {
        GridPart {
            spec,
            radius,
            levels: spec.level_layout(),
        }
    }

    /// The chord points of `raw`'s rows (`n × P`) in `storage` (resized).
    fn points<'a>(&self, raw: &[f32], storage: &'a mut Vec<f32>) -> &'a [Vec3] {
        let count = raw.len() / Ray::ROW * self.spec.points as usize;
        storage.resize(3 * count, 0.0);
        let points: &mut [Vec3] = bytemuck::cast_slice_mut(&mut storage[..]);
        chord_point_rows(&self.spec, raw, self.radius, points);
        points
    }

    /// The grid encoding of `raw` into `out`'s `columns`, the points kept in `storage`.
    fn encode_rows(
        &self,
        raw: &[f32],
        table: &[f32],
        out: &mut [f32],
        columns: Columns,
        storage: &mut Vec<f32>,
    ) {
        let points = self.points(raw, storage);
        encode_grid(
            &self.spec,
            &self.levels,
            points,
            table,
            out,
            columns.stride,
            columns.first,
        );
    }
}

impl EncodingPart for GridPart {
    fn width(&self) -> usize {
        self.spec.width()
    }

    fn parameter_count(&self) -> usize {
        self.spec.parameter_count()
    }

    fn initialise(&self, rng: &mut Pcg32, parameters: &mut [f32]) {
        // Uniform in ±10⁻⁴ (instant-ngp), entry by entry in table order.
        for value in parameters {
            *value = (2.0 * uniform_f32(rng) - 1.0) * 1e-4;
        }
    }

    fn forward(
        &self,
        raw: &[f32],
        parameters: &[f32],
        out: &mut [f32],
        columns: Columns,
        saved: &mut Vec<f32>,
        _scratch: &mut Vec<f32>,
    ) {
        // The chord points stay in `saved` for the backward pass.
        self.encode_rows(raw, parameters, out, columns, saved);
    }

    fn backward(
        &self,
        blocks: &[BlockGradient<'_>],
        columns: Columns,
        gradient: &mut [f32],
        touched: &mut TouchedEntries,
        parallel: bool,
    ) {
        touched.reset(self.levels.iter().map(|level| level.entries));
        // The blocks in order: their rows' chord points and ∂L/∂(encoded rows).
        let parts: Vec<GradientPart<'_>> = blocks
            .iter()
            .map(|block| GradientPart {
                points: bytemuck::cast_slice(block.saved),
                d_encoded: block.d_encoded,
            })
            .collect();
        // One disjoint slice of the table's gradient per level.
        let features = self.spec.features as usize;
        let mut rest = gradient;
        let mut work = Vec::with_capacity(self.levels.len());
        for (level, (flags, entries)) in self.levels.iter().zip(touched.groups_mut()) {
            let (slice, tail) = std::mem::take(&mut rest).split_at_mut(level.entries * features);
            work.push((slice, flags, entries));
            rest = tail;
        }
        let run = |(index, (slice, flags, entries)): (usize, LevelWork<'_>)| {
            accumulate_level(
                &self.spec,
                &self.levels,
                index,
                &parts,
                columns.stride,
                columns.first,
                slice,
                flags,
                entries,
            );
        };
        if parallel {
            work.into_par_iter().enumerate().for_each(run);
        } else {
            work.into_iter().enumerate().for_each(run);
        }
    }

    fn optimiser_step(
        &self,
        factors: &StepFactors,
        slices: AdamSlices<'_>,
        touched: &TouchedEntries,
        parallel: bool,
    ) {
        // Per level, disjoint slices of the four buffers and its touched entries.
        let features = self.spec.features as usize;
        let AdamSlices {
            mut parameters,
            mut gradients,
            mut first_moment,
            mut second_moment,
        } = slices;
        let mut work = Vec::with_capacity(self.levels.len());
        for (index, level) in self.levels.iter().enumerate() {
            let length = level.entries * features;
            let (p, p_rest) = std::mem::take(&mut parameters).split_at_mut(length);
            let (g, g_rest) = std::mem::take(&mut gradients).split_at_mut(length);
            let (m, m_rest) = std::mem::take(&mut first_moment).split_at_mut(length);
            let (v, v_rest) = std::mem::take(&mut second_moment).split_at_mut(length);
            work.push((index, p, g, m, v));
            (parameters, gradients, first_moment, second_moment) = (p_rest, g_rest, m_rest, v_rest);
        }
        // Lazy Adam: only the entries the step read (none listed: none).
        let run = |(index, p, g, m, v): LevelSlices<'_>| {
            if let (Some(flags), Some(entries)) =
                (touched.flags().get(index), touched.entries().get(index))
            {
                factors.apply_touched(flags, entries, features, p, g, m, v);
            }
        };
        if parallel {
            work.into_par_iter().for_each(run);
        } else {
            work.into_iter().for_each(run);
        }
    }

    fn tensors(&self) -> Vec<PartTensor> {
        let features = self.spec.features as usize;
        (self.levels.iter().enumerate())
            .map(|(l, level)| PartTensor {
                name: format!("encoding.grid.levels.{l}"),
                range: level.offset..level.offset + level.entries * features,
                shape: vec![level.entries, features],
            })
            .collect()
    }

    fn inference(&self, _parameters: &[f32]) -> Box<dyn InferencePart> {
        Box::new(self.clone())
    }
}

/// One grid level's share of the backward pass: its slice of the table's
/// gradient, its touched flags and its touched-entry list.
type LevelWork<'a> = (&'a mut [f32], &'a mut Vec<bool>, &'a mut Vec<u32>);

/// One grid level's slices of the optimiser's buffers, with its index.
type LevelSlices<'a> = (
    usize,
    &'a mut [f32],
    &'a mut [f32],
    &'a mut [f32],
    &'a mut [f32],
);

/// Inference is the training forward pass on the trained table, the chord
/// points in the caller's scratch.
impl InferencePart for GridPart {
    fn encode(
        &self,
        raw: &[f32],
        parameters: &[f32],
        out: &mut [f32],
        columns: Columns,
        scratch: &mut Vec<f32>,
    ) {
        self.encode_rows(raw, parameters, out, columns, scratch);
    }
}
