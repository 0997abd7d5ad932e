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
}

pub mod choice;
pub mod hybrid;
pub mod neural;
