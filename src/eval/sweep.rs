//! The thesis's light sweep (Fig. 5.2): ground truth against learned shadows for a
//! point light at `p_x ∈ {0, ±1.5, ±3}, p_y = 1, p_z = 2`, and the same with a
//! sphere light of radius 0.5 (equal power) at 4 spp, with MSE and FLIP maps.
//!
//! Conventions. Both renders of a pair use the same seed (same camera and light
//! samples), the ground truth with ray-traced shadows everywhere, the learned one
//! with the neural back end for segments leaving the receiver and ray tracing for
//! the occluder's self-shadowing (thesis §6.2.1). Each pair is shown, and its
//! FLIP measured, at its own exposure (0.85 over the 99th percentile of its ground
//! truth), so that a dim light's shadows are judged as brightly as a bright one's;
//! MSE maps per pixel (mean over RGB, linear radiance) in magma over `[0, max]` of
//! the light type, FLIP maps in magma over `[0, 1]`.
//!
//! Every pair is also measured over its shadow region only
//! ([`super::shadow_region`]: receiver pixels near a shadow pixel of either render,
//! dilated by `shadow_dilation` pixels): `mse_shadow` and `flip_shadow`.

use super::flip::flip;
use super::image::{grid, linear_to_srgb8, Rgb8Image, MAGMA};
use super::shadow_region::{receiver_pixels, region_mean, shadow_region};
use crate::accel::Tracer;
use crate::metrics::{mse, squared_error_map};
use crate::render::{render, RenderOptions, RenderOutput, ShadowBackends};
use crate::scene::{with_radius, Light, Scene};
use crate::visibility::Visibility;
use crate::Result;
use glam::Vec3;
use std::path::Path;

/// One pair of renders.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SweepRow {
    /// Light position (centre for a sphere light).
    pub light: [f32; 3],
    /// Light radius (0 = point light).
    pub radius: f32,
    /// MSE of the learned render against the ground truth (linear radiance).
    pub mse: f64,
    /// Mean FLIP of the two sRGB images.
    pub flip: f32,
    /// The pair's exposure (both images, and their FLIP).
    pub exposure: f32,
    /// Pixels of the shadow region.
    pub shadow_pixels: u64,
    /// MSE over the shadow region (linear radiance).
    pub mse_shadow: f64,
    /// Mean FLIP over the shadow region.
    pub flip_shadow: f64,
}

/// The sweep's rows and figure files.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepResult {
    /// Point-light rows, then sphere-light rows.
    pub rows: Vec<SweepRow>,
    /// Figure file of the point-light sweep.
    pub hard_figure: String,
    /// Figure file of the sphere-light sweep.
    pub soft_figure: String,
}

/// Sweep settings.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepSettings {
    /// Light x positions.
    pub x_positions: Vec<f32>,
    /// Light y.
    pub y: f32,
    /// Light z.
    pub z: f32,
    /// Sphere light radius.
    pub soft_radius: f32,
    /// Samples per pixel (both light types).
    pub spp: u32,
    /// Seed of the renders.
    pub seed: u64,
    /// Dilation of the shadow region, pixels.
    pub shadow_dilation: u32,
}

impl Default for SweepSettings {
    fn default() -> Self {
        SweepSettings {
            x_positions: vec![-3.0, -1.5, 0.0, 1.5, 3.0],
            y: 1.0,
            z: 2.0,
            soft_radius: 0.5,
            spp: 4,
            seed: 1,
            shadow_dilation: 2,
        }
    }
}

fn flat(image: &RenderOutput) -> Vec<f32> {
    image.rgb.iter().flat_map(|p| p.iter().copied()).collect()
}

/// 0.85 over the 99th percentile of the brightest channel of the lit pixels, so
/// that highlights do not set the exposure (1 for a black image).
fn exposure_for(image: &RenderOutput) -> f32 {
    let mut values: Vec<f32> = image
        .rgb
        .iter()
        .map(|p| p[0].max(p[1]).max(p[2]))
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    if values.is_empty() {
        return 1.0;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let p99 = values[((values.len() - 1) as f32 * 0.99) as usize];
    if p99 > 0.0 {
        0.85 / p99
    } else {
        1.0
    }
}

/// The ray-traced and the learned render for one light.
pub(crate) struct RenderPair {
    /// The light's position (centre).
    pub(crate) position: Vec3,
    /// Ray-traced shadows everywhere.
    pub(crate) truth: RenderOutput,
    /// The back end under test on the receiver's segments.
    pub(crate) test: RenderOutput,
}

/// The point-light intensity of the sweep: the scene's first light's (a sphere
/// light's equal-power intensity I = π R² L), or 10 W/sr without a light.
fn sweep_intensity(scene: &Scene) -> Vec3 {
    scene
        .lights
        .first()
        .map_or(Vec3::splat(10.0), Light::equivalent_intensity)
}

/// Both renders for every sweep position, with a light of `radius` (0 = point).
pub(crate) fn render_pairs(
    scene: &Scene,
    tracer: &dyn Tracer,
    learned: &dyn Visibility,
    settings: &SweepSettings,
    radius: f32,
) -> Result<Vec<RenderPair>> {
    let intensity = sweep_intensity(scene);
    let options = RenderOptions {
        spp: settings.spp,
        seed: settings.seed,
        want_mask: true,
        ..RenderOptions::default()
    };
    let mut pairs = Vec::new();
    for &x in &settings.x_positions {
        let position = Vec3::new(x, settings.y, settings.z);
        let mut lit = scene.clone();
        let point = Light::Point {
            position,
            intensity,
        };
        lit.lights = vec![with_radius(point, radius)];
        // Same seed for both: the same camera and light samples.
        let truth = render(&lit, tracer, &ShadowBackends::same(tracer), &options)?;
        // Learned shadows on the receiver; self-shadowing stays ray traced.
        let shadows = ShadowBackends {
            receiver: learned,
            occluder: tracer,
        };
        let test = render(&lit, tracer, &shadows, &options)?;
        pairs.push(RenderPair {
            position,
            truth,
            test,
        });
    }
    Ok(pairs)
}

/// The rows of one light type and its panel (rows: truth, learned, squared error
/// over `[0, max]` of the type, FLIP over `[0, 1]`; one column per light);
/// `receiver` marks the receiver pixels.
fn sweep_panel(
    pairs: &[RenderPair],
    radius: f32,
    receiver: &[bool],
    dilation: u32,
) -> (Vec<SweepRow>, Rgb8Image) {
    let maps: Vec<Vec<f32>> = pairs
        .iter()
        .map(|p| squared_error_map(&flat(&p.truth), &flat(&p.test), 3))
        .collect();
    let map_max = maps
        .iter()
        .flat_map(|m| m.iter().copied())
        .fold(0.0f32, f32::max)
        .max(1e-12);
    let mut rows = Vec::new();
    let (mut truth_row, mut test_row, mut mse_row, mut flip_row) = (vec![], vec![], vec![], vec![]);
    for (pair, map) in pairs.iter().zip(&maps) {
        let (w, h) = (pair.truth.width, pair.truth.height);
        // FLIP compares what a viewer sees: both renders in sRGB at the pair's
        // exposure.
        let exposure = exposure_for(&pair.truth);
        let a = linear_to_srgb8(w, h, &pair.truth.rgb, exposure);
        let b = linear_to_srgb8(w, h, &pair.test.rgb, exposure);
        let f = flip(&a, &b);
        // The same errors over the pair's shadow region only.
        let region = pair_region(pair, receiver, dilation);
        rows.push(SweepRow {
            light: pair.position.to_array(),
            radius,
            mse: mse(&flat(&pair.truth), &flat(&pair.test)),
            flip: f.mean,
            exposure,
            shadow_pixels: region.iter().filter(|&&r| r).count() as u64,
            mse_shadow: region_mean(map, &region),
            flip_shadow: region_mean(&f.error, &region),
        });
        mse_row.push(MAGMA.apply(w, h, map, 0.0, map_max));
        flip_row.push(MAGMA.apply(w, h, &f.error, 0.0, 1.0));
        truth_row.push(a);
        test_row.push(b);
    }
    let columns = truth_row.len();
    let tiles: Vec<Rgb8Image> = truth_row
        .into_iter()
        .chain(test_row)
        .chain(mse_row)
        .chain(flip_row)
        .collect();
    (rows, grid(&tiles, columns, 4))
}

/// The shadow region of a pair from both renders' visibility masks.
fn pair_region(pair: &RenderPair, receiver: &[bool], dilation: u32) -> Vec<bool> {
    let size = (pair.truth.width, pair.truth.height);
    match (&pair.truth.visibility_mask, &pair.test.visibility_mask) {
        (Some(truth), Some(test)) => shadow_region(receiver, truth, test, size, dilation),
        _ => vec![false; receiver.len()],
    }
}

/// Render the sweep, write its two figures into `dir`, return the rows.
pub fn light_sweep(
    scene: &Scene,
    tracer: &dyn Tracer,
    learned: &dyn Visibility,
    settings: &SweepSettings,
    dir: &Path,
) -> Result<SweepResult> {
    Ok(SweepResult {
        rows: sweep_pairs(scene, tracer, learned, settings, Some(dir))?,
        hard_figure: HARD_FIGURE.into(),
        soft_figure: SOFT_FIGURE.into(),
    })
}

/// The sweep's rows for `learned`, without its figures (the hybrid at each τ).
pub fn sweep_rows(
    scene: &Scene,
    tracer: &dyn Tracer,
    learned: &dyn Visibility,
    settings: &SweepSettings,
) -> Result<Vec<SweepRow>> {
    sweep_pairs(scene, tracer, learned, settings, None)
}

/// Both light types' rows; their panels written into `figures` when given.
fn sweep_pairs(
    scene: &Scene,
    tracer: &dyn Tracer,
    learned: &dyn Visibility,
    settings: &SweepSettings,
    figures: Option<&Path>,
) -> Result<Vec<SweepRow>> {
    let receiver = receiver_pixels(scene, tracer)?;
    let mut rows = Vec::new();
    for (radius, name) in [(0.0f32, HARD_FIGURE), (settings.soft_radius, SOFT_FIGURE)] {
        let pairs = render_pairs(scene, tracer, learned, settings, radius)?;
        let (type_rows, panel) = sweep_panel(&pairs, radius, &receiver, settings.shadow_dilation);
        if let Some(dir) = figures {
            panel.write_png(&dir.join(name))?;
        }
        rows.extend(type_rows);
    }
    Ok(rows)
}

/// Mean of `value` over the sweep rows of one light type (soft: radius > 0); 0
/// without rows.
pub fn sweep_mean(rows: &[SweepRow], soft: bool, value: fn(&SweepRow) -> f64) -> f64 {
    let values: Vec<f64> = rows
        .iter()
        .filter(|r| (r.radius > 0.0) == soft)
        .map(value)
        .collect();
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

/// File of the point-light panel.
const HARD_FIGURE: &str = "sweep_hard.png";
/// File of the sphere-light panel.
const SOFT_FIGURE: &str = "sweep_soft.png";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::RenderStats;

    #[test]
    fn exposure_puts_the_99th_percentile_of_the_brightest_channel_at_0_85() {
        // Brightest channels 1 … 100 (and a black pixel, ignored): the 99th
        // percentile by index ⌊99 · 0.99⌋ = 98 is 99.
        let mut rgb: Vec<[f32; 3]> = (1..=100).map(|v| [0.0, v as f32, 0.5]).collect();
        rgb.push([0.0; 3]);
        let image = RenderOutput {
            width: 101,
            height: 1,
            rgb,
            visibility_mask: None,
            normals: None,
            stats: RenderStats::default(),
        };
        assert_eq!(exposure_for(&image), 0.85 / 99.0);
        let black = RenderOutput {
            rgb: vec![[0.0; 3]; 101],
            ..image
        };
        assert_eq!(exposure_for(&black), 1.0);
    }
}
