//! Thread pools: every parallel stage runs inside a rayon pool of the size the
//! user asked for, built here, so that no stage spawns threads of its own. A
//! count above [`MAX_THREADS`] is an input error naming the limit (65 535
//! threads took minutes to start before anything ran).

use crate::{Error, Result};

/// The most threads a pool is given.
pub const MAX_THREADS: usize = 1024;

/// A rayon pool of `threads` threads (0 = one per core, at most
/// [`MAX_THREADS`]), kept by callers that install work into it many times.
pub fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    if threads > MAX_THREADS {
        return Err(Error::input(format!(
            "--threads: at most {MAX_THREADS} (0 for one per core), got {threads}"
        )));
    }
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
    fn counts_above_the_limit_are_input_errors() {
        let error = pool(MAX_THREADS + 1).unwrap_err();
        assert!(matches!(error, Error::Input(_)) && error.to_string().contains("1024"));
    }

    #[test]
    fn work_runs_on_the_number_of_threads_asked_for() {
        for threads in [1, 2, 3] {
            let seen = with_threads(threads, rayon::current_num_threads).unwrap();
            assert_eq!(seen, threads);
        }
    }
}
