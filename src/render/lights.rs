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
//!   in the subtended cone (stable `1 − cos θ_max`, [`uniform_cone_fast`]),
//!   solid-angle pdf `1/Ω`, `E = L cos θ Ω`; the light point is the near
//!   intersection of that direction with the sphere.
//! - Shading point inside or on the sphere light: every direction reaches the
//!   light, so the direction is cosine-distributed about the normal,
//!   `E = π L` exactly, and the light point is the far intersection (the limit of
//!   the outside case as the point approaches the sphere).
//!
//! One source, two forms: each case is one function of one shading point
//! ([`point_lane`], [`cone_lane`], branch-free, and [`inside_sample`]);
//! [`sample_light`] calls it for one point, and [`LightLanes`] for a whole wave
//! of shading points at once (one lane per camera sample, structure of arrays),
//! the first two on every lane of a loop that vectorises (the cone's `sin`/`cos`
//! of `2πu₂` by the polynomial of [`crate::sampling::warps::sin_cos_turns`],
//! absolute error below 3e-7, instead of libm), the rare points inside a sphere
//! light lane by lane. The scalar and lane forms therefore give the same bits.
//! The lanes factor the estimate's light colour out: a lane holds the scalar
//! weight `w` with `E = colour · w` ([`light_colour`]), so the integrator sums
//! scalars per pixel and multiplies by the colour once.

use super::shading::{SurfaceLanes, OCCLUDER, RECEIVER};
use crate::geometry::Frame;
use crate::sampling::warps::uniform_cone_fast;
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
///
/// One lane of [`LightLanes::sample`]: both run [`point_lane`], [`cone_lane`] and
/// [`inside_sample`], so the scalar and lane forms give the same bits.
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
            let (weight, front) = point_lane(light_position, position, normal);
            front.then(|| LightSample {
                point: light_position,
                irradiance: intensity * weight,
                kind: SampleKind::Point,
            })
        }
        Light::Sphere {
            center,
            radius,
            radiance,
        } => {
            let cone = cone_lane(center, radius, position, normal, [u1, u2]);
            if !cone.outside {
                return inside_sample(center, radius, position, normal, [u1, u2]).map(|point| {
                    LightSample {
                        point,
                        irradiance: radiance * PI,
                        kind: SampleKind::Inside,
                    }
                });
            }
            cone.front.then(|| LightSample {
                point: cone.target,
                irradiance: radiance * cone.weight,
                kind: SampleKind::Cone,
            })
        }
    }
}

/// A point light at `light` seen from `position` with unit `normal`: the weight
/// `w = cos θ / r²` of the estimate `E = I·w` (inverse-square law) and whether
/// the light is strictly in front (`cos θ > 0`, finite; `r² = 0` gives no sample).
#[inline(always)]
fn point_lane(light: Vec3, position: Vec3, normal: Vec3) -> (f32, bool) {
    let to_light = light - position;
    let distance_squared = to_light.length_squared();
    let cos_theta = normal.dot(to_light) / distance_squared.sqrt();
    let front = distance_squared != 0.0 && cos_theta > 0.0 && cos_theta.is_finite();
    (cos_theta / distance_squared, front)
}

/// One lane's sample of a sphere light (see [`cone_lane`]).
#[derive(Clone, Copy, Debug)]
struct ConeLane {
    /// The near intersection of the sampled direction with the sphere.
    target: Vec3,
    /// `w = cos θ · Ω` of the estimate `E = L·w`.
    weight: f32,
    /// The shading point is outside the sphere (else the cone is meaningless).
    outside: bool,
    /// The sampled direction is strictly in front of the surface.
    front: bool,
}

/// A direction uniform in the cone a sphere light `(center, radius)` subtends
/// from `position` (`sin²θ_max = R²/d²`, `1 − cos θ_max` without cancellation),
/// drawn by [`uniform_cone_fast`] from `(u1, u2)`, and the estimate's weight
/// `cos θ · Ω` (pdf `1/Ω`, `Ω = 2π(1 − cos θ_max)`); the light point is the near
/// intersection `t = b − √(R² − |c − bω|²)`, `b = ω·c`, the perpendicular part
/// computed directly to avoid cancellation.
#[inline(always)]
fn cone_lane(
    center: Vec3,
    radius: f32,
    position: Vec3,
    normal: Vec3,
    [u1, u2]: [f32; 2],
) -> ConeLane {
    let c = center - position;
    let radius_squared = radius * radius;
    let distance_squared = c.length_squared();
    let sin2 = radius_squared / distance_squared;
    let cos_max = (1.0 - sin2).max(0.0).sqrt();
    let one_minus_cos_max = sin2 / (1.0 + cos_max);
    let axis = c / distance_squared.sqrt();
    let direction = uniform_cone_fast(axis, one_minus_cos_max, u1, u2);
    let cos_theta = normal.dot(direction);
    let b = direction.dot(c);
    let perpendicular = c - b * direction;
    let t = b
        - (radius_squared - perpendicular.length_squared())
            .max(0.0)
            .sqrt();
    ConeLane {
        target: position + t.max(0.0) * direction,
        weight: cos_theta * (2.0 * PI * one_minus_cos_max),
        outside: distance_squared > radius_squared,
        front: cos_theta > 0.0,
    }
}

/// From inside or on a sphere light every direction reaches it: a
/// cosine-weighted direction about `normal` (so `cos θ / pdf = π`, `E = π L`
/// exactly) and its far intersection with the sphere (the limit of the outside
/// case as the point approaches the sphere). `None` on the tangent plane.
fn inside_sample(
    center: Vec3,
    radius: f32,
    position: Vec3,
    normal: Vec3,
    [u1, u2]: [f32; 2],
) -> Option<Vec3> {
    let local = cosine_hemisphere(u1, u2);
    if local.z <= 0.0 {
        return None;
    }
    let direction = Frame::from_z(normal).to_world(local).normalize();
    let to_center = center - position;
    let b = direction.dot(to_center);
    let perpendicular_squared = (to_center - b * direction).length_squared();
    let t = b + (radius * radius - perpendicular_squared).max(0.0).sqrt();
    Some(position + t.max(0.0) * direction)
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

    /// Point light at `position`: [`point_lane`] on every lane.
    #[inline(always)]
    fn point(&mut self, position: Vec3, surface: &SurfaceLanes, kind: &[u32]) {
        let n = kind.len();
        let ([px, py, pz], [nx, ny, nz]) = (&surface.position, &surface.normal);
        let (weight, lit) = (&mut self.weight[..n], &mut self.lit[..n]);
        let [tx, ty, tz] = &mut self.target;
        let (tx, ty, tz) = (&mut tx[..n], &mut ty[..n], &mut tz[..n]);
        for i in 0..n {
            let point = Vec3::new(px[i], py[i], pz[i]);
            let normal = Vec3::new(nx[i], ny[i], nz[i]);
            let (w, front) = point_lane(position, point, normal);
            lit[i] = on_surface(kind[i]) & front;
            weight[i] = w;
            (tx[i], ty[i], tz[i]) = (position.x, position.y, position.z);
        }
    }

    /// Sphere light seen from outside: [`cone_lane`] on every lane. Lanes inside
    /// the light are only marked.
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
        let mut any_inside = false;
        for i in 0..n {
            let point = Vec3::new(px[i], py[i], pz[i]);
            let normal = Vec3::new(nx[i], ny[i], nz[i]);
            let sample = cone_lane(center, radius, point, normal, [u1[i], u2[i]]);
            (tx[i], ty[i], tz[i]) = (sample.target.x, sample.target.y, sample.target.z);
            weight[i] = sample.weight;
            inside[i] = on_surface(kind[i]) & !sample.outside;
            lit[i] = on_surface(kind[i]) & sample.outside & sample.front;
            any_inside |= inside[i];
        }
        self.any_inside = any_inside;
    }

    /// The lanes inside a sphere light, one [`inside_sample`] each.
    fn inside_lanes(&mut self, light: &Light, surface: &SurfaceLanes, [u1, u2]: [&[f32]; 2]) {
        let (true, Light::Sphere { center, radius, .. }) = (self.any_inside, *light) else {
            return;
        };
        for i in (0..self.inside.len()).filter(|&i| self.inside[i]) {
            let point = surface.point(i);
            let target =
                inside_sample(center, radius, point.position, point.normal, [u1[i], u2[i]]);
            self.lit[i] = target.is_some();
            if let Some(target) = target {
                for axis in 0..3 {
                    self.target[axis][i] = target[axis];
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

    #[test]
    fn the_scalar_and_lane_forms_give_the_same_bits() {
        // Shading points around three lights (a point light, a sphere light seen
        // from outside and from inside), one lane each, every lane on a surface.
        let lights = [
            Light::Point {
                position: Vec3::new(1.5, 1.0, 2.0),
                intensity: Vec3::splat(10.0),
            },
            Light::Sphere {
                center: Vec3::new(0.5, -0.3, 3.0),
                radius: 0.7,
                radiance: Vec3::ONE,
            },
            Light::Sphere {
                center: Vec3::ZERO,
                radius: 1.5,
                radiance: Vec3::ONE,
            },
        ];
        let n = 257;
        let mut surface = SurfaceLanes::default();
        let (mut u1, mut u2) = (Vec::new(), Vec::new());
        for i in 0..n {
            let t = i as f32 / n as f32;
            let position = Vec3::new(3.0 * t - 1.5, (7.0 * t).sin(), (5.0 * t).cos() - 0.5);
            let normal = Vec3::new((3.0 * t).cos(), 0.3, (3.0 * t).sin()).normalize();
            for axis in 0..3 {
                surface.position[axis].push(position[axis]);
                surface.normal[axis].push(normal[axis]);
                surface.error[axis].push(0.0);
            }
            u1.push((i as f32 * 0.618_034) % 1.0);
            u2.push((i as f32 * 0.414_214) % 1.0);
        }
        let kind = vec![RECEIVER; n];
        for light in &lights {
            let mut lanes = LightLanes::default();
            lanes.sample(light, &surface, &kind, [&u1, &u2]);
            for i in 0..n {
                let point = surface.point(i);
                let sample = sample_light(light, point.position, point.normal, u1[i], u2[i]);
                assert_eq!(lanes.lit[i], sample.is_some(), "{light:?}, lane {i}");
                let Some(sample) = sample else { continue };
                let target = Vec3::new(lanes.target[0][i], lanes.target[1][i], lanes.target[2][i]);
                assert_eq!(
                    target.to_array().map(f32::to_bits),
                    sample.point.to_array().map(f32::to_bits)
                );
                let irradiance = light_colour(light) * lanes.weight[i];
                assert_eq!(
                    irradiance.to_array().map(f32::to_bits),
                    sample.irradiance.to_array().map(f32::to_bits),
                    "{light:?}, lane {i}"
                );
            }
        }
    }
}
