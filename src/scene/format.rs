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
//! # zoo = { kind = "tree", seed = 7 }  a procedural shape of the zoo (scene::zoo):
//! #   kind: tree, star, lattice, knot, shell, plate or blob; seed: an integer ≥ 0,
//! #   the shape a function of kind and seed alone; seeds ≥ 1000 are the held-out
//! #   test half (scenes/zoo/README.md): nothing is tuned on them
//! rotation_deg = [0, 45, 0]       # optional, about x then y then z, before normalisation
//! subdivisions = 3                # optional: each triangle split into a grid of 4ⁿ
//!                                 # (edges cut in 2ⁿ parts: same surface, 4ⁿ× the triangles)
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
//!
//! The records are [`super::records`]'s and [`super::occluder`]'s; this file
//! loads, checks and builds.

use super::occluder::{build_occluder, OccluderFile, OccluderShape};
use super::records::{
    default_lights, default_receivers, AlbedoFile, CameraFile, LightFile, ReceiverFile,
    ReceiverKind, Rgb, SamplingFile, SceneFile, DEFAULT_LIGHT_INTENSITY,
};
use crate::scene::{
    mesh, normalise, Albedo, Camera, Geometry, Light, Receiver, SamplingParams, Scene,
};
use crate::{Error, Result};
use glam::Vec3;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The only format version this build reads.
pub const FORMAT_VERSION: i64 = 1;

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
            shape: OccluderShape::Mesh(PathBuf::from(file_name)),
            rotation_deg: None,
            subdivisions: None,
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

fn finite_point(name: &str, value: [f32; 3]) -> std::result::Result<Vec3, String> {
    super::validated::finite_vector(name, Vec3::from_array(value))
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
