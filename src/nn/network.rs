//! The trainable network: one flat parameter buffer, forward and backward passes.
//!
//! Shapes (B = batch rows; layer `l` maps `inₗ → outₗ`):
//! ```text
//! a₀ = encode(x)                      B × in₀
//! zₗ = aₗ · Wₗᵀ                        B × outₗ        (matmul::forward)
//! hidden: aₗ₊₁ = ReLU(γ x̂(zₗ) + β)     (batch norm, spec.rs), or ReLU(zₗ + bₗ) without it
//! output: logit = z_L + b_L            B × 1
//! ```
//! Backward, from `∂L/∂logit = (σ − y)/B` (loss.rs): through ReLU (mask `aₗ₊₁ > 0`),
//! batch norm (batch_norm.rs), `∂Wₗ = ∂zₗᵀ · aₗ`, `∂aₗ = ∂zₗ · Wₗ`. Gradients land in
//! a buffer of the parameter layout ([`ParameterLayout`]).
//!
//! Initialisation: He-normal weights `N(0, 2/inₗ)` (He et al. 2015) drawn from
//! `rng::stream(seed, WeightInit, layer)`, zero biases and β, unit γ, running mean 0
//! and running variance 1.

use super::batch_norm::{self, BatchStatistics};
use super::encoding::{Encoding, RAW_ROW};
use super::loss;
use super::matmul;
use super::spec::{Architecture, ParameterLayout};
use crate::sampling::rng::{stream, uniform_f32, Domain};

/// A network being trained: architecture, encoding and its flat buffers.
#[derive(Clone, Debug, PartialEq)]
pub struct Network {
    /// Shape.
    pub architecture: Architecture,
    /// Input encoding (its `input_size()` equals `architecture.input`).
    pub encoding: Encoding,
    /// Offsets of every tensor, derived from `architecture`.
    pub layout: ParameterLayout,
    /// Trained parameters (`layout.parameters` values).
    pub parameters: Vec<f32>,
    /// Batch-norm running statistics (`layout.statistics` values).
    pub statistics: Vec<f32>,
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
    /// Two gradient buffers, swapped layer by layer.
    gradient_a: Vec<f32>,
    gradient_b: Vec<f32>,
}

/// What one training step measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    /// Mean loss of the batch.
    pub loss: f64,
    /// Rows classified right (`logit > 0` ⇔ `y = 1`).
    pub correct: usize,
}

/// A standard normal from two uniforms (Box–Muller).
fn standard_normal(rng: &mut crate::sampling::rng::Pcg32) -> f32 {
    let u1 = 1.0 - uniform_f32(rng); // (0, 1]: log is finite.
    let u2 = uniform_f32(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

impl Network {
    /// A freshly initialised network (see the module docs for the rule).
    pub fn new(
        architecture: Architecture,
        encoding: Encoding,
        seed: u64,
    ) -> crate::Result<Network> {
        architecture.validate()?;
        if architecture.input != encoding.input_size() {
            return Err(crate::Error::input(format!(
                "architecture input {} does not match the {} encoding's {}",
                architecture.input,
                encoding.name(),
                encoding.input_size()
            )));
        }
        let layout = ParameterLayout::new(&architecture);
        let mut parameters = vec![0.0f32; layout.parameters];
        let mut statistics = vec![0.0f32; layout.statistics];
        for (index, layer) in layout.layers.iter().enumerate() {
            let mut rng = stream(seed, Domain::WeightInit, index as u64);
            let deviation = (2.0 / layer.inputs as f32).sqrt();
            for w in &mut parameters[layer.weight.clone()] {
                *w = deviation * standard_normal(&mut rng);
            }
            if let Some(gamma) = &layer.gamma {
                parameters[gamma.clone()].iter_mut().for_each(|g| *g = 1.0);
            }
            if let Some(variance) = &layer.running_variance {
                statistics[variance.clone()]
                    .iter_mut()
                    .for_each(|v| *v = 1.0);
            }
        }
        Ok(Network {
            architecture,
            encoding,
            layout,
            parameters,
            statistics,
        })
    }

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
        let rows = labels.len();
        assert_eq!(raw.len(), rows * RAW_ROW);
        assert_eq!(gradients.len(), self.layout.parameters);
        self.forward_train(workspace, raw, rows, update_running, threads);
        let logits_index = self.layout.layers.len();
        workspace.labels.clear();
        workspace.labels.extend(labels.iter().map(|&y| y as f32));
        let logits = &workspace.activations[logits_index][..rows];
        let correct = logits
            .iter()
            .zip(labels)
            .filter(|(&z, &y)| (z > 0.0) == (y == 1))
            .count();
        workspace
            .gradient_a
            .resize(rows * self.layout.widest(), 0.0);
        let loss = loss::mean_loss_and_gradient(
            logits,
            &workspace.labels,
            &mut workspace.gradient_a[..rows],
        );
        self.backward(workspace, rows, gradients, threads);
        StepResult { loss, correct }
    }

    fn forward_train(
        &mut self,
        workspace: &mut Workspace,
        raw: &[f32],
        rows: usize,
        update_running: bool,
        threads: usize,
    ) {
        let layers = self.layout.layers.len();
        let ws = workspace;
        ws.activations.resize_with(layers + 1, Vec::new);
        ws.products.resize_with(layers, Vec::new);
        ws.normalised.resize_with(layers, Vec::new);
        ws.batch_statistics
            .resize_with(layers, BatchStatistics::default);
        ws.activations[0].resize(rows * self.architecture.input, 0.0);
        self.encoding.encode(raw, &mut ws.activations[0]);
        for (index, layer) in self.layout.layers.iter().enumerate() {
            let (inputs, outputs) = (layer.inputs, layer.outputs);
            let (before, after) = ws.activations.split_at_mut(index + 1);
            let input = &before[index];
            let output = &mut after[0];
            output.resize(rows * outputs, 0.0);
            let weight = &self.parameters[layer.weight.clone()];
            if let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) {
                let product = &mut ws.products[index];
                product.resize(rows * outputs, 0.0);
                matmul::forward(rows, outputs, inputs, input, weight, product, threads);
                let normalised = &mut ws.normalised[index];
                normalised.resize(rows * outputs, 0.0);
                batch_norm::forward_train(
                    rows,
                    outputs,
                    product,
                    &self.parameters[gamma.clone()],
                    &self.parameters[beta.clone()],
                    normalised,
                    output,
                    &mut ws.batch_statistics[index],
                );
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
                        &ws.batch_statistics[index],
                        &mut head[mean_range],
                        &mut tail[..variance_range.len()],
                    );
                }
            } else {
                matmul::forward(rows, outputs, inputs, input, weight, output, threads);
                if let Some(bias) = &layer.bias {
                    let bias = &self.parameters[bias.clone()];
                    for row in output.chunks_exact_mut(outputs) {
                        row.iter_mut().zip(bias).for_each(|(o, b)| *o += b);
                    }
                }
            }
            if layer.relu {
                output.iter_mut().for_each(|o| *o = o.max(0.0));
            }
        }
    }

    fn backward(&self, ws: &mut Workspace, rows: usize, gradients: &mut [f32], threads: usize) {
        let widest = self.layout.widest();
        ws.gradient_b.resize(rows * widest, 0.0);
        // `gradient_a` holds ∂L/∂(output of the current layer), B × outₗ.
        for (index, layer) in self.layout.layers.iter().enumerate().rev() {
            let (inputs, outputs) = (layer.inputs, layer.outputs);
            let d_output = &mut ws.gradient_a[..rows * outputs];
            if layer.relu {
                // ReLU: pass the gradient where the output was positive.
                for (d, &a) in d_output.iter_mut().zip(&ws.activations[index + 1]) {
                    if a <= 0.0 {
                        *d = 0.0;
                    }
                }
            }
            // ∂L/∂z into gradient_b.
            let d_product = &mut ws.gradient_b[..rows * outputs];
            if let (Some(gamma), Some(beta)) = (&layer.gamma, &layer.beta) {
                let (head, tail) = gradients.split_at_mut(beta.start);
                batch_norm::backward(
                    rows,
                    outputs,
                    d_output,
                    &ws.normalised[index],
                    &self.parameters[gamma.clone()],
                    &ws.batch_statistics[index],
                    d_product,
                    &mut head[gamma.clone()],
                    &mut tail[..beta.len()],
                );
            } else {
                d_product.copy_from_slice(d_output);
                if let Some(bias) = &layer.bias {
                    let d_bias = &mut gradients[bias.clone()];
                    d_bias.iter_mut().for_each(|d| *d = 0.0);
                    for row in d_output.chunks_exact(outputs) {
                        d_bias.iter_mut().zip(row).for_each(|(d, g)| *d += g);
                    }
                }
            }
            let d_product = &ws.gradient_b[..rows * outputs];
            matmul::weight_gradient(
                rows,
                outputs,
                inputs,
                d_product,
                &ws.activations[index],
                &mut gradients[layer.weight.clone()],
                threads,
            );
            if index > 0 {
                // ∂L/∂aₗ = ∂zₗ · Wₗ becomes the next (earlier) layer's ∂output.
                matmul::input_gradient(
                    rows,
                    outputs,
                    inputs,
                    d_product,
                    &self.parameters[layer.weight.clone()],
                    &mut ws.gradient_a[..rows * inputs],
                    threads,
                );
            }
        }
    }

    /// Logits in inference mode (running statistics), unfolded: the reference the
    /// folded [`crate::nn::model::Model`] is tested against. `raw` is `n × 6`.
    pub fn logits_reference(&self, raw: &[f32]) -> Vec<f32> {
        let rows = raw.len() / RAW_ROW;
        let mut activation = vec![0.0f32; rows * self.architecture.input];
        self.encoding.encode(raw, &mut activation);
        for layer in &self.layout.layers {
            let mut output = vec![0.0f32; rows * layer.outputs];
            matmul::forward(
                rows,
                layer.outputs,
                layer.inputs,
                &activation,
                &self.parameters[layer.weight.clone()],
                &mut output,
                1,
            );
            for row in output.chunks_exact_mut(layer.outputs) {
                for (j, slot) in row.iter_mut().enumerate() {
                    let mut value = *slot;
                    if let Some(bias) = &layer.bias {
                        value += self.parameters[bias.start + j];
                    }
                    if let (Some(gamma), Some(beta), Some(mean), Some(variance)) = (
                        &layer.gamma,
                        &layer.beta,
                        &layer.running_mean,
                        &layer.running_variance,
                    ) {
                        let normal = (value - self.statistics[mean.start + j])
                            / (self.statistics[variance.start + j] + batch_norm::EPSILON).sqrt();
                        value = self.parameters[gamma.start + j] * normal
                            + self.parameters[beta.start + j];
                    }
                    *slot = if layer.relu { value.max(0.0) } else { value };
                }
            }
            activation = output;
        }
        activation
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::file::ModelMetadata;
    use crate::nn::model::Model;

    fn rays(rows: usize, salt: u64) -> (Vec<f32>, Vec<u8>) {
        let mut rng = stream(salt, Domain::Dataset, 0);
        let mut x = Vec::with_capacity(rows * 6);
        let mut y = Vec::with_capacity(rows);
        for _ in 0..rows {
            for _ in 0..6 {
                x.push(uniform_f32(&mut rng) * 4.0 - 2.0);
            }
            y.push((uniform_f32(&mut rng) < 0.4) as u8);
        }
        (x, y)
    }

    #[allow(clippy::needless_range_loop)] // perturbs parameter `index` in place
    fn check_gradients(architecture: Architecture, encoding: Encoding) {
        let mut network = Network::new(architecture, encoding, 7).unwrap();
        // Non-trivial γ, β, biases so every term of the backward pass matters.
        let mut rng = stream(3, Domain::WeightInit, 99);
        for layer in network.layout.layers.clone() {
            for range in [layer.gamma, layer.beta, layer.bias].into_iter().flatten() {
                for value in &mut network.parameters[range] {
                    *value += uniform_f32(&mut rng) - 0.5;
                }
            }
        }
        let (x, y) = rays(8, 11);
        let mut workspace = Workspace::default();
        let mut gradients = vec![0.0f32; network.layout.parameters];
        network.train_step(&mut workspace, &x, &y, &mut gradients, false, 1);
        let mut scratch = vec![0.0f32; network.layout.parameters];
        // Small enough that no ReLU kink lies within ±h of these points.
        let h = 5e-4f32;
        let mut worst = 0.0f64;
        for index in 0..network.layout.parameters {
            let original = network.parameters[index];
            network.parameters[index] = original + h;
            let plus = network
                .train_step(&mut workspace, &x, &y, &mut scratch, false, 1)
                .loss;
            network.parameters[index] = original - h;
            let minus = network
                .train_step(&mut workspace, &x, &y, &mut scratch, false, 1)
                .loss;
            network.parameters[index] = original;
            let numeric = (plus - minus) / (2.0 * h as f64);
            let error = (numeric - gradients[index] as f64).abs() / (1e-2 + numeric.abs());
            worst = worst.max(error);
            assert!(
                error < 3e-2,
                "parameter {index}: finite difference {numeric} vs backward {}",
                gradients[index]
            );
        }
        assert!(worst.is_finite());
    }

    #[test]
    fn backward_matches_finite_differences_with_batch_norm() {
        let architecture = Architecture {
            input: 6,
            hidden: vec![5, 4],
            batch_norm: true,
        };
        check_gradients(architecture, Encoding::Raw);
    }

    #[test]
    fn backward_matches_finite_differences_without_batch_norm() {
        let architecture = Architecture {
            input: 5,
            hidden: vec![6],
            batch_norm: false,
        };
        check_gradients(architecture, Encoding::Spherical);
    }

    fn metadata(network: &Network) -> ModelMetadata {
        ModelMetadata {
            architecture: network.architecture.clone(),
            encoding: network.encoding,
            scene_hash: "test".into(),
            scene_name: "test".into(),
            normalisation: None,
            sampling: None,
            epoch: 0,
            validation_accuracy: None,
        }
    }

    #[test]
    fn folded_model_matches_unfolded_running_statistics_inference() {
        let mut network = Network::new(Architecture::thesis(6), Encoding::Raw, 5).unwrap();
        let mut workspace = Workspace::default();
        let mut gradients = vec![0.0f32; network.layout.parameters];
        // A few steps move the running statistics and γ, β away from their initial values.
        let mut adam = crate::nn::adam::Adam::new(Default::default(), network.layout.parameters);
        for step in 0..20 {
            let (x, y) = rays(64, step);
            network.train_step(&mut workspace, &x, &y, &mut gradients, true, 1);
            adam.update(&mut network.parameters, &gradients);
        }
        let (x, _) = rays(1000, 77);
        let reference = network.logits_reference(&x);
        let model = Model::from_network(&network, metadata(&network));
        let mut folded = vec![0.0f32; 1000];
        model.logits_batch(&x, &mut folded);
        for (a, b) in reference.iter().zip(&folded) {
            assert!((a - b).abs() < 1e-4 * (1.0 + a.abs()), "{a} vs {b}");
        }
    }

    #[test]
    fn overfits_sixty_four_samples() {
        let mut network = Network::new(Architecture::thesis(6), Encoding::Raw, 1).unwrap();
        let (x, y) = rays(64, 5);
        let mut workspace = Workspace::default();
        let mut gradients = vec![0.0f32; network.layout.parameters];
        let mut adam = crate::nn::adam::Adam::new(
            crate::nn::adam::AdamConfig {
                learning_rate: 0.01,
                ..Default::default()
            },
            network.layout.parameters,
        );
        let mut last = StepResult {
            loss: 1.0,
            correct: 0,
        };
        for _ in 0..300 {
            last = network.train_step(&mut workspace, &x, &y, &mut gradients, true, 1);
            adam.update(&mut network.parameters, &gradients);
        }
        assert_eq!(last.correct, 64, "loss {}", last.loss);
        // And with the inference path (running statistics, folded weights).
        let model = Model::from_network(&network, metadata(&network));
        let mut logits = vec![0.0f32; 64];
        model.logits_batch(&x, &mut logits);
        let correct = logits
            .iter()
            .zip(&y)
            .filter(|(&z, &y)| (z > 0.0) == (y == 1))
            .count();
        assert!(correct >= 62, "inference-mode accuracy {correct}/64");
    }

    #[test]
    fn threads_do_not_change_the_gradients() {
        let network = Network::new(Architecture::thesis(6), Encoding::Raw, 2).unwrap();
        let (x, y) = rays(512, 9);
        let run = |threads: usize| {
            let mut network = network.clone();
            let mut workspace = Workspace::default();
            let mut gradients = vec![0.0f32; network.layout.parameters];
            crate::commands::common::with_threads(threads, || {
                network.train_step(&mut workspace, &x, &y, &mut gradients, true, threads)
            })
            .unwrap();
            gradients
        };
        assert_eq!(run(1), run(2));
    }
}
