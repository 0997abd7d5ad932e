//! Adam (Kingma & Ba 2015) over the flat parameter buffer.
//!
//! `m ← β₁m + (1 − β₁)g`, `v ← β₂v + (1 − β₂)g²`, `θ ← θ − η·m̂/(√v̂ + ε)` with the
//! bias corrections `m̂ = m/(1 − β₁ᵗ)`, `v̂ = v/(1 − β₂ᵗ)` and ε added *after* the
//! square root. The moments share the parameter buffer's layout.
//!
//! A step is [`Adam::begin_step`] (count it, fix its factors) and then
//! [`StepFactors::apply`] on dense ranges; a sparse table (a grid encoding's),
//! where a step touches a small part of a large buffer, takes
//! [`StepFactors::apply_touched`] over the [`TouchedEntries`] its backward pass
//! listed instead (lazy Adam: untouched entries are not stepped), so that the
//! step's cost follows the batch, not the table.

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

/// How the learning rate moves over a run of `T` steps (step `t` counts from 1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Schedule {
    /// `η` throughout (the thesis).
    Constant,
    /// Half a cosine from `η` down to `final_fraction·η` at step `T`
    /// (Loshchilov & Hutter 2017, without restarts); `η·final_fraction` after.
    Cosine {
        /// `η_T / η`.
        final_fraction: f32,
    },
}

impl Schedule {
    /// The learning rate of step `step` (1-based) of `total` for base rate `base`.
    pub fn rate(&self, base: f32, step: u64, total: u64) -> f32 {
        match *self {
            Schedule::Constant => base,
            Schedule::Cosine { final_fraction } => {
                // Progress in [0, 1]; f64 so that long runs keep their resolution.
                let progress = (step.saturating_sub(1) as f64 / total.max(1) as f64).min(1.0);
                let cosine = 0.5 * (1.0 + (std::f64::consts::PI * progress).cos());
                let fraction = final_fraction as f64 + (1.0 - final_fraction as f64) * cosine;
                (base as f64 * fraction) as f32
            }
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

    /// One update of `parameters` from `gradients`, every value (dense Adam) at the
    /// configured learning rate.
    pub fn update(&mut self, parameters: &mut [f32], gradients: &[f32]) {
        let step = self.begin_step(self.config.learning_rate);
        step.apply(
            parameters,
            gradients,
            &mut self.first_moment,
            &mut self.second_moment,
        );
    }

    /// Count one step and return its factors at `learning_rate`; apply them to the
    /// parameters the step updates ([`StepFactors::apply`] on dense ranges,
    /// [`StepFactors::apply_entries`] on a grid's touched entries).
    pub fn begin_step(&mut self, learning_rate: f32) -> StepFactors {
        self.step += 1;
        let AdamConfig {
            beta1,
            beta2,
            epsilon,
            ..
        } = self.config;
        // Bias corrections in f64: β^t underflows gracefully, no cumulative error.
        let correction1 = 1.0 - (beta1 as f64).powf(self.step as f64);
        let correction2 = 1.0 - (beta2 as f64).powf(self.step as f64);
        // θ −= η m̂/(√v̂ + ε) with m̂ = m/c₁, √v̂ = √v/√c₂: fold 1/c₁ into the step
        // size and 1/√c₂ into the root, so the loop does no division by c.
        StepFactors {
            beta1,
            beta2,
            epsilon,
            step_size: (learning_rate as f64 / correction1) as f32,
            inverse_sqrt_correction2: (1.0 / correction2.sqrt()) as f32,
        }
    }
}

/// Which entries of a sparse table a step touched, per group of entries (a grid
/// encoding's levels): a flag per entry and the list in first-touch order, what
/// lazy Adam ([`StepFactors::apply_touched`]) updates.
#[derive(Debug, Default)]
pub struct TouchedEntries {
    flags: Vec<Vec<bool>>,
    entries: Vec<Vec<u32>>,
}

impl TouchedEntries {
    /// No groups, nothing touched.
    pub const NONE: TouchedEntries = TouchedEntries {
        flags: Vec::new(),
        entries: Vec::new(),
    };

    /// Forget the last step's entries and size the groups to `sizes` entries.
    pub fn reset(&mut self, sizes: impl ExactSizeIterator<Item = usize>) {
        self.flags.resize_with(sizes.len(), Vec::new);
        self.entries.resize_with(sizes.len(), Vec::new);
        for ((flags, entries), size) in self.flags.iter_mut().zip(&mut self.entries).zip(sizes) {
            for &entry in entries.iter() {
                flags[entry as usize] = false;
            }
            entries.clear();
            flags.resize(size, false);
        }
    }

    /// Per group, the entries touched, in first-touch order.
    pub fn entries(&self) -> &[Vec<u32>] {
        &self.entries
    }

    /// Per group and entry, whether it was touched.
    pub fn flags(&self) -> &[Vec<bool>] {
        &self.flags
    }

    /// Per group, its flags and its list, to be filled (one group per task).
    pub fn groups_mut(&mut self) -> impl Iterator<Item = (&mut Vec<bool>, &mut Vec<u32>)> {
        self.flags.iter_mut().zip(self.entries.iter_mut())
    }
}

/// One Adam step's factors (from [`Adam::begin_step`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepFactors {
    beta1: f32,
    beta2: f32,
    epsilon: f32,
    /// `η/(1 − β₁ᵗ)`.
    step_size: f32,
    /// `1/√(1 − β₂ᵗ)`.
    inverse_sqrt_correction2: f32,
}

impl StepFactors {
    /// Update every value of `parameters` from `gradients` and the moments `m`,
    /// `v` (slices of one range of the flat buffers).
    pub fn apply(&self, parameters: &mut [f32], gradients: &[f32], m: &mut [f32], v: &mut [f32]) {
        for (((theta, &g), m), v) in parameters
            .iter_mut()
            .zip(gradients)
            .zip(m.iter_mut())
            .zip(v.iter_mut())
        {
            self.apply_one(theta, g, m, v);
        }
    }

    /// Lazy (sparse) Adam over one table: update only the `width`-float entries
    /// listed in `entries` (the rest keep their values and moments, as if they had
    /// not been stepped), then zero those entries of `gradients`. The bias
    /// corrections use the global step count, as TensorFlow's LazyAdam does.
    pub fn apply_entries(
        &self,
        entries: &[u32],
        width: usize,
        parameters: &mut [f32],
        gradients: &mut [f32],
        m: &mut [f32],
        v: &mut [f32],
    ) {
        for &entry in entries {
            let range = entry as usize * width..(entry as usize + 1) * width;
            for i in range {
                self.apply_one(&mut parameters[i], gradients[i], &mut m[i], &mut v[i]);
                gradients[i] = 0.0;
            }
        }
    }

    /// Lazy Adam over one group of a table: the `width`-float entries a step
    /// touched (`flags`, `entries` of [`TouchedEntries`]), their gradients zeroed.
    /// A group the step mostly touched (more than an eighth of its entries) is
    /// walked in index order ([`StepFactors::apply_flagged`]), any other through
    /// its list ([`StepFactors::apply_entries`]): the same updates either way.
    #[allow(clippy::too_many_arguments)] // the touched entries and the four buffers
    pub fn apply_touched(
        &self,
        flags: &[bool],
        entries: &[u32],
        width: usize,
        parameters: &mut [f32],
        gradients: &mut [f32],
        m: &mut [f32],
        v: &mut [f32],
    ) {
        if entries.len() * 8 > flags.len() {
            self.apply_flagged(flags, width, parameters, gradients, m, v)
        } else {
            self.apply_entries(entries, width, parameters, gradients, m, v)
        }
    }

    /// [`StepFactors::apply_entries`] in index order over the entries whose
    /// `flags` are set (the same updates; sequential memory access, for a level
    /// most of whose entries the step touched).
    pub fn apply_flagged(
        &self,
        flags: &[bool],
        width: usize,
        parameters: &mut [f32],
        gradients: &mut [f32],
        m: &mut [f32],
        v: &mut [f32],
    ) {
        // Literal widths: the inlined loop's index arithmetic is a shift.
        match width {
            1 => self.apply_flagged_width(flags, 1, parameters, gradients, m, v),
            2 => self.apply_flagged_width(flags, 2, parameters, gradients, m, v),
            4 => self.apply_flagged_width(flags, 4, parameters, gradients, m, v),
            _ => self.apply_flagged_width(flags, width, parameters, gradients, m, v),
        }
    }

    /// [`StepFactors::apply_flagged`]'s loop, over chunks: the chunk's flags
    /// widened to one bit mask per value, then every value computed and kept only
    /// under its mask (a bit select, so that the loop vectorises; compiled for
    /// every level of [`crate::support::isa`], with no fused multiply–add, so the
    /// bits are the same on each). Untouched gradients are zero already, so every gradient
    /// is zeroed.
    #[inline(always)]
    fn apply_flagged_width(
        &self,
        flags: &[bool],
        width: usize,
        parameters: &mut [f32],
        gradients: &mut [f32],
        m: &mut [f32],
        v: &mut [f32],
    ) {
        const ENTRIES: usize = 64;
        let chunk = ENTRIES * width;
        let mut masks = [0u32; ENTRIES * 16];
        for ((((flags, p), g), m), v) in flags
            .chunks(ENTRIES)
            .zip(parameters.chunks_mut(chunk))
            .zip(gradients.chunks_mut(chunk))
            .zip(m.chunks_mut(chunk))
            .zip(v.chunks_mut(chunk))
        {
            let masks = &mut masks[..p.len()];
            for (entry, &flag) in masks.chunks_exact_mut(width).zip(flags) {
                entry.fill(if flag { u32::MAX } else { 0 });
            }
            apply_masked(self, masks, p, g, m, v);
        }
    }

    /// `θ, m, v` ← their Adam update where `mask` is all ones, unchanged where it
    /// is zero; `g` ← 0 (run through [`apply_masked`]).
    #[inline(always)]
    fn apply_masked_body(
        &self,
        mask: &[u32],
        p: &mut [f32],
        g: &mut [f32],
        m: &mut [f32],
        v: &mut [f32],
    ) {
        let select = |keep: u32, new: f32, old: f32| {
            f32::from_bits((new.to_bits() & keep) | (old.to_bits() & !keep))
        };
        for ((((&keep, theta), gradient), first), second) in mask
            .iter()
            .zip(p.iter_mut())
            .zip(g.iter_mut())
            .zip(m.iter_mut())
            .zip(v.iter_mut())
        {
            let (mut new_theta, mut new_first, mut new_second) = (*theta, *first, *second);
            self.apply_one(&mut new_theta, *gradient, &mut new_first, &mut new_second);
            *theta = select(keep, new_theta, *theta);
            *first = select(keep, new_first, *first);
            *second = select(keep, new_second, *second);
            *gradient = 0.0;
        }
    }

    #[inline(always)]
    fn apply_one(&self, theta: &mut f32, g: f32, m: &mut f32, v: &mut f32) {
        // Exponential moving averages of g and g².
        *m = self.beta1 * *m + (1.0 - self.beta1) * g;
        *v = self.beta2 * *v + (1.0 - self.beta2) * g * g;
        *theta -= self.step_size * *m / (v.sqrt() * self.inverse_sqrt_correction2 + self.epsilon);
    }
}

crate::multiversion! {
    /// [`StepFactors::apply_masked_body`] at the active instruction set level.
    fn apply_masked(
        factors: &StepFactors,
        mask: &[u32],
        p: &mut [f32],
        g: &mut [f32],
        m: &mut [f32],
        v: &mut [f32],
    ) => StepFactors::apply_masked_body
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

    #[test]
    fn flagged_steps_give_the_same_bits_at_every_instruction_set_level() {
        use crate::support::isa::{available_levels, with_isa, Isa};
        let run = |width: usize| {
            let entries = 300;
            let n = entries * width;
            let mut adam = Adam::new(AdamConfig::default(), n);
            let mut parameters: Vec<f32> = (0..n).map(|i| (i as f32 * 0.61).sin()).collect();
            let flags: Vec<bool> = (0..entries).map(|i| i % 3 != 1).collect();
            for step in 0..3 {
                let mut gradients: Vec<f32> = (0..n)
                    .map(|i| ((i + step) as f32 * 1.37).cos() * 0.1)
                    .collect();
                let factors = adam.begin_step(1e-2);
                let (m, v) = (&mut adam.first_moment, &mut adam.second_moment);
                factors.apply_flagged(&flags, width, &mut parameters, &mut gradients, m, v);
                assert!(gradients.iter().all(|&g| g == 0.0));
            }
            let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            [
                bits(&parameters),
                bits(&adam.first_moment),
                bits(&adam.second_moment),
            ]
        };
        for width in [1, 2, 3, 4] {
            let baseline = with_isa(Isa::Baseline, || run(width));
            for level in available_levels() {
                assert!(
                    with_isa(level, || run(width)) == baseline,
                    "{level:?}, width {width}"
                );
            }
        }
    }
}
