//! Closed test meshes built in code (no files): a cube, an icosphere and a torus
//! with shared vertices, for tests, benchmarks and cross-checks that must not
//! depend on scene files. Every mesh is watertight (each edge shared by exactly
//! two triangles) and wound counter-clockwise seen from outside.

use crate::scene::Geometry;
use glam::Vec3;
use std::collections::HashMap;

/// The cube `[−half, half]³`: 8 vertices, 12 triangles.
pub fn cube(half: f32) -> Geometry {
    let positions = (0..8)
        .map(|corner| {
            let pick = |bit: u32| {
                if corner & (1 << bit) != 0 {
                    half
                } else {
                    -half
                }
            };
            Vec3::new(pick(0), pick(1), pick(2))
        })
        .collect();
    // Corner index = x + 2y + 4z; two triangles per face, outward winding.
    let triangles = vec![
        [0, 2, 3],
        [0, 3, 1], // z = −half
        [4, 5, 7],
        [4, 7, 6], // z = +half
        [0, 1, 5],
        [0, 5, 4], // y = −half
        [2, 6, 7],
        [2, 7, 3], // y = +half
        [0, 4, 6],
        [0, 6, 2], // x = −half
        [1, 3, 7],
        [1, 7, 5], // x = +half
    ];
    Geometry {
        positions,
        triangles,
        spheres: Vec::new(),
    }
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
    for _ in 0..subdivisions {
        let mut midpoints: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, positions: &mut Vec<Vec3>| {
            let key = (a.min(b), a.max(b));
            *midpoints.entry(key).or_insert_with(|| {
                let p = (positions[a as usize] + positions[b as usize]).normalize();
                positions.push(p);
                positions.len() as u32 - 1
            })
        };
        let mut next = Vec::with_capacity(triangles.len() * 4);
        for [a, b, c] in triangles {
            let ab = midpoint(a, b, &mut positions);
            let bc = midpoint(b, c, &mut positions);
            let ca = midpoint(c, a, &mut positions);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    for p in &mut positions {
        *p *= radius;
    }
    Geometry {
        positions,
        triangles,
        spheres: Vec::new(),
    }
}

/// A torus around the z axis (major radius `major`, tube radius `minor`) with
/// `segments × sides` quads (2 triangles each), rotated by `tilt_deg` about y
/// (the thesis's torus is tilted 45°).
pub fn torus(major: f32, minor: f32, segments: u32, sides: u32, tilt_deg: f32) -> Geometry {
    // The scene's own procedural torus, so tests and scenes share one generator.
    let mut geometry = crate::scene::procedural::torus(major, minor, segments, sides);
    crate::scene::procedural::rotate(
        &mut geometry,
        glam::Mat3::from_rotation_y(tilt_deg.to_radians()),
    );
    geometry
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

    /// Every undirected edge is shared by exactly two triangles, in opposite directions.
    fn assert_watertight(geometry: &Geometry) {
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for &[a, b, c] in &geometry.triangles {
            for (u, v) in [(a, b), (b, c), (c, a)] {
                *edges.entry((u, v)).or_default() += 1;
            }
        }
        for (&(u, v), &count) in &edges {
            assert_eq!(count, 1, "directed edge {u}->{v} used {count} times");
            assert_eq!(edges.get(&(v, u)), Some(&1), "edge {u}-{v} is open");
        }
    }

    /// Signed volume by the divergence theorem: positive for outward winding.
    fn volume(geometry: &Geometry) -> f32 {
        (0..geometry.triangles.len())
            .map(|i| {
                let [a, b, c] = geometry.triangle(i);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn meshes_are_closed_with_known_volumes() {
        let cube = cube(1.0);
        assert_watertight(&cube);
        assert!((volume(&cube) - 8.0).abs() < 1e-5);
        let sphere = icosphere(1.0, 3);
        assert_watertight(&sphere);
        assert_eq!(sphere.triangles.len(), 20 * 64);
        let v = volume(&sphere);
        assert!(v > 4.0 && v < 4.0 * std::f32::consts::PI / 3.0, "{v}");
        let torus = torus(1.0, 0.25, 64, 32, 45.0);
        assert_watertight(&torus);
        // Pappus: V = 2π² R r²; the polygonal torus is slightly smaller.
        let exact = 2.0 * std::f32::consts::PI.powi(2) * 0.25f32.powi(2);
        assert!((volume(&torus) - exact).abs() / exact < 0.01);
    }
}
