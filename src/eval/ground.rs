//! Shadow masks on the receiver plane and their IoU against ray tracing, per
//! light and by light distance (beyond the thesis: where does the learned shadow
//! vanish, and for which light?).
//!
//! Conventions. The plane is the scene's first receiver (thesis: z = −1). It is
//! sampled at `n × n` points on a square of half size `extent` centred at the
//! foot of the origin on the plane, in the frame of the plane's normal. For each
//! distance `d` the light is placed at `d · direction` for every direction of
//! [`GroundSettings::directions`] (elevation and azimuth about the plane normal);
//! a mask pixel is "in shadow" when its segment to the light is occluded. A
//! distance at or inside the bounding sphere is moved just outside it
//! (`r_min · (1 + 10⁻³)`), where the network still answers (Algorithm-1 radii
//! start at `r_min`); such a light is "on the bounding sphere".
//!
//! Per light ([`LightResult`]): the image-space confusion of the learned mask
//! against the traced one (a false negative is a pixel of traced shadow the
//! learned mask lights, a light leak; a false positive a phantom shadow pixel),
//! the same confusion over the pixels whose segment the learned back end hands to
//! the network (the "asked" pixels), and the IoU. A light given by several sample
//! points (a sphere light, [`super::random_lights`]) pools the masks of its
//! points: IoU = Σ|A∩B| / Σ|A∪B| over the points. Per distance ([`DistanceIou`]):
//! the mean IoU over directions (the thesis-style figure, which can hide one bad
//! light; [`super::per_light`] reports the minimum over lights), the confusion
//! summed over directions, and how the learned back end routes the distance's
//! segments ([`crate::visibility::neural::segment_query`]: to the network,
//! skipped as visible, or traced), so that no IoU is propped up by tracing.
//!
//! Clipping ([`clipping`]). A long shadow (a grazing light, or a light below the
//! object's top, whose shadow is unbounded) can leave the square. The traced
//! masks are taken again, at the same resolution, on a square [`CLIP_MARGIN`]
//! times as large; the clipped share is the fraction of its shadow pixels that
//! lie outside the evaluated square, and `unbounded` says that the traced shadow
//! reaches the larger square's border too (the share is then a lower bound).

use crate::geometry::spawn::SHADOW_SEGMENT_SHRINK;
use crate::geometry::{Frame, Ray};
use crate::metrics::Confusion;
use crate::visibility::neural::{segment_query, QueryCounts, SegmentQuery};
use crate::visibility::Visibility;
use glam::Vec3;
use rayon::prelude::*;

/// How many times larger (in half size) the square of [`clipping`] is.
pub const CLIP_MARGIN: f32 = 2.0;

/// Half size of the thesis's ground square (the timing set keeps it).
pub const THESIS_EXTENT: f32 = 4.0;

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
            extent: THESIS_EXTENT,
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

    /// `(elevation, azimuth)` in degrees of the direction of `position` from the
    /// origin (the inverse of [`GroundSettings::direction`]).
    pub fn angles_of(&self, position: Vec3) -> (f32, f32) {
        let local = Frame::from_z(self.plane_normal).to_local(position.normalize_or_zero());
        let elevation = local.z.clamp(-1.0, 1.0).asin().to_degrees();
        let azimuth = local.y.atan2(local.x).to_degrees().rem_euclid(360.0);
        (elevation, azimuth)
    }

    /// The sample points of the plane, row-major.
    pub fn points(&self) -> Vec<Vec3> {
        self.points_in(self.whole_window(), self.resolution)
    }

    /// The whole evaluated square as a [`Window`].
    pub fn whole_window(&self) -> Window {
        Window {
            centre: [0.0, 0.0],
            half_size: self.extent,
        }
    }

    /// The pixel centres of an `n × n` grid over `window`, row-major, row 0 at +v,
    /// in the frame of [`GroundSettings::points`].
    pub fn points_in(&self, window: Window, n: u32) -> Vec<Vec3> {
        let normal = self.plane_normal.normalize();
        let frame = Frame::from_z(normal);
        // Foot of the origin on the plane.
        let foot = normal * self.plane_point.dot(normal);
        let pixel = 2.0 * window.half_size / n as f32;
        let [u0, v0] = window.centre;
        (0..n * n)
            .map(|k| {
                let u = u0 - window.half_size + ((k % n) as f32 + 0.5) * pixel;
                let v = v0 + window.half_size - ((k / n) as f32 + 0.5) * pixel;
                foot + frame.to_world(Vec3::new(u, v, 0.0))
            })
            .collect()
    }
}

/// A square of the receiver plane: centre `(u, v)` in the plane's frame (the
/// origin is the foot of the object's centre) and half size.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Window {
    /// Centre `(u, v)`.
    pub centre: [f32; 2],
    /// Half the side.
    pub half_size: f32,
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

/// One light's learned masks against its traced ones (module docs).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LightResult {
    /// The light's position (its centre for a sphere light).
    pub position: [f32; 3],
    /// Elevation of the light's direction from the origin, degrees.
    pub elevation: f32,
    /// Azimuth of that direction, degrees.
    pub azimuth: f32,
    /// IoU, pooled over the light's sample points.
    pub iou: f64,
    /// Learned against traced mask pixels (every sample point's).
    pub confusion: Confusion,
    /// The same over the pixels whose segment the network is asked.
    pub confusion_asked: Confusion,
    /// How the learned back end routes the light's segments.
    pub routing: QueryCounts,
}

/// IoU from a confusion: TP / (TP + FN + FP), 1 when both masks are empty.
pub fn confusion_iou(confusion: &Confusion) -> f64 {
    let union = confusion.true_positive + confusion.false_negative + confusion.false_positive;
    if union == 0 {
        1.0
    } else {
        confusion.true_positive as f64 / union as f64
    }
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
    /// The same over the pixels whose segment the network is asked.
    pub confusion_asked: Confusion,
    /// How the learned back end routes the segments, summed over directions.
    pub routing: QueryCounts,
    /// Every direction's light, in the order of the directions.
    pub lights: Vec<LightResult>,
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

/// The effective distance of a nominal one: moved just outside the bounding
/// sphere `r_min` when on or inside it.
pub fn effective_distance(distance: f32, r_min: f32) -> f32 {
    distance.max(r_min * (1.0 + 1e-3))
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
            let effective = effective_distance(distance, r_min);
            // Per direction: both masks over the same segments.
            let lights: Vec<LightResult> = settings
                .directions
                .par_iter()
                .map(|&(elevation, azimuth)| {
                    let light = effective * settings.direction(elevation, azimuth);
                    let mut result =
                        compare_light(&points, &[light], (r_min, r_max), truth, learned);
                    (result.elevation, result.azimuth) = (elevation, azimuth);
                    result
                })
                .collect();
            distance_row(distance, effective, lights)
        })
        .collect()
}

/// Both masks of a light given by its sample points `samples` (the first is its
/// centre, or its only point) on the plane points `points`, pooled over the points.
pub fn compare_light(
    points: &[Vec3],
    samples: &[Vec3],
    (r_min, r_max): (f32, f32),
    truth: &dyn Visibility,
    learned: &dyn Visibility,
) -> LightResult {
    let (mut confusion, mut asked) = (Confusion::default(), Confusion::default());
    let mut counts = QueryCounts::default();
    for &sample in samples {
        let segments = segments_to(points, sample);
        let mut traced = vec![false; segments.len()];
        let mut answered = vec![false; segments.len()];
        truth.occluded(&segments, &mut traced);
        learned.occluded(&segments, &mut answered);
        // The asked pixels: those whose segment the learned back end hands to
        // the network.
        let is_asked: Vec<bool> = segments
            .iter()
            .map(|s| matches!(segment_query(s, r_min, r_max), SegmentQuery::Network { .. }))
            .collect();
        let masks = mask_comparison(&traced, &answered, &is_asked);
        confusion = confusion.merged(masks.0);
        asked = asked.merged(masks.1);
        counts = summed(counts, routing(&segments, r_min, r_max));
    }
    let centre = samples.first().copied().unwrap_or(Vec3::ZERO);
    LightResult {
        position: centre.to_array(),
        elevation: 0.0,
        azimuth: 0.0,
        iou: confusion_iou(&confusion),
        confusion,
        confusion_asked: asked,
        routing: counts,
    }
}

/// The confusion of `learned` against `traced` over every pixel and over the
/// pixels marked in `asked`.
pub fn mask_comparison(
    traced: &[bool],
    learned: &[bool],
    asked: &[bool],
) -> (Confusion, Confusion) {
    let all = Confusion::from_labels(traced, learned);
    let mut over_asked = Confusion::default();
    for ((&t, &l), &a) in traced.iter().zip(learned).zip(asked) {
        if a {
            over_asked.add(t, l);
        }
    }
    (all, over_asked)
}

/// The sum of two routing counts.
fn summed(a: QueryCounts, b: QueryCounts) -> QueryCounts {
    QueryCounts {
        queried: a.queried + b.queried,
        skipped: a.skipped + b.skipped,
        traced: a.traced + b.traced,
    }
}

/// One distance's row from its lights' masks.
pub fn distance_row(distance: f32, effective: f32, lights: Vec<LightResult>) -> DistanceIou {
    // The distance's IoU is the unweighted mean over directions; counts are sums.
    let per_direction: Vec<f64> = lights.iter().map(|l| l.iou).collect();
    let confusion = lights
        .iter()
        .fold(Confusion::default(), |sum, l| sum.merged(l.confusion));
    let confusion_asked = lights
        .iter()
        .fold(Confusion::default(), |sum, l| sum.merged(l.confusion_asked));
    let routing = lights
        .iter()
        .fold(QueryCounts::default(), |sum, l| summed(sum, l.routing));
    DistanceIou {
        distance,
        effective_distance: effective,
        iou: per_direction.iter().sum::<f64>() / per_direction.len().max(1) as f64,
        per_direction,
        traced_shadow_pixels: confusion.true_positive + confusion.false_negative,
        learned_shadow_pixels: confusion.true_positive + confusion.false_positive,
        confusion,
        confusion_asked,
        routing,
        lights,
    }
}

/// How much of a light's traced shadow the evaluated square cuts off (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Clipping {
    /// Fraction of the traced shadow, on the larger square, outside the evaluated one.
    pub share: f64,
    /// The traced shadow reaches the larger square's border (the share is a lower bound).
    pub unbounded: bool,
}

/// The clipping of the traced shadow of the light with sample points `samples`.
pub fn clipping(settings: &GroundSettings, samples: &[Vec3], truth: &dyn Visibility) -> Clipping {
    let mut outer = settings.clone();
    outer.extent = settings.extent * CLIP_MARGIN;
    let points = outer.points();
    let n = outer.resolution as usize;
    // Pixel centres of the larger square inside the evaluated one: |u|, |v| < extent.
    let pixel = 2.0 * outer.extent / n as f32;
    let inside =
        |index: usize| (-outer.extent + (index as f32 + 0.5) * pixel).abs() < settings.extent;
    let (mut outside_pixels, mut shadow_pixels, mut unbounded) = (0u64, 0u64, false);
    for &sample in samples {
        let segments = segments_to(&points, sample);
        let mut traced = vec![false; segments.len()];
        truth.occluded(&segments, &mut traced);
        for (k, _) in traced.iter().enumerate().filter(|(_, &t)| t) {
            let (column, row) = (k % n, k / n);
            shadow_pixels += 1;
            outside_pixels += u64::from(!(inside(column) && inside(row)));
            unbounded |= column == 0 || row == 0 || column == n - 1 || row == n - 1;
        }
    }
    Clipping {
        share: if shadow_pixels == 0 {
            0.0
        } else {
            outside_pixels as f64 / shadow_pixels as f64
        },
        unbounded,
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

    fn sphere_tracer(radius: f32) -> Arc<dyn Visibility> {
        let geometry = Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius,
            }],
            ..Geometry::default()
        };
        Arc::new(BruteForce::new(&geometry))
    }

    #[test]
    fn directions_are_unit_and_above_the_plane_and_angles_invert_them() {
        let settings = small();
        for &(e, a) in &settings.directions {
            let d = settings.direction(e, a);
            assert!((d.length() - 1.0).abs() < 1e-6);
            assert!((d.z - e.to_radians().sin()).abs() < 1e-6);
            let (elevation, azimuth) = settings.angles_of(3.0 * d);
            assert!((elevation - e).abs() < 1e-3 && (azimuth - a).abs() < 1e-3);
        }
        let points = settings.points();
        assert!(points.iter().all(|p| (p.z + 1.0).abs() < 1e-6));
    }

    #[test]
    fn exact_oracle_has_iou_one_and_always_visible_has_iou_zero() {
        let tracer = sphere_tracer(0.5);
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
            // The asked pixels are exactly the segments routed to the network.
            assert_eq!(row.confusion_asked.total(), row.routing.queried);
            assert_eq!(row.lights.len(), settings.directions.len());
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
        // IoU 3/6. Light 2: learned = traced: TP 4, TN 12, IoU 1. Only the first
        // row of four pixels is asked: there light 1 has TP 1, FN 1, TN 2.
        let a = mask("##.. ##.. .... ....");
        let b = mask("#... ###. .... ...#");
        let asked = mask("#### .... .... ....");
        let light = |learned: &[bool]| {
            let (confusion, confusion_asked) = mask_comparison(&a, learned, &asked);
            LightResult {
                position: [0.0; 3],
                elevation: 45.0,
                azimuth: 0.0,
                iou: confusion_iou(&confusion),
                confusion,
                confusion_asked,
                routing: QueryCounts::default(),
            }
        };
        let row = distance_row(3.0, 3.0, vec![light(&b), light(&a)]);
        assert_eq!(row.per_direction, vec![0.5, 1.0]);
        assert_eq!(row.per_direction[0], crate::metrics::iou(&a, &b));
        assert_eq!(row.iou, 0.75);
        assert_eq!(
            (row.traced_shadow_pixels, row.learned_shadow_pixels),
            (8, 9)
        );
        // Over the asked pixels: 2 of light 1, 2 of light 2 lit, none phantom;
        // 1 of 4 shadow pixels leaks.
        assert_eq!(row.confusion_asked.false_positive_rate(), 0.0);
        assert_eq!(row.confusion_asked.false_negative_rate(), 0.25);
        let total = mask_confusion(&[row.clone(), row]);
        // Over both rows: FN 2 of 16 shadow pixels, FP 4 of 48 lit ones.
        assert_eq!(total.false_negative_rate(), 2.0 / 16.0);
        assert_eq!(total.false_positive_rate(), 4.0 / 48.0);
    }

    #[test]
    fn clipping_is_zero_for_a_short_shadow_and_grows_for_a_grazing_light() {
        let tracer = sphere_tracer(0.5);
        let settings = small();
        // Overhead light: the shadow of a sphere of radius 0.5 is a disc of
        // radius ≈ 0.5–0.6 under it, well inside the ±4 square.
        let overhead = clipping(&settings, &[Vec3::new(0.0, 0.0, 5.0)], tracer.as_ref());
        assert_eq!(overhead, Clipping::default());
        // A light at the height of the sphere's centre: the shadow runs to
        // infinity along the plane, so it leaves both squares.
        let level = clipping(&settings, &[Vec3::new(3.0, 0.0, 0.0)], tracer.as_ref());
        assert!(level.unbounded);
        assert!(level.share > 0.0 && level.share < 1.0, "{level:?}");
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
