//! Visibility datasets: Algorithm-1 rows generated deterministically by index,
//! and (being written) the streaming `.npz` writer and shards.
//!
//! Label convention: `y = 1` means the ray hits the object (occluded), `y = 0`
//! means it escapes.

pub mod generate;

pub use generate::{generate_rows, BLOCK_ROWS};
