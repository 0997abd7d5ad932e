//! Renders with learned visibility against closed forms: a network that always
//! answers "visible" gives the unshadowed image (ρ/π · I cos θ / r² on the plane);
//! one that always answers "occluded" darkens exactly the plane pixels whose
//! segment to the light crosses the bounding sphere, and leaves the rest as the
//! closed form; the exact sphere oracle reproduces the ray-traced render. Rendered
//! with the evaluation's direct renderer, one point light, one sample per pixel
//! at the pixel centre region (jitter is irrelevant for the per-pixel checks, which
//! recompute the closed form at the same sample).

use glam::Vec3;
use rayvis::accel::brute::BruteForce;
use rayvis::eval::direct::{render_direct, ShadowSlots};
use rayvis::eval::fixtures::{analytic_sphere_scene, normalised_sphere_radius};
use rayvis::visibility::neural::classifiers::{Constant, SphereOracle};
use rayvis::visibility::neural::NeuralVisibility;
use rayvis::visibility::Visibility;
use std::sync::Arc;

struct NothingVisible;
impl Visibility for NothingVisible {
    fn name(&self) -> &str {
        "never"
    }
    fn occluded(&self, _segments: &[rayvis::geometry::Ray], occluded: &mut [bool]) {
        occluded.fill(false);
    }
}

#[test]
fn always_visible_and_always_occluded_networks_give_the_expected_images() {
    let scene = analytic_sphere_scene(48, 36);
    let tracer = Arc::new(BruteForce::new(&scene.geometry));
    let fallback: Arc<dyn Visibility> = tracer.clone();
    let visible = NeuralVisibility::new(Arc::new(Constant(-50.0)), fallback.clone(), 1.0, 7.0);
    let occluded = NeuralVisibility::new(Arc::new(Constant(50.0)), fallback.clone(), 1.0, 7.0);
    // Unshadowed reference: no segment is ever blocked.
    let lit = render_direct(
        &scene,
        tracer.as_ref(),
        ShadowSlots {
            receiver: &NothingVisible,
            occluder: &NothingVisible,
        },
        1,
        5,
    )
    .unwrap();
    let image_visible = render_direct(
        &scene,
        tracer.as_ref(),
        ShadowSlots {
            receiver: &visible,
            occluder: &NothingVisible,
        },
        1,
        5,
    )
    .unwrap();
    assert_eq!(image_visible, lit, "always visible = no shadow at all");
    let image_occluded = render_direct(
        &scene,
        tracer.as_ref(),
        ShadowSlots {
            receiver: &occluded,
            occluder: &NothingVisible,
        },
        1,
        5,
    )
    .unwrap();
    let counts = occluded.counts();
    assert!(counts.queried > 0 && counts.skipped > 0);
    // Every plane pixel is either black (its segment crossed the bounding sphere) or
    // exactly the unshadowed value; the number of black pixels is the query count.
    let mut dark = 0u64;
    for (a, b) in image_occluded.rgb.iter().zip(&lit.rgb) {
        if a != b {
            assert_eq!(*a, [0.0; 3]);
            dark += 1;
        }
    }
    assert_eq!(dark, counts.queried);
}

#[test]
fn unshadowed_plane_pixels_match_the_point_light_closed_form() {
    let scene = analytic_sphere_scene(32, 24);
    let tracer = BruteForce::new(&scene.geometry);
    let image = render_direct(
        &scene,
        &tracer,
        ShadowSlots {
            receiver: &NothingVisible,
            occluder: &NothingVisible,
        },
        1,
        9,
    )
    .unwrap();
    // Recompute the same jittered camera ray per pixel and the closed form there.
    let camera = rayvis::render::camera::PinholeCamera::new(&scene.camera).unwrap();
    let light = Vec3::new(0.0, 1.0, 2.0);
    let mut checked = 0;
    for y in 0..24u32 {
        for x in 0..32u32 {
            let mut rng = rayvis::sampling::rng::stream(
                9,
                rayvis::sampling::rng::Domain::Render,
                (y * 32 + x) as u64,
            );
            let u = rayvis::sampling::rng::uniform_f32(&mut rng);
            let v = rayvis::sampling::rng::uniform_f32(&mut rng);
            let ray = camera.ray(x, y, u, v);
            if ray.direction.z >= 0.0 {
                continue;
            }
            let t = (-1.0 - ray.origin.z) / ray.direction.z;
            let p = ray.at(t);
            // Skip pixels that see the sphere before the plane.
            let oc = ray.origin;
            let b = oc.dot(ray.direction);
            let r = normalised_sphere_radius();
            if b * b - (oc.length_squared() - r * r) > 0.0 {
                continue;
            }
            let d = light - p;
            let expected =
                0.8 / std::f32::consts::PI * 10.0 * (d.z / d.length()) / d.length_squared();
            let got = image.rgb[(y * 32 + x) as usize][0];
            assert!(
                (got - expected).abs() <= 1e-4 * expected,
                "({x}, {y}): {got} vs {expected}"
            );
            checked += 1;
        }
    }
    assert!(checked > 300);
}

#[test]
fn exact_oracle_network_reproduces_the_ray_traced_render() {
    let scene = analytic_sphere_scene(40, 30);
    let tracer = Arc::new(BruteForce::new(&scene.geometry));
    let fallback: Arc<dyn Visibility> = tracer.clone();
    let oracle = NeuralVisibility::new(
        Arc::new(SphereOracle {
            center: Vec3::ZERO,
            radius: normalised_sphere_radius(),
            sharpness: 100.0,
        }),
        fallback,
        1.0,
        7.0,
    );
    let traced = render_direct(
        &scene,
        tracer.as_ref(),
        ShadowSlots {
            receiver: tracer.as_ref(),
            occluder: tracer.as_ref(),
        },
        2,
        1,
    )
    .unwrap();
    let learned = render_direct(
        &scene,
        tracer.as_ref(),
        ShadowSlots {
            receiver: &oracle,
            occluder: tracer.as_ref(),
        },
        2,
        1,
    )
    .unwrap();
    let dark = traced.rgb.iter().filter(|p| p[0] == 0.0).count();
    assert!(
        dark > 20,
        "the ray-traced render has a shadow ({dark} dark pixels)"
    );
    let shadowed = traced
        .rgb
        .iter()
        .zip(&learned.rgb)
        .filter(|(a, b)| a != b)
        .count();
    // Exact oracle: identical up to segments grazing the silhouette (none expected).
    assert!(shadowed <= 2, "{shadowed} pixels differ");
}
