//! Batch normalisation over the rows of a `rows × columns` activation (Ioffe &
//! Szegedy 2015), with its backward pass.
//!
//! Training mode uses the batch's statistics, two-pass: `μ = Σz/B`,
//! `σ² = Σ(z − μ)²/B` (biased, as in the forward pass of both Keras and PyTorch),
//! `x̂ = (z − μ)/√(σ² + ε)`, `y = γ x̂ + β`, `ε = 1e-5`. Running statistics move by
//! `r ← (1 − m) r + m s` with `m = 0.01` (Keras's momentum 0.99) and the unbiased
//! variance `σ²·B/(B − 1)`. A batch of one row has `σ² = 0`: `x̂ = 0`, finite; its
//! unbiased variance is undefined and the trainer refuses batches below two.
//! Inference folds the running statistics into the preceding weights
//! ([`crate::nn::model`]).
//!
//! Vector code: the per-block loops are multiversioned
//! ([`crate::support::isa`]); they are plain loops without fused multiply–adds,
//! so every level gives the same bits.

/// ε added to the variance.
pub const EPSILON: f32 = 1e-5;
/// Weight of the batch statistics in the running averages.
pub const MOMENTUM: f32 = 0.01;

crate::multiversion! {
    /// Add the column sums `Σᵢ z[i][j]` of a row-major block to `sums` (`columns` long).
    pub fn add_column_sums(columns: usize, z: &[f32], sums: &mut [f32]) => add_column_sums_body
}

crate::multiversion! {
    /// Add the column sums of squared deviations `Σᵢ (z[i][j] − μⱼ)²` to `sums`.
    pub fn add_squared_deviations(
        columns: usize,
        z: &[f32],
        mean: &[f32],
        sums: &mut [f32],
    ) => add_squared_deviations_body
}

crate::multiversion! {
    #[allow(clippy::too_many_arguments)] // slices of one layer, named as in the paper
    /// Normalise, scale and shift a block: `x̂ = (z − μ)/σ`, `y = γ x̂ + β`, then
    /// `max(y, 0)` when `relu`.
    pub fn normalise(
        columns: usize,
        z: &[f32],
        statistics: &BatchStatistics,
        gamma: &[f32],
        beta: &[f32],
        normalised: &mut [f32],
        output: &mut [f32],
        relu: bool,
    ) => normalise_body
}

crate::multiversion! {
    /// Add a block's `Σdy` to `d_beta` and `Σ dy·x̂` to `d_gamma` (the column sums the
    /// backward pass needs).
    pub fn add_backward_sums(
        columns: usize,
        d_output: &[f32],
        normalised: &[f32],
        d_gamma: &mut [f32],
        d_beta: &mut [f32],
    ) => add_backward_sums_body
}

crate::multiversion! {
    /// ReLU's backward: `d = 0` where the ReLU's output `a ≤ 0`.
    pub fn mask_relu(d_output: &mut [f32], activation: &[f32]) => mask_relu_body
}

crate::multiversion! {
    /// [`mask_relu`] then [`add_backward_sums`] in one pass (the same bits), from
    /// `d_input` into `d_output` (in place, LLVM makes the mask a masked store,
    /// slow on AMD cores): the ReLU's backward (`activation` the ReLU's output),
    /// then `Σdy` into `d_beta` and `Σ dy·x̂` into `d_gamma`.
    #[allow(clippy::too_many_arguments)] // slices of one layer, named as in the paper
    pub fn mask_relu_and_backward_sums(
        columns: usize,
        d_input: &[f32],
        activation: &[f32],
        normalised: &[f32],
        d_output: &mut [f32],
        d_gamma: &mut [f32],
        d_beta: &mut [f32],
    ) => mask_relu_and_backward_sums_body
}

crate::multiversion! {
    #[allow(clippy::too_many_arguments)] // slices of one layer, named as in the paper
    /// [`backward_input`] from the products `z` instead of `x̂`, which it recomputes
    /// as [`normalise`] does (the same bits, one pass and one buffer less).
    pub fn backward_input_from_products(
        rows: usize,
        columns: usize,
        d_output: &[f32],
        z: &[f32],
        gamma: &[f32],
        statistics: &BatchStatistics,
        d_gamma: &[f32],
        d_beta: &[f32],
        d_input: &mut [f32],
    ) => backward_input_from_products_body
}

crate::multiversion! {
    #[allow(clippy::too_many_arguments)] // slices of one layer, named as in the paper
    /// `∂L/∂z` of a block from the batch's column sums `d_gamma`, `d_beta` over
    /// `rows` rows: `(γ/σ) · (dy − (Σdy + x̂·Σ(dy·x̂))/B)`.
    pub fn backward_input(
        rows: usize,
        columns: usize,
        d_output: &[f32],
        normalised: &[f32],
        gamma: &[f32],
        statistics: &BatchStatistics,
        d_gamma: &[f32],
        d_beta: &[f32],
        d_input: &mut [f32],
    ) => backward_input_body
}

/// Per-column batch statistics kept for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct BatchStatistics {
    /// Column means μ.
    pub mean: Vec<f32>,
    /// Column biased variances σ².
    pub variance: Vec<f32>,
    /// `1/√(σ² + ε)`.
    pub inverse_deviation: Vec<f32>,
}

#[inline(always)]
fn add_column_sums_body(columns: usize, z: &[f32], sums: &mut [f32]) {
    // z: rows × columns; sums: columns. Rows are added in order, one column per
    // lane, so the result does not depend on the vector width.
    let sums = &mut sums[..columns];
    for row in z.chunks_exact(columns) {
        for (sum, &value) in sums.iter_mut().zip(row) {
            *sum += value;
        }
    }
}

#[inline(always)]
fn add_squared_deviations_body(columns: usize, z: &[f32], mean: &[f32], sums: &mut [f32]) {
    // Second pass of the two-pass variance: deviations from the finished mean,
    // which stays accurate where Σz² − (Σz)²/B would cancel.
    let (sums, mean) = (&mut sums[..columns], &mean[..columns]);
    for row in z.chunks_exact(columns) {
        for ((sum, &value), &mean) in sums.iter_mut().zip(row).zip(mean) {
            let deviation = value - mean;
            *sum += deviation * deviation;
        }
    }
}

/// Turn summed statistics of `rows` rows (`mean` and `variance` hold the sums of
/// [`add_column_sums`] and [`add_squared_deviations`]) into means, biased
/// variances and `1/√(σ² + ε)`. The mean must be finalised (by [`finish_mean`])
/// before the squared deviations are summed.
pub fn finish_variance(rows: usize, statistics: &mut BatchStatistics) {
    // σ² = Σ(z − μ)²/B (biased, as the forward pass of Keras and PyTorch uses).
    let inverse_rows = 1.0 / rows as f32;
    statistics
        .variance
        .iter_mut()
        .for_each(|v| *v *= inverse_rows);
    // 1/√(σ² + ε) once per column: the per-row passes multiply by it.
    statistics.inverse_deviation.clear();
    statistics.inverse_deviation.extend(
        statistics
            .variance
            .iter()
            .map(|&v| 1.0 / (v + EPSILON).sqrt()),
    );
}

/// Divide summed column values by `rows` (the mean of [`add_column_sums`]).
pub fn finish_mean(rows: usize, mean: &mut [f32]) {
    let inverse_rows = 1.0 / rows as f32;
    mean.iter_mut().for_each(|m| *m *= inverse_rows);
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn normalise_body(
    columns: usize,
    z: &[f32],
    statistics: &BatchStatistics,
    gamma: &[f32],
    beta: &[f32],
    normalised: &mut [f32],
    output: &mut [f32],
    relu: bool,
) {
    // Slices of exactly `columns` values: the inner loops carry no bounds checks
    // and vectorise.
    let mean = &statistics.mean[..columns];
    let inverse_deviation = &statistics.inverse_deviation[..columns];
    let (gamma, beta) = (&gamma[..columns], &beta[..columns]);
    for ((row, x_hat), y) in z
        .chunks_exact(columns)
        .zip(normalised.chunks_exact_mut(columns))
        .zip(output.chunks_exact_mut(columns))
    {
        for (((((value, x_hat), y), mean), inverse), (gamma, beta)) in row
            .iter()
            .zip(x_hat.iter_mut())
            .zip(y.iter_mut())
            .zip(mean)
            .zip(inverse_deviation)
            .zip(gamma.iter().zip(beta))
        {
            // x̂ = (z − μ)/√(σ² + ε), then y = γ x̂ + β (no fused multiply–add:
            // the AVX2 and baseline builds must give the same bits).
            let normal = (value - mean) * inverse;
            *x_hat = normal;
            let scaled = gamma * normal + beta;
            *y = if relu { scaled.max(0.0) } else { scaled };
        }
    }
}

#[allow(clippy::too_many_arguments)] // slices of one layer, named as in the paper
/// Training-mode forward: fills `normalised` (x̂) and `output` (`γ x̂ + β`), both
/// `rows × columns`, and `statistics`.
pub fn forward_train(
    rows: usize,
    columns: usize,
    z: &[f32],
    gamma: &[f32],
    beta: &[f32],
    normalised: &mut [f32],
    output: &mut [f32],
    statistics: &mut BatchStatistics,
) {
    // z, normalised, output: rows × columns; statistics: one value per column.
    let z = &z[..rows * columns];
    statistics.mean.clear();
    statistics.mean.resize(columns, 0.0);
    statistics.variance.clear();
    statistics.variance.resize(columns, 0.0);
    // μ = Σz/B first, then Σ(z − μ)² about it (two passes).
    add_column_sums(columns, z, &mut statistics.mean);
    finish_mean(rows, &mut statistics.mean);
    add_squared_deviations(columns, z, &statistics.mean, &mut statistics.variance);
    finish_variance(rows, statistics);
    normalise(
        columns, z, statistics, gamma, beta, normalised, output, false,
    );
}

/// Move the running statistics toward this batch's (`rows ≥ 2`).
pub fn update_running(
    rows: usize,
    statistics: &BatchStatistics,
    running_mean: &mut [f32],
    running_variance: &mut [f32],
) {
    // Bessel's correction B/(B − 1): the running variance estimates the
    // population's, which inference divides by.
    let unbias = rows as f32 / (rows.max(2) - 1) as f32;
    for j in 0..running_mean.len() {
        // r ← r + m (s − r) = (1 − m) r + m s.
        running_mean[j] += MOMENTUM * (statistics.mean[j] - running_mean[j]);
        running_variance[j] += MOMENTUM * (statistics.variance[j] * unbias - running_variance[j]);
    }
}

#[inline(always)]
fn add_backward_sums_body(
    columns: usize,
    d_output: &[f32],
    normalised: &[f32],
    d_gamma: &mut [f32],
    d_beta: &mut [f32],
) {
    let (d_gamma, d_beta) = (&mut d_gamma[..columns], &mut d_beta[..columns]);
    for (dy, x_hat) in d_output
        .chunks_exact(columns)
        .zip(normalised.chunks_exact(columns))
    {
        for (((dy, x_hat), d_gamma), d_beta) in dy
            .iter()
            .zip(x_hat)
            .zip(d_gamma.iter_mut())
            .zip(d_beta.iter_mut())
        {
            // ∂L/∂β = Σdy and ∂L/∂γ = Σ dy·x̂ over the block's rows.
            *d_beta += dy;
            *d_gamma += dy * x_hat;
        }
    }
}

#[inline(always)]
fn mask_relu_body(d_output: &mut [f32], activation: &[f32]) {
    for (d, &a) in d_output.iter_mut().zip(activation) {
        *d = masked(*d, a);
    }
}

/// `d` where `a > 0`, else `+0.0`: a bit mask, not a select (LLVM turns the select
/// into masked stores, which are slow on AMD cores); the same bits.
#[inline(always)]
fn masked(d: f32, a: f32) -> f32 {
    let keep = if a > 0.0 { u32::MAX } else { 0 };
    f32::from_bits(d.to_bits() & keep)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn mask_relu_and_backward_sums_body(
    columns: usize,
    d_input: &[f32],
    activation: &[f32],
    normalised: &[f32],
    d_output: &mut [f32],
    d_gamma: &mut [f32],
    d_beta: &mut [f32],
) {
    let (d_gamma, d_beta) = (&mut d_gamma[..columns], &mut d_beta[..columns]);
    for (((dy, d_in), a), x_hat) in d_output
        .chunks_exact_mut(columns)
        .zip(d_input.chunks_exact(columns))
        .zip(activation.chunks_exact(columns))
        .zip(normalised.chunks_exact(columns))
    {
        for (((((dy, &d_in), &a), x_hat), d_gamma), d_beta) in dy
            .iter_mut()
            .zip(d_in)
            .zip(a)
            .zip(x_hat)
            .zip(d_gamma.iter_mut())
            .zip(d_beta.iter_mut())
        {
            // ReLU's backward (a = 0 where the input was ≤ 0), then the sums.
            let d = masked(d_in, a);
            *dy = d;
            *d_beta += d;
            *d_gamma += d * x_hat;
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn backward_input_body(
    rows: usize,
    columns: usize,
    d_output: &[f32],
    normalised: &[f32],
    gamma: &[f32],
    statistics: &BatchStatistics,
    d_gamma: &[f32],
    d_beta: &[f32],
    d_input: &mut [f32],
) {
    // Per column: γ/σ, the factor every row's ∂z carries. Σdy and Σdy·x̂ are the
    // whole batch's (`rows` = B), summed before this per-block pass.
    let inverse_rows = 1.0 / rows as f32;
    let scale: Vec<f32> = (0..columns)
        .map(|j| gamma[j] * statistics.inverse_deviation[j])
        .collect();
    let (d_gamma, d_beta) = (&d_gamma[..columns], &d_beta[..columns]);
    for ((dy, x_hat), dz) in d_output
        .chunks_exact(columns)
        .zip(normalised.chunks_exact(columns))
        .zip(d_input.chunks_exact_mut(columns))
    {
        for (((((dz, dy), x_hat), scale), d_gamma), d_beta) in dz
            .iter_mut()
            .zip(dy)
            .zip(x_hat)
            .zip(&scale)
            .zip(d_gamma)
            .zip(d_beta)
        {
            // ∂z = (γ/σ)·(dy − (Σdy + x̂·Σdy·x̂)/B): the direct path minus the
            // paths through μ and σ².
            *dz = scale * (dy - (d_beta + x_hat * d_gamma) * inverse_rows);
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn backward_input_from_products_body(
    rows: usize,
    columns: usize,
    d_output: &[f32],
    z: &[f32],
    gamma: &[f32],
    statistics: &BatchStatistics,
    d_gamma: &[f32],
    d_beta: &[f32],
    d_input: &mut [f32],
) {
    // Per column: γ/σ, the factor every row's ∂z carries. Σdy and Σdy·x̂ are the
    // whole batch's (`rows` = B), summed before this per-block pass.
    let inverse_rows = 1.0 / rows as f32;
    let scale: Vec<f32> = (0..columns)
        .map(|j| gamma[j] * statistics.inverse_deviation[j])
        .collect();
    let (d_gamma, d_beta) = (&d_gamma[..columns], &d_beta[..columns]);
    let mean = &statistics.mean[..columns];
    let inverse_deviation = &statistics.inverse_deviation[..columns];
    for ((dy, z), dz) in d_output
        .chunks_exact(columns)
        .zip(z.chunks_exact(columns))
        .zip(d_input.chunks_exact_mut(columns))
    {
        for ((((dz, dy), value), (mean, inverse)), ((scale, d_gamma), d_beta)) in dz
            .iter_mut()
            .zip(dy)
            .zip(z)
            .zip(mean.iter().zip(inverse_deviation))
            .zip(scale.iter().zip(d_gamma).zip(d_beta))
        {
            // x̂ exactly as `normalise` computes it.
            let x_hat = (value - mean) * inverse;
            // ∂z = (γ/σ)·(dy − (Σdy + x̂·Σdy·x̂)/B): the direct path minus the
            // paths through μ and σ².
            *dz = scale * (dy - (d_beta + x_hat * d_gamma) * inverse_rows);
        }
    }
}

#[allow(clippy::too_many_arguments)] // slices of one layer, named as in the paper
/// Backward pass: from `d_output` (∂L/∂y) fill `d_input` (∂L/∂z) and accumulate
/// nothing — `d_gamma`, `d_beta` are overwritten.
///
/// `∂L/∂z = (γ/σ)/B · (B·dy − Σdy − x̂·Σ(dy·x̂))`, column by column.
pub fn backward(
    rows: usize,
    columns: usize,
    d_output: &[f32],
    normalised: &[f32],
    gamma: &[f32],
    statistics: &BatchStatistics,
    d_input: &mut [f32],
    d_gamma: &mut [f32],
    d_beta: &mut [f32],
) {
    // d_output, normalised, d_input: rows × columns. The column sums first (they
    // are ∂γ and ∂β, and the input gradient needs them), then ∂z row by row.
    d_gamma[..columns].iter_mut().for_each(|g| *g = 0.0);
    d_beta[..columns].iter_mut().for_each(|b| *b = 0.0);
    let d_output = &d_output[..rows * columns];
    add_backward_sums(
        columns,
        d_output,
        normalised,
        &mut d_gamma[..columns],
        &mut d_beta[..columns],
    );
    backward_input(
        rows,
        columns,
        d_output,
        normalised,
        gamma,
        statistics,
        &d_gamma[..columns],
        &d_beta[..columns],
        d_input,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Loss L = Σ c ⊙ BN(z) for a fixed weight matrix c, in f64 by definition.
    fn loss(rows: usize, columns: usize, z: &[f64], gamma: &[f64], beta: &[f64], c: &[f64]) -> f64 {
        let mut total = 0.0;
        for j in 0..columns {
            let mean = (0..rows).map(|i| z[i * columns + j]).sum::<f64>() / rows as f64;
            let variance = (0..rows)
                .map(|i| (z[i * columns + j] - mean).powi(2))
                .sum::<f64>()
                / rows as f64;
            for i in 0..rows {
                let normal = (z[i * columns + j] - mean) / (variance + EPSILON as f64).sqrt();
                total += c[i * columns + j] * (gamma[j] * normal + beta[j]);
            }
        }
        total
    }

    #[test]
    fn backward_matches_central_differences() {
        let (rows, columns) = (5, 3);
        let z: Vec<f64> = (0..rows * columns)
            .map(|i| ((i * 7 % 11) as f64) * 0.3 - 1.0)
            .collect();
        let gamma = vec![0.7, -1.3, 2.0];
        let beta = vec![0.1, 0.2, -0.3];
        let c: Vec<f64> = (0..rows * columns)
            .map(|i| ((i * 5 % 13) as f64) * 0.2 - 1.1)
            .collect();
        let to32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let (z32, g32, b32, c32) = (to32(&z), to32(&gamma), to32(&beta), to32(&c));
        let mut normalised = vec![0.0; rows * columns];
        let mut output = vec![0.0; rows * columns];
        let mut statistics = BatchStatistics::default();
        forward_train(
            rows,
            columns,
            &z32,
            &g32,
            &b32,
            &mut normalised,
            &mut output,
            &mut statistics,
        );
        let mut d_input = vec![0.0; rows * columns];
        let (mut d_gamma, mut d_beta) = (vec![0.0; columns], vec![0.0; columns]);
        backward(
            rows,
            columns,
            &c32,
            &normalised,
            &g32,
            &statistics,
            &mut d_input,
            &mut d_gamma,
            &mut d_beta,
        );
        let h = 1e-5;
        for index in 0..rows * columns {
            let (mut plus, mut minus) = (z.clone(), z.clone());
            plus[index] += h;
            minus[index] -= h;
            let numeric = (loss(rows, columns, &plus, &gamma, &beta, &c)
                - loss(rows, columns, &minus, &gamma, &beta, &c))
                / (2.0 * h);
            assert!(
                (numeric - d_input[index] as f64).abs() < 1e-3,
                "dz[{index}]: {numeric} vs {}",
                d_input[index]
            );
        }
        for j in 0..columns {
            let (mut plus, mut minus) = (gamma.clone(), gamma.clone());
            plus[j] += h;
            minus[j] -= h;
            let numeric = (loss(rows, columns, &z, &plus, &beta, &c)
                - loss(rows, columns, &z, &minus, &beta, &c))
                / (2.0 * h);
            assert!((numeric - d_gamma[j] as f64).abs() < 1e-3);
            let (mut plus, mut minus) = (beta.clone(), beta.clone());
            plus[j] += h;
            minus[j] -= h;
            let numeric = (loss(rows, columns, &z, &gamma, &plus, &c)
                - loss(rows, columns, &z, &gamma, &minus, &c))
                / (2.0 * h);
            assert!((numeric - d_beta[j] as f64).abs() < 1e-3);
        }
    }

    #[test]
    fn zero_variance_batch_stays_finite() {
        // Every row equal (and a batch of one): σ² = 0, x̂ = 0, output = β.
        for rows in [1usize, 4] {
            let z = vec![3.0f32; rows * 2];
            let mut normalised = vec![0.0; rows * 2];
            let mut output = vec![0.0; rows * 2];
            let mut statistics = BatchStatistics::default();
            forward_train(
                rows,
                2,
                &z,
                &[1.0, 2.0],
                &[0.5, -0.5],
                &mut normalised,
                &mut output,
                &mut statistics,
            );
            assert!(normalised.iter().all(|&x| x == 0.0));
            assert_eq!(&output[..2], &[0.5, -0.5]);
            let mut d_input = vec![0.0; rows * 2];
            let (mut dg, mut db) = (vec![0.0; 2], vec![0.0; 2]);
            backward(
                rows,
                2,
                &vec![1.0; rows * 2],
                &normalised,
                &[1.0, 2.0],
                &statistics,
                &mut d_input,
                &mut dg,
                &mut db,
            );
            assert!(d_input.iter().all(|x| x.is_finite()));
            let (mut mean, mut variance) = (vec![0.0; 2], vec![1.0; 2]);
            update_running(rows, &statistics, &mut mean, &mut variance);
            assert!(mean.iter().chain(&variance).all(|x| x.is_finite()));
        }
    }

    #[test]
    fn running_statistics_follow_the_momentum_rule() {
        let z = [1.0f32, 3.0];
        let mut normalised = [0.0; 2];
        let mut output = [0.0; 2];
        let mut statistics = BatchStatistics::default();
        forward_train(
            2,
            1,
            &z,
            &[1.0],
            &[0.0],
            &mut normalised,
            &mut output,
            &mut statistics,
        );
        let (mut mean, mut variance) = ([0.0f32], [1.0f32]);
        update_running(2, &statistics, &mut mean, &mut variance);
        // Batch mean 2, biased variance 1, unbiased 2.
        assert!((mean[0] - 0.02).abs() < 1e-7);
        assert!((variance[0] - (0.99 + 0.02)).abs() < 1e-6);
    }

    /// Every pass of the layer on one block, its outputs as bits.
    fn every_pass(rows: usize, columns: usize) -> Vec<u32> {
        let value = |i: usize, salt: usize| ((i * 7919 + salt * 104729) % 997) as f32 / 331.0 - 1.4;
        let z: Vec<f32> = (0..rows * columns).map(|i| value(i, 1)).collect();
        let d_output: Vec<f32> = (0..rows * columns).map(|i| value(i, 2)).collect();
        let gamma: Vec<f32> = (0..columns).map(|j| 0.5 + value(j, 3)).collect();
        let beta: Vec<f32> = (0..columns).map(|j| value(j, 4)).collect();
        let (mut normalised, mut output) = (vec![0.0; rows * columns], vec![0.0; rows * columns]);
        let mut statistics = BatchStatistics::default();
        forward_train(
            rows,
            columns,
            &z,
            &gamma,
            &beta,
            &mut normalised,
            &mut output,
            &mut statistics,
        );
        let mut relu = vec![0.0; rows * columns];
        normalise(
            columns,
            &z,
            &statistics,
            &gamma,
            &beta,
            &mut normalised,
            &mut relu,
            true,
        );
        let (mut d_input, mut d_gamma, mut d_beta) = (
            vec![0.0; rows * columns],
            vec![0.0; columns],
            vec![0.0; columns],
        );
        backward(
            rows,
            columns,
            &d_output,
            &normalised,
            &gamma,
            &statistics,
            &mut d_input,
            &mut d_gamma,
            &mut d_beta,
        );
        let mut masked_output = vec![0.0; rows * columns];
        let (mut masked_gamma, mut masked_beta) = (vec![0.0; columns], vec![0.0; columns]);
        mask_relu_and_backward_sums(
            columns,
            &d_output,
            &relu,
            &normalised,
            &mut masked_output,
            &mut masked_gamma,
            &mut masked_beta,
        );
        let mut from_products = vec![0.0; rows * columns];
        backward_input_from_products(
            rows,
            columns,
            &masked_output,
            &z,
            &gamma,
            &statistics,
            &masked_gamma,
            &masked_beta,
            &mut from_products,
        );
        let mut relu_in_place = d_output.clone();
        mask_relu(&mut relu_in_place, &relu);
        [
            &output,
            &relu,
            &normalised,
            &statistics.variance,
            &statistics.inverse_deviation,
            &d_input,
            &d_gamma,
            &d_beta,
            &masked_output,
            &masked_gamma,
            &from_products,
            &relu_in_place,
        ]
        .iter()
        .flat_map(|values| values.iter().map(|v| v.to_bits()))
        .collect()
    }

    #[test]
    fn every_instruction_set_level_gives_the_same_bits() {
        use crate::support::isa::{available_levels, with_isa, Isa};
        for (rows, columns) in [(1, 1), (7, 3), (64, 64), (33, 128)] {
            let baseline = with_isa(Isa::Baseline, || every_pass(rows, columns));
            for level in available_levels() {
                let got = with_isa(level, || every_pass(rows, columns));
                assert!(got == baseline, "{level:?}, {rows}×{columns}");
            }
        }
    }
}
