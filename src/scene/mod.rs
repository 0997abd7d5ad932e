//! Scenes: what is rendered and sampled, validated and flattened.
//!
//! A scene file (versioned TOML, see [`format`]; its tables are [`records`] and
//! [`occluder`]) names one occluder (a mesh file,
//! an analytic sphere, a box or a procedural mesh), its normalisation, receivers,
//! lights, a camera, albedos and the Algorithm-1 sampling parameters. Loading parses
//! (unknown keys are errors), validates every field with a message naming the file
//! and field, normalises the occluder and yields a flat [`Scene`].
//!
//! Conventions: world space is right-handed and z up. After normalisation the
//! occluder's bounding box is centred at the origin and scaled so that
//! `(1 + α) · half_diagonal = r_min = 1` (thesis Algorithm 1, lines 1–5). The
//! occluder is the only geometry the accelerators hold; receivers are analytic
//! planes handled by the integrator. Primitive ids number the triangles first,
//! then the spheres.

pub mod format;
pub mod mesh;
pub mod normalise;
pub mod occluder;
pub mod procedural;
pub mod records;
pub mod triangulate;
pub mod validated;
pub mod zoo;

use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::{Error, Result};
pub use validated::ValidScene;

/// An axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    /// Smallest corner.
    pub min: Vec3,
    /// Largest corner.
    pub max: Vec3,
}

impl Bounds {
    /// The empty box (min = +∞, max = −∞), the identity of [`Bounds::grow`].
    pub const EMPTY: Bounds = Bounds {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The box grown to contain `point`.
    pub fn grow(self, point: Vec3) -> Bounds {
        Bounds {
            min: self.min.min(point),
            max: self.max.max(point),
        }
    }

    /// The smallest box containing both.
    pub fn union(self, other: Bounds) -> Bounds {
        Bounds {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Centre of the box.
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    /// Half the length of the diagonal.
    pub fn half_diagonal(&self) -> f32 {
        0.5 * (self.max - self.min).length()
    }

    /// True when the box contains no point.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }
}

/// An analytic sphere primitive.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sphere {
    /// Centre.
    pub center: Vec3,
    /// Radius (> 0).
    pub radius: f32,
}

/// The occluder's geometry in world space: triangles (indexed) and analytic spheres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Geometry {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Triangles as vertex indices; primitive id `i` is `triangles[i]`.
    pub triangles: Vec<[u32; 3]>,
    /// Analytic spheres; primitive id `triangles.len() + j` is `spheres[j]`.
    pub spheres: Vec<Sphere>,
}

impl Geometry {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Number of primitives (triangles, then spheres).
    pub fn primitive_count(&self) -> usize {
        self.triangles.len() + self.spheres.len()
    }

    /// The three vertices of triangle `index`.
    pub fn triangle(&self, index: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[index];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// The largest squared distance of a vertex from the origin (0 without
    /// vertices); a NaN distance is skipped, as `f32::max` skips it. Large meshes
    /// are split across the current rayon pool; the maximum is exact in any
    /// order, so the result is the sequential one.
    pub fn farthest_vertex_distance_squared(&self) -> f32 {
        use rayon::prelude::*;
        const CHUNK: usize = 1 << 16;
        self.positions
            .par_chunks(CHUNK)
            .map(farthest_distance_squared)
            .reduce(|| 0.0, keep_larger)
    }

    /// Bounding box of every primitive.
    pub fn bounds(&self) -> Bounds {
        let mut bounds = Bounds::EMPTY;
        for triangle in &self.triangles {
            for &index in triangle {
                bounds = bounds.grow(self.positions[index as usize]);
            }
        }
        for sphere in &self.spheres {
            bounds = bounds
                .grow(sphere.center - Vec3::splat(sphere.radius))
                .grow(sphere.center + Vec3::splat(sphere.radius));
        }
        bounds
    }
}

/// `candidate` when it is larger (so a NaN candidate is skipped).
fn keep_larger(current: f32, candidate: f32) -> f32 {
    if candidate > current {
        candidate
    } else {
        current
    }
}

/// The largest `|p|²` of `positions` (0 when empty), NaN skipped.
fn farthest_distance_squared(positions: &[Vec3]) -> f32 {
    // Eight running maxima side by side: one maximum would be a single dependency
    // chain through every vertex, eight let the loop vectorise.
    const LANES: usize = 8;
    let mut maxima = [0.0f32; LANES];
    let chunks = positions.chunks_exact(LANES);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (maximum, p) in maxima.iter_mut().zip(chunk) {
            *maximum = keep_larger(*maximum, p.length_squared());
        }
    }
    let tail = rest
        .iter()
        .fold(0.0, |maximum, p| keep_larger(maximum, p.length_squared()));
    maxima.into_iter().fold(tail, keep_larger)
}

/// How the occluder was moved into place (thesis Algorithm 1, lines 1–5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    /// Bounding-sphere expansion factor α ∈ [0, 1).
    pub alpha: f32,
    /// Radius of the object's expanded bounding sphere after normalisation, `(1 + α)·half_diagonal`.
    pub r_min: f32,
    /// Uniform scale applied to the source geometry.
    pub scale: f32,
    /// Translation applied after scaling (moves the box centre to the origin).
    pub translation: Vec3,
    /// Bounding box of the source geometry before normalisation.
    pub source_bounds: Bounds,
}

/// A light source. Closed set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Light {
    /// Point light of radiant intensity `intensity` (W/sr, RGB).
    Point {
        /// Position.
        position: Vec3,
        /// Radiant intensity per channel.
        intensity: Vec3,
    },
    /// Spherical area light of uniform radiance.
    Sphere {
        /// Centre.
        center: Vec3,
        /// Radius (> 0).
        radius: f32,
        /// Emitted radiance per channel.
        radiance: Vec3,
    },
}

impl Light {
    /// The light's position (centre for a sphere light).
    pub fn position(&self) -> Vec3 {
        match *self {
            Light::Point { position, .. } => position,
            Light::Sphere { center, .. } => center,
        }
    }
}

/// A perspective pinhole camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Eye position.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Up hint (not parallel to `target − eye`).
    pub up: Vec3,
    /// Vertical field of view in degrees, in (0, 180).
    pub fov_y_deg: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Camera {
    /// Check a camera record; the message names the offending `camera.*` field.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("eye", self.eye), ("target", self.target), ("up", self.up)] {
            if !v.is_finite() {
                return Err(Error::input(format!(
                    "camera.{name}: must be finite, got {v}"
                )));
            }
        }
        let view = self.target - self.eye;
        if view.length_squared() == 0.0 {
            return Err(Error::input(
                "camera.target: equals camera.eye (no view direction)",
            ));
        }
        if self.up.length_squared() == 0.0
            || view.normalize().cross(self.up.normalize()).length() < 1e-6
        {
            return Err(Error::input(
                "camera.up: is zero or parallel to the view direction",
            ));
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(Error::input(format!(
                "camera.fov_y_deg: must be in (0, 180), got {}",
                self.fov_y_deg
            )));
        }
        if self.width == 0 || self.height == 0 {
            return Err(Error::input(format!(
                "camera.width/height: resolution must be at least 1×1, got {}×{}",
                self.width, self.height
            )));
        }
        Ok(())
    }
}

/// A receiver surface. Closed set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Receiver {
    /// Infinite plane through `point` with unit `normal`.
    Plane {
        /// A point on the plane.
        point: Vec3,
        /// Unit normal (the lit side).
        normal: Vec3,
    },
}

/// Lambertian albedos.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Albedo {
    /// Albedo of the occluder.
    pub occluder: Vec3,
    /// Albedo of the receivers.
    pub receiver: Vec3,
}

/// How Algorithm 1 picks the radius of a sample position.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RadialLaw {
    /// `R = R_min + ξ (R_max − R_min)` (the thesis).
    Uniform,
    /// Uniform in the volume of the shell between R_min and R_max.
    Volume,
}

/// How Algorithm 1 picks a direction at a sample position.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DirectionSampler {
    /// Uniform in the cone toward the bounding sphere of radius R_min (thesis §4.1.3).
    Cone,
    /// Uniform on the whole sphere of directions (thesis §4.1.2, "naive").
    Naive,
}

/// The largest outer sampling radius accepted, in units of `r_min` (1): ray
/// origins at `|p| = R` are rounded by up to `R · 2⁻²⁴` in f32, which beyond
/// about 1000 exceeds 10⁻⁴ of the object's size (and from about 10¹⁹ on, `|p|²`
/// overflows and every label is 0).
pub const MAX_R_MAX: f32 = 1000.0;

/// Parameters of Algorithm 1 for this scene.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SamplingParams {
    /// Bounding-sphere expansion factor α ∈ [0, 1).
    pub alpha: f32,
    /// Inner radius (the object's expanded bounding sphere), 1 after normalisation.
    pub r_min: f32,
    /// Outer radius of the sampling region, `r_min < r_max ≤` [`MAX_R_MAX`].
    pub r_max: f32,
    /// Radial law.
    pub radial: RadialLaw,
    /// Direction sampler.
    pub sampler: DirectionSampler,
}

/// Command-line overrides applied to a scene after loading.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SceneOverrides {
    /// Move the (first) light's position/centre here.
    pub light_position: Option<Vec3>,
    /// Light radius: 0 turns it into a point light, > 0 into a sphere light of
    /// that radius with the same power (I = π R² L).
    pub light_radius: Option<f32>,
}

/// A validated, normalised, flat scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Scene name (file stem).
    pub name: String,
    /// File it came from (empty for scenes built in code).
    pub source: PathBuf,
    /// BLAKE3 hash (hex) of the scene file bytes and the mesh bytes it references.
    pub content_hash: String,
    /// The occluder in world space, after normalisation.
    pub geometry: Geometry,
    /// How the occluder was normalised.
    pub normalisation: Normalisation,
    /// Lights (may be empty: the image is then black and nothing is traced).
    pub lights: Vec<Light>,
    /// The camera.
    pub camera: Camera,
    /// Receiver surfaces.
    pub receivers: Vec<Receiver>,
    /// Albedos.
    pub albedo: Albedo,
    /// Algorithm-1 parameters.
    pub sampling: SamplingParams,
}

impl Scene {
    /// Load, validate and normalise a scene file, then apply `overrides`.
    pub fn load(path: &Path, overrides: &SceneOverrides) -> Result<Scene> {
        let mut scene = format::load_scene_file(path)?;
        scene.apply_overrides(overrides)?;
        Ok(scene)
    }

    /// Apply command-line overrides (validated: finite position, radius ≥ 0).
    pub fn apply_overrides(&mut self, overrides: &SceneOverrides) -> Result<()> {
        if let Some(position) = overrides.light_position {
            if !position.is_finite() {
                return Err(crate::Error::input(format!(
                    "--light-pos: coordinates must be finite, got {position}"
                )));
            }
            if self.lights.is_empty() {
                self.lights.push(Light::Point {
                    position,
                    intensity: Vec3::splat(10.0),
                });
            }
            match &mut self.lights[0] {
                Light::Point { position: p, .. } => *p = position,
                Light::Sphere { center, .. } => *center = position,
            }
        }
        if let Some(radius) = overrides.light_radius {
            if !(radius.is_finite() && radius >= 0.0) {
                return Err(crate::Error::input(format!(
                    "--light-radius: must be a finite number ≥ 0, got {radius}"
                )));
            }
            if let Some(light) = self.lights.first_mut() {
                *light = with_radius(*light, radius);
            }
        }
        Ok(())
    }

    /// Radius of the object's bounding sphere (centred at the origin), `r_min`.
    pub fn bounding_radius(&self) -> f32 {
        self.normalisation.r_min
    }
}

/// The radiance L of a sphere light of `radius` that has the power of a point
/// light of intensity I: I = π R² L, the one power conversion of the crate (a
/// uniformly emitting sphere seen from afar is a disc of area π R²).
pub fn sphere_radiance_for_intensity(intensity: Vec3, radius: f32) -> Vec3 {
    intensity / (std::f32::consts::PI * radius * radius)
}

impl Light {
    /// The intensity of the point light with this light's power: itself for a
    /// point light, π R² L for a sphere light (see [`sphere_radiance_for_intensity`]).
    pub fn equivalent_intensity(&self) -> Vec3 {
        match *self {
            Light::Point { intensity, .. } => intensity,
            Light::Sphere {
                radius, radiance, ..
            } => radiance * (std::f32::consts::PI * radius * radius),
        }
    }
}

/// The same light with another radius and the same power: a point light of
/// intensity I ↔ a sphere light of radiance L with I = π R² L.
pub fn with_radius(light: Light, radius: f32) -> Light {
    let intensity = light.equivalent_intensity();
    let position = match light {
        Light::Point { position, .. } => position,
        Light::Sphere { center, .. } => center,
    };
    if radius == 0.0 {
        Light::Point {
            position,
            intensity,
        }
    } else {
        Light::Sphere {
            center: position,
            radius,
            radiance: sphere_radiance_for_intensity(intensity, radius),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_light_keeps_its_power_through_any_radius() {
        let point = Light::Point {
            position: Vec3::new(1.5, 1.0, 2.0),
            intensity: Vec3::new(10.0, 5.0, 2.5),
        };
        let sphere = with_radius(point, 0.5);
        let Light::Sphere { radiance, .. } = sphere else {
            panic!("radius 0.5 gives a sphere light");
        };
        // Closed form: L = I / (π R²) with R = 0.5.
        let expected = Vec3::new(10.0, 5.0, 2.5) / (std::f32::consts::PI * 0.25);
        assert!((radiance - expected).abs().max_element() < 1e-5);
        let back = with_radius(with_radius(sphere, 2.0), 0.0);
        assert!(
            (back.equivalent_intensity() - point.equivalent_intensity())
                .abs()
                .max_element()
                < 1e-4
        );
        assert_eq!(light_position(back), Vec3::new(1.5, 1.0, 2.0));
    }

    #[test]
    fn the_farthest_vertex_is_the_sequential_maximum_for_any_length() {
        // Pseudo-random positions (a fixed LCG), a NaN among them, every
        // remainder of the eight-lane loop.
        let mut state = 12345u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32 * 8.0 - 4.0
        };
        for count in [0usize, 1, 7, 8, 9, 63, 100, 1001, (1 << 16) + 9, 3 << 16] {
            let mut positions: Vec<Vec3> = (0..count)
                .map(|_| Vec3::new(next(), next(), next()))
                .collect();
            if count > 3 {
                positions[count / 2] = Vec3::new(f32::NAN, 0.0, 0.0);
            }
            let expected = positions
                .iter()
                .fold(0.0f32, |maximum, p| maximum.max(p.length_squared()));
            let geometry = Geometry {
                positions,
                ..Geometry::default()
            };
            assert_eq!(
                geometry.farthest_vertex_distance_squared(),
                expected,
                "{count}"
            );
        }
    }

    fn light_position(light: Light) -> Vec3 {
        match light {
            Light::Point { position, .. } => position,
            Light::Sphere { center, .. } => center,
        }
    }
}
