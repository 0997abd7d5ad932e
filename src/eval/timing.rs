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
//!
//! Two query sets. The *timing set* (a ground grid to every sweep light) is what a
//! render asks: most of its segments miss the bounding sphere and the learned back
//! end answers them without the network. The *crossing set* is the part of it the
//! learned back end routes to the network (both ends outside the bounding sphere,
//! the chord inside the segment): every back end is timed on it too, so that ns per
//! query compares the network with ray tracing on the queries the network actually
//! answers. The network's own cost (`network_query_ns`) is the classifier alone on
//! the crossing set's inputs, batched like the rest. Both are repeated to at least
//! [`MIN_TIMED_ROWS`] rows per pass, so that a small set still gives every back end
//! the same large, batched workload.

use super::ground::{segments_to, GroundSettings, THESIS_EXTENT};
use super::settings::{Backends, EvalSettings, ModelInfo};
use crate::accel::Backend;
use crate::geometry::Ray;
use crate::scene::Scene;
use crate::visibility::hybrid::HybridVisibility;
use crate::visibility::neural::{segment_query, NeuralVisibility, RayClassifier, SegmentQuery};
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
/// `ground`, over the thesis's square (±[`THESIS_EXTENT`], whatever the IoU
/// masks use), to each of the sweep's point lights, light after light.
pub fn timing_segments(ground: &GroundSettings, settings: &EvalSettings) -> Vec<Ray> {
    let mut grid = ground.clone();
    grid.resolution = settings.timing_resolution;
    grid.extent = THESIS_EXTENT;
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

/// Every back end on `segments` (the timing or the crossing set): the ground
/// truth (error 0 by definition), the other geometric back ends, the learned back
/// end, then the hybrid at each τ of [`ordered_confidences`].
pub fn timing_table(
    scene: &Scene,
    model: &ModelInfo,
    backends: &Backends,
    settings: &EvalSettings,
    segments: &[Ray],
) -> Result<Vec<TimingRow>> {
    let repeats = settings.timing_repeats;
    let truth: Arc<dyn Visibility> = backends.truth.tracer.clone();
    let (ns, reference) = time_queries(truth.as_ref(), segments, repeats);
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
        let timed = time_queries(other.tracer.as_ref(), segments, repeats);
        rows.push(row(other.kind.into(), None, timed, None));
    }
    // The learned back end: its traced fraction counts segments with an end inside
    // the bounding sphere (over every pass; the fraction is the same per pass).
    let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
    let neural = NeuralVisibility::new(model.classifier.clone(), truth.clone(), r_min, r_max);
    let timed = time_queries(&neural, segments, repeats);
    let traced = neural.counts().traced_fraction();
    rows.push(row(TimedBackend::Neural, None, timed, Some(traced)));
    for tau in ordered_confidences(&settings.confidences) {
        let hybrid =
            HybridVisibility::new(model.classifier.clone(), truth.clone(), r_min, r_max, tau)?;
        let timed = time_queries(&hybrid, segments, repeats);
        let traced = hybrid.counts().traced_fraction();
        rows.push(row(TimedBackend::Hybrid, Some(tau), timed, Some(traced)));
    }
    Ok(rows)
}

/// The crossing set of `segments` (those the learned back end sends to the
/// network) and the network's input rows for them.
pub fn crossing_segments(segments: &[Ray], r_min: f32, r_max: f32) -> (Vec<Ray>, Vec<f32>) {
    let mut crossing = Vec::new();
    let mut inputs = Vec::new();
    for segment in segments {
        if let SegmentQuery::Network { p, omega } = segment_query(segment, r_min, r_max) {
            crossing.push(*segment);
            inputs.extend_from_slice(&[p.x, p.y, p.z, omega.x, omega.y, omega.z]);
        }
    }
    (crossing, inputs)
}

/// Fewest rows one timing pass on the crossing set runs (the set is repeated up to
/// it), so that a small crossing set still keeps every thread busy for a while.
pub const MIN_TIMED_ROWS: usize = 1 << 18;

/// ns per network query: `classifier` alone over `inputs` (rows of 6, repeated to
/// at least [`MIN_TIMED_ROWS`]), in batches of [`TIMING_BATCH`] on the current
/// pool, best of `repeats` passes. 0 for no inputs.
pub fn time_classifier(classifier: &dyn RayClassifier, inputs: &[f32], repeats: usize) -> f64 {
    let rows = inputs.len() / 6;
    if rows == 0 {
        return 0.0;
    }
    let copies = MIN_TIMED_ROWS.div_ceil(rows);
    let tiled: Vec<f32> = inputs[..rows * 6].repeat(copies);
    let mut logits = vec![0.0f32; rows * copies];
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        logits
            .par_chunks_mut(TIMING_BATCH)
            .zip(tiled.par_chunks(TIMING_BATCH * 6))
            .for_each(|(out, batch)| classifier.logits(batch, out));
        best = best.min(start.elapsed().as_secs_f64());
    }
    std::hint::black_box(&logits);
    best * 1e9 / logits.len() as f64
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

    #[test]
    fn the_crossing_set_is_what_the_network_is_asked_and_the_classifier_sees_all_of_it() {
        use crate::visibility::neural::RayClassifier;
        use std::sync::atomic::{AtomicUsize, Ordering};
        let segment = |from: Vec3, to: Vec3| {
            let d = to - from;
            Ray::with_t_max(from, d.normalize(), d.length())
        };
        let crossing = segment(Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.2, 0.1, 3.0));
        let segments = [
            segment(Vec3::new(-3.0, 0.0, 2.0), Vec3::new(3.0, 0.0, 2.0)),
            crossing,
            segment(Vec3::new(0.0, 0.0, 0.5), Vec3::new(0.0, 0.0, 3.0)),
        ];
        let (subset, inputs) = crossing_segments(&segments, 1.0, 7.0);
        assert_eq!(subset, vec![crossing]);
        let SegmentQuery::Network { p, omega } = segment_query(&crossing, 1.0, 7.0) else {
            panic!("a network query");
        };
        assert_eq!(inputs, vec![p.x, p.y, p.z, omega.x, omega.y, omega.z]);
        // A classifier that counts its rows: every pass covers the tiled set.
        struct Counting(AtomicUsize);
        impl RayClassifier for Counting {
            fn logits(&self, x: &[f32], out: &mut [f32]) {
                assert_eq!(x.len(), 6 * out.len());
                self.0.fetch_add(out.len(), Ordering::Relaxed);
                out.fill(0.0);
            }
        }
        let counting = Counting(AtomicUsize::new(0));
        let ns = time_classifier(&counting, &inputs, 2);
        assert!(ns > 0.0 && ns.is_finite());
        assert_eq!(counting.0.load(Ordering::Relaxed), 2 * MIN_TIMED_ROWS);
        assert_eq!(time_classifier(&counting, &[], 2), 0.0);
    }
}
