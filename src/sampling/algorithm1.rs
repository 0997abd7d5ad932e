//! Algorithm 1 of the thesis (SAMPLEVISIBILITY, §4.1.3) and the naive sampler
//! (§4.1.2).
//!
//! A sample is a ray `(p, ω)`: the position `p` has radius `R` drawn by the radial
//! law between `r_min` and `r_max` and a uniform direction on the sphere; `ω` is
//! uniform in the cone from `p` toward the object's bounding sphere of radius
//! `r_min` centred at the origin (`sin θ_max = r_min / |p|`, no `acos`), or uniform
//! on the sphere for the naive sampler. The label (computed elsewhere) is `y = 1`
//! when the ray hits the object, `y = 0` when it escapes.
//!
//! Random numbers: each sample consumes exactly four uniforms from its stream, in
//! the order ξ_R, (u₁, u₂) for the position, (u₁, u₂) for the direction... see
//! [`sample_ray`].

use crate::geometry::Ray;
use crate::sampling::rng::uniform_f32;
use crate::sampling::warps::{uniform_sphere, SphereCone};
use crate::scene::{DirectionSampler, RadialLaw, SamplingParams};
use glam::Vec3;
use rand::RngCore;

/// Radius for the uniform `ξ` under `law`.
#[inline]
pub fn sample_radius(params: &SamplingParams, xi: f32) -> f32 {
    match params.radial {
        // Thesis line 10: R = R_min + ξ (R_max − R_min).
        RadialLaw::Uniform => params.r_min + xi * (params.r_max - params.r_min),
        // Inverse CDF of r² on [R_min, R_max]: R³ = R_min³ + ξ (R_max³ − R_min³).
        RadialLaw::Volume => {
            let lo = params.r_min.powi(3);
            let hi = params.r_max.powi(3);
            (lo + xi * (hi - lo)).cbrt()
        }
    }
}

/// Direction at `position` for uniforms `(u1, u2)`.
#[inline]
pub fn sample_direction(params: &SamplingParams, position: Vec3, u1: f32, u2: f32) -> Vec3 {
    match params.sampler {
        DirectionSampler::Naive => uniform_sphere(u1, u2),
        DirectionSampler::Cone => match SphereCone::new(position, Vec3::ZERO, params.r_min) {
            Some(cone) => cone.sample(u1, u2),
            // |p| ≤ r_min (only at |p| = r_min exactly): the cone is the hemisphere
            // toward the centre, θ_max = 90°.
            None => {
                let axis = -position.normalize_or(Vec3::Z);
                let cone = SphereCone {
                    axis,
                    cos_theta_max: 0.0,
                    one_minus_cos_theta_max: 1.0,
                    distance: position.length(),
                };
                cone.sample(u1, u2)
            }
        },
    }
}

/// One Algorithm-1 ray from five uniforms drawn from `rng`, in this order: ξ for
/// the radius, two for the position on the sphere, two for the direction.
#[inline]
pub fn sample_ray(params: &SamplingParams, rng: &mut impl RngCore) -> Ray {
    let xi = uniform_f32(rng);
    let radius = sample_radius(params, xi);
    let position = radius * uniform_sphere(uniform_f32(rng), uniform_f32(rng));
    let direction = sample_direction(params, position, uniform_f32(rng), uniform_f32(rng));
    Ray::new(position, direction)
}
