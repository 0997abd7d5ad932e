//! Occluder normalisation (thesis Algorithm 1, lines 1–5; Table 4.1).
//!
//! Contract: after [`normalise`] the occluder's axis-aligned bounding box is
//! centred at the origin and uniformly scaled so that
//! `(1 + α) · half_diagonal = r_min = 1`; every point of the occluder then lies
//! inside the sphere of radius `1 / (1 + α)` and so strictly inside `r_min`.
//!
//! The rule is applied to every occluder alike, through its bounding box. An
//! analytic sphere's box is a cube of half-diagonal `√3 · radius`, so a sphere ends
//! up with radius `1 / ((1 + α) √3) ≈ 0.502` for α = 0.15, not `1 / (1 + α)`: its
//! bounding sphere (radius 1) is looser than it needs to be, exactly as for the
//! cube that has the same box. (The thesis may have sized its sphere otherwise.)
//!
//! Arithmetic is in f64 and rounded once to f32 per coordinate.

use crate::scene::{Bounds, Geometry, Normalisation};
use crate::{Error, Result};
use glam::{DVec3, Vec3};

/// Centre and scale `geometry` in place for expansion factor `alpha` ∈ [0, 1).
/// Errors (input) when the geometry is empty, not finite, or a single point.
pub fn normalise(geometry: &mut Geometry, alpha: f32) -> Result<Normalisation> {
    if !(0.0..1.0).contains(&alpha) {
        return Err(Error::input(format!(
            "sampling.alpha: must be in [0, 1), got {alpha}"
        )));
    }
    let source_bounds = geometry.bounds();
    if source_bounds.is_empty() {
        return Err(Error::input("occluder: has no geometry to normalise"));
    }
    if !(source_bounds.min.is_finite() && source_bounds.max.is_finite()) {
        return Err(Error::input("occluder: coordinates are not finite"));
    }
    let (min, max) = (source_bounds.min.as_dvec3(), source_bounds.max.as_dvec3());
    let center = 0.5 * (min + max);
    let half_diagonal = 0.5 * (max - min).length();
    if half_diagonal <= 0.0 {
        return Err(Error::input(
            "occluder: all its points coincide (zero-size bounding box)",
        ));
    }
    // Algorithm 1, lines 1–5: r_min = (1 + α)·half_diagonal, rescaled to 1.
    let scale = 1.0 / ((1.0 + alpha as f64) * half_diagonal);
    let transform = |p: DVec3| (p - center) * scale;
    for p in &mut geometry.positions {
        *p = transform(p.as_dvec3()).as_vec3();
    }
    for sphere in &mut geometry.spheres {
        sphere.center = transform(sphere.center.as_dvec3()).as_vec3();
        sphere.radius = (sphere.radius as f64 * scale) as f32;
    }
    Ok(Normalisation {
        alpha,
        r_min: 1.0,
        scale: scale as f32,
        translation: (-center * scale).as_vec3(),
        source_bounds,
    })
}

/// The bounds `source` takes under `normalisation` (for reports).
pub fn normalised_bounds(source: Bounds, normalisation: &Normalisation) -> Bounds {
    Bounds {
        min: source.min * normalisation.scale + normalisation.translation,
        max: source.max * normalisation.scale + normalisation.translation,
    }
}

/// The point where a plane of unit `normal` touches `geometry` from the side
/// `normal` points to: the foot, on the line through the origin along `normal`,
/// of the plane through the occluder's lowest point along `normal` (its vertices
/// and sphere surfaces), so that the object rests on the plane.
pub fn touching_plane_point(geometry: &Geometry, normal: Vec3) -> Vec3 {
    let n = normal.normalize().as_dvec3();
    // The support function in direction −n: min over vertices of v·n, and over
    // spheres of c·n − r.
    let vertices = geometry.positions.iter().map(|p| p.as_dvec3().dot(n));
    let spheres = geometry
        .spheres
        .iter()
        .map(|s| s.center.as_dvec3().dot(n) - s.radius as f64);
    let lowest = vertices.chain(spheres).fold(f64::INFINITY, f64::min);
    (n * lowest).as_vec3()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{procedural, Sphere};
    use glam::Vec3;

    #[test]
    fn box_is_centred_and_expanded_half_diagonal_is_one() {
        // A box from (1, 2, 3) to (4, 8, 5): half-diagonal √(9 + 36 + 4)/2 = 3.5.
        let mut geometry = procedural::cube(1.0);
        for p in &mut geometry.positions {
            *p = Vec3::new(2.5, 5.0, 4.0) + *p * Vec3::new(3.0, 6.0, 2.0);
        }
        let alpha = 0.15;
        let normalisation = normalise(&mut geometry, alpha).unwrap();
        let bounds = geometry.bounds();
        assert!(bounds.center().length() < 1e-6);
        assert!(((1.0 + alpha) * bounds.half_diagonal() - 1.0).abs() < 1e-6);
        assert!((normalisation.scale as f64 - 1.0 / (1.15 * 3.5)).abs() < 1e-7);
        // The corner (4, 8, 5) lands at (1.5, 3, 1) · scale.
        let corner = Vec3::new(1.5, 3.0, 1.0) * normalisation.scale;
        assert!((bounds.max - corner).length() < 1e-6);
    }

    #[test]
    fn analytic_unit_sphere_gets_radius_one_over_alpha_root_three() {
        let mut geometry = Geometry {
            spheres: vec![Sphere {
                center: Vec3::new(5.0, 0.0, 0.0),
                radius: 1.0,
            }],
            ..Geometry::default()
        };
        normalise(&mut geometry, 0.15).unwrap();
        let sphere = geometry.spheres[0];
        assert!(sphere.center.length() < 1e-6);
        assert!((sphere.radius as f64 - 1.0 / (1.15 * 3f64.sqrt())).abs() < 1e-7);
    }

    #[test]
    fn a_single_point_or_nothing_is_refused() {
        let mut point = Geometry {
            positions: vec![Vec3::ONE; 3],
            triangles: vec![[0, 1, 2]],
            spheres: Vec::new(),
        };
        assert!(normalise(&mut point, 0.15).is_err());
        assert!(normalise(&mut Geometry::default(), 0.15).is_err());
        assert!(normalise(&mut procedural::cube(1.0), 1.0).is_err());
    }
}
