//! What each camera sample of a wave sees first, and the shading points there,
//! one lane per camera sample (structure of arrays).
//!
//! Contract: every camera ray starts at the eye with a unit direction. Its
//! closest *surface* is the nearest, with `t > 0`, of the occluder (asked of the
//! [`Intersector`] only for rays whose line meets the occluder's bounding sphere,
//! since no other ray can reach it) and each receiver plane. Separately, the ray
//! *sees an emitter* when a sphere light the plan shows to the camera
//! ([`SphereLightShape`]) is hit nearer than that surface: the pixel then gets
//! the light's radiance, while the surface behind still gets its shading point
//! and light samples for the visibility mask, which therefore does not depend on
//! whether lights are shown. A receiver hit becomes a shading point on its plane
//! (reprojected, error bound γ₈(|p| + |p₀|) per axis), an occluder hit the point
//! of [`surface_point`]; both normals face the camera. Lanes without a surface
//! leave the shading-point columns unspecified.
//!
//! The per-lane arithmetic is written without branches (selects) over plain
//! slices so that the compiler vectorises it (see [`super::tile`]).

use crate::accel::{surface_point, Hit, Intersector};
use crate::geometry::{gamma, Ray};
use crate::scene::{Geometry, Receiver};
use crate::support::prefetch::prefetch;
use glam::Vec3;

/// The camera ray hits nothing (black).
pub const MISS: u32 = 0;
/// The closest hit is a receiver plane (`index` names it).
pub const RECEIVER: u32 = 1;
/// The closest hit is the occluder.
pub const OCCLUDER: u32 = 2;
/// [`CameraLanes::emitter`] of a ray that sees no light.
pub const NO_EMITTER: u32 = u32::MAX;

/// `meets[i]`: the line of the ray from `eye` along direction `i` comes within
/// the sphere of squared radius `radius_squared` about the origin (its closest
/// approach, behind the eye excluded).
#[inline(always)]
fn meets_sphere(eye: Vec3, radius_squared: f32, [dx, dy, dz]: &[Vec<f32>; 3], meets: &mut [bool]) {
    let n = meets.len();
    let (dx, dy, dz) = (&dx[..n], &dy[..n], &dz[..n]);
    for i in 0..n {
        let t = (-(eye.x * dx[i] + eye.y * dy[i] + eye.z * dz[i])).max(0.0);
        let (x, y, z) = (eye.x + t * dx[i], eye.y + t * dy[i], eye.z + t * dz[i]);
        meets[i] = x * x + y * y + z * z <= radius_squared;
    }
}

/// A receiver plane in the form `normal · x = offset` (unit normal).
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    /// The receiver's point.
    pub point: Vec3,
    /// Unit normal.
    pub normal: Vec3,
    /// `normal · point`.
    pub offset: f32,
}

impl Plane {
    /// The plane of a receiver (its normal normalised).
    pub fn of(receiver: &Receiver) -> Plane {
        let Receiver::Plane { point, normal } = *receiver;
        let normal = normal.normalize();
        Plane {
            point,
            normal,
            offset: normal.dot(point),
        }
    }

    /// Signed distance-like value `normal · p − offset` (positive on the lit side).
    #[inline(always)]
    pub fn side(&self, x: f32, y: f32, z: f32) -> f32 {
        self.normal.x * x + self.normal.y * y + self.normal.z * z - self.offset
    }
}

/// A sphere light as the camera sees it: its centre relative to the eye.
#[derive(Clone, Copy, Debug)]
pub struct SphereLightShape {
    /// Index of the light in the scene.
    pub light: u32,
    /// `center − eye`.
    pub to_center: Vec3,
    /// Radius².
    pub radius_squared: f32,
    /// The eye is inside the light (rays then see its far side).
    pub eye_inside: bool,
}

/// The camera samples of a wave: directions and what they see first.
#[derive(Clone, Debug, Default)]
pub struct CameraLanes {
    /// Unit directions (x, y, z columns).
    pub direction: [Vec<f32>; 3],
    /// Ray parameter of the closest surface (`+∞` for [`MISS`]).
    pub t: Vec<f32>,
    /// [`MISS`], [`RECEIVER`] or [`OCCLUDER`]: the closest surface.
    pub kind: Vec<u32>,
    /// Plane index for [`RECEIVER`].
    pub index: Vec<u32>,
    /// The light seen in front of that surface, or [`NO_EMITTER`].
    pub emitter: Vec<u32>,
    /// Ray parameter of that light's hit.
    emitter_t: Vec<f32>,
    /// Lanes sent to the tracer, and their hits (same order).
    pub traced: Vec<u32>,
    meets: Vec<bool>,
    traced_rays: Vec<Ray>,
    traced_hits: Vec<Option<Hit>>,
}

/// Shading points, one lane per camera sample (meaningful where the kind is
/// [`RECEIVER`] or [`OCCLUDER`]).
#[derive(Clone, Debug, Default)]
pub struct SurfaceLanes {
    /// Positions.
    pub position: [Vec<f32>; 3],
    /// Unit geometric normals facing the camera.
    pub normal: [Vec<f32>; 3],
    /// Per-axis absolute error bounds of the positions.
    pub error: [Vec<f32>; 3],
}

impl CameraLanes {
    /// Size every column to `n` lanes, every lane a miss.
    pub fn reset(&mut self, n: usize) {
        for column in &mut self.direction {
            column.resize(n, 0.0);
        }
        self.t.clear();
        self.t.resize(n, f32::INFINITY);
        self.kind.clear();
        self.kind.resize(n, MISS);
        self.index.clear();
        self.index.resize(n, 0);
        self.emitter.clear();
        self.emitter.resize(n, NO_EMITTER);
        self.emitter_t.clear();
        self.emitter_t.resize(n, f32::INFINITY);
    }

    /// Trace, through `tracer`, the lanes whose line meets the sphere of squared
    /// radius `radius_squared` about the origin; record their occluder hits.
    pub fn trace_occluder(&mut self, eye: Vec3, radius_squared: f32, tracer: &dyn Intersector) {
        let n = self.t.len();
        self.meets.resize(n, false);
        meets_sphere(eye, radius_squared, &self.direction, &mut self.meets[..n]);
        self.traced.clear();
        self.traced_rays.clear();
        for (i, _) in self.meets.iter().enumerate().filter(|(_, &meets)| meets) {
            self.traced.push(i as u32);
            let direction = Vec3::new(
                self.direction[0][i],
                self.direction[1][i],
                self.direction[2][i],
            );
            self.traced_rays.push(Ray::new(eye, direction));
        }
        self.traced_hits.clear();
        self.traced_hits.resize(self.traced.len(), None);
        if !self.traced.is_empty() {
            tracer.intersect_batch(&self.traced_rays, &mut self.traced_hits);
        }
        for (&lane, hit) in self.traced.iter().zip(&self.traced_hits) {
            if let Some(hit) = hit {
                self.t[lane as usize] = hit.t;
                self.kind[lane as usize] = OCCLUDER;
            }
        }
    }

    /// Start loading the index triples of the triangles the traced rays hit, so
    /// that [`SurfaceLanes::on_occluder`] finds them in cache (a hit's triangle
    /// is otherwise two dependent cache misses away: indices, then vertices).
    pub fn prefetch_hit_triangles(&self, geometry: &Geometry) {
        for hit in self.traced_hits.iter().flatten() {
            if let Some(triangle) = geometry.triangles.get(hit.primitive as usize) {
                prefetch(triangle);
            }
        }
    }

    /// Receiver planes in front of the current closest hits.
    #[inline(always)]
    pub fn hit_planes(&mut self, eye: Vec3, planes: &[Plane]) {
        let n = self.t.len();
        let (dx, dy, dz) = (
            &self.direction[0][..n],
            &self.direction[1][..n],
            &self.direction[2][..n],
        );
        let (t, kind, index) = (&mut self.t[..n], &mut self.kind[..n], &mut self.index[..n]);
        for (plane_index, &plane) in planes.iter().enumerate() {
            // The eye is every ray's origin: offset − n·o is one number per plane.
            let numerator = plane.offset - plane.normal.dot(eye);
            let normal = plane.normal;
            for i in 0..n {
                let denominator = normal.x * dx[i] + normal.y * dy[i] + normal.z * dz[i];
                let hit_t = numerator / denominator;
                // `denominator == 0` gives ±∞ or NaN, both refused here.
                let closer = (hit_t > 0.0) & (hit_t < t[i]) & hit_t.is_finite();
                t[i] = if closer { hit_t } else { t[i] };
                kind[i] = if closer { RECEIVER } else { kind[i] };
                index[i] = if closer { plane_index as u32 } else { index[i] };
            }
        }
    }

    /// The nearest sphere light in front of each lane's surface (visible
    /// emitters; call after the surfaces are known).
    #[inline(always)]
    pub fn hit_lights(&mut self, lights: &[SphereLightShape]) {
        let n = self.t.len();
        let (dx, dy, dz) = (
            &self.direction[0][..n],
            &self.direction[1][..n],
            &self.direction[2][..n],
        );
        let t = &self.t[..n];
        let (emitter, emitter_t) = (&mut self.emitter[..n], &mut self.emitter_t[..n]);
        for &light in lights {
            // (A local copy: the loop reads nothing that its stores might alias.)
            let c = light.to_center;
            let sign = if light.eye_inside { 1.0 } else { -1.0 };
            for i in 0..n {
                // Along the unit direction: b = d·c, the squared distance of the
                // centre from the line |c − b d|², computed directly (no
                // cancellation), then t = b ∓ √(R² − that).
                let b = dx[i] * c.x + dy[i] * c.y + dz[i] * c.z;
                let (px, py, pz) = (c.x - b * dx[i], c.y - b * dy[i], c.z - b * dz[i]);
                let discriminant = light.radius_squared - (px * px + py * py + pz * pz);
                let hit_t = b + sign * discriminant.max(0.0).sqrt();
                let closer =
                    (discriminant >= 0.0) & (hit_t > 0.0) & (hit_t < t[i]) & (hit_t < emitter_t[i]);
                emitter_t[i] = if closer { hit_t } else { emitter_t[i] };
                emitter[i] = if closer { light.light } else { emitter[i] };
            }
        }
    }
}

impl SurfaceLanes {
    /// Size every column to `n` lanes.
    pub fn reset(&mut self, n: usize) {
        for column in self
            .position
            .iter_mut()
            .chain(&mut self.normal)
            .chain(&mut self.error)
        {
            column.resize(n, 0.0);
        }
    }

    /// Shading points of the receiver lanes of `camera` (module docs).
    #[inline(always)]
    pub fn on_planes(&mut self, camera: &CameraLanes, eye: Vec3, planes: &[Plane]) {
        let n = camera.t.len();
        let [dx, dy, dz] = &camera.direction;
        let (dx, dy, dz, t) = (&dx[..n], &dy[..n], &dz[..n], &camera.t[..n]);
        let (kind, index) = (&camera.kind[..n], &camera.index[..n]);
        let [px, py, pz] = &mut self.position;
        let [nx, ny, nz] = &mut self.normal;
        let [ex, ey, ez] = &mut self.error;
        let (px, py, pz) = (&mut px[..n], &mut py[..n], &mut pz[..n]);
        let (nx, ny, nz) = (&mut nx[..n], &mut ny[..n], &mut nz[..n]);
        let (ex, ey, ez) = (&mut ex[..n], &mut ey[..n], &mut ez[..n]);
        let bound = gamma(8);
        for (plane_index, &plane) in planes.iter().enumerate() {
            let (normal, anchor) = (plane.normal, plane.point.abs());
            // Plane 0 writes every lane (lanes of other planes and kinds are
            // overwritten or unused), so that its loop stores unconditionally.
            let first = plane_index == 0;
            for i in 0..n {
                let mine = first | ((kind[i] == RECEIVER) & (index[i] == plane_index as u32));
                // The raw hit o + t d, moved back onto the plane along its normal.
                let (rx, ry, rz) = (
                    eye.x + t[i] * dx[i],
                    eye.y + t[i] * dy[i],
                    eye.z + t[i] * dz[i],
                );
                let distance = plane.side(rx, ry, rz);
                let x = rx - distance * normal.x;
                let y = ry - distance * normal.y;
                let z = rz - distance * normal.z;
                // The normal on the camera's side of the plane.
                let facing = normal.x * dx[i] + normal.y * dy[i] + normal.z * dz[i];
                let flip = if facing > 0.0 { -1.0 } else { 1.0 };
                px[i] = if mine { x } else { px[i] };
                py[i] = if mine { y } else { py[i] };
                pz[i] = if mine { z } else { pz[i] };
                nx[i] = if mine { flip * normal.x } else { nx[i] };
                ny[i] = if mine { flip * normal.y } else { ny[i] };
                nz[i] = if mine { flip * normal.z } else { nz[i] };
                ex[i] = if mine {
                    bound * (x.abs() + anchor.x)
                } else {
                    ex[i]
                };
                ey[i] = if mine {
                    bound * (y.abs() + anchor.y)
                } else {
                    ey[i]
                };
                ez[i] = if mine {
                    bound * (z.abs() + anchor.z)
                } else {
                    ez[i]
                };
            }
        }
    }

    /// Shading points of the lanes whose closest hit stayed the occluder.
    pub fn on_occluder(&mut self, camera: &CameraLanes, geometry: &Geometry) {
        // All hit vertices requested first (their indices were prefetched after
        // tracing), then each surface point built.
        for hit in camera.traced_hits.iter().flatten() {
            if let Some(triangle) = geometry.triangles.get(hit.primitive as usize) {
                for vertex in triangle
                    .iter()
                    .filter_map(|&v| geometry.positions.get(v as usize))
                {
                    prefetch(vertex);
                }
            }
        }
        for ((&lane, ray), hit) in camera
            .traced
            .iter()
            .zip(&camera.traced_rays)
            .zip(&camera.traced_hits)
        {
            let (lane, Some(hit)) = (lane as usize, hit) else {
                continue;
            };
            if camera.kind[lane] != OCCLUDER {
                continue;
            }
            let point = surface_point(geometry, ray, hit);
            for axis in 0..3 {
                self.position[axis][lane] = point.position[axis];
                self.normal[axis][lane] = point.normal[axis];
                self.error[axis][lane] = point.error[axis];
            }
        }
    }

    /// The shading point of lane `i`, as one record.
    pub fn point(&self, i: usize) -> crate::geometry::SurfacePoint {
        let column = |c: &[Vec<f32>; 3]| Vec3::new(c[0][i], c[1][i], c[2][i]);
        crate::geometry::SurfacePoint {
            position: column(&self.position),
            normal: column(&self.normal),
            error: column(&self.error),
        }
    }
}
