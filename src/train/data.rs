//! Where training rows come from: Algorithm-1 generation (fresh every epoch, or one
//! fixed set) or arrays read from `rayvis sample` files.
//!
//! Keys (so that a run is a function of its seed alone): epoch `e` (0-based) of the
//! dynamic mode trains on rows `e·N … (e+1)·N − 1` of the `Domain::Dataset` stream —
//! the same rows `rayvis sample --seed S` writes at those indices; the fixed set is
//! rows `0 … N − 1`; validation is rows `0 … M − 1` of `Domain::Validation`. Fixed
//! sets are shuffled every epoch by `rng::stream(seed, Shuffle, e)`.
//!
//! Hard rays ([`crate::sampling::hard_rays`]): with oversampling on, training row
//! `i` of the `Dataset` stream is replaced by a hard row when the law says so,
//! keyed by `i` too ([`Generator::training_rows`]); validation rows never are.
//!
//! Files: [`read_npz`] reads regular files only, each `.npy` header checked
//! against the bytes it holds (and for keys named twice) before anything is
//! allocated; [`check_dataset_scene`] compares the scene hash in a file's
//! `meta` with the run's scene.
//!
//! Generation runs on a producer thread (work spread over the rayon pool) that
//! sends chunks through a bounded channel of depth 2, so the next chunk is being
//! labelled while the network trains on the current one.

use crate::dataset::generate_rows;
use crate::geometry::Ray;
use crate::sampling::hard_rays::{hard_rows, in_band, HardRays};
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

impl Generator {
    /// Training rows `start … start + count − 1`: Algorithm 1's rows of the
    /// `Dataset` stream, with the hard rows of `hard_rays` (when given) in their
    /// places. In parallel on the current pool; the same bits on any thread count.
    pub fn training_rows(&self, start: u64, count: usize, hard_rays: Option<&HardRays>) -> Rows {
        let mut rows = self.rows(Domain::Dataset, start, count);
        let Some(settings) = hard_rays.filter(|h| h.fraction > 0.0) else {
            return rows;
        };
        let trace = |rays: &[Ray], out: &mut [bool]| self.visibility.occluded(rays, out);
        rows.x
            .par_chunks_mut(TASK_ROWS * 6)
            .zip(rows.y.par_chunks_mut(TASK_ROWS))
            .enumerate()
            .for_each(|(task, (x, y))| {
                // This task's hard rows, by global index, made together.
                let first = start + (task * TASK_ROWS) as u64;
                let local: Vec<usize> = (0..y.len())
                    .filter(|&i| settings.is_hard_row(first + i as u64))
                    .collect();
                let indices: Vec<u64> = local.iter().map(|&i| first + i as u64).collect();
                let (mut hard_x, mut hard_y) =
                    (vec![0.0f32; 6 * local.len()], vec![0u8; local.len()]);
                hard_rows(
                    &self.sampling,
                    settings,
                    self.seed,
                    &indices,
                    &trace,
                    &mut hard_x,
                    &mut hard_y,
                );
                for (k, &i) in local.iter().enumerate() {
                    x[6 * i..6 * i + 6].copy_from_slice(&hard_x[6 * k..6 * k + 6]);
                    y[i] = hard_y[k];
                }
            });
        rows
    }

    /// For each of `rows`: is it in the silhouette band of `angle` (traced by this
    /// generator's back end; [`in_band`])? In parallel, in row order.
    pub fn band_membership(&self, rows: &Rows, angle: f32) -> Vec<bool> {
        let trace = |rays: &[Ray], out: &mut [bool]| self.visibility.occluded(rays, out);
        rows.x
            .par_chunks(TASK_ROWS * 6)
            .zip(rows.y.par_chunks(TASK_ROWS))
            .flat_map_iter(|(x, y)| in_band(&trace, x, y, angle))
            .collect()
    }
}

/// Hard rows among training rows `start … start + count − 1` under `hard_rays`.
pub fn count_hard_rows(start: u64, count: u64, hard_rays: Option<&HardRays>) -> u64 {
    match hard_rays {
        // ⌊(i + 1)h⌋ − ⌊ih⌋ summed telescopes to ⌊(start + count)h⌋ − ⌊start·h⌋.
        Some(settings) if settings.fraction > 0.0 => {
            let h = settings.fraction as f64;
            ((start + count) as f64 * h).floor() as u64 - (start as f64 * h).floor() as u64
        }
        _ => 0,
    }
}

/// The most rows a fixed set may hold: its shuffle's indices are `u32`.
pub const MAX_FIXED_ROWS: u64 = 1 << 32;

/// An input error naming `what` when `rows` exceed [`MAX_FIXED_ROWS`].
pub fn check_permutable(rows: u64, what: &str) -> Result<()> {
    if rows > MAX_FIXED_ROWS {
        return Err(Error::input(format!(
            "{what}: a fixed training set holds at most 2^32 = {MAX_FIXED_ROWS} rows, got {rows}"
        )));
    }
    Ok(())
}

/// Row count and BLAKE3 hash of the bytes of `x` and `y`: what identifies a
/// `--data`/`--val` set in a run's fingerprint, whatever the file's name.
pub fn content_fingerprint(rows: &Rows) -> serde_json::Value {
    let mut hasher = blake3::Hasher::new();
    hasher.update(bytemuck::cast_slice(&rows.x));
    hasher.update(&rows.y);
    serde_json::json!({ "rows": rows.len(), "blake3": hasher.finalize().to_hex().as_str() })
}

/// A random permutation of `0 … n − 1` (Fisher–Yates) from `stream(seed,
/// Shuffle, epoch)`; `n ≤ 2³²` ([`check_permutable`]; larger `n` panics rather
/// than wrapping).
pub fn permutation(n: usize, seed: u64, epoch: u64) -> Vec<u32> {
    let mut rng = stream(seed, Domain::Shuffle, epoch);
    let end = u64::try_from(n).expect("usize fits in u64");
    assert!(
        end <= MAX_FIXED_ROWS,
        "a fixed set of {n} rows is checked before"
    );
    // `u32` indices: `0 ..= n − 1` (empty for n = 0) never wraps.
    let mut order: Vec<u32> = (0..end).map(|i| i as u32).collect();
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
    let (file, _) = crate::support::input::open_regular(path, u64::MAX, "a dataset")?;
    read_npz_from(path, file)
}

/// [`read_npz`] from any seekable reader (`path` names it in messages). Each
/// member is read (no further than the archive's length, whatever its header
/// claims) and its `.npy` shape checked against the bytes it holds before the
/// array is decoded, so a forged shape cannot ask for more memory than the file
/// would fill.
pub fn read_npz_from<R: std::io::Read + std::io::Seek>(path: &Path, mut reader: R) -> Result<Rows> {
    use ndarray::{Array1, Array2};
    use ndarray_npy::ReadNpyExt;
    let length = reader
        .seek(std::io::SeekFrom::End(0))
        .and_then(|end| reader.seek(std::io::SeekFrom::Start(0)).map(|_| end))
        .map_err(|e| Error::in_file(path, format!("cannot read: {e}")))?;
    let mut archive = zip::ZipArchive::new(reader)
        .map_err(|e| Error::in_file(path, format!("not an .npz file ({e})")))?;
    let names: Vec<String> = archive.file_names().map(str::to_string).collect();
    let mut member = |wanted: &str| -> Result<Vec<u8>> {
        let name = names
            .iter()
            .find(|n| n.as_str() == wanted || n.as_str() == format!("{wanted}.npy"))
            .ok_or_else(|| {
                Error::in_file(
                    path,
                    format!("array `{wanted}` is missing (found {names:?})"),
                )
            })?;
        let mut bytes = Vec::new();
        let bad = |e: &dyn std::fmt::Display| {
            Error::in_file(path, format!("array `{wanted}` cannot be read ({e})"))
        };
        let file = archive.by_name(name).map_err(|e| bad(&e))?;
        std::io::Read::read_to_end(&mut std::io::Read::take(file, length), &mut bytes)
            .map_err(|e| bad(&e))?;
        check_npy_shape(&bytes).map_err(|why| bad(&why))?;
        Ok(bytes)
    };
    let (x_bytes, y_bytes) = (member("x")?, member("y")?);
    let x = Array2::<f32>::read_npy(x_bytes.as_slice()).map_err(|e| {
        Error::in_file(
            path,
            format!("array `x` must be a 2-D f32 array of N × 6 ({e})"),
        )
    })?;
    drop(x_bytes);
    let y = Array1::<u8>::read_npy(y_bytes.as_slice()).map_err(|e| {
        Error::in_file(
            path,
            format!("array `y` must be a 1-D u8 array of N labels ({e})"),
        )
    })?;
    check_rows(path, &x, &y)?;
    Ok(Rows {
        x: x.iter().copied().collect(),
        y: y.to_vec(),
    })
}

/// `x` has 6 columns and as many rows as `y` has labels, labels are 0 or 1,
/// coordinates finite.
fn check_rows(path: &Path, x: &ndarray::Array2<f32>, y: &ndarray::Array1<u8>) -> Result<()> {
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
    Ok(())
}

/// Check that the shape in a `.npy` header asks for no more elements than the
/// bytes after the header (every element takes at least one byte), and that no
/// key is named twice. Errors say what is wrong with the header.
fn check_npy_shape(bytes: &[u8]) -> std::result::Result<(), String> {
    let (header, data_start) = npy_header(bytes)?;
    // Each key once: the decoder and this check must read the same shape (a
    // header naming `shape` twice passed here on the first and was decoded on
    // the last).
    for key in ["descr", "fortran_order", "shape"] {
        let count = header.matches(&format!("'{key}'")).count()
            + header.matches(&format!("\"{key}\"")).count();
        if count > 1 {
            return Err(format!("the .npy header names `{key}` twice"));
        }
    }
    // The tuple after the `shape` key: `(N, 6)`, `(N,)` or `()`.
    let after_key = header
        .split_once("'shape'")
        .or_else(|| header.split_once("\"shape\""))
        .map(|(_, rest)| rest.trim_start())
        .and_then(|rest| rest.strip_prefix(':'))
        .map(str::trim_start)
        .and_then(|rest| rest.strip_prefix('('))
        .and_then(|rest| rest.split_once(')'))
        .ok_or("the .npy header has no shape")?;
    let mut elements = 1u64;
    for dimension in after_key
        .0
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
    {
        let value: u64 = dimension
            .parse()
            .map_err(|_| format!("shape dimension {dimension:?} is not a count"))?;
        elements = elements
            .checked_mul(value)
            .ok_or("the shape's element count overflows")?;
    }
    let data = (bytes.len() - data_start.min(bytes.len())) as u64;
    if elements > data {
        return Err(format!(
            "the header's shape ({}) asks for {elements} elements but only {data} bytes follow",
            after_key.0
        ));
    }
    Ok(())
}

/// The header text of a `.npy` member and the offset its data starts at.
fn npy_header(bytes: &[u8]) -> std::result::Result<(&str, usize), String> {
    // Magic, version, then the header's length (2 bytes in v1, 4 in v2 and v3).
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy array".into());
    }
    let (length, start): (usize, usize) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => {
            let length = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (length as usize, 12)
        }
        version => return Err(format!(".npy version {version} is not supported")),
    };
    let header = bytes
        .get(start..start.saturating_add(length))
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or("the .npy header is cut short or not text")?;
    Ok((header, start + length))
}

/// The largest `meta` member read (its JSON is a few kilobytes).
const META_LIMIT: u64 = 1 << 20;

/// The `meta` object of a `rayvis sample` file (`json.loads` of its `meta.npy`
/// bytes); `None` for an archive without one (made by other tools). Errors
/// name the file: not an archive, a `meta` that is not a `.npy` of JSON.
pub fn read_npz_metadata(path: &Path) -> Result<Option<serde_json::Value>> {
    let (file, _) = crate::support::input::open_regular(path, u64::MAX, "a dataset")?;
    let mut archive = zip::ZipArchive::new(file)
        .map_err(|e| Error::in_file(path, format!("not an .npz file ({e})")))?;
    let Some(name) = archive
        .file_names()
        .find(|n| *n == "meta" || *n == "meta.npy")
        .map(str::to_string)
    else {
        return Ok(None);
    };
    let bad = |why: String| Error::in_file(path, format!("array `meta` cannot be read ({why})"));
    let member = archive.by_name(&name).map_err(|e| bad(e.to_string()))?;
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut std::io::Read::take(member, META_LIMIT), &mut bytes)
        .map_err(|e| bad(e.to_string()))?;
    check_npy_shape(&bytes).map_err(&bad)?;
    let (_, start) = npy_header(&bytes).map_err(&bad)?;
    serde_json::from_slice(&bytes[start.min(bytes.len())..])
        .map(Some)
        .map_err(|e| bad(format!("not JSON: {e}")))
}

/// Check that the dataset `path` was sampled for the scene whose content hash
/// is `scene_hash` (named `scene_name`), as its `meta` says: an input error
/// naming both scenes unless `force`, then a warning (returned) instead. A file
/// without `meta` cannot be checked and is accepted with a note.
pub fn check_dataset_scene(
    path: &Path,
    scene_name: &str,
    scene_hash: &str,
    force: bool,
) -> Result<Option<String>> {
    let Some(meta) = read_npz_metadata(path)? else {
        return Ok(Some(format!(
            "note: {}: no metadata, so the scene it was sampled for cannot be checked",
            path.display()
        )));
    };
    let hash = meta["scene_content_hash"].as_str().unwrap_or_default();
    if hash == scene_hash {
        return Ok(None);
    }
    let short = |hash: &str| hash.chars().take(12).collect::<String>();
    let message = format!(
        "the dataset was sampled for scene {:?} (hash {}) but this run trains on {scene_name:?} \
         (hash {})",
        meta["scene"].as_str().unwrap_or("?"),
        short(hash),
        short(scene_hash)
    );
    if force {
        Ok(Some(format!(
            "warning: {}: {message} (training on it anyway: --force)",
            path.display()
        )))
    } else {
        Err(Error::in_file(
            path,
            format!("{message}; pass --force to train on it anyway"),
        ))
    }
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
    fn fixed_sets_beyond_u32_indices_are_refused_not_wrapped() {
        assert!(check_permutable(MAX_FIXED_ROWS, "--data").is_ok());
        let error = check_permutable(MAX_FIXED_ROWS + 1, "--data").unwrap_err();
        assert!(matches!(error, Error::Input(_)));
        assert!(error.to_string().contains("--data"), "{error}");
        assert!(std::panic::catch_unwind(|| permutation(usize::MAX, 0, 0)).is_err());
    }

    #[test]
    fn content_fingerprints_follow_the_bytes() {
        let rows = Rows {
            x: vec![0.5; 12],
            y: vec![0, 1],
        };
        let mut changed = rows.clone();
        changed.x[7] = -0.5;
        assert_eq!(
            content_fingerprint(&rows),
            content_fingerprint(&rows.clone())
        );
        assert_ne!(content_fingerprint(&rows), content_fingerprint(&changed));
        assert_eq!(content_fingerprint(&rows)["rows"], 2);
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
