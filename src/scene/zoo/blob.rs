//! The zoo's blobby solids: a sphere displaced along its radii by a few smooth
//! random bumps and dents, then stretched along the axes.
//!
//! Every vertex of an icosphere of 20 480 triangles moves along its own ray
//! from the centre to `r(d) = 1 + Σ aₖ exp(−(θₖ(d)/wₖ)²)`, θₖ the angle to
//! bump k's centre, clamped to at least 0.35: a star-shaped surface, so the
//! mesh stays closed, outward and free of folds; the stretch (each axis by
//! 0.7 to 1.3) is linear with a positive determinant and keeps that.

use super::draws::Draws;
use super::parts::Solid;
use crate::scene::procedural;
use glam::DVec3;

/// A random blob: 3 to 7 bumps (amplitude −0.35 to 0.7, width 0.25 to 0.8 rad)
/// on a unit icosphere of 5 subdivision levels, then an axis stretch.
pub fn blob(draws: &mut Draws) -> Solid {
    let count = draws.count(3, 7);
    let bumps: Vec<(DVec3, f64, f64)> = (0..count)
        .map(|_| {
            let centre = draws.direction();
            let amplitude = draws.between(-0.35, 0.7);
            let width = draws.between(0.25, 0.8);
            (centre, amplitude, width)
        })
        .collect();
    let stretch = DVec3::new(
        draws.between(0.7, 1.3),
        draws.between(0.7, 1.3),
        draws.between(0.7, 1.3),
    );
    let sphere = procedural::icosphere(1.0, 5);
    let mut solid = Solid::default();
    solid.push_mapped(&sphere, |p| {
        let direction = p.normalize();
        let radius: f64 = 1.0
            + bumps
                .iter()
                .map(|&(centre, amplitude, width)| {
                    let angle = direction.dot(centre).clamp(-1.0, 1.0).acos();
                    amplitude * (-(angle / width).powi(2)).exp()
                })
                .sum::<f64>();
        stretch * (radius.max(0.35) * direction)
    });
    solid
}
