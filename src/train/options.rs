//! The settings of a run ([`TrainOptions`]): what it trains, from which data, on
//! how many threads, and the fingerprint of what decides its result (a resumed run
//! must match it).

use super::data;
use super::hook;
use super::{DataFiles, DataSource};
use crate::nn::adam::{AdamConfig, Schedule};
use crate::nn::encoding::EncodingSpec;
use crate::nn::preset::{Preset, PresetName};
use crate::nn::spec::Architecture;
use crate::sampling::hard_rays::HardRays;
use crate::{Error, Result};
use std::path::PathBuf;

/// Every knob of a run; [`Default`] gives the thesis's values (Table 4.1, §4.2:
/// the `thesis` preset).
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOptions {
    /// Name of the preset the settings came from (recorded in the model files).
    pub preset: String,
    /// Epochs (30).
    pub epochs: u64,
    /// Training samples per epoch (8 × 10⁶).
    pub train_samples: u64,
    /// Validation samples (2 × 10⁶).
    pub val_samples: u64,
    /// Rows per batch (128).
    pub batch: usize,
    /// Adam (η = 0.001, β₁ = 0.9, β₂ = 0.999, ε = 1e-8).
    pub adam: AdamConfig,
    /// Hidden widths ([128, 128]).
    pub hidden: Vec<usize>,
    /// Batch normalisation after each hidden dense layer (on).
    pub batch_norm: bool,
    /// Input encoding (raw `(p, ω)`); its sphere radius is the scene's `r_min`.
    pub encoding: EncodingSpec,
    /// Learning-rate schedule (constant).
    pub schedule: Schedule,
    /// Hard-ray oversampling of generated training rows (none).
    pub hard_rays: Option<HardRays>,
    /// Seed of every random stream (0).
    pub seed: u64,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Train on one fixed set, shuffled each epoch, instead of fresh samples.
    pub fixed_set: bool,
    /// Ground-truth back end for generated labels (Embree).
    pub backend: crate::accel::Backend,
    /// Train on these files instead of generated data (sample counts then come from the files).
    pub data: Option<DataFiles>,
    /// Continue from the newest checkpoint in this run directory.
    pub resume: Option<PathBuf>,
    /// Show progress bars on stderr.
    pub progress: bool,
    /// Called with each trained epoch's model (see [`hook`]).
    pub epoch_hook: hook::EpochHook,
    /// Test hook: make the loss of this (1-based, global) step non-finite.
    #[doc(hidden)]
    pub inject_nan_at_step: Option<u64>,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions::from_preset(&Preset::builtin(PresetName::Thesis))
    }
}

impl TrainOptions {
    /// Every setting of `preset`, with seed 0, all cores, the build's ground truth
    /// for labels, fresh generated data and no progress output.
    pub fn from_preset(preset: &Preset) -> TrainOptions {
        TrainOptions {
            preset: preset.name.clone(),
            epochs: preset.epochs,
            train_samples: preset.train_samples,
            val_samples: preset.val_samples,
            batch: preset.batch,
            adam: preset.adam,
            hidden: preset.hidden.clone(),
            batch_norm: preset.batch_norm,
            encoding: preset.encoding,
            schedule: preset.schedule,
            hard_rays: preset.hard_rays,
            seed: 0,
            threads: 0,
            fixed_set: false,
            backend: crate::accel::Backend::ground_truth(),
            data: None,
            resume: None,
            progress: false,
            epoch_hook: hook::EpochHook::default(),
            inject_nan_at_step: None,
        }
    }

    /// The settings as this run uses them, as a preset record under the preset's
    /// name (what the model files record).
    pub fn preset_settings(&self) -> Preset {
        Preset {
            name: self.preset.clone(),
            hidden: self.hidden.clone(),
            batch_norm: self.batch_norm,
            encoding: self.encoding,
            adam: self.adam,
            schedule: self.schedule,
            batch: self.batch,
            epochs: self.epochs,
            train_samples: self.train_samples,
            val_samples: self.val_samples,
            hard_rays: self.hard_rays,
        }
    }

    /// Reject values no run can use (input errors naming the option).
    pub fn validate(&self) -> Result<()> {
        if self.batch < 2 {
            return Err(Error::input(format!(
                "--batch must be at least 2 (batch normalisation needs two rows), got {}",
                self.batch
            )));
        }
        let rate = self.adam.learning_rate;
        if !rate.is_finite() || rate <= 0.0 {
            return Err(Error::input(format!(
                "--lr must be a finite number > 0, got {rate}"
            )));
        }
        if self.epochs == 0 {
            return Err(Error::input("--epochs must be at least 1"));
        }
        if self.data.is_none() {
            if self.train_samples < 2 {
                return Err(Error::input(format!(
                    "--train-samples must be at least 2, got {}",
                    self.train_samples
                )));
            }
            if self.val_samples == 0 {
                return Err(Error::input("--val-samples must be at least 1"));
            }
            data::check_fits_in_memory(self.val_samples, "--val-samples")?;
            if self.fixed_set {
                data::check_permutable(self.train_samples, "--train-samples with --fixed-set")?;
                data::check_fits_in_memory(
                    self.train_samples + self.val_samples,
                    "--train-samples with --fixed-set",
                )?;
            }
        }
        if let Some(hard_rays) = &self.hard_rays {
            hard_rays.validate()?;
        }
        self.encoding.validate()?;
        self.architecture().validate()
    }

    /// The network shape these options describe.
    pub fn architecture(&self) -> Architecture {
        Architecture {
            input: self.encoding.input_size(),
            hidden: self.hidden.clone(),
            batch_norm: self.batch_norm,
        }
    }

    /// What decides the result (everything but epochs, threads, progress, paths):
    /// `--data`/`--val` arrays enter by content (row counts and BLAKE3 hashes of
    /// their bytes), so a file regenerated under the same name is told apart and
    /// two spellings of one path are not.
    pub(super) fn fingerprint(&self, scene_hash: &str, source: &DataSource) -> serde_json::Value {
        let data = match source {
            DataSource::Arrays { train, validation } => Some([
                data::content_fingerprint(train),
                data::content_fingerprint(validation),
            ]),
            DataSource::Generated(_) => None,
        };
        let generated = data.is_none();
        serde_json::json!({
            "seed": self.seed,
            "batch": self.batch,
            // Floats as their exact f32 text: a JSON round trip through f64 must not change them.
            "adam": format!("{:?}", self.adam),
            "architecture": self.architecture(),
            "encoding": self.encoding,
            "schedule": self.schedule,
            "hard_rays": self.hard_rays,
            "train_samples": generated.then_some(self.train_samples),
            "val_samples": generated.then_some(self.val_samples),
            "fixed_set": self.fixed_set || !generated,
            "backend": self.backend,
            "data": data,
            "scene_hash": scene_hash,
        })
    }
}
