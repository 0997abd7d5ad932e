//! Random streams, warps, the thesis's Algorithm 1 and hard-ray oversampling.
//!
//! Every random number in rayvis comes from a stream keyed by
//! `(seed, domain, index)` ([`rng::stream`]): the same seed gives the same bytes
//! whatever the number of threads, because work items own their streams. The
//! streams live in [`crate::support::rng`] (below the scene layer, whose
//! procedural shapes draw from them too) and are re-exported here as `rng`.

pub mod algorithm1;
pub mod hard_rays;
pub mod lanes;
pub use crate::support::rng;
pub mod warps;
