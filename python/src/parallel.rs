//! Where the native module's work runs: which thread pool, in how large chunks,
//! and when Python's signals are looked at.
//!
//! Contract:
//! - Every call runs with the GIL released, in a pool of `threads` threads when
//!   the caller gives a count (0 = all cores), else in rayon's global pool.
//! - A fork child never uses rayon's global pool: its threads stayed in the parent
//!   (the child has only the thread that called `fork`), so work sent there would
//!   wait for ever. The module records the process id that loaded it; in any
//!   other process (a `fork` child, e.g. a DataLoader or `multiprocessing`
//!   worker with the default start method on Linux) calls without a count run in
//!   a pool of that process's own, built on its first call there. Everything
//!   else the module holds (scenes, back ends, models) is immutable data after
//!   it is built, so it stays usable in the child.
//! - Long calls run in chunks ([`run_in_chunks`]) sized to take about
//!   [`CHUNK_TIME`] each, with `Python::check_signals` between chunks: Ctrl-C
//!   (SIGINT) raises `KeyboardInterrupt` after at most one chunk, and a signal
//!   handler the user installed runs there too. Chunking never changes the
//!   results: every row, ray and network input is computed on its own.

use crate::raise;
use pyo3::prelude::*;
use std::ops::Range;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// What one chunk of [`run_in_chunks`] should take: the longest wait for Ctrl-C
/// once the chunk size has adapted, and long enough that the per-chunk cost
/// (releasing the GIL, waking the pool) is negligible.
const CHUNK_TIME: Duration = Duration::from_millis(100);
/// The smallest and largest chunk, in items.
const CHUNK_ITEMS: Range<usize> = 256..(1 << 24);

/// The process id that loaded the module (set by [`record_loading_process`]).
static LOADED_BY: OnceLock<u32> = OnceLock::new();

/// The pool of a process that is not [`LOADED_BY`], with that process's id.
static OWN_POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

/// Record the current process as the one that loaded the module (module init).
pub(crate) fn record_loading_process() {
    let _ = LOADED_BY.set(std::process::id());
}

/// True in a process other than the one that loaded the module (a fork child).
pub(crate) fn in_fork_child() -> bool {
    LOADED_BY
        .get()
        .is_some_and(|&pid| pid != std::process::id())
}

/// The pool one call runs in.
pub(crate) enum Workers {
    /// rayon's global pool (the loading process, no thread count given).
    Global,
    /// A pool built for this call, or this fork child's own pool.
    Pool(Arc<rayon::ThreadPool>),
}

impl Workers {
    /// The pool for a call with `threads` (`None`: the process's default pool).
    pub(crate) fn for_call(threads: Option<usize>) -> PyResult<Workers> {
        match threads {
            Some(count) => Ok(Workers::Pool(Arc::new(
                rayvis::support::threads::pool(count).map_err(raise)?,
            ))),
            None if in_fork_child() => own_pool().map(Workers::Pool),
            None => Ok(Workers::Global),
        }
    }

    /// Number of threads of the pool.
    pub(crate) fn count(&self) -> usize {
        match self {
            Workers::Global => rayon::current_num_threads(),
            Workers::Pool(pool) => pool.current_num_threads(),
        }
    }

    /// Run `work` in the pool (on the calling thread for the global pool, whose
    /// parallel loops then use the global threads).
    pub(crate) fn install<T: Send>(&self, work: impl FnOnce() -> T + Send) -> T {
        match self {
            Workers::Global => work(),
            Workers::Pool(pool) => pool.install(work),
        }
    }
}

/// This fork child's own pool (all cores), built on its first call.
fn own_pool() -> PyResult<Arc<rayon::ThreadPool>> {
    let pid = std::process::id();
    let mut own = OWN_POOL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some((owner, pool)) = own.as_ref() {
        if *owner == pid {
            return Ok(pool.clone());
        }
    }
    // A pool inherited from a parent that was itself a fork child has no threads
    // here either: forget it (without running its destructor, which would wait
    // for those threads) and build this process's own.
    if let Some(inherited) = own.take() {
        std::mem::forget(inherited);
    }
    let pool = Arc::new(rayvis::support::threads::pool(0).map_err(raise)?);
    *own = Some((pid, pool.clone()));
    Ok(pool)
}

/// Run `work` with the GIL released in the pool for `threads`.
pub(crate) fn run_detached<T: Send>(
    py: Python<'_>,
    threads: Option<usize>,
    work: impl FnOnce() -> rayvis::Result<T> + Send,
) -> PyResult<T> {
    let workers = Workers::for_call(threads)?;
    py.detach(|| workers.install(work)).map_err(raise)
}

/// Run `each` over consecutive ranges covering `0 .. total`, each with the GIL
/// released in the pool for `threads`, and check Python's signals after each
/// (a pending `KeyboardInterrupt` is raised there and the remaining ranges are
/// not run). The first range holds `granule` items per thread; each next one
/// doubles while a range takes under a quarter of [`CHUNK_TIME`] and halves while
/// it takes over it. Ranges of at least `granule` items end where `offset + end`
/// is a multiple of `granule` (the block boundaries of the item numbering that
/// starts at `offset`), except the last.
pub(crate) fn run_in_chunks(
    py: Python<'_>,
    threads: Option<usize>,
    total: usize,
    granule: usize,
    offset: u64,
    mut each: impl FnMut(Range<usize>) -> rayvis::Result<()> + Send,
) -> PyResult<()> {
    let workers = Workers::for_call(threads)?;
    let granule = granule.max(1);
    let mut length = granule.saturating_mul(workers.count().max(1));
    let mut begin = 0;
    while begin < total {
        let mut end = begin.saturating_add(length).min(total);
        if length >= granule && end < total {
            // Back to the last block boundary, which lies past `begin`.
            let misalignment = ((offset + end as u64) % granule as u64) as usize;
            if end - misalignment > begin {
                end -= misalignment;
            }
        }
        let started = Instant::now();
        py.detach(|| workers.install(|| each(begin..end)))
            .map_err(raise)?;
        py.check_signals()?;
        let took = started.elapsed();
        if took < CHUNK_TIME / 4 {
            length = length.saturating_mul(2).min(CHUNK_ITEMS.end);
        } else if took > CHUNK_TIME {
            length = (length / 2).max(CHUNK_ITEMS.start);
        }
        begin = end;
    }
    Ok(())
}
