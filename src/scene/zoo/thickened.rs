//! The zoo's thickened sheets: shells with circular holes and thin plates with
//! holes and a fold, each a sheet cut by circles and given a thickness.
//!
//! How: a sheet (an icosphere, a grid on a rectangle; triangles wound
//! counter-clockwise seen from its top side) is clipped by `f(p) = minₖ
//! (distₖ(p) − rₖ)`: triangles keep their part where f > 0, a cut edge gets one
//! point where f = 0 (found by bisection, made once per edge and shared by both
//! triangles on it, so the cut sheet stays watertight). The cut sheet becomes a
//! closed solid: its top layer, its bottom layer wound the other way, and a
//! wall of two triangles on every boundary edge (the cut circles and, for a
//! plate, its rim), joining the two layers' copies of the edge.
//!
//! Why it holds: what is kept is decided by the signs of f at the vertices
//! alone, and a triangle with mixed signs has exactly two edges that change
//! sign, so the cut boundary crosses it once, from one shared cut point to the
//! other: every cut point lies on exactly two boundary edges, the boundary is a
//! set of simple loops and every wall edge has exactly one twin, whatever the
//! circles do between vertices. Each hole's radius is first nudged so that no
//! vertex lies within `MARGIN` of its circle: f is 1-Lipschitz, so every cut
//! point sits at least that far inside its edge and no piece has zero area.
//! Holes are kept apart by more than a triangle, so no triangle meets two.

use super::draws::Draws;
use super::parts::Solid;
use crate::scene::procedural;
use glam::DVec3;
use rustc_hash::{FxHashMap, FxHashSet};

/// A triangulated surface with boundary, wound counter-clockwise from its top.
struct Sheet {
    points: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
}

/// A circular hole: the points within `radius` of `centre` (in the sheet's own
/// distance: angle on the sphere, length on the plate).
struct Hole {
    centre: DVec3,
    radius: f64,
}

/// Bisection steps for a cut point (2⁻⁶⁰ of an edge: below f64's resolution).
const BISECTION_STEPS: u32 = 60;

/// The least distance of a sheet vertex from a hole's circle, in sheet units
/// (about a three-hundredth of an edge): cut points sit at least this far from
/// every vertex, far above f32's rounding of unit-sized coordinates.
const MARGIN: f64 = 1e-4;

/// Grow each hole's radius until no sheet vertex lies within [`MARGIN`] of its
/// circle: each step moves the radius 1.5 margins past the farthest vertex too
/// close, so it grows by at least half a margin per step and this ends (in a
/// step or two: vertex distances are spread far wider than a margin).
fn settle_radii(holes: &mut [Hole], points: &[DVec3], distance: &impl Fn(DVec3, DVec3) -> f64) {
    for hole in holes.iter_mut() {
        let distances: Vec<f64> = points.iter().map(|&p| distance(p, hole.centre)).collect();
        while let Some(closest) = distances
            .iter()
            .copied()
            .filter(|d| (d - hole.radius).abs() < MARGIN)
            .reduce(f64::max)
        {
            hole.radius = closest + 1.5 * MARGIN;
        }
    }
}

/// The sheet with the holes cut out (see the module docs); `along(a, b, t)` is
/// the sheet's point a fraction t of the way from a to b.
fn cut(
    sheet: &Sheet,
    holes: &[Hole],
    distance: &impl Fn(DVec3, DVec3) -> f64,
    along: &impl Fn(DVec3, DVec3, f64) -> DVec3,
) -> Sheet {
    let level = |p: DVec3| {
        holes
            .iter()
            .map(|hole| distance(p, hole.centre) - hole.radius)
            .fold(f64::INFINITY, f64::min)
    };
    let values: Vec<f64> = sheet.points.iter().map(|&p| level(p)).collect();
    let mut points = Vec::new();
    // Kept vertices first, in their order, then cut points as edges need them.
    let mut renumbered = vec![u32::MAX; sheet.points.len()];
    for (index, &p) in sheet.points.iter().enumerate() {
        if values[index] > 0.0 {
            renumbered[index] = points.len() as u32;
            points.push(p);
        }
    }
    let mut cuts: FxHashMap<(u32, u32), u32> = FxHashMap::default();
    let mut cut_point = |a: u32, b: u32, points: &mut Vec<DVec3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *cuts.entry(key).or_insert_with(|| {
            let (low, high) = (sheet.points[key.0 as usize], sheet.points[key.1 as usize]);
            // Bisection on t ∈ [0, 1] from the lower index: f changes sign once.
            let low_kept = values[key.0 as usize] > 0.0;
            let (mut t0, mut t1) = (0.0, 1.0);
            for _ in 0..BISECTION_STEPS {
                let middle = 0.5 * (t0 + t1);
                if (level(along(low, high, middle)) > 0.0) == low_kept {
                    t0 = middle;
                } else {
                    t1 = middle;
                }
            }
            points.push(along(low, high, 0.5 * (t0 + t1)));
            points.len() as u32 - 1
        })
    };
    let mut triangles = Vec::new();
    let mut polygon = Vec::with_capacity(4);
    for corners in &sheet.triangles {
        // Sutherland–Hodgman against f > 0: kept corners and cut points in order.
        polygon.clear();
        let [first, second, third] = *corners;
        for (a, b) in [(first, second), (second, third), (third, first)] {
            let (a_kept, b_kept) = (values[a as usize] > 0.0, values[b as usize] > 0.0);
            if a_kept {
                polygon.push(renumbered[a as usize]);
            }
            if a_kept != b_kept {
                polygon.push(cut_point(a, b, &mut points));
            }
        }
        match polygon[..] {
            [a, b, c] => triangles.push([a, b, c]),
            [a, b, c, d] => triangles.extend(split_quad(&points, [a, b, c, d])),
            _ => {}
        }
    }
    Sheet { points, triangles }
}

/// The convex quad `[a, b, c, d]` as two triangles, by the diagonal whose
/// smaller triangle is the larger.
fn split_quad(points: &[DVec3], [a, b, c, d]: [u32; 4]) -> [[u32; 3]; 2] {
    let area = |[x, y, z]: [u32; 3]| {
        let [x, y, z] = [x, y, z].map(|i| points[i as usize]);
        (y - x).cross(z - x).length()
    };
    let by_ac = [[a, b, c], [a, c, d]];
    let by_bd = [[a, b, d], [b, c, d]];
    let smaller = |pair: [[u32; 3]; 2]| area(pair[0]).min(area(pair[1]));
    if smaller(by_ac) >= smaller(by_bd) {
        by_ac
    } else {
        by_bd
    }
}

/// The closed solid between `top(p)` and `bottom(p)` over the sheet: the top
/// layer as wound, the bottom reversed, and walls on the boundary edges.
fn thicken(sheet: &Sheet, top: impl Fn(DVec3) -> DVec3, bottom: impl Fn(DVec3) -> DVec3) -> Solid {
    let n = sheet.points.len() as u32;
    let mut solid = Solid::default();
    solid.positions.extend(sheet.points.iter().map(|&p| top(p)));
    solid
        .positions
        .extend(sheet.points.iter().map(|&p| bottom(p)));
    let directed: FxHashSet<(u32, u32)> = sheet
        .triangles
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .collect();
    for &[a, b, c] in &sheet.triangles {
        solid.triangles.push([a, b, c]);
        solid.triangles.push([n + a, n + c, n + b]);
    }
    for &[a, b, c] in &sheet.triangles {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            if !directed.contains(&(v, u)) {
                // Boundary edge u → v: the wall runs v → u on top (the top's
                // twin) and u' → v' below (the bottom's twin).
                solid.triangles.push([v, u, n + u]);
                solid.triangles.push([v, n + u, n + v]);
            }
        }
    }
    solid
}

/// Draw up to `count` holes by rejection (at most 200 tries): a candidate from
/// `candidate` is kept when it is farther than `gap` from every kept hole's
/// circle. The first candidate is always kept.
fn draw_holes(
    draws: &mut Draws,
    count: u32,
    gap: f64,
    distance: &impl Fn(DVec3, DVec3) -> f64,
    mut candidate: impl FnMut(&mut Draws) -> Hole,
) -> Vec<Hole> {
    let mut holes: Vec<Hole> = Vec::new();
    for _ in 0..200 {
        if holes.len() as u32 == count {
            break;
        }
        let hole = candidate(draws);
        let apart = holes
            .iter()
            .all(|kept| distance(hole.centre, kept.centre) > hole.radius + kept.radius + gap);
        if apart {
            holes.push(hole);
        }
    }
    holes
}

/// A sphere shell (outer radius 1, thickness 0.04 to 0.12) with 2 to 6
/// circular holes of angular radius 0.25 to 0.6 rad, on an icosphere of 20 480
/// triangles (edges of about 0.035 rad).
pub fn shell(draws: &mut Draws) -> Solid {
    let thickness = draws.between(0.04, 0.12);
    let count = draws.count(2, 6);
    let angle = |p: DVec3, centre: DVec3| p.normalize().dot(centre).clamp(-1.0, 1.0).acos();
    let holes = draw_holes(draws, count, 0.2, &angle, |draws| Hole {
        centre: draws.direction(),
        radius: draws.between(0.25, 0.6),
    });
    shell_solid(thickness, holes)
}

/// The unit sphere's icosphere (20 480 triangles) cut by `holes` (angular
/// radii), thickened inward by `thickness`.
fn shell_solid(thickness: f64, mut holes: Vec<Hole>) -> Solid {
    let angle = |p: DVec3, centre: DVec3| p.normalize().dot(centre).clamp(-1.0, 1.0).acos();
    let sphere = procedural::icosphere(1.0, 5);
    let sheet = Sheet {
        points: sphere.positions.iter().map(|p| p.as_dvec3()).collect(),
        triangles: sphere.triangles,
    };
    settle_radii(&mut holes, &sheet.points, &angle);
    let great_circle = |a: DVec3, b: DVec3, t: f64| a.lerp(b, t).normalize();
    let cut_sheet = cut(&sheet, &holes, &angle, &great_circle);
    thicken(&cut_sheet, |p| p, |p| (1.0 - thickness) * p)
}

/// Grid cells along the plate's long side.
const PLATE_CELLS: u32 = 64;

/// A thin plate: a rectangle 2 × (1 to 2), 0.025 to 0.06 thick, with 1 to 4
/// round holes (radius 0.12 to 0.35, clear of the rim), bent with a
/// probability of 3/4 by 0.5 to 2.2 rad about a line across it, round a
/// cylinder of radius 0.1 to 0.25 (the bend of sheet metal, so the two layers
/// stay apart).
pub fn plate(draws: &mut Draws) -> Solid {
    let half_depth = draws.between(0.5, 1.0);
    let thickness = draws.between(0.025, 0.06);
    let count = draws.count(1, 4);
    let length = |p: DVec3, centre: DVec3| (p - centre).length();
    let holes = draw_holes(draws, count, 0.12, &length, |draws| {
        let radius = draws.between(0.12, 0.35);
        // half_depth ≥ 0.5, so both reaches stay positive.
        let (reach_x, reach_y) = (1.0 - radius - 0.08, half_depth - radius - 0.08);
        Hole {
            centre: DVec3::new(
                draws.between(-reach_x, reach_x),
                draws.between(-reach_y, reach_y),
                0.0,
            ),
            radius,
        }
    });
    let fold = Fold {
        angle: if draws.chance(0.75) {
            draws.between(0.5, 2.2)
        } else {
            0.0
        },
        across: {
            let psi = draws.between(0.0, std::f64::consts::PI);
            DVec3::new(psi.cos(), psi.sin(), 0.0)
        },
        offset: draws.between(-0.35, 0.35),
        radius: draws.between(0.1, 0.25),
    };
    plate_solid(half_depth, thickness, holes, &fold)
}

/// The plate's sheet (a grid over [−1, 1] × [−half_depth, half_depth]) cut by
/// `holes`, thickened and bent by `fold`.
fn plate_solid(half_depth: f64, thickness: f64, mut holes: Vec<Hole>, fold: &Fold) -> Solid {
    let cells_x = PLATE_CELLS;
    let cells_y = ((PLATE_CELLS as f64 * half_depth).round() as u32).max(1);
    let mut points = Vec::new();
    for j in 0..=cells_y {
        for i in 0..=cells_x {
            let x = -1.0 + 2.0 * i as f64 / cells_x as f64;
            let y = half_depth * (-1.0 + 2.0 * j as f64 / cells_y as f64);
            points.push(DVec3::new(x, y, 0.0));
        }
    }
    let at = |i: u32, j: u32| j * (cells_x + 1) + i;
    let mut triangles = Vec::new();
    for j in 0..cells_y {
        for i in 0..cells_x {
            // Counter-clockwise seen from +z (the top).
            triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    let sheet = Sheet { points, triangles };
    let length = |p: DVec3, centre: DVec3| (p - centre).length();
    settle_radii(&mut holes, &sheet.points, &length);
    let straight = |a: DVec3, b: DVec3, t: f64| a.lerp(b, t);
    let cut_sheet = cut(&sheet, &holes, &length, &straight);
    let half = 0.5 * thickness;
    thicken(
        &cut_sheet,
        |p| fold.bend(p + half * DVec3::Z),
        |p| fold.bend(p - half * DVec3::Z),
    )
}

/// A bend of the plane z = 0 (and of the slab about it) round a cylinder of
/// `radius` whose axis lies at height `radius` over the line `p · across =
/// offset`: the part before the line stays, the part after it wraps round the
/// cylinder through `angle` and then runs on straight.
struct Fold {
    angle: f64,
    across: DVec3,
    offset: f64,
    radius: f64,
}

impl Fold {
    /// Where the bend takes `p` (a smooth map, one to one while the slab is
    /// thinner than twice the radius and the angle below π).
    fn bend(&self, p: DVec3) -> DVec3 {
        let s = p.dot(self.across) - self.offset;
        if s <= 0.0 || self.angle == 0.0 {
            return p;
        }
        // The point's place along the fold line, kept as it is.
        let along_line = p - p.dot(self.across) * self.across - p.z * DVec3::Z;
        let arc = self.angle * self.radius;
        let alpha = (s / self.radius).min(self.angle);
        // On the cylinder: the axis at (offset, radius) in (across, z).
        let lever = self.radius - p.z;
        let mut across = self.offset + lever * alpha.sin();
        let mut up = self.radius - lever * alpha.cos();
        if s > arc {
            // Past the arc: straight on along the bent direction.
            across += (s - arc) * self.angle.cos();
            up += (s - arc) * self.angle.sin();
        }
        along_line + across * self.across + up * DVec3::Z
    }
}

#[cfg(test)]
mod tests {
    use super::super::parts::signed_volume;
    use super::*;

    #[test]
    fn a_shell_holds_the_closed_form_volume_of_a_shell_less_its_hole_sectors() {
        let (thickness, radii) = (0.1, [0.5, 0.3]);
        let holes = vec![
            Hole {
                centre: DVec3::Z,
                radius: radii[0],
            },
            Hole {
                centre: -DVec3::X,
                radius: radii[1],
            },
        ];
        let solid = shell_solid(thickness, holes);
        // Shell (4π/3)(1 − (1 − t)³), less the share (1 − cos ρ)/2 of each hole.
        let full = 4.0 / 3.0 * std::f64::consts::PI * (1.0 - (1.0f64 - thickness).powi(3));
        let kept = 1.0 - radii.iter().map(|r| (1.0 - r.cos()) / 2.0).sum::<f64>();
        let exact = full * kept;
        let relative = (signed_volume(&solid) - exact).abs() / exact;
        // The inscribed icosphere loses about 0.1 %; the polygonal holes less.
        assert!(relative < 5e-3, "relative volume error {relative}");
    }

    #[test]
    fn a_plate_holds_its_area_times_its_thickness_flat_and_folded() {
        let (half_depth, thickness) = (0.75, 0.04);
        let hole = || {
            vec![Hole {
                centre: DVec3::new(0.3, 0.1, 0.0),
                radius: 0.2,
            }]
        };
        let exact = (2.0 * 2.0 * half_depth - std::f64::consts::PI * 0.04) * thickness;
        for angle in [0.0, 1.2] {
            let fold = Fold {
                angle,
                across: DVec3::new(0.6, 0.8, 0.0),
                offset: -0.2,
                radius: 0.2,
            };
            let solid = plate_solid(half_depth, thickness, hole(), &fold);
            // Bending keeps volume (the layers stretch and shrink alike about
            // the mid-plane); the inscribed hole polygon adds a little.
            let relative = (signed_volume(&solid) - exact).abs() / exact;
            assert!(
                relative < 5e-3,
                "fold {angle}: relative volume error {relative}"
            );
        }
    }

    #[test]
    fn the_fold_keeps_lengths_on_the_mid_plane_and_the_thickness_across_it() {
        let fold = Fold {
            angle: 1.7,
            across: DVec3::new(0.0, 1.0, 0.0),
            offset: 0.1,
            radius: 0.15,
        };
        let step = 1e-6;
        for k in 0..200 {
            // Points before, on and past the arc, along the direction across the line.
            let s = -0.5 + 1.5 * k as f64 / 200.0;
            let p = DVec3::new(0.3, s, 0.0);
            let speed = (fold.bend(p + step * fold.across) - fold.bend(p)).length() / step;
            assert!((speed - 1.0).abs() < 1e-4, "s = {s}: speed {speed}");
            let h = 0.02;
            let apart = (fold.bend(p + h * DVec3::Z) - fold.bend(p - h * DVec3::Z)).length();
            assert!(
                (apart - 2.0 * h).abs() < 1e-9,
                "s = {s}: layers {apart} apart"
            );
        }
    }
}
