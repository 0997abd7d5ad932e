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
//! [`batch_norm`].
//!
//! Memory. A block keeps only what must outlive a phase: its encoded input, the
//! products `zₗ` of the hidden layers and the gradient passed down between
//! backward phases. A hidden layer's `x̂ₗ` and output `aₗ₊₁` are recomputed from
//! `zₗ` by the same operations wherever they are needed (the same bits as storing
//! them), into per-thread scratch that stays in the core's cache from block to
//! block; stored, they would make the step's working set (about 1 MiB per 256-row
//! block) stream from L3 or memory in every phase.

use super::batch_norm::{self, BatchStatistics};
use super::encoding::grid::{self, GradientPart};
use super::loss;
use super::matmul;
use super::network::Network;
use super::spec::LayerSlots;
use crate::geometry::Ray;
use rayon::prelude::*;
use std::cell::RefCell;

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

/// One block's rows and the buffers that outlive a phase; the tasks of a phase
/// each own one block.
#[derive(Debug, Default)]
struct Block {
    /// First row of the block in the batch.
    first_row: usize,
    /// Rows in the block.
    rows: usize,
    /// The encoded input `a₀`.
    input: Vec<f32>,
    /// ∂L/∂a₀ (kept only when the encoding has parameters).
    d_encoded: Vec<f32>,
    /// A grid encoding's chord points of the block's rows (`n × P`).
    points: Vec<glam::Vec3>,
    /// Products `zₗ = aₗ · Wₗᵀ` of the hidden layers (bias not added).
    products: Vec<Vec<f32>>,
    /// ∂L/∂(output of the layer the next backward phase starts at).
    d_output: Vec<f32>,
    /// This block's term of every layer's weight gradient.
    d_weights: Vec<Vec<f32>>,
    /// This block's `Σdy` of every layer without batch norm (its bias gradient).
    d_biases: Vec<Vec<f32>>,
    /// Summed loss and rows right.
    loss: f64,
    correct: usize,
}

/// Per-thread buffers of the recomputed and short-lived block matrices.
#[derive(Debug, Default)]
struct Scratch {
    /// The input `aₗ` of the layer being worked on.
    activation: Vec<f32>,
    /// `x̂` of the hidden layer whose output is `activation`.
    normalised_below: Vec<f32>,
    /// ∂L/∂zₗ.
    d_product: Vec<f32>,
    /// ∂L/∂aₗ, before the ReLU mask of the layer below.
    d_input: Vec<f32>,
    /// The output layer's logits.
    logits: Vec<f32>,
    /// The block's labels as floats.
    labels: Vec<f32>,
    /// The encoding's own scratch.
    encoding: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Scratch buffers of one forward/backward pass (reused across steps).
#[derive(Debug, Default)]
pub struct Workspace {
    blocks: Vec<Block>,
    /// `Wₗᵀ` of every hidden layer (empty for the output layer), for this step.
    transposed: Vec<Vec<f32>>,
    /// Batch statistics per layer.
    batch_statistics: Vec<BatchStatistics>,
    /// The grid entries the last step touched.
    touched: GridTouches,
}

/// Per grid level, which table entries a step touched: flags and the list in
/// first-touch order (what the lazy optimiser step updates).
#[derive(Debug, Default)]
pub struct GridTouches {
    flags: Vec<Vec<bool>>,
    entries: Vec<Vec<u32>>,
}

/// One grid level's share of the backward pass: its slice of the table's
/// gradient, its touched flags and its touched-entry list.
type LevelWork<'a> = (&'a mut [f32], &'a mut Vec<bool>, &'a mut Vec<u32>);

impl GridTouches {
    /// Per level, the entries the last step touched, in first-touch order.
    pub fn entries(&self) -> &[Vec<u32>] {
        &self.entries
    }

    /// Per level and entry, whether the last step touched it.
    pub fn flags(&self) -> &[Vec<bool>] {
        &self.flags
    }

    /// Forget the last step's entries and size the flags for `levels`.
    fn reset(&mut self, levels: &[grid::GridLevel]) {
        self.flags.resize_with(levels.len(), Vec::new);
        self.entries.resize_with(levels.len(), Vec::new);
        for ((flags, entries), level) in self.flags.iter_mut().zip(&mut self.entries).zip(levels) {
            for &entry in entries.iter() {
                flags[entry as usize] = false;
            }
            entries.clear();
            flags.resize(level.entries, false);
        }
    }
}

impl Workspace {
    /// The grid entries the last [`Network::train_step`] touched.
    pub fn touched(&self) -> &GridTouches {
        &self.touched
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

/// Where a block's task stopped.
enum Stop {
    /// Forward, at batch-norm layer `layer`: the block's rows, column means and
    /// summed squared deviations of `z`, which need the whole batch before
    /// normalising.
    Statistics {
        layer: usize,
        rows: usize,
        mean: Vec<f32>,
        squares: Vec<f32>,
    },
    /// Backward, at batch-norm layer `layer`, whose `∂z` needs the batch's
    /// `[Σdy·x̂ | Σdy]`; `sums` is this block's.
    Backward { layer: usize, sums: Vec<f32> },
    /// Through layer 0's weight gradient.
    Finished,
}

/// Run `work` on every block, on the rayon pool when `parallel`; results in block order.
fn map_blocks<R, F>(blocks: &mut [Block], parallel: bool, work: F) -> Vec<R>
where
    R: Send,
    F: Fn(&mut Block, &mut Scratch) -> R + Sync + Send,
{
    let run = |block: &mut Block| SCRATCH.with(|scratch| work(block, &mut scratch.borrow_mut()));
    if parallel {
        blocks.par_iter_mut().map(run).collect()
    } else {
        blocks.iter_mut().map(run).collect()
    }
}

/// Add per-block column sums in block order into `total` (overwritten).
fn sum_blocks<'a>(parts: impl Iterator<Item = &'a [f32]>, total: &mut [f32]) {
    total.iter_mut().for_each(|t| *t = 0.0);
    for part in parts {
        total.iter_mut().zip(part).for_each(|(t, p)| *t += p);
    }
}

impl Network {
    /// Forward in training mode (batch statistics; running statistics updated when
    /// `update_running`), then backward: fills `gradients` (layout-sized) and returns
    /// the batch's loss and accuracy. `raw` is `B × 6`, `labels` `B` values in {0, 1}.
    ///
    /// The dense layers' gradients are written; an encoding's (a grid table's) are
    /// *added*, at the entries the batch touches, which the workspace lists
    /// ([`Workspace::touched`]): that part of `gradients` must be zero on entry —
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
        self.accumulate_grid_gradients(blocks, gradients, touched, parallel);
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
            let statistics = &mut batch_statistics[layer];
            merge_block_statistics(&parts, statistics);
            batch_norm::finish_variance(input.rows, statistics);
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

    /// Add `∂L/∂table` of a grid encoding into its part of `gradients`, level by
    /// level (levels in parallel when `parallel`; inside a level, rows in batch
    /// order: [`grid::accumulate_level`]), listing the touched entries.
    fn accumulate_grid_gradients(
        &self,
        blocks: &[Block],
        gradients: &mut [f32],
        touched: &mut GridTouches,
        parallel: bool,
    ) {
        let Some(spec) = &self.encoding.grid else {
            return;
        };
        let levels = spec.level_layout();
        touched.reset(&levels);
        // The blocks in order: their rows' chord points and ∂L/∂a₀ (n × in₀).
        let width = self.architecture.input;
        let parts: Vec<GradientPart<'_>> = blocks
            .iter()
            .map(|block| GradientPart {
                points: &block.points,
                d_encoded: &block.d_encoded[..block.rows * width],
            })
            .collect();
        // One disjoint slice of the table's gradient per level.
        let features = spec.features as usize;
        let mut rest = &mut gradients[self.layout.encoding.clone()];
        let mut work = Vec::with_capacity(levels.len());
        for ((level, flags), entries) in levels
            .iter()
            .zip(touched.flags.iter_mut())
            .zip(touched.entries.iter_mut())
        {
            let (slice, tail) = std::mem::take(&mut rest).split_at_mut(level.entries * features);
            work.push((slice, flags, entries));
            rest = tail;
        }
        let column = self.encoding.base_width();
        let run = |(index, (slice, flags, entries)): (usize, LevelWork<'_>)| {
            grid::accumulate_level(
                spec, &levels, index, &parts, width, column, slice, flags, entries,
            );
        };
        if parallel {
            work.into_par_iter().enumerate().for_each(run);
        } else {
            work.into_iter().enumerate().for_each(run);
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

/// The batch every block takes its rows from.
#[derive(Clone, Copy)]
struct Batch<'a> {
    /// `B × 6` raw rows.
    raw: &'a [f32],
    /// `B` labels in {0, 1}.
    labels: &'a [u8],
    /// `B`.
    rows: usize,
}

/// What every task of a phase shares.
struct Step<'a> {
    network: &'a Network,
    /// `Wₗᵀ` of the hidden layers.
    transposed: &'a [Vec<f32>],
    /// Batch statistics of the batch-norm layers merged so far.
    statistics: &'a [BatchStatistics],
    /// The batch.
    input: Batch<'a>,
}

impl Step<'_> {
    /// The backward phases: while the blocks stop at a batch-norm layer, add their
    /// `[Σdy·x̂ | Σdy]` in block order (that layer's ∂γ, ∂β, written to
    /// `gradients`) and run every block on down from that layer.
    fn backward_phases(
        &self,
        blocks: &mut [Block],
        mut stops: Vec<Stop>,
        gradients: &mut [f32],
        parallel: bool,
    ) {
        while let Stop::Backward { layer, .. } = &stops[0] {
            let layer = *layer;
            let slots = &self.network.layout.layers[layer];
            let outputs = slots.outputs;
            let mut totals = vec![0.0f32; 2 * outputs];
            let parts: Vec<Vec<f32>> = stops
                .into_iter()
                .map(|stop| match stop {
                    Stop::Backward { sums, .. } => sums,
                    _ => unreachable!("every block stops at the same layer"),
                })
                .collect();
            sum_blocks(parts.iter().map(|p| p.as_slice()), &mut totals);
            let (d_gamma, d_beta) = totals.split_at(outputs);
            if let (Some(gamma), Some(beta)) = (&slots.gamma, &slots.beta) {
                gradients[gamma.clone()].copy_from_slice(d_gamma);
                gradients[beta.clone()].copy_from_slice(d_beta);
            }
            stops = map_blocks(blocks, parallel, |block, scratch| {
                self.backward(block, scratch, layer, Some(&totals), false)
            });
        }
    }

    /// The block's encoded input.
    fn encode(&self, block: &mut Block, scratch: &mut Scratch) {
        let network = self.network;
        // Raw rows first_row … first_row + n − 1 (n × 6) → a₀ (n × in₀).
        let raw =
            &self.input.raw[block.first_row * Ray::ROW..(block.first_row + block.rows) * Ray::ROW];
        block
            .input
            .resize(block.rows * network.architecture.input, 0.0);
        let table = &network.parameters[network.layout.encoding.clone()];
        network.encoding.encode_keeping_points(
            raw,
            table,
            &mut block.input,
            &mut scratch.encoding,
            &mut block.points,
        );
    }

    /// Hidden layer `index`'s output `aₗ₊₁` from the block's `zₗ` into `activation`,
    /// and its `x̂ₗ` into `normalised` when it has batch norm (statistics merged).
    fn activate(
        &self,
        block: &Block,
        index: usize,
        normalised: &mut Vec<f32>,
        activation: &mut Vec<f32>,
    ) {
        let network = self.network;
        let layer = &network.layout.layers[index];
        let len = block.rows * layer.outputs;
        // zₗ (n × outₗ) as the forward phase stored it, bias not added.
        let z = &block.products[index][..len];
        activation.resize(len, 0.0);
        if let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) {
            // aₗ₊₁ = ReLU(γ x̂ + β) with the batch's μ, σ² (merged before this phase).
            normalised.resize(len, 0.0);
            batch_norm::normalise(
                layer.outputs,
                z,
                &self.statistics[index],
                &network.parameters[gamma.clone()],
                &network.parameters[beta.clone()],
                normalised,
                activation,
                layer.relu,
            );
        } else {
            // aₗ₊₁ = ReLU(zₗ + bₗ).
            activation.copy_from_slice(z);
            add_bias_relu(network, layer, activation);
        }
    }

    /// From layer `from` on (layer `from − 1`'s statistics merged): dense layers
    /// through; at a batch-norm layer, its products and block statistics; after the
    /// output, the loss and on backward.
    fn forward(&self, block: &mut Block, scratch: &mut Scratch, from: usize) -> Stop {
        let network = self.network;
        let n = block.rows;
        let layers = network.layout.layers.len();
        // The input of the layer being run lands in (`normalised_below`,
        // `activation`), where the output layer's backward finds it.
        let Scratch {
            normalised_below,
            activation,
            logits,
            ..
        } = scratch;
        if from > 0 {
            self.activate(block, from - 1, normalised_below, activation);
        }
        for index in from..layers {
            let layer = &network.layout.layers[index];
            let (inputs, outputs) = (layer.inputs, layer.outputs);
            let input = if index == 0 {
                &block.input[..n * inputs]
            } else {
                &activation[..n * inputs]
            };
            if index + 1 == layers {
                // Output layer: logit = a_L · W_Lᵀ + b_L (n × 1), no batch norm.
                logits.resize(n * outputs, 0.0);
                let weight = &network.parameters[layer.weight.clone()];
                matmul::forward(n, outputs, inputs, input, weight, logits, 1);
                add_bias_relu(network, layer, logits);
                break;
            }
            // zₗ = aₗ · Wₗᵀ (n × outₗ), kept for the later phases.
            let z = &mut block.products[index];
            z.resize(n * outputs, 0.0);
            let mut mean = vec![0.0f32; outputs];
            let transposed = &self.transposed[index];
            if layer.gamma.is_some() {
                // Batch norm: the block's column means of z (summed in the product
                // kernel) and squared deviations about them; the batch's statistics
                // need every block, so the phase stops here.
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
            // No batch norm: add the bias, ReLU, and on to the next layer.
            matmul::forward_transposed(n, outputs, inputs, input, transposed, z, None);
            self.activate(block, index, normalised_below, activation);
        }
        self.loss(block, scratch)
    }

    /// The block's summed loss and rows right, ∂L/∂logit (scaled by 1/B), and on
    /// backward from the output layer.
    fn loss(&self, block: &mut Block, scratch: &mut Scratch) -> Stop {
        let network = self.network;
        let last = network.layout.layers.len() - 1;
        let n = block.rows;
        let Scratch {
            logits,
            labels,
            d_product,
            ..
        } = scratch;
        let logits = &logits[..n];
        labels.clear();
        labels.extend(
            self.input.labels[block.first_row..block.first_row + n]
                .iter()
                .map(|&y| y as f32),
        );
        // Rows right: predicted occluded (z > 0) ⇔ labelled occluded (y = 1).
        block.correct = logits
            .iter()
            .zip(labels.iter())
            .filter(|(&z, &y)| (z > 0.0) == (y == 1.0))
            .count();
        // The block's Σℓ and ∂L/∂z = (σ(z) − y)/B, B the whole batch's rows: the
        // block's share of the gradient of the batch's mean loss.
        d_product.resize(n, 0.0);
        block.loss =
            loss::loss_sum_and_gradient(logits, labels, d_product, 1.0 / self.input.rows as f32);
        // ∂b_L = Σ ∂z over the block; ∂z is also the output layer's ∂output.
        let d_bias = &mut block.d_biases[last];
        d_bias.clear();
        d_bias.resize(1, 0.0);
        batch_norm::add_column_sums(1, d_product, d_bias);
        block.d_output.clear();
        block.d_output.extend_from_slice(d_product);
        self.backward(block, scratch, last, None, last > 0)
    }

    /// Backward from layer `top`, whose ∂output is the block's `d_output` (through
    /// its ReLU); `totals` are the batch's `[Σdy·x̂ | Σdy]` when `top` has batch norm.
    /// `fresh`: the scratch already holds layer `top − 1`'s output and `x̂` (the
    /// forward pass just made them; `top` has no batch norm). Runs down to the next
    /// batch-norm layer (its block sums) or through layer 0.
    fn backward(
        &self,
        block: &mut Block,
        scratch: &mut Scratch,
        top: usize,
        totals: Option<&[f32]>,
        mut fresh: bool,
    ) -> Stop {
        let mut index = top;
        loop {
            // ∂zₗ (n × outₗ) from the block's ∂output of layer l.
            self.product_gradient(block, &mut scratch.d_product, index, totals, fresh);
            // aₗ: the encoded input, or layer l − 1's output recomputed from its z.
            if index > 0 && !fresh {
                let Scratch {
                    normalised_below,
                    activation,
                    ..
                } = &mut *scratch;
                self.activate(block, index - 1, normalised_below, activation);
            }
            fresh = false;
            self.weight_gradient_term(block, scratch, index);
            if index == 0 {
                self.encoded_input_gradient(block, scratch);
                return Stop::Finished;
            }
            if let Some(stop) = self.pass_down(block, scratch, index) {
                return stop;
            }
            index -= 1;
        }
    }

    /// `∂zₗ` of layer `index` into `d_product` (n × outₗ): through batch norm from
    /// the batch's `totals` `[Σdy·x̂ | Σdy]` when the layer has it, else `∂output`
    /// itself (its ReLU mask was applied when `∂output` was made).
    fn product_gradient(
        &self,
        block: &Block,
        d_product: &mut Vec<f32>,
        index: usize,
        totals: Option<&[f32]>,
        fresh: bool,
    ) {
        let network = self.network;
        let n = block.rows;
        let layer = &network.layout.layers[index];
        let outputs = layer.outputs;
        let dy = &block.d_output[..n * outputs];
        d_product.resize(n * outputs, 0.0);
        let Some(gamma) = &layer.gamma else {
            d_product.copy_from_slice(dy);
            return;
        };
        assert!(
            !fresh,
            "a fresh input under a batch-norm layer would be overwritten"
        );
        let totals = totals.expect("batch sums for a batch-norm layer");
        let (d_gamma, d_beta) = totals.split_at(outputs);
        // ∂z = (γ/σ)·(dy − (Σdy + x̂·Σdy·x̂)/B), x̂ recomputed from z.
        batch_norm::backward_input_from_products(
            self.input.rows,
            outputs,
            dy,
            &block.products[index][..n * outputs],
            &network.parameters[gamma.clone()],
            &self.statistics[index],
            d_gamma,
            d_beta,
            d_product,
        );
    }

    /// The block's term `∂zₗᵀ · aₗ` (outₗ × inₗ) of layer `index`'s weight
    /// gradient, with `aₗ` the block's input (layer 0) or the scratch activation.
    fn weight_gradient_term(&self, block: &mut Block, scratch: &Scratch, index: usize) {
        let n = block.rows;
        let layer = &self.network.layout.layers[index];
        let (inputs, outputs) = (layer.inputs, layer.outputs);
        let input = if index == 0 {
            &block.input[..n * inputs]
        } else {
            &scratch.activation[..n * inputs]
        };
        let d_weight = &mut block.d_weights[index];
        d_weight.resize(outputs * inputs, 0.0);
        matmul::weight_gradient(n, outputs, inputs, &scratch.d_product, input, d_weight, 1);
    }

    /// ∂L/∂a₀ = ∂z₀ · W₀ (n × in₀) into the block's `d_encoded`, when the encoding
    /// has parameters to pass it on to.
    fn encoded_input_gradient(&self, block: &mut Block, scratch: &Scratch) {
        let network = self.network;
        if network.layout.encoding.is_empty() {
            return;
        }
        let layer = &network.layout.layers[0];
        let (n, inputs, outputs) = (block.rows, layer.inputs, layer.outputs);
        let weight = &network.parameters[layer.weight.clone()];
        block.d_encoded.resize(n * inputs, 0.0);
        matmul::input_gradient(
            n,
            outputs,
            inputs,
            &scratch.d_product,
            weight,
            &mut block.d_encoded,
            1,
        );
    }

    /// From layer `index`'s `∂zₗ` to the layer below's `∂output` (in the block's
    /// `d_output`): `∂aₗ = ∂zₗ · Wₗ`, masked by the layer below's ReLU. A batch-norm
    /// layer below needs the batch's column sums first: returns its stop with this
    /// block's `[Σdy·x̂ | Σdy]`. Otherwise its bias gradient term is summed here and
    /// `None` says to go on down.
    fn pass_down(&self, block: &mut Block, scratch: &mut Scratch, index: usize) -> Option<Stop> {
        let network = self.network;
        let n = block.rows;
        let layer = &network.layout.layers[index];
        let (inputs, outputs) = (layer.inputs, layer.outputs);
        let Scratch {
            activation,
            normalised_below,
            d_product,
            d_input,
            ..
        } = scratch;
        // ∂aₗ = ∂zₗ · Wₗ (n × inₗ).
        let weight = &network.parameters[layer.weight.clone()];
        d_input.resize(n * inputs, 0.0);
        matmul::input_gradient(n, outputs, inputs, d_product, weight, d_input, 1);
        let below = &network.layout.layers[index - 1];
        block.d_output.resize(n * inputs, 0.0);
        let d_output = &mut block.d_output[..n * inputs];
        let activation = &activation[..n * inputs];
        if below.gamma.is_some() {
            let normalised = &normalised_below[..n * inputs];
            // Mask (when ReLU) and the block's [Σdy·x̂ | Σdy] of the layer below.
            let mut sums = vec![0.0f32; 2 * inputs];
            let (d_gamma, d_beta) = sums.split_at_mut(inputs);
            if below.relu {
                batch_norm::mask_relu_and_backward_sums(
                    inputs, d_input, activation, normalised, d_output, d_gamma, d_beta,
                );
            } else {
                d_output.copy_from_slice(d_input);
                batch_norm::add_backward_sums(inputs, d_output, normalised, d_gamma, d_beta);
            }
            return Some(Stop::Backward {
                layer: index - 1,
                sums,
            });
        }
        d_output.copy_from_slice(d_input);
        if below.relu {
            batch_norm::mask_relu(d_output, activation);
        }
        // ∂b of the layer below: this block's Σ_rows ∂output.
        let d_bias = &mut block.d_biases[index - 1];
        d_bias.clear();
        d_bias.resize(inputs, 0.0);
        batch_norm::add_column_sums(inputs, d_output, d_bias);
        None
    }
}

/// Add layer `layer`'s bias (if any) to each row of `values` and apply its ReLU
/// (if any), in place.
fn add_bias_relu(network: &Network, layer: &LayerSlots, values: &mut [f32]) {
    let bias = layer.bias.clone().map(|b| &network.parameters[b]);
    for row in values.chunks_exact_mut(layer.outputs) {
        if let Some(bias) = bias {
            row.iter_mut().zip(bias).for_each(|(o, b)| *o += b);
        }
        if layer.relu {
            row.iter_mut().for_each(|o| *o = o.max(0.0));
        }
    }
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
    // Running (count, mean, M₂) in f64, one block at a time in block order.
    let mut count = 0.0f64;
    let mut mean = vec![0.0f64; columns];
    let mut squares = vec![0.0f64; columns];
    for (n, block_mean, block_squares) in parts {
        let n = *n as f64;
        let total = count + n;
        for j in 0..columns {
            // Chan et al.: δ = μ_b − μ; μ += δ·n_b/n; M₂ += M₂_b + δ²·n·n_b/n.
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
