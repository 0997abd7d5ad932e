//! Thread pools: every parallel stage runs inside a rayon pool of the size the
//! user asked for, built here, so that no stage spawns threads of its own.

use crate::{Error, Result};

/// A rayon pool of `threads` threads (0 = one per core), kept by callers that
/// install work into it many times.
pub fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::runtime(format!("could not start {threads} threads: {e}")))
}

/// Build the rayon pool for `threads` (0 = all cores) and run `work` in it.
pub fn with_threads<T: Send>(threads: usize, work: impl FnOnce() -> T + Send) -> Result<T> {
    Ok(pool(threads)?.install(work))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn work_runs_on_the_number_of_threads_asked_for() {
        for threads in [1, 2, 3] {
            let seen = with_threads(threads, rayon::current_num_threads).unwrap();
            assert_eq!(seen, threads);
        }
    }
}
