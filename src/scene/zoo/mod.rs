//! The shape zoo: procedural occluders from a kind and a seed
//! (`[occluder] zoo = { kind = "tree", seed = 7 }`), thin and complex kinds in
//! equal measure, for shapes that no preset was chosen on.
//!
//! Contract: [`generate`] is a function of `(kind, seed)` alone: every draw
//! comes from the one stream `rng::stream(seed, Domain::Zoo, kind number)`
//! ([`draws`]), read in a fixed order, so the same pair gives the same bytes of
//! vertices and triangles on any machine and thread count, and different seeds
//! give different shapes. Every shape is a union of closed components, each
//! closed and consistently wound (every edge shared by exactly two of its
//! triangles, once in each direction, normals outward), with no zero-area
//! triangle, from about 1 500 to about 40 000 triangles (far below the
//! scene's budget), in units of about one (the scene loader normalises it like any occluder).
//!
//! The kinds: [`ZooKind::Tree`] (branching tubes), [`ZooKind::Star`] (thin
//! spikes on a ball), [`ZooKind::Lattice`] (rods on a jittered grid),
//! [`ZooKind::Knot`] (a tube along a torus knot), [`ZooKind::Shell`] (a
//! sphere shell with circular holes), [`ZooKind::Plate`] (a thin plate with
//! holes, usually folded) and [`ZooKind::Blob`] (a sphere with random bumps).
//!
//! The split: seeds below [`HELD_OUT_SEEDS_FROM`] are the tuning half, seeds
//! from it on the held-out test half (`scenes/zoo/README.md`): no choice of the
//! project is made by looking at a test shape; they are only reported.

pub mod blob;
pub mod draws;
pub mod knot;
pub mod parts;
pub mod rods;
pub mod thickened;

use crate::scene::Geometry;

/// The first seed of the held-out test half; smaller seeds are for tuning.
pub const HELD_OUT_SEEDS_FROM: u64 = 1000;

/// The zoo's kinds (closed set). The number of each is its stream's index, so
/// it never changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ZooKind {
    /// `tree`: a random branching tree of tapered tubes.
    Tree = 1,
    /// `star`: thin cones out of a ball.
    Star = 2,
    /// `lattice`: rods between axis neighbours of a jittered grid.
    Lattice = 3,
    /// `knot`: a tube along a torus knot.
    Knot = 4,
    /// `shell`: a sphere shell with circular holes.
    Shell = 5,
    /// `plate`: a thin plate with holes, usually folded.
    Plate = 6,
    /// `blob`: a sphere displaced by a few random bumps.
    Blob = 7,
}

impl ZooKind {
    /// Every kind, in number order.
    pub const ALL: [ZooKind; 7] = [
        ZooKind::Tree,
        ZooKind::Star,
        ZooKind::Lattice,
        ZooKind::Knot,
        ZooKind::Shell,
        ZooKind::Plate,
        ZooKind::Blob,
    ];

    /// The kind's name in scene files.
    pub fn name(self) -> &'static str {
        match self {
            ZooKind::Tree => "tree",
            ZooKind::Star => "star",
            ZooKind::Lattice => "lattice",
            ZooKind::Knot => "knot",
            ZooKind::Shell => "shell",
            ZooKind::Plate => "plate",
            ZooKind::Blob => "blob",
        }
    }

    /// The kind named `name` (exactly as [`ZooKind::name`] spells it).
    pub fn from_name(name: &str) -> Option<ZooKind> {
        ZooKind::ALL.into_iter().find(|kind| kind.name() == name)
    }

    /// Every kind's name, quoted and comma separated, as errors list them.
    pub fn names() -> String {
        ZooKind::ALL
            .map(|kind| format!("`{}`", kind.name()))
            .join(", ")
    }
}

/// True when `seed` belongs to the held-out test half.
pub fn is_held_out(seed: u64) -> bool {
    seed >= HELD_OUT_SEEDS_FROM
}

/// The shape of `kind` and `seed` (see the module docs), in source units.
pub fn generate(kind: ZooKind, seed: u64) -> Geometry {
    let mut draws = draws::Draws::new(seed, kind as u64);
    let solid = match kind {
        ZooKind::Tree => rods::tree(&mut draws),
        ZooKind::Star => rods::star(&mut draws),
        ZooKind::Lattice => rods::lattice(&mut draws),
        ZooKind::Knot => knot::knot(&mut draws),
        ZooKind::Shell => thickened::shell(&mut draws),
        ZooKind::Plate => thickened::plate(&mut draws),
        ZooKind::Blob => blob::blob(&mut draws),
    };
    solid.into_geometry()
}
