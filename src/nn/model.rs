//! The inference model: the trained network with batch norm folded into its weights.
//!
//! Folding (per hidden unit j of a batch-norm layer): `s = γⱼ/√(σ²ⱼ + ε)` from the
//! running variance, `W'ⱼ = s·Wⱼ` (row j), `b'ⱼ = βⱼ − s·μⱼ`; inference is then
//! `a ← ReLU(a·W'ᵀ + b')` per hidden layer and `logit = a·Wᵀ + b` at the output:
//! one GEMM per layer per batch.
//!
//! [`Model::logits_batch`] takes raw rows `(p, ω)` (`n × 6`, the dataset layout, in
//! the normalised scene frame of [`ModelMetadata::normalisation`]) whatever the
//! encoding, runs single-threaded (callers parallelise over batches) and writes one
//! logit per row; `σ(logit)` is the probability that the ray is occluded (`y = 1`).
//! The encoding answers through its parts' inference forms
//! ([`crate::nn::encoding::InferenceEncoder`]), with a learned encoding's
//! parameters (a grid's table) as trained.

use super::encoding::{EncodingSpec, InferenceEncoder};
use super::file::{self, ModelMetadata};
use super::matmul;
use super::network::Network;
use crate::geometry::Ray;
use crate::{Error, Result};
use std::cell::RefCell;
use std::path::Path;

/// Rows per internal block of [`Model::logits_batch`] (activations stay in L2).
pub const BLOCK_ROWS: usize = 256;

/// The shape of one dense layer of a [`Model`], after folding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerShape {
    /// Inputs (the previous layer's width, or the encoding's).
    pub inputs: usize,
    /// Outputs (1 at the output layer).
    pub outputs: usize,
    /// Whether a ReLU follows the bias (every hidden layer; not the output).
    pub relu: bool,
}

/// One dense layer after folding.
#[derive(Clone, Debug, PartialEq)]
struct FoldedLayer {
    inputs: usize,
    outputs: usize,
    /// `outputs × inputs`, row-major.
    weight: Vec<f32>,
    bias: Vec<f32>,
    relu: bool,
}

/// A loaded, ready-to-query visibility network.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    metadata: ModelMetadata,
    layers: Vec<FoldedLayer>,
    /// The encoding, ready for inference with its trained parameters.
    encoder: InferenceEncoder,
}

thread_local! {
    /// Two activation buffers and the encoding's scratch, per thread.
    static SCRATCH: RefCell<(Vec<f32>, Vec<f32>, Vec<f32>)> =
        const { RefCell::new((Vec::new(), Vec::new(), Vec::new())) };
}

impl Model {
    /// Load a model (or a training checkpoint) written by `rayvis train`.
    /// Errors (input errors naming the file): not a model file, a missing tensor,
    /// an input size that does not match the encoding.
    pub fn load(path: &Path) -> Result<Model> {
        let file = file::read(path)?;
        Ok(Model::from_network(&file.network, file.metadata))
    }

    /// Fold `network`'s batch norms into its weights.
    pub fn from_network(network: &Network, metadata: ModelMetadata) -> Model {
        let p = &network.parameters;
        let s = &network.statistics;
        let layers = network
            .layout
            .layers
            .iter()
            .map(|layer| {
                let mut weight = p[layer.weight.clone()].to_vec();
                let mut bias = match &layer.bias {
                    Some(range) => p[range.clone()].to_vec(),
                    None => vec![0.0; layer.outputs],
                };
                if let (Some(gamma), Some(beta), Some(mean), Some(variance)) = (
                    &layer.gamma,
                    &layer.beta,
                    &layer.running_mean,
                    &layer.running_variance,
                ) {
                    for j in 0..layer.outputs {
                        let scale = p[gamma.start + j]
                            / (s[variance.start + j] + super::batch_norm::EPSILON).sqrt();
                        weight[j * layer.inputs..(j + 1) * layer.inputs]
                            .iter_mut()
                            .for_each(|w| *w *= scale);
                        bias[j] = p[beta.start + j] + scale * (bias[j] - s[mean.start + j]);
                    }
                }
                FoldedLayer {
                    inputs: layer.inputs,
                    outputs: layer.outputs,
                    weight,
                    bias,
                    relu: layer.relu,
                }
            })
            .collect();
        Model {
            metadata,
            layers,
            encoder: network
                .encoder
                .inference(&p[network.layout.encoding.clone()]),
        }
    }

    /// Width of the network's (encoded) input: 6 for raw `(p, ω)`, 5 for spherical.
    pub fn input_size(&self) -> usize {
        self.metadata.architecture.input
    }

    /// The input encoding.
    pub fn encoding(&self) -> EncodingSpec {
        self.metadata.encoding
    }

    /// Scene hash, architecture, normalisation, epoch.
    pub fn metadata(&self) -> &ModelMetadata {
        &self.metadata
    }

    /// Check the network takes `expected` inputs (an input error naming both otherwise).
    pub fn expect_input_size(&self, expected: usize) -> Result<()> {
        if self.input_size() != expected {
            return Err(Error::input(format!(
                "wrong input size: the model takes {} inputs ({} encoding), expected {expected}",
                self.input_size(),
                self.encoding().name()
            )));
        }
        Ok(())
    }

    /// Logits for `out.len()` raw rows `x` (`n × 6`: `p`, then `ω`). Single-threaded.
    ///
    /// # Panics
    /// If `x.len() != 6 · out.len()` (a caller bug, not bad input).
    pub fn logits_batch(&self, x: &[f32], out: &mut [f32]) {
        assert_eq!(
            x.len(),
            Ray::ROW * out.len(),
            "logits_batch: x must hold 6 floats per output"
        );
        let widest = self
            .layers
            .iter()
            .map(|l| l.inputs.max(l.outputs))
            .max()
            .unwrap_or(1);
        SCRATCH.with(|scratch| {
            let (ping, pong, encoding_scratch) = &mut *scratch.borrow_mut();
            ping.resize(BLOCK_ROWS * widest, 0.0);
            pong.resize(BLOCK_ROWS * widest, 0.0);
            for (raw, logits) in x
                .chunks(BLOCK_ROWS * Ray::ROW)
                .zip(out.chunks_mut(BLOCK_ROWS))
            {
                let rows = logits.len();
                let width = self.input_size();
                self.encoder
                    .encode(raw, &mut ping[..rows * width], encoding_scratch);
                for index in 0..self.layers.len() {
                    self.layer_forward(index, rows, ping, pong);
                    std::mem::swap(ping, pong);
                }
                logits.copy_from_slice(&ping[..rows]);
            }
        });
    }

    /// The folded dense layers' shapes, input layer first, the output layer last.
    pub fn layer_shapes(&self) -> Vec<LayerShape> {
        self.layers
            .iter()
            .map(|layer| LayerShape {
                inputs: layer.inputs,
                outputs: layer.outputs,
                relu: layer.relu,
            })
            .collect()
    }

    /// The encoding ready for inference (what [`Model::logits_batch`] encodes with).
    pub fn encoder(&self) -> &InferenceEncoder {
        &self.encoder
    }

    /// Floats of the folded dense layers' weights and biases.
    pub fn dense_parameter_count(&self) -> usize {
        self.layers
            .iter()
            .map(|layer| layer.weight.len() + layer.bias.len())
            .sum()
    }

    /// Dense layer `index` on `rows` rows: `output = input · Wᵀ` (the product,
    /// [`matmul::forward`]) into the first `rows × outputs` floats of `output`,
    /// from the first `rows × inputs` floats of `input`.
    ///
    /// # Panics
    /// If `index` is not a layer or a buffer is too short (caller bugs).
    pub fn layer_product(&self, index: usize, rows: usize, input: &[f32], output: &mut [f32]) {
        let layer = &self.layers[index];
        matmul::forward(
            rows,
            layer.outputs,
            layer.inputs,
            &input[..rows * layer.inputs],
            &layer.weight,
            &mut output[..rows * layer.outputs],
            1,
        );
    }

    /// Dense layer `index`'s bias, then its ReLU when it has one, in place over the
    /// first `rows × outputs` floats of `output` (the products of
    /// [`Model::layer_product`]).
    pub fn layer_bias_activation(&self, index: usize, rows: usize, output: &mut [f32]) {
        let layer = &self.layers[index];
        for row in output[..rows * layer.outputs].chunks_exact_mut(layer.outputs) {
            if layer.relu {
                row.iter_mut()
                    .zip(&layer.bias)
                    .for_each(|(o, b)| *o = (*o + b).max(0.0));
            } else {
                row.iter_mut().zip(&layer.bias).for_each(|(o, b)| *o += b);
            }
        }
    }

    /// Dense layer `index` whole: [`Model::layer_product`] then
    /// [`Model::layer_bias_activation`] (what [`Model::logits_batch`] runs per layer).
    pub fn layer_forward(&self, index: usize, rows: usize, input: &[f32], output: &mut [f32]) {
        self.layer_product(index, rows, input, output);
        self.layer_bias_activation(index, rows, output);
    }

    /// Probabilities `σ(logit)` of occlusion for raw rows `x`.
    pub fn probabilities_batch(&self, x: &[f32], out: &mut [f32]) {
        self.logits_batch(x, out);
        out.iter_mut().for_each(|z| *z = super::loss::sigmoid(*z));
    }
}
