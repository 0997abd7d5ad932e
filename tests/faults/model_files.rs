//! Hostile model files (issue 23): metadata that asks for more memory than the
//! file holds, reached through every command that loads a model.

use super::bounded::{assert_input_error, rayvis_bounded};
use super::repository;
use rayvis::nn::encoding::{Encoding, EncodingSpec, GridSpec};
use rayvis::nn::file::{self, ModelMetadata};
use rayvis::nn::network::Network;
use rayvis::nn::spec::Architecture;
use std::path::Path;

/// A small valid model with a grid encoding of 4 levels × 16 features at one
/// point (a 70-wide input) and a table of 2⁴ entries a level.
pub fn small_grid_model() -> Vec<u8> {
    let encoding = EncodingSpec {
        base: Encoding::Raw,
        fourier_octaves: 0,
        grid: Some(GridSpec {
            levels: 4,
            features: 16,
            base_resolution: 1,
            growth: 1.0,
            log2_table: 4,
            points: 1,
        }),
        sphere_radius: 1.0,
    };
    let architecture = Architecture {
        input: encoding.input_size(),
        hidden: vec![4],
        batch_norm: false,
    };
    let network = Network::new(architecture, encoding, 0).unwrap();
    let directory = tempfile::tempdir().unwrap();
    let path = directory.path().join("grid.safetensors");
    file::write(
        &path,
        &network,
        &ModelMetadata::untrained(&network),
        &[],
        &[],
    )
    .unwrap();
    std::fs::read(path).unwrap()
}

/// `bytes` (a safetensors file) with its JSON header changed by `change` and the
/// header's length prefix fixed, so that only what `change` did is wrong.
pub fn with_header(bytes: &[u8], change: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let length = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + length]).unwrap();
    change(&mut header);
    let mut text = serde_json::to_vec(&header).unwrap();
    text.resize(text.len().next_multiple_of(8), b' ');
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + length..]);
    out
}

/// The bomb: [`small_grid_model`] whose metadata says 2²⁶ entries a level
/// at base resolution 4096 (every level hashed): 4 × 16 × 2²⁶ floats, 16 GiB,
/// in a file of a few kilobytes.
pub fn grid_bomb() -> Vec<u8> {
    with_header(&small_grid_model(), |header| {
        let metadata = &mut header["__metadata__"];
        let mut encoding: serde_json::Value =
            serde_json::from_str(metadata["encoding"].as_str().unwrap()).unwrap();
        encoding["grid"]["log2_table"] = 26.into();
        encoding["grid"]["base_resolution"] = 4096.into();
        metadata["encoding"] = encoding.to_string().into();
    })
}

/// Issue 23, bug 1: the 16 GiB grid bomb through `eval`, `render --model` and
/// `train --resume` (a checkpoint that is the bomb): an input error naming the
/// file and the parameter count (exit 2) before anything that size is allocated,
/// where the address-space limit used to abort the process (exit 134).
#[test]
fn a_grid_model_that_asks_for_16_gib_is_refused_before_allocating() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let bomb = grid_bomb();
    assert!(bomb.len() < 8192, "{} bytes", bomb.len());
    std::fs::write(root.join("bomb.safetensors"), &bomb).unwrap();
    std::fs::create_dir_all(root.join("run/checkpoints")).unwrap();
    std::fs::write(root.join("run/checkpoints/epoch-001.safetensors"), &bomb).unwrap();
    let bunny = repository().join("scenes/bunny.toml");
    let sphere = repository().join("scenes/sphere.toml");
    let (bunny, sphere) = (bunny.to_str().unwrap(), sphere.to_str().unwrap());
    let commands: [(&str, Vec<&str>); 3] = [
        (
            "eval",
            vec!["eval", bunny, "--model", "bomb.safetensors", "-o", "ev"],
        ),
        (
            "render --model",
            vec![
                "render",
                bunny,
                "-o",
                "out.exr",
                "--visibility",
                "neural",
                "--model",
                "bomb.safetensors",
            ],
        ),
        (
            "train --resume",
            vec!["train", sphere, "--resume", "run", "--threads", "1"],
        ),
    ];
    for (what, arguments) in commands {
        let ended = rayvis_bounded(root, &arguments, 120);
        assert_input_error(&ended, &["safetensors", "parameters"], what);
    }
    // The loader itself, in this process (safe once it refuses).
    let error = file::parse(Path::new("bomb.safetensors"), &bomb).unwrap_err();
    assert!(error.to_string().contains("4294967296"), "{error}");
    assert!(rayvis::train::checkpoint::parse(Path::new("bomb.safetensors"), &bomb).is_err());
}

/// A batch-norm network of one hidden layer of 4, seeded.
fn batch_norm_network() -> Network {
    let architecture = Architecture {
        input: 6,
        hidden: vec![4],
        batch_norm: true,
    };
    Network::new(architecture, Encoding::Raw, 3).unwrap()
}

/// Running statistics that no training can produce (a NaN or infinite mean, a
/// negative or NaN variance) are refused when the file is read, naming the
/// tensor; a zero variance (a constant feature) still loads.
#[test]
fn batch_norm_statistics_that_are_nan_or_negative_are_refused() {
    let directory = tempfile::tempdir().unwrap();
    let path = directory.path().join("model.safetensors");
    let clean = batch_norm_network();
    let layer = clean.layout.layers[0].clone();
    let mean = layer.running_mean.clone().unwrap();
    let variance = layer.running_variance.clone().unwrap();
    let cases = [
        ("running_mean", mean.start, f32::NAN, false),
        ("running_mean", mean.start + 1, f32::INFINITY, false),
        ("running_var", variance.start, -1.0, false),
        ("running_var", variance.start + 2, f32::NAN, false),
        ("running_var", variance.start + 3, 0.0, true),
    ];
    for (tensor, index, value, loads) in cases {
        let mut network = clean.clone();
        network.statistics[index] = value;
        let metadata = ModelMetadata::untrained(&network);
        std::fs::remove_file(&path).ok();
        file::write(&path, &network, &metadata, &[], &[]).unwrap();
        match file::read(&path) {
            Ok(_) => assert!(loads, "{tensor} = {value} was accepted"),
            Err(error) => {
                assert!(!loads, "{tensor} = {value}: {error}");
                let message = error.to_string();
                assert!(
                    matches!(error, rayvis::Error::Input(_))
                        && message.contains(&format!("layers.0.bn.{tensor}")),
                    "{message}"
                );
            }
        }
    }
}

/// A checkpoint damaged after it was written (one bit of a tensor, one digit
/// of its record) is refused by its checksum, naming the file, instead of
/// resuming from weights nobody trained.
#[test]
fn a_damaged_checkpoint_is_refused_by_its_checksum() {
    use rayvis::nn::adam::{Adam, AdamConfig};
    use rayvis::train::checkpoint::{self, CheckpointRecord};
    let directory = tempfile::tempdir().unwrap();
    let path = directory.path().join("epoch-001.safetensors");
    let network = batch_norm_network();
    let adam = Adam::new(AdamConfig::default(), network.layout.parameters);
    let record = CheckpointRecord {
        epoch: 1,
        step: 12345,
        adam: AdamConfig::default(),
        best_epoch: 1,
        history: Vec::new(),
        fingerprint: serde_json::json!({"seed": 0}),
    };
    let metadata = ModelMetadata::untrained(&network);
    checkpoint::save(&path, &network, &adam, &record, &metadata).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(checkpoint::parse(&path, &bytes).is_ok());
    // One bit of the last tensor's data (the end of the file).
    let mut flipped = bytes.clone();
    let last = flipped.len() - 3;
    flipped[last] ^= 0x10;
    // One digit of the step count in the record (same length, still JSON).
    let at = bytes
        .windows(5)
        .position(|window| window == b"12345")
        .unwrap();
    let mut digit = bytes.clone();
    digit[at] = b'9';
    for (what, damaged) in [("a flipped bit", flipped), ("a changed digit", digit)] {
        let error = checkpoint::parse(&path, &damaged).unwrap_err();
        let message = error.to_string();
        assert!(
            message.contains("epoch-001.safetensors") && message.contains("checksum"),
            "{what}: {message}"
        );
    }
}

/// `--model` paths that are not regular files or are larger than the cap: an
/// input error in time (a FIFO used to be opened and waited on for good).
#[test]
fn model_paths_must_be_bounded_regular_files() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    super::inputs::make_fifo(&root.join("model.fifo"));
    // A sparse file just over the cap (no disk blocks behind it).
    let huge = std::fs::File::create(root.join("huge.safetensors")).unwrap();
    huge.set_len(rayvis::support::input::MODEL_FILE_LIMIT + 1)
        .unwrap();
    let scene = repository().join("scenes/sphere.toml");
    let scene = scene.to_str().unwrap();
    for (model, words) in [
        ("model.fifo", &["model.fifo", "regular file"][..]),
        ("huge.safetensors", &["huge.safetensors", "GiB"][..]),
    ] {
        let arguments = ["eval", scene, "--model", model, "-o", "ev", "--quick"];
        let ended = rayvis_bounded(root, &arguments, 30);
        assert_input_error(&ended, words, model);
    }
    let error = rayvis::nn::model::Model::load(&root.join("huge.safetensors")).unwrap_err();
    assert!(error.to_string().contains("GiB"), "{error}");
}
