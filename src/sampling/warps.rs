//! Warps from the unit square to directions, with their densities.
//!
//! Conventions: directions are unit vectors; densities are with respect to solid
//! angle. Cones are given by `cos θ_max` *and* `1 − cos θ_max` computed without
//! cancellation ([`SphereCone`]), so that tiny cones (a distant or tiny sphere) keep
//! their spread instead of collapsing to `cos θ_max = 1`. [`uniform_cone_fast`] and
//! [`sin_cos_turns`] are branch-free (polynomial `sin`/`cos`), for loops that
//! vectorise; the others use libm.

use crate::geometry::Frame;
use glam::Vec3;
use std::f32::consts::PI;

/// Uniform direction on the unit sphere; pdf `1 / 4π`.
#[inline]
pub fn uniform_sphere(u1: f32, u2: f32) -> Vec3 {
    let z = 1.0 - 2.0 * u1;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u2;
    let (sin_phi, cos_phi) = phi.sin_cos();
    Vec3::new(r * cos_phi, r * sin_phi, z)
}

/// `(sin 2πu, cos 2πu)` for `u ∈ [0, 1]`, branch-free, absolute error < 3e-7.
///
/// The turn `u` is reduced to the nearest quarter turn `q/4` and a remainder
/// `r ∈ [−1/8, 1/8]`; `sin`/`cos` of `2πr ∈ [−π/4, π/4]` come from Taylor
/// polynomials of degree 9 and 10 (truncation error below 4e-9), then the quadrant
/// `q mod 4` rotates them. Only SSE2 operations (truncating conversion, selects),
/// so loops over it vectorise on any x86-64.
#[inline(always)]
pub fn sin_cos_turns(u: f32) -> (f32, f32) {
    // Nearest quarter turn; truncation is floor for the non-negative argument.
    let q = (4.0 * u + 0.5) as i32;
    let r = u - 0.25 * q as f32;
    let a = r * std::f32::consts::TAU;
    let a2 = a * a;
    let sin = a
        * (1.0
            + a2 * (-1.0 / 6.0
                + a2 * (1.0 / 120.0 + a2 * (-1.0 / 5040.0 + a2 * (1.0 / 362_880.0)))));
    let cos = 1.0
        + a2 * (-0.5
            + a2 * (1.0 / 24.0
                + a2 * (-1.0 / 720.0 + a2 * (1.0 / 40_320.0 + a2 * (-1.0 / 3_628_800.0)))));
    let quadrant = q & 3;
    // Rotate (sin, cos) by quadrant · 90°.
    let swap = quadrant & 1 == 1;
    let s = if swap { cos } else { sin };
    let c = if swap { sin } else { cos };
    let sin_sign = if quadrant >= 2 { -1.0 } else { 1.0 };
    let cos_sign = if quadrant == 1 || quadrant == 2 {
        -1.0
    } else {
        1.0
    };
    (sin_sign * s, cos_sign * c)
}

/// Direction uniform in the cone of half-angle `θ_max` around the unit `axis`,
/// given `1 − cos θ_max` (in `(0, 1]`), for uniforms `(u1, u2)`:
/// `1 − cos θ = u₁ (1 − cos θ_max)`, i.e. `cos θ = (1 − u₁) + u₁ cos θ_max`, the
/// azimuth `2πu₂` by the branch-free polynomial
/// [`sin_cos_turns`]; the direction in the
/// [`Frame`] about `axis`, renormalised. Algorithm 1's cone and the renderer's
/// sphere lights both draw from it (the same bits in scalar and vector lanes).
#[inline(always)]
pub fn uniform_cone_fast(axis: Vec3, one_minus_cos_theta_max: f32, u1: f32, u2: f32) -> Vec3 {
    let one_minus_cos = u1 * one_minus_cos_theta_max;
    let cos_theta = 1.0 - one_minus_cos;
    // sin²θ = (1 − cos θ)(1 + cos θ), exact for tiny angles.
    let sin_theta = (one_minus_cos * (2.0 - one_minus_cos)).max(0.0).sqrt();
    let (sin_phi, cos_phi) = sin_cos_turns(u2);
    let local = Vec3::new(cos_phi * sin_theta, sin_phi * sin_theta, cos_theta);
    let world = Frame::from_z(axis).to_world(local);
    world * (1.0 / world.length())
}

/// The cone of directions from a point toward a sphere (its subtended solid angle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereCone {
    /// Unit axis, from the point toward the sphere's centre.
    pub axis: Vec3,
    /// `cos θ_max`.
    pub cos_theta_max: f32,
    /// `1 − cos θ_max`, computed as `sin²θ_max / (1 + cos θ_max)`.
    pub one_minus_cos_theta_max: f32,
    /// Distance from the point to the centre.
    pub distance: f32,
}

impl SphereCone {
    /// The cone from `point` toward the sphere `(center, radius)`. `None` when the
    /// point is inside or on the sphere (every direction then reaches it: use the
    /// whole sphere of directions).
    #[inline]
    pub fn new(point: Vec3, center: Vec3, radius: f32) -> Option<SphereCone> {
        let to_center = center - point;
        let distance_squared = to_center.length_squared();
        let radius_squared = radius * radius;
        if distance_squared <= radius_squared {
            return None;
        }
        let distance = distance_squared.sqrt();
        // sin θ_max = R / d; no acos (thesis §4.1.3).
        let sin2 = radius_squared / distance_squared;
        let cos_theta_max = (1.0 - sin2).max(0.0).sqrt();
        Some(SphereCone {
            axis: to_center / distance,
            cos_theta_max,
            one_minus_cos_theta_max: sin2 / (1.0 + cos_theta_max),
            distance,
        })
    }

    /// Solid angle subtended, `2π (1 − cos θ_max)`.
    #[inline]
    pub fn solid_angle(&self) -> f32 {
        2.0 * PI * self.one_minus_cos_theta_max
    }

    /// Density of [`SphereCone::sample`] per unit solid angle.
    #[inline]
    pub fn pdf(&self) -> f32 {
        1.0 / self.solid_angle()
    }

    /// A direction uniform in the cone: `cos θ = (1 − ξ₁) + ξ₁ cos θ_max`, written as
    /// `1 − ξ₁ (1 − cos θ_max)` so that it keeps precision for small cones.
    #[inline]
    pub fn sample(&self, u1: f32, u2: f32) -> Vec3 {
        let one_minus_cos = u1 * self.one_minus_cos_theta_max;
        let cos_theta = 1.0 - one_minus_cos;
        // sin²θ = (1 − cos θ)(1 + cos θ), exact for tiny angles.
        let sin_theta = (one_minus_cos * (2.0 - one_minus_cos)).max(0.0).sqrt();
        let phi = 2.0 * PI * u2;
        let (sin_phi, cos_phi) = phi.sin_cos();
        let local = Vec3::new(cos_phi * sin_theta, sin_phi * sin_theta, cos_theta);
        Frame::from_z(self.axis).to_world(local).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sin_cos_turns_matches_std_over_the_turn() {
        for i in 0..=100_000 {
            let u = i as f32 / 100_000.0;
            let (s, c) = sin_cos_turns(u);
            let (sd, cd) = (u as f64 * std::f64::consts::TAU).sin_cos();
            assert!((s as f64 - sd).abs() < 3e-7, "sin at {u}: {s} vs {sd}");
            assert!((c as f64 - cd).abs() < 3e-7, "cos at {u}: {c} vs {cd}");
        }
    }

    #[test]
    fn uniform_sphere_is_unit_and_centred() {
        let mut mean = Vec3::ZERO;
        let n = 64;
        for i in 0..n {
            for j in 0..n {
                let d = uniform_sphere((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                assert!((d.length() - 1.0).abs() < 1e-5);
                mean += d;
            }
        }
        assert!((mean / (n * n) as f32).length() < 1e-3);
    }

    #[test]
    fn cone_directions_stay_inside_and_tiny_cones_do_not_collapse() {
        let cone = SphereCone::new(Vec3::ZERO, Vec3::new(0.0, 0.0, 1e4), 1e-3).unwrap();
        assert!(cone.one_minus_cos_theta_max > 0.0);
        assert!(cone.cos_theta_max <= 1.0);
        let d = cone.sample(1.0, 0.25);
        // At ξ₁ = 1 the direction is on the cone's rim: angle ≈ R/d = 1e-7.
        let angle = d.cross(cone.axis).length();
        assert!((angle - 1e-7).abs() < 2e-8, "{angle}");
        assert!(SphereCone::new(Vec3::ZERO, Vec3::ZERO, 1.0).is_none());
        let near = SphereCone::new(Vec3::new(0.0, 0.0, 1.0 + 1e-6), Vec3::ZERO, 1.0).unwrap();
        assert!(near.cos_theta_max < 2e-3 && near.solid_angle() <= 2.0 * PI);
    }
}
