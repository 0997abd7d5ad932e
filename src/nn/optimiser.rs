//! One optimiser step of a whole [`Network`]: dense Adam over the dense layers'
//! parameters, and each encoding part's own step over its parameters (lazy Adam
//! over the grid entries the step's batch touched).
//!
//! Contract of [`step`]: after [`Network::train_step`] filled `gradients` and
//! its workspace holds what each encoding part's backward pass recorded, the step
//! counts one Adam step at `learning_rate`, updates every dense-layer parameter,
//! and hands each encoding part with parameters its slices of the four buffers
//! ([`crate::nn::encoding::EncodingPart::optimiser_step`]), which leaves the
//! part's gradients zero, so the buffer is ready for the next training step. A
//! grid updates exactly the touched entries of each level (lazy Adam: untouched
//! entries keep their values and moments, and the step's cost follows the batch
//! rather than the table); its levels run in parallel on the current pool when
//! `parallel`.

use super::adam::Adam;
use super::encoding::part::AdamSlices;
use super::network::Network;
use super::train_step::Workspace;

/// One optimiser step (see the module docs).
pub fn step(
    adam: &mut Adam,
    network: &mut Network,
    gradients: &mut [f32],
    workspace: &Workspace,
    learning_rate: f32,
    parallel: bool,
) {
    let factors = adam.begin_step(learning_rate);
    let dense = network.layout.dense();
    // The dense layers: every parameter.
    factors.apply(
        &mut network.parameters[dense.clone()],
        &gradients[dense.clone()],
        &mut adam.first_moment[dense.clone()],
        &mut adam.second_moment[dense],
    );
    // Each encoding part with parameters: its own step over its slices.
    let start = network.layout.encoding.start;
    for (index, placed) in network.encoder.parts().iter().enumerate() {
        if placed.parameters.is_empty() {
            continue;
        }
        let range = start + placed.parameters.start..start + placed.parameters.end;
        let slices = AdamSlices {
            parameters: &mut network.parameters[range.clone()],
            gradients: &mut gradients[range.clone()],
            first_moment: &mut adam.first_moment[range.clone()],
            second_moment: &mut adam.second_moment[range],
        };
        placed
            .part
            .optimiser_step(&factors, slices, workspace.touched(index), parallel);
    }
}

/// Whether every value of `gradients` is finite (the grid's untouched entries
/// are zero, so the whole buffer is checked: sequentially, in vector lanes).
pub fn gradients_are_finite(gradients: &[f32]) -> bool {
    // A value is ±∞ or NaN when its exponent bits are all ones; an OR over the
    // chunk (integer, so it vectorises) says whether any is.
    const EXPONENT: u32 = 0x7f80_0000;
    gradients.chunks(1024).all(|chunk| {
        chunk.iter().fold(0u32, |any, g| {
            any | u32::from(g.to_bits() & EXPONENT == EXPONENT)
        }) == 0
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::adam::AdamConfig;
    use crate::nn::encoding::{Encoding, EncodingSpec, GridSpec};
    use crate::nn::spec::Architecture;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

    fn grid_network() -> Network {
        let encoding = EncodingSpec {
            grid: Some(GridSpec {
                levels: 3,
                features: 2,
                base_resolution: 2,
                growth: 2.0,
                log2_table: 6,
                points: 2,
            }),
            ..Encoding::Chord.into()
        };
        let architecture = Architecture {
            input: encoding.input_size(),
            hidden: vec![8],
            batch_norm: true,
        };
        Network::new(architecture, encoding, 3).unwrap()
    }

    fn batch(rows: usize, salt: u64) -> (Vec<f32>, Vec<u8>) {
        let mut rng = stream(salt, Domain::Validation, 2);
        let mut x = Vec::new();
        for _ in 0..rows {
            let p = [4.0f32, 3.0 * uniform_f32(&mut rng) - 1.5, 1.0];
            let t = [
                0.0f32,
                uniform_f32(&mut rng) - 0.5,
                0.4 * uniform_f32(&mut rng),
            ];
            let d: Vec<f32> = (0..3).map(|a| t[a] - p[a]).collect();
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            x.extend_from_slice(&[p[0], p[1], p[2], d[0] / n, d[1] / n, d[2] / n]);
        }
        let y = (0..rows).map(|i| (i % 3 == 0) as u8).collect();
        (x, y)
    }

    #[test]
    fn lazy_steps_update_exactly_the_touched_entries_and_clear_their_gradients() {
        let mut network = grid_network();
        let mut adam = Adam::new(AdamConfig::default(), network.layout.parameters);
        let mut workspace = Workspace::default();
        let mut gradients = vec![0.0f32; network.layout.parameters];
        let (x, y) = batch(16, 1);
        network.train_step(&mut workspace, &x, &y, &mut gradients, true, 1);
        let before = network.parameters.clone();
        let expected_gradients = gradients.clone();
        step(
            &mut adam,
            &mut network,
            &mut gradients,
            &workspace,
            1e-3,
            false,
        );
        // Which grid floats the batch touched, from the workspace's lists.
        let spec = network.encoding.grid.unwrap();
        let mut touched = vec![false; network.layout.parameters];
        for (level, entries) in spec
            .level_layout()
            .iter()
            .zip(workspace.touched(1).entries())
        {
            for &entry in entries {
                for f in 0..2 {
                    touched
                        [network.layout.encoding.start + level.offset + entry as usize * 2 + f] =
                        true;
                }
            }
        }
        assert!(touched.iter().any(|&t| t));
        // A dense first step on the same gradients, for comparison.
        let mut reference = before.clone();
        Adam::new(AdamConfig::default(), reference.len())
            .update(&mut reference, &expected_gradients);
        for index in network.layout.encoding.clone() {
            if touched[index] {
                assert_eq!(network.parameters[index], reference[index], "entry {index}");
            } else {
                assert_eq!(network.parameters[index], before[index], "entry {index}");
                assert_eq!(
                    (adam.first_moment[index], adam.second_moment[index]),
                    (0.0, 0.0)
                );
            }
        }
        // Dense layers: the dense step's values; the grid gradients are zero again.
        for index in network.layout.dense() {
            assert_eq!(network.parameters[index], reference[index]);
        }
        assert!(gradients[network.layout.encoding.clone()]
            .iter()
            .all(|&g| g == 0.0));
    }

    #[test]
    fn a_grid_network_steps_to_the_same_bits_on_one_and_two_threads() {
        let run = |threads: usize| {
            let mut network = grid_network();
            let mut adam = Adam::new(AdamConfig::default(), network.layout.parameters);
            let mut workspace = Workspace::default();
            let mut gradients = vec![0.0f32; network.layout.parameters];
            crate::support::threads::with_threads(threads, || {
                for salt in 0..5 {
                    // 700 rows: three row blocks, so blocks and levels run in parallel.
                    let (x, y) = batch(700, salt);
                    network.train_step(&mut workspace, &x, &y, &mut gradients, true, threads);
                    step(
                        &mut adam,
                        &mut network,
                        &mut gradients,
                        &workspace,
                        1e-2,
                        threads > 1,
                    );
                }
            })
            .unwrap();
            (
                network.parameters,
                network.statistics,
                adam.first_moment,
                adam.second_moment,
            )
        };
        assert_eq!(run(1), run(2));
    }
}
