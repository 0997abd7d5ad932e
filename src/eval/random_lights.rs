//! Lights nobody chose: a seeded set of random lights in the training shell,
//! measured on the ground masks beside the fixed grid of [`super::ground`].
//!
//! Contract. Light `i` is drawn from `stream(seed, Domain::RandomLights, i)`, a
//! stream that no training, preset or threshold code reads (its key differs from
//! every other domain's; `sampling::rng` tests it). Its centre is uniform in
//! volume in the shell `r_min ≤ |p| ≤ r_max` (radius by the inverse CDF
//! `r = ∛(r_min³ + u (r_max³ − r_min³))`, direction uniform on the sphere),
//! restricted by rejection to the lit side of the receiver plane (at least
//! [`PLANE_CLEARANCE`] above it: a light below the plane lights none of it; after
//! [`MAX_ATTEMPTS`] rejected draws the light is put straight above the object at
//! the last radius). Its sphere radius is uniform in `[0, max_radius]`. A sphere
//! light is measured at `samples` fixed points on its surface (a Fibonacci
//! sphere), its masks pooled ([`super::ground::compare_light`]); a point light
//! (radius 0) at its centre.

use super::ground::{clipping, compare_light, GroundSettings};
use super::per_light::{LightEntry, LightSet};
use crate::sampling::rng::{stream, uniform_f32, Domain};
use crate::visibility::Visibility;
use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::PI;

/// Least height of a random light's centre above the receiver plane.
pub const PLANE_CLEARANCE: f32 = 0.05;

/// Rejected draws before a light is put straight above the object.
pub const MAX_ATTEMPTS: usize = 256;

/// How many random lights, and how each is measured.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RandomLightSettings {
    /// Number of lights.
    pub count: usize,
    /// Largest sphere radius (radii uniform in `[0, max_radius]`).
    pub max_radius: f32,
    /// Sample points on a sphere light's surface.
    pub samples: usize,
}

/// One random light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RandomLight {
    /// Centre.
    pub position: Vec3,
    /// Sphere radius (0: a point light).
    pub radius: f32,
}

/// The random lights of `seed` in the shell `(r_min, r_max)` above the plane of
/// `ground` (module docs).
pub fn draw_random_lights(
    seed: u64,
    settings: &RandomLightSettings,
    (r_min, r_max): (f32, f32),
    ground: &GroundSettings,
) -> Vec<RandomLight> {
    let normal = ground.plane_normal.normalize();
    let height = |p: Vec3| (p - ground.plane_point).dot(normal);
    (0..settings.count as u64)
        .map(|index| {
            let mut rng = stream(seed, Domain::RandomLights, index);
            let mut position = Vec3::ZERO;
            let mut accepted = false;
            for _ in 0..MAX_ATTEMPTS {
                // Radius by the inverse CDF of r² on [r_min, r_max]; direction
                // uniform: z uniform in [−1, 1], azimuth uniform.
                let cubes = r_min.powi(3) + uniform_f32(&mut rng) * (r_max.powi(3) - r_min.powi(3));
                let radius = cubes.cbrt();
                let z = 1.0 - 2.0 * uniform_f32(&mut rng);
                let phi = 2.0 * PI * uniform_f32(&mut rng);
                let planar = (1.0 - z * z).max(0.0).sqrt();
                position = radius * Vec3::new(planar * phi.cos(), planar * phi.sin(), z);
                if height(position) >= PLANE_CLEARANCE {
                    accepted = true;
                    break;
                }
            }
            if !accepted {
                position = position.length() * normal;
            }
            RandomLight {
                position,
                radius: settings.max_radius * uniform_f32(&mut rng),
            }
        })
        .collect()
}

/// `count` points on the surface of `light` (its centre for a point light or a
/// count of at most 1): a Fibonacci sphere, evenly spread and fixed.
pub fn sample_points(light: &RandomLight, count: usize) -> Vec<Vec3> {
    if light.radius <= 0.0 || count <= 1 {
        return vec![light.position];
    }
    // Golden-angle spiral: z at the centres of `count` equal bands of [−1, 1].
    let golden = PI * (3.0 - 5.0f32.sqrt());
    (0..count)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f32 + 1.0) / count as f32;
            let planar = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f32;
            light.position + light.radius * Vec3::new(planar * phi.cos(), planar * phi.sin(), z)
        })
        .collect()
}

/// Every random light measured on the ground masks of `ground`: `learned`
/// against `truth`, with the bounding sphere and training region `radii`.
pub fn random_light_set(
    ground: &GroundSettings,
    lights: &[RandomLight],
    samples: usize,
    radii: (f32, f32),
    truth: &dyn Visibility,
    learned: &dyn Visibility,
) -> LightSet {
    let points = ground.points();
    let entries = lights
        .par_iter()
        .map(|light| {
            let light_samples = sample_points(light, samples);
            let mut result = compare_light(&points, &light_samples, radii, truth, learned);
            result.position = light.position.to_array();
            (result.elevation, result.azimuth) = ground.angles_of(light.position);
            let clip = clipping(ground, &light_samples, truth);
            let distance = light.position.length();
            let mut entry =
                LightEntry::of(&result, (distance, distance), light.radius, radii.0, clip);
            // Drawn in the training shell: every random light counts.
            entry.on_bounding_sphere = false;
            entry
        })
        .collect();
    LightSet::of(entries)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{Geometry, Sphere};
    use crate::visibility::neural::classifiers::{Constant, SphereOracle};
    use crate::visibility::neural::NeuralVisibility;
    use std::sync::Arc;

    fn settings(count: usize) -> RandomLightSettings {
        RandomLightSettings {
            count,
            max_radius: 0.5,
            samples: 4,
        }
    }

    fn ground() -> GroundSettings {
        let mut ground = GroundSettings::thesis(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        ground.resolution = 24;
        ground
    }

    #[test]
    fn random_lights_are_seeded_in_the_shell_above_the_plane() {
        let (a, b) = (settings(200), ground());
        let lights = draw_random_lights(7, &a, (1.0, 7.0), &b);
        assert_eq!(lights, draw_random_lights(7, &a, (1.0, 7.0), &b));
        assert_ne!(lights, draw_random_lights(8, &a, (1.0, 7.0), &b));
        // A prefix of a larger set is the smaller set: each light has its own stream.
        assert_eq!(
            &lights[..5],
            &draw_random_lights(7, &settings(5), (1.0, 7.0), &b)[..]
        );
        for light in &lights {
            let r = light.position.length();
            assert!((1.0..=7.0 + 1e-4).contains(&r), "{r}");
            assert!(light.position.z + 1.0 >= PLANE_CLEARANCE);
            assert!((0.0..0.5).contains(&light.radius));
        }
        // Uniform in volume: P(r < 4) = (4³ − 1) / (7³ − 1) ≈ 0.18 before the
        // plane cut; the cut z ≥ −0.95 keeps more of the small radii, so the
        // share lies between 0.18 and 0.4, far from the 0.5 of a radius uniform
        // in [1, 7].
        let near = lights.iter().filter(|l| l.position.length() < 4.0).count();
        assert!((30..=80).contains(&near), "{near} of 200 within r < 4");
        // Radii uniform in [0, 0.5): mean 0.25 within 5 standard errors.
        let mean = lights.iter().map(|l| l.radius).sum::<f32>() / 200.0;
        assert!(
            (mean - 0.25).abs() < 5.0 * 0.5 / (12.0f32 * 200.0).sqrt(),
            "{mean}"
        );
    }

    #[test]
    fn sphere_light_points_lie_on_its_surface_and_a_point_light_is_its_centre() {
        let light = RandomLight {
            position: Vec3::new(1.0, 2.0, 3.0),
            radius: 0.4,
        };
        let points = sample_points(&light, 8);
        assert_eq!(points.len(), 8);
        for p in &points {
            assert!(((*p - light.position).length() - 0.4).abs() < 1e-5);
        }
        // Evenly spread: the mean of the points is near the centre.
        let mean = points.iter().copied().sum::<Vec3>() / 8.0;
        assert!((mean - light.position).length() < 0.1);
        let point = RandomLight {
            radius: 0.0,
            ..light
        };
        assert_eq!(sample_points(&point, 8), vec![light.position]);
    }

    #[test]
    fn the_exact_oracle_scores_one_and_always_visible_zero_on_random_lights() {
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
        let ground = ground();
        let lights = draw_random_lights(1, &settings(3), (1.0, 7.0), &ground);
        let set = random_light_set(&ground, &lights, 4, (1.0, 7.0), tracer.as_ref(), &oracle);
        assert_eq!(set.lights.len(), 3);
        assert_eq!(set.iou_min, 1.0);
        for (entry, light) in set.lights.iter().zip(&lights) {
            assert_eq!(entry.radius, light.radius);
            assert_eq!(entry.position, light.position.to_array());
            assert!(entry.traced_shadow_pixels > 0);
        }
        let visible = NeuralVisibility::new(Arc::new(Constant(-1.0)), tracer.clone(), 1.0, 7.0);
        let set = random_light_set(&ground, &lights, 4, (1.0, 7.0), tracer.as_ref(), &visible);
        assert_eq!((set.iou_min, set.iou_mean), (0.0, 0.0));
        assert!(set.lights.iter().all(|l| l.leak == 1.0 && l.phantom == 0.0));
    }
}
