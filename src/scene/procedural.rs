//! Procedural occluders generated from scene parameters (a box of 12 triangles, a
//! tessellated torus, a UV sphere, a lattice of thin rods) and the closed meshes
//! that tests, benchmarks and cross-checks build in code (an icosphere, a tilted
//! torus, a scaled copy), plus the rotation applied to any occluder.
//!
//! Conventions: every mesh is closed and watertight (neighbouring triangles share
//! vertex indices, so a watertight triangle test never leaks between them) and
//! wound counter-clockwise seen from outside (the geometric normal
//! `(b − a) × (c − a)` points outward). The lattice is a union of closed rods that
//! pass through each other at the joints (each rod closed on its own; occlusion
//! needs nothing more). The torus's axis is z; the UV sphere's poles are on z.
//! Sizes are in source units: normalisation rescales them anyway.

use crate::scene::Geometry;
use glam::{DVec3, Mat3, Vec3};
use rustc_hash::FxHashMap;
use std::collections::HashMap;

/// An axis-aligned box centred at the origin with edge length `size`: 8 vertices,
/// 12 triangles, two per face.
pub fn cube(size: f32) -> Geometry {
    let h = 0.5 * size;
    // Vertex k has coordinates (±h, ±h, ±h) with bit 0 → x, bit 1 → y, bit 2 → z.
    let positions: Vec<Vec3> = (0..8u32)
        .map(|k| {
            let sign = |bit: u32| if k & (1 << bit) != 0 { h } else { -h };
            Vec3::new(sign(0), sign(1), sign(2))
        })
        .collect();
    // Each face as a counter-clockwise quad seen from outside.
    let faces: [[u32; 4]; 6] = [
        [0, 2, 3, 1], // z = −h
        [4, 5, 7, 6], // z = +h
        [0, 1, 5, 4], // y = −h
        [2, 6, 7, 3], // y = +h
        [0, 4, 6, 2], // x = −h
        [1, 3, 7, 5], // x = +h
    ];
    let triangles = faces
        .iter()
        .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
        .collect();
    Geometry {
        positions,
        triangles,
        spheres: Vec::new(),
    }
}

/// A torus about the z axis: tube centre circle of radius `major_radius`, tube
/// radius `minor_radius`; `major_segments × minor_segments` quads, each two
/// triangles (`2 · major_segments · minor_segments` triangles).
pub fn torus(
    major_radius: f32,
    minor_radius: f32,
    major_segments: u32,
    minor_segments: u32,
) -> Geometry {
    let (m, n) = (major_segments as usize, minor_segments as usize);
    let (major, minor) = (major_radius as f64, minor_radius as f64);
    let mut positions = Vec::with_capacity(m * n);
    for i in 0..m {
        let u = std::f64::consts::TAU * i as f64 / m as f64;
        for j in 0..n {
            let v = std::f64::consts::TAU * j as f64 / n as f64;
            // p(u, v) = ((R + r cos v) cos u, (R + r cos v) sin u, r sin v).
            let ring = major + minor * v.cos();
            positions.push(DVec3::new(ring * u.cos(), ring * u.sin(), minor * v.sin()).as_vec3());
        }
    }
    let index = |i: usize, j: usize| ((i % m) * n + (j % n)) as u32;
    let mut triangles = Vec::with_capacity(2 * m * n);
    for i in 0..m {
        for j in 0..n {
            // ∂p/∂u × ∂p/∂v points outward, so (00, 10, 11) and (00, 11, 01).
            let (p00, p10, p11, p01) = (
                index(i, j),
                index(i + 1, j),
                index(i + 1, j + 1),
                index(i, j + 1),
            );
            triangles.push([p00, p10, p11]);
            triangles.push([p00, p11, p01]);
        }
    }
    Geometry {
        positions,
        triangles,
        spheres: Vec::new(),
    }
}

/// [`torus`] rotated by `tilt_deg` about y (the thesis's torus is tilted 45°).
pub fn torus_tilted_about_y(
    major_radius: f32,
    minor_radius: f32,
    major_segments: u32,
    minor_segments: u32,
    tilt_deg: f32,
) -> Geometry {
    let mut geometry = torus(major_radius, minor_radius, major_segments, minor_segments);
    rotate(&mut geometry, Mat3::from_rotation_y(tilt_deg.to_radians()));
    geometry
}

/// An icosphere of `radius` after `subdivisions` loop subdivisions of the
/// icosahedron (20·4ⁿ triangles), vertices projected onto the sphere.
pub fn icosphere(radius: f32, subdivisions: u32) -> Geometry {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut positions: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    subdivide_by_midpoints(&mut positions, &mut triangles, subdivisions, |a, b| {
        (a + b).normalize()
    });
    for p in &mut positions {
        *p *= radius;
    }
    Geometry {
        positions,
        triangles,
        spheres: Vec::new(),
    }
}

/// Split every triangle into four by points on its edges, `levels` times:
/// the point of edge `(a, b)` is `point(pₐ, p_b)` with the lower index first,
/// made once per edge and shared by both triangles on it (so a closed mesh stays
/// closed). Corners keep their order: `[a, b, c]` becomes `[a, ab, ca]`,
/// `[b, bc, ab]`, `[c, ca, bc]`, `[ab, bc, ca]`.
pub fn subdivide_by_midpoints(
    positions: &mut Vec<Vec3>,
    triangles: &mut Vec<[u32; 3]>,
    levels: u32,
    point: impl Fn(Vec3, Vec3) -> Vec3,
) {
    for _ in 0..levels {
        // About 3/2 edges per triangle in a closed mesh.
        let mut midpoints: HashMap<(u32, u32), u32> = HashMap::new();
        positions.reserve(triangles.len() * 3 / 2);
        let mut midpoint = |a: u32, b: u32, positions: &mut Vec<Vec3>| {
            let key = (a.min(b), a.max(b));
            *midpoints.entry(key).or_insert_with(|| {
                let p = point(positions[key.0 as usize], positions[key.1 as usize]);
                positions.push(p);
                positions.len() as u32 - 1
            })
        };
        let mut next = Vec::with_capacity(triangles.len() * 4);
        for &[a, b, c] in triangles.iter() {
            let ab = midpoint(a, b, positions);
            let bc = midpoint(b, c, positions);
            let ca = midpoint(c, a, positions);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        *triangles = next;
    }
}

/// `geometry` with each triangle split into a grid of `4^levels` coplanar
/// triangles, each edge cut into `n = 2^levels` equal parts: the same surface
/// (up to the rounding of the new vertices), so the same visibility, with more
/// triangles to trace. The points of an edge are made once, from its
/// lower-indexed end, and shared by both triangles on it, so a closed mesh
/// stays closed; corners keep their winding. Spheres are kept as they are.
pub fn subdivided_flat(geometry: Geometry, levels: u32) -> Geometry {
    let n = 1u32 << levels;
    if n == 1 {
        return geometry;
    }
    let Geometry {
        mut positions,
        triangles,
        spheres,
    } = geometry;
    // Each distinct edge gets the n − 1 points inside it, from its lower index.
    let mut edges: FxHashMap<(u32, u32), u32> =
        FxHashMap::with_capacity_and_hasher(triangles.len() * 3 / 2, Default::default());
    let step = 1.0 / n as f32;
    for &[a, b, c] in &triangles {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            let key = (u.min(v), u.max(v));
            edges.entry(key).or_insert_with(|| {
                let first = positions.len() as u32;
                let (low, high) = (positions[key.0 as usize], positions[key.1 as usize]);
                for k in 1..n {
                    positions.push(low + (high - low) * (k as f32 * step));
                }
                first
            });
        }
    }
    let mut fine = Vec::with_capacity(triangles.len() * (n * n) as usize);
    let mut grid = Vec::new();
    for &[a, b, c] in &triangles {
        // Grid point (i, j), i + j ≤ n: a·(n − i − j)/n + b·i/n + c·j/n.
        let edge_point = |u: u32, v: u32, t: u32| -> u32 {
            // Point t of n along u → v, counted from the edge's lower end.
            let first = edges[&(u.min(v), u.max(v))];
            let from_low = if u < v { t } else { n - t };
            first + from_low - 1
        };
        grid.clear();
        let (pa, pb, pc) = (
            positions[a as usize],
            positions[b as usize],
            positions[c as usize],
        );
        for j in 0..=n {
            for i in 0..=n - j {
                let index = match (i, j) {
                    (0, 0) => a,
                    (i, 0) if i == n => b,
                    (0, j) if j == n => c,
                    (i, 0) => edge_point(a, b, i),
                    (0, j) => edge_point(a, c, j),
                    (i, j) if i + j == n => edge_point(b, c, j),
                    (i, j) => {
                        let (wb, wc) = (i as f32 * step, j as f32 * step);
                        positions.push(pa * (1.0 - wb - wc) + pb * wb + pc * wc);
                        positions.len() as u32 - 1
                    }
                };
                grid.push(index);
            }
        }
        // Row j holds n + 1 − j points and starts after the rows below it.
        let at = |i: u32, j: u32| grid[(j * (n + 1) - j * (j.saturating_sub(1)) / 2 + i) as usize];
        for j in 0..n {
            for i in 0..n - j {
                fine.push([at(i, j), at(i + 1, j), at(i, j + 1)]);
                if i + j + 1 < n {
                    fine.push([at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
                }
            }
        }
    }
    Geometry {
        positions,
        triangles: fine,
        spheres,
    }
}

/// A UV sphere of radius `radius` centred at the origin: `rings` latitude bands
/// (≥ 2) and `segments` longitude slices (≥ 3), one vertex per pole;
/// `2 · segments · (rings − 1)` triangles.
pub fn uv_sphere(radius: f32, rings: u32, segments: u32) -> Geometry {
    let (rings, segments) = (rings.max(2) as usize, segments.max(3) as usize);
    let r = radius as f64;
    let mut positions = vec![Vec3::new(0.0, 0.0, radius)];
    for ring in 1..rings {
        let theta = std::f64::consts::PI * ring as f64 / rings as f64;
        for s in 0..segments {
            let phi = std::f64::consts::TAU * s as f64 / segments as f64;
            positions.push(
                (r * DVec3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                ))
                .as_vec3(),
            );
        }
    }
    positions.push(Vec3::new(0.0, 0.0, -radius));
    let south = (positions.len() - 1) as u32;
    let at = |ring: usize, s: usize| (1 + (ring - 1) * segments + s % segments) as u32;
    let mut triangles = Vec::with_capacity(2 * segments * (rings - 1));
    for s in 0..segments {
        // North cap: pole, then the first ring going east (outward normal +z side).
        triangles.push([0, at(1, s), at(1, s + 1)]);
        for ring in 1..rings - 1 {
            let (a, b, c, d) = (
                at(ring, s),
                at(ring + 1, s),
                at(ring + 1, s + 1),
                at(ring, s + 1),
            );
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
        triangles.push([at(rings - 1, s), south, at(rings - 1, s + 1)]);
    }
    Geometry {
        positions,
        triangles,
        spheres: Vec::new(),
    }
}

/// A cubic lattice of thin rods: the grid lines of `cells × cells × cells` cubes
/// filling the unit cube `[−½, ½]³`, `3 (cells + 1)²` rods in all, each a closed
/// prism with a regular `sides`-gon cross-section of circumradius `rod_radius`,
/// running the cube's full length plus `rod_radius` at each end (so the corners
/// close). `(4 · sides − 4)` triangles per rod.
pub fn lattice(cells: u32, rod_radius: f32, sides: u32) -> Geometry {
    let (cells, sides) = (cells.max(1), sides.max(3));
    let mut geometry = Geometry::default();
    for axis in 0..3 {
        for i in 0..=cells {
            for j in 0..=cells {
                // The rod's line: coordinates along the two other axes on the grid.
                let at = |k: u32| -0.5 + k as f32 / cells as f32;
                push_rod(&mut geometry, axis, [at(i), at(j)], rod_radius, sides);
            }
        }
    }
    geometry
}

/// Append one closed prism along `axis` through `(u, v)` on the two axes after it
/// (cyclic order, so the tangent axes and `axis` form a right-handed frame).
fn push_rod(geometry: &mut Geometry, axis: usize, uv: [f32; 2], radius: f32, sides: u32) {
    let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
    let half_length = 0.5 + radius;
    let first = geometry.positions.len() as u32;
    // Vertex 2k at the −axis end, 2k + 1 at the +axis end, k counter-clockwise
    // about +axis.
    for k in 0..sides {
        let phi = std::f64::consts::TAU * k as f64 / sides as f64;
        for end in [-half_length, half_length] {
            let mut p = [0.0f32; 3];
            p[axis] = end;
            p[b] = uv[0] + (radius as f64 * phi.cos()) as f32;
            p[c] = uv[1] + (radius as f64 * phi.sin()) as f32;
            geometry.positions.push(Vec3::from_array(p));
        }
    }
    let bottom = |k: u32| first + 2 * (k % sides);
    let top = |k: u32| first + 2 * (k % sides) + 1;
    for k in 0..sides {
        // Side quad: (e_φ) × (e_axis) = e_r points outward.
        geometry
            .triangles
            .push([bottom(k), bottom(k + 1), top(k + 1)]);
        geometry.triangles.push([bottom(k), top(k + 1), top(k)]);
    }
    for k in 1..sides - 1 {
        // Caps as fans: counter-clockwise seen from +axis on top, reversed below.
        geometry.triangles.push([top(0), top(k), top(k + 1)]);
        geometry
            .triangles
            .push([bottom(0), bottom(k + 1), bottom(k)]);
    }
}

/// The rotation by Euler angles in degrees, applied about x, then y, then z
/// (`R = Rz · Ry · Rx`), right-handed.
pub fn rotation_from_degrees(degrees: [f32; 3]) -> Mat3 {
    let [x, y, z] = degrees.map(f32::to_radians);
    Mat3::from_rotation_z(z) * Mat3::from_rotation_y(y) * Mat3::from_rotation_x(x)
}

/// Rotate every vertex and sphere centre of `geometry` about the origin.
pub fn rotate(geometry: &mut Geometry, rotation: Mat3) {
    for p in &mut geometry.positions {
        *p = rotation * *p;
    }
    for sphere in &mut geometry.spheres {
        sphere.center = rotation * sphere.center;
    }
}

/// `geometry` scaled by `factor` about the origin (vertices and spheres).
pub fn scaled(geometry: &Geometry, factor: f32) -> Geometry {
    let mut out = geometry.clone();
    for p in &mut out.positions {
        *p *= factor;
    }
    for s in &mut out.spheres {
        s.center *= factor;
        s.radius *= factor;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every edge of a closed, consistently wound mesh appears once in each direction.
    fn assert_closed_and_consistent(geometry: &Geometry) {
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &geometry.triangles {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(a, b), &count) in &edges {
            assert_eq!(count, 1, "edge {a}->{b} used {count} times");
            assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}->{b} has no twin");
        }
    }

    /// Signed volume by the divergence theorem: positive when wound outward.
    fn signed_volume(geometry: &Geometry) -> f64 {
        (0..geometry.triangle_count())
            .map(|i| {
                let [a, b, c] = geometry.triangle(i).map(|v| v.as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn cube_is_closed_outward_and_has_unit_volume() {
        let cube = cube(1.0);
        assert_eq!(cube.triangle_count(), 12);
        assert_closed_and_consistent(&cube);
        assert!((signed_volume(&cube) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn torus_volume_approaches_two_pi_squared_r_r_squared() {
        let (major, minor) = (1.0f32, 0.4f32);
        let torus = torus(major, minor, 256, 128);
        assert_eq!(torus.triangle_count(), 2 * 256 * 128);
        assert_closed_and_consistent(&torus);
        let exact = 2.0 * std::f64::consts::PI.powi(2) * major as f64 * (minor as f64).powi(2);
        let relative = (signed_volume(&torus) - exact).abs() / exact;
        // Inscribed polygons lose volume of order (2π/n)²: well under 1e-3 here.
        assert!(relative < 1e-3, "relative volume error {relative}");
    }

    #[test]
    fn uv_sphere_volume_approaches_four_thirds_pi() {
        let sphere = uv_sphere(1.0, 64, 128);
        assert_eq!(sphere.triangle_count(), 2 * 128 * 63);
        assert_closed_and_consistent(&sphere);
        let exact = 4.0 / 3.0 * std::f64::consts::PI;
        assert!((signed_volume(&sphere) - exact).abs() / exact < 2e-3);
    }

    #[test]
    fn lattice_rods_are_closed_outward_prisms_of_the_closed_form_volume() {
        let (cells, radius, sides) = (2u32, 0.04f32, 8u32);
        let lattice = lattice(cells, radius, sides);
        let rods = 3 * (cells + 1).pow(2) as usize;
        assert_eq!(lattice.triangle_count(), rods * (4 * sides as usize - 4));
        assert_closed_and_consistent(&lattice);
        // Each rod: a regular n-gon of circumradius r (area n/2 · r² · sin(2π/n))
        // times its length 1 + 2r; the signed volume counts overlaps once per rod.
        let (n, r) = (sides as f64, radius as f64);
        let area = 0.5 * n * r * r * (std::f64::consts::TAU / n).sin();
        let exact = rods as f64 * area * (1.0 + 2.0 * r);
        let volume = signed_volume(&lattice);
        assert!(
            (volume - exact).abs() < 1e-6 * exact.max(1.0),
            "{volume} vs {exact}"
        );
        // The rods reach r past the unit cube on every side.
        let bounds = lattice.bounds();
        assert!((bounds.max - Vec3::splat(0.5 + radius)).abs().max_element() < 1e-6);
        assert!((bounds.min + Vec3::splat(0.5 + radius)).abs().max_element() < 1e-6);
    }

    #[test]
    fn icosphere_is_closed_and_inscribed_in_its_sphere() {
        let sphere = icosphere(1.0, 3);
        assert_eq!(sphere.triangle_count(), 20 * 64);
        assert_closed_and_consistent(&sphere);
        // Inscribed: below 4π/3, and above the inscribed icosahedron's 2.536.
        let volume = signed_volume(&sphere);
        assert!(
            volume > 4.0 && volume < 4.0 / 3.0 * std::f64::consts::PI,
            "{volume}"
        );
    }

    #[test]
    fn tilted_torus_keeps_its_volume_and_scaling_cubes_it() {
        let torus = torus_tilted_about_y(1.0, 0.25, 64, 32, 45.0);
        assert_closed_and_consistent(&torus);
        // Pappus: V = 2π² R r²; the polygonal torus is slightly smaller.
        let exact = 2.0 * std::f64::consts::PI.powi(2) * 0.25f64.powi(2);
        assert!((signed_volume(&torus) - exact).abs() / exact < 0.01);
        let doubled = scaled(&torus, 2.0);
        assert!((signed_volume(&doubled) - 8.0 * signed_volume(&torus)).abs() < 1e-3);
    }

    #[test]
    fn rotation_by_45_degrees_about_y_tilts_z_toward_x() {
        let rotated = rotation_from_degrees([0.0, 45.0, 0.0]) * Vec3::Z;
        let s = std::f32::consts::FRAC_1_SQRT_2;
        assert!((rotated - Vec3::new(s, 0.0, s)).length() < 1e-6);
    }

    #[test]
    fn flat_subdivision_keeps_the_surface_closed_and_its_volume_and_visibility() {
        use crate::accel::primitives::intersect_triangle;
        use crate::geometry::Ray;
        let torus = torus_tilted_about_y(1.0, 0.4, 12, 8, 45.0);
        for (shape, levels) in [(cube(1.0), 3), (torus, 2)] {
            let fine = subdivided_flat(shape.clone(), levels);
            assert_eq!(
                fine.triangle_count(),
                shape.triangle_count() * 4usize.pow(levels)
            );
            assert_closed_and_consistent(&fine);
            let (coarse_volume, fine_volume) = (signed_volume(&shape), signed_volume(&fine));
            assert!((coarse_volume - fine_volume).abs() < 1e-6 * coarse_volume.abs());
            // Rays through both meshes: the same answers (none grazes an edge).
            let mut rng =
                crate::sampling::rng::stream(4, crate::sampling::rng::Domain::Evaluation, 0);
            let mut u = || crate::sampling::rng::uniform_f32(&mut rng);
            for _ in 0..2000 {
                let origin = Vec3::new(u() * 6.0 - 3.0, u() * 6.0 - 3.0, 3.0);
                let target = Vec3::new(u() - 0.5, u() - 0.5, u() - 0.5);
                let direction = (target - origin).normalize();
                let ray = Ray::new(origin, direction);
                let hits = |g: &Geometry| {
                    (0..g.triangle_count()).any(|i| {
                        let [a, b, c] = g.triangle(i);
                        intersect_triangle(&ray, a, b, c).is_some()
                    })
                };
                assert_eq!(hits(&shape), hits(&fine), "{origin} → {direction}");
            }
        }
    }
}
