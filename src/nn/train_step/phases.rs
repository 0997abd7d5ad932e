//! The block tasks of a training step ([`super`]'s phases): what a block keeps
//! between phases, the per-thread scratch, where a task stops, and the forward,
//! loss and backward work of one block.

use super::batch_norm_layer;
use crate::geometry::Ray;
use crate::nn::batch_norm::{self, BatchStatistics};
use crate::nn::loss;
use crate::nn::matmul;
use crate::nn::network::Network;
use crate::nn::spec::LayerSlots;
use rayon::prelude::*;
use std::cell::RefCell;

/// One block's rows and the buffers that outlive a phase; the tasks of a phase
/// each own one block.
#[derive(Debug, Default)]
pub(super) struct Block {
    /// First row of the block in the batch.
    pub(super) first_row: usize,
    /// Rows in the block.
    pub(super) rows: usize,
    /// The encoded input `a₀`.
    pub(super) input: Vec<f32>,
    /// ∂L/∂a₀ (kept only when the encoding has parameters).
    pub(super) d_encoded: Vec<f32>,
    /// Per encoding part, what its forward pass kept for its backward pass.
    pub(super) saved: Vec<Vec<f32>>,
    /// Products `zₗ = aₗ · Wₗᵀ` of the hidden layers (bias not added).
    pub(super) products: Vec<Vec<f32>>,
    /// ∂L/∂(output of the layer the next backward phase starts at).
    pub(super) d_output: Vec<f32>,
    /// This block's term of every layer's weight gradient.
    pub(super) d_weights: Vec<Vec<f32>>,
    /// This block's `Σdy` of every layer without batch norm (its bias gradient).
    pub(super) d_biases: Vec<Vec<f32>>,
    /// Summed loss and rows right.
    pub(super) loss: f64,
    pub(super) correct: usize,
}

/// Per-thread buffers of the recomputed and short-lived block matrices.
#[derive(Debug, Default)]
pub(super) struct Scratch {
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

/// Where a block's task stopped.
pub(super) enum Stop {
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
pub(super) fn map_blocks<R, F>(blocks: &mut [Block], parallel: bool, work: F) -> Vec<R>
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

/// The batch every block takes its rows from.
#[derive(Clone, Copy)]
pub(super) struct Batch<'a> {
    /// `B × 6` raw rows.
    pub(super) raw: &'a [f32],
    /// `B` labels in {0, 1}.
    pub(super) labels: &'a [u8],
    /// `B`.
    pub(super) rows: usize,
}

/// What every task of a phase shares.
pub(super) struct Step<'a> {
    pub(super) network: &'a Network,
    /// `Wₗᵀ` of the hidden layers.
    pub(super) transposed: &'a [Vec<f32>],
    /// Batch statistics of the batch-norm layers merged so far.
    pub(super) statistics: &'a [BatchStatistics],
    /// The batch.
    pub(super) input: Batch<'a>,
}

impl Step<'_> {
    /// The backward phases: while the blocks stop at a batch-norm layer, add their
    /// `[Σdy·x̂ | Σdy]` in block order (that layer's ∂γ, ∂β, written to
    /// `gradients`) and run every block on down from that layer.
    pub(super) fn backward_phases(
        &self,
        blocks: &mut [Block],
        mut stops: Vec<Stop>,
        gradients: &mut [f32],
        parallel: bool,
    ) {
        while let Stop::Backward { layer, .. } = &stops[0] {
            let layer = *layer;
            let parts: Vec<Vec<f32>> = stops
                .into_iter()
                .map(|stop| match stop {
                    Stop::Backward { sums, .. } => sums,
                    _ => unreachable!("every block stops at the same layer"),
                })
                .collect();
            // Batch norm, backward 2: the batch's sums, ∂γ and ∂β.
            let slots = &self.network.layout.layers[layer];
            let totals = batch_norm_layer::merge_backward(slots, &parts, gradients);
            stops = map_blocks(blocks, parallel, |block, scratch| {
                self.hidden_backward(block, scratch, layer, Some(&totals))
            });
        }
    }

    /// The block's encoded input.
    pub(super) fn encode(&self, block: &mut Block, scratch: &mut Scratch) {
        let network = self.network;
        // Raw rows first_row … first_row + n − 1 (n × 6) → a₀ (n × in₀).
        let raw =
            &self.input.raw[block.first_row * Ray::ROW..(block.first_row + block.rows) * Ray::ROW];
        block
            .input
            .resize(block.rows * network.architecture.input, 0.0);
        let table = &network.parameters[network.layout.encoding.clone()];
        network.encoder.forward(
            raw,
            table,
            &mut block.input,
            &mut block.saved,
            &mut scratch.encoding,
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
        if layer.gamma.is_some() {
            // Batch norm, forward 3: aₗ₊₁ = ReLU(γ x̂ + β) with the batch's μ, σ²
            // (merged before this phase).
            let statistics = &self.statistics[index];
            batch_norm_layer::normalise(
                layer,
                &network.parameters,
                statistics,
                z,
                normalised,
                activation,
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
    pub(super) fn forward(&self, block: &mut Block, scratch: &mut Scratch, from: usize) -> Stop {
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
            let transposed = &self.transposed[index];
            if layer.gamma.is_some() {
                // Batch norm, forward 1: the block's column means of z (summed in
                // the product kernel) and squared deviations about them; the batch's
                // statistics need every block, so the phase stops here.
                let mut sums = vec![0.0f32; outputs];
                matmul::forward_transposed(
                    n,
                    outputs,
                    inputs,
                    input,
                    transposed,
                    z,
                    Some(&mut sums),
                );
                let (mean, squares) = batch_norm_layer::block_statistics(n, outputs, z, sums);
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
        // The output layer (no ReLU, no batch norm): ∂z is ∂L/∂logit, so
        // ∂b_L = Σ ∂z over the block, and its input a_L is still in the scratch,
        // where the forward pass left it.
        let d_bias = &mut block.d_biases[last];
        d_bias.clear();
        d_bias.resize(1, 0.0);
        batch_norm::add_column_sums(1, d_product, d_bias);
        self.weight_gradient_term(block, scratch, last);
        match self.below(block, scratch, last) {
            Some(stop) => stop,
            None => self.hidden_backward(block, scratch, last - 1, None),
        }
    }

    /// Backward from hidden layer `top`, whose ∂output is the block's `d_output`;
    /// `totals` are the batch's `[Σdy·x̂ | Σdy]` when `top` has batch norm (a task
    /// reaches the layers below `top` only through layers without it). Runs down to
    /// the next batch-norm layer's stop or through layer 0.
    pub(super) fn hidden_backward(
        &self,
        block: &mut Block,
        scratch: &mut Scratch,
        top: usize,
        totals: Option<&[f32]>,
    ) -> Stop {
        let mut index = top;
        loop {
            // ∂zₗ (n × outₗ) from the block's ∂output of layer l.
            self.product_gradient(block, &mut scratch.d_product, index, totals);
            // aₗ: the encoded input, or layer l − 1's output recomputed from its z.
            if index > 0 {
                let Scratch {
                    normalised_below,
                    activation,
                    ..
                } = &mut *scratch;
                self.activate(block, index - 1, normalised_below, activation);
            }
            self.weight_gradient_term(block, scratch, index);
            if let Some(stop) = self.below(block, scratch, index) {
                return stop;
            }
            index -= 1;
        }
    }

    /// After layer `index`'s `∂z` and weight term: through layer 0, the encoded
    /// input's gradient and the end; above it, on down to the layer below
    /// ([`Step::pass_down`]: its stop when it has batch norm, `None` to go on).
    fn below(&self, block: &mut Block, scratch: &mut Scratch, index: usize) -> Option<Stop> {
        if index == 0 {
            self.encoded_input_gradient(block, scratch);
            return Some(Stop::Finished);
        }
        self.pass_down(block, scratch, index)
    }

    /// `∂zₗ` of hidden layer `index` into `d_product` (n × outₗ): through batch
    /// norm from the batch's `totals` `[Σdy·x̂ | Σdy]` when the layer has it, else
    /// `∂output` itself (its ReLU mask was applied when `∂output` was made).
    fn product_gradient(
        &self,
        block: &Block,
        d_product: &mut Vec<f32>,
        index: usize,
        totals: Option<&[f32]>,
    ) {
        let network = self.network;
        let n = block.rows;
        let layer = &network.layout.layers[index];
        let outputs = layer.outputs;
        let dy = &block.d_output[..n * outputs];
        d_product.resize(n * outputs, 0.0);
        if layer.gamma.is_none() {
            d_product.copy_from_slice(dy);
            return;
        }
        // Batch norm, backward 3: ∂z = (γ/σ)·(dy − (Σdy + x̂·Σdy·x̂)/B), x̂ from z.
        let totals = totals.expect("the batch's sums of a batch-norm layer");
        batch_norm_layer::input_gradient(
            layer,
            &network.parameters,
            &self.statistics[index],
            self.input.rows,
            totals,
            dy,
            &block.products[index][..n * outputs],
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
            // Batch norm, backward 1: the ReLU mask and the block's [Σdy·x̂ | Σdy]
            // of the layer below; their batch totals need every block.
            let normalised = &normalised_below[..n * inputs];
            let sums =
                batch_norm_layer::backward_sums(below, d_input, activation, normalised, d_output);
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
