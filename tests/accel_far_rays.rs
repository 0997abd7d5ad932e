//! Rays from far away (50 to 1000 scene radii, as a large `r_max` or a distant
//! camera gives) aimed at points on the edges of closed meshes, where a grazing
//! ray decides hit or miss by rounding (issue 13 item 6). The BVH's box tests
//! carry a slack relative to the distance along the ray, so it must answer every
//! such ray exactly as brute force does (the same triangle test, no boxes); and
//! with Embree (another watertight test) it may differ only for rays that pass
//! within the edge band of an edge.

use glam::Vec3;
use rayvis::accel::brute::BruteForce;
use rayvis::accel::bvh::traverse::Kernel;
use rayvis::accel::bvh::Bvh;
use rayvis::accel::Intersector;
use rayvis::crosscheck::meshes::{icosphere, torus};
use rayvis::geometry::Ray;
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use rayvis::scene::Geometry;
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

fn answers(backend: &dyn Visibility, rays: &[Ray]) -> Vec<bool> {
    let mut out = vec![false; rays.len()];
    backend.occluded(rays, &mut out);
    out
}

#[test]
fn far_grazing_rays_match_brute_force_exactly() {
    for (name, geometry) in [
        ("icosphere", icosphere(0.8, 3)),
        ("torus", torus(0.6, 0.2, 48, 24, 45.0)),
    ] {
        let rays = far_edge_rays(&geometry, 17);
        let brute = answers(&BruteForce::new(&geometry), &rays);
        let hits = brute.iter().filter(|&&a| a).count();
        assert!(hits > rays.len() / 2, "{name}: only {hits} of {} rays hit", rays.len());
        for kernel in [Kernel::Portable, Kernel::detect()] {
            let bvh = Bvh::build(&geometry).unwrap().with_kernel(kernel);
            let bvh_answers = answers(&bvh, &rays);
            let differ: Vec<&Ray> = rays
                .iter()
                .zip(bvh_answers.iter().zip(&brute))
                .filter(|(_, (a, b))| a != b)
                .map(|(ray, _)| ray)
                .collect();
            assert!(differ.is_empty(), "{name} {kernel:?}: {} rays differ, e.g. {:?}", differ.len(), differ[0]);
            // Closest hits too: same primitive and t as brute force.
            let brute_force = BruteForce::new(&geometry);
            for ray in rays.iter().step_by(7) {
                assert_eq!(bvh.intersect(ray), brute_force.intersect(ray), "{name}: {ray:?}");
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
        ("torus", torus(0.6, 0.2, 48, 24, 45.0)),
    ] {
        let rays = far_edge_rays(&geometry, 23);
        let embree = Embree::build(&geometry).unwrap();
        let bvh = Bvh::build(&geometry).unwrap();
        let (embree_answers, bvh_answers) = (answers(&embree, &rays), answers(&bvh, &rays));
        let scale = geometry.bounds().half_diagonal();
        let mut outside = 0;
        for (index, ray) in rays.iter().enumerate() {
            if embree_answers[index] == bvh_answers[index] {
                continue;
            }
            // Every ray is aimed at an edge: a disagreement must be a grazing tie,
            // with the hit of the back end that found one within the band.
            let hit = embree.intersect(ray).or_else(|| bvh.intersect(ray));
            let distance = hit.map_or(f32::INFINITY, |h| edge_distance(&geometry, ray, &h));
            if distance > 1e-5 * scale {
                outside += 1;
            }
        }
        assert_eq!(outside, 0, "{name}: {outside} disagreements outside the edge band");
    }
}
