//! The thesis's parameterisations of a raw ray row: `raw` (the row as it is) and
//! `spherical` (`p` and the direction's polar angles), each with its
//! vector–Jacobian product with respect to the row.
//!
//! A raw row is [`Ray::ROW`](crate::geometry::Ray::ROW) = 6 floats `p.x, p.y, p.z, ω.x, ω.y, ω.z` (the dataset
//! layout, in the normalised scene frame); `ω` is a unit vector in every row the
//! sampler and the renderer make.

use crate::geometry::Ray;

/// Width of the spherical encoding `(p, θ, φ)`.
pub const SPHERICAL_WIDTH: usize = 5;

/// `(p, θ, φ)` of every row: `θ = acos ω.z ∈ [0, π]`, `φ = atan2(ω.y, ω.x) ∈ (−π, π]`.
/// `raw` is `n × 6`, `out` `n × 5`.
pub fn encode_spherical(raw: &[f32], out: &mut [f32]) {
    for (row, encoded) in raw
        .chunks_exact(Ray::ROW)
        .zip(out.chunks_exact_mut(SPHERICAL_WIDTH))
    {
        encoded[..3].copy_from_slice(&row[..3]);
        // Clamp guards acos against |ω.z| a rounding error above 1.
        encoded[3] = row[5].clamp(-1.0, 1.0).acos();
        encoded[4] = row[4].atan2(row[3]);
    }
}

/// Add `∂L/∂raw` to `d_raw` (`n × 6`) from `∂L/∂(p, θ, φ)` in `d_out` (`n × 5`):
/// `∂θ/∂ω.z = −1/√(1 − ω.z²)`, `∂φ/∂ω.x = −ω.y/ρ²`, `∂φ/∂ω.y = ω.x/ρ²` with
/// `ρ² = ω.x² + ω.y²`. Undefined (left out) at the poles, where φ is.
pub fn backward_spherical(raw: &[f32], d_out: &[f32], d_raw: &mut [f32]) {
    for ((row, d), d_row) in raw
        .chunks_exact(Ray::ROW)
        .zip(d_out.chunks_exact(SPHERICAL_WIDTH))
        .zip(d_raw.chunks_exact_mut(Ray::ROW))
    {
        // p passes through.
        for axis in 0..3 {
            d_row[axis] += d[axis];
        }
        let (x, y, z) = (row[3], row[4], row[5]);
        let sine_squared = 1.0 - z * z;
        if sine_squared > 0.0 {
            d_row[5] -= d[3] / sine_squared.sqrt();
        }
        let rho_squared = x * x + y * y;
        if rho_squared > 0.0 {
            d_row[3] -= d[4] * y / rho_squared;
            d_row[4] += d[4] * x / rho_squared;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spherical_angles_invert_to_the_direction() {
        let directions = [
            [0.0f32, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
            [-0.6, 0.0, 0.8],
            [0.36, -0.48, 0.8],
        ];
        for direction in directions {
            let raw = [1.0, 2.0, 3.0, direction[0], direction[1], direction[2]];
            let mut encoded = [0.0f32; 5];
            encode_spherical(&raw, &mut encoded);
            assert_eq!(&encoded[..3], &[1.0, 2.0, 3.0]);
            let (theta, phi) = (encoded[3], encoded[4]);
            let back = [
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            ];
            for axis in 0..3 {
                assert!((back[axis] - direction[axis]).abs() < 1e-6, "{direction:?}");
            }
        }
    }
}
