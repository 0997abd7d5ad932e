//! Pure-Rust BVH back end: an obvhs 0.4 compressed wide BVH (CWBVH, Ylitie et al.
//! 2017) over primitive boxes, traversed with the shared watertight triangle test
//! (its per-ray part, [`crate::accel::primitives::ShearedRay`], computed once per ray) and the stable sphere
//! test of [`crate::accel::primitives`] (obvhs's own triangle test is not watertight).
//!
//! obvhs's node test clamps the entry distance to a fixed `1e-4` and inverts
//! direction components with a `1/ε` fallback for small ones; neither is scale
//! free. So the tree lives in a *BVH space*: world points are mapped by
//! `x' = (x − c)·s` with `c` the centre of the geometry's box and
//! `s = BVH_SPACE_RADIUS / half_diagonal`, and each ray's direction is scaled by a
//! power of two `k` (largest component in [1, 2)), so ray parameters map as
//! `t' = t·s/k`. The fixed `1e-4` then sits ~1e-8 scene radii from the origin, below
//! f32 resolution. Inverse direction components are `1/d` clamped to `±1e30` (never
//! infinite, so no `0·∞`), and −0.0 components become +0.0 (obvhs chooses the near
//! plane by `d < 0` while `1/−0.0 = −∞`: its own rays miss along −0.0). Primitive boxes are inflated by `1e-5` BVH-space radii to
//! absorb the rounding of the slab tests; primitive tests always run on the
//! original world-space ray, so box numerics can only cost time, not answers.

pub mod validate;

use crate::accel::primitives::intersect_sphere;
use crate::accel::primitives::ShearedRay;
use crate::accel::{Hit, Intersector};
use crate::geometry::Ray;
use crate::scene::{Geometry, Sphere};
use crate::visibility::Visibility;
use crate::Result;
use glam::{Vec3, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray as ObvhsRay, RayHit};
pub use obvhs::BvhBuildParams;
use validate::{is_traceable, validate_geometry};

/// Half-extent of the geometry in BVH space (see the module docs).
pub const BVH_SPACE_RADIUS: f32 = 1e4;
/// Inflation of every primitive box, relative to [`BVH_SPACE_RADIUS`].
const BOX_MARGIN: f32 = 1e-5;
/// Cap on inverse direction components.
const MAX_INVERSE: f32 = 1e30;

/// One primitive in BVH leaf order.
#[derive(Clone, Copy, Debug)]
enum Primitive {
    /// A triangle's three world-space vertices.
    Triangle([Vec3; 3]),
    /// An analytic sphere.
    Sphere(Sphere),
}

/// A CWBVH over the occluder.
pub struct Bvh {
    tree: CwBvh,
    /// Primitives in the order of `tree.primitive_indices` (cache locality).
    primitives: Vec<Primitive>,
    /// Primitive id (triangles first, then spheres) of each entry of `primitives`.
    ids: Vec<u32>,
    center: Vec3,
    scale: f32,
}

impl Bvh {
    /// Build a BVH over `geometry` with obvhs's `slow_build` parameters (wider PLOC
    /// search, more reinsertion): in `benches/backends.rs` its traversal matched
    /// `medium_build` on the bunny (within noise) and beat it by ~40 % on the
    /// 1M-triangle torus (1.80 vs 1.27 M rays/s, one thread, loaded machine).
    /// Empty or invalid geometry is [`crate::Error::Input`].
    pub fn build(geometry: &Geometry) -> Result<Bvh> {
        Bvh::build_with(geometry, BvhBuildParams::slow_build())
    }

    /// Build with explicit obvhs parameters (`pre_split` is ignored: primitives are
    /// boxes, not triangles).
    pub fn build_with(geometry: &Geometry, params: BvhBuildParams) -> Result<Bvh> {
        validate_geometry(geometry)?;
        let bounds = geometry.bounds();
        let center = bounds.center();
        let half_diagonal = bounds.half_diagonal();
        let scale = if half_diagonal > 0.0 && (BVH_SPACE_RADIUS / half_diagonal).is_finite() {
            BVH_SPACE_RADIUS / half_diagonal
        } else {
            1.0
        };
        let margin = Vec3A::splat(BOX_MARGIN * BVH_SPACE_RADIUS);
        let to_bvh = |point: Vec3| Vec3A::from((point - center) * scale);
        let mut boxes = Vec::with_capacity(geometry.primitive_count());
        let mut all = Vec::with_capacity(geometry.primitive_count());
        for index in 0..geometry.triangles.len() {
            let vertices = geometry.triangle(index);
            let low = to_bvh(vertices[0].min(vertices[1]).min(vertices[2]));
            let high = to_bvh(vertices[0].max(vertices[1]).max(vertices[2]));
            boxes.push(Aabb::new(low - margin, high + margin));
            all.push(Primitive::Triangle(vertices));
        }
        for sphere in &geometry.spheres {
            let extent = Vec3::splat(sphere.radius);
            let low = to_bvh(sphere.center - extent);
            let high = to_bvh(sphere.center + extent);
            boxes.push(Aabb::new(low - margin, high + margin));
            all.push(Primitive::Sphere(*sphere));
        }
        let mut build_time = std::time::Duration::ZERO;
        let tree = obvhs::cwbvh::builder::build_cwbvh(&boxes, params, &mut build_time);
        let ids: Vec<u32> = tree.primitive_indices.clone();
        let primitives = ids.iter().map(|&id| all[id as usize]).collect();
        Ok(Bvh {
            tree,
            primitives,
            ids,
            center,
            scale,
        })
    }

    /// The obvhs ray for `ray` and the factor mapping world `t` to BVH-space `t'`.
    #[inline]
    fn bvh_ray(&self, ray: &Ray) -> (ObvhsRay, f32) {
        let largest = ray.direction.abs().max_element();
        // k = 2^(−floor(log2 largest)): exact scaling, largest component in [1, 2).
        let exponent = ((largest.to_bits() >> 23) & 0xff) as i32 - 127;
        let k = f32::from_bits(((127 - exponent.clamp(-126, 126)) as u32) << 23);
        // `+ 0.0` turns −0.0 into +0.0: obvhs picks near/far planes by `d < 0`, so a
        // −0.0 component with a −∞ inverse would invert that slab.
        let direction = Vec3A::from(ray.direction * k + Vec3::ZERO);
        let inverse = Vec3A::ONE / direction;
        let inverse = inverse.clamp(Vec3A::splat(-MAX_INVERSE), Vec3A::splat(MAX_INVERSE));
        let factor = self.scale / k;
        let bvh_ray = ObvhsRay {
            origin: Vec3A::from((ray.origin - self.center) * self.scale),
            direction,
            inv_direction: inverse,
            tmin: 0.0,
            tmax: ray.t_max * factor,
        };
        (bvh_ray, factor)
    }

    /// Does `ray` (prepared as `sheared`) hit primitive slot `slot` in `(0, ray.t_max]`?
    #[inline(always)]
    fn intersect_slot(&self, ray: &Ray, sheared: &ShearedRay, slot: usize) -> Option<Hit> {
        match self.primitives[slot] {
            Primitive::Triangle([v0, v1, v2]) => {
                sheared.intersect(ray.t_max, v0, v1, v2).map(|hit| Hit {
                    t: hit.t,
                    primitive: self.ids[slot],
                    u: hit.u,
                    v: hit.v,
                })
            }
            Primitive::Sphere(sphere) => {
                intersect_sphere(ray, sphere.center, sphere.radius).map(|t| Hit {
                    t,
                    primitive: self.ids[slot],
                    u: 0.0,
                    v: 0.0,
                })
            }
        }
    }

    /// Occlusion of one segment (early exit on the first hit).
    #[inline]
    pub fn occluded1(&self, segment: &Ray) -> bool {
        if !is_traceable(segment) {
            return false;
        }
        let (bvh_ray, _) = self.bvh_ray(segment);
        let sheared = ShearedRay::new(segment);
        !self.tree.ray_traverse_miss(bvh_ray, |_, slot| {
            if self.intersect_slot(segment, &sheared, slot).is_some() {
                f32::NEG_INFINITY
            } else {
                f32::INFINITY
            }
        })
    }
}

impl Intersector for Bvh {
    fn name(&self) -> &'static str {
        "bvh"
    }

    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        if !is_traceable(ray) {
            return None;
        }
        let (bvh_ray, factor) = self.bvh_ray(ray);
        let mut query = *ray;
        let sheared = ShearedRay::new(ray);
        let mut best: Option<Hit> = None;
        let mut record = RayHit::none();
        self.tree.ray_traverse(bvh_ray, &mut record, |_, slot| {
            match self.intersect_slot(&query, &sheared, slot) {
                Some(hit) => {
                    query.t_max = hit.t;
                    best = Some(hit);
                    // Round the pruning bound up so that no box touching the hit is culled.
                    (hit.t * factor) * (1.0 + f32::EPSILON)
                }
                None => f32::INFINITY,
            }
        });
        best
    }
}

impl Visibility for Bvh {
    fn name(&self) -> &str {
        "bvh"
    }

    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
        assert_eq!(segments.len(), occluded.len(), "one answer per segment");
        for (segment, answer) in segments.iter().zip(occluded.iter_mut()) {
            *answer = self.occluded1(segment);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad_and_sphere(scale: f32) -> Geometry {
        Geometry {
            positions: vec![
                Vec3::new(-1.0, -1.0, 0.0) * scale,
                Vec3::new(1.0, -1.0, 0.0) * scale,
                Vec3::new(1.0, 1.0, 0.0) * scale,
                Vec3::new(-1.0, 1.0, 0.0) * scale,
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            spheres: vec![Sphere {
                center: Vec3::new(0.0, 0.0, 5.0) * scale,
                radius: scale,
            }],
        }
    }

    #[test]
    fn closest_hits_match_closed_forms_across_scales() {
        for scale in [1e-4f32, 1.0, 1e4] {
            let bvh = Bvh::build(&quad_and_sphere(scale)).unwrap();
            let down = Ray::new(Vec3::new(0.5, -0.25, 2.0) * scale, -Vec3::Z);
            let hit = bvh.intersect(&down).unwrap();
            assert!((hit.t / scale - 2.0).abs() < 1e-5, "scale {scale}");
            assert_eq!(hit.primitive, 0);
            let up = Ray::new(Vec3::new(0.0, 0.0, 2.0) * scale, Vec3::Z);
            let hit = bvh.intersect(&up).unwrap();
            assert_eq!(hit.primitive, 2, "spheres follow the triangles");
            assert!((hit.t / scale - 2.0).abs() < 1e-5);
            // Axis-aligned direction (zero components) from inside the sphere.
            let inside = Ray::new(Vec3::new(0.0, 0.0, 5.0) * scale, -Vec3::X);
            assert!((bvh.intersect(&inside).unwrap().t / scale - 1.0).abs() < 1e-5);
            let short = Ray::with_t_max(down.origin, down.direction, 1.5 * scale);
            assert!(!bvh.occluded1(&short));
            assert!(bvh.occluded1(&Ray::with_t_max(down.origin, down.direction, 2.5 * scale)));
        }
    }

    #[test]
    fn tiny_and_huge_direction_lengths() {
        let bvh = Bvh::build(&quad_and_sphere(1.0)).unwrap();
        for length in [1e-30f32, 1e-6, 1.0, 1e6, 1e15] {
            let ray = Ray::new(Vec3::new(0.5, -0.25, 2.0), Vec3::new(0.0, 0.0, -length));
            let hit = bvh.intersect(&ray).expect("hit");
            assert!((hit.t * length - 2.0).abs() < 1e-5, "length {length}");
        }
    }

    #[test]
    fn empty_and_infinite_geometry_are_input_errors() {
        assert_eq!(
            Bvh::build(&Geometry::default()).err().unwrap().exit_code(),
            2
        );
        let mut bad = quad_and_sphere(1.0);
        bad.positions[1].x = f32::INFINITY;
        assert_eq!(Bvh::build(&bad).err().unwrap().exit_code(), 2);
        let mut bad = quad_and_sphere(1.0);
        bad.spheres[0].radius = -1.0;
        assert_eq!(Bvh::build(&bad).err().unwrap().exit_code(), 2);
    }
}
