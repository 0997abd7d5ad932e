//! Ray–primitive tests shared by every Rust back end (the BVH and brute force), so
//! that they see exactly the same geometry.
//!
//! * [`intersect_triangle`]: the watertight test of Woop, Benthin and Wald (JCGT
//!   2013): no ray aimed at a shared edge or vertex of a closed mesh slips between
//!   its triangles. Edge functions that round to zero are recomputed in f64.
//!   Barycentrics follow Embree: `p = (1 − u − v)·v0 + u·v1 + v·v2`. The per-ray
//!   part (axis permutation, shear) is [`ShearedRay`], which the BVH computes once
//!   per ray and reuses for every triangle it visits.
//! * [`intersect_sphere`]: the quadratic in the numerically stable form of
//!   pbrt-v4 §6.2 / Ray Tracing Gems ch. 7 (discriminant from the closest-approach
//!   vector, roots through `q`), hit accepted for `0 < t ≤ t_max`; a ray starting
//!   inside the sphere hits its exit point.

use crate::geometry::Ray;
use glam::Vec3;

/// Hit parameter and barycentrics of a triangle hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    /// Ray parameter.
    pub t: f32,
    /// Weight of `v1`.
    pub u: f32,
    /// Weight of `v2`.
    pub v: f32,
}

/// Watertight ray–triangle intersection; `None` for a miss, for `t ∉ (0, t_max]`
/// and for degenerate (zero-area) triangles.
#[inline]
pub fn intersect_triangle(ray: &Ray, v0: Vec3, v1: Vec3, v2: Vec3) -> Option<TriangleHit> {
    ShearedRay::new(ray).intersect(ray.t_max, v0, v1, v2)
}

/// Woop et al.'s per-ray constants: the axes `[kx, ky, kz]` (`kz` the largest
/// direction component, `kx`/`ky` swapped when it is negative, which keeps the
/// winding) and the shear `[sx, sy, sz] = [d_kx/d_kz, d_ky/d_kz, 1/d_kz]`. A vertex
/// `a` relative to the origin maps to `(a_kx − sx·a_kz, a_ky − sy·a_kz, sz·a_kz)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shear {
    /// `[kx, ky, kz]`.
    pub axes: [usize; 3],
    /// `[sx, sy, sz]`.
    pub shear: [f32; 3],
}

impl Shear {
    /// The permutation and shear of `direction` (without branches: the axis
    /// of random directions is unpredictable).
    #[inline]
    pub fn new(direction: Vec3) -> Shear {
        let d = direction.to_array();
        let a = direction.abs().to_array();
        // kz: x when it is the strictly largest of the three, else y when it
        // beats z, else z (ties go to the later axis).
        let x_beats_y = a[0] > a[1];
        let x_wins = x_beats_y & (a[0] > a[2]);
        let y_wins = !x_beats_y & (a[1] > a[2]);
        let kz = 2 - 2 * usize::from(x_wins) - usize::from(y_wins);
        const NEXT: [usize; 3] = [1, 2, 0];
        let (mut kx, mut ky) = (NEXT[kz], NEXT[NEXT[kz]]);
        // A negative kz flips the handedness: swap kx and ky.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let shear = [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]];
        Shear {
            axes: [kx, ky, kz],
            shear,
        }
    }
}

/// A ray prepared for many watertight triangle tests.
///
/// Woop et al.'s permutation (the largest direction component becomes z) and
/// shear are folded into three row vectors, so that a vertex `a` relative to the
/// origin maps to `(rows[0]·a, rows[1]·a, rows[2]·a)`: row 0 is `e_kx − sx·e_kz`,
/// row 1 `e_ky − sy·e_kz`, row 2 `sz·e_kz`. The other entries are exact zeros and
/// ones, so each dot product rounds exactly as `a[kx] − sx·a[kz]` (and
/// `sz·a[kz]`) does, up to the sign of a zero result; the test never depends on
/// that sign (zeros take the f64 path, and `< 0`, `> 0`, `== 0` ignore it).
#[derive(Clone, Copy, Debug)]
pub struct ShearedRay {
    origin: Vec3,
    rows: [Vec3; 3],
}

impl ShearedRay {
    /// Precompute the permutation (largest direction component becomes z) and shear.
    #[inline]
    pub fn new(ray: &Ray) -> ShearedRay {
        let Shear { axes, shear } = Shear::new(ray.direction);
        let [kx, ky, kz] = axes;
        let [sx, sy, sz] = shear;
        let unit = |axis: usize| Vec3::AXES[axis];
        ShearedRay {
            origin: ray.origin,
            rows: [
                unit(kx) - sx * unit(kz),
                unit(ky) - sy * unit(kz),
                sz * unit(kz),
            ],
        }
    }

    /// Watertight hit of the triangle `v0 v1 v2` with `0 < t ≤ t_max`.
    #[inline(always)]
    pub fn intersect(&self, t_max: f32, v0: Vec3, v1: Vec3, v2: Vec3) -> Option<TriangleHit> {
        let [row_x, row_y, row_z] = self.rows;
        // Vertices relative to the origin, sheared so that the ray is +z.
        let a = v0 - self.origin;
        let b = v1 - self.origin;
        let c = v2 - self.origin;
        let (ax, ay) = (row_x.dot(a), row_y.dot(a));
        let (bx, by) = (row_x.dot(b), row_y.dot(b));
        let (cx, cy) = (row_x.dot(c), row_y.dot(c));
        // Scaled barycentrics; exact zeros are settled in f64 (Woop et al. §4).
        let mut e0 = cx * by - cy * bx;
        let mut e1 = ax * cy - ay * cx;
        let mut e2 = bx * ay - by * ax;
        if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
            e0 = (cx as f64 * by as f64 - cy as f64 * bx as f64) as f32;
            e1 = (ax as f64 * cy as f64 - ay as f64 * cx as f64) as f32;
            e2 = (bx as f64 * ay as f64 - by as f64 * ax as f64) as f32;
        }
        if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
            return None;
        }
        let det = e0 + e1 + e2;
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        // Scaled distance compared against t_max·det before dividing.
        let az = row_z.dot(a);
        let bz = row_z.dot(b);
        let cz = row_z.dot(c);
        let t_scaled = e0 * az + e1 * bz + e2 * cz;
        if det < 0.0 && (t_scaled >= 0.0 || t_scaled < t_max * det) {
            return None;
        }
        if det > 0.0 && (t_scaled <= 0.0 || t_scaled > t_max * det) {
            return None;
        }
        let inv_det = 1.0 / det;
        let t = t_scaled * inv_det;
        if !(t > 0.0 && t <= t_max) {
            return None;
        }
        Some(TriangleHit {
            t,
            u: e1 * inv_det,
            v: e2 * inv_det,
        })
    }
}

/// Ray–sphere intersection: the smallest root in `(0, t_max]`, if any.
#[inline]
pub fn intersect_sphere(ray: &Ray, center: Vec3, radius: f32) -> Option<f32> {
    let d = ray.direction;
    let oc = ray.origin - center;
    let a = d.length_squared();
    let half_b = oc.dot(d);
    let c = oc.length_squared() - radius * radius;
    // b² − ac computed as a·(r² − |l|²), l the closest-approach vector (no cancellation).
    let l = oc - (half_b / a) * d;
    let discriminant = a * (radius * radius - l.length_squared());
    if discriminant < 0.0 || !discriminant.is_finite() {
        return None;
    }
    let root = discriminant.sqrt();
    let q = -(half_b + root.copysign(half_b));
    let (mut t0, mut t1) = if q == 0.0 { (0.0, 0.0) } else { (c / q, q / a) };
    if t0 > t1 {
        std::mem::swap(&mut t0, &mut t1);
    }
    if t0 > 0.0 && t0 <= ray.t_max {
        Some(t0)
    } else if t1 > 0.0 && t1 <= ray.t_max {
        Some(t1)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_hit_and_barycentrics() {
        let ray = Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z);
        let hit = intersect_triangle(&ray, Vec3::ZERO, Vec3::X, Vec3::Y).unwrap();
        assert!((hit.t - 1.0).abs() < 1e-6);
        assert!((hit.u - 0.25).abs() < 1e-6 && (hit.v - 0.25).abs() < 1e-6);
        let short = Ray::with_t_max(ray.origin, ray.direction, 0.5);
        assert!(intersect_triangle(&short, Vec3::ZERO, Vec3::X, Vec3::Y).is_none());
        let away = Ray::new(ray.origin, Vec3::Z);
        assert!(intersect_triangle(&away, Vec3::ZERO, Vec3::X, Vec3::Y).is_none());
    }

    #[test]
    fn shared_edge_is_hit_by_exactly_one_or_both_triangles() {
        // Two triangles sharing the diagonal from (0,0) to (1,1).
        let (p00, p10, p11, p01) = (
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        );
        for i in 1..100 {
            let s = i as f32 / 100.0;
            let ray = Ray::new(Vec3::new(s, s, 1.0), Vec3::new(0.0, 0.0, -1.0));
            let a = intersect_triangle(&ray, p00, p10, p11).is_some();
            let b = intersect_triangle(&ray, p00, p11, p01).is_some();
            assert!(a || b, "ray through the shared edge at {s} leaked");
        }
    }

    #[test]
    fn sphere_roots_outside_inside_and_tangent() {
        let c = Vec3::new(0.0, 0.0, 5.0);
        let hit = intersect_sphere(&Ray::new(Vec3::ZERO, Vec3::Z), c, 1.0).unwrap();
        assert!((hit - 4.0).abs() < 1e-5);
        let inside = intersect_sphere(&Ray::new(c, Vec3::X), c, 1.0).unwrap();
        assert!((inside - 1.0).abs() < 1e-5);
        assert!(intersect_sphere(&Ray::new(Vec3::new(1.5, 0.0, 0.0), Vec3::Z), c, 1.0).is_none());
        // Far away small sphere: the stable form still finds it.
        let far = intersect_sphere(
            &Ray::new(Vec3::ZERO, Vec3::Z),
            Vec3::new(0.0, 0.0, 1e4),
            1e-2,
        );
        assert!((far.unwrap() - (1e4 - 1e-2)).abs() < 1.0);
    }
}
