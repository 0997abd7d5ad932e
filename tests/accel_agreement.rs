//! Embree, the BVH and brute force on the same seeded queries: Algorithm-1 rays
//! (occlusion) and random rays (closest hit), over closed meshes, an analytic sphere
//! and a mix. Disagreements are allowed only inside the edge band of
//! `crosscheck` (shared-edge ties); closest `t` must agree to 1e-4 relative.
//! Needs the `embree` feature (the BVH is compared with brute force alone in
//! `accel_hard_cases` then).
#![cfg(feature = "embree")]

use glam::Vec3;
use rayvis::accel::bvh::Bvh;
use rayvis::accel::embree::{Embree, EmbreeOptions, QueryPath};
use rayvis::accel::{brute::BruteForce, Intersector, Tracer};
use rayvis::crosscheck::{
    algorithm1_rays, crosscheck_backends, edge_distance, CrosscheckOptions, DEFAULT_EDGE_BAND,
};
use rayvis::geometry::Ray;
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use rayvis::scene::procedural::{cube, icosphere, torus_tilted_about_y};
use rayvis::scene::{Camera, DirectionSampler, Geometry, RadialLaw, SamplingParams, Sphere};
use rayvis::visibility::Visibility;

fn params(sampler: DirectionSampler) -> SamplingParams {
    SamplingParams {
        alpha: 0.15,
        r_min: 1.0,
        r_max: 7.0,
        radial: RadialLaw::Uniform,
        sampler,
    }
}

/// The test scenes: each fits inside the unit sphere (r_min = 1).
fn scenes() -> Vec<(&'static str, Geometry)> {
    let mut mixed = torus_tilted_about_y(0.55, 0.15, 40, 20, 45.0);
    mixed.spheres.push(Sphere {
        center: Vec3::new(0.0, 0.0, 0.0),
        radius: 0.3,
    });
    mixed.spheres.push(Sphere {
        center: Vec3::new(0.5, 0.5, 0.2),
        radius: 0.1,
    });
    vec![
        ("cube", cube(1.0)),
        ("icosphere", icosphere(0.8, 3)),
        ("torus", torus_tilted_about_y(0.6, 0.2, 64, 32, 45.0)),
        (
            "sphere",
            Geometry {
                spheres: vec![Sphere {
                    center: Vec3::ZERO,
                    radius: 0.85,
                }],
                ..Geometry::default()
            },
        ),
        ("mixed", mixed),
    ]
}

fn backends(geometry: &Geometry) -> Vec<Box<dyn Tracer>> {
    vec![
        Box::new(Embree::build(geometry).unwrap()),
        Box::new(Bvh::build(geometry).unwrap()),
        Box::new(BruteForce::new(geometry)),
    ]
}

fn random_rays(count: usize, seed: u64) -> Vec<Ray> {
    let mut rng = stream(seed, Domain::Evaluation, 99);
    (0..count)
        .map(|i| {
            let mut u = || uniform_f32(&mut rng) * 2.0 - 1.0;
            let origin = Vec3::new(u(), u(), u()) * 1.5;
            let direction = Vec3::new(u(), u(), u()).normalize_or(Vec3::Z);
            // Every third ray is a finite segment.
            let t_max = if i % 3 == 0 { 1.0 } else { f32::INFINITY };
            Ray::with_t_max(origin, direction, t_max)
        })
        .collect()
}

#[test]
fn backends_agree_on_algorithm1_occlusion_except_at_edges() {
    for (name, geometry) in scenes() {
        let band = DEFAULT_EDGE_BAND * geometry.bounds().half_diagonal();
        let all = backends(&geometry);
        let reference = &all[2];
        for sampler in [DirectionSampler::Cone, DirectionSampler::Naive] {
            let rays = algorithm1_rays(&params(sampler), 7, 6000);
            let answers: Vec<Vec<bool>> = all
                .iter()
                .map(|backend| {
                    let mut out = vec![false; rays.len()];
                    backend.occluded(&rays, &mut out);
                    out
                })
                .collect();
            let hits = answers[2].iter().filter(|&&a| a).count();
            assert!(hits > 50, "{name}: only {hits} occluded rays: a weak test");
            for (backend, answer) in all.iter().zip(&answers) {
                for (index, ray) in rays.iter().enumerate() {
                    if answer[index] == answers[2][index] {
                        continue;
                    }
                    let witness = if answer[index] {
                        Intersector::intersect(backend.as_ref(), ray)
                    } else {
                        reference.intersect(ray)
                    };
                    let distance =
                        witness.map_or(f32::INFINITY, |h| edge_distance(&geometry, ray, &h));
                    assert!(
                        distance <= band,
                        "{name}: {} disagrees with brute force on {ray:?} (edge distance {distance})",
                        backend.name()
                    );
                }
            }
        }
    }
}

#[test]
fn backends_agree_on_closest_hits_of_random_rays() {
    for (name, geometry) in scenes() {
        let scale = geometry.bounds().half_diagonal();
        let band = DEFAULT_EDGE_BAND * scale;
        let all = backends(&geometry);
        let rays = random_rays(6000, 3);
        let mut compared = 0;
        for ray in &rays {
            let reference = all[2].intersect(ray);
            for backend in &all[..2] {
                let hit = backend.intersect(ray);
                match (reference, hit) {
                    (None, None) => {}
                    (Some(a), Some(b)) => {
                        compared += 1;
                        let relative = (a.t - b.t).abs() / (a.t.min(b.t) + scale);
                        let tie = a.primitive == b.primitive
                            || edge_distance(&geometry, ray, &a) <= band
                            || relative <= 1e-6;
                        assert!(
                            relative <= 1e-4 && tie,
                            "{name}: {} {b:?} vs brute {a:?} on {ray:?}",
                            backend.name()
                        );
                        assert!((b.u + b.v) <= 1.0 + 1e-5 && b.u >= -1e-6 && b.v >= -1e-6);
                    }
                    (Some(h), None) | (None, Some(h)) => {
                        let distance = edge_distance(&geometry, ray, &h);
                        assert!(
                            distance <= band,
                            "{name}: {} hit/miss disagreement on {ray:?} ({distance})",
                            backend.name()
                        );
                    }
                }
            }
        }
        assert!(compared > 500, "{name}: only {compared} hits compared");
    }
}

#[test]
fn embree_query_paths_and_non_robust_mode_agree_with_robust_single_rays() {
    let geometry = torus_tilted_about_y(0.6, 0.2, 64, 32, 45.0);
    let rays = algorithm1_rays(&params(DirectionSampler::Cone), 11, 5000);
    let robust = Embree::build(&geometry)
        .unwrap()
        .with_query_path(QueryPath::Single);
    let mut expected = vec![false; rays.len()];
    robust.occluded(&rays, &mut expected);
    let mut embree = robust;
    for path in [QueryPath::Packet8, QueryPath::Packet16, QueryPath::Stream] {
        embree = embree.with_query_path(path);
        let mut answers = vec![false; rays.len()];
        embree.occluded(&rays, &mut answers);
        assert_eq!(answers, expected, "{path:?}");
    }
    // The non-robust build may differ only on a handful of edge-grazing rays.
    let fast = Embree::build_with(
        &geometry,
        EmbreeOptions {
            robust: false,
            ..EmbreeOptions::default()
        },
    )
    .unwrap();
    let mut answers = vec![false; rays.len()];
    fast.occluded(&rays, &mut answers);
    let differ = answers
        .iter()
        .zip(&expected)
        .filter(|(a, b)| a != b)
        .count();
    assert!(differ <= rays.len() / 1000, "{differ} differences");
}

#[test]
fn crosscheck_finds_no_mismatch_outside_the_edge_band() {
    let camera = Camera {
        eye: Vec3::new(0.0, -4.0, 1.5),
        target: Vec3::ZERO,
        up: Vec3::Z,
        fov_y_deg: 40.0,
        width: 64,
        height: 48,
    };
    for (name, geometry) in scenes() {
        let embree = Embree::build(&geometry).unwrap();
        let bvh = Bvh::build(&geometry).unwrap();
        let options = CrosscheckOptions {
            rays: 20_000,
            seed: 5,
            edge_band: DEFAULT_EDGE_BAND,
        };
        let report = crosscheck_backends(
            &geometry,
            &embree,
            &bvh,
            &params(DirectionSampler::Cone),
            Some(&camera),
            &options,
        )
        .unwrap();
        assert_eq!(report.occlusion_rays, 20_000);
        assert_eq!(report.camera_rays, 64 * 48);
        assert!(report.occluded_fraction > 0.05, "{name}: {report:?}");
        assert_eq!(report.mismatches_outside_edge_band, 0, "{name}: {report:?}");
        assert!(report.max_relative_t_difference < 1e-4);
        assert!(report.embree_mrays_per_s > 0.0 && report.bvh_mrays_per_s > 0.0);
    }
}
