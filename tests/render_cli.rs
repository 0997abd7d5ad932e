//! `rayvis render` end to end: the JSON contract, the files it writes, identical
//! bytes on any thread count, and bad input (exit 2, message naming the field,
//! no output file left behind).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SPHERE: &str = include_str!("../scenes/sphere.toml");

fn rayvis(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .args(args)
        .output()
        .expect("run rayvis")
}

/// The sphere scene at a small resolution, with `edit` applied to its text.
fn scene_file(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = SPHERE
        .replace("width = 320", "width = 40")
        .replace("height = 240", "height = 30");
    let path = dir.join(name);
    std::fs::write(&path, edit(text)).unwrap();
    path
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn render_writes_exr_png_mask_normals_and_a_json_summary() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(dir.path(), "s.toml", |t| t);
    let out = dir.path().join("img.exr");
    let mask = dir.path().join("mask.png");
    let normals = dir.path().join("n.exr");
    let run = rayvis(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--spp",
        "2",
        "--visibility",
        "bvh",
        "--json",
        "--mask",
        mask.to_str().unwrap(),
        "--normals",
        normals.to_str().unwrap(),
        "--light-radius",
        "0.5",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8(run.stdout).unwrap();
    let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(json["spp"], 2);
    assert_eq!(json["camera_rays"], 40 * 30 * 2);
    assert!(json["shadow_rays"].as_u64().unwrap() > 0);
    assert!(json["seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(json["effects"]["lights"][0]["shadows"], "soft");
    assert_eq!(json["out"], out.to_str().unwrap());
    assert!(dir.path().join("img.png").is_file() && mask.is_file() && normals.is_file());
    let (w, h, rgb) = rayvis::render::film::read_exr(&out).unwrap();
    assert_eq!((w, h), (40, 30));
    assert!(rgb.iter().flatten().all(|c| c.is_finite() && *c >= 0.0));
}

#[test]
fn render_to_a_png_writes_the_png_alone_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(dir.path(), "s.toml", |t| t);
    let exr = dir.path().join("both.exr");
    let png = dir.path().join("alone.png");
    for out in [&exr, &png] {
        let run = rayvis(&[
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--spp",
            "1",
            "--visibility",
            "bvh",
            "--json",
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{stderr}");
        let stdout = String::from_utf8(run.stdout).unwrap();
        let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
        if out == &png {
            assert!(json["exr"].is_null(), "{json}");
            assert!(stderr.contains("no EXR"), "{stderr}");
        } else {
            assert_eq!(json["exr"], exr.to_str().unwrap());
        }
        assert!(
            stderr.contains(&format!("wrote {}", out.display())),
            "{stderr}"
        );
    }
    assert_eq!(
        files_in(dir.path()),
        ["alone.png", "both.exr", "both.png", "s.toml"]
    );
    // The PNG alone is the same image as the PNG written beside the EXR.
    let alone = std::fs::read(&png).unwrap();
    assert_eq!(alone, std::fs::read(dir.path().join("both.png")).unwrap());
    let decoded = image::load_from_memory(&alone).unwrap();
    assert_eq!((decoded.width(), decoded.height()), (40, 30));
}

#[test]
fn one_and_two_threads_write_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(dir.path(), "s.toml", |t| t);
    let mut bytes = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("t{threads}.exr"));
        let run = rayvis(&[
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--spp",
            "3",
            "--visibility",
            "bvh",
            "--threads",
            threads,
            "--light-radius",
            "0.5",
            "--seed",
            "9",
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        bytes.push(rayvis::render::film::read_exr(&out).unwrap().2);
    }
    assert_eq!(bytes[0], bytes[1]);
}

#[test]
fn bad_input_exits_2_names_the_problem_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let good = scene_file(dir.path(), "good.toml", |t| t);
    let cases: Vec<(PathBuf, Vec<&str>, &str)> = vec![
        (good.clone(), vec!["--spp", "0"], "spp"),
        (
            scene_file(dir.path(), "res0.toml", |t| {
                t.replace("width = 40", "width = 0")
            }),
            vec![],
            "width",
        ),
        (
            scene_file(dir.path(), "huge.toml", |t| {
                t.replace("width = 40", "width = 100000")
                    .replace("height = 30", "height = 100000")
            }),
            vec![],
            "pixels",
        ),
        (
            scene_file(dir.path(), "eye.toml", |t| {
                t.replace("eye = [2.5, -5.5, 2.5]", "eye = [-0.6, -0.5, -0.6]")
            }),
            vec![],
            "target",
        ),
        (
            scene_file(dir.path(), "up.toml", |t| {
                t.replace("up = [0.0, 0.0, 1.0]", "up = [3.1, -5.0, 3.1]")
            }),
            vec![],
            "up",
        ),
        (
            scene_file(dir.path(), "fov0.toml", |t| {
                t.replace("fov_y_deg = 45.0", "fov_y_deg = 0.0")
            }),
            vec![],
            "fov",
        ),
        (
            scene_file(dir.path(), "fov180.toml", |t| {
                t.replace("fov_y_deg = 45.0", "fov_y_deg = 180.0")
            }),
            vec![],
            "fov",
        ),
        (
            scene_file(dir.path(), "neg.toml", |t| {
                t.replace("intensity = 10.0", "intensity = -10.0")
            }),
            vec![],
            "intensity",
        ),
    ];
    let before = files_in(dir.path());
    for (scene, extra, word) in cases {
        let out = dir.path().join("out.exr");
        let mut args = vec![
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--visibility",
            "bvh",
        ];
        args.extend(extra);
        let run = rayvis(&args);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{word}: {stderr}");
        assert!(stderr.to_lowercase().contains(word), "{word}: {stderr}");
        assert_eq!(
            files_in(dir.path()),
            before,
            "{word}: a file was left behind"
        );
    }
    // Unwritable output: a directory that does not exist, and a non-EXR name.
    for out in [
        dir.path().join("missing/out.exr"),
        dir.path().join("out.tiff"),
    ] {
        let run = rayvis(&[
            "render",
            good.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--visibility",
            "bvh",
        ]);
        assert_eq!(
            run.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert_eq!(files_in(dir.path()), before);
    }
}

#[test]
fn sweep_writes_table_json_and_plot() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(dir.path(), "s.toml", |t| t);
    let out = dir.path().join("sw.exr");
    let run = rayvis(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--visibility",
        "bvh",
        "--light-radius",
        "0.5",
        "--sweep-spp",
        "1,4,16",
        "--reference-spp",
        "256",
        "--json",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8(run.stdout).unwrap();
    let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), 3);
    for name in [
        "sw.exr",
        "sw.png",
        "sw.sweep.csv",
        "sw.sweep.json",
        "sw.sweep.png",
    ] {
        assert!(dir.path().join(name).is_file(), "{name}");
    }
}
