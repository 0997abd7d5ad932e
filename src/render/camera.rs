//! Perspective pinhole camera.
//!
//! Conventions: raster pixel `(x, y)` with `x` to the right and `y` down, pixel
//! `(x, y)` covering `[x, x+1) × [y, y+1)`; a sample `(u, v) ∈ [0,1)²` inside the
//! pixel (box filter). Rays leave the eye with unit directions; the vertical field
//! of view spans the image height.

use crate::geometry::Ray;
use crate::scene::Camera;
use crate::Result;
use glam::Vec3;

/// A validated camera ready to generate rays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_half_fov: f32,
    aspect: f32,
    width: u32,
    height: u32,
}

impl PinholeCamera {
    /// Validate `camera` and precompute its frame.
    pub fn new(camera: &Camera) -> Result<Self> {
        camera.validate()?;
        let forward = (camera.target - camera.eye).normalize();
        let right = forward.cross(camera.up).normalize();
        let up = right.cross(forward);
        Ok(PinholeCamera {
            eye: camera.eye,
            forward,
            right,
            up,
            tan_half_fov: (0.5 * camera.fov_y_deg.to_radians()).tan(),
            aspect: camera.width as f32 / camera.height as f32,
            width: camera.width,
            height: camera.height,
        })
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The eye position.
    pub fn eye(&self) -> Vec3 {
        self.eye
    }

    /// The ray through raster position `(x + u, y + v)`.
    #[inline]
    pub fn ray(&self, x: u32, y: u32, u: f32, v: f32) -> Ray {
        // Raster → normalised device coordinates in [-1, 1], y up.
        let ndc_x = 2.0 * (x as f32 + u) / self.width as f32 - 1.0;
        let ndc_y = 1.0 - 2.0 * (y as f32 + v) / self.height as f32;
        let direction = self.forward
            + ndc_x * self.tan_half_fov * self.aspect * self.right
            + ndc_y * self.tan_half_fov * self.up;
        Ray::new(self.eye, direction.normalize())
    }

    /// The raster position `(x, y)` (continuous) where `point` projects, or `None`
    /// when it is behind the eye.
    pub fn project(&self, point: Vec3) -> Option<(f32, f32)> {
        let d = point - self.eye;
        let z = d.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let ndc_x = d.dot(self.right) / (z * self.tan_half_fov * self.aspect);
        let ndc_y = d.dot(self.up) / (z * self.tan_half_fov);
        Some((
            0.5 * (ndc_x + 1.0) * self.width as f32,
            0.5 * (1.0 - ndc_y) * self.height as f32,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Error;

    fn camera() -> Camera {
        Camera {
            eye: Vec3::new(0.0, -5.0, 1.0),
            target: Vec3::ZERO,
            up: Vec3::Z,
            fov_y_deg: 40.0,
            width: 64,
            height: 48,
        }
    }

    #[test]
    fn centre_ray_looks_at_target_and_projection_inverts_rays() {
        let cam = PinholeCamera::new(&camera()).unwrap();
        let ray = cam.ray(32, 24, 0.0, 0.0);
        let to_target = (Vec3::ZERO - camera().eye).normalize();
        assert!((ray.direction - to_target).length() < 1e-5);
        let r = cam.ray(5, 40, 0.25, 0.75);
        let (x, y) = cam.project(r.at(3.0)).unwrap();
        assert!((x - 5.25).abs() < 1e-3 && (y - 40.75).abs() < 1e-3);
    }

    #[test]
    fn bad_cameras_name_their_field() {
        let mut c = camera();
        c.target = c.eye;
        assert!(
            matches!(PinholeCamera::new(&c), Err(Error::Input(m)) if m.contains("camera.target"))
        );
        let mut c = camera();
        c.up = c.target - c.eye;
        assert!(matches!(PinholeCamera::new(&c), Err(Error::Input(m)) if m.contains("camera.up")));
        let mut c = camera();
        c.fov_y_deg = 180.0;
        assert!(matches!(PinholeCamera::new(&c), Err(Error::Input(m)) if m.contains("fov_y_deg")));
        let mut c = camera();
        c.width = 0;
        assert!(PinholeCamera::new(&c).is_err());
    }
}
