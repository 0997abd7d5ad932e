//! Where the time of dataset generation goes, on the current machine: Embree's
//! occlusion alone on each query path, the sampler alone, and the row generator
//! (sampling, tracing, row packing) on each query path, all on the same rows and
//! the same rayon pool, best and median of several rounds.
//!
//! Run: `RAYON_NUM_THREADS=2 cargo run --release --example sample_breakdown -- [SCENE] [ROWS]`
//! (defaults `scenes/bunny.toml`, 2²²). Rates are in millions of rows per second.

use glam::Vec3;
use rayon::prelude::*;
use rayvis::accel::embree::{Embree, EmbreeOptions, QueryPath};
use rayvis::dataset::generate::{generate_rays, generate_rows};
use rayvis::geometry::Ray;
use rayvis::sampling::algorithm1::{sample_columns, RayColumns, CHUNK};
use rayvis::sampling::rng::Domain;
use rayvis::scene::{Scene, SceneOverrides};
use rayvis::visibility::Visibility;
use std::path::Path;
use std::time::Instant;

const ROUNDS: usize = 7;

/// Best and median rate (M rows/s) of `ROUNDS` runs of `work` over `rows` rows.
fn rate(rows: usize, mut work: impl FnMut()) -> (f64, f64) {
    let mut rates: Vec<f64> = (0..ROUNDS)
        .map(|_| {
            let started = Instant::now();
            work();
            rows as f64 / started.elapsed().as_secs_f64() / 1e6
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    (rates[ROUNDS - 1], rates[ROUNDS / 2])
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene_path = args.get(1).map_or("scenes/bunny.toml", String::as_str);
    let rows: usize = args.get(2).map_or(1 << 22, |n| n.parse().expect("ROWS"));
    let scene = Scene::load(Path::new(scene_path), &SceneOverrides::default()).expect("scene");
    let params = scene.sampling;
    let mut rays = vec![Ray::new(Vec3::ZERO, Vec3::Z); rows];
    rays.par_chunks_mut(4096)
        .enumerate()
        .for_each(|(i, chunk)| generate_rays(&params, 0, Domain::Dataset, i as u64 * 4096, chunk));
    println!(
        "{scene_path}, {rows} rows, {} threads",
        rayon::current_num_threads()
    );
    let report = |name: &str, (best, median): (f64, f64)| {
        println!("{name:<28} best {best:6.2}  median {median:6.2} M rows/s")
    };
    report(
        "sampler only",
        rate(rows, || {
            (0..rows / 4096).into_par_iter().for_each(|block| {
                let mut lanes =
                    rayvis::dataset::generate::lanes_at(0, Domain::Dataset, block as u64 * 4096);
                let mut columns = RayColumns::default();
                for _ in 0..4096 / CHUNK {
                    sample_columns(&params, &mut lanes, CHUNK, &mut columns);
                    std::hint::black_box(&columns);
                }
            })
        }),
    );
    let mut x = vec![0.0f32; 6 * rows];
    let mut y = vec![0u8; rows];
    for path in [QueryPath::Single, QueryPath::Packet16, QueryPath::Stream] {
        let options = EmbreeOptions {
            queries: path,
            ..EmbreeOptions::default()
        };
        let embree = Embree::build_with(&scene.geometry, options).expect("embree");
        report(
            &format!("trace only, {path:?}"),
            rate(rows, || {
                rays.par_chunks(4096).for_each_init(
                    || vec![false; 4096],
                    |answers, batch| {
                        embree.occluded(batch, &mut answers[..batch.len()]);
                        std::hint::black_box(&answers);
                    },
                )
            }),
        );
        report(
            &format!("generate_rows, {path:?}"),
            rate(rows, || {
                generate_rows(&params, &embree, 0, Domain::Dataset, 0, &mut x, &mut y)
            }),
        );
    }
}
