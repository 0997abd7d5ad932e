//! Run-time choice of the shadow back end for `rayvis render`: a geometric back
//! end (Embree, BVH, brute force) answers everything itself; the learned back ends
//! (`neural`, `hybrid`) answer the segments that leave a receiver, while segments
//! leaving the occluder itself (self-shadowing, thesis §6.2.1) and camera rays are
//! ray traced by the ground truth ([`Backend::ground_truth`]).

use super::common::model_file;
use crate::accel::{build_backend, Backend, Tracer};
use crate::eval::model_info::load_model;
use crate::nn::calibration::ExactCalibration;
use crate::scene::Scene;
use crate::train::calibrate::{calibration_for, CalibrationSettings, CalibrationSource};
use crate::visibility::hybrid::HybridVisibility;
use crate::visibility::neural::{NeuralVisibility, QueryCounts};
use crate::visibility::Visibility;
use crate::{Error, Result};
use std::path::Path;
use std::sync::Arc;

/// Which back end answers shadow segments: a geometric [`Backend`] that traces
/// everything itself, or a learned one that answers receiver segments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VisibilityChoice {
    /// A geometric back end (Embree, the BVH, brute force).
    Traced(Backend),
    /// The trained network (`--model`), ray tracing self-shadowing.
    Neural,
    /// The network where it is confident (`--confidence τ`), ray tracing the rest.
    Hybrid,
    /// The network only where its calibration made no error (the model file's
    /// `exact_calibration`, or one made on the spot), ray tracing the rest.
    Exact,
}

impl VisibilityChoice {
    /// Every choice, in the order `--help` lists them.
    pub const ALL: [VisibilityChoice; 6] = [
        VisibilityChoice::Traced(Backend::Embree),
        VisibilityChoice::Traced(Backend::Bvh),
        VisibilityChoice::Traced(Backend::Brute),
        VisibilityChoice::Neural,
        VisibilityChoice::Hybrid,
        VisibilityChoice::Exact,
    ];

    /// The default: the ground-truth back end of this build
    /// ([`Backend::ground_truth`]: Embree, or the BVH without the `embree` feature).
    pub const fn ground_truth() -> VisibilityChoice {
        VisibilityChoice::Traced(Backend::ground_truth())
    }

    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            VisibilityChoice::Traced(backend) => backend.name(),
            VisibilityChoice::Neural => "neural",
            VisibilityChoice::Hybrid => "hybrid",
            VisibilityChoice::Exact => "exact",
        }
    }

    fn help(self) -> &'static str {
        match self {
            VisibilityChoice::Traced(Backend::Embree) => "Intel Embree 3, robust mode",
            VisibilityChoice::Traced(Backend::Bvh) => "the pure-Rust BVH",
            VisibilityChoice::Traced(Backend::Brute) => "brute force (tiny scenes only)",
            VisibilityChoice::Neural => "the trained network (--model), ray tracing self-shadowing",
            VisibilityChoice::Hybrid => {
                "the network where it is confident (--confidence τ), ray tracing the rest"
            }
            VisibilityChoice::Exact => {
                "the network only where its calibration made no error (rayvis calibrate), ray \
                 tracing the rest"
            }
        }
    }
}

impl clap::ValueEnum for VisibilityChoice {
    fn value_variants<'a>() -> &'a [Self] {
        &VisibilityChoice::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()).help(self.help()))
    }
}

impl serde::Serialize for VisibilityChoice {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

/// The back ends a render uses, built from a [`VisibilityChoice`].
pub struct ChosenVisibility {
    /// Camera rays and self-shadowing segments.
    pub tracer: Arc<dyn Tracer>,
    /// Segments leaving a receiver (the tracer itself for geometric choices).
    pub receiver: Arc<dyn Visibility>,
    /// The exact mode's calibration and whether it came from the model file.
    pub calibration: Option<(ExactCalibration, CalibrationSource)>,
}

impl ChosenVisibility {
    /// Build the back ends. `model` is required for `neural`, `hybrid` and
    /// `exact`; `confidence` (τ ∈ [0, 0.5]) is used by `hybrid`; `force` accepts
    /// a model trained on another scene (with a warning on stderr). `exact`
    /// takes the model file's calibration when it was made on this scene, and
    /// otherwise calibrates on the spot (said on stderr).
    pub fn build(
        choice: VisibilityChoice,
        scene: &Scene,
        model: Option<&Path>,
        confidence: f32,
        force: bool,
    ) -> Result<ChosenVisibility> {
        if let VisibilityChoice::Traced(backend) = choice {
            let tracer = build_backend(backend, &scene.geometry)?;
            return Ok(ChosenVisibility {
                receiver: tracer.clone(),
                tracer,
                calibration: None,
            });
        }
        let Some(model_path) = model else {
            return Err(Error::input(
                "--model: required with --visibility neural, hybrid or exact",
            ));
        };
        let info = load_model(&model_file(model_path)?, scene, force, &|w| {
            eprintln!("{w}")
        })?;
        let tracer = build_backend(Backend::ground_truth(), &scene.geometry)?;
        let fallback: Arc<dyn Visibility> = tracer.clone();
        let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
        let classifier = info.classifier.clone();
        let mut calibration = None;
        let receiver: Arc<dyn Visibility> = match choice {
            VisibilityChoice::Neural => {
                Arc::new(NeuralVisibility::new(classifier, fallback, r_min, r_max))
            }
            VisibilityChoice::Hybrid => Arc::new(HybridVisibility::new(
                classifier, fallback, r_min, r_max, confidence,
            )?),
            _ => {
                let found = calibration_for(
                    scene,
                    info.exact_calibration.as_ref(),
                    info.classifier.as_ref(),
                    fallback.as_ref(),
                    &CalibrationSettings::default(),
                    &|m| eprintln!("{m}"),
                )?;
                let thresholds = found.0.thresholds;
                calibration = Some(found);
                Arc::new(HybridVisibility::with_thresholds(
                    classifier, fallback, r_min, r_max, thresholds,
                ))
            }
        };
        Ok(ChosenVisibility {
            tracer,
            receiver,
            calibration,
        })
    }

    /// How the learned back end answered its segments (`None` for geometric ones).
    pub fn learned_counts(&self) -> Option<QueryCounts> {
        self.receiver.routing()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn every_choice_parses_back_from_its_name() {
        for choice in VisibilityChoice::ALL {
            assert_eq!(VisibilityChoice::from_str(choice.name(), false), Ok(choice));
            assert_eq!(
                serde_json::to_value(choice).unwrap(),
                serde_json::Value::String(choice.name().into())
            );
        }
        assert!(VisibilityChoice::from_str("optix", false).is_err());
    }
}
