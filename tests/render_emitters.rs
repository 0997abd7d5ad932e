//! Visible emitters: a camera ray that meets a sphere light before any surface
//! returns the light's radiance (as in Mitsuba 3 and pbrt-v4); `hide_lights`
//! keeps the light out of the camera's view; the visibility mask, the normals
//! and the shadow rays do not depend on the choice; the effect plan says which
//! lights the camera sees.

mod render_support;

use glam::{DVec3, Vec3};
use rayvis::render::camera::PinholeCamera;
use rayvis::render::{EffectPlan, RenderOptions};
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use render_support::*;

const CENTER: Vec3 = Vec3::new(0.5, 0.3, 2.0);
const RADIUS: f32 = 0.5;
const RADIANCE: f32 = 7.0;

/// Does the ray `o + t d` (unit `d`) meet the sphere light before the plane z = −1?
/// Independent of the renderer: f64, the textbook quadratic.
fn sees_light(o: DVec3, d: DVec3) -> bool {
    let oc = o - CENTER.as_dvec3();
    let b = oc.dot(d);
    let c = oc.length_squared() - (RADIUS as f64).powi(2);
    let discriminant = b * b - c;
    if discriminant < 0.0 {
        return false;
    }
    let t = -b - discriminant.sqrt();
    let plane = (-1.0 - o.z) / d.z;
    t > 0.0 && (plane <= 0.0 || t < plane)
}

#[test]
fn pixels_that_see_the_light_show_its_radiance_and_the_rest_is_unchanged() {
    let (width, height, spp, seed) = (40u32, 30u32, 4u32, 9u64);
    let scene = plane_scene(vec![sphere_light(CENTER, RADIUS, RADIANCE)], width, height);
    let shown = render_brute(&scene, &options(spp, seed));
    let hidden = render_brute(
        &scene,
        &RenderOptions {
            hide_lights: true,
            ..options(spp, seed)
        },
    );
    let camera = PinholeCamera::new(&scene.camera).unwrap();
    let (mut full, mut none, mut hits) = (0, 0, 0u64);
    for y in 0..height {
        for x in 0..width {
            // The renderer's camera samples: (u, v) then two light numbers each.
            let pixel = (y * width + x) as usize;
            let mut rng = stream(seed, Domain::Render, pixel as u64);
            let mut seen = 0;
            for _ in 0..spp {
                let (u, v) = (uniform_f32(&mut rng), uniform_f32(&mut rng));
                let _ = (uniform_f32(&mut rng), uniform_f32(&mut rng));
                let ray = camera.ray(x, y, u, v);
                seen += sees_light(ray.origin.as_dvec3(), ray.direction.as_dvec3()) as u32;
            }
            hits += seen as u64;
            if seen == spp {
                full += 1;
                assert_eq!(
                    shown.rgb[pixel], [RADIANCE; 3],
                    "pixel ({x}, {y}) shows the light"
                );
            } else if seen == 0 {
                none += 1;
                assert_eq!(shown.rgb[pixel], hidden.rgb[pixel], "pixel ({x}, {y})");
            }
        }
    }
    assert!(full > 10 && none > 500, "{full} {none}");
    // Grazing rays may fall either side of the silhouette in f32 and f64.
    let counted = shown.stats.camera_hits_light;
    assert!(counted.abs_diff(hits) <= 2, "{counted} vs {hits}");
    assert_eq!(hidden.stats.camera_hits_light, 0);
    // What the light is in front of still counts for the shadow mask.
    assert_eq!(shown.visibility_mask, hidden.visibility_mask);
    assert_eq!(shown.normals, hidden.normals);
    assert_eq!(shown.stats.shadow_rays, hidden.stats.shadow_rays);
    assert_eq!(
        shown.stats.cone_light_samples,
        hidden.stats.cone_light_samples
    );
}

#[test]
fn the_plan_says_which_lights_the_camera_sees() {
    let in_view = plane_scene(vec![sphere_light(CENTER, RADIUS, RADIANCE)], 40, 30);
    let plan = EffectPlan::for_render(&in_view, false);
    assert_eq!(plan.visible_emitters, vec![0]);
    assert!(
        plan.lines().iter().any(|l| l.contains("visible emitter")),
        "{:?}",
        plan.lines()
    );
    let hidden = EffectPlan::for_render(&in_view, true);
    assert!(hidden.visible_emitters.is_empty());
    assert_eq!(hidden.lights[0].camera, "hidden");
    // Behind the camera (eye (0, −6, 5) looking at (0, 0, −1)): out of view.
    let behind = plane_scene(
        vec![sphere_light(Vec3::new(0.0, -9.0, 8.0), 0.5, 7.0)],
        40,
        30,
    );
    let plan = EffectPlan::for_render(&behind, false);
    assert_eq!(plan.lights[0].camera, "out of view");
    assert!(!plan.lines().iter().any(|l| l.contains("visible emitter")));
    let output = render_brute(&behind, &options(2, 1));
    assert_eq!(output.stats.camera_hits_light, 0);
    // Point lights are never seen.
    let point_light = plane_scene(vec![point(CENTER, 10.0)], 40, 30);
    assert_eq!(
        EffectPlan::for_render(&point_light, false).lights[0].camera,
        "point"
    );
}

#[test]
fn the_frustum_test_never_misses_a_light_that_a_camera_ray_meets() {
    // Lights all around the view; whenever a ray through the image meets one
    // (f64, on a grid of raster points with the edges), the plan must call it in
    // view. Some placements must be out of view for the test to mean something.
    let (mut met, mut out_of_view) = (0, 0);
    for i in 0..48 {
        let a = i as f32 * 0.77;
        let center = Vec3::new(
            4.0 * a.cos(),
            3.0 * a.sin() - 1.0,
            1.5 + 2.0 * (a * 1.7).sin(),
        );
        let radius = 0.3 + 0.2 * (a * 2.3).cos().abs();
        let scene = plane_scene(vec![sphere_light(center, radius, 3.0)], 24, 18);
        let camera = PinholeCamera::new(&scene.camera).unwrap();
        let meets = (0..=48).any(|gx| {
            (0..=36).any(|gy| {
                let ray = camera.ray(0, 0, gx as f32 * 0.5, gy as f32 * 0.5);
                let (o, d) = (ray.origin.as_dvec3(), ray.direction.as_dvec3());
                let oc = o - center.as_dvec3();
                let b = oc.dot(d);
                let discriminant = b * b - (oc.length_squared() - (radius as f64).powi(2));
                discriminant >= 0.0 && -b + discriminant.sqrt() > 0.0
            })
        });
        let plan = EffectPlan::for_render(&scene, false);
        if meets {
            met += 1;
            assert_eq!(
                plan.visible_emitters,
                vec![0],
                "light at {center}, radius {radius}"
            );
        } else if plan.visible_emitters.is_empty() {
            out_of_view += 1;
        }
    }
    assert!(
        met > 5 && out_of_view > 5,
        "{met} met, {out_of_view} out of view"
    );
}
