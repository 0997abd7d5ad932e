//! Shadow masks on the receiver plane and their IoU against ray tracing, by light
//! distance (beyond the thesis: where does the learned shadow vanish?).
//!
//! Conventions. The plane is the scene's first receiver (thesis: z = −1). It is
//! sampled at `n × n` points on a square of half size `extent` centred at the
//! foot of the origin on the plane, in the frame of the plane's normal. For each
//! distance `d` the light is placed at `d · direction` for every direction of
//! [`GroundSettings::directions`] (elevation and azimuth about the plane normal);
//! a mask pixel is "in shadow" when its segment to the light is occluded. The IoU
//! per distance is the mean over directions. A distance at or inside the bounding
//! sphere is moved just outside it (`r_min · (1 + 10⁻³)`), where the network still
//! answers (Algorithm-1 radii start at `r_min`).
//!
//! Beside the IoU, per distance: the image-space confusion of the learned mask
//! against the traced one (pixels summed over directions; a false negative is a
//! pixel of traced shadow the learned mask lights, a light leak; a false positive
//! a phantom shadow pixel), and how the learned back end routes the distance's
//! segments ([`crate::visibility::neural::segment_query`]: to the network,
//! skipped as visible, or traced), so that no IoU is propped up by tracing.

use crate::geometry::spawn::SHADOW_SEGMENT_SHRINK;
use crate::geometry::{Frame, Ray};
use crate::metrics::{iou, Confusion};
use crate::visibility::neural::{segment_query, QueryCounts, SegmentQuery};
use crate::visibility::Visibility;
use glam::Vec3;
use rayon::prelude::*;

/// Where the masks are taken and which lights are used.
#[derive(Clone, Debug, serde::Serialize)]
pub struct GroundSettings {
    /// A point of the receiver plane.
    pub plane_point: Vec3,
    /// Unit normal of the receiver plane (the lit side).
    pub plane_normal: Vec3,
    /// Half size of the sampled square.
    pub extent: f32,
    /// Samples along each side.
    pub resolution: u32,
    /// Light distances from the object's centre.
    pub distances: Vec<f32>,
    /// Light directions as (elevation, azimuth) in degrees about the plane normal.
    pub directions: Vec<(f32, f32)>,
}

impl GroundSettings {
    /// The thesis's ground plane z = −1, distances 1…7, six directions.
    pub fn thesis(plane_point: Vec3, plane_normal: Vec3) -> Self {
        GroundSettings {
            plane_point,
            plane_normal,
            extent: 4.0,
            resolution: 96,
            distances: (1..=7).map(|d| d as f32).collect(),
            directions: vec![
                (45.0, 30.0),
                (45.0, 150.0),
                (45.0, 270.0),
                (70.0, 90.0),
                (70.0, 210.0),
                (70.0, 330.0),
            ],
        }
    }

    /// Unit direction of `(elevation, azimuth)` in degrees.
    pub fn direction(&self, elevation: f32, azimuth: f32) -> Vec3 {
        // Spherical coordinates in the plane's frame: z along the normal, so the
        // elevation is the angle above the plane.
        let frame = Frame::from_z(self.plane_normal);
        let (se, ce) = elevation.to_radians().sin_cos();
        let (sa, ca) = azimuth.to_radians().sin_cos();
        frame.to_world(Vec3::new(ce * ca, ce * sa, se)).normalize()
    }

    /// The sample points of the plane, row-major.
    pub fn points(&self) -> Vec<Vec3> {
        let normal = self.plane_normal.normalize();
        let frame = Frame::from_z(normal);
        // Foot of the origin on the plane.
        let centre = normal * self.plane_point.dot(normal);
        // Pixel centres of an n × n grid over [−extent, extent]², row 0 at +v.
        let n = self.resolution;
        let pixel = 2.0 * self.extent / n as f32;
        (0..n * n)
            .map(|k| {
                let u = -self.extent + ((k % n) as f32 + 0.5) * pixel;
                let v = self.extent - ((k / n) as f32 + 0.5) * pixel;
                centre + frame.to_world(Vec3::new(u, v, 0.0))
            })
            .collect()
    }
}

/// Segments from `points` to `light`, shortened toward the light.
pub fn segments_to(points: &[Vec3], light: Vec3) -> Vec<Ray> {
    points
        .iter()
        .map(|&point| {
            // Unit direction and the distance shortened so that the light's own
            // surface never occludes (see `SHADOW_SEGMENT_SHRINK`).
            let to_light = light - point;
            let distance = to_light.length();
            Ray::with_t_max(point, to_light / distance, distance * SHADOW_SEGMENT_SHRINK)
        })
        .collect()
}

/// IoU of the learned mask at one distance.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DistanceIou {
    /// Nominal distance.
    pub distance: f32,
    /// Distance actually used (moved outside the bounding sphere if needed).
    pub effective_distance: f32,
    /// IoU per direction.
    pub per_direction: Vec<f64>,
    /// Mean over directions.
    pub iou: f64,
    /// Shadow pixels of the ray-traced masks (summed over directions).
    pub traced_shadow_pixels: u64,
    /// Shadow pixels of the learned masks.
    pub learned_shadow_pixels: u64,
    /// Learned against traced mask pixels, summed over directions.
    pub confusion: Confusion,
    /// How the learned back end routes the segments, summed over directions.
    pub routing: QueryCounts,
}

/// How the learned back end routes `segments` (bounding sphere `r_min`, training
/// region `r_max`): to the network, visible without it, or ray traced.
pub fn routing(segments: &[Ray], r_min: f32, r_max: f32) -> QueryCounts {
    let mut counts = QueryCounts::default();
    for segment in segments {
        match segment_query(segment, r_min, r_max) {
            SegmentQuery::Network { .. } => counts.queried += 1,
            SegmentQuery::Visible => counts.skipped += 1,
            SegmentQuery::Trace => counts.traced += 1,
        }
    }
    counts
}

/// Image-space false-negative rate (light leaks) and false-positive rate (phantom
/// shadow) of the learned masks, over every distance and direction.
pub fn mask_confusion(rows: &[DistanceIou]) -> Confusion {
    rows.iter()
        .fold(Confusion::default(), |sum, row| sum.merged(row.confusion))
}

/// The masks of one light: IoU, confusion (learned against traced) and routing.
struct LightMasks {
    iou: f64,
    confusion: Confusion,
    routing: QueryCounts,
}

/// IoU of `learned` against `truth` at every distance of `settings`; `r_min` and
/// `r_max` are the bounding sphere and the training region of the learned back end.
pub fn iou_by_distance(
    settings: &GroundSettings,
    (r_min, r_max): (f32, f32),
    truth: &dyn Visibility,
    learned: &dyn Visibility,
) -> Vec<DistanceIou> {
    let points = settings.points();
    settings
        .distances
        .iter()
        .map(|&distance| {
            // A light on or inside the bounding sphere moves just outside it.
            let effective = distance.max(r_min * (1.0 + 1e-3));
            // Per direction: both masks over the same segments.
            let lights: Vec<LightMasks> = settings
                .directions
                .par_iter()
                .map(|&(elevation, azimuth)| {
                    let light = effective * settings.direction(elevation, azimuth);
                    let segments = segments_to(&points, light);
                    let mut a = vec![false; segments.len()];
                    let mut b = vec![false; segments.len()];
                    truth.occluded(&segments, &mut a);
                    learned.occluded(&segments, &mut b);
                    light_masks(&a, &b, routing(&segments, r_min, r_max))
                })
                .collect();
            distance_row(distance, effective, &lights)
        })
        .collect()
}

/// Compare one light's learned mask with its traced one.
fn light_masks(traced: &[bool], learned: &[bool], routing: QueryCounts) -> LightMasks {
    LightMasks {
        iou: iou(traced, learned),
        confusion: Confusion::from_labels(traced, learned),
        routing,
    }
}

/// One distance's row from its lights' masks.
fn distance_row(distance: f32, effective: f32, lights: &[LightMasks]) -> DistanceIou {
    // The distance's IoU is the unweighted mean over directions; counts are sums.
    let per_direction: Vec<f64> = lights.iter().map(|l| l.iou).collect();
    let confusion = lights
        .iter()
        .fold(Confusion::default(), |sum, l| sum.merged(l.confusion));
    let routing = lights
        .iter()
        .fold(QueryCounts::default(), |sum, l| QueryCounts {
            queried: sum.queried + l.routing.queried,
            skipped: sum.skipped + l.routing.skipped,
            traced: sum.traced + l.routing.traced,
        });
    DistanceIou {
        distance,
        effective_distance: effective,
        iou: per_direction.iter().sum::<f64>() / per_direction.len().max(1) as f64,
        per_direction,
        traced_shadow_pixels: confusion.true_positive + confusion.false_negative,
        learned_shadow_pixels: confusion.true_positive + confusion.false_positive,
        confusion,
        routing,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::metrics::mask_from_text as mask;
    use crate::scene::{Geometry, Sphere};
    use crate::visibility::neural::classifiers::{Constant, SphereOracle};
    use crate::visibility::neural::NeuralVisibility;
    use std::sync::Arc;

    fn small() -> GroundSettings {
        let mut settings = GroundSettings::thesis(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        settings.resolution = 32;
        settings.distances = vec![1.0, 3.0, 7.0];
        settings
    }

    #[test]
    fn directions_are_unit_and_above_the_plane() {
        let settings = small();
        for &(e, a) in &settings.directions {
            let d = settings.direction(e, a);
            assert!((d.length() - 1.0).abs() < 1e-6);
            assert!((d.z - e.to_radians().sin()).abs() < 1e-6);
        }
        let points = settings.points();
        assert!(points.iter().all(|p| (p.z + 1.0).abs() < 1e-6));
    }

    #[test]
    fn exact_oracle_has_iou_one_and_always_visible_has_iou_zero() {
        let geometry = Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            }],
            ..Geometry::default()
        };
        let tracer: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
        let oracle = NeuralVisibility::new(
            Arc::new(SphereOracle {
                center: Vec3::ZERO,
                radius: 0.5,
                sharpness: 50.0,
            }),
            tracer.clone(),
            1.0,
            7.0,
        );
        let settings = small();
        let pixels = settings.directions.len() as u64 * 32 * 32;
        for row in iou_by_distance(&settings, (1.0, 7.0), tracer.as_ref(), &oracle) {
            assert_eq!(row.iou, 1.0, "distance {}", row.distance);
            assert!(row.traced_shadow_pixels > 0);
            assert_eq!(
                row.confusion.false_negative + row.confusion.false_positive,
                0
            );
            assert_eq!(row.routing.total(), pixels);
            assert!(row.routing.queried > 0 && row.routing.skipped > 0);
        }
        let visible = NeuralVisibility::new(Arc::new(Constant(-1.0)), tracer.clone(), 1.0, 7.0);
        let rows = iou_by_distance(&settings, (1.0, 7.0), tracer.as_ref(), &visible);
        for row in &rows {
            assert_eq!(row.iou, 0.0);
            assert_eq!(row.learned_shadow_pixels, 0);
        }
        // "Always visible" leaks every shadow pixel and makes no phantom.
        let masks = mask_confusion(&rows);
        assert_eq!(masks.false_negative_rate(), 1.0);
        assert_eq!(masks.false_positive_rate(), 0.0);
    }

    #[test]
    fn image_space_rates_of_hand_made_masks() {
        // Light 1: traced A (4 px), learned B (5 px): TP 3, FN 1, FP 2, TN 10,
        // IoU 3/6. Light 2: learned = traced: TP 4, TN 12, IoU 1.
        let a = mask("##.. ##.. .... ....");
        let b = mask("#... ###. .... ...#");
        let counts = QueryCounts {
            queried: 5,
            skipped: 10,
            traced: 1,
        };
        let lights = [light_masks(&a, &b, counts), light_masks(&a, &a, counts)];
        let row = distance_row(3.0, 3.0, &lights);
        assert_eq!(row.per_direction, vec![0.5, 1.0]);
        assert_eq!(row.iou, 0.75);
        assert_eq!(
            (row.traced_shadow_pixels, row.learned_shadow_pixels),
            (8, 9)
        );
        let total = mask_confusion(&[row.clone(), row]);
        // Over both rows: FN 2 of 16 shadow pixels, FP 4 of 48 lit ones.
        assert_eq!(total.false_negative_rate(), 2.0 / 16.0);
        assert_eq!(total.false_positive_rate(), 4.0 / 48.0);
    }

    #[test]
    fn routing_counts_each_way_a_segment_is_answered() {
        let segment = |from: Vec3, to: Vec3| {
            let d = to - from;
            Ray::with_t_max(from, d.normalize(), d.length())
        };
        let segments = [
            // Misses the unit sphere: visible without the network.
            segment(Vec3::new(-3.0, 0.0, 2.0), Vec3::new(3.0, 0.0, 2.0)),
            // Crosses it with both ends outside: the network.
            segment(Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.0, 0.5, 3.0)),
            segment(Vec3::new(2.0, 0.0, -1.0), Vec3::new(-2.0, 0.1, 1.0)),
            // Starts inside it: traced.
            segment(Vec3::new(0.0, 0.0, 0.5), Vec3::new(0.0, 0.0, 3.0)),
        ];
        let counts = routing(&segments, 1.0, 7.0);
        assert_eq!((counts.queried, counts.skipped, counts.traced), (2, 1, 1));
    }
}
