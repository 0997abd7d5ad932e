//! Light sampling for direct illumination, free of visibility (pbrt's `SampleLi`;
//! the integrator asks the [`crate::visibility::Visibility`] back end afterwards).
//!
//! Conventions: a [`LightSample`] carries the point on the light the shadow segment
//! must reach and the *irradiance estimate* `E = L_i cos θ / pdf` at the shading
//! point (W/m², RGB), so that a Lambertian surface of albedo ρ reflects
//! `L_o = ρ/π · E`. `cos θ` is taken against the unit normal on the side the
//! camera sees; a light point on the other side (or on the tangent plane) gives
//! no sample ("facing away": no segment is spawned).
//!
//! - Point light of intensity I: exactly one deterministic sample,
//!   `E = I cos θ / r²`; no random numbers are used.
//! - Sphere light of radiance L, radius R, seen from outside: a direction uniform
//!   in the subtended cone ([`SphereCone`], stable `1 − cos θ_max`), solid-angle pdf
//!   `1/Ω`, `E = L cos θ Ω`; the light point is the near intersection of that
//!   direction with the sphere.
//! - Shading point inside or on the sphere light: every direction reaches the
//!   light, so the direction is cosine-distributed about the normal,
//!   `E = π L` exactly, and the light point is the far intersection (the limit of
//!   the outside case as the point approaches the sphere).

use crate::geometry::Frame;
use crate::sampling::warps::SphereCone;
use crate::scene::Light;
use glam::Vec3;
use std::f32::consts::PI;

/// How a light sample was drawn (counted per effect in the render statistics).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleKind {
    /// The point light's single deterministic segment (hard shadow).
    Point,
    /// A direction in the cone subtended by a sphere light (soft shadow).
    Cone,
    /// A cosine-distributed direction from inside a sphere light.
    Inside,
}

/// One light sample at a shading point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// The point on the light the shadow segment goes to.
    pub point: Vec3,
    /// Irradiance estimate `L_i cos θ / pdf` (RGB).
    pub irradiance: Vec3,
    /// How it was drawn.
    pub kind: SampleKind,
}

/// Sample `light` from `position` with unit `normal` (facing the viewer), using
/// `(u1, u2) ∈ [0,1)²` for sphere lights. `None` when the sampled light point is
/// not strictly in front of the surface (no segment should be spawned).
#[inline]
pub fn sample_light(
    light: &Light,
    position: Vec3,
    normal: Vec3,
    u1: f32,
    u2: f32,
) -> Option<LightSample> {
    match *light {
        Light::Point {
            position: light_position,
            intensity,
        } => {
            let to_light = light_position - position;
            let distance_squared = to_light.length_squared();
            if distance_squared == 0.0 {
                return None;
            }
            // E = I cos θ / r² (inverse-square law).
            let cos_theta = normal.dot(to_light) / distance_squared.sqrt();
            if cos_theta <= 0.0 || !cos_theta.is_finite() {
                return None;
            }
            Some(LightSample {
                point: light_position,
                irradiance: intensity * (cos_theta / distance_squared),
                kind: SampleKind::Point,
            })
        }
        Light::Sphere {
            center,
            radius,
            radiance,
        } => match SphereCone::new(position, center, radius) {
            Some(cone) => {
                let direction = cone.sample(u1, u2);
                let cos_theta = normal.dot(direction);
                if cos_theta <= 0.0 {
                    return None;
                }
                // Near intersection of position + t·direction with the sphere:
                // t = b − sqrt(R² − |c − x − b ω|²), with b = ω·(c − x); the
                // perpendicular part is computed directly to avoid cancellation.
                let to_center = center - position;
                let b = direction.dot(to_center);
                let perpendicular_squared = (to_center - b * direction).length_squared();
                let t = b - (radius * radius - perpendicular_squared).max(0.0).sqrt();
                // E = L cos θ / pdf with pdf = 1/Ω.
                Some(LightSample {
                    point: position + t.max(0.0) * direction,
                    irradiance: radiance * (cos_theta * cone.solid_angle()),
                    kind: SampleKind::Cone,
                })
            }
            None => {
                // Inside or on the light: cosine-weighted hemisphere, cos θ/pdf = π.
                let local = cosine_hemisphere(u1, u2);
                if local.z <= 0.0 {
                    return None;
                }
                let direction = Frame::from_z(normal).to_world(local).normalize();
                let to_center = center - position;
                let b = direction.dot(to_center);
                let perpendicular_squared = (to_center - b * direction).length_squared();
                let t = b + (radius * radius - perpendicular_squared).max(0.0).sqrt();
                Some(LightSample {
                    point: position + t.max(0.0) * direction,
                    irradiance: radiance * PI,
                    kind: SampleKind::Inside,
                })
            }
        },
    }
}

/// Cosine-distributed direction about +z (Malley's method: uniform disk, lifted);
/// pdf `cos θ / π`.
#[inline]
pub fn cosine_hemisphere(u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (sin_phi, cos_phi) = phi.sin_cos();
    let z = (1.0 - u1).max(0.0).sqrt();
    Vec3::new(r * cos_phi, r * sin_phi, z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_light_follows_the_inverse_square_law() {
        let light = Light::Point {
            position: Vec3::new(3.0, 0.0, 4.0),
            intensity: Vec3::splat(25.0),
        };
        let s = sample_light(&light, Vec3::ZERO, Vec3::Z, 0.3, 0.7).unwrap();
        // cos θ = 4/5, r² = 25 → E = 25 · 0.8 / 25.
        assert!((s.irradiance - Vec3::splat(0.8)).length() < 1e-6);
        assert_eq!(s.kind, SampleKind::Point);
        assert!(sample_light(&light, Vec3::ZERO, -Vec3::Z, 0.3, 0.7).is_none());
        // Grazing: the light in the tangent plane gives no sample.
        let grazing = Light::Point {
            position: Vec3::new(3.0, 0.0, 0.0),
            intensity: Vec3::ONE,
        };
        assert!(sample_light(&grazing, Vec3::ZERO, Vec3::Z, 0.5, 0.5).is_none());
    }

    #[test]
    fn sphere_light_samples_lie_on_the_light() {
        let light = Light::Sphere {
            center: Vec3::new(0.5, 0.0, 3.0),
            radius: 0.5,
            radiance: Vec3::ONE,
        };
        for i in 0..64 {
            let u1 = (i as f32 + 0.5) / 64.0;
            let s = sample_light(&light, Vec3::ZERO, Vec3::Z, u1, 0.37 * i as f32 % 1.0).unwrap();
            let d = (s.point - Vec3::new(0.5, 0.0, 3.0)).length();
            assert!((d - 0.5).abs() < 1e-4, "{d}");
        }
    }

    #[test]
    fn inside_the_light_irradiance_is_pi_l() {
        let light = Light::Sphere {
            center: Vec3::ZERO,
            radius: 10.0,
            radiance: Vec3::splat(2.0),
        };
        let s = sample_light(&light, Vec3::new(1.0, 2.0, 0.0), Vec3::Z, 0.2, 0.9).unwrap();
        assert_eq!(s.kind, SampleKind::Inside);
        assert!((s.irradiance - Vec3::splat(2.0 * PI)).length() < 1e-5);
        assert!((s.point.length() - 10.0).abs() < 1e-4);
    }
}
