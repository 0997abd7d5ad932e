//! Rays from far away (50 to 1000 scene radii, as a large `r_max` or a distant
//! camera gives) aimed at points on the edges of closed meshes, where a grazing
//! ray decides hit or miss by rounding (issue 13 item 6). The BVH's box tests
//! carry a slack relative to the distance along the ray, so it must answer every
//! such ray exactly as brute force does (the same triangle test, no boxes); and
//! with Embree (another watertight test) it may differ only for rays that pass
//! within the edge band of an edge, a band that grows with the distance travelled
//! (both triangle tests round the vertices relative to the ray's origin), or
//! where an f64 reference agrees with the BVH.

use glam::Vec3;
use rayvis::accel::brute::BruteForce;
use rayvis::accel::bvh::traverse::Kernel;
use rayvis::accel::bvh::Bvh;
use rayvis::accel::Intersector;
use rayvis::geometry::Ray;
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use rayvis::scene::procedural::{icosphere, torus_tilted_about_y};
use rayvis::scene::Geometry;
use rayvis::support::isa::{available_levels, with_isa};
use rayvis::visibility::Visibility;

/// Far rays aimed at points on the edges of `geometry`'s triangles: for each
/// distance (in scene radii) and edge, an origin in a seeded random direction at
/// that distance, aimed at a random point of the edge.
fn far_edge_rays(geometry: &Geometry, seed: u64) -> Vec<Ray> {
    let mut rng = stream(seed, Domain::Evaluation, 0);
    let radius = geometry.bounds().half_diagonal();
    let mut rays = Vec::new();
    for distance in [50.0f32, 100.0, 300.0, 1000.0] {
        for index in 0..geometry.triangles.len() {
            let [a, b, _] = geometry.triangle(index);
            let s = uniform_f32(&mut rng);
            let target = a + s * (b - a);
            // A uniform direction on the sphere for the origin.
            let z = 1.0 - 2.0 * uniform_f32(&mut rng);
            let phi = std::f32::consts::TAU * uniform_f32(&mut rng);
            let r = (1.0 - z * z).max(0.0).sqrt();
            let away = Vec3::new(r * phi.cos(), r * phi.sin(), z);
            let origin = target + away * (distance * radius);
            rays.push(Ray::new(origin, (target - origin).normalize()));
        }
    }
    rays
}

/// Occlusion in f64 (Möller–Trumbore over every triangle): the f32 inputs are
/// exact in f64 and the rounding is ~1e-16 relative, so this decides every ray
/// farther than ~1e-12 from an edge, an independent reference for both back ends.
#[cfg(feature = "embree")]
fn exact_occluded(geometry: &Geometry, ray: &Ray) -> bool {
    let wide = |v: Vec3| glam::DVec3::new(v.x as f64, v.y as f64, v.z as f64);
    let (origin, direction) = (wide(ray.origin), wide(ray.direction));
    (0..geometry.triangles.len()).any(|index| {
        let [a, b, c] = geometry.triangle(index).map(wide);
        let (edge1, edge2) = (b - a, c - a);
        let p = direction.cross(edge2);
        let det = edge1.dot(p);
        if det == 0.0 {
            return false;
        }
        let offset = origin - a;
        let u = offset.dot(p) / det;
        let q = offset.cross(edge1);
        let v = direction.dot(q) / det;
        let t = edge2.dot(q) / det;
        u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0
    })
}

fn answers(backend: &dyn Visibility, rays: &[Ray]) -> Vec<bool> {
    let mut out = vec![false; rays.len()];
    backend.occluded(rays, &mut out);
    out
}

#[test]
fn far_grazing_rays_match_brute_force_exactly() {
    for (name, geometry) in [
        ("icosphere", icosphere(0.8, 3)),
        ("torus", torus_tilted_about_y(0.6, 0.2, 48, 24, 45.0)),
    ] {
        let rays = far_edge_rays(&geometry, 17);
        let brute = answers(&BruteForce::new(&geometry), &rays);
        let hits = brute.iter().filter(|&&a| a).count();
        assert!(
            hits > rays.len() / 2,
            "{name}: only {hits} of {} rays hit",
            rays.len()
        );
        // The kernel of every instruction set level this CPU runs.
        for level in available_levels() {
            let kernel = Kernel::for_level(level);
            let bvh = with_isa(level, || Bvh::build(&geometry).unwrap());
            assert_eq!(bvh.kernel(), kernel, "{level:?}");
            let bvh_answers = answers(&bvh, &rays);
            let differ: Vec<&Ray> = rays
                .iter()
                .zip(bvh_answers.iter().zip(&brute))
                .filter(|(_, (a, b))| a != b)
                .map(|(ray, _)| ray)
                .collect();
            assert!(
                differ.is_empty(),
                "{name} {kernel:?}: {} rays differ, e.g. {:?}",
                differ.len(),
                differ[0]
            );
            // Closest hits too: same primitive and t as brute force.
            let brute_force = BruteForce::new(&geometry);
            for ray in rays.iter().step_by(7) {
                assert_eq!(
                    bvh.intersect(ray),
                    brute_force.intersect(ray),
                    "{name}: {ray:?}"
                );
            }
        }
    }
}

#[cfg(feature = "embree")]
#[test]
fn far_grazing_rays_agree_with_embree_outside_the_edge_band() {
    use rayvis::accel::embree::Embree;
    use rayvis::crosscheck::edge_distance;
    for (name, geometry) in [
        ("icosphere", icosphere(0.8, 3)),
        ("torus", torus_tilted_about_y(0.6, 0.2, 48, 24, 45.0)),
    ] {
        let rays = far_edge_rays(&geometry, 23);
        let embree = Embree::build(&geometry).unwrap();
        let bvh = Bvh::build(&geometry).unwrap();
        let (embree_answers, bvh_answers) = (answers(&embree, &rays), answers(&bvh, &rays));
        let scale = geometry.bounds().half_diagonal();
        let (mut outside, mut ties) = (0, 0);
        for (index, ray) in rays.iter().enumerate() {
            if embree_answers[index] == bvh_answers[index] {
                continue;
            }
            // Every ray is aimed at an edge: a disagreement must be a tie that the two
            // watertight tests break differently. Each test rounds the vertices
            // relative to the origin, so its hit/miss boundary is uncertain by a few
            // ulps of the distance travelled: the band grows with it.
            let hit = embree.intersect(ray).or_else(|| bvh.intersect(ray));
            let Some(hit) = hit else {
                outside += 1;
                continue;
            };
            // The uncertainty is across the ray; on a surface seen at a grazing
            // angle it stretches by 1/|cos θ| (θ between the ray and the normal).
            let [v0, v1, v2] = geometry.triangle(hit.primitive as usize);
            let normal = (v1 - v0).cross(v2 - v0).normalize();
            let cosine = normal.dot(ray.direction.normalize()).abs().max(1e-3);
            let band = 1e-5 * scale + 32.0 * f32::EPSILON * hit.t * ray.direction.length() / cosine;
            let distance = edge_distance(&geometry, ray, &hit);
            // Past the band, the BVH must be the one that agrees with the f64 reference.
            if distance > band && bvh_answers[index] != exact_occluded(&geometry, ray) {
                outside += 1;
                eprintln!(
                    "{name}: embree {} bvh {}, {hit:?} {distance} from an edge (band {band}): {ray:?}",
                    embree_answers[index], bvh_answers[index]
                );
            }
            ties += 1;
        }
        assert!(
            ties < rays.len() / 20,
            "{name}: {ties} ties of {} rays",
            rays.len()
        );
        assert_eq!(
            outside, 0,
            "{name}: {outside} disagreements outside the edge band"
        );
    }
}
