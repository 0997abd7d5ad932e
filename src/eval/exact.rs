//! The exact mode measured: the light sweep rendered with the exact back end
//! against the ground truth's renders with the same samples, pixel by pixel.
//!
//! Contract. [`exact_sweep`] renders every light of the sweep (point lights,
//! then sphere lights of the sweep's radius) twice with the same seed — ray
//! traced, and with the exact mode answering the receiver's segments — and
//! counts the pixels whose linear RGB differs in any channel, with the largest
//! absolute difference. The exact mode's promise is 0; a difference can only
//! come from a network answer its calibration trusted wrongly. The traced
//! fraction is over the receiver segments the exact back end was handed.

use super::sweep::{render_pairs, SweepSettings};
use crate::accel::Tracer;
use crate::nn::calibration::{ExactCalibration, LogitThresholds};
use crate::scene::Scene;
use crate::train::calibrate::CalibrationSource;
use crate::visibility::neural::QueryCounts;
use crate::visibility::Visibility;
use crate::Result;

/// The `exact` object of `rayvis eval --json`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ExactSummary {
    /// Where the network is trusted.
    pub thresholds: LogitThresholds,
    /// The calibration those come from.
    pub calibration: ExactCalibration,
    /// Whether it was the model file's or made for this run.
    pub calibration_source: CalibrationSource,
    /// Render pairs compared (the sweep's lights, point then sphere).
    pub renders: u64,
    /// Pixels compared over all pairs.
    pub pixels: u64,
    /// Pixels that differ from the ray-traced render in any channel.
    pub differing_pixels: u64,
    /// Largest absolute difference of a channel (linear radiance).
    pub max_pixel_difference: f64,
    /// Fraction of the exact back end's receiver segments it ray traced.
    pub traced_fraction: f64,
    /// How it answered them.
    pub routing: QueryCounts,
    /// Lowest mean ground-shadow IoU over the light distances (the ground
    /// masks with the exact mode against the truth's).
    pub iou_min: f64,
    /// Lowest ground-shadow IoU of any single light outside the bounding sphere.
    pub iou_min_over_lights: f64,
    /// Image-space light leak of those masks.
    pub mask_false_negative_rate: f64,
    /// Image-space phantom rate of those masks.
    pub mask_false_positive_rate: f64,
}

/// What the comparison of the renders found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelDifference {
    /// Render pairs.
    pub renders: u64,
    /// Pixels compared.
    pub pixels: u64,
    /// Pixels differing in any channel.
    pub differing: u64,
    /// Largest absolute channel difference.
    pub largest: f64,
}

/// Render the sweep with `exact` on the receiver's segments against the truth
/// (module docs); `exact` must be a routing back end (its counts are reset).
pub fn exact_sweep(
    scene: &Scene,
    tracer: &dyn Tracer,
    exact: &dyn Visibility,
    sweep: &SweepSettings,
) -> Result<(PixelDifference, QueryCounts)> {
    exact.reset_routing();
    let mut found = PixelDifference::default();
    for radius in [0.0, sweep.soft_radius] {
        for pair in render_pairs(scene, tracer, exact, sweep, radius)? {
            found.renders += 1;
            for (truth, test) in pair.truth.rgb.iter().zip(&pair.test.rgb) {
                found.pixels += 1;
                let bits_differ = truth
                    .iter()
                    .zip(test)
                    .any(|(a, b)| a.to_bits() != b.to_bits());
                found.differing += u64::from(bits_differ);
                for (a, b) in truth.iter().zip(test) {
                    found.largest = found.largest.max((*a as f64 - *b as f64).abs());
                }
            }
        }
    }
    Ok((found, exact.routing().unwrap_or_default()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::visibility::hybrid::HybridVisibility;
    use crate::visibility::neural::classifiers::Constant;
    use std::sync::Arc;

    #[test]
    fn tracing_everything_matches_and_a_wrong_network_is_counted() {
        let scene = crate::eval::fixtures::analytic_sphere_scene(40, 30);
        let truth: Arc<BruteForce> = Arc::new(BruteForce::new(&scene.geometry));
        let sweep = SweepSettings {
            x_positions: vec![-1.5, 1.5],
            spp: 1,
            ..SweepSettings::default()
        };
        let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
        // Nothing trusted: every segment traced, every pixel equal.
        let cautious = HybridVisibility::with_thresholds(
            Arc::new(Constant(0.0)),
            truth.clone(),
            r_min,
            r_max,
            LogitThresholds {
                visible_at_most: -1.0,
                occluded_at_least: 1.0,
            },
        );
        let (same, routing) = exact_sweep(&scene, truth.as_ref(), &cautious, &sweep).unwrap();
        assert_eq!(same.renders, 4);
        assert_eq!(same.pixels, 4 * 40 * 30);
        assert_eq!((same.differing, same.largest), (0, 0.0));
        assert_eq!(routing.queried, 0);
        assert!(routing.traced > 0);
        // "Everything visible" trusted: the sphere's shadows are lost.
        let wrong = HybridVisibility::with_thresholds(
            Arc::new(Constant(-5.0)),
            truth.clone(),
            r_min,
            r_max,
            LogitThresholds {
                visible_at_most: 0.0,
                occluded_at_least: 1.0,
            },
        );
        let (differ, routing) = exact_sweep(&scene, truth.as_ref(), &wrong, &sweep).unwrap();
        assert!(differ.differing > 0 && differ.largest > 0.0);
        assert!(routing.queried > 0);
    }
}
