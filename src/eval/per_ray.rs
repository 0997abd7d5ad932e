//! Per-ray accuracy on fresh Algorithm-1 rays, split into the silhouette band and
//! the rest, with the confusion matrix and the class distribution (thesis Fig. 6.1,
//! 6.2).
//!
//! Conventions. The rays are rows of [`generate_rows`] in the
//! [`Domain::Evaluation`] stream (never seen in training, which uses `Dataset` and
//! `Validation`), labelled by the ground-truth back end. A ray is in the
//! *silhouette band* when turning its direction by the angle `band_angle` toward
//! any of [`BAND_PROBES`] evenly spaced directions around it changes its
//! ground-truth label: it passes within about `band_angle · distance` of the
//! object's silhouette, where the hard cases are. The network answers the ray
//! itself (`(p, ω)` as sampled), `occluded ⇔ z > 0`.

use crate::dataset::generate_rows;
use crate::geometry::{Frame, Ray};
use crate::metrics::Confusion;
use crate::sampling::rng::Domain;
use crate::scene::SamplingParams;
use crate::visibility::neural::{RayClassifier, INPUT_SIZE};
use crate::visibility::Visibility;
use glam::Vec3;
use rayon::prelude::*;

/// Probe directions around a ray for the silhouette-band test.
pub const BAND_PROBES: usize = 8;

/// Rays per parallel work item.
const CHUNK: usize = 8192;

/// Per-ray results.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct PerRayAccuracy {
    /// Rays evaluated.
    pub rays: u64,
    /// Probe angle of the silhouette band, radians.
    pub band_angle: f32,
    /// Rays in the silhouette band.
    pub band_rays: u64,
    /// Confusion over every ray.
    pub confusion: Confusion,
    /// Confusion over silhouette-band rays.
    pub band: Confusion,
    /// Confusion over the other rays.
    pub other: Confusion,
}

/// Evaluate `classifier` on `count` Algorithm-1 rays labelled by `truth`.
pub fn per_ray_accuracy(
    params: &SamplingParams,
    truth: &dyn Visibility,
    classifier: &dyn RayClassifier,
    seed: u64,
    count: usize,
    band_angle: f32,
) -> PerRayAccuracy {
    // Fixed chunks of rows, so the rows (keyed by index) and the sums do not
    // depend on the thread count.
    let chunks: Vec<(usize, usize)> = (0..count)
        .step_by(CHUNK)
        .map(|start| (start, CHUNK.min(count - start)))
        .collect();
    let parts: Vec<(Confusion, Confusion)> = chunks
        .par_iter()
        .map(|&(start, len)| {
            let mut x = vec![0.0f32; len * INPUT_SIZE];
            let mut y = vec![0u8; len];
            generate_rows(
                params,
                truth,
                seed,
                Domain::Evaluation,
                start as u64,
                &mut x,
                &mut y,
            );
            // The network's answers (z > 0: occluded), then each ray's region.
            let mut logits = vec![0.0f32; len];
            classifier.logits(&x, &mut logits);
            let in_band = silhouette_band(truth, &x, &y, band_angle);
            let mut band = Confusion::default();
            let mut other = Confusion::default();
            for i in 0..len {
                let target = if in_band[i] { &mut band } else { &mut other };
                target.add(y[i] == 1, logits[i] > 0.0);
            }
            (band, other)
        })
        .collect();
    // Merge in chunk order.
    let (band, other) = parts.into_iter().fold(
        (Confusion::default(), Confusion::default()),
        |(a, b), (c, d)| (a.merged(c), b.merged(d)),
    );
    PerRayAccuracy {
        rays: count as u64,
        band_angle,
        band_rays: band.total(),
        confusion: band.merged(other),
        band,
        other,
    }
}

/// For each row `(p, ω)` of `x` with label `y`: does a probe turned by `angle`
/// change the ground-truth label?
pub fn silhouette_band(truth: &dyn Visibility, x: &[f32], y: &[u8], angle: f32) -> Vec<bool> {
    // Probe k: ω turned by `angle` toward azimuth 2πk/K in ω's own frame.
    let (sin, cos) = angle.sin_cos();
    let mut probes = Vec::with_capacity(y.len() * BAND_PROBES);
    for row in x.chunks_exact(INPUT_SIZE) {
        let p = Vec3::new(row[0], row[1], row[2]);
        let omega = Vec3::new(row[3], row[4], row[5]);
        let frame = Frame::from_z(omega);
        for k in 0..BAND_PROBES {
            let phi = std::f32::consts::TAU * k as f32 / BAND_PROBES as f32;
            let local = Vec3::new(sin * phi.cos(), sin * phi.sin(), cos);
            probes.push(Ray::new(p, frame.to_world(local).normalize()));
        }
    }
    // One batch of every probe; a ray is in the band when any probe's label
    // differs from its own.
    let mut answers = vec![false; probes.len()];
    truth.occluded(&probes, &mut answers);
    y.iter()
        .zip(answers.chunks_exact(BAND_PROBES))
        .map(|(&label, probe)| probe.iter().any(|&a| a != (label == 1)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{DirectionSampler, Geometry, RadialLaw, Sphere};
    use crate::visibility::neural::classifiers::{Constant, SphereOracle};

    fn params() -> SamplingParams {
        SamplingParams {
            alpha: 0.15,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        }
    }

    fn sphere() -> BruteForce {
        BruteForce::new(&Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            }],
            ..Geometry::default()
        })
    }

    #[test]
    fn band_holds_the_rays_near_the_sphere_silhouette() {
        // Rays from (0, 0, 3) toward −z, offset sideways by b: the silhouette is at
        // b = r = 0.5; a probe of angle α moves the ray by about 3α at the sphere.
        let truth = sphere();
        let offsets = [0.0f32, 0.3, 0.49, 0.51, 0.7];
        let mut x = Vec::new();
        let mut y = Vec::new();
        for &b in &offsets {
            let omega = (Vec3::new(b, 0.0, 0.0) - Vec3::new(0.0, 0.0, 3.0)).normalize();
            x.extend_from_slice(&[0.0, 0.0, 3.0, omega.x, omega.y, omega.z]);
            y.push((b < 0.5) as u8);
        }
        let band = silhouette_band(&truth, &x, &y, 0.01);
        assert_eq!(band, vec![false, false, true, true, false]);
    }

    #[test]
    fn an_exact_oracle_is_right_everywhere_and_a_constant_is_not() {
        let truth = sphere();
        let oracle = SphereOracle {
            center: Vec3::ZERO,
            radius: 0.5,
            sharpness: 100.0,
        };
        let result = per_ray_accuracy(&params(), &truth, &oracle, 3, 5000, 0.01);
        assert_eq!(result.rays, 5000);
        assert_eq!(result.confusion.total(), 5000);
        assert!(
            result.confusion.accuracy() > 0.999,
            "{:?}",
            result.confusion
        );
        assert!(result.band_rays > 0 && result.band_rays < 5000);
        let visible = per_ray_accuracy(&params(), &truth, &Constant(-1.0), 3, 5000, 0.01);
        // "Always visible": every occluded ray is a false negative, no false positive.
        assert_eq!(visible.confusion.false_negative_rate(), 1.0);
        assert_eq!(visible.confusion.false_positive_rate(), 0.0);
        let share = visible.confusion.class_distribution()[1];
        assert!((visible.confusion.accuracy() - (1.0 - share)).abs() < 1e-12);
    }
}
