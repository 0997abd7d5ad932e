//! The report's section on single lights: the fixed lights' IoU as a grid of
//! distance × elevation (the minimum over each cell's azimuths), the worst light
//! named, leak and phantom per distance, and the random lights one by one. Every
//! number comes from the run's [`EvalSummary`].

use super::per_light::LightEntry;
use super::report::{number, percent, Block, Report};
use super::settings::EvalSettings;
use super::summary::EvalSummary;

/// The section "Shadow-mask IoU per light".
pub fn per_light_section(report: &mut Report, settings: &EvalSettings, summary: &EvalSummary) {
    let s = report.section("Shadow-mask IoU per light");
    s.push(Block::Paragraph(format!(
        "Every light on its own: IoU of the learned ground-shadow mask against the ray-traced one, on a \
         ±{} square at {} × {} samples. The headline is the lowest IoU over the lights outside the bounding \
         sphere ({}; mean {}); a light at distance 1 is moved just outside the bounding sphere and reported \
         apart, since the network's training region starts there. The per-distance means of the previous \
         section can hide one bad light; this minimum cannot. The clipped share is the part of a light's traced \
         shadow, on a square twice as large, that falls outside the evaluated square (\"unbounded\": it reaches \
         that square's border too, as the shadow of a light below the object's top does).",
        settings.ground_extent,
        settings.ground_resolution,
        settings.ground_resolution,
        number(summary.iou_min_over_lights),
        number(summary.iou_mean_over_lights),
    )));
    if let Some(worst) = &summary.worst_light {
        s.push(Block::Paragraph(format!(
            "Worst fixed light: {} — IoU {}, light leak {}, phantom {} ({} over the asked pixels), clipped share {}.",
            worst.label(),
            number(worst.iou),
            percent(worst.leak),
            percent(worst.phantom),
            percent(worst.phantom_asked),
            clipped(worst),
        )));
        if let Some(figure) = &summary.worst_light_figure {
            s.push(Block::Figure {
                source: figure.file.clone(),
                caption: format!(
                    "The worst fixed light ({}), on a window of half size {} fitted to its ray-traced shadow, at \
                     {} × {} samples: ray traced, learned, and the two compared (dark grey shadow in both, orange \
                     light leak, blue phantom shadow). IoU on this window {} (on the evaluated square {}).",
                    worst.label(),
                    number(figure.window.half_size as f64),
                    figure.resolution,
                    figure.resolution,
                    number(figure.window_iou),
                    number(worst.iou),
                ),
            });
        }
    }
    s.push(grid_table(&summary.iou_by_light));
    s.push(distance_table(summary));
    random_lights_blocks(s, summary);
}

/// The clipped share of a light as text.
fn clipped(light: &LightEntry) -> String {
    let share = percent(light.clipped_share);
    if light.shadow_unbounded {
        format!("≥ {share} (unbounded)")
    } else {
        share
    }
}

/// Distinct values of `values` in increasing order (within 10⁻⁴).
fn distinct(values: impl Iterator<Item = f32>) -> Vec<f32> {
    let mut sorted: Vec<f32> = values.collect();
    sorted.sort_by(f32::total_cmp);
    sorted.dedup_by(|a, b| (*a - *b).abs() < 1e-4);
    sorted
}

/// Distance × elevation: the lowest IoU over each cell's azimuths, with the
/// largest clipped share of the cell.
fn grid_table(lights: &[LightEntry]) -> Block {
    let elevations = distinct(lights.iter().map(|l| l.elevation));
    let distances = distinct(lights.iter().map(|l| l.distance));
    let mut header = vec!["distance".to_string()];
    header.extend(elevations.iter().map(|e| format!("elevation {e}°")));
    let rows = distances
        .iter()
        .map(|&d| {
            let mut row = vec![format!("{d}")];
            for &e in &elevations {
                let cell: Vec<&LightEntry> = lights
                    .iter()
                    .filter(|l| (l.distance - d).abs() < 1e-4 && (l.elevation - e).abs() < 1e-4)
                    .collect();
                let lowest = cell.iter().map(|l| l.iou).fold(f64::INFINITY, f64::min);
                let clip = cell.iter().map(|l| l.clipped_share).fold(0.0, f64::max);
                row.push(if cell.is_empty() {
                    "–".into()
                } else if clip > 0.0 {
                    format!("{} (clipped {})", number(lowest), percent(clip))
                } else {
                    number(lowest)
                });
            }
            row
        })
        .collect();
    Block::Table {
        caption: "Lowest IoU over the azimuths of each distance and elevation (largest clipped share in brackets)"
            .into(),
        header,
        rows,
    }
}

/// Leak and phantom per distance, and over the distances outside the sphere.
fn distance_table(summary: &EvalSummary) -> Block {
    let mut rows: Vec<Vec<String>> = summary
        .mask_by_distance
        .iter()
        .map(|(distance, rates)| {
            vec![
                distance.clone(),
                percent(rates.leak),
                percent(rates.phantom),
                percent(rates.phantom_asked),
            ]
        })
        .collect();
    // BTreeMap order is textual; sort the rows by the distance's value.
    rows.sort_by(|a, b| {
        let value = |r: &Vec<String>| r[0].parse::<f64>().unwrap_or(f64::INFINITY);
        value(a).total_cmp(&value(b))
    });
    let outside = &summary.mask_outside_sphere;
    rows.push(vec![
        "outside the bounding sphere".into(),
        percent(outside.leak),
        percent(outside.phantom),
        percent(outside.phantom_asked),
    ]);
    Block::Table {
        caption: "Light leak and phantom per distance (phantom over every lit pixel, and over the lit pixels the network is asked about)"
            .into(),
        header: ["distance", "light leak", "phantom", "phantom (asked)"]
            .map(String::from)
            .to_vec(),
        rows,
    }
}

/// The random lights: what they are, the worst one, and every light.
fn random_lights_blocks(s: &mut Vec<Block>, summary: &EvalSummary) {
    let random = &summary.random_lights;
    s.push(Block::Paragraph(format!(
        "{} random lights that no training run, preset or threshold ever saw: centres uniform in the training \
         shell above the plane, sphere radius uniform in [0, {}], each sphere light measured at {} points of its \
         surface. Lowest IoU {}, mean {}; light leak mean {}, largest {}. Worst: {}.",
        random.count,
        random.max_radius,
        random.samples_per_light,
        number(random.iou_min),
        number(random.iou_mean),
        percent(random.leak_mean),
        percent(random.leak_max),
        random
            .worst_light
            .as_ref()
            .map_or_else(|| "–".into(), LightEntry::label),
    )));
    s.push(Block::Table {
        caption: "Random lights".into(),
        header: [
            "centre",
            "distance",
            "elevation",
            "radius",
            "IoU",
            "light leak",
            "phantom (asked)",
            "clipped",
        ]
        .map(String::from)
        .to_vec(),
        rows: random
            .lights
            .iter()
            .map(|l| {
                vec![
                    format!(
                        "({:.2}, {:.2}, {:.2})",
                        l.position[0], l.position[1], l.position[2]
                    ),
                    format!("{:.2}", l.distance),
                    format!("{:.0}°", l.elevation),
                    format!("{:.2}", l.radius),
                    number(l.iou),
                    percent(l.leak),
                    percent(l.phantom_asked),
                    clipped(l),
                ]
            })
            .collect(),
    });
}

/// The distinct elevations of `directions` as text ("15°, 30°, 45° and 70°").
pub fn elevation_list(directions: &[(f32, f32)]) -> String {
    let names: Vec<String> = distinct(directions.iter().map(|d| d.0))
        .iter()
        .map(|e| format!("{e}°"))
        .collect();
    match names.split_last() {
        None => String::new(),
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} and {last}", rest.join(", ")),
    }
}
