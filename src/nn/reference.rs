//! A plain reference implementation of the whole classifier's training step,
//! forward beside backward (after llm.c's `train_gpt2.c`), used only by tests: the
//! fast blocked step of [`super::train_step`] is pinned to it on every built-in
//! preset (see the tests at the end).
//!
//! Plain means: the whole batch at once, one row and one column at a time, every
//! value and every sum in f64, every formula from its definition in the module
//! that owns it — the encodings from their contracts (the Fourier octaves by
//! `sin`/`cos`, the grid's trilinear interpolation written out), dense layers as
//! loops, batch norm with its two-pass batch statistics, the loss in its stable
//! form. Only the layouts are shared: the flat parameter layout of
//! [`super::spec`], the grid's table layout ([`GridSpec::level_layout`]) and the
//! chord's two points ([`chord_points`]), each tested on its own.
//!
//! What the fast path cannot share is the order and precision of its sums (f32,
//! blocked product kernels, per-block sums merged in block order) and the
//! Fourier octaves' polynomial and double-angle recurrence, so the comparison is
//! within tolerances the tests state; which grid entries a batch touches and which
//! rows are classified right do not depend on rounding and are compared exactly
//! (rows whose logit is within rounding of 0 excepted).
//!
//! Shapes in the comments: `B` rows; layer `l` maps `inₗ → outₗ`; row-major.

use super::batch_norm::{EPSILON, MOMENTUM};
use super::encoding::chord::chord_points;
use super::encoding::{EncodingSpec, GridSpec};
use super::network::Network;
use super::spec::LayerSlots;
use crate::geometry::Ray;
use glam::Vec3;

/// What one reference training step computes.
#[derive(Clone, Debug)]
pub struct Reference {
    /// The encoded input `a₀` (`B × in₀`).
    pub encoded: Vec<f64>,
    /// The logits (`B`).
    pub logits: Vec<f64>,
    /// Mean loss of the batch.
    pub loss: f64,
    /// Rows classified right (`logit > 0` ⇔ `y = 1`).
    pub correct: usize,
    /// ∂(mean loss)/∂parameters, of the parameter layout's length.
    pub gradients: Vec<f64>,
    /// Per parameter: an encoding parameter some row of the batch read.
    pub touched: Vec<bool>,
    /// The running statistics after the step's momentum update.
    pub statistics: Vec<f64>,
}

/// One grid read of one row: `F` features at `table[entry..entry + F]`, weight
/// `weight`, into columns `column..column + F` of the row's encoding.
#[derive(Clone, Copy, Debug)]
struct GridRead {
    entry: usize,
    weight: f64,
    column: usize,
}

/// What a dense layer's forward pass keeps for its backward pass.
struct LayerPass {
    /// The layer's input `aₗ` (`B × inₗ`).
    input: Vec<f64>,
    /// `x̂` of a batch-norm layer (`B × outₗ`).
    normalised: Vec<f64>,
    /// `1/√(σ² + ε)` per column of a batch-norm layer.
    inverse_deviation: Vec<f64>,
    /// The layer's output (after its ReLU, if any).
    output: Vec<f64>,
}

/// One training-mode step of `network` on `raw` (`B × 6`) and `labels` (`B`):
/// forward, loss, backward, and the running statistics' update.
pub fn training_step(network: &Network, raw: &[f32], labels: &[u8]) -> Reference {
    let rows = labels.len();
    let parameters = &network.parameters;
    let table = &parameters[network.layout.encoding.clone()];
    // Forward: encoding, then every layer.
    let (encoded, reads) = encode(&network.encoding, table, raw);
    let mut statistics: Vec<f64> = network.statistics.iter().map(|&s| s as f64).collect();
    let mut passes = Vec::new();
    let mut activation = encoded.clone();
    for layer in &network.layout.layers {
        let pass = layer_forward(layer, parameters, activation, &mut statistics, rows);
        activation = pass.output.clone();
        passes.push(pass);
    }
    let logits = activation;
    // Loss and ∂L/∂logit.
    let (loss, correct, mut d_output) = loss_forward_backward(&logits, labels);
    // Backward, output layer first.
    let mut gradients = vec![0.0f64; network.layout.parameters];
    for (layer, pass) in network.layout.layers.iter().zip(&passes).rev() {
        d_output = layer_backward(layer, parameters, pass, &d_output, &mut gradients, rows);
    }
    // The encoding's parameters from ∂L/∂a₀.
    let mut touched = vec![false; network.layout.parameters];
    let width = network.architecture.input;
    let start = network.layout.encoding.start;
    for (row_reads, d_row) in reads.iter().zip(d_output.chunks_exact(width)) {
        encoding_backward(
            row_reads,
            d_row,
            start,
            &network.encoding,
            &mut gradients,
            &mut touched,
        );
    }
    Reference {
        encoded,
        logits,
        loss,
        correct,
        gradients,
        touched,
        statistics,
    }
}

/// `a₀` of every row (`B × in₀`): the base, its Fourier octaves, then the grid's
/// features (the layout [`crate::nn::encoding`] documents), and each row's grid reads.
fn encode(spec: &EncodingSpec, table: &[f32], raw: &[f32]) -> (Vec<f64>, Vec<Vec<GridRead>>) {
    let base_width = spec.base.input_size();
    let octaves = spec.fourier_octaves as usize;
    let mut encoded = Vec::new();
    let mut reads = Vec::new();
    let mut base = vec![0.0f32; base_width];
    for row in raw.chunks_exact(Ray::ROW) {
        // The base parameterisation (per row, as its module defines it).
        spec.base.encode(row, spec.sphere_radius, &mut base);
        // Each value x, then sin 2ᵏπx, cos 2ᵏπx for k < L.
        for &value in &base {
            let x = value as f64;
            encoded.push(x);
            for k in 0..octaves {
                let angle = std::f64::consts::PI * (1u64 << k) as f64 * x;
                encoded.push(angle.sin());
                encoded.push(angle.cos());
            }
        }
        // The grid's features in the columns after the lifted base.
        let mut row_reads = Vec::new();
        if let Some(grid) = &spec.grid {
            let lifted = base_width * (1 + 2 * octaves);
            let (features, grid_reads) =
                grid_features(grid, table, row, spec.sphere_radius, lifted);
            encoded.extend(features);
            row_reads = grid_reads;
        }
        reads.push(row_reads);
    }
    (encoded, reads)
}

/// One row's grid features (`P·L·F`, point-major) and the reads behind them;
/// `first_column` is where the grid's columns start in the encoded row.
fn grid_features(
    grid: &GridSpec,
    table: &[f32],
    row: &[f32],
    radius: f32,
    first_column: usize,
) -> (Vec<f64>, Vec<GridRead>) {
    let [a, b] = chord_points(row, radius);
    let points = grid.points as usize;
    let features = grid.features as usize;
    let levels = grid.level_layout();
    let mut values = vec![0.0f64; points * levels.len() * features];
    let mut reads = Vec::new();
    for k in 0..points {
        // x_k = a + t_k (b − a), t_k = k/(P − 1) (one point: the midpoint).
        let t = if points == 1 {
            0.5
        } else {
            k as f32 / (points - 1) as f32
        };
        let x = a + t * (b - a);
        for (l, level) in levels.iter().enumerate() {
            // Grid coordinates in [0, N], the cell's lowest vertex and the fraction.
            let n = level.resolution as f32;
            let g = ((x + 1.0) * (0.5 * n)).clamp(Vec3::ZERO, Vec3::splat(n));
            let last = level.resolution - 1;
            let cell = [g.x, g.y, g.z].map(|c| (c as u32).min(last));
            let fraction = [
                g.x - cell[0] as f32,
                g.y - cell[1] as f32,
                g.z - cell[2] as f32,
            ];
            let column = (k * levels.len() + l) * features;
            for corner in 0..8usize {
                let offset = [corner & 1, (corner >> 1) & 1, corner >> 2];
                let vertex: [u32; 3] = std::array::from_fn(|axis| cell[axis] + offset[axis] as u32);
                let index = vertex_index(level.resolution, level.entries, level.hashed, vertex);
                // Trilinear weight: f on an axis's far side, 1 − f on its near side.
                let weight: f64 = (0..3)
                    .map(|axis| {
                        let f = fraction[axis] as f64;
                        if offset[axis] == 1 {
                            f
                        } else {
                            1.0 - f
                        }
                    })
                    .product();
                let entry = level.offset + index * features;
                for f in 0..features {
                    values[column + f] += weight * table[entry + f] as f64;
                }
                reads.push(GridRead {
                    entry,
                    weight,
                    column: first_column + column,
                });
            }
        }
    }
    (values, reads)
}

/// The table entry of a grid vertex: dense `x + (N+1)(y + (N+1)z)`, or hashed
/// `(x·1 ⊕ y·2654435761 ⊕ z·805459861) mod T`.
fn vertex_index(resolution: u32, entries: usize, hashed: bool, vertex: [u32; 3]) -> usize {
    if hashed {
        let hash =
            vertex[0] ^ vertex[1].wrapping_mul(2_654_435_761) ^ vertex[2].wrapping_mul(805_459_861);
        hash as usize % entries
    } else {
        let side = resolution as usize + 1;
        vertex[0] as usize + side * (vertex[1] as usize + side * vertex[2] as usize)
    }
}

/// Add one row's `∂L/∂table` (its reads' weights times `∂L/∂a₀`) and mark what it read.
fn encoding_backward(
    reads: &[GridRead],
    d_row: &[f64],
    start: usize,
    spec: &EncodingSpec,
    gradients: &mut [f64],
    touched: &mut [bool],
) {
    let features = spec.grid.map_or(0, |g| g.features as usize);
    for read in reads {
        for f in 0..features {
            gradients[start + read.entry + f] += read.weight * d_row[read.column + f];
            touched[start + read.entry + f] = true;
        }
    }
}

/// Dense layer `z = a·Wᵀ (+ b)`, then batch norm (batch statistics, and the
/// running statistics moved) and ReLU where the layer has them.
fn layer_forward(
    layer: &LayerSlots,
    parameters: &[f32],
    input: Vec<f64>,
    statistics: &mut [f64],
    rows: usize,
) -> LayerPass {
    let (inputs, outputs) = (layer.inputs, layer.outputs);
    let weight = &parameters[layer.weight.clone()];
    // z (B × out): Σₖ aᵢₖ Wⱼₖ, plus bⱼ.
    let mut z = vec![0.0f64; rows * outputs];
    for i in 0..rows {
        for j in 0..outputs {
            let mut sum = 0.0;
            for k in 0..inputs {
                sum += input[i * inputs + k] * weight[j * inputs + k] as f64;
            }
            if let Some(bias) = &layer.bias {
                sum += parameters[bias.start + j] as f64;
            }
            z[i * outputs + j] = sum;
        }
    }
    let mut pass = LayerPass {
        input,
        normalised: Vec::new(),
        inverse_deviation: Vec::new(),
        output: z,
    };
    if let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) {
        batch_norm_forward(
            layer,
            parameters,
            gamma.start,
            beta.start,
            &mut pass,
            statistics,
            rows,
        );
    }
    if layer.relu {
        pass.output.iter_mut().for_each(|a| *a = a.max(0.0));
    }
    pass
}

/// Batch norm of `pass.output` in place: `μ = Σz/B`, `σ² = Σ(z − μ)²/B`,
/// `x̂ = (z − μ)/√(σ² + ε)`, `y = γx̂ + β`; the running mean and variance move by
/// `r ← r + m(s − r)` with the unbiased variance `σ²·B/(B − 1)`.
fn batch_norm_forward(
    layer: &LayerSlots,
    parameters: &[f32],
    gamma: usize,
    beta: usize,
    pass: &mut LayerPass,
    statistics: &mut [f64],
    rows: usize,
) {
    let outputs = layer.outputs;
    let z = &mut pass.output;
    pass.normalised = vec![0.0; rows * outputs];
    for j in 0..outputs {
        let mean = (0..rows).map(|i| z[i * outputs + j]).sum::<f64>() / rows as f64;
        let variance = (0..rows)
            .map(|i| (z[i * outputs + j] - mean).powi(2))
            .sum::<f64>()
            / rows as f64;
        let inverse = 1.0 / (variance + EPSILON as f64).sqrt();
        pass.inverse_deviation.push(inverse);
        for i in 0..rows {
            let normal = (z[i * outputs + j] - mean) * inverse;
            pass.normalised[i * outputs + j] = normal;
            z[i * outputs + j] =
                parameters[gamma + j] as f64 * normal + parameters[beta + j] as f64;
        }
        // The running statistics (the mean first in the statistics buffer).
        let momentum = MOMENTUM as f64;
        let unbiased = variance * rows as f64 / (rows.max(2) - 1) as f64;
        if let (Some(running_mean), Some(running_variance)) =
            (&layer.running_mean, &layer.running_variance)
        {
            let r = &mut statistics[running_mean.start + j];
            *r += momentum * (mean - *r);
            let r = &mut statistics[running_variance.start + j];
            *r += momentum * (unbiased - *r);
        }
    }
}

/// The batch's mean loss `ℓ = max(z, 0) − z·y + log(1 + e^−|z|)`, the rows right
/// and `∂L/∂z = (σ(z) − y)/B`.
fn loss_forward_backward(logits: &[f64], labels: &[u8]) -> (f64, usize, Vec<f64>) {
    let rows = labels.len() as f64;
    let mut total = 0.0;
    let mut correct = 0;
    let mut d_logits = Vec::with_capacity(labels.len());
    for (&z, &label) in logits.iter().zip(labels) {
        let y = label as f64;
        total += z.max(0.0) - z * y + (-z.abs()).exp().ln_1p();
        correct += usize::from((z > 0.0) == (label == 1));
        let sigmoid = 1.0 / (1.0 + (-z).exp());
        d_logits.push((sigmoid - y) / rows);
    }
    (total / rows, correct, d_logits)
}

/// From `∂L/∂output` of a layer (`B × outₗ`): through its ReLU and batch norm,
/// its parameters' gradients into `gradients`, and `∂L/∂input` (`B × inₗ`) returned.
fn layer_backward(
    layer: &LayerSlots,
    parameters: &[f32],
    pass: &LayerPass,
    d_output: &[f64],
    gradients: &mut [f64],
    rows: usize,
) -> Vec<f64> {
    let (inputs, outputs) = (layer.inputs, layer.outputs);
    // ReLU: the gradient passes where the output is positive.
    let mut d_z: Vec<f64> = d_output
        .iter()
        .zip(&pass.output)
        .map(|(&d, &a)| if !layer.relu || a > 0.0 { d } else { 0.0 })
        .collect();
    if let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) {
        // ∂γ = Σdy·x̂, ∂β = Σdy, ∂z = (γ/σ)(dy − (Σdy + x̂·Σdy·x̂)/B).
        for j in 0..outputs {
            let column = |i: usize| i * outputs + j;
            let d_gamma: f64 = (0..rows)
                .map(|i| d_z[column(i)] * pass.normalised[column(i)])
                .sum();
            let d_beta: f64 = (0..rows).map(|i| d_z[column(i)]).sum();
            gradients[gamma.start + j] = d_gamma;
            gradients[beta.start + j] = d_beta;
            let scale = parameters[gamma.start + j] as f64 * pass.inverse_deviation[j];
            for i in 0..rows {
                let x_hat = pass.normalised[column(i)];
                d_z[column(i)] =
                    scale * (d_z[column(i)] - (d_beta + x_hat * d_gamma) / rows as f64);
            }
        }
    }
    if let Some(bias) = &layer.bias {
        // ∂b = Σ ∂z over the rows.
        for j in 0..outputs {
            gradients[bias.start + j] = (0..rows).map(|i| d_z[i * outputs + j]).sum();
        }
    }
    // ∂W = ∂zᵀ·a (out × in) and ∂a = ∂z·W (B × in).
    let weight = &parameters[layer.weight.clone()];
    let mut d_input = vec![0.0f64; rows * inputs];
    for j in 0..outputs {
        for k in 0..inputs {
            let sum: f64 = (0..rows)
                .map(|i| d_z[i * outputs + j] * pass.input[i * inputs + k])
                .sum();
            gradients[layer.weight.start + j * inputs + k] = sum;
        }
    }
    for i in 0..rows {
        for k in 0..inputs {
            d_input[i * inputs + k] = (0..outputs)
                .map(|j| d_z[i * outputs + j] * weight[j * inputs + k] as f64)
                .sum();
        }
    }
    d_input
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::preset::Preset;
    use crate::nn::train_step::Workspace;
    use crate::sampling::algorithm1::sample_ray;
    use crate::sampling::rng::{stream, uniform_f32, Domain};
    use crate::scene::{DirectionSampler, RadialLaw, SamplingParams};

    /// `rows` Algorithm-1 rays around the unit sphere (`r_max = 7`), labelled
    /// occluded when they pass within 0.6 of the centre.
    fn batch(rows: usize) -> (Vec<f32>, Vec<u8>) {
        let params = SamplingParams {
            alpha: 0.15,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        };
        let mut rng = stream(21, Domain::Validation, 4);
        let (mut raw, mut labels) = (Vec::new(), Vec::new());
        for _ in 0..rows {
            let ray = sample_ray(&params, &mut rng);
            let closest = ray.origin - ray.origin.dot(ray.direction) * ray.direction;
            labels.push(u8::from(closest.length() < 0.6));
            raw.extend_from_slice(&ray.row());
        }
        (raw, labels)
    }

    /// The preset's network (unit sphere) with every parameter moved off its
    /// initial value — γ, β, biases by ±0.5, the grid's table uniform in ±0.5 —
    /// so that every term of the backward pass matters.
    fn network(preset: &Preset) -> Network {
        let mut network = Network::new(preset.architecture(), preset.encoding, 11).unwrap();
        let mut rng = stream(3, Domain::WeightInit, 97);
        for layer in network.layout.layers.clone() {
            for range in [layer.gamma, layer.beta, layer.bias].into_iter().flatten() {
                for value in &mut network.parameters[range] {
                    *value += uniform_f32(&mut rng) - 0.5;
                }
            }
        }
        for value in &mut network.parameters[network.layout.encoding.clone()] {
            *value = uniform_f32(&mut rng) - 0.5;
        }
        network
    }

    /// Every tensor of the layout by name: the dense layers' and the encoding's.
    fn tensors(network: &Network) -> Vec<(String, std::ops::Range<usize>)> {
        let mut tensors = Vec::new();
        for (index, layer) in network.layout.layers.iter().enumerate() {
            let named = [
                ("weight", Some(layer.weight.clone())),
                ("bias", layer.bias.clone()),
                ("gamma", layer.gamma.clone()),
                ("beta", layer.beta.clone()),
            ];
            for (name, range) in named {
                if let Some(range) = range {
                    tensors.push((format!("layers.{index}.{name}"), range));
                }
            }
        }
        if let Some(grid) = &network.encoding.grid {
            let start = network.layout.encoding.start;
            for (level, slots) in grid.level_layout().iter().enumerate() {
                let first = start + slots.offset;
                let length = slots.entries * grid.features as usize;
                tensors.push((format!("grid level {level}"), first..first + length));
            }
        }
        tensors
    }

    /// The largest `|fast − reference|` of a tensor, relative to the tensor's
    /// largest reference value.
    fn relative_error(fast: &[f32], reference: &[f64]) -> f64 {
        let scale = reference.iter().fold(0.0f64, |m, r| m.max(r.abs()));
        let error =
            (fast.iter().zip(reference)).fold(0.0f64, |m, (&f, &r)| m.max((f as f64 - r).abs()));
        error / scale.max(f64::MIN_POSITIVE)
    }

    /// Which encoding parameters the fast step's workspace lists as touched (the
    /// grid's levels' entries, the grid the one part with parameters).
    fn touched_by_step(network: &Network, workspace: &Workspace) -> Vec<bool> {
        let mut touched = vec![false; network.layout.parameters];
        if let Some(grid) = &network.encoding.grid {
            let features = grid.features as usize;
            let levels = grid.level_layout();
            let parts = network.encoder.parts();
            let part = parts.iter().position(|p| !p.parameters.is_empty()).unwrap();
            for (level, entries) in levels.iter().zip(workspace.touched(part).entries()) {
                for &entry in entries {
                    let first =
                        network.layout.encoding.start + level.offset + entry as usize * features;
                    touched[first..first + features].fill(true);
                }
            }
        }
        touched
    }

    /// The fast step (its default blocks, two threads) against the reference on
    /// one batch of the preset's size, on every built-in preset.
    ///
    /// Tolerances: the loss within 1e-5 relative; each gradient tensor within
    /// 1e-3 of its largest value (f32 sums of up to 2048 rows, and batch norm's
    /// `dy − mean` cancellation); the running statistics within 1e-5; the encoded
    /// input within 1e-5 (the octaves' error bound is 2.4e-6). Exact: the grid
    /// entries touched, and the rows right but for those whose reference logit is
    /// within 1e-4 of 0.
    #[test]
    fn the_fast_step_matches_the_reference_on_every_preset() {
        for (name, preset) in Preset::all() {
            let network = network(&preset);
            let (raw, labels) = batch(preset.batch);
            let reference = training_step(&network, &raw, &labels);
            let mut fast = network.clone();
            let mut workspace = Workspace::default();
            let mut gradients = vec![0.0f32; network.layout.parameters];
            let result = crate::support::threads::with_threads(2, || {
                fast.train_step(&mut workspace, &raw, &labels, &mut gradients, true, 2)
            })
            .unwrap();
            // The loss and the rows right.
            let loss_error = (result.loss - reference.loss).abs() / reference.loss;
            assert!(
                loss_error < 1e-5,
                "{name:?}: loss {} vs {}",
                result.loss,
                reference.loss
            );
            let undecided = reference.logits.iter().filter(|z| z.abs() < 1e-4).count();
            assert!(
                result.correct.abs_diff(reference.correct) <= undecided,
                "{name:?}: {} rows right vs {}",
                result.correct,
                reference.correct
            );
            // Every gradient tensor.
            for (tensor, range) in tensors(&network) {
                let error = relative_error(&gradients[range.clone()], &reference.gradients[range]);
                assert!(error < 1e-3, "{name:?}, {tensor}: relative error {error:e}");
            }
            // The grid entries the step lists are exactly those the batch read.
            assert_eq!(
                touched_by_step(&network, &workspace),
                reference.touched,
                "{name:?}"
            );
            // The running statistics after the momentum update.
            for (index, (&a, &b)) in fast
                .statistics
                .iter()
                .zip(&reference.statistics)
                .enumerate()
            {
                assert!(
                    (a as f64 - b).abs() < 1e-5 * (1.0 + b.abs()),
                    "{name:?}, statistic {index}: {a} vs {b}"
                );
            }
            // The encoded input.
            let width = network.architecture.input;
            let mut encoded = vec![0.0f32; labels.len() * width];
            let table = &network.parameters[network.layout.encoding.clone()];
            network
                .encoding
                .encode(&raw, table, &mut encoded, &mut Vec::new());
            for (index, (&a, &b)) in encoded.iter().zip(&reference.encoded).enumerate() {
                assert!(
                    (a as f64 - b).abs() < 1e-5 * (1.0 + b.abs()),
                    "{name:?}, encoded {index}: {a} vs {b}"
                );
            }
        }
    }
}
