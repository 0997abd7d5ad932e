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
//! at once on the current rayon pool.
//!
//! Phases. A phase is one task per block, and the phases are the only
//! synchronisation points: a task runs on until it needs a sum over the whole
//! batch. Forward: a block runs through dense layers and stops at each batch-norm
//! layer with its products and their block mean and squared deviations; once all
//! blocks have stopped, the statistics are merged and the next phase normalises
//! (scale, shift, ReLU) and runs on to the next stop. The last forward phase ends in
//! the loss and ∂L/∂logit and goes on backward through the output layer (no batch
//! norm: nothing to wait for) to the last hidden layer's column sums `Σdy`,
//! `Σdy·x̂`. Each later phase takes one batch-norm layer: `∂z`, the block's
//! weight-gradient term, the input gradient, and the layer below's ReLU mask and
//! column sums. The thesis network takes three forward phases and two backward
//! ones. With one block (batches under 512 rows) the arithmetic is the plain
//! whole-batch one. Shapes and formulas are those of [`super::network`] and
//! [`batch_norm`]; a batch-norm layer's six pieces (three forward, three
//! backward, split where each needs the whole batch) sit side by side in
//! `batch_norm_layer`, and the block tasks are `phases`'.
//!
//! Memory. A block keeps only what must outlive a phase: its encoded input, the
//! products `zₗ` of the hidden layers and the gradient passed down between
//! backward phases. A hidden layer's `x̂ₗ` and output `aₗ₊₁` are recomputed from
//! `zₗ` by the same operations wherever they are needed (the same bits as storing
//! them), into per-thread scratch that stays in the core's cache from block to
//! block; stored, they would make the step's working set (about 1 MiB per 256-row
//! block) stream from L3 or memory in every phase.

mod batch_norm_layer;
mod phases;

use super::adam::TouchedEntries;
use super::batch_norm::{self, BatchStatistics};
use super::encoding::part::BlockGradient;
use super::matmul;
use super::network::Network;
use crate::geometry::Ray;
use phases::{map_blocks, Batch, Block, Step, Stop};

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
    blocks: Vec<Block>,
    /// `Wₗᵀ` of every hidden layer (empty for the output layer), for this step.
    transposed: Vec<Vec<f32>>,
    /// Batch statistics per layer.
    batch_statistics: Vec<BatchStatistics>,
    /// Per encoding part, what its backward pass recorded for its optimiser
    /// step (a grid's touched entries).
    touched: Vec<TouchedEntries>,
}

impl Workspace {
    /// What the last [`Network::train_step`] recorded for encoding part `part`'s
    /// optimiser step (the entries a grid's batch touched); nothing before a step.
    pub fn touched(&self, part: usize) -> &TouchedEntries {
        const NONE: &TouchedEntries = &TouchedEntries::NONE;
        self.touched.get(part).unwrap_or(NONE)
    }
}

/// What one training step measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    /// Mean loss of the batch.
    pub loss: f64,
    /// Rows classified right (`logit > 0` ⇔ `y = 1`).
    pub correct: usize,
}

impl Network {
    /// Forward in training mode (batch statistics; running statistics updated when
    /// `update_running`), then backward: fills `gradients` (layout-sized) and returns
    /// the batch's loss and accuracy. `raw` is `B × 6`, `labels` `B` values in {0, 1}.
    ///
    /// The dense layers' gradients are written; an encoding part's (a grid table's)
    /// are *added* by its backward pass (at the entries the batch touches, which the
    /// workspace lists, [`Workspace::touched`]): that part of `gradients` must be
    /// zero on entry —
    /// a fresh buffer, or one [`crate::nn::optimiser::step`] has used (it zeroes
    /// what it reads).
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
    ///
    /// Steps: lay out the blocks, run the forward phases (each ends at a batch-norm
    /// layer's statistics, or in the loss), run the backward phases (one per
    /// batch-norm layer), then add the blocks' weight-gradient terms in block order
    /// and move the running statistics.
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
        assert_eq!(raw.len(), rows * Ray::ROW);
        assert_eq!(gradients.len(), self.layout.parameters);
        let step = step.clamp(1, rows.max(1));
        let parallel = threads > 1 && rows > step;
        self.prepare_blocks(workspace, rows, step);
        let Workspace {
            blocks,
            transposed,
            batch_statistics,
            touched,
        } = workspace;
        let input = Batch { raw, labels, rows };
        // Forward: each block runs through dense layers and stops at each batch-norm
        // layer, whose statistics need every block; the last run ends in the loss
        // and goes on backward to the first batch-norm layer it meets.
        let stops = self.forward_phases(blocks, transposed, batch_statistics, input, parallel);
        let loss = blocks.iter().map(|b| b.loss).sum::<f64>() / rows as f64;
        let correct = blocks.iter().map(|b| b.correct).sum();
        // Backward, one phase per batch-norm layer; the statistics are final now.
        let context = Step {
            network: self,
            transposed,
            statistics: batch_statistics,
            input,
        };
        context.backward_phases(blocks, stops, gradients, parallel);
        self.sum_block_gradients(blocks, gradients);
        self.accumulate_encoding_gradients(blocks, raw, gradients, touched, parallel);
        if update_running {
            self.update_running_statistics(rows, batch_statistics);
        }
        StepResult { loss, correct }
    }

    /// Size the workspace for `rows` rows in blocks of `step`: `Wₗᵀ` of every
    /// hidden layer (one transpose per step, shared by every block), the blocks'
    /// row ranges and their per-layer buffers, one batch-statistics record per layer.
    fn prepare_blocks(&self, workspace: &mut Workspace, rows: usize, step: usize) {
        let layers = self.layout.layers.len();
        let Workspace {
            blocks,
            transposed,
            batch_statistics,
            ..
        } = workspace;
        // Wₗ is outₗ × inₗ; its transpose (inₗ × outₗ) feeds the forward tiles.
        transposed.resize_with(layers, Vec::new);
        for (index, layer) in self.layout.layers.iter().enumerate() {
            if index + 1 < layers {
                let weight = &self.parameters[layer.weight.clone()];
                matmul::transpose(layer.outputs, layer.inputs, weight, &mut transposed[index]);
            }
        }
        // Block b holds rows b·step … min((b + 1)·step, B) − 1.
        blocks.resize_with(rows.div_ceil(step), Block::default);
        batch_statistics.resize_with(layers, BatchStatistics::default);
        for (index, block) in blocks.iter_mut().enumerate() {
            block.first_row = index * step;
            block.rows = step.min(rows - block.first_row);
            block.products.resize_with(layers, Vec::new);
            block.d_weights.resize_with(layers, Vec::new);
            block.d_biases.resize_with(layers, Vec::new);
        }
    }

    /// The forward phases: the first encodes every block and runs it to its first
    /// stop; while the blocks stop at a batch-norm layer, merge their statistics
    /// into the batch's and run the next phase from the layer above. Returns the
    /// stops of the last phase (backward ones: the loss has been computed).
    fn forward_phases(
        &self,
        blocks: &mut [Block],
        transposed: &[Vec<f32>],
        batch_statistics: &mut [BatchStatistics],
        input: Batch<'_>,
        parallel: bool,
    ) -> Vec<Stop> {
        let mut stops = {
            let context = Step {
                network: self,
                transposed,
                statistics: batch_statistics,
                input,
            };
            map_blocks(blocks, parallel, |block, scratch| {
                context.encode(block, scratch);
                context.forward(block, scratch, 0)
            })
        };
        while let Stop::Statistics { layer, .. } = &stops[0] {
            let layer = *layer;
            // Per block (rows, mean, Σ(z − mean)²) → the batch's μ, σ², 1/√(σ² + ε).
            let parts: Vec<_> = stops
                .into_iter()
                .map(|stop| match stop {
                    Stop::Statistics {
                        rows,
                        mean,
                        squares,
                        ..
                    } => (rows, mean, squares),
                    _ => unreachable!("every block stops at the same layer"),
                })
                .collect();
            // Batch norm, forward 2: the batch's statistics.
            batch_norm_layer::merge_statistics(input.rows, &parts, &mut batch_statistics[layer]);
            let context = Step {
                network: self,
                transposed,
                statistics: batch_statistics,
                input,
            };
            stops = map_blocks(blocks, parallel, |block, scratch| {
                context.forward(block, scratch, layer + 1)
            });
        }
        stops
    }

    /// `gradients` of every weight and bias: the blocks' terms added in block
    /// order (γ and β were written by the backward phases).
    fn sum_block_gradients(&self, blocks: &[Block], gradients: &mut [f32]) {
        for (index, layer) in self.layout.layers.iter().enumerate() {
            // ∂Wₗ = Σ_blocks ∂zₗᵀ · aₗ (outₗ × inₗ), first block copied, the rest added.
            let d_weight = &mut gradients[layer.weight.clone()];
            d_weight.copy_from_slice(&blocks[0].d_weights[index]);
            for block in &blocks[1..] {
                d_weight
                    .iter_mut()
                    .zip(&block.d_weights[index])
                    .for_each(|(d, p)| *d += p);
            }
            // ∂bₗ = Σ_blocks Σ_rows ∂zₗ (layers without batch norm).
            if let Some(bias) = &layer.bias {
                sum_blocks(
                    blocks.iter().map(|b| b.d_biases[index].as_slice()),
                    &mut gradients[bias.clone()],
                );
            }
        }
    }

    /// Add `∂L/∂parameters` of every encoding part with parameters into its part
    /// of `gradients`, by the part's own backward pass over the blocks in order
    /// (the blocks' raw rows, what the part's forward pass kept, ∂L/∂a₀), recording
    /// in `touched` what its optimiser step needs.
    fn accumulate_encoding_gradients(
        &self,
        blocks: &[Block],
        raw: &[f32],
        gradients: &mut [f32],
        touched: &mut Vec<TouchedEntries>,
        parallel: bool,
    ) {
        let parts = self.encoder.parts();
        touched.resize_with(parts.len(), TouchedEntries::default);
        let width = self.architecture.input;
        let start = self.layout.encoding.start;
        for (index, placed) in parts.iter().enumerate() {
            if placed.parameters.is_empty() {
                continue;
            }
            let block_gradients: Vec<BlockGradient<'_>> = blocks
                .iter()
                .map(|block| BlockGradient {
                    raw: &raw
                        [block.first_row * Ray::ROW..(block.first_row + block.rows) * Ray::ROW],
                    saved: &block.saved[index],
                    d_encoded: &block.d_encoded[..block.rows * width],
                })
                .collect();
            let gradient =
                &mut gradients[start + placed.parameters.start..start + placed.parameters.end];
            let columns = placed.columns(width);
            placed.part.backward(
                &block_gradients,
                columns,
                gradient,
                &mut touched[index],
                parallel,
            );
        }
    }

    /// Move every batch-norm layer's running mean and variance toward this
    /// batch's statistics (momentum rule of [`batch_norm::update_running`]).
    fn update_running_statistics(&mut self, rows: usize, batch_statistics: &[BatchStatistics]) {
        for (layer, statistics) in self.layout.layers.iter().zip(batch_statistics) {
            if let (Some(mean), Some(variance)) = (&layer.running_mean, &layer.running_variance) {
                // The mean precedes the variance in the statistics buffer.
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
}

/// Add per-block column sums in block order into `total` (overwritten).
fn sum_blocks<'a>(parts: impl Iterator<Item = &'a [f32]>, total: &mut [f32]) {
    total.iter_mut().for_each(|t| *t = 0.0);
    for part in parts {
        total.iter_mut().zip(part).for_each(|(t, p)| *t += p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::encoding::Encoding;
    use crate::nn::spec::Architecture;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

    fn batch(rows: usize) -> (Vec<f32>, Vec<u8>) {
        let mut rng = stream(5, Domain::Validation, 77);
        let x = (0..rows * Ray::ROW)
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
            let result = crate::support::threads::with_threads(threads, || {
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
