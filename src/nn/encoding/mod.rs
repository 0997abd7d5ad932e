//! Input encodings: how a raw ray `(p, ω)` becomes the network's input vector.
//!
//! Every caller (trainer, validation, inference) hands the network raw rows of
//! [`Ray::ROW`](crate::geometry::Ray::ROW) = 6 floats `p.x, p.y, p.z, ω.x, ω.y, ω.z` (the dataset layout) and
//! the model's [`EncodingSpec`] maps them to `input_size()` floats. The parts,
//! each in its own file with its backward pass:
//! - [`raw`]: the thesis's `(p, ω)` and `(p, θ, φ)`;
//! - [`chord`]: where the ray's line enters and leaves the bounding sphere;
//! - [`fourier`]: Fourier features (octaves) over a base encoding;
//! - [`lifted`]: a base lifted by its octaves, the parameter-free part;
//! - [`grid`]: a learned multi-resolution feature grid sampled along the chord.
//!
//! An [`EncodingSpec`] is the record (its JSON is what model files store);
//! [`EncodingSpec::parts`] turns it into parts that each implement
//! [`EncodingPart`] ([`part`]): a part owns its columns' computation and its
//! learned parameters — count, initialisation, forward, backward, optimiser step,
//! file tensors, inference form — so the training step, the optimiser and the
//! model file treat every part alike, and an [`Encoder`] places the parts side by
//! side: in the encoded row (columns, in the order `parts` lists them) and in the
//! encoding's block of parameters at the end of the network's flat buffer
//! ([`crate::nn::spec::ParameterLayout`]). A new encoding is a new file with its
//! part, a field of the record and its line in [`EncodingSpec::parts`] (and, to be
//! trained by default, a preset).

pub mod chord;
pub mod fourier;
pub mod grid;
pub mod lifted;
pub mod part;
pub mod raw;

pub use grid::{GridLevel, GridPart, GridSpec};
pub use lifted::LiftedBase;
pub use part::{Encoder, EncodingPart, InferenceEncoder};

use crate::geometry::Ray;
use serde::{Deserialize, Serialize};

/// A parameter-free ray parameterisation (the base of an [`EncodingSpec`]).
/// Closed set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// `(p, ω)` as they are: 6 floats (the thesis).
    Raw,
    /// `(p, θ, φ)`: 5 floats, `θ = acos ω.z ∈ [0, π]`, `φ = atan2(ω.y, ω.x) ∈ (−π, π]`
    /// (the thesis's spherical-direction variant, §4.2).
    Spherical,
    /// The line's two bounding-sphere points in canonical order, in unit-sphere
    /// coordinates: 6 floats ([`chord`]).
    Chord,
}

impl Encoding {
    /// Width of the encoded input.
    pub fn input_size(self) -> usize {
        match self {
            Encoding::Raw => Ray::ROW,
            Encoding::Spherical => raw::SPHERICAL_WIDTH,
            Encoding::Chord => chord::CHORD_WIDTH,
        }
    }

    /// Name stored in model files.
    pub fn name(self) -> &'static str {
        match self {
            Encoding::Raw => "raw",
            Encoding::Spherical => "spherical",
            Encoding::Chord => "chord",
        }
    }

    /// Parse a name written by [`Encoding::name`].
    pub fn from_name(name: &str) -> Option<Encoding> {
        match name {
            "raw" => Some(Encoding::Raw),
            "spherical" => Some(Encoding::Spherical),
            "chord" => Some(Encoding::Chord),
            _ => None,
        }
    }

    /// Encode `raw` (`n × 6`) into `out` (`n × input_size()`); `radius` is the
    /// bounding sphere's (used by the chord).
    pub fn encode(self, raw: &[f32], radius: f32, out: &mut [f32]) {
        debug_assert_eq!(raw.len() / Ray::ROW * self.input_size(), out.len());
        match self {
            Encoding::Raw => out.copy_from_slice(raw),
            Encoding::Spherical => raw::encode_spherical(raw, out),
            Encoding::Chord => chord::encode_chord(raw, radius, out),
        }
    }

    /// Add `∂L/∂raw` to `d_raw` (`n × 6`) from `∂L/∂encoded` in `d_out`.
    pub fn backward_input(self, raw: &[f32], radius: f32, d_out: &[f32], d_raw: &mut [f32]) {
        match self {
            Encoding::Raw => d_raw.iter_mut().zip(d_out).for_each(|(d, g)| *d += g),
            Encoding::Spherical => raw::backward_spherical(raw, d_out, d_raw),
            Encoding::Chord => chord::backward_chord(raw, radius, d_out, d_raw),
        }
    }
}

/// The whole input encoding of a model: what it is made of and its one number,
/// the bounding sphere's radius. A small typed record (after tiny-cuda-nn's
/// encoding configs); its JSON is what model files store.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncodingSpec {
    /// The parameter-free base.
    pub base: Encoding,
    /// Fourier octaves over the base (0: the base as it is).
    #[serde(default)]
    pub fourier_octaves: u32,
    /// Learned grid features along the chord, after the (lifted) base.
    #[serde(default)]
    pub grid: Option<GridSpec>,
    /// Radius of the bounding sphere (the scene's `r_min`) for the chord and grid.
    #[serde(default = "unit_radius")]
    pub sphere_radius: f32,
}

fn unit_radius() -> f32 {
    1.0
}

impl From<Encoding> for EncodingSpec {
    /// The base alone (what version-1 model files hold).
    fn from(base: Encoding) -> EncodingSpec {
        EncodingSpec {
            base,
            fourier_octaves: 0,
            grid: None,
            sphere_radius: 1.0,
        }
    }
}

impl EncodingSpec {
    /// The parts this record describes, in column order: the base lifted by its
    /// octaves, then the grid when there is one. The one place that maps the
    /// record's fields to parts.
    pub fn parts(&self) -> Vec<Box<dyn EncodingPart>> {
        let mut parts: Vec<Box<dyn EncodingPart>> = vec![Box::new(LiftedBase {
            base: self.base,
            octaves: self.fourier_octaves as usize,
            radius: self.sphere_radius,
        })];
        if let Some(grid) = self.grid {
            parts.push(Box::new(GridPart::new(grid, self.sphere_radius)));
        }
        parts
    }

    /// Width of the encoded input (the parts' widths added).
    pub fn input_size(&self) -> usize {
        self.parts().iter().map(|part| part.width()).sum()
    }

    /// Floats of trainable parameters (the parts' added; 0 without a grid).
    pub fn parameter_count(&self) -> usize {
        self.parts().iter().map(|part| part.parameter_count()).sum()
    }

    /// A short human-readable name, e.g. `chord+fourier6+grid8x2/2^16@4`.
    pub fn name(&self) -> String {
        let mut name = self.base.name().to_string();
        if self.fourier_octaves > 0 {
            name.push_str(&format!("+fourier{}", self.fourier_octaves));
        }
        if let Some(grid) = &self.grid {
            name.push_str(&format!(
                "+grid{}x{}/2^{}@{}",
                grid.levels, grid.features, grid.log2_table, grid.points
            ));
        }
        name
    }

    /// Check the parts are usable (an input error naming the field otherwise).
    pub fn validate(&self) -> crate::Result<()> {
        if !(self.sphere_radius.is_finite() && self.sphere_radius > 0.0) {
            return Err(crate::Error::input(format!(
                "encoding: `sphere_radius` must be a finite number > 0, got {}",
                self.sphere_radius
            )));
        }
        if self.fourier_octaves > 16 {
            return Err(crate::Error::input(format!(
                "encoding: `fourier_octaves` must be at most 16, got {}",
                self.fourier_octaves
            )));
        }
        self.grid.as_ref().map_or(Ok(()), |g| g.validate())
    }

    /// Encode `raw` (`n × 6`) into `out` (`n × input_size()`) with the encoding's
    /// `parameters` (empty without a grid), by every part's training forward pass
    /// (for tests and one-off calls; the network and the model keep an
    /// [`Encoder`]). `scratch` is the parts' scratch.
    pub fn encode(&self, raw: &[f32], parameters: &[f32], out: &mut [f32], scratch: &mut Vec<f32>) {
        Encoder::new(self).forward(raw, parameters, out, &mut Vec::new(), scratch);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for encoding in [Encoding::Raw, Encoding::Spherical, Encoding::Chord] {
            assert_eq!(Encoding::from_name(encoding.name()), Some(encoding));
        }
        assert_eq!(Encoding::from_name("hash-grid"), None);
    }

    #[test]
    fn widths_add_up() {
        let grid = GridSpec {
            levels: 4,
            features: 2,
            base_resolution: 4,
            growth: 1.5,
            log2_table: 12,
            points: 3,
        };
        let spec = EncodingSpec {
            base: Encoding::Chord,
            fourier_octaves: 3,
            grid: Some(grid),
            sphere_radius: 1.0,
        };
        assert_eq!(spec.input_size(), 6 * 7 + 3 * 4 * 2);
        let encoder = Encoder::new(&spec);
        let columns: Vec<_> = encoder.parts().iter().map(|p| p.columns.clone()).collect();
        assert_eq!(columns, vec![0..42, 42..66]);
        assert_eq!(encoder.parameter_count(), grid.parameter_count());
        assert_eq!(spec.name(), "chord+fourier3+grid4x2/2^12@3");
        let json = serde_json::to_string(&spec).unwrap();
        assert_eq!(serde_json::from_str::<EncodingSpec>(&json).unwrap(), spec);
        assert_eq!(EncodingSpec::from(Encoding::Raw).input_size(), 6);
    }
}
