//! Single-ray traversal of the [`WideBvh`]: a conservative 8-wide slab test per
//! node (AVX2 from [`Isa::Avx2`] up, otherwise a portable loop with the same
//! answers; the tree picks its kernel once, when it is built), any-hit traversal for occlusion and nearest-first traversal for
//! closest hits. The primitive test is a closure on the leaf's primitive range,
//! run on the caller's world-space ray; boxes only decide what gets tested.
//!
//! **Why no box is culled that the ray touches.** Boxes are tested in world space
//! against the ray `o + t'·d'` with `d' = 2^e·d` (exact power-of-two scaling, the
//! largest component in [1, 2)), so `t' = t / 2^e`. Per axis the slab distances
//! are `(plane − o)·(1/d')` with the subtraction, the reciprocal and the product
//! each rounded once: every computed distance is within a relative γ₃ of the true
//! one (Ize, "Robust BVH Ray Traversal", JCGT 2013; pbrt-v4 `Bounds3::IntersectP`),
//! so comparing `t_near ≤ t_far·(1 + 2γ₃)` never rejects a box whose true interval
//! is non-empty. The bound is *relative to the distance along the ray*: it grows
//! with the ray's magnitude, so a ray from 1000 scene radii keeps its grazing hits
//! (issue 13 item 6; tested against Embree in `tests/accel_far_rays.rs`). A zero
//! component gives an infinite reciprocal; `(plane − o)·∞` is ±∞ or, on the plane
//! itself, NaN, and the running maximum/minimum ignore a NaN (`maxps`
//! returns its second operand then), so an unresolved axis never culls. The
//! reciprocal of a component below 2⁻¹²⁸ (relative) overflows to ∞ as if it were
//! zero; the primitive boxes' inflation (at least 1e-20 and one ulp, see
//! [`super::Bvh`]) exceeds the resulting offset of at most 2⁻⁶⁷ absolute.
//! The sign of each component (its bit, so −0.0 counts as negative) picks which of
//! a box's planes is near.

use super::validate::is_traceable;
use super::wide::{unpack_leaf, WideBvh, WideNode, LOWER, UPPER, WIDTH};
use crate::geometry::Ray;
use crate::support::isa::Isa;
use std::mem::MaybeUninit;
use std::ops::Range;

/// `1 + 2γ₃`, the relative slack of the far distance (γₙ = nε/(1 − nε), ε = 2⁻²⁴).
const ROBUST_FAR: f32 = 1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);
/// Entries of the on-stack traversal stack; deeper trees use a heap stack.
pub const STACK_SIZE: usize = 256;

/// A ray prepared for the slab tests.
#[derive(Clone, Copy, Debug)]
pub struct BoxRay {
    /// World-space origin.
    pub origin: [f32; 3],
    /// `1/d'` per axis (±∞ for zero components).
    pub inverse: [f32; 3],
    /// Row of each axis's near plane in [`WideNode::bounds`] (always < 6: the
    /// kernels index rows with it unchecked, so only [`BoxRay::new`] sets it).
    near: [usize; 3],
    /// Row of each axis's far plane (always < 6).
    far: [usize; 3],
    /// `1/2^e`: box-space `t' = t·to_box`.
    pub to_box: f32,
    /// The segment's end in box space.
    pub t_max: f32,
}

impl BoxRay {
    /// Prepare `ray` (finite origin and direction, direction not zero).
    #[inline]
    pub fn new(ray: &Ray) -> BoxRay {
        let [x, y, z] = ray.direction.to_array();
        // `>` rather than `f32::max`: the components are finite, and this is a
        // single instruction.
        let larger = |a: f32, b: f32| if a > b { a } else { b };
        let largest = larger(larger(x.abs(), y.abs()), z.abs());
        // 2^e with e = −floor(log2 largest): the largest component lands in [1, 2).
        let exponent = (((largest.to_bits() >> 23) & 0xff) as i32 - 127).clamp(-126, 126);
        let scale = f32::from_bits(((127 - exponent) as u32) << 23);
        let to_box = f32::from_bits(((127 + exponent) as u32) << 23);
        let direction = [x * scale, y * scale, z * scale];
        let inverse = [1.0 / direction[0], 1.0 / direction[1], 1.0 / direction[2]];
        // A set sign bit (−0.0 included) makes the upper plane the near one.
        let negative = |axis: usize| (direction[axis].to_bits() >> 31) as usize;
        let near = |axis: usize| LOWER + axis + (UPPER - LOWER) * negative(axis);
        let far = |axis: usize| UPPER + axis - (UPPER - LOWER) * negative(axis);
        BoxRay {
            origin: ray.origin.to_array(),
            inverse,
            near: [near(0), near(1), near(2)],
            far: [far(0), far(1), far(2)],
            to_box,
            t_max: ray.t_max * to_box,
        }
    }
}

/// Which children of `node` the ray's interval `[0, t_max]` (box space) may touch,
/// and each child's entry distance; the portable form of the kernel.
#[inline(always)]
fn node_hits_portable(node: &WideNode, ray: &BoxRay, t_max: f32) -> (u32, [f32; WIDTH]) {
    let mut entry = [0.0f32; WIDTH];
    let mut exit = [t_max; WIDTH];
    for axis in 0..3 {
        let (near, far) = (&node.bounds[ray.near[axis]], &node.bounds[ray.far[axis]]);
        for slot in 0..WIDTH {
            let t_near = (near[slot] - ray.origin[axis]) * ray.inverse[axis];
            let t_far = (far[slot] - ray.origin[axis]) * ray.inverse[axis];
            // `>`/`<` are false for NaN, so an unresolved axis keeps the interval.
            entry[slot] = if t_near > entry[slot] {
                t_near
            } else {
                entry[slot]
            };
            exit[slot] = if t_far < exit[slot] {
                t_far
            } else {
                exit[slot]
            };
        }
    }
    let mut mask = 0;
    for slot in 0..WIDTH {
        mask |= ((entry[slot] <= exit[slot] * ROBUST_FAR) as u32) << slot;
    }
    (mask, entry)
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! The node kernel and both traversals compiled for AVX2.
    use super::{BoxRay, WideNode, ROBUST_FAR, WIDTH};
    use std::arch::x86_64::*;
    use std::mem::MaybeUninit;

    /// [`super::node_hits_portable`] on 8 lanes: same operations, same rounding.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub fn node_hits(node: &WideNode, ray: &BoxRay, t_max: f32) -> (u32, __m256) {
        let row = |index: usize| {
            // SAFETY: `index < 6` (`BoxRay::new` only stores rows LOWER/UPPER + axis);
            // rows are 32 bytes apart in a 64-byte aligned node, so each is 32-byte
            // aligned and 8 floats long.
            unsafe { _mm256_load_ps(node.bounds.get_unchecked(index).as_ptr()) }
        };
        let mut entry = _mm256_setzero_ps();
        let mut exit = _mm256_set1_ps(t_max);
        for axis in (0..3).rev() {
            let origin = _mm256_set1_ps(ray.origin[axis]);
            let inverse = _mm256_set1_ps(ray.inverse[axis]);
            let t_near = _mm256_mul_ps(_mm256_sub_ps(row(ray.near[axis]), origin), inverse);
            let t_far = _mm256_mul_ps(_mm256_sub_ps(row(ray.far[axis]), origin), inverse);
            // max/min return their second operand when the first is NaN.
            entry = _mm256_max_ps(t_near, entry);
            exit = _mm256_min_ps(t_far, exit);
        }
        let exit = _mm256_mul_ps(exit, _mm256_set1_ps(ROBUST_FAR));
        let mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(entry, exit)) as u32;
        (mask & ((1 << WIDTH) - 1), entry)
    }

    /// Any-hit traversal of every segment with the AVX2 kernel.
    #[target_feature(enable = "avx2")]
    pub fn occluded_batch<O: super::Occluders>(
        bvh: &super::WideBvh,
        occluders: &O,
        segments: &[crate::geometry::Ray],
        answers: &mut [bool],
        stack: &mut [MaybeUninit<u32>],
    ) {
        super::occluded_batch_with(bvh, occluders, segments, answers, stack, |node, ray| {
            node_hits(node, ray, ray.t_max).0
        })
    }

    /// Nearest-first traversal with the AVX2 kernel.
    #[target_feature(enable = "avx2")]
    pub fn closest<L: FnMut(std::ops::Range<usize>) -> Option<f32>>(
        bvh: &super::WideBvh,
        ray: &BoxRay,
        stack: &mut [MaybeUninit<(u32, f32)>],
        leaf: L,
    ) {
        super::closest_with(
            bvh,
            ray,
            stack,
            |node, t_max| {
                let (mask, entry) = node_hits(node, ray, t_max);
                let mut distances = [0.0f32; WIDTH];
                // SAFETY: `distances` holds 8 floats; unaligned store.
                unsafe { _mm256_storeu_ps(distances.as_mut_ptr(), entry) };
                (mask, distances)
            },
            leaf,
        )
    }
}

/// Ask the cache for the four lines of node `index` (a hint: no effect on answers).
#[inline(always)]
fn prefetch_node(bvh: &WideBvh, index: u32) {
    #[cfg(target_arch = "x86_64")]
    {
        let base = bvh
            .nodes()
            .as_ptr()
            .wrapping_add(index as usize)
            .cast::<i8>();
        for line in 0..std::mem::size_of::<WideNode>() / 64 {
            // SAFETY: prefetching is a hint that never faults, whatever the address.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                    base.wrapping_add(64 * line),
                )
            };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (bvh, index);
}

/// Any-hit traversal: true as soon as `leaf` reports a hit in one of the leaves
/// whose boxes the ray touches (`kernel` gives the children a node's slab test
/// keeps). `stack` must hold `7·depth + 1` entries.
#[inline(always)]
fn occluded_with<K, L>(
    bvh: &WideBvh,
    stack: &mut [MaybeUninit<u32>],
    kernel: K,
    mut leaf: L,
) -> bool
where
    K: Fn(&WideNode) -> u32,
    L: FnMut(Range<usize>) -> bool,
{
    let mut top = 0;
    let mut current = 0u32;
    loop {
        let node = bvh.node(current);
        let hits = kernel(node);
        // Start fetching the inner children hit while the leaves are tested.
        let mut inner = hits & node.inner;
        let mut pending = if bvh.prefetch { inner } else { 0 };
        while pending != 0 {
            prefetch_node(
                bvh,
                node.children[pending.trailing_zeros() as usize & (WIDTH - 1)],
            );
            pending &= pending - 1;
        }
        // Leaves first: an occluder found there ends the walk.
        let mut leaves = hits & node.leaves;
        while leaves != 0 {
            let slot = leaves.trailing_zeros() as usize & (WIDTH - 1);
            leaves &= leaves - 1;
            if leaf(unpack_leaf(node.children[slot])) {
                return true;
            }
        }
        // Descend into one inner child, push the others.
        if inner != 0 {
            let slot = inner.trailing_zeros() as usize & (WIDTH - 1);
            inner &= inner - 1;
            current = node.children[slot];
            while inner != 0 {
                stack[top].write(node.children[inner.trailing_zeros() as usize & (WIDTH - 1)]);
                top += 1;
                inner &= inner - 1;
            }
            continue;
        }
        if top == 0 {
            return false;
        }
        top -= 1;
        // SAFETY: every entry below the old `top` was written by a push.
        current = unsafe { stack[top].assume_init() };
    }
}

/// [`occluded_with`] with the portable kernel, counting the nodes visited in
/// `nodes`.
pub fn occluded_counting(
    bvh: &WideBvh,
    ray: &BoxRay,
    stack: &mut [MaybeUninit<u32>],
    nodes: &mut usize,
    leaf: impl FnMut(Range<usize>) -> bool,
) -> bool {
    let counter = std::cell::Cell::new(0usize);
    let hit = occluded_with(
        bvh,
        stack,
        |node| {
            counter.set(counter.get() + 1);
            node_hits_portable(node, ray, ray.t_max).0
        },
        leaf,
    );
    *nodes += counter.get();
    hit
}

/// [`occluded_with`] over every segment of a batch: untraceable segments
/// ([`is_traceable`]) are answered `false` without a walk, the others walk
/// the tree with `kernel` and the occluders' leaf test, each with fresh
/// per-ray leaf state.
#[inline(always)]
fn occluded_batch_with<O, K>(
    bvh: &WideBvh,
    occluders: &O,
    segments: &[Ray],
    answers: &mut [bool],
    stack: &mut [MaybeUninit<u32>],
    kernel: K,
) where
    O: Occluders,
    K: Fn(&WideNode, &BoxRay) -> u32,
{
    for (segment, answer) in segments.iter().zip(answers.iter_mut()) {
        if !is_traceable(segment) {
            *answer = false;
            continue;
        }
        let ray = BoxRay::new(segment);
        let mut state = O::State::default();
        *answer = occluded_with(
            bvh,
            stack,
            |node| kernel(node, &ray),
            |leaf| occluders.any_hit(&mut state, segment, leaf),
        );
    }
}

/// Nearest-first traversal: `leaf` tests a leaf and returns the new (smaller)
/// world-space `t_max` when it found a closer hit. Children are visited in order
/// of entry distance, and any whose entry lies beyond the current bound (with the
/// same slack as the slab test) is skipped. `stack` must hold `7·depth + 1` entries.
#[inline(always)]
fn closest_with<K, L>(
    bvh: &WideBvh,
    ray: &BoxRay,
    stack: &mut [MaybeUninit<(u32, f32)>],
    kernel: K,
    mut leaf: L,
) where
    K: Fn(&WideNode, f32) -> (u32, [f32; WIDTH]),
    L: FnMut(Range<usize>) -> Option<f32>,
{
    let mut t_max = ray.t_max;
    let mut top = 0;
    stack[0].write((0, 0.0));
    top += 1;
    while top > 0 {
        top -= 1;
        // SAFETY: every entry below the old `top` was written by a push.
        let (current, entry) = unsafe { stack[top].assume_init() };
        if entry > t_max * ROBUST_FAR {
            continue;
        }
        let node = bvh.node(current);
        let (hits, distances) = kernel(node, t_max);
        let mut leaves = hits & node.leaves;
        while leaves != 0 {
            let slot = leaves.trailing_zeros() as usize & (WIDTH - 1);
            leaves &= leaves - 1;
            if let Some(t) = leaf(unpack_leaf(node.children[slot])) {
                t_max = t_max.min(t * ray.to_box);
            }
        }
        // Push inner children farthest first, so that the nearest is popped next.
        let first = top;
        let mut inner = hits & node.inner;
        while inner != 0 {
            let slot = inner.trailing_zeros() as usize & (WIDTH - 1);
            inner &= inner - 1;
            let item = (node.children[slot], distances[slot]);
            let mut position = top;
            // SAFETY (both reads): `first ≤ position − 1 < top`, written entries.
            while position > first && unsafe { stack[position - 1].assume_init().1 } < item.1 {
                stack[position] = stack[position - 1];
                position -= 1;
            }
            stack[position].write(item);
            top += 1;
        }
    }
}

/// The leaf test of an any-hit traversal: what the leaf items of a tree are
/// and how a segment is tested against a range of them. Implementations mark
/// [`Occluders::any_hit`] `#[inline(always)]` so that it is compiled into each
/// kernel's traversal.
pub trait Occluders {
    /// Per-segment state of the leaf tests (e.g. the ray prepared for the
    /// triangle test at the first leaf it reaches), fresh for every segment.
    type State: Default;
    /// True when `segment` hits an item of `leaf`.
    fn any_hit(&self, state: &mut Self::State, segment: &Ray, leaf: Range<usize>) -> bool;
}

/// The kernel to run, chosen once per tree by what the CPU supports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// 8-lane AVX2 slab tests.
    Avx2,
    /// The portable loop.
    Portable,
}

impl Kernel {
    /// The kernel of an instruction set level: AVX2's slab test from
    /// [`Isa::Avx2`] up (AVX-512 has no kernel of its own here), the portable
    /// loop below.
    pub fn for_level(level: Isa) -> Kernel {
        if cfg!(target_arch = "x86_64") && level >= Isa::Avx2 {
            Kernel::Avx2
        } else {
            Kernel::Portable
        }
    }

    /// The kernel of the calling thread's active level
    /// ([`crate::support::isa::active`]).
    pub fn detect() -> Kernel {
        Kernel::for_level(crate::support::isa::active())
    }
}

/// The traversal stack for `bvh`: on the stack of the caller when the tree is
/// shallow enough (almost always), else on the heap.
macro_rules! with_stack {
    ($bvh:expr, $item:ty, |$stack:ident| $body:expr) => {{
        // Uninitialised: clearing 1 KiB per ray cost a tenth of the traversal.
        let mut array = [MaybeUninit::<$item>::uninit(); STACK_SIZE];
        let mut heap = Vec::new();
        let $stack: &mut [MaybeUninit<$item>] = if 7 * $bvh.depth < STACK_SIZE {
            &mut array
        } else {
            heap.resize(7 * $bvh.depth + 1, MaybeUninit::uninit());
            &mut heap
        };
        $body
    }};
}

/// Any-hit traversal of `bvh` for every segment of `segments` with `kernel`:
/// `answers[i]` is true when `segments[i]` hits one of `occluders`' items (false
/// for untraceable segments). One call per batch, so that the kernel's setup is
/// paid once per batch, not per ray.
#[inline]
pub fn occluded_batch<O: Occluders>(
    bvh: &WideBvh,
    kernel: Kernel,
    occluders: &O,
    segments: &[Ray],
    answers: &mut [bool],
) {
    assert_eq!(segments.len(), answers.len(), "one answer per segment");
    with_stack!(bvh, u32, |stack| match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Kernel::Avx2` is only chosen when the CPU reports AVX2.
        Kernel::Avx2 => unsafe { avx2::occluded_batch(bvh, occluders, segments, answers, stack) },
        _ => occluded_batch_with(bvh, occluders, segments, answers, stack, |node, ray| {
            node_hits_portable(node, ray, ray.t_max).0
        }),
    })
}

/// Nearest-first traversal of `bvh` for `ray` with `kernel`; `leaf` returns the
/// world-space `t` of a closer hit it found in a leaf.
#[inline]
pub fn closest<L: FnMut(Range<usize>) -> Option<f32>>(
    bvh: &WideBvh,
    kernel: Kernel,
    ray: &BoxRay,
    leaf: L,
) {
    with_stack!(bvh, (u32, f32), |stack| match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Kernel::Avx2` is only chosen when the CPU reports AVX2.
        Kernel::Avx2 => unsafe { avx2::closest(bvh, ray, stack, leaf) },
        _ => closest_with(
            bvh,
            ray,
            stack,
            |node, t| node_hits_portable(node, ray, t),
            leaf,
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// A node whose slot `s` is the unit cube shifted by `s` along x.
    fn row_of_cubes() -> WideNode {
        let mut node = WideNode {
            bounds: [[0.0; WIDTH]; 6],
            children: [0; WIDTH],
            leaves: 0xff,
            inner: 0,
        };
        for slot in 0..WIDTH {
            node.bounds[LOWER][slot] = slot as f32 * 2.0;
            node.bounds[UPPER][slot] = slot as f32 * 2.0 + 1.0;
            for axis in 1..3 {
                node.bounds[LOWER + axis][slot] = 0.0;
                node.bounds[UPPER + axis][slot] = 1.0;
            }
        }
        node
    }

    /// Closed-form slab test in f64 (the box interval meets [0, t_max]).
    fn touches(node: &WideNode, slot: usize, ray: &Ray) -> bool {
        let (mut entry, mut exit) = (0.0f64, ray.t_max as f64);
        for axis in 0..3 {
            let (o, d) = (ray.origin[axis] as f64, ray.direction[axis] as f64);
            let (lo, hi) = (
                node.bounds[LOWER + axis][slot] as f64,
                node.bounds[UPPER + axis][slot] as f64,
            );
            if d == 0.0 {
                if o < lo || o > hi {
                    return false;
                }
                continue;
            }
            let (a, b) = ((lo - o) / d, (hi - o) / d);
            entry = entry.max(a.min(b));
            exit = exit.min(a.max(b));
        }
        entry <= exit
    }

    /// The kernel of every level this CPU runs, each once.
    fn kernels() -> Vec<Kernel> {
        let mut all: Vec<Kernel> = crate::support::isa::available_levels()
            .into_iter()
            .map(Kernel::for_level)
            .collect();
        all.dedup();
        all
    }

    fn hits(kernel: Kernel, node: &WideNode, ray: &BoxRay) -> u32 {
        match kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: only listed by `kernels()` when the CPU has AVX2.
            Kernel::Avx2 => unsafe { avx2::node_hits(node, ray, ray.t_max).0 },
            _ => node_hits_portable(node, ray, ray.t_max).0,
        }
    }

    #[test]
    fn slab_test_contains_the_exact_answer_and_kernels_agree() {
        let node = row_of_cubes();
        let mut rng = crate::sampling::rng::stream(3, crate::sampling::rng::Domain::Evaluation, 0);
        let mut uniform = || crate::sampling::rng::uniform_f32(&mut rng) * 2.0 - 1.0;
        let mut touched = 0;
        for index in 0..20_000 {
            let origin = Vec3::new(uniform() * 20.0, uniform() * 3.0, uniform() * 3.0);
            let mut direction = Vec3::new(uniform(), uniform(), uniform());
            // Axis-parallel and −0.0 components, and rays starting on a plane.
            if index % 5 == 0 {
                direction.y = if index % 10 == 0 { 0.0 } else { -0.0 };
            }
            let origin = if index % 7 == 0 {
                Vec3::new(origin.x, 1.0, origin.z)
            } else {
                origin
            };
            let t_max = if index % 3 == 0 {
                f32::INFINITY
            } else {
                uniform().abs() * 10.0
            };
            let ray = Ray::with_t_max(origin, direction * 10f32.powi(index % 9 - 4), t_max);
            let prepared = BoxRay::new(&ray);
            let answers: Vec<u32> = kernels()
                .iter()
                .map(|&k| hits(k, &node, &prepared))
                .collect();
            assert!(
                answers.windows(2).all(|w| w[0] == w[1]),
                "{ray:?}: {answers:?}"
            );
            for slot in 0..WIDTH {
                if touches(&node, slot, &ray) {
                    touched += 1;
                    assert!(answers[0] & (1 << slot) != 0, "{ray:?} culled slot {slot}");
                }
            }
        }
        assert!(touched > 500, "only {touched} boxes touched");
    }

    #[test]
    fn empty_slots_are_never_hit() {
        let mut node = row_of_cubes();
        for row in LOWER..UPPER {
            node.bounds[row][3] = f32::INFINITY;
        }
        for row in UPPER..UPPER + 3 {
            node.bounds[row][3] = f32::NEG_INFINITY;
        }
        for direction in [Vec3::X, -Vec3::X, Vec3::new(0.0, -0.0, 1.0), Vec3::Y] {
            for origin in [Vec3::new(-1.0, 0.5, 0.5), Vec3::new(6.5, 0.5, 0.5)] {
                let ray = BoxRay::new(&Ray::new(origin, direction));
                for kernel in kernels() {
                    assert_eq!(hits(kernel, &node, &ray) & (1 << 3), 0, "{direction}");
                }
            }
        }
    }
}
