//! The settings of a run ([`TrainOptions`]): the preset record, the one source of
//! every training hyper-parameter (the network's shape, its encoding, the
//! optimiser and its schedule, the batch, the budget, hard rays), and how this run
//! goes about it (seed, threads, data, ground truth, resume, progress).
//!
//! The resume fingerprint is computed from the whole record: its JSON, every field
//! but those a resumed run may change ([`RESUMABLE_FIELDS`]: `epochs`, so that a
//! run can be extended), beside the run's own settings that decide the result. A
//! field added to the record enters the fingerprint and the model files' metadata
//! (`preset_settings`, the record as run) without a line here.

use super::data;
use super::hook;
use super::{DataFiles, DataSource};
use crate::nn::preset::{Preset, PresetName};
use crate::nn::spec::Architecture;
use crate::{Error, Result};
use std::path::PathBuf;

/// The largest batch a run takes (its activations are `batch × width` floats
/// a layer).
pub const MAX_BATCH: usize = 1 << 20;
/// The most parameters a run trains (2²⁸: with their gradients and Adam's two
/// moments, 4 GiB).
pub const MAX_TRAINED_PARAMETERS: u64 = 1 << 28;

/// The preset fields a resumed run may change (left out of the fingerprint).
pub const RESUMABLE_FIELDS: [&str; 1] = ["epochs"];

/// Every knob of a run; [`Default`] is the `thesis` preset (Table 4.1, §4.2)
/// with seed 0.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOptions {
    /// Every training hyper-parameter, as the run uses them (flags applied; the
    /// encoding's sphere radius is set to the scene's `r_min` at training). The
    /// model files record it whole.
    pub preset: Preset,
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
    /// The run of `preset`, with seed 0, all cores, the build's ground truth for
    /// labels, fresh generated data and no progress output.
    pub fn from_preset(preset: &Preset) -> TrainOptions {
        TrainOptions {
            preset: preset.clone(),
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

    /// Reject values no run can use (input errors naming the option).
    pub fn validate(&self) -> Result<()> {
        let preset = &self.preset;
        if preset.batch < 2 {
            return Err(Error::input(format!(
                "--batch must be at least 2 (batch normalisation needs two rows), got {}",
                preset.batch
            )));
        }
        if preset.batch > MAX_BATCH {
            return Err(Error::input(format!(
                "--batch must be at most {MAX_BATCH} rows, got {}",
                preset.batch
            )));
        }
        let rate = preset.adam.learning_rate;
        if !rate.is_finite() || rate <= 0.0 {
            return Err(Error::input(format!(
                "--lr must be a finite number > 0, got {rate}"
            )));
        }
        if preset.epochs == 0 {
            return Err(Error::input("--epochs must be at least 1"));
        }
        if self.data.is_none() {
            if preset.train_samples < 2 {
                return Err(Error::input(format!(
                    "--train-samples must be at least 2, got {}",
                    preset.train_samples
                )));
            }
            if preset.val_samples == 0 {
                return Err(Error::input("--val-samples must be at least 1"));
            }
            data::check_fits_in_memory(preset.val_samples, "--val-samples")?;
            if self.fixed_set {
                data::check_permutable(preset.train_samples, "--train-samples with --fixed-set")?;
                data::check_fits_in_memory(
                    preset.train_samples + preset.val_samples,
                    "--train-samples with --fixed-set",
                )?;
            }
        }
        if let Some(hard_rays) = &preset.hard_rays {
            hard_rays.validate()?;
        }
        preset.encoding.validate()?;
        self.architecture().validate()?;
        self.check_network_size()
    }

    /// The network's parameter count (dense layers and a grid's table) must be
    /// at most [`MAX_TRAINED_PARAMETERS`]: an input error naming `--hidden` and
    /// the count, before anything that size is allocated.
    fn check_network_size(&self) -> Result<()> {
        let count = crate::nn::file::declared_floats(&self.architecture(), &self.preset.encoding);
        match count {
            Some(count) if count <= MAX_TRAINED_PARAMETERS => Ok(()),
            _ => Err(Error::input(format!(
                "--hidden {:?} with the {} encoding: the network would have {} parameters, more \
                 than the {MAX_TRAINED_PARAMETERS} a run trains",
                self.preset.hidden,
                self.preset.encoding.name(),
                count.map_or("more than 2^64".to_string(), |n| n.to_string())
            ))),
        }
    }

    /// The network shape these options describe.
    pub fn architecture(&self) -> Architecture {
        self.preset.architecture()
    }

    /// What decides the result: the preset record but for [`RESUMABLE_FIELDS`]
    /// (with `--data`/`--val`, the sample counts come from the files and are left
    /// out too), the seed, the back end, the data and the scene. `--data`/`--val`
    /// arrays enter by content (row counts and BLAKE3 hashes of their bytes), so a
    /// file regenerated under the same name is told apart and two spellings of one
    /// path are not. One flat object, so that a refused resume names the fields.
    pub(super) fn fingerprint(&self, scene_hash: &str, source: &DataSource) -> serde_json::Value {
        let data = match source {
            DataSource::Arrays { train, validation } => Some([
                data::content_fingerprint(train),
                data::content_fingerprint(validation),
            ]),
            DataSource::Generated(_) => None,
        };
        let generated = data.is_none();
        let mut record = match serde_json::to_value(&self.preset) {
            Ok(serde_json::Value::Object(record)) => record,
            _ => unreachable!("a preset serialises to a JSON object"),
        };
        for field in RESUMABLE_FIELDS {
            record.remove(field);
        }
        if !generated {
            record.insert("train_samples".into(), serde_json::Value::Null);
            record.insert("val_samples".into(), serde_json::Value::Null);
        }
        let run = serde_json::json!({
            "seed": self.seed,
            "fixed_set": self.fixed_set || !generated,
            "backend": self.backend,
            "data": data,
            "scene_hash": scene_hash,
        });
        if let serde_json::Value::Object(run) = run {
            record.extend(run);
        }
        serde_json::Value::Object(record)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{DirectionSampler, Geometry, RadialLaw, SamplingParams};
    use serde_json::Value;
    use std::sync::Arc;

    fn generated() -> DataSource {
        DataSource::Generated(super::super::data::Generator {
            sampling: SamplingParams {
                alpha: 0.15,
                r_min: 1.0,
                r_max: 7.0,
                radial: RadialLaw::Uniform,
                sampler: DirectionSampler::Cone,
            },
            visibility: Arc::new(BruteForce::new(&Geometry::default())),
            seed: 0,
        })
    }

    /// Every node of `value` by its dotted path (objects by key, arrays by
    /// index), the root left out.
    fn nodes(value: &Value, path: &str, out: &mut Vec<(String, Value)>) {
        let children: Vec<(String, &Value)> = match value {
            Value::Object(map) => map.iter().map(|(k, v)| (k.clone(), v)).collect(),
            Value::Array(items) => (items.iter().enumerate())
                .map(|(i, v)| (i.to_string(), v))
                .collect(),
            _ => Vec::new(),
        };
        for (key, child) in children {
            let child_path = if path.is_empty() {
                key
            } else {
                format!("{path}.{key}")
            };
            out.push((child_path.clone(), child.clone()));
            nodes(child, &child_path, out);
        }
    }

    /// `value` with the node at `path` replaced by `new`.
    fn replaced(value: &Value, path: &str, new: Value) -> Value {
        let mut value = value.clone();
        let mut slot = &mut value;
        for key in path.split('.') {
            slot = match slot {
                Value::Object(map) => map.get_mut(key).unwrap(),
                Value::Array(items) => &mut items[key.parse::<usize>().unwrap()],
                _ => unreachable!("{path} runs through a leaf"),
            };
        }
        *slot = new;
        value
    }

    /// Other values for a node: a leaf changed in place (a number moved, a flag
    /// flipped, a name extended), and what the other presets hold there (an
    /// enum's other variant, `null` against a record).
    fn variations(path: &str, value: &Value, others: &[Value]) -> Vec<Value> {
        let mut candidates: Vec<Value> = match value {
            Value::Number(n) if n.is_u64() => vec![(n.as_u64().unwrap() + 1).into()],
            Value::Number(n) => vec![(n.as_f64().unwrap() * 1.5 + 0.125).into()],
            Value::Bool(b) => vec![(!b).into()],
            Value::String(s) => vec![format!("{s}-changed").into()],
            _ => Vec::new(),
        };
        for other in others {
            let mut found = Vec::new();
            nodes(other, "", &mut found);
            candidates.extend(
                (found.into_iter())
                    .filter(|(p, v)| p == path && v != value)
                    .map(|(_, v)| v),
            );
        }
        candidates
    }

    #[test]
    fn changing_any_preset_field_changes_the_fingerprint() {
        let source = generated();
        let records: Vec<Value> = (Preset::all().iter())
            .map(|(_, preset)| serde_json::to_value(preset).unwrap())
            .collect();
        let (mut checked, mut covered, mut paths) = (0, Vec::new(), Vec::new());
        for record in &records {
            let preset: Preset = serde_json::from_value(record.clone()).unwrap();
            let base = TrainOptions::from_preset(&preset).fingerprint("scene", &source);
            let mut fields = Vec::new();
            nodes(record, "", &mut fields);
            for (path, value) in fields {
                // Every variation that is still a preset record moves the
                // fingerprint, but for the fields a resumed run may change.
                let mut parsed = 0;
                for new in variations(&path, &value, &records) {
                    let Ok(changed) =
                        serde_json::from_value::<Preset>(replaced(record, &path, new))
                    else {
                        continue;
                    };
                    parsed += 1;
                    let fingerprint =
                        TrainOptions::from_preset(&changed).fingerprint("scene", &source);
                    let top = path.split('.').next().unwrap();
                    if RESUMABLE_FIELDS.contains(&top) {
                        assert_eq!(fingerprint, base, "{path}");
                    } else {
                        assert_ne!(fingerprint, base, "{path} is not in the fingerprint");
                    }
                }
                if parsed > 0 {
                    covered.push(path.clone());
                }
                paths.push(path);
                checked += parsed;
            }
        }
        // Every field was changed, itself or with the record it sits in (an enum's
        // tag changes only with its variant's fields).
        for path in &paths {
            let is_covered = covered
                .iter()
                .any(|c| path == c || path.starts_with(&format!("{c}.")));
            assert!(is_covered, "{path}: no variation of it is a preset record");
        }
        assert!(checked > 30, "{checked} variations");
    }

    #[test]
    fn the_run_settings_that_decide_the_result_are_in_the_fingerprint() {
        let source = generated();
        let base_options = TrainOptions::default();
        let base = base_options.fingerprint("scene", &source);
        let deciding = [
            TrainOptions {
                seed: 1,
                ..TrainOptions::default()
            },
            TrainOptions {
                fixed_set: true,
                ..TrainOptions::default()
            },
            TrainOptions {
                backend: crate::accel::Backend::Brute,
                ..TrainOptions::default()
            },
        ];
        for options in deciding {
            assert_ne!(options.fingerprint("scene", &source), base, "{options:?}");
        }
        assert_ne!(base_options.fingerprint("another scene", &source), base);
        let not_deciding = [
            TrainOptions {
                threads: 3,
                progress: true,
                resume: Some("elsewhere".into()),
                ..TrainOptions::default()
            },
            TrainOptions {
                preset: Preset {
                    epochs: 99,
                    ..Preset::builtin(PresetName::Thesis)
                },
                ..TrainOptions::default()
            },
        ];
        for options in not_deciding {
            assert_eq!(options.fingerprint("scene", &source), base, "{options:?}");
        }
    }
}
