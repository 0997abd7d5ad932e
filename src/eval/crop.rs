//! Windows of the receiver plane fitted to a traced shadow, so that a figure of
//! ground masks shows the shadow rather than the white square around it.
//!
//! Contract. [`fit_window`] takes a mask sampled on an `n × n` grid over a
//! [`Window`] and returns the smallest square, centred on the bounding box of
//! the mask's set pixels (their whole footprints), that holds that box widened
//! by [`MARGIN`] of its larger side on each side, and at least [`MIN_HALF_SIZE`]
//! in half size; a mask with no set pixel gives `None`. [`shadow_window`] fits a
//! window to a light's traced shadow found on a square [`SEARCH_MARGIN`] times
//! the evaluated one, so that a long shadow is not cut at the evaluated square's
//! edge; a light that casts no shadow there keeps the evaluated square. Only the
//! traced mask is used: the window is the same for every model and every epoch.

use super::ground::{segments_to, GroundSettings, Window};
use crate::visibility::Visibility;
use glam::Vec3;

/// Share of the shadow's larger side added on each side of its bounding box.
pub const MARGIN: f32 = 0.15;

/// Least half size of a fitted window (plane units).
pub const MIN_HALF_SIZE: f32 = 0.25;

/// How many times larger (in half size) the square searched for the shadow is.
pub const SEARCH_MARGIN: f32 = 2.0;

/// Samples along each side of the search square.
pub const SEARCH_RESOLUTION: u32 = 128;

/// The window fitted to the set pixels of `mask`, an `n × n` row-major grid over
/// `window` (row 0 at +v), or `None` when no pixel is set (module docs).
pub fn fit_window(window: Window, n: u32, mask: &[bool]) -> Option<Window> {
    let n = n as usize;
    debug_assert_eq!(mask.len(), n * n);
    // Bounding box of the set pixels in pixel indices.
    let mut bounds: Option<(usize, usize, usize, usize)> = None;
    for (k, _) in mask.iter().enumerate().filter(|(_, &set)| set) {
        let (column, row) = (k % n, k / n);
        bounds = Some(match bounds {
            None => (column, column, row, row),
            Some((c0, c1, r0, r1)) => (c0.min(column), c1.max(column), r0.min(row), r1.max(row)),
        });
    }
    let (c0, c1, r0, r1) = bounds?;
    // The box's edges in plane coordinates: a pixel covers [u0 + i p, u0 + (i + 1) p]
    // in u, and [v0 − (j + 1) p, v0 − j p] in v (rows run toward −v).
    let pixel = 2.0 * window.half_size / n as f32;
    let [u_origin, v_origin] = [
        window.centre[0] - window.half_size,
        window.centre[1] + window.half_size,
    ];
    let (u_low, u_high) = (
        u_origin + c0 as f32 * pixel,
        u_origin + (c1 + 1) as f32 * pixel,
    );
    let (v_low, v_high) = (
        v_origin - (r1 + 1) as f32 * pixel,
        v_origin - r0 as f32 * pixel,
    );
    // A square about the box's centre, its larger side widened by the margin.
    let side = (u_high - u_low).max(v_high - v_low);
    Some(Window {
        centre: [0.5 * (u_low + u_high), 0.5 * (v_low + v_high)],
        half_size: (0.5 * side * (1.0 + 2.0 * MARGIN)).max(MIN_HALF_SIZE),
    })
}

/// The window of the traced shadow of a point light at `light` on `ground`'s
/// plane (module docs); the evaluated square when it casts none there.
pub fn shadow_window(ground: &GroundSettings, light: Vec3, truth: &dyn Visibility) -> Window {
    let search = Window {
        centre: [0.0, 0.0],
        half_size: ground.extent * SEARCH_MARGIN,
    };
    let points = ground.points_in(search, SEARCH_RESOLUTION);
    let segments = segments_to(&points, light);
    let mut traced = vec![false; segments.len()];
    truth.occluded(&segments, &mut traced);
    fit_window(search, SEARCH_RESOLUTION, &traced).unwrap_or_else(|| ground.whole_window())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{Geometry, Sphere};

    fn whole(half_size: f32) -> Window {
        Window {
            centre: [0.0, 0.0],
            half_size,
        }
    }

    #[test]
    fn a_single_pixel_gives_a_square_about_its_footprint() {
        // 4 × 4 pixels over [−2, 2]²: pixel (column 3, row 0) covers u ∈ [1, 2],
        // v ∈ [1, 2]; its box is 1 wide, so the half size is 0.5 · 1.3.
        let mut mask = vec![false; 16];
        mask[3] = true;
        let window = fit_window(whole(2.0), 4, &mask).unwrap();
        assert_eq!(window.centre, [1.5, 1.5]);
        assert!((window.half_size - 0.65).abs() < 1e-6);
        // Two pixels far apart: the larger side (u: 4 wide) sets the square.
        mask[12] = true;
        let window = fit_window(whole(2.0), 4, &mask).unwrap();
        assert_eq!(window.centre, [0.0, 0.0]);
        assert!((window.half_size - 2.0 * 1.3).abs() < 1e-6);
    }

    #[test]
    fn an_empty_mask_fits_nothing_and_a_tiny_shadow_keeps_the_least_size() {
        assert_eq!(fit_window(whole(2.0), 4, &[false; 16]), None);
        let mut mask = vec![false; 400 * 400];
        mask[200 * 400 + 200] = true;
        let window = fit_window(whole(2.0), 400, &mask).unwrap();
        assert_eq!(window.half_size, MIN_HALF_SIZE);
    }

    #[test]
    fn the_window_of_a_sphere_shadow_holds_the_closed_form_disc_and_is_tight() {
        // A sphere of radius 0.5 at the origin, a point light at height h straight
        // above it, the plane z = −1: the shadow is a disc about the foot of the
        // centre, of radius (h + 1) · tan(asin(r / h)) by similar triangles.
        let (radius, height) = (0.5f32, 3.0f32);
        let geometry = Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius,
            }],
            ..Geometry::default()
        };
        let truth = BruteForce::new(&geometry);
        let ground = GroundSettings::thesis(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        let window = shadow_window(&ground, Vec3::new(0.0, 0.0, height), &truth);
        let disc = (height + 1.0) * (radius / height).asin().tan();
        let search_pixel = 2.0 * ground.extent * SEARCH_MARGIN / SEARCH_RESOLUTION as f32;
        assert!(window.centre[0].abs() < search_pixel && window.centre[1].abs() < search_pixel);
        // The shadow's pixel footprints reach the disc's edge within half a search
        // pixel, so the window is the disc with its margin, to that precision.
        let slack = 0.5 * search_pixel;
        assert!(window.half_size >= (disc - slack) * (1.0 + 2.0 * MARGIN));
        assert!(window.half_size <= (disc + slack) * (1.0 + 2.0 * MARGIN));
        // No light casts a shadow below the plane's lit side: the whole square.
        let below = shadow_window(&ground, Vec3::new(0.0, 0.0, -3.0), &truth);
        assert_eq!(below, ground.whole_window());
    }
}
