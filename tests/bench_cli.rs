//! `rayvis bench --json` through the binary on a tiny query set: the object has
//! every section's keys, the rates are positive and consistent with each other,
//! the render section names its back ends, and the segment section prices
//! each `--model NAME=PATH` under its own keys (and says so when none is given).

use rayvis::nn::file::{write, ModelMetadata};
use rayvis::nn::network::Network;
use rayvis::nn::preset::{Preset, PresetName};
use rayvis::scene::{Scene, SceneOverrides};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn run_bench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .arg("bench")
        .args(args)
        .output()
        .expect("run rayvis")
}

fn bench(args: &[&str]) -> serde_json::Value {
    let output = run_bench(args);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(stdout.lines().last().expect("a JSON line")).expect("valid JSON")
}

#[test]
fn bench_json_has_every_section() {
    let summary = bench(&[
        "scenes/sphere.toml",
        "--rays",
        "4000",
        "--repeats",
        "1",
        "--threads",
        "1",
        "--json",
    ]);
    assert_eq!(summary["rays"], 4000);
    let scene = &summary["scenes"][0];
    assert_eq!(scene["scene"], "scenes/sphere.toml");
    let one_thread = &scene["backends_one_thread"];
    let ratio = one_thread["bvh_over_embree_single_time"].as_f64().unwrap();
    assert!(ratio > 0.0 && ratio.is_finite(), "{one_thread}");
    let threaded = &scene["threaded"];
    let reference = threaded["reference"].as_str().unwrap();
    let expected = if cfg!(feature = "embree") {
        "embree"
    } else {
        "bvh"
    };
    assert_eq!(reference, expected);
    let (samples, raw) = (
        threaded["samples_per_s"].as_f64().unwrap(),
        threaded["raw_reference_rays_per_s"].as_f64().unwrap(),
    );
    let over = threaded["samples_over_raw"].as_f64().unwrap();
    assert!((over - samples / raw).abs() < 1e-9 * over.abs().max(1.0));
    for key in [reference, "bvh", "neural"] {
        let ns = threaded["query_ns"][key].as_f64().unwrap();
        assert!(ns > 0.0 && ns.is_finite(), "query_ns.{key} = {ns}");
    }
    // One `neural_<preset>` per preset `rayvis train --help` lists; the thesis's is `neural`.
    for name in rayvis::nn::preset::PresetName::ALL {
        let key = format!("neural_{}", name.as_str());
        let ns = threaded["query_ns"][&key].as_f64();
        assert!(
            ns.is_some_and(|ns| ns > 0.0 && ns.is_finite()),
            "query_ns.{key} = {ns:?}"
        );
    }
    assert_eq!(
        threaded["query_ns"]["neural_thesis"].as_f64(),
        threaded["query_ns"]["neural"].as_f64()
    );
    check_single_ray_and_batch_ratios(one_thread, threaded);
    check_label_paths(threaded);
    let renders = threaded["render"].as_array().unwrap();
    let names: Vec<&str> = renders
        .iter()
        .map(|r| r["visibility"].as_str().unwrap())
        .collect();
    let expected: &[&str] = if cfg!(feature = "embree") {
        &["embree", "bvh"]
    } else {
        &["bvh"]
    };
    assert_eq!(names, expected);
    assert!(renders
        .iter()
        .all(|r| r["camera_samples_per_s"].as_f64().unwrap() > 0.0));
}

/// The single-ray ratio is the inverse of the two single-ray rates; the batch
/// ratio is the BVH's per-query time over Embree's on the same threads.
fn check_single_ray_and_batch_ratios(one_thread: &Value, threaded: &Value) {
    let bvh_single = one_thread["bvh_single_mrays_per_s"].as_f64().unwrap();
    assert!(bvh_single > 0.0 && bvh_single.is_finite(), "{one_thread}");
    let batch = &threaded["bvh_over_embree_batch_time"];
    if !cfg!(feature = "embree") {
        assert!(one_thread["bvh_over_embree_single_time"].is_null());
        assert!(batch.is_null(), "{threaded}");
        return;
    }
    let embree_single = one_thread["embree_single_mrays_per_s"].as_f64().unwrap();
    let single = one_thread["bvh_over_embree_single_time"].as_f64().unwrap();
    assert!(
        (single - embree_single / bvh_single).abs() < 1e-9 * single,
        "{one_thread}"
    );
    let per_query = &threaded["query_ns"];
    let expected = per_query["bvh"].as_f64().unwrap() / per_query["embree"].as_f64().unwrap();
    assert!(
        (batch.as_f64().unwrap() - expected).abs() < 1e-9 * expected,
        "{threaded}"
    );
}

/// Every Embree entry point is timed on the dataset's rays, and the fastest is
/// the one named; without Embree the section is empty.
fn check_label_paths(threaded: &Value) {
    let rates = threaded["label_path_rays_per_s"].as_object().unwrap();
    if !cfg!(feature = "embree") {
        assert!(rates.is_empty(), "{threaded}");
        assert!(threaded["fastest_label_path"].is_null());
        assert!(threaded["samples_over_fastest"].is_null());
        return;
    }
    let mut paths: Vec<&str> = rates.keys().map(String::as_str).collect();
    paths.sort_unstable();
    let expected = [
        "rtcOccluded1",
        "rtcOccluded16",
        "rtcOccluded1M",
        "rtcOccluded8",
        "rtcOccludedNp",
    ];
    assert_eq!(paths, expected);
    let (fastest, best) = rates
        .iter()
        .map(|(path, rate)| (path.as_str(), rate.as_f64().unwrap()))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    assert_eq!(threaded["fastest_label_path"], fastest);
    let samples = threaded["samples_per_s"].as_f64().unwrap();
    let over = threaded["samples_over_fastest"].as_f64().unwrap();
    assert!((over - samples / best).abs() < 1e-9 * over, "{threaded}");
}

#[test]
fn no_render_leaves_the_render_section_null() {
    let summary = bench(&[
        "scenes/sphere.toml",
        "--rays",
        "2000",
        "--repeats",
        "1",
        "--threads",
        "1",
        "--no-render",
        "--json",
    ]);
    assert!(summary["scenes"][0]["threaded"]["render"].is_null());
}

/// A `fast`-preset model file (untrained weights) for the sphere scene.
fn write_model(path: &Path) {
    let scene = Scene::load(Path::new("scenes/sphere.toml"), &SceneOverrides::default()).unwrap();
    let mut preset = Preset::builtin(PresetName::Fast);
    preset.encoding.sphere_radius = scene.sampling.r_min;
    let network = Network::new(preset.architecture(), preset.encoding, 3).unwrap();
    write(
        path,
        &network,
        &ModelMetadata::untrained_for_scene(&network, &scene),
        &[],
        &[],
    )
    .unwrap();
}

const QUICK: [&str; 9] = [
    "scenes/sphere.toml",
    "--rays",
    "2000",
    "--repeats",
    "1",
    "--threads",
    "2",
    "--no-render",
    "--json",
];

#[test]
fn the_segment_section_prices_each_model_under_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.safetensors");
    write_model(&model);
    // A small stored calibration, so that the bench need not make one.
    let calibrated = Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .args([
            "calibrate",
            model.to_str().unwrap(),
            "--scene",
            "scenes/sphere.toml",
        ])
        .args(["--rays", "20000", "--held-out-rays", "1000"])
        .output()
        .unwrap();
    assert!(calibrated.status.success());
    let named = format!("tiny={}", model.display());
    let mut args = QUICK.to_vec();
    args.extend(["--segment-rounds", "2", "--model", &named]);
    let summary = bench(&args);
    let segments = &summary["scenes"][0]["segments"];
    let reference = if cfg!(feature = "embree") {
        "embree"
    } else {
        "bvh"
    };
    for key in [reference, "bvh", "neural_tiny", "hybrid_tiny", "exact_tiny"] {
        let ns = segments["ns_per_segment"][key].as_f64();
        assert!(
            ns.is_some_and(|ns| ns > 0.0 && ns.is_finite()),
            "{key}: {segments}"
        );
    }
    // Every back end answered the same segments; the tracers agree exactly.
    let count = segments["segments"].as_u64().unwrap();
    assert!(count > 0);
    assert_eq!(
        segments["routing"]["neural_tiny"]["queried"]
            .as_u64()
            .unwrap()
            + segments["routing"]["neural_tiny"]["skipped"]
                .as_u64()
                .unwrap()
            + segments["routing"]["neural_tiny"]["traced"]
                .as_u64()
                .unwrap(),
        count
    );
    assert_eq!(segments["disagreements"]["bvh"], 0);
    assert!(
        segments["ns_per_network_query"]["neural_tiny"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert_eq!(segments["models"][0]["name"], "tiny");
    assert_eq!(segments["models"][0]["trained_on_this_scene"], true);
    assert!(segments["note"].is_null());
}

#[test]
fn without_a_model_the_segment_section_says_so_and_prices_the_tracers() {
    let mut args = QUICK.to_vec();
    args.extend(["--segment-rounds", "1"]);
    let summary = bench(&args);
    let segments = &summary["scenes"][0]["segments"];
    assert!(segments["note"]
        .as_str()
        .unwrap()
        .contains("no trained model"));
    let keys: Vec<&String> = segments["ns_per_segment"]
        .as_object()
        .unwrap()
        .keys()
        .collect();
    assert!(
        keys.iter()
            .all(|k| !k.starts_with("neural") && !k.starts_with("hybrid")),
        "{keys:?}"
    );
}

#[test]
fn bad_model_arguments_exit_2_naming_the_argument() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.safetensors");
    write_model(&model);
    let path = model.display().to_string();
    for (argument, expected) in [
        (path.clone(), "NAME=PATH"),
        (format!("bad name={path}"), "letters, digits"),
        ("empty=".to_string(), "no path"),
        (format!("missing={path}.nope"), "no such file"),
    ] {
        let mut args = QUICK.to_vec();
        args.extend(["--model", &argument]);
        let output = run_bench(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{argument}: {stderr}");
        assert!(stderr.contains(expected), "{argument}: {stderr}");
    }
    let (first, second) = (format!("a={path}"), format!("a={path}"));
    let mut args = QUICK.to_vec();
    args.extend(["--model", &first, "--model", &second]);
    let output = run_bench(&args);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("given twice"));
}

#[test]
fn two_scenes_make_a_ladder_with_ratios_crossings_and_a_plot() {
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("ladder.png");
    let plot_arg = plot.to_str().unwrap();
    let mut args = vec!["scenes/bunny.toml"];
    args.extend(QUICK);
    args.extend(["--segment-rounds", "1", "--ladder-plot", plot_arg]);
    let summary = bench(&args);
    let ladder = &summary["ladder"];
    // Rungs in order of triangles, whatever order the scenes came in.
    let triangles: Vec<u64> = ladder["triangles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_u64().unwrap())
        .collect();
    let bunny = summary["scenes"][0]["triangles"].as_u64().unwrap();
    let sphere = summary["scenes"][1]["triangles"].as_u64().unwrap();
    assert_eq!(triangles, vec![sphere.min(bunny), sphere.max(bunny)]);
    let reference = ladder["reference"].as_str().unwrap();
    assert_eq!(reference, summary["scenes"][0]["segments"]["reference"]);
    if reference == "embree" {
        // The BVH's ratio at each rung is its price over Embree's there.
        let ratios = ladder["ratio_to_reference"]["bvh"].as_array().unwrap();
        assert_eq!(ratios.len(), 2);
        let scene_of = |t: u64| {
            (0..2)
                .find(|&i| summary["scenes"][i]["triangles"] == t)
                .unwrap()
        };
        for (rung, ratio) in triangles.iter().zip(ratios) {
            let prices = &summary["scenes"][scene_of(*rung)]["segments"]["ns_per_segment"];
            let expected = prices["bvh"].as_f64().unwrap() / prices["embree"].as_f64().unwrap();
            assert!((ratio.as_f64().unwrap() - expected).abs() < 1e-9 * expected);
        }
        assert!(ladder["crossing"]["bvh"].is_object());
    }
    assert_eq!(ladder["plot"], plot_arg);
    let image = image::open(&plot).unwrap();
    assert_eq!((image.width(), image.height()), (900, 560));

    // The plot exists now: without --force it is refused before any work,
    // naming it; with --no-segments there is nothing to draw.
    let output = run_bench(&args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("ladder.png") && !stderr.contains("bench: "),
        "{stderr}"
    );
    let mut without = QUICK.to_vec();
    without.extend(["--no-segments", "--ladder-plot", plot_arg, "--force"]);
    let output = run_bench(&without);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--no-segments"));
}
