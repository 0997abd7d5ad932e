//! What each training preset costs on this machine, side by side in one run:
//! training steps (rows/s, the preset's batch, all threads), inference (ns per
//! network query, batches of 4096 over all threads, one network per preset as
//! `rayvis bench` times it), and the generation of its training rows on a scene
//! (Algorithm 1 with Embree labels, hard rows included: rows/s).
//!
//! ```sh
//! RAYON_NUM_THREADS=2 cargo run --release --example preset_throughput -- scenes/bunny.toml
//! ```
//!
//! `PRESETS=fast,accurate` limits the run to those presets; `PROFILE_INFERENCE=N`
//! adds N inference rounds per preset, for a profiler. Each figure is the
//! median of 9 rounds (after a warm-up round). The rows are
//! Algorithm-1 rays of the scene, so the chord and grid see realistic inputs.

use rayon::prelude::*;
use rayvis::accel::{build_backend, Backend};
use rayvis::nn::adam::Adam;
use rayvis::nn::file::ModelMetadata;
use rayvis::nn::model::Model;
use rayvis::nn::network::Network;
use rayvis::nn::optimiser;
use rayvis::nn::preset::Preset;
use rayvis::nn::train_step::Workspace;
use rayvis::sampling::rng::Domain;
use rayvis::scene::{Scene, SceneOverrides};
use rayvis::train::data::Generator;
use std::time::Instant;

/// Median of `rounds` timings of `work` (after one warm-up), in seconds.
fn median_seconds(rounds: usize, mut work: impl FnMut()) -> f64 {
    work();
    let mut times: Vec<f64> = (0..rounds)
        .map(|_| {
            let start = Instant::now();
            work();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[rounds / 2]
}

fn main() -> rayvis::Result<()> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "scenes/bunny.toml".into());
    let scene = Scene::load(std::path::Path::new(&path), &SceneOverrides::default())?;
    let tracer = build_backend(Backend::Embree, &scene.geometry)?;
    let generator = Generator {
        sampling: scene.sampling,
        visibility: tracer,
        seed: 1,
    };
    let threads = rayon::current_num_threads();
    let rows = generator.rows(Domain::Dataset, 0, 1 << 16);
    println!("{path}, {threads} threads (medians of 9 rounds)");
    println!("preset     train rows/s   ns/query   rows generated/s   parameters");
    // PRESETS=thesis,fast limits the run to those presets.
    let only = std::env::var("PRESETS").ok();
    for (name, preset) in Preset::all() {
        if only
            .as_ref()
            .is_some_and(|list| !list.split(',').any(|n| n == name.as_str()))
        {
            continue;
        }
        let mut encoding = preset.encoding;
        encoding.sphere_radius = scene.sampling.r_min;
        let mut network = Network::new(preset.architecture(), encoding, 1)?;
        let parameters = network.layout.parameters;
        // Training steps of the preset's batch over the 65 536 rows.
        let mut adam = Adam::new(preset.adam, parameters);
        let mut workspace = Workspace::default();
        let mut gradients = vec![0.0f32; parameters];
        let batch = preset.batch;
        let step_threads = if batch >= 512 { threads } else { 1 };
        let train = median_seconds(9, || {
            for (x, y) in rows.x.chunks(batch * 6).zip(rows.y.chunks(batch)) {
                network.train_step(&mut workspace, x, y, &mut gradients, true, step_threads);
                let rate = preset.adam.learning_rate;
                optimiser::step(
                    &mut adam,
                    &mut network,
                    &mut gradients,
                    &workspace,
                    rate,
                    step_threads > 1,
                );
            }
        });
        // Inference: batches of 4096 queries, in parallel.
        let model = Model::from_network(&network, ModelMetadata::untrained(&network));
        let mut logits = vec![0.0f32; rows.len()];
        let infer = median_seconds(9, || {
            logits
                .par_chunks_mut(4096)
                .zip(rows.x.par_chunks(4096 * 6))
                .for_each(|(out, x)| model.logits_batch(x, out));
        });
        // PROFILE_INFERENCE=N: N more inference rounds, for `perf record`.
        let extra: usize = std::env::var("PROFILE_INFERENCE")
            .ok()
            .and_then(|n| n.parse().ok())
            .unwrap_or(0);
        for _ in 0..extra {
            logits
                .par_chunks_mut(4096)
                .zip(rows.x.par_chunks(4096 * 6))
                .for_each(|(out, x)| model.logits_batch(x, out));
        }
        // Training rows as the trainer makes them (hard rows included).
        let count = 1 << 15;
        let generate = median_seconds(9, || {
            generator.training_rows(0, count, preset.hard_rays.as_ref());
        });
        println!(
            "{:<10} {:>12.0} {:>10.1} {:>18.0} {:>12}",
            name.as_str(),
            rows.len() as f64 / train,
            infer * 1e9 / rows.len() as f64,
            count as f64 / generate,
            parameters
        );
    }
    Ok(())
}
