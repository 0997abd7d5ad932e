//! Scenes built in code for tests and tiny runs: the thesis's analytic sphere over
//! the ground plane z = −1, normalised as Algorithm 1 requires.
//!
//! The sphere's bounding box has half diagonal `√3 r`; with α = 0.15 the
//! normalisation `(1 + α) · √3 r = r_min = 1` gives `r = 1 / (1.15 √3) ≈ 0.502`.

use crate::scene::{
    Albedo, Bounds, Camera, DirectionSampler, Geometry, Light, Normalisation, RadialLaw, Receiver,
    SamplingParams, Scene, Sphere,
};
use glam::Vec3;

/// Radius of the normalised analytic sphere.
pub fn normalised_sphere_radius() -> f32 {
    1.0 / (1.15 * 3f32.sqrt())
}

/// The analytic unit sphere scene (normalised), a point light at (0, 1, 2) of
/// intensity 10, the plane z = −1, a `width × height` camera looking down at it.
pub fn analytic_sphere_scene(width: u32, height: u32) -> Scene {
    let radius = normalised_sphere_radius();
    let geometry = Geometry {
        spheres: vec![Sphere {
            center: Vec3::ZERO,
            radius,
        }],
        ..Geometry::default()
    };
    Scene {
        name: "sphere".into(),
        source: Default::default(),
        content_hash: "in-code-analytic-sphere".into(),
        normalisation: Normalisation {
            alpha: 0.15,
            r_min: 1.0,
            scale: 1.0,
            translation: Vec3::ZERO,
            source_bounds: Bounds {
                min: Vec3::splat(-radius),
                max: Vec3::splat(radius),
            },
        },
        geometry,
        lights: vec![Light::Point {
            position: Vec3::new(0.0, 1.0, 2.0),
            intensity: Vec3::splat(10.0),
        }],
        camera: Camera {
            eye: Vec3::new(0.0, -6.0, 4.0),
            target: Vec3::new(0.0, 0.0, -0.8),
            up: Vec3::Z,
            fov_y_deg: 45.0,
            width,
            height,
        },
        receivers: vec![Receiver::Plane {
            point: Vec3::new(0.0, 0.0, -1.0),
            normal: Vec3::Z,
        }],
        albedo: Albedo {
            occluder: Vec3::splat(0.8),
            receiver: Vec3::splat(0.8),
        },
        sampling: SamplingParams {
            alpha: 0.15,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        },
    }
}
