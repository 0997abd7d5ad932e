//! Run-time choice of the shadow back end for `rayvis render`: a geometric back
//! end (Embree, BVH, brute force) answers everything itself; the learned back ends
//! (`neural`, `hybrid`) answer the segments that leave a receiver, while segments
//! leaving the occluder itself (self-shadowing, thesis §6.2.1) and camera rays are
//! ray traced by the ground truth ([`Backend::ground_truth`]).

use crate::accel::{build_backend, Backend, Tracer};
use crate::eval::model_info::load_model;
use crate::scene::Scene;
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
}

impl VisibilityChoice {
    /// Every choice, in the order `--help` lists them.
    pub const ALL: [VisibilityChoice; 5] = [
        VisibilityChoice::Traced(Backend::Embree),
        VisibilityChoice::Traced(Backend::Bvh),
        VisibilityChoice::Traced(Backend::Brute),
        VisibilityChoice::Neural,
        VisibilityChoice::Hybrid,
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
    neural: Option<Arc<NeuralVisibility>>,
    hybrid: Option<Arc<HybridVisibility>>,
}

impl ChosenVisibility {
    /// Build the back ends. `model` is required for `neural` and `hybrid`;
    /// `confidence` (τ ∈ [0, 0.5]) is used by `hybrid`; `force` accepts a model
    /// trained on another scene (with a warning on stderr).
    pub fn build(
        choice: VisibilityChoice,
        scene: &Scene,
        model: Option<&Path>,
        confidence: f32,
        force: bool,
    ) -> Result<ChosenVisibility> {
        let geometric = |backend| -> Result<ChosenVisibility> {
            let tracer = build_backend(backend, &scene.geometry)?;
            let receiver: Arc<dyn Visibility> = tracer.clone();
            Ok(ChosenVisibility {
                tracer,
                receiver,
                neural: None,
                hybrid: None,
            })
        };
        match choice {
            VisibilityChoice::Traced(backend) => geometric(backend),
            VisibilityChoice::Neural | VisibilityChoice::Hybrid => {
                let Some(model_path) = model else {
                    return Err(Error::input(
                        "--model: required with --visibility neural or hybrid",
                    ));
                };
                let info = load_model(model_path, scene, force, &|w| eprintln!("{w}"))?;
                let tracer = build_backend(Backend::ground_truth(), &scene.geometry)?;
                let fallback: Arc<dyn Visibility> = tracer.clone();
                let (r_min, r_max) = (scene.normalisation.r_min, scene.sampling.r_max);
                if choice == VisibilityChoice::Neural {
                    let neural = Arc::new(NeuralVisibility::new(
                        info.classifier,
                        fallback,
                        r_min,
                        r_max,
                    ));
                    Ok(ChosenVisibility {
                        tracer,
                        receiver: neural.clone(),
                        neural: Some(neural),
                        hybrid: None,
                    })
                } else {
                    let hybrid = Arc::new(HybridVisibility::new(
                        info.classifier,
                        fallback,
                        r_min,
                        r_max,
                        confidence,
                    )?);
                    Ok(ChosenVisibility {
                        tracer,
                        receiver: hybrid.clone(),
                        neural: None,
                        hybrid: Some(hybrid),
                    })
                }
            }
        }
    }

    /// How the learned back end answered its segments (`None` for geometric ones).
    pub fn learned_counts(&self) -> Option<QueryCounts> {
        self.neural
            .as_ref()
            .map(|n| n.counts())
            .or_else(|| self.hybrid.as_ref().map(|h| h.counts()))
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
