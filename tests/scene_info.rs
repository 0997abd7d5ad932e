//! `rayvis info`: the JSON contract, overrides, and `--export-obj` (export → load
//! as a mesh gives back the scene's world-space bounds).

use rayvis::scene::{mesh, Scene, SceneOverrides};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scene_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

fn rayvis(args: &[&str]) -> (i32, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .args(args)
        .output()
        .expect("run rayvis");
    (
        output.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

/// Run `rayvis info … --json` and parse the last stdout line.
fn info_json(args: &[&str]) -> Value {
    let mut all = vec!["info"];
    all.extend_from_slice(args);
    all.push("--json");
    let (code, stdout, stderr) = rayvis(&all);
    assert_eq!(code, 0, "{stderr}");
    let last = stdout.lines().last().expect("a JSON line");
    serde_json::from_str(last).expect("the last line is JSON")
}

fn vec3(value: &Value) -> [f64; 3] {
    let a = value.as_array().expect("an array");
    [0, 1, 2].map(|k| a[k].as_f64().unwrap())
}

#[test]
fn json_has_the_contract_fields() {
    let json = info_json(&[scene_path("bunny.toml").to_str().unwrap()]);
    assert_eq!(json["triangles"], 3674);
    assert_eq!(json["degenerate_triangles"], 0);
    for key in ["eye", "target", "up", "fov_y_deg", "width", "height"] {
        assert!(!json["camera"][key].is_null(), "camera.{key}");
    }
    assert_eq!(json["lights"][0]["type"], "point");
    assert_eq!(vec3(&json["lights"][0]["position"]), [1.5, 1.0, 2.0]);
    assert_eq!(vec3(&json["lights"][0]["intensity"]), [10.0, 10.0, 10.0]);
    assert_eq!(json["receivers"][0]["type"], "plane");
    assert_eq!(vec3(&json["receivers"][0]["point"]), [0.0, 0.0, -1.0]);
    assert_eq!(vec3(&json["receivers"][0]["normal"]), [0.0, 0.0, 1.0]);
    assert!(json["albedo"]["occluder"].is_array() && json["albedo"]["receiver"].is_array());
    assert!(json["effects"].is_array());
    assert_eq!(json["sampling"]["r_max"], 7.0);
    assert_eq!(json["sampling"]["radial"], "uniform");
    assert_eq!(json["sampling"]["sampler"], "cone");
    assert_eq!(json["normalisation"]["r_min"], 1.0);
}

#[test]
fn light_overrides_change_the_json() {
    let scene = scene_path("cube.toml");
    let scene = scene.to_str().unwrap();
    let moved = info_json(&[scene, "--light-pos", "-3,1,2"]);
    assert_eq!(moved["lights"][0]["type"], "point");
    assert_eq!(vec3(&moved["lights"][0]["position"]), [-3.0, 1.0, 2.0]);
    let soft = info_json(&[scene, "--light-radius", "0.5"]);
    let light = &soft["lights"][0];
    assert_eq!(light["type"], "sphere");
    assert_eq!(light["radius"], 0.5);
    assert_eq!(vec3(&light["center"]), [1.5, 1.0, 2.0]);
    // Equal power: L = I / (π R²) = 10 / (π / 4).
    let radiance = vec3(&light["radiance"])[0];
    assert!(
        (radiance - 40.0 / std::f64::consts::PI).abs() < 1e-4,
        "{radiance}"
    );
    // And back to a point light with the same intensity.
    let point = info_json(&[
        scene_path("bunny_soft.toml").to_str().unwrap(),
        "--light-radius",
        "0",
    ]);
    assert_eq!(point["lights"][0]["type"], "point");
    let intensity = vec3(&point["lights"][0]["intensity"])[0];
    assert!((intensity - 10.0).abs() < 1e-4, "{intensity}");
}

#[test]
fn a_bare_mesh_is_placed_in_the_thesis_set_up() {
    let json = info_json(&[scene_path("bunny.obj").to_str().unwrap()]);
    assert_eq!(json["triangles"], 3674);
    assert_eq!(vec3(&json["lights"][0]["position"]), [1.5, 1.0, 2.0]);
    assert_eq!(
        json["normalisation"]["alpha"].as_f64().unwrap() as f32,
        0.15
    );
}

#[test]
fn exported_obj_loads_back_with_the_same_bounds() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["sphere.toml", "cube.toml", "bunny.toml", "torus.toml"] {
        let scene = Scene::load(&scene_path(name), &SceneOverrides::default()).unwrap();
        let out = dir.path().join(format!("{name}.obj"));
        let (code, _, stderr) = rayvis(&[
            "info",
            scene_path(name).to_str().unwrap(),
            "--export-obj",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{name}: {stderr}");
        let (exported, _) = mesh::load_obj(&out).unwrap();
        let exported_bounds = exported.into_geometry().bounds();
        let bounds = scene.geometry.bounds();
        // Vertices are written as shortest round-trip decimals: exact for meshes;
        // the tessellated sphere reaches its box to within rounding.
        let tolerance = if scene.geometry.spheres.is_empty() {
            0.0
        } else {
            1e-6
        };
        assert!(
            (exported_bounds.min - bounds.min).abs().max_element() <= tolerance
                && (exported_bounds.max - bounds.max).abs().max_element() <= tolerance,
            "{name}: {exported_bounds:?} vs {bounds:?}"
        );
        if scene.geometry.spheres.is_empty() {
            // tobj renumbers vertices by first use: compare triangle by triangle.
            let again = mesh::load_obj(&out).unwrap().0.into_geometry();
            assert_eq!(again.triangle_count(), scene.geometry.triangle_count());
            for i in 0..again.triangle_count() {
                assert_eq!(again.triangle(i), scene.geometry.triangle(i), "{name} #{i}");
            }
        } else {
            let text = std::fs::read_to_string(&out).unwrap();
            assert!(text.contains("tessellated"), "{name}: the file says so");
        }
    }
}

#[test]
fn export_refuses_to_overwrite_or_write_into_a_missing_directory() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_path("cube.toml");
    let scene = scene.to_str().unwrap();
    let existing = dir.path().join("existing.obj");
    std::fs::write(&existing, "keep me").unwrap();
    let (code, _, stderr) = rayvis(&["info", scene, "--export-obj", existing.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("existing.obj"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&existing).unwrap(), "keep me");
    let (code, _, _) = rayvis(&[
        "info",
        scene,
        "--export-obj",
        existing.to_str().unwrap(),
        "--force",
    ]);
    assert_eq!(code, 0);
    assert!(std::fs::read_to_string(&existing).unwrap().contains("f 1 "));
    let nowhere = dir.path().join("no/such/dir/out.obj");
    let (code, _, stderr) = rayvis(&["info", scene, "--export-obj", nowhere.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    // A bad scene writes nothing, not even a temporary file.
    let out = dir.path().join("from_bad.obj");
    let bad = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/scenes/unknown_key.toml");
    let (code, _, _) = rayvis(&[
        "info",
        bad.to_str().unwrap(),
        "--export-obj",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n != "existing.obj")
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
