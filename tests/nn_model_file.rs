//! The model file: round trip with bit-identical predictions, clear errors on files
//! that are not models or whose input size does not match their encoding.

use rayvis::nn::encoding::Encoding;
use rayvis::nn::file::{self, ModelMetadata};
use rayvis::nn::model::Model;
use rayvis::nn::network::Network;
use rayvis::nn::spec::Architecture;
use rayvis::nn::train_step::Workspace;
use rayvis::Error;

fn metadata(network: &Network) -> ModelMetadata {
    ModelMetadata {
        scene_hash: "0123abcd".into(),
        scene_name: "unit-test".into(),
        epoch: 3,
        validation_accuracy: Some(0.5),
        ..ModelMetadata::untrained(network)
    }
}

fn trained_network() -> Network {
    let mut network = Network::new(Architecture::thesis(6), Encoding::Raw, 4).unwrap();
    let mut workspace = Workspace::default();
    let mut gradients = vec![0.0; network.layout.parameters];
    let x: Vec<f32> = (0..64 * 6)
        .map(|i| ((i * 37 % 101) as f32) / 25.0 - 2.0)
        .collect();
    let y: Vec<u8> = (0..64).map(|i| (i % 3 == 0) as u8).collect();
    let mut adam = rayvis::nn::adam::Adam::new(Default::default(), network.layout.parameters);
    for _ in 0..5 {
        network.train_step(&mut workspace, &x, &y, &mut gradients, true, 1);
        adam.update(&mut network.parameters, &gradients);
    }
    network
}

#[test]
fn saved_model_loads_back_with_bit_identical_predictions() {
    let directory = tempfile::tempdir().unwrap();
    let path = directory.path().join("model.safetensors");
    let network = trained_network();
    file::write(&path, &network, &metadata(&network), &[], &[]).unwrap();
    let loaded = Model::load(&path).unwrap();
    let in_memory = Model::from_network(&network, metadata(&network));
    assert_eq!(loaded.input_size(), 6);
    assert_eq!(loaded.encoding(), Encoding::Raw.into());
    assert_eq!(loaded.metadata().scene_hash, "0123abcd");
    assert_eq!(loaded.metadata().architecture.hidden, vec![128, 128]);
    let x: Vec<f32> = (0..1000 * 6)
        .map(|i| ((i * 13 % 97) as f32) / 10.0 - 4.8)
        .collect();
    let (mut a, mut b) = (vec![0.0f32; 1000], vec![0.0f32; 1000]);
    loaded.logits_batch(&x, &mut a);
    in_memory.logits_batch(&x, &mut b);
    assert_eq!(
        a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    // The unfolded parameters survive exactly too.
    let read = file::read(&path).unwrap();
    assert_eq!(read.network, network);
}

#[test]
fn a_file_that_is_not_a_model_is_an_input_error_naming_it() {
    let directory = tempfile::tempdir().unwrap();
    let path = directory.path().join("notes.safetensors");
    std::fs::write(&path, b"this is not a model").unwrap();
    match Model::load(&path) {
        Err(Error::Input(message)) => {
            assert!(
                message.contains("notes.safetensors") && message.contains("not a rayvis model"),
                "{message}"
            );
        }
        other => panic!("expected an input error, got {other:?}"),
    }
    let missing = directory.path().join("absent.safetensors");
    assert!(matches!(Model::load(&missing), Err(Error::Input(_))));
}

#[test]
fn a_model_whose_input_size_does_not_match_its_encoding_is_refused() {
    let directory = tempfile::tempdir().unwrap();
    let path = directory.path().join("mismatch.safetensors");
    let network = trained_network();
    let mut wrong = metadata(&network);
    wrong.encoding = Encoding::Spherical.into(); // 5 inputs, but the weights take 6
    file::write(&path, &network, &wrong, &[], &[]).unwrap();
    match Model::load(&path) {
        Err(Error::Input(message)) => assert!(message.contains("wrong input size"), "{message}"),
        other => panic!("expected an input error, got {other:?}"),
    }
    let good = Model::from_network(&network, metadata(&network));
    assert!(good.expect_input_size(6).is_ok());
    assert!(matches!(good.expect_input_size(5), Err(Error::Input(_))));
}

/// The logits a fixture file gave on its rows when it was written.
fn fixture_logits(name: &str) -> (Vec<f32>, Vec<f32>) {
    let path = format!(
        "{}/tests/fixtures/{name}.logits.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let number = |v: &serde_json::Value| v.as_f64().unwrap() as f32;
    let rows = json["rows"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|row| row.as_array().unwrap().iter().map(number))
        .collect();
    let logits = json["logits"]
        .as_array()
        .unwrap()
        .iter()
        .map(number)
        .collect();
    (rows, logits)
}

#[test]
fn version_1_model_files_still_load_and_evaluate_the_same() {
    for (name, hidden, batch_norm, encoding) in [
        ("model_v1_raw_batch_norm", vec![16, 8], true, Encoding::Raw),
        ("model_v1_spherical", vec![12], false, Encoding::Spherical),
    ] {
        let path = format!(
            "{}/tests/fixtures/{name}.safetensors",
            env!("CARGO_MANIFEST_DIR")
        );
        let model = Model::load(std::path::Path::new(&path)).unwrap();
        let metadata = model.metadata();
        assert_eq!(metadata.architecture.hidden, hidden, "{name}");
        assert_eq!(metadata.architecture.batch_norm, batch_norm, "{name}");
        assert_eq!(model.encoding(), encoding.into(), "{name}");
        assert_eq!(
            (metadata.epoch, metadata.scene_name.as_str()),
            (3, "fixture")
        );
        assert_eq!(metadata.validation_accuracy, Some(0.75));
        let (rows, expected) = fixture_logits(name);
        let mut logits = vec![0.0f32; expected.len()];
        model.logits_batch(&rows, &mut logits);
        for (index, (got, want)) in logits.iter().zip(&expected).enumerate() {
            assert!(
                (got - want).abs() <= 1e-5 * (1.0 + want.abs()),
                "{name} row {index}: {got} now, {want} when written"
            );
        }
    }
}
