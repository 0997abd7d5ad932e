//! The camera against Mitsuba 3's `perspective` sensor, transcribed here in f64
//! from its definition: `look_at` (columns left = up × dir, new up = dir × left,
//! dir, origin), `perspective_projection` (scale(−½, −½·aspect, 1) ·
//! translate(−1, −1/aspect, 0) · perspective(x_fov, near, far) for an uncropped
//! film) inverted as a 4×4 matrix, `parse_fov` with `fov_axis = "y"`
//! (x_fov = 2·atan(tan(fov/2)·aspect)), and the film position `(x + u, y + v)`
//! divided by the resolution. Every ray rayvis generates must point where
//! Mitsuba's does, pixel centres and corners included, for wide, tall and
//! square images; and the image must not be mirrored or flipped.

use glam::{DMat4, DVec3, DVec4, Vec3};
use rayvis::render::camera::PinholeCamera;
use rayvis::scene::Camera;

/// Mitsuba's `Transform4f::perspective(fov, near, far)` (fov in degrees).
fn perspective(fov_deg: f64, near: f64, far: f64) -> DMat4 {
    let recip = 1.0 / (far - near);
    let cot = 1.0 / (0.5 * fov_deg.to_radians()).tan();
    // Rows: (cot, 0, 0, 0), (0, cot, 0, 0), (0, 0, far·recip, −near·far·recip), (0, 0, 1, 0).
    DMat4::from_cols(
        DVec4::new(cot, 0.0, 0.0, 0.0),
        DVec4::new(0.0, cot, 0.0, 0.0),
        DVec4::new(0.0, 0.0, far * recip, 1.0),
        DVec4::new(0.0, 0.0, -near * far * recip, 0.0),
    )
}

/// Mitsuba's `look_at(origin, target, up)`: camera to world.
fn look_at(origin: DVec3, target: DVec3, up: DVec3) -> DMat4 {
    let dir = (target - origin).normalize();
    let left = up.cross(dir).normalize();
    let new_up = dir.cross(left);
    DMat4::from_cols(
        left.extend(0.0),
        new_up.extend(0.0),
        dir.extend(0.0),
        origin.extend(1.0),
    )
}

/// Mitsuba's ray direction (world space) for the film position `(fx, fy)` in
/// pixels, `fov_axis = "y"`.
fn mitsuba_direction(camera: &Camera, fx: f64, fy: f64) -> DVec3 {
    let (width, height) = (camera.width as f64, camera.height as f64);
    let aspect = width / height;
    // parse_fov, fov_axis = "y".
    let fov_y = camera.fov_y_deg as f64;
    let x_fov = (2.0 * ((0.5 * fov_y.to_radians()).tan() * aspect).atan()).to_degrees();
    let camera_to_sample = DMat4::from_scale(DVec3::new(-0.5, -0.5 * aspect, 1.0))
        * DMat4::from_translation(DVec3::new(-1.0, -1.0 / aspect, 0.0))
        * perspective(x_fov, 0.01, 1e4);
    let sample_to_camera = camera_to_sample.inverse();
    // The film position, normalised by the resolution (no crop, no principal
    // point offset); Transform4f * Point divides by w.
    let near = sample_to_camera * DVec4::new(fx / width, fy / height, 0.0, 1.0);
    let local = (near.truncate() / near.w).normalize();
    let to_world = look_at(
        camera.eye.as_dvec3(),
        camera.target.as_dvec3(),
        camera.up.as_dvec3(),
    );
    to_world.transform_vector3(local).normalize()
}

fn cameras() -> Vec<Camera> {
    let base = Camera {
        eye: Vec3::new(2.5, -5.5, 2.5),
        target: Vec3::new(-0.6, -0.5, -0.6),
        up: Vec3::Z,
        fov_y_deg: 45.0,
        width: 320,
        height: 240,
    };
    vec![
        base,
        Camera {
            width: 90,
            height: 160,
            fov_y_deg: 70.0,
            ..base
        },
        Camera {
            eye: Vec3::new(0.0, 0.0, 6.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_deg: 20.0,
            width: 64,
            height: 64,
        },
    ]
}

#[test]
fn every_ray_points_where_mitsubas_perspective_sensor_points() {
    for camera in cameras() {
        let pinhole = PinholeCamera::new(&camera).unwrap();
        let mut worst = 0.0f64;
        let (w, h) = (camera.width, camera.height);
        let pixels = [
            (0, 0),
            (w - 1, 0),
            (0, h - 1),
            (w - 1, h - 1),
            (w / 2, h / 3),
            (7, h / 2),
        ];
        for (x, y) in pixels {
            for (u, v) in [(0.0, 0.0), (0.5, 0.5), (0.999, 0.001), (0.25, 0.75)] {
                let ours = pinhole.ray(x, y, u, v);
                assert_eq!(ours.origin, camera.eye);
                let theirs = mitsuba_direction(&camera, x as f64 + u as f64, y as f64 + v as f64);
                let angle = ours.direction.as_dvec3().cross(theirs).length();
                worst = worst.max(angle);
            }
        }
        // f32 arithmetic on both sides of the comparison: a few 1e-7 radians.
        assert!(worst < 2e-6, "{camera:?}: worst angle {worst} rad");
    }
}

#[test]
fn the_image_is_neither_mirrored_nor_flipped() {
    for camera in cameras() {
        let pinhole = PinholeCamera::new(&camera).unwrap();
        let view = (camera.target - camera.eye).normalize();
        let right = view.cross(camera.up).normalize();
        let up = right.cross(view);
        let (w, h) = (camera.width as f32, camera.height as f32);
        // A point up and to the right of the target lands in the top-right
        // quadrant (x grows to the right, y grows downwards).
        let (x, y) = pinhole
            .project(camera.target + 0.1 * right + 0.1 * up)
            .unwrap();
        assert!(x > 0.5 * w && y < 0.5 * h, "({x}, {y}) in {w}×{h}");
        // The pixel centre of the middle pixel looks at the target.
        let centre = pinhole.ray(camera.width / 2, camera.height / 2, 0.0, 0.0);
        assert!((centre.direction - view).length() < 1e-5);
        // The vertical field of view spans the image height: the top edge's
        // centre ray is fov_y/2 above the view direction.
        let top = pinhole.ray(camera.width / 2, 0, 0.0, 0.0).direction;
        let angle = top.dot(view).acos().to_degrees();
        assert!((angle - 0.5 * camera.fov_y_deg).abs() < 1e-3, "{angle}");
        assert!(top.dot(up) > 0.0);
    }
}

#[test]
fn fov_axis_x_is_the_same_camera_with_the_horizontal_angle() {
    // A Mitsuba user with the default fov_axis = "x" writes fov = 2·atan(W/H ·
    // tan(fov_y/2)); the ray at the left edge's centre is that angle's half off axis.
    for camera in cameras() {
        let pinhole = PinholeCamera::new(&camera).unwrap();
        let aspect = camera.width as f64 / camera.height as f64;
        let fov_x = 2.0 * ((0.5 * (camera.fov_y_deg as f64).to_radians()).tan() * aspect).atan();
        let left = pinhole
            .ray(0, camera.height / 2, 0.0, 0.0)
            .direction
            .as_dvec3();
        let view = (camera.target - camera.eye).normalize().as_dvec3();
        let angle = left.dot(view).acos();
        assert!(
            (angle - 0.5 * fov_x).abs() < 1e-5,
            "{angle} vs {}",
            0.5 * fov_x
        );
    }
}
