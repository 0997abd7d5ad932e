//! Hard cases every geometric back end must get right, each run over Embree (robust),
//! the BVH and brute force: self-intersection of spawned rays across scene scales,
//! rays aimed exactly at shared edges and vertices of closed meshes, ±0.0 direction
//! components, origins on bounding-box faces, invalid rays and degenerate triangles.
//! In a build without the `embree` feature they run over the BVH and brute force.

use glam::Vec3;
use rand::RngCore;
use rayvis::accel::bvh::Bvh;
#[cfg(feature = "embree")]
use rayvis::accel::embree::Embree;
use rayvis::accel::{brute::BruteForce, surface_point, Hit, Intersector, Tracer};
use rayvis::geometry::{spawn_ray, spawn_segment_to, Ray};
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use rayvis::scene::procedural::{cube, icosphere, scaled, torus_tilted_about_y};
use rayvis::scene::{Geometry, Sphere};

/// Every back end over `geometry`.
fn backends(geometry: &Geometry) -> Vec<Box<dyn Tracer>> {
    vec![
        #[cfg(feature = "embree")]
        Box::new(Embree::build(geometry).expect("embree builds")),
        Box::new(Bvh::build(geometry).expect("bvh builds")),
        Box::new(BruteForce::new(geometry)),
    ]
}

/// The back end's short name.
fn name(backend: &dyn Tracer) -> &str {
    backend.name()
}

fn occluded(backend: &dyn Tracer, ray: &Ray) -> bool {
    let mut answer = [true];
    backend.occluded(std::slice::from_ref(ray), &mut answer);
    answer[0]
}

/// Outward unit normal of triangle `index` (meshes wound counter-clockwise outside).
fn outward_normal(geometry: &Geometry, index: usize) -> Vec3 {
    let [a, b, c] = geometry.triangle(index);
    (b - a).cross(c - a).normalize()
}

#[test]
fn spawned_rays_never_rehit_their_own_surface_across_scales() {
    for scale in [1e-4f32, 1e-2, 1.0, 1e2, 1e4] {
        let geometry = scaled(&icosphere(1.0, 2), scale);
        let light = Vec3::new(3.0, 2.0, 4.0) * scale;
        let mut rng = stream(1, Domain::Evaluation, scale.to_bits() as u64);
        for backend in backends(&geometry) {
            for index in 0..geometry.triangles.len() {
                // A camera-like ray from outside onto a random point of the triangle.
                let (mut u, mut v) = (uniform_f32(&mut rng), uniform_f32(&mut rng));
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                let [a, b, c] = geometry.triangle(index);
                let target = (1.0 - u - v) * a + u * b + v * c;
                let normal = outward_normal(&geometry, index);
                let eye = target + normal * scale;
                let primary = Ray::new(eye, (target - eye).normalize());
                let Some(hit) = backend.intersect(&primary) else {
                    panic!(
                        "{}: scale {scale}: primary ray missed triangle {index}",
                        name(backend.as_ref())
                    );
                };
                let point = surface_point(&geometry, &primary, &hit);
                // Toward a light on the front side: the convex mesh cannot occlude.
                if normal.dot(light - point.position) > 0.0 {
                    let segment = spawn_segment_to(&point, light);
                    assert!(
                        !occluded(backend.as_ref(), &segment),
                        "{}: scale {scale}: triangle {index} shadows itself",
                        name(backend.as_ref())
                    );
                }
                // Into the mesh: the next hit is the far side, never the start triangle.
                let inward = spawn_ray(&point, -point.normal);
                let next = backend.intersect(&inward).expect("closed mesh");
                assert!(
                    next.primitive != hit.primitive && next.t > 0.1 * scale,
                    "{}: scale {scale}: re-hit {:?} after {:?}",
                    name(backend.as_ref()),
                    next,
                    hit
                );
            }
        }
    }
}

/// Interior points and targets on every vertex, edge midpoint and edge point.
fn edge_and_vertex_targets(geometry: &Geometry) -> Vec<Vec3> {
    let mut targets = geometry.positions.clone();
    for triangle in &geometry.triangles {
        for k in 0..3 {
            let a = geometry.positions[triangle[k] as usize];
            let b = geometry.positions[triangle[(k + 1) % 3] as usize];
            for s in [0.5f32, 0.25, 1.0 / 3.0, 0.9] {
                targets.push(a + s * (b - a));
            }
        }
    }
    targets
}

#[test]
fn rays_aimed_at_shared_edges_and_vertices_from_inside_never_escape() {
    let meshes = [
        ("cube", cube(2.0)),
        ("icosphere", icosphere(1.0, 1)),
        ("cube 1e3", scaled(&cube(2.0), 1e3)),
    ];
    for (mesh, geometry) in &meshes {
        let scale = geometry.bounds().half_diagonal();
        let origins = [Vec3::ZERO, Vec3::new(0.1, -0.2, 0.3) * scale / 2.0];
        for backend in backends(geometry) {
            for origin in origins {
                for target in edge_and_vertex_targets(geometry) {
                    let ray = Ray::new(origin, target - origin);
                    assert!(
                        backend.intersect(&ray).is_some(),
                        "{}: {mesh}: ray toward {target} escaped",
                        name(backend.as_ref())
                    );
                    let unit = Ray::new(origin, (target - origin).normalize());
                    assert!(
                        occluded(backend.as_ref(), &unit),
                        "{}: {mesh}",
                        name(backend.as_ref())
                    );
                }
            }
        }
    }
}

#[test]
fn zero_and_negative_zero_direction_components() {
    let geometry = cube(2.0);
    for backend in backends(&geometry) {
        for sx in [0.0f32, -0.0] {
            for sy in [0.0f32, -0.0] {
                let down = Ray::new(Vec3::new(0.5, 0.25, 5.0), Vec3::new(sx, sy, -1.0));
                let hit = backend.intersect(&down).expect("hits the top face");
                assert!(
                    (hit.t - 4.0).abs() < 1e-5,
                    "{}: {hit:?}",
                    name(backend.as_ref())
                );
                let across = Ray::new(Vec3::new(-5.0, 0.3, 0.2), Vec3::new(1.0, sx, sy));
                let hit = backend.intersect(&across).expect("hits the −x face");
                assert!(
                    (hit.t - 4.0).abs() < 1e-5,
                    "{}: {hit:?}",
                    name(backend.as_ref())
                );
                let beside = Ray::new(Vec3::new(-5.0, 1.5, 0.2), Vec3::new(1.0, sx, sy));
                assert!(
                    backend.intersect(&beside).is_none(),
                    "{}",
                    name(backend.as_ref())
                );
                assert!(
                    occluded(backend.as_ref(), &down),
                    "{}",
                    name(backend.as_ref())
                );
            }
        }
    }
}

#[test]
fn rays_starting_on_bounding_box_faces() {
    let geometry = cube(2.0);
    for backend in backends(&geometry) {
        for &(origin, inward) in &[
            (Vec3::new(1.0, 0.3, -0.2), -Vec3::X),
            (Vec3::new(0.3, -1.0, 0.6), Vec3::Y),
            (Vec3::new(-0.4, 0.1, 1.0), -Vec3::Z),
        ] {
            // Inward: the opposite face at t = 2 (the start face is at t = 0, not > 0).
            let hit = backend
                .intersect(&Ray::new(origin, inward))
                .expect("far face");
            assert!(
                (hit.t - 2.0).abs() < 1e-5,
                "{}: {hit:?}",
                name(backend.as_ref())
            );
            // Outward: nothing lies ahead.
            assert!(
                backend.intersect(&Ray::new(origin, -inward)).is_none(),
                "{}: outward ray from {origin} hit",
                name(backend.as_ref())
            );
            // Inward from just outside the face: hits the start face.
            let outside = origin - inward * 1e-3;
            let hit = backend
                .intersect(&Ray::new(outside, inward))
                .expect("near face");
            assert!(
                (hit.t - 1e-3).abs() < 1e-6,
                "{}: {hit:?}",
                name(backend.as_ref())
            );
        }
        // Origins on the box of a mesh that touches it only at vertices.
        let sphere = icosphere(1.0, 0);
        let box_face = sphere.bounds().max.x;
        for inner in backends(&sphere) {
            let ray = Ray::new(Vec3::new(box_face, 0.0, 0.0), -Vec3::X);
            assert!(inner.intersect(&ray).is_some(), "{}", name(inner.as_ref()));
        }
    }
}

#[test]
fn invalid_rays_have_defined_answers() {
    let mut geometry = cube(2.0);
    geometry.spheres.push(Sphere {
        center: Vec3::new(0.0, 0.0, 4.0),
        radius: 0.5,
    });
    let o = Vec3::new(0.1, 0.2, 3.0);
    let invalid = [
        Ray::new(Vec3::new(f32::NAN, 0.0, 3.0), -Vec3::Z),
        Ray::new(o, Vec3::new(0.0, f32::NAN, -1.0)),
        Ray::new(o, Vec3::new(0.0, 0.0, f32::NEG_INFINITY)),
        Ray::new(Vec3::new(0.0, f32::INFINITY, 3.0), -Vec3::Z),
        Ray::new(o, Vec3::ZERO),
        Ray::with_t_max(o, -Vec3::Z, -1.0),
        Ray::with_t_max(o, -Vec3::Z, f32::NAN),
        Ray::with_t_max(o, -Vec3::Z, f32::NEG_INFINITY),
    ];
    for backend in backends(&geometry) {
        for ray in &invalid {
            assert!(
                backend.intersect(ray).is_none(),
                "{}: {ray:?}",
                name(backend.as_ref())
            );
            assert!(
                !occluded(backend.as_ref(), ray),
                "{}: {ray:?}",
                name(backend.as_ref())
            );
        }
        // Zero-length segment, huge but finite origin, denormal direction: no crash.
        assert!(!occluded(
            backend.as_ref(),
            &Ray::with_t_max(o, -Vec3::Z, 0.0)
        ));
        let _ = backend.intersect(&Ray::new(Vec3::splat(1e30), -Vec3::ONE));
        let _ = backend.intersect(&Ray::new(o, Vec3::new(0.0, 0.0, -1e-40)));
        // A batch mixing valid and invalid rays answers each one.
        let mut batch: Vec<Ray> = invalid.to_vec();
        batch.push(Ray::new(o, -Vec3::Z));
        let mut answers = vec![true; batch.len()];
        backend.occluded(&batch, &mut answers);
        assert_eq!(
            answers.iter().filter(|&&a| a).count(),
            1,
            "{}",
            name(backend.as_ref())
        );
        assert!(answers[batch.len() - 1]);
    }
}

#[test]
fn degenerate_triangles_build_and_answer_correctly_for_the_others() {
    let clean = cube(2.0);
    let mut geometry = clean.clone();
    let base = geometry.positions.len() as u32;
    geometry.positions.extend([
        Vec3::new(0.0, 0.0, 3.0),
        Vec3::new(1.0, 0.0, 3.0),
        Vec3::new(2.0, 0.0, 3.0),
    ]);
    // A repeated vertex, three collinear points, a point triangle, and a zero-area
    // sliver along a cube edge.
    geometry.triangles.extend([
        [base, base, base + 1],
        [base, base + 1, base + 2],
        [base + 1, base + 1, base + 1],
        [0, 1, 1],
    ]);
    let reference = BruteForce::new(&clean);
    let mut rng = stream(2, Domain::Evaluation, 0);
    for backend in backends(&geometry) {
        // Rays through the degenerate triangles' line see nothing there.
        let through = Ray::new(Vec3::new(0.5, 0.0, 5.0), -Vec3::Z);
        let hit = backend.intersect(&through).expect("cube top");
        assert!(
            (hit.t - 4.0).abs() < 1e-5 && hit.primitive < 12,
            "{}",
            name(backend.as_ref())
        );
        assert!(backend
            .intersect(&Ray::new(Vec3::new(1.0, 0.0, 5.0), Vec3::Z))
            .is_none());
        for _ in 0..2000 {
            let ray = random_ray(&mut rng, 3.0);
            let expected = reference.intersect(&ray).map(|h| h.t);
            let got = backend.intersect(&ray).map(|h| h.t);
            match (expected, got) {
                (Some(a), Some(b)) => {
                    assert!((a - b).abs() < 1e-4, "{}: {ray:?}", name(backend.as_ref()))
                }
                (None, None) => {}
                _ => {
                    // Allowed only at the cube's edges (shared-edge ties).
                    let hit = expected.or(got).unwrap();
                    let p = ray.at(hit);
                    let on_edge = p
                        .abs()
                        .to_array()
                        .iter()
                        .filter(|c| (**c - 1.0).abs() < 1e-4)
                        .count()
                        >= 2;
                    assert!(
                        on_edge,
                        "{}: {ray:?} {expected:?} {got:?}",
                        name(backend.as_ref())
                    );
                }
            }
        }
    }
}

/// A ray from a random point of `[−extent, extent]³` in a uniform random direction.
fn random_ray(rng: &mut impl RngCore, extent: f32) -> Ray {
    let mut u = || uniform_f32(rng) * 2.0 - 1.0;
    let origin = Vec3::new(u(), u(), u()) * extent;
    let direction = loop {
        let d = Vec3::new(u(), u(), u());
        if d.length_squared() > 1e-4 && d.length_squared() <= 1.0 {
            break d.normalize();
        }
    };
    Ray::new(origin, direction)
}

#[test]
fn tilted_torus_backends_agree_on_axis_rays() {
    // Rays along the coordinate axes (two zero components each) through the hole and
    // the tube of the tilted torus: every back end gives the same closest t.
    let geometry = torus_tilted_about_y(0.7, 0.25, 48, 24, 45.0);
    let all = backends(&geometry);
    let mut checked = 0;
    for i in -10..=10 {
        for j in -10..=10 {
            let (a, b) = (i as f32 * 0.09, j as f32 * 0.09);
            for ray in [
                Ray::new(Vec3::new(a, b, 3.0), Vec3::new(0.0, -0.0, -1.0)),
                Ray::new(Vec3::new(-3.0, a, b), Vec3::X),
                Ray::new(Vec3::new(a, 3.0, b), -Vec3::Y),
            ] {
                // Brute force, the last back end, is the reference.
                let hits: Vec<Option<Hit>> = all.iter().map(|b| b.intersect(&ray)).collect();
                let reference = hits[hits.len() - 1].map(|h| h.t);
                for (backend, hit) in all.iter().zip(&hits) {
                    match (reference, hit.map(|h| h.t)) {
                        (Some(r), Some(t)) => {
                            assert!((r - t).abs() < 1e-4, "{}", name(backend.as_ref()))
                        }
                        (None, None) => {}
                        (r, t) => {
                            let hit = hits.iter().flatten().next().unwrap();
                            let d = rayvis::crosscheck::edge_distance(&geometry, &ray, hit);
                            assert!(
                                d < 1e-5,
                                "{}: {ray:?} {r:?} vs {t:?}",
                                name(backend.as_ref())
                            );
                        }
                    }
                }
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 21 * 21 * 3);
}
