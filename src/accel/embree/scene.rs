//! Embree scenes: a [`SceneBuilder`] collects geometry, [`SceneBuilder::commit`]
//! turns it into a [`CommittedScene`], the only type that can be queried.
//!
//! Geometry ids are fixed: [`TRIANGLE_GEOMETRY_ID`] for the triangle mesh and
//! [`SPHERE_GEOMETRY_ID`] for the analytic spheres. Spheres are an Embree *user
//! geometry* whose callbacks run [`crate::accel::primitives::intersect_sphere`], the
//! very test the BVH and brute-force back ends use, so that every back end sees
//! the same sphere bit for bit (Embree's own `SPHERE_POINT` primitive has its own
//! numerics and counts `t = tnear` as a hit).
//!
//! Commits run Embree's TBB threads; [`SceneBuilder::commit`] moves the commit to
//! a plain thread when called from inside a rayon pool, so that the two schedulers
//! never nest.

use super::device::Device;
use super::sys;
use crate::accel::primitives::intersect_sphere;
use crate::geometry::Ray;
use crate::scene::Sphere;
use crate::{Error, Result};
use glam::Vec3;
use std::ffi::c_void;
use std::sync::Arc;

/// Geometry id of the triangle mesh (attached first, when present).
pub const TRIANGLE_GEOMETRY_ID: u32 = 0;
/// Geometry id of the sphere user geometry.
pub const SPHERE_GEOMETRY_ID: u32 = 1;

/// Scene-wide settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SceneSettings {
    /// `RTC_SCENE_FLAG_ROBUST`: watertight triangle tests and conservative traversal.
    pub robust: bool,
    /// `RTC_BUILD_QUALITY_HIGH` instead of the default medium quality.
    pub high_quality: bool,
}

/// A scene being built: geometry can be added, nothing can be queried. Each kind
/// of geometry can be attached once (a second call is an error, so the sphere
/// array Embree reads is never freed while attached).
pub struct SceneBuilder {
    device: Arc<Device>,
    handle: sys::RTCScene,
    spheres: Option<Box<[Sphere]>>,
    triangles_attached: bool,
}

/// A committed scene: immutable, queried from many threads at once.
pub struct CommittedScene {
    // Field order matters only for documentation: Drop releases the scene, then the
    // sphere data its callbacks read, then the device (Arc).
    handle: sys::RTCScene,
    spheres: Option<Box<[Sphere]>>,
    device: Arc<Device>,
}

// SAFETY: a committed RTCScene is immutable and Embree documents rtcIntersect*/
// rtcOccluded* as thread safe on it; the sphere data is only read by the callbacks.
unsafe impl Send for CommittedScene {}
// SAFETY: see `Send`: shared references only issue queries.
unsafe impl Sync for CommittedScene {}

/// An `RTCScene` pointer that may cross to the commit thread.
struct SendScene(sys::RTCScene);
// SAFETY: the builder is borrowed mutably for the whole commit, so only the commit
// thread touches the scene while it runs.
unsafe impl Send for SendScene {}

impl SceneBuilder {
    /// An empty scene on `device` with `settings`.
    pub fn new(device: Arc<Device>, settings: SceneSettings) -> Result<SceneBuilder> {
        // SAFETY: `device` is a live device.
        let handle = unsafe { sys::rtcNewScene(device.handle()) };
        device.check("rtcNewScene")?;
        if handle.is_null() {
            return Err(Error::runtime("rtcNewScene returned no scene"));
        }
        let builder = SceneBuilder {
            device,
            handle,
            spheres: None,
            triangles_attached: false,
        };
        let mut flags = sys::RTCSceneFlags::RTC_SCENE_FLAG_NONE;
        if settings.robust {
            flags |= sys::RTCSceneFlags::RTC_SCENE_FLAG_ROBUST;
        }
        let quality = if settings.high_quality {
            sys::RTCBuildQuality::RTC_BUILD_QUALITY_HIGH
        } else {
            sys::RTCBuildQuality::RTC_BUILD_QUALITY_MEDIUM
        };
        // SAFETY: `handle` is a live scene owned by `builder`.
        unsafe {
            sys::rtcSetSceneFlags(builder.handle, flags);
            sys::rtcSetSceneBuildQuality(builder.handle, quality);
        }
        builder.device.check("rtcSetSceneFlags")?;
        Ok(builder)
    }

    /// Attach the triangle mesh as geometry [`TRIANGLE_GEOMETRY_ID`] (once).
    /// Indices out of range (Embree would read past its vertex buffer) are an
    /// input error; positions should be finite (checked by the caller's validation).
    pub fn add_triangles(&mut self, positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<()> {
        if self.triangles_attached {
            return Err(Error::runtime(
                "the triangle mesh is already attached to this scene",
            ));
        }
        if let Some(bad) = triangles
            .iter()
            .position(|t| t.iter().any(|&i| i as usize >= positions.len()))
        {
            return Err(Error::input(format!(
                "triangle {bad} has a vertex index beyond the {} vertices",
                positions.len()
            )));
        }
        self.triangles_attached = true;
        let device = self.device.handle();
        // SAFETY: `device` is live; the buffers are sized before being written, the
        // vertex buffer with the 16 bytes of padding Embree's SSE loads need past the
        // last vertex; every handle created here is released once attached.
        unsafe {
            let geometry =
                sys::rtcNewGeometry(device, sys::RTCGeometryType::RTC_GEOMETRY_TYPE_TRIANGLE);
            self.device.check("rtcNewGeometry(triangle)")?;
            let vertex_bytes = positions.len() * 12;
            let vertex_buffer = sys::rtcNewBuffer(device, vertex_bytes + 16);
            let index_bytes = triangles.len() * 12;
            let index_buffer = sys::rtcNewBuffer(device, index_bytes);
            if let Err(error) = self.device.check("rtcNewBuffer") {
                sys::rtcReleaseGeometry(geometry);
                return Err(error);
            }
            let vertices = sys::rtcGetBufferData(vertex_buffer) as *mut f32;
            for (index, position) in positions.iter().enumerate() {
                vertices.add(3 * index).write(position.x);
                vertices.add(3 * index + 1).write(position.y);
                vertices.add(3 * index + 2).write(position.z);
            }
            // The padding float(s): defined values, never read as geometry.
            for extra in 0..4 {
                vertices.add(3 * positions.len() + extra).write(0.0);
            }
            let indices = sys::rtcGetBufferData(index_buffer) as *mut u32;
            std::ptr::copy_nonoverlapping(
                triangles.as_ptr() as *const u32,
                indices,
                3 * triangles.len(),
            );
            sys::rtcSetGeometryBuffer(
                geometry,
                sys::RTCBufferType::RTC_BUFFER_TYPE_VERTEX,
                0,
                sys::RTCFormat::RTC_FORMAT_FLOAT3,
                vertex_buffer,
                0,
                12,
                positions.len(),
            );
            sys::rtcSetGeometryBuffer(
                geometry,
                sys::RTCBufferType::RTC_BUFFER_TYPE_INDEX,
                0,
                sys::RTCFormat::RTC_FORMAT_UINT3,
                index_buffer,
                0,
                12,
                triangles.len(),
            );
            sys::rtcReleaseBuffer(vertex_buffer);
            sys::rtcReleaseBuffer(index_buffer);
            sys::rtcCommitGeometry(geometry);
            sys::rtcAttachGeometryByID(self.handle, geometry, TRIANGLE_GEOMETRY_ID);
            sys::rtcReleaseGeometry(geometry);
        }
        self.device.check("attaching the triangle mesh")
    }

    /// Attach the analytic spheres as user geometry [`SPHERE_GEOMETRY_ID`] (once:
    /// the callbacks read the array this builder keeps, which a second call would
    /// replace while Embree still points at it).
    pub fn add_spheres(&mut self, spheres: &[Sphere]) -> Result<()> {
        if self.spheres.is_some() {
            return Err(Error::runtime(
                "the spheres are already attached to this scene",
            ));
        }
        let count = u32::try_from(spheres.len())
            .map_err(|_| Error::input(format!("{} spheres: at most 2^32 - 1", spheres.len())))?;
        let data: Box<[Sphere]> = spheres.into();
        let user = data.as_ptr() as *mut c_void;
        // SAFETY: `user` points to the boxed sphere list, kept alive by this builder
        // and then by the committed scene for as long as Embree can call back.
        unsafe {
            let geometry = sys::rtcNewGeometry(
                self.device.handle(),
                sys::RTCGeometryType::RTC_GEOMETRY_TYPE_USER,
            );
            self.device.check("rtcNewGeometry(user)")?;
            sys::rtcSetGeometryUserPrimitiveCount(geometry, count);
            sys::rtcSetGeometryUserData(geometry, user);
            sys::rtcSetGeometryBoundsFunction(geometry, Some(sphere_bounds), user);
            sys::rtcSetGeometryIntersectFunction(geometry, Some(sphere_intersect));
            sys::rtcSetGeometryOccludedFunction(geometry, Some(sphere_occluded));
            sys::rtcCommitGeometry(geometry);
            sys::rtcAttachGeometryByID(self.handle, geometry, SPHERE_GEOMETRY_ID);
            sys::rtcReleaseGeometry(geometry);
        }
        self.spheres = Some(data);
        self.device.check("attaching the spheres")
    }

    /// Build the acceleration structure. Runs on a fresh thread when called from
    /// a rayon worker (Embree commits with TBB).
    pub fn commit(self) -> Result<CommittedScene> {
        let scene = SendScene(self.handle);
        let run = move || {
            let scene = scene;
            // SAFETY: the scene is live and no other thread uses it during the commit.
            unsafe { sys::rtcCommitScene(scene.0) };
        };
        if rayon::current_thread_index().is_some() {
            std::thread::scope(|scope| {
                scope
                    .spawn(run)
                    .join()
                    .map_err(|_| Error::runtime("the Embree commit thread panicked"))
            })?;
        } else {
            run();
        }
        // Hand ownership over without running the builder's Drop.
        let this = std::mem::ManuallyDrop::new(self);
        // SAFETY: `this` is never used or dropped again; each field is moved out once.
        let (handle, spheres, device) = unsafe {
            (
                this.handle,
                std::ptr::read(&this.spheres),
                std::ptr::read(&this.device),
            )
        };
        let committed = CommittedScene {
            handle,
            spheres,
            device,
        };
        committed.device.check("rtcCommitScene")?;
        Ok(committed)
    }
}

impl Drop for SceneBuilder {
    fn drop(&mut self) {
        // SAFETY: we own the scene reference; the sphere data drops after it.
        unsafe { sys::rtcReleaseScene(self.handle) };
    }
}

impl CommittedScene {
    /// The raw handle, for queries.
    pub(super) fn handle(&self) -> sys::RTCScene {
        self.handle
    }

    /// The spheres attached as user geometry (empty if none).
    pub fn spheres(&self) -> &[Sphere] {
        self.spheres.as_deref().unwrap_or(&[])
    }
}

impl Drop for CommittedScene {
    fn drop(&mut self) {
        // SAFETY: we own the scene reference; after release no callback can run, so
        // the sphere data (dropped next) and the device (Arc) may go.
        unsafe { sys::rtcReleaseScene(self.handle) };
    }
}

/// Ray lane `lane` of an SOA block of `n` lanes starting at `base` (RTCRayN layout).
///
/// # Safety
/// `base` must point to an RTCRayN (or RTCRayHitN) block of `n` lanes and `lane < n`.
unsafe fn read_ray(base: *const f32, n: usize, lane: usize) -> Ray {
    // SAFETY: fields are N floats each: org xyz, tnear, dir xyz, time, tfar, …
    unsafe {
        let field = |index: usize| *base.add(index * n + lane);
        Ray {
            origin: Vec3::new(field(0), field(1), field(2)),
            direction: Vec3::new(field(4), field(5), field(6)),
            t_max: field(8),
        }
    }
}

/// Bounds callback: the sphere's box.
unsafe extern "C" fn sphere_bounds(args: *const sys::RTCBoundsFunctionArguments) {
    // SAFETY: Embree passes valid arguments; the user pointer is our sphere array and
    // primID < its length (the user primitive count).
    unsafe {
        let args = &*args;
        let sphere = *(args.geometryUserPtr as *const Sphere).add(args.primID as usize);
        let bounds = &mut *args.bounds_o;
        let low = sphere.center - Vec3::splat(sphere.radius);
        let high = sphere.center + Vec3::splat(sphere.radius);
        bounds.lower_x = low.x;
        bounds.lower_y = low.y;
        bounds.lower_z = low.z;
        bounds.upper_x = high.x;
        bounds.upper_y = high.y;
        bounds.upper_z = high.z;
    }
}

/// Intersect callback: closest hit in `(0, tfar]` updates tfar and the hit record.
unsafe extern "C" fn sphere_intersect(args: *const sys::RTCIntersectFunctionNArguments) {
    // SAFETY: Embree passes `N` lanes of valid flags and an RTCRayHitN block of N
    // lanes; the user pointer is our sphere list; primID indexes it.
    unsafe {
        let args = &*args;
        let n = args.N as usize;
        let sphere = *(args.geometryUserPtr as *const Sphere).add(args.primID as usize);
        let base = args.rayhit as *mut f32;
        for lane in 0..n {
            if *args.valid.add(lane) != -1 {
                continue;
            }
            let ray = read_ray(base, n, lane);
            if let Some(t) = intersect_sphere(&ray, sphere.center, sphere.radius) {
                let normal = ray.at(t) - sphere.center;
                let hit = base.add(12 * n);
                *base.add(8 * n + lane) = t;
                *hit.add(lane) = normal.x;
                *hit.add(n + lane) = normal.y;
                *hit.add(2 * n + lane) = normal.z;
                *hit.add(3 * n + lane) = 0.0;
                *hit.add(4 * n + lane) = 0.0;
                let ids = hit as *mut u32;
                *ids.add(5 * n + lane) = args.primID;
                *ids.add(6 * n + lane) = args.geomID;
                *ids.add(7 * n + lane) = (*args.context).instID[0];
            }
        }
    }
}

/// Occluded callback: any hit in `(0, tfar]` sets tfar to −∞ (Embree's convention).
unsafe extern "C" fn sphere_occluded(args: *const sys::RTCOccludedFunctionNArguments) {
    // SAFETY: as for `sphere_intersect`, with an RTCRayN block.
    unsafe {
        let args = &*args;
        let n = args.N as usize;
        let sphere = *(args.geometryUserPtr as *const Sphere).add(args.primID as usize);
        let base = args.ray as *mut f32;
        for lane in 0..n {
            if *args.valid.add(lane) != -1 {
                continue;
            }
            let ray = read_ray(base, n, lane);
            if intersect_sphere(&ray, sphere.center, sphere.radius).is_some() {
                *base.add(8 * n + lane) = f32::NEG_INFINITY;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn builder() -> SceneBuilder {
        let device = Arc::new(Device::new("").unwrap());
        let settings = SceneSettings {
            robust: true,
            high_quality: false,
        };
        SceneBuilder::new(device, settings).unwrap()
    }

    #[test]
    fn geometry_attaches_once_and_the_spheres_stay_alive_for_the_queries() {
        let mut scene = builder();
        let first = [Sphere {
            center: Vec3::ZERO,
            radius: 1.0,
        }];
        scene.add_spheres(&first).unwrap();
        // A second call would free the array Embree reads: refused.
        let second = [Sphere {
            center: Vec3::new(9.0, 0.0, 0.0),
            radius: 0.5,
        }];
        assert!(scene.add_spheres(&second).is_err());
        let square = [
            Vec3::new(5.0, -1.0, -1.0),
            Vec3::new(5.0, 1.0, -1.0),
            Vec3::new(5.0, 0.0, 1.0),
        ];
        scene.add_triangles(&square, &[[0, 1, 2]]).unwrap();
        assert!(scene.add_triangles(&square, &[[0, 1, 2]]).is_err());
        let committed = scene.commit().unwrap();
        assert_eq!(committed.spheres(), &first);
    }

    #[test]
    fn out_of_range_indices_are_refused_before_embree_sees_them() {
        let mut scene = builder();
        let corners = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let error = scene.add_triangles(&corners, &[[0, 1, 3]]).unwrap_err();
        assert_eq!(error.exit_code(), 2);
        // Nothing was attached: a valid mesh can still be.
        scene.add_triangles(&corners, &[[0, 1, 2]]).unwrap();
    }
}
