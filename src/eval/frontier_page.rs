//! The frontier's page (`index.html` of `rayvis frontier`): the plots, the table
//! of every point, each model's worst light, and with `--seeds` every point over
//! the seeds.
//!
//! Contract. [`frontier_page`] builds the page from what [`super::frontier`]
//! measured; it reads no file and links only figures the frontier folder holds
//! (the plots, and each model's `worst_light.png` in its report folder).

use super::frontier_row::FrontierRow;
use super::report::{number, percent, Block, Report};
use super::seeds::SpreadRow;

/// A model's worst-light figure, as the frontier page links it.
pub struct WorstLight {
    /// Path relative to the frontier folder.
    pub source: String,
    /// The figure's caption.
    pub caption: String,
}

/// `index.html`: the table and the plots.
pub fn frontier_page(
    rows: &[FrontierRow],
    plots: &[String],
    worst_lights: &[WorstLight],
) -> Report {
    let mut report = Report::new("rayvis frontier: what accuracy costs in time");
    let s = report.section("The frontier");
    s.push(Block::Paragraph(
        "Each model on its scene: its learned back end, its hybrid over τ and its exact mode, and Embree and the \
         BVH, each answering the same shadow segments — those the scene's own renders hand the renderer's \
         receiver back end, batch by batch — through the interface the renderer calls, routing, network and \
         fallback tracing included; the median of alternating rounds in the same run. The network alone is a \
         column of its own. IoU is the ground-shadow IoU by light distance (lowest and mean over the \
         distances, each distance a mean over its directions), the lowest of any single light outside the \
         bounding sphere, and the lowest of the random lights; light leak and phantom are image-space rates over the same masks; FLIP is over the soft \
         sweep's shadow regions; differing pixels count the exact mode's sweep renders against the truth's. \
         Each model's full evaluation report is linked in the JSON and CSV."
            .into(),
    ));
    for name in plots {
        s.push(Block::Figure {
            source: name.clone(),
            caption: format!("{name}: lowest single-light IoU against ns per segment (log scale)."),
        });
    }
    let dash = |v: Option<String>| v.unwrap_or_else(|| "—".into());
    s.push(Block::Table {
        caption: "Every point".into(),
        header: [
            "scene",
            "label",
            "kind",
            "τ",
            "lowest IoU (distance mean)",
            "mean IoU",
            "lowest single light",
            "lowest random light",
            "band acc. 0.01",
            "light leak",
            "phantom",
            "FLIP (shadow)",
            "ns / segment",
            "network alone, ns / query",
            "Embree ns / segment",
            "handed back",
            "traced",
            "differing pixels",
            "model bytes",
            "training s",
            "training samples",
        ]
        .map(String::from)
        .to_vec(),
        rows: rows
            .iter()
            .map(|r| {
                vec![
                    r.scene.clone(),
                    r.label.clone(),
                    r.kind.name().into(),
                    dash(r.confidence.map(|t| format!("{t}"))),
                    dash(r.min_iou.map(number)),
                    dash(r.mean_iou.map(number)),
                    dash(r.min_iou_over_lights.map(number)),
                    dash(r.random_min_iou.map(number)),
                    dash(r.band_accuracy.map(percent)),
                    dash(r.mask_false_negative_rate.map(percent)),
                    dash(r.mask_false_positive_rate.map(percent)),
                    dash(r.flip_shadow.map(number)),
                    dash(r.ns_per_segment.map(number)),
                    dash(r.ns_per_network_query.map(number)),
                    dash(r.embree_ns.map(number)),
                    dash(r.handed_back.map(percent)),
                    dash(r.traced_fraction.map(percent)),
                    dash(r.differing_pixels.map(|n| n.to_string())),
                    dash(r.model_bytes.map(|b| b.to_string())),
                    dash(r.training_seconds.map(number)),
                    dash(r.training_samples.map(|n| n.to_string())),
                ]
            })
            .collect(),
    });
    if !worst_lights.is_empty() {
        let s = report.section("The worst light of each model");
        s.push(Block::Paragraph(
            "Each model's lowest-IoU fixed light outside the bounding sphere, its ground masks on a window \
             fitted to the ray-traced shadow."
                .into(),
        ));
        for light in worst_lights {
            s.push(Block::Figure {
                source: light.source.clone(),
                caption: light.caption.clone(),
            });
        }
    }
    report
}

/// The page's section "Over training seeds": mean (lowest–highest) per figure.
pub fn seeds_section(report: &mut Report, spread: &[SpreadRow]) {
    let s = report.section("Over training seeds");
    s.push(Block::Paragraph(
        "Each configuration (scene, preset and its record as run) trained with every seed given: each point's \
         figures as the mean over the seeds and, in brackets, the lowest and highest. The geometric back ends are \
         timed again in every model's run, so their range is the timing's spread. Every value is in \
         frontier_seeds.csv."
            .into(),
    ));
    let figures = [
        ("min_iou_over_lights", "lowest single light"),
        ("random_min_iou", "lowest random light"),
        ("band_accuracy", "band acc. 0.01"),
        ("mask_false_negative_rate", "light leak"),
        ("flip_shadow", "FLIP (shadow)"),
        ("ns_per_segment", "ns / segment"),
        ("traced_fraction", "traced"),
        ("training_seconds", "training s"),
    ];
    let mut header: Vec<String> = ["scene", "configuration", "kind", "τ", "seeds"]
        .map(String::from)
        .to_vec();
    header.extend(figures.iter().map(|(_, title)| title.to_string()));
    let rows = spread
        .iter()
        .map(|r| {
            let seeds: Vec<String> = r.seeds.iter().map(u64::to_string).collect();
            let mut cells = vec![
                r.scene.clone(),
                r.configuration.clone(),
                r.kind.name().into(),
                r.confidence.map_or("—".into(), |t| format!("{t}")),
                seeds.join(", "),
            ];
            cells.extend(figures.iter().map(|(name, _)| match r.figures.get(*name) {
                Some(v) => format!("{} ({}–{})", number(v.mean), number(v.min), number(v.max)),
                None => "—".into(),
            }));
            cells
        })
        .collect();
    s.push(Block::Table {
        caption: "Every point over the seeds: mean (lowest–highest)".into(),
        header,
        rows,
    });
}
