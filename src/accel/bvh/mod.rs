//! Pure-Rust BVH back end: two 8-wide trees, one over the occluder's triangles
//! and one over its spheres. obvhs 0.4 builds a binary tree (PLOC, then
//! reinsertion); [`collapse`] turns it into the uncompressed 8-wide layout of
//! [`wide`] with exact `f32` boxes by a surface-area dynamic programme; the
//! triangle tree's leaves hold [`leaves::TrianglePacket`]s of four triangles in
//! structure-of-arrays form. [`traverse`] walks a tree with a conservative 8-lane
//! slab test, a batch of segments per call; leaves run the watertight triangle
//! test on four lanes at once ([`leaves`], lane for lane the answers of the
//! scalar test in [`crate::accel::primitives`]) and the stable sphere test.
//!
//! Everything is in world space. Primitive boxes are the exact `f32` bounds of
//! their vertices (a sphere's `centre ± radius`), inflated by
//! [`BOX_MARGIN`]` · half_diagonal` of the geometry (at least 1e-20) and then one
//! ulp outwards; the slab test's own rounding is covered by a slack relative to the
//! distance along the ray ([`traverse`]), so no box the ray touches is culled at
//! any distance. Primitive tests run on the original ray, so box numerics can only
//! cost time, never change an answer. Closest hits break ties of equal `t` towards
//! the larger primitive id, so they do not depend on the tree (brute force's
//! rule). The binary tree is built from the boxes mapped to a fixed-size frame
//! (`(x − c)·s`, [`BUILD_RADIUS`]): obvhs's builder quantises and sorts in `f32`,
//! and the frame keeps that independent of the scene's scale.

pub mod collapse;
pub mod leaves;
pub mod traverse;
pub mod validate;
pub mod wide;

use crate::accel::primitives::intersect_sphere;
use crate::accel::{Hit, Intersector};
use crate::geometry::Ray;
use crate::scene::{Geometry, Sphere};
use crate::visibility::Visibility;
use crate::Result;
use collapse::CollapseCosts;
use glam::{Vec3, Vec3A};
use leaves::{PacketRay, TrianglePacket, LANES};
use obvhs::aabb::Aabb;
pub use obvhs::BvhBuildParams;
use std::ops::Range;
use traverse::{BoxRay, Kernel, Occluders};
use validate::{is_traceable, validate_geometry};
use wide::WideBvh;

/// Half-extent of the geometry in the frame the topology is built in.
pub const BUILD_RADIUS: f32 = 1e4;
/// Inflation of every primitive box, relative to the geometry's half-diagonal.
pub const BOX_MARGIN: f32 = 1e-6;
/// About the size of a core's L2 cache. A triangle tree expected to be larger
/// is *large*: it is collapsed with [`LARGE_TREE_COSTS`] (bigger leaves, fewer
/// nodes: its node visits are cache misses) and its traversals prefetch the
/// inner children they are about to visit; smaller trees use
/// [`SMALL_TREE_COSTS`] and skip the prefetches (see `docs/bvh.md`).
pub const CACHE_BYTES: usize = 1 << 20;
/// Collapse costs of trees that stay in the cache.
pub const SMALL_TREE_COSTS: CollapseCosts = CollapseCosts {
    node: 1.0,
    packet: 0.2,
    max_leaf_packets: 2,
};
/// Collapse costs of trees that do not.
pub const LARGE_TREE_COSTS: CollapseCosts = CollapseCosts {
    node: 1.0,
    packet: 0.1,
    max_leaf_packets: 8,
};
/// Collapse costs of sphere trees (an item is one sphere).
const SPHERE_COSTS: CollapseCosts = CollapseCosts {
    node: 1.0,
    packet: 0.3,
    max_leaf_packets: 4,
};
/// Smallest absolute inflation (see [`traverse`] for why it must exceed 2⁻⁶⁷).
const MIN_MARGIN: f32 = 1e-20;

/// The triangles: their tree, whose leaves are ranges of packets.
struct TriangleTree {
    tree: WideBvh,
    /// Leaves' triangles, four to a packet, in leaf order.
    packets: Vec<TrianglePacket>,
    /// Triangle id of each lane of each packet.
    ids: Vec<[u32; LANES]>,
}

/// The spheres: their tree (obvhs's binary tree collapsed like the triangles',
/// a leaf item being one sphere), whose leaves are ranges of `spheres`.
struct SphereTree {
    tree: WideBvh,
    /// Spheres in leaf order.
    spheres: Vec<Sphere>,
    /// Primitive id of each entry of `spheres` (they follow the triangles).
    ids: Vec<u32>,
}

/// Two 8-wide BVHs over the occluder: one over its triangles, one over its
/// spheres (either may be absent).
pub struct Bvh {
    triangles: Option<TriangleTree>,
    spheres: Option<SphereTree>,
    kernel: Kernel,
}

/// Sizes of a [`Bvh`] ([`Bvh::summary`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BvhSummary {
    /// Wide nodes of both trees.
    pub nodes: usize,
    /// Triangle packets (leaf items of the triangle tree).
    pub packets: usize,
    /// Mean number of distinct triangles per packet (at most 4).
    pub triangles_per_packet: f64,
    /// Depth of the triangle tree.
    pub depth: usize,
    /// Mean slots in use per node of the triangle tree (at most 8).
    pub slots_per_node: f64,
    /// Bytes of nodes, packets, ids and spheres.
    pub bytes: usize,
}

/// The inflated world-space box of `low..high`.
fn inflated(low: Vec3, high: Vec3, margin: f32) -> Aabb {
    let low = (low - Vec3::splat(margin)).to_array().map(f32::next_down);
    let high = (high + Vec3::splat(margin)).to_array().map(f32::next_up);
    Aabb::new(Vec3A::from_array(low), Vec3A::from_array(high))
}

/// The inflated box of a triangle.
fn triangle_box([a, b, c]: [Vec3; 3], margin: f32) -> Aabb {
    inflated(a.min(b).min(c), a.max(b).max(c), margin)
}

/// The inflated box of a sphere.
fn sphere_box(sphere: &Sphere, margin: f32) -> Aabb {
    let extent = Vec3::splat(sphere.radius);
    inflated(sphere.center - extent, sphere.center + extent, margin)
}

/// The fixed-size frame the topology is built in: `(x − center)·scale`.
#[derive(Clone, Copy)]
struct Frame {
    center: Vec3A,
    scale: f32,
    margin: f32,
}

impl Frame {
    fn new(geometry: &Geometry) -> Frame {
        let bounds = geometry.bounds();
        let half_diagonal = bounds.half_diagonal();
        let scale = if half_diagonal > 0.0 && (BUILD_RADIUS / half_diagonal).is_finite() {
            BUILD_RADIUS / half_diagonal
        } else {
            1.0
        };
        Frame {
            center: Vec3A::from(bounds.center()),
            scale,
            margin: (BOX_MARGIN * half_diagonal).max(MIN_MARGIN),
        }
    }

    /// `boxes` (world space) mapped to the frame.
    fn map(&self, boxes: &[Aabb]) -> Vec<Aabb> {
        boxes
            .iter()
            .map(|b| {
                Aabb::new(
                    (b.min - self.center) * self.scale,
                    (b.max - self.center) * self.scale,
                )
            })
            .collect()
    }

    /// obvhs's binary tree over `boxes` (world space): PLOC, then reinsertion.
    fn binary(&self, boxes: &[Aabb], params: BvhBuildParams) -> obvhs::bvh2::Bvh2 {
        let mut bvh2 = obvhs::ploc::PlocBuilder::with_capacity(boxes.len()).build(
            params.ploc_search_distance,
            &self.map(boxes),
            (0..boxes.len() as u32).collect(),
            params.sort_precision,
            params.search_depth_threshold,
        );
        obvhs::bvh2::reinsertion::ReinsertionOptimizer::default().run(
            &mut bvh2,
            params.reinsertion_batch_ratio,
            None,
        );
        bvh2
    }
}

impl TriangleTree {
    /// The tree over `geometry`'s triangles: obvhs's binary tree collapsed to
    /// eight wide with leaves of one packet ([`collapse`]).
    fn build(geometry: &Geometry, frame: &Frame, params: BvhBuildParams) -> Result<TriangleTree> {
        let boxes: Vec<Aabb> = (0..geometry.triangles.len())
            .map(|index| triangle_box(geometry.triangle(index), frame.margin))
            .collect();
        let large = Self::is_large(geometry.triangles.len());
        let costs = if large {
            LARGE_TREE_COSTS
        } else {
            SMALL_TREE_COSTS
        };
        let bvh2 = frame.binary(&boxes, params);
        let collapsed = collapse::collapse(&bvh2, &boxes, LANES, costs)?;
        let mut packets = Vec::with_capacity(collapsed.items.len());
        let mut ids = Vec::with_capacity(collapsed.items.len());
        for members in &collapsed.items {
            let triangles: Vec<[Vec3; 3]> = members
                .iter()
                .map(|&id| geometry.triangle(id as usize))
                .collect();
            packets.push(TrianglePacket::new(&triangles));
            ids.push(std::array::from_fn(|lane| {
                members[lane.min(members.len() - 1)]
            }));
        }
        let mut tree = collapsed.tree;
        tree.prefetch = large;
        Ok(TriangleTree { tree, packets, ids })
    }

    /// Whether a tree over `triangles` triangles is expected to outgrow a
    /// core's cache ([`CACHE_BYTES`]; about 48 bytes per triangle in packets,
    /// ids and nodes).
    fn is_large(triangles: usize) -> bool {
        triangles.saturating_mul(48) > CACHE_BYTES
    }

    /// Update `best` with a closer hit of `ray`, if any (ties: the larger id).
    fn closest(&self, kernel: Kernel, ray: &Ray, box_ray: &BoxRay, best: &mut Option<Hit>) {
        let packet_ray = PacketRay::new(ray);
        let mut t_max = ray.t_max;
        traverse::closest(&self.tree, kernel, box_ray, |range| {
            let mut closer = None;
            for index in range {
                let hits = packet_ray.hits(&self.packets[index], t_max);
                let mut lanes = hits.mask;
                while lanes != 0 {
                    let lane = lanes.trailing_zeros() as usize & (LANES - 1);
                    lanes &= lanes - 1;
                    let hit = Hit {
                        t: hits.t[lane],
                        primitive: self.ids[index][lane],
                        u: hits.u[lane],
                        v: hits.v[lane],
                    };
                    if replaces(best, &hit) {
                        *best = Some(hit);
                        t_max = hit.t;
                        closer = Some(hit.t);
                    }
                }
            }
            closer
        });
    }
}

impl Occluders for TriangleTree {
    /// The segment prepared for packet tests at its first leaf: about half of
    /// Algorithm-1 rays reach none.
    type State = Option<PacketRay>;

    /// Does a triangle of the packets `leaf` give a hit with `0 < t ≤ t_max`?
    #[inline(always)]
    fn any_hit(&self, state: &mut Option<PacketRay>, segment: &Ray, leaf: Range<usize>) -> bool {
        let ray = match state {
            Some(ray) => *ray,
            None => *state.insert(PacketRay::new(segment)),
        };
        // A plain loop: iterator adaptors here were left out of line.
        for index in leaf {
            if ray.hits(&self.packets[index], segment.t_max).mask != 0 {
                return true;
            }
        }
        false
    }
}

impl Occluders for SphereTree {
    type State = ();

    #[inline]
    fn any_hit(&self, _: &mut (), segment: &Ray, leaf: Range<usize>) -> bool {
        self.spheres[leaf]
            .iter()
            .any(|sphere| intersect_sphere(segment, sphere.center, sphere.radius).is_some())
    }
}

/// Does `hit` replace `best` as the closest hit? A smaller `t`, or the same
/// `t` on a primitive with a larger id: brute force's answer (the last of the
/// nearest hits in id order), whatever order the leaves are visited in.
#[inline(always)]
fn replaces(best: &Option<Hit>, hit: &Hit) -> bool {
    match best {
        None => true,
        Some(best) => hit.t < best.t || (hit.t == best.t && hit.primitive > best.primitive),
    }
}

impl SphereTree {
    fn build(geometry: &Geometry, frame: &Frame, params: BvhBuildParams) -> Result<SphereTree> {
        let boxes: Vec<Aabb> = geometry
            .spheres
            .iter()
            .map(|sphere| sphere_box(sphere, frame.margin))
            .collect();
        let bvh2 = frame.binary(&boxes, params);
        let collapsed = collapse::collapse(&bvh2, &boxes, 1, SPHERE_COSTS)?;
        let order: Vec<u32> = collapsed.items.iter().map(|item| item[0]).collect();
        let first_id = geometry.triangles.len() as u32;
        Ok(SphereTree {
            tree: collapsed.tree,
            spheres: order
                .iter()
                .map(|&i| geometry.spheres[i as usize])
                .collect(),
            ids: order.iter().map(|&i| first_id + i).collect(),
        })
    }

    /// Update `best` with a closer hit of `ray`, if any (ties: the larger id).
    fn closest(&self, kernel: Kernel, ray: &Ray, box_ray: &BoxRay, best: &mut Option<Hit>) {
        let mut query = *ray;
        if let Some(hit) = best {
            query.t_max = hit.t;
        }
        let mut box_ray = *box_ray;
        box_ray.t_max = query.t_max * box_ray.to_box;
        traverse::closest(&self.tree, kernel, &box_ray, |range| {
            let mut closer = None;
            for slot in range {
                let sphere = self.spheres[slot];
                if let Some(t) = intersect_sphere(&query, sphere.center, sphere.radius) {
                    let hit = Hit {
                        t,
                        primitive: self.ids[slot],
                        u: 0.0,
                        v: 0.0,
                    };
                    if replaces(best, &hit) {
                        *best = Some(hit);
                        query.t_max = t;
                        closer = Some(t);
                    }
                }
            }
            closer
        });
    }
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
        let frame = Frame::new(geometry);
        let triangles = match geometry.triangles.is_empty() {
            true => None,
            false => Some(TriangleTree::build(geometry, &frame, params)?),
        };
        let spheres = match geometry.spheres.is_empty() {
            true => None,
            false => Some(SphereTree::build(geometry, &frame, params)?),
        };
        Ok(Bvh {
            triangles,
            spheres,
            kernel: Kernel::detect(),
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

    /// Mean wide nodes visited and packets tested per segment by the any-hit
    /// traversal of the triangle tree (the portable kernel, which visits the
    /// same nodes as every other).
    pub fn occlusion_work(&self, segments: &[Ray]) -> (f64, f64) {
        let Some(triangles) = &self.triangles else {
            return (0.0, 0.0);
        };
        let (mut nodes, mut packets) = (0usize, 0usize);
        let mut stack = vec![std::mem::MaybeUninit::uninit(); 7 * triangles.tree.depth + 1];
        for segment in segments.iter().filter(|s| is_traceable(s)) {
            let ray = BoxRay::new(segment);
            let mut state = None;
            traverse::occluded_counting(&triangles.tree, &ray, &mut stack, &mut nodes, |leaf| {
                packets += leaf.len();
                triangles.any_hit(&mut state, segment, leaf)
            });
        }
        let count = segments.len().max(1) as f64;
        (nodes as f64 / count, packets as f64 / count)
    }

    /// Sizes of the trees (the build's shape, for reports).
    pub fn summary(&self) -> BvhSummary {
        let triangles = self.triangles.as_ref();
        let spheres = self.spheres.as_ref();
        let nodes = triangles.map_or(0, |t| t.tree.nodes().len())
            + spheres.map_or(0, |s| s.tree.nodes().len());
        let packets = triangles.map_or(0, |t| t.packets.len());
        // Unused lanes repeat the last triangle of their packet.
        let lanes_used = triangles.map_or(0, |t| {
            t.ids
                .iter()
                .map(|ids| 1 + ids.windows(2).filter(|pair| pair[0] != pair[1]).count())
                .sum()
        });
        BvhSummary {
            nodes,
            packets,
            triangles_per_packet: lanes_used as f64 / packets.max(1) as f64,
            depth: triangles.map_or(0, |t| t.tree.depth),
            slots_per_node: triangles.map_or(0.0, |t| {
                let nodes = t.tree.nodes();
                let used: u32 = nodes
                    .iter()
                    .map(|n| (n.leaves | n.inner).count_ones())
                    .sum();
                f64::from(used) / nodes.len().max(1) as f64
            }),
            bytes: nodes * std::mem::size_of::<wide::WideNode>()
                + packets * (std::mem::size_of::<TrianglePacket>() + 4 * LANES)
                + spheres.map_or(0, |s| s.spheres.len() * (std::mem::size_of::<Sphere>() + 4)),
        }
    }

    /// Check the trees' invariants ([`WideBvh::validate`]) against fresh
    /// primitive boxes, and that every primitive sits in a leaf under its own
    /// id; describes the first violation.
    pub fn validate(&self, geometry: &Geometry) -> std::result::Result<(), String> {
        let margin = Frame::new(geometry).margin;
        let mut seen = vec![false; geometry.primitive_count()];
        if let Some(triangles) = &self.triangles {
            let mut boxes = Vec::with_capacity(triangles.packets.len());
            for (packet, ids) in triangles.packets.iter().zip(&triangles.ids) {
                let mut union = Aabb::empty();
                for (lane, &id) in ids.iter().enumerate() {
                    let triangle = packet.triangle(lane);
                    if geometry.triangles.get(id as usize).is_none()
                        || geometry.triangle(id as usize) != triangle
                    {
                        return Err(format!("a packet lane is not triangle {id}"));
                    }
                    seen[id as usize] = true;
                    union = union.union(&triangle_box(triangle, margin));
                }
                boxes.push(union);
            }
            triangles.tree.validate(&boxes)?;
        }
        if let Some(spheres) = &self.spheres {
            let boxes: Vec<Aabb> = spheres
                .spheres
                .iter()
                .map(|sphere| sphere_box(sphere, margin))
                .collect();
            spheres.ids.iter().for_each(|&id| seen[id as usize] = true);
            spheres.tree.validate(&boxes)?;
        }
        match seen.iter().position(|&s| !s) {
            Some(missing) => Err(format!("primitive {missing} is in no leaf")),
            None => Ok(()),
        }
    }

    /// Occlusion of one segment (early exit on the first hit).
    #[inline]
    pub fn occluded1(&self, segment: &Ray) -> bool {
        let mut answer = [false];
        self.occluded_batch(std::slice::from_ref(segment), &mut answer);
        answer[0]
    }

    /// Occlusion of every segment: the triangles' tree for all of them, then
    /// the spheres' for those it left unoccluded.
    fn occluded_batch(&self, segments: &[Ray], occluded: &mut [bool]) {
        match &self.triangles {
            Some(triangles) => traverse::occluded_batch(
                &triangles.tree,
                self.kernel,
                triangles,
                segments,
                occluded,
            ),
            None => occluded.fill(false),
        }
        if let Some(spheres) = &self.spheres {
            for (segment, answer) in segments.iter().zip(occluded.iter_mut()) {
                if !*answer {
                    let mut sphere_answer = [false];
                    traverse::occluded_batch(
                        &spheres.tree,
                        self.kernel,
                        spheres,
                        std::slice::from_ref(segment),
                        &mut sphere_answer,
                    );
                    *answer = sphere_answer[0];
                }
            }
        }
    }
}

impl Intersector for Bvh {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        if !is_traceable(ray) {
            return None;
        }
        let box_ray = BoxRay::new(ray);
        let mut best = None;
        if let Some(triangles) = &self.triangles {
            triangles.closest(self.kernel, ray, &box_ray, &mut best);
        }
        if let Some(spheres) = &self.spheres {
            spheres.closest(self.kernel, ray, &box_ray, &mut best);
        }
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
        self.occluded_batch(segments, occluded);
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
            assert!(bvh.triangles.as_ref().unwrap().tree.depth >= 1);
        }
        // Moving one vertex outside its leaf's box must be reported.
        let geometry = triangle_soup(500);
        let mut moved = geometry.clone();
        moved.positions[7] += Vec3::splat(3.0);
        let mut shifted = Bvh::build(&geometry).unwrap();
        let triangles = shifted.triangles.as_mut().unwrap();
        for (packet, ids) in triangles.packets.iter_mut().zip(&triangles.ids) {
            let members: Vec<[Vec3; 3]> =
                ids.iter().map(|&id| moved.triangle(id as usize)).collect();
            *packet = TrianglePacket::new(&members);
        }
        assert!(shifted.validate(&moved).unwrap_err().contains("slot"));
        // A lane that holds another triangle than its id says is caught too.
        let mut swapped = Bvh::build(&geometry).unwrap();
        swapped.triangles.as_mut().unwrap().ids[0][0] ^= 1;
        assert!(swapped.validate(&geometry).is_err());
    }

    /// Random segments and rays around the unit cube, with invalid and
    /// untraceable ones mixed in.
    fn mixed_rays(count: usize) -> Vec<Ray> {
        let mut rng = crate::sampling::rng::stream(4, crate::sampling::rng::Domain::Evaluation, 2);
        let mut uniform = || crate::sampling::rng::uniform_f32(&mut rng) * 2.0 - 1.0;
        (0..count)
            .map(|i| {
                let origin = Vec3::new(uniform(), uniform(), uniform()) * 2.0 + Vec3::splat(0.5);
                // Towards a point of the unit cube, where the geometry is.
                let target = Vec3::new(uniform(), uniform(), uniform()) * 0.5 + Vec3::splat(0.5);
                let direction = target - origin;
                match i % 13 {
                    0 => Ray::new(Vec3::new(f32::NAN, 0.0, 0.0), direction),
                    1 => Ray::new(origin, Vec3::ZERO),
                    2 => Ray::new(Vec3::splat(2e18), direction),
                    3 => Ray::with_t_max(origin, direction, -1.0),
                    _ if i % 3 == 0 => Ray::with_t_max(origin, direction, uniform().abs()),
                    _ => Ray::new(origin, direction),
                }
            })
            .collect()
    }

    #[test]
    fn every_level_answers_as_brute_force_in_batches_and_one_by_one() {
        use crate::accel::brute::BruteForce;
        use crate::support::isa::{available_levels, with_isa};
        let mut geometry = triangle_soup(300);
        geometry.spheres = vec![
            Sphere {
                center: Vec3::splat(0.5),
                radius: 0.1,
            },
            Sphere {
                center: Vec3::new(1.2, 0.5, 0.5),
                radius: 0.3,
            },
        ];
        let brute = BruteForce::new(&geometry);
        let rays = mixed_rays(6000);
        let mut expected = vec![false; rays.len()];
        brute.occluded(&rays, &mut expected);
        let hits = expected.iter().filter(|&&h| h).count();
        assert!(hits > 1000 && hits < 5000, "{hits} occluded: a weak test");
        for level in available_levels() {
            let bvh = with_isa(level, || Bvh::build(&geometry).unwrap());
            assert_eq!(bvh.kernel(), Kernel::for_level(level));
            let mut batch = vec![true; rays.len()];
            bvh.occluded(&rays, &mut batch);
            assert_eq!(batch, expected, "{level:?}: batch");
            for (ray, &answer) in rays.iter().zip(&expected).step_by(5) {
                assert_eq!(bvh.occluded1(ray), answer, "{level:?}: {ray:?}");
                assert_eq!(
                    bvh.intersect(ray),
                    brute.intersect(ray),
                    "{level:?}: {ray:?}"
                );
            }
        }
    }

    #[test]
    fn large_trees_answer_as_brute_force_at_every_level() {
        use crate::accel::brute::BruteForce;
        use crate::support::isa::{available_levels, with_isa};
        // Small triangles scattered in the unit cube, enough for a large tree.
        let mut rng = crate::sampling::rng::stream(6, crate::sampling::rng::Domain::Evaluation, 3);
        let mut uniform = || crate::sampling::rng::uniform_f32(&mut rng);
        let count = 30_000;
        assert!(TriangleTree::is_large(count));
        let positions: Vec<Vec3> = (0..count)
            .flat_map(|_| {
                let centre = Vec3::new(uniform(), uniform(), uniform());
                let mut corner =
                    || centre + (Vec3::new(uniform(), uniform(), uniform()) - 0.5) * 0.04;
                [corner(), corner(), corner()]
            })
            .collect();
        let geometry = Geometry {
            positions,
            triangles: (0..count as u32)
                .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
                .collect(),
            spheres: Vec::new(),
        };
        let brute = BruteForce::new(&geometry);
        let rays = mixed_rays(400);
        let mut expected = vec![false; rays.len()];
        brute.occluded(&rays, &mut expected);
        let hits = expected.iter().filter(|&&h| h).count();
        assert!(hits > 50 && hits < 350, "{hits} occluded: a weak test");
        for level in available_levels() {
            let bvh = with_isa(level, || Bvh::build(&geometry).unwrap());
            assert!(bvh.triangles.as_ref().unwrap().tree.prefetch);
            assert_eq!(bvh.validate(&geometry), Ok(()));
            let mut batch = vec![true; rays.len()];
            bvh.occluded(&rays, &mut batch);
            assert_eq!(batch, expected, "{level:?}");
            for ray in rays.iter().step_by(4) {
                assert_eq!(
                    bvh.intersect(ray),
                    brute.intersect(ray),
                    "{level:?}: {ray:?}"
                );
            }
        }
    }

    #[test]
    fn ties_go_to_the_larger_id_as_in_brute_force() {
        use crate::accel::brute::BruteForce;
        // Three coincident copies of a quad's triangles and a sphere touching
        // the plane: equal t on different primitives.
        let mut geometry = quad_and_sphere(1.0);
        geometry.triangles = [[0, 1, 2], [0, 2, 3]].repeat(3);
        geometry.spheres[0] = Sphere {
            center: Vec3::new(0.5, -0.5, -1.0),
            radius: 1.0,
        };
        let bvh = Bvh::build(&geometry).unwrap();
        let brute = BruteForce::new(&geometry);
        for (x, y) in [(0.5, -0.25), (-0.5, 0.25), (0.5, -0.5), (0.1, -0.7)] {
            let ray = Ray::new(Vec3::new(x, y, 2.0), -Vec3::Z);
            let expected = brute.intersect(&ray).unwrap();
            assert!(expected.primitive >= 4, "{expected:?}");
            assert_eq!(bvh.intersect(&ray), Some(expected), "{ray:?}");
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
