//! Closed parts the zoo's shapes are unions of, built in f64: tapered tubes
//! (frusta), cones, balls and tubes swept along a closed curve.
//!
//! Contract: every `push_*` appends one closed component (every edge shared by
//! exactly two of its triangles, once in each direction) wound counter-clockwise
//! seen from outside, with its own vertices; components may overlap (occlusion
//! needs nothing more). [`Solid::into_geometry`] rounds once to f32.

use crate::scene::{procedural, Geometry};
use glam::DVec3;

/// A union of closed components under construction.
#[derive(Default)]
pub struct Solid {
    /// Vertex positions.
    pub positions: Vec<DVec3>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

/// The frame `(u, v)` across `axis` (unit) with `(u, v, axis)` right-handed.
fn frame_across(axis: DVec3) -> (DVec3, DVec3) {
    let u = axis.any_orthonormal_vector();
    (u, axis.cross(u))
}

impl Solid {
    /// The next vertex's index.
    fn next_index(&self) -> u32 {
        self.positions.len() as u32
    }

    /// The solid as geometry, each coordinate rounded once to f32.
    pub fn into_geometry(self) -> Geometry {
        Geometry {
            positions: self.positions.iter().map(|p| p.as_vec3()).collect(),
            triangles: self.triangles,
            spheres: Vec::new(),
        }
    }

    /// A tapered tube from `from` (radius `radius_from`) to `to` (radius
    /// `radius_to`), a `sides`-gon in cross-section, closed by two fan caps:
    /// `4 · sides − 4` triangles. Both radii > 0, `from ≠ to`, `sides ≥ 3`.
    pub fn push_frustum(
        &mut self,
        from: DVec3,
        to: DVec3,
        radius_from: f64,
        radius_to: f64,
        sides: u32,
    ) {
        let (u, v) = frame_across((to - from).normalize());
        let first = self.next_index();
        // Vertex 2k at `from`, 2k + 1 at `to`, k counter-clockwise about the axis.
        for k in 0..sides {
            let phi = std::f64::consts::TAU * k as f64 / sides as f64;
            let spoke = u * phi.cos() + v * phi.sin();
            self.positions.push(from + radius_from * spoke);
            self.positions.push(to + radius_to * spoke);
        }
        let bottom = |k: u32| first + 2 * (k % sides);
        let top = |k: u32| first + 2 * (k % sides) + 1;
        for k in 0..sides {
            // Side quad: tangent × axis points outward.
            self.triangles.push([bottom(k), bottom(k + 1), top(k + 1)]);
            self.triangles.push([bottom(k), top(k + 1), top(k)]);
        }
        for k in 1..sides - 1 {
            // Caps as fans: counter-clockwise seen from beyond `to`, reversed at `from`.
            self.triangles.push([top(0), top(k), top(k + 1)]);
            self.triangles.push([bottom(0), bottom(k + 1), bottom(k)]);
        }
    }

    /// A cone with its base disc (a `sides`-gon of circumradius `radius`) centred
    /// at `base` and its tip at `apex`: `2 · sides − 2` triangles.
    pub fn push_cone(&mut self, base: DVec3, apex: DVec3, radius: f64, sides: u32) {
        let (u, v) = frame_across((apex - base).normalize());
        let first = self.next_index();
        for k in 0..sides {
            let phi = std::f64::consts::TAU * k as f64 / sides as f64;
            self.positions
                .push(base + radius * (u * phi.cos() + v * phi.sin()));
        }
        let tip = self.next_index();
        self.positions.push(apex);
        let rim = |k: u32| first + k % sides;
        for k in 0..sides {
            // (rim(k+1) − rim(k)) × (apex − rim(k)) has a positive radial part.
            self.triangles.push([rim(k), rim(k + 1), tip]);
        }
        for k in 1..sides - 1 {
            // The base seen from below: clockwise about the axis.
            self.triangles.push([rim(0), rim(k + 1), rim(k)]);
        }
    }

    /// An icosphere ([`procedural::icosphere`], `subdivisions` levels) of
    /// `radius` about `center`: `20 · 4ⁿ` triangles.
    pub fn push_ball(&mut self, center: DVec3, radius: f64, subdivisions: u32) {
        let unit = procedural::icosphere(1.0, subdivisions);
        self.push_mapped(&unit, |p| center + radius * p);
    }

    /// `geometry`'s triangles with every vertex moved by `map` (an
    /// orientation-preserving map keeps a closed outward mesh so).
    pub fn push_mapped(&mut self, geometry: &Geometry, map: impl Fn(DVec3) -> DVec3) {
        let first = self.next_index();
        self.positions
            .extend(geometry.positions.iter().map(|p| map(p.as_dvec3())));
        self.triangles.extend(
            geometry
                .triangles
                .iter()
                .map(|t| t.map(|index| first + index)),
        );
    }

    /// A tube of `radius` swept along the closed polyline `centres` (at least 3
    /// points, the last joined to the first), its `sides`-gon cross-section at
    /// point i spanned by `normals[i]` (unit, across the curve) and
    /// `normals[i] × tangent`: `2 · centres.len() · sides` triangles, closed
    /// because the curve is. Point i's tangent is the central difference.
    pub fn push_swept_loop(
        &mut self,
        centres: &[DVec3],
        normals: &[DVec3],
        radius: f64,
        sides: u32,
    ) {
        let (m, n) = (centres.len(), sides as usize);
        let first = self.next_index();
        for i in 0..m {
            let tangent = (centres[(i + 1) % m] - centres[(i + m - 1) % m]).normalize();
            // Re-orthogonalise: the normal is made exactly perpendicular.
            let normal = normals[i].reject_from_normalized(tangent).normalize();
            let binormal = normal.cross(tangent);
            for j in 0..n {
                let theta = std::f64::consts::TAU * j as f64 / n as f64;
                self.positions
                    .push(centres[i] + radius * (theta.cos() * normal + theta.sin() * binormal));
            }
        }
        let index = |i: usize, j: usize| first + ((i % m) * n + (j % n)) as u32;
        for i in 0..m {
            for j in 0..n {
                // As the torus: ∂p/∂(along) × ∂p/∂(around) = normal at θ = 0, outward.
                let (p00, p10, p11, p01) = (
                    index(i, j),
                    index(i + 1, j),
                    index(i + 1, j + 1),
                    index(i, j + 1),
                );
                self.triangles.push([p00, p10, p11]);
                self.triangles.push([p00, p11, p01]);
            }
        }
    }
}

/// Signed volume of `solid` by the divergence theorem (positive for a closed,
/// outward-wound mesh): the zoo's tests check generated parts against closed forms.
#[cfg(test)]
pub(super) fn signed_volume(solid: &Solid) -> f64 {
    solid
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| solid.positions[i as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Area of the regular `sides`-gon of circumradius `radius`.
    fn polygon_area(sides: u32, radius: f64) -> f64 {
        0.5 * sides as f64 * radius * radius * (std::f64::consts::TAU / sides as f64).sin()
    }

    #[test]
    fn frustum_and_cone_hold_their_closed_form_volumes_in_any_direction() {
        let (from, to) = (DVec3::new(0.2, -0.3, 0.1), DVec3::new(-0.4, 0.5, 0.9));
        let height = (to - from).length();
        let mut frustum = Solid::default();
        frustum.push_frustum(from, to, 0.3, 0.1, 9);
        // Prismatoid of similar polygons: h/3 (A₁ + A₂ + √(A₁A₂)).
        let (a1, a2) = (polygon_area(9, 0.3), polygon_area(9, 0.1));
        let exact = height / 3.0 * (a1 + a2 + (a1 * a2).sqrt());
        assert!(
            (signed_volume(&frustum) - exact).abs() < 1e-12,
            "{}",
            signed_volume(&frustum)
        );
        assert_eq!(frustum.triangles.len(), 4 * 9 - 4);
        let mut cone = Solid::default();
        cone.push_cone(from, to, 0.2, 10);
        let exact = polygon_area(10, 0.2) * height / 3.0;
        assert!(
            (signed_volume(&cone) - exact).abs() < 1e-12,
            "{}",
            signed_volume(&cone)
        );
        assert_eq!(cone.triangles.len(), 2 * 10 - 2);
    }

    #[test]
    fn a_loop_swept_along_a_circle_is_a_torus_of_pappus_volume() {
        let (rings, radius) = (512, 0.2);
        let centres: Vec<DVec3> = (0..rings)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / rings as f64;
                DVec3::new(t.cos(), t.sin(), 0.0)
            })
            .collect();
        let mut solid = Solid::default();
        solid.push_swept_loop(&centres, &centres, radius, 12);
        assert_eq!(solid.triangles.len(), 2 * rings * 12);
        // Pappus: the 12-gon's area times the length of its centre's path; the
        // inscribed 512-gon path is shorter by (2π/512)²/6 of 2π, well below 1e-4.
        let exact = polygon_area(12, radius) * std::f64::consts::TAU;
        let relative = (signed_volume(&solid) - exact).abs() / exact;
        assert!(relative < 1e-4, "relative volume error {relative}");
    }
}
