//! The exact mode's calibration: where a trained network may be trusted to
//! answer without error ([`crate::nn::calibration`]).
//!
//! Contract. [`calibrate`] draws [`CalibrationSettings::rays`] fresh
//! Algorithm-1 rays of the scene's sampling parameters from the stream
//! `(seed, Domain::Calibration)`, labels them with the given ray tracer, and
//! asks the network for their logits: `visible_at_most` is the float just below
//! the lowest logit of an occluded ray, `occluded_at_least` the float just above
//! the highest logit of a visible one, so that on these rays every answer the
//! network is trusted with is right. A second stream `(seed,
//! Domain::CalibrationHeldOut)` of [`CalibrationSettings::held_out_rays`] checks
//! them on rays they were not fitted on (errors and traced fraction recorded).
//! Nothing here reads a light, a camera or any evaluation setting: only the
//! sampling parameters, the tracer and the network, so the thresholds cannot
//! depend on the evaluation. Rows are made in chunks in parallel on the current
//! pool; the result does not depend on the thread count. NaN logits are never
//! trusted and are counted as traced.

use crate::dataset::generate_rows;
use crate::geometry::Ray;
use crate::nn::calibration::{ExactCalibration, LogitThresholds};
use crate::nn::file;
use crate::sampling::rng::Domain;
use crate::scene::{SamplingParams, Scene};
use crate::visibility::neural::RayClassifier;
use crate::visibility::Visibility;
use crate::{Error, Result};
use rayon::prelude::*;
use std::path::Path;

/// How many rays, from which seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct CalibrationSettings {
    /// Calibration rays (at least 10⁷ for the exact mode's claim).
    pub rays: u64,
    /// Held-out rays that check the thresholds.
    pub held_out_rays: u64,
    /// Seed of both streams.
    pub seed: u64,
}

impl Default for CalibrationSettings {
    /// 10⁷ calibration and 10⁷ held-out rays, seed 1.
    fn default() -> Self {
        CalibrationSettings {
            rays: 10_000_000,
            held_out_rays: 10_000_000,
            seed: 1,
        }
    }
}

/// Rows generated and classified per step.
const CHUNK: usize = 1 << 20;

/// Rows per classifier call.
const BATCH: usize = 4096;

/// Calibrate `classifier` on `scene`'s Algorithm-1 rays labelled by `tracer`
/// (module docs). Errors: no calibration rays asked for.
pub fn calibrate(
    scene: &Scene,
    classifier: &dyn RayClassifier,
    tracer: &dyn Visibility,
    settings: &CalibrationSettings,
) -> Result<ExactCalibration> {
    if settings.rays == 0 {
        return Err(Error::input(
            "--rays: the calibration needs at least one ray",
        ));
    }
    let calibration = labelled_logits(
        &scene.sampling,
        classifier,
        tracer,
        settings.seed,
        Domain::Calibration,
        settings.rays,
    );
    let thresholds = fitted_thresholds(&calibration);
    let (_, calibration_traced) = score(&calibration, &thresholds);
    let held_out = labelled_logits(
        &scene.sampling,
        classifier,
        tracer,
        settings.seed,
        Domain::CalibrationHeldOut,
        settings.held_out_rays,
    );
    let (held_out_errors, held_out_traced) = score(&held_out, &thresholds);
    let fraction = |count: u64, of: u64| count as f64 / of.max(1) as f64;
    Ok(ExactCalibration {
        thresholds,
        scene_hash: scene.content_hash.clone(),
        seed: settings.seed,
        calibration_rays: settings.rays,
        calibration_traced_fraction: fraction(calibration_traced, settings.rays),
        held_out_rays: settings.held_out_rays,
        held_out_errors,
        held_out_traced_fraction: fraction(held_out_traced, settings.held_out_rays),
    })
}

/// Each ray's logit and label (1 = occluded), in row order.
struct Labelled {
    logits: Vec<f32>,
    labels: Vec<u8>,
}

/// `count` rows of the stream `(seed, domain)`, labelled by `tracer` and
/// classified.
fn labelled_logits(
    params: &SamplingParams,
    classifier: &dyn RayClassifier,
    tracer: &dyn Visibility,
    seed: u64,
    domain: Domain,
    count: u64,
) -> Labelled {
    let mut logits = Vec::with_capacity(count as usize);
    let mut labels = Vec::with_capacity(count as usize);
    let mut x = vec![0.0f32; Ray::ROW * CHUNK];
    let mut y = vec![0u8; CHUNK];
    let mut z = vec![0.0f32; CHUNK];
    for start in (0..count).step_by(CHUNK) {
        // The chunk's rows and their ray-traced labels, then the network's logits.
        let rows = (count - start).min(CHUNK as u64) as usize;
        let (x, y, z) = (&mut x[..Ray::ROW * rows], &mut y[..rows], &mut z[..rows]);
        generate_rows(params, tracer, seed, domain, start, x, y);
        z.par_chunks_mut(BATCH)
            .zip(x.par_chunks(Ray::ROW * BATCH))
            .for_each(|(out, rows)| classifier.logits(rows, out));
        logits.extend_from_slice(z);
        labels.extend_from_slice(y);
    }
    Labelled { logits, labels }
}

/// The thresholds under which no ray of `data` is answered wrongly.
fn fitted_thresholds(data: &Labelled) -> LogitThresholds {
    // The lowest logit of an occluded ray, the highest of a visible one (NaN skipped).
    let mut lowest_occluded = f32::INFINITY;
    let mut highest_visible = f32::NEG_INFINITY;
    for (&z, &label) in data.logits.iter().zip(&data.labels) {
        if z.is_nan() {
            continue;
        }
        if label == 1 {
            lowest_occluded = lowest_occluded.min(z);
        } else {
            highest_visible = highest_visible.max(z);
        }
    }
    // Strictly below / above them, and finite (JSON has no infinities): with no
    // ray of a class, every finite logit is trusted the other way.
    LogitThresholds {
        visible_at_most: next_down(lowest_occluded).clamp(-f32::MAX, f32::MAX),
        occluded_at_least: next_up(highest_visible).clamp(-f32::MAX, f32::MAX),
    }
}

/// Wrong trusted answers and traced rays of `data` under `thresholds`.
fn score(data: &Labelled, thresholds: &LogitThresholds) -> (u64, u64) {
    let (mut errors, mut traced) = (0u64, 0u64);
    for (&z, &label) in data.logits.iter().zip(&data.labels) {
        match thresholds.answer(z) {
            Some(occluded) => errors += u64::from(occluded != (label == 1)),
            None => traced += 1,
        }
    }
    (errors, traced)
}

/// The float after `v` toward −∞ (∓∞ and NaN kept).
fn next_down(v: f32) -> f32 {
    if v.is_nan() || v == f32::NEG_INFINITY {
        return v;
    }
    if v == 0.0 {
        return -f32::from_bits(1);
    }
    let bits = v.to_bits();
    f32::from_bits(if v > 0.0 { bits - 1 } else { bits + 1 })
}

/// The float after `v` toward +∞ (±∞ and NaN kept).
fn next_up(v: f32) -> f32 {
    -next_down(-v)
}

/// Where an exact-mode calibration came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationSource {
    /// The model file's, made on this scene (`rayvis calibrate`).
    ModelFile,
    /// Made for this run (the file has none for this scene), not stored.
    MadeNow,
}

/// The exact mode's calibration of `classifier` on `scene`: `stored` (the model
/// file's) when it was made on this scene, else a fresh one with `settings`
/// labelled by `tracer`, announced through `note`.
pub fn calibration_for(
    scene: &Scene,
    stored: Option<&ExactCalibration>,
    classifier: &dyn RayClassifier,
    tracer: &dyn Visibility,
    settings: &CalibrationSettings,
    note: &dyn Fn(&str),
) -> Result<(ExactCalibration, CalibrationSource)> {
    if let Some(stored) = stored.filter(|c| c.scene_hash == scene.content_hash) {
        return Ok((stored.clone(), CalibrationSource::ModelFile));
    }
    note(&format!(
        "exact mode: the model holds no calibration for {}; calibrating on {} + {} fresh \
         Algorithm-1 rays (`rayvis calibrate` stores one)",
        scene.name, settings.rays, settings.held_out_rays
    ));
    let calibration = calibrate(scene, classifier, tracer, settings)?;
    Ok((calibration, CalibrationSource::MadeNow))
}

/// Store `calibration` in the model file at `path`: the same weights and
/// metadata with `exact_calibration` set, written atomically in its place.
/// The file read is the one replaced: it is adopted as this run's own when
/// read, so that the no-clobber rule lets it be replaced without `--force`
/// unless it changed in between.
pub fn store_calibration(path: &Path, calibration: &ExactCalibration) -> Result<()> {
    crate::support::clobber::adopt(path);
    let mut model = file::read(path)?;
    model.metadata.exact_calibration = Some(calibration.clone());
    let extra_metadata: Vec<(String, String)> = model.extra_metadata.into_iter().collect();
    let extra_tensors: Vec<(&str, &[f32])> = model
        .extra_tensors
        .iter()
        .map(|(name, values)| (name.as_str(), values.as_slice()))
        .collect();
    file::write(
        path,
        &model.network,
        &model.metadata,
        &extra_metadata,
        &extra_tensors,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::visibility::neural::classifiers::{Constant, SphereOracle};
    use glam::Vec3;

    /// The analytic sphere's exact oracle plus a pseudo-random offset in
    /// `[−amplitude, amplitude]` keyed by the row's bits: errs near the silhouette.
    struct Noisy {
        oracle: SphereOracle,
        amplitude: f32,
    }

    impl RayClassifier for Noisy {
        fn logits(&self, x: &[f32], out: &mut [f32]) {
            self.oracle.logits(x, out);
            for (row, z) in x.chunks_exact(Ray::ROW).zip(out.iter_mut()) {
                let key = row
                    .iter()
                    .fold(0u64, |h, v| h.rotate_left(13) ^ u64::from(v.to_bits()));
                let unit = (crate::sampling::rng::mix64(key) >> 40) as f32 / (1u64 << 24) as f32;
                *z += self.amplitude * (2.0 * unit - 1.0);
            }
        }
    }

    fn settings(rays: u64) -> CalibrationSettings {
        CalibrationSettings {
            rays,
            held_out_rays: rays,
            seed: 5,
        }
    }

    #[test]
    fn the_thresholds_make_no_error_on_their_rays_and_trace_the_unsure_ones() {
        let scene = crate::eval::fixtures::analytic_sphere_scene(8, 8);
        let truth = BruteForce::new(&scene.geometry);
        let exact = SphereOracle {
            center: Vec3::ZERO,
            radius: crate::eval::fixtures::normalised_sphere_radius(),
            sharpness: 40.0,
        };
        let oracle = Noisy {
            oracle: exact,
            amplitude: 1.0,
        };
        let calibration = calibrate(&scene, &oracle, &truth, &settings(200_000)).unwrap();
        let t = calibration.thresholds;
        assert!(
            t.visible_at_most < 0.0 && t.occluded_at_least > 0.0,
            "{t:?}"
        );
        assert!(
            t.visible_at_most > -1.0 && t.occluded_at_least < 1.0,
            "{t:?}"
        );
        // Re-derived by hand: no occluded ray at or below, no visible ray at or above.
        let data = labelled_logits(
            &scene.sampling,
            &oracle,
            &truth,
            5,
            Domain::Calibration,
            200_000,
        );
        for (&z, &label) in data.logits.iter().zip(&data.labels) {
            if label == 1 {
                assert!(z > t.visible_at_most);
            } else {
                assert!(z < t.occluded_at_least);
            }
        }
        assert_eq!(score(&data, &t).0, 0);
        assert!(calibration.calibration_traced_fraction > 0.0);
        assert!(calibration.calibration_traced_fraction < 0.2);
        // The held-out stream is another set of rays, scored the same way.
        assert!(calibration.held_out_errors <= 20, "{calibration:?}");
        // The oracle without its noise is trusted nearly everywhere.
        let sharp = calibrate(&scene, &exact, &truth, &settings(100_000)).unwrap();
        assert!(sharp.calibration_traced_fraction < calibration.calibration_traced_fraction);
    }

    #[test]
    fn a_constant_network_is_never_trusted_where_it_is_wrong() {
        let scene = crate::eval::fixtures::analytic_sphere_scene(8, 8);
        let truth = BruteForce::new(&scene.geometry);
        // Always "occluded": both classes share the logit, so nothing is trusted.
        let calibration = calibrate(&scene, &Constant(3.0), &truth, &settings(20_000)).unwrap();
        assert_eq!(calibration.calibration_traced_fraction, 1.0);
        assert_eq!(calibration.held_out_errors, 0);
        assert_eq!(
            calibrate(&scene, &Constant(3.0), &truth, &settings(0))
                .unwrap_err()
                .exit_code(),
            2
        );
    }

    #[test]
    fn the_thresholds_do_not_depend_on_the_lights_camera_or_thread_count() {
        let scene = crate::eval::fixtures::analytic_sphere_scene(8, 8);
        let truth = BruteForce::new(&scene.geometry);
        let oracle = SphereOracle {
            center: Vec3::new(0.02, 0.0, 0.0),
            radius: 0.5,
            sharpness: 30.0,
        };
        let first = calibrate(&scene, &oracle, &truth, &settings(50_000)).unwrap();
        // Other lights (the evaluation's sweep would change these) and camera.
        let mut other = scene.clone();
        other.lights = vec![crate::scene::Light::Point {
            position: Vec3::new(-4.0, 3.0, 5.0),
            intensity: Vec3::splat(3.0),
        }];
        other.camera.eye = Vec3::new(5.0, 5.0, 5.0);
        let threads = |n| {
            crate::support::threads::with_threads(n, || {
                calibrate(&other, &oracle, &truth, &settings(50_000)).unwrap()
            })
            .unwrap()
        };
        assert_eq!(threads(1), first);
        assert_eq!(threads(2), first);
    }

    #[test]
    fn floats_step_one_ulp() {
        assert!(next_down(1.0) < 1.0 && next_up(1.0) > 1.0);
        assert_eq!(next_up(next_down(-2.5)), -2.5);
        assert!(next_down(0.0) < 0.0 && next_up(0.0) > 0.0);
        assert_eq!(next_down(f32::NEG_INFINITY), f32::NEG_INFINITY);
        assert_eq!(next_up(f32::INFINITY), f32::INFINITY);
    }
}
