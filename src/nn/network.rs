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
//! a buffer of the parameter layout ([`ParameterLayout`]); the step itself is in
//! [`super::train_step`].
//!
//! Initialisation: He-normal weights `N(0, 2/inₗ)` (He et al. 2015) drawn from
//! `rng::stream(seed, WeightInit, layer)`, zero biases and β, unit γ, running mean 0
//! and running variance 1; the `k`-th encoding part with parameters (a grid's
//! table) by its own [`crate::nn::encoding::EncodingPart::initialise`] from
//! `rng::stream(seed, WeightInit, ENCODING_STREAM + k)`.

use super::batch_norm;
use super::encoding::{Encoder, EncodingSpec};
use super::matmul;
use super::spec::{Architecture, ParameterLayout};
use crate::geometry::Ray;
use crate::sampling::rng::{stream, uniform_f32, Domain};

/// A network being trained: architecture, encoding and its flat buffers.
#[derive(Clone, Debug, PartialEq)]
pub struct Network {
    /// Shape.
    pub architecture: Architecture,
    /// Input encoding (its `input_size()` equals `architecture.input`).
    pub encoding: EncodingSpec,
    /// Its parts, placed (derived from `encoding`).
    pub encoder: Encoder,
    /// Offsets of every tensor, derived from `architecture`.
    pub layout: ParameterLayout,
    /// Trained parameters (`layout.parameters` values).
    pub parameters: Vec<f32>,
    /// Batch-norm running statistics (`layout.statistics` values).
    pub statistics: Vec<f32>,
}

/// A standard normal from two uniforms (Box–Muller).
fn standard_normal(rng: &mut crate::sampling::rng::Pcg32) -> f32 {
    let u1 = 1.0 - uniform_f32(rng); // (0, 1]: log is finite.
    let u2 = uniform_f32(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// Index of the weight-initialisation stream of the first encoding part with
/// parameters (past any layer's index); the next part's is one more.
const ENCODING_STREAM: u64 = 1 << 32;

impl Network {
    /// A freshly initialised network (see the module docs for the rule).
    pub fn new(
        architecture: Architecture,
        encoding: impl Into<EncodingSpec>,
        seed: u64,
    ) -> crate::Result<Network> {
        let encoding = encoding.into();
        architecture.validate()?;
        encoding.validate()?;
        if architecture.input != encoding.input_size() {
            return Err(crate::Error::input(format!(
                "architecture input {} does not match the {} encoding's {}",
                architecture.input,
                encoding.name(),
                encoding.input_size()
            )));
        }
        let encoder = Encoder::new(&encoding);
        let layout = ParameterLayout::with_encoding(&architecture, encoder.parameter_count());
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
        let block = &mut parameters[layout.encoding.clone()];
        let parametric = encoder.parts().iter().filter(|p| !p.parameters.is_empty());
        for (k, placed) in parametric.enumerate() {
            let mut rng = stream(seed, Domain::WeightInit, ENCODING_STREAM + k as u64);
            let own = &mut block[placed.parameters.clone()];
            placed.part.initialise(&mut rng, own);
        }
        Ok(Network {
            architecture,
            encoding,
            encoder,
            layout,
            parameters,
            statistics,
        })
    }

    /// Logits in inference mode (running statistics), unfolded: the reference the
    /// folded [`crate::nn::model::Model`] is tested against. `raw` is `n × 6`.
    pub fn logits_reference(&self, raw: &[f32]) -> Vec<f32> {
        let rows = raw.len() / Ray::ROW;
        let mut activation = vec![0.0f32; rows * self.architecture.input];
        let table = &self.parameters[self.layout.encoding.clone()];
        let (mut saved, mut scratch) = (Vec::new(), Vec::new());
        self.encoder
            .forward(raw, table, &mut activation, &mut saved, &mut scratch);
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
    use crate::nn::encoding::{Encoding, GridSpec};
    use crate::nn::file::ModelMetadata;
    use crate::nn::model::Model;
    use crate::nn::train_step::{StepResult, Workspace};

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

    fn check_gradients(architecture: Architecture, encoding: impl Into<EncodingSpec>) {
        check_gradients_in_blocks(architecture, encoding, 8, 8);
    }

    /// Central differences of the mean loss of `rows` rows against the backward
    /// pass, with the batch cut into blocks of `step` rows.
    #[allow(clippy::needless_range_loop)] // perturbs parameter `index` in place
    fn check_gradients_in_blocks(
        architecture: Architecture,
        encoding: impl Into<EncodingSpec>,
        rows: usize,
        step: usize,
    ) {
        let network = Network::new(architecture, encoding, 7).unwrap();
        check_gradients_in_blocks_with(network, rows, step, |_| {});
    }

    #[allow(clippy::needless_range_loop)] // perturbs parameter `index` in place
    fn check_gradients_in_blocks_with(
        mut network: Network,
        rows: usize,
        step: usize,
        prepare: impl Fn(&mut Network),
    ) {
        prepare(&mut network);
        // Non-trivial γ, β, biases so every term of the backward pass matters.
        let mut rng = stream(3, Domain::WeightInit, 99);
        for layer in network.layout.layers.clone() {
            for range in [layer.gamma, layer.beta, layer.bias].into_iter().flatten() {
                for value in &mut network.parameters[range] {
                    *value += uniform_f32(&mut rng) - 0.5;
                }
            }
        }
        let (x, y) = rays(rows, 11);
        let mut workspace = Workspace::default();
        let mut gradients = vec![0.0f32; network.layout.parameters];
        // The grid's part of the gradient buffer accumulates: zero it for each step.
        let mut step_loss = |network: &mut Network, gradients: &mut [f32]| {
            gradients.fill(0.0);
            network
                .train_step_in_blocks(&mut workspace, &x, &y, gradients, false, 2, step)
                .loss
        };
        step_loss(&mut network, &mut gradients);
        let mut scratch = vec![0.0f32; network.layout.parameters];
        // Small enough that no ReLU kink lies within ±h of these points.
        let h = 5e-4f32;
        let mut worst = 0.0f64;
        for index in 0..network.layout.parameters {
            let original = network.parameters[index];
            network.parameters[index] = original + h;
            let plus = step_loss(&mut network, &mut scratch);
            network.parameters[index] = original - h;
            let minus = step_loss(&mut network, &mut scratch);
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
    fn backward_in_parallel_blocks_matches_finite_differences() {
        // 40 rows in blocks of 16, 16 and 8: every sum over rows crosses blocks.
        let architecture = Architecture {
            input: 6,
            hidden: vec![5, 4],
            batch_norm: true,
        };
        check_gradients_in_blocks(architecture, Encoding::Raw, 40, 16);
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

    #[test]
    fn backward_through_a_grid_encoding_matches_finite_differences() {
        // Chord with Fourier octaves and a grid of dense and hashed levels, rows in
        // two blocks: every dense weight and every grid entry the rows touch.
        let encoding = EncodingSpec {
            fourier_octaves: 1,
            grid: Some(GridSpec {
                levels: 2,
                features: 2,
                base_resolution: 2,
                growth: 2.0,
                log2_table: 4,
                points: 2,
            }),
            ..Encoding::Chord.into()
        };
        let architecture = Architecture {
            input: encoding.input_size(),
            hidden: vec![5],
            batch_norm: true,
        };
        check_gradients_grid(architecture, encoding);
    }

    /// [`check_gradients_in_blocks`] with the grid's table moved off its tiny
    /// initial values first (so that its entries matter to the loss).
    fn check_gradients_grid(architecture: Architecture, encoding: EncodingSpec) {
        let network = Network::new(architecture.clone(), encoding, 7).unwrap();
        assert!(!network.layout.encoding.is_empty());
        check_gradients_in_blocks_with(network, 24, 16, |network| {
            let mut rng = stream(5, Domain::WeightInit, 98);
            for value in &mut network.parameters[network.layout.encoding.clone()] {
                *value = uniform_f32(&mut rng) - 0.5;
            }
        });
    }

    fn metadata(network: &Network) -> ModelMetadata {
        ModelMetadata::untrained(network)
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
            crate::support::threads::with_threads(threads, || {
                network.train_step(&mut workspace, &x, &y, &mut gradients, true, threads)
            })
            .unwrap();
            gradients
        };
        assert_eq!(run(1), run(2));
    }
}
