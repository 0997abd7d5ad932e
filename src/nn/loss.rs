//! Binary cross-entropy from logits, in the stable form.
//!
//! For a logit `z` and label `y ∈ {0, 1}`: `ℓ = max(z, 0) − z·y + log1p(exp(−|z|))`
//! (equal to `−y log σ(z) − (1 − y) log(1 − σ(z))`, with no overflow for any finite
//! `z`), and `∂ℓ/∂z = σ(z) − y`.

/// Logistic sigmoid `1/(1 + e^{−z})`, without overflow on either side.
#[inline]
pub fn sigmoid(z: f32) -> f32 {
    // Exponentiate −|z| only: e^{−z} for z ≥ 0, e^{z}/(1 + e^{z}) below.
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

/// `ℓ(z, y)` in the stable form.
#[inline]
pub fn binary_cross_entropy(z: f32, y: f32) -> f32 {
    // −y log σ(z) − (1 − y) log(1 − σ(z)) = log(1 + e^z) − z·y, and
    // log(1 + e^z) = max(z, 0) + log1p(e^−|z|): the exponent is never positive.
    z.max(0.0) - z * y + (-z.abs()).exp().ln_1p()
}

/// Mean loss over the batch (accumulated in f64); `gradient[i] = (σ(zᵢ) − yᵢ)/n`,
/// the gradient of that mean.
pub fn mean_loss_and_gradient(logits: &[f32], labels: &[f32], gradient: &mut [f32]) -> f64 {
    let scale = 1.0 / logits.len() as f32;
    loss_sum_and_gradient(logits, labels, gradient, scale) / logits.len() as f64
}

/// Summed loss of these rows (accumulated in f64) and `gradient[i] = (σ(zᵢ) − yᵢ)·scale`:
/// with `scale = 1/B`, a block's share of the gradient of a `B`-row batch's mean loss.
pub fn loss_sum_and_gradient(
    logits: &[f32],
    labels: &[f32],
    gradient: &mut [f32],
    scale: f32,
) -> f64 {
    // Losses summed in f64 (a batch of millions loses no rows to rounding);
    // ∂ℓ/∂z = σ(z) − y, scaled by the caller's 1/B.
    let mut total = 0.0f64;
    for ((&z, &y), g) in logits.iter().zip(labels).zip(gradient.iter_mut()) {
        total += binary_cross_entropy(z, y) as f64;
        *g = (sigmoid(z) - y) * scale;
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_textbook_form_where_that_is_accurate() {
        for &z in &[-5.0f64, -0.3, 0.0, 0.7, 4.0] {
            for &y in &[0.0f64, 1.0] {
                let s = 1.0 / (1.0 + (-z).exp());
                let textbook = -y * s.ln() - (1.0 - y) * (1.0 - s).ln();
                assert!((binary_cross_entropy(z as f32, y as f32) as f64 - textbook).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn gradient_matches_central_differences() {
        let h = 1e-3f64;
        for &z in &[-3.0f64, -0.5, 0.0, 0.25, 2.0] {
            for &y in &[0.0f32, 1.0] {
                let f = |z: f64| z.max(0.0) - z * y as f64 + (-z.abs()).exp().ln_1p();
                let numeric = (f(z + h) - f(z - h)) / (2.0 * h);
                let mut g = [0.0f32];
                mean_loss_and_gradient(&[z as f32], &[y], &mut g);
                assert!((numeric - g[0] as f64).abs() < 1e-5, "z {z} y {y}");
            }
        }
    }

    #[test]
    fn logits_of_plus_minus_one_hundred_are_finite() {
        let logits = [100.0f32, -100.0, 100.0, -100.0, 1e30, -1e30];
        let labels = [1.0f32, 0.0, 0.0, 1.0, 0.0, 1.0];
        let mut gradient = [0.0f32; 6];
        let loss = mean_loss_and_gradient(&logits, &labels, &mut gradient);
        assert!(loss.is_finite());
        assert!(gradient.iter().all(|g| g.is_finite()));
        // Confidently right: ~0 loss; confidently wrong: loss ≈ |z|.
        assert!(binary_cross_entropy(100.0, 1.0) < 1e-30);
        assert!((binary_cross_entropy(100.0, 0.0) - 100.0).abs() < 1e-4);
        assert!((binary_cross_entropy(-100.0, 1.0) - 100.0).abs() < 1e-4);
        assert!(sigmoid(-100.0) > 0.0);
    }
}
