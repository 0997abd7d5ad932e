//! The chord encoding: where a ray's line enters and leaves the object's
//! bounding sphere (after RayDF's two-sphere input and NIF's box entry/exit).
//!
//! Contract. For a raw row `(p, ω)` and the bounding sphere of radius `r` centred
//! at the origin, let `u = ω/|ω|`, `s = p·u` and `c = p − s·u`, the point of the
//! line nearest the centre. When `|c| < r` the line crosses the sphere at
//! `c ∓ h·u`, `h = √(r² − |c|²)`; these two points divided by `r` (unit-sphere
//! coordinates, so every value lies in [−1, 1]) are the encoding's 6 floats. They
//! depend on the line alone, so every ray along one line — from either end, from
//! any starting point — gets the same input up to rounding: visibility of an
//! Algorithm-1 ray, which starts outside the sphere and points into it, is a
//! property of its line, and the encoding drops the two redundant dimensions of
//! `(p, ω)`.
//!
//! Canonical order: the first point is the one with the larger `z` (ties: larger
//! `y`, then larger `x`), so a segment and its reverse get the same input. For the
//! renderer's shadow segments, which run between a receiver below and a light
//! above, the order is the upper point first.
//!
//! A line that misses the sphere (`|c| ≥ r`; such rows never reach the network in
//! rendering, but the naive sampler makes them) gets the degenerate chord at the
//! sphere point nearest to it: both points `c/|c|`. It is the limit of the chord
//! as the line moves out through tangency, so the encoding is continuous there.
//!
//! Numerics: `c` is computed directly rather than from `r² − |p|² + s²`, which
//! cancels catastrophically at `|p| ≈ r_max = 7`.

use crate::geometry::Ray;
use glam::Vec3;

/// Width of the chord encoding.
pub const CHORD_WIDTH: usize = 6;

/// One row's line against the sphere: what both the encoding and its backward
/// pass need.
#[derive(Clone, Copy, Debug)]
struct Line {
    p: Vec3,
    /// `|ω|`.
    length: f32,
    /// `ω/|ω|`.
    u: Vec3,
    /// `p·u`.
    s: f32,
    /// The line's point nearest the centre.
    c: Vec3,
    /// Half the chord length `√(r² − |c|²)`; `None` when the line misses.
    half: Option<f32>,
}

impl Line {
    fn of(row: &[f32], radius: f32) -> Line {
        let p = Vec3::new(row[0], row[1], row[2]);
        let omega = Vec3::new(row[3], row[4], row[5]);
        // Unit direction and the foot of the perpendicular from the centre.
        let length = omega.length();
        let u = omega / length;
        let s = p.dot(u);
        let c = p - s * u;
        let gap = radius * radius - c.length_squared();
        Line {
            p,
            length,
            u,
            s,
            c,
            half: (gap > 0.0).then(|| gap.sqrt()),
        }
    }

    /// The point with sign `sigma` (−1: entry `c − h·u`, +1: exit `c + h·u`), in
    /// the scene frame.
    fn point(&self, sigma: f32, radius: f32) -> Vec3 {
        match self.half {
            Some(half) => self.c + (sigma * half) * self.u,
            // Missed: the sphere point nearest the line, for both.
            None => self.c * (radius / self.c.length()),
        }
    }
}

/// `true` when `a` comes before `b` in the canonical order (larger z, then y, x).
fn precedes(a: Vec3, b: Vec3) -> bool {
    (a.z, a.y, a.x) > (b.z, b.y, b.x)
}

/// The signs `(σ_first, σ_second)` of the two points in canonical order.
fn order(line: &Line, radius: f32) -> (f32, f32) {
    let (entry, exit) = (line.point(-1.0, radius), line.point(1.0, radius));
    if precedes(exit, entry) {
        (1.0, -1.0)
    } else {
        (-1.0, 1.0)
    }
}

/// The two chord points of one raw row in canonical order, in unit-sphere
/// coordinates (divided by `radius`).
pub fn chord_points(row: &[f32], radius: f32) -> [Vec3; 2] {
    let line = Line::of(row, radius);
    let (first, second) = order(&line, radius);
    let scale = 1.0 / radius;
    [
        line.point(first, radius) * scale,
        line.point(second, radius) * scale,
    ]
}

/// The chord encoding of every row: `raw` `n × 6` → `out` `n × 6`.
pub fn encode_chord(raw: &[f32], radius: f32, out: &mut [f32]) {
    for (row, encoded) in raw
        .chunks_exact(Ray::ROW)
        .zip(out.chunks_exact_mut(CHORD_WIDTH))
    {
        let [first, second] = chord_points(row, radius);
        encoded[..3].copy_from_slice(&first.to_array());
        encoded[3..].copy_from_slice(&second.to_array());
    }
}

/// Add `∂L/∂raw` to `d_raw` (`n × 6`) from `∂L/∂chord` in `d_out` (`n × 6`): the
/// vector–Jacobian product of [`encode_chord`], the canonical order held fixed
/// (it is piecewise constant). Undefined at tangency (`h = 0`), where the chord's
/// derivative is infinite; such rows are left out.
pub fn backward_chord(raw: &[f32], radius: f32, d_out: &[f32], d_raw: &mut [f32]) {
    for ((row, d), d_row) in raw
        .chunks_exact(Ray::ROW)
        .zip(d_out.chunks_exact(CHORD_WIDTH))
        .zip(d_raw.chunks_exact_mut(Ray::ROW))
    {
        let line = Line::of(row, radius);
        if line.half == Some(0.0) {
            continue;
        }
        let (first, second) = order(&line, radius);
        let (mut d_p, mut d_omega) = (Vec3::ZERO, Vec3::ZERO);
        for (sigma, g) in [(first, &d[..3]), (second, &d[3..])] {
            // The output is x/r: ∂L/∂x = g/r.
            let g = Vec3::new(g[0], g[1], g[2]) / radius;
            let (p_term, omega_term) = point_backward(&line, sigma, g, radius);
            d_p += p_term;
            d_omega += omega_term;
        }
        for axis in 0..3 {
            d_row[axis] += d_p[axis];
            d_row[3 + axis] += d_omega[axis];
        }
    }
}

/// `(∂L/∂p, ∂L/∂ω)` through one chord point `x` (sign `sigma`) given `g = ∂L/∂x`.
///
/// With `c = p − s·u`, `s = p·u`, `u = ω/|ω|`: a crossing point is `x = c + σh·u`,
/// `h = √(r² − |c|²)`, so `g·dx = k·dc + σh·g·du` with `k = g − σ(g·u/h)·c`; a
/// missed line's point is `x = r·c/|c|`, so `g·dx = k·dc` with
/// `k = r(g − (g·ĉ)ĉ)/|c|`. Then `k·dc = (k − (k·u)u)·dp − ((k·u)p + s·k)·du` and
/// `du = (I − uuᵀ)dω/|ω|`.
fn point_backward(line: &Line, sigma: f32, g: Vec3, radius: f32) -> (Vec3, Vec3) {
    let Line {
        p,
        length,
        u,
        s,
        c,
        half,
    } = *line;
    // k = ∂L/∂c, and what the point adds directly through u (crossing lines only).
    let (k, direct_u) = match half {
        Some(half) => (g - (sigma * g.dot(u) / half) * c, (sigma * half) * g),
        None => {
            let distance = c.length();
            let unit = c / distance;
            ((radius / distance) * (g - g.dot(unit) * unit), Vec3::ZERO)
        }
    };
    // Through c = p − (p·u)u into p and u.
    let k_along = k.dot(u);
    let d_p = k - k_along * u;
    let d_u = direct_u - k_along * p - s * k;
    // Through u = ω/|ω|: the projector onto the plane normal to u, over |ω|.
    let d_omega = (d_u - d_u.dot(u) * u) / length;
    (d_p, d_omega)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

    /// Rows from points in the shell 1.2 < |p| < 6 toward the unit sphere.
    fn rows(count: usize, seed: u64) -> Vec<f32> {
        let mut rng = stream(seed, Domain::Validation, 3);
        let mut raw = Vec::with_capacity(count * 6);
        while raw.len() < count * 6 {
            let p = Vec3::new(
                12.0 * uniform_f32(&mut rng) - 6.0,
                12.0 * uniform_f32(&mut rng) - 6.0,
                12.0 * uniform_f32(&mut rng) - 6.0,
            );
            if !(1.2..6.0).contains(&p.length()) {
                continue;
            }
            let target = Vec3::new(
                1.6 * uniform_f32(&mut rng) - 0.8,
                1.6 * uniform_f32(&mut rng) - 0.8,
                1.6 * uniform_f32(&mut rng) - 0.8,
            );
            let omega = (target - p).normalize();
            raw.extend_from_slice(&[p.x, p.y, p.z, omega.x, omega.y, omega.z]);
        }
        raw
    }

    #[test]
    fn a_segment_and_its_reverse_get_the_same_input() {
        let raw = rows(2000, 1);
        let mut reversed = Vec::with_capacity(raw.len());
        let mut rng = stream(2, Domain::Validation, 4);
        for row in raw.chunks_exact(6) {
            // The other end: a point past the sphere on the same line, looking back.
            let p = Vec3::new(row[0], row[1], row[2]);
            let omega = Vec3::new(row[3], row[4], row[5]);
            let end = p + (2.0 * p.length() + 3.0 * uniform_f32(&mut rng)) * omega;
            reversed.extend_from_slice(&[end.x, end.y, end.z, -omega.x, -omega.y, -omega.z]);
        }
        let (mut a, mut b) = (vec![0.0; raw.len()], vec![0.0; raw.len()]);
        encode_chord(&raw, 1.0, &mut a);
        encode_chord(&reversed, 1.0, &mut b);
        for (index, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!((x - y).abs() < 2e-5, "row {}: {x} vs {y}", index / 6);
        }
        // The points lie on the unit sphere, the first above the second.
        for encoded in a.chunks_exact(6) {
            let first = Vec3::from_slice(&encoded[..3]);
            let second = Vec3::from_slice(&encoded[3..]);
            assert!((first.length() - 1.0).abs() < 1e-5);
            assert!((second.length() - 1.0).abs() < 1e-5);
            assert!(first.z >= second.z);
        }
    }

    #[test]
    fn a_line_that_misses_gets_its_nearest_sphere_point_twice() {
        // The line x = 2, y = 0 (parallel to z) misses the sphere of radius 1.5.
        let raw = [2.0f32, 0.0, 5.0, 0.0, 0.0, -1.0];
        let mut out = [0.0f32; 6];
        encode_chord(&raw, 1.5, &mut out);
        assert_eq!(out, [1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        // Just inside tangency the chord is short and centred on the same point.
        let raw = [1.499f32, 0.0, 5.0, 0.0, 0.0, -1.0];
        encode_chord(&raw, 1.5, &mut out);
        for (value, limit) in out.iter().zip([1.0, 0.0, 0.0, 1.0, 0.0, 0.0]) {
            assert!((value - limit).abs() < 0.04, "{out:?}");
        }
        assert!(out[2] > 0.0 && out[5] < 0.0, "upper point first: {out:?}");
    }

    #[test]
    fn backward_matches_central_differences_of_the_inputs() {
        // Crossing rows and missing ones (radius 0.6 makes some lines miss).
        for radius in [1.0f32, 0.6] {
            let raw = rows(200, 7);
            let weights: Vec<f32> = (0..raw.len())
                .map(|i| ((i * 37 % 17) as f32 - 8.0) / 8.0)
                .collect();
            let loss = |x: &[f32]| -> f64 {
                let mut out = vec![0.0; x.len()];
                encode_chord(x, radius, &mut out);
                out.iter().zip(&weights).map(|(o, w)| (o * w) as f64).sum()
            };
            let mut analytic = vec![0.0f32; raw.len()];
            backward_chord(&raw, radius, &weights, &mut analytic);
            let h = 1e-3f32;
            for index in 0..raw.len() {
                // Leave out rows near tangency (the derivative is unbounded there and
                // jumps as the line leaves the sphere) and near a tie of the
                // canonical order (the points swap).
                let row = &raw[index / 6 * 6..index / 6 * 6 + 6];
                let line = Line::of(row, radius);
                let [first, second] = chord_points(row, radius);
                let tie = line.half.is_some() && first.z - second.z < 0.02;
                if (line.c.length() - radius).abs() < 0.05 || tie {
                    continue;
                }
                let (mut plus, mut minus) = (raw.clone(), raw.clone());
                plus[index] += h;
                minus[index] -= h;
                let numeric = (loss(&plus) - loss(&minus)) / (2.0 * h as f64);
                let error = (numeric - analytic[index] as f64).abs();
                assert!(
                    error < 2e-2 * (1.0 + numeric.abs()),
                    "radius {radius}, input {index}: {numeric} vs {}",
                    analytic[index]
                );
            }
        }
    }
}
