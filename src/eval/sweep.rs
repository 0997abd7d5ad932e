//! The thesis's light sweep (Fig. 5.2): ground truth against learned shadows for a
//! point light at `p_x ∈ {0, ±1.5, ±3}, p_y = 1, p_z = 2`, and the same with a
//! sphere light of radius 0.5 (equal power) at 4 spp, with MSE and FLIP maps.
//!
//! Conventions. Both renders of a pair use the same seed (same camera and light
//! samples), the ground truth with ray-traced shadows everywhere, the learned one
//! with the neural back end for segments leaving the receiver and ray tracing for
//! the occluder's self-shadowing (thesis §6.2.1). Images are shown with one
//! exposure per light type (0.85 over the 99th percentile of the ground truth at
//! `p_x = 0`), MSE maps per pixel (mean over RGB, linear radiance) in magma over
//! `[0, max]` of the sweep, FLIP maps in magma over `[0, 1]`.

use super::flip::flip;
use super::image::{grid, linear_to_srgb8, Rgb8Image, MAGMA};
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
    /// Exposure used for the point-light images.
    pub hard_exposure: f32,
    /// Exposure used for the sphere-light images.
    pub soft_exposure: f32,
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
        }
    }
}

fn flat(image: &RenderOutput) -> Vec<f32> {
    image.rgb.iter().flat_map(|p| p.iter().copied()).collect()
}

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

/// Render the sweep, write its two figures into `dir`, return the rows.
pub fn light_sweep(
    scene: &Scene,
    tracer: &dyn Tracer,
    learned: &dyn Visibility,
    settings: &SweepSettings,
    dir: &Path,
) -> Result<SweepResult> {
    let intensity = match scene.lights.first() {
        Some(Light::Point { intensity, .. }) => *intensity,
        Some(Light::Sphere {
            radius, radiance, ..
        }) => *radiance * std::f32::consts::PI * radius * radius,
        None => Vec3::splat(10.0),
    };
    let mut rows = Vec::new();
    let mut figures = Vec::new();
    let mut exposures = Vec::new();
    for (radius, name) in [
        (0.0f32, "sweep_hard.png"),
        (settings.soft_radius, "sweep_soft.png"),
    ] {
        let mut pairs = Vec::new();
        for &x in &settings.x_positions {
            let position = Vec3::new(x, settings.y, settings.z);
            let mut lit = scene.clone();
            lit.lights = vec![with_radius(
                Light::Point {
                    position,
                    intensity,
                },
                radius,
            )];
            let options = RenderOptions {
                spp: settings.spp,
                seed: settings.seed,
                ..RenderOptions::default()
            };
            let truth = render(&lit, tracer, &ShadowBackends::same(tracer), &options)?;
            // Learned shadows on the receiver; self-shadowing stays ray traced.
            let shadows = ShadowBackends {
                receiver: learned,
                occluder: tracer,
            };
            let test = render(&lit, tracer, &shadows, &options)?;
            pairs.push((position, truth, test));
        }
        // One exposure per light type, from the centre light's ground truth.
        let centre = pairs
            .iter()
            .min_by(|a, b| a.0.x.abs().total_cmp(&b.0.x.abs()))
            .map(|p| exposure_for(&p.1))
            .unwrap_or(1.0);
        let maps: Vec<Vec<f32>> = pairs
            .iter()
            .map(|(_, a, b)| squared_error_map(&flat(a), &flat(b), 3))
            .collect();
        let map_max = maps
            .iter()
            .flat_map(|m| m.iter().copied())
            .fold(0.0f32, f32::max)
            .max(1e-12);
        let mut truth_row = Vec::new();
        let mut test_row = Vec::new();
        let mut mse_row = Vec::new();
        let mut flip_row = Vec::new();
        for ((position, truth, test), map) in pairs.iter().zip(&maps) {
            let (w, h) = (truth.width, truth.height);
            let a = linear_to_srgb8(w, h, &truth.rgb, centre);
            let b = linear_to_srgb8(w, h, &test.rgb, centre);
            let f = flip(&a, &b);
            rows.push(SweepRow {
                light: position.to_array(),
                radius,
                mse: mse(&flat(truth), &flat(test)),
                flip: f.mean,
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
        grid(&tiles, columns, 4).write_png(&dir.join(name))?;
        figures.push(name.to_string());
        exposures.push(centre);
    }
    Ok(SweepResult {
        rows,
        hard_figure: figures[0].clone(),
        soft_figure: figures[1].clone(),
        hard_exposure: exposures[0],
        soft_exposure: exposures[1],
    })
}
