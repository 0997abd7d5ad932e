//! Where training rows come from: Algorithm-1 generation (fresh every epoch, or one
//! fixed set) or arrays read from `rayvis sample` files.
//!
//! Keys (so that a run is a function of its seed alone): epoch `e` (0-based) of the
//! dynamic mode trains on rows `e·N … (e+1)·N − 1` of the `Domain::Dataset` stream —
//! the same rows `rayvis sample --seed S` writes at those indices; the fixed set is
//! rows `0 … N − 1`; validation is rows `0 … M − 1` of `Domain::Validation`. Fixed
//! sets are shuffled every epoch by `rng::stream(seed, Shuffle, e)`.
//!
//! Generation runs on a producer thread (work spread over the rayon pool) that
//! sends chunks through a bounded channel of depth 2, so the next chunk is being
//! labelled while the network trains on the current one.

use crate::dataset::generate_rows;
use crate::geometry::Ray;
use crate::sampling::rng::{stream, Domain};
use crate::scene::SamplingParams;
use crate::visibility::Visibility;
use crate::{Error, Result};
use rand::RngCore;
use rayon::prelude::*;
use std::path::Path;
use std::sync::Arc;

/// Rows generated per parallel task (one `generate_rows` call).
const TASK_ROWS: usize = 4096;

/// Rows and labels in the dataset layout (`x`: `n × 6`, `y`: `n`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rows {
    /// `p, ω` per row.
    pub x: Vec<f32>,
    /// Labels, 1 = occluded.
    pub y: Vec<u8>,
}

impl Rows {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Fraction of rows labelled occluded.
    pub fn positive_fraction(&self) -> f64 {
        count_positive(&self.y) as f64 / self.len().max(1) as f64
    }
}

/// Rows labelled 1.
pub fn count_positive(y: &[u8]) -> usize {
    y.iter().filter(|&&v| v == 1).count()
}

/// An Algorithm-1 generator: sampling parameters, the labelling back end and a seed.
#[derive(Clone)]
pub struct Generator {
    /// Algorithm-1 parameters.
    pub sampling: SamplingParams,
    /// Ground truth (Embree in production).
    pub visibility: Arc<dyn Visibility>,
    /// User seed.
    pub seed: u64,
}

impl Generator {
    /// Rows `start … start + count − 1` of `domain`, in parallel on the current pool.
    pub fn rows(&self, domain: Domain, start: u64, count: usize) -> Rows {
        let mut rows = Rows {
            x: vec![0.0; count * Ray::ROW],
            y: vec![0; count],
        };
        rows.x
            .par_chunks_mut(TASK_ROWS * Ray::ROW)
            .zip(rows.y.par_chunks_mut(TASK_ROWS))
            .enumerate()
            .for_each(|(task, (x, y))| {
                let first = start + (task * TASK_ROWS) as u64;
                generate_rows(
                    &self.sampling,
                    self.visibility.as_ref(),
                    self.seed,
                    domain,
                    first,
                    x,
                    y,
                );
            });
        rows
    }
}

/// A random permutation of `0 … n − 1` (Fisher–Yates) from `stream(seed, Shuffle, epoch)`.
pub fn permutation(n: usize, seed: u64, epoch: u64) -> Vec<u32> {
    let mut rng = stream(seed, Domain::Shuffle, epoch);
    let mut order: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        // Unbiased bounded draw (Lemire's multiply-shift with rejection).
        let bound = (i + 1) as u64;
        let j = loop {
            let product = rng.next_u32() as u64 * bound;
            if (product as u32 as u64) >= (u32::MAX as u64 + 1) % bound {
                break (product >> 32) as usize;
            }
        };
        order.swap(i, j);
    }
    order
}

/// Read `x` (`N × 6` f32) and `y` (`N` u8) from a `rayvis sample` `.npz` file.
/// Wrong names, shapes or dtypes are input errors naming the file and the array.
pub fn read_npz(path: &Path) -> Result<Rows> {
    use ndarray::{Array1, Array2};
    use ndarray_npy::NpzReader;
    let file =
        std::fs::File::open(path).map_err(|e| Error::in_file(path, format!("cannot open: {e}")))?;
    let mut npz = NpzReader::new(file)
        .map_err(|e| Error::in_file(path, format!("not an .npz file ({e})")))?;
    let names = npz
        .names()
        .map_err(|e| Error::in_file(path, format!("cannot list arrays ({e})")))?;
    let find = |wanted: &str| {
        names
            .iter()
            .find(|n| n.as_str() == wanted || n.as_str() == format!("{wanted}.npy"))
            .cloned()
            .ok_or_else(|| {
                Error::in_file(
                    path,
                    format!("array `{wanted}` is missing (found {names:?})"),
                )
            })
    };
    let (x_name, y_name) = (find("x")?, find("y")?);
    let x: Array2<f32> = npz.by_name(&x_name).map_err(|e| {
        Error::in_file(
            path,
            format!("array `x` must be a 2-D f32 array of N × 6 ({e})"),
        )
    })?;
    let y: Array1<u8> = npz.by_name(&y_name).map_err(|e| {
        Error::in_file(
            path,
            format!("array `y` must be a 1-D u8 array of N labels ({e})"),
        )
    })?;
    if x.ncols() != 6 {
        return Err(Error::in_file(
            path,
            format!("array `x` has shape {:?}, expected N × 6", x.shape()),
        ));
    }
    if x.nrows() != y.len() {
        return Err(Error::in_file(
            path,
            format!(
                "array `x` has {} rows but array `y` has {} labels",
                x.nrows(),
                y.len()
            ),
        ));
    }
    if let Some(bad) = y.iter().position(|&v| v > 1) {
        return Err(Error::in_file(
            path,
            format!("array `y` row {bad} is {}, labels must be 0 or 1", y[bad]),
        ));
    }
    if let Some(bad) = x.iter().position(|v| !v.is_finite()) {
        return Err(Error::in_file(
            path,
            format!("array `x` row {} holds a non-finite value", bad / Ray::ROW),
        ));
    }
    Ok(Rows {
        x: x.iter().copied().collect(),
        y: y.to_vec(),
    })
}

/// Refuse a data set that would not fit in memory (`rows` rows of 25 bytes, with
/// half of the memory the system reports available as the limit).
pub fn check_fits_in_memory(rows: u64, what: &str) -> Result<()> {
    let needed = rows.saturating_mul(25);
    let available = available_memory_bytes().unwrap_or(u64::MAX);
    if needed > available / 2 {
        return Err(Error::input(format!(
            "{what}: {rows} samples need {:.1} GiB, more than half of the {:.1} GiB available",
            needed as f64 / (1u64 << 30) as f64,
            available as f64 / (1u64 << 30) as f64
        )));
    }
    Ok(())
}

fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutation_is_a_permutation_and_depends_on_the_epoch() {
        let a = permutation(1000, 3, 0);
        let b = permutation(1000, 3, 1);
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..1000).collect::<Vec<u32>>());
        assert_ne!(a, b);
        assert_eq!(a, permutation(1000, 3, 0));
    }

    #[test]
    fn absurd_sample_counts_are_refused() {
        assert!(matches!(
            check_fits_in_memory(u64::MAX / 2, "--val-samples"),
            Err(Error::Input(_))
        ));
        assert!(check_fits_in_memory(1000, "--val-samples").is_ok());
    }
}
