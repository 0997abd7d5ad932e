//! The direct-illumination integrator: tiles of pixels, one batch of camera rays
//! and one or two batches of shadow segments per tile.
//!
//! Per camera sample the stream of its pixel yields, in order: the position in the
//! pixel `(u, v)`, then two numbers per light (used by sphere lights only), so the
//! layout of a pixel's stream never depends on what the rays hit.
//!
//! Receivers are analytic planes intersected here (closest of plane hit and
//! occluder hit). A shadow segment is, in this order: not spawned when the light
//! sample is not in front of the surface; occluded without tracing when it crosses
//! a receiver plane other than its own (e.g. a light below the ground); visible
//! without tracing when it misses the occluder's bounding sphere
//! ([`EffectPlan::bounding_radius`]); otherwise queued for a [`Visibility`] back end.

use super::camera::PinholeCamera;
use super::effects::EffectPlan;
use super::lights::{sample_light, SampleKind};
use super::{RenderOptions, RenderOutput, RenderStats, ShadowBackends, MAX_PIXELS, MAX_SPP};
use crate::accel::{surface_point, Hit, Intersector};
use crate::geometry::{gamma, spawn_segment_to, Ray, SurfacePoint};
use crate::sampling::rng::{stream, uniform_f32, Domain};
use crate::scene::{Light, Receiver, Scene};
use crate::visibility::Visibility;
use crate::{Error, Result};
use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::FRAC_1_PI;
use std::time::Instant;

/// Tile edge in pixels; one tile is one batch of camera rays and shadow segments.
pub const TILE_SIZE: u32 = 8;

/// A receiver plane in the form `n · x = offset`.
#[derive(Clone, Copy, Debug)]
struct Plane {
    point: Vec3,
    normal: Vec3,
    offset: f32,
}

impl Plane {
    /// Ray parameter of the hit, if in `(0, t_max)`.
    #[inline]
    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<f32> {
        let denominator = self.normal.dot(ray.direction);
        if denominator == 0.0 {
            return None;
        }
        let t = (self.offset - self.normal.dot(ray.origin)) / denominator;
        (t > 0.0 && t < t_max && t.is_finite()).then_some(t)
    }

    /// The surface point at `ray.at(t)`, reprojected onto the plane, with an error
    /// bound γ₈ (|p| + |p₀|) per axis; the normal faces against the ray.
    #[inline]
    fn surface_point(&self, ray: &Ray, t: f32) -> SurfacePoint {
        let raw = ray.at(t);
        let position = raw - (self.normal.dot(raw) - self.offset) * self.normal;
        let normal = if self.normal.dot(ray.direction) > 0.0 {
            -self.normal
        } else {
            self.normal
        };
        SurfacePoint {
            position,
            normal,
            error: gamma(8) * (position.abs() + self.point.abs()),
        }
    }

    /// True when the segment's two ends lie strictly on opposite sides.
    #[inline]
    fn separates(&self, segment: &Ray) -> bool {
        let start = self.normal.dot(segment.origin) - self.offset;
        let end = self.normal.dot(segment.at(segment.t_max)) - self.offset;
        (start > 0.0 && end < 0.0) || (start < 0.0 && end > 0.0)
    }
}

/// Everything a tile needs, validated once.
struct Context<'a> {
    scene: &'a Scene,
    camera: PinholeCamera,
    tracer: &'a dyn Intersector,
    shadows: &'a ShadowBackends<'a>,
    planes: Vec<Plane>,
    has_occluder: bool,
    cull_radius_squared: f32,
    spp: u32,
    seed: u64,
    want_mask: bool,
    want_normals: bool,
}

/// One rendered tile.
struct TileResult {
    rgb: Vec<[f32; 3]>,
    mask: Vec<f32>,
    normals: Vec<[f32; 3]>,
    stats: RenderStats,
}

/// A queued shadow segment: which pixel of the tile it lights, and by how much.
#[derive(Clone, Copy)]
struct Pending {
    pixel: u32,
    radiance: Vec3,
}

fn validate(scene: &Scene, options: &RenderOptions) -> Result<PinholeCamera> {
    let camera = PinholeCamera::new(&scene.camera)?;
    let pixels = scene.camera.width as u64 * scene.camera.height as u64;
    if pixels > MAX_PIXELS {
        return Err(Error::input(format!(
            "camera.width/height: {}×{} = {pixels} pixels is more than the {MAX_PIXELS} a render \
             holds in memory",
            scene.camera.width, scene.camera.height
        )));
    }
    if options.spp == 0 || options.spp > MAX_SPP {
        return Err(Error::input(format!(
            "--spp: must be in 1..={MAX_SPP}, got {}",
            options.spp
        )));
    }
    let nonnegative = |v: Vec3| v.is_finite() && v.min_element() >= 0.0;
    for (index, light) in scene.lights.iter().enumerate() {
        match *light {
            Light::Point {
                position,
                intensity,
            } => {
                if !position.is_finite() {
                    return Err(Error::input(format!(
                        "lights[{index}].position: must be finite"
                    )));
                }
                if !nonnegative(intensity) {
                    return Err(Error::input(format!(
                        "lights[{index}].intensity: must be finite and ≥ 0, got {intensity}"
                    )));
                }
            }
            Light::Sphere {
                center,
                radius,
                radiance,
            } => {
                if !center.is_finite() {
                    return Err(Error::input(format!(
                        "lights[{index}].center: must be finite"
                    )));
                }
                if !(radius.is_finite() && radius > 0.0) {
                    return Err(Error::input(format!(
                        "lights[{index}].radius: must be finite and > 0, got {radius}"
                    )));
                }
                if !nonnegative(radiance) {
                    return Err(Error::input(format!(
                        "lights[{index}].radiance: must be finite and ≥ 0, got {radiance}"
                    )));
                }
            }
        }
    }
    for (name, albedo) in [
        ("occluder", scene.albedo.occluder),
        ("receiver", scene.albedo.receiver),
    ] {
        if !nonnegative(albedo) {
            return Err(Error::input(format!(
                "albedo.{name}: must be finite and ≥ 0, got {albedo}"
            )));
        }
    }
    for (index, Receiver::Plane { point, normal }) in scene.receivers.iter().enumerate() {
        if !point.is_finite() || !normal.is_finite() || normal.length_squared() == 0.0 {
            return Err(Error::input(format!(
                "receivers[{index}]: point and normal must be finite, normal non-zero"
            )));
        }
    }
    Ok(camera)
}

/// [`super::render`] inside the current rayon pool.
pub(super) fn render_in_pool(
    scene: &Scene,
    tracer: &dyn Intersector,
    shadows: &ShadowBackends,
    options: &RenderOptions,
) -> Result<RenderOutput> {
    let start = Instant::now();
    let camera = validate(scene, options)?;
    let plan = EffectPlan::for_scene(scene);
    let (width, height) = (camera.width(), camera.height());
    let pixels = width as usize * height as usize;
    let mut output = RenderOutput {
        width,
        height,
        rgb: vec![[0.0; 3]; pixels],
        visibility_mask: options.want_mask.then(|| vec![1.0; pixels]),
        normals: options.want_normals.then(|| vec![[0.0; 3]; pixels]),
        stats: RenderStats::default(),
    };
    if plan.black {
        // No light: black image, nothing traced.
        output.stats.seconds = start.elapsed().as_secs_f64();
        return Ok(output);
    }
    let cull_radius = plan.bounding_radius;
    let context = Context {
        scene,
        camera,
        tracer,
        shadows,
        planes: scene
            .receivers
            .iter()
            .map(|Receiver::Plane { point, normal }| {
                let normal = normal.normalize();
                Plane {
                    point: *point,
                    normal,
                    offset: normal.dot(*point),
                }
            })
            .collect(),
        has_occluder: plan.occluder,
        cull_radius_squared: cull_radius * cull_radius,
        spp: options.spp,
        seed: options.seed,
        want_mask: options.want_mask,
        want_normals: options.want_normals,
    };
    let tiles_x = width.div_ceil(TILE_SIZE);
    let tiles_y = height.div_ceil(TILE_SIZE);
    let tile_count = tiles_x as u64 * tiles_y as u64;
    let progress = crate::support::progress::bar("render", "tiles", tile_count, options.progress);
    let tiles: Vec<TileResult> = (0..tile_count)
        .into_par_iter()
        .map(|tile| {
            let x0 = (tile % tiles_x as u64) as u32 * TILE_SIZE;
            let y0 = (tile / tiles_x as u64) as u32 * TILE_SIZE;
            let result = render_tile(&context, x0, y0);
            progress.inc(1);
            result
        })
        .collect();
    progress.finish_and_clear();
    // Copy tiles into the film, in tile order.
    for (tile, result) in tiles.iter().enumerate() {
        let x0 = (tile as u64 % tiles_x as u64) as u32 * TILE_SIZE;
        let y0 = (tile as u64 / tiles_x as u64) as u32 * TILE_SIZE;
        let tile_width = TILE_SIZE.min(width - x0);
        for (local, rgb) in result.rgb.iter().enumerate() {
            let x = x0 + local as u32 % tile_width;
            let y = y0 + local as u32 / tile_width;
            let index = y as usize * width as usize + x as usize;
            output.rgb[index] = *rgb;
            if let Some(mask) = output.visibility_mask.as_mut() {
                mask[index] = result.mask[local];
            }
            if let Some(normals) = output.normals.as_mut() {
                normals[index] = result.normals[local];
            }
        }
        output.stats.add(&result.stats);
    }
    output.stats.seconds = start.elapsed().as_secs_f64();
    Ok(output)
}

/// Render the tile whose top-left pixel is `(x0, y0)`.
fn render_tile(context: &Context, x0: u32, y0: u32) -> TileResult {
    let scene = context.scene;
    let width = context.camera.width();
    let tile_width = TILE_SIZE.min(width - x0);
    let tile_height = TILE_SIZE.min(context.camera.height() - y0);
    let pixel_count = (tile_width * tile_height) as usize;
    let spp = context.spp as usize;
    let light_count = scene.lights.len();
    let sample_count = pixel_count * spp;
    let mut stats = RenderStats::default();

    // 1. Camera rays and the light-sample numbers, from each pixel's stream.
    let mut rays = Vec::with_capacity(sample_count);
    let mut light_numbers = Vec::with_capacity(sample_count * light_count);
    for local in 0..pixel_count as u32 {
        let x = x0 + local % tile_width;
        let y = y0 + local / tile_width;
        let mut rng = stream(
            context.seed,
            Domain::Render,
            y as u64 * width as u64 + x as u64,
        );
        for _ in 0..spp {
            let u = uniform_f32(&mut rng);
            let v = uniform_f32(&mut rng);
            rays.push(context.camera.ray(x, y, u, v));
            for _ in 0..light_count {
                light_numbers.push([uniform_f32(&mut rng), uniform_f32(&mut rng)]);
            }
        }
    }
    stats.camera_rays = sample_count as u64;

    // 2. Closest hits: the occluder through the Intersector, then the planes.
    let mut hits: Vec<Option<Hit>> = vec![None; sample_count];
    if context.has_occluder {
        context.tracer.intersect_batch(&rays, &mut hits);
    }

    let mut rgb = vec![Vec3::ZERO; pixel_count];
    let mut visible = vec![0u32; pixel_count];
    let mut considered = vec![0u32; pixel_count];
    let mut normals = vec![Vec3::ZERO; if context.want_normals { pixel_count } else { 0 }];
    let mut receiver_segments = Vec::with_capacity(sample_count);
    let mut receiver_pending = Vec::with_capacity(sample_count);
    let mut self_segments = Vec::new();
    let mut self_pending = Vec::new();

    // 3. Shade each sample: one light sample per light, segments queued.
    for (sample, ray) in rays.iter().enumerate() {
        let pixel = sample / spp;
        let mut closest_t = hits[sample].map_or(f32::INFINITY, |hit| hit.t);
        let mut plane_hit = None;
        for (index, plane) in context.planes.iter().enumerate() {
            if let Some(t) = plane.intersect(ray, closest_t) {
                closest_t = t;
                plane_hit = Some(index);
            }
        }
        let (point, own_plane, albedo) = match (plane_hit, hits[sample]) {
            (Some(index), _) => {
                stats.camera_hits_receiver += 1;
                (
                    context.planes[index].surface_point(ray, closest_t),
                    Some(index),
                    scene.albedo.receiver,
                )
            }
            (None, Some(hit)) => {
                stats.camera_hits_occluder += 1;
                (
                    surface_point(&scene.geometry, ray, &hit),
                    None,
                    scene.albedo.occluder,
                )
            }
            (None, None) => continue,
        };
        if context.want_normals {
            normals[pixel] += point.normal;
        }
        // Lambertian BRDF ρ/π.
        let brdf = albedo * FRAC_1_PI;
        for (light_index, light) in scene.lights.iter().enumerate() {
            let [u1, u2] = light_numbers[sample * light_count + light_index];
            let Some(light_sample) = sample_light(light, point.position, point.normal, u1, u2)
            else {
                stats.facing_away += 1;
                continue;
            };
            match light_sample.kind {
                SampleKind::Point => stats.point_light_samples += 1,
                SampleKind::Cone => stats.cone_light_samples += 1,
                SampleKind::Inside => stats.inside_light_samples += 1,
            }
            considered[pixel] += 1;
            let radiance = brdf * light_sample.irradiance;
            let segment = spawn_segment_to(&point, light_sample.point);
            let crosses_receiver = context
                .planes
                .iter()
                .enumerate()
                .any(|(index, plane)| Some(index) != own_plane && plane.separates(&segment));
            if crosses_receiver {
                stats.blocked_by_receiver += 1;
                continue;
            }
            if !context.has_occluder || misses_sphere(&segment, context.cull_radius_squared) {
                stats.culled_bounding_sphere += u64::from(context.has_occluder);
                visible[pixel] += 1;
                rgb[pixel] += radiance;
                continue;
            }
            let pending = Pending {
                pixel: pixel as u32,
                radiance,
            };
            if own_plane.is_some() {
                receiver_segments.push(segment);
                receiver_pending.push(pending);
            } else {
                self_segments.push(segment);
                self_pending.push(pending);
            }
        }
    }

    // 4. Shadow queries, one batch per back end.
    stats.shadow_rays_receiver = receiver_segments.len() as u64;
    stats.shadow_rays_self = self_segments.len() as u64;
    stats.shadow_rays = stats.shadow_rays_receiver + stats.shadow_rays_self;
    for (backend, segments, pending) in [
        (
            context.shadows.receiver,
            &receiver_segments,
            &receiver_pending,
        ),
        (context.shadows.occluder, &self_segments, &self_pending),
    ] {
        stats.occluded += resolve(backend, segments, pending, &mut rgb, &mut visible);
    }

    // 5. Average over the pixel's samples.
    let scale = 1.0 / spp as f32;
    TileResult {
        rgb: rgb.iter().map(|c| (*c * scale).to_array()).collect(),
        mask: if context.want_mask {
            visible
                .iter()
                .zip(&considered)
                .map(|(&v, &n)| if n == 0 { 1.0 } else { v as f32 / n as f32 })
                .collect()
        } else {
            Vec::new()
        },
        normals: normals
            .iter()
            .map(|n| n.normalize_or_zero().to_array())
            .collect(),
        stats,
    }
}

/// Ask `backend` about `segments` and add the unoccluded contributions; returns
/// the number of occluded segments.
fn resolve(
    backend: &dyn Visibility,
    segments: &[Ray],
    pending: &[Pending],
    rgb: &mut [Vec3],
    visible: &mut [u32],
) -> u64 {
    if segments.is_empty() {
        return 0;
    }
    let mut occluded = vec![false; segments.len()];
    backend.occluded(segments, &mut occluded);
    let mut count = 0;
    for (entry, &blocked) in pending.iter().zip(&occluded) {
        if blocked {
            count += 1;
        } else {
            rgb[entry.pixel as usize] += entry.radiance;
            visible[entry.pixel as usize] += 1;
        }
    }
    count
}

/// True when no point of the segment is within the sphere of squared radius
/// `radius_squared` about the origin.
#[inline]
fn misses_sphere(segment: &Ray, radius_squared: f32) -> bool {
    let t = (-segment.origin.dot(segment.direction)).clamp(0.0, segment.t_max);
    segment.at(t).length_squared() > radius_squared
}
