//! The report's sections on cost and on the query end: every back end's ns per
//! query on the timing set and on the crossing set, the network alone, the hybrid
//! swept over τ, the network asked from either end of a segment, every back end
//! on the renderer's own segments and the exact mode's renders. Every number
//! comes from the run's [`EvalSummary`].

use super::report::{number, percent, Block, Report};
use super::settings::EvalSettings;
use super::summary::EvalSummary;
use super::timing::{TimedBackend, TimingRow};
use crate::train::calibrate::CalibrationSource;

/// The rows of a timing table.
fn timing_rows(timing: &[TimingRow]) -> Vec<Vec<String>> {
    timing
        .iter()
        .map(|r| {
            vec![
                r.backend.name().to_string(),
                r.confidence.map_or("–".into(), |t| format!("{t}")),
                number(r.ns_per_query),
                number(r.mask_mse),
                r.traced_fraction.map_or("–".into(), percent),
            ]
        })
        .collect()
}

fn timing_header() -> Vec<String> {
    ["back end", "τ", "ns / query", "mask MSE", "traced fraction"]
        .map(String::from)
        .to_vec()
}

/// What accuracy costs in time: both timing tables, the network alone, the hybrid.
pub fn timing_section(report: &mut Report, settings: &EvalSettings, summary: &EvalSummary) {
    let s = report.section("What accuracy costs in time");
    let routing = summary.crossing.routing;
    s.push(Block::Paragraph(format!(
        "Every back end answers the same {} shadow segments (a {}² grid on the ground plane to each of the five \
         sweep lights) in batches of 4096 on the run's thread pool ({} threads); best of {} passes. The error is the \
         fraction of answers that differ from the ground truth's (the MSE of the binary shadow-mask image). The \
         hybrid uses the network where |σ(z) − 0.5| ≥ τ and ray traces the rest. Of these segments the learned \
         back end sends {} to the network, answers {} as visible without it (their line misses the bounding \
         sphere) and ray traces {} (an end inside it): its ns per query below is mostly the cost of skipping.",
        routing.total(),
        settings.timing_resolution,
        rayon::current_num_threads(),
        settings.timing_repeats,
        routing.queried,
        routing.skipped,
        routing.traced,
    )));
    s.push(Block::Table {
        caption: "All segments: ns per query and error, measured in the same run".into(),
        header: timing_header(),
        rows: timing_rows(&summary.timing),
    });
    s.push(Block::Figure {
        source: "error_vs_time.png".into(),
        caption:
            "Shadow-mask error against ns per query (log scale); the hybrid's points run over τ."
                .into(),
    });
    let embree = summary
        .crossing
        .query_ns
        .get(&TimedBackend::Embree)
        .copied();
    s.push(Block::Paragraph(format!(
        "The crossing set: the {} segments the network answers, every back end on them alone. The network by \
         itself (the classifier's batched forward pass, no routing) costs {} ns per query{}.",
        routing.queried,
        number(summary.network_query_ns),
        embree.map_or(String::new(), |e| format!(
            ", against {} ns for Embree on the same segments",
            number(e)
        )),
    )));
    s.push(Block::Table {
        caption: "Crossing set: ns per query and error".into(),
        header: timing_header(),
        rows: timing_rows(&summary.crossing.timing),
    });
    hybrid_table(s, summary);
}

/// The hybrid over τ on the ground masks, with its cost on the crossing set.
fn hybrid_table(s: &mut Vec<Block>, summary: &EvalSummary) {
    s.push(Block::Table {
        caption: "The hybrid over τ on the ground masks (IoU and image-space rates), its silhouette-band accuracy on the per-ray rays, and its ns per query on the crossing set"
            .into(),
        header: [
            "τ",
            "lowest IoU (distance mean)",
            "lowest single light",
            "mean IoU",
            "light leak",
            "phantom",
            "phantom (asked)",
            "band accuracy, narrowest width first",
            "FLIP (shadow), sphere / point light",
            "handed back to tracing",
            "ns / query (crossing)",
        ]
        .map(String::from)
        .to_vec(),
        rows: summary
            .hybrid_sweep
            .iter()
            .map(|p| {
                vec![
                    format!("{}", p.confidence),
                    number(p.min_iou),
                    number(p.min_iou_over_lights),
                    number(p.mean_iou),
                    percent(p.mask_false_negative_rate),
                    percent(p.mask_false_positive_rate),
                    percent(p.mask_false_positive_rate_asked),
                    band_text(&p.band_accuracy),
                    match (p.flip_shadow, p.flip_shadow_hard) {
                        (Some(soft), Some(hard)) => format!("{} / {}", number(soft), number(hard)),
                        _ => "–".into(),
                    },
                    percent(p.handed_back),
                    p.crossing_ns.map_or("–".into(), number),
                ]
            })
            .collect(),
    });
}

/// Band accuracies by width as "a / b / c" in the widths' order (– for none).
fn band_text(bands: &std::collections::BTreeMap<String, f64>) -> String {
    let mut widths: Vec<(&String, &f64)> = bands.iter().collect();
    widths.sort_by(|a, b| {
        let value = |k: &String| k.parse::<f64>().unwrap_or(f64::INFINITY);
        value(a.0).total_cmp(&value(b.0))
    });
    if widths.is_empty() {
        return "–".into();
    }
    widths
        .iter()
        .map(|(_, &accuracy)| percent(accuracy))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// The network asked from the light end against from the shading point.
pub fn query_end_section(report: &mut Report, summary: &EvalSummary) {
    let s = report.section("Which end of the segment the network is asked from");
    let study = &summary.query_end;
    s.push(Block::Paragraph(format!(
        "The learned back end asks the network about the ray from the light end toward the shading point; the \
         thesis's eq. 4.5 asks from the shading point toward the light. On a segment with both ends outside the \
         bounding sphere both rays cross the same chord, so they have the same true answer. On the {} network \
         segments of the ground masks, the two answers differ on {} of them.",
        study.network_segments,
        percent(study.disagreement),
    )));
    let row = |name: &str, end: &super::query_end::EndResult| {
        vec![
            name.to_string(),
            number(end.min_iou),
            number(end.mean_iou),
            percent(end.mask_false_negative_rate),
            percent(end.mask_false_positive_rate),
        ]
    };
    s.push(Block::Table {
        caption: "Ground shadows by query end".into(),
        header: [
            "asked from",
            "lowest IoU",
            "mean IoU",
            "light leak",
            "phantom",
        ]
        .map(String::from)
        .to_vec(),
        rows: vec![
            row("light end (rendering today)", &study.light_end),
            row("shading point (eq. 4.5)", &study.shading_point),
        ],
    });
}

/// What each back end costs on the segments the renderer itself asks, and the
/// exact mode's renders against the truth's.
pub fn renderer_cost_section(report: &mut Report, summary: &EvalSummary) {
    let s = report.section("Cost on the renderer's own segments, and the exact mode");
    let pricing = &summary.segments;
    s.push(Block::Paragraph(format!(
        "The workload: {}. It asks {} shadow segments in {} batches (a ray tracer alone would be handed {} of them; \
         the {} self-shadowing segments are always traced and not priced). Every back end answers the same \
         batches, {} segments a pass, over {} rotated rounds; the figure is the median round, beside the fastest \
         and slowest. Disagreements count answers that differ from {}'s.",
        pricing.workload,
        pricing.segments,
        pricing.batches,
        pricing.tracer_segments,
        pricing.self_shadow_segments,
        pricing.segments_per_pass,
        pricing.rounds,
        pricing.reference,
    )));
    let embree = pricing.ns_per_segment.get(&pricing.reference).copied();
    let rows = pricing
        .ns_per_segment
        .iter()
        .map(|(key, ns)| {
            let spread = pricing.ns_per_segment_spread.get(key);
            vec![
                key.clone(),
                number(*ns),
                spread.map_or("–".into(), |[low, high]| {
                    format!("{}–{}", number(*low), number(*high))
                }),
                embree.map_or("–".into(), |e| format!("{:.2}×", ns / e)),
                pricing
                    .routing
                    .get(key)
                    .map_or("–".into(), |r| percent(r.traced_fraction())),
                pricing
                    .disagreements
                    .get(key)
                    .map_or("–".into(), |d| d.to_string()),
            ]
        })
        .collect();
    s.push(Block::Table {
        caption: "ns per segment on the renderer's workload (the network alone is in ns per network query below)"
            .into(),
        header: ["back end", "ns / segment", "rounds", "× truth", "traced", "disagreements"]
            .map(String::from)
            .to_vec(),
        rows,
    });
    for (key, ns) in &pricing.ns_per_network_query {
        s.push(Block::Paragraph(format!(
            "The network of {key} alone, on the inputs of the segments it answers: {} ns per network query.",
            number(*ns)
        )));
    }
    let exact = &summary.exact;
    s.push(Block::Paragraph(format!(
        "The exact mode trusts the network only where its logit is at most {} (visible) or at least {} (occluded), \
         thresholds fitted on {} fresh Algorithm-1 rays ({}) and checked on {} held-out ones (errors there: {}). Over {} \
         renders of the light sweep ({} pixels), {} pixels differ from the ray-traced render (largest channel \
         difference {}); it ray traced {} of the receiver's segments. Ground-shadow IoU: lowest mean over the \
         distances {}, lowest single light {}; light leak {}, phantom {}.",
        exact.thresholds.visible_at_most,
        exact.thresholds.occluded_at_least,
        exact.calibration.calibration_rays,
        match exact.calibration_source {
            CalibrationSource::ModelFile => "the model file's, from `rayvis calibrate`",
            CalibrationSource::MadeNow => "made for this run; the model file has none for this scene",
        },
        exact.calibration.held_out_rays,
        exact.calibration.held_out_errors,
        exact.renders,
        exact.pixels,
        exact.differing_pixels,
        number(exact.max_pixel_difference),
        percent(exact.traced_fraction),
        number(exact.iou_min),
        number(exact.iou_min_over_lights),
        percent(exact.mask_false_negative_rate),
        percent(exact.mask_false_positive_rate),
    )));
}
