//! Triangle leaves of the BVH in structure-of-arrays form: a [`TrianglePacket`]
//! holds up to [`LANES`] triangles, one lane each, and [`PacketRay`] runs the
//! watertight test of [`crate::accel::primitives`] on all lanes at once (plain
//! fixed-length loops the compiler turns into vector instructions at every
//! instruction set level).
//!
//! Contract: lane `i` of [`PacketRay::hits`] answers exactly what
//! [`ShearedRay::intersect`](crate::accel::primitives::ShearedRay::intersect)
//! answers for that triangle: the same hit or miss and the same `t`, `u`, `v`
//! (compared with `==`; only the sign of a zero `u` or `v` may differ). Each lane
//! computes the same correctly rounded operations in the same order: the
//! scalar test's row vectors `e_kx − sx·e_kz` (exact zeros and ones apart from
//! `−sx`) make its dot products round as `a_kx − sx·a_kz` does, which is what a
//! lane computes, up to the sign of a zero result (see the scalar test's docs;
//! no decision depends on that sign). Edge functions that round to zero are
//! recomputed in f64 for their lane, as the scalar test does. Unused lanes of a
//! packet repeat its last triangle, so they can only repeat its answer.

use crate::accel::primitives::Shear;
use crate::geometry::Ray;
use glam::Vec3;

/// Triangles per packet.
pub const LANES: usize = 4;

/// Up to [`LANES`] triangles: `vertices[v][axis][lane]` is coordinate `axis` of
/// vertex `v` of the triangle in `lane` (144 bytes, 16-byte aligned).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(16))]
pub struct TrianglePacket {
    /// Vertex coordinates by vertex, axis and lane.
    pub vertices: [[[f32; LANES]; 3]; 3],
}

impl TrianglePacket {
    /// The packet of `triangles` (1 to [`LANES`] of them); the unused lanes
    /// repeat the last triangle.
    pub fn new(triangles: &[[Vec3; 3]]) -> TrianglePacket {
        assert!((1..=LANES).contains(&triangles.len()), "1 to 4 triangles");
        let mut vertices = [[[0.0; LANES]; 3]; 3];
        for lane in 0..LANES {
            let triangle = triangles[lane.min(triangles.len() - 1)];
            for (v, vertex) in triangle.iter().enumerate() {
                for axis in 0..3 {
                    vertices[v][axis][lane] = vertex[axis];
                }
            }
        }
        TrianglePacket { vertices }
    }

    /// The triangle in `lane`.
    pub fn triangle(&self, lane: usize) -> [Vec3; 3] {
        std::array::from_fn(|v| {
            Vec3::new(
                self.vertices[v][0][lane],
                self.vertices[v][1][lane],
                self.vertices[v][2][lane],
            )
        })
    }
}

/// Per-lane answers of one packet test.
#[derive(Clone, Copy, Debug)]
pub struct PacketHits {
    /// Bit `lane` set: that lane's triangle is hit with `0 < t ≤ t_max`.
    pub mask: u32,
    /// Ray parameter of each lane (meaningful where `mask` is set).
    pub t: [f32; LANES],
    /// Weight of `v1` of each lane.
    pub u: [f32; LANES],
    /// Weight of `v2` of each lane.
    pub v: [f32; LANES],
}

/// A ray prepared for packet tests: Woop et al.'s axes and shear ([`Shear`]),
/// and the origin's coordinates in the order of the axes.
#[derive(Clone, Copy, Debug)]
pub struct PacketRay {
    origin: [f32; 3],
    axes: [usize; 3],
    shear: [f32; 3],
}

/// Four lanes of `f32` with the operations the packet test needs, each
/// correctly rounded per lane: SSE on x86-64 (every x86-64 CPU has it), plain
/// arrays elsewhere.
#[derive(Clone, Copy)]
struct F4(
    #[cfg(target_arch = "x86_64")] std::arch::x86_64::__m128,
    #[cfg(not(target_arch = "x86_64"))] [f32; LANES],
);

#[cfg(target_arch = "x86_64")]
impl F4 {
    #[inline(always)]
    fn splat(value: f32) -> F4 {
        // SAFETY (every intrinsic of this impl): SSE is part of x86-64.
        F4(unsafe { std::arch::x86_64::_mm_set1_ps(value) })
    }
    #[inline(always)]
    fn load(values: &[f32; LANES]) -> F4 {
        // SAFETY: `values` is 16-byte aligned (a row of an aligned packet).
        F4(unsafe { std::arch::x86_64::_mm_load_ps(values.as_ptr()) })
    }
    #[inline(always)]
    fn to_array(self) -> [f32; LANES] {
        let mut out = [0.0; LANES];
        unsafe { std::arch::x86_64::_mm_storeu_ps(out.as_mut_ptr(), self.0) };
        out
    }
    #[inline(always)]
    fn add(self, other: F4) -> F4 {
        F4(unsafe { std::arch::x86_64::_mm_add_ps(self.0, other.0) })
    }
    #[inline(always)]
    fn sub(self, other: F4) -> F4 {
        F4(unsafe { std::arch::x86_64::_mm_sub_ps(self.0, other.0) })
    }
    #[inline(always)]
    fn mul(self, other: F4) -> F4 {
        F4(unsafe { std::arch::x86_64::_mm_mul_ps(self.0, other.0) })
    }
    #[inline(always)]
    fn div(self, other: F4) -> F4 {
        F4(unsafe { std::arch::x86_64::_mm_div_ps(self.0, other.0) })
    }
    /// Lanes where `self < other` (false for NaN).
    #[inline(always)]
    fn lt(self, other: F4) -> u32 {
        use std::arch::x86_64::*;
        unsafe { _mm_movemask_ps(_mm_cmplt_ps(self.0, other.0)) as u32 }
    }
    /// Lanes where `self ≤ other` (false for NaN).
    #[inline(always)]
    fn le(self, other: F4) -> u32 {
        use std::arch::x86_64::*;
        unsafe { _mm_movemask_ps(_mm_cmple_ps(self.0, other.0)) as u32 }
    }
    /// Lanes where `self == other` (false for NaN; `−0 == +0`).
    #[inline(always)]
    fn eq(self, other: F4) -> u32 {
        use std::arch::x86_64::*;
        unsafe { _mm_movemask_ps(_mm_cmpeq_ps(self.0, other.0)) as u32 }
    }
}

#[cfg(not(target_arch = "x86_64"))]
impl F4 {
    #[inline(always)]
    fn splat(value: f32) -> F4 {
        F4([value; LANES])
    }
    #[inline(always)]
    fn load(values: &[f32; LANES]) -> F4 {
        F4(*values)
    }
    #[inline(always)]
    fn to_array(self) -> [f32; LANES] {
        self.0
    }
    #[inline(always)]
    fn add(self, other: F4) -> F4 {
        F4(std::array::from_fn(|l| self.0[l] + other.0[l]))
    }
    #[inline(always)]
    fn sub(self, other: F4) -> F4 {
        F4(std::array::from_fn(|l| self.0[l] - other.0[l]))
    }
    #[inline(always)]
    fn mul(self, other: F4) -> F4 {
        F4(std::array::from_fn(|l| self.0[l] * other.0[l]))
    }
    #[inline(always)]
    fn div(self, other: F4) -> F4 {
        F4(std::array::from_fn(|l| self.0[l] / other.0[l]))
    }
    #[inline(always)]
    fn lt(self, other: F4) -> u32 {
        (0..LANES).fold(0, |m, l| m | (u32::from(self.0[l] < other.0[l]) << l))
    }
    #[inline(always)]
    fn le(self, other: F4) -> u32 {
        (0..LANES).fold(0, |m, l| m | (u32::from(self.0[l] <= other.0[l]) << l))
    }
    #[inline(always)]
    fn eq(self, other: F4) -> u32 {
        (0..LANES).fold(0, |m, l| m | (u32::from(self.0[l] == other.0[l]) << l))
    }
}

/// One vertex of every lane relative to the ray origin, sheared so that the
/// ray is +z: `(a_kx − sx·a_kz, a_ky − sy·a_kz, sz·a_kz)`.
#[inline(always)]
fn sheared(ray: &PacketRay, vertex: &[[f32; LANES]; 3]) -> [F4; 3] {
    let [kx, ky, kz] = ray.axes;
    // Explicit splats: `array::map` here was left out of line.
    let (ox, oy, oz) = (
        F4::splat(ray.origin[0]),
        F4::splat(ray.origin[1]),
        F4::splat(ray.origin[2]),
    );
    let (sx, sy, sz) = (
        F4::splat(ray.shear[0]),
        F4::splat(ray.shear[1]),
        F4::splat(ray.shear[2]),
    );
    let relative_z = F4::load(&vertex[kz]).sub(oz);
    [
        F4::load(&vertex[kx]).sub(ox).sub(sx.mul(relative_z)),
        F4::load(&vertex[ky]).sub(oy).sub(sy.mul(relative_z)),
        sz.mul(relative_z),
    ]
}

impl PacketRay {
    /// Prepare `ray` (finite, non-zero direction).
    #[inline]
    pub fn new(ray: &Ray) -> PacketRay {
        let Shear { axes, mut shear } = Shear::new(ray.direction);
        // `sz = 1/d_kz` overflows for a direction below about 2⁻¹²⁶: the
        // scalar test's row `sz·e_kz` then holds `∞·0 = NaN`, so its sheared z
        // is NaN for every vertex and it reports no hit; a NaN `sz` gives the
        // lanes the same NaN.
        if !shear[2].is_finite() {
            shear[2] = f32::NAN;
        }
        PacketRay {
            origin: [
                ray.origin[axes[0]],
                ray.origin[axes[1]],
                ray.origin[axes[2]],
            ],
            axes,
            shear,
        }
    }

    /// Watertight test of every lane of `packet` for hits with `0 < t ≤ t_max`
    /// (module docs: lane for lane the scalar test's answers).
    #[inline(always)]
    pub fn hits(&self, packet: &TrianglePacket, t_max: f32) -> PacketHits {
        let [ax, ay, az] = sheared(self, &packet.vertices[0]);
        let [bx, by, bz] = sheared(self, &packet.vertices[1]);
        let [cx, cy, cz] = sheared(self, &packet.vertices[2]);
        // Scaled barycentrics; lanes with an exact zero are redone in f64.
        let mut e0 = cx.mul(by).sub(cy.mul(bx));
        let mut e1 = ax.mul(cy).sub(ay.mul(cx));
        let mut e2 = bx.mul(ay).sub(by.mul(ax));
        let zero = F4::splat(0.0);
        let redo = e0.eq(zero) | e1.eq(zero) | e2.eq(zero);
        if redo != 0 {
            let edges = redo_in_f64(redo, [ax, ay, bx, by, cx, cy], [e0, e1, e2]);
            [e0, e1, e2] = edges;
        }
        // Edge functions of mixed signs: the ray passes outside.
        let negative = e0.lt(zero) | e1.lt(zero) | e2.lt(zero);
        let positive = zero.lt(e0) | zero.lt(e1) | zero.lt(e2);
        let det = e0.add(e1).add(e2);
        // Scaled distance compared against t_max·det before dividing; a
        // non-finite or zero determinant passes neither range.
        let t_scaled = e0.mul(az).add(e1.mul(bz)).add(e2.mul(cz));
        let bound = F4::splat(t_max).mul(det);
        let finite = det.lt(F4::splat(f32::INFINITY)) & F4::splat(f32::NEG_INFINITY).lt(det);
        let in_front_negative = det.lt(zero) & t_scaled.lt(zero) & bound.le(t_scaled);
        let in_front_positive = zero.lt(det) & zero.lt(t_scaled) & t_scaled.le(bound);
        let inverse = F4::splat(1.0).div(det);
        let t = t_scaled.mul(inverse);
        let in_segment = zero.lt(t) & t.le(F4::splat(t_max));
        PacketHits {
            mask: !(negative & positive)
                & finite
                & (in_front_negative | in_front_positive)
                & in_segment,
            t: t.to_array(),
            u: e1.mul(inverse).to_array(),
            v: e2.mul(inverse).to_array(),
        }
    }
}

/// The scalar test's f64 recomputation of the edge functions, for the lanes set
/// in `lanes_to_redo` (rare: an edge function rounded to zero).
#[cold]
#[inline(never)]
fn redo_in_f64(lanes_to_redo: u32, sheared: [F4; 6], edges: [F4; 3]) -> [F4; 3] {
    let [ax, ay, bx, by, cx, cy] = sheared.map(|values| values.to_array().map(f64::from));
    let [mut e0, mut e1, mut e2] = edges.map(F4::to_array);
    for lane in (0..LANES).filter(|lane| lanes_to_redo & (1 << lane) != 0) {
        e0[lane] = (cx[lane] * by[lane] - cy[lane] * bx[lane]) as f32;
        e1[lane] = (ax[lane] * cy[lane] - ay[lane] * cx[lane]) as f32;
        e2[lane] = (bx[lane] * ay[lane] - by[lane] * ax[lane]) as f32;
    }
    [e0, e1, e2].map(|values| F4::load(&Aligned(values).0))
}

/// Four floats aligned for [`F4::load`].
#[repr(C, align(16))]
struct Aligned([f32; LANES]);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::primitives::ShearedRay;
    use crate::sampling::rng::{stream, uniform_f32, Domain};

    /// Lane for lane, the packet test and the scalar test agree: hit or miss,
    /// `t` to the bit, `u` and `v` by `==`.
    fn assert_agrees(ray: &Ray, triangles: &[[Vec3; 3]]) -> usize {
        let packet = TrianglePacket::new(triangles);
        let hits = PacketRay::new(ray).hits(&packet, ray.t_max);
        let scalar = ShearedRay::new(ray);
        let mut count = 0;
        for lane in 0..LANES {
            let [a, b, c] = packet.triangle(lane);
            let expected = scalar.intersect(ray.t_max, a, b, c);
            let got = hits.mask & (1 << lane) != 0;
            assert_eq!(
                got,
                expected.is_some(),
                "{ray:?} lane {lane}: {triangles:?}"
            );
            if let Some(hit) = expected {
                assert_eq!(
                    hits.t[lane].to_bits(),
                    hit.t.to_bits(),
                    "{ray:?} lane {lane}"
                );
                assert!(hits.u[lane] == hit.u && hits.v[lane] == hit.v, "{ray:?}");
                count += 1;
            }
        }
        count
    }

    #[test]
    fn packets_answer_as_the_scalar_test_on_random_triangles() {
        let mut rng = stream(21, Domain::Evaluation, 4);
        let mut uniform = || uniform_f32(&mut rng) * 2.0 - 1.0;
        let mut hits = 0;
        for index in 0..20_000 {
            let triangles: Vec<[Vec3; 3]> = (0..1 + index % LANES)
                .map(|_| std::array::from_fn(|_| Vec3::new(uniform(), uniform(), uniform())))
                .collect();
            let origin = Vec3::new(uniform(), uniform(), uniform()) * 3.0;
            // Half of the rays aim at a point of the first triangle (which the
            // other lanes may or may not also cover).
            let [a, b, c] = triangles[0];
            let (s, t) = (uniform().abs(), uniform().abs());
            let target = a + (b - a) * s.min(1.0 - t) + (c - a) * t;
            let mut direction = match index % 2 {
                0 => target - origin,
                _ => Vec3::new(uniform(), uniform(), uniform()),
            };
            // Zero and −0.0 components, tiny and huge lengths, short segments.
            if index % 5 == 0 {
                direction.x = if index % 10 == 0 { 0.0 } else { -0.0 };
            }
            let direction = direction * 10f32.powi(index as i32 % 7 - 3);
            let t_max = if index % 3 == 0 {
                f32::INFINITY
            } else {
                uniform().abs() * 4.0 / direction.length()
            };
            hits += assert_agrees(&Ray::with_t_max(origin, direction, t_max), &triangles);
        }
        assert!(hits > 5000, "only {hits} hits: a weak test");
    }

    #[test]
    fn edge_functions_that_round_to_zero_take_the_f64_path_in_their_lane() {
        // Axis-aligned rays through the shared edge and vertices of a grid of
        // triangles give exact zero edge functions; the lanes differ.
        let grid = |x: f32, y: f32| {
            [
                [
                    Vec3::new(x, y, 0.0),
                    Vec3::new(x + 1.0, y, 0.0),
                    Vec3::new(x + 1.0, y + 1.0, 0.0),
                ],
                [
                    Vec3::new(x, y, 0.0),
                    Vec3::new(x + 1.0, y + 1.0, 0.0),
                    Vec3::new(x, y + 1.0, 0.0),
                ],
            ]
        };
        let triangles: Vec<[Vec3; 3]> = [grid(0.0, 0.0), grid(1.0, 0.0)].concat();
        let mut hits = 0;
        for step in 0..=16 {
            let s = step as f32 / 8.0;
            for origin in [
                Vec3::new(s, s * 0.5, 1.0),
                Vec3::new(s, s, 1.0),
                Vec3::new(1.0, s, 2.0),
            ] {
                for direction in [
                    -Vec3::Z,
                    Vec3::new(0.0, 0.0, -3.0),
                    Vec3::new(-0.0, 0.0, -1.0),
                ] {
                    hits += assert_agrees(&Ray::new(origin, direction), &triangles);
                }
            }
        }
        assert!(hits > 50, "{hits}");
    }

    /// Triangles that stress the test: both windings, degenerate ones (a
    /// line, a point), edge-on to axis rays, tiny, huge and far from the origin.
    fn edge_case_triangles() -> Vec<[Vec3; 3]> {
        let unit = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let shifted = |triangle: [Vec3; 3], by: Vec3| triangle.map(|v| v + by);
        let scaled = |triangle: [Vec3; 3], by: f32| triangle.map(|v| v * by);
        vec![
            unit,
            [unit[0], unit[2], unit[1]],
            [Vec3::ZERO, Vec3::ONE, Vec3::splat(2.0)],
            [Vec3::splat(0.5); 3],
            [Vec3::ZERO, Vec3::X, Vec3::Z],
            scaled(unit, 1e-30),
            scaled(shifted(unit, Vec3::splat(-0.25)), 1e17),
            shifted(unit, Vec3::new(1e17, -1e17, 3e16)),
            [
                Vec3::new(-1.0, -1.0, 0.5),
                Vec3::new(3.0, -1.0, -0.5),
                Vec3::new(-1.0, 3.0, 0.0),
            ],
        ]
    }

    /// Rays that stress the test: every axis in both signs, −0.0 and zero
    /// components, subnormal, tiny and huge directions, origins on a vertex, on
    /// an edge, in the triangles' plane and far away.
    fn edge_case_rays() -> Vec<Ray> {
        let origins = [
            Vec3::new(0.25, 0.25, 1.0),
            Vec3::new(0.25, 0.25, -1.0),
            Vec3::ZERO,
            Vec3::new(0.5, 0.0, 0.0),
            Vec3::new(0.25, 0.25, 0.0),
            Vec3::new(0.3, 0.3, 1e17),
            Vec3::new(-2.0, 0.25, 0.25),
        ];
        let directions = [
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(-0.0, 0.0, -1.0),
            Vec3::X,
            Vec3::new(-1.0, 0.0, -0.0),
            Vec3::Y,
            -Vec3::Y,
            Vec3::new(0.0, 0.0, -1e-40),
            Vec3::new(1e-41, 1e-41, -1e-40),
            Vec3::new(0.0, 0.0, -1e-30),
            Vec3::new(1e17, -3e16, -1e18),
            Vec3::new(-0.25, -0.25, -1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(-1.0, 1.0, 1.0),
        ];
        let mut rays = Vec::new();
        for origin in origins {
            for direction in directions {
                rays.push(Ray::new(origin, direction));
                rays.push(Ray::with_t_max(origin, direction, 0.0));
                rays.push(Ray::with_t_max(origin, direction, 1.0 / direction.length()));
            }
        }
        rays
    }

    #[test]
    fn packets_answer_as_the_scalar_test_on_edge_cases() {
        let triangles = edge_case_triangles();
        let mut hits = 0;
        for ray in edge_case_rays() {
            // Every window of four consecutive triangles (wrapping), so each
            // triangle is tried in every lane.
            for start in 0..triangles.len() {
                let packet: Vec<[Vec3; 3]> = (0..LANES)
                    .map(|lane| triangles[(start + lane) % triangles.len()])
                    .collect();
                hits += assert_agrees(&ray, &packet);
            }
            // Segments ending exactly at a hit, and one ulp before it.
            let scalar = ShearedRay::new(&ray);
            for &[a, b, c] in &triangles {
                if let Some(hit) = scalar.intersect(ray.t_max, a, b, c) {
                    for t_max in [hit.t, hit.t.next_down()] {
                        let segment = Ray::with_t_max(ray.origin, ray.direction, t_max);
                        hits += assert_agrees(&segment, &[[a, b, c]]);
                    }
                }
            }
        }
        assert!(hits > 500, "only {hits} hits: a weak test");
    }

    #[test]
    fn packets_of_one_to_three_triangles_with_repeated_lanes() {
        let triangles = edge_case_triangles();
        let (a, b, c) = (triangles[0], triangles[1], triangles[8]);
        let packets: [&[[Vec3; 3]]; 6] =
            [&[a], &[a, b], &[a, a], &[b, a, b], &[a, b, c], &[c, c, a]];
        let mut hits = 0;
        for ray in edge_case_rays() {
            for packet in packets {
                hits += assert_agrees(&ray, packet);
                // Lanes past the given triangles repeat the last one's answer.
                let answers = PacketRay::new(&ray).hits(&TrianglePacket::new(packet), ray.t_max);
                let last = packet.len() - 1;
                for lane in packet.len()..LANES {
                    assert_eq!((answers.mask >> lane) & 1, (answers.mask >> last) & 1);
                }
            }
        }
        assert!(hits > 100, "only {hits} hits: a weak test");
    }

    #[test]
    fn unused_lanes_repeat_the_last_triangle() {
        let triangle = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let packet = TrianglePacket::new(&[triangle]);
        for lane in 0..LANES {
            assert_eq!(packet.triangle(lane), triangle);
        }
        let ray = Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z);
        assert_eq!(
            PacketRay::new(&ray).hits(&packet, ray.t_max).mask,
            (1 << LANES) - 1
        );
    }
}
