//! `rayvis frontier` end to end on tiny settings: two (untrained) models of the
//! analytic sphere, one recording its preset and training figures and one that
//! predates them, given as a file and as a run folder. The CSV, JSON, plot and
//! page are written with a network point and hybrid points per model and Embree
//! and BVH points; absent training figures stay empty. Bad input exits 2 naming
//! the model, before any output. With `--seeds`, a configuration's models are
//! grouped by their recorded seeds and every point spread over them.

use rayvis::nn::encoding::Encoding;
use rayvis::nn::file::{write, ModelMetadata};
use rayvis::nn::network::Network;
use rayvis::nn::preset::{Preset, PresetName};
use rayvis::nn::spec::Architecture;
use rayvis::scene::{Scene, SceneOverrides};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scene_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

fn write_model(path: &Path, scene: &str, seed: u64, extra: &[(&str, &str)]) {
    let scene = Scene::load(&scene_path(scene), &SceneOverrides::default()).unwrap();
    let network = Network::new(Architecture::thesis(6), Encoding::Raw, seed).unwrap();
    let metadata = ModelMetadata::untrained_for_scene(&network, &scene);
    let extra: Vec<(String, String)> = extra
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    write(path, &network, &metadata, &extra, &[]).unwrap();
}

fn frontier(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .arg("frontier")
        .args(args)
        .output()
        .unwrap()
}

fn frontier_owned(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .arg("frontier")
        .args(args)
        .output()
        .unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn tiny_frontier_writes_csv_json_plot_and_page_with_every_kind_of_point() {
    let dir = tempfile::tempdir().unwrap();
    let with_record = dir.path().join("fast.safetensors");
    write_model(
        &with_record,
        "sphere.toml",
        3,
        &[
            ("preset", "fast"),
            ("training_samples", "123456"),
            ("training_epochs", "2"),
            ("training_seconds", "12.5"),
        ],
    );
    let run = dir.path().join("old-run");
    std::fs::create_dir_all(&run).unwrap();
    write_model(&run.join("best.safetensors"), "sphere.toml", 4, &[]);
    let out = dir.path().join("frontier");
    let scene = scene_path("sphere.toml");
    let o = frontier(&[
        "--scene",
        scene.to_str().unwrap(),
        "--model",
        with_record.to_str().unwrap(),
        "--model",
        run.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quick",
        "--confidence",
        "0.1,0.4",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));

    // The CSV: header, then per model a network row, one hybrid row per τ and
    // the exact row, then Embree and the BVH of that model's run.
    let csv = std::fs::read_to_string(out.join("frontier.csv")).unwrap();
    let lines: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    let column = |name: &str| lines[0].iter().position(|h| *h == name).unwrap();
    let (label, kind) = (column("label"), column("kind"));
    let kinds: Vec<(&str, &str)> = lines[1..].iter().map(|r| (r[label], r[kind])).collect();
    assert_eq!(
        kinds,
        vec![
            ("fast", "network"),
            ("fast", "hybrid"),
            ("fast", "hybrid"),
            ("fast", "exact"),
            ("embree", "embree"),
            ("bvh", "bvh"),
            ("old-run", "network"),
            ("old-run", "hybrid"),
            ("old-run", "hybrid"),
            ("old-run", "exact"),
            ("embree", "embree"),
            ("bvh", "bvh"),
        ]
    );
    let first = &lines[1];
    assert_eq!(first[column("preset")], "fast");
    assert_eq!(first[column("training_samples")], "123456");
    assert_eq!(first[column("training_seconds")], "12.5");
    let old = &lines[7];
    assert_eq!(old[column("preset")], "");
    assert_eq!(old[column("training_samples")], "");
    for row in &lines[1..] {
        // Every point is priced on the renderer's own segments.
        let ns: f64 = row[column("ns_per_segment")].parse().unwrap();
        assert!(ns > 0.0, "{row:?}");
        let iou: f64 = row[column("min_iou")].parse().unwrap();
        assert!((0.0..=1.0).contains(&iou), "{row:?}");
    }
    assert_eq!(lines[5][column("min_iou")], "1", "Embree is the truth");
    // Issue 22: the lowest single light and the random lights beside the
    // per-distance mean; the hybrid's band accuracy is measured too.
    for line in [1, 2, 4, 6] {
        let lowest: f64 = lines[line][column("min_iou_over_lights")].parse().unwrap();
        assert!((0.0..=1.0).contains(&lowest), "{:?}", lines[line]);
    }
    let random: f64 = lines[1][column("random_min_iou")].parse().unwrap();
    assert!((0.0..=1.0).contains(&random));
    let band: f64 = lines[2][column("band_accuracy_0.01")].parse().unwrap();
    assert!((0.0..=1.0).contains(&band));
    // The exact mode answers as the truth does wherever it renders: its
    // differing pixels are counted, and the network row reports its own
    // query cost beside the per-segment one.
    assert!(lines[4][column("differing_pixels")].parse::<u64>().is_ok());
    let network_query: f64 = lines[1][column("ns_per_network_query")].parse().unwrap();
    assert!(network_query > 0.0);

    // The JSON holds the same rows; the plot and the page exist.
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("frontier.json")).unwrap()).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), lines.len() - 1);
    assert!(rows[7]["preset"].is_null());
    assert_eq!(rows[0]["training_epochs"], serde_json::Value::Null);
    let plot = image::open(out.join("frontier_sphere.png")).unwrap();
    assert_eq!((plot.width(), plot.height()), (720, 440));
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(page.contains("frontier_sphere.png") && page.contains("—"));
    assert!(out.join("sphere/fast/index.html").is_file());
    // Each model's worst light, linked from the frontier page into its report folder.
    assert!(page.contains("sphere/fast/worst_light.png"));
    assert!(out.join("sphere/fast/worst_light.png").is_file());
    assert!(out.join("sphere/old-run/summary.json").is_file());
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(last["plots"][0], "frontier_sphere.png");
}

#[test]
fn a_model_for_no_given_scene_or_a_missing_one_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let cube_model = dir.path().join("cube.safetensors");
    write_model(&cube_model, "cube.toml", 1, &[]);
    let out = dir.path().join("frontier");
    let scene = scene_path("sphere.toml");
    let o = frontier(&[
        "--scene",
        scene.to_str().unwrap(),
        "--model",
        cube_model.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quick",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("cube.safetensors"), "{}", stderr(&o));
    assert!(stderr(&o).contains("--scene"), "{}", stderr(&o));
    let missing = dir.path().join("nothing-here");
    let o = frontier(&[
        "--scene",
        scene.to_str().unwrap(),
        "--model",
        missing.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("nothing-here"), "{}", stderr(&o));
    let o = frontier(&[
        "--scene",
        scene.to_str().unwrap(),
        "--model",
        cube_model.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--confidence",
        "0.7",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!out.exists(), "no output from bad input");
}

/// A model of the sphere recording a preset, its record as run and a seed.
fn write_seeded_model(path: &Path, seed: Option<u64>) {
    let scene = Scene::load(&scene_path("sphere.toml"), &SceneOverrides::default()).unwrap();
    let network = Network::new(Architecture::thesis(6), Encoding::Raw, 7).unwrap();
    let mut metadata = ModelMetadata::untrained_for_scene(&network, &scene);
    metadata.preset = Some("fast".into());
    metadata.preset_settings = Some(Preset::builtin(PresetName::Fast));
    metadata.training_seed = seed;
    write(path, &network, &metadata, &[], &[]).unwrap();
}

#[test]
fn seeds_group_a_configuration_and_spread_every_point_or_exit_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let models: Vec<PathBuf> = [4, 9]
        .iter()
        .map(|&seed| {
            let path = dir.path().join(format!("fast-{seed}.safetensors"));
            write_seeded_model(&path, Some(seed));
            path
        })
        .collect();
    let scene = scene_path("sphere.toml");
    let out = dir.path().join("frontier");
    let args = |seeds: &str, out: &Path| -> Vec<String> {
        let mut args = vec!["--scene".to_string(), scene.display().to_string()];
        for m in &models {
            args.extend(["--model".to_string(), m.display().to_string()]);
        }
        args.extend(
            [
                "-o",
                out.to_str().unwrap(),
                "--quick",
                "--seeds",
                seeds,
                "--json",
            ]
            .map(String::from),
        );
        args
    };
    // Three seeds asked, two given: an input error naming the configuration and
    // its seeds, before any output.
    let o = frontier_owned(&(args("3", &out)));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("sphere / fast") && stderr(&o).contains("[4, 9]"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    let o = frontier_owned(&(args("2", &out)));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(out.join("sphere/fast-s4/index.html").is_file());
    assert!(out.join("sphere/fast-s9/index.html").is_file());
    let csv = std::fs::read_to_string(out.join("frontier_seeds.csv")).unwrap();
    let network = csv
        .lines()
        .find(|l| l.starts_with("sphere,fast,network,"))
        .unwrap_or_else(|| panic!("{csv}"));
    assert!(network.contains(",4 9,"), "{network}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    // The two models are the same network, so every accuracy's range is a point;
    // each seed's run times the segments again, so the timings have a range.
    let spread = last["spread"].as_array().unwrap();
    let point = spread.iter().find(|p| p["kind"] == "network").unwrap();
    let iou = &point["figures"]["min_iou_over_lights"];
    assert_eq!(iou["min"], iou["max"]);
    let ns = &point["figures"]["ns_per_segment"];
    assert!(ns["min"].as_f64().unwrap() <= ns["mean"].as_f64().unwrap());
    assert!(ns["mean"].as_f64().unwrap() <= ns["max"].as_f64().unwrap());
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(page.contains("Over training seeds"));
    // A model that records no seed cannot be grouped: exit 2 naming the file.
    write_seeded_model(&models[1], None);
    let elsewhere = dir.path().join("frontier-2");
    let o = frontier_owned(&(args("2", &elsewhere)));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("fast-9.safetensors") && stderr(&o).contains("seed"),
        "{}",
        stderr(&o)
    );
    assert!(!elsewhere.exists());
}
