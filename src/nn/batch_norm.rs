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

/// ε added to the variance.
pub const EPSILON: f32 = 1e-5;
/// Weight of the batch statistics in the running averages.
pub const MOMENTUM: f32 = 0.01;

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
    let inverse_rows = 1.0 / rows as f32;
    statistics.mean.clear();
    statistics.mean.resize(columns, 0.0);
    statistics.variance.clear();
    statistics.variance.resize(columns, 0.0);
    // Pass 1: column means.
    for row in z[..rows * columns].chunks_exact(columns) {
        for (sum, &value) in statistics.mean.iter_mut().zip(row) {
            *sum += value;
        }
    }
    statistics.mean.iter_mut().for_each(|m| *m *= inverse_rows);
    // Pass 2: squared deviations from the mean (no cancellation).
    for row in z[..rows * columns].chunks_exact(columns) {
        for ((sum, &value), &mean) in statistics
            .variance
            .iter_mut()
            .zip(row)
            .zip(&statistics.mean)
        {
            let deviation = value - mean;
            *sum += deviation * deviation;
        }
    }
    statistics
        .variance
        .iter_mut()
        .for_each(|v| *v *= inverse_rows);
    statistics.inverse_deviation.clear();
    statistics.inverse_deviation.extend(
        statistics
            .variance
            .iter()
            .map(|&v| 1.0 / (v + EPSILON).sqrt()),
    );
    // Normalise, scale and shift.
    for ((row, x_hat), y) in z[..rows * columns]
        .chunks_exact(columns)
        .zip(normalised.chunks_exact_mut(columns))
        .zip(output.chunks_exact_mut(columns))
    {
        for j in 0..columns {
            let normal = (row[j] - statistics.mean[j]) * statistics.inverse_deviation[j];
            x_hat[j] = normal;
            y[j] = gamma[j] * normal + beta[j];
        }
    }
}

/// Move the running statistics toward this batch's (`rows ≥ 2`).
pub fn update_running(
    rows: usize,
    statistics: &BatchStatistics,
    running_mean: &mut [f32],
    running_variance: &mut [f32],
) {
    let unbias = rows as f32 / (rows.max(2) - 1) as f32;
    for j in 0..running_mean.len() {
        running_mean[j] += MOMENTUM * (statistics.mean[j] - running_mean[j]);
        running_variance[j] += MOMENTUM * (statistics.variance[j] * unbias - running_variance[j]);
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
    d_gamma[..columns].iter_mut().for_each(|g| *g = 0.0);
    d_beta[..columns].iter_mut().for_each(|b| *b = 0.0);
    for (dy, x_hat) in d_output[..rows * columns]
        .chunks_exact(columns)
        .zip(normalised.chunks_exact(columns))
    {
        for j in 0..columns {
            d_beta[j] += dy[j];
            d_gamma[j] += dy[j] * x_hat[j];
        }
    }
    let inverse_rows = 1.0 / rows as f32;
    let scale: Vec<f32> = (0..columns)
        .map(|j| gamma[j] * statistics.inverse_deviation[j])
        .collect();
    for ((dy, x_hat), dz) in d_output[..rows * columns]
        .chunks_exact(columns)
        .zip(normalised.chunks_exact(columns))
        .zip(d_input.chunks_exact_mut(columns))
    {
        for j in 0..columns {
            dz[j] = scale[j] * (dy[j] - (d_beta[j] + x_hat[j] * d_gamma[j]) * inverse_rows);
        }
    }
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
}
