//! Keyed random streams.
//!
//! [`stream`] derives an independent PCG32 generator (O'Neill 2014, via `rand_pcg`)
//! from a user seed, a [`Domain`] naming what is being sampled, and an index (a
//! pixel, a block of dataset samples, a training epoch). The key is mixed with
//! SplitMix64 so that nearby keys give unrelated streams. Nothing random in rayvis
//! depends on thread scheduling.

use rand::RngCore;
pub use rand_pcg::Pcg32;

/// What a stream samples; part of its key so that, say, pixel 7 of a render and
/// dataset block 7 never share numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Domain {
    /// Algorithm-1 dataset samples (`rayvis sample`, training data).
    Dataset = 1,
    /// Camera and light samples of a render, keyed by pixel.
    Render = 2,
    /// Network weight initialisation.
    WeightInit = 3,
    /// Mini-batch shuffling.
    Shuffle = 4,
    /// Validation-set samples.
    Validation = 5,
    /// Cross-check rays.
    Crosscheck = 6,
    /// Evaluation queries.
    Evaluation = 7,
    /// Hard (near-silhouette) training rays, keyed by row.
    HardRays = 8,
    /// The exact mode's calibration rays (never a training or evaluation ray).
    Calibration = 9,
    /// The rays that check a calibration's thresholds.
    CalibrationHeldOut = 10,
    /// The evaluation's random lights, keyed by light (read by
    /// `eval::random_lights` only: never by training, a preset or a threshold).
    RandomLights = 11,
    /// The procedural shape zoo's draws, keyed by the shape's kind (a shape is a
    /// function of its kind and seed only; no training, evaluation or preset
    /// stream shares this key). The value leaves room below it: keys need only
    /// differ.
    Zoo = 16,
}

impl Domain {
    /// Every domain, in the order of their keys.
    pub const ALL: [Domain; 12] = [
        Domain::Dataset,
        Domain::Render,
        Domain::WeightInit,
        Domain::Shuffle,
        Domain::Validation,
        Domain::Crosscheck,
        Domain::Evaluation,
        Domain::HardRays,
        Domain::Calibration,
        Domain::CalibrationHeldOut,
        Domain::RandomLights,
        Domain::Zoo,
    ];
}

/// SplitMix64's finaliser: a bijective mix of 64 bits.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The `(state, stream)` arguments of `Pcg32::new` for `(seed, domain, index)`.
pub fn stream_parameters(seed: u64, domain: Domain, index: u64) -> (u64, u64) {
    let key = mix64(seed ^ mix64(domain as u64 ^ mix64(index)));
    (key, mix64(key ^ 0xD1B5_4A32_D192_ED03))
}

/// The generator for `(seed, domain, index)`.
pub fn stream(seed: u64, domain: Domain, index: u64) -> Pcg32 {
    let (key, increment) = stream_parameters(seed, domain, index);
    Pcg32::new(key, increment)
}

/// A uniform f32 in [0, 1) from the top 24 bits of one draw (every value exact).
#[inline]
pub fn uniform_f32(rng: &mut impl RngCore) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = stream(42, Domain::Render, 7);
        let mut b = stream(42, Domain::Render, 7);
        let mut c = stream(42, Domain::Dataset, 7);
        let mut d = stream(43, Domain::Render, 7);
        let va: Vec<u32> = (0..8).map(|_| a.next_u32()).collect();
        let vb: Vec<u32> = (0..8).map(|_| b.next_u32()).collect();
        let vc: Vec<u32> = (0..8).map(|_| c.next_u32()).collect();
        let vd: Vec<u32> = (0..8).map(|_| d.next_u32()).collect();
        assert_eq!(va, vb);
        assert_ne!(va, vc);
        assert_ne!(va, vd);
    }

    #[test]
    fn the_random_light_stream_is_disjoint_from_every_other_domain() {
        // `ALL` lists every variant once: the match is exhaustive, so a new
        // domain that is not listed fails to compile here, and the keys (1…11
        // and the zoo's 16) are distinct.
        let keys: Vec<u64> = Domain::ALL
            .iter()
            .map(|&d| match d {
                Domain::Dataset
                | Domain::Render
                | Domain::WeightInit
                | Domain::Shuffle
                | Domain::Validation
                | Domain::Crosscheck
                | Domain::Evaluation
                | Domain::HardRays
                | Domain::Calibration
                | Domain::CalibrationHeldOut
                | Domain::RandomLights
                | Domain::Zoo => d as u64,
            })
            .collect();
        let mut expected: Vec<u64> = (1..=11).collect();
        expected.push(16);
        assert_eq!(keys, expected);
        // For several seeds and light indices, the random-light stream's
        // parameters and first draws differ from those of every other domain at
        // every index near it (a training stream keyed by a nearby row or epoch).
        for seed in [0, 1, 2, 42] {
            for index in 0..32u64 {
                let lights = stream_parameters(seed, Domain::RandomLights, index);
                let mut rng = stream(seed, Domain::RandomLights, index);
                let first: Vec<u32> = (0..4).map(|_| rng.next_u32()).collect();
                for &other in Domain::ALL.iter().filter(|&&d| d != Domain::RandomLights) {
                    for other_index in 0..32u64 {
                        assert_ne!(lights, stream_parameters(seed, other, other_index));
                        let mut o = stream(seed, other, other_index);
                        let theirs: Vec<u32> = (0..4).map(|_| o.next_u32()).collect();
                        assert_ne!(first, theirs, "{other:?} {other_index}");
                    }
                }
            }
        }
    }

    #[test]
    fn uniform_is_in_unit_interval_with_the_right_mean() {
        let mut rng = stream(1, Domain::Dataset, 0);
        let n = 100_000;
        let mut sum = 0.0f64;
        for _ in 0..n {
            let u = uniform_f32(&mut rng);
            assert!((0.0..1.0).contains(&u));
            sum += u as f64;
        }
        let mean = sum / n as f64;
        // Standard error of the mean is 1/sqrt(12 n) ≈ 9e-4; allow 5 sigma.
        assert!((mean - 0.5).abs() < 5.0 * (1.0 / (12.0 * n as f64)).sqrt());
    }
}
