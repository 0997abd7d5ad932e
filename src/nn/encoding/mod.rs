//! Input encodings: how a raw ray `(p, ω)` becomes the network's input vector.
//!
//! Every caller (trainer, validation, inference) hands the network raw rows of
//! [`Ray::ROW`](crate::geometry::Ray::ROW) = 6 floats `p.x, p.y, p.z, ω.x, ω.y, ω.z` (the dataset layout) and
//! the model's [`EncodingSpec`] maps them to `input_size()` floats. The parts,
//! each in its own file with its backward pass:
//! - [`raw`]: the thesis's `(p, ω)` and `(p, θ, φ)`;
//! - [`chord`]: where the ray's line enters and leaves the bounding sphere;
//! - [`fourier`]: Fourier features (octaves) over a base encoding;
//! - [`grid`]: a learned multi-resolution feature grid sampled along the chord.
//!
//! An [`EncodingSpec`] composes them: a parameter-free base ([`Encoding`]),
//! optionally lifted by Fourier octaves, then optionally followed by grid
//! features. The encoded row is `[fourier(base(x)) | grid(chord(x))]`. Only the
//! grid has parameters (its table); they live at the end of the network's flat
//! parameter buffer ([`crate::nn::spec::ParameterLayout`]), so the optimiser and
//! the model file treat them as every other parameter.
//!
//! Backward: the parameter-free parts give their vector–Jacobian products with
//! respect to the raw row ([`EncodingSpec::backward_input`], so that they
//! compose); the grid gives its gradient with respect to the table
//! ([`grid::accumulate_level`]).

pub mod chord;
pub mod fourier;
pub mod grid;
pub mod raw;

pub use grid::{GridLevel, GridSpec};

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
    /// Width of the lifted base part.
    pub fn base_width(&self) -> usize {
        fourier::fourier_width(self.base.input_size(), self.fourier_octaves as usize)
    }

    /// Width of the encoded input.
    pub fn input_size(&self) -> usize {
        self.base_width() + self.grid.map_or(0, |g| g.width())
    }

    /// Floats of trainable parameters (the grid's table; 0 without a grid).
    pub fn parameter_count(&self) -> usize {
        self.grid.map_or(0, |g| g.parameter_count())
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

    /// Encode `raw` (`n × 6`) into `out` (`n × input_size()`); `table` is the
    /// grid's (empty without a grid). `scratch` holds the base before its octaves.
    pub fn encode(&self, raw: &[f32], table: &[f32], out: &mut [f32], scratch: &mut Vec<f32>) {
        self.encode_keeping_points(raw, table, out, scratch, &mut Vec::new());
    }

    /// [`EncodingSpec::encode`], leaving the grid's chord points (`n × P`,
    /// [`grid::chord_point_rows`]) in `points` for the backward pass.
    pub fn encode_keeping_points(
        &self,
        raw: &[f32],
        table: &[f32],
        out: &mut [f32],
        scratch: &mut Vec<f32>,
        points: &mut Vec<glam::Vec3>,
    ) {
        let rows = raw.len() / Ray::ROW;
        let width = self.input_size();
        debug_assert_eq!(out.len(), rows * width);
        let (base, lifted) = (self.base.input_size(), self.base_width());
        if self.fourier_octaves == 0 && self.grid.is_none() {
            // The base alone: straight into `out`.
            self.base.encode(raw, self.sphere_radius, out);
            return;
        }
        // The base (n × base), lifted by its octaves into the first columns.
        scratch.resize(rows * base, 0.0);
        self.base.encode(raw, self.sphere_radius, scratch);
        let octaves = self.fourier_octaves as usize;
        fourier::encode_fourier(scratch, base, octaves, out, width);
        // Grid features in the columns after.
        if let Some(grid) = &self.grid {
            let levels = grid.level_layout();
            grid::chord_point_rows(grid, raw, self.sphere_radius, points);
            grid::encode_grid(grid, &levels, points, table, out, width, lifted);
        }
    }

    /// Add `∂L/∂raw` to `d_raw` (`n × 6`) from `∂L/∂encoded` (`n × input_size()`)
    /// through the parameter-free part: the Fourier octaves, then the base. The
    /// grid's columns are left out (the grid's own gradient is with respect to its
    /// table; the points it samples come from the chord, with no gradient kept).
    pub fn backward_input(&self, raw: &[f32], d_encoded: &[f32], d_raw: &mut [f32]) {
        let rows = raw.len() / Ray::ROW;
        let (base, lifted, width) = (self.base.input_size(), self.base_width(), self.input_size());
        // ∂L/∂base (n × base) from the octave groups of each row.
        let mut base_values = vec![0.0f32; rows * base];
        self.base.encode(raw, self.sphere_radius, &mut base_values);
        let mut d_base = vec![0.0f32; rows * base];
        let octaves = self.fourier_octaves as usize;
        for ((values, d_row), d_values) in base_values
            .chunks_exact(base)
            .zip(d_encoded.chunks_exact(width))
            .zip(d_base.chunks_exact_mut(base))
        {
            fourier::backward_fourier(values, octaves, &d_row[..lifted], d_values);
        }
        self.base
            .backward_input(raw, self.sphere_radius, &d_base, d_raw);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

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
        assert_eq!(spec.base_width(), 6 * 7);
        assert_eq!(spec.input_size(), 42 + 3 * 4 * 2);
        assert_eq!(spec.name(), "chord+fourier3+grid4x2/2^12@3");
        let json = serde_json::to_string(&spec).unwrap();
        assert_eq!(serde_json::from_str::<EncodingSpec>(&json).unwrap(), spec);
        assert_eq!(EncodingSpec::from(Encoding::Raw).input_size(), 6);
    }

    #[test]
    fn composed_backward_matches_central_differences_of_the_inputs() {
        // Fourier over each base: the composition's input gradient, by differences.
        let mut rng = stream(8, Domain::Validation, 1);
        let mut raw = Vec::new();
        while raw.len() < 30 * 6 {
            let p = [0, 1, 2].map(|_| 8.0 * uniform_f32(&mut rng) - 4.0);
            let length = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            if length < 1.5 {
                continue;
            }
            // Toward a point near the centre, so that the chord is well inside.
            let to: Vec<f32> = (0..3).map(|a| 0.3 * uniform_f32(&mut rng) - p[a]).collect();
            let norm = (to[0] * to[0] + to[1] * to[1] + to[2] * to[2]).sqrt();
            raw.extend_from_slice(&[p[0], p[1], p[2], to[0] / norm, to[1] / norm, to[2] / norm]);
        }
        for base in [Encoding::Raw, Encoding::Spherical, Encoding::Chord] {
            let spec = EncodingSpec {
                base,
                fourier_octaves: 2,
                grid: None,
                sphere_radius: 1.0,
            };
            let width = spec.input_size();
            // Small weights on positions: raw p reaches 4, where octave 1 turns fast.
            let weights: Vec<f32> = (0..30 * width)
                .map(|i| ((i * 5 % 11) as f32 - 5.0) / 50.0)
                .collect();
            let loss = |x: &[f32]| -> f64 {
                let mut out = vec![0.0; 30 * width];
                spec.encode(x, &[], &mut out, &mut Vec::new());
                out.iter().zip(&weights).map(|(o, w)| (o * w) as f64).sum()
            };
            let mut analytic = vec![0.0f32; raw.len()];
            spec.backward_input(&raw, &weights, &mut analytic);
            let h = 5e-4f32;
            for index in 0..raw.len() {
                let (mut plus, mut minus) = (raw.clone(), raw.clone());
                plus[index] += h;
                minus[index] -= h;
                let numeric = (loss(&plus) - loss(&minus)) / (2.0 * h as f64);
                assert!(
                    (numeric - analytic[index] as f64).abs() < 2e-2 * (1.0 + numeric.abs()),
                    "{base:?}, input {index}: {numeric} vs {}",
                    analytic[index]
                );
            }
        }
    }
}
