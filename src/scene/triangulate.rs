//! Triangulating an OBJ polygon: ear clipping in the polygon's own plane, with
//! the work bounded.
//!
//! Contract: [`triangulate_polygon_within`] returns `n − 2` triangles of corner
//! indices, wound like the polygon, for a polygon of `n ≥ 3` corners, or
//! [`WorkLimit`] when the ear tests it needs would exceed what is left of the
//! caller's [`EarTestBudget`] (the OBJ loader gives each file one budget of
//! [`EAR_TESTS_PER_FILE`] and turns the refusal into an error naming the line).
//! A simple polygon is ear clipped exactly; a self-intersecting or degenerate one
//! is ear clipped while ears exist and the rest is fanned.
//!
//! How: the corners form a doubly linked ring. A corner is an ear when it turns
//! the polygon's way (seen along Newell's normal) and no *reflex* corner lies in
//! its triangle (for a simple polygon only reflex corners can: the standard
//! lemma). Reflex corners are bucketed in a uniform grid over the polygon's
//! projection, so an ear test visits the cells under its triangle's box; it costs
//! one unit plus one per cell and per corner visited. After an ear the scan skips
//! ahead one corner, so ears grow round by round and their boxes stay small; a
//! full turn of the ring without an ear ends the clipping and the rest is fanned.
//! A convex polygon costs `O(n)` units, a finely rounded one that f32 makes
//! slightly non-convex about `O(n^1.5)` (the grid is sized for corners spread
//! over an area, not along a curve); the worst case (many reflex corners under
//! large ears) is what the budget bounds.

use glam::{DVec3, Vec3};

/// Ear-test units one OBJ file may spend on its polygons (about 0.2 s of work).
pub const EAR_TESTS_PER_FILE: u64 = 1 << 25;

/// What is left of a file's allowance of ear-test units.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EarTestBudget(pub u64);

/// The polygon would need more ear tests than the budget had left.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WorkLimit;

/// Triangulate `corners` with an unlimited budget (see the module docs).
pub fn triangulate_polygon(corners: &[Vec3]) -> Vec<[usize; 3]> {
    let mut budget = EarTestBudget(u64::MAX);
    triangulate_polygon_within(corners, &mut budget).unwrap_or_default()
}

/// Triangulate `corners`, spending ear-test units from `budget`.
pub fn triangulate_polygon_within(
    corners: &[Vec3],
    budget: &mut EarTestBudget,
) -> Result<Vec<[usize; 3]>, WorkLimit> {
    let n = corners.len();
    if n < 3 {
        return Ok(Vec::new());
    }
    let points: Vec<DVec3> = corners.iter().map(|c| c.as_dvec3()).collect();
    let normal = newell_normal(&points);
    let mut ring = Ring::new(n);
    let mut triangles = Vec::with_capacity(n - 2);
    if normal != DVec3::ZERO {
        let clipper = Clipper {
            points: &points,
            normal,
        };
        clipper.clip_ears(&mut ring, &mut triangles, budget)?;
    }
    // Fan whatever is left (three corners after a full clip: one triangle).
    let rest = ring.corners();
    for k in 1..rest.len().saturating_sub(1) {
        triangles.push([rest[0], rest[k], rest[k + 1]]);
    }
    Ok(triangles)
}

/// Newell's normal: robust for non-planar and concave polygons (zero when the
/// polygon has no area).
fn newell_normal(points: &[DVec3]) -> DVec3 {
    let n = points.len();
    let mut normal = DVec3::ZERO;
    for i in 0..n {
        let (a, b) = (points[i], points[(i + 1) % n]);
        normal += DVec3::new(
            (a.y - b.y) * (a.z + b.z),
            (a.z - b.z) * (a.x + b.x),
            (a.x - b.x) * (a.y + b.y),
        );
    }
    normal
}

/// The corners still in the polygon, as a doubly linked ring.
struct Ring {
    previous: Vec<usize>,
    next: Vec<usize>,
    /// A corner still in the ring.
    start: usize,
    len: usize,
}

impl Ring {
    fn new(n: usize) -> Ring {
        Ring {
            previous: (0..n).map(|i| (i + n - 1) % n).collect(),
            next: (0..n).map(|i| (i + 1) % n).collect(),
            start: 0,
            len: n,
        }
    }

    fn remove(&mut self, corner: usize) {
        let (before, after) = (self.previous[corner], self.next[corner]);
        self.next[before] = after;
        self.previous[after] = before;
        self.start = after;
        self.len -= 1;
    }

    /// The remaining corners in ring order from `start`.
    fn corners(&self) -> Vec<usize> {
        let mut out = Vec::with_capacity(self.len);
        let mut corner = self.start;
        for _ in 0..self.len {
            out.push(corner);
            corner = self.next[corner];
        }
        out
    }
}

/// The geometry the ear tests read.
struct Clipper<'a> {
    points: &'a [DVec3],
    normal: DVec3,
}

/// Reflex corners bucketed by a uniform grid over the polygon's projection on
/// the coordinate plane most nearly its own, so that an ear test visits only the
/// cells its triangle's bounding box covers.
struct ReflexGrid {
    /// The two kept coordinates of every corner.
    plane: Vec<[f64; 2]>,
    low: [f64; 2],
    /// Cells per unit length, per axis.
    scale: [f64; 2],
    cells: [usize; 2],
    buckets: Vec<Vec<usize>>,
}

impl ReflexGrid {
    /// A grid of about one cell per reflex corner (at most 1024 × 1024).
    fn new(points: &[DVec3], normal: DVec3, reflex: &[bool]) -> ReflexGrid {
        // Drop the coordinate along which the normal is largest.
        let dropped = normal.abs().max_position();
        let kept = [(dropped + 1) % 3, (dropped + 2) % 3];
        let plane: Vec<[f64; 2]> = points.iter().map(|p| [p[kept[0]], p[kept[1]]]).collect();
        let mut low = [f64::INFINITY; 2];
        let mut high = [f64::NEG_INFINITY; 2];
        for q in &plane {
            for axis in 0..2 {
                low[axis] = low[axis].min(q[axis]);
                high[axis] = high[axis].max(q[axis]);
            }
        }
        let count = reflex.iter().filter(|&&r| r).count();
        let side = ((count as f64).sqrt().ceil() as usize).clamp(1, 1024);
        let cells = [side, side];
        let scale = [0, 1].map(|axis| {
            let extent = high[axis] - low[axis];
            if extent > 0.0 {
                cells[axis] as f64 / extent
            } else {
                0.0
            }
        });
        let mut grid = ReflexGrid {
            plane,
            low,
            scale,
            cells,
            buckets: vec![Vec::new(); side * side],
        };
        for (corner, _) in reflex.iter().enumerate().filter(|(_, &r)| r) {
            let [i, j] = grid.cell(grid.plane[corner]);
            grid.buckets[j * side + i].push(corner);
        }
        grid
    }

    /// The cell holding a projected point (clamped to the grid).
    fn cell(&self, q: [f64; 2]) -> [usize; 2] {
        [0, 1].map(|axis| {
            let t = ((q[axis] - self.low[axis]) * self.scale[axis]).floor();
            (t.max(0.0) as usize).min(self.cells[axis] - 1)
        })
    }
}

impl Clipper<'_> {
    /// Signed area of `(a, b, c)` seen along the normal: > 0 for a convex turn.
    fn turn(&self, a: usize, b: usize, c: usize) -> f64 {
        let p = self.points;
        (p[b] - p[a]).cross(p[c] - p[a]).dot(self.normal)
    }

    /// `p` inside the triangle `(a, b, c)` or on its boundary.
    fn inside(&self, p: usize, a: usize, b: usize, c: usize) -> bool {
        self.turn(a, b, p) >= 0.0 && self.turn(b, c, p) >= 0.0 && self.turn(c, a, p) >= 0.0
    }

    /// True when no reflex corner (other than `a`, `c`) lies in `(a, b, c)`;
    /// spends one unit plus one per grid cell and per corner visited.
    fn no_reflex_inside(
        &self,
        grid: &ReflexGrid,
        reflex: &[bool],
        [a, b, c]: [usize; 3],
        budget: &mut EarTestBudget,
    ) -> Result<bool, WorkLimit> {
        let corners = [a, b, c].map(|k| grid.cell(grid.plane[k]));
        let low = [0, 1].map(|axis| corners.iter().map(|q| q[axis]).min().unwrap_or(0));
        let high = [0, 1].map(|axis| corners.iter().map(|q| q[axis]).max().unwrap_or(0));
        let mut cost = 1u64;
        let mut clear = true;
        'cells: for j in low[1]..=high[1] {
            for i in low[0]..=high[0] {
                let bucket = &grid.buckets[j * grid.cells[0] + i];
                cost += 1 + bucket.len() as u64;
                let blocked = bucket
                    .iter()
                    .any(|&p| reflex[p] && p != a && p != c && self.inside(p, a, b, c));
                if blocked {
                    clear = false;
                    break 'cells;
                }
            }
        }
        budget.0 = budget.0.checked_sub(cost).ok_or(WorkLimit)?;
        Ok(clear)
    }

    /// Clip ears until three corners remain or a full turn of the ring finds none.
    fn clip_ears(
        &self,
        ring: &mut Ring,
        triangles: &mut Vec<[usize; 3]>,
        budget: &mut EarTestBudget,
    ) -> Result<(), WorkLimit> {
        // Reflex (non-convex) corners: the only ones that can block an ear.
        let mut reflex: Vec<bool> = (0..self.points.len())
            .map(|b| self.turn(ring.previous[b], b, ring.next[b]) <= 0.0)
            .collect();
        let grid = ReflexGrid::new(self.points, self.normal, &reflex);
        let mut corner = ring.start;
        let mut without_ear = 0;
        while ring.len > 3 && without_ear < ring.len {
            let (a, c) = (ring.previous[corner], ring.next[corner]);
            let is_ear =
                !reflex[corner] && self.no_reflex_inside(&grid, &reflex, [a, corner, c], budget)?;
            if !is_ear {
                budget.0 = budget.0.checked_sub(1).ok_or(WorkLimit)?;
                corner = c;
                without_ear += 1;
                continue;
            }
            triangles.push([a, corner, c]);
            ring.remove(corner);
            without_ear = 0;
            // The two neighbours' turns changed; a reflex corner may become convex.
            for neighbour in [a, c] {
                let turn = self.turn(ring.previous[neighbour], neighbour, ring.next[neighbour]);
                reflex[neighbour] = turn <= 0.0;
            }
            // Skip ahead past `c`: ears then grow a round at a time around the
            // ring instead of fanning from one corner, which keeps their boxes small.
            corner = ring.next[c];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Twice the signed area of the polygon in the xy plane (shoelace).
    fn shoelace(corners: &[Vec3]) -> f64 {
        let n = corners.len();
        (0..n)
            .map(|i| {
                let (a, b) = (corners[i].as_dvec3(), corners[(i + 1) % n].as_dvec3());
                a.x * b.y - b.x * a.y
            })
            .sum()
    }

    /// Each triangle wound counter-clockwise in xy, and their areas summing to the
    /// polygon's: together, a triangulation of it.
    fn assert_triangulates(corners: &[Vec3], triangles: &[[usize; 3]]) {
        assert_eq!(triangles.len(), corners.len() - 2);
        let mut total = 0.0;
        for t in triangles {
            let [a, b, c] = t.map(|i| corners[i].as_dvec3());
            let area = (b - a).cross(c - a).z;
            assert!(area > 0.0, "triangle {t:?} is wound the wrong way ({area})");
            total += area;
        }
        let expected = shoelace(corners);
        assert!(
            (total - expected).abs() <= 1e-9 * expected.abs().max(1.0),
            "{total} vs {expected}"
        );
    }

    /// A star-shaped polygon (simple by construction) with `n` corners at
    /// pseudo-random radii in [0.2, 1].
    fn star(n: usize, seed: u64) -> Vec<Vec3> {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|k| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let radius = 0.2 + 0.8 * (state >> 11) as f32 / (1u64 << 53) as f32;
                let angle = k as f32 * std::f32::consts::TAU / n as f32;
                Vec3::new(radius * angle.cos(), radius * angle.sin(), 0.0)
            })
            .collect()
    }

    #[test]
    fn concave_star_polygons_are_triangulated_exactly() {
        for (n, seed) in [(4, 1), (5, 2), (12, 3), (64, 4), (300, 5)] {
            let corners = star(n, seed);
            assert_triangulates(&corners, &triangulate_polygon(&corners));
        }
    }

    /// Ear-test units spent on a circle of `n` corners in f32 (from about 40 000
    /// corners on, rounding makes many of them slightly reflex, as in a real file).
    fn circle_cost(n: usize) -> u64 {
        let corners: Vec<Vec3> = (0..n)
            .map(|k| {
                let angle = k as f32 * std::f32::consts::TAU / n as f32;
                Vec3::new(angle.cos(), angle.sin(), 0.0)
            })
            .collect();
        let mut budget = EarTestBudget(u64::MAX);
        let triangles = triangulate_polygon_within(&corners, &mut budget).unwrap();
        assert_eq!(triangles.len(), n - 2);
        u64::MAX - budget.0
    }

    #[test]
    fn large_round_polygons_cost_far_less_than_quadratic_work() {
        // Convex in f32: a few units a corner.
        let convex = circle_cost(15_000);
        assert!(
            convex < 4 * 15_000,
            "{convex} units for a convex 15 000-gon"
        );
        // The case: one face of 60 000 corners, which took 9 s with the
        // clipper that tested every corner (n²/2 = 1.8·10⁹ tests). Rounding makes
        // it non-convex; the grid keeps it to a few million units, well inside
        // one file's budget. (Measured: 3.5·10⁶ units, and 2.9·10⁷ for 240 000
        // corners: about n^1.5, since the grid's cells are sized for points
        // spread over an area, not along a curve.)
        let large = circle_cost(60_000);
        assert!(large < 100 * 60_000, "{large} units for 60 000 corners");
        assert!(
            large < EAR_TESTS_PER_FILE / 4,
            "{large} units for 60 000 corners"
        );
    }

    #[test]
    fn the_budget_refuses_what_it_cannot_pay_for() {
        let corners = star(2000, 9);
        let mut budget = EarTestBudget(10_000);
        assert_eq!(
            triangulate_polygon_within(&corners, &mut budget),
            Err(WorkLimit)
        );
    }
}
