//! Embree 3 back end (the ground truth): a safe RAII wrapper over bindgen bindings.
//!
//! [`Embree::build`] validates the geometry, creates a [`device::Device`] (error
//! callback registered once), adds the triangle mesh and the spheres (a user
//! geometry running the shared sphere test, see [`scene`]) to a
//! [`scene::SceneBuilder`] and commits it with `RTC_SCENE_FLAG_ROBUST`
//! (watertight). Only the committed scene can be queried.
//!
//! Ray conventions, for every query: `tnear = f32::MIN_POSITIVE` (Embree counts
//! `t = tnear` as a hit, and reports `t = −0.0` for a ray starting on a triangle with
//! `tnear = 0`; the [`Intersector`] contract is `0 < t`), `tfar = ray.t_max`,
//! `mask = u32::MAX` (Embree is compiled with ray masks: any other mask may miss
//! everything), `time = 0`. A hit from `rtcOccluded*` sets `tfar = −∞`. Invalid rays
//! ([`Ray::is_valid`]) and any ray with a component beyond 1e18 (Embree aborts on
//! them, see [`crate::accel::bvh::validate::is_traceable`]) are answered "no hit" /
//! "not occluded" without being traced.
//! Primitive ids: triangles `0..n`, then spheres `n..` (geometry ids 0 and 1).
//!
//! Batches ([`Visibility::occluded`]) go through one `rtcOccluded1M` stream per
//! batch by default: `benches/backends.rs` measures single rays, 8- and 16-packets
//! and streams side by side on Algorithm-1 rays, and streams were fastest (bunny,
//! one thread: 9.1 / 10.3 / 11.7 / 13.1 M rays/s; 1M-triangle torus:
//! 2.1 / 2.2 / 2.3 / 2.9, on a loaded 2-core machine). [`EmbreeOptions::queries`]
//! picks another path. Column batches ([`Visibility::occluded_columns`], what the
//! sampler labels) go through the same path in column form: the default stream is
//! `rtcOccludedNp`, which reads the columns in place. `rayvis bench` times every
//! path on the dataset's own rays (`crate::dataset::label_paths`); docs/bvh.md
//! gives the figures behind the choice.
//! Closest-hit batches ([`Intersector::intersect_batch`]) go through
//! `rtcIntersect16` packets ([`closest`]).

pub mod closest;
pub mod device;
pub mod scene;
pub mod soa;
pub mod sys;

use crate::accel::bvh::validate::{is_traceable, validate_geometry};
use crate::accel::{Hit, Intersector};
use crate::geometry::Ray;
use crate::scene::Geometry;
use crate::visibility::{column_ray, Visibility};
use crate::Result;
use scene::{CommittedScene, SceneBuilder, SceneSettings, SPHERE_GEOMETRY_ID};
use std::sync::Arc;

/// How batched occlusion queries are issued.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QueryPath {
    /// One `rtcOccluded1` per ray.
    Single,
    /// `rtcOccluded8` packets of 8 rays.
    Packet8,
    /// `rtcOccluded16` packets of 16 rays.
    Packet16,
    /// One `rtcOccluded1M` stream per batch.
    Stream,
}

/// Options of [`Embree::build_with`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EmbreeOptions {
    /// Watertight mode (`RTC_SCENE_FLAG_ROBUST`); the ground truth needs it.
    pub robust: bool,
    /// `RTC_BUILD_QUALITY_HIGH` instead of medium.
    pub high_quality: bool,
    /// How [`Visibility::occluded`] issues its rays.
    pub queries: QueryPath,
    /// Set the FTZ/DAZ bits of MXCSR for the duration of each batch (restored
    /// after). Embree warns when they are off; `benches/backends.rs` measures it.
    pub flush_denormals: bool,
}

impl Default for EmbreeOptions {
    fn default() -> Self {
        EmbreeOptions {
            robust: true,
            high_quality: false,
            queries: QueryPath::Stream,
            flush_denormals: false,
        }
    }
}

/// A committed Embree scene over the occluder.
pub struct Embree {
    scene: CommittedScene,
    triangle_count: u32,
    options: EmbreeOptions,
}

// `Embree` is Send + Sync because `CommittedScene` is (see its SAFETY notes): the
// committed scene is immutable and Embree's queries are thread safe.

impl Embree {
    /// Build and commit a robust (watertight) Embree scene over `geometry`.
    /// Empty or invalid geometry (non-finite positions, indices out of range, bad
    /// spheres) is [`crate::Error::Input`]; Embree failures are `Error::Runtime`.
    pub fn build(geometry: &Geometry) -> Result<Embree> {
        Embree::build_with(geometry, EmbreeOptions::default())
    }

    /// Build with explicit options (e.g. the non-robust mode for comparisons).
    pub fn build_with(geometry: &Geometry, options: EmbreeOptions) -> Result<Embree> {
        validate_geometry(geometry)?;
        let device = Arc::new(device::Device::new("")?);
        let mut builder = SceneBuilder::new(
            device,
            SceneSettings {
                robust: options.robust,
                high_quality: options.high_quality,
            },
        )?;
        if !geometry.triangles.is_empty() {
            builder.add_triangles(&geometry.positions, &geometry.triangles)?;
        }
        if !geometry.spheres.is_empty() {
            builder.add_spheres(&geometry.spheres)?;
        }
        Ok(Embree {
            scene: builder.commit()?,
            triangle_count: geometry.triangles.len() as u32,
            options,
        })
    }

    /// The options this scene was built with.
    pub fn options(&self) -> EmbreeOptions {
        self.options
    }

    /// The same scene answering batches through `queries` (shares the committed scene).
    pub fn with_query_path(self, queries: QueryPath) -> Embree {
        Embree {
            options: EmbreeOptions {
                queries,
                ..self.options
            },
            ..self
        }
    }

    /// Set the FTZ/DAZ option (see [`EmbreeOptions::flush_denormals`]).
    pub fn with_flush_denormals(self, flush_denormals: bool) -> Embree {
        Embree {
            options: EmbreeOptions {
                flush_denormals,
                ..self.options
            },
            ..self
        }
    }

    /// Occlusion of `segments` through `path`, no FTZ/DAZ handling.
    fn occluded_inner(&self, path: QueryPath, segments: &[Ray], occluded: &mut [bool]) {
        match path {
            QueryPath::Single => {
                for (segment, answer) in segments.iter().zip(occluded.iter_mut()) {
                    *answer = self.occluded1(segment);
                }
            }
            QueryPath::Packet8 => self.occluded_packets::<Packet8>(segments, occluded),
            QueryPath::Packet16 => self.occluded_packets::<Packet16>(segments, occluded),
            QueryPath::Stream => self.occluded_stream(segments, occluded),
        }
    }

    /// One `rtcOccluded1` query.
    fn occluded1(&self, segment: &Ray) -> bool {
        if !is_traceable(segment) {
            return false;
        }
        let mut ray = to_rtc_ray(segment);
        let mut context = new_context();
        // SAFETY: the scene is committed; `context` is initialised; `ray` is a
        // properly aligned RTCRay (align 16 by its type).
        unsafe { sys::rtcOccluded1(self.scene.handle(), &mut context, &mut ray) };
        ray.tfar == f32::NEG_INFINITY
    }

    /// Packets of `P::WIDTH` rays; invalid rays become inactive lanes.
    fn occluded_packets<P: Packet>(&self, segments: &[Ray], occluded: &mut [bool]) {
        let mut context = new_context();
        for (chunk, answers) in segments.chunks(P::WIDTH).zip(occluded.chunks_mut(P::WIDTH)) {
            let mut packet = P::default();
            let mut any = false;
            for (lane, segment) in chunk.iter().enumerate() {
                if is_traceable(segment) {
                    packet.set(lane, segment);
                    any = true;
                }
            }
            if !any {
                answers.fill(false);
                continue;
            }
            packet.trace(self.scene.handle(), &mut context);
            for (lane, answer) in answers.iter_mut().enumerate() {
                *answer = packet.occluded(lane);
            }
        }
    }

    /// Packets of `P::WIDTH` unbounded rays filled from columns; lanes whose ray is
    /// not traceable (the test of [`is_traceable`]) are inactive and answer false.
    fn occluded_packet_columns<P: Packet>(&self, columns: [&[f32]; 6], occluded: &mut [bool]) {
        let mut context = new_context();
        let mut packet = P::default();
        for (start, answers) in (0..occluded.len())
            .step_by(P::WIDTH)
            .zip(occluded.chunks_mut(P::WIDTH))
        {
            let lanes = answers.len();
            let any = packet.set_columns(
                std::array::from_fn(|c| &columns[c][start..start + lanes]),
                TNEAR,
            );
            if !any {
                answers.fill(false);
                continue;
            }
            packet.trace(self.scene.handle(), &mut context);
            for (lane, answer) in answers.iter_mut().enumerate() {
                *answer = packet.occluded(lane);
            }
        }
    }

    /// One `rtcOccluded1M` stream over the valid rays of the batch.
    fn occluded_stream(&self, segments: &[Ray], occluded: &mut [bool]) {
        let mut rays: Vec<sys::RTCRay> = Vec::with_capacity(segments.len());
        let mut lanes: Vec<usize> = Vec::with_capacity(segments.len());
        for (index, segment) in segments.iter().enumerate() {
            occluded[index] = false;
            if is_traceable(segment) {
                rays.push(to_rtc_ray(segment));
                lanes.push(index);
            }
        }
        if rays.is_empty() {
            return;
        }
        let mut context = new_context();
        // SAFETY: `rays` holds `rays.len()` contiguous aligned RTCRay values with
        // stride size_of::<RTCRay>(); the scene is committed.
        unsafe {
            sys::rtcOccluded1M(
                self.scene.handle(),
                &mut context,
                rays.as_mut_ptr(),
                rays.len() as u32,
                std::mem::size_of::<sys::RTCRay>(),
            )
        };
        for (ray, &index) in rays.iter().zip(&lanes) {
            occluded[index] = ray.tfar == f32::NEG_INFINITY;
        }
    }
}

impl Intersector for Embree {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        if !is_traceable(ray) {
            return None;
        }
        let mut rayhit = sys::RTCRayHit {
            ray: to_rtc_ray(ray),
            hit: sys::RTCHit {
                geomID: sys::RTC_INVALID_GEOMETRY_ID,
                primID: sys::RTC_INVALID_GEOMETRY_ID,
                instID: [sys::RTC_INVALID_GEOMETRY_ID],
                ..Default::default()
            },
        };
        let mut context = new_context();
        // SAFETY: the scene is committed; `rayhit` is an aligned RTCRayHit.
        unsafe { sys::rtcIntersect1(self.scene.handle(), &mut context, &mut rayhit) };
        let hit = rayhit.hit;
        if hit.geomID == sys::RTC_INVALID_GEOMETRY_ID {
            return None;
        }
        let primitive = if hit.geomID == SPHERE_GEOMETRY_ID {
            self.triangle_count + hit.primID
        } else {
            hit.primID
        };
        Some(Hit {
            t: rayhit.ray.tfar,
            primitive,
            u: hit.u,
            v: hit.v,
        })
    }

    /// `rtcIntersect16` packets ([`closest`]).
    fn intersect_batch(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        self.intersect_packets(rays, hits);
    }
}

impl Visibility for Embree {
    fn name(&self) -> &str {
        "embree"
    }

    fn traces_geometry(&self) -> bool {
        true
    }

    /// Through [`EmbreeOptions::queries`] ([`Embree::occluded_through`]).
    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
        self.occluded_through(self.options.queries, segments, occluded);
    }

    /// Through [`EmbreeOptions::queries`] ([`Embree::occluded_columns_through`]).
    fn occluded_columns(&self, columns: [&[f32]; 6], occluded: &mut [bool]) {
        self.occluded_columns_through(self.options.queries, columns, occluded);
    }
}

impl Embree {
    /// [`Visibility::occluded`] through `path`, whatever the scene's own path.
    pub fn occluded_through(&self, path: QueryPath, segments: &[Ray], occluded: &mut [bool]) {
        assert_eq!(segments.len(), occluded.len(), "one answer per segment");
        let _guard = self.options.flush_denormals.then(DenormalsFlushed::new);
        self.occluded_inner(path, segments, occluded);
    }

    /// [`Visibility::occluded_columns`] through `path`, whatever the scene's own
    /// column path (what `rayvis bench` times path by path). Packet paths fill
    /// `RTCRay16`/`RTCRay8` straight from the columns (lane by lane copies of
    /// contiguous floats); streams read the columns in place (`rtcOccludedNp`).
    pub fn occluded_columns_through(
        &self,
        path: QueryPath,
        columns: [&[f32]; 6],
        occluded: &mut [bool],
    ) {
        assert!(
            columns.iter().all(|c| c.len() == occluded.len()),
            "one answer per ray"
        );
        let _guard = self.options.flush_denormals.then(DenormalsFlushed::new);
        match path {
            QueryPath::Packet16 => self.occluded_packet_columns::<Packet16>(columns, occluded),
            QueryPath::Packet8 => self.occluded_packet_columns::<Packet8>(columns, occluded),
            QueryPath::Stream => soa::occluded(&self.scene, columns, occluded),
            QueryPath::Single => {
                for (i, answer) in occluded.iter_mut().enumerate() {
                    *answer = self.occluded1(&column_ray(&columns, i));
                }
            }
        }
    }
}

/// A fresh intersect context (`rtcInitIntersectContext` through the C shim).
fn new_context() -> sys::RTCIntersectContext {
    let mut context = sys::RTCIntersectContext::default();
    // SAFETY: `context` is a valid, writable RTCIntersectContext.
    unsafe { sys::rayvis_init_intersect_context(&mut context) };
    context
}

/// Smallest accepted hit distance: the smallest positive normal float, so that
/// hits satisfy `0 < t` as the traits require.
const TNEAR: f32 = f32::MIN_POSITIVE;

/// The RTCRay of `ray`: tnear [`TNEAR`], tfar t_max, every mask bit set.
fn to_rtc_ray(ray: &Ray) -> sys::RTCRay {
    sys::RTCRay {
        org_x: ray.origin.x,
        org_y: ray.origin.y,
        org_z: ray.origin.z,
        tnear: TNEAR,
        dir_x: ray.direction.x,
        dir_y: ray.direction.y,
        dir_z: ray.direction.z,
        time: 0.0,
        tfar: ray.t_max,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

/// A ray packet with its valid mask, both aligned as Embree requires.
trait Packet: Default {
    /// Number of lanes.
    const WIDTH: usize;
    /// Fill lane `lane` with `ray` and mark it valid.
    fn set(&mut self, lane: usize, ray: &Ray);
    /// Fill lanes `0 … n − 1` with unbounded rays from columns of `n ≤ WIDTH`
    /// values (origin x, y, z, direction x, y, z), the rest inactive; a lane whose
    /// ray fails [`is_traceable`] is inactive too. True when any lane is active.
    fn set_columns(&mut self, columns: [&[f32]; 6], tnear: f32) -> bool;
    /// Trace the packet with `rtcOccluded{WIDTH}`.
    fn trace(&mut self, scene: sys::RTCScene, context: &mut sys::RTCIntersectContext);
    /// True when lane `lane` was valid and found occluded.
    fn occluded(&self, lane: usize) -> bool;
}

macro_rules! packet_type {
    ($name:ident, $ray:ty, $width:literal, $align:literal, $function:ident) => {
        /// A packet and its valid mask (`-1` = active lane), aligned to the packet width.
        #[repr(C, align($align))]
        #[derive(Default)]
        struct $name {
            rays: $ray,
            valid: [i32; $width],
        }

        impl Packet for $name {
            const WIDTH: usize = $width;

            #[inline]
            fn set(&mut self, lane: usize, ray: &Ray) {
                let rays = &mut self.rays;
                rays.org_x[lane] = ray.origin.x;
                rays.org_y[lane] = ray.origin.y;
                rays.org_z[lane] = ray.origin.z;
                rays.tnear[lane] = TNEAR;
                rays.dir_x[lane] = ray.direction.x;
                rays.dir_y[lane] = ray.direction.y;
                rays.dir_z[lane] = ray.direction.z;
                rays.time[lane] = 0.0;
                rays.tfar[lane] = ray.t_max;
                rays.mask[lane] = u32::MAX;
                self.valid[lane] = -1;
            }

            #[inline]
            fn set_columns(&mut self, columns: [&[f32]; 6], tnear: f32) -> bool {
                let n = columns[0].len();
                let rays = &mut self.rays;
                rays.org_x[..n].copy_from_slice(columns[0]);
                rays.org_y[..n].copy_from_slice(columns[1]);
                rays.org_z[..n].copy_from_slice(columns[2]);
                rays.dir_x[..n].copy_from_slice(columns[3]);
                rays.dir_y[..n].copy_from_slice(columns[4]);
                rays.dir_z[..n].copy_from_slice(columns[5]);
                rays.tnear = [tnear; $width];
                rays.tfar = [f32::INFINITY; $width];
                rays.time = [0.0; $width];
                rays.mask = [u32::MAX; $width];
                let mut any = false;
                for lane in 0..$width {
                    let active = lane < n && {
                        let ray = Ray::new(
                            glam::Vec3::new(rays.org_x[lane], rays.org_y[lane], rays.org_z[lane]),
                            glam::Vec3::new(rays.dir_x[lane], rays.dir_y[lane], rays.dir_z[lane]),
                        );
                        is_traceable(&ray)
                    };
                    self.valid[lane] = if active { -1 } else { 0 };
                    any |= active;
                }
                any
            }

            fn trace(&mut self, scene: sys::RTCScene, context: &mut sys::RTCIntersectContext) {
                // SAFETY: `valid` sits at a multiple of the packet's alignment inside
                // a struct aligned to it (the layout test pins the ray packet size),
                // the rays are aligned by their type, the scene is committed.
                unsafe { sys::$function(self.valid.as_ptr(), scene, context, &mut self.rays) };
            }

            #[inline]
            fn occluded(&self, lane: usize) -> bool {
                self.valid[lane] == -1 && self.rays.tfar[lane] == f32::NEG_INFINITY
            }
        }
    };
}

packet_type!(Packet8, sys::RTCRay8, 8, 32, rtcOccluded8);
packet_type!(Packet16, sys::RTCRay16, 16, 64, rtcOccluded16);

/// Sets MXCSR's flush-to-zero and denormals-are-zero bits; restores them on drop.
struct DenormalsFlushed {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl DenormalsFlushed {
    #[allow(deprecated)]
    fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: reading and writing MXCSR only changes this thread's FP mode;
            // FTZ (bit 15) and DAZ (bit 6) are supported on every x86-64 CPU with SSE3+.
            let saved = unsafe { std::arch::x86_64::_mm_getcsr() };
            unsafe { std::arch::x86_64::_mm_setcsr(saved | 0x8040) };
            DenormalsFlushed { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        DenormalsFlushed {}
    }
}

impl Drop for DenormalsFlushed {
    #[allow(deprecated)]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the mode saved in `new` on the same thread.
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.saved)
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Sphere;
    use glam::Vec3;

    fn unit_square() -> Geometry {
        Geometry {
            positions: vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(-1.0, 1.0, 0.0),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            spheres: vec![Sphere {
                center: Vec3::new(0.0, 0.0, 5.0),
                radius: 1.0,
            }],
        }
    }

    #[test]
    fn closest_hits_on_triangles_and_spheres() {
        let embree = Embree::build(&unit_square()).unwrap();
        let down = Ray::new(Vec3::new(0.5, -0.25, 2.0), -Vec3::Z);
        let hit = embree.intersect(&down).unwrap();
        assert!((hit.t - 2.0).abs() < 1e-6);
        assert_eq!(hit.primitive, 0);
        let up = Ray::new(Vec3::new(0.0, 0.0, 2.0), Vec3::Z);
        let hit = embree.intersect(&up).unwrap();
        assert_eq!(hit.primitive, 2, "spheres follow the triangles");
        assert!((hit.t - 2.0).abs() < 1e-5);
        let inside = Ray::new(Vec3::new(0.0, 0.0, 5.0), Vec3::X);
        assert!((embree.intersect(&inside).unwrap().t - 1.0).abs() < 1e-5);
        assert!(embree
            .intersect(&Ray::new(Vec3::new(3.0, 0.0, 2.0), Vec3::Z))
            .is_none());
    }

    #[test]
    fn every_query_path_agrees_with_single_rays() {
        let base = Embree::build(&unit_square()).unwrap();
        let mut segments = Vec::new();
        for i in 0..37 {
            let x = -1.5 + 3.0 * (i as f32 + 0.5) / 37.0;
            segments.push(Ray::with_t_max(Vec3::new(x, 0.3, 2.0), -Vec3::Z, 2.5));
            segments.push(Ray::with_t_max(Vec3::new(x, 0.3, 2.0), -Vec3::Z, 1.5));
            segments.push(Ray::new(Vec3::new(x * 0.5, 0.0, 2.0), Vec3::Z));
        }
        segments.push(Ray::new(Vec3::new(f32::NAN, 0.0, 2.0), -Vec3::Z));
        segments.push(Ray::with_t_max(Vec3::new(0.0, 0.0, 2.0), -Vec3::Z, -1.0));
        let expected: Vec<bool> = segments
            .iter()
            .map(|s| {
                let x = s.origin.x;
                s.is_valid()
                    && if s.direction.z < 0.0 {
                        x.abs() < 1.0 && s.t_max >= 2.0
                    } else {
                        x.abs() < 1.0
                    }
            })
            .collect();
        let mut embree = base;
        for path in [
            QueryPath::Single,
            QueryPath::Packet8,
            QueryPath::Packet16,
            QueryPath::Stream,
        ] {
            for flush in [false, true] {
                embree = embree.with_query_path(path).with_flush_denormals(flush);
                let mut answers = vec![true; segments.len()];
                embree.occluded(&segments, &mut answers);
                assert_eq!(answers, expected, "{path:?} flush={flush}");
            }
        }
    }

    #[test]
    fn column_batches_agree_with_ray_batches_on_every_path() {
        let base = Embree::build(&unit_square()).unwrap();
        // Unbounded rays, 75 of them (partial packets), one with a NaN origin and
        // one with a zero direction (inactive lanes answer false).
        let mut rays = Vec::new();
        for i in 0..73 {
            let x = -1.5 + 3.0 * (i as f32 + 0.5) / 73.0;
            let direction = if i % 2 == 0 { -Vec3::Z } else { Vec3::Z };
            rays.push(Ray::new(Vec3::new(x, 0.3, 2.0), direction));
        }
        rays.push(Ray::new(Vec3::new(f32::NAN, 0.0, 2.0), -Vec3::Z));
        rays.push(Ray::new(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO));
        let columns: Vec<Vec<f32>> = (0..6)
            .map(|c| {
                rays.iter()
                    .map(|r| {
                        if c < 3 {
                            r.origin[c]
                        } else {
                            r.direction[c - 3]
                        }
                    })
                    .collect()
            })
            .collect();
        let mut embree = base;
        let mut hits = 0;
        for path in [
            QueryPath::Single,
            QueryPath::Packet8,
            QueryPath::Packet16,
            QueryPath::Stream,
        ] {
            embree = embree.with_query_path(path);
            let mut expected = vec![true; rays.len()];
            embree.occluded(&rays, &mut expected);
            let mut answers = vec![true; rays.len()];
            embree.occluded_columns(std::array::from_fn(|c| columns[c].as_slice()), &mut answers);
            assert_eq!(answers, expected, "{path:?}");
            assert!(!answers[73] && !answers[74]);
            hits = answers.iter().filter(|&&h| h).count();
        }
        assert!(
            hits > 10 && hits < 70,
            "{hits} hits: the set must mix answers"
        );
    }

    #[test]
    fn the_soa_stream_handles_several_batches_and_misaligned_columns() {
        let embree = Embree::build(&unit_square())
            .unwrap()
            .with_query_path(QueryPath::Stream);
        // 3 batches of the stream and a bit; every 97th ray untraceable.
        let n = 2 * soa::BATCH + 45;
        let rays: Vec<Ray> = (0..n)
            .map(|i| {
                let x = -1.5 + 3.0 * (i as f32 * 0.618).fract();
                let origin = if i % 97 == 50 {
                    Vec3::new(f32::INFINITY, 0.0, 2.0)
                } else {
                    Vec3::new(x, 0.2, 2.0)
                };
                Ray::new(
                    origin,
                    Vec3::new(0.01 * (i % 7) as f32, 0.0, -1.0).normalize(),
                )
            })
            .collect();
        let mut columns: Vec<Vec<f32>> = vec![Vec::new(); 6];
        for ray in &rays {
            for c in 0..3 {
                columns[c].push(ray.origin[c]);
                columns[c + 3].push(ray.direction[c]);
            }
        }
        let mut expected = vec![false; n];
        for (ray, answer) in rays.iter().zip(&mut expected) {
            *answer = embree.occluded1(ray);
        }
        // From the start (allocator-aligned) and from the second ray (4 bytes off).
        for skip in [0usize, 1] {
            let mut answers = vec![true; n - skip];
            embree.occluded_columns(std::array::from_fn(|c| &columns[c][skip..]), &mut answers);
            assert_eq!(answers, expected[skip..], "skip {skip}");
        }
        let hits = expected.iter().filter(|&&h| h).count();
        assert!(
            hits > n / 5 && hits < n - n / 5,
            "{hits} of {n}: a mixed set"
        );
        assert!(!expected[50] && !expected[147]);
    }

    #[test]
    fn empty_and_invalid_geometry_are_input_errors() {
        let error = Embree::build(&Geometry::default()).err().unwrap();
        assert_eq!(error.exit_code(), 2);
        let mut bad = unit_square();
        bad.triangles.push([0, 1, 9]);
        assert_eq!(Embree::build(&bad).err().unwrap().exit_code(), 2);
    }
}
