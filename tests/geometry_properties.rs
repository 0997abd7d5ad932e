//! Property tests (proptest) of robust spawning: a shadow segment spawned from a
//! point found by tracing toward a triangle, aimed at any target on the side the
//! ray came from, never re-hits that triangle — at every scale from 1e-4 to 1e4
//! and for triangles far from the origin. (A plane is crossed at most once, so any
//! hit would be self-intersection from round-off.)

use glam::Vec3;
use proptest::prelude::*;
use rayvis::accel::brute::BruteForce;
use rayvis::accel::{surface_point, Intersector};
use rayvis::geometry::{spawn_segment_to, Ray};
use rayvis::scene::Geometry;
use rayvis::visibility::Visibility;

fn vec3(range: std::ops::Range<f32>) -> impl Strategy<Value = Vec3> {
    (range.clone(), range.clone(), range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn spawned_segments_never_rehit_their_triangle(
        a in vec3(-1.0..1.0), b in vec3(-1.0..1.0), c in vec3(-1.0..1.0),
        offset in vec3(-1.0..1.0),
        exponent in -4i32..=4,
        u in 0.02f32..0.96, v in 0.02f32..0.96,
        eye in vec3(-3.0..3.0),
        target in vec3(-3.0..3.0),
    ) {
        let scale = 10f32.powi(exponent);
        let shift = offset * 10.0 * scale;
        let (a, b, c) = (a * scale + shift, b * scale + shift, c * scale + shift);
        let normal = (b - a).cross(c - a);
        prop_assume!(normal.length() > 1e-3 * scale * scale);
        let v = v.min(1.0 - u - 0.01);
        prop_assume!(v > 0.01);
        let aim = (1.0 - u - v) * a + u * b + v * c;
        let eye = aim + eye * scale;
        let geometry = Geometry { positions: vec![a, b, c], triangles: vec![[0, 1, 2]], spheres: vec![] };
        let brute = BruteForce::new(&geometry);
        let ray = Ray::new(eye, (aim - eye).normalize());
        let Some(hit) = brute.intersect(&ray) else { return Ok(()) };
        let point = surface_point(&geometry, &ray, &hit);
        // Mirror the target onto the side the ray arrived from.
        let mut away = target * scale;
        if away.dot(point.normal) < 0.0 {
            away = -away;
        }
        prop_assume!(away.dot(point.normal) > 1e-3 * scale);
        let target = point.position + away;
        let segment = spawn_segment_to(&point, target);
        let mut occluded = [true];
        brute.occluded(&[segment], &mut occluded);
        prop_assert!(!occluded[0], "segment {:?} re-hit its own triangle", segment);
    }
}
