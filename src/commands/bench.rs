//! `rayvis bench [SCENE...]`: throughput of every stage on fixed, seeded query
//! sets, measured side by side in one run so that the ratios are meaningful on a
//! noisy machine (absolute numbers are not: compare only within one run).
//!
//! Sections, per scene: the geometric back ends on one thread (Embree single rays,
//! 8- and 16-wide packets, streams, the BVH); the dataset generator against Embree's
//! plain occlusion rate on the same rays and threads; the cost per query on
//! Algorithm-1 rays (unbounded, incoherent: the dataset's workload, not a
//! renderer's) of Embree, the BVH and each built-in preset's network in batched
//! inference (untrained weights: the cost does not depend on their values); the
//! **shadow segments of the scene's own renders** ([`SegmentWorkload`]: its
//! camera, its lights as given and soft, 4 spp) answered through the
//! `Visibility` interface as the renderer calls it, by Embree, the BVH and each
//! trained model given with `--model NAME=PATH` (its learned back end with
//! routing and fallback tracing, its hybrid, and its exact mode with the model
//! file's calibration for this scene or one made on the spot), priced in rotated rounds
//! ([`crate::eval::segment_cost`]); the renderer's camera samples per second with
//! the scene's light made soft (radius 0.5) at 4 spp. Without `--model` the
//! segment section prices the geometric back ends only and says so. With
//! `--profile`, each model's query is also split into its stages on the same
//! segments, beside its roofline ([`crate::eval::inference_profile`], keyed by
//! the model's name under the segment section's `profile`). The `--json`
//! object is [`BenchSummary`].
//!
//! The multi-threaded sections measure against the build's ground-truth back end
//! ([`Backend::ground_truth`]: Embree, or the BVH in a build without Embree),
//! named in `threaded.reference`; Embree's fields are then `null`.

use super::bench_dataset::{dataset_rates, print_label_paths};
use super::bench_ladder::{ladder, ladder_chart, Ladder, LadderRung};
use crate::accel::bvh::Bvh;
use crate::accel::{build_backend, Backend, Tracer};
use crate::commands::common::{model_file, print_json, SceneArgs};
use crate::crosscheck::{algorithm1_rays, measure_backends, BackendThroughput};
use crate::dataset::write::measure_occlusion_rate;
use crate::eval::inference_profile::{print_profile, profile_model, ModelProfile, ProfileSettings};
use crate::eval::roofline::CacheHierarchy;
use crate::eval::segment_cost::{price_segments, PricedModel, PricingSettings, SegmentPricing};
use crate::eval::segment_workload::SegmentWorkload;
use crate::geometry::Ray;
use crate::nn::file::ModelMetadata;
use crate::nn::model::Model;
use crate::nn::network::Network;
use crate::nn::preset::{Preset, PresetName};
use crate::render::{render, RenderOptions, ShadowBackends};
use crate::scene::{with_radius, Scene};
use crate::support::threads::with_threads;
use crate::train::calibrate::{calibration_for, CalibrationSettings};
use crate::visibility::hybrid::validate_confidence;
use crate::visibility::Visibility;
use crate::{Error, Result};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Arguments of `rayvis bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenes to measure (default: scenes/bunny.toml).
    pub scenes: Vec<PathBuf>,
    /// Algorithm-1 rays per measurement.
    #[arg(long, default_value_t = 1_000_000)]
    pub rays: usize,
    /// Threads for the multi-threaded sections (0 = all cores).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Repetitions per measurement (the best is kept).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Skip the render section.
    #[arg(long)]
    pub no_render: bool,
    /// A trained model to price on the renderer's segments, as NAME=PATH (a
    /// model file or a training run folder); repeat for several. Its keys are
    /// `neural_NAME` and `hybrid_NAME`.
    #[arg(long = "model", value_name = "NAME=PATH", value_parser = parse_named_model)]
    pub models: Vec<(String, PathBuf)>,
    /// The hybrid's confidence τ in the segment section.
    #[arg(long, default_value_t = 0.3)]
    pub confidence: f32,
    /// Timed rounds of the segment section (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub segment_rounds: usize,
    /// Skip the segment section.
    #[arg(long)]
    pub no_segments: bool,
    /// Split each `--model`'s network query into its stages (routing, encoding,
    /// each layer) on the segment section's segments, with its roofline.
    #[arg(long)]
    pub profile: bool,
    /// Draw the complexity ladder (ns per segment against triangles, every
    /// back end, log-log) of the scenes given into this PNG.
    #[arg(long, value_name = "OUT.png")]
    pub ladder_plot: Option<PathBuf>,
    /// Replace an existing `--ladder-plot` file.
    #[arg(long)]
    pub force: bool,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene: SceneArgs,
}

/// The `--json` object of `rayvis bench`.
#[derive(Clone, Debug, Serialize)]
pub struct BenchSummary {
    /// Threads of the multi-threaded sections.
    pub threads: usize,
    /// Algorithm-1 rays per measurement.
    pub rays: usize,
    /// One entry per scene, in the order given.
    pub scenes: Vec<SceneBench>,
    /// The scenes' segment prices against their triangle counts, with each
    /// back end's crossing of the reference (`null` without the segment
    /// section or with fewer than two scenes).
    pub ladder: Option<Ladder>,
}

/// Every measurement of one scene.
#[derive(Clone, Debug, Serialize)]
pub struct SceneBench {
    /// The scene file.
    pub scene: String,
    /// Triangles of its occluder.
    pub triangles: usize,
    /// The geometric back ends on one thread.
    pub backends_one_thread: BackendThroughput,
    /// The multi-threaded sections.
    pub threaded: ThreadedBench,
    /// The renderer's own shadow segments, priced (`null` with `--no-segments`).
    pub segments: Option<SegmentBench>,
}

/// The segment section of one scene: the pricing and the models it priced.
#[derive(Clone, Debug, Serialize)]
pub struct SegmentBench {
    /// Every figure (`ns_per_segment` keyed `embree`, `bvh`, `neural_<NAME>`,
    /// `hybrid_<NAME>`, …).
    #[serde(flatten)]
    pub pricing: SegmentPricing,
    /// The trained models priced, in the order given.
    pub models: Vec<BenchModel>,
    /// Why no learned back end is priced, when none is.
    pub note: Option<String>,
    /// With `--profile`: each model's stage split and roofline, by its `NAME`.
    pub profile: Option<BTreeMap<String, ModelProfile>>,
}

/// A trained model of the segment section.
#[derive(Clone, Debug, Serialize)]
pub struct BenchModel {
    /// Its `NAME`.
    pub name: String,
    /// The model file.
    pub path: String,
    /// Its training preset, when the file records one.
    pub preset: Option<String>,
    /// The scene it was trained on (by name).
    pub trained_on: String,
    /// Whether that is this scene (same content hash).
    pub trained_on_this_scene: bool,
}

/// The sections that run on `--threads` threads.
#[derive(Clone, Debug, Serialize)]
pub struct ThreadedBench {
    /// The ground-truth back end the sections measure against.
    pub reference: Backend,
    /// Dataset generation (Algorithm 1 + the reference's labels), rows per second.
    pub samples_per_s: f64,
    /// The reference's plain occlusion on the same rays and threads, rays per second.
    pub raw_reference_rays_per_s: f64,
    /// `samples_per_s / raw_reference_rays_per_s`.
    pub samples_over_raw: f64,
    /// Embree's occlusion paths on the generator's own rays and threads, rays per
    /// second by entry point (empty without Embree).
    pub label_path_rays_per_s: BTreeMap<String, f64>,
    /// The fastest of those paths (`null` without Embree).
    pub fastest_label_path: Option<String>,
    /// `samples_per_s` over the fastest path's rate (`null` without Embree).
    pub samples_over_fastest: Option<f64>,
    /// The BVH's batch time per query over Embree's batch path (`rtcOccluded1M`
    /// streams) on these threads and the Algorithm-1 rays of `query_ns`
    /// (`null` without Embree).
    pub bvh_over_embree_batch_time: Option<f64>,
    /// Nanoseconds per shadow query, by back end.
    pub query_ns: QueryNanoseconds,
    /// Render throughput per geometric back end (`null` with `--no-render`).
    pub render: Option<Vec<RenderRate>>,
}

/// Nanoseconds per query on the same Algorithm-1 rays and threads (the
/// dataset's workload; the networks untrained).
#[derive(Clone, Debug, Serialize)]
pub struct QueryNanoseconds {
    /// What the figures were measured on, in words.
    pub query_set: &'static str,
    /// Embree, robust mode (`null` in a build without Embree).
    pub embree: Option<f64>,
    /// The pure-Rust BVH.
    pub bvh: f64,
    /// The thesis network, batches of 4096 (the same as `neural_thesis`).
    pub neural: f64,
    /// `neural_<preset>`: each built-in preset's network (untrained weights of
    /// its shape and encoding), batches of 4096; the cost per network query.
    #[serde(flatten)]
    pub per_preset: BTreeMap<String, f64>,
}

/// Camera samples per second of one render.
#[derive(Clone, Debug, Serialize)]
pub struct RenderRate {
    /// The back end that traced camera and shadow rays.
    pub visibility: Backend,
    /// Samples per pixel.
    pub spp: u32,
    /// Camera samples per second (the renderer's own clock).
    pub camera_samples_per_s: f64,
}

/// Run `rayvis bench`.
pub fn run(args: &Args) -> Result<()> {
    if args.rays == 0 {
        return Err(Error::input("--rays: must be at least 1"));
    }
    validate_confidence(args.confidence)?;
    crate::support::clobber::set_force(args.force);
    if let Some(plot) = &args.ladder_plot {
        if args.no_segments {
            return Err(Error::input(
                "--ladder-plot needs the segment section (drop --no-segments)",
            ));
        }
        crate::support::output::check_output_path(plot, args.force)?;
    }
    if args.profile && args.no_segments {
        return Err(Error::input(
            "--profile needs the segment section (drop --no-segments)",
        ));
    }
    // Every model is loaded before any work, so that a bad path stops at once.
    let models = load_models(&args.models)?;
    let scenes = if args.scenes.is_empty() {
        vec![PathBuf::from("scenes/bunny.toml")]
    } else {
        args.scenes.clone()
    };
    let mut reports = Vec::new();
    for path in &scenes {
        let scene = args.scene.load(path)?;
        eprintln!(
            "bench: {} ({} triangles, {} rays, {} threads)",
            path.display(),
            scene.geometry.triangle_count(),
            args.rays,
            args.threads
        );
        reports.push(bench_scene(&scene, path, args, &models)?);
    }
    let ladder = ladder_of(&reports, args.ladder_plot.as_deref())?;
    let summary = BenchSummary {
        threads: args.threads,
        rays: args.rays,
        scenes: reports,
        ladder,
    };
    if args.json {
        print_json(&serde_json::to_value(&summary).unwrap_or_default());
    }
    Ok(())
}

/// The ladder over the scenes' segment sections (two or more), printed, and
/// drawn when asked.
fn ladder_of(reports: &[SceneBench], plot: Option<&Path>) -> Result<Option<Ladder>> {
    let rungs: Vec<LadderRung> = reports
        .iter()
        .filter_map(|report| {
            let segments = report.segments.as_ref()?;
            Some(LadderRung {
                scene: report.scene.clone(),
                triangles: report.triangles as u64,
                ns_per_segment: segments.pricing.ns_per_segment.clone(),
            })
        })
        .collect();
    let Some(first) = reports.iter().find_map(|r| r.segments.as_ref()) else {
        return Ok(None);
    };
    if rungs.len() < 2 {
        return Ok(None);
    }
    let reference = first.pricing.reference.clone();
    let mut found = ladder(&rungs, &reference);
    for (key, crossing) in &found.crossing {
        let at = match (crossing.from_triangles, crossing.estimated_triangles) {
            (None, _) => "never, on these rungs".to_string(),
            (Some(from), Some(estimate)) => {
                format!("from {from} triangles (ratio 1 at ~{estimate:.3e})")
            }
            (Some(from), None) => format!("from {from} triangles, the first rung priced"),
        };
        eprintln!("ladder: {key} no slower than {reference}: {at}");
    }
    if let Some(path) = plot {
        ladder_chart(&rungs, &reference, path)?;
        eprintln!("ladder: wrote {}", path.display());
        found.plot = Some(path.display().to_string());
    }
    Ok(Some(found))
}

fn bench_scene(
    scene: &Scene,
    path: &Path,
    args: &Args,
    models: &[LoadedModel],
) -> Result<SceneBench> {
    let backends = measure_backends(&scene.geometry, &scene.sampling, args.rays, 7, args.repeats)?;
    let figure = |value: Option<f64>| value.map_or("n/a".to_string(), |v| format!("{v:.2}"));
    eprintln!(
        "  back ends (1 thread, Mrays/s): embree single {}, packet8 {}, packet16 {}, stream {}, bvh batch {:.2}, bvh single {:.2}; bvh/embree time: batch/stream {}×, single/single {}×",
        figure(backends.embree_single_mrays_per_s),
        figure(backends.embree_packet8_mrays_per_s),
        figure(backends.embree_packet16_mrays_per_s),
        figure(backends.embree_stream_mrays_per_s),
        backends.bvh_mrays_per_s,
        backends.bvh_single_mrays_per_s,
        figure(backends.bvh_over_embree_time),
        figure(backends.bvh_over_embree_single_time)
    );
    let reference_backend = Backend::ground_truth();
    let reference = build_backend(reference_backend, &scene.geometry)?;
    let bvh = Arc::new(Bvh::build(&scene.geometry)?);
    let threaded = with_threads(
        args.threads,
        || -> Result<(Option<SegmentBench>, ThreadedBench)> {
            let queries = algorithm1_rays(&scene.sampling, 11, args.rays);
            let rates =
                dataset_rates(scene, reference.as_ref(), &queries, args.rays, args.repeats)?;
            let (raw_rate, samples_rate) = (rates.raw_reference_rays_per_s, rates.samples_per_s);
            eprintln!(
                "  dataset ({} threads): {:.2} M samples/s vs raw {} {:.2} M rays/s = {:.2}×",
                args.threads,
                samples_rate / 1e6,
                reference_backend.name(),
                raw_rate / 1e6,
                samples_rate / raw_rate
            );
            print_label_paths(&rates);
            let query_ns = query_costs(scene, reference_backend, &bvh, &queries, raw_rate, args)?;
            // The BVH renders beside the reference, unless it is the reference.
            let mut tracers: Vec<(Backend, &dyn Tracer)> =
                vec![(reference_backend, reference.as_ref())];
            if reference_backend != Backend::Bvh {
                tracers.push((Backend::Bvh, bvh.as_ref()));
            }
            let segments = match args.no_segments {
                true => None,
                false => Some(segment_section(scene, &reference, &bvh, models, args)?),
            };
            let render = match args.no_render {
                true => None,
                false => Some(render_rates(scene, &tracers)?),
            };
            Ok((
                segments,
                ThreadedBench {
                    reference: reference_backend,
                    samples_per_s: samples_rate,
                    raw_reference_rays_per_s: raw_rate,
                    samples_over_raw: samples_rate / raw_rate,
                    fastest_label_path: rates.fastest.as_ref().map(|(path, _)| path.clone()),
                    samples_over_fastest: rates
                        .fastest
                        .as_ref()
                        .map(|(_, rate)| samples_rate / rate),
                    label_path_rays_per_s: rates.label_paths,
                    bvh_over_embree_batch_time: query_ns.embree.map(|embree| query_ns.bvh / embree),
                    query_ns,
                    render,
                },
            ))
        },
    )??;
    let (segments, threaded) = threaded;
    Ok(SceneBench {
        scene: path.display().to_string(),
        triangles: scene.geometry.triangle_count(),
        backends_one_thread: backends,
        threaded,
        segments,
    })
}

/// Nanoseconds per query of the reference (from its measured rate), the BVH and
/// the thesis network on the same rays and the current pool.
fn query_costs(
    scene: &Scene,
    reference: Backend,
    bvh: &Bvh,
    queries: &[Ray],
    reference_rate: f64,
    args: &Args,
) -> Result<QueryNanoseconds> {
    let rows: Vec<f32> = queries.iter().flat_map(Ray::row).collect();
    // Every preset's network on the same rows; its encoding sized to the scene.
    let mut per_preset = BTreeMap::new();
    for (name, preset) in Preset::all() {
        let mut encoding = preset.encoding;
        encoding.sphere_radius = scene.sampling.r_min;
        let network = Network::new(preset.architecture(), encoding, 1)?;
        let model = Model::from_network(
            &network,
            ModelMetadata::untrained_for_scene(&network, scene),
        );
        let rate = inference_rate(&model, &rows, args.repeats);
        per_preset.insert(format!("neural_{}", name.as_str()), 1e9 / rate);
    }
    let neural_ns = per_preset[&format!("neural_{}", PresetName::Thesis.as_str())];
    let neural_rate = 1e9 / neural_ns;
    let bvh_rate = match reference {
        Backend::Bvh => reference_rate,
        _ => measure_occlusion_rate(bvh, queries, args.repeats),
    };
    eprintln!(
        "  per query on Algorithm-1 rays, untrained networks ({} threads, ns): {} {:.1}, bvh {:.1}, network {:.1} (network/{} {:.2}×)",
        args.threads,
        reference.name(),
        1e9 / reference_rate,
        1e9 / bvh_rate,
        1e9 / neural_rate,
        reference.name(),
        reference_rate / neural_rate
    );
    for (key, ns) in &per_preset {
        eprintln!("  per query on Algorithm-1 rays, {key} (untrained): {ns:.1} ns");
    }
    Ok(QueryNanoseconds {
        query_set: "Algorithm-1 rays (unbounded, incoherent); networks with untrained weights",
        embree: (reference == Backend::Embree).then(|| 1e9 / reference_rate),
        bvh: 1e9 / bvh_rate,
        neural: neural_ns,
        per_preset,
    })
}

/// Queries per second of `model` over `rows` (raw rays) in batches of 4096 on
/// the current pool, best of `repeats`.
fn inference_rate(model: &Model, rows: &[f32], repeats: usize) -> f64 {
    const BATCH: usize = 4096;
    let count = rows.len() / Ray::ROW;
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let started = Instant::now();
        let checksum: f32 = rows
            .par_chunks(Ray::ROW * BATCH)
            .map_init(
                || vec![0.0f32; BATCH],
                |out, chunk| {
                    let out = &mut out[..chunk.len() / Ray::ROW];
                    model.logits_batch(chunk, out);
                    out.iter().sum::<f32>()
                },
            )
            .sum();
        std::hint::black_box(checksum);
        best = best.min(started.elapsed().as_secs_f64());
    }
    count as f64 / best.max(1e-9)
}

/// A `--model NAME=PATH` argument: a name of letters, digits, `_` and `-`,
/// then the path.
fn parse_named_model(text: &str) -> std::result::Result<(String, PathBuf), String> {
    let Some((name, path)) = text.split_once('=') else {
        return Err(format!("expected NAME=PATH, got {text:?}"));
    };
    let valid = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    if name.is_empty() || !name.chars().all(valid) {
        return Err(format!(
            "the name {name:?} must be letters, digits, '_' or '-' (it becomes a JSON key)"
        ));
    }
    if path.is_empty() {
        return Err(format!("no path after {name}="));
    }
    Ok((name.to_string(), PathBuf::from(path)))
}

/// A trained model of `--model`, loaded.
struct LoadedModel {
    name: String,
    path: PathBuf,
    model: Arc<Model>,
}

/// Load every `--model` (file or run folder); names must be distinct.
fn load_models(named: &[(String, PathBuf)]) -> Result<Vec<LoadedModel>> {
    let mut models: Vec<LoadedModel> = Vec::new();
    for (name, path) in named {
        if models.iter().any(|m| &m.name == name) {
            return Err(Error::input(format!(
                "--model: the name {name:?} is given twice"
            )));
        }
        let file = model_file(path)?;
        let model = Model::load(&file)?;
        model.expect_input_size(model.encoding().input_size())?;
        models.push(LoadedModel {
            name: name.clone(),
            path: file,
            model: Arc::new(model),
        });
    }
    Ok(models)
}

/// The renderer's own shadow segments of `scene`, priced for the reference,
/// the BVH and every trained model (see the module docs).
fn segment_section(
    scene: &Scene,
    reference: &Arc<dyn Tracer>,
    bvh: &Arc<Bvh>,
    loaded: &[LoadedModel],
    args: &Args,
) -> Result<SegmentBench> {
    let workload = SegmentWorkload::record(scene, reference.as_ref())?;
    let reference_backend = Backend::ground_truth();
    let truth: Arc<dyn Visibility> = reference.clone();
    let others: Vec<(String, Arc<dyn Visibility>)> = match reference_backend {
        Backend::Bvh => Vec::new(),
        _ => vec![(Backend::Bvh.name().to_string(), bvh.clone())],
    };
    // Each model's exact mode, calibrated on this scene (the file's, or made now).
    let mut priced = Vec::new();
    for m in loaded {
        let (calibration, _) = calibration_for(
            scene,
            m.model.metadata().exact_calibration.as_ref(),
            m.model.as_ref(),
            reference.as_ref(),
            &CalibrationSettings::default(),
            &|note| eprintln!("  {}: {note}", m.name),
        )?;
        priced.push(PricedModel {
            name: m.name.clone(),
            classifier: m.model.clone(),
            exact: Some(calibration.thresholds),
        });
    }
    let settings = PricingSettings {
        rounds: args.segment_rounds,
        hybrid_confidences: vec![args.confidence],
        ..PricingSettings::standard(scene.normalisation.r_min, scene.sampling.r_max)
    };
    let pricing = price_segments(
        &workload,
        (reference_backend.name(), truth),
        others,
        &priced,
        &settings,
    )?;
    let models: Vec<BenchModel> = loaded.iter().map(|m| bench_model(m, scene)).collect();
    let note = models.is_empty().then(|| {
        "no trained model given (--model NAME=PATH): only the geometric back ends are priced"
            .to_string()
    });
    print_segment_section(&pricing, &models, note.as_deref());
    let profile = args.profile.then(|| {
        let settings = ProfileSettings {
            rounds: args.segment_rounds,
            min_queries: 1 << 17,
            r_min: settings.r_min,
            r_max: settings.r_max,
        };
        let caches = CacheHierarchy::detect();
        (loaded.iter())
            .map(|m| {
                let profile = profile_model(&m.model, &workload, &settings, &caches);
                print_profile(&m.name, &profile);
                (m.name.clone(), profile)
            })
            .collect()
    });
    Ok(SegmentBench {
        pricing,
        models,
        note,
        profile,
    })
}

/// What the segment section records of a model.
fn bench_model(loaded: &LoadedModel, scene: &Scene) -> BenchModel {
    let metadata = loaded.model.metadata();
    BenchModel {
        name: loaded.name.clone(),
        path: loaded.path.display().to_string(),
        preset: metadata.preset.clone(),
        trained_on: metadata.scene_name.clone(),
        trained_on_this_scene: metadata.scene_hash == scene.content_hash,
    }
}

/// The segment section on stderr: one line per back end.
fn print_segment_section(pricing: &SegmentPricing, models: &[BenchModel], note: Option<&str>) {
    eprintln!(
        "  shadow segments of the scene's renders: {} in {} batches (a tracer is handed {}; \
         {} self-shadowing segments not priced), ns per segment, median of {} rounds [range]:",
        pricing.segments,
        pricing.batches,
        pricing.tracer_segments,
        pricing.self_shadow_segments,
        pricing.rounds
    );
    for (key, ns) in &pricing.ns_per_segment {
        let [low, high] = pricing.ns_per_segment_spread[key];
        let mut line = format!("    {key}: {ns:.1} [{low:.1}–{high:.1}]");
        if let Some(network) = pricing.ns_per_network_query.get(key) {
            line += &format!(", network alone {network:.1} per query");
        }
        if let Some(routing) = pricing.routing.get(key) {
            let share = |count: u64| 100.0 * count as f64 / routing.total().max(1) as f64;
            line += &format!(
                ", queried {:.1} % / skipped {:.1} % / traced {:.1} %",
                share(routing.queried),
                share(routing.skipped),
                share(routing.traced)
            );
        }
        line += &format!(
            ", {} answers differ from the truth",
            pricing.disagreements[key]
        );
        eprintln!("{line}");
    }
    for model in models.iter().filter(|m| !m.trained_on_this_scene) {
        eprintln!(
            "    note: model {} was trained on {:?}, not on this scene",
            model.name, model.trained_on
        );
    }
    if let Some(note) = note {
        eprintln!("    {note}");
    }
}

/// Camera samples per second at 4 spp with the scene's light made soft (radius
/// 0.5), one render per back end, which traces camera and shadow rays alike.
fn render_rates(scene: &Scene, backends: &[(Backend, &dyn Tracer)]) -> Result<Vec<RenderRate>> {
    let mut soft = scene.clone();
    if let Some(light) = soft.lights.first_mut() {
        *light = with_radius(*light, 0.5);
    }
    let options = RenderOptions {
        spp: 4,
        seed: 1,
        ..RenderOptions::default()
    };
    let mut rates = Vec::new();
    for &(backend, tracer) in backends {
        let output = render(&soft, tracer, &ShadowBackends::same(tracer), &options)?;
        let rate = output.stats.camera_rays as f64 / output.stats.seconds.max(1e-9);
        eprintln!(
            "  render soft light, 4 spp, {}: {:.2} M camera samples/s",
            backend.name(),
            rate / 1e6
        );
        rates.push(RenderRate {
            visibility: backend,
            spp: options.spp,
            camera_samples_per_s: rate,
        });
    }
    Ok(rates)
}
