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

/// Which back end answers shadow segments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VisibilityChoice {
    /// Intel Embree 3, robust mode.
    Embree,
    /// The pure-Rust BVH.
    Bvh,
    /// Brute force (tiny scenes only).
    Brute,
    /// The trained network (`--model`), ray tracing self-shadowing.
    Neural,
    /// The network where it is confident (`--confidence τ`), ray tracing the rest.
    Hybrid,
}

impl VisibilityChoice {
    /// The default: the ground-truth back end of this build
    /// ([`Backend::ground_truth`]: Embree, or the BVH without the `embree` feature).
    pub const fn ground_truth() -> VisibilityChoice {
        match Backend::ground_truth() {
            Backend::Embree => VisibilityChoice::Embree,
            Backend::Bvh => VisibilityChoice::Bvh,
            Backend::Brute => VisibilityChoice::Brute,
        }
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
            VisibilityChoice::Embree => geometric(Backend::Embree),
            VisibilityChoice::Bvh => geometric(Backend::Bvh),
            VisibilityChoice::Brute => geometric(Backend::Brute),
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
