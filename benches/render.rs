//! Rendering throughput in camera samples per second (each: one camera ray, one
//! light sample, at most one shadow segment) for the bunny under the soft light,
//! 320×240, at 4 and 64 spp, on 2 threads, with Embree and the BVH.
//!
//! Run: `cargo bench --bench render` (criterion reports elements/s = samples/s).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rayvis::accel::{build_backend, Backend};
use rayvis::render::{render, RenderOptions, ShadowBackends};
use rayvis::scene::{Scene, SceneOverrides};
use std::path::Path;

fn bench_render(c: &mut Criterion) {
    let scene = Scene::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bunny_soft.toml"),
        &SceneOverrides::default(),
    )
    .expect("load scenes/bunny_soft.toml");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut group = c.benchmark_group("render_bunny_soft_2_threads");
    group.sample_size(10);
    for backend in [Backend::Embree, Backend::Bvh] {
        let tracer = build_backend(backend, &scene.geometry).expect("back end");
        let shadows = ShadowBackends::same(tracer.as_ref());
        for spp in [4u32, 64] {
            let samples = scene.camera.width as u64 * scene.camera.height as u64 * spp as u64;
            group.throughput(Throughput::Elements(samples));
            let options = RenderOptions {
                spp,
                seed: 1,
                ..RenderOptions::default()
            };
            group.bench_function(format!("{backend:?}/{spp}spp").to_lowercase(), |b| {
                b.iter(|| {
                    pool.install(|| render(&scene, tracer.as_ref(), &shadows, &options).unwrap())
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
