//! One tile of the image, rendered in waves of camera samples processed as lanes.
//!
//! A tile is up to [`TILE_SIZE`]² pixels; its camera samples go in waves of at
//! most [`WAVE`] lanes, lane `p · P + j` being pass `p` (sample `s₀ + p`) of the
//! tile's pixel `j` (`P` pixels). Each wave runs these steps over all its lanes:
//! 1. the uniforms, from each pixel's stream ([`PixelStreams`]): per sample, in
//!    order, the position in the pixel `(u, v)`, then two numbers per light (used
//!    by sphere lights only), so a pixel's stream never depends on what its rays
//!    hit;
//! 2. camera directions ([`PinholeCamera::direction`]);
//! 3. closest hits ([`CameraLanes`]: the occluder only for rays through its
//!    bounding sphere, then receiver planes and visible sphere lights);
//! 4. shading points ([`SurfaceLanes`]);
//! 5. per light: light samples ([`LightLanes`]), shadow segments spawned and
//!    decided or traced ([`SegmentLanes`]), and the visible ones summed per pixel.
//!
//! The sums are scalar: per pixel, light and surface kind, `Σ w` over the
//! visible samples, plus the number of samples that saw each light; the tile's
//! colours are formed once at the end (`ρ/π · colour · Σ w`, plus `colour` per
//! visible-emitter sample, over spp). Every sum runs in sample order, so a tile's
//! bytes depend only on the seed and the tile.
//!
//! Vector code: the steps are branch-free loops over columns, compiled once per
//! level of [`crate::support::isa`] (AVX-512: 16 lanes and 64-bit multiplies
//! for the random streams; AVX2; the baseline) and chosen at run time. Rust never contracts
//! `a · b + c` into a fused multiply-add and every operation used is correctly
//! rounded or exact, so the three give the same bits.

use super::camera::PinholeCamera;
use super::lights::{light_colour, LightLanes, SampleCounts};
use super::segments::{CullSpheres, SegmentLanes, BLOCKED, VISIBLE};
use super::shading::{
    CameraLanes, Plane, SphereLightShape, SurfaceLanes, NO_EMITTER, OCCLUDER, RECEIVER,
};
use super::streams::PixelStreams;
use super::{RenderStats, ShadowBackends};
use crate::accel::Intersector;
use crate::scene::{Light, Scene};
use glam::Vec3;
use std::f32::consts::FRAC_1_PI;

/// Tile edge in pixels.
pub const TILE_SIZE: u32 = 8;

/// Most camera samples per wave.
pub const WAVE: usize = 1024;

/// What every tile of a render shares.
pub struct TileContext<'a> {
    /// The (validated) scene.
    pub scene: &'a Scene,
    /// Its camera.
    pub camera: PinholeCamera,
    /// Closest hits on the occluder.
    pub tracer: &'a dyn Intersector,
    /// Shadow back ends.
    pub shadows: &'a ShadowBackends<'a>,
    /// Receiver planes.
    pub planes: Vec<Plane>,
    /// Sphere lights the camera may see (empty when lights are hidden).
    pub emitters: Vec<SphereLightShape>,
    /// The culling spheres; `None` without an occluder.
    pub cull: Option<CullSpheres>,
    /// Samples per pixel.
    pub spp: u32,
    /// Seed of the pixel streams.
    pub seed: u64,
    /// Produce normals.
    pub want_normals: bool,
}

/// A rendered tile, pixels in tile-local row-major order.
pub struct TileResult {
    /// Linear RGB.
    pub rgb: Vec<[f32; 3]>,
    /// Visibility mask (see `RenderOutput::visibility_mask`).
    pub mask: Vec<f32>,
    /// Mean camera-facing normals (empty unless asked for).
    pub normals: Vec<[f32; 3]>,
    /// What was simulated.
    pub stats: RenderStats,
}

/// The per-pixel sums of a tile (module docs).
#[derive(Default)]
struct Sums {
    /// Pixels of the tile.
    pixels: usize,
    /// `Σ w` of visible samples, indexed `[(light · 2 + surface) · pixels + pixel]`
    /// with surface 0 the receivers and 1 the occluder.
    weights: Vec<f32>,
    /// Samples that saw light `l`, indexed `[l · pixels + pixel]`.
    emitted: Vec<f32>,
    /// Light samples with a visible segment, per pixel.
    visible: Vec<u32>,
    /// Light samples in front of their surface, per pixel.
    considered: Vec<u32>,
    /// Sums of camera-facing normals, per pixel.
    normals: [Vec<f32>; 3],
}

/// The buffers a worker reuses from tile to tile.
#[derive(Default)]
pub struct TileBuffers {
    uniforms: Vec<Vec<f32>>,
    camera: CameraLanes,
    surface: SurfaceLanes,
    light: LightLanes,
    segments: SegmentLanes,
    sums: Sums,
}

crate::multiversion! {
    /// The tile whose top-left pixel is `(x0, y0)`, at the active instruction
    /// set level ([`crate::support::isa`]).
    pub fn render_tile(
        context: &TileContext,
        buffers: &mut TileBuffers,
        x0: u32,
        y0: u32,
    ) -> TileResult => tile_body
}

/// The tile's waves, then its colours.
#[inline(always)]
fn tile_body(context: &TileContext, buffers: &mut TileBuffers, x0: u32, y0: u32) -> TileResult {
    let width = context.camera.width();
    let tile_width = TILE_SIZE.min(width - x0);
    let tile_height = TILE_SIZE.min(context.camera.height() - y0);
    let pixels = (tile_width * tile_height) as usize;
    let raster: Vec<(f32, f32)> = (0..pixels as u32)
        .map(|j| ((x0 + j % tile_width) as f32, (y0 + j / tile_width) as f32))
        .collect();
    let mut streams = PixelStreams::new(
        context.seed,
        raster
            .iter()
            .map(|&(x, y)| y as u64 * width as u64 + x as u64),
    );
    let lights = context.scene.lights.len();
    buffers.sums.reset(pixels, lights);
    buffers.uniforms.resize(2 + 2 * lights, Vec::new());
    let mut stats = RenderStats::default();
    let passes_per_wave = (WAVE / pixels).max(1) as u32;
    let mut done = 0;
    while done < context.spp {
        let passes = passes_per_wave.min(context.spp - done) as usize;
        wave(context, buffers, &mut streams, &raster, passes, &mut stats);
        done += passes as u32;
    }
    buffers.sums.finish(context, stats)
}

/// One wave of `passes` samples of every pixel of the tile (module docs).
#[inline(always)]
fn wave(
    context: &TileContext,
    buffers: &mut TileBuffers,
    streams: &mut PixelStreams,
    raster: &[(f32, f32)],
    passes: usize,
    stats: &mut RenderStats,
) {
    let pixels = raster.len();
    let n = passes * pixels;
    // 1. Uniforms: pass by pass, each stream's numbers in draw order.
    for column in &mut buffers.uniforms {
        column.resize(n, 0.0);
    }
    for pass in 0..passes {
        for column in &mut buffers.uniforms {
            streams.draw(&mut column[pass * pixels..(pass + 1) * pixels]);
        }
    }
    // 2–3. Camera rays and what they see first.
    let camera = &mut buffers.camera;
    camera.reset(n);
    camera_directions(&context.camera, raster, &buffers.uniforms, camera);
    let eye = context.camera.eye();
    if let Some(cull) = context.cull {
        camera.trace_occluder(eye, cull.occluder_squared, context.tracer);
        // Their triangles are read in step 4; start loading them now.
        camera.prefetch_hit_triangles(&context.scene.geometry);
    }
    camera.hit_planes(eye, &context.planes);
    camera.hit_lights(&context.emitters);
    count_camera(camera, stats);
    // 4. Shading points and what the pixels see directly.
    let surface = &mut buffers.surface;
    surface.reset(n);
    surface.on_planes(camera, eye, &context.planes);
    surface.on_occluder(camera, &context.scene.geometry);
    buffers.sums.add_camera(
        camera,
        surface,
        !context.emitters.is_empty(),
        context.want_normals,
    );
    // 5. Light by light: samples, segments, sums.
    for (light_index, light) in context.scene.lights.iter().enumerate() {
        light_pass(context, buffers, light_index, light, stats);
    }
}

/// Camera directions of every lane: pixel `j`'s raster corner plus `(u, v)`.
#[inline(always)]
fn camera_directions(
    camera: &PinholeCamera,
    raster: &[(f32, f32)],
    uniforms: &[Vec<f32>],
    lanes: &mut CameraLanes,
) {
    let pixels = raster.len();
    // (A local copy: the loop reads nothing that its stores might alias.)
    let camera = *camera;
    let [dx, dy, dz] = &mut lanes.direction;
    let numbers = uniforms[0]
        .chunks_exact(pixels)
        .zip(uniforms[1].chunks_exact(pixels));
    let directions = dx
        .chunks_exact_mut(pixels)
        .zip(dy.chunks_exact_mut(pixels))
        .zip(dz.chunks_exact_mut(pixels));
    for ((u, v), ((dx, dy), dz)) in numbers.zip(directions) {
        for j in 0..pixels {
            let (x, y) = raster[j];
            [dx[j], dy[j], dz[j]] = camera.direction(x + u[j], y + v[j]);
        }
    }
}

/// Count the wave's camera rays by what they hit.
fn count_camera(camera: &CameraLanes, stats: &mut RenderStats) {
    stats.camera_rays += camera.kind.len() as u64;
    stats.camera_rays_traced += camera.traced.len() as u64;
    for (&kind, &emitter) in camera.kind.iter().zip(&camera.emitter) {
        stats.camera_hits_receiver += u64::from(kind == RECEIVER);
        stats.camera_hits_occluder += u64::from(kind == OCCLUDER);
        stats.camera_hits_light += u64::from(emitter != NO_EMITTER);
    }
}

/// Step 5 for one light.
#[inline(always)]
fn light_pass(
    context: &TileContext,
    buffers: &mut TileBuffers,
    light_index: usize,
    light: &Light,
    stats: &mut RenderStats,
) {
    let TileBuffers {
        uniforms,
        camera,
        surface,
        light: samples,
        segments,
        sums,
    } = buffers;
    let numbers = [
        &uniforms[2 + 2 * light_index][..],
        &uniforms[3 + 2 * light_index][..],
    ];
    let counts = samples.sample(light, surface, &camera.kind, numbers);
    segments.spawn(surface, samples);
    let surfaces = [&camera.kind[..], &camera.index[..]];
    segments.classify(&samples.lit, surfaces, &context.planes, context.cull);
    let (blocked, visible) = segments.fate.iter().fold((0, 0), |(b, v), &fate| {
        (
            b + u64::from(fate == BLOCKED),
            v + u64::from(fate == VISIBLE),
        )
    });
    let traced = segments.trace(&camera.kind, context.shadows);
    sums.add_light(light_index, camera, samples, segments);
    count_light(stats, counts, blocked, visible, context.cull.is_some());
    stats.shadow_rays_receiver += traced.receiver;
    stats.shadow_rays_self += traced.occluder;
    stats.shadow_rays += traced.receiver + traced.occluder;
    stats.occluded += traced.occluded;
}

/// Add one light's sample counts to the statistics.
fn count_light(
    stats: &mut RenderStats,
    counts: SampleCounts,
    blocked: u64,
    visible: u64,
    occluder: bool,
) {
    stats.point_light_samples += counts.point;
    stats.cone_light_samples += counts.cone;
    stats.inside_light_samples += counts.inside;
    stats.facing_away += counts.facing_away;
    stats.blocked_by_receiver += blocked;
    // Without an occluder no segment is decided by the bounding sphere: every
    // segment is visible outright.
    stats.visible_outside_bounding_sphere += if occluder { visible } else { 0 };
}

impl Sums {
    /// Zero sums for `pixels` pixels and `lights` lights.
    fn reset(&mut self, pixels: usize, lights: usize) {
        self.pixels = pixels;
        for (column, len) in [
            (&mut self.weights, 2 * lights * pixels),
            (&mut self.emitted, lights * pixels),
        ] {
            column.clear();
            column.resize(len, 0.0);
        }
        for column in &mut self.normals {
            column.clear();
            column.resize(pixels, 0.0);
        }
        for column in [&mut self.visible, &mut self.considered] {
            column.clear();
            column.resize(pixels, 0);
        }
    }

    /// Visible-emitter samples (when the plan has visible emitters) and (if
    /// wanted) the normals of surface hits.
    #[inline(always)]
    fn add_camera(
        &mut self,
        camera: &CameraLanes,
        surface: &SurfaceLanes,
        emitters: bool,
        want_normals: bool,
    ) {
        let pixels = self.pixels;
        let emitted = &mut self.emitted[..];
        let passes = if emitters {
            camera.emitter.chunks_exact(pixels)
        } else {
            [].chunks_exact(pixels)
        };
        for pass in passes {
            for (j, &light) in pass.iter().enumerate() {
                if light != NO_EMITTER {
                    emitted[light as usize * pixels + j] += 1.0;
                }
            }
        }
        if !want_normals {
            return;
        }
        for axis in 0..3 {
            let (sum, normal) = (&mut self.normals[axis][..pixels], &surface.normal[axis]);
            for (pass_kind, pass_normal) in camera
                .kind
                .chunks_exact(pixels)
                .zip(normal.chunks_exact(pixels))
            {
                for j in 0..pixels {
                    let hit = pass_kind[j] == RECEIVER || pass_kind[j] == OCCLUDER;
                    sum[j] += if hit { pass_normal[j] } else { 0.0 };
                }
            }
        }
    }

    /// One light's visible samples, in sample order.
    #[inline(always)]
    fn add_light(
        &mut self,
        light: usize,
        camera: &CameraLanes,
        samples: &LightLanes,
        segments: &SegmentLanes,
    ) {
        let pixels = self.pixels;
        let (receiver, rest) = self.weights[2 * light * pixels..].split_at_mut(pixels);
        let occluder = &mut rest[..pixels];
        let (visible_count, considered) =
            (&mut self.visible[..pixels], &mut self.considered[..pixels]);
        let lanes = (camera.kind.chunks_exact(pixels))
            .zip(camera.emitter.chunks_exact(pixels))
            .zip(samples.weight.chunks_exact(pixels))
            .zip(segments.fate.chunks_exact(pixels))
            .zip(samples.lit.chunks_exact(pixels));
        for ((((kind, emitter), weight), fate), lit) in lanes {
            for j in 0..pixels {
                // A lane that sees a light shows its radiance, not its surface, but
                // its segment still counts for the mask.
                let visible = fate[j] == VISIBLE;
                let shown = visible & (emitter[j] == NO_EMITTER);
                receiver[j] += if shown & (kind[j] == RECEIVER) {
                    weight[j]
                } else {
                    0.0
                };
                occluder[j] += if shown & (kind[j] == OCCLUDER) {
                    weight[j]
                } else {
                    0.0
                };
                visible_count[j] += u32::from(visible);
                considered[j] += u32::from(lit[j]);
            }
        }
    }

    /// The tile's colours, mask and normals from the sums (module docs).
    fn finish(&self, context: &TileContext, stats: RenderStats) -> TileResult {
        let scene = context.scene;
        let scale = 1.0 / context.spp as f32;
        let pixels = self.pixels;
        let brdf = [
            scene.albedo.receiver * FRAC_1_PI,
            scene.albedo.occluder * FRAC_1_PI,
        ];
        let rgb = (0..pixels)
            .map(|j| {
                let mut sum = Vec3::ZERO;
                for (l, light) in scene.lights.iter().enumerate() {
                    let colour = light_colour(light);
                    for (surface, brdf) in brdf.iter().enumerate() {
                        sum += (*brdf * colour) * self.weights[(2 * l + surface) * pixels + j];
                    }
                    sum += colour * self.emitted[l * pixels + j];
                }
                (sum * scale).to_array()
            })
            .collect();
        let mask = (0..pixels)
            .map(|j| match self.considered[j] {
                0 => 1.0,
                n => self.visible[j] as f32 / n as f32,
            })
            .collect();
        let normals = match context.want_normals {
            true => (0..pixels)
                .map(|j| {
                    let sum = Vec3::new(self.normals[0][j], self.normals[1][j], self.normals[2][j]);
                    sum.normalize_or_zero().to_array()
                })
                .collect(),
            false => Vec::new(),
        };
        TileResult {
            rgb,
            mask,
            normals,
            stats,
        }
    }
}
