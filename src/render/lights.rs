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
//!
//! [`LightLanes`] draws the same samples for a whole wave of shading points at
//! once (one lane per camera sample, structure of arrays): point lights and the
//! cone of a sphere light seen from outside in branch-free lane arithmetic (the
//! cone's `sin`/`cos` of `2πu₂` by the polynomial of
//! [`sin_cos_turns`], absolute error below 3e-7, instead of libm), and the rare
//! points inside a sphere light through [`sample_light`], lane by lane. The
//! estimate's light colour is factored out: a lane holds the scalar weight `w`
//! with `E = colour · w` ([`light_colour`]), so the integrator sums scalars per
//! pixel and multiplies by the colour once.

use super::shading::{SurfaceLanes, OCCLUDER, RECEIVER};
use crate::geometry::Frame;
use crate::sampling::algorithm1::sin_cos_turns;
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

/// The RGB factor of a light's estimates: the intensity of a point light, the
/// radiance of a sphere light (`E = colour · w` for a lane's weight `w`).
pub fn light_colour(light: &Light) -> Vec3 {
    match *light {
        Light::Point { intensity, .. } => intensity,
        Light::Sphere { radiance, .. } => radiance,
    }
}

/// How many samples of each kind a wave drew for one light.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SampleCounts {
    /// Point-light samples.
    pub point: u64,
    /// Cone samples of a sphere light.
    pub cone: u64,
    /// Samples from inside a sphere light.
    pub inside: u64,
    /// Samples not in front of their shading point (no segment).
    pub facing_away: u64,
}

/// One light's samples for a wave of shading points (module docs).
#[derive(Clone, Debug, Default)]
pub struct LightLanes {
    /// The point on the light each segment goes to.
    pub target: [Vec<f32>; 3],
    /// Scalar weight `w` of the estimate `E = colour · w`.
    pub weight: Vec<f32>,
    /// Whether the lane has a light sample in front of its surface.
    pub lit: Vec<bool>,
    /// Lanes inside a sphere light (drawn lane by lane).
    inside: Vec<bool>,
    /// Whether any lane is.
    any_inside: bool,
}

/// True for lanes whose camera ray ends on a surface.
#[inline(always)]
fn on_surface(kind: u32) -> bool {
    kind == RECEIVER || kind == OCCLUDER
}

impl LightLanes {
    /// Sample `light` at the shading points of the lanes of `kind` that lie on a
    /// surface, with the lanes' uniforms `(u1, u2)`.
    #[inline(always)]
    pub fn sample(
        &mut self,
        light: &Light,
        surface: &SurfaceLanes,
        kind: &[u32],
        [u1, u2]: [&[f32]; 2],
    ) -> SampleCounts {
        let n = kind.len();
        for column in &mut self.target {
            column.resize(n, 0.0);
        }
        self.weight.resize(n, 0.0);
        self.lit.resize(n, false);
        self.inside.clear();
        self.inside.resize(n, false);
        match *light {
            Light::Point { position, .. } => self.point(position, surface, kind),
            Light::Sphere { center, radius, .. } => {
                self.cone(center, radius, surface, kind, [u1, u2]);
                self.inside_lanes(light, surface, [u1, u2]);
            }
        }
        self.count(light, kind)
    }

    /// Point light at `position`: `w = cos θ / r²`, lit when `cos θ > 0`.
    #[inline(always)]
    fn point(&mut self, position: Vec3, surface: &SurfaceLanes, kind: &[u32]) {
        let n = kind.len();
        let ([px, py, pz], [nx, ny, nz]) = (&surface.position, &surface.normal);
        let (weight, lit) = (&mut self.weight[..n], &mut self.lit[..n]);
        let [tx, ty, tz] = &mut self.target;
        let (tx, ty, tz) = (&mut tx[..n], &mut ty[..n], &mut tz[..n]);
        for i in 0..n {
            let (x, y, z) = (position.x - px[i], position.y - py[i], position.z - pz[i]);
            let distance_squared = x * x + y * y + z * z;
            // E = I cos θ / r² (inverse-square law); r² = 0 gives no sample.
            let cos_theta = (nx[i] * x + ny[i] * y + nz[i] * z) / distance_squared.sqrt();
            let front = distance_squared != 0.0 && cos_theta > 0.0 && cos_theta.is_finite();
            lit[i] = on_surface(kind[i]) & front;
            weight[i] = cos_theta / distance_squared;
            (tx[i], ty[i], tz[i]) = (position.x, position.y, position.z);
        }
    }

    /// Sphere light seen from outside: a direction uniform in the subtended cone,
    /// `w = cos θ · Ω`, the light point the near intersection (module docs of
    /// [`sample_light`]). Lanes inside the light are only marked.
    #[inline(always)]
    fn cone(
        &mut self,
        center: Vec3,
        radius: f32,
        surface: &SurfaceLanes,
        kind: &[u32],
        [u1, u2]: [&[f32]; 2],
    ) {
        let n = kind.len();
        let ([px, py, pz], [nx, ny, nz]) = (&surface.position, &surface.normal);
        let (weight, lit) = (&mut self.weight[..n], &mut self.lit[..n]);
        let inside = &mut self.inside[..n];
        let [tx, ty, tz] = &mut self.target;
        let (tx, ty, tz) = (&mut tx[..n], &mut ty[..n], &mut tz[..n]);
        let (u1, u2) = (&u1[..n], &u2[..n]);
        let radius_squared = radius * radius;
        let mut any_inside = false;
        for i in 0..n {
            // The cone toward the sphere: sin²θ_max = R²/d², 1 − cos θ_max stable.
            let c = Vec3::new(center.x - px[i], center.y - py[i], center.z - pz[i]);
            let distance_squared = c.x * c.x + c.y * c.y + c.z * c.z;
            let sin2 = radius_squared / distance_squared;
            let cos_max = (1.0 - sin2).max(0.0).sqrt();
            let one_minus_cos_max = sin2 / (1.0 + cos_max);
            let axis = c / distance_squared.sqrt();
            let direction = cone_direction(axis, one_minus_cos_max, u1[i], u2[i]);
            let cos_theta = nx[i] * direction.x + ny[i] * direction.y + nz[i] * direction.z;
            // Near intersection t = b − √(R² − |c − b ω|²), b = ω·c.
            let b = direction.dot(c);
            let perpendicular = c - b * direction;
            let t = b
                - (radius_squared - perpendicular.length_squared())
                    .max(0.0)
                    .sqrt();
            let t = t.max(0.0);
            (tx[i], ty[i], tz[i]) = (
                px[i] + t * direction.x,
                py[i] + t * direction.y,
                pz[i] + t * direction.z,
            );
            // E = L cos θ / pdf with pdf = 1/Ω, Ω = 2π (1 − cos θ_max).
            weight[i] = cos_theta * (2.0 * PI * one_minus_cos_max);
            let outside = distance_squared > radius_squared;
            inside[i] = on_surface(kind[i]) & !outside;
            lit[i] = on_surface(kind[i]) & outside & (cos_theta > 0.0);
            any_inside |= inside[i];
        }
        self.any_inside = any_inside;
    }

    /// The lanes inside a sphere light, one [`sample_light`] each.
    fn inside_lanes(&mut self, light: &Light, surface: &SurfaceLanes, [u1, u2]: [&[f32]; 2]) {
        if !self.any_inside {
            return;
        }
        for i in (0..self.inside.len()).filter(|&i| self.inside[i]) {
            let point = surface.point(i);
            let sample = sample_light(light, point.position, point.normal, u1[i], u2[i]);
            self.lit[i] = sample.is_some();
            if let Some(sample) = sample {
                for axis in 0..3 {
                    self.target[axis][i] = sample.point[axis];
                }
                // E = π L exactly (cos θ / pdf = π for the cosine-weighted direction).
                self.weight[i] = PI;
            }
        }
    }

    /// The counts of this wave's samples.
    fn count(&self, light: &Light, kind: &[u32]) -> SampleCounts {
        let surfaces = kind.iter().filter(|&&k| on_surface(k)).count() as u64;
        let lit = self.lit.iter().filter(|&&l| l).count() as u64;
        let inside_lit = (self.inside.iter().zip(&self.lit))
            .filter(|(&inside, &lit)| inside && lit)
            .count() as u64;
        let mut counts = SampleCounts {
            facing_away: surfaces - lit,
            ..SampleCounts::default()
        };
        match light {
            Light::Point { .. } => counts.point = lit,
            Light::Sphere { .. } => {
                counts.inside = inside_lit;
                counts.cone = lit - inside_lit;
            }
        }
        counts
    }
}

/// A direction uniform in the cone of `1 − cos θ_max` about the unit `axis`
/// (as [`SphereCone::sample`], with the polynomial `sin`/`cos`).
#[inline(always)]
fn cone_direction(axis: Vec3, one_minus_cos_max: f32, u1: f32, u2: f32) -> Vec3 {
    // cos θ = 1 − u₁(1 − cos θ_max); sin²θ = (1 − cos θ)(1 + cos θ), exact for tiny angles.
    let one_minus_cos = u1 * one_minus_cos_max;
    let cos_theta = 1.0 - one_minus_cos;
    let sin_theta = (one_minus_cos * (2.0 - one_minus_cos)).max(0.0).sqrt();
    let (sin_phi, cos_phi) = sin_cos_turns(u2);
    let (x, y, z) = (cos_phi * sin_theta, sin_phi * sin_theta, cos_theta);
    // Duff et al. 2017 frame about `axis` (as `Frame::from_z`), inlined branch-free.
    let sign = 1.0f32.copysign(axis.z);
    let a = -1.0 / (sign + axis.z);
    let b = axis.x * axis.y * a;
    let tangent = Vec3::new(1.0 + sign * axis.x * axis.x * a, sign * b, -sign * axis.x);
    let bitangent = Vec3::new(b, sign + axis.y * axis.y * a, -axis.y);
    (x * tangent + y * bitangent + z * axis).normalize()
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
