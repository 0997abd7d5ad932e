//! The watertight triangle test of [`crate::accel::primitives::intersect_triangle`]
//! with its per-ray part hoisted out: [`ShearedRay`] holds the axis permutation
//! and shear constants (Woop, Benthin and Wald 2013, §3), computed once per ray
//! instead of once per triangle. Every operation is the same, in the same order, so
//! results are bit-identical to the shared test (checked by the tests below).

use crate::accel::primitives::TriangleHit;
use crate::geometry::Ray;
use glam::Vec3;

/// A ray prepared for many watertight triangle tests.
#[derive(Clone, Copy, Debug)]
pub struct ShearedRay {
    origin: Vec3,
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
}

impl ShearedRay {
    /// Precompute the permutation (largest direction component becomes z) and shear.
    #[inline]
    pub fn new(ray: &Ray) -> ShearedRay {
        let dir = ray.direction;
        let abs = dir.abs();
        let kz = if abs.x > abs.y {
            if abs.x > abs.z {
                0
            } else {
                2
            }
        } else if abs.y > abs.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        ShearedRay {
            origin: ray.origin,
            kx,
            ky,
            kz,
            sx: dir[kx] / dir[kz],
            sy: dir[ky] / dir[kz],
            sz: 1.0 / dir[kz],
        }
    }

    /// Watertight hit of the triangle `v0 v1 v2` with `0 < t ≤ t_max`.
    #[inline(always)]
    pub fn intersect(&self, t_max: f32, v0: Vec3, v1: Vec3, v2: Vec3) -> Option<TriangleHit> {
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let (sx, sy) = (self.sx, self.sy);
        let a = v0 - self.origin;
        let b = v1 - self.origin;
        let c = v2 - self.origin;
        let ax = a[kx] - sx * a[kz];
        let ay = a[ky] - sy * a[kz];
        let bx = b[kx] - sx * b[kz];
        let by = b[ky] - sy * b[kz];
        let cx = c[kx] - sx * c[kz];
        let cy = c[ky] - sy * c[kz];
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
        let az = self.sz * a[kz];
        let bz = self.sz * b[kz];
        let cz = self.sz * c[kz];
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::primitives::intersect_triangle;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

    #[test]
    fn bit_identical_to_the_shared_test() {
        let mut rng = stream(9, Domain::Evaluation, 1);
        let mut u = move || uniform_f32(&mut rng) * 2.0 - 1.0;
        let mut hits = 0;
        for i in 0..200_000 {
            let mut p = || Vec3::new(u(), u(), u());
            let (v0, v1, v2) = (p(), p(), p());
            let origin = p() * 2.0;
            // Aim at a vertex, an edge or a random point; sometimes zero components.
            let target = match i % 4 {
                0 => v0,
                1 => 0.5 * (v1 + v2),
                2 => p(),
                _ => origin + Vec3::new(0.0, -0.0, 1.0),
            };
            let t_max = if i % 5 == 0 { 0.7 } else { f32::INFINITY };
            let ray = Ray::with_t_max(origin, target - origin, t_max);
            let expected = intersect_triangle(&ray, v0, v1, v2);
            let got = ShearedRay::new(&ray).intersect(t_max, v0, v1, v2);
            let bits =
                |h: Option<TriangleHit>| h.map(|h| (h.t.to_bits(), h.u.to_bits(), h.v.to_bits()));
            assert_eq!(bits(got), bits(expected), "{ray:?} {v0} {v1} {v2}");
            hits += expected.is_some() as usize;
        }
        assert!(hits > 20_000, "{hits}");
    }
}
