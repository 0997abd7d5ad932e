//! One training step of a [`Network`]: the forward pass in training mode (batch
//! statistics) and the backward pass, over row blocks that may run in parallel.
//!
//! Blocks: a batch of `B` rows is cut into blocks of [`BLOCK_ROWS`] rows (the last
//! one shorter) when `B ≥ 2·BLOCK_ROWS`, and is one block otherwise. Every per-row
//! operation (the layer products, batch-norm normalisation, ReLU, the loss and its
//! gradient, the products of the backward pass) runs block by block; every sum over
//! rows (batch-norm statistics and their backward column sums, weight and bias
//! gradients, the loss) is summed inside each block and the block sums are then
//! added in block order (batch-norm means and variances merge by Chan, Golub and
//! LeVeque's pairwise rule, in f64). The cut depends on `B` alone, so a step gives the same
//! bits on any number of threads: `threads > 1` only lets the blocks of a phase run
//! at once on the current rayon pool. Blocks of 256 rows keep a block's activations
//! (128 KiB per 128-wide matrix) in the core's cache between phases.
//!
//! Phases (each one pass over the blocks, the only synchronisation points):
//! forward, per batch-norm layer, (1) products with each block's mean and squared
//! deviations, (2) normalise, scale, shift, ReLU; a dense layer is one phase; then
//! the loss. Backward, per layer, one phase: `∂z`, the block's weight-gradient term,
//! the input gradient, and the layer below's ReLU mask and column sums `Σdy`,
//! `Σdy·x̂`. With one block (batches under 512 rows) the arithmetic is the plain
//! whole-batch one. Shapes and formulas are those of [`super::network`] and
//! [`batch_norm`].

use super::batch_norm::{self, BatchStatistics};
use super::encoding::RAW_ROW;
use super::loss;
use super::matmul;
use super::network::Network;
use rayon::prelude::*;

/// Rows per block of a large batch.
pub const BLOCK_ROWS: usize = 256;

/// Rows per block for a batch of `rows` rows (see the module docs).
pub fn block_rows(rows: usize) -> usize {
    if rows >= 2 * BLOCK_ROWS {
        BLOCK_ROWS
    } else {
        rows.max(1)
    }
}

/// Scratch buffers of one forward/backward pass (reused across steps).
#[derive(Debug, Default)]
pub struct Workspace {
    /// `activations[0]` is the encoded input; `activations[l + 1]` the output of layer `l`.
    activations: Vec<Vec<f32>>,
    /// Pre-normalisation products `zₗ` of batch-norm layers.
    products: Vec<Vec<f32>>,
    /// Normalised `x̂ₗ` of batch-norm layers.
    normalised: Vec<Vec<f32>>,
    /// Batch statistics per layer.
    batch_statistics: Vec<BatchStatistics>,
    /// Labels as floats.
    labels: Vec<f32>,
    /// ∂L/∂(output of the current layer), `B × outₗ`.
    gradient_output: Vec<f32>,
    /// ∂L/∂zₗ of batch-norm layers, `B × outₗ`.
    gradient_product: Vec<f32>,
    /// ∂L/∂(input of the current layer), `B × inₗ`.
    gradient_input: Vec<f32>,
    /// Per-block weight-gradient terms, `blocks × outₗ × inₗ`.
    partial_weights: Vec<f32>,
}

/// What one training step measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    /// Mean loss of the batch.
    pub loss: f64,
    /// Rows classified right (`logit > 0` ⇔ `y = 1`).
    pub correct: usize,
}

/// Run `work` on every item, on the rayon pool when `parallel`; results in item order.
fn map_blocks<T, R, F>(items: Vec<T>, parallel: bool, work: F) -> Vec<R>
where
    T: Send,
    R: Send,
    F: Fn(T) -> R + Sync + Send,
{
    if parallel {
        items.into_par_iter().map(work).collect()
    } else {
        items.into_iter().map(work).collect()
    }
}

/// Add per-block column sums in block order into `total` (overwritten).
fn sum_blocks(parts: &[Vec<f32>], total: &mut [f32]) {
    total.iter_mut().for_each(|t| *t = 0.0);
    for part in parts {
        total.iter_mut().zip(part).for_each(|(t, p)| *t += p);
    }
}

impl Network {
    /// Forward in training mode (batch statistics; running statistics updated when
    /// `update_running`), then backward: fills `gradients` (layout-sized) and returns
    /// the batch's loss and accuracy. `raw` is `B × 6`, `labels` `B` values in {0, 1}.
    pub fn train_step(
        &mut self,
        workspace: &mut Workspace,
        raw: &[f32],
        labels: &[u8],
        gradients: &mut [f32],
        update_running: bool,
        threads: usize,
    ) -> StepResult {
        let step = block_rows(labels.len());
        let mut run = || {
            self.train_step_in_blocks(
                workspace,
                raw,
                labels,
                gradients,
                update_running,
                threads,
                step,
            )
        };
        if threads > 1 && rayon::current_thread_index().is_none() {
            // Run the step on a pool thread: the calling thread then takes part in
            // every phase instead of waking up after each one.
            rayon::scope(|_| run())
        } else {
            run()
        }
    }

    /// [`Network::train_step`] with blocks of `step` rows (tests compare cuts).
    #[allow(clippy::too_many_arguments)] // train_step's arguments and the cut
    pub(crate) fn train_step_in_blocks(
        &mut self,
        workspace: &mut Workspace,
        raw: &[f32],
        labels: &[u8],
        gradients: &mut [f32],
        update_running: bool,
        threads: usize,
        step: usize,
    ) -> StepResult {
        let rows = labels.len();
        assert_eq!(raw.len(), rows * RAW_ROW);
        assert_eq!(gradients.len(), self.layout.parameters);
        let step = step.clamp(1, rows.max(1));
        let parallel = threads > 1 && rows > step;
        self.forward_train(workspace, raw, rows, step, update_running, parallel);
        let ws = workspace;
        let last = self.layout.layers.len() - 1;
        ws.labels.clear();
        ws.labels.extend(labels.iter().map(|&y| y as f32));
        let widest = self.layout.widest();
        ws.gradient_output.resize(rows * widest, 0.0);
        let scale = 1.0 / rows as f32;
        // The loss and ∂L/∂logit per block, and the output layer's column sums.
        let Workspace {
            activations,
            normalised,
            labels,
            gradient_output,
            ..
        } = &mut *ws;
        let (activations, normalised, labels) = (&*activations, &*normalised, &*labels);
        let items: Vec<_> = gradient_output[..rows]
            .chunks_mut(step)
            .enumerate()
            .collect();
        let output_layer = &self.layout.layers[last];
        let parts = map_blocks(items, parallel, |(block, gradient)| {
            let logits = &activations[last + 1][block * step..][..gradient.len()];
            let labels = &labels[block * step..][..gradient.len()];
            let correct = logits
                .iter()
                .zip(labels)
                .filter(|(&z, &y)| (z > 0.0) == (y == 1.0))
                .count();
            let loss = loss::loss_sum_and_gradient(logits, labels, gradient, scale);
            let sums = below_sums(
                output_layer,
                activations,
                normalised,
                last,
                block * step,
                gradient,
            );
            (loss, correct, sums)
        });
        let loss = parts.iter().map(|p| p.0).sum::<f64>() / rows as f64;
        let correct = parts.iter().map(|p| p.1).sum();
        let sums = parts.into_iter().map(|p| p.2).collect();
        self.backward(ws, rows, step, gradients, sums, parallel);
        StepResult { loss, correct }
    }

    fn forward_train(
        &mut self,
        ws: &mut Workspace,
        raw: &[f32],
        rows: usize,
        step: usize,
        update_running: bool,
        parallel: bool,
    ) {
        let layers = self.layout.layers.len();
        ws.activations.resize_with(layers + 1, Vec::new);
        ws.products.resize_with(layers, Vec::new);
        ws.normalised.resize_with(layers, Vec::new);
        ws.batch_statistics
            .resize_with(layers, BatchStatistics::default);
        ws.activations[0].resize(rows * self.architecture.input, 0.0);
        self.encoding.encode(raw, &mut ws.activations[0]);
        for (index, layer) in self.layout.layers.iter().enumerate() {
            let (inputs, outputs, relu) = (layer.inputs, layer.outputs, layer.relu);
            let (before, after) = ws.activations.split_at_mut(index + 1);
            let input = &before[index][..rows * inputs];
            let output = &mut after[0];
            output.resize(rows * outputs, 0.0);
            let weight = &self.parameters[layer.weight.clone()];
            let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) else {
                // Dense (+ bias) (+ ReLU): no sum over rows.
                let bias = layer.bias.clone().map(|b| &self.parameters[b]);
                let items: Vec<_> = input
                    .chunks(step * inputs)
                    .zip(output.chunks_mut(step * outputs))
                    .collect();
                map_blocks(items, parallel, |(a, out)| {
                    let n = a.len() / inputs;
                    matmul::forward(n, outputs, inputs, a, weight, out, 1);
                    for row in out.chunks_exact_mut(outputs) {
                        if let Some(bias) = bias {
                            row.iter_mut().zip(bias).for_each(|(o, b)| *o += b);
                        }
                        if relu {
                            row.iter_mut().for_each(|o| *o = o.max(0.0));
                        }
                    }
                });
                continue;
            };
            let product = &mut ws.products[index];
            product.resize(rows * outputs, 0.0);
            let statistics = &mut ws.batch_statistics[index];
            // Products, and each block's mean and sum of squared deviations from
            // that mean (two passes over the block while it is in cache).
            let items: Vec<_> = input
                .chunks(step * inputs)
                .zip(product.chunks_mut(step * outputs))
                .collect();
            let parts = map_blocks(items, parallel, |(a, z)| {
                let n = a.len() / inputs;
                matmul::forward(n, outputs, inputs, a, weight, z, 1);
                let mut mean = vec![0.0f32; outputs];
                batch_norm::add_column_sums(outputs, z, &mut mean);
                batch_norm::finish_mean(n, &mut mean);
                let mut squares = vec![0.0f32; outputs];
                batch_norm::add_squared_deviations(outputs, z, &mean, &mut squares);
                (n, mean, squares)
            });
            merge_block_statistics(&parts, statistics);
            batch_norm::finish_variance(rows, statistics);
            // Normalise, scale, shift, ReLU.
            let normalised = &mut ws.normalised[index];
            normalised.resize(rows * outputs, 0.0);
            let (gamma, beta) = (
                &self.parameters[gamma.clone()],
                &self.parameters[beta.clone()],
            );
            let statistics = &*statistics;
            let items: Vec<_> = product
                .chunks(step * outputs)
                .zip(normalised.chunks_mut(step * outputs))
                .zip(output.chunks_mut(step * outputs))
                .collect();
            map_blocks(items, parallel, |((z, x_hat), out)| {
                batch_norm::normalise(outputs, z, statistics, gamma, beta, x_hat, out, relu);
            });
            if update_running {
                let mean_range = layer
                    .running_mean
                    .clone()
                    .expect("layout pairs mean with γ");
                let variance_range = layer
                    .running_variance
                    .clone()
                    .expect("layout pairs variance with γ");
                let (head, tail) = self.statistics.split_at_mut(variance_range.start);
                batch_norm::update_running(
                    rows,
                    statistics,
                    &mut head[mean_range],
                    &mut tail[..variance_range.len()],
                );
            }
        }
    }

    /// Backward from `gradient_output` (∂L/∂logit, already through [`below_sums`],
    /// whose per-block results are `sums`).
    fn backward(
        &self,
        ws: &mut Workspace,
        rows: usize,
        step: usize,
        gradients: &mut [f32],
        mut sums: Vec<Vec<f32>>,
        parallel: bool,
    ) {
        let widest = self.layout.widest();
        let blocks = rows.div_ceil(step);
        ws.gradient_product.resize(rows * widest, 0.0);
        ws.gradient_input.resize(rows * widest, 0.0);
        for (index, layer) in self.layout.layers.iter().enumerate().rev() {
            let (inputs, outputs) = (layer.inputs, layer.outputs);
            let mut totals = vec![0.0f32; 2 * outputs];
            sum_blocks(&sums, &mut totals);
            let (d_gamma, d_beta) = totals.split_at(outputs);
            if let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) {
                gradients[gamma.clone()].copy_from_slice(d_gamma);
                gradients[beta.clone()].copy_from_slice(d_beta);
            } else if let Some(bias) = &layer.bias {
                gradients[bias.clone()].copy_from_slice(d_beta);
            }
            // Per block: ∂z, the weight-gradient term, the input gradient and
            // (for the layer below) its ReLU mask and column sums.
            let gamma = layer.gamma.clone().map(|g| &self.parameters[g]);
            let weight = &self.parameters[layer.weight.clone()];
            let weights = outputs * inputs;
            ws.partial_weights.resize(blocks * weights, 0.0);
            let Workspace {
                activations,
                normalised,
                batch_statistics,
                gradient_output,
                gradient_product,
                gradient_input,
                partial_weights,
                ..
            } = &mut *ws;
            let d_output = &gradient_output[..rows * outputs];
            let items: Vec<_> = gradient_product[..rows * outputs]
                .chunks_mut(step * outputs)
                .zip(partial_weights.chunks_mut(weights))
                .zip(gradient_input[..rows * inputs].chunks_mut(step * inputs))
                .enumerate()
                .collect();
            let (activations, normalised, batch_statistics) =
                (&*activations, &*normalised, &*batch_statistics);
            sums = map_blocks(items, parallel, |(block, ((dz, partial), d_a))| {
                let first = block * step;
                let n = d_a.len() / inputs;
                let dy = &d_output[first * outputs..][..n * outputs];
                let dz: &[f32] = match gamma {
                    Some(gamma) => {
                        let x_hat = &normalised[index][first * outputs..][..n * outputs];
                        let dz = &mut dz[..n * outputs];
                        batch_norm::backward_input(
                            rows,
                            outputs,
                            dy,
                            x_hat,
                            gamma,
                            &batch_statistics[index],
                            d_gamma,
                            d_beta,
                            dz,
                        );
                        dz
                    }
                    None => dy,
                };
                let a = &activations[index][first * inputs..][..n * inputs];
                matmul::weight_gradient(n, outputs, inputs, dz, a, partial, 1);
                if index == 0 {
                    return Vec::new();
                }
                // ∂L/∂aₗ = ∂zₗ · Wₗ is the layer below's ∂output.
                matmul::input_gradient(n, outputs, inputs, dz, weight, d_a, 1);
                below_sums(
                    &self.layout.layers[index - 1],
                    activations,
                    normalised,
                    index - 1,
                    first,
                    d_a,
                )
            });
            let d_weight = &mut gradients[layer.weight.clone()];
            d_weight.copy_from_slice(&ws.partial_weights[..weights]);
            for partial in ws.partial_weights[weights..blocks * weights].chunks(weights) {
                d_weight.iter_mut().zip(partial).for_each(|(d, p)| *d += p);
            }
            std::mem::swap(&mut ws.gradient_output, &mut ws.gradient_input);
        }
    }
}

/// Backward through layer `index`'s ReLU (whose output is `activations[index +
/// 1]`), in place on `d_output`, the block of its output gradient that starts at
/// row `first_row`; then that block's column sums: `[Σdy·x̂ | Σdy]` for a
/// batch-norm layer, `[0 | Σdy]` (the bias gradient) otherwise.
fn below_sums(
    layer: &super::spec::LayerSlots,
    activations: &[Vec<f32>],
    normalised: &[Vec<f32>],
    index: usize,
    first_row: usize,
    d_output: &mut [f32],
) -> Vec<f32> {
    let outputs = layer.outputs;
    let range = first_row * outputs..first_row * outputs + d_output.len();
    if layer.relu {
        batch_norm::mask_relu(d_output, &activations[index + 1][range.clone()]);
    }
    let mut sums = vec![0.0f32; 2 * outputs];
    let (d_gamma, d_beta) = sums.split_at_mut(outputs);
    if layer.gamma.is_some() {
        let x_hat = &normalised[index][range];
        batch_norm::add_backward_sums(outputs, d_output, x_hat, d_gamma, d_beta);
    } else {
        batch_norm::add_column_sums(outputs, d_output, d_beta);
    }
    sums
}

/// Batch mean and summed squared deviations from per-block `(rows, mean, squared
/// deviations)`, merged in block order (Chan, Golub & LeVeque's pairwise update, in
/// f64); one block is taken as it is. Leaves the sums in `statistics.variance`.
fn merge_block_statistics(parts: &[(usize, Vec<f32>, Vec<f32>)], statistics: &mut BatchStatistics) {
    let columns = parts[0].1.len();
    statistics.mean.clear();
    statistics.variance.clear();
    if let [(_, mean, squares)] = parts {
        statistics.mean.extend_from_slice(mean);
        statistics.variance.extend_from_slice(squares);
        return;
    }
    let mut count = 0.0f64;
    let mut mean = vec![0.0f64; columns];
    let mut squares = vec![0.0f64; columns];
    for (n, block_mean, block_squares) in parts {
        let n = *n as f64;
        let total = count + n;
        for j in 0..columns {
            let delta = block_mean[j] as f64 - mean[j];
            mean[j] += delta * n / total;
            squares[j] += block_squares[j] as f64 + delta * delta * count * n / total;
        }
        count = total;
    }
    statistics.mean.extend(mean.iter().map(|&m| m as f32));
    statistics
        .variance
        .extend(squares.iter().map(|&s| s as f32));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::encoding::Encoding;
    use crate::nn::spec::Architecture;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

    fn batch(rows: usize) -> (Vec<f32>, Vec<u8>) {
        let mut rng = stream(5, Domain::Validation, 77);
        let x = (0..rows * RAW_ROW)
            .map(|_| 4.0 * uniform_f32(&mut rng) - 2.0)
            .collect();
        let y = (0..rows).map(|i| ((i * 7) % 3 == 0) as u8).collect();
        (x, y)
    }

    #[test]
    fn cutting_the_batch_into_blocks_changes_only_rounding() {
        let network = Network::new(Architecture::thesis(6), Encoding::Raw, 4).unwrap();
        // 1000 rows: blocks of 256, 256, 256, 232 against one block of 1000.
        let (x, y) = batch(1000);
        let run = |step: usize, threads: usize| {
            let mut network = network.clone();
            let mut workspace = Workspace::default();
            let mut gradients = vec![0.0f32; network.layout.parameters];
            let result = crate::commands::common::with_threads(threads, || {
                network.train_step_in_blocks(
                    &mut workspace,
                    &x,
                    &y,
                    &mut gradients,
                    true,
                    threads,
                    step,
                )
            })
            .unwrap();
            (result, gradients, network.statistics)
        };
        let (whole, whole_gradients, whole_statistics) = run(1000, 1);
        let (blocked, blocked_gradients, blocked_statistics) = run(256, 2);
        assert_eq!(whole.correct, blocked.correct);
        assert!((whole.loss - blocked.loss).abs() < 1e-6 * whole.loss.abs());
        let scale = whole_gradients.iter().fold(0.0f32, |m, g| m.max(g.abs()));
        assert!(scale > 0.0);
        for (index, (a, b)) in whole_gradients.iter().zip(&blocked_gradients).enumerate() {
            assert!(
                (a - b).abs() <= 1e-4 * scale,
                "gradient {index}: {a} vs {b}"
            );
        }
        for (a, b) in whole_statistics.iter().zip(&blocked_statistics) {
            assert!((a - b).abs() <= 1e-5 * (1.0 + a.abs()), "{a} vs {b}");
        }
        // The default cut of 1000 rows is the 256-row one, on any thread count.
        assert_eq!(block_rows(1000), 256);
        let (again, again_gradients, _) = run(256, 1);
        assert_eq!(
            (again.loss, again_gradients),
            (blocked.loss, blocked_gradients)
        );
    }

    #[test]
    fn small_batches_are_one_block() {
        assert_eq!(block_rows(128), 128);
        assert_eq!(block_rows(511), 511);
        assert_eq!(block_rows(512), 256);
        assert_eq!(block_rows(0), 1);
    }
}
