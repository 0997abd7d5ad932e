//! The streaming, sharded dataset pipeline behind `rayvis sample`.
//!
//! Shards: `--shard I/K` (0 ≤ I < K) is rows `[⌊I·N/K⌋, ⌊(I+1)·N/K⌋)` of the
//! unsharded dataset of `N` rows (products in 128-bit integers, so no overflow):
//! the K slices are contiguous, disjoint, cover `0..N` and differ in length by at
//! most one row, and their `x`/`y` arrays concatenate to the unsharded arrays byte
//! for byte (rows are functions of their index, [`crate::dataset::generate`]).
//!
//! Pipeline: the calling thread generates chunks of [`CHUNK_ROWS`] rows in the
//! current rayon pool (each task also counts the class balance of its rows while
//! they are in its cache) while one writer thread appends the previous chunk to
//! the archive ([`NpzStream`] over a [`DirectSink`]: `O_DIRECT` where the file
//! system allows it, else the page cache with early writeback, [`Writeback`]);
//! three chunk buffers
//! circulate, so memory is bounded by `3 · CHUNK_ROWS · 25` bytes (≈ 20 MB) plus
//! two 1 MiB write buffers, whatever the row count. A chunk's `x` is page-aligned
//! in memory and lands at a page-aligned file offset (the archive puts the rows at
//! [`X_DATA_OFFSET`](crate::dataset::npz::X_DATA_OFFSET)), so the sink writes it
//! from where the generators left it, without copying. The file has no name until
//! it is complete ([`write_atomically`]: an `O_TMPFILE` inode linked into place,
//! mode 0666 less the umask; an output that appears meanwhile is not replaced).

use crate::dataset::direct::{DirectSink, ALIGN};
use crate::dataset::generate::generate_rows_then;
use crate::dataset::npz::NpzStream;
use crate::geometry::Ray;
use crate::sampling::rng::Domain;
use crate::scene::SamplingParams;
use crate::support::output::write_atomically;
use crate::visibility::Visibility;
use crate::{Error, Result};
use rayon::prelude::*;
use std::ops::Range;
use std::path::Path;
use std::time::Instant;

/// Rows per pipeline chunk (64 blocks).
pub const CHUNK_ROWS: usize = 1 << 18;

/// Which slice of the dataset a run writes: shard `index` of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Shard {
    /// Zero-based shard index, `< count`.
    pub index: u64,
    /// Number of shards, ≥ 1.
    pub count: u64,
}

impl Shard {
    /// The whole dataset.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Parse `I/K` with `0 ≤ I < K`; errors name the flag.
    pub fn parse(text: &str) -> Result<Shard> {
        let bad = |why: &str| Error::input(format!("--shard {text:?}: {why}"));
        let (index, count) = text
            .split_once('/')
            .ok_or_else(|| bad("expected I/K, e.g. 0/8"))?;
        let index: u64 = index
            .trim()
            .parse()
            .map_err(|_| bad("I is not a non-negative integer"))?;
        let count: u64 = count
            .trim()
            .parse()
            .map_err(|_| bad("K is not a non-negative integer"))?;
        if count == 0 {
            return Err(bad("K must be at least 1"));
        }
        if index >= count {
            return Err(bad(
                "I must be smaller than K (shards are numbered 0 … K−1)",
            ));
        }
        Ok(Shard { index, count })
    }

    /// Rows `[⌊I·N/K⌋, ⌊(I+1)·N/K⌋)` of a dataset of `total` rows.
    pub fn rows(&self, total: u64) -> Range<u64> {
        let bound = |i: u64| (i as u128 * total as u128 / self.count as u128) as u64;
        bound(self.index)..bound(self.index + 1)
    }
}

/// Occluded counts by radius band `[lo, hi)` (the last band includes `r_max`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RadiusBand {
    /// Inner radius.
    pub lo: f32,
    /// Outer radius.
    pub hi: f32,
    /// Rows whose `|p|` falls in the band.
    pub samples: u64,
    /// Of which occluded (`y = 1`).
    pub occluded: u64,
}

/// Class balance of written rows: overall and by radius band.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ClassBalance {
    /// Rows counted.
    pub samples: u64,
    /// Rows with `y = 1`.
    pub occluded: u64,
    /// Bands of unit width from `⌊r_min⌋` to `⌈r_max⌉` (1–2, 2–3, … 6–7 for the
    /// thesis), or 16 equal bands when that would be more than 64.
    pub bands: Vec<RadiusBand>,
}

impl ClassBalance {
    /// Empty counts with the bands for `params`.
    pub fn new(params: &SamplingParams) -> Self {
        let lo = params.r_min.floor();
        let hi = params.r_max.ceil().max(lo + 1.0);
        let unit_bands = (hi - lo) as usize;
        let (count, width) = if unit_bands <= 64 {
            (unit_bands, 1.0)
        } else {
            (16, (params.r_max - params.r_min) / 16.0)
        };
        let start = if unit_bands <= 64 { lo } else { params.r_min };
        let bands = (0..count)
            .map(|i| RadiusBand {
                lo: start + i as f32 * width,
                hi: start + (i + 1) as f32 * width,
                samples: 0,
                occluded: 0,
            })
            .collect();
        ClassBalance {
            samples: 0,
            occluded: 0,
            bands,
        }
    }

    /// Count rows (`x` is `6 · y.len()` floats).
    pub fn add(&mut self, x: &[f32], y: &[u8]) {
        /// Rows per group: the packed counters below cannot overflow in one.
        const GROUP: usize = 4096;
        /// Interleaved copies of the counters, so that consecutive rows of one
        /// band do not wait on each other's increment.
        const COPIES: usize = 4;
        let start = self.bands[0].lo;
        let width = self.bands[0].hi - start;
        let last = self.bands.len() - 1;
        for (rows, labels) in x.chunks(6 * GROUP).zip(y.chunks(GROUP)) {
            // Band of each row first (a loop the compiler can vectorise) ...
            let mut bands = [0u8; GROUP];
            let band_of = |squared: f32| {
                // ⌊(r − start) / width⌋ clamped to the bands (at most 64, `new`;
                // NaN radii land in band 0), clamped before the conversion so
                // that it can be the plain vector `f32 → i32` one.
                let band = ((squared.sqrt() - start) / width).max(0.0).min(last as f32);
                // SAFETY: `band` is finite and in [0, 63] (`max` maps NaN to 0).
                unsafe { band.to_int_unchecked::<i32>() as u8 }
            };
            // Sixteen rows at a time: gather |p|² into a small array, then one
            // fixed-length loop of square roots and divisions on vector lanes.
            let mut groups = rows.chunks_exact(6 * 16);
            for (band16, rows16) in bands.chunks_exact_mut(16).zip(&mut groups) {
                let mut squared = [0.0f32; 16];
                for (value, row) in squared.iter_mut().zip(rows16.chunks_exact(Ray::ROW)) {
                    *value = row[0] * row[0] + row[1] * row[1] + row[2] * row[2];
                }
                for (band, &value) in band16.iter_mut().zip(&squared) {
                    *band = band_of(value);
                }
            }
            let done = (rows.len() / Ray::ROW) / 16 * 16;
            for (band, row) in bands[done..]
                .iter_mut()
                .zip(groups.remainder().chunks_exact(Ray::ROW))
            {
                *band = band_of(row[0] * row[0] + row[1] * row[1] + row[2] * row[2]);
            }
            // ... then the counts: samples in the low 32 bits, occluded above.
            let mut counts = [[0u64; 64]; COPIES];
            for (i, (&band, &label)) in bands.iter().zip(labels).enumerate() {
                counts[i % COPIES][band as usize & 63] += 1 | (u64::from(label) << 32);
            }
            for (b, band) in self.bands.iter_mut().enumerate() {
                let packed: u64 = counts.iter().map(|copy| copy[b]).sum();
                band.samples += packed & 0xFFFF_FFFF;
                band.occluded += packed >> 32;
                self.occluded += packed >> 32;
            }
            self.samples += labels.len() as u64;
        }
    }

    /// Add the counts of `other` (made by `new` with the same parameters).
    pub fn merge(&mut self, other: &ClassBalance) {
        debug_assert_eq!(self.bands.len(), other.bands.len());
        for (band, theirs) in self.bands.iter_mut().zip(&other.bands) {
            band.samples += theirs.samples;
            band.occluded += theirs.occluded;
        }
        self.samples += other.samples;
        self.occluded += other.occluded;
    }

    /// Fraction of rows with `y = 1` (0 for no rows).
    pub fn occluded_fraction(&self) -> f64 {
        fraction(self.occluded, self.samples)
    }
}

fn fraction(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        part as f64 / whole as f64
    }
}

/// What a dataset run wrote.
#[derive(Clone, Debug)]
pub struct WriteReport {
    /// Rows written.
    pub rows: Range<u64>,
    /// Class balance of those rows.
    pub balance: ClassBalance,
    /// Wall time of generation and writing (seconds).
    pub seconds: f64,
}

/// One chunk buffer circulating between the generator and the writer.
struct Chunk {
    /// Room for [`CHUNK_ROWS`] rows of `x` starting at `x_offset`, the first
    /// float whose address is a multiple of [`ALIGN`] (so that whole blocks of
    /// rows can go to the file without a copy, [`DirectSink`]).
    x_storage: Vec<f32>,
    x_offset: usize,
    y: Vec<u8>,
    /// Class balance of these rows, counted by the generator tasks.
    balance: Option<ClassBalance>,
}

impl Chunk {
    fn new() -> Chunk {
        let x_storage = vec![0.0f32; Ray::ROW * CHUNK_ROWS + ALIGN / 4];
        let misalignment = x_storage.as_ptr() as usize % ALIGN;
        // A Vec<f32> is 4-byte aligned, so the gap is a whole number of floats.
        let x_offset = (ALIGN - misalignment) % ALIGN / 4;
        Chunk {
            x_storage,
            x_offset,
            y: Vec::with_capacity(CHUNK_ROWS),
            balance: None,
        }
    }

    /// The `x` of the chunk's `y.len()` rows.
    fn x(&self) -> &[f32] {
        &self.x_storage[self.x_offset..self.x_offset + Ray::ROW * self.y.len()]
    }
}

/// Generate rows `rows` of the dataset `(params, seed)` labelled by `visibility`
/// and write them to `path` as an `.npz` (atomically). `meta` is the metadata
/// object; the class balance and row range are added to it. `on_rows` is called
/// from the writer thread with each chunk's row count (progress).
pub fn write_dataset(
    path: &Path,
    params: &SamplingParams,
    visibility: &dyn Visibility,
    seed: u64,
    rows: Range<u64>,
    mut meta: serde_json::Map<String, serde_json::Value>,
    on_rows: &(dyn Fn(u64) + Sync),
) -> Result<WriteReport> {
    let started = Instant::now();
    let spill_dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let count = rows.end - rows.start;
    let mut balance_out = None;
    write_atomically(path, |file| {
        let writeback = Writeback::new(file);
        let npz = NpzStream::new(DirectSink::new(file, true), count, &spill_dir)?;
        // Three chunks circulate: one being generated, one queued, one being written.
        let (full_tx, full_rx) = std::sync::mpsc::sync_channel::<Chunk>(1);
        let (free_tx, free_rx) = std::sync::mpsc::channel::<Chunk>();
        for _ in 0..3 {
            let _ = free_tx.send(Chunk::new());
        }
        let (npz, balance) = std::thread::scope(|scope| {
            let writer = scope
                .spawn(move || write_chunks(npz, params, full_rx, free_tx, &writeback, on_rows));
            generate_chunks(params, visibility, seed, rows.clone(), free_rx, full_tx);
            writer
                .join()
                .map_err(|_| Error::runtime("the dataset writer thread panicked"))?
        })?;
        // Metadata last: the class balance is known only once every row is counted.
        meta.insert("rows".into(), serde_json::json!(count));
        meta.insert(
            "occluded_fraction".into(),
            serde_json::json!(balance.occluded_fraction()),
        );
        meta.insert("class_balance".into(), serde_json::json!(balance));
        let sink = npz.finish(&serde_json::Value::Object(meta))?;
        sink.finish()
            .map_err(|e| Error::runtime(format!("writing the dataset: {e}")))?;
        balance_out = Some(balance);
        Ok(())
    })?;
    Ok(WriteReport {
        rows,
        balance: balance_out.expect("set when the write succeeded"),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The generating side (the calling thread, generation itself on the rayon pool):
/// take a free chunk, fill it with rows `row..row + len` and their class-balance
/// counts, pass it to the writer; stop early when the writer has stopped (its
/// error is reported when it is joined).
fn generate_chunks(
    params: &SamplingParams,
    visibility: &dyn Visibility,
    seed: u64,
    rows: Range<u64>,
    free: std::sync::mpsc::Receiver<Chunk>,
    full: std::sync::mpsc::SyncSender<Chunk>,
) {
    let mut row = rows.start;
    while row < rows.end {
        let Ok(mut chunk) = free.recv() else { break };
        let len = (CHUNK_ROWS as u64).min(rows.end - row) as usize;
        chunk.y.resize(len, 0);
        let x_start = chunk.x_offset;
        // Each generator task counts its own rows while they are still in cache.
        let parts = generate_rows_then(
            params,
            visibility,
            seed,
            Domain::Dataset,
            row,
            &mut chunk.x_storage[x_start..x_start + Ray::ROW * len],
            &mut chunk.y,
            |x, y| {
                let mut counts = ClassBalance::new(params);
                counts.add(x, y);
                counts
            },
        );
        // Merge the tasks' counts in task order (the same sum on any thread count).
        let mut counts = ClassBalance::new(params);
        parts.iter().for_each(|part| counts.merge(part));
        chunk.balance = Some(counts);
        if full.send(chunk).is_err() {
            break;
        }
        row += len as u64;
    }
}

/// The writing side (its own thread): append each full chunk's rows to the
/// archive in order, merge its counts, start writeback, report progress and hand
/// the chunk back; returns the archive (not yet finished) and the whole balance.
fn write_chunks<W: std::io::Write + std::io::Seek>(
    mut npz: NpzStream<W>,
    params: &SamplingParams,
    full: std::sync::mpsc::Receiver<Chunk>,
    free: std::sync::mpsc::Sender<Chunk>,
    writeback: &Writeback,
    on_rows: &(dyn Fn(u64) + Sync),
) -> Result<(NpzStream<W>, ClassBalance)> {
    let mut balance = ClassBalance::new(params);
    for mut chunk in full {
        if let Some(counts) = chunk.balance.take() {
            balance.merge(&counts);
        }
        npz.write_rows(chunk.x(), &chunk.y)?;
        writeback.start();
        on_rows(chunk.y.len() as u64);
        let _ = free.send(chunk);
    }
    Ok((npz, balance))
}

/// Starts the kernel writing the output's dirty pages while generation goes on,
/// so that the final `fsync` finds little left to write (without it, a file that
/// fits in the page cache is written to disk only at the end, with the generator
/// threads idle). Linux `sync_file_range(SYNC_FILE_RANGE_WRITE)`: asynchronous,
/// no durability promise (the `fsync` before the rename gives that); elsewhere,
/// and on any error, a no-op.
struct Writeback {
    #[cfg(target_os = "linux")]
    file: Option<std::fs::File>,
}

impl Writeback {
    fn new(file: &std::fs::File) -> Writeback {
        Writeback {
            #[cfg(target_os = "linux")]
            file: file.try_clone().ok(),
        }
    }

    fn start(&self) {
        #[cfg(target_os = "linux")]
        if let Some(file) = &self.file {
            use std::os::fd::AsRawFd;
            // SAFETY: a valid open descriptor; offset 0 and length 0 mean the
            // whole file; the call only schedules writeback.
            unsafe {
                libc::sync_file_range(file.as_raw_fd(), 0, 0, libc::SYNC_FILE_RANGE_WRITE);
            }
        }
    }
}

/// Rays per second of `visibility.occluded` over `rays`, in batches of 4096 on
/// the current rayon pool: the best of `passes` passes (the most favourable
/// figure for the tracer, so ratios against it are conservative).
pub fn measure_occlusion_rate(visibility: &dyn Visibility, rays: &[Ray], passes: usize) -> f64 {
    if rays.is_empty() {
        return 0.0;
    }
    let mut best = f64::INFINITY;
    for _ in 0..passes.max(1) {
        let started = Instant::now();
        let hits: usize = rays
            .par_chunks(4096)
            .map_init(
                || vec![false; 4096],
                |answers, batch| {
                    let answers = &mut answers[..batch.len()];
                    visibility.occluded(batch, answers);
                    answers.iter().filter(|&&hit| hit).count()
                },
            )
            .sum();
        std::hint::black_box(hits);
        best = best.min(started.elapsed().as_secs_f64());
    }
    rays.len() as f64 / best.max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{DirectionSampler, RadialLaw};

    #[test]
    fn shard_parsing_accepts_i_of_k_and_rejects_the_rest() {
        assert_eq!(Shard::parse("2/5").unwrap(), Shard { index: 2, count: 5 });
        assert_eq!(Shard::parse("0/1").unwrap(), Shard::WHOLE);
        for bad in ["3/2", "0/0", "2/2", "-1/3", "a/3", "1", "1/b", ""] {
            let error = Shard::parse(bad).unwrap_err();
            assert_eq!(error.exit_code(), 2, "{bad}");
            assert!(error.to_string().contains("--shard"), "{bad}");
        }
    }

    #[test]
    fn shards_tile_the_rows_exactly_with_floor_rounding() {
        for total in [0u64, 1, 7, 10, 1_000_003, u64::MAX] {
            for count in [1u64, 2, 3, 7, 1000] {
                let mut next = 0;
                for index in 0..count {
                    let rows = Shard { index, count }.rows(total);
                    assert_eq!(rows.start, next);
                    let len = rows.end - rows.start;
                    assert!(len == total / count || len == total / count + 1);
                    next = rows.end;
                }
                assert_eq!(next, total);
            }
        }
        // Hand-computed: N = 10, K = 3 → 0..3, 3..6, 6..10.
        assert_eq!(Shard { index: 2, count: 3 }.rows(10), 6..10);
    }

    #[test]
    fn class_balance_counts_match_a_row_by_row_count() {
        // Unit bands (6) and the 16-band fallback (R_max = 100); more rows than
        // one counting group, with labels and radii that vary.
        for r_max in [7.0f32, 100.0] {
            let params = SamplingParams {
                alpha: 0.15,
                r_min: 1.0,
                r_max,
                radial: RadialLaw::Uniform,
                sampler: DirectionSampler::Cone,
            };
            let rows = 10_007;
            let mut x = Vec::with_capacity(6 * rows);
            let mut y = Vec::with_capacity(rows);
            for i in 0..rows {
                let radius = 1.0 + (r_max - 1.0) * ((i as f32 * 0.754_877_7).fract());
                let angle = i as f32 * 0.1;
                x.extend([
                    radius * angle.cos(),
                    radius * angle.sin(),
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                ]);
                y.push(u8::from(i % 3 == 0 || radius < 2.0));
            }
            let mut balance = ClassBalance::new(&params);
            balance.add(&x, &y);
            let mut expected = ClassBalance::new(&params);
            for (row, &label) in x.chunks_exact(6).zip(&y) {
                let radius = (row[0] * row[0] + row[1] * row[1] + row[2] * row[2]).sqrt();
                let band = expected
                    .bands
                    .iter()
                    .position(|b| radius < b.hi)
                    .unwrap_or(expected.bands.len() - 1);
                expected.bands[band].samples += 1;
                expected.bands[band].occluded += u64::from(label);
                expected.samples += 1;
                expected.occluded += u64::from(label);
            }
            assert_eq!(balance, expected, "r_max {r_max}");
            assert!(balance.bands.iter().all(|b| b.samples > 0));
        }
    }

    #[test]
    fn class_balance_uses_unit_bands_for_the_thesis_shell() {
        let params = SamplingParams {
            alpha: 0.15,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        };
        let mut balance = ClassBalance::new(&params);
        assert_eq!(balance.bands.len(), 6);
        assert_eq!((balance.bands[0].lo, balance.bands[5].hi), (1.0, 7.0));
        let x = [
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, // r = 1 → band 0
            0.0, 2.5, 0.0, 0.0, 0.0, 1.0, // r = 2.5 → band 1
            0.0, 0.0, 7.0, 0.0, 0.0, 1.0, // r = 7 → last band
        ];
        balance.add(&x, &[1, 0, 1]);
        let counts: Vec<(u64, u64)> = balance
            .bands
            .iter()
            .map(|b| (b.samples, b.occluded))
            .collect();
        assert_eq!(counts, [(1, 1), (1, 0), (0, 0), (0, 0), (0, 0), (1, 1)]);
        assert!((balance.occluded_fraction() - 2.0 / 3.0).abs() < 1e-12);
    }
}
