//! The five random lanes of Algorithm-1 sampling, drawn many rays at a time.
//!
//! Contract: lane `k` of `Lanes::new(seed, domain, index)` is exactly the PCG32
//! stream `rng::stream(seed, domain, 8 · index + k)` (`rand_pcg`'s `Lcg64Xsh32`,
//! O'Neill's XSH-RR output of a 64-bit LCG); uniform `k` of ray `i` is that
//! lane's `i`-th draw through [`uniform_f32`](crate::sampling::rng::uniform_f32)
//! (top 24 bits, exact in f32). The tests check this against `rand_pcg` itself.
//!
//! Speed: one LCG chain is latency-bound (a 64-bit multiply then an add per
//! draw), so [`Lanes::fill`] does not walk it draw by draw. It jumps the lane to
//! eight consecutive states `s + 0 … s + 7` with precomputed jump constants (Brown
//! 1994: `s_{n+j} = Mʲ s_n + (Mʲ⁻¹ + … + 1) c`) and then advances all eight by
//! eight at once, `s ← M⁸ s + (M⁷ + … + 1) c`: a fixed-length loop of independent
//! 64-bit multiplies that the compiler turns into vector code (AVX-512DQ's
//! `vpmullq` where the CPU has it, chosen at run time). The integers are the same
//! as the scalar walk's, so every bit is too.

use crate::sampling::rng::{stream_parameters, Domain};

/// Uniforms per ray (ξ_R, u₁, u₂, v₁, v₂).
pub const UNIFORMS_PER_RAY: usize = 5;

/// Draws per lane in one [`Lanes::fill`] (a multiple of [`WIDTH`]).
pub const FILL: usize = 128;

/// States advanced side by side in one lane.
const WIDTH: usize = 8;

/// PCG32's LCG multiplier (`rand_pcg`'s `MULTIPLIER`).
const MULTIPLIER: u64 = 6_364_136_223_846_793_005;

/// `JUMP[n] = (Mⁿ, Mⁿ⁻¹ + … + M + 1)` for `n = 0 … FILL`: `n` steps of the LCG
/// map `s` to `Mⁿ s + (Mⁿ⁻¹ + … + 1) · increment` (all wrapping mod 2⁶⁴).
const JUMP: [(u64, u64); FILL + 1] = {
    let mut table = [(1u64, 0u64); FILL + 1];
    let mut n = 1;
    while n <= FILL {
        let (mult, sum) = table[n - 1];
        table[n] = (
            mult.wrapping_mul(MULTIPLIER),
            sum.wrapping_mul(MULTIPLIER).wrapping_add(1),
        );
        n += 1;
    }
    table
};

/// PCG32's XSH-RR output of state `state`, as `rand_pcg` computes it.
#[inline(always)]
fn output(state: u64) -> u32 {
    let rotate = (state >> 59) as u32;
    let xorshifted = (((state >> 18) ^ state) >> 27) as u32;
    xorshifted.rotate_right(rotate)
}

/// The uniform in [0, 1) of one draw (top 24 bits; `rng::uniform_f32`).
#[inline(always)]
fn uniform_of(draw: u32) -> f32 {
    (draw >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Five independent PCG32 streams, one per uniform of a ray (module docs).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Lanes {
    /// Each lane's LCG state (the state its next draw outputs).
    state: [u64; UNIFORMS_PER_RAY],
    /// Each lane's odd increment.
    increment: [u64; UNIFORMS_PER_RAY],
}

impl Lanes {
    /// The lanes of `(seed, domain, index)`: lane `k` is
    /// `rng::stream(seed, domain, 8 · index + k)`.
    pub fn new(seed: u64, domain: Domain, index: u64) -> Lanes {
        let mut lanes = Lanes {
            state: [0; UNIFORMS_PER_RAY],
            increment: [0; UNIFORMS_PER_RAY],
        };
        for k in 0..UNIFORMS_PER_RAY {
            let (key, stream) =
                stream_parameters(seed, domain, index.wrapping_mul(8).wrapping_add(k as u64));
            // `Lcg64Xsh32::new(key, stream)`: odd increment, then one step away
            // from `key + increment`.
            let increment = (stream << 1) | 1;
            lanes.increment[k] = increment;
            lanes.state[k] = key
                .wrapping_add(increment)
                .wrapping_mul(MULTIPLIER)
                .wrapping_add(increment);
        }
        lanes
    }

    /// Skip `rays` rays (O(log n) jump-ahead on every lane, as `Pcg32::advance`).
    pub fn skip(&mut self, rays: u64) {
        for (state, &increment) in self.state.iter_mut().zip(&self.increment) {
            let (mut acc_mult, mut acc_plus) = (1u64, 0u64);
            let (mut cur_mult, mut cur_plus) = (MULTIPLIER, increment);
            let mut delta = rays;
            while delta > 0 {
                if delta & 1 == 1 {
                    acc_mult = acc_mult.wrapping_mul(cur_mult);
                    acc_plus = acc_plus.wrapping_mul(cur_mult).wrapping_add(cur_plus);
                }
                cur_plus = cur_mult.wrapping_add(1).wrapping_mul(cur_plus);
                cur_mult = cur_mult.wrapping_mul(cur_mult);
                delta /= 2;
            }
            *state = acc_mult.wrapping_mul(*state).wrapping_add(acc_plus);
        }
    }

    /// The next ray's five uniforms (one draw from each lane).
    #[inline]
    pub fn next_uniforms(&mut self) -> [f32; UNIFORMS_PER_RAY] {
        std::array::from_fn(|k| {
            let state = self.state[k];
            self.state[k] = state
                .wrapping_mul(MULTIPLIER)
                .wrapping_add(self.increment[k]);
            uniform_of(output(state))
        })
    }

    /// The next `count ≤ FILL` rays' uniforms: `out[k][i]` is uniform `k` of ray
    /// `i` (what `count` calls of [`Lanes::next_uniforms`] give, bit for bit).
    /// Entries `count ..` of each row are filled with the draws that would come
    /// next, and the lanes then stand after ray `count − 1`.
    #[inline(always)]
    pub fn fill(&mut self, count: usize, out: &mut [[f32; FILL]; UNIFORMS_PER_RAY]) {
        assert!(count <= FILL, "at most FILL rays per call");
        let (mult, sum) = JUMP[count];
        for ((state, &increment), row) in self.state.iter_mut().zip(&self.increment).zip(out) {
            fill_lane(*state, increment, row);
            *state = mult
                .wrapping_mul(*state)
                .wrapping_add(sum.wrapping_mul(increment));
        }
    }
}

/// `FILL` uniforms of the lane at `state`, eight states side by side.
#[inline(always)]
fn fill_lane(state: u64, increment: u64, out: &mut [f32; FILL]) {
    let mut states: [u64; WIDTH] = std::array::from_fn(|j| {
        let (mult, sum) = JUMP[j];
        mult.wrapping_mul(state)
            .wrapping_add(sum.wrapping_mul(increment))
    });
    let (mult, sum) = JUMP[WIDTH];
    let plus = sum.wrapping_mul(increment);
    for group in out.chunks_exact_mut(WIDTH) {
        for (value, state) in group.iter_mut().zip(states.iter_mut()) {
            *value = uniform_of(output(*state));
            *state = mult.wrapping_mul(*state).wrapping_add(plus);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{stream, uniform_f32};
    use rand::RngCore;

    #[test]
    fn every_lane_is_the_rand_pcg_stream_it_names() {
        for (seed, index) in [(0u64, 0u64), (7, 3), (u64::MAX, 1 << 40)] {
            let mut lanes = Lanes::new(seed, Domain::Dataset, index);
            let mut reference: Vec<_> = (0..UNIFORMS_PER_RAY as u64)
                .map(|k| stream(seed, Domain::Dataset, index * 8 + k))
                .collect();
            for _ in 0..300 {
                let expected: [f32; UNIFORMS_PER_RAY] =
                    std::array::from_fn(|k| uniform_f32(&mut reference[k]));
                assert_eq!(lanes.next_uniforms(), expected);
            }
            // And the raw 32-bit outputs, not only their top 24 bits.
            let mut raw = stream(seed, Domain::Dataset, index * 8);
            let probe = Lanes::new(seed, Domain::Dataset, index);
            let mut state = probe.state[0];
            for _ in 0..64 {
                assert_eq!(output(state), raw.next_u32());
                state = state
                    .wrapping_mul(MULTIPLIER)
                    .wrapping_add(probe.increment[0]);
            }
        }
    }

    #[test]
    fn fill_equals_draw_by_draw_for_every_count() {
        let mut filled = Lanes::new(5, Domain::Dataset, 2);
        let mut walked = filled.clone();
        let mut out = [[0.0f32; FILL]; UNIFORMS_PER_RAY];
        for count in [FILL, 1, 0, 7, 8, 9, FILL - 1, 64, FILL] {
            filled.fill(count, &mut out);
            let mut ahead = walked.clone();
            for i in 0..FILL {
                let u = ahead.next_uniforms();
                for (k, (row, expected)) in out.iter().zip(u).enumerate() {
                    assert_eq!(row[i], expected, "count {count}, ray {i}, lane {k}");
                }
                if i + 1 == count {
                    walked = ahead.clone();
                }
            }
            if count == FILL {
                walked = ahead;
            }
            assert_eq!(filled, walked, "lanes after a fill of {count}");
        }
    }

    #[test]
    fn skip_is_pcg_advance() {
        for rays in [0u64, 1, 2, 4095, 1 << 33] {
            let mut lanes = Lanes::new(3, Domain::Validation, 9);
            lanes.skip(rays);
            let mut reference: Vec<_> = (0..UNIFORMS_PER_RAY as u64)
                .map(|k| {
                    let mut rng = stream(3, Domain::Validation, 72 + k);
                    rng.advance(rays);
                    rng
                })
                .collect();
            let expected: [f32; UNIFORMS_PER_RAY] =
                std::array::from_fn(|k| uniform_f32(&mut reference[k]));
            assert_eq!(lanes.next_uniforms(), expected, "skip {rays}");
        }
    }
}
