//! The thin-geometry scene (`scenes/lattice.toml`, rods generated from its
//! parameters) and the `touch_object` receiver option that rests the object on
//! its plane (`scenes/bunny_rest.toml`): what they build, against closed forms,
//! and their bad input (an error naming the field, never a panic).

use glam::Vec3;
use rayvis::accel::brute::BruteForce;
use rayvis::geometry::Ray;
use rayvis::scene::format::scene_from_toml_str;
use rayvis::scene::{Receiver, Scene, SceneOverrides};
use rayvis::visibility::Visibility;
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

fn from_text(occluder: &str, receiver: &str) -> rayvis::Result<Scene> {
    let text = format!(
        "version = 1\n[occluder]\n{occluder}\n[[receivers]]\ntype = \"plane\"\n{receiver}\n"
    );
    scene_from_toml_str("test.toml", &text, Path::new(""))
}

fn plane(scene: &Scene) -> (Vec3, Vec3) {
    match scene.receivers[0] {
        Receiver::Plane { point, normal } => (point, normal),
    }
}

#[test]
fn lattice_scene_has_27_rods_and_is_normalised() {
    let scene = load("lattice.toml");
    // 3 (cells + 1)² rods of 4 · sides − 4 triangles: 27 · 28.
    assert_eq!(scene.geometry.triangle_count(), 27 * 28);
    let bounds = scene.geometry.bounds();
    assert!(bounds.center().length() < 1e-5);
    assert!((1.15 * bounds.half_diagonal() - 1.0).abs() < 1e-6);
    assert_eq!(plane(&scene), (Vec3::new(0.0, 0.0, -1.0), Vec3::Z));
}

#[test]
fn lattice_lets_light_through_its_holes_and_stops_it_on_a_rod() {
    // An untilted 2-cell lattice: rods on the grid lines x, y ∈ {−½, 0, ½} before
    // normalisation. A vertical ray through a cell centre (¼, ¼) misses every
    // rod; one through (0, 0) runs along the central z rod.
    let scene = from_text(
        "lattice = { cells = 2, rod_radius = 0.05, sides = 8 }",
        "point = [0, 0, -1]\nnormal = [0, 0, 1]",
    )
    .unwrap();
    let s = scene.normalisation.scale;
    let tracer = BruteForce::new(&scene.geometry);
    let ray = |x: f32, y: f32| Ray::with_t_max(Vec3::new(x * s, y * s, -3.0), Vec3::Z, 6.0);
    let mut answers = [true, false, false];
    tracer.occluded(
        &[ray(0.25, 0.25), ray(0.0, 0.0), ray(0.5, -0.5)],
        &mut answers,
    );
    assert_eq!(answers, [false, true, true]);
}

#[test]
fn touching_plane_rests_the_object_on_it() {
    // The analytic sphere: normalised radius 1/(1.15 √3), centre the origin.
    let sphere = from_text(
        "sphere = { radius = 1 }",
        "touch_object = true\nnormal = [0, 0, 1]",
    )
    .unwrap();
    let radius = 1.0 / (1.15 * 3f32.sqrt());
    let (point, normal) = plane(&sphere);
    assert_eq!(normal, Vec3::Z);
    assert!(
        (point - Vec3::new(0.0, 0.0, -radius)).length() < 1e-6,
        "{point}"
    );
    // A tilted normal: the plane touches the sphere at distance r along −n.
    let tilted = from_text(
        "sphere = { radius = 1 }",
        "touch_object = true\nnormal = [0, 3, 4]",
    )
    .unwrap();
    let (point, normal) = plane(&tilted);
    assert!((normal - Vec3::new(0.0, 0.6, 0.8)).length() < 1e-6);
    assert!((point + radius * normal).length() < 1e-6, "{point}");
    // The cube: its bottom face lies in the plane, z = −1/((1 + α)√3).
    let cube = from_text(
        "cube = { size = 2 }",
        "touch_object = true\nnormal = [0, 0, 1]",
    )
    .unwrap();
    let (point, _) = plane(&cube);
    assert!((point.z + radius).abs() < 1e-6, "{point}");
}

#[test]
fn resting_bunny_touches_its_plane_at_its_lowest_vertex() {
    let floating = load("bunny.toml");
    let resting = load("bunny_rest.toml");
    let lowest = resting
        .geometry
        .positions
        .iter()
        .map(|p| p.z)
        .fold(f32::INFINITY, f32::min);
    assert_eq!(plane(&resting), (Vec3::new(0.0, 0.0, lowest), Vec3::Z));
    assert!(
        lowest > -1.0,
        "the floating bunny's plane is at −1, below it"
    );
    // Same object either way; only the receiver moved.
    assert_eq!(floating.geometry.positions, resting.geometry.positions);
}

#[test]
fn bad_lattice_and_receiver_input_names_the_field() {
    let cases = [
        (
            "lattice = { cells = 2, rod_radius = 0.2 }",
            "point = [0, 0, -1]\nnormal = [0, 0, 1]",
            "occluder.lattice.rod_radius",
        ),
        (
            "lattice = { cells = 0 }",
            "point = [0, 0, -1]\nnormal = [0, 0, 1]",
            "occluder.lattice.cells",
        ),
        (
            "lattice = { sides = 2 }",
            "point = [0, 0, -1]\nnormal = [0, 0, 1]",
            "occluder.lattice.sides",
        ),
        (
            "lattice = { rod_radius = -0.01 }",
            "point = [0, 0, -1]\nnormal = [0, 0, 1]",
            "occluder.lattice.rod_radius",
        ),
        (
            "cube = { size = 1 }",
            "point = [0, 0, -1]\ntouch_object = true\nnormal = [0, 0, 1]",
            "receivers[0]: give `point` or `touch_object = true`",
        ),
        (
            "cube = { size = 1 }",
            "normal = [0, 0, 1]",
            "receivers[0].point: missing",
        ),
    ];
    for (occluder, receiver, expected) in cases {
        let message = from_text(occluder, receiver)
            .err()
            .unwrap_or_else(|| panic!("{occluder} / {receiver}: accepted"))
            .to_string();
        assert!(message.contains(expected), "{message}");
        assert!(message.starts_with("test.toml"), "{message}");
    }
}
