//! Fourier features (Tancik et al. 2020; NeRF's positional encoding) over the
//! values of a base encoding.
//!
//! Contract. Each value `x` of a `d`-wide base row becomes `1 + 2L` values
//! `x, sin(2⁰πx), cos(2⁰πx), …, sin(2^(L−1)πx), cos(2^(L−1)πx)` for `L` octaves,
//! kept together per value (the row is `d·(1 + 2L)` wide). A plain MLP fits the
//! low frequencies of its input first (spectral bias); a shadow boundary is a
//! step in ray space, so the octaves hand it the high frequencies directly. The
//! base values should lie in about [−1, 1] (the chord encoding's do): octave 0
//! then spans one period over the range.
//!
//! Numerics: octave 0 is `sin(πx) = sin(2π·u)` with `u = x/2` reduced to its
//! fraction in [0, 1) (exact: halving and taking the fraction round nothing),
//! evaluated by [`sin_cos_turns`] (absolute error below 3e-7, branch free, so
//! the loops vectorise). Each next octave doubles the angle:
//! `sin 2θ = 2 sin θ cos θ`, `cos 2θ = (cos θ − sin θ)(cos θ + sin θ)`, three
//! multiplications and two additions instead of a polynomial. Both keep
//! `sin² + cos²` within a factor `(1 + η)²` of one, so the error at most doubles
//! per octave: below `3·10⁻⁷·2ᵏ⁺¹` at octave `k` (2.4·10⁻⁶ at the presets' 4).

use crate::sampling::warps::sin_cos_turns;

/// Width of `octaves` octaves over a `base`-wide row.
pub fn fourier_width(base: usize, octaves: usize) -> usize {
    base * (1 + 2 * octaves)
}

/// `(sin πx, cos πx)`: octave 0.
#[inline(always)]
fn first_octave(x: f32) -> (f32, f32) {
    // u = x/2 turns; its fraction carries the same angle.
    let u = 0.5 * x;
    sin_cos_turns(u - floor(u))
}

/// `(sin 2θ, cos 2θ)` from `(sin θ, cos θ)`: the next octave.
#[inline(always)]
fn doubled((sin, cos): (f32, f32)) -> (f32, f32) {
    (2.0 * sin * cos, (cos - sin) * (cos + sin))
}

/// `⌊u⌋` for `|u| < 2³¹` by truncation and a correction below zero: the same
/// value as `f32::floor`, without the library call baseline x86-64 makes for it
/// (no SSE4.1 `roundss`), so that the octave loops vectorise.
#[inline(always)]
fn floor(u: f32) -> f32 {
    let truncated = u as i32 as f32;
    if truncated > u {
        truncated - 1.0
    } else {
        truncated
    }
}

/// Values per chunk of [`encode_fourier`]'s vectorised octave loop.
const CHUNK: usize = 64;

/// Encode `values` (`n × base`) into the first `base·(1 + 2L)` columns of each
/// row of `out` (`n × stride`).
///
/// Octave-major over chunks of [`CHUNK`] values: each octave's sines and cosines
/// of a chunk are one branch-free loop over contiguous values (vectorised,
/// AVX2 where the CPU has it; mul and add only, so the bits are the same), then
/// each value's group of `1 + 2L` columns is written in one contiguous run.
pub fn encode_fourier(values: &[f32], base: usize, octaves: usize, out: &mut [f32], stride: usize) {
    let group = 1 + 2 * octaves;
    let (mut sines, mut cosines) = (vec![0.0f32; octaves * CHUNK], vec![0.0f32; octaves * CHUNK]);
    let mut offsets = [0usize; CHUNK];
    // Value v sits in row v / base, column v mod base: counted, not divided.
    let (mut row, mut column) = (0usize, 0usize);
    for chunk in values.chunks(CHUNK) {
        for offset in offsets.iter_mut().take(chunk.len()) {
            *offset = row * stride + column * group;
            column += 1;
            if column == base {
                (row, column) = (row + 1, 0);
            }
        }
        all_octaves(chunk, octaves, &mut sines, &mut cosines);
        // Each value's group: x, then (sin, cos) per octave.
        for (j, (&value, &offset)) in chunk.iter().zip(&offsets).enumerate() {
            let encoded = &mut out[offset..offset + group];
            encoded[0] = value;
            for k in 0..octaves {
                encoded[1 + 2 * k] = sines[k * CHUNK + j];
                encoded[2 + 2 * k] = cosines[k * CHUNK + j];
            }
        }
    }
}

crate::multiversion! {
    /// `(sin 2ᵏπx, cos 2ᵏπx)` of every `x` of `values` (at most [`CHUNK`]) for
    /// `k < octaves` into `sines[k·CHUNK + j]`, `cosines[k·CHUNK + j]`.
    fn all_octaves(values: &[f32], octaves: usize, sines: &mut [f32], cosines: &mut [f32]) => all_octaves_body
}

#[inline(always)]
fn all_octaves_body(values: &[f32], octaves: usize, sines: &mut [f32], cosines: &mut [f32]) {
    let n = values.len();
    if octaves == 0 {
        return;
    }
    // Octave 0 by the polynomial.
    for ((&x, sin), cos) in values.iter().zip(&mut sines[..n]).zip(&mut cosines[..n]) {
        (*sin, *cos) = first_octave(x);
    }
    // Octave k from octave k − 1 by the double-angle formulas.
    for k in 1..octaves {
        let (done_sines, next_sines) = sines.split_at_mut(k * CHUNK);
        let (done_cosines, next_cosines) = cosines.split_at_mut(k * CHUNK);
        let previous = done_sines[(k - 1) * CHUNK..][..n]
            .iter()
            .zip(&done_cosines[(k - 1) * CHUNK..][..n]);
        for ((sin, cos), (&s, &c)) in next_sines[..n]
            .iter_mut()
            .zip(&mut next_cosines[..n])
            .zip(previous)
        {
            (*sin, *cos) = doubled((s, c));
        }
    }
}

/// Add `∂L/∂values` to `d_values` from `∂L/∂out` in `d_out`:
/// `∂L/∂x = g₀ + Σₖ 2ᵏπ (g_sin,k · cos 2ᵏπx − g_cos,k · sin 2ᵏπx)`.
pub fn backward_fourier(values: &[f32], octaves: usize, d_out: &[f32], d_values: &mut [f32]) {
    let group = 1 + 2 * octaves;
    for ((value, d), d_value) in values
        .iter()
        .zip(d_out.chunks_exact(group))
        .zip(d_values.iter_mut())
    {
        let mut total = d[0];
        // The forward pass's octaves, by the same recurrence.
        let mut octave = first_octave(*value);
        for k in 0..octaves {
            let (sin, cos) = octave;
            let frequency = std::f32::consts::PI * (1u32 << k) as f32;
            total += frequency * (d[1 + 2 * k] * cos - d[2 + 2 * k] * sin);
            octave = doubled(octave);
        }
        *d_value += total;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_matches_the_standard_library() {
        for u in [
            -32768.0f32,
            -2.5,
            -2.0,
            -1.0e-7,
            -0.0,
            0.0,
            1.0e-7,
            0.999_999_9,
            1.0,
            3.75,
            32767.5,
        ] {
            assert_eq!(floor(u), u.floor(), "{u}");
        }
    }

    #[test]
    fn octaves_match_the_standard_library() {
        let values = [-1.0f32, -0.731, -0.25, 0.0, 0.1234, 0.5, 0.999];
        let octaves = 8;
        // Seven values as one row, and as seven rows of one value each.
        let width = fourier_width(values.len(), octaves);
        let mut out = vec![0.0; width];
        encode_fourier(&values, values.len(), octaves, &mut out, width);
        let mut rows = vec![0.0; width];
        encode_fourier(&values, 1, octaves, &mut rows, 1 + 2 * octaves);
        assert_eq!(out, rows);
        for (value, encoded) in values.iter().zip(out.chunks_exact(1 + 2 * octaves)) {
            assert_eq!(encoded[0], *value);
            for k in 0..octaves {
                let angle = std::f64::consts::PI * (1u64 << k) as f64 * *value as f64;
                // The bound of the module docs: the error at most doubles per octave.
                let bound = 3e-7 * (1u64 << (k + 1)) as f64;
                assert!(
                    (encoded[1 + 2 * k] as f64 - angle.sin()).abs() < bound,
                    "{value} {k}"
                );
                assert!(
                    (encoded[2 + 2 * k] as f64 - angle.cos()).abs() < bound,
                    "{value} {k}"
                );
            }
        }
    }

    #[test]
    fn backward_matches_central_differences_of_the_inputs() {
        let octaves = 6;
        let values: Vec<f32> = (0..40).map(|i| (i as f32 * 0.377).sin() * 0.95).collect();
        let width = fourier_width(values.len(), octaves);
        let weights: Vec<f32> = (0..width)
            .map(|i| ((i * 7 % 13) as f32 - 6.0) / 6.0)
            .collect();
        let loss = |x: &[f32]| -> f64 {
            let mut out = vec![0.0; width];
            encode_fourier(x, x.len(), octaves, &mut out, width);
            out.iter().zip(&weights).map(|(o, w)| (o * w) as f64).sum()
        };
        let mut analytic = vec![0.0f32; values.len()];
        backward_fourier(&values, octaves, &weights, &mut analytic);
        // The top octave turns 2⁵π ≈ 100 radians per unit: h keeps h²·f‴ small.
        let h = 2e-4f32;
        for index in 0..values.len() {
            let (mut plus, mut minus) = (values.clone(), values.clone());
            plus[index] += h;
            minus[index] -= h;
            let numeric = (loss(&plus) - loss(&minus)) / (2.0 * h as f64);
            let error = (numeric - analytic[index] as f64).abs();
            assert!(
                error < 1e-2 * (1.0 + numeric.abs()),
                "value {index}: {numeric} vs {}",
                analytic[index]
            );
        }
    }

    #[test]
    fn every_instruction_set_level_gives_the_same_bits() {
        use crate::support::isa::{available_levels, with_isa, Isa};
        let (rows, base, octaves) = (150, 4, 5);
        let values: Vec<f32> = (0..rows * base).map(|i| (i as f32 * 0.173).sin()).collect();
        let stride = fourier_width(base, octaves) + 3;
        let run = || {
            let mut out = vec![0.0f32; rows * stride];
            encode_fourier(&values, base, octaves, &mut out, stride);
            out.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        let baseline = with_isa(Isa::Baseline, run);
        for level in available_levels() {
            assert!(with_isa(level, run) == baseline, "{level:?}");
        }
    }
}
