//! A streaming NumPy `.npz` writer for visibility datasets, and a small reader.
//!
//! The file is a zip archive of stored (uncompressed) members, zip64 throughout so
//! that members over 4 GiB (x of 10⁹ rows is 24 GB) are valid; `numpy.load` opens it
//! directly. Members, in this order:
//!
//! - `x.npy`: `<f4`, shape `(rows, 6)`, C order: `p.x, p.y, p.z, ω.x, ω.y, ω.z`;
//! - `y.npy`: `|u1`, shape `(rows,)`: **`1` = the ray hits the object (occluded),
//!   `0` = it escapes**;
//! - `meta.npy`: `|u1`, shape `(bytes,)`: a UTF-8 JSON object (format version,
//!   scene hash, seed, sampler parameters, label convention, shard, class balance).
//!   In Python: `json.loads(np.load(path)["meta"].tobytes())`.
//!
//! Streaming: `x` is written to the archive as rows arrive (the CRC is patched in
//! when the member ends), `y` is spilled to an anonymous temporary file beside the
//! output and copied in after `x`, so memory does not grow with the row count.
//! [`NpzStream`] writes to any `Write + Seek`; atomicity (temporary name, rename
//! on success) is the caller's ([`crate::support::output::write_atomically`]).

use crate::geometry::Ray;
use crate::{Error, Result};
use std::io::{BufWriter, Read, Seek, Write};
use std::path::Path;
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipArchive, ZipWriter};

/// The `.npy` (format 1.0) header for a little-endian C-order array.
/// `descr` is a NumPy type string (`<f4`, `|u1`); `shape` the dimensions.
pub fn npy_header(descr: &str, shape: &[u64]) -> Vec<u8> {
    npy_header_of_length(descr, shape, 0)
}

/// [`npy_header`] padded with spaces to at least `length` bytes (rounded up to a
/// multiple of 64), so that the data that follows starts where the caller wants.
pub fn npy_header_of_length(descr: &str, shape: &[u64], length: usize) -> Vec<u8> {
    let shape_text = match shape {
        [n] => format!("({n},)"),
        dims => format!(
            "({})",
            dims.iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
    // magic (6) + version (2) + header length (2) + dict + padding + '\n', a multiple of 64.
    let unpadded = 10 + dict.len() + 1;
    let padding = unpadded.max(length).next_multiple_of(64) - unpadded;
    let header_len = (dict.len() + padding + 1) as u16;
    let mut bytes = Vec::with_capacity(unpadded + padding);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&header_len.to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    bytes.extend(std::iter::repeat_n(b' ', padding));
    bytes.push(b'\n');
    bytes
}

/// A zip error while writing; an I/O error keeps its OS code in the text (the
/// output's error then says when the disk or the size limit is full).
fn zip_error(error: zip::result::ZipError) -> Error {
    match error {
        zip::result::ZipError::Io(io) => Error::runtime(format!("writing the .npz archive: {io}")),
        other => Error::runtime(format!("writing the .npz archive: {other}")),
    }
}

fn member_options() -> SimpleFileOptions {
    SimpleFileOptions::default()
        .compression_method(CompressionMethod::Stored)
        .large_file(true)
        // A fixed timestamp: the same rows give the same archive bytes.
        .last_modified_time(DateTime::default())
        .unix_permissions(0o644)
}

/// Alignment of the `x` member's data in the file (the local header is padded
/// to it, and the `.npy` header fills one such block). NumPy reads headers of up
/// to 10 000 bytes by default.
pub const X_DATA_ALIGN: usize = 4096;

/// File offset of the first row of `x`.
pub const X_DATA_OFFSET: u64 = 2 * X_DATA_ALIGN as u64;

/// An `.npz` being written: rows of `x` stream into the archive, labels into a
/// spill file; [`NpzStream::finish`] appends `y` and the metadata.
pub struct NpzStream<W: Write + Seek> {
    zip: ZipWriter<BufWriter<W>>,
    spill: BufWriter<std::fs::File>,
    rows_expected: u64,
    rows_written: u64,
}

impl<W: Write + Seek> NpzStream<W> {
    /// Start an archive of exactly `rows` rows on `writer`; the label spill file is
    /// created (anonymous, deleted on drop) in `spill_dir`.
    pub fn new(writer: W, rows: u64, spill_dir: &Path) -> Result<Self> {
        let spill = tempfile::tempfile_in(spill_dir).map_err(|e| {
            Error::in_file(
                spill_dir,
                format!("cannot create a temporary label file: {e}"),
            )
        })?;
        let mut zip = ZipWriter::new(BufWriter::with_capacity(1 << 20, writer));
        // `x.npy` starts on a block boundary of the file and its header fills one
        // block, so the rows start at `X_DATA_OFFSET`: whole blocks of rows from
        // aligned memory can then reach the disk without a copy (`DirectSink`).
        zip.start_file(
            "x.npy",
            member_options().with_alignment(X_DATA_ALIGN as u16),
        )
        .map_err(zip_error)?;
        zip.write_all(&npy_header_of_length(
            "<f4",
            &[rows, Ray::ROW as u64],
            X_DATA_ALIGN,
        ))?;
        Ok(NpzStream {
            zip,
            spill: BufWriter::with_capacity(1 << 20, spill),
            rows_expected: rows,
            rows_written: 0,
        })
    }

    /// Append rows: `x.len() == 6 · y.len()`.
    pub fn write_rows(&mut self, x: &[f32], y: &[u8]) -> Result<()> {
        assert_eq!(x.len(), 6 * y.len(), "x must hold 6 floats per row");
        let new_total = self.rows_written + y.len() as u64;
        if new_total > self.rows_expected {
            return Err(Error::runtime(format!(
                "npz writer: {new_total} rows written, {} announced",
                self.rows_expected
            )));
        }
        // The archive is little-endian; so is every target rayvis supports.
        #[cfg(target_endian = "big")]
        compile_error!("the .npz writer assumes a little-endian target");
        self.zip.write_all(bytemuck::cast_slice(x))?;
        self.spill.write_all(y)?;
        self.rows_written = new_total;
        Ok(())
    }

    /// Append `y.npy` and `meta.npy` (the JSON `meta`), close the archive and
    /// return the writer (flushed).
    pub fn finish(mut self, meta: &serde_json::Value) -> Result<W> {
        if self.rows_written != self.rows_expected {
            return Err(Error::runtime(format!(
                "npz writer: {} rows written, {} announced",
                self.rows_written, self.rows_expected
            )));
        }
        let mut spill = self
            .spill
            .into_inner()
            .map_err(|e| Error::runtime(format!("flushing the label spill file: {e}")))?;
        spill.rewind()?;
        self.zip
            .start_file("y.npy", member_options())
            .map_err(zip_error)?;
        self.zip
            .write_all(&npy_header("|u1", &[self.rows_expected]))?;
        let copied = std::io::copy(&mut spill, &mut self.zip)?;
        if copied != self.rows_expected {
            return Err(Error::runtime(format!(
                "label spill file holds {copied} labels, expected {}",
                self.rows_expected
            )));
        }
        let meta_bytes = serde_json::to_vec(meta)
            .map_err(|e| Error::runtime(format!("encoding metadata: {e}")))?;
        self.zip
            .start_file("meta.npy", member_options())
            .map_err(zip_error)?;
        self.zip
            .write_all(&npy_header("|u1", &[meta_bytes.len() as u64]))?;
        self.zip.write_all(&meta_bytes)?;
        let buffered = self.zip.finish().map_err(zip_error)?;
        buffered
            .into_inner()
            .map_err(|e| Error::runtime(format!("flushing the archive: {e}")))
    }
}

/// A dataset read back from an `.npz` written by [`NpzStream`] (whole arrays in
/// memory: for tests and small files).
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    /// Row-major `rows × 6` inputs.
    pub x: Vec<f32>,
    /// Labels, `1` = occluded.
    pub y: Vec<u8>,
    /// The metadata object.
    pub meta: serde_json::Value,
}

/// Parse one `.npy` member: check its header's dtype and shape, return the data.
fn read_npy(bytes: &[u8], descr: &str, columns: Option<u64>, name: &str) -> Result<(u64, Vec<u8>)> {
    let bad = |what: &str| Error::input(format!("{name}: {what}"));
    if bytes.len() < 10 || &bytes[..8] != b"\x93NUMPY\x01\x00" {
        return Err(bad("not a version 1.0 .npy member"));
    }
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(
        bytes
            .get(10..10 + header_len)
            .ok_or_else(|| bad("truncated header"))?,
    )
    .map_err(|_| bad("header is not text"))?;
    if !header.contains(&format!("'descr': '{descr}'"))
        || !header.contains("'fortran_order': False")
    {
        return Err(bad(&format!(
            "expected dtype {descr} in C order, header {header:?}"
        )));
    }
    let shape_text = header
        .split("'shape': (")
        .nth(1)
        .and_then(|rest| rest.split(')').next())
        .ok_or_else(|| bad("no shape"))?;
    let dims: Vec<u64> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<u64>().map_err(|_| bad("bad shape")))
        .collect::<Result<_>>()?;
    let rows = dims.first().copied().ok_or_else(|| bad("empty shape"))?;
    match (columns, dims.len()) {
        (Some(c), 2) if dims[1] == c => {}
        (None, 1) => {}
        _ => return Err(bad(&format!("unexpected shape {dims:?}"))),
    }
    Ok((rows, bytes[10 + header_len..].to_vec()))
}

/// Read a whole dataset back (Rust-side check of what numpy would see).
pub fn read_npz(path: &Path) -> Result<Dataset> {
    let file = std::fs::File::open(path).map_err(|e| Error::in_file(path, e))?;
    let mut archive = ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| Error::in_file(path, format!("not a zip archive: {e}")))?;
    let mut member = |name: &str| -> Result<Vec<u8>> {
        let mut entry = archive
            .by_name(name)
            .map_err(|e| Error::in_file(path, format!("member {name}: {e}")))?;
        let mut bytes = Vec::with_capacity(entry.size() as usize);
        entry.read_to_end(&mut bytes)?;
        Ok(bytes)
    };
    let (rows_x, x_bytes) = read_npy(&member("x.npy")?, "<f4", Some(6), "x.npy")?;
    let (rows_y, y) = read_npy(&member("y.npy")?, "|u1", None, "y.npy")?;
    let (_, meta_bytes) = read_npy(&member("meta.npy")?, "|u1", None, "meta.npy")?;
    if rows_x != rows_y || x_bytes.len() as u64 != 24 * rows_x || y.len() as u64 != rows_y {
        return Err(Error::in_file(path, "x and y disagree on the row count"));
    }
    let x = x_bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let meta = serde_json::from_slice(&meta_bytes)
        .map_err(|e| Error::in_file(path, format!("metadata is not JSON: {e}")))?;
    Ok(Dataset { x, y, meta })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_headers_are_64_byte_aligned_and_end_in_newline() {
        for (descr, shape) in [
            ("<f4", vec![1_000_000_000u64, 6]),
            ("|u1", vec![0]),
            ("|u1", vec![7]),
        ] {
            let header = npy_header(descr, &shape);
            assert_eq!(header.len() % 64, 0);
            assert_eq!(*header.last().unwrap(), b'\n');
            let len = u16::from_le_bytes([header[8], header[9]]) as usize;
            assert_eq!(10 + len, header.len());
        }
        let text = String::from_utf8_lossy(&npy_header("<f4", &[3, 6])).to_string();
        assert!(text.contains("'shape': (3, 6)"), "{text}");
        let text = String::from_utf8_lossy(&npy_header("|u1", &[3])).to_string();
        assert!(text.contains("'shape': (3,)"), "{text}");
    }

    #[test]
    fn written_archive_reads_back_with_ndarray_npy_an_independent_reader() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.npz");
        let rows = 1000u64;
        let x: Vec<f32> = (0..6 * rows).map(|i| i as f32 * 0.5 - 3.0).collect();
        let y: Vec<u8> = (0..rows).map(|i| (i % 3 == 0) as u8).collect();
        let file = std::fs::File::create(&path).unwrap();
        let mut stream = NpzStream::new(file, rows, dir.path()).unwrap();
        stream.write_rows(&x[..600], &y[..100]).unwrap();
        stream.write_rows(&x[600..], &y[100..]).unwrap();
        stream.finish(&serde_json::json!({"hello": 1})).unwrap();

        let mut npz = ndarray_npy::NpzReader::new(std::fs::File::open(&path).unwrap()).unwrap();
        let xa: ndarray::Array2<f32> = npz.by_name("x").unwrap();
        let ya: ndarray::Array1<u8> = npz.by_name("y").unwrap();
        assert_eq!(xa.shape(), &[1000, 6]);
        assert_eq!(xa.as_slice().unwrap(), &x[..]);
        assert_eq!(ya.as_slice().unwrap(), &y[..]);

        let back = read_npz(&path).unwrap();
        assert_eq!(back.x, x);
        assert_eq!(back.y, y);
        assert_eq!(back.meta["hello"], 1);

        // The rows of x start at X_DATA_OFFSET, after a header of one block.
        let bytes = std::fs::read(&path).unwrap();
        let start = X_DATA_OFFSET as usize;
        assert_eq!(
            &bytes[start - X_DATA_ALIGN..start - X_DATA_ALIGN + 6],
            b"\x93NUMPY"
        );
        assert_eq!(bytes[start - 1], b'\n');
        let first: Vec<f32> = bytes[start..start + 24]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert_eq!(first, x[..6]);
    }

    #[test]
    fn a_padded_header_has_the_asked_length_and_stays_valid() {
        let header = npy_header_of_length("<f4", &[5, 6], 4096);
        assert_eq!(header.len(), 4096);
        assert_eq!(*header.last().unwrap(), b'\n');
        let len = u16::from_le_bytes([header[8], header[9]]) as usize;
        assert_eq!(10 + len, 4096);
        // A shorter request than the natural header gives the natural header.
        assert_eq!(
            npy_header_of_length("<f4", &[5, 6], 10),
            npy_header("<f4", &[5, 6])
        );
        // What NumPy's parser sees: the dictionary, then only spaces.
        let text = String::from_utf8_lossy(&header[10..]).to_string();
        let end = text.find('}').unwrap();
        assert!(text[end + 1..]
            .trim_end_matches('\n')
            .chars()
            .all(|c| c == ' '));
    }

    #[test]
    fn a_row_count_mismatch_is_an_error_not_a_short_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = std::fs::File::create(dir.path().join("d.npz")).unwrap();
        let mut stream = NpzStream::new(file, 3, dir.path()).unwrap();
        stream.write_rows(&[0.0; 12], &[0, 1]).unwrap();
        assert!(stream.finish(&serde_json::json!({})).is_err());
    }
}
