//! Warps from the unit square to directions, with their densities.
//!
//! Conventions: directions are unit vectors; densities are with respect to solid
//! angle. Cones are given by `cos θ_max` *and* `1 − cos θ_max` computed without
//! cancellation ([`SphereCone`]), so that tiny cones (a distant or tiny sphere) keep
//! their spread instead of collapsing to `cos θ_max = 1`.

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
