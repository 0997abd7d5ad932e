//! rayvis: learning shadow-ray visibility in ray space.
//!
//! After J. Litalien, "Learning Visibility in Ray Space" (McGill, 2019). Intel
//! Embree 3 answers ground-truth occlusion; a pure-Rust BVH answers the same
//! queries; Algorithm 1 samples visibility datasets; a small MLP learns an object's
//! visibility; a direct-illumination renderer uses any of them for its shadows.
//!
//! Label convention, stated once for the whole crate: **`y = 1` means the ray hits
//! the object (occluded); `y = 0` means it escapes.**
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
