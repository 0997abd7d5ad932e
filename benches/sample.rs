//! Throughput of Algorithm-1 sampling: the batched branch-free warps against the
//! straightforward scalar generator (std `sin_cos`, `SphereCone`, Duff frame —
//! the lead's first `sample_ray`), both drawing the same uniforms from the same
//! PCG32 streams; and, when Embree is available, the whole row generator against
//! Embree's plain occlusion of the same rays.
//!
//! Run: `cargo bench --bench sample` (add `-- embree` for the Embree group only).
//! Scene for the Embree group: `$RAYVIS_BENCH_SCENE` (default `scenes/bunny.toml`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use glam::Vec3;
use rayvis::geometry::Ray;
use rayvis::sampling::algorithm1::{sample_rays, Lanes};
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use rayvis::sampling::warps::{uniform_sphere, SphereCone};
use rayvis::scene::{DirectionSampler, RadialLaw, SamplingParams};
use rayvis::visibility::Visibility;
use std::hint::black_box;

const RAYS: usize = 4096;

fn params(sampler: DirectionSampler) -> SamplingParams {
    SamplingParams {
        alpha: 0.15,
        r_min: 1.0,
        r_max: 7.0,
        radial: RadialLaw::Uniform,
        sampler,
    }
}

/// The first scalar generator, kept verbatim as the baseline.
fn scalar_baseline(p: &SamplingParams, rng: &mut rayvis::sampling::rng::Pcg32) -> Ray {
    let radius = p.r_min + uniform_f32(rng) * (p.r_max - p.r_min);
    let position = radius * uniform_sphere(uniform_f32(rng), uniform_f32(rng));
    let (u1, u2) = (uniform_f32(rng), uniform_f32(rng));
    let direction = match SphereCone::new(position, Vec3::ZERO, p.r_min) {
        Some(cone) => cone.sample(u1, u2),
        None => uniform_sphere(u1, u2),
    };
    Ray::new(position, direction)
}

fn warps(c: &mut Criterion) {
    let mut group = c.benchmark_group("algorithm1");
    group.throughput(Throughput::Elements(RAYS as u64));
    let p = params(DirectionSampler::Cone);
    let mut rays = vec![Ray::new(Vec3::ZERO, Vec3::Z); RAYS];
    group.bench_function("scalar_baseline", |b| {
        b.iter(|| {
            let mut rng = stream(1, Domain::Dataset, 0);
            for ray in rays.iter_mut() {
                *ray = scalar_baseline(&p, &mut rng);
            }
            black_box(&rays);
        })
    });
    group.bench_function("uniforms_five_lanes", |b| {
        let mut sink = vec![[0.0f32; 5]; RAYS];
        b.iter(|| {
            let mut lanes = Lanes::new(1, Domain::Dataset, 0);
            for value in sink.iter_mut() {
                *value = lanes.next_uniforms();
            }
            black_box(&sink);
        })
    });
    group.bench_function("uniforms_one_stream", |b| {
        let mut sink = vec![0.0f32; 5 * RAYS];
        b.iter(|| {
            let mut rng = stream(1, Domain::Dataset, 0);
            for value in sink.iter_mut() {
                *value = uniform_f32(&mut rng);
            }
            black_box(&sink);
        })
    });
    for sampler in [DirectionSampler::Cone, DirectionSampler::Naive] {
        let p = params(sampler);
        group.bench_with_input(
            BenchmarkId::new("batched", format!("{sampler:?}")),
            &p,
            |b, p| {
                b.iter(|| {
                    let mut lanes = Lanes::new(1, Domain::Dataset, 0);
                    sample_rays(p, &mut lanes, &mut rays);
                    black_box(&rays);
                })
            },
        );
    }
    group.finish();
}

/// Answers nothing: isolates sampling + row packing in `generate_rows`.
struct Nothing;
impl Visibility for Nothing {
    fn name(&self) -> &str {
        "nothing"
    }
    fn occluded(&self, _: &[Ray], occluded: &mut [bool]) {
        occluded.fill(false);
    }
}

fn rows(c: &mut Criterion) {
    let mut group = c.benchmark_group("generate_rows");
    let n = 1 << 16;
    group.throughput(Throughput::Elements(n as u64));
    let p = params(DirectionSampler::Cone);
    let mut x = vec![0.0f32; 6 * n];
    let mut y = vec![0u8; n];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    group.bench_function("no_tracing_1_thread", |b| {
        b.iter(|| {
            pool.install(|| {
                rayvis::dataset::generate_rows(&p, &Nothing, 1, Domain::Dataset, 0, &mut x, &mut y)
            })
        })
    });
    group.finish();
}

criterion_group!(benches, warps, rows);
criterion_main!(benches);
