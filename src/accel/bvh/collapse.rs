//! Collapse of obvhs's binary BVH (PLOC and reinsertion) into the 8-wide
//! layout of [`super::wide`], with leaf items of up to `item_size` primitives.
//!
//! Contract: the tree's topology is chosen by the surface-area dynamic
//! programme of Ylitie et al. 2017 (§4.1): for every binary node and every slot
//! budget `i = 1 … 8`, the cheapest of a leaf (if its subtree holds at most
//! `item_size · max_leaf_packets` primitives), a wide node, or a split of the
//! budget between its two children, under [`CollapseCosts`]. A leaf's
//! primitives, left to right in the binary tree, are cut into items of
//! `item_size` (the last one may be shorter), numbered in the order the leaves
//! are filled; its entry is `pack_leaf(first item, item count)`. Wide nodes
//! are filled depth first, the inner children of each node numbered
//! consecutively after everything numbered before (so every child follows its
//! parent). The boxes are the unions of the callers' inflated world-space
//! primitive boxes, computed bottom up ([`WideBvh::from_nodes`]), so the
//! layout's contract ([`WideBvh::validate`]) holds by construction.

use super::wide::{pack_leaf, WideBvh, WideNode, MAX_LEAF_ITEMS, WIDTH};
use crate::{Error, Result};
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;

/// An 8-wide tree and the primitives of each of its leaf items.
pub struct Collapsed {
    /// The tree; leaf entries are `pack_leaf(first item, item count)`.
    pub tree: WideBvh,
    /// `items[i]`: the primitive indices of leaf item `i` (1 to `item_size`).
    pub items: Vec<Vec<u32>>,
}

/// Primitive count of every subtree of `bvh2` (index by node).
fn subtree_counts(bvh2: &Bvh2) -> Vec<u32> {
    let mut counts = vec![0u32; bvh2.nodes.len()];
    // Post-order without recursion: children before parents.
    let mut stack = vec![(0usize, false)];
    while let Some((index, children_done)) = stack.pop() {
        let node = &bvh2.nodes[index];
        if node.is_leaf() {
            counts[index] = node.prim_count;
        } else if children_done {
            let first = node.first_index as usize;
            counts[index] = counts[first] + counts[first + 1];
        } else {
            stack.push((index, true));
            stack.push((node.first_index as usize, false));
            stack.push((node.first_index as usize + 1, false));
        }
    }
    counts
}

/// The primitive indices under binary node `index`, left to right.
fn subtree_primitives(bvh2: &Bvh2, index: usize, out: &mut Vec<u32>) {
    let mut stack = vec![index];
    while let Some(index) = stack.pop() {
        let node = &bvh2.nodes[index];
        if node.is_leaf() {
            let first = node.first_index as usize;
            out.extend_from_slice(&bvh2.primitive_indices[first..first + node.prim_count as usize]);
        } else {
            // Right pushed first so that the left subtree comes out first.
            stack.push(node.first_index as usize + 1);
            stack.push(node.first_index as usize);
        }
    }
}

/// Costs of the surface area heuristic for the collapse, relative to each
/// other: the expected cost of a ray that reaches a box is its area times the
/// cost of what the box holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollapseCosts {
    /// Visiting one wide node (its slab test and its four cache lines).
    pub node: f32,
    /// Testing one packet of triangles.
    pub packet: f32,
    /// Largest leaf, in items (at most [`MAX_LEAF_ITEMS`]).
    pub max_leaf_packets: usize,
}

/// The collapse's decisions for every binary node (Ylitie et al. 2017, §4.1,
/// with packets for primitives): how a subtree is best represented in `i`
/// slots of a wide node, for `i = 1 … 8`.
struct Plan {
    /// `split[n][i − 1] = (k, t)`: in `i` slots, the subtree of `n` takes one
    /// slot (`k = 0`), or its left child's subtree takes `k` slots and its
    /// right child's `t − k` (`t ≤ i`).
    split: Vec<[(u8, u8); WIDTH]>,
    /// In one slot: a leaf (true) or a wide node (false).
    leaf: Vec<bool>,
    /// A wide node for `n` gives its left subtree this many of its 8 slots.
    wide_split: Vec<u8>,
}

impl Plan {
    /// The dynamic programme over `bvh2`, children before parents.
    fn new(bvh2: &Bvh2, counts: &[u32], item_size: usize, costs: CollapseCosts) -> Plan {
        let count = bvh2.nodes.len();
        let mut cost = vec![[f32::INFINITY; WIDTH]; count];
        let mut plan = Plan {
            split: vec![[(0, 1); WIDTH]; count],
            leaf: vec![true; count],
            wide_split: vec![1; count],
        };
        let leaf_limit = item_size * costs.max_leaf_packets.clamp(1, MAX_LEAF_ITEMS);
        for index in post_order(bvh2) {
            let node = &bvh2.nodes[index];
            let area = node.aabb().half_area();
            let primitives = counts[index] as usize;
            let leaf_cost = if primitives <= leaf_limit || node.is_leaf() {
                area * costs.packet * primitives.div_ceil(item_size) as f32
            } else {
                f32::INFINITY
            };
            if node.is_leaf() {
                cost[index] = [leaf_cost; WIDTH];
                continue;
            }
            let (left, right) = (node.first_index as usize, node.first_index as usize + 1);
            let (left_cost, right_cost) = (cost[left], cost[right]);
            // The best way to share `slots` slots between the two subtrees.
            let share = |slots: usize| {
                (1..slots)
                    .map(|k| (left_cost[k - 1] + right_cost[slots - k - 1], k))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .unwrap_or((f32::INFINITY, 1))
            };
            let (children, k_wide) = share(WIDTH);
            let wide_cost = area * costs.node + children;
            let one = leaf_cost.min(wide_cost);
            plan.leaf[index] = leaf_cost <= wide_cost;
            plan.wide_split[index] = k_wide as u8;
            cost[index][0] = one;
            for slots in 2..=WIDTH {
                let (shared, k) = share(slots);
                if shared < cost[index][slots - 2] {
                    cost[index][slots - 1] = shared;
                    plan.split[index][slots - 1] = (k as u8, slots as u8);
                } else {
                    cost[index][slots - 1] = cost[index][slots - 2];
                    plan.split[index][slots - 1] = plan.split[index][slots - 2];
                }
            }
        }
        plan
    }

    /// The binary nodes that fill `slots` slots for the subtree of `index`.
    fn expand(&self, bvh2: &Bvh2, index: usize, slots: usize, out: &mut Vec<usize>) {
        match self.split[index][slots - 1] {
            (0, _) => out.push(index),
            (k, total) => {
                let left = bvh2.nodes[index].first_index as usize;
                self.expand(bvh2, left, k as usize, out);
                self.expand(bvh2, left + 1, (total - k) as usize, out);
            }
        }
    }

    /// The slots of the wide node for binary node `index` (a lone leaf when
    /// the whole tree is one).
    fn wide_slots(&self, bvh2: &Bvh2, index: usize) -> Vec<usize> {
        if self.leaf[index] {
            return vec![index];
        }
        let mut slots = Vec::with_capacity(WIDTH);
        let left = bvh2.nodes[index].first_index as usize;
        let k = self.wide_split[index] as usize;
        self.expand(bvh2, left, k, &mut slots);
        self.expand(bvh2, left + 1, WIDTH - k, &mut slots);
        slots
    }
}

/// Binary node indices with children before parents.
fn post_order(bvh2: &Bvh2) -> Vec<usize> {
    let mut order = Vec::with_capacity(bvh2.nodes.len());
    let mut stack = vec![0usize];
    while let Some(index) = stack.pop() {
        order.push(index);
        let node = &bvh2.nodes[index];
        if !node.is_leaf() {
            stack.push(node.first_index as usize);
            stack.push(node.first_index as usize + 1);
        }
    }
    // A pre-order visits parents first; reversed, children come first.
    order.reverse();
    order
}

/// Collapse `bvh2` (over primitives whose world-space inflated boxes are
/// `boxes`) into an 8-wide tree with leaf items of at most `item_size`
/// primitives (module docs).
pub fn collapse(
    bvh2: &Bvh2,
    boxes: &[Aabb],
    item_size: usize,
    costs: CollapseCosts,
) -> Result<Collapsed> {
    if bvh2.nodes.is_empty() {
        return Err(Error::runtime("obvhs built a BVH without a root node"));
    }
    if bvh2
        .nodes
        .iter()
        .any(|n| n.is_leaf() && n.prim_count as usize > item_size)
    {
        return Err(Error::runtime("obvhs built a leaf larger than a packet"));
    }
    let counts = subtree_counts(bvh2);
    let plan = Plan::new(bvh2, &counts, item_size, costs);
    // Depth first, with the inner children of a node numbered consecutively
    // when the node is filled: siblings are adjacent and a subtree's nodes and
    // packets lie close together in memory.
    let mut nodes = vec![WideNode::empty()];
    let mut items: Vec<Vec<u32>> = Vec::new();
    let mut pending = vec![(0usize, 0usize)];
    while let Some((binary, wide)) = pending.pop() {
        let slots = plan.wide_slots(bvh2, binary);
        let mut node = WideNode::empty();
        let mut inner = Vec::new();
        for (slot, &child) in slots.iter().enumerate() {
            if plan.leaf[child] {
                let mut members = Vec::new();
                subtree_primitives(bvh2, child, &mut members);
                let chunks = members.chunks(item_size);
                node.children[slot] = pack_leaf(items.len(), chunks.len());
                node.leaves |= 1 << slot;
                items.extend(chunks.map(<[u32]>::to_vec));
            } else {
                node.children[slot] = nodes.len() as u32;
                node.inner |= 1 << slot;
                inner.push((child, nodes.len()));
                nodes.push(WideNode::empty());
            }
        }
        nodes[wide] = node;
        // The first child is filled next.
        pending.extend(inner.into_iter().rev());
    }
    let item_boxes: Vec<Aabb> = items
        .iter()
        .map(|members| {
            members
                .iter()
                .fold(Aabb::empty(), |sum, &id| sum.union(&boxes[id as usize]))
        })
        .collect();
    let tree = WideBvh::from_nodes(nodes, &item_boxes)?;
    Ok(Collapsed { tree, items })
}

#[cfg(test)]
mod tests {
    use super::super::{triangle_box, Frame, LARGE_TREE_COSTS, SMALL_TREE_COSTS};
    use super::*;
    use crate::scene::Geometry;
    use glam::Vec3;

    /// `count` seeded random small triangles in the unit cube.
    fn soup(count: usize) -> Geometry {
        let mut rng = crate::sampling::rng::stream(3, crate::sampling::rng::Domain::Evaluation, 5);
        let mut uniform = || crate::sampling::rng::uniform_f32(&mut rng);
        let positions = (0..count)
            .flat_map(|_| {
                let centre = Vec3::new(uniform(), uniform(), uniform());
                let mut corner =
                    || centre + (Vec3::new(uniform(), uniform(), uniform()) - 0.5) * 0.1;
                [corner(), corner(), corner()]
            })
            .collect();
        Geometry {
            positions,
            triangles: (0..count as u32)
                .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
                .collect(),
            spheres: Vec::new(),
        }
    }

    #[test]
    fn items_partition_the_primitives_and_the_layout_holds() {
        for count in [1, 2, 4, 5, 9, 100, 3000] {
            let geometry = soup(count);
            let frame = Frame::new(&geometry);
            let boxes: Vec<Aabb> = (0..count)
                .map(|index| triangle_box(geometry.triangle(index), frame.margin))
                .collect();
            let bvh2 = frame.binary(&boxes, obvhs::BvhBuildParams::slow_build());
            for (item_size, costs) in [
                (4, SMALL_TREE_COSTS),
                (4, LARGE_TREE_COSTS),
                (1, SMALL_TREE_COSTS),
            ] {
                let collapsed = collapse(&bvh2, &boxes, item_size, costs).unwrap();
                // Every primitive in exactly one item, items of 1 to item_size.
                let mut seen = vec![0; count];
                for item in &collapsed.items {
                    assert!((1..=item_size).contains(&item.len()), "{count}: {item:?}");
                    item.iter().for_each(|&id| seen[id as usize] += 1);
                }
                assert!(
                    seen.iter().all(|&s| s == 1),
                    "{count}, {item_size}: {seen:?}"
                );
                // The layout's contract against the items' boxes, and leaves no
                // larger than the costs allow.
                let item_boxes: Vec<Aabb> = collapsed
                    .items
                    .iter()
                    .map(|item| {
                        item.iter()
                            .fold(Aabb::empty(), |b, &id| b.union(&boxes[id as usize]))
                    })
                    .collect();
                assert_eq!(collapsed.tree.validate(&item_boxes), Ok(()));
                for node in collapsed.tree.nodes() {
                    for slot in (0..WIDTH).filter(|slot| node.leaves & (1 << slot) != 0) {
                        let items = super::super::wide::unpack_leaf(node.children[slot]).len();
                        assert!(items <= costs.max_leaf_packets, "{items} items in a leaf");
                    }
                }
                // Fewer items than a one-per-primitive layout when packets fill.
                if item_size == 4 && count >= 100 {
                    assert!(
                        collapsed.items.len() * 2 < count,
                        "{} items",
                        collapsed.items.len()
                    );
                }
            }
        }
    }
}
