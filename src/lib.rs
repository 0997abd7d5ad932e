//! rayvis: learning shadow-ray visibility in ray space.
//!
//! After J. Litalien, "Learning Visibility in Ray Space" (McGill, 2019). Intel
//! Embree 3 answers ground-truth occlusion; a pure-Rust BVH answers the same
//! queries; Algorithm 1 samples visibility datasets; a small MLP learns an object's
//! visibility; a direct-illumination renderer uses any of them for its shadows.
//!
//! Label convention, stated once for the whole crate: **`y = 1` means the ray hits
//! the object (occluded); `y = 0` means it escapes.**
//!
//! # Layers
//!
//! Modules are ordered bottom up; each imports only from the layers below it
//! (`tests/layering.rs` enforces this and forbids file cycles inside a module):
//!
//! | layer | modules | what they hold |
//! |---|---|---|
//! | 0 | [`error`] | the crate's error type |
//! | 1 | [`geometry`], [`metrics`], [`support`] | rays and frames; image and classification metrics; atomic output files, keyed random streams, the thread pool, the plot font |
//! | 2 | [`scene`] | the scene format, meshes, validation, normalisation |
//! | 3 | [`sampling`] | warps, Algorithm 1 (and the keyed streams, re-exported) |
//! | 4 | [`nn`] | the network, its training step, optimiser and model files |
//! | 5 | [`visibility`] | the batched `Visibility` trait; the neural and hybrid back ends |
//! | 6 | [`accel`] | Embree, the BVH, brute force, closest-hit queries |
//! | 7 | [`dataset`], [`render`] | Algorithm-1 datasets on disk; the renderer |
//! | 8 | [`crosscheck`] | Embree against the BVH, back-end throughput |
//! | 9 | [`train`] | the epoch loop, checkpoints, resume |
//! | 10 | [`eval`] | the thesis's evaluation and later metrics, the report, the demo |
//! | 11 | [`commands`] | one module per subcommand |
//! | 12 | [`cli`] | the command line |
#![warn(missing_docs)]

pub mod accel;
pub mod cli;
pub mod commands;
pub mod crosscheck;
pub mod dataset;
pub mod error;
pub mod eval;
pub mod geometry;
pub mod metrics;
pub mod nn;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod support;
pub mod train;
pub mod visibility;

pub use error::{Error, Result};
