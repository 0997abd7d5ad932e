//! The direct-illumination integrator: the render's shared context, its tiles
//! in parallel, and the film they fill.
//!
//! The scene arrives validated ([`ValidScene`]); the integrator builds what every
//! tile reads once (camera frame, receiver planes, the sphere lights the camera
//! may see, the occluder's bounding sphere), renders the tiles of
//! [`TILE_SIZE`]² pixels in parallel ([`super::tile`], each worker reusing one
//! [`TileBuffers`]), and copies them into the film in tile order, so the image
//! does not depend on the thread count.

use super::camera::PinholeCamera;
use super::effects::EffectPlan;
use super::segments::CullSpheres;
use super::shading::{Plane, SphereLightShape};
use super::tile::{render_tile, TileBuffers, TileContext, TileResult, TILE_SIZE};
use super::{RenderOptions, RenderOutput, RenderStats, ShadowBackends};
use crate::accel::Intersector;
use crate::scene::{Light, ValidScene};
use crate::Result;
use rayon::prelude::*;
use std::time::Instant;

/// [`super::render`] inside the current rayon pool, for a validated scene and
/// options.
pub(super) fn render_in_pool(
    scene: &ValidScene,
    tracer: &dyn Intersector,
    shadows: &ShadowBackends,
    options: &RenderOptions,
) -> Result<RenderOutput> {
    let start = Instant::now();
    let plan = EffectPlan::for_render(scene, options.hide_lights);
    let camera = PinholeCamera::of_valid(scene);
    let mut output = empty_output(&camera, options);
    if plan.black {
        // No light: black image, nothing traced.
        output.stats.seconds = start.elapsed().as_secs_f64();
        return Ok(output);
    }
    let context = TileContext {
        scene: scene.scene(),
        camera,
        tracer,
        shadows,
        planes: scene.receivers.iter().map(Plane::of).collect(),
        emitters: visible_emitters(scene, &plan, &camera),
        cull: plan.occluder.then(|| cull_spheres(&plan, shadows)),
        spp: options.spp,
        seed: options.seed,
        want_normals: options.want_normals,
    };
    let tiles = render_tiles(&context, options.progress);
    copy_into_film(&tiles, &camera, &mut output);
    output.stats.seconds = start.elapsed().as_secs_f64();
    Ok(output)
}

/// The culling spheres of the plan for these back ends: a learned receiver back
/// end is asked about every segment through its larger sphere.
fn cull_spheres(plan: &EffectPlan, shadows: &ShadowBackends) -> CullSpheres {
    let receiver_radius = if shadows.receiver.traces_geometry() {
        plan.occluder_radius
    } else {
        plan.bounding_radius
    };
    CullSpheres {
        occluder_squared: plan.occluder_radius * plan.occluder_radius,
        receiver_squared: receiver_radius * receiver_radius,
    }
}

/// A black film of the camera's size, mask 1 and normals 0 where asked for.
fn empty_output(camera: &PinholeCamera, options: &RenderOptions) -> RenderOutput {
    let (width, height) = (camera.width(), camera.height());
    let pixels = width as usize * height as usize;
    RenderOutput {
        width,
        height,
        rgb: vec![[0.0; 3]; pixels],
        visibility_mask: options.want_mask.then(|| vec![1.0; pixels]),
        normals: options.want_normals.then(|| vec![[0.0; 3]; pixels]),
        stats: RenderStats::default(),
    }
}

/// The sphere lights of the plan's visible emitters, relative to the eye.
fn visible_emitters(
    scene: &ValidScene,
    plan: &EffectPlan,
    camera: &PinholeCamera,
) -> Vec<SphereLightShape> {
    plan.visible_emitters
        .iter()
        .filter_map(|&index| match scene.lights[index] {
            Light::Sphere { center, radius, .. } => {
                let to_center = center - camera.eye();
                Some(SphereLightShape {
                    light: index as u32,
                    to_center,
                    radius_squared: radius * radius,
                    eye_inside: to_center.length_squared() < radius * radius,
                })
            }
            Light::Point { .. } => None,
        })
        .collect()
}

/// Every tile, in parallel, in tile order (row-major over tiles).
fn render_tiles(context: &TileContext, show_progress: bool) -> Vec<TileResult> {
    let tiles_x = context.camera.width().div_ceil(TILE_SIZE);
    let tiles_y = context.camera.height().div_ceil(TILE_SIZE);
    let tile_count = tiles_x as u64 * tiles_y as u64;
    let progress = crate::support::progress::bar("render", "tiles", tile_count, show_progress);
    let tiles = (0..tile_count)
        .into_par_iter()
        .map_init(TileBuffers::default, |buffers, tile| {
            let x0 = (tile % tiles_x as u64) as u32 * TILE_SIZE;
            let y0 = (tile / tiles_x as u64) as u32 * TILE_SIZE;
            let result = render_tile(context, buffers, x0, y0);
            progress.inc(1);
            result
        })
        .collect();
    progress.finish_and_clear();
    tiles
}

/// Copy the tiles' pixels into the film and add up their statistics.
fn copy_into_film(tiles: &[TileResult], camera: &PinholeCamera, output: &mut RenderOutput) {
    let width = camera.width();
    let tiles_x = width.div_ceil(TILE_SIZE);
    for (tile, result) in tiles.iter().enumerate() {
        let x0 = (tile as u32 % tiles_x) * TILE_SIZE;
        let y0 = (tile as u32 / tiles_x) * TILE_SIZE;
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
}
