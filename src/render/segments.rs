//! The shadow segments of a wave, one lane per camera sample: spawned, sorted
//! into those decided without tracing and those a [`Visibility`] back end must
//! answer, and traced.
//!
//! Contract, per lane with a light sample in front of its surface (in this order):
//! - the segment is [`spawn_segment_to`]'s, computed lane by lane with the same
//!   operations (pbrt-v4's offset origin past the point's error bound, rounded
//!   one ulp away from the surface; unit direction; `t_max` the distance times
//!   `SHADOW_SEGMENT_SHRINK`), so the two agree bit for bit;
//! - it is [`BLOCKED`] without tracing when it crosses a receiver plane other
//!   than the one it leaves (its two ends strictly on opposite sides);
//! - it is [`VISIBLE`] without tracing when no point of it comes within the
//!   culling sphere of the surface it leaves ([`CullSpheres`]), or the scene
//!   has no occluder;
//! - otherwise it is traced: segments leaving a receiver go to
//!   [`ShadowBackends::receiver`], those leaving the occluder to
//!   [`ShadowBackends::occluder`], one batch each, and end [`VISIBLE`] or
//!   [`OCCLUDED`].
//!
//! [`spawn_segment_to`]: crate::geometry::spawn_segment_to

use super::lights::LightLanes;
use super::shading::{Plane, SurfaceLanes, OCCLUDER, RECEIVER};
use super::ShadowBackends;
use crate::geometry::spawn::SHADOW_SEGMENT_SHRINK;
use crate::geometry::Ray;
use crate::visibility::Visibility;
use glam::Vec3;

/// No light sample in front of the surface: no segment.
pub const NONE: u32 = 0;
/// The segment crosses another receiver plane: occluded analytically.
pub const BLOCKED: u32 = 1;
/// The light point is visible (proven without tracing, or traced unoccluded).
pub const VISIBLE: u32 = 2;
/// The segment must be traced.
pub const TRACE: u32 = 3;
/// A back end found the segment occluded.
pub const OCCLUDED: u32 = 4;

/// Squared radii of the spheres about the origin that segments must meet to be
/// traced (the effect plan's [`occluder_radius`] and [`bounding_radius`]).
///
/// [`occluder_radius`]: super::EffectPlan::occluder_radius
/// [`bounding_radius`]: super::EffectPlan::bounding_radius
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CullSpheres {
    /// The occluder's own sphere: for camera rays and segments leaving the
    /// occluder (always traced).
    pub occluder_squared: f32,
    /// For segments leaving a receiver: the occluder's sphere when their back
    /// end traces geometry, the learned back end's larger sphere otherwise.
    pub receiver_squared: f32,
}

/// What a wave's tracing did, per back end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraceCounts {
    /// Segments sent to the receiver back end.
    pub receiver: u64,
    /// Segments sent to the occluder back end.
    pub occluder: u64,
    /// Of those, segments found occluded.
    pub occluded: u64,
}

/// A wave's shadow segments (module docs).
#[derive(Clone, Debug, Default)]
pub struct SegmentLanes {
    /// Offset origins.
    pub origin: [Vec<f32>; 3],
    /// Unit directions.
    pub direction: [Vec<f32>; 3],
    /// Parameter of the (shortened) light point.
    pub t_max: Vec<f32>,
    /// [`NONE`], [`BLOCKED`], [`VISIBLE`], [`TRACE`] or [`OCCLUDED`].
    pub fate: Vec<u32>,
    /// The segments to trace: leaving a receiver, leaving the occluder.
    batches: [Batch; 2],
}

/// The float after `v` toward +∞ (pbrt's `NextFloatUp`), branch-free.
#[inline(always)]
fn next_float_up(v: f32) -> f32 {
    // `v + 0.0` turns −0 into +0 and leaves every other value as it is.
    let w = v + 0.0;
    let bits = w.to_bits();
    let stepped = if w >= 0.0 {
        bits.wrapping_add(1)
    } else {
        bits.wrapping_sub(1)
    };
    if v == f32::INFINITY {
        v
    } else {
        f32::from_bits(stepped)
    }
}

/// The float after `v` toward −∞ (pbrt's `NextFloatDown`), branch-free.
#[inline(always)]
fn next_float_down(v: f32) -> f32 {
    let w = if v == 0.0 { -0.0 } else { v };
    let bits = w.to_bits();
    let stepped = if w > 0.0 {
        bits.wrapping_sub(1)
    } else {
        bits.wrapping_add(1)
    };
    if v == f32::NEG_INFINITY {
        v
    } else {
        f32::from_bits(stepped)
    }
}

/// One axis of pbrt-v4's `OffsetRayOrigin`: the offset coordinate, rounded away.
#[inline(always)]
fn offset_axis(position: f32, offset: f32) -> f32 {
    let moved = position + offset;
    if offset > 0.0 {
        next_float_up(moved)
    } else if offset < 0.0 {
        next_float_down(moved)
    } else {
        moved
    }
}

impl SegmentLanes {
    /// Spawn the segment of every lit lane from its shading point to its light
    /// point (module docs); other lanes get [`NONE`].
    #[inline(always)]
    pub fn spawn(&mut self, surface: &SurfaceLanes, light: &LightLanes) {
        let n = light.lit.len();
        for column in self.origin.iter_mut().chain(&mut self.direction) {
            column.resize(n, 0.0);
        }
        self.t_max.resize(n, 0.0);
        self.fate.resize(n, NONE);
        let ([px, py, pz], [nx, ny, nz]) = (&surface.position, &surface.normal);
        let ([ex, ey, ez], [tx, ty, tz]) = (&surface.error, &light.target);
        let [ox, oy, oz] = &mut self.origin;
        let [dx, dy, dz] = &mut self.direction;
        let (ox, oy, oz, t_max) = (
            &mut ox[..n],
            &mut oy[..n],
            &mut oz[..n],
            &mut self.t_max[..n],
        );
        let (dx, dy, dz) = (&mut dx[..n], &mut dy[..n], &mut dz[..n]);
        for i in 0..n {
            let (p, normal) = (
                Vec3::new(px[i], py[i], pz[i]),
                Vec3::new(nx[i], ny[i], nz[i]),
            );
            let target = Vec3::new(tx[i], ty[i], tz[i]);
            // Distance along the normal that clears the error box, to the target's side.
            let clearance = normal.abs().dot(Vec3::new(ex[i], ey[i], ez[i]));
            let side = if (target - p).dot(normal) < 0.0 {
                -1.0
            } else {
                1.0
            };
            let offset = (side * clearance) * normal;
            let origin = Vec3::new(
                offset_axis(p.x, offset.x),
                offset_axis(p.y, offset.y),
                offset_axis(p.z, offset.z),
            );
            // Unit direction to the target (the normal for a degenerate segment).
            let to_target = target - origin;
            let distance = to_target.length();
            let direction = if distance > 0.0 {
                to_target / distance
            } else {
                normal
            };
            (ox[i], oy[i], oz[i]) = (origin.x, origin.y, origin.z);
            (dx[i], dy[i], dz[i]) = (direction.x, direction.y, direction.z);
            t_max[i] = distance * SHADOW_SEGMENT_SHRINK;
        }
    }

    /// Decide each lit lane's segment without tracing where possible (module
    /// docs): `kind`/`index` say which surface it leaves; `cull` of `None` means
    /// there is no occluder.
    #[inline(always)]
    pub fn classify(
        &mut self,
        lit: &[bool],
        [kind, index]: [&[u32]; 2],
        planes: &[Plane],
        cull: Option<CullSpheres>,
    ) {
        let n = lit.len();
        let [ox, oy, oz] = &self.origin;
        let [dx, dy, dz] = &self.direction;
        let (ox, oy, oz, t_max) = (&ox[..n], &oy[..n], &oz[..n], &self.t_max[..n]);
        let (dx, dy, dz, fate) = (&dx[..n], &dy[..n], &dz[..n], &mut self.fate[..n]);
        let (kind, index) = (&kind[..n], &index[..n]);
        // Decided by the culling sphere of the lane's surface alone first.
        for i in 0..n {
            let (o, d) = (
                Vec3::new(ox[i], oy[i], oz[i]),
                Vec3::new(dx[i], dy[i], dz[i]),
            );
            // The closest point of the segment to the origin, outside the sphere?
            let closest = (-o.dot(d)).max(0.0).min(t_max[i]);
            let misses = match cull {
                Some(spheres) => {
                    let radius_squared = if kind[i] == OCCLUDER {
                        spheres.occluder_squared
                    } else {
                        spheres.receiver_squared
                    };
                    (o + closest * d).length_squared() > radius_squared
                }
                None => true,
            };
            let decided = if misses { VISIBLE } else { TRACE };
            fate[i] = if lit[i] { decided } else { NONE };
        }
        // Then blocked by any plane other than the own one: ends strictly on
        // opposite sides.
        for (plane_index, &plane) in planes.iter().enumerate() {
            // (A local copy: the loop reads nothing that its stores might alias.)
            for i in 0..n {
                let own = (kind[i] == RECEIVER) & (index[i] == plane_index as u32);
                let end = [
                    ox[i] + t_max[i] * dx[i],
                    oy[i] + t_max[i] * dy[i],
                    oz[i] + t_max[i] * dz[i],
                ];
                let start = plane.side(ox[i], oy[i], oz[i]);
                let finish = plane.side(end[0], end[1], end[2]);
                let separates = ((start > 0.0) & (finish < 0.0)) | ((start < 0.0) & (finish > 0.0));
                let blocked = separates & !own & lit[i];
                fate[i] = if blocked { BLOCKED } else { fate[i] };
            }
        }
    }

    /// Trace the [`TRACE`] lanes: those on a receiver through `backends.receiver`,
    /// those on the occluder through `backends.occluder`.
    pub fn trace(&mut self, kind: &[u32], backends: &ShadowBackends) -> TraceCounts {
        // One pass sorts the lanes to trace by the surface they leave.
        for batch in &mut self.batches {
            batch.lanes.clear();
            batch.rays.clear();
        }
        for (i, (&fate, &k)) in self.fate.iter().zip(kind).enumerate() {
            if fate == TRACE {
                let column = |c: &[Vec<f32>; 3]| Vec3::new(c[0][i], c[1][i], c[2][i]);
                let (origin, direction) = (column(&self.origin), column(&self.direction));
                let batch = &mut self.batches[usize::from(k == OCCLUDER)];
                batch.lanes.push(i as u32);
                batch
                    .rays
                    .push(Ray::with_t_max(origin, direction, self.t_max[i]));
            }
        }
        let [receiver, occluder] = &mut self.batches;
        let occluded = receiver.trace(backends.receiver, &mut self.fate)
            + occluder.trace(backends.occluder, &mut self.fate);
        TraceCounts {
            receiver: receiver.rays.len() as u64,
            occluder: occluder.rays.len() as u64,
            occluded,
        }
    }
}

/// The segments of one back end: their lanes, rays and answers.
#[derive(Clone, Debug, Default)]
struct Batch {
    lanes: Vec<u32>,
    rays: Vec<Ray>,
    answers: Vec<bool>,
}

impl Batch {
    /// Ask `backend`, mark each lane [`OCCLUDED`] or [`VISIBLE`]; returns the
    /// number occluded.
    fn trace(&mut self, backend: &dyn Visibility, fate: &mut [u32]) -> u64 {
        if self.rays.is_empty() {
            return 0;
        }
        self.answers.clear();
        self.answers.resize(self.rays.len(), false);
        backend.occluded(&self.rays, &mut self.answers);
        let mut occluded = 0;
        for (&lane, &blocked) in self.lanes.iter().zip(&self.answers) {
            fate[lane as usize] = if blocked { OCCLUDED } else { VISIBLE };
            occluded += u64::from(blocked);
        }
        occluded
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{spawn_segment_to, SurfacePoint};

    #[test]
    fn lanes_spawn_the_segments_of_spawn_segment_to_bit_for_bit() {
        let mut surface = SurfaceLanes::default();
        let mut light = LightLanes::default();
        let n = 257;
        surface.reset(n);
        let mut points = Vec::new();
        for column in light.target.iter_mut() {
            column.resize(n, 0.0);
        }
        light.lit = vec![true; n];
        for i in 0..n {
            let f = i as f32;
            // Points near and on zero (−0.0 included), normals of every sign.
            let position = Vec3::new((f * 0.37).sin() * 3.0, -0.0, (f * 0.11).cos() - 1.0);
            let position = if i % 5 == 0 {
                Vec3::new(0.0, -0.0, 0.0)
            } else {
                position
            };
            let normal = Vec3::new((f * 0.7).sin(), (f * 1.3).cos(), (f * 0.3).sin()).normalize();
            let error = Vec3::splat(1e-6 * (1.0 + f)) * Vec3::new(1.0, 0.0, 2.0);
            let target = Vec3::new(1.5, 1.0, 2.0) + Vec3::splat((f * 0.9).sin());
            let point = SurfacePoint {
                position,
                normal,
                error,
            };
            for axis in 0..3 {
                surface.position[axis][i] = position[axis];
                surface.normal[axis][i] = normal[axis];
                surface.error[axis][i] = error[axis];
                light.target[axis][i] = target[axis];
            }
            points.push((point, target));
        }
        let mut segments = SegmentLanes::default();
        segments.spawn(&surface, &light);
        for (i, (point, target)) in points.iter().enumerate() {
            let expected = spawn_segment_to(point, *target);
            let column = |c: &[Vec<f32>; 3]| Vec3::new(c[0][i], c[1][i], c[2][i]);
            assert_eq!(column(&segments.origin), expected.origin, "lane {i}");
            assert_eq!(column(&segments.direction), expected.direction, "lane {i}");
            assert_eq!(segments.t_max[i], expected.t_max, "lane {i}");
        }
    }

    #[test]
    fn next_floats_step_one_ulp_and_keep_infinities() {
        assert!(next_float_up(0.0) > 0.0 && next_float_up(-0.0) > 0.0);
        assert!(next_float_down(0.0) < 0.0 && next_float_down(-0.0) < 0.0);
        assert_eq!(next_float_up(1.0), 1.0 + f32::EPSILON);
        assert_eq!(next_float_down(next_float_up(-3.5)), -3.5);
        assert_eq!(next_float_up(f32::INFINITY), f32::INFINITY);
        assert_eq!(next_float_down(f32::NEG_INFINITY), f32::NEG_INFINITY);
        assert_eq!(next_float_up(f32::NEG_INFINITY), f32::MIN);
    }
}
