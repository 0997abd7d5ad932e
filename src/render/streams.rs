//! The random streams of a tile's pixels, drawn side by side.
//!
//! Contract: lane `j` of [`PixelStreams::new`]`(seed, pixels)` is exactly the
//! stream `rng::stream(seed, Domain::Render, pixels[j])` (`rand_pcg`'s PCG32, the
//! renderer's per-pixel stream), and the `k`-th call of [`PixelStreams::draw`]
//! writes that stream's `k`-th [`uniform_f32`](crate::sampling::rng::uniform_f32)
//! to `out[j]`, for every pixel at once. A pixel's numbers therefore do not depend
//! on which other pixels share the tile, nor on the thread that renders it.
//!
//! Speed: one PCG32 step is a 64-bit multiply and add, then the XSH-RR output
//! (shifts, a xor and a variable rotate). The pixels' streams are independent, so
//! [`PixelStreams::draw`] is a fixed-length loop the compiler vectorises across
//! pixels (AVX-512DQ's `vpmullq` where the tile is compiled for it, see
//! [`super::tile`]); the integers are those of the scalar walk, bit for bit.

use crate::sampling::rng::{stream_parameters, Domain};

/// Most pixels one set of streams holds (one tile).
pub const MAX_PIXELS: usize = 64;

/// PCG32's LCG multiplier (`rand_pcg`'s `MULTIPLIER`).
const MULTIPLIER: u64 = 6_364_136_223_846_793_005;

/// The PCG32 streams of up to [`MAX_PIXELS`] pixels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PixelStreams {
    /// Each stream's LCG state (the state its next draw outputs).
    state: [u64; MAX_PIXELS],
    /// Each stream's odd increment.
    increment: [u64; MAX_PIXELS],
    /// Streams in use.
    len: usize,
}

impl PixelStreams {
    /// The render streams of `pixels` (row-major pixel indices, at most
    /// [`MAX_PIXELS`]) under `seed`.
    pub fn new(seed: u64, pixels: impl IntoIterator<Item = u64>) -> PixelStreams {
        let mut streams = PixelStreams {
            state: [0; MAX_PIXELS],
            increment: [1; MAX_PIXELS],
            len: 0,
        };
        for pixel in pixels {
            assert!(streams.len < MAX_PIXELS, "at most {MAX_PIXELS} pixels");
            let (key, stream) = stream_parameters(seed, Domain::Render, pixel);
            // `Lcg64Xsh32::new(key, stream)`: odd increment, then one step away
            // from `key + increment`.
            let increment = (stream << 1) | 1;
            streams.increment[streams.len] = increment;
            streams.state[streams.len] = key
                .wrapping_add(increment)
                .wrapping_mul(MULTIPLIER)
                .wrapping_add(increment);
            streams.len += 1;
        }
        streams
    }

    /// Number of streams.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there is no stream.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The next uniform in [0, 1) of every stream: `out[j]` for stream `j`
    /// (`out.len() == self.len()`).
    #[inline(always)]
    pub fn draw(&mut self, out: &mut [f32]) {
        assert_eq!(out.len(), self.len, "one value per stream");
        let states = &mut self.state[..out.len()];
        let increments = &self.increment[..out.len()];
        for ((value, state), &increment) in out.iter_mut().zip(states).zip(increments) {
            // Output of the current state (XSH-RR), then one LCG step.
            let current = *state;
            let rotate = (current >> 59) as u32;
            let xorshifted = (((current >> 18) ^ current) >> 27) as u32;
            let draw = xorshifted.rotate_right(rotate);
            *value = (draw >> 8) as f32 * (1.0 / (1u32 << 24) as f32);
            *state = current.wrapping_mul(MULTIPLIER).wrapping_add(increment);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{stream, uniform_f32};

    #[test]
    fn every_lane_is_the_render_stream_of_its_pixel() {
        for (seed, first) in [(0u64, 0u64), (17, 1234), (u64::MAX, 1 << 40)] {
            let pixels: Vec<u64> = (0..37).map(|j| first + 3 * j).collect();
            let mut streams = PixelStreams::new(seed, pixels.iter().copied());
            let mut reference: Vec<_> = pixels
                .iter()
                .map(|&p| stream(seed, Domain::Render, p))
                .collect();
            let mut out = vec![0.0f32; pixels.len()];
            for draw in 0..300 {
                streams.draw(&mut out);
                for (j, rng) in reference.iter_mut().enumerate() {
                    assert_eq!(
                        out[j],
                        uniform_f32(rng),
                        "seed {seed}, pixel {j}, draw {draw}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_full_tile_fits_and_no_more() {
        let streams = PixelStreams::new(1, 0..MAX_PIXELS as u64);
        assert_eq!(streams.len(), MAX_PIXELS);
        assert!(std::panic::catch_unwind(|| PixelStreams::new(1, 0..65)).is_err());
    }
}
