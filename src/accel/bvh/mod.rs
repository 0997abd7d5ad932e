//! Pure-Rust BVH back end: obvhs 0.4 builds the tree (PLOC, reinsertion, and its
//! SAH-driven collapse into a compressed wide BVH, Ylitie et al. 2017), which
//! [`wide`] turns into an uncompressed 8-wide layout with exact `f32` boxes;
//! [`traverse`] walks it with a conservative 8-lane slab test and runs the shared
//! watertight triangle test (its per-ray part, [`ShearedRay`], computed once per
//! ray) and the stable sphere test of [`crate::accel::primitives`] on the leaves.
//!
//! Everything is in world space. Primitive boxes are the exact `f32` bounds of
//! their vertices (a sphere's `centre ± radius`), inflated by
//! [`BOX_MARGIN`]` · half_diagonal` of the geometry (at least 1e-20) and then one
//! ulp outwards; the slab test's own rounding is covered by a slack relative to the
//! distance along the ray ([`traverse`]), so no box the ray touches is culled at
//! any distance. Primitive tests run on the original ray, so box numerics can only
//! cost time, never change an answer. The tree's topology is built from the boxes
//! mapped to a fixed-size frame (`(x − c)·s`, [`BUILD_RADIUS`]): obvhs's builder
//! quantises and sorts in `f32`, and the frame keeps that independent of the
//! scene's scale.

pub mod leaves;
pub mod traverse;
pub mod validate;
pub mod wide;

use crate::accel::primitives::intersect_sphere;
use crate::accel::primitives::ShearedRay;
use crate::accel::{Hit, Intersector};
use crate::geometry::Ray;
use crate::scene::{Geometry, Sphere};
use crate::visibility::Visibility;
use crate::Result;
use glam::{Vec3, Vec3A};
use obvhs::aabb::Aabb;
pub use obvhs::BvhBuildParams;
use traverse::{BoxRay, Kernel};
use validate::{is_traceable, validate_geometry};
use wide::WideBvh;

/// Half-extent of the geometry in the frame the topology is built in.
pub const BUILD_RADIUS: f32 = 1e4;
/// Inflation of every primitive box, relative to the geometry's half-diagonal.
pub const BOX_MARGIN: f32 = 1e-6;
/// Smallest absolute inflation (see [`traverse`] for why it must exceed 2⁻⁶⁷).
const MIN_MARGIN: f32 = 1e-20;

/// One primitive in BVH leaf order.
#[derive(Clone, Copy, Debug)]
enum Primitive {
    /// A triangle's three world-space vertices.
    Triangle([Vec3; 3]),
    /// An analytic sphere.
    Sphere(Sphere),
}

/// An 8-wide BVH over the occluder.
pub struct Bvh {
    tree: WideBvh,
    kernel: Kernel,
    /// Primitives in leaf order (cache locality).
    primitives: Vec<Primitive>,
    /// Primitive id (triangles first, then spheres) of each entry of `primitives`.
    ids: Vec<u32>,
}

/// The inflated world-space box of `low..high`.
fn inflated(low: Vec3, high: Vec3, margin: f32) -> Aabb {
    let low = (low - Vec3::splat(margin)).to_array().map(f32::next_down);
    let high = (high + Vec3::splat(margin)).to_array().map(f32::next_up);
    Aabb::new(Vec3A::from_array(low), Vec3A::from_array(high))
}

impl Bvh {
    /// Build a BVH over `geometry` with obvhs's `slow_build` parameters (wider PLOC
    /// search, more reinsertion; see `docs/bvh.md` for the measurements).
    /// Empty or invalid geometry is [`crate::Error::Input`].
    pub fn build(geometry: &Geometry) -> Result<Bvh> {
        Bvh::build_with(geometry, BvhBuildParams::slow_build())
    }

    /// Build with explicit obvhs parameters (`pre_split` is ignored: primitives are
    /// boxes, not triangles).
    pub fn build_with(geometry: &Geometry, params: BvhBuildParams) -> Result<Bvh> {
        validate_geometry(geometry)?;
        let bounds = geometry.bounds();
        let half_diagonal = bounds.half_diagonal();
        let margin = (BOX_MARGIN * half_diagonal).max(MIN_MARGIN);
        // World boxes for the traversal, and the same boxes in the build frame.
        let mut boxes = Vec::with_capacity(geometry.primitive_count());
        let mut all = Vec::with_capacity(geometry.primitive_count());
        for index in 0..geometry.triangles.len() {
            let vertices = geometry.triangle(index);
            let low = vertices[0].min(vertices[1]).min(vertices[2]);
            let high = vertices[0].max(vertices[1]).max(vertices[2]);
            boxes.push(inflated(low, high, margin));
            all.push(Primitive::Triangle(vertices));
        }
        for sphere in &geometry.spheres {
            let extent = Vec3::splat(sphere.radius);
            boxes.push(inflated(
                sphere.center - extent,
                sphere.center + extent,
                margin,
            ));
            all.push(Primitive::Sphere(*sphere));
        }
        let center = Vec3A::from(bounds.center());
        let scale = if half_diagonal > 0.0 && (BUILD_RADIUS / half_diagonal).is_finite() {
            BUILD_RADIUS / half_diagonal
        } else {
            1.0
        };
        let frame: Vec<Aabb> = boxes
            .iter()
            .map(|b| Aabb::new((b.min - center) * scale, (b.max - center) * scale))
            .collect();
        let mut build_time = std::time::Duration::ZERO;
        let cwbvh = obvhs::cwbvh::builder::build_cwbvh(&frame, params, &mut build_time);
        let ids: Vec<u32> = cwbvh.primitive_indices.clone();
        let leaf_boxes: Vec<Aabb> = ids.iter().map(|&id| boxes[id as usize]).collect();
        let tree = WideBvh::from_cwbvh(&cwbvh, &leaf_boxes)?;
        let primitives = ids.iter().map(|&id| all[id as usize]).collect();
        Ok(Bvh {
            tree,
            kernel: Kernel::detect(),
            primitives,
            ids,
        })
    }

    /// The kernel this tree traverses with (the active instruction set level's
    /// when it was built).
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The same tree traversed with another kernel (tests compare them); a
    /// kernel the CPU cannot run is ignored.
    pub fn with_kernel(mut self, kernel: Kernel) -> Bvh {
        let fastest = Kernel::for_level(crate::support::isa::detected());
        if kernel == Kernel::Portable || kernel == fastest {
            self.kernel = kernel;
        }
        self
    }

    /// Check the tree's invariants ([`WideBvh::validate`]) against fresh
    /// primitive boxes; describes the first violation.
    pub fn validate(&self, geometry: &Geometry) -> std::result::Result<(), String> {
        let margin = (BOX_MARGIN * geometry.bounds().half_diagonal()).max(MIN_MARGIN);
        let boxes: Vec<Aabb> = self
            .primitives
            .iter()
            .map(|primitive| match primitive {
                Primitive::Triangle([a, b, c]) => {
                    inflated(a.min(*b).min(*c), a.max(*b).max(*c), margin)
                }
                Primitive::Sphere(sphere) => {
                    let extent = Vec3::splat(sphere.radius);
                    inflated(sphere.center - extent, sphere.center + extent, margin)
                }
            })
            .collect();
        self.tree.validate(&boxes)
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
        let box_ray = BoxRay::new(segment);
        // Prepared at the first leaf: about half of Algorithm-1 rays reach none.
        let mut sheared = None;
        traverse::occluded(&self.tree, self.kernel, &box_ray, |range| {
            let sheared = sheared.get_or_insert_with(|| ShearedRay::new(segment));
            range
                .into_iter()
                .any(|slot| self.intersect_slot(segment, sheared, slot).is_some())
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
        let box_ray = BoxRay::new(ray);
        let sheared = ShearedRay::new(ray);
        let mut query = *ray;
        let mut best: Option<Hit> = None;
        traverse::closest(&self.tree, self.kernel, &box_ray, |range| {
            let mut closer = None;
            for slot in range {
                if let Some(hit) = self.intersect_slot(&query, &sheared, slot) {
                    query.t_max = hit.t;
                    best = Some(hit);
                    closer = Some(hit.t);
                }
            }
            closer
        });
        best
    }
}

impl Visibility for Bvh {
    fn name(&self) -> &str {
        "bvh"
    }

    fn traces_geometry(&self) -> bool {
        true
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

    /// `count` seeded random triangles in the unit cube.
    fn triangle_soup(count: usize) -> Geometry {
        let mut rng = crate::sampling::rng::stream(9, crate::sampling::rng::Domain::Evaluation, 1);
        let mut uniform = || crate::sampling::rng::uniform_f32(&mut rng);
        let positions: Vec<Vec3> = (0..3 * count)
            .map(|_| Vec3::new(uniform(), uniform(), uniform()))
            .collect();
        let triangles = (0..count as u32)
            .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
            .collect();
        Geometry {
            positions,
            triangles,
            spheres: Vec::new(),
        }
    }

    #[test]
    fn trees_satisfy_their_layout_contract_and_a_broken_one_is_caught() {
        for geometry in [quad_and_sphere(1.0), triangle_soup(5000)] {
            let bvh = Bvh::build(&geometry).unwrap();
            assert_eq!(bvh.validate(&geometry), Ok(()));
            assert!(bvh.tree.depth >= 1);
        }
        // Moving one vertex outside its leaf's box must be reported.
        let geometry = triangle_soup(500);
        let bvh = Bvh::build(&geometry).unwrap();
        let mut moved = geometry.clone();
        moved.positions[7] += Vec3::splat(3.0);
        let mut shifted = Bvh::build(&geometry).unwrap();
        shifted.primitives = bvh
            .ids
            .iter()
            .map(|&id| Primitive::Triangle(moved.triangle(id as usize)))
            .collect();
        assert!(shifted.validate(&moved).is_err());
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
