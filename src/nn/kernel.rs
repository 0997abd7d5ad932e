//! Hand-written f32 product kernels (AVX2 + FMA, chosen at run time) for the
//! network's shapes: blocks of up to a few hundred rows times 128-wide layers.
//!
//! Contract. [`product`] computes `C (m×n) = A (m×k) · B (k×n)`, `C` overwritten.
//! `A` is any strided view (element `(i, p)` at `a[i·row + p·col]`), so both
//! `activations · Wᵀ` (row-major `A`) and `gᵀ · a` (`A = gᵀ`, read down `g`'s
//! columns) are one call; `B` is row-major with row stride `ldb`; `C` has any
//! strides. Every `c[i][j]` is `Σₚ a[i][p]·b[p][j]` accumulated from 0 in increasing
//! `p`, one fused multiply–add per term; the order depends on nothing but the
//! shapes, so equal inputs give equal bits whatever the caller's threading.
//! Optional column sums `sums[j] += c[0][j] + c[1][j] + …` are added in row order,
//! the same bits as [`crate::nn::batch_norm::add_column_sums`] on the stored `C`.
//!
//! [`dots`] is the narrow case `c (m×n) = a · bᵀ` for a handful of columns (the
//! output layer's `n = 1`): one dot product per entry, eight lanes then a fixed
//! pairwise reduction.
//!
//! Both need [`available`] (the active level of [`crate::support::isa`] has AVX2
//! and FMA); callers keep a portable fallback ([`super::matmul`] uses `gemm`),
//! whose sums are rounded differently: the kernels give the same bits at the
//! AVX2 and AVX-512 levels (the same code), the fallback agrees within rounding.
//!
//! Tiling: `C` is walked in 16-column panels (two ymm registers per row), each
//! panel over 6-row tiles (12 accumulators, 2 `B` loads and 6 broadcasts per
//! step of `p`). Each panel of `B` is first copied into a contiguous thread-local
//! buffer (zero-padded when narrower than 16), and a column-strided `A` into
//! contiguous 6-row tiles: at the network's 512-byte row strides the unpacked
//! lines would crowd into a few L1 sets. A `C` tile that is partial or strided goes
//! through a 6×16 local array. No allocation in steady state.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;
use std::cell::RefCell;

/// Rows of a register tile.
pub const MR: usize = 6;
/// Columns of a register tile (two 8-lane registers).
pub const NR: usize = 16;

/// A read-only strided matrix: element `(i, p)` at `data[i·row + p·col]`.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// The elements.
    pub data: &'a [f32],
    /// Stride between rows.
    pub row: usize,
    /// Stride between columns.
    pub col: usize,
}

impl<'a> View<'a> {
    /// A row-major `· × cols` matrix.
    pub fn rows(data: &'a [f32], cols: usize) -> View<'a> {
        View {
            data,
            row: cols,
            col: 1,
        }
    }

    /// The transpose of a row-major `· × cols` matrix.
    pub fn transposed(data: &'a [f32], cols: usize) -> View<'a> {
        View {
            data,
            row: 1,
            col: cols,
        }
    }
}

/// Whether the kernels run on this thread: the active instruction set level
/// ([`crate::support::isa::active`]) has AVX2 and FMA.
pub fn available() -> bool {
    crate::support::isa::active() >= crate::support::isa::Isa::Avx2
}

thread_local! {
    /// Contiguous, zero-padded copy of one 16-column panel of `B`, and the packed
    /// tiles of a column-strided `A`.
    static SCRATCH: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// Last index a strided `rows × cols` access touches (`None` when empty).
fn last_index(rows: usize, cols: usize, row: usize, col: usize) -> Option<usize> {
    (rows > 0 && cols > 0).then(|| (rows - 1) * row + (cols - 1) * col)
}

/// `C (m×n) = A (m×k) · B (k×n)` (see the module docs); `c` element `(i, j)` at
/// `c[i·c_row + j·c_col]`; when `sums` is given, `sums[j] += Σᵢ c[i][j]` in row
/// order.
///
/// # Panics
/// If a slice is too short for its shape, or if [`available`] is false.
#[allow(clippy::too_many_arguments)] // the shape, three operands and their strides
pub fn product(
    m: usize,
    n: usize,
    k: usize,
    a: View<'_>,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    c_row: usize,
    c_col: usize,
    sums: Option<&mut [f32]>,
) {
    assert!(available(), "kernel::product needs AVX2 and FMA");
    if let Some(last) = last_index(m, k, a.row, a.col) {
        assert!(last < a.data.len(), "A too short");
    }
    if let Some(last) = last_index(k, n, ldb, 1) {
        assert!(last < b.len(), "B too short");
    }
    if let Some(last) = last_index(m, n, c_row, c_col) {
        assert!(last < c.len(), "C too short");
    }
    if let Some(sums) = &sums {
        assert!(sums.len() >= n, "sums too short");
    }
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        // An empty sum: C = 0 (the tiles assume k ≥ 1).
        for i in 0..m {
            for j in 0..n {
                c[i * c_row + j * c_col] = 0.0;
            }
        }
        return;
    }
    #[cfg(target_arch = "x86_64")]
    SCRATCH.with(|scratch| {
        let (panel, packed) = &mut *scratch.borrow_mut();
        if panel.len() < k * NR {
            panel.resize(k * NR, 0.0);
        }
        let packed_len = if a.col == 1 {
            0
        } else {
            m.div_ceil(MR) * MR * k
        };
        if packed.len() < packed_len {
            packed.resize(packed_len, 0.0);
        }
        // SAFETY: AVX2 and FMA are present (asserted above); the asserts bound
        // every element of A, B and C the shapes and strides name; k ≥ 1; the
        // scratch buffers were sized just above.
        unsafe { product_avx2(m, n, k, a, b, ldb, c, c_row, c_col, sums, panel, packed) }
    });
}

/// The tiled loop of [`product`]: pack `A` when its columns are strided, then per
/// 16-column panel of `C` copy the panel of `B`, run its 6-row tiles and carry the
/// panel's column sums.
///
/// # Safety
/// AVX2 and FMA must be present and the operands bounds-checked as in [`product`],
/// with `k ≥ 1`; `panel` must hold `k × NR` floats, and `packed` `⌈m/MR⌉·MR·k`
/// floats when `a.col != 1`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn product_avx2(
    m: usize,
    n: usize,
    k: usize,
    a: View<'_>,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    c_row: usize,
    c_col: usize,
    mut sums: Option<&mut [f32]>,
    panel: &mut [f32],
    packed: &mut [f32],
) {
    let a_tiles = pack_a(m, k, a, packed);
    let mut j0 = 0;
    while j0 < n {
        let width = NR.min(n - j0);
        copy_b_panel(k, b, ldb, j0, width, panel);
        // The panel's running column sums (16 lanes; zero past `width`).
        let mut panel_sums = [0.0f32; NR];
        if let Some(sums) = &sums {
            panel_sums[..width].copy_from_slice(&sums[j0..j0 + width]);
        }
        let sums_ptr = if sums.is_some() {
            panel_sums.as_mut_ptr()
        } else {
            std::ptr::null_mut()
        };
        // SAFETY: as this function's; the panel holds k × NR floats.
        panel_tiles(m, k, a_tiles, panel, c, c_row, c_col, j0, width, sums_ptr);
        if let Some(sums) = &mut sums {
            sums[j0..j0 + width].copy_from_slice(&panel_sums[..width]);
        }
        j0 += width;
    }
}

/// Where the row tiles of `A` are read: `(base, row stride, column stride, stride
/// between 6-row tiles)`.
type ATiles = (*const f32, usize, usize, usize);

/// `A` as the tiles read it: in place when its columns are contiguous; else (`gᵀ`)
/// copied once into 6-row tiles, p-major, into `packed`, so that a tile's step
/// reads 6 adjacent floats instead of one line per row.
///
/// # Safety
/// As [`product_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn pack_a(m: usize, k: usize, a: View<'_>, packed: &mut [f32]) -> ATiles {
    if a.col == 1 {
        return (a.data.as_ptr(), a.row, 1, MR * a.row);
    }
    for t in 0..m.div_ceil(MR) {
        let rows = MR.min(m - t * MR);
        let tile = &mut packed[t * MR * k..(t + 1) * MR * k];
        if a.row == 1 && rows == MR {
            // gᵀ: a tile's step is 6 adjacent floats of one row of g.
            for p in 0..k {
                let from = t * MR + p * a.col;
                tile[p * MR..(p + 1) * MR].copy_from_slice(&a.data[from..from + MR]);
            }
        } else {
            for p in 0..k {
                for r in 0..rows {
                    tile[p * MR + r] = a.data[(t * MR + r) * a.row + p * a.col];
                }
            }
        }
    }
    (packed.as_ptr(), 1, MR, MR * k)
}

/// Columns `j0 … j0 + width − 1` of `B` (`k` rows) into `panel`, contiguous (a
/// strided panel would keep its lines in a few L1 sets) and zero-padded to 16
/// columns.
///
/// # Safety
/// As [`product_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn copy_b_panel(
    k: usize,
    b: &[f32],
    ldb: usize,
    j0: usize,
    width: usize,
    panel: &mut [f32],
) {
    if width == NR {
        let b_panel = &b[j0..(k - 1) * ldb + j0 + NR];
        for p in 0..k {
            // SAFETY: row p of the panel is b_panel[p·ldb..p·ldb + 16] (within
            // the slice just taken) and panel[p·16..p·16 + 16] (k × 16 floats).
            let (from, to) = (
                b_panel.as_ptr().add(p * ldb),
                panel.as_mut_ptr().add(p * NR),
            );
            _mm256_storeu_ps(to, _mm256_loadu_ps(from));
            _mm256_storeu_ps(to.add(8), _mm256_loadu_ps(from.add(8)));
        }
    } else {
        for p in 0..k {
            let row = &mut panel[p * NR..(p + 1) * NR];
            row[..width].copy_from_slice(&b[p * ldb + j0..p * ldb + j0 + width]);
            row[width..].iter_mut().for_each(|x| *x = 0.0);
        }
    }
}

/// Every 6-row tile of the `C` panel at columns `j0 … j0 + width − 1`: straight
/// into `C` when the tile is full-width with unit column stride, else through a
/// 6 × 16 local array.
///
/// # Safety
/// As [`product_avx2`]; `panel` holds the panel of `B` ([`copy_b_panel`]) and
/// `sums` is null or 16 read-write floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn panel_tiles(
    m: usize,
    k: usize,
    (a_base, a_row, a_col, a_tile_stride): ATiles,
    panel: &[f32],
    c: &mut [f32],
    c_row: usize,
    c_col: usize,
    j0: usize,
    width: usize,
    sums: *mut f32,
) {
    let mut local = [0.0f32; MR * NR];
    let b_tile = panel.as_ptr();
    let mut i0 = 0;
    while i0 < m {
        let rows = MR.min(m - i0);
        let a_tile = a_base.add(i0 / MR * a_tile_stride);
        let direct = c_col == 1 && width == NR;
        let (out, out_ld) = if direct {
            (c.as_mut_ptr().add(i0 * c_row + j0), c_row)
        } else {
            (local.as_mut_ptr(), NR)
        };
        // SAFETY (all arms): `a_tile` row r < rows, column p < k lies in A or
        // in its packed copy; `b_tile` rows p < k hold NR floats of `panel`;
        // `out` rows r < rows hold NR writable floats (C itself when direct,
        // else `local`); `sums` is null or 16 floats.
        match rows {
            6 => tile::<6>(k, a_tile, a_row, a_col, b_tile, NR, out, out_ld, sums),
            5 => tile::<5>(k, a_tile, a_row, a_col, b_tile, NR, out, out_ld, sums),
            4 => tile::<4>(k, a_tile, a_row, a_col, b_tile, NR, out, out_ld, sums),
            3 => tile::<3>(k, a_tile, a_row, a_col, b_tile, NR, out, out_ld, sums),
            2 => tile::<2>(k, a_tile, a_row, a_col, b_tile, NR, out, out_ld, sums),
            _ => tile::<1>(k, a_tile, a_row, a_col, b_tile, NR, out, out_ld, sums),
        }
        if !direct {
            for r in 0..rows {
                for j in 0..width {
                    c[(i0 + r) * c_row + (j0 + j) * c_col] = local[r * NR + j];
                }
            }
        }
        i0 += rows;
    }
}

/// One `R × 16` tile: `out[r][0..16] = Σₚ a[r][p] · b[p][0..16]`, then
/// `sums[0..16] += out[0] + … + out[R−1]` when `sums` is not null.
///
/// # Safety
/// AVX2 and FMA present; `a.add(r·a_row + p·a_col)` readable for `r < R`,
/// `p < k`; `b.add(p·ldb)` has 16 readable floats for `p < k`; `out.add(r·ldo)` 16
/// writable floats for `r < R`; `sums` null or 16 read-write floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn tile<const R: usize>(
    k: usize,
    a: *const f32,
    a_row: usize,
    a_col: usize,
    b: *const f32,
    ldb: usize,
    out: *mut f32,
    ldo: usize,
    sums: *mut f32,
) {
    // 2·R accumulators (columns 0–7 and 8–15 of each row) stay in registers.
    let mut lo = [_mm256_setzero_ps(); R];
    let mut hi = [_mm256_setzero_ps(); R];
    let mut a_p = a;
    let mut b_p = b;
    for _ in 0..k {
        // One step of p: row p of the B panel (two loads) times a[r][p] broadcast,
        // fused into each row's accumulators (increasing p: the documented order).
        let b0 = _mm256_loadu_ps(b_p);
        let b1 = _mm256_loadu_ps(b_p.add(8));
        for r in 0..R {
            let x = _mm256_broadcast_ss(&*a_p.add(r * a_row));
            lo[r] = _mm256_fmadd_ps(x, b0, lo[r]);
            hi[r] = _mm256_fmadd_ps(x, b1, hi[r]);
        }
        a_p = a_p.add(a_col);
        b_p = b_p.add(ldb);
    }
    // Store the tile, then add its rows to the column sums in row order.
    for r in 0..R {
        _mm256_storeu_ps(out.add(r * ldo), lo[r]);
        _mm256_storeu_ps(out.add(r * ldo + 8), hi[r]);
    }
    if !sums.is_null() {
        let mut s0 = _mm256_loadu_ps(sums);
        let mut s1 = _mm256_loadu_ps(sums.add(8));
        for r in 0..R {
            s0 = _mm256_add_ps(s0, lo[r]);
            s1 = _mm256_add_ps(s1, hi[r]);
        }
        _mm256_storeu_ps(sums, s0);
        _mm256_storeu_ps(sums.add(8), s1);
    }
}

/// `c (m×n) = a · bᵀ` with `a` `m × k` and `b` `n × k`, both row-major, `c`
/// row-major: one dot product per entry (for small `n`; see the module docs).
///
/// # Panics
/// If a slice is too short for its shape, or if [`available`] is false.
pub fn dots(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    assert!(available(), "kernel::dots needs AVX2 and FMA");
    assert!(a.len() >= m * k && b.len() >= n * k && c.len() >= m * n);
    #[cfg(target_arch = "x86_64")]
    for i in 0..m {
        for j in 0..n {
            // SAFETY: AVX2 and FMA are present; both rows hold k floats.
            c[i * n + j] = unsafe { dot_avx2(&a[i * k..(i + 1) * k], &b[j * k..(j + 1) * k]) };
        }
    }
}

/// `Σ x[p]·y[p]`: eight lanes (`p mod 8`) by fused multiply–add, added pairwise,
/// then the tail in order.
///
/// # Safety
/// AVX2 and FMA must be present.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_avx2(x: &[f32], y: &[f32]) -> f32 {
    let len = x.len().min(y.len());
    let body = len / 8 * 8;
    let mut acc = _mm256_setzero_ps();
    let mut p = 0;
    while p < body {
        // SAFETY: p + 8 ≤ body ≤ len for both slices.
        let (u, v) = (
            _mm256_loadu_ps(x.as_ptr().add(p)),
            _mm256_loadu_ps(y.as_ptr().add(p)),
        );
        acc = _mm256_fmadd_ps(u, v, acc);
        p += 8;
    }
    // Lane j holds Σ over p ≡ j (mod 8): reduce pairwise in a fixed order, then
    // the tail p ≥ body one term at a time.
    let mut lanes = [0.0f32; 8];
    _mm256_storeu_ps(lanes.as_mut_ptr(), acc);
    let mut total = ((lanes[0] + lanes[4]) + (lanes[1] + lanes[5]))
        + ((lanes[2] + lanes[6]) + (lanes[3] + lanes[7]));
    for q in body..len {
        total = x[q].mul_add(y[q], total);
    }
    total
}

/// `t (cols × rows) = sᵀ` for a row-major `rows × cols` source (`t` resized):
/// 8 × 8 blocks through AVX registers where [`available`], the edges (and other
/// CPUs) element by element.
pub fn transpose(rows: usize, cols: usize, source: &[f32], t: &mut Vec<f32>) {
    let source = &source[..rows * cols];
    t.resize(rows * cols, 0.0);
    let (full_rows, full_cols) = if available() {
        (rows / 8 * 8, cols / 8 * 8)
    } else {
        (0, 0)
    };
    #[cfg(target_arch = "x86_64")]
    if full_rows > 0 && full_cols > 0 {
        // SAFETY: AVX2 is present (`available`); the blocks lie inside both
        // `rows × cols` matrices (checked in `transpose_blocks`' loop bounds).
        unsafe { transpose_blocks(rows, cols, full_rows, full_cols, source, t) };
    }
    for i in 0..rows {
        let j_start = if i < full_rows { full_cols } else { 0 };
        for j in j_start..cols {
            t[j * rows + i] = source[i * cols + j];
        }
    }
}

/// The 8 × 8 blocks of [`transpose`] over rows `< full_rows`, columns `< full_cols`
/// (multiples of 8).
///
/// # Safety
/// AVX2 must be present; `source` and `t` must hold `rows × cols` floats and
/// `full_rows ≤ rows`, `full_cols ≤ cols`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn transpose_blocks(
    rows: usize,
    cols: usize,
    full_rows: usize,
    full_cols: usize,
    source: &[f32],
    t: &mut [f32],
) {
    assert!(source.len() >= rows * cols && t.len() >= rows * cols);
    assert!(full_rows <= rows && full_cols <= cols);
    let (s, d) = (source.as_ptr(), t.as_mut_ptr());
    for i in (0..full_rows).step_by(8) {
        for j in (0..full_cols).step_by(8) {
            // SAFETY: rows i..i+8 ≤ rows and columns j..j+8 ≤ cols of the source;
            // rows j..j+8 and columns i..i+8 of `t` (cols × rows).
            let r = |q: usize| _mm256_loadu_ps(s.add((i + q) * cols + j));
            let (r0, r1, r2, r3) = (r(0), r(1), r(2), r(3));
            let (r4, r5, r6, r7) = (r(4), r(5), r(6), r(7));
            // Interleave pairs of rows (2 × 2 blocks of each 128-bit half) …
            let (t0, t1) = (_mm256_unpacklo_ps(r0, r1), _mm256_unpackhi_ps(r0, r1));
            let (t2, t3) = (_mm256_unpacklo_ps(r2, r3), _mm256_unpackhi_ps(r2, r3));
            let (t4, t5) = (_mm256_unpacklo_ps(r4, r5), _mm256_unpackhi_ps(r4, r5));
            let (t6, t7) = (_mm256_unpacklo_ps(r6, r7), _mm256_unpackhi_ps(r6, r7));
            // … then 4 × 4 blocks within each half …
            let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            // … and swap the halves across the two 4-row groups: row q of `out` is
            // column j + q of the source block.
            let out = [
                _mm256_permute2f128_ps::<0x20>(u0, u4),
                _mm256_permute2f128_ps::<0x20>(u1, u5),
                _mm256_permute2f128_ps::<0x20>(u2, u6),
                _mm256_permute2f128_ps::<0x20>(u3, u7),
                _mm256_permute2f128_ps::<0x31>(u0, u4),
                _mm256_permute2f128_ps::<0x31>(u1, u5),
                _mm256_permute2f128_ps::<0x31>(u2, u6),
                _mm256_permute2f128_ps::<0x31>(u3, u7),
            ];
            for (q, row) in out.into_iter().enumerate() {
                _mm256_storeu_ps(d.add((j + q) * rows + i), row);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::support::isa::{available_levels, with_isa, Isa};

    fn filled(len: usize, salt: u32) -> Vec<f32> {
        (0..len as u32)
            .map(|i| ((i.wrapping_mul(2654435761) ^ salt) % 1000) as f32 / 500.0 - 1.0)
            .collect()
    }

    /// `Σₚ a(i,p)·b(p,j)` in f64.
    fn reference(
        m: usize,
        n: usize,
        k: usize,
        a: impl Fn(usize, usize) -> f32,
        b: impl Fn(usize, usize) -> f32,
    ) -> Vec<f64> {
        let mut c = vec![0.0f64; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| a(i, p) as f64 * b(p, j) as f64).sum();
            }
        }
        c
    }

    /// Run `check` at every instruction set level that has the kernels (AVX2
    /// and AVX-512 run the same code, so each must pass alike).
    fn at_kernel_levels(check: impl Fn()) {
        let levels = available_levels().into_iter().filter(|&l| l >= Isa::Avx2);
        for level in levels {
            with_isa(level, || {
                assert!(available(), "{level:?}");
                check()
            });
        }
    }

    fn close(got: f32, want: f64, k: usize) -> bool {
        (got as f64 - want).abs() <= 1e-6 * (k as f64 + 1.0) + 1e-6 * want.abs()
    }

    const SHAPES: [(usize, usize, usize); 9] = [
        (1, 1, 1),
        (1, 16, 128),
        (7, 5, 3),
        (13, 17, 33),
        (6, 16, 0),
        (256, 128, 128),
        (31, 40, 6),
        (5, 128, 1),
        (128, 6, 256),
    ];

    #[test]
    fn row_major_products_match_a_triple_loop() {
        at_kernel_levels(|| {
            for (m, n, k) in SHAPES {
                let a = filled(m * k, 1);
                let b = filled(k * n, 2);
                let mut c = vec![f32::NAN; m * n];
                let mut sums = filled(n, 3);
                let start = sums.clone();
                product(
                    m,
                    n,
                    k,
                    View::rows(&a, k),
                    &b,
                    n,
                    &mut c,
                    n,
                    1,
                    Some(&mut sums),
                );
                let want = reference(m, n, k, |i, p| a[i * k + p], |p, j| b[p * n + j]);
                for (index, (&got, &want)) in c.iter().zip(&want).enumerate() {
                    assert!(
                        close(got, want, k),
                        "{m}×{n}×{k} [{index}]: {got} vs {want}"
                    );
                }
                for j in 0..n {
                    let mut s = start[j];
                    (0..m).for_each(|i| s += c[i * n + j]);
                    assert_eq!(s, sums[j], "{m}×{n}×{k} sum {j}");
                }
            }
        });
    }

    #[test]
    fn strided_operands_match_a_triple_loop() {
        at_kernel_levels(|| {
            for (m, n, k) in SHAPES {
                // A = gᵀ with g k × m; B with a row stride wider than n; C transposed.
                let g = filled(k * m, 4);
                let ldb = n + 3;
                let b = filled(k * ldb, 5);
                let mut c = vec![f32::NAN; n * m];
                product(
                    m,
                    n,
                    k,
                    View::transposed(&g, m),
                    &b,
                    ldb,
                    &mut c,
                    1,
                    m,
                    None,
                );
                let want = reference(m, n, k, |i, p| g[p * m + i], |p, j| b[p * ldb + j]);
                for i in 0..m {
                    for j in 0..n {
                        let (got, want) = (c[j * m + i], want[i * n + j]);
                        assert!(
                            close(got, want, k),
                            "{m}×{n}×{k} ({i},{j}): {got} vs {want}"
                        );
                    }
                }
            }
        });
    }

    #[test]
    fn transpose_moves_every_element() {
        for level in available_levels() {
            with_isa(level, transpose_moves_every_element_at_this_level);
        }
    }

    fn transpose_moves_every_element_at_this_level() {
        for (rows, cols) in [
            (1, 1),
            (8, 8),
            (128, 6),
            (6, 128),
            (17, 33),
            (128, 128),
            (9, 16),
        ] {
            let s = filled(rows * cols, 8);
            let mut t = Vec::new();
            transpose(rows, cols, &s, &mut t);
            for i in 0..rows {
                for j in 0..cols {
                    assert_eq!(t[j * rows + i], s[i * cols + j], "{rows}×{cols} ({i},{j})");
                }
            }
        }
    }

    #[test]
    fn dots_match_a_triple_loop() {
        at_kernel_levels(|| {
            for (m, n, k) in SHAPES {
                let a = filled(m * k, 6);
                let b = filled(n * k, 7);
                let mut c = vec![f32::NAN; m * n];
                dots(m, n, k, &a, &b, &mut c);
                let want = reference(m, n, k, |i, p| a[i * k + p], |p, j| b[j * k + p]);
                for (&got, &want) in c.iter().zip(&want) {
                    assert!(close(got, want, k), "{m}×{n}×{k}: {got} vs {want}");
                }
            }
        });
    }
}
