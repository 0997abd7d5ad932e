//! Network throughput: training steps (batch 128 and 4096), batched inference, and
//! the GEMM back ends side by side at the shapes a 128-wide layer uses.
//!
//! Run: `CARGO_TARGET_DIR=/work/target cargo bench --bench nn` (criterion reports
//! elements/s = samples/s). Thread count: `RAYON_NUM_THREADS` (default all cores).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rayon::prelude::*;
use rayvis::nn::adam::Adam;
use rayvis::nn::encoding::Encoding;
use rayvis::nn::file::ModelMetadata;
use rayvis::nn::model::Model;
use rayvis::nn::network::Network;
use rayvis::nn::spec::Architecture;
use rayvis::nn::train_step::Workspace;
use std::time::Duration;

fn rays(rows: usize) -> (Vec<f32>, Vec<u8>) {
    let x = (0..rows * 6)
        .map(|i| ((i * 2_654_435_761usize) % 1000) as f32 / 150.0 - 3.3)
        .collect();
    let y = (0..rows).map(|i| (i % 5 == 0) as u8).collect();
    (x, y)
}

fn training(c: &mut Criterion) {
    let mut group = c.benchmark_group("train_step");
    group
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(20);
    let threads = rayon::current_num_threads();
    for batch in [128usize, 4096] {
        let (x, y) = rays(batch);
        let mut network = Network::new(Architecture::thesis(6), Encoding::Raw, 1).unwrap();
        let mut adam = Adam::new(Default::default(), network.layout.parameters);
        let mut workspace = Workspace::default();
        let mut gradients = vec![0.0; network.layout.parameters];
        // As the trainer does: small batches single-threaded GEMMs, large ones on the pool.
        let gemm_threads = if batch >= 512 { threads } else { 1 };
        group.throughput(Throughput::Elements(batch as u64));
        group.bench_function(BenchmarkId::new("thesis_mlp", batch), |b| {
            b.iter(|| {
                network.train_step(&mut workspace, &x, &y, &mut gradients, true, gemm_threads);
                adam.update(&mut network.parameters, &gradients);
            })
        });
    }
    group.finish();
}

fn inference(c: &mut Criterion) {
    let mut group = c.benchmark_group("inference");
    group
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(20);
    let network = Network::new(Architecture::thesis(6), Encoding::Raw, 1).unwrap();
    let metadata = ModelMetadata::untrained(&network);
    let model = Model::from_network(&network, metadata);
    let rows = 1 << 18;
    let (x, _) = rays(rows);
    let mut out = vec![0.0f32; rows];
    group.throughput(Throughput::Elements(rows as u64));
    // Callers parallelise over batches of 4096 queries; each call is single-threaded.
    group.bench_function("logits_batch_4096_parallel", |b| {
        b.iter(|| {
            x.par_chunks(4096 * 6)
                .zip(out.par_chunks_mut(4096))
                .for_each(|(x, o)| model.logits_batch(x, o));
        })
    });
    group.bench_function("logits_batch_4096_one_thread", |b| {
        b.iter(|| {
            x.chunks(4096 * 6)
                .zip(out.chunks_mut(4096))
                .for_each(|(x, o)| model.logits_batch(x, o));
        })
    });
    group.finish();
}

/// `c (m×128) = a (m×128) · bᵀ` on gemm and on matrixmultiply, single-threaded.
fn gemm_back_ends(c: &mut Criterion) {
    let mut group = c.benchmark_group("gemm_m_x_128_x_128");
    group
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(20);
    for m in [128usize, 4096] {
        let (n, k) = (128usize, 128usize);
        let a: Vec<f32> = (0..m * k).map(|i| (i % 17) as f32 * 0.1).collect();
        let b: Vec<f32> = (0..n * k).map(|i| (i % 13) as f32 * 0.1).collect();
        let mut out = vec![0.0f32; m * n];
        group.throughput(Throughput::Elements((m * n * k) as u64));
        group.bench_function(BenchmarkId::new("gemm", m), |bench| {
            bench.iter(|| rayvis::nn::matmul::forward(m, n, k, &a, &b, &mut out, 1))
        });
        group.bench_function(BenchmarkId::new("matrixmultiply", m), |bench| {
            bench.iter(|| unsafe {
                // c = a · bᵀ: b is n×k row-major, read as k×n with row stride 1, column stride k.
                matrixmultiply::sgemm(
                    m,
                    k,
                    n,
                    1.0,
                    a.as_ptr(),
                    k as isize,
                    1,
                    b.as_ptr(),
                    1,
                    k as isize,
                    0.0,
                    out.as_mut_ptr(),
                    n as isize,
                    1,
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, training, inference, gemm_back_ends);
criterion_main!(benches);
