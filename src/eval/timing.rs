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

use super::ground::{segments_to, GroundSettings};
use super::settings::{Backends, EvalSettings, ModelInfo};
use crate::accel::Backend;
use crate::geometry::Ray;
use crate::scene::Scene;
use crate::visibility::hybrid::HybridVisibility;
use crate::visibility::neural::NeuralVisibility;
use crate::visibility::Visibility;
use crate::Result;
use glam::Vec3;
use rayon::prelude::*;
use std::sync::Arc;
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
    // Best of the passes: the least disturbed by other work on the machine.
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

/// The timing query set: a `timing_resolution²` grid on the ground plane of
/// `ground` to each of the sweep's point lights, light after light.
pub fn timing_segments(ground: &GroundSettings, settings: &EvalSettings) -> Vec<Ray> {
    let mut grid = ground.clone();
    grid.resolution = settings.timing_resolution;
    let points = grid.points();
    let sweep = &settings.sweep;
    sweep
        .x_positions
        .iter()
        .flat_map(|&x| segments_to(&points, Vec3::new(x, sweep.y, sweep.z)))
        .collect()
}

/// The hybrid's confidences, each once: the first τ given first (so that
/// `query_ns.hybrid` is its time), then the others in increasing order.
pub fn ordered_confidences(confidences: &[f32]) -> Vec<f32> {
    let Some(&first) = confidences.first() else {
        return Vec::new();
    };
    let mut rest: Vec<f32> = confidences.to_vec();
    rest.sort_by(|a, b| a.total_cmp(b));
    rest.dedup();
    rest.retain(|&t| t != first);
    std::iter::once(first).chain(rest).collect()
}

/// Every back end on the timing query set ([`timing_segments`]): the ground truth
/// (error 0 by definition), the other geometric back ends, the learned back end,
/// then the hybrid at each τ of [`ordered_confidences`].
pub fn timing_table(
    scene: &Scene,
    model: &ModelInfo,
    backends: &Backends,
    settings: &EvalSettings,
    ground: &GroundSettings,
) -> Result<Vec<TimingRow>> {
    let segments = timing_segments(ground, settings);
    let repeats = settings.timing_repeats;
    let truth: Arc<dyn Visibility> = backends.truth.tracer.clone();
    let (ns, reference) = time_queries(truth.as_ref(), &segments, repeats);
    let row = |backend, confidence, (ns, answers): (f64, Vec<bool>), traced| TimingRow {
        backend,
        confidence,
        ns_per_query: ns,
        mask_mse: disagreement(&reference, &answers),
        traced_fraction: traced,
    };
    let mut rows = vec![row(
        backends.truth.kind.into(),
        None,
        (ns, reference.clone()),
        None,
    )];
    for other in &backends.others {
        let timed = time_queries(other.tracer.as_ref(), &segments, repeats);
        rows.push(row(other.kind.into(), None, timed, None));
    }
    // The learned back end: its traced fraction counts segments with an end inside
    // the bounding sphere (over every pass; the fraction is the same per pass).
    let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
    let neural = NeuralVisibility::new(model.classifier.clone(), truth.clone(), r_min, r_max);
    let timed = time_queries(&neural, &segments, repeats);
    let traced = neural.counts().traced_fraction();
    rows.push(row(TimedBackend::Neural, None, timed, Some(traced)));
    for tau in ordered_confidences(&settings.confidences) {
        let hybrid =
            HybridVisibility::new(model.classifier.clone(), truth.clone(), r_min, r_max, tau)?;
        let timed = time_queries(&hybrid, &segments, repeats);
        let traced = hybrid.counts().traced_fraction();
        rows.push(row(TimedBackend::Hybrid, Some(tau), timed, Some(traced)));
    }
    Ok(rows)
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

    #[test]
    fn the_first_confidence_comes_first_and_the_rest_in_order_once() {
        assert_eq!(
            ordered_confidences(&[0.1, 0.02, 0.4, 0.1, 0.2, 0.02]),
            vec![0.1, 0.02, 0.2, 0.4]
        );
        assert!(ordered_confidences(&[]).is_empty());
    }
}
