//! Occlusion throughput of every back end and query path on one fixed, seeded set
//! of Algorithm-1 rays, single-threaded: Embree `rtcOccluded1`, `rtcOccluded8`,
//! `rtcOccluded16` (with and without FTZ/DAZ), `rtcOccluded1M` streams, and the
//! obvhs BVH (medium and slow build parameters). Scenes: `scenes/bunny.toml` and `scenes/torus_1m.toml` (falling back
//! to generated meshes of similar size when the files are missing).
//!
//! Run: `cargo bench --bench backends` (criterion prints rays/s as "elem/s").

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rayvis::accel::bvh::{Bvh, BvhBuildParams};
use rayvis::accel::embree::{Embree, QueryPath};
use rayvis::crosscheck::{algorithm1_rays, BLOCK};
use rayvis::geometry::Ray;
use rayvis::scene::procedural::{icosphere, torus_tilted_about_y};
use rayvis::scene::{DirectionSampler, Geometry, RadialLaw, SamplingParams, Scene, SceneOverrides};
use rayvis::visibility::Visibility;
use std::path::Path;
use std::time::Duration;

/// Query set size (a multiple of 16, so packets are full).
const RAYS: usize = 1 << 16;

/// The scene's geometry and sampling parameters, or the fallback mesh.
fn load(path: &str, fallback: impl FnOnce() -> Geometry) -> (Geometry, SamplingParams) {
    match Scene::load(Path::new(path), &SceneOverrides::default()) {
        Ok(scene) => (scene.geometry, scene.sampling),
        Err(error) => {
            eprintln!("{path}: {error}; using a generated mesh");
            let params = SamplingParams {
                alpha: 0.15,
                r_min: 1.0,
                r_max: 7.0,
                radial: RadialLaw::Uniform,
                sampler: DirectionSampler::Cone,
            };
            (fallback(), params)
        }
    }
}

fn run_batches(backend: &dyn Visibility, rays: &[Ray], answers: &mut [bool]) -> usize {
    for (chunk, out) in rays.chunks(BLOCK).zip(answers.chunks_mut(BLOCK)) {
        backend.occluded(chunk, out);
    }
    answers.iter().filter(|&&a| a).count()
}

fn bench_scene(c: &mut Criterion, name: &str, geometry: &Geometry, params: &SamplingParams) {
    let rays = algorithm1_rays(params, 0, RAYS);
    let mut answers = vec![false; rays.len()];
    let mut group = c.benchmark_group(format!("occlusion/{name}"));
    group.throughput(Throughput::Elements(rays.len() as u64));
    group.sample_size(20);
    group.measurement_time(Duration::from_secs(3));
    group.warm_up_time(Duration::from_millis(500));
    let mut embree = Embree::build(geometry).expect("embree builds");
    for (label, path, flush) in [
        ("embree_single", QueryPath::Single, false),
        ("embree_packet8", QueryPath::Packet8, false),
        ("embree_packet16", QueryPath::Packet16, false),
        ("embree_packet16_ftz_daz", QueryPath::Packet16, true),
        ("embree_stream", QueryPath::Stream, false),
    ] {
        embree = embree.with_query_path(path).with_flush_denormals(flush);
        group.bench_function(BenchmarkId::new(label, RAYS), |b| {
            b.iter(|| run_batches(&embree, &rays, &mut answers))
        });
    }
    drop(embree);
    for (label, params) in [
        ("bvh", BvhBuildParams::medium_build()),
        ("bvh_slow_build", BvhBuildParams::slow_build()),
    ] {
        let bvh = Bvh::build_with(geometry, params).expect("bvh builds");
        group.bench_function(BenchmarkId::new(label, RAYS), |b| {
            b.iter(|| run_batches(&bvh, &rays, &mut answers))
        });
    }
    group.finish();
}

fn backends(c: &mut Criterion) {
    let (bunny, params) = load("scenes/bunny.toml", || icosphere(0.85, 4));
    bench_scene(c, "bunny", &bunny, &params);
    let (torus_1m, params) = load("scenes/torus_1m.toml", || {
        torus_tilted_about_y(0.6, 0.2, 1024, 512, 45.0)
    });
    bench_scene(c, "torus_1m", &torus_1m, &params);
}

criterion_group!(benches, backends);
criterion_main!(benches);
