//! Training presets: each a small typed record of everything a run sets — the
//! network's shape, its encoding, the optimiser and its schedule, the batch, the
//! training budget and hard-ray oversampling — in one place (after tiny-cuda-nn's
//! configs). `rayvis train --preset NAME` starts from one; `--set` and explicit
//! flags override its fields. It is the one source of every training
//! hyper-parameter: the trainer's options hold the record itself, and the resume
//! fingerprint and the model file's `preset_settings` are computed from the whole
//! record (`crate::train::options`), so a field added here needs no line there.
//!
//! The built-in presets are a closed set ([`PresetName`]); [`Preset::all`] lists
//! them with one-line descriptions (what `rayvis train --help` and `rayvis bench`
//! show). `thesis` is Table 4.1 of the thesis exactly and stays reproducible.

use super::adam::{AdamConfig, Schedule};
use super::encoding::{Encoding, EncodingSpec, GridSpec};
use super::spec::Architecture;
use crate::sampling::hard_rays::HardRays;
use serde::{Deserialize, Serialize};

/// The built-in presets ([`PresetName::description`] says what each is).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PresetName {
    /// The thesis's Table 4.1.
    Thesis,
    /// The fastest queries.
    Fast,
    /// The most accurate.
    Accurate,
}

/// `--preset NAME`: the names, each with its description as its help line.
impl clap::ValueEnum for PresetName {
    fn value_variants<'a>() -> &'a [Self] {
        &PresetName::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.as_str()).help(self.description()))
    }
}

impl PresetName {
    /// The preset `rayvis train` uses without `--preset`.
    pub const DEFAULT: PresetName = PresetName::Accurate;

    /// Every built-in preset, in the order `--help` lists them.
    pub const ALL: [PresetName; 3] = [PresetName::Thesis, PresetName::Fast, PresetName::Accurate];

    /// The name `--preset` takes and model files store.
    pub fn as_str(self) -> &'static str {
        match self {
            PresetName::Thesis => "thesis",
            PresetName::Fast => "fast",
            PresetName::Accurate => "accurate",
        }
    }

    /// Parse a name written by [`PresetName::as_str`].
    pub fn from_name(name: &str) -> Option<PresetName> {
        PresetName::ALL.into_iter().find(|p| p.as_str() == name)
    }

    /// The one-line description.
    pub fn description(self) -> &'static str {
        match self {
            PresetName::Thesis => "Table 4.1 of the thesis: raw (p, ω), 128×128 with batch norm, batch 128, Adam 1e-3, 30 epochs × 8 M",
            PresetName::Fast => "fastest queries: the chord with Fourier octaves into a 32×32 MLP",
            PresetName::Accurate => "accurate: chord points through a learned multi-resolution grid into a 64×64 MLP",
        }
    }
}

/// Everything a preset sets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    /// The preset's name (a [`PresetName`]'s, or the one it was derived from).
    pub name: String,
    /// Hidden-layer widths.
    pub hidden: Vec<usize>,
    /// Batch normalisation after each hidden dense layer.
    pub batch_norm: bool,
    /// The input encoding (its sphere radius is set from the scene at training).
    pub encoding: EncodingSpec,
    /// Adam's hyper-parameters (the learning rate is the schedule's base).
    pub adam: AdamConfig,
    /// The learning-rate schedule over the whole run.
    pub schedule: Schedule,
    /// Rows per batch.
    pub batch: usize,
    /// Epochs.
    pub epochs: u64,
    /// Training samples per epoch (fresh every epoch).
    pub train_samples: u64,
    /// Validation samples (one fixed Algorithm-1 set).
    pub val_samples: u64,
    /// Hard-ray oversampling of the training rows (none: Algorithm 1 only).
    pub hard_rays: Option<HardRays>,
}

impl Preset {
    /// The built-in preset `name`.
    pub fn builtin(name: PresetName) -> Preset {
        match name {
            PresetName::Thesis => Preset::thesis(),
            PresetName::Fast => Preset::fast(),
            PresetName::Accurate => Preset::accurate(),
        }
    }

    /// Every built-in preset with its name and description.
    pub fn all() -> Vec<(PresetName, Preset)> {
        PresetName::ALL
            .into_iter()
            .map(|name| (name, Preset::builtin(name)))
            .collect()
    }

    /// The network shape this preset trains.
    pub fn architecture(&self) -> Architecture {
        Architecture {
            input: self.encoding.input_size(),
            hidden: self.hidden.clone(),
            batch_norm: self.batch_norm,
        }
    }

    /// Table 4.1 (§4.2): 6 → 128 → 128 → 1 with batch norm, raw (p, ω), batch 128,
    /// Adam η = 0.001 constant, 30 epochs of 8 × 10⁶ fresh samples, 2 × 10⁶
    /// validation samples, no hard rays.
    fn thesis() -> Preset {
        Preset {
            name: PresetName::Thesis.as_str().into(),
            hidden: vec![128, 128],
            batch_norm: true,
            encoding: Encoding::Raw.into(),
            adam: AdamConfig::default(),
            schedule: Schedule::Constant,
            batch: 128,
            epochs: 30,
            train_samples: 8_000_000,
            val_samples: 2_000_000,
            hard_rays: None,
        }
    }

    fn fast() -> Preset {
        Preset {
            name: PresetName::Fast.as_str().into(),
            hidden: vec![32, 32],
            batch_norm: false,
            encoding: EncodingSpec {
                fourier_octaves: 4,
                ..Encoding::Chord.into()
            },
            adam: AdamConfig {
                learning_rate: 3e-3,
                ..AdamConfig::default()
            },
            schedule: Schedule::Cosine {
                final_fraction: 0.01,
            },
            batch: 1024,
            epochs: 10,
            train_samples: 8_000_000,
            val_samples: 2_000_000,
            hard_rays: Some(HardRays {
                fraction: 0.25,
                band_angle: 0.01,
            }),
        }
    }

    fn accurate() -> Preset {
        Preset {
            name: PresetName::Accurate.as_str().into(),
            hidden: vec![64, 64],
            batch_norm: false,
            encoding: EncodingSpec {
                grid: Some(GridSpec {
                    levels: 8,
                    features: 2,
                    base_resolution: 4,
                    growth: 1.6,
                    log2_table: 16,
                    points: 4,
                }),
                ..Encoding::Chord.into()
            },
            adam: AdamConfig {
                learning_rate: 1e-2,
                beta2: 0.99,
                epsilon: 1e-15,
                ..AdamConfig::default()
            },
            schedule: Schedule::Cosine {
                final_fraction: 0.01,
            },
            batch: 2048,
            epochs: 10,
            train_samples: 8_000_000,
            val_samples: 2_000_000,
            hard_rays: Some(HardRays {
                fraction: 0.25,
                band_angle: 0.01,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_is_table_4_1() {
        let thesis = Preset::builtin(PresetName::Thesis);
        assert_eq!(thesis.hidden, vec![128, 128]);
        assert!(thesis.batch_norm);
        assert_eq!(thesis.encoding, EncodingSpec::from(Encoding::Raw));
        assert_eq!(thesis.architecture(), Architecture::thesis(6));
        assert_eq!(
            thesis.adam,
            AdamConfig {
                learning_rate: 1e-3,
                beta1: 0.9,
                beta2: 0.999,
                epsilon: 1e-8
            }
        );
        assert_eq!(thesis.schedule, Schedule::Constant);
        assert_eq!((thesis.batch, thesis.epochs), (128, 30));
        assert_eq!(
            (thesis.train_samples, thesis.val_samples),
            (8_000_000, 2_000_000)
        );
        assert_eq!(thesis.hard_rays, None);
    }

    #[test]
    fn every_preset_is_valid_and_named_once() {
        let all = Preset::all();
        assert_eq!(all.len(), PresetName::ALL.len());
        for (name, preset) in all {
            assert_eq!(preset.name, name.as_str());
            assert_eq!(PresetName::from_name(name.as_str()), Some(name));
            assert!(!name.description().is_empty());
            preset.encoding.validate().unwrap();
            preset.architecture().validate().unwrap();
            if let Some(hard) = preset.hard_rays {
                hard.validate().unwrap();
            }
            let json = serde_json::to_string(&preset).unwrap();
            assert_eq!(serde_json::from_str::<Preset>(&json).unwrap(), preset);
        }
        assert_eq!(PresetName::from_name("nonsense"), None);
    }

    #[test]
    fn the_cosine_schedule_runs_from_the_base_rate_to_its_fraction() {
        let schedule = Schedule::Cosine {
            final_fraction: 0.1,
        };
        assert_eq!(schedule.rate(1.0, 1, 100), 1.0);
        assert!((schedule.rate(1.0, 51, 100) - 0.55).abs() < 1e-6);
        assert!((schedule.rate(1.0, 101, 100) - 0.1).abs() < 1e-6);
        assert!((schedule.rate(1.0, 500, 100) - 0.1).abs() < 1e-6);
        assert_eq!(Schedule::Constant.rate(0.3, 7, 10), 0.3);
    }
}
