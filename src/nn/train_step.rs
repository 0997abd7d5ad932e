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
//! Phases. Each block has its own buffers (`Block`); a phase is one task per
//! block, and the phases are the only synchronisation points. Forward: a block runs
//! through dense layers and stops at each batch-norm layer with its products and
//! their block mean and squared deviations; once all blocks have stopped, the
//! statistics are merged and the next phase normalises (scale, shift, ReLU) and
//! runs on to the next stop, the last one ending in the loss and ∂L/∂logit. The
//! thesis network takes three forward phases. Backward, one phase per layer: `∂z`,
//! the block's weight-gradient term, the input gradient, and the layer below's
//! ReLU mask and column sums `Σdy`, `Σdy·x̂`. With one block (batches under 512
//! rows) the arithmetic is the plain whole-batch one. Shapes and formulas are
//! those of [`super::network`] and [`batch_norm`].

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

/// One block's rows and buffers; the tasks of a phase each own one block.
#[derive(Debug, Default)]
struct Block {
    /// First row of the block in the batch.
    first_row: usize,
    /// Rows in the block.
    rows: usize,
    /// `activations[0]` is the encoded input; `activations[l + 1]` the output of layer `l`.
    activations: Vec<Vec<f32>>,
    /// Pre-normalisation products `zₗ` of batch-norm layers.
    products: Vec<Vec<f32>>,
    /// Normalised `x̂ₗ` of batch-norm layers.
    normalised: Vec<Vec<f32>>,
    /// ∂L/∂(output of the current layer).
    d_output: Vec<f32>,
    /// ∂L/∂zₗ of a batch-norm layer.
    d_product: Vec<f32>,
    /// ∂L/∂(input of the current layer).
    d_input: Vec<f32>,
    /// This block's term of the current layer's weight gradient.
    d_weight: Vec<f32>,
}

/// Scratch buffers of one forward/backward pass (reused across steps).
#[derive(Debug, Default)]
pub struct Workspace {
    blocks: Vec<Block>,
    /// `Wₗᵀ` of every batch-norm layer (empty for the others), for this step.
    transposed: Vec<Vec<f32>>,
    /// Batch statistics per layer.
    batch_statistics: Vec<BatchStatistics>,
}

/// What one training step measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    /// Mean loss of the batch.
    pub loss: f64,
    /// Rows classified right (`logit > 0` ⇔ `y = 1`).
    pub correct: usize,
}

/// Where a block's forward run stopped.
enum Stop {
    /// At batch-norm layer `layer`: the block's rows, column means and summed
    /// squared deviations of `z`, which need the whole batch before normalising.
    Statistics {
        layer: usize,
        rows: usize,
        mean: Vec<f32>,
        squares: Vec<f32>,
    },
    /// Through the output: summed loss, rows right, and the output layer's column
    /// sums for the backward pass.
    Done {
        loss: f64,
        correct: usize,
        sums: Vec<f32>,
    },
}

/// Run `work` on every block, on the rayon pool when `parallel`; results in block order.
fn map_blocks<R, F>(blocks: &mut [Block], parallel: bool, work: F) -> Vec<R>
where
    R: Send,
    F: Fn(&mut Block) -> R + Sync + Send,
{
    if parallel {
        blocks.par_iter_mut().map(work).collect()
    } else {
        blocks.iter_mut().map(work).collect()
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
        let layers = self.layout.layers.len();
        let Workspace {
            blocks,
            transposed,
            batch_statistics,
        } = workspace;
        transposed.resize_with(layers, Vec::new);
        for (layer, t) in self.layout.layers.iter().zip(transposed.iter_mut()) {
            if layer.gamma.is_some() {
                let weight = &self.parameters[layer.weight.clone()];
                matmul::transpose(layer.outputs, layer.inputs, weight, t);
            }
        }
        blocks.resize_with(rows.div_ceil(step), Block::default);
        batch_statistics.resize_with(layers, BatchStatistics::default);
        for (index, block) in blocks.iter_mut().enumerate() {
            block.first_row = index * step;
            block.rows = step.min(rows - block.first_row);
            block.activations.resize_with(layers + 1, Vec::new);
            block.products.resize_with(layers, Vec::new);
            block.normalised.resize_with(layers, Vec::new);
        }
        // Forward: each block runs through dense layers and stops at each batch-norm
        // layer, whose statistics need every block; the last run ends in the loss.
        let context = Forward {
            network: self,
            transposed: transposed.as_slice(),
            raw,
            labels,
            rows,
        };
        let mut stops = map_blocks(blocks, parallel, |block| {
            context.encode(block);
            context.run(block, 0)
        });
        let (loss, correct, sums) = loop {
            match &stops[0] {
                Stop::Statistics { layer, .. } => {
                    let layer = *layer;
                    let parts: Vec<_> = stops
                        .into_iter()
                        .map(|stop| match stop {
                            Stop::Statistics {
                                rows,
                                mean,
                                squares,
                                ..
                            } => (rows, mean, squares),
                            Stop::Done { .. } => {
                                unreachable!("every block stops at the same layer")
                            }
                        })
                        .collect();
                    let statistics = &mut batch_statistics[layer];
                    merge_block_statistics(&parts, statistics);
                    batch_norm::finish_variance(rows, statistics);
                    let statistics: &[BatchStatistics] = batch_statistics;
                    stops = map_blocks(blocks, parallel, |block| {
                        context.normalise(block, layer, &statistics[layer]);
                        context.run(block, layer + 1)
                    });
                }
                Stop::Done { .. } => {
                    let mut loss = 0.0;
                    let mut correct = 0;
                    let mut sums = Vec::with_capacity(stops.len());
                    for stop in stops {
                        if let Stop::Done {
                            loss: block_loss,
                            correct: block_correct,
                            sums: block_sums,
                        } = stop
                        {
                            loss += block_loss;
                            correct += block_correct;
                            sums.push(block_sums);
                        }
                    }
                    break (loss / rows as f64, correct, sums);
                }
            }
        };
        if update_running {
            for (layer, statistics) in self.layout.layers.iter().zip(batch_statistics.iter()) {
                if let (Some(mean), Some(variance)) = (&layer.running_mean, &layer.running_variance)
                {
                    let (head, tail) = self.statistics.split_at_mut(variance.start);
                    batch_norm::update_running(
                        rows,
                        statistics,
                        &mut head[mean.clone()],
                        &mut tail[..variance.len()],
                    );
                }
            }
        }
        self.backward(blocks, batch_statistics, rows, gradients, sums, parallel);
        StepResult { loss, correct }
    }

    /// Backward from each block's `d_output` (∂L/∂logit, already through
    /// [`below_sums`], whose per-block results are `sums`).
    fn backward(
        &self,
        blocks: &mut [Block],
        batch_statistics: &[BatchStatistics],
        rows: usize,
        gradients: &mut [f32],
        mut sums: Vec<Vec<f32>>,
        parallel: bool,
    ) {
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
            let statistics = &batch_statistics[index];
            sums = map_blocks(blocks, parallel, |block| {
                let n = block.rows;
                block.d_weight.resize(outputs * inputs, 0.0);
                let dy = &block.d_output[..n * outputs];
                let dz: &[f32] = match gamma {
                    Some(gamma) => {
                        block.d_product.resize(n * outputs, 0.0);
                        batch_norm::backward_input(
                            rows,
                            outputs,
                            dy,
                            &block.normalised[index],
                            gamma,
                            statistics,
                            d_gamma,
                            d_beta,
                            &mut block.d_product,
                        );
                        &block.d_product
                    }
                    None => dy,
                };
                let a = &block.activations[index];
                matmul::weight_gradient(n, outputs, inputs, dz, a, &mut block.d_weight, 1);
                if index == 0 {
                    return Vec::new();
                }
                // ∂L/∂aₗ = ∂zₗ · Wₗ is the layer below's ∂output.
                block.d_input.resize(n * inputs, 0.0);
                matmul::input_gradient(n, outputs, inputs, dz, weight, &mut block.d_input, 1);
                std::mem::swap(&mut block.d_output, &mut block.d_input);
                below_sums(
                    &self.layout.layers[index - 1],
                    &block.activations[index],
                    block.normalised[index - 1].as_slice(),
                    &mut block.d_output[..n * inputs],
                )
            });
            let d_weight = &mut gradients[layer.weight.clone()];
            d_weight.copy_from_slice(&blocks[0].d_weight);
            for block in &blocks[1..] {
                d_weight
                    .iter_mut()
                    .zip(&block.d_weight)
                    .for_each(|(d, p)| *d += p);
            }
        }
    }
}

/// What every forward task of a step shares.
struct Forward<'a> {
    network: &'a Network,
    /// `Wₗᵀ` of the batch-norm layers.
    transposed: &'a [Vec<f32>],
    raw: &'a [f32],
    labels: &'a [u8],
    rows: usize,
}

impl Forward<'_> {
    /// The block's encoded input.
    fn encode(&self, block: &mut Block) {
        let network = self.network;
        let raw = &self.raw[block.first_row * RAW_ROW..(block.first_row + block.rows) * RAW_ROW];
        block.activations[0].resize(block.rows * network.architecture.input, 0.0);
        network.encoding.encode(raw, &mut block.activations[0]);
    }

    /// From layer `from` on: dense layers through; at a batch-norm layer, its
    /// products and block statistics; after the output, the loss.
    fn run(&self, block: &mut Block, from: usize) -> Stop {
        let network = self.network;
        let n = block.rows;
        for index in from..network.layout.layers.len() {
            let layer = &network.layout.layers[index];
            let (inputs, outputs, relu) = (layer.inputs, layer.outputs, layer.relu);
            let weight = &network.parameters[layer.weight.clone()];
            let (before, after) = block.activations.split_at_mut(index + 1);
            let input = &before[index][..n * inputs];
            if layer.gamma.is_some() {
                let z = &mut block.products[index];
                z.resize(n * outputs, 0.0);
                let mut mean = vec![0.0f32; outputs];
                let transposed = &self.transposed[index];
                matmul::forward_transposed(
                    n,
                    outputs,
                    inputs,
                    input,
                    transposed,
                    z,
                    Some(&mut mean),
                );
                batch_norm::finish_mean(n, &mut mean);
                let mut squares = vec![0.0f32; outputs];
                batch_norm::add_squared_deviations(outputs, z, &mean, &mut squares);
                return Stop::Statistics {
                    layer: index,
                    rows: n,
                    mean,
                    squares,
                };
            }
            let output = &mut after[0];
            output.resize(n * outputs, 0.0);
            matmul::forward(n, outputs, inputs, input, weight, output, 1);
            let bias = layer.bias.clone().map(|b| &network.parameters[b]);
            for row in output.chunks_exact_mut(outputs) {
                if let Some(bias) = bias {
                    row.iter_mut().zip(bias).for_each(|(o, b)| *o += b);
                }
                if relu {
                    row.iter_mut().for_each(|o| *o = o.max(0.0));
                }
            }
        }
        self.loss(block)
    }

    /// Normalise, scale, shift and ReLU batch-norm layer `index` of the block.
    fn normalise(&self, block: &mut Block, index: usize, statistics: &BatchStatistics) {
        let network = self.network;
        let layer = &network.layout.layers[index];
        let (gamma, beta) = (
            layer.gamma.clone().expect("a batch-norm layer"),
            layer.beta.clone().expect("a batch-norm layer"),
        );
        let len = block.rows * layer.outputs;
        block.normalised[index].resize(len, 0.0);
        block.activations[index + 1].resize(len, 0.0);
        batch_norm::normalise(
            layer.outputs,
            &block.products[index],
            statistics,
            &network.parameters[gamma],
            &network.parameters[beta],
            &mut block.normalised[index],
            &mut block.activations[index + 1],
            layer.relu,
        );
    }

    /// The block's summed loss, rows right, ∂L/∂logit (into `d_output`, scaled
    /// by 1/B) and the output layer's column sums.
    fn loss(&self, block: &mut Block) -> Stop {
        let network = self.network;
        let last = network.layout.layers.len() - 1;
        let n = block.rows;
        let logits = &block.activations[last + 1][..n];
        let labels: Vec<f32> = self.labels[block.first_row..block.first_row + n]
            .iter()
            .map(|&y| y as f32)
            .collect();
        let correct = logits
            .iter()
            .zip(&labels)
            .filter(|(&z, &y)| (z > 0.0) == (y == 1.0))
            .count();
        block.d_output.resize(n, 0.0);
        let loss = loss::loss_sum_and_gradient(
            logits,
            &labels,
            &mut block.d_output,
            1.0 / self.rows as f32,
        );
        let sums = below_sums(
            &network.layout.layers[last],
            &block.activations[last + 1],
            block.normalised[last].as_slice(),
            &mut block.d_output,
        );
        Stop::Done {
            loss,
            correct,
            sums,
        }
    }
}

/// Backward through a layer's ReLU (`activation` is that layer's output, in the
/// block), in place on `d_output`, the block's gradient of that output; then the
/// block's column sums: `[Σdy·x̂ | Σdy]` for a batch-norm layer (`normalised` is
/// its x̂), `[0 | Σdy]` (the bias gradient) otherwise.
fn below_sums(
    layer: &super::spec::LayerSlots,
    activation: &[f32],
    normalised: &[f32],
    d_output: &mut [f32],
) -> Vec<f32> {
    let outputs = layer.outputs;
    if layer.relu {
        batch_norm::mask_relu(d_output, &activation[..d_output.len()]);
    }
    let mut sums = vec![0.0f32; 2 * outputs];
    let (d_gamma, d_beta) = sums.split_at_mut(outputs);
    if layer.gamma.is_some() {
        batch_norm::add_backward_sums(
            outputs,
            d_output,
            &normalised[..d_output.len()],
            d_gamma,
            d_beta,
        );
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
