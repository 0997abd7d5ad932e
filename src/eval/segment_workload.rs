//! The renderer's own shadow segments, recorded batch by batch, as the workload
//! every back end is priced on ([`super::segment_cost`]).
//!
//! Contract. [`SegmentWorkload::record`] renders the scene through its own
//! camera, once per lighting of [`WORKLOAD_LIGHTINGS`] (the scene's lights as the
//! file gives them, then each made a sphere light of radius
//! [`SOFT_LIGHT_RADIUS`] of the same power), at [`WORKLOAD_SPP`] samples per
//! pixel on one thread, and keeps every batch of segments the renderer hands its
//! receiver back end, in the order and with the boundaries it hands them (one
//! batch per wave of lanes, light and surface kind). The recorder says it does
//! not trace geometry, so the renderer culls as it does for a learned back end
//! (by the learned domain's sphere `r_min`): the recorded set is every segment a
//! learned back end is asked, a superset of what a tracer is asked, and every back
//! end is priced on the same segments. The recorder answers through the ground
//! truth, so the render runs as any other; the segments do not depend on the
//! answers. Segments leaving the occluder itself (self-shadowing, always ray
//! traced) are counted but not recorded: they cost every back end the same.

use crate::accel::Tracer;
use crate::geometry::Ray;
use crate::render::{render, RenderOptions, ShadowBackends};
use crate::scene::{with_radius, Scene};
use crate::visibility::Visibility;
use crate::Result;
use std::sync::Mutex;

/// Samples per pixel of the recorded renders.
pub const WORKLOAD_SPP: u32 = 4;

/// Radius of the soft variant of each light.
pub const SOFT_LIGHT_RADIUS: f32 = 0.5;

/// Seed of the recorded renders' pixel streams.
pub const WORKLOAD_SEED: u64 = 1;

/// The lightings recorded, in order: the scene's lights as given (`"as given"`),
/// then each as a sphere light of radius [`SOFT_LIGHT_RADIUS`] (`"soft"`).
pub const WORKLOAD_LIGHTINGS: [&str; 2] = ["as given", "soft"];

/// The recorded shadow segments of a scene's renders (module docs).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SegmentWorkload {
    /// What was rendered, in words.
    pub description: String,
    /// The receiver back end's batches, in the renderer's order.
    pub batches: Vec<Vec<Ray>>,
    /// Of the recorded segments, those a ray tracer would be handed (the
    /// renderer culls a tracer's segments by the occluder's own, tighter sphere).
    pub tracer_segments: u64,
    /// Segments leaving the occluder (self-shadowing): traced, not recorded.
    pub self_shadow_segments: u64,
    /// Camera samples of the recorded renders.
    pub camera_samples: u64,
}

impl SegmentWorkload {
    /// Record the workload of `scene` (module docs); `truth` answers the
    /// recorded segments and traces camera rays and self-shadowing.
    pub fn record(scene: &Scene, truth: &dyn Tracer) -> Result<SegmentWorkload> {
        let mut workload = SegmentWorkload {
            description: format!(
                "{}'s camera ({}×{}), {} spp, lit by its lights as given, then by each as a \
                 sphere light of radius {SOFT_LIGHT_RADIUS}",
                scene.name, scene.camera.width, scene.camera.height, WORKLOAD_SPP
            ),
            ..SegmentWorkload::default()
        };
        for lighting in [scene.clone(), soft_variant(scene)] {
            workload.add_render(&lighting, truth)?;
        }
        Ok(workload)
    }

    /// Every recorded segment, batch after batch.
    pub fn segments(&self) -> impl Iterator<Item = &Ray> {
        self.batches.iter().flatten()
    }

    /// Number of recorded segments.
    pub fn segment_count(&self) -> u64 {
        self.batches.iter().map(|batch| batch.len() as u64).sum()
    }

    /// Render `scene` twice, once recording what a learned back end is asked and
    /// once counting what a tracer is asked.
    fn add_render(&mut self, scene: &Scene, truth: &dyn Tracer) -> Result<()> {
        let options = RenderOptions {
            spp: WORKLOAD_SPP,
            seed: WORKLOAD_SEED,
            threads: Some(1),
            ..RenderOptions::default()
        };
        let learned = Recorder::new(truth, false);
        let output = render(
            scene,
            truth,
            &ShadowBackends {
                receiver: &learned,
                occluder: truth,
            },
            &options,
        )?;
        let traced = Recorder::new(truth, true);
        render(
            scene,
            truth,
            &ShadowBackends {
                receiver: &traced,
                occluder: truth,
            },
            &options,
        )?;
        self.batches.extend(learned.into_batches());
        self.tracer_segments += traced.into_batches().iter().map(Vec::len).sum::<usize>() as u64;
        self.self_shadow_segments += output.stats.shadow_rays_self;
        self.camera_samples += output.stats.camera_rays;
        Ok(())
    }
}

/// `scene` with every light made a sphere light of radius [`SOFT_LIGHT_RADIUS`]
/// and the same power.
fn soft_variant(scene: &Scene) -> Scene {
    let mut soft = scene.clone();
    for light in &mut soft.lights {
        *light = with_radius(*light, SOFT_LIGHT_RADIUS);
    }
    soft
}

/// A receiver back end that keeps every batch it is asked and answers it
/// through `inner`; `traces_geometry` as told, so the renderer culls for a
/// learned back end or for a tracer.
struct Recorder<'a> {
    inner: &'a dyn Visibility,
    traces_geometry: bool,
    batches: Mutex<Vec<Vec<Ray>>>,
}

impl<'a> Recorder<'a> {
    fn new(inner: &'a dyn Visibility, traces_geometry: bool) -> Self {
        Recorder {
            inner,
            traces_geometry,
            batches: Mutex::new(Vec::new()),
        }
    }

    fn into_batches(self) -> Vec<Vec<Ray>> {
        self.batches.into_inner().unwrap_or_else(|e| e.into_inner())
    }
}

impl Visibility for Recorder<'_> {
    fn name(&self) -> &str {
        "recorder"
    }

    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
        self.batches
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(segments.to_vec());
        self.inner.occluded(segments, occluded);
    }

    fn traces_geometry(&self) -> bool {
        self.traces_geometry
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::procedural::icosphere;

    #[test]
    fn the_recorded_batches_are_what_the_renderer_asks_and_a_tracer_is_asked_fewer() {
        let mut scene = crate::eval::fixtures::analytic_sphere_scene(48, 32);
        scene.geometry = icosphere(0.5, 2);
        let truth = BruteForce::new(&scene.geometry);
        let workload = SegmentWorkload::record(&scene, &truth).unwrap();
        assert!(!workload.batches.is_empty());
        // Batches of at most one wave each, none empty.
        assert!(workload
            .batches
            .iter()
            .all(|b| !b.is_empty() && b.len() <= crate::render::tile::WAVE));
        // Twice the camera samples (two lightings), and the tracer's set is
        // the smaller one (the occluder's sphere lies inside r_min's).
        let pixels = 48 * 32 * u64::from(WORKLOAD_SPP);
        assert_eq!(workload.camera_samples, 2 * pixels);
        assert!(workload.tracer_segments > 0);
        assert!(workload.tracer_segments < workload.segment_count());
        // The same scene records the same segments again.
        assert_eq!(SegmentWorkload::record(&scene, &truth).unwrap(), workload);
    }
}
