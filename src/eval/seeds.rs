//! The frontier over training seeds (`rayvis frontier --seeds N`): the models of
//! one configuration, trained with different seeds, grouped, and every figure of
//! every point given as the mean and the range over the seeds.
//!
//! Contract. A configuration is a scene, a preset name and the preset record as
//! the run used it (the model file's `preset_settings`), so that two runs that
//! differ by a `--set` are two configurations; its models are told apart by
//! their recorded `training_seed`. [`seed_groups`] checks, before any work, that
//! every configuration holds exactly `N` models with `N` distinct seeds, and
//! names the configuration and the seeds it found when one does not (an input
//! error); a model whose file records no seed or no preset record cannot be
//! placed and is named too. A model's label is its configuration's label and
//! its seed (`accurate-s1`). [`spread_rows`] groups the points of each
//! configuration's models by kind and τ (the geometric back ends too: each
//! model's run times them again, so their spread is the timing's) and gives each
//! figure's mean, lowest and highest value over the seeds, for the figures every
//! seed has.

use super::frontier_row::{csv_field, sanitise, FrontierModel, FrontierRow, PointKind};
use crate::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;

/// Every model's configuration and seed, in the models' order.
#[derive(Clone, Debug, PartialEq)]
pub struct SeedGroups {
    /// Per model: its configuration's label (file-safe; unique within a scene).
    pub configurations: Vec<String>,
    /// Per model: its training seed.
    pub seeds: Vec<u64>,
}

impl SeedGroups {
    /// The frontier label of model `index`: its configuration and its seed.
    pub fn label(&self, index: usize) -> String {
        format!("{}-s{}", self.configurations[index], self.seeds[index])
    }
}

/// The configurations of `models`, each required to hold `required` models of
/// distinct seeds (module docs).
pub fn seed_groups(models: &[FrontierModel], required: usize) -> Result<SeedGroups> {
    if required == 0 {
        return Err(Error::input("--seeds: must be at least 1"));
    }
    // Each model's key (scene, preset, record) and seed; files that lack either
    // cannot be grouped.
    let mut keys = Vec::new();
    let mut seeds = Vec::new();
    for m in models {
        let training = &m.model.training;
        let missing = |what: &str| {
            Error::in_file(
                &m.model.path,
                format!("--seeds: the model file records no {what} (trained before rayvis recorded it); retrain it"),
            )
        };
        let settings = training
            .settings
            .clone()
            .ok_or_else(|| missing("preset record"))?;
        seeds.push(training.seed.ok_or_else(|| missing("training seed"))?);
        let preset = training.preset.clone().unwrap_or_else(|| "model".into());
        keys.push((m.scene.name.clone(), preset, settings));
    }
    let configurations = configuration_labels(&keys);
    for (k, key) in keys.iter().enumerate() {
        if keys[..k].contains(key) {
            continue;
        }
        // The seeds of this configuration, in the models' order.
        let members: Vec<u64> = (0..keys.len())
            .filter(|&j| keys[j] == *key)
            .map(|j| seeds[j])
            .collect();
        let mut distinct = members.clone();
        distinct.sort_unstable();
        distinct.dedup();
        if members.len() != required || distinct.len() != members.len() {
            let listed: Vec<String> = members.iter().map(u64::to_string).collect();
            return Err(Error::input(format!(
                "--seeds {required}: {} / {} has {} model(s) with seeds [{}]; every configuration needs {required} with distinct seeds",
                key.0,
                configurations[k],
                members.len(),
                listed.join(", ")
            )));
        }
    }
    Ok(SeedGroups {
        configurations,
        seeds,
    })
}

/// A label per key: its preset, made file-safe; a second configuration of the
/// same preset on one scene gets `-2`, a third `-3`, ….
fn configuration_labels(keys: &[(String, String, String)]) -> Vec<String> {
    let mut seen: Vec<&(String, String, String)> = Vec::new();
    keys.iter()
        .map(|key| {
            if !seen.contains(&key) {
                seen.push(key);
            }
            let rank = seen
                .iter()
                .filter(|k| k.0 == key.0 && k.1 == key.1)
                .position(|k| *k == key)
                .unwrap_or(0);
            let base = sanitise(&key.1);
            match rank {
                0 => base,
                r => format!("{base}-{}", r + 1),
            }
        })
        .collect()
}

/// The mean and range of one figure over the seeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Spread {
    /// Mean over the seeds.
    pub mean: f64,
    /// Lowest value.
    pub min: f64,
    /// Highest value.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (none when empty).
    pub fn of(values: &[f64]) -> Option<Spread> {
        if values.is_empty() {
            return None;
        }
        Some(Spread {
            mean: values.iter().sum::<f64>() / values.len() as f64,
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// One point of a configuration over its seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SpreadRow {
    /// Scene name.
    pub scene: String,
    /// The configuration's label.
    pub configuration: String,
    /// Kind of point.
    pub kind: PointKind,
    /// Hybrid confidence τ.
    pub confidence: Option<f32>,
    /// The seeds, in the order their models were given.
    pub seeds: Vec<u64>,
    /// Each figure every seed has, by name ([`FIGURES`]).
    pub figures: BTreeMap<String, Spread>,
}

/// A figure of a frontier point.
type Figure = (&'static str, fn(&FrontierRow) -> Option<f64>);

/// The figures spread over seeds, by name (their CSV column stems).
pub const FIGURES: [Figure; 12] = [
    ("min_iou_over_lights", |r| r.min_iou_over_lights),
    ("random_min_iou", |r| r.random_min_iou),
    ("min_iou", |r| r.min_iou),
    ("mean_iou", |r| r.mean_iou),
    ("band_accuracy", |r| r.band_accuracy),
    ("mask_false_negative_rate", |r| r.mask_false_negative_rate),
    ("mask_false_positive_rate", |r| r.mask_false_positive_rate),
    ("flip_shadow", |r| r.flip_shadow),
    ("ns_per_segment", |r| r.ns_per_segment),
    ("ns_per_network_query", |r| r.ns_per_network_query),
    ("traced_fraction", |r| r.traced_fraction),
    ("training_seconds", |r| r.training_seconds),
];

/// The points of each configuration over its seeds: `runs` holds, per model,
/// its configuration, its seed and the rows its evaluation gave (module docs).
pub fn spread_rows(runs: &[(String, u64, Vec<FrontierRow>)]) -> Vec<SpreadRow> {
    // The distinct points, in order of first appearance, a kind's τ increasing.
    let mut points: Vec<(String, String, PointKind, Option<f32>)> = Vec::new();
    for (configuration, _, rows) in runs {
        for row in rows {
            let point = (
                row.scene.clone(),
                configuration.clone(),
                row.kind,
                row.confidence,
            );
            if !points.contains(&point) {
                points.push(point);
            }
        }
    }
    let group = |p: &(String, String, PointKind, Option<f32>)| {
        points
            .iter()
            .position(|q| (&q.0, &q.1, q.2) == (&p.0, &p.1, p.2))
            .unwrap_or(0)
    };
    let mut ordered = points.clone();
    ordered.sort_by(|a, b| {
        let tau = |p: &(String, String, PointKind, Option<f32>)| p.3.unwrap_or(f32::NEG_INFINITY);
        group(a).cmp(&group(b)).then(tau(a).total_cmp(&tau(b)))
    });
    ordered
        .into_iter()
        .map(|(scene, configuration, kind, confidence)| {
            // This point's row in each seed's run.
            let members: Vec<(u64, &FrontierRow)> = runs
                .iter()
                .filter(|run| run.0 == configuration)
                .filter_map(|(_, seed, rows)| {
                    rows.iter()
                        .find(|r| r.scene == scene && r.kind == kind && r.confidence == confidence)
                        .map(|r| (*seed, r))
                })
                .collect();
            let figures = FIGURES
                .iter()
                .filter_map(|&(name, value)| {
                    let values: Option<Vec<f64>> = members.iter().map(|(_, r)| value(r)).collect();
                    Some((name.to_string(), Spread::of(&values?)?))
                })
                .collect();
            SpreadRow {
                scene,
                configuration,
                kind,
                confidence,
                seeds: members.iter().map(|(seed, _)| *seed).collect(),
                figures,
            }
        })
        .collect()
}

/// `frontier_seeds.csv`: one line per point, each figure's mean, min and max.
pub fn spread_csv(rows: &[SpreadRow]) -> String {
    let mut header = vec![
        "scene".to_string(),
        "configuration".into(),
        "kind".into(),
        "confidence".into(),
        "seeds".into(),
    ];
    for (name, _) in FIGURES {
        header.extend(["mean", "min", "max"].map(|s| format!("{name}_{s}")));
    }
    let mut text = header.join(",") + "\n";
    for row in rows {
        let seeds: Vec<String> = row.seeds.iter().map(u64::to_string).collect();
        let mut cells = vec![
            row.scene.clone(),
            row.configuration.clone(),
            row.kind.name().to_string(),
            row.confidence.map(|t| t.to_string()).unwrap_or_default(),
            seeds.join(" "),
        ];
        for (name, _) in FIGURES {
            match row.figures.get(name) {
                Some(s) => cells.extend([s.mean, s.min, s.max].map(|v| v.to_string())),
                None => cells.extend(std::iter::repeat_n(String::new(), 3)),
            }
        }
        let quoted: Vec<String> = cells.iter().map(|c| csv_field(c)).collect();
        text += &(quoted.join(",") + "\n");
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(scene: &str, kind: PointKind, confidence: Option<f32>, iou: f64) -> FrontierRow {
        FrontierRow {
            confidence,
            min_iou_over_lights: Some(iou),
            ns_per_segment: Some(100.0 * iou),
            ..FrontierRow::unmeasured(scene, "", kind)
        }
    }

    #[test]
    fn spread_is_the_mean_and_range_over_seeds_per_point() {
        let runs = vec![
            (
                "accurate".to_string(),
                0,
                vec![
                    row("bunny", PointKind::Network, None, 0.96),
                    row("bunny", PointKind::Hybrid, Some(0.3), 0.99),
                ],
            ),
            (
                "accurate".to_string(),
                1,
                vec![
                    row("bunny", PointKind::Network, None, 0.98),
                    row("bunny", PointKind::Hybrid, Some(0.3), 0.97),
                ],
            ),
            (
                "fast".to_string(),
                0,
                vec![row("bunny", PointKind::Network, None, 0.8)],
            ),
        ];
        let spread = spread_rows(&runs);
        assert_eq!(spread.len(), 3);
        let network = &spread[0];
        assert_eq!(
            (network.kind, network.seeds.clone()),
            (PointKind::Network, vec![0, 1])
        );
        let iou = network.figures["min_iou_over_lights"];
        assert!((iou.mean - 0.97).abs() < 1e-12 && iou.min == 0.96 && iou.max == 0.98);
        assert!((network.figures["ns_per_segment"].mean - 97.0).abs() < 1e-9);
        // A figure no seed has is left out, not averaged as zero.
        assert!(!network.figures.contains_key("flip_shadow"));
        let hybrid = &spread[1];
        assert_eq!(hybrid.confidence, Some(0.3));
        // A kind's points come in increasing τ, whatever the runs' order.
        let mut later = runs.clone();
        later[0]
            .2
            .insert(1, row("bunny", PointKind::Hybrid, Some(0.45), 0.99));
        later[1]
            .2
            .push(row("bunny", PointKind::Hybrid, Some(0.45), 0.99));
        let taus: Vec<Option<f32>> = spread_rows(&later).iter().map(|r| r.confidence).collect();
        assert_eq!(taus, vec![None, Some(0.3), Some(0.45), None]);
        assert_eq!(hybrid.figures["min_iou_over_lights"].min, 0.97);
        assert_eq!(spread[2].configuration, "fast");
        assert_eq!(spread[2].seeds, vec![0]);
        // The CSV: a header and one line per point, three cells per figure.
        let csv = spread_csv(&spread);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[0].split(',').count(), 5 + 3 * FIGURES.len());
        assert!(lines[1].starts_with("bunny,accurate,network,,0 1,0.97"));
    }

    #[test]
    fn labels_tell_configurations_of_one_preset_apart() {
        let key = |scene: &str, preset: &str, record: &str| {
            (scene.to_string(), preset.to_string(), record.to_string())
        };
        let keys = [
            key("bunny", "accurate", "{a}"),
            key("bunny", "accurate", "{b}"),
            key("bunny", "accurate", "{a}"),
            key("torus", "accurate", "{b}"),
        ];
        assert_eq!(
            configuration_labels(&keys),
            vec!["accurate", "accurate-2", "accurate", "accurate"]
        );
    }
}
