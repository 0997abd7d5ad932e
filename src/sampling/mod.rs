//! Random streams, warps, the thesis's Algorithm 1 and hard-ray oversampling.
//!
//! Every random number in rayvis comes from a stream keyed by
//! `(seed, domain, index)` ([`rng::stream`]): the same seed gives the same bytes
//! whatever the number of threads, because work items own their streams.

pub mod algorithm1;
pub mod hard_rays;
pub mod lanes;
pub mod rng;
pub mod warps;
