//! Bad input: malformed meshes and scene files are `Error::Input` (exit code 2)
//! with a message naming the file and the line or field, never a panic; valid
//! oddities (BOM, CRLF, negative relative indices, several objects, polygons) load
//! correctly. The meshes are the tiny files under `tests/data/meshes/`.

use glam::Vec3;
use rayvis::scene::{mesh, Scene, SceneOverrides};
use rayvis::Error;
use std::path::{Path, PathBuf};
use std::process::Command;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn load_mesh(name: &str) -> rayvis::Result<mesh::Mesh> {
    mesh::load_obj(&data(&format!("meshes/{name}"))).map(|(mesh, _)| mesh)
}

/// The message of an input error; fails the test on success or a runtime error.
fn input_error<T: std::fmt::Debug>(result: rayvis::Result<T>) -> String {
    match result {
        Err(Error::Input(message)) => message,
        other => panic!("expected Error::Input, got {other:?}"),
    }
}

/// (file, expected parts of the message after the file name).
const BAD_MESHES: &[(&str, &[&str])] = &[
    ("binary.obj", &["line 1", "binary content"]),
    ("latin1.obj", &["line 1", "not UTF-8"]),
    ("nan_vertex.obj", &["line 2", "\"nan\" is not finite"]),
    ("inf_vertex.obj", &["line 3", "\"inf\" is not finite"]),
    (
        "overflowing_vertex.obj",
        &["line 2", "\"1e39\" is not finite"],
    ),
    ("text_vertex.obj", &["line 3", "\"abc\" is not a number"]),
    (
        "index_out_of_range.obj",
        &["line 4", "face index 4 is out of range", "3 vertices"],
    ),
    ("index_zero.obj", &["line 4", "face index 0 is invalid"]),
    (
        "index_overflow.obj",
        &["line 4", "99999999999999999999999 overflows"],
    ),
    (
        "negative_index_out_of_range.obj",
        &["line 4", "face index -4 is out of range"],
    ),
    (
        "negative_index_overflow.obj",
        &["line 4", "-99999999999999999999999 overflows"],
    ),
    (
        "texcoord_index_out_of_range.obj",
        &["line 5", "1 texture coordinates"],
    ),
    (
        "normal_index_out_of_range.obj",
        &["line 5", "face index -2", "1 normals"],
    ),
    (
        "index_not_a_number.obj",
        &["line 4", "\"three\" is not an integer"],
    ),
    (
        "index_forward_reference.obj",
        &["line 6", "face index 5 is out of range"],
    ),
    (
        "corner_too_many_slashes.obj",
        &["line 4", "more than 3 indices"],
    ),
    (
        "points_and_lines_only.obj",
        &["no triangles", "2 line elements", "1 point elements"],
    ),
    ("empty.obj", &["no triangles", "0 vertices"]),
    ("comment_only.obj", &["no triangles"]),
    ("degenerate_only.obj", &["all 2 triangles are degenerate"]),
    (
        "truncated_face.obj",
        &["line 5", "face has 2 corner(s)", "truncated"],
    ),
    (
        "truncated_vertex.obj",
        &["line 3", "vertex has 2 coordinates", "truncated"],
    ),
    ("two_corner_face.obj", &["line 4", "face has 2 corner(s)"]),
    ("zero_weight.obj", &["line 2", "w = 0"]),
    ("tiny_weight.obj", &["line 2", "non-finite"]),
    ("five_value_vertex.obj", &["line 2", "5 values"]),
    (
        "bad_texcoord_line.obj",
        &["line 4", "texture coordinate \"x\" is not a number"],
    ),
    (
        "line_index_out_of_range.obj",
        &["line 5", "index 7 is out of range"],
    ),
];

#[test]
fn every_bad_mesh_is_an_input_error_naming_file_and_line() {
    for &(name, parts) in BAD_MESHES {
        let message = input_error(load_mesh(name));
        assert!(message.contains(name), "{name}: {message}");
        for part in parts {
            assert!(message.contains(part), "{name}: {message:?} lacks {part:?}");
        }
    }
}

#[test]
fn missing_file_and_directory_are_input_errors() {
    let message = input_error(load_mesh("no_such_file.obj"));
    assert!(
        message.contains("no_such_file.obj: file not found"),
        "{message}"
    );
    let directory = tempfile::Builder::new().suffix(".obj").tempdir().unwrap();
    let message = input_error(mesh::load_obj(directory.path()));
    assert!(message.contains("is a directory"), "{message}");
}

#[test]
fn random_bytes_never_panic() {
    // Deterministic pseudo-random garbage, with and without NUL bytes, and OBJ-like
    // lines with random indices: always Ok or Error::Input, never a panic.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for case in 0..300 {
        let bytes: Vec<u8> = if case % 2 == 0 {
            (0..64).map(|_| (next() % 256) as u8).collect()
        } else {
            let mut text = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\n");
            for _ in 0..4 {
                let index = |r: u64| (r % 11) as i64 - 5;
                text += &format!(
                    "f {} {}/{} {}//{}\n",
                    index(next()),
                    index(next()),
                    index(next()),
                    index(next()),
                    index(next())
                );
            }
            text.into_bytes()
        };
        match mesh::parse_obj(Path::new("garbage.obj"), &bytes) {
            Ok(mesh) => {
                for t in &mesh.triangles {
                    assert!(t.iter().all(|&i| (i as usize) < mesh.positions.len()));
                }
            }
            Err(Error::Input(message)) => assert!(message.starts_with("garbage.obj: ")),
            Err(other) => panic!("runtime error on bad input: {other}"),
        }
    }
}

#[test]
fn byte_order_mark_crlf_and_inline_comments_load_like_plain_text() {
    let plain = load_mesh("triangle.obj").unwrap();
    for name in ["bom.obj", "crlf.obj", "inline_comments.obj"] {
        let odd = load_mesh(name).unwrap();
        assert_eq!(odd.positions, plain.positions, "{name}");
        assert_eq!(odd.triangles, plain.triangles, "{name}");
    }
    assert_eq!(plain.positions, vec![Vec3::ZERO, Vec3::X, Vec3::Y]);
}

#[test]
fn negative_relative_indices_across_two_objects() {
    let mesh = load_mesh("negative_relative_two_objects.obj").unwrap();
    assert_eq!(mesh.objects, 2);
    assert_eq!(mesh.triangles.len(), 2);
    // The second face's "-3 -2 -1" are the three vertices at z = 1.
    for &i in &mesh.triangles[1] {
        assert_eq!(mesh.positions[i as usize].z, 1.0);
    }
    for &i in &mesh.triangles[0] {
        assert_eq!(mesh.positions[i as usize].z, 0.0);
    }
}

#[test]
fn groups_materials_and_vertex_colours_are_accepted() {
    assert_eq!(load_mesh("groups.obj").unwrap().triangles.len(), 2);
    assert_eq!(
        load_mesh("missing_material.obj").unwrap().triangles.len(),
        1
    );
    assert_eq!(load_mesh("vertex_colours.obj").unwrap().triangles.len(), 1);
    // Colours on some vertices only (tobj alone would misalign them and fail).
    let mixed = load_mesh("mixed_vertex_colours.obj").unwrap();
    assert_eq!(
        mixed.positions,
        load_mesh("triangle.obj").unwrap().positions
    );
}

#[test]
fn homogeneous_weights_divide_the_coordinates() {
    // `v x y z w` is the point (x/w, y/w, z/w).
    let mesh = load_mesh("weighted_vertices.obj").unwrap();
    assert_eq!(mesh.positions, load_mesh("triangle.obj").unwrap().positions);
}

/// Unsigned and signed (about +z) area of every triangle.
fn areas(mesh: &mesh::Mesh) -> Vec<(f32, f32)> {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let cross = (b - a).cross(c - a);
            (0.5 * cross.length(), 0.5 * cross.z)
        })
        .collect()
}

#[test]
fn quad_becomes_two_triangles_of_the_square() {
    let mesh = load_mesh("quad.obj").unwrap();
    assert_eq!(mesh.triangles.len(), 2);
    assert_eq!(mesh.polygons_triangulated, 1);
    let total: f32 = areas(&mesh).iter().map(|a| a.0).sum();
    assert!((total - 1.0).abs() < 1e-6);
}

#[test]
fn concave_pentagon_is_triangulated_inside_its_outline() {
    // Shoelace area 2.5; a fan from the first corner would cover the notch and
    // produce a clockwise triangle (total unsigned area 3.5).
    let mesh = load_mesh("concave_pentagon.obj").unwrap();
    assert_eq!(mesh.triangles.len(), 3);
    let areas = areas(&mesh);
    let unsigned: f32 = areas.iter().map(|a| a.0).sum();
    assert!((unsigned - 2.5).abs() < 1e-6, "covered area {unsigned}");
    assert!(
        areas.iter().all(|a| a.1 > 0.0),
        "all wound like the polygon"
    );
}

#[test]
fn degenerate_triangles_mixed_with_good_ones_are_kept_and_counted() {
    let mesh = load_mesh("degenerate_mixed.obj").unwrap();
    assert_eq!(mesh.triangles.len(), 2);
    assert_eq!(mesh.degenerate_triangles, 1);
}

/// Write a scene file into `dir` and load it.
fn load_scene_text(dir: &Path, text: &str) -> rayvis::Result<Scene> {
    let path = dir.join("case.toml");
    std::fs::write(&path, text).unwrap();
    Scene::load(&path, &SceneOverrides::default())
}

const GOOD: &str = "version = 1\n[occluder]\ncube = { size = 1.0 }\n";

/// (scene text, expected parts of the message after the file name).
const BAD_SCENES: &[(&str, &[&str])] = &[
    ("[occluder]\ncube = {}\n", &["version: missing"]),
    ("version = 2\n[occluder]\ncube = {}\n", &["version", "got 2"]),
    ("version = \"one\"\n[occluder]\ncube = {}\n", &["version", "\"one\""]),
    ("version = 1\n", &["missing field `occluder`"]),
    ("version = 1\n[occluder]\ncube = {}\ncolour = 3\n", &["line 4", "unknown field `colour`"]),
    ("version = 1\n[occluder]\ncube = { edge = 2 }\n", &["line 3", "unknown field `edge`"]),
    ("version = 1\n[occluder]\ncube = {}\n[sampling]\nr_max = \"seven\"\n", &["line 5", "r_max"]),
    ("version = 1\n[occluder]\ncube = {}\n[camera]\nwidth = -3\n", &["line 5", "width"]),
    ("version = 1\n[occluder]\ncube = {}\n[[lights]]\nradius = 1\n", &["missing field `position`"]),
    ("version = 1\n[occluder]\ncube = {\n", &["line 3"]),
    ("version = 1\n[occluder]\n", &["occluder: give exactly one", "got 0"]),
    ("version = 1\n[occluder]\ncube = {}\nsphere = {}\n", &["occluder: give exactly one", "got 2"]),
    ("version = 1\n[occluder]\nsphere = { radius = -1 }\n", &["occluder.sphere.radius", "-1"]),
    ("version = 1\n[occluder]\nsphere = { radius = nan }\n", &["occluder.sphere.radius", "NaN"]),
    ("version = 1\n[occluder]\ncube = { size = 0 }\n", &["occluder.cube.size", "> 0"]),
    ("version = 1\n[occluder]\ntorus = { major_radius = 1, minor_radius = 1 }\n", &["occluder.torus.minor_radius", "smaller"]),
    ("version = 1\n[occluder]\ntorus = { major_segments = 2 }\n", &["occluder.torus.major_segments", "at least 3"]),
    ("version = 1\n[occluder]\ntorus = { major_segments = 100000, minor_segments = 100000 }\n", &["occluder.torus", "exceed"]),
    ("version = 1\n[occluder]\nsphere_mesh = { rings = 1 }\n", &["occluder.sphere_mesh.rings"]),
    ("version = 1\n[occluder]\ncube = {}\nrotation_deg = [0, inf, 0]\n", &["occluder.rotation_deg"]),
    ("version = 1\n[occluder]\nzoo = { kind = \"cloud\", seed = 1 }\n", &["occluder.zoo.kind", "\"cloud\"", "`tree`", "`star`", "`lattice`", "`knot`", "`shell`", "`plate`", "`blob`"]),
    ("version = 1\n[occluder]\nzoo = { kind = \"tree\" }\n", &["line 3", "missing field `seed`"]),
    ("version = 1\n[occluder]\nzoo = { seed = 4 }\n", &["line 3", "missing field `kind`"]),
    ("version = 1\n[occluder]\nzoo = { kind = \"knot\", seed = -1 }\n", &["line 3", "-1"]),
    ("version = 1\n[occluder]\nzoo = { kind = \"knot\", seed = 1.5 }\n", &["line 3", "seed"]),
    ("version = 1\n[occluder]\nzoo = { kind = \"knot\", seed = 1, size = 2 }\n", &["line 3", "unknown field `size`"]),
    ("version = 1\n[occluder]\nzoo = { kind = 3, seed = 1 }\n", &["line 3", "kind"]),
    ("version = 1\n[occluder]\nzoo = { kind = \"blob\", seed = 1 }\ncube = {}\n", &["occluder: give exactly one", "`zoo`", "got 2"]),
    ("version = 1\n[occluder]\nmesh = \"nowhere.obj\"\n", &["occluder.mesh", "nowhere.obj: file not found"]),
    ("version = 1\n[occluder]\nmesh = \".\"\n", &["occluder.mesh", "is a directory"]),
    ("version = 1\n[occluder]\ncube = {}\n[sampling]\nalpha = 1.0\n", &["sampling.alpha", "[0, 1)", "got 1"]),
    ("version = 1\n[occluder]\ncube = {}\n[sampling]\nalpha = -0.1\n", &["sampling.alpha", "got -0.1"]),
    ("version = 1\n[occluder]\ncube = {}\n[sampling]\nr_max = 0.5\n", &["sampling.r_max", "r_min = 1", "got 0.5"]),
    ("version = 1\n[occluder]\ncube = {}\n[sampling]\nr_max = nan\n", &["sampling.r_max", "NaN"]),
    ("version = 1\n[occluder]\ncube = {}\n[sampling]\nradial = \"gaussian\"\n", &["line 5", "unknown variant `gaussian`"]),
    ("version = 1\n[occluder]\ncube = {}\n[[lights]]\nposition = [0, 0, 3]\nradius = -1\n", &["lights[0].radius: must be ≥ 0, got -1"]),
    ("version = 1\n[occluder]\ncube = {}\n[[lights]]\nposition = [0, 0, 3]\nintensity = -2\n", &["lights[0].intensity", "≥ 0"]),
    ("version = 1\n[occluder]\ncube = {}\n[[lights]]\nposition = [0, 0, 3]\nintensity = [1, 1]\n", &["line 6", "intensity"]),
    ("version = 1\n[occluder]\ncube = {}\n[[lights]]\nposition = [0, 0, 3]\nradiance = 1\n", &["lights[0].radiance", "point light"]),
    ("version = 1\n[occluder]\ncube = {}\n[[lights]]\nposition = [0, 0, 3]\nradius = 0.5\nradiance = 1\nintensity = 1\n", &["lights[0]", "not both"]),
    ("version = 1\n[occluder]\ncube = {}\n[[lights]]\nposition = [0, nan, 3]\n", &["lights[0].position", "finite"]),
    ("version = 1\n[occluder]\ncube = {}\n[[receivers]]\npoint = [0, 0, -1]\nnormal = [0, 0, 0]\n", &["receivers[0].normal", "non-zero"]),
    ("version = 1\n[occluder]\ncube = {}\n[[receivers]]\ntype = \"disk\"\npoint = [0, 0, -1]\nnormal = [0, 0, 1]\n", &["line 5", "unknown variant `disk`"]),
    ("version = 1\n[occluder]\ncube = {}\n[camera]\nwidth = 0\n", &["camera.width/height", "0×240"]),
    ("version = 1\n[occluder]\ncube = {}\n[camera]\nfov_y_deg = 180\n", &["camera.fov_y_deg"]),
    ("version = 1\n[occluder]\ncube = {}\n[camera]\nup = [0, 0, 0]\n", &["camera.up"]),
    ("version = 1\n[occluder]\ncube = {}\n[camera]\neye = [1, 1, 1]\ntarget = [1, 1, 1]\n", &["camera.target"]),
    ("version = 1\n[occluder]\ncube = {}\n[camera]\neye = [0, 0, inf]\n", &["camera.eye", "finite"]),
    ("version = 1\n[occluder]\ncube = {}\n[albedo]\noccluder = 1.5\n", &["albedo.occluder", "[0, 1]"]),
    ("version = 1\n[occluder]\ncube = {}\n[albedo]\nreceiver = [0.5, -0.1, 0.5]\n", &["albedo.receiver"]),
];

#[test]
fn every_bad_scene_is_an_input_error_naming_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    load_scene_text(dir.path(), GOOD).expect("the base case is valid");
    for &(text, parts) in BAD_SCENES {
        let message = input_error(load_scene_text(dir.path(), text));
        assert!(message.contains("case.toml: "), "{text}\n→ {message}");
        for part in parts {
            assert!(
                message.contains(part),
                "{text}\n→ {message:?} lacks {part:?}"
            );
        }
    }
}

#[test]
fn a_bad_mesh_behind_a_scene_names_both_files_and_the_line() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        data("meshes/nan_vertex.obj"),
        dir.path().join("nan_vertex.obj"),
    )
    .unwrap();
    let message = input_error(load_scene_text(
        dir.path(),
        "version = 1\n[occluder]\nmesh = \"nan_vertex.obj\"\n",
    ));
    assert!(message.contains("case.toml: occluder.mesh: "), "{message}");
    assert!(message.contains("nan_vertex.obj: line 2: "), "{message}");
}

#[test]
fn scene_files_that_are_not_text_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.toml");
    std::fs::write(&path, b"version = 1\n\xff\xfe\n").unwrap();
    let message = input_error(Scene::load(&path, &SceneOverrides::default()));
    assert!(
        message.contains("line 2") && message.contains("not UTF-8"),
        "{message}"
    );
    let message = input_error(Scene::load(
        &dir.path().join("absent.toml"),
        &SceneOverrides::default(),
    ));
    assert!(message.contains("absent.toml: file not found"), "{message}");
    let message = input_error(Scene::load(dir.path(), &SceneOverrides::default()));
    assert!(message.contains("is a directory"), "{message}");
    // A UTF-8 byte order mark is fine.
    std::fs::write(&path, format!("\u{feff}{GOOD}")).unwrap();
    Scene::load(&path, &SceneOverrides::default()).unwrap();
}

/// Run the binary; returns (exit code, stdout, stderr).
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

#[test]
fn the_binary_exits_2_naming_the_file_for_every_bad_mesh_and_scene() {
    let mut paths: Vec<PathBuf> = BAD_MESHES
        .iter()
        .map(|(name, _)| data(&format!("meshes/{name}")))
        .collect();
    for name in [
        "unknown_key.toml",
        "negative_light_radius.toml",
        "bad_mesh.toml",
        "bad_zoo_kind.toml",
    ] {
        paths.push(data(&format!("scenes/{name}")));
    }
    for path in &paths {
        let path_text = path.to_str().unwrap();
        let (code, stdout, stderr) = rayvis(&["info", path_text, "--json"]);
        assert_eq!(code, 2, "{path_text}: {stderr}");
        assert!(stderr.contains(path_text), "{path_text}: {stderr}");
        assert!(!stderr.contains("panicked"), "{path_text}: {stderr}");
        assert!(
            stdout.is_empty(),
            "{path_text}: no JSON on failure, got {stdout}"
        );
    }
    let (code, _, stderr) = rayvis(&[
        "info",
        data("scenes/negative_light_radius.toml").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("lights[0].radius: must be ≥ 0, got -1"),
        "{stderr}"
    );
    let (code, _, stderr) = rayvis(&["info", data("scenes/bad_zoo_kind.toml").to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("occluder.zoo.kind: unknown kind \"spiral\"")
            && stderr.contains("`tree`, `star`, `lattice`, `knot`, `shell`, `plate`, `blob`"),
        "{stderr}"
    );
}

#[test]
fn bad_overrides_are_input_errors() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cube.toml");
    let scene = scene.to_str().unwrap();
    let (code, _, stderr) = rayvis(&["info", scene, "--light-radius", "-1"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--light-radius: must be"), "{stderr}");
    let (code, _, stderr) = rayvis(&["info", scene, "--light-radius=-0.5"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--light-radius"), "{stderr}");
    let (code, _, stderr) = rayvis(&["info", scene, "--light-pos", "1,nan,2"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("light-pos"), "{stderr}");
}

#[test]
fn an_unreadable_file_is_an_input_error() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("locked.obj");
    std::fs::copy(data("meshes/triangle.obj"), &path).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o000)).unwrap();
    if std::fs::read(&path).is_ok() {
        // Running as root: permissions do not stop reads, nothing to test here.
        return;
    }
    let message = input_error(mesh::load_obj(&path));
    assert!(
        message.contains("locked.obj: cannot read file"),
        "{message}"
    );
}
