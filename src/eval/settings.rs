//! What an evaluation is given: the back ends to compare, the model under test,
//! and the settings that say what to measure and how much. [`EvalSettings::standard`]
//! is the full `rayvis eval`; [`EvalSettings::tiny`] the smoke-test size.

use super::box_projection::BoxProjectionSettings;
use super::random_lights::RandomLightSettings;
use super::sweep::SweepSettings;
use crate::accel::{build_backend, Backend, Tracer};
use crate::nn::calibration::ExactCalibration;
use crate::scene::Geometry;
use crate::train::calibrate::CalibrationSettings;
use crate::visibility::hybrid::validate_confidence;
use crate::visibility::neural::RayClassifier;
use crate::{Error, Result};
use std::path::PathBuf;
use std::sync::Arc;

/// A geometric back end and which one it is.
#[derive(Clone)]
pub struct GeometricBackend {
    /// Which back end.
    pub kind: Backend,
    /// The back end, built over the scene's occluder.
    pub tracer: Arc<dyn Tracer>,
}

impl GeometricBackend {
    /// Build `kind` over `geometry`.
    pub fn build(kind: Backend, geometry: &Geometry) -> Result<Self> {
        Ok(GeometricBackend {
            kind,
            tracer: build_backend(kind, geometry)?,
        })
    }
}

/// The back ends: ground truth first, then the others to time against it.
pub struct Backends {
    /// Ground truth (Embree in the command).
    pub truth: GeometricBackend,
    /// Other geometric back ends to time (the BVH in the command).
    pub others: Vec<GeometricBackend>,
}

impl Backends {
    /// Ground truth `truth` and the `others`, built over `geometry`.
    pub fn build(truth: Backend, others: &[Backend], geometry: &Geometry) -> Result<Self> {
        Ok(Backends {
            truth: GeometricBackend::build(truth, geometry)?,
            others: others
                .iter()
                .map(|&kind| GeometricBackend::build(kind, geometry))
                .collect::<Result<_>>()?,
        })
    }

    /// The commands' back ends: the ground truth ([`Backend::ground_truth`]) and, when
    /// that is Embree, the BVH to time against it.
    pub fn standard(geometry: &Geometry) -> Result<Self> {
        let truth = Backend::ground_truth();
        let others: &[Backend] = if truth == Backend::Bvh {
            &[]
        } else {
            &[Backend::Bvh]
        };
        Backends::build(truth, others, geometry)
    }
}

/// The model under evaluation.
pub struct ModelInfo {
    /// The classifier.
    pub classifier: Arc<dyn RayClassifier>,
    /// Where it was loaded from.
    pub path: PathBuf,
    /// Metadata lines for the report (architecture, scene hash, …).
    pub metadata: Vec<(String, String)>,
    /// The training run folder (curves and confusion matrix PNGs are copied).
    pub run_dir: Option<PathBuf>,
    /// How it was trained, where the file says.
    pub training: TrainingRecord,
    /// The exact mode's calibration stored in the file, if any.
    pub exact_calibration: Option<ExactCalibration>,
}

/// How a model was trained, from its file's metadata (`None` where the file
/// predates the key), and the file's size.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct TrainingRecord {
    /// Training preset name.
    pub preset: Option<String>,
    /// Training samples seen (every epoch's).
    pub samples: Option<u64>,
    /// Epochs trained.
    pub epochs: Option<u64>,
    /// Wall-clock training time, seconds.
    pub seconds: Option<f64>,
    /// Size of the model file in bytes.
    pub model_bytes: u64,
    /// The training run's seed.
    pub seed: Option<u64>,
    /// The preset record as run (`preset_settings`, JSON text): models with the
    /// same record and different seeds are one configuration.
    #[serde(skip)]
    pub settings: Option<String>,
}

impl TrainingRecord {
    /// Report lines: every known value, "—" for the unknown.
    pub fn lines(&self) -> Vec<(String, String)> {
        let or_dash = |v: Option<String>| v.unwrap_or_else(|| "—".into());
        vec![
            ("preset".into(), or_dash(self.preset.clone())),
            (
                "training samples".into(),
                or_dash(self.samples.map(|v| v.to_string())),
            ),
            (
                "training epochs".into(),
                or_dash(self.epochs.map(|v| v.to_string())),
            ),
            (
                "training time".into(),
                or_dash(self.seconds.map(|v| format!("{v:.1} s"))),
            ),
            (
                "training seed".into(),
                or_dash(self.seed.map(|v| v.to_string())),
            ),
            ("model file".into(), format!("{} bytes", self.model_bytes)),
        ]
    }
}

/// The fixed lights' directions, (elevation, azimuth) in degrees: three azimuths
/// at each of the elevations 15° and 30° (grazing) and the thesis's 45° and 70°,
/// staggered from one elevation to the next.
pub const STANDARD_DIRECTIONS: [(f32, f32); 12] = [
    (15.0, 60.0),
    (15.0, 180.0),
    (15.0, 300.0),
    (30.0, 0.0),
    (30.0, 120.0),
    (30.0, 240.0),
    (45.0, 30.0),
    (45.0, 150.0),
    (45.0, 270.0),
    (70.0, 90.0),
    (70.0, 210.0),
    (70.0, 330.0),
];

/// What to measure and how much.
#[derive(Clone, Debug, serde::Serialize)]
pub struct EvalSettings {
    /// Seed of every random stream.
    pub seed: u64,
    /// Render size (`None`: the scene camera's).
    pub image_size: Option<(u32, u32)>,
    /// Light sweep.
    pub sweep: SweepSettings,
    /// Box projection.
    pub box_projection: BoxProjectionSettings,
    /// Ground-plane resolution for IoU by distance.
    pub ground_resolution: u32,
    /// Half size of the ground square of the IoU masks.
    pub ground_extent: f32,
    /// Light distances for IoU (one on the bounding sphere is reported apart).
    pub distances: Vec<f32>,
    /// Light directions for IoU, (elevation, azimuth) in degrees.
    pub directions: Vec<(f32, f32)>,
    /// The random lights measured beside the fixed ones.
    pub random_lights: RandomLightSettings,
    /// Algorithm-1 rays for per-ray accuracy.
    pub per_ray_count: usize,
    /// Silhouette-band probe angle (radians).
    pub band_angle: f32,
    /// Further band widths (radians) reported beside it (`band_accuracy`).
    pub band_widths: Vec<f32>,
    /// Hybrid confidences τ to time; the first is the `hybrid` entry of `query_ns`.
    pub confidences: Vec<f32>,
    /// Ground-plane resolution of the timing query set (× 5 sweep lights).
    pub timing_resolution: u32,
    /// Timing passes (best kept).
    pub timing_repeats: usize,
    /// Timed rounds of the pricing on the renderer's segments (median kept).
    pub segment_rounds: usize,
    /// Fewest segments per timed pass of that pricing.
    pub segment_min: u64,
    /// The exact mode's calibration when the model file has none for the scene.
    pub calibration: CalibrationSettings,
    /// The command line, for the report.
    pub command_line: String,
}

impl EvalSettings {
    /// The full evaluation.
    pub fn standard() -> Self {
        EvalSettings {
            seed: 1,
            image_size: None,
            sweep: SweepSettings::default(),
            box_projection: BoxProjectionSettings::default(),
            // ±6 at 144 pixels: the thesis's pixel size (±4 at 96) on a square
            // that holds the longer shadows of the grazing lights.
            ground_resolution: 144,
            ground_extent: 6.0,
            distances: vec![1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
            directions: STANDARD_DIRECTIONS.to_vec(),
            random_lights: RandomLightSettings {
                count: 32,
                max_radius: 0.5,
                samples: 4,
            },
            per_ray_count: 200_000,
            band_angle: 0.01,
            band_widths: vec![0.003, 0.01, 0.03],
            confidences: vec![0.1, 0.02, 0.2, 0.3, 0.4, 0.45],
            timing_resolution: 160,
            timing_repeats: 3,
            segment_rounds: 5,
            segment_min: 1 << 19,
            calibration: CalibrationSettings::default(),
            command_line: String::new(),
        }
    }

    /// A tiny run (tests, smoke checks): small images and counts.
    pub fn tiny() -> Self {
        let mut settings = EvalSettings::standard();
        settings.image_size = Some((64, 48));
        settings.sweep.spp = 1;
        settings.box_projection.resolution = 24;
        settings.ground_resolution = 24;
        settings.distances = vec![1.0, 1.5, 7.0];
        settings.directions = vec![(15.0, 60.0), (70.0, 90.0)];
        settings.random_lights.count = 3;
        settings.random_lights.samples = 2;
        settings.per_ray_count = 4000;
        settings.confidences = vec![0.1, 0.4];
        settings.timing_resolution = 24;
        settings.timing_repeats = 1;
        settings.segment_rounds = 1;
        settings.segment_min = 1 << 12;
        settings.calibration = CalibrationSettings {
            rays: 100_000,
            held_out_rays: 20_000,
            seed: 1,
        };
        settings
    }

    /// Check the settings (τ in [0, 0.5], non-empty lists).
    pub fn validate(&self) -> Result<()> {
        for &tau in &self.confidences {
            validate_confidence(tau)?;
        }
        if self.confidences.is_empty() {
            return Err(Error::input("--confidence: at least one τ is needed"));
        }
        Ok(())
    }
}
