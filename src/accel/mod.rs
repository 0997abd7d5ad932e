//! Geometric back ends and the closest-hit query.
//!
//! Two query traits are kept apart, as pbrt's `Intersect`/`IntersectP` are:
//! [`Intersector`] answers "what does this ray hit first" (camera rays), and
//! [`crate::visibility::Visibility`] answers "is this segment blocked" in batches
//! (shadow rays, dataset labels). Back ends: [`embree`] (Intel Embree 3 over FFI,
//! the ground truth), [`bvh`] (pure Rust on `obvhs`) and [`brute`] (O(n) loops, for
//! tests). [`embree`] exists only with the cargo feature `embree` (on by default);
//! without it [`Backend::Embree`] is refused by [`build_backend`] with an input
//! error, and [`Backend::ground_truth`] is the BVH. All of them hold only the occluder's [`Geometry`]; they return a minimal
//! [`Hit`] and the one function [`surface_point`] turns it into a point, normal and
//! error bound, so every back end feeds the integrator identical inputs.
//!
//! Any invalid ray (NaN or infinite components, zero direction, `t_max < 0`, see
//! [`Ray::is_valid`]) is answered "no hit" / "not occluded" by every back end.

pub mod brute;
pub mod bvh;
#[cfg(feature = "embree")]
pub mod embree;
pub mod primitives;

use crate::geometry::{gamma, Ray, SurfacePoint};
use crate::scene::Geometry;
use glam::Vec3;

/// A minimal closest hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f32,
    /// Primitive id: triangles first, then spheres (see [`Geometry`]).
    pub primitive: u32,
    /// Barycentric weight of the triangle's second vertex (0 for spheres).
    pub u: f32,
    /// Barycentric weight of the triangle's third vertex (0 for spheres).
    pub v: f32,
}

/// Closest-hit queries. Implementations are immutable and shared between threads;
/// callers parallelise over batches. A back end's name is its
/// [`crate::visibility::Visibility::name`] (every back end answers both queries).
pub trait Intersector: Send + Sync {
    /// The closest hit with `0 < t ≤ ray.t_max`, if any.
    fn intersect(&self, ray: &Ray) -> Option<Hit>;

    /// Closest hits of many rays; `hits.len() == rays.len()`.
    fn intersect_batch(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        for (ray, hit) in rays.iter().zip(hits.iter_mut()) {
            *hit = self.intersect(ray);
        }
    }
}

/// Build the surface point of `hit` on `geometry` for `ray`: position, unit
/// geometric normal (facing against the ray) and a conservative error bound
/// (pbrt-v4 §6.8: γ₇ Σ|bᵢ pᵢ| for triangles from barycentrics, γ₅ |p| for spheres
/// after reprojection onto the surface).
pub fn surface_point(geometry: &Geometry, ray: &Ray, hit: &Hit) -> SurfacePoint {
    let primitive = hit.primitive as usize;
    let (position, mut normal, error) = if primitive < geometry.triangles.len() {
        let [p0, p1, p2] = geometry.triangle(primitive);
        let b0 = 1.0 - hit.u - hit.v;
        let position = b0 * p0 + hit.u * p1 + hit.v * p2;
        let error = gamma(7) * ((b0 * p0).abs() + (hit.u * p1).abs() + (hit.v * p2).abs());
        let normal = (p1 - p0).cross(p2 - p0).normalize_or_zero();
        (position, normal, error)
    } else {
        let sphere = geometry.spheres[primitive - geometry.triangles.len()];
        let offset = ray.at(hit.t) - sphere.center;
        let length = offset.length();
        let normal = if length > 0.0 {
            offset / length
        } else {
            Vec3::Z
        };
        // Reproject onto the sphere to cancel the error of o + t·d (pbrt-v4 §6.8.5).
        let local = normal * sphere.radius;
        let position = sphere.center + local;
        let error = gamma(5) * local.abs() + gamma(1) * position.abs();
        (position, normal, error)
    };
    if normal.dot(ray.direction) > 0.0 {
        normal = -normal;
    }
    SurfacePoint {
        position,
        normal,
        error,
    }
}

/// A back end that answers both queries.
pub trait Tracer: Intersector + crate::visibility::Visibility {}
impl<T: Intersector + crate::visibility::Visibility> Tracer for T {}

/// Which geometric back end to use (chosen at run time).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Intel Embree 3, robust mode (the ground truth).
    Embree,
    /// The pure-Rust BVH on obvhs.
    Bvh,
    /// Brute force (tests and tiny scenes only).
    Brute,
}

/// Whether this build has the Embree back end (the cargo feature `embree`).
pub const EMBREE_AVAILABLE: bool = cfg!(feature = "embree");

/// The message every Embree-only request gets in a build without Embree.
pub const EMBREE_MISSING: &str = "this rayvis was built without Embree (cargo feature `embree` \
     off): use the BVH (`--backend bvh`, `--visibility bvh`), or rebuild with the default \
     features and libembree-dev installed";

impl Backend {
    /// Every geometric back end, the ground truth first.
    pub const ALL: [Backend; 3] = [Backend::Embree, Backend::Bvh, Backend::Brute];

    /// The name used on the command line, in JSON and by the back end's
    /// [`crate::visibility::Visibility::name`].
    pub fn name(self) -> &'static str {
        match self {
            Backend::Embree => "embree",
            Backend::Bvh => "bvh",
            Backend::Brute => "brute",
        }
    }

    /// The back end that labels datasets and answers ground-truth queries by
    /// default: Embree when this build has it, otherwise the watertight BVH (which
    /// `rayvis crosscheck` and the test suite check against Embree in builds that
    /// have both).
    pub const fn ground_truth() -> Backend {
        if EMBREE_AVAILABLE {
            Backend::Embree
        } else {
            Backend::Bvh
        }
    }
}

/// Build the chosen back end over `geometry`. [`Backend::Embree`] in a build
/// without Embree is an input error ([`EMBREE_MISSING`]).
pub fn build_backend(
    backend: Backend,
    geometry: &Geometry,
) -> crate::Result<std::sync::Arc<dyn Tracer>> {
    Ok(match backend {
        #[cfg(feature = "embree")]
        Backend::Embree => std::sync::Arc::new(embree::Embree::build(geometry)?),
        #[cfg(not(feature = "embree"))]
        Backend::Embree => return Err(crate::Error::input(EMBREE_MISSING)),
        Backend::Bvh => std::sync::Arc::new(bvh::Bvh::build(geometry)?),
        Backend::Brute => std::sync::Arc::new(brute::BruteForce::new(geometry)),
    })
}
