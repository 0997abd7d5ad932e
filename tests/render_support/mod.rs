//! Scenes built in code for the renderer's tests (no scene files needed).
#![allow(dead_code)]

use glam::Vec3;
use rayvis::accel::{build_backend, Backend};
use rayvis::render::{render, RenderOptions, RenderOutput, ShadowBackends};
use rayvis::scene::{
    Albedo, Bounds, Camera, DirectionSampler, Geometry, Light, Normalisation, RadialLaw, Receiver,
    SamplingParams, Scene, Sphere,
};

/// Ground plane z = −1 (normal +z), camera looking down at it from above.
pub fn plane_scene(lights: Vec<Light>, width: u32, height: u32) -> Scene {
    Scene {
        name: "test".into(),
        source: Default::default(),
        content_hash: String::new(),
        geometry: Geometry::default(),
        normalisation: Normalisation {
            alpha: 0.0,
            r_min: 1.0,
            scale: 1.0,
            translation: Vec3::ZERO,
            source_bounds: Bounds::EMPTY,
        },
        lights,
        camera: Camera {
            eye: Vec3::new(0.0, -6.0, 5.0),
            target: Vec3::new(0.0, 0.0, -1.0),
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
            receiver: Vec3::new(0.7, 0.6, 0.5),
        },
        sampling: SamplingParams {
            alpha: 0.0,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        },
    }
}

/// The plane scene with the analytic unit sphere at the origin resting on it.
pub fn sphere_scene(lights: Vec<Light>, width: u32, height: u32) -> Scene {
    let mut scene = plane_scene(lights, width, height);
    scene.geometry.spheres.push(Sphere {
        center: Vec3::ZERO,
        radius: 1.0,
    });
    scene
}

/// A point light.
pub fn point(position: Vec3, intensity: f32) -> Light {
    Light::Point {
        position,
        intensity: Vec3::splat(intensity),
    }
}

/// A sphere light.
pub fn sphere_light(center: Vec3, radius: f32, radiance: f32) -> Light {
    Light::Sphere {
        center,
        radius,
        radiance: Vec3::splat(radiance),
    }
}

/// Render with the brute-force back end for everything.
pub fn render_brute(scene: &Scene, options: &RenderOptions) -> RenderOutput {
    let tracer = build_backend(Backend::Brute, &scene.geometry).unwrap();
    render(
        scene,
        tracer.as_ref(),
        &ShadowBackends::same(tracer.as_ref()),
        options,
    )
    .unwrap()
}

/// Options with `spp` samples, a seed, the mask and normals on.
pub fn options(spp: u32, seed: u64) -> RenderOptions {
    RenderOptions {
        spp,
        seed,
        threads: None,
        want_mask: true,
        want_normals: true,
        progress: false,
        hide_lights: false,
    }
}

/// Assert every pixel is finite and non-negative.
pub fn assert_finite_nonnegative(output: &RenderOutput, what: &str) {
    for (index, pixel) in output.rgb.iter().enumerate() {
        for c in pixel {
            assert!(
                c.is_finite() && *c >= 0.0,
                "{what}: pixel {index} = {pixel:?}"
            );
        }
    }
    if let Some(mask) = &output.visibility_mask {
        assert!(mask.iter().all(|m| (0.0..=1.0).contains(m)), "{what}: mask");
    }
}
