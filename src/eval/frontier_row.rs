//! The frontier's records: the kind of a point, a point's figures, a model to
//! place, and the text helpers its files share (file-safe names, CSV fields).
//!
//! Contract. These are plain records and pure functions, below every part of
//! the frontier ([`super::frontier`], [`super::frontier_page`], [`super::seeds`]),
//! which import them from here; [`super::frontier`] re-exports them.

use super::settings::ModelInfo;
use crate::scene::Scene;
use serde::Serialize;

/// What kind of point a row is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PointKind {
    /// A model's network alone.
    Network,
    /// A model's hybrid at one τ.
    Hybrid,
    /// A model's exact mode.
    Exact,
    /// Embree (the ground truth).
    Embree,
    /// The pure-Rust BVH.
    Bvh,
}

impl PointKind {
    /// The kind as the CSV, the JSON and the page name it.
    pub fn name(self) -> &'static str {
        match self {
            PointKind::Network => "network",
            PointKind::Hybrid => "hybrid",
            PointKind::Exact => "exact",
            PointKind::Embree => "embree",
            PointKind::Bvh => "bvh",
        }
    }
}

/// One point of the frontier.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrontierRow {
    /// Scene name.
    pub scene: String,
    /// The model's label (its preset, else its run folder's name); the back
    /// end's name for a geometric point.
    pub label: String,
    /// Kind of point.
    pub kind: PointKind,
    /// Training preset, when recorded.
    pub preset: Option<String>,
    /// Hybrid confidence τ.
    pub confidence: Option<f32>,
    /// Lowest mean ground-shadow IoU over the light distances.
    pub min_iou: Option<f64>,
    /// Mean ground-shadow IoU over the light distances.
    pub mean_iou: Option<f64>,
    /// Lowest IoU of any single fixed light outside the bounding sphere.
    pub min_iou_over_lights: Option<f64>,
    /// Lowest IoU of the random lights (learned points: the network's).
    pub random_min_iou: Option<f64>,
    /// Silhouette-band accuracy at 0.01 rad.
    pub band_accuracy: Option<f64>,
    /// Image-space light leak rate.
    pub mask_false_negative_rate: Option<f64>,
    /// Image-space phantom-shadow rate.
    pub mask_false_positive_rate: Option<f64>,
    /// Shadow-region FLIP of the soft sweep.
    pub flip_shadow: Option<f64>,
    /// ns per segment on the renderer's segments, routing included (module docs).
    pub ns_per_segment: Option<f64>,
    /// The network alone, ns per network query (learned points).
    pub ns_per_network_query: Option<f64>,
    /// Embree's ns per segment on the same segments, same run.
    pub embree_ns: Option<f64>,
    /// Fraction of the network's segments handed back to ray tracing (hybrid).
    pub handed_back: Option<f64>,
    /// Fraction of the renderer's segments ray traced (learned points).
    pub traced_fraction: Option<f64>,
    /// Pixels of the sweep's renders that differ from the truth's (exact).
    pub differing_pixels: Option<u64>,
    /// Model file size in bytes.
    pub model_bytes: Option<u64>,
    /// Training time, seconds.
    pub training_seconds: Option<f64>,
    /// Training samples.
    pub training_samples: Option<u64>,
    /// The model's evaluation report.
    pub report: Option<String>,
}

impl FrontierRow {
    /// A point of `kind` on `scene` labelled `label`, with no figure yet.
    pub fn unmeasured(scene: &str, label: &str, kind: PointKind) -> FrontierRow {
        FrontierRow {
            scene: scene.to_string(),
            label: label.to_string(),
            kind,
            preset: None,
            confidence: None,
            min_iou: None,
            mean_iou: None,
            min_iou_over_lights: None,
            random_min_iou: None,
            band_accuracy: None,
            mask_false_negative_rate: None,
            mask_false_positive_rate: None,
            flip_shadow: None,
            ns_per_segment: None,
            ns_per_network_query: None,
            embree_ns: None,
            handed_back: None,
            traced_fraction: None,
            differing_pixels: None,
            model_bytes: None,
            training_seconds: None,
            training_samples: None,
            report: None,
        }
    }
}

/// A model to place on the frontier, with its scene.
pub struct FrontierModel<'a> {
    /// The scene it was trained for.
    pub scene: &'a Scene,
    /// The loaded model.
    pub model: ModelInfo,
}

/// Letters, digits, `-` and `_` kept; anything else becomes `_`.
pub fn sanitise(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// One CSV field: quoted when it holds a comma, a quote or a line break.
pub fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}
