//! The zoo's knots: a tube swept along a torus knot whose tube-circle radius
//! wobbles, closed because the curve is.
//!
//! The (p, q) torus knot winds p times about the z axis and q times through the
//! hole: `c(t) = R e(p t) + ρ(t) (cos(q t) e(p t) + sin(q t) z)` with
//! `e(φ) = (cos φ, sin φ, 0)`, R = 1, t ∈ [0, 2π). The tube's cross-section is
//! spanned by the direction from the torus's core circle to the curve, made
//! perpendicular to the tangent: a periodic frame, so the tube closes without a
//! twist to repair.

use super::draws::Draws;
use super::parts::Solid;
use glam::DVec3;

/// The (p, q) pairs drawn from: coprime, so each is one closed curve (a knot).
const WINDINGS: [(u32, u32); 8] = [
    (2, 3),
    (3, 2),
    (2, 5),
    (3, 4),
    (4, 3),
    (2, 7),
    (3, 5),
    (5, 2),
];

/// A random torus knot tube: windings from [`WINDINGS`], tube-circle radius
/// 0.3 to 0.55 (wobbling by up to 25 % with 1 to 3 waves per turn), tube radius
/// 0.05 to 0.12, 64 rings per winding (p + q) and 12 sides:
/// `2 · 64 (p + q) · 12` triangles.
pub fn knot(draws: &mut Draws) -> Solid {
    let (p, q) = WINDINGS[draws.count(0, WINDINGS.len() as u32 - 1) as usize];
    let circle = draws.between(0.3, 0.55);
    let wobble = draws.between(0.0, 0.25);
    let waves = draws.count(1, 3) as f64;
    let phase = draws.between(0.0, std::f64::consts::TAU);
    let tube = draws.between(0.05, 0.12);
    let rings = 64 * (p + q) as usize;
    let (p, q) = (p as f64, q as f64);
    let mut centres = Vec::with_capacity(rings);
    let mut normals = Vec::with_capacity(rings);
    for i in 0..rings {
        let t = std::f64::consts::TAU * i as f64 / rings as f64;
        let around = DVec3::new((p * t).cos(), (p * t).sin(), 0.0);
        // The radius of the tube circle the knot winds on, with integer waves
        // per turn so that it closes.
        let rho = circle * (1.0 + wobble * (waves * t + phase).sin());
        let out = (q * t).cos() * around + (q * t).sin() * DVec3::Z;
        centres.push(around + rho * out);
        normals.push(out);
    }
    let mut solid = Solid::default();
    solid.push_swept_loop(&centres, &normals, tube, 12);
    solid
}
