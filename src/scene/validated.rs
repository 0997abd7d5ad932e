//! The one set of value checks on a scene, and the type that says they passed.
//!
//! Contract: [`ValidScene::new`] accepts a [`Scene`] exactly when every field a
//! renderer or sampler relies on holds: the camera passes [`Camera::validate`];
//! point lights have a finite position and a finite intensity ≥ 0 per channel;
//! sphere lights a finite centre, a finite radius > 0 and a finite radiance ≥ 0;
//! receivers a finite point and a finite non-zero normal; both albedos are finite
//! and in [0, 1]. The message of a refusal names the field as the scene file
//! spells it (`lights[0].intensity`, `albedo.receiver`, …); the file loader
//! ([`super::format`]) words its own checks through the same functions, so a bad
//! value reads the same whether it came from a file or from code.
//!
//! Later stages take a [`ValidScene`] and do not check again.

use super::{Camera, Light, Receiver, Scene};
use crate::{Error, Result};
use glam::Vec3;

/// A scene whose values passed the checks of the module docs.
#[derive(Clone, Copy, Debug)]
pub struct ValidScene<'a> {
    scene: &'a Scene,
}

impl<'a> ValidScene<'a> {
    /// Check `scene` (module docs); errors are [`Error::Input`] naming the field.
    pub fn new(scene: &'a Scene) -> Result<ValidScene<'a>> {
        check(scene).map_err(Error::input)?;
        Ok(ValidScene { scene })
    }

    /// The scene itself.
    pub fn scene(&self) -> &'a Scene {
        self.scene
    }

    /// The camera (it passed [`Camera::validate`]).
    pub fn camera(&self) -> &'a Camera {
        &self.scene.camera
    }
}

impl std::ops::Deref for ValidScene<'_> {
    type Target = Scene;

    fn deref(&self) -> &Scene {
        self.scene
    }
}

/// Every check of the module docs, in field order.
fn check(scene: &Scene) -> std::result::Result<(), String> {
    scene.camera.validate().map_err(|error| match error {
        Error::Input(message) => message,
        other => other.to_string(),
    })?;
    for (index, light) in scene.lights.iter().enumerate() {
        check_light(index, light)?;
    }
    for (index, Receiver::Plane { point, normal }) in scene.receivers.iter().enumerate() {
        finite_vector(&format!("receivers[{index}].point"), *point)?;
        nonzero_vector(&format!("receivers[{index}].normal"), *normal)?;
    }
    albedo("albedo.occluder", scene.albedo.occluder)?;
    albedo("albedo.receiver", scene.albedo.receiver)?;
    Ok(())
}

fn check_light(index: usize, light: &Light) -> std::result::Result<(), String> {
    let name = format!("lights[{index}]");
    match *light {
        Light::Point {
            position,
            intensity,
        } => {
            finite_vector(&format!("{name}.position"), position)?;
            nonnegative_rgb(&format!("{name}.intensity"), intensity)?;
        }
        Light::Sphere {
            center,
            radius,
            radiance,
        } => {
            finite_vector(&format!("{name}.position"), center)?;
            if !(radius.is_finite() && radius > 0.0) {
                return Err(format!(
                    "{name}.radius: a sphere light's radius must be finite and > 0, got {radius}"
                ));
            }
            nonnegative_rgb(&format!("{name}.radiance"), radiance)?;
        }
    }
    Ok(())
}

/// `value` when every coordinate is finite.
pub(crate) fn finite_vector(name: &str, value: Vec3) -> std::result::Result<Vec3, String> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(format!("{name}: coordinates must be finite, got {value}"))
    }
}

/// `value` when finite and not the zero vector.
pub(crate) fn nonzero_vector(name: &str, value: Vec3) -> std::result::Result<Vec3, String> {
    let length_squared = value.length_squared();
    if length_squared == 0.0 || !length_squared.is_finite() {
        Err(format!("{name}: must be a non-zero vector, got {value}"))
    } else {
        Ok(value)
    }
}

/// `value` when every channel is finite and ≥ 0.
pub(crate) fn nonnegative_rgb(name: &str, value: Vec3) -> std::result::Result<Vec3, String> {
    if value.is_finite() && value.min_element() >= 0.0 {
        Ok(value)
    } else {
        Err(format!("{name}: must be finite and ≥ 0, got {value}"))
    }
}

/// `value` when every channel is finite and in [0, 1] (energy conserving).
pub(crate) fn albedo(name: &str, value: Vec3) -> std::result::Result<Vec3, String> {
    let value = nonnegative_rgb(name, value)?;
    if value.max_element() > 1.0 {
        return Err(format!(
            "{name}: must be in [0, 1] (energy conserving), got {value}"
        ));
    }
    Ok(value)
}
