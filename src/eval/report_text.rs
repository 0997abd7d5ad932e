//! The words, tables and figure list of the evaluation report, from the
//! measurements of [`super::evaluate`]. Every number shown comes from the run.

use super::box_projection::WallProjection;
use super::ground::DistanceIou;
use super::per_ray::PerRayAccuracy;
use super::report::{number, Block, Report};
use super::settings::{EvalSettings, ModelInfo};
use super::summary::EvalSummary;
use super::sweep::SweepResult;
use super::timing::TimingRow;
use crate::metrics::{iou, mse};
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

fn percent(value: f64) -> String {
    format!("{:.2} %", 100.0 * value)
}

/// Fill `report` with every section.
pub fn fill(report: &mut Report, m: &Measurements) {
    summary_section(report, m);
    sweep_section(report, m);
    box_projection_section(report, m);
    ground_section(report, m);
    per_ray_section(report, m);
    timing_section(report, m);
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
    let summary = m.summary;
    s.push(Block::Table {
        caption: "Headline numbers".into(),
        header: vec!["measure".into(), "value".into()],
        rows: vec![
            vec![
                "per-ray accuracy (all)".into(),
                percent(m.per_ray.confusion.accuracy()),
            ],
            vec![
                "silhouette-band accuracy".into(),
                percent(summary.silhouette_accuracy),
            ],
            vec!["accuracy elsewhere".into(), percent(summary.other_accuracy)],
            vec![
                "false-negative rate (light leaks)".into(),
                percent(summary.false_negative_rate),
            ],
            vec![
                "false-positive rate (phantom shadow)".into(),
                percent(summary.false_positive_rate),
            ],
            vec![
                "MSE of the renders (mean of hard and soft)".into(),
                number(summary.mse),
            ],
            vec![
                "FLIP of the soft-shadow renders".into(),
                number(summary.flip_soft),
            ],
        ],
    });
}

/// The light sweep (thesis Fig. 5.2): figures and the error of each pair.
fn sweep_section(report: &mut Report, m: &Measurements) {
    let s = report.section("Light sweep (thesis Fig. 5.2)");
    s.push(Block::Paragraph(format!(
        "Point light at p_x ∈ {{{}}}, p_y = {}, p_z = {}, then a sphere light of radius {} of equal power; \
         {} samples per pixel. Rows: ray traced, learned, per-pixel squared error (magma, 0 to the largest \
         error of the sweep), FLIP error (magma, 0 to 1).",
        m.settings.sweep.x_positions.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(", "),
        m.settings.sweep.y,
        m.settings.sweep.z,
        m.settings.sweep.soft_radius,
        m.settings.sweep.spp,
    )));
    s.push(Block::Figure {
        source: m.sweep.hard_figure.clone(),
        caption: format!(
            "Hard shadows, point light; columns left to right p_x = {:?}; exposure {:.3}, sRGB.",
            m.settings.sweep.x_positions, m.sweep.hard_exposure
        ),
    });
    s.push(Block::Figure {
        source: m.sweep.soft_figure.clone(),
        caption: format!(
            "Soft shadows, sphere light of radius {}; exposure {:.3}, sRGB.",
            m.settings.sweep.soft_radius, m.sweep.soft_exposure
        ),
    });
    s.push(Block::Table {
        caption: "Error of each learned render against ray tracing".into(),
        header: vec!["light".into(), "radius".into(), "MSE".into(), "FLIP".into()],
        rows: m
            .sweep
            .rows
            .iter()
            .map(|r| {
                vec![
                    format!("({}, {}, {})", r.light[0], r.light[1], r.light[2]),
                    format!("{}", r.radius),
                    number(r.mse),
                    number(r.flip as f64),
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
         light to each wall point (viridis, 0 = visible to 1 = occluded). Bottom row: ray-traced umbra in grey, \
         the learned umbra (as the neural back end answers it) outlined in red.",
        2.0 * m.settings.box_projection.half_size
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
            "Per wall: IoU of the learned umbra, MSE of the raw output against the traced umbra"
                .into(),
        header: vec![
            "δ".into(),
            "wall".into(),
            "light".into(),
            "IoU".into(),
            "MSE(raw)".into(),
        ],
        rows: m
            .walls
            .iter()
            .map(|w| {
                let learned = w.learned.clone().unwrap_or_default();
                let truth: Vec<f32> = w.traced.iter().map(|&t| t as u8 as f32).collect();
                vec![
                    format!("{}", w.depth),
                    w.wall.label().into(),
                    format!("({:.2}, {:.2}, {:.2})", w.light.x, w.light.y, w.light.z),
                    if learned.len() == w.traced.len() {
                        number(iou(&w.traced, &learned))
                    } else {
                        "–".into()
                    },
                    w.raw
                        .as_ref()
                        .map_or("–".into(), |raw| number(mse(&truth, raw))),
                ]
            })
            .collect(),
    });
}

/// Shadow-mask IoU on the ground plane by light distance.
fn ground_section(report: &mut Report, m: &Measurements) {
    let s = report.section("Shadow-mask IoU by light distance");
    s.push(Block::Paragraph(
        "IoU of the learned shadow mask against the ray-traced one on the ground plane, lights at each distance \
         from the object's centre in six directions (elevations 45° and 70°), averaged. The thesis saw no learned \
         shadow for lights beyond a radius of about 3."
            .into(),
    ));
    s.push(Block::Figure {
        source: "iou_by_distance.png".into(),
        caption: "Mean IoU against light distance.".into(),
    });
    s.push(Block::Table {
        caption: "IoU by distance".into(),
        header: vec![
            "distance".into(),
            "mean IoU".into(),
            "per direction".into(),
            "traced shadow px".into(),
            "learned shadow px".into(),
        ],
        rows: m
            .ious
            .iter()
            .map(|r| {
                vec![
                    format!("{}", r.distance),
                    number(r.iou),
                    r.per_direction
                        .iter()
                        .map(|v| number(*v))
                        .collect::<Vec<_>>()
                        .join(" "),
                    format!("{}", r.traced_shadow_pixels),
                    format!("{}", r.learned_shadow_pixels),
                ]
            })
            .collect(),
    });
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

/// What accuracy costs in time: the timing table and its plot.
fn timing_section(report: &mut Report, m: &Measurements) {
    let s = report.section("What accuracy costs in time");
    s.push(Block::Paragraph(format!(
        "Every back end answers the same {} shadow segments (a {}² grid on the ground plane to each of the five \
         sweep lights) in batches of 4096 on the run's thread pool ({} threads); best of {} passes. The error is the \
         fraction of answers that differ from the ground truth's (the MSE of the binary shadow-mask image). The \
         hybrid uses the network where |σ(z) − 0.5| ≥ τ and ray traces the rest.",
        m.settings.sweep.x_positions.len() as u64 * (m.settings.timing_resolution as u64).pow(2),
        m.settings.timing_resolution,
        rayon::current_num_threads(),
        m.settings.timing_repeats,
    )));
    s.push(Block::Table {
        caption: "ns per query and error, measured in the same run".into(),
        header: vec![
            "back end".into(),
            "τ".into(),
            "ns / query".into(),
            "mask MSE".into(),
            "traced fraction".into(),
        ],
        rows: m
            .timing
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
            .collect(),
    });
    s.push(Block::Figure {
        source: "error_vs_time.png".into(),
        caption:
            "Shadow-mask error against ns per query (log scale); the hybrid's points run over τ."
                .into(),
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
