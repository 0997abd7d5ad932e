//! Matrix products for the network: on [`super::kernel`] where the CPU has AVX2 and
//! FMA, else on the `gemm` crate.
//!
//! All matrices are row-major slices. The three products a dense layer needs:
//! - [`forward`]: `c (m×n) = a (m×k) · bᵀ` with `b` stored `n × k` (activations times
//!   the transposed weight);
//! - [`weight_gradient`]: `c (n×k) = gᵀ · a` with `g` `m × n`, `a` `m × k`;
//! - [`input_gradient`]: `c (m×k) = g (m×n) · b (n×k)`.
//!
//! plus [`forward_transposed`], the forward product from a weight transposed once
//! by [`transpose`] (the training step reuses one transpose for every block), with
//! the output's column sums on the way.
//!
//! On the kernel path every entry is summed in a fixed order set by the shapes
//! alone, and `threads` is ignored (each call is one thread; the training step
//! parallelises over row blocks). On the `gemm` fallback `threads` > 1 lets `gemm`
//! split the output over the current rayon pool; results do not depend on it
//! (`gemm` never splits the reduction dimension).

use super::kernel::{self, View};
use gemm::Parallelism;
use std::cell::RefCell;

thread_local! {
    /// `bᵀ` for [`forward`] on the kernel path.
    static TRANSPOSED: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// Columns below which [`forward`] takes dot products instead of tiles.
const NARROW: usize = 8;

/// `t (cols × rows) = sᵀ` for a row-major `rows × cols` source (`t` resized).
pub fn transpose(rows: usize, cols: usize, source: &[f32], t: &mut Vec<f32>) {
    kernel::transpose(rows, cols, source, t);
}

/// `c = a · bᵀ` from `bt = bᵀ` (`k × n`, by [`transpose`]); `a` is `m × k`, `c`
/// `m × n` (overwritten). With `sums`, adds the column sums of `c` in row order
/// (the bits of [`super::batch_norm::add_column_sums`] on `c`).
pub fn forward_transposed(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    bt: &[f32],
    c: &mut [f32],
    sums: Option<&mut [f32]>,
) {
    assert!(a.len() >= m * k && bt.len() >= n * k && c.len() >= m * n);
    if kernel::available() {
        // C (m×n) = A (m×k) · Bᵀ, with Bᵀ (k×n) row-major as the kernel reads it.
        kernel::product(m, n, k, View::rows(a, k), bt, n, c, n, 1, sums);
        return;
    }
    // Fallback: gemm reads B (n×k) itself, so undo the transpose; sums after.
    let mut b = Vec::new();
    transpose(k, n, bt, &mut b);
    forward_gemm(m, n, k, a, &b, c, 1);
    if let Some(sums) = sums {
        super::batch_norm::add_column_sums(n, &c[..m * n], sums);
    }
}

fn parallelism(threads: usize) -> Parallelism {
    if threads > 1 {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    }
}

/// `c = a · bᵀ`; `a` is `m × k`, `b` is `n × k`, `c` is `m × n` (overwritten).
pub fn forward(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32], threads: usize) {
    assert!(a.len() >= m * k && b.len() >= n * k && c.len() >= m * n);
    if kernel::available() {
        if n < NARROW {
            // A handful of output columns (the output layer's 1): tiles of 16
            // columns would be mostly padding, so one dot product per entry.
            kernel::dots(m, n, k, a, b, c);
        } else {
            // Bᵀ once per call into thread-local scratch, then the tiles.
            TRANSPOSED.with(|bt| {
                let mut bt = bt.borrow_mut();
                transpose(n, k, b, &mut bt);
                kernel::product(m, n, k, View::rows(a, k), &bt, n, c, n, 1, None);
            });
        }
        return;
    }
    forward_gemm(m, n, k, a, b, c, threads);
}

/// [`forward`] on `gemm`.
fn forward_gemm(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32], threads: usize) {
    assert!(a.len() >= m * k && b.len() >= n * k && c.len() >= m * n);
    // SAFETY: the asserts bound every index gemm touches: dst m×n (rs n, cs 1),
    // lhs m×k (rs k, cs 1), rhs = bᵀ is k×n read from b with rs 1, cs k.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            1,
            k as isize,
            b.as_ptr(),
            k as isize,
            1,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism(threads),
        );
    }
}

/// `c = gᵀ · a`; `g` is `m × n`, `a` is `m × k`, `c` is `n × k` (overwritten).
pub fn weight_gradient(
    m: usize,
    n: usize,
    k: usize,
    g: &[f32],
    a: &[f32],
    c: &mut [f32],
    threads: usize,
) {
    assert!(g.len() >= m * n && a.len() >= m * k && c.len() >= n * k);
    if kernel::available() {
        // Either c = gᵀ · a, or cᵀ = aᵀ · g written transposed: whichever pads
        // less into 6-row × 16-column tiles (the first layer's k = 6 takes the second).
        let padded = |rows: usize, cols: usize| {
            rows.div_ceil(kernel::MR) * kernel::MR * cols.div_ceil(kernel::NR) * kernel::NR
        };
        if padded(n, k) <= padded(k, n) {
            kernel::product(n, k, m, View::transposed(g, n), a, k, c, k, 1, None);
        } else {
            kernel::product(k, n, m, View::transposed(a, k), g, n, c, 1, k, None);
        }
        return;
    }
    // SAFETY: dst n×k (rs k, cs 1); lhs = gᵀ is n×m read from g with rs 1, cs n;
    // rhs = a is m×k with rs k, cs 1. All within the asserted lengths.
    unsafe {
        gemm::gemm(
            n,
            k,
            m,
            c.as_mut_ptr(),
            1,
            k as isize,
            false,
            g.as_ptr(),
            n as isize,
            1,
            a.as_ptr(),
            1,
            k as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism(threads),
        );
    }
}

/// `c = g · b`; `g` is `m × n`, `b` is `n × k`, `c` is `m × k` (overwritten).
pub fn input_gradient(
    m: usize,
    n: usize,
    k: usize,
    g: &[f32],
    b: &[f32],
    c: &mut [f32],
    threads: usize,
) {
    assert!(g.len() >= m * n && b.len() >= n * k && c.len() >= m * k);
    if kernel::available() {
        // C (m×k) = G (m×n) · B (n×k): both row-major, as the kernel takes them.
        kernel::product(m, k, n, View::rows(g, n), b, k, c, k, 1, None);
        return;
    }
    // SAFETY: dst m×k (rs k, cs 1); lhs g m×n (rs n, cs 1); rhs b n×k (rs k, cs 1).
    unsafe {
        gemm::gemm(
            m,
            k,
            n,
            c.as_mut_ptr(),
            1,
            k as isize,
            false,
            g.as_ptr(),
            1,
            n as isize,
            b.as_ptr(),
            1,
            k as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism(threads),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(
        m: usize,
        n: usize,
        k: usize,
        at: impl Fn(usize, usize) -> f32,
        bt: impl Fn(usize, usize) -> f32,
    ) -> Vec<f32> {
        let mut c = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| at(i, p) * bt(p, j)).sum();
            }
        }
        c
    }

    fn filled(len: usize, salt: u32) -> Vec<f32> {
        (0..len as u32)
            .map(|i| ((i.wrapping_mul(2654435761) ^ salt) % 1000) as f32 / 500.0 - 1.0)
            .collect()
    }

    #[test]
    fn the_three_products_match_triple_loops_at_every_level() {
        use crate::support::isa::{available_levels, with_isa, Isa};
        let mut kernel_bits: Option<Vec<u32>> = None;
        for level in available_levels() {
            let bits = with_isa(level, the_three_products_match_triple_loops);
            // The kernel levels run the same code: the same bits.
            if level >= Isa::Avx2 {
                match &kernel_bits {
                    Some(first) => assert!(first == &bits, "{level:?}"),
                    None => kernel_bits = Some(bits),
                }
            }
        }
    }

    /// The products at the thread's level against triple loops; their bits.
    fn the_three_products_match_triple_loops() -> Vec<u32> {
        let mut bits = Vec::new();
        for (m, n, k) in [(13, 7, 5), (40, 64, 33), (9, 1, 64)] {
            bits.extend(products_match_triple_loops(m, n, k));
        }
        bits
    }

    fn products_match_triple_loops(m: usize, n: usize, k: usize) -> Vec<u32> {
        let mut bits = Vec::new();
        let a = filled(m * k, 1);
        let b = filled(n * k, 2);
        let g = filled(m * n, 3);
        let mut c = vec![0.0; m * n];
        forward(m, n, k, &a, &b, &mut c, 1);
        let expected = naive(m, n, k, |i, p| a[i * k + p], |p, j| b[j * k + p]);
        for (x, y) in c.iter().zip(&expected) {
            assert!((x - y).abs() < 1e-5 * k as f32);
        }
        bits.extend(c.iter().map(|v| v.to_bits()));
        let mut c = vec![0.0; n * k];
        weight_gradient(m, n, k, &g, &a, &mut c, 1);
        let expected = naive(n, k, m, |i, p| g[p * n + i], |p, j| a[p * k + j]);
        for (x, y) in c.iter().zip(&expected) {
            assert!((x - y).abs() < 1e-5 * m as f32);
        }
        bits.extend(c.iter().map(|v| v.to_bits()));
        let mut c = vec![0.0; m * k];
        input_gradient(m, n, k, &g, &b, &mut c, 1);
        let expected = naive(m, k, n, |i, p| g[i * n + p], |p, j| b[p * k + j]);
        for (x, y) in c.iter().zip(&expected) {
            assert!((x - y).abs() < 1e-5 * k as f32);
        }
        bits.extend(c.iter().map(|v| v.to_bits()));
        bits
    }
}
