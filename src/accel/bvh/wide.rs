//! The BVH's node layout: an uncompressed 8-wide tree with exact `f32` child
//! boxes (the topology comes from [`super::collapse`]).
//!
//! Quantised child boxes (obvhs's CWBVH, 8 bits per plane relative to the node)
//! suit a GPU's bandwidth; on a CPU, turning those bytes back into floats
//! dominated the traversal (see `docs/bvh.md`). Here each [`WideNode`] holds its
//! eight children's boxes as six rows of eight floats (`lo x, lo y, lo z, hi x,
//! hi y, hi z`), so one 8-lane load per plane tests all eight children.
//!
//! Contract of the layout, checked by [`WideBvh::validate`]:
//! * node 0 is the root; every internal child has a larger index than its parent;
//! * a child slot is an internal node (bit set in [`WideNode::inner`]), a leaf (bit
//!   set in [`WideNode::leaves`]) or empty (neither; its box is empty: `lo = +∞`,
//!   `hi = −∞`, so every slab test misses it);
//! * a leaf's entry in [`WideNode::children`] packs its first leaf item (bits
//!   0–27) and its item count minus one (bits 28–30), items being indices into
//!   the tree owner's leaf-ordered arrays (triangle packets, spheres);
//! * every child box contains the boxes of everything below it, and each leaf's box
//!   contains its items' boxes (which the caller has already inflated).

use crate::{Error, Result};
use obvhs::aabb::Aabb;

/// Children per node.
pub const WIDTH: usize = 8;
/// Row of the lower x planes in [`WideNode::bounds`]; y and z follow, then the
/// upper planes (row `3 + axis`).
pub const LOWER: usize = 0;
/// Row of the upper x planes.
pub const UPPER: usize = 3;
/// Largest item count of one leaf (3 bits of the packed entry).
pub const MAX_LEAF_ITEMS: usize = 8;
/// Largest number of leaf items a tree can address (28 bits).
pub const MAX_PRIMITIVES: usize = 1 << 28;

/// One node: the boxes of its eight children and what each child is.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct WideNode {
    /// `bounds[row][slot]`: rows `LOWER + axis` and `UPPER + axis`.
    pub bounds: [[f32; WIDTH]; 6],
    /// Internal node index, or a packed leaf (see the module docs).
    pub children: [u32; WIDTH],
    /// Bit `slot` set: that child is a leaf.
    pub leaves: u32,
    /// Bit `slot` set: that child is an internal node.
    pub inner: u32,
}

impl WideNode {
    /// A node with eight empty slots.
    pub(super) fn empty() -> WideNode {
        let mut bounds = [[f32::INFINITY; WIDTH]; 6];
        for row in &mut bounds[UPPER..] {
            *row = [f32::NEG_INFINITY; WIDTH];
        }
        WideNode {
            bounds,
            children: [0; WIDTH],
            leaves: 0,
            inner: 0,
        }
    }

    /// Set slot `slot`'s box.
    fn set_box(&mut self, slot: usize, aabb: &Aabb) {
        for axis in 0..3 {
            self.bounds[LOWER + axis][slot] = aabb.min[axis];
            self.bounds[UPPER + axis][slot] = aabb.max[axis];
        }
    }

    /// The box of slot `slot`.
    pub fn child_box(&self, slot: usize) -> Aabb {
        let mut aabb = Aabb::empty();
        for axis in 0..3 {
            aabb.min[axis] = self.bounds[LOWER + axis][slot];
            aabb.max[axis] = self.bounds[UPPER + axis][slot];
        }
        aabb
    }
}

/// Pack a leaf's first primitive and count.
#[inline]
pub fn pack_leaf(first: usize, count: usize) -> u32 {
    debug_assert!(first < MAX_PRIMITIVES && (1..=MAX_LEAF_ITEMS).contains(&count));
    first as u32 | ((count as u32 - 1) << 28)
}

/// The primitive range of a packed leaf.
#[inline(always)]
pub fn unpack_leaf(entry: u32) -> std::ops::Range<usize> {
    let first = (entry & (MAX_PRIMITIVES as u32 - 1)) as usize;
    let count = ((entry >> 28) & 7) as usize + 1;
    first..first + count
}

/// The 8-wide tree over primitives in leaf order.
#[derive(Clone, Debug)]
pub struct WideBvh {
    /// Nodes; node 0 is the root. Private: every inner child index is checked to
    /// be in range when the tree is built, which [`WideBvh::node`] relies on.
    nodes: Vec<WideNode>,
    /// Depth of the tree (1 for a root whose children are all leaves).
    pub depth: usize,
    /// Whether traversals prefetch the inner children they are about to visit
    /// (worth it only when the tree does not stay in the caches).
    pub prefetch: bool,
}

impl WideBvh {
    /// All nodes, root first.
    pub fn nodes(&self) -> &[WideNode] {
        &self.nodes
    }

    /// Node `index`: the root (0) or an inner child index read from a node.
    #[inline(always)]
    pub fn node(&self, index: u32) -> &WideNode {
        debug_assert!((index as usize) < self.nodes.len());
        // SAFETY: `from_nodes` checked every inner child index against the node
        // count and that the root exists, and `nodes` is private.
        unsafe { self.nodes.get_unchecked(index as usize) }
    }

    /// A tree from nodes whose topology is set (children, `leaves`, `inner`) but
    /// not their boxes: each leaf's box becomes the union of `item_boxes` over
    /// its range, each inner child's the union of its node's slots, bottom up.
    /// Fails when an inner child does not follow its parent or a leaf refers
    /// past the end of `item_boxes`.
    pub(super) fn from_nodes(mut nodes: Vec<WideNode>, item_boxes: &[Aabb]) -> Result<WideBvh> {
        if nodes.is_empty() || item_boxes.len() >= MAX_PRIMITIVES {
            return Err(Error::runtime(
                "a BVH needs a root and fewer than 2^28 leaf items",
            ));
        }
        let mut node_boxes = vec![Aabb::empty(); nodes.len()];
        let mut depths = vec![1usize; nodes.len()];
        for index in (0..nodes.len()).rev() {
            let mut total = Aabb::empty();
            for slot in 0..WIDTH {
                let node = &nodes[index];
                let entry = node.children[slot];
                let child_box = if node.inner & (1 << slot) != 0 {
                    let child = entry as usize;
                    if child <= index || child >= nodes.len() {
                        return Err(Error::runtime(format!(
                            "BVH node {index} refers to child {child} out of order"
                        )));
                    }
                    depths[index] = depths[index].max(depths[child] + 1);
                    node_boxes[child]
                } else if node.leaves & (1 << slot) != 0 {
                    let range = unpack_leaf(entry);
                    if range.end > item_boxes.len() {
                        return Err(Error::runtime(format!(
                            "BVH node {index} refers to leaf items past the end"
                        )));
                    }
                    item_boxes[range]
                        .iter()
                        .fold(Aabb::empty(), |sum, b| sum.union(b))
                } else {
                    continue;
                };
                nodes[index].set_box(slot, &child_box);
                total = total.union(&child_box);
            }
            node_boxes[index] = total;
        }
        Ok(WideBvh {
            nodes,
            depth: depths[0],
            prefetch: true,
        })
    }

    /// Check the layout's contract (module docs) against the primitive boxes; the
    /// first violation is described in the error.
    pub fn validate(&self, boxes: &[Aabb]) -> std::result::Result<(), String> {
        let mut seen = vec![false; boxes.len()];
        for (index, node) in self.nodes.iter().enumerate() {
            if node.leaves & node.inner != 0 {
                return Err(format!("node {index}: a slot is both leaf and inner"));
            }
            for slot in 0..WIDTH {
                let bounds = node.child_box(slot);
                let contains = |inner: &Aabb| {
                    (bounds.min.cmple(inner.min) & bounds.max.cmpge(inner.max)).all()
                };
                if node.inner & (1 << slot) != 0 {
                    let child = node.children[slot] as usize;
                    if child <= index || child >= self.nodes.len() {
                        return Err(format!("node {index} slot {slot}: child {child}"));
                    }
                    let below = &self.nodes[child];
                    for inner_slot in 0..WIDTH {
                        let used = (below.leaves | below.inner) & (1 << inner_slot) != 0;
                        if used && !contains(&below.child_box(inner_slot)) {
                            return Err(format!("node {index} slot {slot} misses a grandchild"));
                        }
                    }
                } else if node.leaves & (1 << slot) != 0 {
                    for primitive in unpack_leaf(node.children[slot]) {
                        if primitive >= boxes.len() || !contains(&boxes[primitive]) {
                            return Err(format!("node {index} slot {slot}: primitive {primitive}"));
                        }
                        seen[primitive] = true;
                    }
                } else if bounds.min.x != f32::INFINITY || bounds.max.x != f32::NEG_INFINITY {
                    return Err(format!("node {index} slot {slot}: empty slot with a box"));
                }
            }
        }
        match seen.iter().position(|&s| !s) {
            Some(missing) => Err(format!("primitive {missing} is in no leaf")),
            None => Ok(()),
        }
    }
}
