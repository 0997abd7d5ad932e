//! `rayvis eval` end to end on the analytic sphere scene with an (untrained) model
//! file, and its bad input: τ outside [0, 0.5], a corrupt model, a model whose
//! network takes another input size, a model for another scene (refused without
//! `--force`, warned with it) — all exit 2 with a message, before any report.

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

fn write_model(path: &Path, encoding: Encoding, scene_hash: &str) {
    let scene = Scene::load(&scene_path(), &SceneOverrides::default()).unwrap();
    let architecture = Architecture::thesis(encoding.input_size());
    let network = Network::new(architecture.clone(), encoding, 7).unwrap();
    let mut metadata = ModelMetadata::untrained_for_scene(&network, &scene);
    metadata.scene_hash = scene_hash.to_string();
    write(path, &network, &metadata, &[], &[]).unwrap();
}

fn eval(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .arg("eval")
        .arg(scene_path())
        .args(args)
        .output()
        .unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn bad_input_exits_2_with_a_message_and_writes_no_report() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.safetensors");
    let scene = Scene::load(&scene_path(), &SceneOverrides::default()).unwrap();
    write_model(&model, Encoding::Raw, &scene.content_hash);
    let out = dir.path().join("report");
    let model_arg = model.to_str().unwrap();
    let out_arg = out.to_str().unwrap();

    for tau in ["0.6", "-0.1", "nan"] {
        let o = eval(&[
            "--model",
            model_arg,
            "-o",
            out_arg,
            "--quick",
            "--confidence",
            tau,
        ]);
        assert_eq!(o.status.code(), Some(2), "τ = {tau}: {}", stderr(&o));
        assert!(stderr(&o).contains("confidence"), "{}", stderr(&o));
    }

    let corrupt = dir.path().join("corrupt.safetensors");
    std::fs::write(&corrupt, b"this is not a model").unwrap();
    let o = eval(&[
        "--model",
        corrupt.to_str().unwrap(),
        "-o",
        out_arg,
        "--quick",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("corrupt.safetensors"), "{}", stderr(&o));

    // A spherical-encoding network (5 inputs) whose header claims 6 inputs.
    let wrong = dir.path().join("wrong.safetensors");
    write_model(&wrong, Encoding::Spherical, &scene.content_hash);
    let mut bytes = std::fs::read(&wrong).unwrap();
    let needle = b"\\\"input\\\":5";
    let at = bytes
        .windows(needle.len())
        .position(|w| w == needle)
        .expect("input size in header");
    bytes[at + needle.len() - 1] = b'6';
    std::fs::write(&wrong, bytes).unwrap();
    let o = eval(&["--model", wrong.to_str().unwrap(), "-o", out_arg, "--quick"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("input size"), "{}", stderr(&o));

    let other = dir.path().join("other.safetensors");
    write_model(&other, Encoding::Raw, "0123456789abcdef-another-scene");
    let o = eval(&["--model", other.to_str().unwrap(), "-o", out_arg, "--quick"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));

    assert!(!out.join("index.html").exists(), "no report from bad input");
}

#[test]
fn quick_eval_of_a_model_for_another_scene_with_force_writes_the_report_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.safetensors");
    write_model(&model, Encoding::Raw, "another-scene-hash");
    let out = dir.path().join("report");
    let o = eval(&[
        "--model",
        model.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quick",
        "--force",
        "--json",
        "--threads",
        "2",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("warning"), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last = stdout.lines().last().unwrap();
    let summary: serde_json::Value = serde_json::from_str(last).unwrap();
    for key in ["embree", "bvh", "neural", "hybrid"] {
        assert!(
            summary["query_ns"][key].as_f64().unwrap() > 0.0,
            "query_ns.{key}"
        );
    }
    assert_eq!(summary["iou_by_distance"].as_object().unwrap().len(), 3);
    // The keys issue 11 adds: image-space rates, the network's own cost, the band
    // at three widths, shadow-region FLIP, and the preset (absent in this file).
    for key in [
        "mask_false_negative_rate",
        "mask_false_positive_rate",
        "flip_shadow",
    ] {
        let value = summary[key].as_f64().unwrap_or_else(|| panic!("{key}"));
        assert!((0.0..=1.0).contains(&value), "{key} = {value}");
    }
    assert!(summary["network_query_ns"].as_f64().unwrap() > 0.0);
    let bands = summary["band_accuracy"].as_object().unwrap();
    let widths: Vec<&str> = bands.keys().map(String::as_str).collect();
    assert_eq!(widths, vec!["0.003", "0.01", "0.03"]);
    assert!(summary["preset"].is_null());
    per_light_keys(&summary);
    assert!(out.join("index.html").is_file());
    assert!(out.join("summary.json").is_file());
    // The worst light's figure: three tiles of truth, learned and compared,
    // linked from the report.
    let figure = summary["worst_light_figure"]["file"].as_str().unwrap();
    let window_iou = summary["worst_light_figure"]["window_iou"]
        .as_f64()
        .unwrap();
    assert!((0.0..=1.0).contains(&window_iou));
    let png = image::open(out.join(figure)).unwrap();
    assert_eq!((png.width(), png.height()), (3 * 256 + 2 * 4, 256));
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(page.contains(figure));
}

/// The keys issue 22 adds to the quick evaluation's JSON, and the old ones kept.
fn per_light_keys(summary: &serde_json::Value) {
    // The keys every evaluation printed before the per-light figures.
    for key in [
        "scene",
        "model",
        "iou_by_distance",
        "silhouette_accuracy",
        "other_accuracy",
        "false_negative_rate",
        "false_positive_rate",
        "flip_soft",
        "mse",
        "mse_hard",
        "mse_soft",
        "confusion",
        "accuracy",
        "query_ns",
        "hybrid_confidence",
        "timing",
        "sweep",
        "sweep_query_counts",
        "report",
        "mask_false_negative_rate",
        "mask_false_positive_rate",
        "network_query_ns",
        "band_accuracy",
        "flip_shadow",
        "preset",
        "iou_min",
        "iou_mean",
        "shadow_region",
        "ground_routing",
        "crossing",
        "band_by_radius",
        "box_projection_mse",
        "hybrid_sweep",
        "reference_iou",
        "query_end",
        "training",
        "exact",
        "segments",
    ] {
        assert!(summary.get(key).is_some(), "old key {key} kept");
    }
    // One entry per fixed light: the quick settings' 3 distances × 2 directions.
    let lights = summary["iou_by_light"].as_array().unwrap();
    assert_eq!(lights.len(), 3 * 2);
    let number = |light: &serde_json::Value, key: &str| {
        light[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} in {light}"))
    };
    for light in lights {
        for key in [
            "distance",
            "elevation",
            "azimuth",
            "radius",
            "iou",
            "leak",
            "phantom",
        ] {
            number(light, key);
        }
        let clipped = number(light, "clipped_share");
        assert!((0.0..=1.0).contains(&clipped), "{light}");
        assert_eq!(number(light, "radius"), 0.0);
    }
    let elevations: std::collections::BTreeSet<i64> = lights
        .iter()
        .map(|l| number(l, "elevation").round() as i64)
        .collect();
    assert_eq!(elevations.into_iter().collect::<Vec<_>>(), vec![15, 70]);
    // The minimum is over the lights outside the bounding sphere (d = 1.5, 7).
    let outside: Vec<f64> = lights
        .iter()
        .filter(|l| !l["on_bounding_sphere"].as_bool().unwrap())
        .map(|l| number(l, "iou"))
        .collect();
    assert_eq!(outside.len(), 4);
    let lowest = outside.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(summary["iou_min_over_lights"].as_f64().unwrap(), lowest);
    // The random lights: the quick settings' three, in the training shell
    // (r_min = 1, the scene's r_max = 7), radius in [0, 0.5].
    let random = &summary["random_lights"];
    let drawn = random["lights"].as_array().unwrap();
    assert_eq!(drawn.len(), 3);
    for light in drawn {
        let distance = number(light, "distance");
        assert!((1.0..=7.0 + 1e-4).contains(&distance), "{light}");
        assert!((0.0..=0.5).contains(&number(light, "radius")), "{light}");
    }
    let lowest = drawn
        .iter()
        .map(|l| number(l, "iou"))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(random["iou_min"].as_f64().unwrap(), lowest);
    assert!(summary["mask_false_positive_rate_asked"].is_number());
    let bvh = summary["reference_iou_min_over_lights"]["bvh"]
        .as_f64()
        .unwrap();
    assert!((0.0..=1.0).contains(&bvh));
    assert_eq!(summary["mask_by_distance"].as_object().unwrap().len(), 3);
    // The hybrid measured like the network: each τ's sweep FLIP, both light types.
    for point in summary["hybrid_sweep"].as_array().unwrap() {
        for key in ["flip_shadow", "flip_shadow_hard"] {
            let flip = number(point, key);
            assert!((0.0..=1.0).contains(&flip), "{key} in {point}");
        }
    }
}
