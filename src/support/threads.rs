//! Thread pools: every parallel stage runs inside a rayon pool of the size the
//! user asked for, built here, so that no stage spawns threads of its own.

use crate::{Error, Result};

/// Build the rayon pool for `threads` (0 = all cores) and run `work` in it.
pub fn with_threads<T: Send>(threads: usize, work: impl FnOnce() -> T + Send) -> Result<T> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::runtime(format!("could not start {threads} threads: {e}")))?;
    Ok(pool.install(work))
}
