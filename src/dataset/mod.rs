//! Visibility datasets: Algorithm-1 rows generated deterministically by index
//! ([`generate`]), a streaming `.npz` writer ([`npz`]) over a page-cache-bypassing
//! file sink ([`direct`]) and the sharded, streaming pipeline behind `rayvis
//! sample` ([`write`]); Embree's occlusion paths timed on the dataset's rays
//! ([`label_paths`], with Embree).
//!
//! Label convention: **`y = 1` means the ray hits the object (occluded), `y = 0`
//! means it escapes.** It is recorded in every file's metadata.

pub mod direct;
pub mod generate;
pub mod npz;

pub use generate::{generate_rays, generate_rows, BLOCK_ROWS};
pub mod job;
#[cfg(feature = "embree")]
pub mod label_paths;
pub mod write;
