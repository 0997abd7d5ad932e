//! The accuracy–time frontier: every trained model on its scene, with the ray
//! tracers and the hybrid on the same axes (`rayvis frontier`).
//!
//! Contract. [`run_frontier`] evaluates each model with [`evaluate`] on the scene
//! whose content hash its file records (a full report per model under
//! `dir/<scene>/<label>/`), then writes `dir/frontier.csv`, `dir/frontier.json`,
//! one plot per scene `dir/frontier_<scene>.png` (the lowest ground-shadow IoU of
//! a single light outside the bounding sphere against ns per query, log x) and
//! `dir/index.html` ([`super::frontier_page`]); with seeds ([`super::seeds`]),
//! also `dir/frontier_seeds.csv`.
//!
//! One row per point: a model's learned back end (`network`), the same model's
//! hybrid at every τ (`hybrid`), its exact mode (`exact`), and per scene the
//! geometric back ends (`embree`, the ground truth, IoU 1 by definition; `bvh`,
//! its IoU measured). The cost of every point is its ns per segment on the
//! shadow segments of the scene's own renders, answered through the
//! `Visibility` interface as the renderer calls it — routing, network and
//! fallback tracing included ([`super::segment_cost`]) — the median of the
//! rounds, all timed in the model's own run so that ratios are side by side; the
//! network alone is a column of its own. A value not measured for a kind of
//! point, or not recorded in an older model file, is empty in the CSV, `null` in
//! the JSON and "—" in the page.

use super::evaluate::{evaluate, Progress};
use super::frontier_page::{frontier_page, seeds_section, WorstLight};
pub use super::frontier_row::{csv_field, sanitise, FrontierModel, FrontierRow, PointKind};
use super::renderer_cost::MODEL_KEY;
use super::report::number;
use super::seeds::{spread_csv, spread_rows, SeedGroups, SpreadRow};
use super::settings::{Backends, EvalSettings};
use super::summary::EvalSummary;
use super::timing::TimedBackend;
use crate::scene::Scene;
use crate::support::chart::{draw_chart, Chart, Series, SeriesStyle};
use crate::support::output::write_atomically;
use crate::{Error, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Everything a frontier run wrote.
#[derive(Clone, Debug, Serialize)]
pub struct FrontierResult {
    /// Every point, model by model.
    pub rows: Vec<FrontierRow>,
    /// `frontier.csv`.
    pub csv: String,
    /// `frontier.json`.
    pub json: String,
    /// The plots, one per scene.
    pub plots: Vec<String>,
    /// `index.html`.
    pub report: String,
    /// With `--seeds`: every point of every configuration over its seeds.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub spread: Vec<SpreadRow>,
    /// With `--seeds`: `frontier_seeds.csv`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spread_csv: Option<String>,
}

/// A label for each model: its preset, else its run folder, else its file stem;
/// a repeated label within a scene gets `-2`, `-3`, ….
pub fn model_labels(models: &[FrontierModel]) -> Vec<String> {
    let base = |m: &FrontierModel| {
        let path = &m.model.path;
        let folder = path.parent().and_then(|p| p.file_name());
        let name = m.model.training.preset.clone().or_else(|| {
            folder
                .or(path.file_stem())
                .map(|n| n.to_string_lossy().into_owned())
        });
        sanitise(&name.unwrap_or_else(|| "model".into()))
    };
    let mut labels: Vec<String> = Vec::new();
    for (k, m) in models.iter().enumerate() {
        let label = base(m);
        let same = (0..k)
            .filter(|&j| models[j].scene.name == m.scene.name && base(&models[j]) == label)
            .count();
        labels.push(if same == 0 {
            label
        } else {
            format!("{label}-{}", same + 1)
        });
    }
    labels
}

/// Evaluate every model and write the frontier into `dir` (created beforehand);
/// with `seeds` (from [`super::seeds::seed_groups`]), models are labelled by
/// configuration and seed and every point is also spread over the seeds.
pub fn run_frontier(
    models: &[FrontierModel],
    seeds: Option<&SeedGroups>,
    settings: &EvalSettings,
    dir: &Path,
    progress: Progress,
) -> Result<FrontierResult> {
    let labels = match seeds {
        Some(groups) => (0..models.len()).map(|k| groups.label(k)).collect(),
        None => model_labels(models),
    };
    let mut rows = Vec::new();
    let mut runs = Vec::new();
    let mut worst_lights = Vec::new();
    for (index, (entry, label)) in models.iter().zip(&labels).enumerate() {
        let scene = entry.scene;
        progress(&format!(
            "{} / {label}: evaluating {}",
            scene.name,
            entry.model.path.display()
        ));
        let out = dir.join(sanitise(&scene.name)).join(label);
        std::fs::create_dir_all(&out)
            .map_err(|e| Error::in_file(&out, format!("cannot create the folder: {e}")))?;
        let backends = Backends::standard(&scene.geometry)?;
        let summary = evaluate(scene, &entry.model, &backends, settings, &out, &|stage| {
            progress(&format!("  {stage}"))
        })?;
        let mut model_points = model_rows(&summary, label);
        model_points.extend(geometric_rows(&summary));
        if let Some(groups) = seeds {
            let configuration = groups.configurations[index].clone();
            runs.push((configuration, groups.seeds[index], model_points.clone()));
        }
        rows.extend(model_points);
        if let (Some(figure), Some(light)) = (&summary.worst_light_figure, &summary.worst_light) {
            worst_lights.push(WorstLight {
                source: format!("{}/{label}/{}", sanitise(&scene.name), figure.file),
                caption: format!(
                    "{} / {label}: its worst fixed light ({}, IoU {}) — ray traced, learned, compared \
                     (orange light leak, blue phantom shadow).",
                    scene.name,
                    light.label(),
                    number(light.iou)
                ),
            });
        }
    }
    let spread = spread_rows(&runs);
    write_outputs(rows, spread, &worst_lights, dir)
}

/// The key of the evaluated model's `back end` in the segment pricing.
fn model_key(kind: &str) -> String {
    format!("{kind}_{MODEL_KEY}")
}

/// The network point, the hybrid points and the exact point of one model's
/// evaluation.
fn model_rows(summary: &EvalSummary, label: &str) -> Vec<FrontierRow> {
    let pricing = &summary.segments;
    let ns = |key: &str| pricing.ns_per_segment.get(key).copied();
    let traced = |key: &str| pricing.routing.get(key).map(|r| r.traced_fraction());
    let embree_ns = ns(TimedBackend::Embree.name());
    let training = &summary.training;
    let network_key = model_key("neural");
    let base = FrontierRow {
        scene: summary.scene.clone(),
        label: label.to_string(),
        kind: PointKind::Network,
        preset: summary.preset.clone(),
        confidence: None,
        min_iou: Some(summary.iou_min),
        mean_iou: Some(summary.iou_mean),
        min_iou_over_lights: Some(summary.iou_min_over_lights),
        random_min_iou: Some(summary.random_lights.iou_min),
        band_accuracy: summary.band_accuracy.get("0.01").copied(),
        mask_false_negative_rate: Some(summary.mask_false_negative_rate),
        mask_false_positive_rate: Some(summary.mask_false_positive_rate),
        flip_shadow: Some(summary.flip_shadow),
        ns_per_segment: ns(&network_key),
        ns_per_network_query: pricing.ns_per_network_query.get(&network_key).copied(),
        embree_ns,
        handed_back: None,
        traced_fraction: traced(&network_key),
        differing_pixels: None,
        model_bytes: Some(training.model_bytes),
        training_seconds: training.seconds,
        training_samples: training.samples,
        report: Some(summary.report.clone()),
    };
    let hybrid = summary.hybrid_sweep.iter().map(|point| {
        let key = match point.confidence == pricing.hybrid_confidence {
            true => model_key("hybrid"),
            false => format!("{}@{}", model_key("hybrid"), point.confidence),
        };
        FrontierRow {
            kind: PointKind::Hybrid,
            confidence: Some(point.confidence),
            min_iou: Some(point.min_iou),
            mean_iou: Some(point.mean_iou),
            min_iou_over_lights: Some(point.min_iou_over_lights),
            random_min_iou: None,
            band_accuracy: point.band_accuracy.get("0.01").copied(),
            mask_false_negative_rate: Some(point.mask_false_negative_rate),
            mask_false_positive_rate: Some(point.mask_false_positive_rate),
            flip_shadow: point.flip_shadow,
            ns_per_segment: ns(&key),
            ns_per_network_query: None,
            handed_back: Some(point.handed_back),
            traced_fraction: traced(&key),
            ..base.clone()
        }
    });
    let exact = &summary.exact;
    let exact_row = FrontierRow {
        kind: PointKind::Exact,
        min_iou: Some(exact.iou_min),
        mean_iou: None,
        min_iou_over_lights: Some(exact.iou_min_over_lights),
        random_min_iou: None,
        band_accuracy: None,
        mask_false_negative_rate: Some(exact.mask_false_negative_rate),
        mask_false_positive_rate: Some(exact.mask_false_positive_rate),
        flip_shadow: None,
        ns_per_segment: ns(&model_key("exact")),
        ns_per_network_query: None,
        traced_fraction: traced(&model_key("exact")),
        differing_pixels: Some(exact.differing_pixels),
        ..base.clone()
    };
    std::iter::once(base.clone())
        .chain(hybrid)
        .chain(std::iter::once(exact_row))
        .collect()
}

/// Embree and the BVH on the model run's segments.
fn geometric_rows(summary: &EvalSummary) -> Vec<FrontierRow> {
    let pricing = &summary.segments;
    let embree_ns = pricing
        .ns_per_segment
        .get(TimedBackend::Embree.name())
        .copied();
    [
        (PointKind::Embree, TimedBackend::Embree),
        (PointKind::Bvh, TimedBackend::Bvh),
    ]
    .into_iter()
    .filter_map(|(kind, backend)| {
        let ns = pricing.ns_per_segment.get(backend.name()).copied()?;
        // The truth agrees with itself; another tracer's IoU is measured.
        let iou = match kind {
            PointKind::Embree => Some(1.0),
            _ => summary.reference_iou.get(&backend).copied(),
        };
        Some(FrontierRow {
            min_iou: iou,
            mean_iou: iou,
            // The truth agrees with itself at every light; another tracer's
            // random lights are not measured.
            min_iou_over_lights: match kind {
                PointKind::Embree => Some(1.0),
                _ => summary.reference_iou_min_over_lights.get(&backend).copied(),
            },
            random_min_iou: (kind == PointKind::Embree).then_some(1.0),
            ns_per_segment: Some(ns),
            embree_ns,
            ..FrontierRow::unmeasured(&summary.scene, kind.name(), kind)
        })
    })
    .collect()
}

/// The CSV header, in the order of [`csv_cells`].
pub const CSV_HEADER: [&str; 23] = [
    "scene",
    "label",
    "kind",
    "preset",
    "confidence",
    "min_iou",
    "mean_iou",
    "min_iou_over_lights",
    "random_min_iou",
    "band_accuracy_0.01",
    "mask_false_negative_rate",
    "mask_false_positive_rate",
    "flip_shadow",
    "ns_per_segment",
    "ns_per_network_query",
    "embree_ns_same_run",
    "handed_back",
    "traced_fraction",
    "differing_pixels",
    "model_bytes",
    "training_seconds",
    "training_samples",
    "report",
];

/// A row's cells, empty where the value is absent.
pub fn csv_cells(row: &FrontierRow) -> Vec<String> {
    let f = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    let u = |v: Option<u64>| v.map_or(String::new(), |v| v.to_string());
    vec![
        row.scene.clone(),
        row.label.clone(),
        row.kind.name().into(),
        row.preset.clone().unwrap_or_default(),
        row.confidence.map_or(String::new(), |t| format!("{t}")),
        f(row.min_iou),
        f(row.mean_iou),
        f(row.min_iou_over_lights),
        f(row.random_min_iou),
        f(row.band_accuracy),
        f(row.mask_false_negative_rate),
        f(row.mask_false_positive_rate),
        f(row.flip_shadow),
        f(row.ns_per_segment),
        f(row.ns_per_network_query),
        f(row.embree_ns),
        f(row.handed_back),
        f(row.traced_fraction),
        u(row.differing_pixels),
        u(row.model_bytes),
        f(row.training_seconds),
        u(row.training_samples),
        row.report.clone().unwrap_or_default(),
    ]
}

/// The whole CSV text.
pub fn to_csv(rows: &[FrontierRow]) -> String {
    let line = |cells: Vec<String>| {
        let fields: Vec<String> = cells.iter().map(|c| csv_field(c)).collect();
        fields.join(",") + "\n"
    };
    let mut text = line(CSV_HEADER.iter().map(|h| h.to_string()).collect());
    for row in rows {
        text.push_str(&line(csv_cells(row)));
    }
    text
}

/// Write the CSV, the JSON, the plots and the page.
fn write_outputs(
    rows: Vec<FrontierRow>,
    spread: Vec<SpreadRow>,
    worst_lights: &[WorstLight],
    dir: &Path,
) -> Result<FrontierResult> {
    let write_text = |name: &str, text: String| -> Result<String> {
        let path = dir.join(name);
        write_atomically(&path, |file| {
            use std::io::Write;
            file.write_all(text.as_bytes())
                .map_err(|e| Error::in_file(&path, format!("cannot write: {e}")))
        })?;
        Ok(path.display().to_string())
    };
    let csv = write_text("frontier.csv", to_csv(&rows))?;
    let json_text = serde_json::to_string_pretty(&rows).unwrap_or_else(|_| "[]".into());
    let json = write_text("frontier.json", json_text)?;
    let mut plots = Vec::new();
    for scene in scene_names(&rows) {
        let name = format!("frontier_{}.png", sanitise(&scene));
        frontier_plot(&rows, &scene, &dir.join(&name))?;
        plots.push(name);
    }
    let spread_csv = match spread.is_empty() {
        true => None,
        false => Some(write_text("frontier_seeds.csv", spread_csv(&spread))?),
    };
    let mut page = frontier_page(&rows, &plots, worst_lights);
    if !spread.is_empty() {
        seeds_section(&mut page, &spread);
    }
    let report = page.write(dir)?;
    Ok(FrontierResult {
        rows,
        csv,
        json,
        plots,
        report: report.display().to_string(),
        spread,
        spread_csv,
    })
}

/// Scene names in order of first appearance.
fn scene_names(rows: &[FrontierRow]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for row in rows {
        if !names.contains(&row.scene) {
            names.push(row.scene.clone());
        }
    }
    names
}

/// One scene's plot: the lowest single-light IoU against ns per query (log x); one series per
/// model's network, one line per model's hybrid, the geometric back ends.
fn frontier_plot(rows: &[FrontierRow], scene: &str, path: &Path) -> Result<()> {
    let of_scene: Vec<&FrontierRow> = rows.iter().filter(|r| r.scene == scene).collect();
    let point = |r: &FrontierRow| Some((r.ns_per_segment?, r.min_iou_over_lights?));
    let mut series: Vec<Series> = Vec::new();
    let mut labels: Vec<&str> = Vec::new();
    for r in &of_scene {
        if r.kind == PointKind::Network && !labels.contains(&r.label.as_str()) {
            labels.push(&r.label);
        }
    }
    // A model's network point and its hybrid line share one colour.
    for (colour, label) in labels.iter().enumerate() {
        let of = |kind| {
            of_scene
                .iter()
                .filter(move |r| r.label == *label && r.kind == kind)
        };
        let network = of(PointKind::Network).filter_map(|r| point(r)).collect();
        series.push(Series::new(
            format!("{label}: network"),
            network,
            SeriesStyle::Markers,
            colour,
        ));
        let mut hybrid: Vec<(f64, f64)> = of(PointKind::Hybrid).filter_map(|r| point(r)).collect();
        hybrid.sort_by(|a, b| a.0.total_cmp(&b.0));
        series.push(Series::new(
            format!("{label}: hybrid over τ"),
            hybrid,
            SeriesStyle::LineAndMarkers,
            colour,
        ));
        let exact = of(PointKind::Exact).filter_map(|r| point(r)).collect();
        series.push(Series::new(
            format!("{label}: exact mode"),
            exact,
            SeriesStyle::Markers,
            colour,
        ));
    }
    for (offset, kind) in [PointKind::Embree, PointKind::Bvh].into_iter().enumerate() {
        let points: Vec<(f64, f64)> = of_scene
            .iter()
            .filter(|r| r.kind == kind)
            .filter_map(|r| point(r))
            .collect();
        series.push(Series::new(
            kind.name(),
            points,
            SeriesStyle::Markers,
            labels.len() + offset,
        ));
    }
    let chart = Chart {
        title: format!("Accuracy against time — {scene}"),
        x_label: "ns per segment on the scene's own render segments (routing included)".into(),
        y_label: "lowest ground-shadow IoU of a single light".into(),
        log_x: true,
        log_y: false,
        series,
    };
    draw_chart(path, &chart, 720, 440)
}

/// The scene of each model: the one whose content hash the model records.
/// Errors (input) name the model when no scene or several match.
pub fn match_scenes<'a>(
    scenes: &'a [Scene],
    models: &[(PathBuf, String)],
) -> Result<Vec<&'a Scene>> {
    models
        .iter()
        .map(|(path, hash)| {
            let matching: Vec<&Scene> = scenes.iter().filter(|s| &s.content_hash == hash).collect();
            match matching.as_slice() {
                [one] => Ok(*one),
                [] => Err(Error::in_file(
                    path,
                    format!(
                        "--model: trained on no scene given (its scene hash {} matches none of {}); add its --scene",
                        &hash[..hash.len().min(12)],
                        scenes.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(", ")
                    ),
                )),
                [first, ..] => Ok(*first),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_are_quoted_only_when_needed_and_absent_values_are_empty() {
        assert_eq!(csv_field("plain"), "plain");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
        let row = FrontierRow {
            min_iou: Some(1.0),
            mean_iou: Some(1.0),
            random_min_iou: Some(1.0),
            ns_per_segment: Some(25.5),
            embree_ns: Some(25.5),
            ..FrontierRow::unmeasured("s", "l", PointKind::Embree)
        };
        let text = to_csv(&[row]);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0].split(',').count(), CSV_HEADER.len());
        assert_eq!(lines[1], "s,l,embree,,,1,1,,1,,,,,25.5,,25.5,,,,,,,");
    }

    #[test]
    fn labels_and_names_are_file_safe() {
        assert_eq!(sanitise("bunny thesis/1"), "bunny_thesis_1");
        assert_eq!(sanitise("fast-1_a"), "fast-1_a");
    }
}
