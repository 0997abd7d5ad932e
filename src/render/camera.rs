//! Perspective pinhole camera.
//!
//! Conventions: raster pixel `(x, y)` with `x` to the right and `y` down, pixel
//! `(x, y)` covering `[x, x+1) × [y, y+1)` (its centre at `(x + ½, y + ½)`); a
//! sample `(u, v) ∈ [0,1)²` inside the pixel, uniform (a box filter of one pixel:
//! each sample counts for the pixel it falls in, with weight 1/spp). Rays leave
//! the eye with unit directions; the vertical field of view spans the image
//! height; the image's up is the component of `up` orthogonal to the view
//! direction, and its right is `view × up`.
//!
//! The same camera in Mitsuba 3 (`perspective` sensor, verified against a
//! transcription of its `perspective_projection` and `look_at` in
//! `tests/render_camera_conventions.rs`):
//!
//! ```xml
//! <sensor type="perspective">
//!     <string name="fov_axis" value="y"/>          <!-- Mitsuba's default is x -->
//!     <float name="fov" value="FOV_Y_DEG"/>
//!     <transform name="to_world">
//!         <look_at origin="EYE" target="TARGET" up="UP"/>
//!     </transform>
//!     <film type="hdrfilm">
//!         <integer name="width" value="W"/> <integer name="height" value="H"/>
//!         <rfilter type="box"/>                    <!-- Mitsuba's default is gaussian -->
//!     </film>
//! </sensor>
//! ```
//!
//! - **fov axis**: `fov_y_deg` is Mitsuba's `fov` with `fov_axis="y"`; with the
//!   default `fov_axis="x"` give `fov = 2·atan(W/H · tan(fov_y/2))` instead.
//!   (pbrt-v4's `fov` applies to the shorter image axis: the same number when
//!   `W ≥ H`.)
//! - **pixel centres**: Mitsuba maps the film position `(x + u, y + v)` to
//!   `((x + u)/W, (y + v)/H)` in its `[0,1]²` sample space, as here, so pixel
//!   centres agree; the box filter (radius ½ pixel) makes every sample count for
//!   its own pixel only, as here; Mitsuba's default Gaussian filter would spread
//!   samples over neighbouring pixels.
//! - **orientation**: sample space `(0, 0)` is the top-left corner, `x` to the
//!   right, `y` down, in both; the EXR and PNG files store the top row first.
//! - **clipping**: Mitsuba starts rays at `near_clip` (default 0.01) along the
//!   view axis; rayvis starts them at the eye (any `t > 0`).

use crate::geometry::Ray;
use crate::scene::{Camera, ValidScene};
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
        Ok(PinholeCamera::frame(camera))
    }

    /// The camera of a validated scene (its camera passed [`Camera::validate`]).
    pub fn of_valid(scene: &ValidScene) -> Self {
        PinholeCamera::frame(scene.camera())
    }

    /// The frame of a valid camera.
    fn frame(camera: &Camera) -> Self {
        let forward = (camera.target - camera.eye).normalize();
        let right = forward.cross(camera.up).normalize();
        let up = right.cross(forward);
        PinholeCamera {
            eye: camera.eye,
            forward,
            right,
            up,
            tan_half_fov: (0.5 * camera.fov_y_deg.to_radians()).tan(),
            aspect: camera.width as f32 / camera.height as f32,
            width: camera.width,
            height: camera.height,
        }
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
        let [dx, dy, dz] = self.direction(x as f32 + u, y as f32 + v);
        Ray::new(self.eye, Vec3::new(dx, dy, dz))
    }

    /// The unit direction of the ray through the continuous raster point
    /// `(raster_x, raster_y)`, in scalar steps that vectorise across lanes
    /// (the renderer's tiles call it once per lane; [`PinholeCamera::ray`] once).
    #[inline(always)]
    pub fn direction(&self, raster_x: f32, raster_y: f32) -> [f32; 3] {
        // Raster → normalised device coordinates in [-1, 1], y up.
        let ndc_x = 2.0 * raster_x / self.width as f32 - 1.0;
        let ndc_y = 1.0 - 2.0 * raster_y / self.height as f32;
        // Point on the image plane at distance 1: forward + a·right + b·up.
        let a = ndc_x * self.tan_half_fov * self.aspect;
        let b = ndc_y * self.tan_half_fov;
        let (f, r, u) = (self.forward, self.right, self.up);
        let x = f.x + a * r.x + b * u.x;
        let y = f.y + a * r.y + b * u.y;
        let z = f.z + a * r.z + b * u.z;
        // Normalise (as glam does: multiply by 1/√(x² + y² + z²)).
        let scale = 1.0 / (x * x + y * y + z * z).sqrt();
        [x * scale, y * scale, z * scale]
    }

    /// True when some point of the sphere `(center, radius)` may lie inside the
    /// view frustum (conservative: the sphere against each of the four side
    /// planes and the plane of the eye; a sphere holding the eye is in view).
    pub fn may_see_sphere(&self, center: Vec3, radius: f32) -> bool {
        let d = center - self.eye;
        if d.length_squared() <= radius * radius {
            return true;
        }
        // Camera coordinates of the centre.
        let (x, y, z) = (d.dot(self.right), d.dot(self.up), d.dot(self.forward));
        let a = self.tan_half_fov * self.aspect;
        let b = self.tan_half_fov;
        // Inward unit normals of the side planes, in camera coordinates.
        let sides = [
            (-x + a * z) / (1.0 + a * a).sqrt(),
            (x + a * z) / (1.0 + a * a).sqrt(),
            (-y + b * z) / (1.0 + b * b).sqrt(),
            (y + b * z) / (1.0 + b * b).sqrt(),
        ];
        z > -radius && sides.iter().all(|&distance| distance > -radius)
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
