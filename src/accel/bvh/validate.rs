//! Geometry checks run before any back end builds (obvhs panics on infinite
//! vertices, Embree silently misbehaves on NaN): every failure is
//! [`crate::Error::Input`] naming the primitive or vertex.

use crate::geometry::Ray;
use crate::scene::Geometry;
use crate::{Error, Result};

/// Largest coordinate magnitude accepted: beyond it, products in the traversal
/// and in the triangle test overflow f32.
pub const MAX_COORDINATE: f32 = 1e18;

/// True when `ray` is valid ([`Ray::is_valid`]) and no origin or direction
/// component exceeds [`MAX_COORDINATE`] in magnitude. Embree asserts (aborts) on
/// components beyond 1.844e18, so Embree and the BVH answer any other ray "no hit".
#[inline]
pub fn is_traceable(ray: &Ray) -> bool {
    // Without branches (`&`, `|`): `|x| ≤ MAX_COORDINATE` is false for NaN and
    // ±∞, so it checks finiteness too; `!=` counts −0.0 as zero, as `Vec3`'s does.
    let within = |v: f32| v.abs() <= MAX_COORDINATE;
    let (o, d) = (ray.origin, ray.direction);
    (within(o.x) & within(o.y) & within(o.z))
        & (within(d.x) & within(d.y) & within(d.z))
        & ((d.x != 0.0) | (d.y != 0.0) | (d.z != 0.0))
        & (ray.t_max >= 0.0)
}

/// Check that `geometry` has at least one primitive, finite vertices of magnitude
/// at most [`MAX_COORDINATE`], indices in range, and spheres with a finite centre and
/// a finite radius > 0. Degenerate (zero-area) triangles are allowed: every back end
/// reports no hit on them.
pub fn validate_geometry(geometry: &Geometry) -> Result<()> {
    if geometry.primitive_count() == 0 {
        return Err(Error::input(
            "the occluder has no geometry: no triangles and no spheres",
        ));
    }
    for (index, position) in geometry.positions.iter().enumerate() {
        if !position.is_finite() || position.abs().max_element() > MAX_COORDINATE {
            return Err(Error::input(format!(
                "vertex {index} has a non-finite or huge coordinate: {position}"
            )));
        }
    }
    let vertex_count = geometry.positions.len();
    for (index, triangle) in geometry.triangles.iter().enumerate() {
        if let Some(&bad) = triangle.iter().find(|&&v| v as usize >= vertex_count) {
            return Err(Error::input(format!(
                "triangle {index} refers to vertex {bad}, but there are only {vertex_count} vertices"
            )));
        }
    }
    for (index, sphere) in geometry.spheres.iter().enumerate() {
        let finite = sphere.center.is_finite()
            && sphere.center.abs().max_element() <= MAX_COORDINATE
            && sphere.radius.is_finite()
            && sphere.radius <= MAX_COORDINATE;
        if !finite || sphere.radius.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(Error::input(format!(
                "sphere {index}: centre {} and radius {} must be finite with radius > 0",
                sphere.center, sphere.radius
            )));
        }
    }
    Ok(())
}
