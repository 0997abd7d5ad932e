//! `Model`: a trained classifier file (`rayvis train`'s `best.safetensors`).

use crate::parallel::{run_detached, run_in_chunks};
use crate::{bad_argument, raise};
use numpy::{PyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use rayon::prelude::*;
use std::path::PathBuf;

/// Rows per inference call (one matrix product per layer per call).
const BATCH: usize = 4096;
/// Floats per input row: `p`, then `ω`.
const ROW: usize = 6;

/// A loaded model.
#[pyclass(frozen, module = "rayvis._rayvis")]
pub struct Model {
    model: rayvis::nn::model::Model,
}

impl Model {
    /// Logits (or with `probabilities`, `σ(logit)`) of the `(n, 6)` rows `x`, in
    /// batches on the thread pool.
    fn evaluate(
        &self,
        py: Python<'_>,
        x: &PyReadonlyArray2<'_, f32>,
        probabilities: bool,
    ) -> PyResult<Vec<f32>> {
        let rows = x.shape()[0];
        if x.shape() != [rows, ROW] {
            return Err(bad_argument(format!(
                "x must have shape (n, 6) (p, then ω), got {:?}",
                x.shape()
            )));
        }
        let flat: Vec<f32> = x.as_array().iter().copied().collect();
        let mut logits = vec![0.0f32; rows];
        let model = &self.model;
        run_in_chunks(py, None, rows, BATCH, 0, |chunk| {
            logits[chunk.clone()]
                .par_chunks_mut(BATCH)
                .zip(flat[ROW * chunk.start..ROW * chunk.end].par_chunks(BATCH * ROW))
                .for_each(|(out, input)| {
                    if probabilities {
                        model.probabilities_batch(input, out)
                    } else {
                        model.logits_batch(input, out)
                    }
                });
            Ok(())
        })?;
        Ok(logits)
    }
}

#[pymethods]
impl Model {
    /// Load a model file.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Model> {
        if !path.is_file() {
            return Err(raise(rayvis::Error::in_file(&path, "no such model file")));
        }
        let model = run_detached(py, None, || rayvis::nn::model::Model::load(&path))?;
        Ok(Model { model })
    }

    /// Name of the scene the model was trained on.
    #[getter]
    fn scene(&self) -> String {
        self.model.metadata().scene_name.clone()
    }

    /// Logits `z` (occluded when `z ≥ 0`).
    fn logits<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let logits = self.evaluate(py, &x, false)?;
        Ok(PyArray1::from_vec(py, logits))
    }

    /// Probabilities `σ(z)` that each ray is occluded.
    fn probabilities<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let values = self.evaluate(py, &x, true)?;
        Ok(PyArray1::from_vec(py, values))
    }

    /// Labels: 1 (occluded) where `z ≥ 0`, else 0.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<u8>>> {
        let labels: Vec<u8> = self
            .evaluate(py, &x, false)?
            .iter()
            .map(|&z| (z >= 0.0) as u8)
            .collect();
        Ok(PyArray1::from_vec(py, labels))
    }
}
