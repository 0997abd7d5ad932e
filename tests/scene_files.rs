//! The shipped scenes load, are normalised as the thesis says, and their cameras
//! frame the object and its shadow.

use glam::Vec3;
use rayvis::render::camera::PinholeCamera;
use rayvis::scene::{mesh, Light, Receiver, Scene, SceneOverrides};
use std::path::{Path, PathBuf};

fn scene_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

fn load(name: &str) -> Scene {
    Scene::load(&scene_path(name), &SceneOverrides::default())
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Every corner of the occluder's normalised box, and (for analytic spheres)
/// points on the sphere, must lie inside r_min = 1: in fact inside 1/(1+α).
fn assert_fits_inside_r_min(scene: &Scene) {
    let alpha = scene.sampling.alpha;
    let bounds = scene.geometry.bounds();
    assert!(
        bounds.center().length() < 1e-5,
        "{}: centre {}",
        scene.name,
        bounds.center()
    );
    let expanded = (1.0 + alpha) * bounds.half_diagonal();
    assert!(
        (expanded - 1.0).abs() < 1e-6,
        "{}: (1+α)·half_diag = {expanded}",
        scene.name
    );
    let limit = 1.0 / (1.0 + alpha) + 1e-6;
    for p in &scene.geometry.positions {
        assert!(p.length() <= limit, "{}: vertex {p} outside", scene.name);
    }
    for sphere in &scene.geometry.spheres {
        assert!(
            sphere.center.length() + sphere.radius <= limit,
            "{}",
            scene.name
        );
    }
    assert_eq!(scene.sampling.r_min, 1.0);
    assert_eq!(scene.normalisation.r_min, 1.0);
}

#[test]
fn every_shipped_scene_loads_and_fits_inside_r_min() {
    for (name, triangles, spheres) in [
        ("sphere.toml", 0, 1),
        ("cube.toml", 12, 0),
        ("bunny.toml", 3674, 0),
        ("bunny_soft.toml", 3674, 0),
        ("torus.toml", 2 * 128 * 32, 0),
    ] {
        let scene = load(name);
        assert_eq!(scene.geometry.triangle_count(), triangles, "{name}");
        assert_eq!(scene.geometry.spheres.len(), spheres, "{name}");
        assert_fits_inside_r_min(&scene);
        assert_eq!(scene.sampling.alpha, 0.15);
        assert_eq!(scene.sampling.r_max, 7.0);
        assert_eq!(scene.content_hash.len(), 64);
        assert_eq!(
            scene.receivers,
            vec![Receiver::Plane {
                point: Vec3::new(0.0, 0.0, -1.0),
                normal: Vec3::Z
            }]
        );
        assert_eq!(scene.lights[0].position(), Vec3::new(1.5, 1.0, 2.0));
    }
}

#[test]
fn torus_1m_has_over_a_million_triangles_from_its_parameters() {
    let scene = load("torus_1m.toml");
    assert_eq!(scene.geometry.triangle_count(), 2 * 1024 * 512);
    assert!(scene.geometry.triangle_count() >= 1_000_000);
    assert_fits_inside_r_min(&scene);
}

#[test]
fn cube_corners_land_at_plus_minus_one_over_alpha_root_three() {
    let scene = load("cube.toml");
    // Unit cube: half-diagonal √3/2, so corners at ±(1/2)·1/((1+α)·√3/2) = ±1/((1+α)√3).
    let corner = 1.0 / (1.15 * 3f32.sqrt());
    assert_eq!(scene.geometry.positions.len(), 8);
    for p in &scene.geometry.positions {
        for c in p.to_array() {
            assert!((c.abs() - corner).abs() < 1e-6, "corner {p}");
        }
    }
}

#[test]
fn analytic_sphere_radius_follows_the_bounding_box_rule() {
    let scene = load("sphere.toml");
    let sphere = scene.geometry.spheres[0];
    assert!((sphere.radius - 1.0 / (1.15 * 3f32.sqrt())).abs() < 1e-6);
    assert_eq!(sphere.center, Vec3::ZERO);
}

#[test]
fn torus_is_tilted_45_degrees_about_y() {
    let scene = load("torus.toml");
    // The torus's axis (the least-variance direction of its vertices) is z rotated
    // 45° about y: (1, 0, 1)/√2. Its vertices satisfy |x·axis| ≤ minor radius.
    let axis = Vec3::new(1.0, 0.0, 1.0).normalize();
    let scale = scene.normalisation.scale;
    let minor = 0.4 * scale;
    for p in &scene.geometry.positions {
        assert!(p.dot(axis).abs() <= minor * 1.0001, "{p}");
    }
    // …and some reach the tube's full height.
    let highest = scene
        .geometry
        .positions
        .iter()
        .map(|p| p.dot(axis))
        .fold(0.0, f32::max);
    assert!(highest > 0.99 * minor);
}

#[test]
fn bunny_stands_on_its_feet_in_z_up() {
    // The bunny's ears are its highest, narrowest part: vertices in the top tenth of
    // the height span far less in x·y than those in the bottom tenth (feet + body).
    let (mesh, _) = mesh::load_obj(&scene_path("bunny.obj")).unwrap();
    assert_eq!(mesh.positions.len(), 1839);
    assert_eq!(mesh.triangles.len(), 3674);
    let zs: Vec<f32> = mesh.positions.iter().map(|p| p.z).collect();
    let (low, high) = zs
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &z| (a.min(z), b.max(z)));
    let height = high - low;
    // A y-up bunny rotated to z-up is tall in z: z extent exceeds its depth in y.
    let ys: Vec<f32> = mesh.positions.iter().map(|p| p.y).collect();
    let y_extent =
        ys.iter().cloned().fold(f32::MIN, f32::max) - ys.iter().cloned().fold(f32::MAX, f32::min);
    assert!(height > y_extent, "height {height} vs depth {y_extent}");
    let band_area = |lo: f32, hi: f32| {
        let (mut min, mut max) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for p in mesh.positions.iter().filter(|p| p.z >= lo && p.z <= hi) {
            min = min.min(*p);
            max = max.max(*p);
        }
        (max.x - min.x) * (max.y - min.y)
    };
    let top = band_area(high - 0.1 * height, high);
    let bottom = band_area(low, low + 0.1 * height);
    assert!(top < 0.5 * bottom, "top band {top} vs bottom band {bottom}");
}

#[test]
fn soft_variant_is_a_sphere_light_of_equal_power() {
    let scene = load("bunny_soft.toml");
    match scene.lights[0] {
        Light::Sphere {
            center,
            radius,
            radiance,
        } => {
            assert_eq!(center, Vec3::new(1.5, 1.0, 2.0));
            assert_eq!(radius, 0.5);
            let intensity = radiance * std::f32::consts::PI * radius * radius;
            assert!((intensity - Vec3::splat(10.0)).length() < 1e-5);
        }
        other => panic!("expected a sphere light, got {other:?}"),
    }
}

#[test]
fn default_camera_frames_the_object_and_its_hard_shadow() {
    // Project the normalised box's corners, and their shadows on z = −1 from the
    // light, into the image: every point must land inside it with a margin.
    for name in ["sphere.toml", "cube.toml", "bunny.toml", "torus.toml"] {
        let scene = load(name);
        let camera = PinholeCamera::new(&scene.camera).unwrap();
        let light = scene.lights[0].position();
        let bounds = scene.geometry.bounds();
        let (w, h) = (camera.width() as f32, camera.height() as f32);
        for k in 0..8 {
            let pick = |bit: u32, lo: f32, hi: f32| if k & (1 << bit) != 0 { hi } else { lo };
            let corner = Vec3::new(
                pick(0, bounds.min.x, bounds.max.x),
                pick(1, bounds.min.y, bounds.max.y),
                pick(2, bounds.min.z, bounds.max.z),
            );
            // Shadow point: light + t (corner − light) with z = −1.
            let t = (light.z + 1.0) / (light.z - corner.z);
            let shadow = light + t * (corner - light);
            for point in [corner, shadow] {
                let (x, y) = camera.project(point).expect("in front of the camera");
                assert!(
                    x > 0.03 * w && x < 0.97 * w && y > 0.03 * h && y < 0.97 * h,
                    "{name}: {point} projects to ({x}, {y})"
                );
            }
        }
    }
}

#[test]
fn content_hash_covers_the_mesh_bytes() {
    // bunny.toml and bunny_soft.toml differ in text, so their hashes differ; the
    // hash changes when the referenced mesh changes (checked with a copy).
    let dir = tempfile::tempdir().unwrap();
    let toml = std::fs::read_to_string(scene_path("bunny.toml")).unwrap();
    std::fs::write(dir.path().join("bunny.toml"), &toml).unwrap();
    let mesh_text = std::fs::read_to_string(scene_path("bunny.obj")).unwrap();
    std::fs::write(dir.path().join("bunny.obj"), &mesh_text).unwrap();
    let first = Scene::load(&dir.path().join("bunny.toml"), &SceneOverrides::default()).unwrap();
    assert_eq!(first.content_hash, load("bunny.toml").content_hash);
    std::fs::write(
        dir.path().join("bunny.obj"),
        format!("{mesh_text}# changed\n"),
    )
    .unwrap();
    let second = Scene::load(&dir.path().join("bunny.toml"), &SceneOverrides::default()).unwrap();
    assert_ne!(first.content_hash, second.content_hash);
    assert_eq!(first.geometry, second.geometry);
}

#[test]
fn a_minimal_scene_gets_the_thesis_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("minimal.toml");
    std::fs::write(&path, "version = 1\n[occluder]\nsphere_mesh = {}\n").unwrap();
    let scene = Scene::load(&path, &SceneOverrides::default()).unwrap();
    assert_eq!(scene.name, "minimal");
    assert_eq!(scene.geometry.triangle_count(), 2 * 64 * 31);
    assert_eq!(scene.sampling.alpha, 0.15);
    assert_eq!(scene.sampling.r_max, 7.0);
    assert_eq!(scene.sampling.radial, rayvis::scene::RadialLaw::Uniform);
    assert_eq!(
        scene.sampling.sampler,
        rayvis::scene::DirectionSampler::Cone
    );
    assert_eq!(
        scene.lights,
        vec![Light::Point {
            position: Vec3::new(1.5, 1.0, 2.0),
            intensity: Vec3::splat(10.0)
        }]
    );
    assert_eq!(scene.receivers.len(), 1);
    assert_eq!(scene.albedo.occluder, Vec3::splat(0.8));
    assert_eq!(scene.camera, load("cube.toml").camera);
    // The hash of a procedural scene is the hash of its text alone.
    let text = std::fs::read(&path).unwrap();
    assert_eq!(scene.content_hash, blake3::hash(&text).to_hex().to_string());
}

#[test]
fn empty_lists_colours_and_sphere_lights_by_radiance() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("variants.toml");
    std::fs::write(
        &path,
        "version = 1\n[occluder]\ncube = {}\nreceivers = []\n\
         [[lights]]\nposition = [0, 0, 4]\nradius = 0.25\nradiance = [1, 2, 3]\n\
         [[lights]]\nposition = [0, 0, 5]\nintensity = [4, 5, 6]\n\
         [albedo]\noccluder = [0.1, 0.2, 0.3]\nreceiver = 0\n",
    )
    .unwrap();
    let error = Scene::load(&path, &SceneOverrides::default())
        .unwrap_err()
        .to_string();
    // `receivers = []` after `[occluder]` belongs to the occluder table: refused.
    assert!(error.contains("unknown field `receivers`"), "{error}");
    std::fs::write(
        &path,
        "version = 1\nreceivers = []\n[occluder]\ncube = {}\n\
         [[lights]]\nposition = [0, 0, 4]\nradius = 0.25\nradiance = [1, 2, 3]\n\
         [[lights]]\nposition = [0, 0, 5]\nintensity = [4, 5, 6]\n\
         [albedo]\noccluder = [0.1, 0.2, 0.3]\nreceiver = 0\n",
    )
    .unwrap();
    let scene = Scene::load(&path, &SceneOverrides::default()).unwrap();
    assert!(scene.receivers.is_empty());
    assert_eq!(
        scene.lights,
        vec![
            Light::Sphere {
                center: Vec3::new(0.0, 0.0, 4.0),
                radius: 0.25,
                radiance: Vec3::new(1.0, 2.0, 3.0)
            },
            Light::Point {
                position: Vec3::new(0.0, 0.0, 5.0),
                intensity: Vec3::new(4.0, 5.0, 6.0)
            }
        ]
    );
    assert_eq!(scene.albedo.occluder, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(scene.albedo.receiver, Vec3::ZERO);
    std::fs::write(&path, "version = 1\nlights = []\n[occluder]\ncube = {}\n").unwrap();
    assert!(Scene::load(&path, &SceneOverrides::default())
        .unwrap()
        .lights
        .is_empty());
}

#[test]
fn a_bare_obj_loads_through_scene_load() {
    let scene = load("bunny.obj");
    assert_eq!(scene.geometry.triangle_count(), 3674);
    assert_fits_inside_r_min(&scene);
    let bytes = std::fs::read(scene_path("bunny.obj")).unwrap();
    assert_eq!(
        scene.content_hash,
        blake3::hash(&bytes).to_hex().to_string()
    );
}

#[test]
fn a_scene_from_text_in_memory_matches_the_file() {
    let text = std::fs::read_to_string(scene_path("torus.toml")).unwrap();
    let from_text =
        rayvis::scene::format::scene_from_toml_str("torus", &text, &scene_path("")).unwrap();
    let from_file = load("torus.toml");
    assert_eq!(from_text.geometry, from_file.geometry);
    assert_eq!(from_text.content_hash, from_file.content_hash);
    assert_eq!(from_text.camera, from_file.camera);
}
