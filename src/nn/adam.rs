//! Adam (Kingma & Ba 2015) over the flat parameter buffer.
//!
//! `m ← β₁m + (1 − β₁)g`, `v ← β₂v + (1 − β₂)g²`, `θ ← θ − η·m̂/(√v̂ + ε)` with the
//! bias corrections `m̂ = m/(1 − β₁ᵗ)`, `v̂ = v/(1 − β₂ᵗ)` and ε added *after* the
//! square root. The moments share the parameter buffer's layout.

use serde::{Deserialize, Serialize};

/// Adam's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate η.
    pub learning_rate: f32,
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// ε (after the square root).
    pub epsilon: f32,
}

impl Default for AdamConfig {
    /// The thesis's values: η = 0.001, β₁ = 0.9, β₂ = 0.999, ε = 1e-8.
    fn default() -> Self {
        AdamConfig {
            learning_rate: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
        }
    }
}

/// Adam's state: both moments and the step count.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Hyper-parameters.
    pub config: AdamConfig,
    /// First moment m.
    pub first_moment: Vec<f32>,
    /// Second moment v.
    pub second_moment: Vec<f32>,
    /// Steps taken (t).
    pub step: u64,
}

impl Adam {
    /// Zero moments for `parameters` values.
    pub fn new(config: AdamConfig, parameters: usize) -> Adam {
        Adam {
            config,
            first_moment: vec![0.0; parameters],
            second_moment: vec![0.0; parameters],
            step: 0,
        }
    }

    /// One update of `parameters` from `gradients`.
    pub fn update(&mut self, parameters: &mut [f32], gradients: &[f32]) {
        self.step += 1;
        let AdamConfig {
            learning_rate,
            beta1,
            beta2,
            epsilon,
        } = self.config;
        // Bias corrections in f64: β^t underflows gracefully, no cumulative error.
        let correction1 = 1.0 - (beta1 as f64).powf(self.step as f64);
        let correction2 = 1.0 - (beta2 as f64).powf(self.step as f64);
        // θ −= η m̂/(√v̂ + ε) with m̂ = m/c₁, √v̂ = √v/√c₂: fold 1/c₁ into the step
        // size and 1/√c₂ into the root, so the loop does no division by c.
        let step_size = (learning_rate as f64 / correction1) as f32;
        let inverse_sqrt_correction2 = (1.0 / correction2.sqrt()) as f32;
        for (((theta, &g), m), v) in parameters
            .iter_mut()
            .zip(gradients)
            .zip(self.first_moment.iter_mut())
            .zip(self.second_moment.iter_mut())
        {
            // Exponential moving averages of g and g².
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *theta -= step_size * *m / (v.sqrt() * inverse_sqrt_correction2 + epsilon);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_steps_match_hand_computed_values() {
        // θ₀ = 1, g = 0.5 then −0.2, η = 0.1.
        let mut adam = Adam::new(
            AdamConfig {
                learning_rate: 0.1,
                ..AdamConfig::default()
            },
            1,
        );
        let mut theta = [1.0f32];
        adam.update(&mut theta, &[0.5]);
        // t=1: m = 0.05, v = 0.00025, m̂ = 0.5, v̂ = 0.25, step = 0.1·0.5/(0.5 + 1e-8).
        let expected1 = 1.0 - 0.1 * 0.5 / (0.5 + 1e-8);
        assert!((theta[0] as f64 - expected1).abs() < 1e-7, "{}", theta[0]);
        adam.update(&mut theta, &[-0.2]);
        // t=2: m = 0.9·0.05 − 0.02 = 0.025, v = 0.999·0.00025 + 0.001·0.04 = 0.00028975,
        // m̂ = 0.025/0.19, v̂ = 0.00028975/0.001999.
        let m_hat = 0.025 / (1.0 - 0.81);
        let v_hat: f64 = 0.000_289_75 / (1.0 - 0.998_001);
        let expected2 = expected1 - 0.1 * m_hat / (v_hat.sqrt() + 1e-8);
        assert!(
            (theta[0] as f64 - expected2).abs() < 1e-6,
            "{} vs {expected2}",
            theta[0]
        );
        assert_eq!(adam.step, 2);
    }

    #[test]
    fn zero_gradient_leaves_parameters_alone() {
        let mut adam = Adam::new(AdamConfig::default(), 3);
        let mut theta = [1.0f32, -2.0, 3.0];
        adam.update(&mut theta, &[0.0; 3]);
        assert_eq!(theta, [1.0, -2.0, 3.0]);
    }
}
