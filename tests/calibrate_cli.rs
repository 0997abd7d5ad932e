//! `rayvis calibrate MODEL --scene SCENE`: the thresholds go into the model
//! file and nothing else of it changes; the same calibration again leaves the
//! file as it is; one made otherwise is kept unless `--force`; bad input exits 2.

use rayvis::nn::file::{read, write, ModelMetadata};
use rayvis::nn::network::Network;
use rayvis::nn::preset::{Preset, PresetName};
use rayvis::scene::{Scene, SceneOverrides};
use std::path::Path;
use std::process::{Command, Output};

const SCENE: &str = "scenes/sphere.toml";

fn calibrate(model: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rayvis"))
        .args(["calibrate", model.to_str().unwrap(), "--scene", SCENE])
        .args([
            "--rays",
            "50000",
            "--held-out-rays",
            "20000",
            "--threads",
            "2",
        ])
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn the_calibration_is_stored_beside_unchanged_weights_and_not_replaced_silently() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.safetensors");
    let scene = Scene::load(Path::new(SCENE), &SceneOverrides::default()).unwrap();
    let mut preset = Preset::builtin(PresetName::Fast);
    preset.encoding.sphere_radius = scene.sampling.r_min;
    let network = Network::new(preset.architecture(), preset.encoding, 9).unwrap();
    write(
        &model,
        &network,
        &ModelMetadata::untrained_for_scene(&network, &scene),
        &[],
        &[],
    )
    .unwrap();
    let before = read(&model).unwrap();
    assert!(before.metadata.exact_calibration.is_none());

    let output = calibrate(&model, &[]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let after = read(&model).unwrap();
    let calibration = after.metadata.exact_calibration.clone().expect("stored");
    assert_eq!(calibration.calibration_rays, 50_000);
    assert_eq!(calibration.scene_hash, scene.content_hash);
    // The same weights, statistics and other metadata.
    assert_eq!(after.network.parameters, before.network.parameters);
    assert_eq!(after.network.statistics, before.network.statistics);
    let mut without = after.metadata.clone();
    without.exact_calibration = None;
    assert_eq!(without, before.metadata);

    // The same calibration again: the file is left byte for byte.
    let bytes = std::fs::read(&model).unwrap();
    assert!(calibrate(&model, &[]).status.success());
    assert_eq!(std::fs::read(&model).unwrap(), bytes);
    // Another seed: refused without --force, the file kept; replaced with it.
    let refused = calibrate(&model, &["--seed", "7"]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--force"));
    assert_eq!(std::fs::read(&model).unwrap(), bytes);
    assert!(calibrate(&model, &["--seed", "7", "--force"])
        .status
        .success());
    assert_eq!(
        read(&model)
            .unwrap()
            .metadata
            .exact_calibration
            .unwrap()
            .seed,
        7
    );
}

#[test]
fn bad_input_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let missing = calibrate(&dir.path().join("none.safetensors"), &[]);
    assert_eq!(missing.status.code(), Some(2));
    let not_a_model = dir.path().join("x.safetensors");
    std::fs::write(&not_a_model, b"not a model").unwrap();
    assert_eq!(calibrate(&not_a_model, &[]).status.code(), Some(2));
    assert_eq!(std::fs::read(&not_a_model).unwrap(), b"not a model");
}
