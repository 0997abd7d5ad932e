//! The effect plan is what is simulated, nothing more: per-effect ray counts for
//! each kind of scene; the hard cases (tiny and huge lights, a light touching the
//! surface, grazing light, a camera inside the scene) give finite images;
//! determinism across thread counts; bad input is refused as `Error::Input`.

mod render_support;

use glam::Vec3;
use rayvis::accel::{build_backend, Backend};
use rayvis::render::{relative_rmse, render, EffectPlan, RenderOptions, ShadowBackends};
use rayvis::visibility::Visibility;
use rayvis::Error;
use render_support::*;
use std::sync::atomic::{AtomicU64, Ordering};

#[test]
fn no_light_renders_black_and_traces_nothing() {
    let scene = sphere_scene(vec![], 16, 12);
    let plan = EffectPlan::for_scene(&scene);
    assert!(plan.black);
    let output = render_brute(&scene, &options(4, 0));
    assert!(output.rgb.iter().all(|p| *p == [0.0; 3]));
    let mut stats = output.stats;
    stats.seconds = 0.0;
    assert_eq!(stats, Default::default(), "nothing traced");
}

#[test]
fn point_light_gives_exactly_one_segment_per_shading_point_and_no_light_sampling() {
    let scene = sphere_scene(vec![point(Vec3::new(0.5, 0.5, 3.0), 10.0)], 32, 24);
    let plan = EffectPlan::for_scene(&scene);
    assert_eq!(plan.lights[0].shadows, "hard");
    assert!(plan.self_shadowing);
    let s = render_brute(&scene, &options(4, 2)).stats;
    assert_eq!(s.camera_rays, 32 * 24 * 4);
    assert_eq!(s.cone_light_samples + s.inside_light_samples, 0);
    let shading_points = s.camera_hits_receiver + s.camera_hits_occluder;
    assert_eq!(s.point_light_samples + s.facing_away, shading_points);
    // Every light sample is resolved in exactly one way.
    assert_eq!(
        s.point_light_samples,
        s.shadow_rays + s.visible_outside_bounding_sphere + s.blocked_by_receiver
    );
    assert_eq!(s.shadow_rays, s.shadow_rays_receiver + s.shadow_rays_self);
    assert!(
        s.shadow_rays_self > 0
            && s.shadow_rays_receiver > 0
            && s.visible_outside_bounding_sphere > 0
    );
    assert!(
        s.facing_away > 0,
        "the sphere's far side faces away from the light"
    );
    assert_eq!(s.blocked_by_receiver, 0);
}

#[test]
fn sphere_light_samples_the_cone_and_never_the_point_path() {
    let scene = sphere_scene(
        vec![sphere_light(Vec3::new(0.5, 0.5, 3.0), 0.5, 4.0)],
        24,
        16,
    );
    assert_eq!(EffectPlan::for_scene(&scene).lights[0].sampling, "cone");
    let s = render_brute(&scene, &options(2, 2)).stats;
    assert_eq!(s.point_light_samples, 0);
    assert!(s.cone_light_samples > 0);
}

#[test]
fn without_an_occluder_no_segment_is_traced() {
    let scene = plane_scene(
        vec![sphere_light(Vec3::new(0.0, 0.0, 2.0), 0.5, 4.0)],
        16,
        12,
    );
    let plan = EffectPlan::for_scene(&scene);
    assert!(!plan.occluder && !plan.self_shadowing);
    let s = render_brute(&scene, &options(2, 2)).stats;
    assert_eq!(s.shadow_rays, 0);
    assert_eq!(s.visible_outside_bounding_sphere, 0);
}

#[test]
fn a_light_below_the_ground_is_blocked_analytically_and_lights_only_the_occluder() {
    let mut scene = sphere_scene(vec![point(Vec3::new(0.0, 0.0, -3.0), 10.0)], 32, 24);
    scene.camera.eye = Vec3::new(0.0, -6.0, 0.5);
    let plan = EffectPlan::for_scene(&scene);
    assert_eq!(plan.lights[0].behind_receivers, vec![0]);
    let output = render_brute(&scene, &options(2, 2));
    let s = output.stats;
    // Receiver points face away from a light below them: no segment at all.
    assert_eq!(s.shadow_rays_receiver, 0);
    // The sphere's lower half sees the light, but its segments cross the ground.
    assert!(s.blocked_by_receiver > 0);
    assert_eq!(s.shadow_rays_self, 0);
    assert!(output.rgb.iter().all(|p| *p == [0.0; 3]));
}

#[test]
fn occluder_and_receiver_segments_go_to_their_own_back_ends() {
    struct Counting<'a>(&'a dyn Visibility, AtomicU64);
    impl Visibility for Counting<'_> {
        fn name(&self) -> &str {
            "counting"
        }
        fn occluded(&self, segments: &[rayvis::geometry::Ray], occluded: &mut [bool]) {
            self.1.fetch_add(segments.len() as u64, Ordering::Relaxed);
            self.0.occluded(segments, occluded);
        }
    }
    let scene = sphere_scene(vec![point(Vec3::new(0.5, 0.5, 3.0), 10.0)], 24, 16);
    let tracer = build_backend(Backend::Brute, &scene.geometry).unwrap();
    let receiver = Counting(tracer.as_ref(), AtomicU64::new(0));
    let occluder = Counting(tracer.as_ref(), AtomicU64::new(0));
    let shadows = ShadowBackends {
        receiver: &receiver,
        occluder: &occluder,
    };
    let output = render(&scene, tracer.as_ref(), &shadows, &options(2, 4)).unwrap();
    assert_eq!(
        receiver.1.load(Ordering::Relaxed),
        output.stats.shadow_rays_receiver
    );
    assert_eq!(
        occluder.1.load(Ordering::Relaxed),
        output.stats.shadow_rays_self
    );
    assert!(output.stats.shadow_rays_self > 0);
}

/// A back end that forwards to a tracer, keeps the farthest closest approach to
/// the origin of the segments it is asked about, and says it traces geometry or not.
struct Recording<'a> {
    tracer: &'a dyn Visibility,
    traces_geometry: bool,
    farthest_approach_bits: AtomicU64,
}

impl Visibility for Recording<'_> {
    fn name(&self) -> &str {
        "recording"
    }
    fn traces_geometry(&self) -> bool {
        self.traces_geometry
    }
    fn occluded(&self, segments: &[rayvis::geometry::Ray], occluded: &mut [bool]) {
        for segment in segments {
            // Closest point of the segment to the origin.
            let t = (-segment.origin.dot(segment.direction)).clamp(0.0, segment.t_max);
            let approach = segment.at(t).length();
            self.farthest_approach_bits
                .fetch_max(u64::from(approach.to_bits()), Ordering::Relaxed);
        }
        self.tracer.occluded(segments, occluded);
    }
}

#[test]
fn a_learned_back_end_sees_the_whole_sphere_and_a_tracer_only_the_occluders() {
    // A sphere of radius 0.5 inside the r_min = 1 sphere of the learned domain.
    let mut scene = sphere_scene(vec![point(Vec3::new(0.5, 0.5, 3.0), 10.0)], 32, 24);
    scene.geometry.spheres[0].radius = 0.5;
    scene.normalisation.r_min = 1.0;
    let plan = EffectPlan::for_scene(&scene);
    // Closed forms: the farthest point is at 0.5, the learned domain r_min = 1.
    assert!((plan.occluder_radius - 0.5 * 1.001).abs() < 1e-6);
    assert!((plan.bounding_radius - 1.001).abs() < 1e-6);
    let tracer = build_backend(Backend::Brute, &scene.geometry).unwrap();
    let mut images = Vec::new();
    for traces_geometry in [false, true] {
        let receiver = Recording {
            tracer: tracer.as_ref(),
            traces_geometry,
            farthest_approach_bits: AtomicU64::new(0),
        };
        let shadows = ShadowBackends {
            receiver: &receiver,
            occluder: tracer.as_ref(),
        };
        let output = render(&scene, tracer.as_ref(), &shadows, &options(2, 4)).unwrap();
        let farthest = f32::from_bits(receiver.farthest_approach_bits.into_inner() as u32);
        if traces_geometry {
            assert!(farthest <= plan.occluder_radius, "{farthest}");
        } else {
            // Asked about segments in the shell between the two spheres, none beyond.
            assert!(farthest > plan.occluder_radius, "{farthest}");
            assert!(farthest <= plan.bounding_radius, "{farthest}");
        }
        images.push((output.rgb, output.visibility_mask));
    }
    // The tighter sphere only skips segments that cannot be occluded.
    assert_eq!(images[0], images[1]);
}

#[test]
fn the_same_seed_gives_the_same_bytes_on_any_thread_count() {
    let scene = sphere_scene(
        vec![sphere_light(Vec3::new(1.0, 0.5, 2.5), 0.5, 4.0)],
        37,
        21,
    );
    let mut one = options(3, 11);
    one.threads = Some(1);
    let mut two = one.clone();
    two.threads = Some(2);
    let a = render_brute(&scene, &one);
    let b = render_brute(&scene, &two);
    assert_eq!(a.rgb, b.rgb);
    assert_eq!(a.visibility_mask, b.visibility_mask);
    let c = render_brute(&scene, &options(3, 12));
    assert_ne!(a.rgb, c.rgb, "another seed gives another image");
}

#[test]
fn hard_cases_give_finite_nonnegative_images() {
    let cases = [
        (
            "tiny light R=1e-4",
            sphere_light(Vec3::new(0.8, 0.5, 3.0), 1e-4, 1e8),
        ),
        (
            "huge light R=10",
            sphere_light(Vec3::new(0.0, 0.0, 2.0), 10.0, 0.1),
        ),
        (
            "light almost touching the ground",
            sphere_light(Vec3::new(2.0, 0.0, -1.0 + 0.5 + 1e-4), 0.5, 4.0),
        ),
        (
            "light almost touching the occluder",
            sphere_light(Vec3::new(0.0, 0.0, 1.5 + 1e-5), 0.5, 4.0),
        ),
        (
            "grazing point light",
            point(Vec3::new(5.0, 0.0, -1.0), 10.0),
        ),
        (
            "nearly grazing point light",
            point(Vec3::new(50.0, 0.0, -0.999), 10.0),
        ),
        (
            "point light on the occluder",
            point(Vec3::new(0.0, 0.0, 1.0), 10.0),
        ),
    ];
    for (what, light) in cases {
        let output = render_brute(&sphere_scene(vec![light], 24, 16), &options(4, 8));
        assert_finite_nonnegative(&output, what);
    }
    // A camera inside the scene's bounds, and one inside the occluder.
    for eye in [Vec3::new(1.5, -1.5, 0.0), Vec3::new(0.1, 0.0, 0.2)] {
        let mut scene = sphere_scene(
            vec![sphere_light(Vec3::new(1.0, 1.0, 3.0), 0.5, 4.0)],
            24,
            16,
        );
        scene.camera.eye = eye;
        let output = render_brute(&scene, &options(4, 8));
        assert_finite_nonnegative(&output, "camera inside");
    }
}

#[test]
fn a_tiny_sphere_light_converges_to_the_point_light() {
    let center = Vec3::new(0.8, 0.5, 3.0);
    let radius = 1e-4f32;
    let radiance = 10.0 / (std::f32::consts::PI * radius * radius);
    let soft = render_brute(
        &sphere_scene(vec![sphere_light(center, radius, radiance)], 32, 24),
        &options(2, 6),
    );
    let hard = render_brute(
        &sphere_scene(vec![point(center, 10.0)], 32, 24),
        &options(2, 6),
    );
    let error = relative_rmse(&soft.rgb, &hard.rgb);
    assert!(error < 1e-3, "{error}");
}

#[test]
fn inside_a_huge_light_the_ground_receives_pi_l() {
    // Ground points inside the light: E = πL, L_o = ρ L where nothing occludes.
    let scene = plane_scene(
        vec![sphere_light(Vec3::new(0.0, 0.0, 2.0), 100.0, 0.5)],
        8,
        8,
    );
    let output = render_brute(&scene, &options(2, 1));
    for p in &output.rgb {
        for c in 0..3 {
            let expected = scene.albedo.receiver[c] * 0.5;
            assert!((p[c] - expected).abs() < 1e-5 * expected.max(1.0), "{p:?}");
        }
    }
}

#[test]
fn bad_input_is_refused_with_the_field_named() {
    let good = sphere_scene(vec![point(Vec3::new(0.0, 0.0, 3.0), 10.0)], 8, 8);
    let tracer = build_backend(Backend::Brute, &good.geometry).unwrap();
    let run = |scene: &rayvis::scene::Scene, options: &RenderOptions| {
        render(
            scene,
            tracer.as_ref(),
            &ShadowBackends::same(tracer.as_ref()),
            options,
        )
    };
    let expect = |result: rayvis::Result<_>, word: &str| match result {
        Err(Error::Input(message)) => assert!(message.contains(word), "{message}"),
        Err(other) => panic!("{word}: not an input error: {other}"),
        Ok(_) => panic!("{word}: accepted"),
    };
    expect(run(&good, &options(0, 0)), "--spp");
    let mut s = good.clone();
    s.camera.width = 0;
    expect(run(&s, &options(1, 0)), "camera.width");
    let mut s = good.clone();
    s.camera.width = 1 << 20;
    s.camera.height = 1 << 20;
    expect(run(&s, &options(1, 0)), "more than");
    let mut s = good.clone();
    s.camera.eye = s.camera.target;
    expect(run(&s, &options(1, 0)), "camera.target");
    let mut s = good.clone();
    s.camera.up = s.camera.target - s.camera.eye;
    expect(run(&s, &options(1, 0)), "camera.up");
    for fov in [0.0, -5.0, 180.0, 200.0] {
        let mut s = good.clone();
        s.camera.fov_y_deg = fov;
        expect(run(&s, &options(1, 0)), "fov_y_deg");
    }
    let mut s = good.clone();
    s.lights = vec![point(Vec3::ZERO, -1.0)];
    expect(run(&s, &options(1, 0)), "lights[0].intensity");
    let mut s = good.clone();
    s.lights = vec![sphere_light(Vec3::ZERO, 0.5, -1.0)];
    expect(run(&s, &options(1, 0)), "lights[0].radiance");
    let mut s = good.clone();
    s.albedo.receiver = Vec3::new(-0.1, 0.0, 0.0);
    expect(run(&s, &options(1, 0)), "albedo.receiver");
}
