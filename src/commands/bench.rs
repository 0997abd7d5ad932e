//! `rayvis bench [SCENE...]`: throughput of every stage on fixed, seeded query
//! sets, measured side by side in one run so that the ratios are meaningful on a
//! noisy machine (absolute numbers are not: compare only within one run).
//!
//! Sections, per scene: the geometric back ends on one thread (Embree single rays,
//! 8- and 16-wide packets, streams, the BVH); the dataset generator against Embree's
//! plain occlusion rate on the same rays and threads; the renderer's camera samples
//! per second with the scene's light made soft (radius 0.5) at 4 spp; and the
//! thesis network's batched inference (untrained weights: the cost does not depend
//! on their values) against Embree per query.
//!
//! In a build without Embree the reference of sections 2–4 is the ground-truth
//! back end, the BVH ([`Backend::ground_truth`]); the keys named after the reference
//! (`raw_embree_rays_per_s`, `query_ns.embree`) are then named after it
//! (`raw_bvh_rays_per_s`, …), and the Embree fields of `backends_one_thread` are
//! `null`.

use crate::accel::bvh::Bvh;
use crate::accel::{build_backend, Backend, Intersector};
use crate::commands::common::{print_json, SceneArgs};
use crate::crosscheck::{algorithm1_rays, measure_backends};
use crate::dataset::generate_rows;
use crate::dataset::write::measure_occlusion_rate;
use crate::nn::encoding::Encoding;
use crate::nn::file::ModelMetadata;
use crate::nn::model::Model;
use crate::nn::network::Network;
use crate::nn::spec::Architecture;
use crate::render::{render, RenderOptions, ShadowBackends};
use crate::sampling::rng::Domain;
use crate::scene::{with_radius, Scene};
use crate::support::threads::with_threads;
use crate::visibility::Visibility;
use crate::{Error, Result};
use rayon::prelude::*;
use serde_json::json;
use std::path::PathBuf;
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
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Scene overrides.
    #[command(flatten)]
    pub scene: SceneArgs,
}

/// Run `rayvis bench`.
pub fn run(args: &Args) -> Result<()> {
    if args.rays == 0 {
        return Err(Error::input("--rays: must be at least 1"));
    }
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
        reports.push(bench_scene(&scene, path, args)?);
    }
    let summary = json!({ "threads": args.threads, "rays": args.rays, "scenes": reports });
    if args.json {
        print_json(&summary);
    }
    Ok(())
}

/// Queries per second of `classify` over `rays` batches on the current pool.
fn inference_rate(model: &Model, inputs: &[f32], repeats: usize) -> f64 {
    const BATCH: usize = 4096;
    let rows = inputs.len() / 6;
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let started = Instant::now();
        let checksum: f32 = inputs
            .par_chunks(6 * BATCH)
            .map_init(
                || vec![0.0f32; BATCH],
                |out, chunk| {
                    let out = &mut out[..chunk.len() / 6];
                    model.logits_batch(chunk, out);
                    out.iter().sum::<f32>()
                },
            )
            .sum();
        std::hint::black_box(checksum);
        best = best.min(started.elapsed().as_secs_f64());
    }
    rows as f64 / best.max(1e-9)
}

fn bench_scene(scene: &Scene, path: &std::path::Path, args: &Args) -> Result<serde_json::Value> {
    // 1. Back ends, one thread, the same rays.
    let backends = measure_backends(&scene.geometry, &scene.sampling, args.rays, 7, args.repeats)?;
    let figure = |value: Option<f64>| value.map_or("n/a".to_string(), |v| format!("{v:.2}"));
    eprintln!(
        "  back ends (1 thread, Mrays/s): embree single {}, packet8 {}, packet16 {}, stream {}, bvh {:.2}; bvh/embree time {}× (vs single rays {}×)",
        figure(backends.embree_single_mrays_per_s),
        figure(backends.embree_packet8_mrays_per_s),
        figure(backends.embree_packet16_mrays_per_s),
        figure(backends.embree_stream_mrays_per_s),
        backends.bvh_mrays_per_s,
        figure(backends.bvh_over_embree_time),
        figure(backends.bvh_over_embree_single_time)
    );

    let reference_backend = Backend::ground_truth();
    let reference = build_backend(reference_backend, &scene.geometry)?;
    let reference_name = reference.as_ref() as &dyn Visibility;
    let reference_name = reference_name.name().to_string();
    let bvh = Bvh::build(&scene.geometry)?;
    let threads = args.threads;
    let repeats = args.repeats;
    let rays = args.rays;
    let section = with_threads(threads, || -> Result<serde_json::Value> {
        // 2. Dataset generation (sampling + labels) against raw Embree on the same rays.
        let queries = algorithm1_rays(&scene.sampling, 11, rays);
        let raw_rate = measure_occlusion_rate(reference.as_ref(), &queries, repeats);
        let mut generation_best = f64::INFINITY;
        const CHUNK: usize = 1 << 16;
        for _ in 0..repeats.max(1) {
            let started = Instant::now();
            let occluded: usize = (0..rays.div_ceil(CHUNK))
                .into_par_iter()
                .map_init(
                    || (vec![0.0f32; 6 * CHUNK], vec![0u8; CHUNK]),
                    |(x, y), chunk| {
                        let start = chunk * CHUNK;
                        let len = CHUNK.min(rays - start);
                        generate_rows(
                            &scene.sampling,
                            reference.as_ref(),
                            3,
                            Domain::Dataset,
                            start as u64,
                            &mut x[..6 * len],
                            &mut y[..len],
                        );
                        y[..len].iter().map(|&v| v as usize).sum::<usize>()
                    },
                )
                .sum();
            std::hint::black_box(occluded);
            generation_best = generation_best.min(started.elapsed().as_secs_f64());
        }
        let samples_rate = rays as f64 / generation_best.max(1e-9);
        eprintln!(
            "  dataset ({threads} threads): {:.2} M samples/s vs raw {reference_name} {:.2} M rays/s = {:.2}×",
            samples_rate / 1e6,
            raw_rate / 1e6,
            samples_rate / raw_rate
        );

        // 3. Neural inference against Embree, per query, same rays and threads.
        let network = Network::new(Architecture::thesis(6), Encoding::Raw, 1)?;
        let model = Model::from_network(
            &network,
            ModelMetadata::untrained_for_scene(&network, scene),
        );
        let inputs: Vec<f32> = queries
            .iter()
            .flat_map(|r| {
                r.origin
                    .to_array()
                    .into_iter()
                    .chain(r.direction.to_array())
            })
            .collect();
        let neural_rate = inference_rate(&model, &inputs, repeats);
        let bvh_rate = measure_occlusion_rate(&bvh, &queries, repeats);
        eprintln!(
            "  per query ({threads} threads, ns): {reference_name} {:.1}, bvh {:.1}, network {:.1} (network/{reference_name} {:.2}×)",
            1e9 / raw_rate,
            1e9 / bvh_rate,
            1e9 / neural_rate,
            raw_rate / neural_rate
        );

        // 4. Rendering throughput with a soft light at 4 spp.
        let mut render_json = serde_json::Value::Null;
        if !args.no_render {
            let mut soft = scene.clone();
            if let Some(light) = soft.lights.first_mut() {
                *light = with_radius(*light, 0.5);
            }
            let mut entries = Vec::new();
            let mut tracers: Vec<(&str, &dyn Visibility, &dyn Intersector)> = vec![(
                reference_name.as_str(),
                reference.as_ref(),
                reference.as_ref(),
            )];
            if reference_backend != Backend::Bvh {
                tracers.push(("bvh", &bvh, &bvh));
            }
            for (name, backend, tracer) in tracers {
                let options = RenderOptions {
                    spp: 4,
                    seed: 1,
                    ..RenderOptions::default()
                };
                let output = render(&soft, tracer, &ShadowBackends::same(backend), &options)?;
                let samples = output.stats.camera_rays as f64;
                let rate = samples / output.stats.seconds.max(1e-9);
                eprintln!(
                    "  render soft light, 4 spp, {name}: {:.2} M camera samples/s",
                    rate / 1e6
                );
                entries.push(json!({"visibility": name, "spp": 4, "camera_samples_per_s": rate}));
            }
            render_json = json!(entries);
        }
        let mut query_ns = serde_json::Map::new();
        query_ns.insert(reference_name.clone(), json!(1e9 / raw_rate));
        query_ns.insert("bvh".into(), json!(1e9 / bvh_rate));
        query_ns.insert("neural".into(), json!(1e9 / neural_rate));
        let mut section = serde_json::Map::new();
        section.insert("samples_per_s".into(), json!(samples_rate));
        section.insert(format!("raw_{reference_name}_rays_per_s"), json!(raw_rate));
        section.insert("samples_over_raw".into(), json!(samples_rate / raw_rate));
        section.insert("reference".into(), json!(reference_name));
        section.insert("query_ns".into(), serde_json::Value::Object(query_ns));
        section.insert("render".into(), render_json);
        Ok(serde_json::Value::Object(section))
    })??;
    Ok(json!({
        "scene": path.display().to_string(),
        "triangles": scene.geometry.triangle_count(),
        "backends_one_thread": serde_json::to_value(&backends).unwrap_or_default(),
        "threaded": section,
    }))
}
