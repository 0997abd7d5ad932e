//! The versioned TOML scene format (`version = 1`).
//!
//! Contract: [`load_scene_file`] parses a scene file (serde, unknown keys are
//! errors everywhere), validates every value, builds and normalises the occluder
//! (see [`crate::scene::normalise`]) and returns a flat [`Scene`]. Every failure is
//! an [`Error::Input`] that starts with the file's path and names the TOML line
//! (syntax, types, unknown or missing keys: toml's own messages) or the field
//! (`lights[0].radius: must be ≥ 0, got -1`).
//!
//! The format, every table optional except `version` and `[occluder]`; defaults are
//! the thesis's set-up:
//!
//! ```toml
//! version = 1
//! description = "free text"
//!
//! [occluder]                      # exactly one shape:
//! mesh = "bunny.obj"              #   an OBJ file, relative to this file
//! # sphere = { center = [0, 0, 0], radius = 1 }      analytic sphere
//! # cube = { size = 1 }                              box of 12 triangles
//! # torus = { major_radius = 1, minor_radius = 0.4, major_segments = 64, minor_segments = 32 }
//! # sphere_mesh = { radius = 1, rings = 32, segments = 64 }
//! # lattice = { cells = 2, rod_radius = 0.04, sides = 8 }  thin rods on a cubic grid
//! rotation_deg = [0, 45, 0]       # optional, about x then y then z, before normalisation
//!
//! [sampling]                      # Algorithm 1 (thesis Table 4.1)
//! alpha = 0.15                    # bounding-sphere expansion, in [0, 1)
//! r_max = 7.0                     # > r_min = 1
//! radial = "uniform"              # or "volume"
//! sampler = "cone"                # or "naive"
//!
//! [[lights]]                      # default: one point light at (1.5, 1, 2)
//! position = [1.5, 1.0, 2.0]
//! radius = 0.0                    # 0: point light; > 0: sphere light
//! intensity = 10.0                # W/sr, number or [r, g, b]; or for a sphere light
//! # radiance = 12.7               # (radiance, or intensity meaning I = π R² L)
//!
//! [[receivers]]                   # default: the ground plane z = −1
//! type = "plane"
//! point = [0, 0, -1]
//! normal = [0, 0, 1]
//! # touch_object = true           # instead of `point`: the plane rests the
//! #                               # normalised object on it (touches its lowest point)
//!
//! [camera]                        # default frames the object and its shadow
//! eye = [2.5, -5.5, 2.5]
//! target = [-0.6, -0.5, -0.6]
//! up = [0, 0, 1]
//! fov_y_deg = 45.0
//! width = 320
//! height = 240
//!
//! [albedo]                        # Lambertian, number or [r, g, b] in [0, 1]
//! occluder = 0.8
//! receiver = 0.8
//! ```
//!
//! `content_hash` is BLAKE3 over the scene file's bytes followed by the bytes of
//! the mesh file it references (if any).

use crate::scene::{
    mesh, normalise, procedural, Albedo, Camera, DirectionSampler, Geometry, Light, RadialLaw,
    Receiver, SamplingParams, Scene, Sphere,
};
use crate::{Error, Result};
use glam::Vec3;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The only format version this build reads.
pub const FORMAT_VERSION: i64 = 1;

/// Most triangles a procedural occluder may have (guards memory).
pub const MAX_PROCEDURAL_TRIANGLES: u64 = 50_000_000;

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

/// `[occluder]`: exactly one shape key, plus an optional rotation.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OccluderFile {
    /// OBJ file path relative to the scene file.
    pub mesh: Option<PathBuf>,
    /// Analytic sphere.
    pub sphere: Option<SphereFile>,
    /// Box of 12 triangles.
    pub cube: Option<CubeFile>,
    /// Procedural torus.
    pub torus: Option<TorusFile>,
    /// Procedural UV sphere mesh.
    pub sphere_mesh: Option<SphereMeshFile>,
    /// Procedural lattice of thin rods.
    pub lattice: Option<LatticeFile>,
    /// Euler angles (degrees) about x, then y, then z, applied before normalisation.
    pub rotation_deg: Option<[f32; 3]>,
}

/// `occluder.sphere`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereFile {
    /// Centre (default origin).
    #[serde(default)]
    pub center: [f32; 3],
    /// Radius (default 1).
    #[serde(default = "one")]
    pub radius: f32,
}

/// `occluder.cube`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CubeFile {
    /// Edge length (default 1).
    #[serde(default = "one")]
    pub size: f32,
}

/// `occluder.torus` (axis z before rotation).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorusFile {
    /// Radius of the tube's centre circle (default 1).
    #[serde(default = "one")]
    pub major_radius: f32,
    /// Tube radius (default 0.4), smaller than `major_radius`.
    #[serde(default = "default_minor_radius")]
    pub minor_radius: f32,
    /// Segments around the axis (default 64, ≥ 3).
    #[serde(default = "default_major_segments")]
    pub major_segments: u32,
    /// Segments around the tube (default 32, ≥ 3).
    #[serde(default = "default_minor_segments")]
    pub minor_segments: u32,
}

/// `occluder.sphere_mesh`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereMeshFile {
    /// Radius (default 1).
    #[serde(default = "one")]
    pub radius: f32,
    /// Latitude bands (default 32, ≥ 2).
    #[serde(default = "default_minor_segments")]
    pub rings: u32,
    /// Longitude slices (default 64, ≥ 3).
    #[serde(default = "default_major_segments")]
    pub segments: u32,
}

/// `occluder.lattice`: the grid lines of `cells³` cubes filling the unit cube, as
/// rods (see [`procedural::lattice`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatticeFile {
    /// Cubes along each edge (default 2, ≥ 1).
    #[serde(default = "default_lattice_cells")]
    pub cells: u32,
    /// Rod radius in units of the cube's edge (default 0.04), below a quarter cell
    /// so that the holes between rods stay open.
    #[serde(default = "default_rod_radius")]
    pub rod_radius: f32,
    /// Sides of each rod's cross-section (default 8, ≥ 3).
    #[serde(default = "default_rod_sides")]
    pub sides: u32,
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

fn one() -> f32 {
    1.0
}
fn default_minor_radius() -> f32 {
    0.4
}
fn default_major_segments() -> u32 {
    64
}
fn default_minor_segments() -> u32 {
    32
}
fn default_lattice_cells() -> u32 {
    2
}
fn default_rod_radius() -> f32 {
    0.04
}
fn default_rod_sides() -> u32 {
    8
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

/// Load, validate and normalise the scene file at `path`. A path ending in `.obj`
/// is a bare mesh, placed in the default set-up by [`load_mesh_as_scene`].
pub fn load_scene_file(path: &Path) -> Result<Scene> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
    {
        return load_mesh_as_scene(path);
    }
    let bytes = mesh::read_input_file(
        path,
        crate::support::input::SCENE_FILE_LIMIT,
        "a scene file",
    )?;
    let text = mesh::decode_text(path, &bytes)?;
    let file = parse_scene_text(path, text)?;
    let mut hasher = blake3::Hasher::new();
    hasher.update(&bytes);
    let base = path.parent().unwrap_or(Path::new(""));
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut scene = build_scene(path, base, &file, &mut hasher)?;
    scene.name = name;
    scene.source = path.to_path_buf();
    scene.content_hash = hasher.finalize().to_hex().to_string();
    Ok(scene)
}

/// Build a scene from TOML text held in memory (tests, generated scenes): `name`
/// labels messages and the scene; mesh paths are relative to `base`.
pub fn scene_from_toml_str(name: &str, text: &str, base: &Path) -> Result<Scene> {
    let label = Path::new(name);
    let file = parse_scene_text(label, text)?;
    let mut hasher = blake3::Hasher::new();
    hasher.update(text.as_bytes());
    let mut scene = build_scene(label, base, &file, &mut hasher)?;
    scene.name = name.to_string();
    scene.content_hash = hasher.finalize().to_hex().to_string();
    Ok(scene)
}

/// A scene around a bare OBJ mesh: the mesh as occluder, normalised with the
/// default α, and every other table at its default (the thesis set-up).
pub fn load_mesh_as_scene(path: &Path) -> Result<Scene> {
    let file_name = path
        .file_name()
        .ok_or_else(|| Error::in_file(path, "not a file name"))?;
    let file = SceneFile {
        version: FORMAT_VERSION,
        description: None,
        occluder: OccluderFile {
            mesh: Some(PathBuf::from(file_name)),
            ..OccluderFile::default()
        },
        sampling: SamplingFile::default(),
        lights: None,
        receivers: None,
        camera: CameraFile::default(),
        albedo: AlbedoFile::default(),
    };
    let mut hasher = blake3::Hasher::new();
    let base = path.parent().unwrap_or(Path::new(""));
    let mut scene = build_scene(path, base, &file, &mut hasher).map_err(|e| match e {
        // The mesh's own message already names the file; drop the `occluder.mesh` prefix.
        Error::Input(message) => Error::Input(
            message
                .strip_prefix(&format!("{}: occluder.mesh: ", path.display()))
                .map(str::to_string)
                .unwrap_or(message),
        ),
        other => other,
    })?;
    scene.name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    scene.source = path.to_path_buf();
    scene.content_hash = hasher.finalize().to_hex().to_string();
    Ok(scene)
}

/// Parse scene TOML `text` (read from `path`, used in messages): version first,
/// then the typed record.
pub fn parse_scene_text(path: &Path, text: &str) -> Result<SceneFile> {
    #[derive(Deserialize)]
    struct VersionProbe {
        version: Option<toml::Value>,
    }
    let toml_error = |e: toml::de::Error| Error::in_file(path, e.to_string().trim_end());
    let probe: VersionProbe = toml::from_str(text).map_err(toml_error)?;
    match probe.version {
        None => {
            return Err(Error::in_file(
                path,
                format!("version: missing (add `version = {FORMAT_VERSION}` at the top)"),
            ))
        }
        Some(toml::Value::Integer(FORMAT_VERSION)) => {}
        Some(other) => {
            return Err(Error::in_file(
                path,
                format!("version: this rayvis reads scene format {FORMAT_VERSION}, got {other}"),
            ))
        }
    }
    toml::from_str(text).map_err(toml_error)
}

/// Validate `file` and build the flat scene (name, source and hash left empty).
/// Mesh paths are relative to `base`; mesh bytes are fed to `hasher`.
pub fn build_scene(
    path: &Path,
    base: &Path,
    file: &SceneFile,
    hasher: &mut blake3::Hasher,
) -> Result<Scene> {
    let field = |message: String| Error::in_file(path, message);
    let sampling = validate_sampling(&file.sampling).map_err(field)?;
    let mut geometry = build_occluder(path, base, &file.occluder, hasher)?;
    let normalisation =
        normalise::normalise(&mut geometry, sampling.alpha).map_err(|e| Error::in_file(path, e))?;
    let lights = match &file.lights {
        None => default_lights(),
        Some(lights) => lights
            .iter()
            .enumerate()
            .map(|(k, light)| validate_light(k, light))
            .collect::<std::result::Result<_, _>>()
            .map_err(field)?,
    };
    let receivers = match &file.receivers {
        None => default_receivers(),
        Some(receivers) => receivers
            .iter()
            .enumerate()
            .map(|(k, receiver)| validate_receiver(k, receiver, &geometry))
            .collect::<std::result::Result<_, _>>()
            .map_err(field)?,
    };
    let camera = Camera {
        eye: Vec3::from_array(file.camera.eye),
        target: Vec3::from_array(file.camera.target),
        up: Vec3::from_array(file.camera.up),
        fov_y_deg: file.camera.fov_y_deg,
        width: file.camera.width,
        height: file.camera.height,
    };
    camera.validate().map_err(|e| Error::in_file(path, e))?;
    let albedo = Albedo {
        occluder: check_albedo("albedo.occluder", file.albedo.occluder).map_err(field)?,
        receiver: check_albedo("albedo.receiver", file.albedo.receiver).map_err(field)?,
    };
    Ok(Scene {
        name: String::new(),
        source: PathBuf::new(),
        content_hash: String::new(),
        geometry,
        normalisation,
        lights,
        camera,
        receivers,
        albedo,
        sampling,
    })
}

fn validate_sampling(file: &SamplingFile) -> std::result::Result<SamplingParams, String> {
    if !(file.alpha >= 0.0 && file.alpha < 1.0) {
        return Err(format!(
            "sampling.alpha: must be in [0, 1), got {}",
            file.alpha
        ));
    }
    let r_min = 1.0;
    let limit = crate::scene::MAX_R_MAX;
    if !(file.r_max.is_finite() && file.r_max > r_min && file.r_max <= limit) {
        return Err(format!(
            "sampling.r_max: must be greater than r_min = {r_min} and at most {limit}, got {}",
            file.r_max
        ));
    }
    Ok(SamplingParams {
        alpha: file.alpha,
        r_min,
        r_max: file.r_max,
        radial: file.radial,
        sampler: file.sampler,
    })
}

/// Check a length is finite and > 0.
fn positive(name: &str, value: f32) -> std::result::Result<f32, String> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(format!("{name}: must be a finite number > 0, got {value}"))
    }
}

fn finite_point(name: &str, value: [f32; 3]) -> std::result::Result<Vec3, String> {
    super::validated::finite_vector(name, Vec3::from_array(value))
}

/// Build the occluder's geometry in source units (rotated, not yet normalised).
fn build_occluder(
    path: &Path,
    base: &Path,
    occluder: &OccluderFile,
    hasher: &mut blake3::Hasher,
) -> Result<Geometry> {
    let field = |message: String| Error::in_file(path, message);
    let shapes = [
        occluder.mesh.is_some(),
        occluder.sphere.is_some(),
        occluder.cube.is_some(),
        occluder.torus.is_some(),
        occluder.sphere_mesh.is_some(),
        occluder.lattice.is_some(),
    ];
    let given = shapes.iter().filter(|&&s| s).count();
    if given != 1 {
        return Err(field(format!(
            "occluder: give exactly one of `mesh`, `sphere`, `cube`, `torus`, `sphere_mesh`, `lattice` (got {given})"
        )));
    }
    let mut geometry = if let Some(mesh_path) = &occluder.mesh {
        let resolved = base.join(mesh_path);
        let (mesh, bytes) = mesh::load_obj(&resolved)
            .map_err(|e| Error::input(format!("{}: occluder.mesh: {e}", path.display())))?;
        hasher.update(&bytes);
        mesh.into_geometry()
    } else if let Some(sphere) = &occluder.sphere {
        Geometry {
            spheres: vec![Sphere {
                center: finite_point("occluder.sphere.center", sphere.center).map_err(field)?,
                radius: positive("occluder.sphere.radius", sphere.radius).map_err(field)?,
            }],
            ..Geometry::default()
        }
    } else if let Some(cube) = &occluder.cube {
        procedural::cube(positive("occluder.cube.size", cube.size).map_err(field)?)
    } else if let Some(torus) = &occluder.torus {
        let major = positive("occluder.torus.major_radius", torus.major_radius).map_err(field)?;
        let minor = positive("occluder.torus.minor_radius", torus.minor_radius).map_err(field)?;
        if minor >= major {
            return Err(field(format!(
                "occluder.torus.minor_radius: must be smaller than major_radius = {major} (a torus with a hole), got {minor}"
            )));
        }
        check_segments("occluder.torus.major_segments", torus.major_segments, 3).map_err(field)?;
        check_segments("occluder.torus.minor_segments", torus.minor_segments, 3).map_err(field)?;
        let triangles = 2 * torus.major_segments as u64 * torus.minor_segments as u64;
        check_triangle_budget("occluder.torus", triangles).map_err(field)?;
        procedural::torus(major, minor, torus.major_segments, torus.minor_segments)
    } else if let Some(sphere) = &occluder.sphere_mesh {
        let radius = positive("occluder.sphere_mesh.radius", sphere.radius).map_err(field)?;
        check_segments("occluder.sphere_mesh.rings", sphere.rings, 2).map_err(field)?;
        check_segments("occluder.sphere_mesh.segments", sphere.segments, 3).map_err(field)?;
        let triangles = 2 * sphere.segments as u64 * (sphere.rings as u64 - 1);
        check_triangle_budget("occluder.sphere_mesh", triangles).map_err(field)?;
        procedural::uv_sphere(radius, sphere.rings, sphere.segments)
    } else if let Some(lattice) = &occluder.lattice {
        build_lattice(lattice).map_err(field)?
    } else {
        unreachable!("exactly one shape was checked above")
    };
    if let Some(degrees) = occluder.rotation_deg {
        if !degrees.iter().all(|d| d.is_finite()) {
            return Err(field(format!(
                "occluder.rotation_deg: angles must be finite, got {degrees:?}"
            )));
        }
        procedural::rotate(&mut geometry, procedural::rotation_from_degrees(degrees));
    }
    Ok(geometry)
}

/// Check `occluder.lattice` and generate it.
fn build_lattice(lattice: &LatticeFile) -> std::result::Result<Geometry, String> {
    check_segments("occluder.lattice.cells", lattice.cells, 1)?;
    check_segments("occluder.lattice.sides", lattice.sides, 3)?;
    let radius = positive("occluder.lattice.rod_radius", lattice.rod_radius)?;
    let quarter_cell = 0.25 / lattice.cells as f32;
    if radius >= quarter_cell {
        return Err(format!(
            "occluder.lattice.rod_radius: must be below a quarter cell (1 / (4 · cells) = {quarter_cell}) so the lattice keeps its holes, got {radius}"
        ));
    }
    let rods = 3 * (lattice.cells as u64 + 1).pow(2);
    check_triangle_budget("occluder.lattice", rods * (4 * lattice.sides as u64 - 4))?;
    Ok(procedural::lattice(lattice.cells, radius, lattice.sides))
}

fn check_segments(name: &str, value: u32, least: u32) -> std::result::Result<(), String> {
    if value < least {
        Err(format!("{name}: must be at least {least}, got {value}"))
    } else {
        Ok(())
    }
}

fn check_triangle_budget(name: &str, triangles: u64) -> std::result::Result<(), String> {
    if triangles > MAX_PROCEDURAL_TRIANGLES {
        Err(format!(
            "{name}: {triangles} triangles exceed the limit of {MAX_PROCEDURAL_TRIANGLES}"
        ))
    } else {
        Ok(())
    }
}

fn check_rgb(name: &str, value: Rgb) -> std::result::Result<Vec3, String> {
    super::validated::nonnegative_rgb(name, value.0)
}

fn check_albedo(name: &str, value: Rgb) -> std::result::Result<Vec3, String> {
    super::validated::albedo(name, value.0)
}

fn validate_light(k: usize, light: &LightFile) -> std::result::Result<Light, String> {
    let name = format!("lights[{k}]");
    let position = finite_point(&format!("{name}.position"), light.position)?;
    let radius = light.radius;
    if !(radius.is_finite() && radius >= 0.0) {
        return Err(format!("{name}.radius: must be ≥ 0, got {radius}"));
    }
    if light.intensity.is_some() && light.radiance.is_some() {
        return Err(format!("{name}: give `intensity` or `radiance`, not both"));
    }
    if radius == 0.0 {
        if light.radiance.is_some() {
            return Err(format!(
                "{name}.radiance: a point light (radius = 0) takes `intensity`, not `radiance`"
            ));
        }
        let intensity = match light.intensity {
            Some(i) => check_rgb(&format!("{name}.intensity"), i)?,
            None => Vec3::splat(DEFAULT_LIGHT_INTENSITY),
        };
        return Ok(Light::Point {
            position,
            intensity,
        });
    }
    let radiance = match (light.radiance, light.intensity) {
        (Some(l), _) => check_rgb(&format!("{name}.radiance"), l)?,
        (None, Some(i)) => super::sphere_radiance_for_intensity(
            check_rgb(&format!("{name}.intensity"), i)?,
            radius,
        ),
        (None, None) => {
            super::sphere_radiance_for_intensity(Vec3::splat(DEFAULT_LIGHT_INTENSITY), radius)
        }
    };
    Ok(Light::Sphere {
        center: position,
        radius,
        radiance,
    })
}

/// Check one receiver; `geometry` is the normalised occluder (for `touch_object`).
fn validate_receiver(
    k: usize,
    receiver: &ReceiverFile,
    geometry: &Geometry,
) -> std::result::Result<Receiver, String> {
    let name = format!("receivers[{k}]");
    let normal = finite_point(&format!("{name}.normal"), receiver.normal)?;
    let normal = super::validated::nonzero_vector(&format!("{name}.normal"), normal)?;
    let point = match (receiver.point, receiver.touch_object) {
        (Some(point), false) => finite_point(&format!("{name}.point"), point)?,
        (None, true) => normalise::touching_plane_point(geometry, normal),
        (Some(_), true) => {
            return Err(format!(
                "{name}: give `point` or `touch_object = true`, not both"
            ))
        }
        (None, false) => {
            return Err(format!(
                "{name}.point: missing (or set `touch_object = true`)"
            ))
        }
    };
    match receiver.kind {
        ReceiverKind::Plane => Ok(Receiver::Plane {
            point,
            normal: normal.normalize(),
        }),
    }
}
