//! `rayvis._rayvis`: thin PyO3 bindings over the rayvis library, wrapped by the
//! pure-Python package `rayvis` (`python/rayvis/__init__.py`), which converts and
//! checks array arguments and holds the docstrings users read.
//!
//! Contract: every function here calls the same library entry point as the
//! command line (`Scene::load`, `generate_rows` as `rayvis sample` uses it,
//! `Visibility::occluded`, `render`, `nn::model::Model`), so the same arguments give
//! the same bytes. Every error the library reports, and every bad argument, raises
//! [`RayvisError`] (a `ValueError`) carrying the message the command line prints
//! after `rayvis: error:`; nothing panics across the boundary. `RayvisError`
//! belongs to the module `rayvis` (it pickles, so it travels back from a worker
//! process as itself). Long calls release the GIL, run on rayon (all cores, or
//! `threads` of them) and look at Python's signals between chunks; a fork child
//! runs on a pool of its own ([`parallel`]).

#![warn(missing_docs)]

mod frame;
mod model;
mod parallel;
mod scene;

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

// Registered as `rayvis.RayvisError`, the name users import and pickle finds.
create_exception!(
    rayvis,
    RayvisError,
    PyValueError,
    "A rayvis error: bad input (a file, a field, an argument) or a failure while running; the message is the one the command line prints."
);

/// The library error as a Python exception.
pub(crate) fn raise(error: rayvis::Error) -> PyErr {
    RayvisError::new_err(error.to_string())
}

/// A Python exception with `message`.
pub(crate) fn bad_argument(message: impl Into<String>) -> PyErr {
    RayvisError::new_err(message.into())
}

/// Whether this build has Embree (the cargo feature `embree`).
#[pyfunction]
fn embree_available() -> bool {
    rayvis::accel::EMBREE_AVAILABLE
}

/// The native module.
#[pymodule]
fn _rayvis(m: &Bound<'_, PyModule>) -> PyResult<()> {
    parallel::record_loading_process();
    m.add("RayvisError", m.py().get_type::<RayvisError>())?;
    m.add("LABEL_CONVENTION", rayvis::dataset::job::LABEL_CONVENTION)?;
    m.add_function(wrap_pyfunction!(embree_available, m)?)?;
    m.add_function(wrap_pyfunction!(scene::load_scene, m)?)?;
    m.add_class::<scene::Scene>()?;
    m.add_class::<model::Model>()?;
    Ok(())
}
