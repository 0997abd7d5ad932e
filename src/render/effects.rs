//! The effect plan: which light-transport effects a scene calls for, decided
//! before rendering, printed by `rayvis render` / `rayvis info` and put in
//! `--json` as `effects`.
//!
//! Rules (each is enforced by the integrator and counted in
//! [`super::RenderStats`]):
//! - no light → black image, nothing traced (not even camera rays);
//! - point light → hard shadows, exactly one shadow segment per shading point,
//!   no light sampling;
//! - sphere light → soft shadows, one direction per camera sample uniform in the
//!   cone the light subtends (cosine-distributed from inside the light);
//! - a sphere light the camera may see (conservatively: it meets the view
//!   frustum) → visible emitter: camera rays whose closest hit is the light
//!   return its radiance `L`, unless lights are hidden (`--hide-lights`), when
//!   camera rays pass through lights; point lights are never seen;
//! - a camera ray whose line misses the occluder's own bounding sphere (about
//!   the origin, through its farthest point: [`EffectPlan::occluder_radius`]) →
//!   not traced (it cannot hit the occluder);
//! - a light sample not in front of the shading point → no segment;
//! - a segment missing that sphere → visible, not traced; except that a learned
//!   back end (one whose [`Visibility::traces_geometry`] is false) answers every
//!   segment leaving a receiver through the larger sphere of radius `r_min` it
//!   was trained in ([`EffectPlan::bounding_radius`]), as the thesis queries it;
//! - a segment crossing a receiver plane (light behind a receiver) → occluded
//!   analytically, not traced;
//! - self-shadowing (segments leaving the occluder) only where the scene has an
//!   occluder; no occluder → no segment traced at all.

use super::camera::PinholeCamera;
use crate::scene::{Light, Receiver, Scene};
#[cfg(doc)]
use crate::visibility::Visibility;

/// What the plan does for one light.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LightEffect {
    /// `"point"` or `"sphere"`.
    pub kind: &'static str,
    /// `"hard"` (point light) or `"soft"` (sphere light).
    pub shadows: &'static str,
    /// `"none"` (one deterministic segment) or `"cone"` (uniform in the subtended cone).
    pub sampling: &'static str,
    /// Receivers (by index) that have this light (its centre) strictly behind them:
    /// their segments toward it are occluded analytically.
    pub behind_receivers: Vec<usize>,
    /// `"visible"` (a sphere light in view, seen by camera rays), `"hidden"`
    /// (in view, but lights are hidden), `"out of view"` or `"point"` (never seen).
    pub camera: &'static str,
}

/// What the renderer will simulate for a scene.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EffectPlan {
    /// No light: the image is black and nothing is traced.
    pub black: bool,
    /// One entry per light, in scene order.
    pub lights: Vec<LightEffect>,
    /// Lights (by index) whose emission camera rays return (visible emitters).
    pub visible_emitters: Vec<usize>,
    /// The scene has an occluder: shadows from it are traced.
    pub occluder: bool,
    /// Segments leaving the occluder are traced (self-shadowing).
    pub self_shadowing: bool,
    /// Number of analytic receiver planes.
    pub receivers: usize,
    /// Radius of the sphere about the origin through the occluder's farthest
    /// point (vertex or sphere surface), plus a relative margin of 1e-3; 0 without
    /// an occluder. Camera rays and segments that miss it cannot meet the occluder.
    pub occluder_radius: f32,
    /// Radius of the sphere a learned back end is asked about: the larger of
    /// `normalisation.r_min` and the occluder's farthest point, plus the same
    /// margin; 0 without an occluder.
    pub bounding_radius: f32,
    /// One line per effect, human readable (the same as [`EffectPlan::lines`]).
    pub effects: Vec<String>,
}

impl EffectPlan {
    /// The plan for `scene` as `rayvis render` draws it by default (lights seen
    /// by the camera).
    pub fn for_scene(scene: &Scene) -> EffectPlan {
        EffectPlan::for_render(scene, false)
    }

    /// The plan for `scene`, with sphere lights hidden from the camera when
    /// `hide_lights`.
    pub fn for_render(scene: &Scene, hide_lights: bool) -> EffectPlan {
        let occluder = scene.geometry.primitive_count() > 0;
        let camera = PinholeCamera::new(&scene.camera).ok();
        let lights: Vec<LightEffect> = scene
            .lights
            .iter()
            .map(|light| light_effect(scene, light, camera.as_ref(), hide_lights))
            .collect();
        let mut plan = EffectPlan {
            black: lights.is_empty(),
            occluder,
            self_shadowing: occluder && !lights.is_empty(),
            receivers: scene.receivers.len(),
            occluder_radius: if occluder {
                farthest_point(scene) * CULL_MARGIN
            } else {
                0.0
            },
            bounding_radius: if occluder {
                farthest_point(scene).max(scene.normalisation.r_min) * CULL_MARGIN
            } else {
                0.0
            },
            visible_emitters: (lights.iter().enumerate())
                .filter(|(_, light)| light.camera == "visible")
                .map(|(index, _)| index)
                .collect(),
            lights,
            effects: Vec::new(),
        };
        plan.effects = plan.describe();
        plan
    }

    /// Human-readable lines, one per effect.
    pub fn lines(&self) -> Vec<String> {
        self.effects.clone()
    }

    fn describe(&self) -> Vec<String> {
        if self.black {
            return vec!["no light: black image, nothing traced".to_string()];
        }
        let mut lines = Vec::new();
        for (index, light) in self.lights.iter().enumerate() {
            match light.camera {
                "visible" => lines.push(format!(
                    "light {index}: sphere light in view → visible emitter: camera rays that \
                     reach it return its radiance"
                )),
                "hidden" => lines.push(format!(
                    "light {index}: sphere light in view, hidden (--hide-lights): camera rays \
                     pass through it"
                )),
                _ => {}
            }
            let what = match light.kind {
                "point" => format!(
                    "light {index}: point light → hard shadows, one shadow segment per shading \
                     point, no light sampling"
                ),
                _ => format!(
                    "light {index}: sphere light → soft shadows, one sample per camera sample \
                     uniform in the subtended cone"
                ),
            };
            lines.push(what);
            if !light.behind_receivers.is_empty() {
                lines.push(format!(
                    "light {index}: behind receiver(s) {:?} → segments crossing them occluded \
                     analytically",
                    light.behind_receivers
                ));
            }
        }
        lines.push("shading points facing away from a light → no shadow segment".to_string());
        if self.occluder {
            lines.push(format!(
                "camera rays missing the occluder's bounding sphere (radius {:.3}) → not traced",
                self.occluder_radius
            ));
            lines.push(format!(
                "segments missing the occluder's bounding sphere (radius {:.3}) → visible, not \
                 traced (a learned back end is asked about every segment from a receiver through \
                 the sphere of radius {:.3})",
                self.occluder_radius, self.bounding_radius
            ));
            lines.push("self-shadowing on the occluder: ray traced".to_string());
        } else {
            lines.push("no occluder: no shadow segment traced".to_string());
        }
        lines.push(format!(
            "{} analytic receiver plane(s); direct illumination only, Lambertian",
            self.receivers
        ));
        lines
    }
}

/// What the plan does for `light`: its shadows, sampling, and how the camera
/// sees it.
fn light_effect(
    scene: &Scene,
    light: &Light,
    camera: Option<&PinholeCamera>,
    hide_lights: bool,
) -> LightEffect {
    let position = light.position();
    let behind_receivers = scene
        .receivers
        .iter()
        .enumerate()
        .filter(|(_, Receiver::Plane { point, normal })| normal.dot(position - *point) < 0.0)
        .map(|(index, _)| index)
        .collect();
    match *light {
        Light::Point { .. } => LightEffect {
            kind: "point",
            shadows: "hard",
            sampling: "none",
            behind_receivers,
            camera: "point",
        },
        Light::Sphere { center, radius, .. } => {
            let in_view = camera.is_none_or(|camera| camera.may_see_sphere(center, radius));
            LightEffect {
                kind: "sphere",
                shadows: "soft",
                sampling: "cone",
                behind_receivers,
                camera: match (in_view, hide_lights) {
                    (false, _) => "out of view",
                    (true, true) => "hidden",
                    (true, false) => "visible",
                },
            }
        }
    }
}

/// Relative margin of the culling spheres over the farthest point.
const CULL_MARGIN: f32 = 1.0 + 1e-3;

/// Distance from the origin of the occluder's farthest point (vertex or sphere
/// surface): every primitive lies in the sphere of this radius about the origin.
fn farthest_point(scene: &Scene) -> f32 {
    let geometry = &scene.geometry;
    let mut radius = geometry.farthest_vertex_distance_squared().sqrt();
    for sphere in &geometry.spheres {
        radius = radius.max(sphere.center.length() + sphere.radius);
    }
    radius
}
