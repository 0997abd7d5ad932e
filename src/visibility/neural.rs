//! Learned visibility: a ray classifier answers shadow segments (thesis eq. 4.5).
//!
//! Contract. A shadow segment (see [`crate::visibility`]) runs from a shading point
//! `x` toward a light point; the classifier was trained on Algorithm-1 rays `(p, ω)`
//! that start at `|p| ∈ [r_min, r_max]` and point toward the object's bounding
//! sphere (centre origin, radius `r_min`), labelled `y = 1` when the *unbounded* ray
//! hits the object. A segment is turned into such a ray as follows (the object lies
//! inside the bounding sphere, so only the chord of the segment's line through the
//! sphere can hold an occluder):
//!
//! - the line misses the sphere, or the chord lies outside the segment: **visible**,
//!   answered without the network (counted as `skipped`);
//! - both ends outside the sphere and the segment covers the whole chord: the
//!   segment's visibility equals that of the unbounded ray that starts at the light
//!   end and points back toward `x` (it crosses the same chord and nothing else
//!   inside the sphere). Its input is `p` = the light end, moved along the line
//!   toward the sphere until `|p| ≤ r_max` (same answer, inside the training
//!   region), and `ω = −direction` (counted as `queried`);
//! - an end inside the sphere: the unbounded ray from the light end would go on past
//!   `x` and could hit the object behind it, so the network cannot answer; the
//!   segment is ray traced by the fallback back end (counted as `traced`).
//!
//! Self-shadowing (segments leaving the occluder itself) is not this back end's
//! business: the renderer's `ShadowBackends::occluder` slot ray traces them
//! (thesis §6.2.1). The network's answer is `occluded ⇔ z > 0` (σ(z) > 0.5).
//!
//! Batching: one [`RayClassifier::logits`] call per [`Visibility::occluded`] call,
//! over every queried segment of the batch (one matrix product per layer).

use crate::geometry::Ray;
use crate::visibility::Visibility;
use glam::Vec3;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// A binary ray classifier: `logits(x, out)` with `x` of `n × 6` rows `(p, ω)` and
/// `out` of `n` pre-sigmoid outputs (`z > 0` means occluded). One call must not
/// start threads (callers parallelise over batches).
pub trait RayClassifier: Send + Sync {
    /// Pre-sigmoid outputs for `x.len() / 6` rays.
    fn logits(&self, x: &[f32], out: &mut [f32]);
}

/// How one segment is answered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SegmentQuery {
    /// Visible without asking the network (line misses the sphere, chord outside).
    Visible,
    /// Ask the network about the ray `(p, ω)`.
    Network {
        /// Start of the network's ray, `r_min ≤ |p| ≤ r_max` up to rounding.
        p: Vec3,
        /// Unit direction of the network's ray (toward the shading point).
        omega: Vec3,
    },
    /// An end lies inside the bounding sphere: ray trace it.
    Trace,
}

/// Classify `segment` against the bounding sphere of radius `r_min` (centre the
/// origin), with the training region's outer radius `r_max`. See the module docs.
pub fn segment_query(segment: &Ray, r_min: f32, r_max: f32) -> SegmentQuery {
    if !segment.is_valid() {
        return SegmentQuery::Visible;
    }
    let direction = segment.direction.normalize();
    let origin = segment.origin;
    // Line o + t d: |o + t d|² = h² + (t + o·d)², h the distance of the line to the centre.
    let along = origin.dot(direction);
    let h_squared = (origin - along * direction).length_squared();
    let r_squared = r_min * r_min;
    if h_squared >= r_squared {
        return SegmentQuery::Visible;
    }
    // The chord [t0, t1]; lengths are in units of |d| = 1 after normalising.
    let t_max = segment.t_max * segment.direction.length();
    let half_chord = (r_squared - h_squared).sqrt();
    let t0 = -along - half_chord;
    let t1 = -along + half_chord;
    if t1 <= 0.0 || t0 >= t_max {
        return SegmentQuery::Visible;
    }
    if t0 <= 0.0 || t1 >= t_max {
        return SegmentQuery::Trace;
    }
    // The point past the chord at radius r_max (≥ r_min > h, so it exists).
    let t_outer = -along + (r_max * r_max - h_squared).max(0.0).sqrt();
    let t_p = t_max.min(t_outer.max(t1));
    SegmentQuery::Network {
        p: origin + t_p * direction,
        omega: -direction,
    }
}

/// Counters of how segments were answered (shared across threads).
#[derive(Debug, Default)]
pub struct QueryCounters {
    /// Segments answered by the network.
    pub queried: AtomicU64,
    /// Segments answered "visible" without the network.
    pub skipped: AtomicU64,
    /// Segments ray traced by the fallback (an end inside the bounding sphere, or,
    /// in the hybrid, an unconfident network answer).
    pub traced: AtomicU64,
}

/// A snapshot of [`QueryCounters`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct QueryCounts {
    /// Segments answered by the network.
    pub queried: u64,
    /// Segments answered "visible" without the network.
    pub skipped: u64,
    /// Segments ray traced.
    pub traced: u64,
}

impl QueryCounts {
    /// All segments seen.
    pub fn total(&self) -> u64 {
        self.queried + self.skipped + self.traced
    }

    /// Fraction of segments ray traced (0 when none were seen).
    pub fn traced_fraction(&self) -> f64 {
        let total = self.total();
        if total == 0 {
            0.0
        } else {
            self.traced as f64 / total as f64
        }
    }
}

impl QueryCounters {
    /// Current values.
    pub fn snapshot(&self) -> QueryCounts {
        QueryCounts {
            queried: self.queried.load(Ordering::Relaxed),
            skipped: self.skipped.load(Ordering::Relaxed),
            traced: self.traced.load(Ordering::Relaxed),
        }
    }

    /// Set every counter to zero.
    pub fn reset(&self) {
        self.queried.store(0, Ordering::Relaxed);
        self.skipped.store(0, Ordering::Relaxed);
        self.traced.store(0, Ordering::Relaxed);
    }

    pub(crate) fn add(&self, counts: QueryCounts) {
        self.queried.fetch_add(counts.queried, Ordering::Relaxed);
        self.skipped.fetch_add(counts.skipped, Ordering::Relaxed);
        self.traced.fetch_add(counts.traced, Ordering::Relaxed);
    }
}

/// The segments of a batch sorted into network inputs and segments to trace.
#[derive(Debug, Default)]
pub(crate) struct PreparedBatch {
    /// `n × 6` network inputs.
    pub inputs: Vec<f32>,
    /// Segment index of each network input.
    pub network_index: Vec<usize>,
    /// Segment index of each segment to trace.
    pub trace_index: Vec<usize>,
    /// Segments answered visible without the network.
    pub skipped: u64,
}

/// Sort `segments` into network inputs, segments to trace and skipped ones, as
/// [`segment_query`] routes each (the same inputs, bit for bit, in segment
/// order). Every segment's route and input are computed without a branch on
/// the route, and each is written to both lists' next slots, which only the
/// matching route advances: the mix of routes in a batch is close to random,
/// and a branch per segment would be mispredicted about as often as not.
pub(crate) fn prepare_batch(segments: &[Ray], r_min: f32, r_max: f32) -> PreparedBatch {
    let count = segments.len();
    let mut inputs = vec![0.0f32; (count + 1) * Ray::ROW];
    let mut network_index = vec![0usize; count + 1];
    let mut trace_index = vec![0usize; count + 1];
    let (mut queried, mut traced) = (0, 0);
    for (index, segment) in segments.iter().enumerate() {
        let (route, p, omega) = segment_route(segment, r_min, r_max);
        inputs[queried * Ray::ROW..(queried + 1) * Ray::ROW]
            .copy_from_slice(&[p.x, p.y, p.z, omega.x, omega.y, omega.z]);
        network_index[queried] = index;
        trace_index[traced] = index;
        queried += (route == Route::Network) as usize;
        traced += (route == Route::Trace) as usize;
    }
    inputs.truncate(queried * Ray::ROW);
    network_index.truncate(queried);
    trace_index.truncate(traced);
    PreparedBatch {
        inputs,
        network_index,
        trace_index,
        skipped: (count - queried - traced) as u64,
    }
}

/// A segment's route, without its input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Route {
    Visible,
    Network,
    Trace,
}

/// [`segment_query`]'s route and, for [`Route::Network`], its `(p, ω)`: the
/// same operations on every value, evaluated for every segment (for the other
/// routes the point is meaningless and unused); the route from the same
/// comparisons, combined without short-circuits.
#[inline(always)]
fn segment_route(segment: &Ray, r_min: f32, r_max: f32) -> (Route, Vec3, Vec3) {
    let direction = segment.direction.normalize();
    let origin = segment.origin;
    let along = origin.dot(direction);
    let h_squared = (origin - along * direction).length_squared();
    let r_squared = r_min * r_min;
    let t_max = segment.t_max * segment.direction.length();
    let half_chord = (r_squared - h_squared).sqrt();
    let t0 = -along - half_chord;
    let t1 = -along + half_chord;
    let t_outer = -along + (r_max * r_max - h_squared).max(0.0).sqrt();
    let t_p = t_max.min(t_outer.max(t1));
    let visible = !segment.is_valid() | (h_squared >= r_squared) | (t1 <= 0.0) | (t0 >= t_max);
    let trace = (t0 <= 0.0) | (t1 >= t_max);
    let route = if visible {
        Route::Visible
    } else if trace {
        Route::Trace
    } else {
        Route::Network
    };
    (route, origin + t_p * direction, -direction)
}

/// Ray trace `indices` of `segments` with `tracer`, writing into `occluded`.
pub(crate) fn trace_subset(
    tracer: &dyn Visibility,
    segments: &[Ray],
    indices: &[usize],
    occluded: &mut [bool],
) {
    if indices.is_empty() {
        return;
    }
    let subset: Vec<Ray> = indices.iter().map(|&i| segments[i]).collect();
    let mut answers = vec![false; subset.len()];
    tracer.occluded(&subset, &mut answers);
    for (&index, &answer) in indices.iter().zip(&answers) {
        occluded[index] = answer;
    }
}

/// Shadow segments answered by a [`RayClassifier`] (see the module docs).
pub struct NeuralVisibility {
    classifier: Arc<dyn RayClassifier>,
    fallback: Arc<dyn Visibility>,
    r_min: f32,
    r_max: f32,
    counters: QueryCounters,
}

impl NeuralVisibility {
    /// A learned back end over the bounding sphere `r_min` and training region
    /// `r_max` (from `scene.sampling`); `fallback` traces segments with an end
    /// inside the bounding sphere.
    pub fn new(
        classifier: Arc<dyn RayClassifier>,
        fallback: Arc<dyn Visibility>,
        r_min: f32,
        r_max: f32,
    ) -> Self {
        NeuralVisibility {
            classifier,
            fallback,
            r_min,
            r_max,
            counters: QueryCounters::default(),
        }
    }

    /// How many segments were queried, skipped and traced so far.
    pub fn counts(&self) -> QueryCounts {
        self.counters.snapshot()
    }

    /// Zero the counters.
    pub fn reset_counts(&self) {
        self.counters.reset()
    }

    /// The classifier.
    pub fn classifier(&self) -> &Arc<dyn RayClassifier> {
        &self.classifier
    }

    /// The network's probability σ(z) of "occluded" for each segment: `NaN` where
    /// the segment is not a network query (skipped or traced). One pass.
    pub fn probabilities(&self, segments: &[Ray], probability: &mut [f32]) {
        assert_eq!(segments.len(), probability.len(), "one answer per segment");
        probability.fill(f32::NAN);
        let batch = prepare_batch(segments, self.r_min, self.r_max);
        let mut logits = vec![0.0f32; batch.network_index.len()];
        self.classifier.logits(&batch.inputs, &mut logits);
        for (&index, &z) in batch.network_index.iter().zip(&logits) {
            probability[index] = sigmoid(z);
        }
    }

    /// Answer one segment at a time (the unbatched reference path; slow).
    pub fn occluded_one_at_a_time(&self, segments: &[Ray], occluded: &mut [bool]) {
        for (segment, answer) in segments.iter().zip(occluded.iter_mut()) {
            let mut one = [false];
            self.occluded(std::slice::from_ref(segment), &mut one);
            *answer = one[0];
        }
    }
}

impl Visibility for NeuralVisibility {
    fn name(&self) -> &str {
        "neural"
    }

    fn routing(&self) -> Option<QueryCounts> {
        Some(self.counts())
    }

    fn reset_routing(&self) {
        self.reset_counts()
    }

    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
        assert_eq!(segments.len(), occluded.len(), "one answer per segment");
        occluded.fill(false);
        let batch = prepare_batch(segments, self.r_min, self.r_max);
        // One classifier call for the whole batch.
        let mut logits = vec![0.0f32; batch.network_index.len()];
        if !logits.is_empty() {
            self.classifier.logits(&batch.inputs, &mut logits);
        }
        for (&index, &z) in batch.network_index.iter().zip(&logits) {
            occluded[index] = z > 0.0;
        }
        trace_subset(
            self.fallback.as_ref(),
            segments,
            &batch.trace_index,
            occluded,
        );
        self.counters.add(QueryCounts {
            queried: batch.network_index.len() as u64,
            skipped: batch.skipped,
            traced: batch.trace_index.len() as u64,
        });
    }
}

/// The logistic function, stable for large |z|.
#[inline]
pub fn sigmoid(z: f32) -> f32 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

/// The trained network: raw `(p, ω)` rows, batch norm folded, one GEMM per layer.
impl RayClassifier for crate::nn::model::Model {
    fn logits(&self, x: &[f32], out: &mut [f32]) {
        self.logits_batch(x, out);
    }
}

/// Classifiers for tests and checks: constants and an analytic-sphere oracle.
pub mod classifiers {
    use super::RayClassifier;
    use crate::geometry::Ray;
    use glam::Vec3;

    /// Answers the same logit for every ray (`+∞`-like: always occluded).
    #[derive(Clone, Copy, Debug)]
    pub struct Constant(pub f32);

    impl RayClassifier for Constant {
        fn logits(&self, _x: &[f32], out: &mut [f32]) {
            out.fill(self.0);
        }
    }

    /// Analytic sphere: logit `sharpness · (radius − distance of the ray to the
    /// centre)` for rays pointing toward the centre's side, a large negative value
    /// for rays whose closest approach lies behind their origin (miss). Its sign is
    /// exact ray–sphere occlusion for origins outside the sphere; its magnitude
    /// grows with the distance to the silhouette (a graded confidence).
    #[derive(Clone, Copy, Debug)]
    pub struct SphereOracle {
        /// Sphere centre.
        pub center: Vec3,
        /// Sphere radius.
        pub radius: f32,
        /// Logit per unit of distance to the silhouette.
        pub sharpness: f32,
    }

    impl RayClassifier for SphereOracle {
        fn logits(&self, x: &[f32], out: &mut [f32]) {
            for (row, logit) in x.chunks_exact(Ray::ROW).zip(out.iter_mut()) {
                let p = Vec3::new(row[0], row[1], row[2]);
                let omega = Vec3::new(row[3], row[4], row[5]).normalize();
                let to_center = self.center - p;
                let along = to_center.dot(omega);
                let distance = (to_center - along * omega).length();
                *logit = if along <= 0.0 && to_center.length() > self.radius {
                    -1e3
                } else {
                    self.sharpness * (self.radius - distance)
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::classifiers::{Constant, SphereOracle};
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{Geometry, Sphere};

    fn sphere_geometry(radius: f32) -> Geometry {
        Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius,
            }],
            ..Geometry::default()
        }
    }

    fn segment(from: Vec3, to: Vec3) -> Ray {
        let d = to - from;
        Ray::with_t_max(from, d.normalize(), d.length())
    }

    #[test]
    fn the_batch_routes_every_segment_as_segment_query_does_bit_for_bit() {
        use crate::sampling::rng::{stream, uniform_f32, Domain};
        let mut rng = stream(3, Domain::Validation, 77);
        let mut draw = |scale: f32| scale * (2.0 * uniform_f32(&mut rng) - 1.0);
        // Segments from inside, across and outside the sphere, unnormalised
        // directions, and the invalid kinds.
        let mut segments: Vec<Ray> = (0..3000)
            .map(|_| {
                let origin = Vec3::new(draw(4.0), draw(4.0), draw(4.0));
                let direction = Vec3::new(draw(2.0), draw(2.0), draw(2.0));
                Ray {
                    origin,
                    direction,
                    t_max: draw(6.0).abs(),
                }
            })
            .collect();
        let base = segments[0];
        segments.extend([
            Ray {
                t_max: f32::NAN,
                ..base
            },
            Ray {
                t_max: -1.0,
                ..base
            },
            Ray {
                t_max: f32::INFINITY,
                ..base
            },
            Ray {
                direction: Vec3::ZERO,
                ..base
            },
            Ray {
                origin: Vec3::new(f32::NAN, 0.0, 0.0),
                ..base
            },
            Ray {
                direction: Vec3::new(0.0, f32::INFINITY, 0.0),
                ..base
            },
        ]);
        let batch = prepare_batch(&segments, 1.0, 3.0);
        let mut expected = PreparedBatch::default();
        for (index, segment) in segments.iter().enumerate() {
            match segment_query(segment, 1.0, 3.0) {
                SegmentQuery::Visible => expected.skipped += 1,
                SegmentQuery::Network { p, omega } => {
                    expected
                        .inputs
                        .extend_from_slice(&[p.x, p.y, p.z, omega.x, omega.y, omega.z]);
                    expected.network_index.push(index);
                }
                SegmentQuery::Trace => expected.trace_index.push(index),
            }
        }
        // Every route occurs, so the comparison covers each.
        assert!(expected.skipped > 0 && !expected.network_index.is_empty());
        assert!(!expected.trace_index.is_empty());
        let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&batch.inputs), bits(&expected.inputs));
        assert_eq!(batch.network_index, expected.network_index);
        assert_eq!(batch.trace_index, expected.trace_index);
        assert_eq!(batch.skipped, expected.skipped);
        assert_eq!(prepare_batch(&[], 1.0, 3.0).inputs.len(), 0);
    }

    #[test]
    fn segment_whose_line_misses_the_sphere_is_visible() {
        let s = segment(Vec3::new(-3.0, 0.0, 2.0), Vec3::new(3.0, 0.0, 2.0));
        assert_eq!(segment_query(&s, 1.0, 7.0), SegmentQuery::Visible);
    }

    #[test]
    fn segment_short_of_the_chord_is_visible() {
        let s = segment(Vec3::new(-5.0, 0.0, 0.0), Vec3::new(-2.0, 0.0, 0.0));
        assert_eq!(segment_query(&s, 1.0, 7.0), SegmentQuery::Visible);
        let s = segment(Vec3::new(2.0, 0.0, 0.0), Vec3::new(5.0, 0.0, 0.0));
        assert_eq!(segment_query(&s, 1.0, 7.0), SegmentQuery::Visible);
    }

    #[test]
    fn crossing_segment_starts_at_the_light_end_and_points_back() {
        let x = Vec3::new(0.0, 0.0, -1.5);
        let light = Vec3::new(0.5, 1.0, 2.0);
        match segment_query(&segment(x, light), 1.0, 7.0) {
            SegmentQuery::Network { p, omega } => {
                assert!((p - light).length() < 1e-5);
                assert!((omega - (x - light).normalize()).length() < 1e-6);
            }
            other => panic!("expected a network query, got {other:?}"),
        }
    }

    #[test]
    fn far_light_end_is_moved_to_r_max_on_the_same_line() {
        let x = Vec3::new(0.0, 0.0, -2.0);
        let light = Vec3::new(0.0, 0.0, 20.0);
        match segment_query(&segment(x, light), 1.0, 7.0) {
            SegmentQuery::Network { p, omega } => {
                assert!((p - Vec3::new(0.0, 0.0, 7.0)).length() < 1e-4, "{p}");
                assert!((omega + Vec3::Z).length() < 1e-6);
            }
            other => panic!("expected a network query, got {other:?}"),
        }
    }

    #[test]
    fn segment_with_an_end_inside_the_sphere_is_traced() {
        let s = segment(Vec3::new(0.0, 0.0, -0.5), Vec3::new(0.0, 0.0, 3.0));
        assert_eq!(segment_query(&s, 1.0, 7.0), SegmentQuery::Trace);
        let s = segment(Vec3::new(0.0, 0.0, -3.0), Vec3::new(0.2, 0.0, 0.3));
        assert_eq!(segment_query(&s, 1.0, 7.0), SegmentQuery::Trace);
    }

    #[test]
    fn invalid_segment_is_visible() {
        let s = Ray::with_t_max(Vec3::new(f32::NAN, 0.0, 0.0), Vec3::Z, 1.0);
        assert_eq!(segment_query(&s, 1.0, 7.0), SegmentQuery::Visible);
    }

    #[test]
    fn sphere_oracle_agrees_with_ray_tracing_on_crossing_segments() {
        let radius = 0.5;
        let geometry = sphere_geometry(radius);
        let tracer: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
        let oracle = Arc::new(SphereOracle {
            center: Vec3::ZERO,
            radius,
            sharpness: 50.0,
        });
        let neural = NeuralVisibility::new(oracle, tracer.clone(), 1.0, 7.0);
        let light = Vec3::new(1.5, 1.0, 2.0);
        let segments: Vec<Ray> = (0..400)
            .map(|i| {
                let u = (i % 20) as f32 / 19.0 * 4.0 - 2.0;
                let v = (i / 20) as f32 / 19.0 * 4.0 - 2.0;
                segment(Vec3::new(u, v, -1.0), light)
            })
            .collect();
        let mut learned = vec![false; segments.len()];
        let mut traced = vec![false; segments.len()];
        neural.occluded(&segments, &mut learned);
        tracer.occluded(&segments, &mut traced);
        assert_eq!(learned, traced);
        assert!(traced.iter().any(|&o| o) && traced.iter().any(|&o| !o));
        let counts = neural.counts();
        assert_eq!(counts.total(), 400);
        assert!(counts.skipped > 0 && counts.queried > 0);
    }

    #[test]
    fn batched_and_one_at_a_time_answers_are_identical() {
        let geometry = sphere_geometry(0.5);
        let tracer: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
        let oracle = Arc::new(SphereOracle {
            center: Vec3::new(0.1, 0.0, 0.0),
            radius: 0.45,
            sharpness: 3.0,
        });
        let neural = NeuralVisibility::new(oracle, tracer, 1.0, 7.0);
        let segments: Vec<Ray> = (0..500)
            .map(|i| {
                let a = i as f32 * 0.37;
                let x = Vec3::new(2.0 * a.cos(), 2.0 * a.sin(), -1.0 + 0.002 * i as f32);
                segment(x, Vec3::new(-0.5 * a.sin(), 0.7, 2.0 + 0.01 * i as f32))
            })
            .collect();
        let mut batched = vec![false; segments.len()];
        let mut single = vec![false; segments.len()];
        neural.occluded(&segments, &mut batched);
        neural.occluded_one_at_a_time(&segments, &mut single);
        assert_eq!(batched, single);
    }

    #[test]
    fn constant_classifiers_answer_every_crossing_segment() {
        let geometry = sphere_geometry(0.5);
        let tracer: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
        let crossing = segment(Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.3, 0.0, 3.0));
        let missing = segment(Vec3::new(3.0, 3.0, -1.0), Vec3::new(3.0, 3.0, 3.0));
        for (logit, expected) in [(10.0, true), (-10.0, false)] {
            let neural = NeuralVisibility::new(Arc::new(Constant(logit)), tracer.clone(), 1.0, 7.0);
            let mut answers = [false; 2];
            neural.occluded(&[crossing, missing], &mut answers);
            assert_eq!(answers, [expected, false]);
        }
    }

    #[test]
    fn sigmoid_is_stable_and_symmetric() {
        assert_eq!(sigmoid(0.0), 0.5);
        assert!((sigmoid(2.0) + sigmoid(-2.0) - 1.0).abs() < 1e-7);
        assert_eq!(sigmoid(-200.0), 0.0);
        assert_eq!(sigmoid(200.0), 1.0);
        assert!(sigmoid(-80.0) > 0.0);
    }
}
