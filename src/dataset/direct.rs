//! A file sink for large sequential writes that bypasses the page cache.
//!
//! Contract: [`DirectSink`] is a `Write + Seek` view of an open file. After
//! [`DirectSink::finish`] the file holds exactly the bytes a plain `File` would
//! hold after the same writes and seeks (tested against an in-memory cursor).
//!
//! Why: on the machines rayvis runs on, copying a dataset into freshly allocated
//! page-cache pages is the most expensive thing the writer does (a quarter of two
//! cores' time for `rayvis sample` to ext4, measured with `perf`). With
//! `O_DIRECT` the device reads the data straight from one reused, aligned buffer.
//!
//! How: bytes are gathered in a 4 MiB buffer aligned to [`ALIGN`] that always
//! starts at an [`ALIGN`]-aligned file offset. A full buffer is written with one
//! `O_DIRECT` `pwrite` through a second descriptor opened on the same file. A seek
//! away from the end of the buffered bytes (the zip writer patches member headers
//! that way) writes the buffer out — its aligned part direct, the tail through the
//! ordinary descriptor — and restarts the buffer at the aligned offset below the
//! new position, reading back the bytes between the two. A write of whole
//! blocks that arrives while the buffer holds whole blocks is not copied: the
//! buffer is written out and the caller's bytes follow straight from its memory
//! (with `O_DIRECT` when that memory is [`ALIGN`]-aligned; the dataset writer
//! aligns its row buffers and the `x` member's data for this). Linux keeps direct and
//! buffered I/O on one file coherent. When the file system refuses `O_DIRECT`
//! (tmpfs on older kernels, other systems) every write goes through the ordinary
//! descriptor instead: same bytes, the old speed.

use std::alloc::{alloc_zeroed, dealloc, Layout};
use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};

/// Offset, length and memory alignment of direct writes.
pub const ALIGN: usize = 4096;
/// Buffer size (a multiple of [`ALIGN`]).
const CAPACITY: usize = 4 << 20;

/// A heap buffer of [`CAPACITY`] bytes aligned to [`ALIGN`].
struct AlignedBuffer {
    pointer: *mut u8,
}

// SAFETY: the buffer is uniquely owned memory, like a Vec<u8>.
unsafe impl Send for AlignedBuffer {}

impl AlignedBuffer {
    fn layout() -> Layout {
        Layout::from_size_align(CAPACITY, ALIGN).expect("constant, valid layout")
    }

    fn new() -> AlignedBuffer {
        // SAFETY: the layout has a non-zero size.
        let pointer = unsafe { alloc_zeroed(Self::layout()) };
        if pointer.is_null() {
            std::alloc::handle_alloc_error(Self::layout());
        }
        AlignedBuffer { pointer }
    }

    fn bytes(&mut self) -> &mut [u8] {
        // SAFETY: `pointer` owns CAPACITY initialised (zeroed) bytes.
        unsafe { std::slice::from_raw_parts_mut(self.pointer, CAPACITY) }
    }
}

impl Drop for AlignedBuffer {
    fn drop(&mut self) {
        // SAFETY: allocated in `new` with the same layout.
        unsafe { dealloc(self.pointer, Self::layout()) }
    }
}

/// `Write + Seek` over `file` with `O_DIRECT` bulk writes (see the module docs).
pub struct DirectSink<'f> {
    file: &'f File,
    /// The same file opened with `O_DIRECT`, when the file system allows it.
    direct: Option<File>,
    buffer: AlignedBuffer,
    /// File offset of `buffer[0]`, a multiple of [`ALIGN`].
    start: u64,
    /// Valid bytes in the buffer.
    len: usize,
    /// Bytes written with `O_DIRECT` (for tests and reports).
    direct_bytes: u64,
}

impl<'f> DirectSink<'f> {
    /// A sink positioned at offset 0 of `file` (normally empty). `allow_direct =
    /// false` forces the ordinary path.
    pub fn new(file: &'f File, allow_direct: bool) -> DirectSink<'f> {
        DirectSink {
            file,
            direct: if allow_direct {
                open_direct(file)
            } else {
                None
            },
            buffer: AlignedBuffer::new(),
            start: 0,
            len: 0,
            direct_bytes: 0,
        }
    }

    /// Bytes that went through `O_DIRECT` so far.
    pub fn direct_bytes(&self) -> u64 {
        self.direct_bytes
    }

    /// Write out everything buffered. The sink must not be used afterwards.
    pub fn finish(mut self) -> io::Result<()> {
        self.write_out()
    }

    /// Write `buffer[..len]` at `start`: the aligned prefix direct, the rest
    /// through the ordinary descriptor. The buffer's contents stay as they are.
    fn write_out(&mut self) -> io::Result<()> {
        let aligned = self.len / ALIGN * ALIGN;
        let start = self.start;
        let len = self.len;
        let mut written_direct = 0;
        if aligned > 0 {
            if let Some(direct) = &self.direct {
                match write_all_at(direct, &self.buffer.bytes()[..aligned], start) {
                    Ok(()) => written_direct = aligned,
                    // Refused at write time (EINVAL): use the ordinary descriptor from now on.
                    Err(e) if e.raw_os_error() == Some(libc::EINVAL) => self.direct = None,
                    Err(e) => return Err(e),
                }
            }
        }
        self.direct_bytes += written_direct as u64;
        let rest = &self.buffer.bytes()[written_direct..len];
        write_all_at(self.file, rest, start + written_direct as u64)
    }

    /// Move the buffer to start at the aligned offset at or below `position`,
    /// holding the file's bytes between that offset and `position`.
    fn restart_at(&mut self, position: u64) -> io::Result<()> {
        let start = position / ALIGN as u64 * ALIGN as u64;
        let keep = (position - start) as usize;
        let buffer = &mut self.buffer.bytes()[..keep];
        buffer.fill(0);
        read_at_most(self.file, buffer, start)?;
        self.start = start;
        self.len = keep;
        Ok(())
    }

    /// Write the buffered bytes (whole blocks, `len % ALIGN == 0`) and then
    /// `blocks` (a multiple of [`ALIGN`] long) after them, leaving the buffer
    /// empty at the aligned offset that follows.
    fn write_through(&mut self, blocks: &[u8]) -> io::Result<usize> {
        debug_assert!(self.len.is_multiple_of(ALIGN) && blocks.len().is_multiple_of(ALIGN));
        self.write_out()?;
        self.start += self.len as u64;
        self.len = 0;
        let mut done = false;
        if let Some(direct) = &self.direct {
            if (blocks.as_ptr() as usize).is_multiple_of(ALIGN) {
                match write_all_at(direct, blocks, self.start) {
                    Ok(()) => {
                        done = true;
                        self.direct_bytes += blocks.len() as u64;
                    }
                    Err(e) if e.raw_os_error() == Some(libc::EINVAL) => self.direct = None,
                    Err(e) => return Err(e),
                }
            }
        }
        if !done {
            write_all_at(self.file, blocks, self.start)?;
        }
        self.start += blocks.len() as u64;
        Ok(blocks.len())
    }

    fn position(&self) -> u64 {
        self.start + self.len as u64
    }
}

impl Write for DirectSink<'_> {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        // Whole blocks at a block boundary go straight to the file: with
        // `O_DIRECT` when the source is aligned too, else (no `O_DIRECT` here)
        // through the ordinary descriptor; either way without a copy.
        if self.len.is_multiple_of(ALIGN) && data.len() >= ALIGN {
            let aligned_source = (data.as_ptr() as usize).is_multiple_of(ALIGN);
            if aligned_source || self.direct.is_none() {
                return self.write_through(&data[..data.len() / ALIGN * ALIGN]);
            }
        }
        let room = CAPACITY - self.len;
        let take = room.min(data.len());
        let len = self.len;
        self.buffer.bytes()[len..len + take].copy_from_slice(&data[..take]);
        self.len += take;
        if self.len == CAPACITY {
            self.write_out()?;
            self.start += CAPACITY as u64;
            self.len = 0;
        }
        Ok(take)
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(()) // bytes reach the file in `finish` (or when the buffer fills)
    }
}

impl Seek for DirectSink<'_> {
    fn seek(&mut self, target: SeekFrom) -> io::Result<u64> {
        let here = self.position();
        let position = match target {
            SeekFrom::Start(offset) => offset,
            SeekFrom::Current(delta) => here
                .checked_add_signed(delta)
                .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "seek before 0"))?,
            SeekFrom::End(delta) => {
                let end = self.file.metadata()?.len().max(here);
                end.checked_add_signed(delta)
                    .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "seek before 0"))?
            }
        };
        if position != here {
            self.write_out()?;
            self.restart_at(position)?;
        }
        Ok(position)
    }
}

/// `file` reopened for writing with `O_DIRECT` (Linux), or None.
fn open_direct(file: &File) -> Option<File> {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::OpenOptionsExt;
        let path = format!("/proc/self/fd/{}", file.as_raw_fd());
        std::fs::OpenOptions::new()
            .write(true)
            .custom_flags(libc::O_DIRECT)
            .open(path)
            .ok()
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = file;
        None
    }
}

fn write_all_at(file: &File, data: &[u8], offset: u64) -> io::Result<()> {
    use std::os::unix::fs::FileExt;
    file.write_all_at(data, offset)
}

/// Read up to `buffer.len()` bytes at `offset` (fewer at the end of the file).
fn read_at_most(file: &File, buffer: &mut [u8], offset: u64) -> io::Result<()> {
    use std::os::unix::fs::FileExt;
    let mut done = 0;
    while done < buffer.len() {
        match file.read_at(&mut buffer[done..], offset + done as u64) {
            Ok(0) => break,
            Ok(n) => done += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::io::Cursor;

    /// One step of a write/seek program: write `len` bytes of value `fill`, or seek.
    #[derive(Clone, Debug)]
    enum Step {
        Write {
            len: usize,
            fill: u8,
        },
        /// `blocks` whole blocks and `tail` bytes from an [`ALIGN`]-aligned source.
        AlignedWrite {
            blocks: usize,
            tail: usize,
            fill: u8,
        },
        SeekStart(u64),
        SeekEnd,
    }

    /// Bytes the sink wrote, bytes a cursor holds, bytes sent direct, and whether
    /// the file system accepted `O_DIRECT`.
    fn run(steps: &[Step], allow_direct: bool) -> (Vec<u8>, Vec<u8>, u64, bool) {
        let dir = tempfile::tempdir().unwrap();
        let file = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(dir.path().join("sink.bin"))
            .unwrap();
        let mut sink = DirectSink::new(&file, allow_direct);
        let opened_direct = sink.direct.is_some();
        let mut reference = Cursor::new(Vec::new());
        for step in steps {
            match *step {
                Step::Write { len, fill } => {
                    let data = vec![fill; len];
                    sink.write_all(&data).unwrap();
                    reference.write_all(&data).unwrap();
                }
                Step::AlignedWrite { blocks, tail, fill } => {
                    let len = blocks * ALIGN + tail;
                    let mut storage = vec![fill; len + ALIGN];
                    let skip = (ALIGN - storage.as_ptr() as usize % ALIGN) % ALIGN;
                    let data = &mut storage[skip..skip + len];
                    assert_eq!(data.as_ptr() as usize % ALIGN, 0);
                    sink.write_all(data).unwrap();
                    reference.write_all(data).unwrap();
                }
                Step::SeekStart(offset) => {
                    // Seek inside what was written, like the zip writer does.
                    let end = reference.get_ref().len() as u64;
                    let offset = offset.min(end);
                    assert_eq!(
                        sink.seek(SeekFrom::Start(offset)).unwrap(),
                        reference.seek(SeekFrom::Start(offset)).unwrap()
                    );
                }
                Step::SeekEnd => {
                    assert_eq!(
                        sink.seek(SeekFrom::End(0)).unwrap(),
                        reference.seek(SeekFrom::End(0)).unwrap()
                    );
                }
            }
        }
        let direct = sink.direct_bytes();
        sink.finish().unwrap();
        let written = std::fs::read(dir.path().join("sink.bin")).unwrap();
        (written, reference.into_inner(), direct, opened_direct)
    }

    #[test]
    fn a_zip_like_program_gives_the_bytes_of_a_plain_file() {
        // A header, 9 MiB of data (two full buffers and a tail), a patch of the
        // header, back to the end, a second member.
        let steps = [
            Step::Write { len: 30, fill: 1 },
            Step::Write {
                len: 9 << 20,
                fill: 2,
            },
            Step::SeekStart(14),
            Step::Write { len: 12, fill: 3 },
            Step::SeekEnd,
            Step::Write { len: 5000, fill: 4 },
            // Pad to a block boundary, then blocks from aligned memory (written
            // through without a copy), a patch behind them, and more blocks.
            Step::Write {
                len: ALIGN - (30 + (9 << 20) + 5000) % ALIGN,
                fill: 5,
            },
            Step::AlignedWrite {
                blocks: 300,
                tail: 100,
                fill: 6,
            },
            Step::SeekStart(40),
            Step::Write { len: 8, fill: 7 },
            Step::SeekEnd,
            Step::Write {
                len: ALIGN - 100,
                fill: 8,
            },
            Step::AlignedWrite {
                blocks: 2,
                tail: 0,
                fill: 9,
            },
        ];
        for allow_direct in [true, false] {
            let (written, expected, direct, opened_direct) = run(&steps, allow_direct);
            assert_eq!(written.len(), expected.len());
            assert!(written == expected, "allow_direct = {allow_direct}");
            if opened_direct {
                // Both full buffers (8 MiB) and the aligned blocks at least went direct.
                assert!(
                    direct >= (8 << 20) + 302 * ALIGN as u64,
                    "{direct} bytes direct"
                );
            } else {
                assert_eq!(direct, 0);
            }
        }
    }

    fn step() -> impl Strategy<Value = Step> {
        prop_oneof![
            4 => (1usize..300_000, any::<u8>()).prop_map(|(len, fill)| Step::Write { len, fill }),
            2 => (0usize..80, 0usize..5000, any::<u8>())
                .prop_map(|(blocks, tail, fill)| Step::AlignedWrite { blocks, tail, fill }),
            1 => (0u64..2_000_000).prop_map(Step::SeekStart),
            1 => Just(Step::SeekEnd),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn any_write_and_seek_program_gives_the_bytes_of_a_plain_file(
            steps in proptest::collection::vec(step(), 1..40),
        ) {
            let (written, expected, _, _) = run(&steps, true);
            prop_assert!(written == expected);
        }
    }
}
