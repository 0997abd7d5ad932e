//! Algorithm 1 of the thesis (SAMPLEVISIBILITY, §4.1.3) and the naive sampler
//! (§4.1.2), scalar and batched.
//!
//! A sample is a ray `(p, ω)`: the position `p` has radius `R` drawn by the radial
//! law between `r_min` and `r_max` (thesis line 10: `R = R_min + ξ (R_max − R_min)`,
//! or uniform in the shell's volume) and a uniform direction `s` on the sphere,
//! `p = R s`; `ω` is uniform in the cone from `p` toward the object's bounding
//! sphere of radius `r_min` centred at the origin (`sin θ_max = r_min / |p|`, no
//! `acos`; `1 − cos θ_max = sin²θ_max / (1 + cos θ_max)` so tiny cones keep their
//! spread; at `|p| = r_min` the cone is the hemisphere toward the centre), or
//! uniform on the sphere for the naive sampler. The label (computed elsewhere) is
//! `y = 1` when the ray hits the object (occluded), `y = 0` when it escapes.
//!
//! Random numbers: each sample consumes exactly [`UNIFORMS_PER_RAY`] = 5 uniforms
//! `[ξ_R, u₁, u₂, v₁, v₂]`: ξ for the radius, `(u₁, u₂)` for the position on the
//! sphere, `(v₁, v₂)` for the direction ([`ray_from_uniforms`]). [`sample_ray`]
//! draws all five from one stream, in that order. The batched [`sample_rays`]
//! draws uniform `k` of every ray from its own stream, lane `k` of [`Lanes`]
//! (five PCG32 streams, each drawn [`CHUNK`] at a time on vector lanes by jumping
//! ahead, see [`crate::sampling::lanes`]). Its warps are written branch-free
//! (polynomial `sin`/`cos` of `2πu`, Newton `cbrt`, the branch-free Duff frame)
//! over structure-of-arrays chunks so that the compiler vectorises them (AVX-512
//! or AVX2, chosen at run time), and it allocates nothing. Both forms run the
//! same arithmetic on the same uniforms, bit for bit.

use crate::geometry::Ray;
use crate::sampling::rng::uniform_f32;
use crate::sampling::warps::uniform_cone_fast;
use crate::scene::{DirectionSampler, RadialLaw, SamplingParams};
use glam::Vec3;
use rand::RngCore;

pub use crate::sampling::lanes::{Lanes, UNIFORMS_PER_RAY};
pub use crate::sampling::warps::sin_cos_turns;

/// Cube root of a finite `x > 0` (normal range), branch-free: a bit-level first
/// guess refined by three Newton steps; relative error ≈ 1 ulp.
#[inline(always)]
pub fn cbrt_positive(x: f32) -> f32 {
    let mut y = f32::from_bits(x.to_bits() / 3 + 0x2A51_37A0);
    for _ in 0..3 {
        y = y - (y * y * y - x) / (3.0 * y * y);
    }
    y
}

/// Radius for the uniform `ξ ∈ [0, 1)` under the radial law, never below `r_min`.
#[inline(always)]
pub fn sample_radius(params: &SamplingParams, xi: f32) -> f32 {
    let radius = match params.radial {
        // Thesis line 10: R = R_min + ξ (R_max − R_min).
        RadialLaw::Uniform => params.r_min + xi * (params.r_max - params.r_min),
        // Inverse CDF of r² on [R_min, R_max]: R³ = R_min³ + ξ (R_max³ − R_min³).
        RadialLaw::Volume => {
            let lo = params.r_min * params.r_min * params.r_min;
            let hi = params.r_max * params.r_max * params.r_max;
            cbrt_positive(lo + xi * (hi - lo))
        }
    };
    radius.max(params.r_min)
}

/// Uniform direction on the unit sphere for `(u1, u2)`; pdf `1 / 4π`.
/// `z = 1 − 2u₁`, `√(1 − z²) = 2√(u₁(1 − u₁))` without cancellation near the poles.
#[inline(always)]
pub fn uniform_sphere_fast(u1: f32, u2: f32) -> Vec3 {
    let z = 1.0 - 2.0 * u1;
    let r = 2.0 * (u1 * (1.0 - u1)).max(0.0).sqrt();
    let (sin_phi, cos_phi) = sin_cos_turns(u2);
    Vec3::new(r * cos_phi, r * sin_phi, z)
}

/// `1 − cos θ_max` of the cone from a point at distance `distance ≥ r_min` from the
/// centre toward the sphere of radius `r_min`: `sin²θ_max / (1 + cos θ_max)` with
/// `sin θ_max = r_min / distance` (no `acos`); 1 (the hemisphere) at `distance = r_min`.
#[inline(always)]
pub fn cone_one_minus_cos(r_min: f32, distance: f32) -> f32 {
    let ratio = r_min / distance;
    let sin2 = (ratio * ratio).min(1.0);
    let cos_theta_max = (1.0 - sin2).max(0.0).sqrt();
    sin2 / (1.0 + cos_theta_max)
}

/// One Algorithm-1 ray from its five uniforms `[ξ_R, u₁, u₂, v₁, v₂]`.
#[inline(always)]
pub fn ray_from_uniforms(params: &SamplingParams, u: [f32; UNIFORMS_PER_RAY]) -> Ray {
    let radius = sample_radius(params, u[0]);
    let unit = uniform_sphere_fast(u[1], u[2]);
    let position = radius * unit;
    let direction = match params.sampler {
        DirectionSampler::Naive => uniform_sphere_fast(u[3], u[4]),
        // Axis toward the centre is −s exactly (|s| = 1 to rounding), distance R.
        DirectionSampler::Cone => {
            uniform_cone_fast(-unit, cone_one_minus_cos(params.r_min, radius), u[3], u[4])
        }
    };
    Ray::new(position, direction)
}

/// Direction at `position` for uniforms `(u1, u2)` under the parameters' sampler
/// (the cone's axis is `−position / |position|`).
#[inline]
pub fn sample_direction(params: &SamplingParams, position: Vec3, u1: f32, u2: f32) -> Vec3 {
    match params.sampler {
        DirectionSampler::Naive => uniform_sphere_fast(u1, u2),
        DirectionSampler::Cone => {
            let distance = position.length();
            let axis = if distance > 0.0 {
                -position / distance
            } else {
                Vec3::Z
            };
            uniform_cone_fast(
                axis,
                cone_one_minus_cos(params.r_min, distance.max(params.r_min)),
                u1,
                u2,
            )
        }
    }
}

/// One Algorithm-1 ray from five uniforms drawn from `rng`, in this order: ξ for
/// the radius, two for the position on the sphere, two for the direction.
#[inline]
pub fn sample_ray(params: &SamplingParams, rng: &mut impl RngCore) -> Ray {
    let mut u = [0.0f32; UNIFORMS_PER_RAY];
    for value in &mut u {
        *value = uniform_f32(rng);
    }
    ray_from_uniforms(params, u)
}

/// Rays per chunk of [`sample_rays`] and [`sample_columns`] (stack buffers,
/// structure of arrays).
pub const CHUNK: usize = crate::sampling::lanes::FILL;

/// Columns of up to [`CHUNK`] rays: origin x, y, z then direction x, y, z,
/// aligned to 64 bytes (Embree's structure-of-arrays stream reads them in place).
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayColumns(pub [[f32; CHUNK]; 6]);

impl Default for RayColumns {
    fn default() -> Self {
        RayColumns([[0.0; CHUNK]; 6])
    }
}

impl std::ops::Deref for RayColumns {
    type Target = [[f32; CHUNK]; 6];
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for RayColumns {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

/// The next `count ≤ CHUNK` samples from `lanes` as columns: ray `i` is column
/// entry `i` of `out` (the rays [`sample_rays`] makes, bit for bit).
pub fn sample_columns(
    params: &SamplingParams,
    lanes: &mut Lanes,
    count: usize,
    out: &mut RayColumns,
) {
    assert!(count <= CHUNK, "at most CHUNK rays per call");
    sample_chunk_dispatch(params, lanes, count, out);
}

/// Fill `rays` with consecutive samples from `lanes` (ray `i` is
/// [`ray_from_uniforms`] of the `i`-th [`Lanes::next_uniforms`], bit for bit). Uniforms are
/// drawn in chunks into stack buffers laid out as structures of arrays, and the
/// warps run over a chunk in one fixed-length loop the compiler vectorises;
/// nothing is allocated.
pub fn sample_rays(params: &SamplingParams, lanes: &mut Lanes, rays: &mut [Ray]) {
    let mut out = RayColumns::default();
    for chunk in rays.chunks_mut(CHUNK) {
        sample_columns(params, lanes, chunk.len(), &mut out);
        for (i, ray) in chunk.iter_mut().enumerate() {
            *ray = Ray::new(
                Vec3::new(out[0][i], out[1][i], out[2][i]),
                Vec3::new(out[3][i], out[4][i], out[5][i]),
            );
        }
    }
}

/// One monomorphised loop per (law, sampler) so the match is hoisted.
#[inline(always)]
fn warp_chunk_by_params(
    p: &SamplingParams,
    uniforms: &[[f32; CHUNK]; UNIFORMS_PER_RAY],
    out: &mut [[f32; CHUNK]; 6],
) {
    match (p.radial, p.sampler) {
        (RadialLaw::Uniform, DirectionSampler::Cone) => warp_chunk::<0, 0>(p, uniforms, out),
        (RadialLaw::Uniform, DirectionSampler::Naive) => warp_chunk::<0, 1>(p, uniforms, out),
        (RadialLaw::Volume, DirectionSampler::Cone) => warp_chunk::<1, 0>(p, uniforms, out),
        (RadialLaw::Volume, DirectionSampler::Naive) => warp_chunk::<1, 1>(p, uniforms, out),
    }
}

/// Draw the uniforms of the next `count` rays and warp the whole chunk.
#[inline(always)]
fn sample_chunk(p: &SamplingParams, lanes: &mut Lanes, count: usize, out: &mut RayColumns) {
    let mut uniforms = [[0.0f32; CHUNK]; UNIFORMS_PER_RAY];
    lanes.fill(count, &mut uniforms);
    warp_chunk_by_params(p, &uniforms, out);
}

crate::multiversion! {
    /// [`sample_chunk`] at the active instruction set level (AVX-512's `vpmullq`
    /// for the lanes' 64-bit multiplies and 16-wide warps, AVX2's 8-wide ones).
    /// Rust never contracts `a · b + c` into a fused multiply-add and every
    /// operation used is correctly rounded or exact, so the results are the
    /// scalar ones bit for bit on every level.
    fn sample_chunk_dispatch(
        p: &SamplingParams,
        lanes: &mut Lanes,
        count: usize,
        out: &mut RayColumns,
    ) => sample_chunk
}

/// The warps over a whole chunk (lanes past the rays in use compute on stale
/// uniforms in `[0, 1)` and are ignored).
#[inline(always)]
fn warp_chunk<const LAW: u8, const SAMPLER: u8>(
    params: &SamplingParams,
    uniforms: &[[f32; CHUNK]; UNIFORMS_PER_RAY],
    out: &mut [[f32; CHUNK]; 6],
) {
    let fixed = SamplingParams {
        radial: if LAW == 0 {
            RadialLaw::Uniform
        } else {
            RadialLaw::Volume
        },
        sampler: if SAMPLER == 0 {
            DirectionSampler::Cone
        } else {
            DirectionSampler::Naive
        },
        ..*params
    };
    for i in 0..CHUNK {
        let u = [
            uniforms[0][i],
            uniforms[1][i],
            uniforms[2][i],
            uniforms[3][i],
            uniforms[4][i],
        ];
        let ray = ray_from_uniforms(&fixed, u);
        out[0][i] = ray.origin.x;
        out[1][i] = ray.origin.y;
        out[2][i] = ray.origin.z;
        out[3][i] = ray.direction.x;
        out[4][i] = ray.direction.y;
        out[5][i] = ray.direction.z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{stream, Domain};

    fn params(radial: RadialLaw, sampler: DirectionSampler) -> SamplingParams {
        SamplingParams {
            alpha: 0.15,
            r_min: 1.0,
            r_max: 7.0,
            radial,
            sampler,
        }
    }

    #[test]
    fn cbrt_matches_std_on_the_shell_range() {
        for i in 0..=10_000 {
            let x = 1.0 + 342.0 * i as f32 / 10_000.0;
            let ours = cbrt_positive(x);
            let reference = (x as f64).cbrt();
            assert!(((ours as f64 - reference) / reference).abs() < 3e-7, "{x}");
        }
        assert!((cbrt_positive(1e-3) - 0.1).abs() < 1e-7);
    }

    #[test]
    fn batched_rays_equal_scalar_rays_bit_for_bit_at_every_level() {
        use crate::support::isa::{available_levels, with_isa};
        for level in available_levels() {
            with_isa(level, batched_rays_equal_scalar_rays);
        }
    }

    fn batched_rays_equal_scalar_rays() {
        for radial in [RadialLaw::Uniform, RadialLaw::Volume] {
            for sampler in [DirectionSampler::Cone, DirectionSampler::Naive] {
                let p = params(radial, sampler);
                let mut a = Lanes::new(9, Domain::Dataset, 3);
                let mut b = a.clone();
                let mut batch = vec![Ray::new(Vec3::ZERO, Vec3::Z); 1000];
                sample_rays(&p, &mut a, &mut batch);
                for ray in &batch {
                    assert_eq!(*ray, ray_from_uniforms(&p, b.next_uniforms()));
                }
                // The scalar form on one stream runs the same arithmetic.
                let mut one = stream(9, Domain::Dataset, 3);
                let mut copy = one.clone();
                let u: [f32; UNIFORMS_PER_RAY] = std::array::from_fn(|_| uniform_f32(&mut copy));
                assert_eq!(sample_ray(&p, &mut one), ray_from_uniforms(&p, u));
            }
        }
    }

    #[test]
    fn directions_are_unit_and_cone_rays_aim_at_the_bounding_sphere() {
        let p = params(RadialLaw::Uniform, DirectionSampler::Cone);
        let mut lanes = Lanes::new(1, Domain::Dataset, 0);
        let mut rays = vec![Ray::new(Vec3::ZERO, Vec3::Z); 20_000];
        sample_rays(&p, &mut lanes, &mut rays);
        for ray in &rays {
            let r = ray.origin.length();
            assert!((1.0 - 1e-5..=7.0 + 1e-5).contains(&r), "{r}");
            assert!((ray.direction.length() - 1.0).abs() < 1e-5);
            // Distance from the centre to the ray's line ≤ r_min (to rounding).
            let t = -ray.origin.dot(ray.direction);
            assert!(t >= -1e-4, "cone points away from the centre");
            let closest = (ray.origin + t * ray.direction).length();
            assert!(
                closest <= 1.0 + 1e-4,
                "misses the bounding sphere: {closest}"
            );
        }
    }
}
