//! The learning process (thesis Fig. 5.2 and 5.8, top rows): the model's ground
//! shadows every few epochs, as one strip in the training run folder.
//!
//! Contract. A [`LearningStrip`] is made for a scene and a run of `E` epochs; its
//! [`LearningStrip::hook`] (given to the trainer) draws, at the epochs of
//! [`drawn_epochs`] (1, 1 + k, 1 + 2k, … and E, with k = ⌈E / 8⌉), the ground
//! shadow masks of the learned back end (the epoch's model through
//! [`NeuralVisibility`], as rendering asks it) for the light sweep's five point
//! lights, on the scene's first receiver, each light's column on its own window
//! fitted to its traced shadow ([`super::crop::shadow_window`]: the shadow and a
//! margin, so that a shadow a few dozen pixels across on the thesis's ±4 square
//! fills its tile). After each
//! drawn epoch it rewrites `learning_process.png` and `learning_process.json` in
//! the run folder, so an interrupted run keeps what it drew; a resumed run draws
//! from the epoch it resumes at.
//!
//! Strip layout: a first row of the ray-traced masks (the scene's ground truth),
//! then one row per drawn epoch; one column per light, left to right
//! `p_x = −3, −1.5, 0, 1.5, 3` (`p_y = 1`, `p_z = 2`). Pixels: white lit in both,
//! dark grey shadow in both, orange a light leak (traced shadow the model lights),
//! blue a phantom shadow. The JSON holds each light's window (centre and half
//! size in the plane's frame) and each drawn epoch's IoU per light on it.

use super::crop::shadow_window;
use super::ground::{segments_to, GroundSettings, Window};
use super::image::{grid, upscale, Rgb8Image};
use super::sweep::SweepSettings;
use crate::accel::{build_backend, Backend};
use crate::geometry::Ray;
use crate::metrics::iou;
use crate::scene::{Receiver, Scene};
use crate::support::output::write_atomically;
use crate::train::hook::EpochHook;
use crate::visibility::neural::{NeuralVisibility, RayClassifier};
use crate::visibility::Visibility;
use crate::{Error, Result};
use glam::Vec3;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Pixels along each side of a mask.
pub const STRIP_RESOLUTION: u32 = 64;

/// Most epochs drawn besides the last.
const MOST_FRAMES: u64 = 8;

/// The epochs drawn in a run of `epochs`: every k-th from the first, k = ⌈E / 8⌉,
/// and the last.
pub fn drawn_epochs(epochs: u64) -> Vec<u64> {
    let every = epochs.div_ceil(MOST_FRAMES).max(1);
    let mut drawn: Vec<u64> = (1..=epochs).step_by(every as usize).collect();
    if drawn.last() != Some(&epochs) && epochs > 0 {
        drawn.push(epochs);
    }
    drawn
}

/// One drawn epoch.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Frame {
    /// The epoch (1-based).
    pub epoch: u64,
    /// IoU of the learned mask against the traced one, per light.
    pub iou: Vec<f64>,
    /// The learned masks, per light (row-major).
    #[serde(skip)]
    pub masks: Vec<Vec<bool>>,
}

/// The strip of one training run (see the module docs).
pub struct LearningStrip {
    truth: Arc<dyn Visibility>,
    radii: (f32, f32),
    lights: Vec<Vec3>,
    windows: Vec<Window>,
    segments: Vec<Vec<Ray>>,
    traced: Vec<Vec<bool>>,
    drawn: Vec<u64>,
    dir: PathBuf,
    frames: Mutex<Vec<Frame>>,
}

impl LearningStrip {
    /// A strip for `scene` over a run of `epochs`, written into `run_dir`; the
    /// ground truth is `truth` (Embree in the commands).
    pub fn new(scene: &Scene, truth: Arc<dyn Visibility>, epochs: u64, run_dir: &Path) -> Self {
        let (point, normal) = match scene.receivers.first() {
            Some(Receiver::Plane { point, normal }) => (*point, normal.normalize()),
            None => (Vec3::new(0.0, 0.0, -1.0), Vec3::Z),
        };
        let ground = GroundSettings::thesis(point, normal);
        let sweep = SweepSettings::default();
        let lights: Vec<Vec3> = sweep
            .x_positions
            .iter()
            .map(|&x| Vec3::new(x, sweep.y, sweep.z))
            .collect();
        // The windows, the segments and the traced masks are the same at every epoch.
        let windows: Vec<Window> = lights
            .iter()
            .map(|&l| shadow_window(&ground, l, truth.as_ref()))
            .collect();
        let segments: Vec<Vec<Ray>> = lights
            .iter()
            .zip(&windows)
            .map(|(&l, &w)| segments_to(&ground.points_in(w, STRIP_RESOLUTION), l))
            .collect();
        let traced = segments
            .iter()
            .map(|s| answers(truth.as_ref(), s))
            .collect();
        LearningStrip {
            truth,
            radii: (scene.normalisation.r_min, scene.sampling.r_max),
            lights,
            windows,
            segments,
            traced,
            drawn: drawn_epochs(epochs),
            dir: run_dir.to_path_buf(),
            frames: Mutex::new(Vec::new()),
        }
    }

    /// The same with the build's ground truth ([`Backend::ground_truth`]).
    pub fn with_ground_truth(scene: &Scene, epochs: u64, run_dir: &Path) -> Result<Self> {
        let truth: Arc<dyn Visibility> = build_backend(Backend::ground_truth(), &scene.geometry)?;
        Ok(LearningStrip::new(scene, truth, epochs, run_dir))
    }

    /// The trainer's hook: draws the epochs of [`drawn_epochs`].
    pub fn hook(self: &Arc<Self>) -> EpochHook {
        let strip = self.clone();
        EpochHook::new(Arc::new(move |epoch, model| {
            if strip.drawn.contains(&epoch) {
                strip.record(epoch, Arc::new(model.clone()))?;
            }
            Ok(())
        }))
    }

    /// Draw `epoch` with `classifier` and rewrite the strip's files.
    pub fn record(&self, epoch: u64, classifier: Arc<dyn RayClassifier>) -> Result<Frame> {
        let (r_min, r_max) = self.radii;
        let learned = NeuralVisibility::new(classifier, self.truth.clone(), r_min, r_max);
        let masks: Vec<Vec<bool>> = self.segments.iter().map(|s| answers(&learned, s)).collect();
        let iou = self
            .traced
            .iter()
            .zip(&masks)
            .map(|(t, l)| iou(t, l))
            .collect();
        let frame = Frame { epoch, iou, masks };
        let mut frames = self
            .frames
            .lock()
            .map_err(|_| Error::runtime("strip lock poisoned"))?;
        frames.retain(|f| f.epoch != epoch);
        frames.push(frame.clone());
        frames.sort_by_key(|f| f.epoch);
        self.write(&frames)?;
        Ok(frame)
    }

    /// `learning_process.png` and `learning_process.json` from `frames`.
    fn write(&self, frames: &[Frame]) -> Result<()> {
        let n = STRIP_RESOLUTION;
        let factor = 2;
        let mut tiles: Vec<Rgb8Image> = self
            .traced
            .iter()
            .map(|t| upscale(&compare_tile(n, t, t), factor))
            .collect();
        for frame in frames {
            for (traced, learned) in self.traced.iter().zip(&frame.masks) {
                tiles.push(upscale(&compare_tile(n, traced, learned), factor));
            }
        }
        grid(&tiles, self.lights.len(), 4).write_png(&self.dir.join("learning_process.png"))?;
        let json = serde_json::json!({
            "lights": self.lights.iter().map(|l| l.to_array()).collect::<Vec<_>>(),
            "windows": self.windows,
            "resolution": n,
            "frames": frames,
        });
        let path = self.dir.join("learning_process.json");
        let text = serde_json::to_string_pretty(&json).unwrap_or_default();
        write_atomically(&path, |file| {
            use std::io::Write;
            file.write_all(text.as_bytes())
                .map_err(|e| Error::in_file(&path, format!("cannot write: {e}")))
        })
    }
}

/// `backend`'s answers for `segments`, in batches as rendering sends them.
pub fn answers(backend: &dyn Visibility, segments: &[Ray]) -> Vec<bool> {
    let mut out = vec![false; segments.len()];
    for (batch, answers) in segments.chunks(4096).zip(out.chunks_mut(4096)) {
        backend.occluded(batch, answers);
    }
    out
}

/// Colour of a pixel: lit in both, shadow in both, light leak, phantom.
pub fn compare_colour(traced: bool, learned: bool) -> [u8; 3] {
    match (traced, learned) {
        (false, false) => [255, 255, 255],
        (true, true) => [70, 70, 70],
        (true, false) => [245, 140, 20],
        (false, true) => [40, 110, 230],
    }
}

/// An `n × n` tile of [`compare_colour`].
fn compare_tile(n: u32, traced: &[bool], learned: &[bool]) -> Rgb8Image {
    let mut tile = Rgb8Image::filled(n, n, [255; 3]);
    for (k, (&t, &l)) in traced.iter().zip(learned).enumerate() {
        tile.set(k as u32 % n, k as u32 / n, compare_colour(t, l));
    }
    tile
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::eval::fixtures::{analytic_sphere_scene, normalised_sphere_radius};
    use crate::visibility::neural::classifiers::{Constant, SphereOracle};

    #[test]
    fn drawn_epochs_are_every_kth_and_the_last() {
        assert_eq!(drawn_epochs(2), vec![1, 2]);
        assert_eq!(drawn_epochs(8), (1..=8).collect::<Vec<_>>());
        assert_eq!(drawn_epochs(30), vec![1, 5, 9, 13, 17, 21, 25, 29, 30]);
        assert_eq!(drawn_epochs(1), vec![1]);
        assert!(drawn_epochs(0).is_empty());
    }

    #[test]
    fn an_exact_model_draws_the_traced_masks_and_always_visible_leaks_them_all() {
        let dir = tempfile::tempdir().unwrap();
        let scene = analytic_sphere_scene(16, 12);
        let truth: Arc<dyn Visibility> = Arc::new(BruteForce::new(&scene.geometry));
        let strip = LearningStrip::new(&scene, truth, 2, dir.path());
        let exact = Arc::new(SphereOracle {
            center: Vec3::ZERO,
            radius: normalised_sphere_radius(),
            sharpness: 100.0,
        });
        let frame = strip.record(2, exact).unwrap();
        assert_eq!(frame.iou, vec![1.0; 5]);
        let frame = strip.record(1, Arc::new(Constant(-10.0))).unwrap();
        assert_eq!(frame.iou, vec![0.0; 5]);
        // Three rows (truth, epoch 1, epoch 2) of five 128-pixel tiles, 4-pixel gaps.
        let png = image::open(dir.path().join("learning_process.png"))
            .unwrap()
            .to_rgb8();
        assert_eq!(
            (png.width(), png.height()),
            (5 * 128 + 4 * 4, 3 * 128 + 2 * 4)
        );
        // Epoch 1 (second row) is "always visible": every traced shadow pixel is
        // a leak, so the row holds orange and no dark grey.
        let row: Vec<[u8; 3]> = (0..png.width())
            .flat_map(|x| (132..260).map(move |y| (x, y)))
            .map(|(x, y)| png.get_pixel(x, y).0)
            .collect();
        assert!(row.contains(&compare_colour(true, false)));
        assert!(!row.contains(&compare_colour(true, true)));
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("learning_process.json")).unwrap(),
        )
        .unwrap();
        let epochs: Vec<u64> = json["frames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["epoch"].as_u64().unwrap())
            .collect();
        assert_eq!(epochs, vec![1, 2]);
        assert_eq!(json["windows"].as_array().unwrap().len(), 5);
    }

    #[test]
    fn each_light_tile_is_cropped_to_its_whole_shadow() {
        let dir = tempfile::tempdir().unwrap();
        let scene = analytic_sphere_scene(16, 12);
        let truth: Arc<dyn Visibility> = Arc::new(BruteForce::new(&scene.geometry));
        let strip = LearningStrip::new(&scene, truth, 1, dir.path());
        let n = STRIP_RESOLUTION as usize;
        let share = |mask: &[bool]| mask.iter().filter(|&&t| t).count() as f64 / mask.len() as f64;
        let ground = GroundSettings::thesis(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        let whole = ground.points_in(ground.whole_window(), STRIP_RESOLUTION);
        for (traced, &light) in strip.traced.iter().zip(&strip.lights) {
            // The shadow fills much of its tile (an oblique light's elliptic shadow
            // in a square 1.3 times its length covers a quarter or more), several times
            // its share of the uncropped ±4 square (4.5 times here) ...
            let uncropped = answers(strip.truth.as_ref(), &segments_to(&whole, light));
            assert!(
                share(traced) > 0.2,
                "shadow covers {} of its tile",
                share(traced)
            );
            assert!(
                share(traced) > 3.0 * share(&uncropped),
                "{} against {}",
                share(traced),
                share(&uncropped)
            );
            // ... and is whole: no shadow pixel on the tile's border.
            let on_border = (0..n * n)
                .filter(|&k| traced[k])
                .any(|k| k % n == 0 || k / n == 0 || k % n == n - 1 || k / n == n - 1);
            assert!(!on_border);
        }
    }
}
