//! What accuracy costs in time: nanoseconds per shadow query and the error of the
//! answers, for every back end on one fixed set of segments, in the same run.
//!
//! Conventions. The segments are split into batches of [`TIMING_BATCH`] and run in
//! parallel on the current rayon pool (the command's `--threads`); the time is the
//! best of `repeats` passes over the whole set, divided by the number of segments
//! (so "ns per query" is an inverse throughput at that thread count). The error is
//! the mean squared error of the binary answers against the reference back end's
//! (the fraction that disagree), i.e. the MSE of the shadow-mask image the segments
//! form.

use crate::accel::Backend;
use crate::geometry::Ray;
use crate::visibility::Visibility;
use rayon::prelude::*;
use std::time::Instant;

/// Segments per `occluded` call when timing.
pub const TIMING_BATCH: usize = 4096;

/// A back end the evaluation times: a geometric one, the network, or the hybrid.
/// Serialised (and used as a JSON key) by its lowercase name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TimedBackend {
    /// Intel Embree 3.
    Embree,
    /// The pure-Rust BVH.
    Bvh,
    /// Brute force.
    Brute,
    /// The learned back end (network, skips, traced fallbacks).
    Neural,
    /// The network where confident, ray tracing the rest.
    Hybrid,
}

impl TimedBackend {
    /// The lowercase name (`"embree"`, …, `"hybrid"`).
    pub fn name(self) -> &'static str {
        match self {
            TimedBackend::Embree => "embree",
            TimedBackend::Bvh => "bvh",
            TimedBackend::Brute => "brute",
            TimedBackend::Neural => "neural",
            TimedBackend::Hybrid => "hybrid",
        }
    }
}

impl From<Backend> for TimedBackend {
    fn from(backend: Backend) -> Self {
        match backend {
            Backend::Embree => TimedBackend::Embree,
            Backend::Bvh => TimedBackend::Bvh,
            Backend::Brute => TimedBackend::Brute,
        }
    }
}

/// One back end's cost and error.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TimingRow {
    /// Which back end.
    pub backend: TimedBackend,
    /// Hybrid confidence τ, if any.
    pub confidence: Option<f32>,
    /// Nanoseconds per query (best pass).
    pub ns_per_query: f64,
    /// Fraction of answers that differ from the reference (shadow-mask MSE).
    pub mask_mse: f64,
    /// Fraction of segments ray traced (hybrid and neural fallbacks), if known.
    pub traced_fraction: Option<f64>,
}

/// Time `backend` over `segments`; returns ns per query and the answers.
pub fn time_queries(
    backend: &dyn Visibility,
    segments: &[Ray],
    repeats: usize,
) -> (f64, Vec<bool>) {
    let mut answers = vec![false; segments.len()];
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        answers
            .par_chunks_mut(TIMING_BATCH)
            .zip(segments.par_chunks(TIMING_BATCH))
            .for_each(|(out, batch)| backend.occluded(batch, out));
        best = best.min(start.elapsed().as_secs_f64());
    }
    (best * 1e9 / segments.len().max(1) as f64, answers)
}

/// Fraction of positions where `a` and `b` differ.
pub fn disagreement(a: &[bool], b: &[bool]) -> f64 {
    assert_eq!(a.len(), b.len());
    if a.is_empty() {
        return 0.0;
    }
    a.iter().zip(b).filter(|(x, y)| x != y).count() as f64 / a.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{Geometry, Sphere};
    use glam::Vec3;

    #[test]
    fn timing_returns_the_back_ends_answers_and_a_positive_time() {
        let tracer = BruteForce::new(&Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            }],
            ..Geometry::default()
        });
        let segments: Vec<Ray> = (0..10_000)
            .map(|i| {
                let x = (i % 100) as f32 / 50.0 - 1.0;
                let y = (i / 100) as f32 / 50.0 - 1.0;
                Ray::with_t_max(Vec3::new(x, y, -2.0), Vec3::Z, 4.0)
            })
            .collect();
        let (ns, answers) = time_queries(&tracer, &segments, 2);
        assert!(ns > 0.0 && ns.is_finite());
        let mut expected = vec![false; segments.len()];
        tracer.occluded(&segments, &mut expected);
        assert_eq!(answers, expected);
        assert_eq!(disagreement(&answers, &expected), 0.0);
        assert_eq!(disagreement(&[true, false], &[false, false]), 0.5);
    }
}
