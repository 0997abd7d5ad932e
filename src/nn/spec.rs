//! The architecture record and the flat parameter layout derived from it.
//!
//! One [`Architecture`] (input width, hidden widths, batch norm on/off) and the
//! encoding's parameter count determine a [`ParameterLayout`]: the offsets of
//! every tensor inside ONE flat `f32` buffer, the dense layers first and the
//! encoding's parameters (a grid's table, [`crate::nn::encoding::grid`]) last. The
//! parameters, their gradients and both Adam moments are buffers of that same
//! length and layout; nothing else lists layer sizes.
//!
//! Where batch norm sits (the thesis used Keras and does not say; this is the common
//! reading): after each hidden dense layer, before its ReLU —
//! `h = ReLU(BN(a · Wᵀ))`. A dense layer followed by batch norm has no bias (batch
//! norm's β replaces it, and an unused bias would only drift under Adam). The output
//! layer is dense with a bias and no batch norm; its sigmoid lives in the loss.
//!
//! Batch-norm running statistics (mean, variance) are not trained parameters: they
//! live in a second, smaller buffer laid out by [`ParameterLayout::statistics`].

use serde::{Deserialize, Serialize};
use std::ops::Range;

/// The network's shape: `input → hidden[0] → … → hidden[last] → 1`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Architecture {
    /// Width of the (encoded) input.
    pub input: usize,
    /// Widths of the hidden layers (ReLU after each).
    pub hidden: Vec<usize>,
    /// Batch normalisation after each hidden dense layer.
    pub batch_norm: bool,
}

impl Architecture {
    /// Table 4.1 of the thesis for an input of width `input`: two hidden layers of 128.
    pub fn thesis(input: usize) -> Architecture {
        Architecture {
            input,
            hidden: vec![128, 128],
            batch_norm: true,
        }
    }

    /// `(in, out)` widths of every dense layer, the output layer last.
    pub fn dense_shapes(&self) -> Vec<(usize, usize)> {
        let mut shapes = Vec::with_capacity(self.hidden.len() + 1);
        let mut width = self.input;
        for &out in &self.hidden {
            shapes.push((width, out));
            width = out;
        }
        shapes.push((width, 1));
        shapes
    }

    /// Check the widths are usable.
    pub fn validate(&self) -> crate::Result<()> {
        if self.input == 0 || self.hidden.contains(&0) {
            return Err(crate::Error::input(format!(
                "architecture: every width must be ≥ 1 (input {}, hidden {:?})",
                self.input, self.hidden
            )));
        }
        Ok(())
    }
}

/// Where one dense layer's tensors sit in the flat buffers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LayerSlots {
    /// Input width.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
    /// `outputs × inputs` weight, row-major.
    pub weight: Range<usize>,
    /// Bias (`outputs`), present on layers without batch norm.
    pub bias: Option<Range<usize>>,
    /// Batch-norm scale γ (`outputs`).
    pub gamma: Option<Range<usize>>,
    /// Batch-norm shift β (`outputs`).
    pub beta: Option<Range<usize>>,
    /// Running mean in the statistics buffer (`outputs`).
    pub running_mean: Option<Range<usize>>,
    /// Running variance in the statistics buffer (`outputs`).
    pub running_variance: Option<Range<usize>>,
    /// ReLU after this layer (every hidden layer).
    pub relu: bool,
}

/// The flat layout of every tensor, derived from an [`Architecture`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParameterLayout {
    /// Per dense layer, input to output.
    pub layers: Vec<LayerSlots>,
    /// The encoding's parameters (empty when it has none), after every layer.
    pub encoding: Range<usize>,
    /// Length of the parameter (and gradient, and Adam moment) buffers.
    pub parameters: usize,
    /// Length of the running-statistics buffer.
    pub statistics: usize,
}

impl ParameterLayout {
    /// Derive the layout of `architecture` with an encoding without parameters.
    pub fn new(architecture: &Architecture) -> ParameterLayout {
        ParameterLayout::with_encoding(architecture, 0)
    }

    /// Derive the layout of `architecture` followed by `encoding_parameters` floats.
    pub fn with_encoding(
        architecture: &Architecture,
        encoding_parameters: usize,
    ) -> ParameterLayout {
        let mut next = 0usize;
        let mut next_statistic = 0usize;
        let take = |length: usize, cursor: &mut usize| {
            let range = *cursor..*cursor + length;
            *cursor += length;
            range
        };
        let shapes = architecture.dense_shapes();
        let last = shapes.len() - 1;
        let mut layers = Vec::with_capacity(shapes.len());
        for (index, &(inputs, outputs)) in shapes.iter().enumerate() {
            let hidden = index < last;
            let normalised = hidden && architecture.batch_norm;
            let weight = take(inputs * outputs, &mut next);
            let bias = (!normalised).then(|| take(outputs, &mut next));
            let gamma = normalised.then(|| take(outputs, &mut next));
            let beta = normalised.then(|| take(outputs, &mut next));
            let running_mean = normalised.then(|| take(outputs, &mut next_statistic));
            let running_variance = normalised.then(|| take(outputs, &mut next_statistic));
            layers.push(LayerSlots {
                inputs,
                outputs,
                weight,
                bias,
                gamma,
                beta,
                running_mean,
                running_variance,
                relu: hidden,
            });
        }
        let encoding = take(encoding_parameters, &mut next);
        ParameterLayout {
            layers,
            encoding,
            parameters: next,
            statistics: next_statistic,
        }
    }

    /// The dense layers' parameters (everything before the encoding's).
    pub fn dense(&self) -> Range<usize> {
        0..self.encoding.start
    }

    /// Widest activation (for scratch buffers).
    pub fn widest(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.inputs.max(l.outputs))
            .max()
            .unwrap_or(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_layout_counts_every_parameter_once() {
        let layout = ParameterLayout::new(&Architecture::thesis(6));
        // 6·128 + 2·128 (γ, β) + 128·128 + 2·128 + 128·1 + 1.
        assert_eq!(layout.parameters, 768 + 256 + 16384 + 256 + 128 + 1);
        assert_eq!(layout.statistics, 4 * 128);
        // The ranges tile the buffer with no gap or overlap.
        let mut ranges: Vec<Range<usize>> = Vec::new();
        for layer in &layout.layers {
            ranges.push(layer.weight.clone());
            ranges.extend(layer.bias.clone());
            ranges.extend(layer.gamma.clone());
            ranges.extend(layer.beta.clone());
        }
        ranges.sort_by_key(|r| r.start);
        let mut cursor = 0;
        for range in ranges {
            assert_eq!(range.start, cursor);
            cursor = range.end;
        }
        assert_eq!(cursor, layout.parameters);
    }

    #[test]
    fn without_batch_norm_every_layer_has_a_bias() {
        let architecture = Architecture {
            input: 5,
            hidden: vec![7],
            batch_norm: false,
        };
        let layout = ParameterLayout::new(&architecture);
        assert_eq!(layout.parameters, 5 * 7 + 7 + 7 + 1);
        assert_eq!(layout.statistics, 0);
        assert!(layout.layers.iter().all(|l| l.bias.is_some()));
    }
}
