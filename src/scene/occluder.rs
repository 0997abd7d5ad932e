//! The `[occluder]` table: exactly one shape (an OBJ mesh, an analytic sphere, a
//! cube, a torus, a UV sphere mesh, a lattice of rods, a shape of the zoo) and an
//! optional rotation,
//! and how each shape is checked and built into geometry in source units (rotated,
//! not yet normalised). Every error names its field (`occluder.torus.minor_radius`).
//!
//! The shape is an enum ([`OccluderShape`]), read key by key: a table with no
//! shape key or more than one is a parse error naming the keys it may hold (and
//! toml's line), an unknown key one naming that key.

use crate::scene::zoo::{self, ZooKind};
use crate::scene::{mesh, procedural, Geometry, Sphere};
use crate::{Error, Result};
use glam::Vec3;
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Most triangles a procedural occluder may have (guards memory).
pub const MAX_PROCEDURAL_TRIANGLES: u64 = 50_000_000;

/// `[occluder]`: exactly one shape, plus an optional rotation.
#[derive(Debug)]
pub struct OccluderFile {
    /// The shape: the one shape key the table gives.
    pub shape: OccluderShape,
    /// Euler angles (degrees) about x, then y, then z, applied before normalisation.
    pub rotation_deg: Option<[f32; 3]>,
    /// Split each triangle into a grid of 4ⁿ coplanar ones, each edge cut into
    /// 2ⁿ parts (the same surface, so the same visibility, with 4ⁿ times the
    /// triangles; see [`procedural::subdivided_flat`]).
    pub subdivisions: Option<u32>,
}

/// The occluder's shapes (closed set), each under its own key of `[occluder]`.
#[derive(Debug)]
pub enum OccluderShape {
    /// `mesh`: an OBJ file path relative to the scene file.
    Mesh(PathBuf),
    /// `sphere`: an analytic sphere.
    Sphere(SphereFile),
    /// `cube`: a box of 12 triangles.
    Cube(CubeFile),
    /// `torus`: a procedural torus.
    Torus(TorusFile),
    /// `sphere_mesh`: a procedural UV sphere mesh.
    SphereMesh(SphereMeshFile),
    /// `lattice`: a procedural lattice of thin rods.
    Lattice(LatticeFile),
    /// `zoo`: a shape of the procedural zoo, from its kind and seed.
    Zoo(ZooFile),
}

/// The keys `[occluder]` may hold: one per shape, `rotation_deg` and
/// `subdivisions`. Any other key is an error naming it and the keys allowed.
#[derive(Debug, Deserialize)]
#[serde(field_identifier, rename_all = "snake_case")]
enum OccluderKey {
    Mesh,
    Sphere,
    Cube,
    Torus,
    SphereMesh,
    Lattice,
    Zoo,
    RotationDeg,
    Subdivisions,
}

/// The shape keys, as the errors list them.
const SHAPE_KEYS: &str = "`mesh`, `sphere`, `cube`, `torus`, `sphere_mesh`, `lattice`, `zoo`";

impl<'de> Deserialize<'de> for OccluderFile {
    /// The table key by key, each shape's value deserialised as its own record
    /// (so that toml names the line of a bad value); then exactly one shape.
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        struct OccluderVisitor;
        impl<'de> Visitor<'de> for OccluderVisitor {
            type Value = OccluderFile;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(
                    f,
                    "a table with one of {SHAPE_KEYS}, and optionally `rotation_deg` and `subdivisions`"
                )
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                mut map: A,
            ) -> std::result::Result<OccluderFile, A::Error> {
                let mut shapes = Vec::new();
                let (mut rotation_deg, mut subdivisions) = (None, None);
                while let Some(key) = map.next_key::<OccluderKey>()? {
                    shapes.push(match key {
                        OccluderKey::Mesh => OccluderShape::Mesh(map.next_value()?),
                        OccluderKey::Sphere => OccluderShape::Sphere(map.next_value()?),
                        OccluderKey::Cube => OccluderShape::Cube(map.next_value()?),
                        OccluderKey::Torus => OccluderShape::Torus(map.next_value()?),
                        OccluderKey::SphereMesh => OccluderShape::SphereMesh(map.next_value()?),
                        OccluderKey::Lattice => OccluderShape::Lattice(map.next_value()?),
                        OccluderKey::Zoo => OccluderShape::Zoo(map.next_value()?),
                        OccluderKey::RotationDeg => {
                            rotation_deg = Some(map.next_value()?);
                            continue;
                        }
                        OccluderKey::Subdivisions => {
                            subdivisions = Some(map.next_value()?);
                            continue;
                        }
                    });
                }
                match <[OccluderShape; 1]>::try_from(shapes) {
                    Ok([shape]) => Ok(OccluderFile {
                        shape,
                        rotation_deg,
                        subdivisions,
                    }),
                    Err(shapes) => Err(de::Error::custom(format!(
                        "occluder: give exactly one of {SHAPE_KEYS} (got {})",
                        shapes.len()
                    ))),
                }
            }
        }
        deserializer.deserialize_map(OccluderVisitor)
    }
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

/// `occluder.zoo`: the shape of `kind` and `seed` (see [`zoo`]); seeds from
/// [`zoo::HELD_OUT_SEEDS_FROM`] on are the held-out test half.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZooFile {
    /// The kind's name: one of [`ZooKind::names`].
    pub kind: String,
    /// The seed (an integer ≥ 0): the shape is a function of kind and seed alone.
    pub seed: u64,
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

/// Build the occluder's geometry in source units (rotated, not yet normalised).
pub(super) fn build_occluder(
    path: &Path,
    base: &Path,
    occluder: &OccluderFile,
    hasher: &mut blake3::Hasher,
) -> Result<Geometry> {
    let field = |message: String| Error::in_file(path, message);
    let mut geometry = match &occluder.shape {
        OccluderShape::Mesh(mesh_path) => {
            let resolved = base.join(mesh_path);
            let (mesh, bytes) = mesh::load_obj(&resolved)
                .map_err(|e| Error::input(format!("{}: occluder.mesh: {e}", path.display())))?;
            hasher.update(&bytes);
            mesh.into_geometry()
        }
        OccluderShape::Sphere(sphere) => Geometry {
            spheres: vec![Sphere {
                center: super::validated::finite_vector(
                    "occluder.sphere.center",
                    Vec3::from_array(sphere.center),
                )
                .map_err(field)?,
                radius: positive("occluder.sphere.radius", sphere.radius).map_err(field)?,
            }],
            ..Geometry::default()
        },
        OccluderShape::Cube(cube) => {
            procedural::cube(positive("occluder.cube.size", cube.size).map_err(field)?)
        }
        OccluderShape::Torus(torus) => build_torus(torus).map_err(field)?,
        OccluderShape::SphereMesh(sphere) => build_sphere_mesh(sphere).map_err(field)?,
        OccluderShape::Lattice(lattice) => build_lattice(lattice).map_err(field)?,
        OccluderShape::Zoo(shape) => build_zoo(shape).map_err(field)?,
    };
    if let Some(levels) = occluder.subdivisions {
        let triangles = geometry.triangle_count() as u64;
        // 4ⁿ per triangle; past 2³¹ edge points per edge the indices overflow.
        let factor = 4u64.checked_pow(levels.min(31)).unwrap_or(u64::MAX);
        check_triangle_budget("occluder.subdivisions", triangles.saturating_mul(factor))
            .map_err(field)?;
        geometry = procedural::subdivided_flat(geometry, levels);
    }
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

/// Check `occluder.torus` and generate it.
fn build_torus(torus: &TorusFile) -> std::result::Result<Geometry, String> {
    let major = positive("occluder.torus.major_radius", torus.major_radius)?;
    let minor = positive("occluder.torus.minor_radius", torus.minor_radius)?;
    if minor >= major {
        return Err(format!(
            "occluder.torus.minor_radius: must be smaller than major_radius = {major} (a torus with a hole), got {minor}"
        ));
    }
    check_segments("occluder.torus.major_segments", torus.major_segments, 3)?;
    check_segments("occluder.torus.minor_segments", torus.minor_segments, 3)?;
    let triangles = 2 * torus.major_segments as u64 * torus.minor_segments as u64;
    check_triangle_budget("occluder.torus", triangles)?;
    Ok(procedural::torus(
        major,
        minor,
        torus.major_segments,
        torus.minor_segments,
    ))
}

/// Check `occluder.sphere_mesh` and generate it.
fn build_sphere_mesh(sphere: &SphereMeshFile) -> std::result::Result<Geometry, String> {
    let radius = positive("occluder.sphere_mesh.radius", sphere.radius)?;
    check_segments("occluder.sphere_mesh.rings", sphere.rings, 2)?;
    check_segments("occluder.sphere_mesh.segments", sphere.segments, 3)?;
    let triangles = 2 * sphere.segments as u64 * (sphere.rings as u64 - 1);
    check_triangle_budget("occluder.sphere_mesh", triangles)?;
    Ok(procedural::uv_sphere(radius, sphere.rings, sphere.segments))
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

/// Check `occluder.zoo`'s kind and generate the shape (its triangle count is
/// checked after generation: every kind stays far below the budget).
fn build_zoo(shape: &ZooFile) -> std::result::Result<Geometry, String> {
    let kind = ZooKind::from_name(&shape.kind).ok_or_else(|| {
        format!(
            "occluder.zoo.kind: unknown kind {:?}; the kinds are {}",
            shape.kind,
            ZooKind::names()
        )
    })?;
    let geometry = zoo::generate(kind, shape.seed);
    check_triangle_budget("occluder.zoo", geometry.triangle_count() as u64)?;
    Ok(geometry)
}

/// Check a length is finite and > 0.
fn positive(name: &str, value: f32) -> std::result::Result<f32, String> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(format!("{name}: must be a finite number > 0, got {value}"))
    }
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
