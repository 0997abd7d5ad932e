//! The words, tables and figure list of the evaluation report, from the
//! measurements of [`super::evaluate`]. Every number shown comes from the run.

use super::box_projection::WallProjection;
use super::ground::DistanceIou;
use super::per_ray::PerRayAccuracy;
use super::report::{number, percent, Block, Report};
use super::report_cost::{query_end_section, renderer_cost_section, timing_section};
use super::report_lights::{elevation_list, per_light_section};
use super::settings::{EvalSettings, ModelInfo};
use super::summary::EvalSummary;
use super::sweep::SweepResult;
use super::timing::TimingRow;
use crate::metrics::iou;
use crate::render::effects::EffectPlan;
use crate::scene::Scene;

/// Everything the report shows.
pub struct Measurements<'a> {
    /// The scene (camera possibly resized).
    pub scene: &'a Scene,
    /// The model.
    pub model: &'a ModelInfo,
    /// The settings of the run.
    pub settings: &'a EvalSettings,
    /// Per-ray accuracy.
    pub per_ray: &'a PerRayAccuracy,
    /// Box projection results.
    pub walls: &'a [WallProjection],
    /// Box projection figures per depth.
    pub box_figures: &'a [(f32, String)],
    /// IoU by distance.
    pub ious: &'a [DistanceIou],
    /// The light sweep.
    pub sweep: &'a SweepResult,
    /// Timing rows.
    pub timing: &'a [TimingRow],
    /// Figures copied from the model's run folder.
    pub model_figures: &'a [(String, String)],
    /// The summary (the `--json` record).
    pub summary: &'a EvalSummary,
}

/// Fill `report` with every section.
pub fn fill(report: &mut Report, m: &Measurements) {
    summary_section(report, m);
    sweep_section(report, m);
    box_projection_section(report, m);
    ground_section(report, m);
    per_light_section(report, m.settings, m.summary);
    per_ray_section(report, m);
    timing_section(report, m.settings, m.summary);
    renderer_cost_section(report, m.summary);
    query_end_section(report, m.summary);
    model_section(report, m);
    provenance_section(report, m);
}

/// The summary: what was compared and the headline numbers.
fn summary_section(report: &mut Report, m: &Measurements) {
    let s = report.section("Summary");
    s.push(Block::Paragraph(format!(
        "Scene {} ({} triangles, {} spheres), model {}. Ground truth: {} ray tracing. \
         Learned shadows answer the segments that leave the receiver; segments that leave the \
         occluder itself (self-shadowing) are ray traced (thesis §6.2.1).",
        m.scene.name,
        m.scene.geometry.triangle_count(),
        m.scene.geometry.spheres.len(),
        m.model.path.display(),
        m.timing.first().map_or("embree", |r| r.backend.name()),
    )));
    s.push(Block::Table {
        caption: "Headline numbers".into(),
        header: vec!["measure".into(), "value".into()],
        rows: headline_rows(m.summary),
    });
}

/// The headline table: image-space shadow errors first, per-ray figures after.
fn headline_rows(summary: &EvalSummary) -> Vec<Vec<String>> {
    let row = |name: &str, value: String| vec![name.to_string(), value];
    let worst = summary
        .worst_light
        .as_ref()
        .map_or_else(|| "–".into(), |l| l.label());
    let mut rows = vec![
        row(
            "ground-shadow IoU, lowest over single lights outside the bounding sphere",
            number(summary.iou_min_over_lights),
        ),
        row("the worst light", worst),
        row(
            "ground-shadow IoU, lowest over random lights",
            number(summary.random_lights.iou_min),
        ),
        row(
            "ground-shadow IoU, lowest over distances (mean over directions)",
            number(summary.iou_min),
        ),
        row(
            "ground-shadow IoU, mean over distances",
            number(summary.iou_mean),
        ),
        row(
            "light leak (image space: lit pixels of the traced shadow)",
            percent(summary.mask_false_negative_rate),
        ),
        row(
            "phantom shadow (image space)",
            percent(summary.mask_false_positive_rate),
        ),
        row(
            "phantom shadow (pixels the network is asked about)",
            percent(summary.mask_false_positive_rate_asked),
        ),
        row(
            "light leak outside the bounding sphere",
            percent(summary.mask_outside_sphere.leak),
        ),
    ];
    for (width, accuracy) in &summary.band_accuracy {
        rows.push(row(
            &format!("silhouette-band accuracy at {width} rad"),
            percent(*accuracy),
        ));
    }
    rows.extend([
        row("accuracy elsewhere", percent(summary.other_accuracy)),
        row("per-ray accuracy (all)", percent(summary.accuracy)),
        row(
            "per-ray false-negative rate",
            percent(summary.false_negative_rate),
        ),
        row(
            "per-ray false-positive rate",
            percent(summary.false_positive_rate),
        ),
        row(
            "FLIP of the soft-shadow renders, shadow region",
            number(summary.flip_shadow),
        ),
        row(
            "FLIP of the soft-shadow renders, whole frame",
            number(summary.flip_soft),
        ),
        row(
            "MSE of the renders (mean of hard and soft)",
            number(summary.mse),
        ),
        row(
            "ns per network query (classifier alone)",
            number(summary.network_query_ns),
        ),
        row(
            "preset",
            summary.preset.clone().unwrap_or_else(|| "—".into()),
        ),
    ]);
    rows
}

/// The light sweep (thesis Fig. 5.2): figures and the error of each pair.
fn sweep_section(report: &mut Report, m: &Measurements) {
    let s = report.section("Light sweep (thesis Fig. 5.2)");
    s.push(Block::Paragraph(format!(
        "Point light at p_x ∈ {{{}}}, p_y = {}, p_z = {}, then a sphere light of radius {} of equal power; \
         {} samples per pixel. Rows: ray traced, learned, per-pixel squared error (magma, 0 to the largest \
         error of the light type), FLIP error (magma, 0 to 1). Each pair is shown, and its FLIP measured, at its own \
         exposure (0.85 over the 99th percentile of its ray-traced render). The shadow region of a pair is the \
         receiver pixels within {} pixels of a pixel in shadow in either render; its MSE and FLIP are not diluted by \
         the pixels no shadow touches.",
        m.settings.sweep.x_positions.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(", "),
        m.settings.sweep.y,
        m.settings.sweep.z,
        m.settings.sweep.soft_radius,
        m.settings.sweep.spp,
        m.settings.sweep.shadow_dilation,
    )));
    s.push(Block::Figure {
        source: m.sweep.hard_figure.clone(),
        caption: format!(
            "Hard shadows, point light; columns left to right p_x = {:?}; sRGB.",
            m.settings.sweep.x_positions
        ),
    });
    s.push(Block::Figure {
        source: m.sweep.soft_figure.clone(),
        caption: format!(
            "Soft shadows, sphere light of radius {}; sRGB.",
            m.settings.sweep.soft_radius
        ),
    });
    s.push(Block::Table {
        caption: "Error of each learned render against ray tracing".into(),
        header: [
            "light",
            "radius",
            "exposure",
            "MSE",
            "FLIP",
            "shadow px",
            "MSE (shadow)",
            "FLIP (shadow)",
        ]
        .map(String::from)
        .to_vec(),
        rows: m
            .sweep
            .rows
            .iter()
            .map(|r| {
                vec![
                    format!("({}, {}, {})", r.light[0], r.light[1], r.light[2]),
                    format!("{}", r.radius),
                    number(r.exposure as f64),
                    number(r.mse),
                    number(r.flip as f64),
                    format!("{}", r.shadow_pixels),
                    number(r.mse_shadow),
                    number(r.flip_shadow),
                ]
            })
            .collect(),
    });
}

/// The box projection (thesis §4.3.3): figures and per-wall IoU and MSE.
fn box_projection_section(report: &mut Report, m: &Measurements) {
    let s = report.section("Box projection (thesis §4.3.3)");
    s.push(Block::Paragraph(format!(
        "Shadows on the six inner walls of a {0}×{0}×{0} box, light on the axis opposite each wall at light \
         depth δ (eq. 4.6) from the object's bounding box. Top row: raw network output σ(z) for the ray from the \
         light to each wall point (viridis, 0 = visible to 1 = occluded), as the thesis shows it. Middle row: σ(z) \
         only where rendering asks the network ({1} of the wall pixels; grey elsewhere: those segments miss the \
         bounding sphere and are visible without the network, or have an end inside it and are traced). Bottom \
         row: ray-traced umbra in grey, the learned umbra (as the neural back end answers it) outlined in red. \
         Raw-output MSE against the traced umbra, mean over walls: {2} over every pixel, {3} over the asked ones.",
        2.0 * m.settings.box_projection.half_size,
        percent(m.summary.box_projection_mse.asked_fraction),
        number(m.summary.box_projection_mse.all),
        number(m.summary.box_projection_mse.asked),
    )));
    for (depth, name) in m.box_figures {
        s.push(Block::Figure {
            source: name.clone(),
            caption: format!(
                "δ = {depth}; columns: floor z−, ceiling z+, wall x−, wall x+, wall y−, wall y+."
            ),
        });
    }
    s.push(Block::Table {
        caption:
            "Per wall: IoU of the learned umbra, MSE of the raw output against the traced umbra (all pixels, asked pixels)"
                .into(),
        header: ["δ", "wall", "light", "IoU", "MSE(raw)", "asked px", "MSE(raw, asked)"]
            .map(String::from)
            .to_vec(),
        rows: m.walls.iter().map(wall_row).collect(),
    });
}

/// One wall's row of the box-projection table.
fn wall_row(w: &WallProjection) -> Vec<String> {
    let learned = w.learned.clone().unwrap_or_default();
    let dash = || "–".to_string();
    vec![
        format!("{}", w.depth),
        w.wall.label().into(),
        format!("({:.2}, {:.2}, {:.2})", w.light.x, w.light.y, w.light.z),
        if learned.len() == w.traced.len() {
            number(iou(&w.traced, &learned))
        } else {
            dash()
        },
        w.raw_mse().map_or_else(dash, number),
        w.asked_pixels().map_or_else(dash, |n| n.to_string()),
        w.asked_mse().map_or_else(dash, number),
    ]
}

/// Shadow-mask IoU on the ground plane by light distance.
fn ground_section(report: &mut Report, m: &Measurements) {
    let s = report.section("Shadow-mask IoU by light distance");
    s.push(Block::Paragraph(format!(
        "IoU of the learned shadow mask against the ray-traced one on the ground plane, lights at each distance \
         from the object's centre in {} directions (elevations {}), averaged over the directions (the next \
         section takes the minimum over single lights instead). The thesis saw no learned \
         shadow for lights beyond a radius of about 3. Light leak and phantom are image-space rates over the same \
         masks (the fraction of traced shadow pixels the learned mask lights, and of lit pixels it darkens). The \
         last three columns say how the learned back end answered the distance's segments: by the network, as \
         visible without it (the line misses the bounding sphere), or by ray tracing (an end inside the bounding \
         sphere), so that no IoU is propped up by tracing unnoticed.",
        m.settings.directions.len(),
        elevation_list(&m.settings.directions),
    )));
    s.push(Block::Figure {
        source: "iou_by_distance.png".into(),
        caption: "Mean and lowest single-light IoU against light distance.".into(),
    });
    s.push(Block::Table {
        caption: "IoU by distance".into(),
        header: [
            "distance",
            "mean IoU",
            "per direction",
            "traced shadow px",
            "learned shadow px",
            "light leak",
            "phantom",
            "network",
            "skipped",
            "traced",
        ]
        .map(String::from)
        .to_vec(),
        rows: m.ious.iter().map(distance_row).collect(),
    });
}

/// One distance's row of the IoU table.
fn distance_row(r: &DistanceIou) -> Vec<String> {
    let per_direction: Vec<String> = r.per_direction.iter().map(|v| number(*v)).collect();
    vec![
        format!("{}", r.distance),
        number(r.iou),
        per_direction.join(" "),
        format!("{}", r.traced_shadow_pixels),
        format!("{}", r.learned_shadow_pixels),
        percent(r.confusion.false_negative_rate()),
        percent(r.confusion.false_positive_rate()),
        format!("{}", r.routing.queried),
        format!("{}", r.routing.skipped),
        format!("{}", r.routing.traced),
    ]
}

/// Per-ray accuracy, the confusion matrix and the class distribution.
fn per_ray_section(report: &mut Report, m: &Measurements) {
    let s = report.section(
        "Per-ray accuracy, confusion matrix and class distribution (thesis Fig. 6.1, 6.2)",
    );
    let c = &m.per_ray.confusion;
    let n = c.normalised();
    s.push(Block::Paragraph(format!(
        "{} fresh Algorithm-1 rays (evaluation stream, seed {}), labelled by ray tracing. A ray is in the \
         silhouette band when turning it by {:.3}° toward any of 8 directions changes its label; {} rays ({}) are.",
        m.per_ray.rays,
        m.settings.seed,
        m.per_ray.band_angle.to_degrees(),
        m.per_ray.band_rays,
        percent(m.per_ray.band_rays as f64 / m.per_ray.rays.max(1) as f64),
    )));
    s.push(Block::Table {
        caption: "Accuracy by region".into(),
        header: vec![
            "rays".into(),
            "count".into(),
            "accuracy".into(),
            "false-negative rate".into(),
            "false-positive rate".into(),
        ],
        rows: [
            ("silhouette band", &m.per_ray.band),
            ("elsewhere", &m.per_ray.other),
            ("all", c),
        ]
        .iter()
        .map(|(name, k)| {
            vec![
                name.to_string(),
                format!("{}", k.total()),
                percent(k.accuracy()),
                percent(k.false_negative_rate()),
                percent(k.false_positive_rate()),
            ]
        })
        .collect(),
    });
    s.push(Block::Table {
        caption: "Normalised confusion matrix (rows: truth; columns: prediction)".into(),
        header: vec![
            "truth \\ predicted".into(),
            "visible".into(),
            "occluded".into(),
        ],
        rows: vec![
            vec!["visible".into(), number(n[0][0]), number(n[0][1])],
            vec!["occluded".into(), number(n[1][0]), number(n[1][1])],
        ],
    });
    s.push(Block::Figure {
        source: "confusion.png".into(),
        caption: "The same matrix in magma (0 dark to 1 light): top row truth visible, bottom row truth occluded; left column predicted visible.".into(),
    });
    band_tables(s, m.per_ray);
    let d = c.class_distribution();
    s.push(Block::Table {
        caption: "Class distribution of the evaluation rays".into(),
        header: vec!["class".into(), "fraction".into()],
        rows: vec![
            vec!["visible (y = 0)".into(), percent(d[0])],
            vec!["occluded (y = 1)".into(), percent(d[1])],
        ],
    });
}

/// The silhouette band at every width, and accuracy by radius band.
fn band_tables(s: &mut Vec<Block>, per_ray: &PerRayAccuracy) {
    s.push(Block::Table {
        caption: "The silhouette band at several widths (the same rays)".into(),
        header: [
            "band width (rad)",
            "band rays",
            "band accuracy",
            "accuracy elsewhere",
        ]
        .map(String::from)
        .to_vec(),
        rows: per_ray
            .widths
            .iter()
            .map(|w| {
                vec![
                    format!("{}", w.angle),
                    format!("{}", w.band.total()),
                    percent(w.band.accuracy()),
                    percent(w.other.accuracy()),
                ]
            })
            .collect(),
    });
    s.push(Block::Table {
        caption: format!(
            "By radius band of the ray's start |p| (silhouette band at {} rad)",
            per_ray.band_angle
        ),
        header: ["|p|", "rays", "accuracy", "band rays", "band accuracy"]
            .map(String::from)
            .to_vec(),
        rows: per_ray
            .by_radius
            .iter()
            .map(|r| {
                vec![
                    format!("[{}, {})", r.from, r.to),
                    format!("{}", r.all.total()),
                    percent(r.all.accuracy()),
                    format!("{}", r.band.total()),
                    percent(r.band.accuracy()),
                ]
            })
            .collect(),
    });
}

/// The model: its metadata and the figures of its training run.
fn model_section(report: &mut Report, m: &Measurements) {
    let s = report.section("The model");
    let mut rows = vec![vec!["file".into(), m.model.path.display().to_string()]];
    rows.extend(
        m.model
            .metadata
            .iter()
            .map(|(k, v)| vec![k.clone(), v.clone()]),
    );
    s.push(Block::Table {
        caption: "Model metadata".into(),
        header: vec!["key".into(), "value".into()],
        rows,
    });
    if m.model_figures.is_empty() {
        s.push(Block::Paragraph(
            "No training curves or confusion matrix were found beside the model (its run folder has no PNG).".into(),
        ));
    }
    for (name, caption) in m.model_figures {
        s.push(Block::Figure {
            source: name.clone(),
            caption: caption.clone(),
        });
    }
}

/// How the report was made: command, versions, seed, effect plan.
fn provenance_section(report: &mut Report, m: &Measurements) {
    let s = report.section("How this was made");
    let mut plan = EffectPlan::for_scene(m.scene).lines();
    plan.push("learned visibility: receiver segments → network; occluder segments (self-shadowing) → ray traced".into());
    s.push(Block::Code(format!(
        "command: {}\nrayvis {}\nFLIP: nv-flip (NVIDIA reference implementation, LDR, default viewing conditions)\nscene hash: {}\nseed: {}\nthreads: {}\n\neffect plan:\n  {}",
        m.settings.command_line,
        env!("CARGO_PKG_VERSION"),
        m.scene.content_hash,
        m.settings.seed,
        rayon::current_num_threads(),
        plan.join("\n  "),
    )));
}
