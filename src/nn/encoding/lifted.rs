//! The parameter-free part of an encoding: a base parameterisation of the ray
//! ([`Encoding`]: raw, spherical, chord) lifted by Fourier octaves
//! ([`super::fourier`]; none: the base as it is), with its vector–Jacobian
//! product with respect to the raw row (so that parameter-free parts compose and
//! are checked against finite differences).

use super::fourier::{self, encode_fourier};
use super::part::{Columns, EncodingPart, InferencePart};
use super::Encoding;
use crate::geometry::Ray;

/// The base `base` of rows in a sphere of radius `radius`, lifted by `octaves`
/// Fourier octaves: `base.input_size() · (1 + 2·octaves)` columns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiftedBase {
    /// The base parameterisation.
    pub base: Encoding,
    /// Fourier octaves over each base value.
    pub octaves: usize,
    /// The bounding sphere's radius (the chord's).
    pub radius: f32,
}

impl LiftedBase {
    /// Encode `raw` (`n × 6`) into the columns `columns` of `out`; `scratch`
    /// holds the base values before their octaves. Either the base straight into
    /// `out` ([`LiftedBase::base_fills_the_row`]), or [`LiftedBase::encode_base`]
    /// then [`LiftedBase::lift`].
    pub fn encode_rows(
        &self,
        raw: &[f32],
        out: &mut [f32],
        columns: Columns,
        scratch: &mut Vec<f32>,
    ) {
        if self.base_fills_the_row(columns) {
            // The base alone, the whole row: straight into `out`.
            self.base.encode(raw, self.radius, out);
            return;
        }
        self.encode_base(raw, scratch);
        self.lift(scratch, out, columns);
    }

    /// Whether the part is the base alone over the whole row (no octaves, the
    /// only columns), which [`LiftedBase::encode_rows`] writes straight into its
    /// output.
    pub fn base_fills_the_row(&self, columns: Columns) -> bool {
        self.octaves == 0 && columns.first == 0 && columns.stride == self.base.input_size()
    }

    /// The base values of `raw`'s rows (`n × base width`) into `scratch` (resized).
    pub fn encode_base(&self, raw: &[f32], scratch: &mut Vec<f32>) {
        scratch.resize(raw.len() / Ray::ROW * self.base.input_size(), 0.0);
        self.base.encode(raw, self.radius, scratch);
    }

    /// The base values (of [`LiftedBase::encode_base`]) lifted by the octaves into
    /// the part's `columns` of `out` (with no octaves, the values as they are).
    pub fn lift(&self, base_values: &[f32], out: &mut [f32], columns: Columns) {
        encode_fourier(
            base_values,
            self.base.input_size(),
            self.octaves,
            &mut out[columns.first..],
            columns.stride,
        );
    }

    /// Add `∂L/∂raw` to `d_raw` (`n × 6`) from `∂L/∂encoded` (`n × stride`, this
    /// part's columns from `columns.first`): through the octaves, then the base.
    pub fn backward_input(
        &self,
        raw: &[f32],
        d_encoded: &[f32],
        columns: Columns,
        d_raw: &mut [f32],
    ) {
        let rows = raw.len() / Ray::ROW;
        let base = self.base.input_size();
        let width = self.width();
        // ∂L/∂base (n × base) from the octave groups of each row.
        let mut base_values = vec![0.0f32; rows * base];
        self.base.encode(raw, self.radius, &mut base_values);
        let mut d_base = vec![0.0f32; rows * base];
        for ((values, d_row), d_values) in base_values
            .chunks_exact(base)
            .zip(d_encoded.chunks_exact(columns.stride))
            .zip(d_base.chunks_exact_mut(base))
        {
            let own = &d_row[columns.first..columns.first + width];
            fourier::backward_fourier(values, self.octaves, own, d_values);
        }
        self.base.backward_input(raw, self.radius, &d_base, d_raw);
    }
}

impl EncodingPart for LiftedBase {
    fn width(&self) -> usize {
        fourier::fourier_width(self.base.input_size(), self.octaves)
    }

    fn forward(
        &self,
        raw: &[f32],
        _parameters: &[f32],
        out: &mut [f32],
        columns: Columns,
        _saved: &mut Vec<f32>,
        scratch: &mut Vec<f32>,
    ) {
        self.encode_rows(raw, out, columns, scratch);
    }

    fn inference(&self, _parameters: &[f32]) -> Box<dyn InferencePart> {
        Box::new(*self)
    }
}

impl InferencePart for LiftedBase {
    fn encode(
        &self,
        raw: &[f32],
        _parameters: &[f32],
        out: &mut [f32],
        columns: Columns,
        scratch: &mut Vec<f32>,
    ) {
        self.encode_rows(raw, out, columns, scratch);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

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
            let part = LiftedBase {
                base,
                octaves: 2,
                radius: 1.0,
            };
            let width = part.width();
            let columns = Columns {
                stride: width,
                first: 0,
            };
            // Small weights on positions: raw p reaches 4, where octave 1 turns fast.
            let weights: Vec<f32> = (0..30 * width)
                .map(|i| ((i * 5 % 11) as f32 - 5.0) / 50.0)
                .collect();
            let loss = |x: &[f32]| -> f64 {
                let mut out = vec![0.0; 30 * width];
                part.encode_rows(x, &mut out, columns, &mut Vec::new());
                out.iter().zip(&weights).map(|(o, w)| (o * w) as f64).sum()
            };
            let mut analytic = vec![0.0f32; raw.len()];
            part.backward_input(&raw, &weights, columns, &mut analytic);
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

    #[test]
    fn placed_after_other_columns_it_writes_only_its_own() {
        let raw: Vec<f32> = (0..5 * 6)
            .map(|i| ((i * 7 % 13) as f32 - 6.0) / 4.0)
            .collect();
        let part = LiftedBase {
            base: Encoding::Spherical,
            octaves: 3,
            radius: 1.0,
        };
        let width = part.width();
        let mut alone = vec![0.0f32; 5 * width];
        let whole = Columns {
            stride: width,
            first: 0,
        };
        part.encode_rows(&raw, &mut alone, whole, &mut Vec::new());
        // Between two spare columns on either side, marked with −9.
        let stride = width + 4;
        let mut placed = vec![-9.0f32; 5 * stride];
        let inner = Columns { stride, first: 2 };
        part.encode_rows(&raw, &mut placed, inner, &mut Vec::new());
        for (row, expected) in placed.chunks_exact(stride).zip(alone.chunks_exact(width)) {
            assert_eq!(&row[2..2 + width], expected);
            assert_eq!([row[0], row[1], row[width + 2], row[width + 3]], [-9.0; 4]);
        }
    }
}
