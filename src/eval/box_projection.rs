//! The box projection (thesis §4.3.3): shadows of the object on the six inner walls
//! of an axis-aligned box around it, for point lights at a given light depth.
//!
//! Conventions. The box is centred at the origin with half size `h` (5 × 5 × 5:
//! `h = 2.5`). For the wall at `−s·h` along axis `a` (`s = ±1`), the light lies on
//! the opposite side, on the axis, at `p = s·(b + δ)·e_a` where `b` is the distance
//! from the origin to the object's bounding box along `s·e_a` and `δ` the light
//! depth of eq. 4.6 (`δ = inf{t > 0 : p − t p/|p| ∈ B_O}` = `|p| − b` for an axis
//! light). Each wall is sampled at `n × n` pixel centres; pixel `(i, j)` (row `j`
//! from the top) is `u = −h + (i + ½)·2h/n` along the wall's first tangent axis and
//! `v = h − (j + ½)·2h/n` along its second (the axes after `a` in cyclic order).
//! Walls are receivers only: they cast no shadow. A wall point's shadow segment runs
//! to the light, shortened by [`SHADOW_SEGMENT_SHRINK`].
//!
//! Per wall: the ray-traced umbra (mask), and with a classifier the raw network
//! output σ(z) for the ray from the light toward every wall point (thesis: "raw
//! pre-thresholded output"), and the learned umbra as the neural back end answers it
//! (rays that miss the bounding sphere are visible without the network). Most of a
//! wall's rays never reach the network in rendering (they miss the bounding
//! sphere); `asked` marks those that do, and `asked_raw` is the network's σ(z) for
//! exactly the query rendering makes there (`NaN` elsewhere), so that the raw map
//! and its MSE can be restricted to the rays the network is ever asked.

use crate::geometry::spawn::SHADOW_SEGMENT_SHRINK;
use crate::geometry::Ray;
use crate::scene::Bounds;
use crate::visibility::neural::{sigmoid, NeuralVisibility, RayClassifier};
use crate::visibility::Visibility;
use glam::Vec3;
use rayon::prelude::*;

/// One of the six walls, named by where it is (the light is on the other side).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Wall {
    /// Wall at x = −h (light toward +x).
    NegativeX,
    /// Wall at x = +h.
    PositiveX,
    /// Wall at y = −h.
    NegativeY,
    /// Wall at y = +h.
    PositiveY,
    /// Wall at z = −h, the floor (light above).
    NegativeZ,
    /// Wall at z = +h, the ceiling (light below).
    PositiveZ,
}

impl Wall {
    /// All six, floor first.
    pub const ALL: [Wall; 6] = [
        Wall::NegativeZ,
        Wall::PositiveZ,
        Wall::NegativeX,
        Wall::PositiveX,
        Wall::NegativeY,
        Wall::PositiveY,
    ];

    /// The axis (0 = x, 1 = y, 2 = z) and the side (−1 or +1) of the wall.
    pub fn axis_and_side(self) -> (usize, f32) {
        match self {
            Wall::NegativeX => (0, -1.0),
            Wall::PositiveX => (0, 1.0),
            Wall::NegativeY => (1, -1.0),
            Wall::PositiveY => (1, 1.0),
            Wall::NegativeZ => (2, -1.0),
            Wall::PositiveZ => (2, 1.0),
        }
    }

    /// A short label (`"floor (z = −2.5)"`-like, without the number).
    pub fn label(self) -> &'static str {
        match self {
            Wall::NegativeX => "wall x−",
            Wall::PositiveX => "wall x+",
            Wall::NegativeY => "wall y−",
            Wall::PositiveY => "wall y+",
            Wall::NegativeZ => "floor z−",
            Wall::PositiveZ => "ceiling z+",
        }
    }

    /// The point of pixel `(i, j)` of an `n × n` sampling of the wall.
    pub fn point(self, half_size: f32, n: u32, i: u32, j: u32) -> Vec3 {
        // Pixel centres: u along the first tangent axis left to right, v along the
        // second from the top; the wall's own axis is fixed at side · h.
        let (axis, side) = self.axis_and_side();
        let pixel = 2.0 * half_size / n as f32;
        let u = -half_size + (i as f32 + 0.5) * pixel;
        let v = half_size - (j as f32 + 0.5) * pixel;
        let mut point = [0.0f32; 3];
        point[axis] = side * half_size;
        point[(axis + 1) % 3] = u;
        point[(axis + 2) % 3] = v;
        Vec3::from_array(point)
    }

    /// The light for this wall at light depth `delta` from the object's `bounds`.
    pub fn light(self, bounds: &Bounds, delta: f32) -> Vec3 {
        let (axis, side) = self.axis_and_side();
        // The light sits on the side opposite the wall: direction −side·e_a.
        let toward_light = -side;
        // b: the distance from the origin to the bounding box along the light's
        // axis direction; the light sits δ beyond it (eq. 4.6 for an axis light).
        let extent = if toward_light > 0.0 {
            bounds.max[axis]
        } else {
            -bounds.min[axis]
        };
        let mut light = [0.0f32; 3];
        light[axis] = toward_light * (extent.max(0.0) + delta);
        Vec3::from_array(light)
    }
}

/// Settings of the box projection.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BoxProjectionSettings {
    /// Half the box's side (2.5 for the thesis's 5 × 5 × 5 box).
    pub half_size: f32,
    /// Pixels along each side of a wall.
    pub resolution: u32,
    /// Light depths δ (eq. 4.6).
    pub depths: Vec<f32>,
}

impl Default for BoxProjectionSettings {
    fn default() -> Self {
        BoxProjectionSettings {
            half_size: 2.5,
            resolution: 96,
            depths: vec![1.0, 2.0, 3.0],
        }
    }
}

/// The projection on one wall for one light depth.
#[derive(Clone, Debug)]
pub struct WallProjection {
    /// Which wall.
    pub wall: Wall,
    /// Light depth δ.
    pub depth: f32,
    /// The light's position.
    pub light: Vec3,
    /// Ray-traced umbra, `n × n`, row-major.
    pub traced: Vec<bool>,
    /// Raw network output σ(z) (when a classifier was given).
    pub raw: Option<Vec<f32>>,
    /// The learned umbra as the neural back end answers it.
    pub learned: Option<Vec<bool>>,
    /// σ(z) of the network query the neural back end makes for each segment,
    /// `NaN` where it asks none (skipped or traced).
    pub asked_raw: Option<Vec<f32>>,
}

impl WallProjection {
    /// MSE of the raw output against the traced umbra (0/1), over every pixel.
    pub fn raw_mse(&self) -> Option<f64> {
        let raw = self.raw.as_ref()?;
        Some(masked_mse(&self.traced, raw, |_| true))
    }

    /// The same over the pixels whose segment the network is asked.
    pub fn asked_mse(&self) -> Option<f64> {
        let asked = self.asked_raw.as_ref()?;
        Some(masked_mse(&self.traced, asked, |k| !asked[k].is_nan()))
    }

    /// Pixels whose segment the network is asked.
    pub fn asked_pixels(&self) -> Option<u64> {
        let asked = self.asked_raw.as_ref()?;
        Some(asked.iter().filter(|v| !v.is_nan()).count() as u64)
    }
}

/// Mean of (σ − truth)² over the pixels `keep` selects (0 for none).
fn masked_mse(traced: &[bool], raw: &[f32], keep: impl Fn(usize) -> bool) -> f64 {
    let (sum, count) = (0..traced.len())
        .filter(|&k| keep(k))
        .map(|k| (raw[k] as f64 - traced[k] as u8 as f64).powi(2))
        .fold((0.0, 0u64), |(s, n), e| (s + e, n + 1));
    if count == 0 {
        0.0
    } else {
        sum / count as f64
    }
}

/// The shadow segments from every pixel of `wall` to `light`.
pub fn wall_segments(wall: Wall, light: Vec3, settings: &BoxProjectionSettings) -> Vec<Ray> {
    let n = settings.resolution;
    (0..n * n)
        .map(|k| {
            let point = wall.point(settings.half_size, n, k % n, k / n);
            // Toward the light, shortened as every shadow segment is.
            let to_light = light - point;
            let distance = to_light.length();
            Ray::with_t_max(point, to_light / distance, distance * SHADOW_SEGMENT_SHRINK)
        })
        .collect()
}

/// Project on every wall at every depth: ray traced with `tracer`, and learned with
/// `neural` when given. Parallel over walls × depths; each wall is one batch.
pub fn box_projection(
    bounds: &Bounds,
    settings: &BoxProjectionSettings,
    tracer: &dyn Visibility,
    neural: Option<&NeuralVisibility>,
) -> Vec<WallProjection> {
    let jobs: Vec<(Wall, f32)> = settings
        .depths
        .iter()
        .flat_map(|&depth| Wall::ALL.iter().map(move |&wall| (wall, depth)))
        .collect();
    jobs.par_iter()
        .map(|&(wall, depth)| {
            // The traced umbra: one batch of the wall's segments.
            let light = wall.light(bounds, depth);
            let segments = wall_segments(wall, light, settings);
            let mut traced = vec![false; segments.len()];
            tracer.occluded(&segments, &mut traced);
            let (raw, learned, asked_raw) = match neural {
                Some(neural) => {
                    // The raw σ(z) of every wall ray, the umbra as rendering
                    // answers it (skips and traced ends included), and σ(z) of
                    // the queries rendering makes.
                    let raw = raw_output(neural.classifier().as_ref(), light, &segments);
                    let mut learned = vec![false; segments.len()];
                    neural.occluded(&segments, &mut learned);
                    let mut asked = vec![f32::NAN; segments.len()];
                    neural.probabilities(&segments, &mut asked);
                    (Some(raw), Some(learned), Some(asked))
                }
                None => (None, None, None),
            };
            WallProjection {
                wall,
                depth,
                light,
                traced,
                raw,
                learned,
                asked_raw,
            }
        })
        .collect()
}

/// σ(z) of the network for the ray from `light` toward each segment's origin.
pub fn raw_output(classifier: &dyn RayClassifier, light: Vec3, segments: &[Ray]) -> Vec<f32> {
    // Rows (p, ω) with p the light and ω toward the wall point: the ray the
    // thesis shows, whether or not its line meets the bounding sphere.
    let mut inputs = Vec::with_capacity(segments.len() * Ray::ROW);
    for segment in segments {
        let omega = (segment.origin - light).normalize();
        inputs.extend_from_slice(&[light.x, light.y, light.z, omega.x, omega.y, omega.z]);
    }
    let mut logits = vec![0.0f32; segments.len()];
    classifier.logits(&inputs, &mut logits);
    logits.into_iter().map(sigmoid).collect()
}

/// Radius of the circular shadow of a sphere (centre the origin, radius `radius`)
/// from a point light at distance `light_distance` from its centre on a wall
/// perpendicular to the axis at distance `wall_distance` on the other side:
/// the tangent cone has `sin α = r / s`, so `ρ = (s + w) · r / √(s² − r²)`.
pub fn sphere_shadow_radius(radius: f32, light_distance: f32, wall_distance: f32) -> f32 {
    (light_distance + wall_distance) * radius
        / (light_distance * light_distance - radius * radius).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lights_sit_at_the_light_depth_opposite_their_wall() {
        let bounds = Bounds {
            min: Vec3::new(-0.3, -0.4, -0.5),
            max: Vec3::new(0.3, 0.4, 0.5),
        };
        assert_eq!(
            Wall::NegativeZ.light(&bounds, 2.0),
            Vec3::new(0.0, 0.0, 2.5)
        );
        assert_eq!(
            Wall::PositiveZ.light(&bounds, 2.0),
            Vec3::new(0.0, 0.0, -2.5)
        );
        assert_eq!(
            Wall::NegativeX.light(&bounds, 1.0),
            Vec3::new(1.3, 0.0, 0.0)
        );
        assert_eq!(
            Wall::PositiveY.light(&bounds, 3.0),
            Vec3::new(0.0, -3.4, 0.0)
        );
        // δ of eq. 4.6: |p| − (distance to the box along p/|p|).
        let p = Wall::NegativeY.light(&bounds, 1.5);
        assert!((p.length() - 0.4 - 1.5).abs() < 1e-6);
    }

    #[test]
    fn raw_mse_over_all_and_over_asked_pixels_by_hand() {
        // Four pixels, traced (1, 0, 1, 0); raw σ everywhere, the network asked on
        // the first two only.
        let wall = WallProjection {
            wall: Wall::NegativeZ,
            depth: 1.0,
            light: Vec3::Z,
            traced: vec![true, false, true, false],
            raw: Some(vec![0.5, 0.25, 0.0, 1.0]),
            learned: None,
            asked_raw: Some(vec![0.5, 0.25, f32::NAN, f32::NAN]),
        };
        // All: (0.25 + 0.0625 + 1 + 1) / 4; asked: (0.25 + 0.0625) / 2.
        assert_eq!(wall.raw_mse(), Some(2.3125 / 4.0));
        assert_eq!(wall.asked_mse(), Some(0.3125 / 2.0));
        assert_eq!(wall.asked_pixels(), Some(2));
    }

    #[test]
    fn wall_points_cover_the_wall_at_pixel_centres() {
        let n = 4;
        let a = Wall::NegativeZ.point(2.5, n, 0, 0);
        let b = Wall::NegativeZ.point(2.5, n, n - 1, n - 1);
        assert_eq!(a.z, -2.5);
        assert!((a.x + 2.5 - 0.625).abs() < 1e-6 && (a.y - 2.5 + 0.625).abs() < 1e-6);
        assert!((b.x - 2.5 + 0.625).abs() < 1e-6 && (b.y + 2.5 - 0.625).abs() < 1e-6);
        assert_eq!(Wall::PositiveX.point(2.5, n, 1, 2).x, 2.5);
    }

    #[test]
    fn shadow_radius_closed_form_limits() {
        // A point light far away: the shadow tends to the sphere's own radius.
        assert!((sphere_shadow_radius(0.5, 1e4, 2.5) - 0.5).abs() < 1e-3);
        // Light at distance 1, wall at 1, r = 0.5: 2 · 0.5 / √0.75.
        assert!((sphere_shadow_radius(0.5, 1.0, 1.0) - 1.0 / 0.75f32.sqrt()).abs() < 1e-6);
    }
}
