//! The scene file's records: what each table of a `version = 1` TOML scene may
//! hold ([`super::format`] documents the format), with serde's defaults (the
//! thesis's set-up) and `deny_unknown_fields` everywhere. The `[occluder]` table
//! is [`super::occluder`]'s.

use super::occluder::OccluderFile;
use crate::scene::{Camera, DirectionSampler, Light, RadialLaw, Receiver};
use glam::Vec3;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;

/// The thesis's default light position (point light at p = (1.5, 1, 2)).
pub const DEFAULT_LIGHT_POSITION: Vec3 = Vec3::new(1.5, 1.0, 2.0);

/// Default radiant intensity of the point light (W/sr per channel).
pub const DEFAULT_LIGHT_INTENSITY: f32 = 10.0;

/// An RGB value written as one number (grey) or `[r, g, b]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rgb(pub Vec3);

impl<'de> Deserialize<'de> for Rgb {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Rgb, D::Error> {
        struct RgbVisitor;
        impl<'de> Visitor<'de> for RgbVisitor {
            type Value = Rgb;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or an [r, g, b] array of 3 numbers")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> std::result::Result<Rgb, E> {
                Ok(Rgb(Vec3::splat(v as f32)))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Rgb, E> {
                Ok(Rgb(Vec3::splat(v as f32)))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<Rgb, E> {
                Ok(Rgb(Vec3::splat(v as f32)))
            }
            fn visit_seq<A: SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Rgb, A::Error> {
                let mut values = [0.0f32; 3];
                for (k, value) in values.iter_mut().enumerate() {
                    *value = seq
                        .next_element::<f32>()?
                        .ok_or_else(|| de::Error::invalid_length(k, &self))?;
                }
                if seq.next_element::<de::IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(4, &self));
                }
                Ok(Rgb(Vec3::from_array(values)))
            }
        }
        deserializer.deserialize_any(RgbVisitor)
    }
}

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Format version, must be [`FORMAT_VERSION`].
    pub version: i64,
    /// Free text.
    #[serde(default)]
    pub description: Option<String>,
    /// The occluder.
    pub occluder: OccluderFile,
    /// Algorithm-1 parameters.
    #[serde(default)]
    pub sampling: SamplingFile,
    /// Lights (default: the thesis's point light).
    #[serde(default)]
    pub lights: Option<Vec<LightFile>>,
    /// Receivers (default: the ground plane z = −1).
    #[serde(default)]
    pub receivers: Option<Vec<ReceiverFile>>,
    /// Camera (default frames the object and its shadow).
    #[serde(default)]
    pub camera: CameraFile,
    /// Albedos.
    #[serde(default)]
    pub albedo: AlbedoFile,
}

/// `[sampling]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplingFile {
    /// α ∈ [0, 1).
    pub alpha: f32,
    /// R_max > R_min = 1.
    pub r_max: f32,
    /// Radial law.
    pub radial: RadialLaw,
    /// Direction sampler.
    pub sampler: DirectionSampler,
}

impl Default for SamplingFile {
    fn default() -> Self {
        SamplingFile {
            alpha: 0.15,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        }
    }
}

/// One `[[lights]]` entry.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightFile {
    /// Position (centre of a sphere light).
    pub position: [f32; 3],
    /// 0 (default): point light; > 0: sphere light of this radius.
    #[serde(default)]
    pub radius: f32,
    /// Radiant intensity (point light; for a sphere light, the equal-power intensity).
    pub intensity: Option<Rgb>,
    /// Radiance of a sphere light.
    pub radiance: Option<Rgb>,
}

/// The receiver kinds (closed set).
#[derive(Clone, Copy, Debug, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReceiverKind {
    /// Infinite plane.
    #[default]
    Plane,
}

/// One `[[receivers]]` entry.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReceiverFile {
    /// Kind (default "plane").
    #[serde(default, rename = "type")]
    pub kind: ReceiverKind,
    /// A point on the plane (required unless `touch_object`).
    pub point: Option<[f32; 3]>,
    /// Normal (normalised on load).
    pub normal: [f32; 3],
    /// Place the plane where it touches the normalised occluder's lowest point
    /// along the normal, so the object rests on it (instead of `point`).
    #[serde(default)]
    pub touch_object: bool,
}

/// `[camera]`; every field defaults to the framing camera.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraFile {
    /// Eye.
    pub eye: [f32; 3],
    /// Point looked at.
    pub target: [f32; 3],
    /// Up hint.
    pub up: [f32; 3],
    /// Vertical field of view, degrees.
    pub fov_y_deg: f32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Default for CameraFile {
    fn default() -> Self {
        let camera = default_camera();
        CameraFile {
            eye: camera.eye.to_array(),
            target: camera.target.to_array(),
            up: camera.up.to_array(),
            fov_y_deg: camera.fov_y_deg,
            width: camera.width,
            height: camera.height,
        }
    }
}

/// `[albedo]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlbedoFile {
    /// Occluder albedo in [0, 1].
    pub occluder: Rgb,
    /// Receiver albedo in [0, 1].
    pub receiver: Rgb,
}

impl Default for AlbedoFile {
    fn default() -> Self {
        AlbedoFile {
            occluder: Rgb(Vec3::splat(0.8)),
            receiver: Rgb(Vec3::splat(0.8)),
        }
    }
}

/// The camera used when a scene gives none: from the front right, above, looking
/// at the region between the object (inside the unit sphere) and its shadow on
/// z = −1 cast by the default light at (1.5, 1, 2).
pub fn default_camera() -> Camera {
    Camera {
        eye: Vec3::new(2.5, -5.5, 2.5),
        target: Vec3::new(-0.6, -0.5, -0.6),
        up: Vec3::Z,
        fov_y_deg: 45.0,
        width: 320,
        height: 240,
    }
}

/// The thesis's ground plane z = −1.
pub fn default_receivers() -> Vec<Receiver> {
    vec![Receiver::Plane {
        point: Vec3::new(0.0, 0.0, -1.0),
        normal: Vec3::Z,
    }]
}

/// The thesis's default light.
pub fn default_lights() -> Vec<Light> {
    vec![Light::Point {
        position: DEFAULT_LIGHT_POSITION,
        intensity: Vec3::splat(DEFAULT_LIGHT_INTENSITY),
    }]
}
