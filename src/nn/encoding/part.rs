//! The interface every part of an input encoding implements (after
//! tiny-cuda-nn's `Encoding`), and the [`Encoder`] that places the parts of an
//! [`EncodingSpec`] side by side.
//!
//! Contract. A part computes `width()` columns of the encoded row from the raw
//! rows (`n × 6`, [`crate::geometry::Ray::ROW`]) and owns its learned parameters,
//! if any: their count, their initialisation, the training forward pass and its
//! backward pass (`∂L/∂parameters`, *added* into a gradient that is zero on
//! entry), the optimiser's step over them (which leaves their gradient zero again,
//! e.g. lazy Adam over the entries a batch touched), their tensors in the model
//! file, and the form it answers inference queries with ([`InferencePart`], which
//! may differ from the training forward, e.g. reduced-precision tables; it must
//! give the trained model's answers). A parameter-free part implements `width`,
//! `forward` and `inference` and takes the defaults for the rest.
//!
//! Placement. The [`Encoder`] of a spec lays its parts out in the order
//! [`EncodingSpec::parts`] lists them: part `k` writes columns
//! `columns_k = Σ_{i<k} width_i … + width_k` of every encoded row, and its
//! parameters are `parameters_k` of the encoding's block at the end of the
//! network's flat buffer ([`crate::nn::spec::ParameterLayout::encoding`]). Nothing
//! else knows where a part's columns or parameters are: the training step, the
//! optimiser, the model file and the inference model ask the encoder.

use super::EncodingSpec;
use crate::nn::adam::{StepFactors, TouchedEntries};
use crate::sampling::rng::Pcg32;
use std::ops::Range;
use std::sync::Arc;

/// Where a part's columns sit in a block of encoded rows: the block is
/// `n × stride`, the part's columns are `first … first + width − 1` of each row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Columns {
    /// Floats per encoded row.
    pub stride: usize,
    /// The part's first column.
    pub first: usize,
}

/// One block of rows in a part's backward pass, in batch order.
#[derive(Clone, Copy, Debug)]
pub struct BlockGradient<'a> {
    /// The block's raw rows (`n × 6`).
    pub raw: &'a [f32],
    /// What the part's training forward pass kept for the block.
    pub saved: &'a [f32],
    /// `∂L/∂(encoded rows)` of the block (`n × stride`).
    pub d_encoded: &'a [f32],
}

/// A part's slices of the optimiser's four buffers (all of one length).
#[derive(Debug)]
pub struct AdamSlices<'a> {
    /// Its parameters.
    pub parameters: &'a mut [f32],
    /// Their gradients (to be left zero).
    pub gradients: &'a mut [f32],
    /// Adam's first moments.
    pub first_moment: &'a mut [f32],
    /// Adam's second moments.
    pub second_moment: &'a mut [f32],
}

/// One tensor of a part in the model file: its name, its floats within the
/// part's parameters, its shape.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartTensor {
    /// The tensor's name (e.g. `encoding.grid.levels.0`).
    pub name: String,
    /// Its floats, relative to the part's first parameter.
    pub range: Range<usize>,
    /// Its shape (row-major).
    pub shape: Vec<usize>,
}

/// A part of an input encoding (see the module docs for the contract).
pub trait EncodingPart: std::fmt::Debug + Send + Sync {
    /// Columns it writes.
    fn width(&self) -> usize;

    /// Learned floats it owns (0: parameter-free).
    fn parameter_count(&self) -> usize {
        0
    }

    /// Fresh values for its `parameter_count()` parameters, drawn from `rng`
    /// (a stream of its own, [`crate::nn::network`]).
    fn initialise(&self, _rng: &mut Pcg32, _parameters: &mut [f32]) {}

    /// Training forward pass of a block: write its columns of `out`
    /// (`n × columns.stride`) from `raw` (`n × 6`) and `parameters`, keeping in
    /// `saved` what the backward pass needs (overwritten); `scratch` is the
    /// calling thread's.
    fn forward(
        &self,
        raw: &[f32],
        parameters: &[f32],
        out: &mut [f32],
        columns: Columns,
        saved: &mut Vec<f32>,
        scratch: &mut Vec<f32>,
    );

    /// Add `∂L/∂parameters` of the whole batch to `gradient` from its `blocks`, in
    /// block order, and record in `touched` what the optimiser step needs (for a
    /// sparse table, which entries were read). Rows in batch order inside each sum,
    /// so the bits do not depend on `parallel` (whether it may use the current
    /// rayon pool).
    fn backward(
        &self,
        _blocks: &[BlockGradient<'_>],
        _columns: Columns,
        _gradient: &mut [f32],
        _touched: &mut TouchedEntries,
        _parallel: bool,
    ) {
    }

    /// One Adam step over its parameters with this step's `factors` (dense by
    /// default: every parameter), leaving their gradients zero.
    fn optimiser_step(
        &self,
        factors: &StepFactors,
        slices: AdamSlices<'_>,
        _touched: &TouchedEntries,
        _parallel: bool,
    ) {
        factors.apply(
            slices.parameters,
            slices.gradients,
            slices.first_moment,
            slices.second_moment,
        );
        slices.gradients.fill(0.0);
    }

    /// Its tensors in the model file (none for a parameter-free part).
    fn tensors(&self) -> Vec<PartTensor> {
        Vec::new()
    }

    /// Its inference form for the trained `parameters`.
    fn inference(&self, parameters: &[f32]) -> Box<dyn InferencePart>;
}

/// A part ready to answer inference queries. It is handed its trained
/// parameters on every call; a form that keeps its own converted copy of them
/// (reduced precision, another layout) may ignore them.
pub trait InferencePart: std::fmt::Debug + Send + Sync {
    /// Write its columns of `out` (`n × columns.stride`) from `raw` (`n × 6`)
    /// and its `parameters`; `scratch` is the calling thread's.
    fn encode(
        &self,
        raw: &[f32],
        parameters: &[f32],
        out: &mut [f32],
        columns: Columns,
        scratch: &mut Vec<f32>,
    );
}

/// One part of an [`Encoder`] and where it sits.
#[derive(Debug)]
pub struct PlacedPart {
    /// The part.
    pub part: Box<dyn EncodingPart>,
    /// Its columns in the encoded row.
    pub columns: Range<usize>,
    /// Its parameters within the encoding's block.
    pub parameters: Range<usize>,
}

impl PlacedPart {
    /// Its columns in an encoded row of `stride` floats.
    pub fn columns(&self, stride: usize) -> Columns {
        Columns {
            stride,
            first: self.columns.start,
        }
    }
}

/// The parts of an [`EncodingSpec`] placed side by side (module docs). Cheap to
/// clone; equal when built from equal specs.
#[derive(Clone, Debug)]
pub struct Encoder {
    spec: EncodingSpec,
    parts: Arc<[PlacedPart]>,
    width: usize,
    parameter_count: usize,
}

impl PartialEq for Encoder {
    fn eq(&self, other: &Encoder) -> bool {
        self.spec == other.spec
    }
}

impl Encoder {
    /// Place the parts of `spec`.
    pub fn new(spec: &EncodingSpec) -> Encoder {
        let (mut column, mut parameter) = (0, 0);
        let parts: Vec<PlacedPart> = spec
            .parts()
            .into_iter()
            .map(|part| {
                let (width, count) = (part.width(), part.parameter_count());
                let placed = PlacedPart {
                    part,
                    columns: column..column + width,
                    parameters: parameter..parameter + count,
                };
                column += width;
                parameter += count;
                placed
            })
            .collect();
        Encoder {
            spec: *spec,
            parts: parts.into(),
            width: column,
            parameter_count: parameter,
        }
    }

    /// The record it was built from.
    pub fn spec(&self) -> &EncodingSpec {
        &self.spec
    }

    /// The placed parts, in column order.
    pub fn parts(&self) -> &[PlacedPart] {
        &self.parts
    }

    /// Floats per encoded row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Learned floats of all parts (the encoding's parameter block).
    pub fn parameter_count(&self) -> usize {
        self.parameter_count
    }

    /// Training forward pass of every part: `raw` (`n × 6`) into `out`
    /// (`n × width()`), with the encoding's `parameters`; `saved` holds one buffer
    /// per part (resized here).
    pub fn forward(
        &self,
        raw: &[f32],
        parameters: &[f32],
        out: &mut [f32],
        saved: &mut Vec<Vec<f32>>,
        scratch: &mut Vec<f32>,
    ) {
        saved.resize_with(self.parts.len(), Vec::new);
        for (placed, saved) in self.parts.iter().zip(saved.iter_mut()) {
            let own = &parameters[placed.parameters.clone()];
            let columns = placed.columns(self.width);
            placed.part.forward(raw, own, out, columns, saved, scratch);
        }
    }

    /// The encoding ready for inference with the trained `parameters`.
    pub fn inference(&self, parameters: &[f32]) -> InferenceEncoder {
        let parts = self
            .parts
            .iter()
            .map(|placed| {
                let own = &parameters[placed.parameters.clone()];
                let columns = placed.columns(self.width);
                (
                    columns,
                    placed.parameters.clone(),
                    placed.part.inference(own),
                )
            })
            .collect::<Vec<_>>();
        InferenceEncoder {
            spec: self.spec,
            parameters: parameters.to_vec().into(),
            parts: parts.into(),
        }
    }
}

/// An encoding ready for inference: its parts' [`InferencePart`]s placed side by
/// side, with one copy of the trained parameters they are handed. Equal when built
/// from equal specs and parameters.
#[derive(Clone, Debug)]
pub struct InferenceEncoder {
    spec: EncodingSpec,
    parameters: Arc<[f32]>,
    parts: Arc<[PlacedInference]>,
}

/// One [`InferencePart`], its columns and its parameters within the encoding's block.
type PlacedInference = (Columns, Range<usize>, Box<dyn InferencePart>);

impl PartialEq for InferenceEncoder {
    fn eq(&self, other: &InferenceEncoder) -> bool {
        self.spec == other.spec && self.parameters == other.parameters
    }
}

impl InferenceEncoder {
    /// The record it was built from.
    pub fn spec(&self) -> &EncodingSpec {
        &self.spec
    }

    /// The trained parameters it was built from (the encoding's block).
    pub fn parameters(&self) -> &[f32] {
        &self.parameters
    }

    /// Encode `raw` (`n × 6`) into `out` (`n × width`).
    pub fn encode(&self, raw: &[f32], out: &mut [f32], scratch: &mut Vec<f32>) {
        for (columns, own, part) in self.parts.iter() {
            part.encode(raw, &self.parameters[own.clone()], out, *columns, scratch);
        }
    }
}
