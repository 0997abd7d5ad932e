//! Direct-illumination renderer: camera, film, lights, Lambertian shading, the
//! effect plan and the integrator.
//!
//! Contract of [`render`]: for each pixel, `spp` camera samples uniform in the
//! pixel square (box filter; the camera's conventions against Mitsuba's are in
//! [`camera`]); each camera ray goes to the [`Intersector`] (occluder) unless its
//! line misses the occluder's bounding sphere, and meets the analytic receiver
//! planes and, unless [`RenderOptions::hide_lights`], the sphere lights; a ray
//! that meets a sphere light before any surface returns the light's radiance `L`
//! (visible emitter, as Mitsuba 3 and pbrt-v4 do); otherwise its closest surface
//! is shaded with one light sample per light (thesis default: one light), and every
//! shadow segment that must be traced goes, in batches, through a [`Visibility`]
//! back end: segments leaving a receiver to [`ShadowBackends::receiver`],
//! segments leaving the occluder itself (self-shadowing) to
//! [`ShadowBackends::occluder`] (thesis §6.2.1). Direct illumination only,
//! Lambertian `L_o = ρ/π · E`; a camera ray that hits nothing is black. What is
//! simulated is decided beforehand by [`EffectPlan`].
//!
//! Determinism: pixel `i` (row-major, `y` down) draws all its numbers from
//! `sampling::rng::stream(seed, Domain::Render, i)`, and each pixel's samples are
//! summed in order inside its tile, so the image bytes do not depend on the
//! thread count.
//!
//! Film: linear RGB in f32, row-major, `y` down ([`film`] writes EXR and PNG).

pub mod camera;
pub mod effects;
pub mod film;
pub mod integrator;
pub mod lights;
pub mod segments;
pub mod shading;
pub mod streams;
pub mod sweep;
pub mod tile;

use crate::accel::Intersector;
use crate::scene::{Scene, ValidScene};
use crate::visibility::Visibility;
use crate::Error;
use crate::Result;

pub use effects::EffectPlan;
pub use film::{mean_squared_error, relative_rmse, root_mean_squared_error, squared_error_map};

/// Most pixels a render accepts (4096 × 4096 × 4); larger resolutions are refused
/// as bad input before any memory is allocated.
pub const MAX_PIXELS: u64 = 1 << 26;

/// Most camera samples per pixel.
pub const MAX_SPP: u32 = 1 << 20;

/// The most camera samples (pixels × spp) a render takes: 2⁴⁰, hours on any
/// machine this runs on.
pub const MAX_CAMERA_SAMPLES: u64 = 1 << 40;

/// The shadow back ends of a render.
#[derive(Clone, Copy)]
pub struct ShadowBackends<'a> {
    /// Answers segments leaving a receiver (the learned back end's job).
    pub receiver: &'a dyn Visibility,
    /// Answers segments leaving the occluder itself (self-shadowing; ray traced).
    pub occluder: &'a dyn Visibility,
}

impl<'a> ShadowBackends<'a> {
    /// Both kinds of segments to the same back end.
    pub fn same(backend: &'a dyn Visibility) -> Self {
        ShadowBackends {
            receiver: backend,
            occluder: backend,
        }
    }
}

/// What to render.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Camera samples per pixel (≥ 1).
    pub spp: u32,
    /// Seed of every random stream.
    pub seed: u64,
    /// Thread count (`None`: the current rayon pool; `Some(0)`: all cores).
    pub threads: Option<usize>,
    /// Also produce the visibility mask.
    pub want_mask: bool,
    /// Also produce the normals image.
    pub want_normals: bool,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Keep sphere lights out of the camera's view (camera rays pass through
    /// them); only their light on the surfaces is rendered.
    pub hide_lights: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            spp: 4,
            seed: 0,
            threads: None,
            want_mask: false,
            want_normals: false,
            progress: false,
            hide_lights: false,
        }
    }
}

/// Counts of what a render simulated, per effect.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct RenderStats {
    /// Camera rays generated (`width · height · spp`, or 0 when the plan is black).
    pub camera_rays: u64,
    /// Of those, rays sent to the [`Intersector`] (their line meets the occluder's
    /// bounding sphere); the others cannot hit the occluder.
    pub camera_rays_traced: u64,
    /// Camera rays that see a sphere light in front of any surface (visible
    /// emitter: the sample returns the light's radiance).
    pub camera_hits_light: u64,
    /// Camera rays whose closest surface is a receiver plane (a light in front
    /// of it or not).
    pub camera_hits_receiver: u64,
    /// Camera rays whose closest surface is the occluder (a light in front of it
    /// or not).
    pub camera_hits_occluder: u64,
    /// Shadow segments traced through a `Visibility` back end (both kinds).
    pub shadow_rays: u64,
    /// Of those, segments leaving a receiver (sent to `ShadowBackends::receiver`).
    pub shadow_rays_receiver: u64,
    /// Of those, segments leaving the occluder (self-shadowing, `ShadowBackends::occluder`).
    pub shadow_rays_self: u64,
    /// Point-light samples (hard shadows: one per shading point and point light).
    pub point_light_samples: u64,
    /// Sphere-light samples drawn in the subtended cone (soft shadows).
    pub cone_light_samples: u64,
    /// Sphere-light samples drawn from inside the light.
    pub inside_light_samples: u64,
    /// Light samples not in front of the shading point (no segment spawned).
    pub facing_away: u64,
    /// Segments missing the occluder's bounding sphere: visible, not traced
    /// (JSON key `culled_bounding_sphere`, kept for the readers of `--json`).
    #[serde(rename = "culled_bounding_sphere")]
    pub visible_outside_bounding_sphere: u64,
    /// Segments crossing a receiver plane: occluded analytically, not traced.
    pub blocked_by_receiver: u64,
    /// Segments found occluded by a back end.
    pub occluded: u64,
    /// Wall-clock seconds of the render (without building back ends).
    pub seconds: f64,
}

impl RenderStats {
    /// Sum of two records (seconds added too).
    pub fn add(&mut self, other: &RenderStats) {
        self.camera_rays += other.camera_rays;
        self.camera_rays_traced += other.camera_rays_traced;
        self.camera_hits_light += other.camera_hits_light;
        self.camera_hits_receiver += other.camera_hits_receiver;
        self.camera_hits_occluder += other.camera_hits_occluder;
        self.shadow_rays += other.shadow_rays;
        self.shadow_rays_receiver += other.shadow_rays_receiver;
        self.shadow_rays_self += other.shadow_rays_self;
        self.point_light_samples += other.point_light_samples;
        self.cone_light_samples += other.cone_light_samples;
        self.inside_light_samples += other.inside_light_samples;
        self.facing_away += other.facing_away;
        self.visible_outside_bounding_sphere += other.visible_outside_bounding_sphere;
        self.blocked_by_receiver += other.blocked_by_receiver;
        self.occluded += other.occluded;
        self.seconds += other.seconds;
    }
}

/// A rendered image and its by-products.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOutput {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB radiance per pixel, row-major, `y` down.
    pub rgb: Vec<[f32; 3]>,
    /// Per pixel, the fraction of its light samples in front of the surface whose
    /// segment is unoccluded (segments proven visible without tracing count as
    /// unoccluded, those crossing a receiver as occluded); 1 for a pixel with no
    /// such sample (background, or facing away from every light). Surfaces behind
    /// a visible light count as if the light were hidden, so the mask is the same
    /// with and without [`RenderOptions::hide_lights`].
    pub visibility_mask: Option<Vec<f32>>,
    /// Per pixel, the mean unit geometric normal of its camera hits, facing the
    /// camera (zero where nothing is hit).
    pub normals: Option<Vec<[f32; 3]>>,
    /// What was simulated.
    pub stats: RenderStats,
}

/// Render `scene` with camera rays through `tracer` and shadow segments through
/// `shadows`. Errors (all `Error::Input`): a scene that [`ValidScene::new`]
/// refuses (the message names the field), a resolution above [`MAX_PIXELS`],
/// `spp` 0 or above [`MAX_SPP`], pixels × spp above [`MAX_CAMERA_SAMPLES`].
pub fn render(
    scene: &Scene,
    tracer: &dyn Intersector,
    shadows: &ShadowBackends,
    options: &RenderOptions,
) -> Result<RenderOutput> {
    let scene = ValidScene::new(scene)?;
    check_options(&scene, options)?;
    let scene = &scene;
    match options.threads {
        Some(threads) => crate::support::threads::with_threads(threads, || {
            integrator::render_in_pool(scene, tracer, shadows, options)
        })?,
        None => integrator::render_in_pool(scene, tracer, shadows, options),
    }
}

/// The render's own limits: the resolution and the sample count.
fn check_options(scene: &ValidScene, options: &RenderOptions) -> Result<()> {
    let camera = scene.camera();
    let pixels = camera.width as u64 * camera.height as u64;
    if pixels > MAX_PIXELS {
        return Err(Error::input(format!(
            "camera.width/height: {}×{} = {pixels} pixels is more than the {MAX_PIXELS} a render \
             holds in memory",
            camera.width, camera.height
        )));
    }
    if options.spp == 0 || options.spp > MAX_SPP {
        return Err(Error::input(format!(
            "--spp: must be in 1..={MAX_SPP}, got {}",
            options.spp
        )));
    }
    let samples = pixels * options.spp as u64;
    if samples > MAX_CAMERA_SAMPLES {
        return Err(Error::input(format!(
            "--spp: {}×{} pixels × {} spp = {samples} camera samples, more than the \
             {MAX_CAMERA_SAMPLES} a render takes",
            camera.width, camera.height, options.spp
        )));
    }
    Ok(())
}
