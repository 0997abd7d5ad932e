//! Input encodings: how a raw ray `(p, ω)` becomes the network's input vector.
//!
//! Every caller (trainer, validation, inference) hands the network raw rows of six
//! floats `p.x, p.y, p.z, ω.x, ω.y, ω.z` (the dataset layout) and the chosen
//! [`Encoding`] maps them to `input_size()` floats. A new ray parameterisation is a
//! new variant here plus its `encode` arm; the trainer and the model file only ever
//! see `input_size()` and the variant's name.

use crate::geometry::Ray;
use serde::{Deserialize, Serialize};

/// A ray parameterisation. Closed set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// `(p, ω)` as they are: 6 floats (the thesis).
    Raw,
    /// `(p, θ, φ)`: 5 floats, `θ = acos ω.z ∈ [0, π]`, `φ = atan2(ω.y, ω.x) ∈ (−π, π]`
    /// (the thesis's spherical-direction variant, §4.2).
    Spherical,
}

impl Encoding {
    /// Width of the encoded input.
    pub fn input_size(self) -> usize {
        match self {
            Encoding::Raw => 6,
            Encoding::Spherical => 5,
        }
    }

    /// Name stored in model files.
    pub fn name(self) -> &'static str {
        match self {
            Encoding::Raw => "raw",
            Encoding::Spherical => "spherical",
        }
    }

    /// Parse a name written by [`Encoding::name`].
    pub fn from_name(name: &str) -> Option<Encoding> {
        match name {
            "raw" => Some(Encoding::Raw),
            "spherical" => Some(Encoding::Spherical),
            _ => None,
        }
    }

    /// Encode `raw` (`n × 6`) into `out` (`n × input_size()`).
    pub fn encode(self, raw: &[f32], out: &mut [f32]) {
        let width = self.input_size();
        debug_assert_eq!(raw.len() / Ray::ROW * width, out.len());
        match self {
            Encoding::Raw => out.copy_from_slice(raw),
            Encoding::Spherical => {
                for (row, encoded) in raw.chunks_exact(Ray::ROW).zip(out.chunks_exact_mut(width)) {
                    encoded[..3].copy_from_slice(&row[..3]);
                    // Clamp guards acos against |ω.z| a rounding error above 1.
                    encoded[3] = row[5].clamp(-1.0, 1.0).acos();
                    encoded[4] = row[4].atan2(row[3]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spherical_angles_invert_to_the_direction() {
        let directions = [
            [0.0f32, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
            [-0.6, 0.0, 0.8],
            [0.36, -0.48, 0.8],
        ];
        for direction in directions {
            let raw = [1.0, 2.0, 3.0, direction[0], direction[1], direction[2]];
            let mut encoded = [0.0f32; 5];
            Encoding::Spherical.encode(&raw, &mut encoded);
            assert_eq!(&encoded[..3], &[1.0, 2.0, 3.0]);
            let (theta, phi) = (encoded[3], encoded[4]);
            let back = [
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            ];
            for axis in 0..3 {
                assert!((back[axis] - direction[axis]).abs() < 1e-6, "{direction:?}");
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for encoding in [Encoding::Raw, Encoding::Spherical] {
            assert_eq!(Encoding::from_name(encoding.name()), Some(encoding));
        }
        assert_eq!(Encoding::from_name("hash-grid"), None);
    }
}
