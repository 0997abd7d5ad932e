//! The shadow region of a pair of renders: the receiver pixels in the union of
//! the (dilated) true and learned shadow masks. MSE and FLIP are also measured
//! there, so that the many pixels a shadow never touches do not dilute them.
//!
//! Conventions. A pixel is a *receiver pixel* when the camera ray through its
//! centre meets a receiver plane (in front of the eye) before the occluder. A pixel
//! is *in shadow* in a render when its visibility mask
//! ([`crate::render::RenderOutput::visibility_mask`]) is below 1: some light sample
//! is occluded (umbra and penumbra). The union of both renders' shadow pixels is
//! dilated by `radius` pixels (the square of side `2 · radius + 1` around each
//! pixel, clipped at the border), then intersected with the receiver pixels.
//! Region means are over those pixels and 0 for an empty region.

use crate::accel::Intersector;
use crate::render::camera::PinholeCamera;
use crate::scene::{Receiver, Scene};
use crate::Result;

/// Per pixel (row-major): does the centre ray meet a receiver before the occluder?
pub fn receiver_pixels(scene: &Scene, tracer: &dyn Intersector) -> Result<Vec<bool>> {
    let camera = PinholeCamera::new(&scene.camera)?;
    let (width, height) = (camera.width(), camera.height());
    let mut mask = Vec::with_capacity((width * height) as usize);
    for y in 0..height {
        for x in 0..width {
            let ray = camera.ray(x, y, 0.5, 0.5);
            // The nearest receiver plane in front of the eye: t = (q − o)·n / (d·n).
            let plane_t = scene
                .receivers
                .iter()
                .filter_map(|Receiver::Plane { point, normal }| {
                    let along = ray.direction.dot(*normal);
                    let t = (*point - ray.origin).dot(*normal) / along;
                    (along != 0.0 && t > 0.0 && t.is_finite()).then_some(t)
                })
                .fold(f32::INFINITY, f32::min);
            // A receiver pixel unless the occluder is hit first.
            let occluder_t = tracer.intersect(&ray).map_or(f32::INFINITY, |hit| hit.t);
            mask.push(plane_t.is_finite() && plane_t < occluder_t);
        }
    }
    Ok(mask)
}

/// `mask` (`width × height`, row-major) dilated by `radius` pixels in x and y.
pub fn dilate(mask: &[bool], width: u32, height: u32, radius: u32) -> Vec<bool> {
    let (w, h, r) = (width as usize, height as usize, radius as usize);
    assert_eq!(mask.len(), w * h, "one value per pixel");
    // A square structuring element is separable: along rows, then along columns.
    let mut rows = vec![false; mask.len()];
    for y in 0..h {
        for x in 0..w {
            let (from, to) = (x.saturating_sub(r), (x + r).min(w - 1));
            rows[y * w + x] = mask[y * w + from..=y * w + to].iter().any(|&m| m);
        }
    }
    let mut out = vec![false; mask.len()];
    for y in 0..h {
        let (from, to) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            out[y * w + x] = (from..=to).any(|row| rows[row * w + x]);
        }
    }
    out
}

/// The region: receiver pixels within `radius` of a pixel in shadow in either
/// visibility mask.
pub fn shadow_region(
    receiver: &[bool],
    truth_visibility: &[f32],
    test_visibility: &[f32],
    (width, height): (u32, u32),
    radius: u32,
) -> Vec<bool> {
    let shadowed: Vec<bool> = truth_visibility
        .iter()
        .zip(test_visibility)
        .map(|(&a, &b)| a < 1.0 || b < 1.0)
        .collect();
    dilate(&shadowed, width, height, radius)
        .iter()
        .zip(receiver)
        .map(|(&near, &on_receiver)| near && on_receiver)
        .collect()
}

/// Mean of `values` over the pixels where `region` holds (0 for none).
pub fn region_mean(values: &[f32], region: &[bool]) -> f64 {
    assert_eq!(values.len(), region.len(), "one value per pixel");
    let (sum, count) = values
        .iter()
        .zip(region)
        .filter(|(_, &inside)| inside)
        .fold((0.0f64, 0u64), |(s, n), (&v, _)| (s + v as f64, n + 1));
    if count == 0 {
        0.0
    } else {
        sum / count as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::eval::fixtures::{analytic_sphere_scene, normalised_sphere_radius};
    use crate::metrics::mask_from_text as mask;
    use crate::render::camera::PinholeCamera;
    use glam::Vec3;

    #[test]
    fn dilation_grows_a_pixel_into_a_clipped_square() {
        let one = mask(".... .... ..#. ....");
        assert_eq!(dilate(&one, 4, 4, 1), mask(".... .### .### .###"));
        let corner = mask("#... .... .... ....");
        assert_eq!(dilate(&corner, 4, 4, 2), mask("###. ###. ###. ...."));
        assert_eq!(dilate(&one, 4, 4, 0), one);
    }

    #[test]
    fn region_is_the_dilated_union_on_the_receiver_and_means_are_over_it() {
        // Truth shadows pixel (0, 0), the test render pixel (3, 0); the receiver is
        // the left three columns. Dilated by 1: columns 0–1 and 2–3 of rows 0–1.
        let truth = [0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let test = [1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0];
        let receiver = mask("###. ###.");
        let region = shadow_region(&receiver, &truth, &test, (4, 2), 1);
        assert_eq!(region, mask("###. ###."));
        let tight = shadow_region(&receiver, &truth, &test, (4, 2), 0);
        assert_eq!(tight, mask("#... ...."));
        // Errors 1, 2, 3, 4 / 5, 6, 7, 8: over the region (1 + 2 + 3 + 5 + 6 + 7) / 6.
        let errors = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        assert_eq!(region_mean(&errors, &region), 4.0);
        assert_eq!(region_mean(&errors, &[false; 8]), 0.0);
    }

    #[test]
    fn receiver_pixels_exclude_the_sphere_and_the_sky() {
        let scene = analytic_sphere_scene(64, 48);
        let tracer = BruteForce::new(&scene.geometry);
        let receiver = receiver_pixels(&scene, &tracer).unwrap();
        let camera = PinholeCamera::new(&scene.camera).unwrap();
        let at = |p: Vec3| {
            let (x, y) = camera.project(p).unwrap();
            receiver[y as usize * 64 + x as usize]
        };
        // The sphere's nearest point to the eye hides the plane behind it.
        let toward_eye = (scene.camera.eye).normalize() * normalised_sphere_radius();
        assert!(!at(toward_eye));
        // A point of the plane z = −1 in view, away from the sphere.
        assert!(at(Vec3::new(1.5, 0.0, -1.0)));
        assert!(receiver.iter().filter(|&&r| r).count() > 64 * 48 / 2);
    }
}
