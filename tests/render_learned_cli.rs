//! `rayvis render --visibility neural|hybrid --model M`: the learned back ends
//! wired into the renderer. With τ = 0.5 the hybrid ray traces every segment, so
//! its image must equal Embree's exactly (same seed, same streams); the neural
//! back end must report how it answered its segments; a missing model or a τ
//! outside [0, 0.5] is bad input (exit 2) and leaves no file.

use rayvis::nn::encoding::Encoding;
use rayvis::nn::file::{write, ModelMetadata};
use rayvis::nn::network::Network;
use rayvis::nn::spec::Architecture;
use rayvis::scene::{Scene, SceneOverrides};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scene_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/sphere.toml")
}

fn write_model(path: &Path) {
    let scene = Scene::load(&scene_path(), &SceneOverrides::default()).unwrap();
    let architecture = Architecture::thesis(6);
    let network = Network::new(architecture.clone(), Encoding::Raw, 3).unwrap();
    let metadata = ModelMetadata::untrained_for_scene(&network, &scene);
    write(path, &network, &metadata, &[], &[]).unwrap();
}

fn render(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .arg("render")
        .arg(scene_path())
        .args([
            "--width",
            "48",
            "--height",
            "36",
            "--spp",
            "2",
            "--threads",
            "2",
        ])
        .args(args)
        .output()
        .unwrap()
}

fn last_json(output: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    serde_json::from_str(stdout.lines().last().expect("a JSON line")).unwrap()
}

#[test]
fn hybrid_with_full_confidence_equals_embree_and_neural_reports_its_queries() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.safetensors");
    write_model(&model);
    let model = model.to_str().unwrap();
    let out = |name: &str| dir.path().join(name).to_str().unwrap().to_string();

    let embree = render(&["-o", &out("e.exr"), "--visibility", "embree"]);
    assert!(
        embree.status.success(),
        "{}",
        String::from_utf8_lossy(&embree.stderr)
    );
    let hybrid = render(&[
        "-o",
        &out("h.exr"),
        "--visibility",
        "hybrid",
        "--model",
        model,
        "--confidence",
        "0.5",
        "--json",
    ]);
    assert!(
        hybrid.status.success(),
        "{}",
        String::from_utf8_lossy(&hybrid.stderr)
    );
    let e = std::fs::read(out("e.exr")).unwrap();
    let h = std::fs::read(out("h.exr")).unwrap();
    assert_eq!(
        e, h,
        "τ = 0.5 traces every segment: the image must equal Embree's"
    );
    let counts = &last_json(&hybrid)["learned_queries"];
    assert_eq!(counts["queried"], 0, "{counts}");

    let neural = render(&[
        "-o",
        &out("n.exr"),
        "--visibility",
        "neural",
        "--model",
        model,
        "--json",
    ]);
    assert!(
        neural.status.success(),
        "{}",
        String::from_utf8_lossy(&neural.stderr)
    );
    let json = last_json(&neural);
    let counts = &json["learned_queries"];
    let total = counts["queried"].as_u64().unwrap()
        + counts["skipped"].as_u64().unwrap()
        + counts["traced"].as_u64().unwrap();
    assert!(counts["queried"].as_u64().unwrap() > 0, "{counts}");
    assert!(total <= json["shadow_rays"].as_u64().unwrap() + 1, "{json}");
    assert!(String::from_utf8_lossy(&neural.stderr).contains("self-shadowing"));
}

#[test]
fn learned_back_ends_refuse_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.safetensors");
    write_model(&model);
    let exr = dir.path().join("x.exr");
    let exr = exr.to_str().unwrap();
    let no_model = render(&["-o", exr, "--visibility", "neural"]);
    assert_eq!(no_model.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&no_model.stderr).contains("--model"));
    let bad_tau = render(&[
        "-o",
        exr,
        "--visibility",
        "hybrid",
        "--model",
        model.to_str().unwrap(),
        "--confidence",
        "0.7",
    ]);
    assert_eq!(bad_tau.status.code(), Some(2));
    let missing = render(&[
        "-o",
        exr,
        "--visibility",
        "neural",
        "--model",
        "/nonexistent.st",
    ]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(!Path::new(exr).exists(), "no partial output");
}

/// Run the binary with `args`, asserting success; its output.
fn rayvis(args: &[&str]) -> Output {
    let output = Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "rayvis {args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

#[test]
fn the_exact_mode_renders_the_embree_image_bit_for_bit_with_a_trained_network() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let scene = scene_path();
    let scene = scene.to_str().unwrap();
    rayvis(&[
        "train",
        scene,
        "-o",
        run.to_str().unwrap(),
        "--preset",
        "fast",
        "--epochs",
        "1",
        "--train-samples",
        "300000",
        "--threads",
        "2",
    ]);
    let calibrated = rayvis(&[
        "calibrate",
        run.to_str().unwrap(),
        "--scene",
        scene,
        "--rays",
        "2000000",
        "--held-out-rays",
        "200000",
        "--threads",
        "2",
        "--json",
    ]);
    let calibration = last_json(&calibrated);
    let thresholds = &calibration["thresholds"];
    assert!(
        thresholds["visible_at_most"].as_f64().unwrap() < 0.0,
        "{calibration}"
    );
    assert!(
        thresholds["occluded_at_least"].as_f64().unwrap() > 0.0,
        "{calibration}"
    );
    let out = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let model = run.join("best.safetensors");
    let size = ["--width", "64", "--height", "48", "--spp", "4"];
    let mut embree = vec!["render", scene, "-o"];
    let embree_exr = out("embree.exr");
    embree.extend([
        embree_exr.as_str(),
        "--visibility",
        "embree",
        "--threads",
        "2",
    ]);
    embree.extend(size);
    rayvis(&embree);
    let exact_exr = out("exact.exr");
    let mut exact = vec![
        "render",
        scene,
        "-o",
        exact_exr.as_str(),
        "--visibility",
        "exact",
    ];
    exact.extend([
        "--model",
        model.to_str().unwrap(),
        "--threads",
        "2",
        "--json",
    ]);
    exact.extend(size);
    let summary = last_json(&rayvis(&exact));
    // The stored calibration was used, the network answered most segments, and
    // not one pixel differs from Embree's.
    assert_eq!(summary["exact_calibration_source"], "model_file");
    let queries = &summary["learned_queries"];
    let (queried, traced) = (
        queries["queried"].as_u64().unwrap(),
        queries["traced"].as_u64().unwrap(),
    );
    assert!(queried > traced && queried > 1000, "{queries}");
    assert!(
        std::fs::read(&embree_exr).unwrap() == std::fs::read(&exact_exr).unwrap(),
        "the exact render differs from Embree's"
    );
}

#[test]
fn a_run_folder_stands_for_its_best_model_and_an_empty_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    std::fs::create_dir(&run).unwrap();
    write_model(&run.join("best.safetensors"));
    let out = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let from_file = render(&[
        "-o",
        &out("file.exr"),
        "--visibility",
        "neural",
        "--model",
        run.join("best.safetensors").to_str().unwrap(),
    ]);
    assert!(from_file.status.success(), "{from_file:?}");
    let from_folder = render(&[
        "-o",
        &out("folder.exr"),
        "--visibility",
        "neural",
        "--model",
        run.to_str().unwrap(),
    ]);
    assert!(from_folder.status.success(), "{from_folder:?}");
    assert_eq!(
        std::fs::read(out("file.exr")).unwrap(),
        std::fs::read(out("folder.exr")).unwrap()
    );
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let refused = render(&[
        "-o",
        &out("none.exr"),
        "--visibility",
        "neural",
        "--model",
        empty.to_str().unwrap(),
    ]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("not a training run"));
    assert!(!Path::new(&out("none.exr")).exists(), "no partial output");
}
