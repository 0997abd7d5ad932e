//! Training-step throughput of the thesis network, robust to a noisy machine.
//!
//! `cargo bench --bench nn` reports criterion's mean; on a shared 2-core machine
//! that mean moves by ±15 % from run to run. This example times 40 rounds of about
//! 40 960 rows each (after 30 warm-up steps) and prints the best and the median
//! round, which moves much less. Run it as the trainer would:
//!
//! ```sh
//! RAYON_NUM_THREADS=2 cargo run --release --example train_step_throughput -- 4096
//! ```
//!
//! The rows are uniform in [−2, 2]⁶ with every third label 1: the step's cost does
//! not depend on the values.

use rayvis::nn::adam::Adam;
use rayvis::nn::encoding::Encoding;
use rayvis::nn::network::Network;
use rayvis::nn::spec::Architecture;
use rayvis::nn::train_step::Workspace;
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use std::time::Instant;

fn main() {
    let batch: usize = match std::env::args().nth(1).map(|a| a.parse()) {
        None => 4096,
        Some(Ok(batch)) if batch >= 2 => batch,
        Some(_) => {
            eprintln!("usage: train_step_throughput [BATCH ≥ 2]");
            std::process::exit(2);
        }
    };
    let threads = rayon::current_num_threads();
    let mut rng = stream(1, Domain::Dataset, 0);
    let x: Vec<f32> = (0..batch * 6)
        .map(|_| 4.0 * uniform_f32(&mut rng) - 2.0)
        .collect();
    let y: Vec<u8> = (0..batch).map(|i| (i % 3 == 0) as u8).collect();
    let mut network =
        Network::new(Architecture::thesis(6), Encoding::Raw, 1).expect("thesis shape");
    let mut adam = Adam::new(Default::default(), network.layout.parameters);
    let mut workspace = Workspace::default();
    let mut gradients = vec![0.0; network.layout.parameters];
    // As the trainer does: small batches on one thread, large ones on the pool.
    let step_threads = if batch >= 512 { threads } else { 1 };
    let mut step = || {
        network.train_step(&mut workspace, &x, &y, &mut gradients, true, step_threads);
        adam.update(&mut network.parameters, &gradients);
    };
    (0..30).for_each(|_| step());
    let steps = (40_960 / batch).max(4);
    let mut rates: Vec<f64> = (0..40)
        .map(|_| {
            let start = Instant::now();
            (0..steps).for_each(|_| step());
            (steps * batch) as f64 / start.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    println!(
        "batch {batch}, {threads} threads: best {:.0} k samples/s, median {:.0} k samples/s",
        rates[rates.len() - 1] / 1e3,
        rates[rates.len() / 2] / 1e3
    );
}
