//! The visibility classifier of the thesis (§4.2, Table 4.1), hand-written.
//!
//! Parts, each configured by a small typed record (after tiny-cuda-nn):
//! - [`encoding`]: how a raw ray `(p, ω)` becomes the network input (raw, spherical,
//!   chord, Fourier octaves, a learned grid along the chord);
//! - [`spec`]: the architecture record and the one flat parameter layout derived from it;
//! - [`matmul`]: the three products every layer uses, on [`kernel`] (AVX2/FMA) or `gemm`;
//! - [`kernel`]: the hand-written product kernels for the network's shapes;
//! - [`batch_norm`], [`loss`], [`adam`]: the numeric pieces, each with its backward pass
//!   (Adam also lazily, over a grid's touched entries, and its learning-rate schedule);
//! - [`network`]: the trainable network over one flat parameter buffer;
//! - [`train_step`]: its training-mode forward and backward, over row blocks in parallel;
//! - [`optimiser`]: one optimiser step of the whole network (dense layers, grid table);
//! - [`preset`]: the training presets, each one typed record;
//! - [`model`]: the inference model (batch norm folded into the weights);
//! - [`file`]: the safetensors model/checkpoint file (PyTorch-style tensor names);
//! - `reference` (tests only): a plain implementation of the whole training step,
//!   forward beside backward, that the fast one is checked against on every preset.
//!
//! Conventions: activations are row-major `batch × width`; a dense layer's weight is
//! `out × in` row-major (PyTorch's `Linear.weight` layout), so `z = a · Wᵀ`. The
//! network outputs a logit `z`; `σ(z)` is the probability that the ray is occluded
//! (label `y = 1`).

pub mod adam;
pub mod batch_norm;
pub mod calibration;
pub mod encoding;
pub mod file;
pub mod kernel;
pub mod loss;
pub mod matmul;
pub mod model;
pub mod network;
pub mod optimiser;
pub mod preset;
#[cfg(test)]
mod reference;
pub mod spec;
pub mod train_step;
