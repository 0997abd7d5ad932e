//! The training loop end to end on a unit sphere (brute-force labels): outputs,
//! determinism across thread counts, exact resume, divergence handling, bad input.

use glam::Vec3;
use rayvis::accel::brute::BruteForce;
use rayvis::nn::file;
use rayvis::nn::preset::{Preset, PresetName};
use rayvis::scene::{DirectionSampler, Geometry, RadialLaw, SamplingParams, Sphere};
use rayvis::train::data::Generator;
use rayvis::train::{checkpoint, train_from, DataSource, Provenance, TrainOptions};
use rayvis::Error;
use std::path::Path;
use std::sync::Arc;

fn sphere_source(seed: u64) -> DataSource {
    let geometry = Geometry {
        spheres: vec![Sphere {
            center: Vec3::ZERO,
            radius: 1.0 / 1.15,
        }],
        ..Geometry::default()
    };
    DataSource::Generated(Generator {
        sampling: SamplingParams {
            alpha: 0.15,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        },
        visibility: Arc::new(BruteForce::new(&geometry)),
        seed,
    })
}

fn provenance() -> Provenance {
    Provenance {
        scene_hash: "sphere-test".into(),
        scene_name: "sphere".into(),
        normalisation: None,
        sampling: None,
    }
}

fn small_options() -> TrainOptions {
    TrainOptions {
        preset: Preset {
            epochs: 2,
            train_samples: 6000,
            val_samples: 3000,
            batch: 128,
            ..Preset::builtin(PresetName::Thesis)
        },
        threads: 1,
        ..TrainOptions::default()
    }
}

/// `options` with its preset record changed by `change`.
fn with_preset(mut options: TrainOptions, change: impl FnOnce(&mut Preset)) -> TrainOptions {
    change(&mut options.preset);
    options
}

fn weights(path: &Path) -> (Vec<f32>, Vec<f32>) {
    let read = file::read(path).unwrap();
    (read.network.parameters, read.network.statistics)
}

#[test]
fn a_short_run_learns_the_sphere_and_writes_every_output() {
    let directory = tempfile::tempdir().unwrap();
    let options = TrainOptions {
        seed: 11,
        ..with_preset(small_options(), |p| {
            p.epochs = 3;
            p.train_samples = 20_000;
        })
    };
    let summary = train_from(&sphere_source(1), &provenance(), &options, directory.path()).unwrap();
    assert_eq!(summary.history.len(), 3);
    let best = &summary.history[summary.best_epoch as usize - 1];
    // 470 steps only begin to learn the cone boundary (the thesis needed 30 epochs of
    // 8·10⁶): require the validation loss to fall, and below the entropy of the class
    // prior (what a constant predictor achieves).
    let q = best.val_occluded_fraction;
    let prior_entropy = -(q * q.ln() + (1.0 - q) * (1.0 - q).ln());
    let last = summary.history.last().unwrap();
    assert!(
        last.val_loss < summary.history[0].val_loss,
        "{:?}",
        summary.history
    );
    assert!(
        last.val_loss < prior_entropy,
        "val loss {} vs prior entropy {prior_entropy}",
        last.val_loss
    );
    assert!(best.val_occluded_fraction > 0.05 && best.val_occluded_fraction < 0.95);
    for name in [
        "best.safetensors",
        "metrics.jsonl",
        "training_curves.png",
        "confusion_matrix.png",
        "confusion_matrix.json",
    ] {
        assert!(directory.path().join(name).is_file(), "{name} missing");
    }
    for epoch in 1..=3 {
        assert!(checkpoint::path(directory.path(), epoch).is_file());
    }
    let lines = std::fs::read_to_string(directory.path().join("metrics.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 3);
    let json = summary.to_json();
    assert_eq!(json["epochs"], 3);
    assert_eq!(json["val_accuracy"].as_array().unwrap().len(), 3);
    let model = rayvis::nn::model::Model::load(&summary.best_model).unwrap();
    assert_eq!(model.metadata().scene_hash, "sphere-test");
    assert_eq!(model.metadata().epoch, summary.best_epoch);
    // The run's seed is in the file, so that runs of one configuration can be
    // told apart (`rayvis frontier --seeds`).
    assert_eq!(model.metadata().training_seed, Some(11));
}

#[test]
fn same_seed_gives_the_same_weights_on_one_and_two_threads() {
    let one = tempfile::tempdir().unwrap();
    let two = tempfile::tempdir().unwrap();
    // Batch 512 also exercises the multi-threaded GEMM path.
    let options = with_preset(small_options(), |p| p.batch = 512);
    train_from(&sphere_source(2), &provenance(), &options, one.path()).unwrap();
    train_from(
        &sphere_source(2),
        &provenance(),
        &TrainOptions {
            threads: 2,
            ..options
        },
        two.path(),
    )
    .unwrap();
    assert_eq!(
        weights(&checkpoint::path(one.path(), 2)),
        weights(&checkpoint::path(two.path(), 2))
    );
}

#[test]
fn resuming_gives_the_same_result_as_an_uninterrupted_run() {
    for fixed_set in [false, true] {
        let straight = tempfile::tempdir().unwrap();
        let interrupted = tempfile::tempdir().unwrap();
        let options = TrainOptions {
            fixed_set,
            ..small_options()
        };
        train_from(&sphere_source(3), &provenance(), &options, straight.path()).unwrap();
        train_from(
            &sphere_source(3),
            &provenance(),
            &with_preset(options.clone(), |p| p.epochs = 1),
            interrupted.path(),
        )
        .unwrap();
        let resumed = TrainOptions {
            resume: Some(interrupted.path().to_path_buf()),
            ..options
        };
        let summary = train_from(
            &sphere_source(3),
            &provenance(),
            &resumed,
            interrupted.path(),
        )
        .unwrap();
        assert_eq!(summary.history.len(), 2);
        let a = checkpoint::load(&checkpoint::path(straight.path(), 2)).unwrap();
        let b = checkpoint::load(&checkpoint::path(interrupted.path(), 2)).unwrap();
        assert_eq!(a.network, b.network, "fixed_set {fixed_set}");
        assert_eq!(a.adam, b.adam);
        assert_eq!(a.record.best_epoch, b.record.best_epoch);
    }
}

#[test]
fn a_non_finite_loss_stops_with_epoch_and_step_and_keeps_the_last_good_checkpoint() {
    let directory = tempfile::tempdir().unwrap();
    // 6000 rows / 128 = 47 steps per epoch: step 50 is in epoch 2.
    let options = TrainOptions {
        inject_nan_at_step: Some(50),
        ..small_options()
    };
    let error =
        train_from(&sphere_source(4), &provenance(), &options, directory.path()).unwrap_err();
    let message = error.to_string();
    assert!(matches!(error, Error::Runtime(_)));
    assert!(
        message.contains("epoch 2") && message.contains("step 3") && message.contains("epoch-001"),
        "{message}"
    );
    assert!(checkpoint::load(&checkpoint::path(directory.path(), 1)).is_ok());
    assert!(!checkpoint::path(directory.path(), 2).exists());
}

#[test]
fn bad_options_are_input_errors() {
    let directory = tempfile::tempdir().unwrap();
    let cases = [
        with_preset(small_options(), |p| p.batch = 0),
        with_preset(small_options(), |p| p.batch = 1),
        with_preset(small_options(), |p| p.adam.learning_rate = 0.0),
        with_preset(small_options(), |p| p.adam.learning_rate = f32::NAN),
        with_preset(small_options(), |p| p.adam.learning_rate = -1.0),
        with_preset(small_options(), |p| p.val_samples = u64::MAX / 64),
        TrainOptions {
            resume: Some(directory.path().join("never-trained")),
            ..small_options()
        },
    ];
    for options in cases {
        let result = train_from(&sphere_source(5), &provenance(), &options, directory.path());
        assert!(
            matches!(result, Err(Error::Input(_))),
            "{options:?} gave {result:?}"
        );
    }
}

#[test]
fn resuming_with_different_options_is_refused() {
    let directory = tempfile::tempdir().unwrap();
    let options = with_preset(small_options(), |p| p.epochs = 1);
    train_from(&sphere_source(6), &provenance(), &options, directory.path()).unwrap();
    let changed = TrainOptions {
        resume: Some(directory.path().to_path_buf()),
        ..with_preset(small_options(), |p| {
            p.batch = 64;
            p.epochs = 2;
        })
    };
    match train_from(&sphere_source(6), &provenance(), &changed, directory.path()) {
        Err(Error::Input(message)) => assert!(message.contains("batch"), "{message}"),
        other => panic!("expected an input error, got {other:?}"),
    }
}
