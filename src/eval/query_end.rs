//! Which end of a shadow segment the network is asked from (an open question of
//! the thesis comparison): from the light end, as [`crate::visibility::neural`]
//! does, or from the shading point, as the thesis's eq. 4.5 writes `Φ_O(x, ω_i)`.
//!
//! Contract. Only segments the learned back end routes to the network take part
//! (both ends outside the bounding sphere, the chord inside the segment): for them
//! the unbounded ray from either end, pointed at the other, crosses the same chord
//! and nothing else inside the bounding sphere, so both queries have the same true
//! answer. From the light end the input is today's ([`segment_query`]); from the
//! shading point `x` it is `p = x` moved along the segment toward the sphere until
//! `|p| ≤ r_max` (the training region), `ω` = the segment's direction. Every other
//! segment is answered as the learned back end answers it (visible when skipped,
//! ray traced when an end is inside the sphere). Measured on the ground masks of
//! [`super::ground`]: the fraction of network segments whose two answers differ
//! (the network disagreeing with itself along one line), and each end's IoU and
//! image-space error rates.

use super::ground::{iou_by_distance, mask_confusion, DistanceIou, GroundSettings};
use crate::geometry::Ray;
use crate::visibility::neural::{segment_query, trace_subset, RayClassifier, SegmentQuery};
use crate::visibility::Visibility;
use glam::Vec3;
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// The end of the segment the network's ray starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QueryEnd {
    /// From the light end toward the shading point (today's back end).
    Light,
    /// From the shading point toward the light (thesis eq. 4.5).
    ShadingPoint,
}

/// The network's input `(p, ω)` for `segment` queried from `end`, or `None` when
/// the learned back end does not send the segment to the network.
pub fn end_query(segment: &Ray, end: QueryEnd, r_min: f32, r_max: f32) -> Option<[f32; 6]> {
    let SegmentQuery::Network { p, omega } = segment_query(segment, r_min, r_max) else {
        return None;
    };
    let (p, omega) = match end {
        QueryEnd::Light => (p, omega),
        QueryEnd::ShadingPoint => {
            // Enter the r_max sphere from x if x lies outside it: the near root of
            // |x + t d|² = r_max² (it lies before the chord, since r_max > r_min).
            let d = segment.direction.normalize();
            let x = segment.origin;
            let along = x.dot(d);
            let h_squared = (x - along * d).length_squared();
            let t_in = -along - (r_max * r_max - h_squared).max(0.0).sqrt();
            (x + t_in.max(0.0) * d, d)
        }
    };
    Some([p.x, p.y, p.z, omega.x, omega.y, omega.z])
}

/// The learned back end with the network asked from `end`.
pub struct EndVisibility {
    classifier: Arc<dyn RayClassifier>,
    fallback: Arc<dyn Visibility>,
    end: QueryEnd,
    r_min: f32,
    r_max: f32,
}

impl EndVisibility {
    /// A learned back end asking from `end`; `fallback` traces segments with an end
    /// inside the bounding sphere.
    pub fn new(
        classifier: Arc<dyn RayClassifier>,
        fallback: Arc<dyn Visibility>,
        end: QueryEnd,
        (r_min, r_max): (f32, f32),
    ) -> Self {
        EndVisibility {
            classifier,
            fallback,
            end,
            r_min,
            r_max,
        }
    }
}

impl Visibility for EndVisibility {
    fn name(&self) -> &str {
        match self.end {
            QueryEnd::Light => "neural (light end)",
            QueryEnd::ShadingPoint => "neural (shading point)",
        }
    }

    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
        occluded.fill(false);
        // Network rows for the routed segments, the rest traced or left visible.
        let mut inputs = Vec::new();
        let mut network = Vec::new();
        let mut trace = Vec::new();
        for (index, segment) in segments.iter().enumerate() {
            match end_query(segment, self.end, self.r_min, self.r_max) {
                Some(row) => {
                    inputs.extend_from_slice(&row);
                    network.push(index);
                }
                None => {
                    if segment_query(segment, self.r_min, self.r_max) == SegmentQuery::Trace {
                        trace.push(index);
                    }
                }
            }
        }
        let mut logits = vec![0.0f32; network.len()];
        self.classifier.logits(&inputs, &mut logits);
        for (&index, &z) in network.iter().zip(&logits) {
            occluded[index] = z > 0.0;
        }
        trace_subset(self.fallback.as_ref(), segments, &trace, occluded);
    }
}

/// Counts the network segments whose two answers (light end, shading point) differ.
struct Disagreement {
    classifier: Arc<dyn RayClassifier>,
    r_min: f32,
    r_max: f32,
    asked: AtomicU64,
    differ: AtomicU64,
}

impl Visibility for Disagreement {
    fn name(&self) -> &str {
        "disagreement"
    }

    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
        occluded.fill(false);
        let (mut light, mut shading) = (Vec::new(), Vec::new());
        for segment in segments {
            let from = |end| end_query(segment, end, self.r_min, self.r_max);
            if let (Some(a), Some(b)) = (from(QueryEnd::Light), from(QueryEnd::ShadingPoint)) {
                light.extend_from_slice(&a);
                shading.extend_from_slice(&b);
            }
        }
        // Both ends' logits; they disagree when their signs differ.
        let rows = light.len() / 6;
        let (mut a, mut b) = (vec![0.0f32; rows], vec![0.0f32; rows]);
        self.classifier.logits(&light, &mut a);
        self.classifier.logits(&shading, &mut b);
        let differ = a.iter().zip(&b).filter(|(x, y)| (**x > 0.0) != (**y > 0.0));
        self.asked.fetch_add(rows as u64, Ordering::Relaxed);
        self.differ
            .fetch_add(differ.count() as u64, Ordering::Relaxed);
    }
}

/// One end's ground-shadow figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EndResult {
    /// Which end.
    pub end: QueryEnd,
    /// Lowest mean IoU over the distances.
    pub min_iou: f64,
    /// Mean IoU over the distances.
    pub mean_iou: f64,
    /// Image-space false-negative (light leak) rate.
    pub mask_false_negative_rate: f64,
    /// Image-space false-positive (phantom) rate.
    pub mask_false_positive_rate: f64,
    /// Mean IoU per distance.
    pub iou_by_distance: Vec<(f32, f64)>,
}

/// Both ends compared on the same ground segments.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct QueryEndStudy {
    /// Network segments of the ground masks (over every distance and direction).
    pub network_segments: u64,
    /// Fraction of them whose two answers differ.
    pub disagreement: f64,
    /// Asked from the light end (today).
    pub light_end: EndResult,
    /// Asked from the shading point (eq. 4.5).
    pub shading_point: EndResult,
}

/// Compare the two ends on the ground masks of `ground`.
pub fn query_end_study(
    ground: &GroundSettings,
    (r_min, r_max): (f32, f32),
    truth: Arc<dyn Visibility>,
    classifier: Arc<dyn RayClassifier>,
) -> QueryEndStudy {
    let result = |end| {
        let learned = EndVisibility::new(classifier.clone(), truth.clone(), end, (r_min, r_max));
        end_result(
            end,
            &iou_by_distance(ground, (r_min, r_max), truth.as_ref(), &learned),
        )
    };
    let (light_end, shading_point) = (result(QueryEnd::Light), result(QueryEnd::ShadingPoint));
    // The disagreement counter sees the same segments (its answers are unused).
    let counter = Disagreement {
        classifier: classifier.clone(),
        r_min,
        r_max,
        asked: AtomicU64::new(0),
        differ: AtomicU64::new(0),
    };
    iou_by_distance(ground, (r_min, r_max), truth.as_ref(), &counter);
    let asked = counter.asked.load(Ordering::Relaxed);
    let differ = counter.differ.load(Ordering::Relaxed);
    QueryEndStudy {
        network_segments: asked,
        disagreement: if asked == 0 {
            0.0
        } else {
            differ as f64 / asked as f64
        },
        light_end,
        shading_point,
    }
}

/// The figures of one end from its rows by distance.
fn end_result(end: QueryEnd, rows: &[DistanceIou]) -> EndResult {
    let masks = mask_confusion(rows);
    EndResult {
        end,
        min_iou: rows.iter().map(|r| r.iou).fold(f64::INFINITY, f64::min),
        mean_iou: rows.iter().map(|r| r.iou).sum::<f64>() / rows.len().max(1) as f64,
        mask_false_negative_rate: masks.false_negative_rate(),
        mask_false_positive_rate: masks.false_positive_rate(),
        iou_by_distance: rows.iter().map(|r| (r.distance, r.iou)).collect(),
    }
}

/// The shading point of `segment` moved to where the network may be asked from
/// (exposed for tests: on the segment's line, `|p| ≤ r_max`).
pub fn shading_point_start(segment: &Ray, r_min: f32, r_max: f32) -> Option<Vec3> {
    end_query(segment, QueryEnd::ShadingPoint, r_min, r_max).map(|r| Vec3::new(r[0], r[1], r[2]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{Geometry, Sphere};
    use crate::visibility::neural::classifiers::SphereOracle;

    fn segment(from: Vec3, to: Vec3) -> Ray {
        let d = to - from;
        Ray::with_t_max(from, d.normalize(), d.length())
    }

    #[test]
    fn both_ends_query_the_same_line_in_opposite_directions() {
        let s = segment(Vec3::new(0.5, 0.0, -1.5), Vec3::new(-0.4, 0.3, 3.0));
        let light = end_query(&s, QueryEnd::Light, 1.0, 7.0).unwrap();
        let shading = end_query(&s, QueryEnd::ShadingPoint, 1.0, 7.0).unwrap();
        let (pl, wl) = (Vec3::from_slice(&light[..3]), Vec3::from_slice(&light[3..]));
        let (ps, ws) = (
            Vec3::from_slice(&shading[..3]),
            Vec3::from_slice(&shading[3..]),
        );
        // Opposite unit directions, and each start lies on the other's line.
        assert!((wl + ws).length() < 1e-6);
        assert!(
            (ps - s.origin).length() < 1e-6,
            "x is inside r_max: unmoved"
        );
        assert!((pl - ps).cross(ws).length() < 1e-5);
        // A segment missing the sphere is asked from neither end.
        let miss = segment(Vec3::new(-3.0, 0.0, 2.0), Vec3::new(3.0, 0.0, 2.0));
        assert_eq!(end_query(&miss, QueryEnd::ShadingPoint, 1.0, 7.0), None);
    }

    #[test]
    fn a_far_shading_point_moves_onto_the_r_max_sphere() {
        // From (0, 0, −20) toward (0, 0, 3): the start moves to z = −7.
        let s = segment(Vec3::new(0.0, 0.0, -20.0), Vec3::new(0.0, 0.0, 3.0));
        let p = shading_point_start(&s, 1.0, 7.0).unwrap();
        assert!((p - Vec3::new(0.0, 0.0, -7.0)).length() < 1e-4, "{p}");
    }

    #[test]
    fn an_exact_oracle_never_disagrees_with_itself_and_matches_tracing() {
        let geometry = Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            }],
            ..Geometry::default()
        };
        let truth: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
        let oracle = Arc::new(SphereOracle {
            center: Vec3::ZERO,
            radius: 0.5,
            sharpness: 50.0,
        });
        let mut ground = GroundSettings::thesis(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        ground.resolution = 24;
        ground.distances = vec![2.0, 5.0];
        let study = query_end_study(&ground, (1.0, 7.0), truth, oracle);
        assert!(study.network_segments > 0);
        assert_eq!(study.disagreement, 0.0);
        for end in [&study.light_end, &study.shading_point] {
            assert_eq!(end.min_iou, 1.0, "{:?}", end.end);
            assert_eq!(end.mask_false_negative_rate, 0.0);
        }
    }

    #[test]
    fn a_network_that_depends_on_the_start_disagrees_with_itself() {
        // The logit is the start's height: a function of the ray, not of its line.
        struct Biased;
        impl RayClassifier for Biased {
            fn logits(&self, x: &[f32], out: &mut [f32]) {
                for (row, z) in x.chunks_exact(6).zip(out.iter_mut()) {
                    *z = row[2];
                }
            }
        }
        let geometry = Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            }],
            ..Geometry::default()
        };
        let truth: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
        let mut ground = GroundSettings::thesis(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        ground.resolution = 16;
        ground.distances = vec![3.0];
        let study = query_end_study(&ground, (1.0, 7.0), truth, Arc::new(Biased));
        // From the light (z > 0) every answer is "occluded", from the ground
        // (z = −1) every one "visible": they disagree on every network segment.
        assert_eq!(study.disagreement, 1.0);
        assert_eq!(study.shading_point.mask_false_positive_rate, 0.0);
        assert_eq!(study.light_end.mask_false_negative_rate, 0.0);
    }
}
