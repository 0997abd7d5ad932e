//! Renders (the project's renderer) with learned visibility against what they must
//! be: a network that always answers "visible" gives exactly the unshadowed image;
//! one that always answers "occluded" blackens exactly the pixels whose receiver
//! segment it was asked about (those crossing the bounding sphere) and leaves every
//! other pixel as unshadowed; the exact sphere oracle reproduces the ray-traced
//! render. One sample per pixel, so each pixel has exactly one segment.

use glam::Vec3;
use rayvis::accel::brute::BruteForce;
use rayvis::eval::fixtures::{analytic_sphere_scene, normalised_sphere_radius};
use rayvis::geometry::Ray;
use rayvis::render::{render, RenderOptions, ShadowBackends};
use rayvis::visibility::neural::classifiers::{Constant, SphereOracle};
use rayvis::visibility::neural::NeuralVisibility;
use rayvis::visibility::Visibility;
use std::sync::Arc;

/// Never occluded: the unshadowed reference.
struct Unshadowed;
impl Visibility for Unshadowed {
    fn name(&self) -> &str {
        "unshadowed"
    }
    fn occluded(&self, _segments: &[Ray], occluded: &mut [bool]) {
        occluded.fill(false);
    }
}

fn options() -> RenderOptions {
    RenderOptions {
        spp: 1,
        seed: 5,
        ..RenderOptions::default()
    }
}

#[test]
fn always_visible_and_always_occluded_networks_give_the_expected_images() {
    let scene = analytic_sphere_scene(48, 36);
    let tracer = Arc::new(BruteForce::new(&scene.geometry));
    let fallback: Arc<dyn Visibility> = tracer.clone();
    let visible = NeuralVisibility::new(Arc::new(Constant(-50.0)), fallback.clone(), 1.0, 7.0);
    let occluded = NeuralVisibility::new(Arc::new(Constant(50.0)), fallback.clone(), 1.0, 7.0);
    let lit = render(
        &scene,
        tracer.as_ref(),
        &ShadowBackends::same(&Unshadowed),
        &options(),
    )
    .unwrap();
    let learned = |receiver: &dyn Visibility| {
        let shadows = ShadowBackends {
            receiver,
            occluder: &Unshadowed,
        };
        render(&scene, tracer.as_ref(), &shadows, &options()).unwrap()
    };
    assert_eq!(
        learned(&visible).rgb,
        lit.rgb,
        "always visible = no shadow at all"
    );
    let dark_image = learned(&occluded);
    let counts = occluded.counts();
    assert!(counts.queried > 0);
    let mut dark = 0u64;
    for (a, b) in dark_image.rgb.iter().zip(&lit.rgb) {
        if a != b {
            assert_eq!(*a, [0.0; 3]);
            dark += 1;
        }
    }
    assert_eq!(dark, counts.queried, "one black pixel per network query");
    // The lit image has no black plane pixel under the light: the shadow is all
    // the network's doing.
    assert!(dark > 100);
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
    let options = RenderOptions {
        spp: 2,
        seed: 1,
        ..RenderOptions::default()
    };
    let traced = render(
        &scene,
        tracer.as_ref(),
        &ShadowBackends::same(tracer.as_ref()),
        &options,
    )
    .unwrap();
    let lit = render(
        &scene,
        tracer.as_ref(),
        &ShadowBackends::same(&Unshadowed),
        &options,
    )
    .unwrap();
    let shadows = ShadowBackends {
        receiver: &oracle,
        occluder: tracer.as_ref(),
    };
    let learned = render(&scene, tracer.as_ref(), &shadows, &options).unwrap();
    let shadow_pixels = traced
        .rgb
        .iter()
        .zip(&lit.rgb)
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        shadow_pixels > 20,
        "the ray-traced render has a shadow ({shadow_pixels} px)"
    );
    let differ = traced
        .rgb
        .iter()
        .zip(&learned.rgb)
        .filter(|(a, b)| a != b)
        .count();
    assert!(differ <= 2, "{differ} pixels differ");
}
