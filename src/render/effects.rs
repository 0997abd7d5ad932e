//! The effect plan: which light-transport effects a scene calls for, decided
//! before rendering (being written; this stub lists nothing).

use crate::scene::Scene;

/// What the renderer will simulate for a scene.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EffectPlan {
    /// One line per effect, human readable.
    pub effects: Vec<String>,
}

impl EffectPlan {
    /// The plan for `scene`.
    pub fn for_scene(_scene: &Scene) -> EffectPlan {
        EffectPlan::default()
    }

    /// Human-readable lines, one per effect.
    pub fn lines(&self) -> Vec<String> {
        self.effects.clone()
    }
}
