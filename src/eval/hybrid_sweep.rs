//! The hybrid back end swept over its confidence τ: the ground-shadow accuracy it
//! reaches and the share of the network's work it hands back to ray tracing.
//!
//! Contract. For each τ, the hybrid ([`crate::visibility::hybrid`]) answers the
//! ground masks of [`super::ground`]; its IoU and image-space rates are measured
//! against the ground truth as the learned back end's are. `handed_back` is the
//! fraction of the segments routed to the network that the hybrid ray traces
//! because `|σ(z) − 0.5| < τ`; `traced_fraction` the fraction of all ground
//! segments ray traced (those with an end inside the bounding sphere included).
//! Beside the per-distance means, each τ has the lowest IoU of any single light
//! outside the bounding sphere ([`super::per_light`]), the leak over those
//! lights, the phantom rate over the asked pixels, and (filled by the evaluation
//! from [`super::per_ray`]) its silhouette-band accuracy at every width, and
//! ([`hybrid_flip`]) the light sweep's shadow-region FLIP rendered with the
//! hybrid at that τ, as the learned back end's is.

use super::ground::{iou_by_distance, mask_confusion, GroundSettings};
use super::per_light::{asked_phantom, fixed_light_set, mask_outside_sphere};
use super::sweep::{sweep_mean, sweep_rows, SweepSettings};
use crate::accel::Tracer;
use crate::scene::Scene;
use crate::visibility::hybrid::HybridVisibility;
use crate::visibility::neural::RayClassifier;
use crate::visibility::Visibility;
use crate::Result;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The hybrid at one τ.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HybridPoint {
    /// Confidence τ.
    pub confidence: f32,
    /// Lowest mean IoU over the distances.
    pub min_iou: f64,
    /// Mean IoU over the distances.
    pub mean_iou: f64,
    /// Image-space false-negative (light leak) rate.
    pub mask_false_negative_rate: f64,
    /// Image-space false-positive (phantom) rate.
    pub mask_false_positive_rate: f64,
    /// Lowest IoU of any single light outside the bounding sphere.
    pub min_iou_over_lights: f64,
    /// Light leak over the lights outside the bounding sphere.
    pub leak_outside_sphere: f64,
    /// Phantom rate over the pixels whose segment the network is asked.
    pub mask_false_positive_rate_asked: f64,
    /// Silhouette-band accuracy per band width (key: the width in radians as
    /// text; filled from the per-ray rays when measured).
    pub band_accuracy: BTreeMap<String, f64>,
    /// Fraction of the network's segments ray traced as unconfident.
    pub handed_back: f64,
    /// Fraction of every ground segment ray traced.
    pub traced_fraction: f64,
    /// ns per query on the crossing set (filled from the timing, when measured).
    pub crossing_ns: Option<f64>,
    /// Shadow-region FLIP of the sphere-light sweep rendered with this hybrid
    /// (filled by [`hybrid_flip`], when measured).
    pub flip_shadow: Option<f64>,
    /// The same for the point-light sweep.
    pub flip_shadow_hard: Option<f64>,
}

/// The hybrid at each of `confidences` on the ground masks of `ground`.
pub fn hybrid_sweep(
    ground: &GroundSettings,
    (r_min, r_max): (f32, f32),
    truth: Arc<dyn Visibility>,
    classifier: Arc<dyn RayClassifier>,
    confidences: &[f32],
) -> Result<Vec<HybridPoint>> {
    let mut points = Vec::new();
    for &tau in confidences {
        let hybrid = HybridVisibility::new(classifier.clone(), truth.clone(), r_min, r_max, tau)?;
        let rows = iou_by_distance(ground, (r_min, r_max), truth.as_ref(), &hybrid);
        let masks = mask_confusion(&rows);
        // Routing is the learned back end's; the hybrid traces those with an end
        // inside the sphere and, beyond them, its unconfident network answers.
        let routed = rows.iter().fold((0u64, 0u64), |(queried, traced), r| {
            (queried + r.routing.queried, traced + r.routing.traced)
        });
        let counts = hybrid.counts();
        let unconfident = counts.traced.saturating_sub(routed.1);
        points.push(HybridPoint {
            confidence: tau,
            min_iou: rows.iter().map(|r| r.iou).fold(f64::INFINITY, f64::min),
            mean_iou: rows.iter().map(|r| r.iou).sum::<f64>() / rows.len().max(1) as f64,
            mask_false_negative_rate: masks.false_negative_rate(),
            mask_false_positive_rate: masks.false_positive_rate(),
            min_iou_over_lights: fixed_light_set(&rows, &[], r_min).iou_min,
            leak_outside_sphere: mask_outside_sphere(&rows, r_min).leak,
            mask_false_positive_rate_asked: asked_phantom(&rows),
            band_accuracy: BTreeMap::new(),
            handed_back: unconfident as f64 / routed.0.max(1) as f64,
            traced_fraction: counts.traced_fraction(),
            crossing_ns: None,
            flip_shadow: None,
            flip_shadow_hard: None,
        });
    }
    Ok(points)
}

/// Each point's sweep FLIP: the light sweep of `settings` rendered with the
/// hybrid at the point's τ on the receiver's segments (self-shadowing ray traced,
/// as for the learned back end), against `tracer`'s renders.
pub fn hybrid_flip(
    scene: &Scene,
    tracer: &dyn Tracer,
    (truth, classifier): (Arc<dyn Visibility>, Arc<dyn RayClassifier>),
    settings: &SweepSettings,
    points: &mut [HybridPoint],
) -> Result<()> {
    let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
    for point in points {
        let hybrid = HybridVisibility::new(
            classifier.clone(),
            truth.clone(),
            r_min,
            r_max,
            point.confidence,
        )?;
        let rows = sweep_rows(scene, tracer, &hybrid, settings)?;
        point.flip_shadow = Some(sweep_mean(&rows, true, |r| r.flip_shadow));
        point.flip_shadow_hard = Some(sweep_mean(&rows, false, |r| r.flip_shadow));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{Geometry, Sphere};
    use crate::visibility::neural::classifiers::Constant;
    use glam::Vec3;

    #[test]
    fn tracing_everything_is_exact_and_hands_everything_back() {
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
        ground.distances = vec![2.0, 6.0];
        // A logit of 0.1 is confident at τ = 0 (kept: always occluded) and not at
        // τ = 0.45 (every network segment traced: exact masks).
        let points = hybrid_sweep(
            &ground,
            (1.0, 7.0),
            truth,
            Arc::new(Constant(0.1)),
            &[0.0, 0.45],
        )
        .unwrap();
        assert_eq!(points[0].handed_back, 0.0);
        assert_eq!(points[0].mask_false_negative_rate, 0.0);
        assert!(points[0].mask_false_positive_rate > 0.0);
        assert_eq!(points[1].handed_back, 1.0);
        assert_eq!((points[1].min_iou, points[1].mean_iou), (1.0, 1.0));
        assert_eq!(points[1].min_iou_over_lights, 1.0);
        assert_eq!(points[1].leak_outside_sphere, 0.0);
        // "Occluded" trusted everywhere: every lit pixel the network is asked
        // about is a phantom, and some lit pixels are not asked.
        assert_eq!(points[0].mask_false_positive_rate_asked, 1.0);
        assert!(points[0].mask_false_positive_rate < 1.0);
        assert!(points[1].traced_fraction > 0.0 && points[1].traced_fraction < 1.0);
    }

    #[test]
    fn a_hybrid_that_traces_everything_renders_the_truth_and_one_that_traces_nothing_does_not() {
        let scene = crate::eval::fixtures::analytic_sphere_scene(24, 16);
        let tracer = BruteForce::new(&scene.geometry);
        let truth: Arc<dyn Visibility> = Arc::new(BruteForce::new(&scene.geometry));
        let mut ground = GroundSettings::thesis(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        ground.resolution = 8;
        ground.distances = vec![3.0];
        // Logit 0.1: trusted (occluded) at τ = 0, traced at τ = 0.45.
        let classifier: Arc<dyn RayClassifier> = Arc::new(Constant(0.1));
        let radii = (scene.normalisation.r_min, scene.sampling.r_max);
        let mut points = hybrid_sweep(
            &ground,
            radii,
            truth.clone(),
            classifier.clone(),
            &[0.0, 0.45],
        )
        .unwrap();
        let settings = SweepSettings {
            x_positions: vec![-1.5, 1.5],
            spp: 1,
            ..SweepSettings::default()
        };
        hybrid_flip(&scene, &tracer, (truth, classifier), &settings, &mut points).unwrap();
        // Everything traced: the same renders as the truth's, FLIP exactly 0.
        assert_eq!(points[1].flip_shadow, Some(0.0));
        assert_eq!(points[1].flip_shadow_hard, Some(0.0));
        // "Occluded" trusted everywhere darkens lit receiver pixels: FLIP > 0.
        assert!(points[0].flip_shadow.unwrap() > 0.0);
        assert!(points[0].flip_shadow_hard.unwrap() > 0.0);
    }
}
