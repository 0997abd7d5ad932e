//! One batch-norm layer in the training step, forward beside backward. Each pass
//! needs a sum over the whole batch in its middle, which is where the step's
//! phases stop ([`super`]); so each is three functions, in the order they run:
//!
//! ```text
//! forward   1 per block      block_statistics   mean_b, Σ_b(z − mean_b)²           → stop
//!           2 between phases merge_statistics   μ, σ² (Chan et al., block order), 1/√(σ² + ε)
//!           3 per block      normalise          x̂ = (z − μ)/√(σ² + ε), a = ReLU(γ x̂ + β)
//! backward  1 per block      backward_sums      dy = ReLU′ ⊙ ∂a, Σ_b dy·x̂, Σ_b dy   → stop
//!           2 between phases merge_backward     Σdy·x̂ = ∂γ, Σdy = ∂β (block order)
//!           3 per block      input_gradient     ∂z = (γ/σ)·(dy − (Σdy + x̂·Σdy·x̂)/B)
//! ```
//!
//! `z` (`n × out`) is the layer's product `a·Wᵀ` as the forward pass stored it (a
//! batch-norm layer has no bias); `x̂` is recomputed from `z` wherever it is needed,
//! by the same operations (the same bits as storing it). The kernels are
//! [`crate::nn::batch_norm`]'s, which state the formulas and their numerics.

use crate::nn::batch_norm::{self, BatchStatistics};
use crate::nn::spec::LayerSlots;

/// Forward 1: a block's column means of `z` (`n × columns`) from their sums
/// (`sums`, summed in the product kernel) and the squared deviations about them.
pub(super) fn block_statistics(
    rows: usize,
    columns: usize,
    z: &[f32],
    mut sums: Vec<f32>,
) -> (Vec<f32>, Vec<f32>) {
    batch_norm::finish_mean(rows, &mut sums);
    let mut squares = vec![0.0f32; columns];
    batch_norm::add_squared_deviations(columns, z, &sums, &mut squares);
    (sums, squares)
}

/// Forward 2: the batch's statistics over `batch_rows` rows from the blocks'
/// `(rows, mean, squared deviations)` in block order.
pub(super) fn merge_statistics(
    batch_rows: usize,
    parts: &[(usize, Vec<f32>, Vec<f32>)],
    statistics: &mut BatchStatistics,
) {
    merge_block_statistics(parts, statistics);
    batch_norm::finish_variance(batch_rows, statistics);
}

/// Forward 3: a block's `x̂` into `normalised` and the layer's output
/// `ReLU(γ x̂ + β)` into `activation`, from its products `z` and the batch's
/// `statistics`.
pub(super) fn normalise(
    layer: &LayerSlots,
    parameters: &[f32],
    statistics: &BatchStatistics,
    z: &[f32],
    normalised: &mut Vec<f32>,
    activation: &mut [f32],
) {
    let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) else {
        unreachable!("a batch-norm layer has γ and β");
    };
    normalised.resize(z.len(), 0.0);
    batch_norm::normalise(
        layer.outputs,
        z,
        statistics,
        &parameters[gamma.clone()],
        &parameters[beta.clone()],
        normalised,
        activation,
        layer.relu,
    );
}

/// Backward 1: from `∂L/∂(layer output)` in `d_input` (`n × columns`), the
/// layer's `dy` (through its ReLU, whose output is `activation`) into `d_output`,
/// and the block's `[Σdy·x̂ | Σdy]` returned, `x̂` in `normalised`.
pub(super) fn backward_sums(
    layer: &LayerSlots,
    d_input: &[f32],
    activation: &[f32],
    normalised: &[f32],
    d_output: &mut [f32],
) -> Vec<f32> {
    let columns = layer.outputs;
    let mut sums = vec![0.0f32; 2 * columns];
    let (d_gamma, d_beta) = sums.split_at_mut(columns);
    if layer.relu {
        batch_norm::mask_relu_and_backward_sums(
            columns, d_input, activation, normalised, d_output, d_gamma, d_beta,
        );
    } else {
        d_output.copy_from_slice(d_input);
        batch_norm::add_backward_sums(columns, d_output, normalised, d_gamma, d_beta);
    }
    sums
}

/// Backward 2: the blocks' `[Σdy·x̂ | Σdy]` added in block order into the
/// batch's, which are the layer's `∂γ` and `∂β` (written to `gradients`).
pub(super) fn merge_backward(
    layer: &LayerSlots,
    parts: &[Vec<f32>],
    gradients: &mut [f32],
) -> Vec<f32> {
    let mut totals = vec![0.0f32; 2 * layer.outputs];
    for part in parts {
        totals.iter_mut().zip(part).for_each(|(t, p)| *t += p);
    }
    let (d_gamma, d_beta) = totals.split_at(layer.outputs);
    if let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) {
        gradients[gamma.clone()].copy_from_slice(d_gamma);
        gradients[beta.clone()].copy_from_slice(d_beta);
    }
    totals
}

/// Backward 3: a block's `∂z` into `d_product` from its `dy` and products `z`
/// (`n × columns`), the batch's `statistics` over `batch_rows` rows and its
/// `totals` `[Σdy·x̂ | Σdy]`.
#[allow(clippy::too_many_arguments)] // the layer, its parameters and the batch's sums
pub(super) fn input_gradient(
    layer: &LayerSlots,
    parameters: &[f32],
    statistics: &BatchStatistics,
    batch_rows: usize,
    totals: &[f32],
    dy: &[f32],
    z: &[f32],
    d_product: &mut [f32],
) {
    let Some(gamma) = &layer.gamma else {
        unreachable!("a batch-norm layer has γ");
    };
    let (d_gamma, d_beta) = totals.split_at(layer.outputs);
    batch_norm::backward_input_from_products(
        batch_rows,
        layer.outputs,
        dy,
        z,
        &parameters[gamma.clone()],
        statistics,
        d_gamma,
        d_beta,
        d_product,
    );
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
