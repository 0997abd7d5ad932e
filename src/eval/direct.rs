//! A small direct-illumination renderer for the evaluation's light sweep: camera
//! rays, the occluder through an [`Intersector`], analytic receiver planes,
//! Lambertian shading, one point or sphere light, and shadow segments answered in
//! batches (one image row × spp per batch) by two back ends: segments leaving a
//! receiver go to `receiver`, those leaving the occluder itself (self-shadowing)
//! go to `occluder` (thesis §6.2.1: the learned back end answers the first, ray
//! tracing the second).
//!
//! Conventions: linear RGB radiance per pixel, box filter, `spp` jittered samples
//! per pixel from `rng::stream(seed, Domain::Render, pixel)` (same bytes on any
//! thread count). Point light of intensity I: `L = ρ/π · I cos θ / r²` (one segment
//! per sample). Sphere light of radiance L: one direction uniform in its subtended
//! cone per sample, `ρ/π · L cos θ / pdf`. Receivers are not occluders; background
//! and points inside a sphere light are black.

use crate::accel::{surface_point, Intersector};
use crate::geometry::{gamma, spawn_segment_to, Ray, SurfacePoint};
use crate::render::camera::PinholeCamera;
use crate::sampling::rng::{stream, uniform_f32, Domain};
use crate::sampling::warps::SphereCone;
use crate::scene::{Light, Receiver, Scene};
use crate::visibility::Visibility;
use crate::Result;
use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::PI;

/// A linear RGB image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// One linear RGB value per pixel.
    pub rgb: Vec<[f32; 3]>,
}

impl LinearImage {
    /// The pixels as a flat slice of `3 · width · height` values.
    pub fn flat(&self) -> Vec<f32> {
        self.rgb.iter().flat_map(|p| p.iter().copied()).collect()
    }
}

/// Where shadow segments go.
#[derive(Clone, Copy)]
pub struct ShadowSlots<'a> {
    /// Segments leaving a receiver.
    pub receiver: &'a dyn Visibility,
    /// Segments leaving the occluder (self-shadowing).
    pub occluder: &'a dyn Visibility,
}

/// A pending light contribution, added when its segment is not occluded.
struct Pending {
    pixel: usize,
    value: Vec3,
}

/// Render `scene` with its first light (black without one).
pub fn render_direct(
    scene: &Scene,
    tracer: &dyn Intersector,
    shadows: ShadowSlots,
    spp: u32,
    seed: u64,
) -> Result<LinearImage> {
    let camera = PinholeCamera::new(&scene.camera)?;
    let (width, height) = (camera.width(), camera.height());
    let spp = spp.max(1);
    let mut rgb = vec![[0.0f32; 3]; (width * height) as usize];
    let Some(light) = scene.lights.first().copied() else {
        return Ok(LinearImage { width, height, rgb });
    };
    rgb.par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(y, row)| {
            let mut receiver_segments = Vec::new();
            let mut receiver_pending = Vec::new();
            let mut occluder_segments = Vec::new();
            let mut occluder_pending = Vec::new();
            for x in 0..width {
                let pixel = y as u64 * width as u64 + x as u64;
                let mut rng = stream(seed, Domain::Render, pixel);
                for _ in 0..spp {
                    let (u, v) = (uniform_f32(&mut rng), uniform_f32(&mut rng));
                    let (l1, l2) = (uniform_f32(&mut rng), uniform_f32(&mut rng));
                    let ray = camera.ray(x, y as u32, u, v);
                    let Some((point, albedo, on_receiver)) = shade_point(scene, tracer, &ray)
                    else {
                        continue;
                    };
                    let Some((target, value)) = light_sample(&light, &point, l1, l2) else {
                        continue;
                    };
                    let pending = Pending {
                        pixel: x as usize,
                        value: albedo / PI * value / spp as f32,
                    };
                    let segment = spawn_segment_to(&point, target);
                    if on_receiver {
                        receiver_segments.push(segment);
                        receiver_pending.push(pending);
                    } else {
                        occluder_segments.push(segment);
                        occluder_pending.push(pending);
                    }
                }
            }
            for (slot, segments, pending) in [
                (shadows.receiver, &receiver_segments, &receiver_pending),
                (shadows.occluder, &occluder_segments, &occluder_pending),
            ] {
                let mut occluded = vec![false; segments.len()];
                if !segments.is_empty() {
                    slot.occluded(segments, &mut occluded);
                }
                for (p, &blocked) in pending.iter().zip(&occluded) {
                    if !blocked {
                        for c in 0..3 {
                            row[p.pixel][c] += p.value[c];
                        }
                    }
                }
            }
        });
    Ok(LinearImage { width, height, rgb })
}

/// The closest surface along `ray`: its point, albedo, and whether it is a receiver.
fn shade_point(
    scene: &Scene,
    tracer: &dyn Intersector,
    ray: &Ray,
) -> Option<(SurfacePoint, Vec3, bool)> {
    let hit = tracer.intersect(ray);
    let mut best_t = hit.map_or(f32::INFINITY, |h| h.t);
    let mut best_plane = None;
    for receiver in &scene.receivers {
        let Receiver::Plane { point, normal } = *receiver;
        let denominator = ray.direction.dot(normal);
        if denominator == 0.0 {
            continue;
        }
        let t = (point - ray.origin).dot(normal) / denominator;
        if t > 0.0 && t < best_t {
            best_t = t;
            best_plane = Some((point, normal));
        }
    }
    if let Some((point, normal)) = best_plane {
        let raw = ray.at(best_t);
        // Reproject onto the plane; bound the error relative to the magnitudes.
        let position = raw - normal * (raw - point).dot(normal);
        let error = gamma(6) * (position.abs() + point.abs() + Vec3::ONE);
        let facing = if normal.dot(ray.direction) > 0.0 {
            -normal
        } else {
            normal
        };
        return Some((
            SurfacePoint {
                position,
                normal: facing,
                error,
            },
            scene.albedo.receiver,
            true,
        ));
    }
    let hit = hit?;
    Some((
        surface_point(&scene.geometry, ray, &hit),
        scene.albedo.occluder,
        false,
    ))
}

/// A light point and its unshadowed irradiance contribution `E` (before ρ/π).
fn light_sample(light: &Light, point: &SurfacePoint, u1: f32, u2: f32) -> Option<(Vec3, Vec3)> {
    match *light {
        Light::Point {
            position,
            intensity,
        } => {
            let to_light = position - point.position;
            let distance_squared = to_light.length_squared();
            let cos = point.normal.dot(to_light) / distance_squared.sqrt();
            (cos > 0.0).then(|| (position, intensity * cos / distance_squared))
        }
        Light::Sphere {
            center,
            radius,
            radiance,
        } => {
            let cone = SphereCone::new(point.position, center, radius)?;
            let direction = cone.sample(u1, u2);
            let cos = point.normal.dot(direction);
            if cos <= 0.0 {
                return None;
            }
            // The near intersection with the light sphere along `direction`.
            let offset = point.position - center;
            let b = offset.dot(direction);
            let c = offset.length_squared() - radius * radius;
            let t = -b - (b * b - c).max(0.0).sqrt();
            Some((point.position + t * direction, radiance * cos / cone.pdf()))
        }
    }
}
