//! Batched shadow-segment visibility.
//!
//! A *segment* is a [`Ray`] with a unit direction whose `t_max` is the distance to
//! the light point already shortened by the relative factor
//! `crate::geometry::spawn::SHADOW_SEGMENT_SHRINK`, and whose origin has already been offset
//! off the surface it leaves. The answer for segment `i` is `occluded[i] = true`
//! when the occluder blocks it: this is the dataset label `y = 1` ("the ray hits the
//! object"); `false` (`y = 0`) means it reaches the light. Invalid segments (see
//! [`Ray::is_valid`]) are answered `false`.
//!
//! Calls are made from many threads at once, one batch per call; implementations
//! must not start threads of their own. The batch is the unit of work so that
//! Embree can use packets, and a network one matrix product per layer.

use crate::geometry::Ray;

/// Batched occlusion of segments. See the module docs for the conventions.
pub trait Visibility: Send + Sync {
    /// Short name of the back end (`"embree"`, `"bvh"`, `"brute"`, `"neural"`, …).
    fn name(&self) -> &str;

    /// Fill `occluded[i]` for `segments[i]`; the slices have equal lengths.
    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]);

    /// True when the answers come from the occluder's geometry, so that a
    /// segment which misses every primitive is never occluded and the caller may
    /// decide it visible without asking (a ray tracer). The provided `false` is
    /// that of a learned back end: it answers every segment through the sphere
    /// it was trained in, right or wrong, and must be asked about each.
    fn traces_geometry(&self) -> bool {
        false
    }

    /// How a back end that routes its segments (learned, hybrid) has answered
    /// them since its counts were last reset: asked the network, decided visible
    /// without it, or ray traced. `None` for a back end that only traces.
    fn routing(&self) -> Option<neural::QueryCounts> {
        None
    }

    /// Zero the counts [`Visibility::routing`] reports (nothing to do for a
    /// back end that keeps none).
    fn reset_routing(&self) {}

    /// The same for unbounded rays (`t_max = +∞`) given as columns: ray `i` has
    /// origin `(c[0][i], c[1][i], c[2][i])` and direction `(c[3][i], c[4][i],
    /// c[5][i])`; every column and `occluded` have equal lengths. This is the
    /// layout the Algorithm-1 sampler produces, so a back end that traces packets
    /// can fill them without a detour through [`Ray`]. The provided version builds
    /// rays (64 at a time, on the stack) and calls [`Visibility::occluded`]; the
    /// answers must be identical.
    fn occluded_columns(&self, columns: [&[f32]; 6], occluded: &mut [bool]) {
        const BATCH: usize = 64;
        let mut rays = [Ray::new(glam::Vec3::ZERO, glam::Vec3::Z); BATCH];
        for (start, answers) in (0..occluded.len())
            .step_by(BATCH)
            .zip(occluded.chunks_mut(BATCH))
        {
            for (i, ray) in rays[..answers.len()].iter_mut().enumerate() {
                *ray = column_ray(&columns, start + i);
            }
            self.occluded(&rays[..answers.len()], answers);
        }
    }
}

/// Unbounded ray `i` of origin/direction columns (the layout of
/// [`Visibility::occluded_columns`]).
pub fn column_ray(columns: &[&[f32]; 6], i: usize) -> Ray {
    Ray::new(
        glam::Vec3::new(columns[0][i], columns[1][i], columns[2][i]),
        glam::Vec3::new(columns[3][i], columns[4][i], columns[5][i]),
    )
}

pub mod hybrid;
pub mod neural;
