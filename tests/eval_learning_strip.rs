//! The learning-process strip through the trainer's epoch hook: a short run on the
//! analytic sphere draws every epoch (truth row + one row per epoch), and the hook
//! leaves the run's result unchanged (the same weights with and without it).

use rayvis::eval::fixtures::analytic_sphere_scene;
use rayvis::eval::learning::LearningStrip;
use rayvis::nn::preset::{Preset, PresetName};
use rayvis::train::{train, TrainOptions};
use std::sync::Arc;

fn options() -> TrainOptions {
    TrainOptions {
        preset: Preset {
            epochs: 2,
            train_samples: 6000,
            val_samples: 3000,
            batch: 128,
            ..Preset::builtin(PresetName::Thesis)
        },
        threads: 1,
        backend: rayvis::accel::Backend::Brute,
        ..TrainOptions::default()
    }
}

#[test]
fn a_short_run_draws_every_epoch_and_the_hook_changes_nothing() {
    let scene = analytic_sphere_scene(32, 24);
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("plain");
    train(&scene, &options(), &plain).unwrap();

    let hooked = dir.path().join("hooked");
    let truth =
        rayvis::accel::build_backend(rayvis::accel::Backend::Brute, &scene.geometry).unwrap();
    let strip = Arc::new(LearningStrip::new(&scene, truth, 2, &hooked));
    let with_hook = TrainOptions {
        epoch_hook: strip.hook(),
        ..options()
    };
    train(&scene, &with_hook, &hooked).unwrap();

    let png = image::open(hooked.join("learning_process.png")).unwrap();
    // Rows: the traced masks, epoch 1, epoch 2; five lights of 128 pixels.
    assert_eq!((png.width(), png.height()), (5 * 128 + 16, 3 * 128 + 8));
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(hooked.join("learning_process.json")).unwrap(),
    )
    .unwrap();
    let frames = json["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 2);
    for frame in frames {
        let ious = frame["iou"].as_array().unwrap();
        assert_eq!(ious.len(), 5);
        assert!(ious
            .iter()
            .all(|v| (0.0..=1.0).contains(&v.as_f64().unwrap())));
    }
    assert!(!plain.join("learning_process.png").exists());
    // The same weights and statistics (the header's key order is not fixed).
    let weights = |dir: &std::path::Path| {
        let read = rayvis::nn::file::read(&dir.join("best.safetensors")).unwrap();
        (read.network.parameters, read.network.statistics)
    };
    assert!(
        weights(&plain) == weights(&hooked),
        "the hook must not change the run"
    );
}
