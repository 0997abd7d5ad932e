//! Closest-hit queries in batches: the [`Intersector::intersect_batch`] of
//! [`Embree`].
//!
//! Contract: for every ray, the same answer as [`Intersector::intersect`] (one
//! `rtcIntersect1`): `None` for a ray that is not traceable ([`is_traceable`]) or
//! hits nothing in `(0, t_max]`, else the hit's `t`, primitive id (triangles
//! first, then spheres) and barycentrics. Embree's packet and single-ray kernels
//! run the same watertight triangle test, so `t`, `u` and `v` agree to the last
//! bit in practice; the tests compare them with a tolerance of a few ulps all the
//! same, since Embree does not promise it.
//!
//! Two paths, both measured by `examples/closest_hit_paths.rs` on the camera rays
//! the renderer traces: [`Embree::intersect_packets`] (`rtcIntersect16`, 16 rays
//! per packet, untraceable rays as inactive lanes) and
//! [`Embree::intersect_stream`] (one `rtcIntersect1M` stream per batch, flagged
//! coherent). `intersect_batch` uses the packets.

use super::scene::SPHERE_GEOMETRY_ID;
use super::{new_context, sys, to_rtc_ray, Embree, TNEAR};
use crate::accel::bvh::validate::is_traceable;
use crate::accel::Hit;
#[cfg(doc)]
use crate::accel::Intersector;
use crate::geometry::Ray;

/// Rays per packet.
const WIDTH: usize = 16;

/// A 16-ray closest-hit packet and its valid mask (`-1` = active lane), aligned
/// as `rtcIntersect16` requires.
#[repr(C, align(64))]
#[derive(Default)]
struct Packet16 {
    rayhit: sys::RTCRayHit16,
    valid: [i32; WIDTH],
}

impl Packet16 {
    /// Load up to 16 rays; untraceable ones (and lanes past `rays.len()`) are
    /// inactive. Every hit record starts empty. True when any lane is active.
    fn load(&mut self, rays: &[Ray]) -> bool {
        let (ray, hit) = (&mut self.rayhit.ray, &mut self.rayhit.hit);
        let mut any = false;
        for lane in 0..WIDTH {
            let active = rays.get(lane).is_some_and(is_traceable);
            self.valid[lane] = if active { -1 } else { 0 };
            any |= active;
            let source = if active { rays[lane] } else { INACTIVE };
            ray.org_x[lane] = source.origin.x;
            ray.org_y[lane] = source.origin.y;
            ray.org_z[lane] = source.origin.z;
            ray.dir_x[lane] = source.direction.x;
            ray.dir_y[lane] = source.direction.y;
            ray.dir_z[lane] = source.direction.z;
            ray.tnear[lane] = TNEAR;
            ray.tfar[lane] = source.t_max;
            ray.time[lane] = 0.0;
            ray.mask[lane] = u32::MAX;
            ray.id[lane] = 0;
            ray.flags[lane] = 0;
            hit.geomID[lane] = sys::RTC_INVALID_GEOMETRY_ID;
            hit.primID[lane] = sys::RTC_INVALID_GEOMETRY_ID;
            hit.instID[0][lane] = sys::RTC_INVALID_GEOMETRY_ID;
        }
        any
    }

    /// The hit of lane `lane`, if it was active and hit something.
    fn hit(&self, lane: usize, triangle_count: u32) -> Option<Hit> {
        let hit = &self.rayhit.hit;
        let geometry = hit.geomID[lane];
        if self.valid[lane] != -1 || geometry == sys::RTC_INVALID_GEOMETRY_ID {
            return None;
        }
        Some(Hit {
            t: self.rayhit.ray.tfar[lane],
            primitive: primitive_id(geometry, hit.primID[lane], triangle_count),
            u: hit.u[lane],
            v: hit.v[lane],
        })
    }
}

/// The harmless ray an inactive lane holds (Embree does not read it, but every
/// lane gets defined values).
const INACTIVE: Ray = Ray {
    origin: glam::Vec3::ZERO,
    direction: glam::Vec3::Z,
    t_max: 0.0,
};

/// Primitive id of an Embree hit: triangles `0..n`, spheres `n..`.
fn primitive_id(geometry: u32, primitive: u32, triangle_count: u32) -> u32 {
    if geometry == SPHERE_GEOMETRY_ID {
        triangle_count + primitive
    } else {
        primitive
    }
}

impl Embree {
    /// Closest hits through `rtcIntersect16` packets (module docs).
    pub fn intersect_packets(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        let mut context = new_context();
        context.flags = sys::RTCIntersectContextFlags::RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        let mut packet = Packet16::default();
        for (chunk, answers) in rays.chunks(WIDTH).zip(hits.chunks_mut(WIDTH)) {
            if !packet.load(chunk) {
                answers.fill(None);
                continue;
            }
            // SAFETY: `valid` sits 64-byte aligned right after the RTCRayHit16
            // (whose size is a multiple of 64) inside a 64-byte-aligned struct; the
            // scene is committed; every lane holds defined values.
            unsafe {
                sys::rtcIntersect16(
                    packet.valid.as_ptr(),
                    self.scene.handle(),
                    &mut context,
                    &mut packet.rayhit,
                )
            };
            for (lane, answer) in answers.iter_mut().enumerate() {
                *answer = packet.hit(lane, self.triangle_count);
            }
        }
    }

    /// Closest hits through one coherent `rtcIntersect1M` stream (module docs).
    pub fn intersect_stream(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        let mut stream: Vec<sys::RTCRayHit> = Vec::with_capacity(rays.len());
        let mut lanes: Vec<usize> = Vec::with_capacity(rays.len());
        for (index, ray) in rays.iter().enumerate() {
            hits[index] = None;
            if is_traceable(ray) {
                stream.push(sys::RTCRayHit {
                    ray: to_rtc_ray(ray),
                    hit: sys::RTCHit {
                        geomID: sys::RTC_INVALID_GEOMETRY_ID,
                        primID: sys::RTC_INVALID_GEOMETRY_ID,
                        instID: [sys::RTC_INVALID_GEOMETRY_ID],
                        ..Default::default()
                    },
                });
                lanes.push(index);
            }
        }
        if stream.is_empty() {
            return;
        }
        let mut context = new_context();
        context.flags = sys::RTCIntersectContextFlags::RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        // SAFETY: `stream` holds `stream.len()` contiguous, aligned RTCRayHit
        // values with stride size_of::<RTCRayHit>(); the scene is committed.
        unsafe {
            sys::rtcIntersect1M(
                self.scene.handle(),
                &mut context,
                stream.as_mut_ptr(),
                stream.len() as u32,
                std::mem::size_of::<sys::RTCRayHit>(),
            )
        };
        for (rayhit, &index) in stream.iter().zip(&lanes) {
            let hit = rayhit.hit;
            if hit.geomID != sys::RTC_INVALID_GEOMETRY_ID {
                hits[index] = Some(Hit {
                    t: rayhit.ray.tfar,
                    primitive: primitive_id(hit.geomID, hit.primID, self.triangle_count),
                    u: hit.u,
                    v: hit.v,
                });
            }
        }
    }
}

/// Both paths against `rtcIntersect1`, for the tests.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::Intersector;
    use crate::scene::{Geometry, Sphere};
    use glam::Vec3;

    /// A pyramid of triangles over a sphere, so that rays hit both kinds.
    fn geometry() -> Geometry {
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for i in 0..8u32 {
            let a = i as f32 * std::f32::consts::TAU / 8.0;
            let b = (i + 1) as f32 * std::f32::consts::TAU / 8.0;
            let base = positions.len() as u32;
            positions.push(Vec3::new(0.0, 0.0, 1.5));
            positions.push(Vec3::new(a.cos(), a.sin(), 0.5));
            positions.push(Vec3::new(b.cos(), b.sin(), 0.5));
            triangles.push([base, base + 1, base + 2]);
        }
        Geometry {
            positions,
            triangles,
            spheres: vec![Sphere {
                center: Vec3::new(0.0, 0.0, -0.5),
                radius: 0.6,
            }],
        }
    }

    /// Camera-like rays from above and the side, some bounded, some untraceable.
    fn rays() -> Vec<Ray> {
        let mut rays = Vec::new();
        for i in 0..203 {
            let s = (i as f32 * 0.618_034).fract() * 2.4 - 1.2;
            let r = (i as f32 * 0.414_214).fract() * 2.4 - 1.2;
            let eye = if i % 3 == 0 {
                Vec3::new(4.0, 0.1, 0.2)
            } else {
                Vec3::new(0.0, 0.0, 5.0)
            };
            let target = if i % 3 == 0 {
                Vec3::new(0.0, s, r)
            } else {
                Vec3::new(s, r, 0.0)
            };
            let t_max = if i % 7 == 0 { 3.0 } else { f32::INFINITY };
            rays.push(Ray::with_t_max(eye, (target - eye).normalize(), t_max));
        }
        rays.push(Ray::new(Vec3::new(f32::NAN, 0.0, 5.0), -Vec3::Z));
        rays.push(Ray::new(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO));
        rays
    }

    fn assert_close(got: &[Option<Hit>], expected: &[Option<Hit>], path: &str) {
        for (index, (a, b)) in got.iter().zip(expected).enumerate() {
            match (a, b) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    assert_eq!(a.primitive, b.primitive, "{path}: ray {index}");
                    for (x, y) in [(a.t, b.t), (a.u, b.u), (a.v, b.v)] {
                        assert!((x - y).abs() <= 4.0 * f32::EPSILON * y.abs().max(1.0));
                    }
                }
                _ => panic!("{path}: ray {index}: {a:?} against {b:?}"),
            }
        }
    }

    #[test]
    fn packets_and_streams_answer_as_single_rays() {
        let embree = Embree::build(&geometry()).unwrap();
        let rays = rays();
        let expected: Vec<Option<Hit>> = rays.iter().map(|r| embree.intersect(r)).collect();
        let spheres = expected
            .iter()
            .filter(|h| h.is_some_and(|h| h.primitive == 8))
            .count();
        let triangles = expected
            .iter()
            .filter(|h| h.is_some_and(|h| h.primitive < 8))
            .count();
        let misses = expected.iter().filter(|h| h.is_none()).count();
        assert!(
            spheres > 10 && triangles > 30 && misses > 10,
            "{spheres} {triangles} {misses}"
        );
        let mut hits = vec![None; rays.len()];
        embree.intersect_packets(&rays, &mut hits);
        assert_close(&hits, &expected, "packets");
        let mut hits = vec![None; rays.len()];
        embree.intersect_stream(&rays, &mut hits);
        assert_close(&hits, &expected, "stream");
        let mut hits = vec![None; rays.len()];
        embree.intersect_batch(&rays, &mut hits);
        assert_close(&hits, &expected, "intersect_batch");
        // An all-untraceable batch and an empty one.
        let mut hits = vec![Some(expected.iter().flatten().copied().next().unwrap()); 2];
        embree.intersect_batch(&rays[rays.len() - 2..], &mut hits);
        assert_eq!(hits, vec![None, None]);
        embree.intersect_batch(&[], &mut []);
    }
}
