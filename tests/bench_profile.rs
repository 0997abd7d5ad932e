//! `rayvis bench --model NAME=PATH --profile --json` through the binary, with a
//! small grid model: the segment section's `profile.NAME` holds the stage split
//! (every stage named, non-negative, summing to the stated total, the staged
//! logits identical to the forward pass's) and the roofline, whose counts equal
//! the closed forms of the model's shape worked out by hand below.

use rayvis::nn::encoding::{Encoding, EncodingSpec, GridSpec};
use rayvis::nn::file::{write, ModelMetadata};
use rayvis::nn::network::Network;
use rayvis::nn::spec::Architecture;
use rayvis::scene::{Scene, SceneOverrides};
use std::path::Path;
use std::process::Command;

/// A model for the sphere scene: the chord with one Fourier octave (6 · 3 = 18
/// columns) and a grid of 2 levels × 2 features at 2 points (8 columns), 26 → 8 → 1.
/// Levels: resolution 2 (27 vertices ≤ 2⁵: dense), then 4 (125 > 32: hashed).
fn write_grid_model(path: &Path) {
    let scene = Scene::load(Path::new("scenes/sphere.toml"), &SceneOverrides::default()).unwrap();
    let encoding = EncodingSpec {
        base: Encoding::Chord,
        fourier_octaves: 1,
        grid: Some(GridSpec {
            levels: 2,
            features: 2,
            base_resolution: 2,
            growth: 2.0,
            log2_table: 5,
            points: 2,
        }),
        sphere_radius: scene.sampling.r_min,
    };
    let architecture = Architecture {
        input: 26,
        hidden: vec![8],
        batch_norm: false,
    };
    let network = Network::new(architecture, encoding, 3).unwrap();
    let metadata = ModelMetadata::untrained_for_scene(&network, &scene);
    write(path, &network, &metadata, &[], &[]).unwrap();
}

fn rayvis(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .args(args)
        .output()
        .expect("run rayvis")
}

#[test]
fn the_profile_splits_each_models_query_and_counts_its_roofline() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("grid.safetensors");
    write_grid_model(&model);
    let model_arg = model.to_str().unwrap();
    // A small stored calibration, so that the bench need not make one.
    let calibrated = rayvis(&[
        "calibrate",
        model_arg,
        "--scene",
        "scenes/sphere.toml",
        "--rays",
        "20000",
        "--held-out-rays",
        "1000",
    ]);
    assert!(calibrated.status.success());
    let named = format!("tiny={model_arg}");
    let output = rayvis(&[
        "bench",
        "scenes/sphere.toml",
        "--rays",
        "2000",
        "--repeats",
        "1",
        "--threads",
        "1",
        "--no-render",
        "--segment-rounds",
        "1",
        "--model",
        &named,
        "--profile",
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains("profile of tiny"), "{stderr}");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let profile = &summary["scenes"][0]["segments"]["profile"]["tiny"];
    check_split(&profile["split"]);
    check_roofline(&profile["roofline"]);
}

fn check_split(split: &serde_json::Value) {
    let number = |key: &str| {
        split[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key}: {split}"))
    };
    let names: Vec<&str> = (split["stages"].as_array().unwrap().iter())
        .map(|s| s["stage"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "encoding.base",
            "encoding.fourier",
            "encoding.grid.points",
            "encoding.grid.corners",
            "encoding.grid.gathers",
            "layer.0.product",
            "layer.0.bias_relu",
            "output.product",
            "output.bias",
        ]
    );
    let stages = split["stages"].as_array().unwrap();
    let ns: Vec<f64> = stages
        .iter()
        .map(|s| s["ns_per_query"].as_f64().unwrap())
        .collect();
    assert!(ns.iter().all(|&t| t >= 0.0 && t.is_finite()), "{split}");
    let sum: f64 = ns.iter().sum();
    let stated = number("stage_sum_ns_per_query");
    assert!(
        stated > 0.0 && (sum - stated).abs() <= 1e-9 * stated,
        "{split}"
    );
    let shares: f64 = stages.iter().map(|s| s["share"].as_f64().unwrap()).sum();
    assert!((shares - 1.0).abs() < 1e-9, "{split}");
    let forward = number("forward_ns_per_query");
    assert!(forward > 0.0, "{split}");
    assert!((number("stage_sum_over_forward") - stated / forward).abs() < 1e-9 * stated / forward);
    assert!(number("routing_ns_per_segment") > 0.0 && number("routing_ns_per_query") > 0.0);
    assert!(number("clock_ns_per_query") >= 0.0);
    assert!(number("grid_lookup_fused_ns_per_query") > 0.0);
    // A pass answers at least 2¹⁷ network queries, replaying whole workloads.
    let queries = split["queries_per_pass"].as_u64().unwrap();
    assert!(queries >= 1 << 17, "{split}");
    assert_eq!(split["threads"], 1);
    assert_eq!(split["block_rows"], 256);
    assert_eq!(split["identical_logits"], true, "{split}");
}

fn check_roofline(roofline: &serde_json::Value) {
    let adds = &roofline["multiply_adds"];
    // Layers 26·8 and 8·1; the interpolation 2 points · 2 levels · 8 corners · 2 features.
    assert_eq!(adds["per_layer"], serde_json::json!([208, 8]));
    assert_eq!(adds["interpolation"], 64);
    assert_eq!(adds["corner_weight_multiplies"], 2 * 2 * 8 * 2);
    assert_eq!(adds["total"], 208 + 8 + 64);
    let table = &roofline["table"];
    assert_eq!(table["entries_per_query"], 2 * 2 * 8);
    assert_eq!(table["bytes_per_query"], 2 * 2 * 8 * 2 * 4);
    // 27 dense entries (3³) and 32 hashed, 2 floats of 4 bytes each.
    assert_eq!(table["table_bytes"], (27 + 32) * 2 * 4);
    let levels: Vec<(u64, u64, bool)> = (table["per_level"].as_array().unwrap().iter())
        .map(|l| {
            let entries = l["entries"].as_u64().unwrap();
            (
                l["resolution"].as_u64().unwrap(),
                entries,
                l["hashed"].as_bool().unwrap(),
            )
        })
        .collect();
    assert_eq!(levels, vec![(2, 27, false), (4, 32, true)]);
    // (26·8 + 8) + (8 + 1) = 225 floats.
    assert_eq!(roofline["weight_bytes"], 225 * 4);
    assert_eq!(roofline["working_set_bytes"], 225 * 4 + 59 * 8);
    assert_eq!(roofline["weights_fit_in"], "L1");
    assert_eq!(table["fits_in"], "L1");
    assert!(!roofline["caches"]["levels"].as_array().unwrap().is_empty());
}
