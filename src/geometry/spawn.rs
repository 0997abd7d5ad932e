//! Robust ray spawning after pbrt-v4 (`OffsetRayOrigin`, §6.8.6): a surface point
//! carries a conservative bound on its floating-point error, and a spawned ray's
//! origin is pushed along the geometric normal just past that bound, toward the
//! side the ray leaves on, then rounded one ulp further away. No fixed epsilon.
//!
//! Shadow segments toward a light end a relative `1 − 1e-4` short of the light
//! point ([`SHADOW_SEGMENT_SHRINK`]) so that geometry on the light itself (or an
//! endpoint round-off) never counts as an occluder, while an occluder touching the
//! receiver is still inside the segment.

use super::Ray;
use glam::Vec3;

/// Relative shortening of shadow segments toward their light point.
pub const SHADOW_SEGMENT_SHRINK: f32 = 1.0 - 1e-4;

/// pbrt's γ(n) = n·u / (1 − n·u) with u = 2⁻²⁴, the bound on the relative error of
/// `n` chained f32 operations.
pub fn gamma(n: i32) -> f32 {
    let u = f32::EPSILON * 0.5;
    let nu = n as f32 * u;
    nu / (1.0 - nu)
}

/// A point on a surface with its geometric normal and absolute error bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The computed point.
    pub position: Vec3,
    /// Unit geometric normal (either orientation; spawning picks the side).
    pub normal: Vec3,
    /// Per-axis absolute bound on the error of `position`.
    pub error: Vec3,
}

fn next_float_up(v: f32) -> f32 {
    if v.is_infinite() && v > 0.0 {
        return v;
    }
    let v = if v == -0.0 { 0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v >= 0.0 { bits + 1 } else { bits - 1 };
    f32::from_bits(bits)
}

fn next_float_down(v: f32) -> f32 {
    if v.is_infinite() && v < 0.0 {
        return v;
    }
    let v = if v == 0.0 { -0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v > 0.0 { bits - 1 } else { bits + 1 };
    f32::from_bits(bits)
}

/// pbrt-v4 `OffsetRayOrigin`: the origin for a ray leaving `point` in direction
/// `direction`, outside the error box of the point on the side `direction` faces.
pub fn offset_ray_origin(point: &SurfacePoint, direction: Vec3) -> Vec3 {
    let n = point.normal;
    // Distance along n that clears the error box (the box's support in direction |n|).
    let d = n.abs().dot(point.error);
    let mut offset = d * n;
    if direction.dot(n) < 0.0 {
        offset = -offset;
    }
    let mut origin = point.position + offset;
    // Round away from the surface so that the addition above cannot land back inside.
    for axis in 0..3 {
        if offset[axis] > 0.0 {
            origin[axis] = next_float_up(origin[axis]);
        } else if offset[axis] < 0.0 {
            origin[axis] = next_float_down(origin[axis]);
        }
    }
    origin
}

/// An unbounded ray leaving `point` in `direction`.
pub fn spawn_ray(point: &SurfacePoint, direction: Vec3) -> Ray {
    Ray::new(offset_ray_origin(point, direction), direction)
}

/// A shadow segment from `point` toward `target`: unit direction, `t_max` the
/// distance from the offset origin to `target` times [`SHADOW_SEGMENT_SHRINK`].
pub fn spawn_segment_to(point: &SurfacePoint, target: Vec3) -> Ray {
    let origin = offset_ray_origin(point, target - point.position);
    let to_target = target - origin;
    let distance = to_target.length();
    let direction = if distance > 0.0 {
        to_target / distance
    } else {
        point.normal
    };
    Ray::with_t_max(origin, direction, distance * SHADOW_SEGMENT_SHRINK)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_matches_definition() {
        let u = f32::EPSILON * 0.5;
        assert!((gamma(1) - u / (1.0 - u)).abs() < 1e-12);
        assert!(gamma(7) > 7.0 * u);
    }

    #[test]
    fn next_float_steps_one_ulp_across_zero() {
        assert!(next_float_up(0.0) > 0.0);
        assert!(next_float_up(-0.0) > 0.0);
        assert!(next_float_down(0.0) < 0.0);
        assert_eq!(next_float_up(1.0), 1.0 + f32::EPSILON);
        assert_eq!(next_float_down(next_float_up(3.5)), 3.5);
    }

    #[test]
    fn offset_goes_to_the_side_of_the_direction() {
        let p = SurfacePoint {
            position: Vec3::new(1.0, 2.0, 3.0),
            normal: Vec3::Z,
            error: Vec3::splat(1e-6),
        };
        assert!(offset_ray_origin(&p, Vec3::new(0.3, 0.0, 1.0)).z > 3.0);
        assert!(offset_ray_origin(&p, Vec3::new(0.3, 0.0, -1.0)).z < 3.0);
        let seg = spawn_segment_to(&p, Vec3::new(1.0, 2.0, 13.0));
        assert!((seg.t_max - 10.0 * SHADOW_SEGMENT_SHRINK).abs() < 1e-4);
        assert!((seg.direction - Vec3::Z).length() < 1e-6);
    }
}
