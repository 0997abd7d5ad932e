//! The model file: safetensors (loadable by PyTorch's `safetensors.torch.load_file`).
//!
//! Tensors, all little-endian f32, PyTorch `nn.Sequential`-style names per dense layer `i`:
//! `layers.{i}.weight` `[out, in]`; `layers.{i}.bias` `[out]` (layers without batch
//! norm); `layers.{i}.bn.weight` (γ), `layers.{i}.bn.bias` (β), `layers.{i}.bn.running_mean`,
//! `layers.{i}.bn.running_var` `[out]`. Order inside a hidden layer: dense → batch norm
//! (ε = 1e-5) → ReLU; the output layer is dense → logit (apply a sigmoid for a
//! probability). Each encoding part with parameters names its own tensors
//! ([`crate::nn::encoding::EncodingPart::tensors`]): a grid's table is one tensor
//! per level, `encoding.grid.levels.{l}` `[entries, features]`
//! ([`crate::nn::encoding::grid`]).
//! A training checkpoint adds more tensors (e.g. Adam's moments), which [`read`]
//! returns as `extra_tensors`.
//!
//! Metadata (string → string): `format = "rayvis-visibility-mlp"`, `version = "2"`,
//! `architecture` (JSON of [`Architecture`]), `encoding` (JSON of
//! [`EncodingSpec`]), `scene_hash`, `scene_name`, `normalisation` and `sampling`
//! (JSON, may be `null`), `epoch`, `validation_accuracy`, `batch_norm_epsilon`,
//! `layer_order`, and the training record: `preset` (the preset's name, empty when
//! unknown), `preset_settings` (JSON of the [`Preset`] as run, flags applied, or
//! `null`), `training_samples` (rows seen), `training_epochs` and
//! `training_seconds` (JSON numbers, or `null`; the trainer writes `null` for the
//! seconds, which live in the run's `metrics.jsonl`), and `training_seed` (the
//! run's `--seed`, a JSON number; absent in files that predate it, and then
//! unknown). A checkpoint adds its own keys,
//! returned as `extra_metadata`.
//!
//! Checkpoints add `content_blake3` ([`CHECKSUM_KEY`]): a BLAKE3 over every other
//! metadata pair and every tensor, which [`parse`] verifies when present, so a
//! file damaged after it was written is refused rather than resumed from. On
//! reading, the metadata's size is checked before anything is allocated (every
//! parameter it declares, a grid's table included, must be in the file's
//! tensors), and batch norm's running statistics must be finite (variances
//! ≥ 0).
//!
//! Version 1 (before encodings were records) still loads: its `encoding` is a bare
//! base name (`raw`, `spherical`) and it has no training record. The header's keys are written
//! in sorted order, so the same model and metadata give the same bytes.

use super::calibration::ExactCalibration;
use super::encoding::{Encoder, Encoding, EncodingSpec};
use super::network::Network;
use super::preset::Preset;
use super::spec::{Architecture, ParameterLayout};
use crate::scene::{Normalisation, SamplingParams};
pub use crate::support::input::MODEL_FILE_LIMIT;
use crate::{Error, Result};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// The value of the `format` metadata key.
pub const FORMAT: &str = "rayvis-visibility-mlp";
/// The file version this code writes.
pub const VERSION: &str = "2";
/// The versions this code reads.
pub const READABLE_VERSIONS: [&str; 2] = ["1", "2"];

/// What a model file says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelMetadata {
    /// Network shape.
    pub architecture: Architecture,
    /// Input encoding.
    pub encoding: EncodingSpec,
    /// BLAKE3 content hash of the scene the model was trained on.
    pub scene_hash: String,
    /// Name of that scene.
    pub scene_name: String,
    /// How the scene's object was normalised (positions are in that frame).
    pub normalisation: Option<Normalisation>,
    /// Algorithm-1 parameters of the training data.
    pub sampling: Option<SamplingParams>,
    /// Epoch the weights are from (1-based; 0 = untrained).
    pub epoch: u64,
    /// Validation accuracy at that epoch, when measured.
    pub validation_accuracy: Option<f64>,
    /// Name of the training preset (`None`: unknown, as in version-1 files).
    pub preset: Option<String>,
    /// The preset's settings as the run used them (flags applied).
    pub preset_settings: Option<Preset>,
    /// Training rows seen up to `epoch`.
    pub training_samples: Option<u64>,
    /// Epochs trained (equals `epoch` for the run's own models).
    pub training_epochs: Option<u64>,
    /// Seconds of training (data generation and steps, validation excluded).
    pub training_seconds: Option<f64>,
    /// The training run's seed, when recorded.
    pub training_seed: Option<u64>,
    /// The exact mode's calibration, once made (`rayvis calibrate`).
    pub exact_calibration: Option<ExactCalibration>,
}

impl ModelMetadata {
    /// Metadata of an untrained `network` (epoch 0) with no scene or training
    /// record: its shape and encoding.
    pub fn untrained(network: &Network) -> ModelMetadata {
        ModelMetadata {
            architecture: network.architecture.clone(),
            encoding: network.encoding,
            scene_hash: String::new(),
            scene_name: String::new(),
            normalisation: None,
            sampling: None,
            epoch: 0,
            validation_accuracy: None,
            preset: None,
            preset_settings: None,
            training_samples: None,
            training_epochs: None,
            training_seconds: None,
            training_seed: None,
            exact_calibration: None,
        }
    }

    /// Metadata of an untrained `network` (epoch 0) for `scene`: its shape and
    /// encoding, the scene's hash, name, normalisation and sampling parameters.
    pub fn untrained_for_scene(network: &Network, scene: &crate::scene::Scene) -> ModelMetadata {
        ModelMetadata {
            scene_hash: scene.content_hash.clone(),
            scene_name: scene.name.clone(),
            normalisation: Some(scene.normalisation),
            sampling: Some(scene.sampling),
            ..ModelMetadata::untrained(network)
        }
    }
}

/// Everything [`read`] found in a file.
#[derive(Clone, Debug)]
pub struct NetworkFile {
    /// The network (parameters and running statistics).
    pub network: Network,
    /// Its metadata.
    pub metadata: ModelMetadata,
    /// Metadata keys beyond the model's own.
    pub extra_metadata: HashMap<String, String>,
    /// f32 tensors beyond the model's own, flattened.
    pub extra_tensors: HashMap<String, Vec<f32>>,
}

const MODEL_KEYS: [&str; 19] = [
    "format",
    "version",
    "architecture",
    "encoding",
    "scene_hash",
    "scene_name",
    "normalisation",
    "sampling",
    "epoch",
    "validation_accuracy",
    "batch_norm_epsilon",
    "layer_order",
    "preset",
    "preset_settings",
    "training_samples",
    "training_epochs",
    "training_seconds",
    "training_seed",
    "exact_calibration",
];

/// Every model tensor: (name, range in its buffer, is-statistic, shape).
fn model_tensors(
    layout: &ParameterLayout,
    encoder: &Encoder,
) -> Vec<(String, std::ops::Range<usize>, bool, Vec<usize>)> {
    let mut tensors = Vec::new();
    // Each encoding part's tensors (a grid's levels), after the dense layers in
    // the buffer.
    for placed in encoder.parts() {
        let start = layout.encoding.start + placed.parameters.start;
        for tensor in placed.part.tensors() {
            let range = start + tensor.range.start..start + tensor.range.end;
            tensors.push((tensor.name, range, false, tensor.shape));
        }
    }
    for (i, layer) in layout.layers.iter().enumerate() {
        tensors.push((
            format!("layers.{i}.weight"),
            layer.weight.clone(),
            false,
            vec![layer.outputs, layer.inputs],
        ));
        let vector = vec![layer.outputs];
        let named = [
            ("bias", &layer.bias, false),
            ("bn.weight", &layer.gamma, false),
            ("bn.bias", &layer.beta, false),
            ("bn.running_mean", &layer.running_mean, true),
            ("bn.running_var", &layer.running_variance, true),
        ];
        for (suffix, range, statistic) in named {
            if let Some(range) = range {
                tensors.push((
                    format!("layers.{i}.{suffix}"),
                    range.clone(),
                    statistic,
                    vector.clone(),
                ));
            }
        }
    }
    tensors
}

/// Write `network` with `metadata` (and a checkpoint's extras) to `path`, atomically.
pub fn write(
    path: &Path,
    network: &Network,
    metadata: &ModelMetadata,
    extra_metadata: &[(String, String)],
    extra_tensors: &[(&str, &[f32])],
) -> Result<()> {
    let bytes = serialise(
        path,
        network,
        metadata,
        extra_metadata,
        extra_tensors,
        false,
    )?;
    write_bytes(path, &bytes)
}

/// [`write`] with the content checksum ([`CHECKSUM_KEY`]) that [`parse`]
/// verifies: what checkpoints are written with.
pub fn write_with_checksum(
    path: &Path,
    network: &Network,
    metadata: &ModelMetadata,
    extra_metadata: &[(String, String)],
    extra_tensors: &[(&str, &[f32])],
) -> Result<()> {
    let bytes = serialise(path, network, metadata, extra_metadata, extra_tensors, true)?;
    write_bytes(path, &bytes)
}

/// Put `bytes` at `path` atomically.
fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::support::output::write_atomically(path, |file| {
        use std::io::Write;
        file.write_all(bytes)
            .map_err(|e| Error::runtime(format!("{}: cannot write: {e}", path.display())))
    })
}

/// The file's bytes: header (sorted keys) and tensors; with `checksum`, the
/// metadata also holds [`CHECKSUM_KEY`] over everything else.
fn serialise(
    path: &Path,
    network: &Network,
    metadata: &ModelMetadata,
    extra_metadata: &[(String, String)],
    extra_tensors: &[(&str, &[f32])],
    checksum: bool,
) -> Result<Vec<u8>> {
    let json = |value: &dyn erased::Json| value.to_json();
    let mut info: HashMap<String, String> = HashMap::new();
    info.insert("format".into(), FORMAT.into());
    info.insert("version".into(), VERSION.into());
    info.insert("architecture".into(), json(&metadata.architecture));
    info.insert("encoding".into(), json(&metadata.encoding));
    info.insert("scene_hash".into(), metadata.scene_hash.clone());
    info.insert("scene_name".into(), metadata.scene_name.clone());
    info.insert("normalisation".into(), json(&metadata.normalisation));
    info.insert("sampling".into(), json(&metadata.sampling));
    info.insert("epoch".into(), metadata.epoch.to_string());
    info.insert(
        "validation_accuracy".into(),
        json(&metadata.validation_accuracy),
    );
    info.insert(
        "batch_norm_epsilon".into(),
        super::batch_norm::EPSILON.to_string(),
    );
    info.insert(
        "layer_order".into(),
        "hidden: dense(no bias) -> batchnorm -> relu; output: dense -> logit".into(),
    );
    info.insert("preset".into(), metadata.preset.clone().unwrap_or_default());
    info.insert("preset_settings".into(), json(&metadata.preset_settings));
    info.insert("training_samples".into(), json(&metadata.training_samples));
    info.insert("training_epochs".into(), json(&metadata.training_epochs));
    info.insert("training_seconds".into(), json(&metadata.training_seconds));
    // Only when known, so that files of untrained networks keep their bytes.
    if let Some(seed) = metadata.training_seed {
        info.insert("training_seed".into(), seed.to_string());
    }
    // Only once calibrated, so that an uncalibrated model's bytes stay as they were.
    if let Some(calibration) = &metadata.exact_calibration {
        info.insert("exact_calibration".into(), json(calibration));
    }
    for (key, value) in extra_metadata {
        info.insert(key.clone(), value.clone());
    }
    let mut views: Vec<(String, TensorView<'_>)> = Vec::new();
    for (name, range, statistic, shape) in model_tensors(&network.layout, &network.encoder) {
        let buffer = if statistic {
            &network.statistics
        } else {
            &network.parameters
        };
        views.push((name, view(&buffer[range], shape)?));
    }
    for &(name, data) in extra_tensors {
        views.push((name.to_string(), view(data, vec![data.len()])?));
    }
    if checksum {
        let parts = views
            .iter()
            .map(|(name, view)| (name.as_str(), view.dtype(), view.shape(), view.data()));
        let sum = content_checksum(&info, parts);
        info.insert(CHECKSUM_KEY.into(), sum);
    }
    safetensors::tensor::serialize(views, &Some(info))
        .and_then(sorted_header)
        .map_err(|e| Error::runtime(format!("{}: cannot serialise: {e}", path.display())))
}

/// The metadata key of a file's content checksum (checkpoints carry one).
pub const CHECKSUM_KEY: &str = "content_blake3";

/// BLAKE3 (hex) over every metadata pair but [`CHECKSUM_KEY`]'s, in key order,
/// and every tensor (name, dtype, shape, data) in name order, each part
/// length-prefixed: the same for the values written and the values read.
fn content_checksum<'a>(
    info: &HashMap<String, String>,
    tensors: impl Iterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>,
) -> String {
    let mut hasher = blake3::Hasher::new();
    let mut part = |bytes: &[u8]| {
        hasher.update(&(bytes.len() as u64).to_le_bytes());
        hasher.update(bytes);
    };
    let mut pairs: Vec<(&String, &String)> =
        info.iter().filter(|(k, _)| *k != CHECKSUM_KEY).collect();
    pairs.sort();
    for (key, value) in pairs {
        part(key.as_bytes());
        part(value.as_bytes());
    }
    let mut tensors: Vec<_> = tensors.collect();
    tensors.sort_by(|a, b| a.0.cmp(b.0));
    for (name, dtype, shape, data) in tensors {
        part(name.as_bytes());
        part(format!("{dtype:?}").as_bytes());
        part(bytemuck::cast_slice(
            &shape.iter().map(|&d| d as u64).collect::<Vec<u64>>(),
        ));
        part(data);
    }
    hasher.finalize().to_hex().to_string()
}

/// Ok when `info` holds no checksum or the one that `tensors` and `info` give;
/// else an input error naming the file: it changed after it was written.
fn verify_checksum(
    path: &Path,
    info: &HashMap<String, String>,
    tensors: &SafeTensors,
) -> Result<()> {
    let Some(recorded) = info.get(CHECKSUM_KEY) else {
        return Ok(());
    };
    let views = tensors.tensors();
    let parts = views
        .iter()
        .map(|(name, view)| (name.as_str(), view.dtype(), view.shape(), view.data()));
    if content_checksum(info, parts) == *recorded {
        return Ok(());
    }
    Err(Error::in_file(
        path,
        "the content checksum does not match: the file was changed or damaged after it was \
         written",
    ))
}

fn view(data: &[f32], shape: Vec<usize>) -> Result<TensorView<'_>> {
    TensorView::new(Dtype::F32, shape, bytemuck::cast_slice(data))
        .map_err(|e| Error::runtime(format!("cannot lay out a tensor: {e}")))
}

/// Every float [`Network::new`] allocates for `architecture` and `encoding`
/// (dense weights, biases, batch norm's γ, β and running statistics, a grid's
/// table), counted with checked arithmetic and without allocating; `None` when
/// the count overflows. Each of them is a tensor the file must hold.
pub fn declared_floats(architecture: &Architecture, encoding: &EncodingSpec) -> Option<u64> {
    let shapes = architecture.dense_shapes();
    let last = shapes.len() - 1;
    let mut floats = encoding.parameter_count() as u64;
    for (index, &(inputs, outputs)) in shapes.iter().enumerate() {
        let (inputs, outputs) = (inputs as u64, outputs as u64);
        // A hidden layer with batch norm: γ, β, running mean and variance; any
        // other layer: a bias.
        let per_output = if index < last && architecture.batch_norm {
            4
        } else {
            1
        };
        let layer = inputs
            .checked_mul(outputs)?
            .checked_add(outputs.checked_mul(per_output)?)?;
        floats = floats.checked_add(layer)?;
    }
    Some(floats)
}

/// Refuse metadata whose network needs more floats than the file's tensors
/// hold (`tensor_bytes`), before the network is allocated: a forged architecture
/// or grid must not make a small file ask for gigabytes.
fn check_declared_size(path: &Path, metadata: &ModelMetadata, tensor_bytes: u64) -> Result<()> {
    let grid = metadata.encoding.parameter_count() as u64;
    match declared_floats(&metadata.architecture, &metadata.encoding) {
        Some(floats) if floats.saturating_mul(4) <= tensor_bytes => Ok(()),
        declared => Err(Error::in_file(
            path,
            format!(
                "not a rayvis model: its metadata (hidden layers {:?}, encoding {}) asks for {} \
                 parameters ({grid} of them the grid's table), more than the file's {tensor_bytes} \
                 bytes of tensors hold ({} floats)",
                metadata.architecture.hidden,
                metadata.encoding.name(),
                declared.map_or("more than 2^64".to_string(), |n| n.to_string()),
                tensor_bytes / 4
            ),
        )),
    }
}

/// The serialised file with its JSON header's keys (tensor names, metadata
/// keys) in sorted order, so that the same model gives the same bytes: the
/// crate takes the metadata as a `HashMap`, whose order changes from run to run.
/// Tensor offsets are relative to the data, which does not move.
fn sorted_header(bytes: Vec<u8>) -> std::result::Result<Vec<u8>, safetensors::SafeTensorError> {
    let invalid = || safetensors::SafeTensorError::InvalidHeader;
    let length = u64::from_le_bytes(
        bytes
            .get(..8)
            .ok_or_else(invalid)?
            .try_into()
            .map_err(|_| invalid())?,
    );
    let end = usize::try_from(length)
        .ok()
        .and_then(|n| n.checked_add(8))
        .ok_or_else(invalid)?;
    let header: serde_json::Value =
        serde_json::from_slice(bytes.get(8..end).ok_or_else(invalid)?).map_err(|_| invalid())?;
    // serde_json's map is ordered by key; pad with spaces to 8 bytes, as the crate does.
    let mut text = serde_json::to_vec(&header).map_err(|_| invalid())?;
    text.resize(text.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(8 + text.len() + bytes.len() - end);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[end..]);
    Ok(out)
}

/// Small helper so the metadata writer can serialise any field the same way.
mod erased {
    /// Serialise to a JSON string.
    pub trait Json {
        fn to_json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_json(&self) -> String {
            serde_json::to_string(self).unwrap_or_else(|_| "null".into())
        }
    }
}

/// Read a model or checkpoint file. Errors name the file and what is wrong (not a
/// regular file of at most [`MODEL_FILE_LIMIT`], not a safetensors file, not a
/// rayvis model, another version, a missing or misshapen tensor).
pub fn read(path: &Path) -> Result<NetworkFile> {
    parse(path, &read_bytes(path)?)
}

/// The bytes of the model or checkpoint file `path` (a regular file of at most
/// [`MODEL_FILE_LIMIT`]).
pub fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    crate::support::input::read_regular(path, MODEL_FILE_LIMIT, "a model file")
}

/// [`read`] on the bytes of a file (`path` names it in errors).
pub fn parse(path: &Path, bytes: &[u8]) -> Result<NetworkFile> {
    let not_model = |why: String| Error::in_file(path, format!("not a rayvis model: {why}"));
    let tensors = SafeTensors::deserialize(bytes)
        .map_err(|e| not_model(format!("not a safetensors file ({e})")))?;
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| not_model(format!("{e}")))?;
    let info = header.metadata().clone().unwrap_or_default();
    verify_checksum(path, &info, &tensors)?;
    let metadata = read_metadata(path, &info)?;
    // Forged metadata must not make us allocate more than the file holds.
    let tensor_bytes: u64 = tensors
        .tensors()
        .iter()
        .map(|(_, view)| view.data().len() as u64)
        .sum();
    check_declared_size(path, &metadata, tensor_bytes)?;
    let mut network = Network::new(metadata.architecture.clone(), metadata.encoding, 0)
        .map_err(|e| not_model(e.to_string()))?;
    let known = model_tensors(&network.layout, &network.encoder);
    read_model_tensors(path, &tensors, &known, &mut network)?;
    check_statistics(path, &network)?;
    // Everything else: a checkpoint's tensors and metadata keys.
    let mut extra_tensors = HashMap::new();
    for (name, view) in tensors.tensors() {
        if known.iter().any(|(k, ..)| *k == name) || view.dtype() != Dtype::F32 {
            continue;
        }
        extra_tensors.insert(name, little_endian_floats(view.data()));
    }
    let extra_metadata = info
        .iter()
        .filter(|(k, _)| !MODEL_KEYS.contains(&k.as_str()) && *k != CHECKSUM_KEY)
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    Ok(NetworkFile {
        network,
        metadata,
        extra_metadata,
        extra_tensors,
    })
}

/// f32 values from little-endian bytes.
fn little_endian_floats(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// The model's metadata from the file's string map: format and version checked,
/// architecture and encoding parsed and checked against each other.
fn read_metadata(path: &Path, info: &HashMap<String, String>) -> Result<ModelMetadata> {
    let not_model = |why: String| Error::in_file(path, format!("not a rayvis model: {why}"));
    let get = |key: &str| {
        info.get(key)
            .ok_or_else(|| not_model(format!("metadata key `{key}` is missing")))
    };
    let version = check_format_and_version(path, info)?;
    let architecture: Architecture = field(info, "architecture", &not_model)?;
    let encoding: EncodingSpec = if version == "1" {
        Encoding::from_name(get("encoding")?)
            .ok_or_else(|| not_model(format!("unknown encoding {:?}", info["encoding"])))?
            .into()
    } else {
        field(info, "encoding", &not_model)?
    };
    architecture
        .validate()
        .map_err(|e| not_model(e.to_string()))?;
    encoding.validate().map_err(|e| not_model(e.to_string()))?;
    if architecture.input != encoding.input_size() {
        return Err(Error::in_file(
            path,
            format!(
                "wrong input size: the network takes {} inputs but the {} encoding gives {}",
                architecture.input,
                encoding.name(),
                encoding.input_size()
            ),
        ));
    }
    Ok(ModelMetadata {
        architecture,
        encoding,
        scene_hash: get("scene_hash")?.clone(),
        scene_name: get("scene_name")?.clone(),
        normalisation: field(info, "normalisation", &not_model)?,
        sampling: field(info, "sampling", &not_model)?,
        epoch: get("epoch")?
            .parse()
            .map_err(|e| not_model(format!("metadata `epoch`: {e}")))?,
        validation_accuracy: field(info, "validation_accuracy", &not_model)?,
        preset: info.get("preset").filter(|name| !name.is_empty()).cloned(),
        preset_settings: optional_field(info, "preset_settings", &not_model)?,
        training_samples: optional_field(info, "training_samples", &not_model)?,
        training_epochs: optional_field(info, "training_epochs", &not_model)?,
        training_seconds: optional_field(info, "training_seconds", &not_model)?,
        training_seed: optional_field(info, "training_seed", &not_model)?,
        exact_calibration: optional_field(info, "exact_calibration", &not_model)?,
    })
}

/// The file's `format` must be ours and its `version` one we read; returns the version.
fn check_format_and_version<'a>(path: &Path, info: &'a HashMap<String, String>) -> Result<&'a str> {
    let not_model = |why: String| Error::in_file(path, format!("not a rayvis model: {why}"));
    let get = |key: &str| {
        info.get(key)
            .ok_or_else(|| not_model(format!("metadata key `{key}` is missing")))
    };
    if get("format")? != FORMAT {
        return Err(not_model(format!(
            "format is {:?}, expected {FORMAT:?}",
            info["format"]
        )));
    }
    let version = get("version")?.as_str();
    if !READABLE_VERSIONS.contains(&version) {
        return Err(Error::in_file(
            path,
            format!(
                "model file version {version} but this rayvis reads versions {}: retrain or use a matching rayvis",
                READABLE_VERSIONS.join(" and ")
            ),
        ));
    }
    Ok(version)
}

/// A metadata value that holds JSON, parsed into `T`.
fn field<T: serde::de::DeserializeOwned>(
    info: &HashMap<String, String>,
    key: &str,
    not_model: &dyn Fn(String) -> Error,
) -> Result<T> {
    let text = info
        .get(key)
        .ok_or_else(|| not_model(format!("metadata key `{key}` is missing")))?;
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| not_model(format!("metadata `{key}` is not JSON ({e})")))?;
    serde_json::from_value(value).map_err(|e| not_model(format!("metadata `{key}`: {e}")))
}

/// A JSON metadata value that may be absent (version 1) or `null`.
fn optional_field<T: serde::de::DeserializeOwned>(
    info: &HashMap<String, String>,
    key: &str,
    not_model: &dyn Fn(String) -> Error,
) -> Result<Option<T>> {
    match info.get(key) {
        None => Ok(None),
        Some(_) => field(info, key, not_model),
    }
}

/// Batch norm's running statistics must be ones training can produce: means
/// finite, variances finite and ≥ 0 (a NaN or negative variance would make
/// every prediction NaN); an input error names the tensor and the value.
fn check_statistics(path: &Path, network: &Network) -> Result<()> {
    for (index, layer) in network.layout.layers.iter().enumerate() {
        let checks = [
            ("running_mean", &layer.running_mean, "finite"),
            ("running_var", &layer.running_variance, "finite and ≥ 0"),
        ];
        for (suffix, range, rule) in checks {
            let Some(range) = range else { continue };
            let values = &network.statistics[range.clone()];
            let bad = values
                .iter()
                .position(|&v| !v.is_finite() || (suffix == "running_var" && v < 0.0));
            if let Some(at) = bad {
                return Err(Error::in_file(
                    path,
                    format!(
                        "not a rayvis model: tensor `layers.{index}.bn.{suffix}` holds {} at \
                         index {at} (it must be {rule})",
                        values[at]
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Fill `network`'s parameters and statistics from the `known` model tensors,
/// each checked for presence, dtype and shape.
fn read_model_tensors(
    path: &Path,
    tensors: &SafeTensors<'_>,
    known: &[(String, std::ops::Range<usize>, bool, Vec<usize>)],
    network: &mut Network,
) -> Result<()> {
    let not_model = |why: String| Error::in_file(path, format!("not a rayvis model: {why}"));
    for (name, range, statistic, shape) in known {
        let view = tensors
            .tensor(name)
            .map_err(|_| not_model(format!("tensor `{name}` is missing")))?;
        if view.dtype() != Dtype::F32 || view.shape() != shape.as_slice() {
            return Err(not_model(format!(
                "tensor `{name}` is {:?} {:?}, expected F32 {shape:?}",
                view.dtype(),
                view.shape()
            )));
        }
        let buffer = if *statistic {
            &mut network.statistics
        } else {
            &mut network.parameters
        };
        for (value, chunk) in buffer[range.clone()]
            .iter_mut()
            .zip(view.data().chunks_exact(4))
        {
            *value = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        }
    }
    Ok(())
}
