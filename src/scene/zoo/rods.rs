//! The zoo's shapes made of rods: random branching trees, spiky stars and
//! random lattices. Each is a union of closed parts ([`Solid`]): tapered tubes,
//! cones and balls at the joints (so that no joint shows a gap), sized in units
//! of about one; the scene loader normalises them anyway.

use super::draws::Draws;
use super::parts::Solid;
use glam::DVec3;

/// Most branches a tree grows (bounds its triangles: about 110 per branch).
const MOST_BRANCHES: usize = 400;

/// The thinnest branch's base radius (the trunk is 1 long): about 0.01 after
/// normalisation, thin but not below what a shadow can show.
const THINNEST_BRANCH: f64 = 0.02;

/// One branch waiting to grow: where it starts, its direction, length, radius
/// at its base and how many levels of children it may still have.
struct Bud {
    base: DVec3,
    direction: DVec3,
    length: f64,
    radius: f64,
    levels_left: u32,
}

/// A random branching tree: a trunk up +z that forks four or five times into two or
/// three children, each turned away from its parent (and lifted a little toward
/// +z), shorter and thinner; every branch a tapered octagonal tube, every fork a
/// ball of the branch's end radius. Branches are grown breadth first from a
/// queue, so the draws come in one fixed order.
pub fn tree(draws: &mut Draws) -> Solid {
    let levels = draws.count(4, 5);
    let length_ratio = draws.between(0.6, 0.78);
    let radius_ratio = draws.between(0.5, 0.7);
    let spread = draws.between(0.35, 0.85);
    let mut solid = Solid::default();
    let mut queue = std::collections::VecDeque::from([Bud {
        base: DVec3::ZERO,
        direction: DVec3::Z,
        length: 1.0,
        radius: draws.between(0.06, 0.11),
        levels_left: levels,
    }]);
    let mut grown = 0;
    while let Some(bud) = queue.pop_front() {
        grown += 1;
        let tip = bud.base + bud.length * bud.direction;
        // Each branch narrows to 80 % of its base radius over its length.
        let tip_radius = 0.8 * bud.radius;
        solid.push_frustum(bud.base, tip, bud.radius, tip_radius, 8);
        if bud.levels_left == 0 || grown + queue.len() + 3 > MOST_BRANCHES {
            continue;
        }
        solid.push_ball(tip, tip_radius, 1);
        let children = draws.count(2, 3);
        for _ in 0..children {
            // Turn by `spread` ± 40 % about a random axis across the parent,
            // then lean 15 % toward +z (trees reach up).
            let turn = spread * draws.between(0.6, 1.4);
            let across = draws.perpendicular(bud.direction);
            let turned = bud.direction * turn.cos() + across * turn.sin();
            let direction = (turned + 0.15 * DVec3::Z).normalize();
            queue.push_back(Bud {
                base: tip,
                direction,
                length: bud.length * length_ratio * draws.between(0.8, 1.2),
                radius: (bud.radius * radius_ratio).max(THINNEST_BRANCH),
                levels_left: bud.levels_left - 1,
            });
        }
    }
    solid
}

/// A spiky star: a ball (icosphere of 1 280 triangles) with 10 to 40 thin cones
/// in uniform random directions, each with its base disc inside the ball (at
/// 70 % of its radius) and its tip 0.5 to 1.3 beyond the surface.
pub fn star(draws: &mut Draws) -> Solid {
    let core = draws.between(0.25, 0.45);
    let spikes = draws.count(10, 40);
    let mut solid = Solid::default();
    solid.push_ball(DVec3::ZERO, core, 3);
    for _ in 0..spikes {
        let direction = draws.direction();
        let length = draws.between(0.5, 1.3);
        // Base radius below 0.25 · core keeps the base disc inside the ball:
        // √(0.7² + 0.25²) · core < 0.75 · core.
        let radius = core * draws.between(0.08, 0.25);
        solid.push_cone(
            0.7 * core * direction,
            (core + length) * direction,
            radius,
            10,
        );
    }
    solid
}

/// A random lattice: the nodes of a grid of 2 to 4 cells along each axis (the
/// longest side of length 1), each moved by up to a quarter cell in each
/// coordinate; each pair of axis neighbours joined by a rod (an octagonal tube)
/// with a probability drawn in [0.5, 0.9); a ball at every node a rod reaches.
pub fn lattice(draws: &mut Draws) -> Solid {
    let cells = [draws.count(2, 4), draws.count(2, 4), draws.count(2, 4)];
    let cell = 1.0 / *cells.iter().max().unwrap() as f64;
    let keep = draws.between(0.5, 0.9);
    let radius = cell * draws.between(0.04, 0.09);
    let [nx, ny, nz] = cells.map(|c| c as usize + 1);
    let node_index = |i: usize, j: usize, k: usize| (i * ny + j) * nz + k;
    let mut nodes = Vec::with_capacity(nx * ny * nz);
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let jitter = DVec3::new(
                    draws.between(-0.25, 0.25),
                    draws.between(-0.25, 0.25),
                    draws.between(-0.25, 0.25),
                );
                nodes.push(cell * (DVec3::new(i as f64, j as f64, k as f64) + jitter));
            }
        }
    }
    let mut rods = Vec::new();
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let here = node_index(i, j, k);
                let neighbours = [(i + 1, j, k), (i, j + 1, k), (i, j, k + 1)];
                for (a, b, c) in neighbours {
                    if a < nx && b < ny && c < nz && draws.chance(keep) {
                        rods.push((here, node_index(a, b, c)));
                    }
                }
            }
        }
    }
    if rods.is_empty() {
        // Every pair failed its draw (vanishingly rare): one rod keeps the shape.
        rods.push((0, node_index(1, 0, 0)));
    }
    let mut solid = Solid::default();
    let mut reached = vec![false; nodes.len()];
    for &(a, b) in &rods {
        solid.push_frustum(nodes[a], nodes[b], radius, radius, 8);
        reached[a] = true;
        reached[b] = true;
    }
    for (node, _) in nodes.iter().zip(&reached).filter(|(_, &r)| r) {
        solid.push_ball(*node, radius, 1);
    }
    solid
}
