//! Hybrid visibility: the network where it is confident, ray tracing elsewhere
//! (the thesis's proposed future work, §6.2).
//!
//! Contract. Segments are prepared exactly as in [`super::neural`] (visible without
//! the network when the chord is missed; traced when an end is inside the bounding
//! sphere). For a network query with logit `z`, the answer `z > 0` is kept when
//! `|σ(z) − 0.5| ≥ τ` and the segment is ray traced otherwise. The test is made on
//! the logit, `|z| ≥ ln((0.5 + τ) / (0.5 − τ))`, which is exact where σ saturates in
//! f32: `τ = 0` is the pure network, `τ = 0.5` traces every network query. The
//! confidence `τ` must lie in `[0, 0.5]` ([`HybridVisibility::new`] refuses others).
//!
//! The exact mode ([`HybridVisibility::with_thresholds`]) takes two logit
//! thresholds instead of one τ ([`LogitThresholds`]): visible where
//! `z ≤ visible_at_most`, else occluded where `z ≥ occluded_at_least`, else
//! traced — the symmetric case `(−t, t)` is the τ hybrid exactly. The thresholds
//! come from a calibration ([`crate::nn::calibration`]) that puts them where the
//! network made no error on its calibration rays.

use super::neural::{prepare_batch, trace_subset, QueryCounters, QueryCounts, RayClassifier};
use crate::geometry::Ray;
pub use crate::nn::calibration::LogitThresholds;
use crate::visibility::Visibility;
use crate::{Error, Result};
use std::sync::Arc;

/// The smallest |logit| whose answer is kept at confidence `tau`.
pub fn logit_threshold(tau: f32) -> f32 {
    if tau >= 0.5 {
        f32::INFINITY
    } else {
        ((0.5 + tau) / (0.5 - tau)).ln()
    }
}

/// The τ hybrid's thresholds: `(−t, t)` with `t` = [`logit_threshold`]`(τ)`.
pub fn symmetric_thresholds(tau: f32) -> LogitThresholds {
    let t = logit_threshold(tau);
    LogitThresholds {
        visible_at_most: -t,
        occluded_at_least: t,
    }
}

/// Check a confidence τ: finite and within `[0, 0.5]` (an input error otherwise).
pub fn validate_confidence(tau: f32) -> Result<()> {
    if tau.is_finite() && (0.0..=0.5).contains(&tau) {
        Ok(())
    } else {
        Err(Error::input(format!(
            "--confidence: τ must lie in [0, 0.5], got {tau}"
        )))
    }
}

/// Network answers where it is trusted ([`LogitThresholds`]), ray tracing elsewhere.
pub struct HybridVisibility {
    classifier: Arc<dyn RayClassifier>,
    tracer: Arc<dyn Visibility>,
    r_min: f32,
    r_max: f32,
    tau: Option<f32>,
    thresholds: LogitThresholds,
    counters: QueryCounters,
}

impl HybridVisibility {
    /// A hybrid back end with confidence `tau` ∈ [0, 0.5]; `tracer` answers the
    /// unconfident segments and those with an end inside the bounding sphere.
    pub fn new(
        classifier: Arc<dyn RayClassifier>,
        tracer: Arc<dyn Visibility>,
        r_min: f32,
        r_max: f32,
        tau: f32,
    ) -> Result<Self> {
        validate_confidence(tau)?;
        let mut hybrid =
            Self::with_thresholds(classifier, tracer, r_min, r_max, symmetric_thresholds(tau));
        hybrid.tau = Some(tau);
        Ok(hybrid)
    }

    /// The exact mode's back end: the network trusted only where `thresholds`
    /// say (module docs).
    pub fn with_thresholds(
        classifier: Arc<dyn RayClassifier>,
        tracer: Arc<dyn Visibility>,
        r_min: f32,
        r_max: f32,
        thresholds: LogitThresholds,
    ) -> Self {
        HybridVisibility {
            classifier,
            tracer,
            r_min,
            r_max,
            tau: None,
            thresholds,
            counters: QueryCounters::default(),
        }
    }

    /// The confidence τ (`None` for thresholds given directly).
    pub fn confidence(&self) -> Option<f32> {
        self.tau
    }

    /// Where the network is trusted.
    pub fn thresholds(&self) -> LogitThresholds {
        self.thresholds
    }

    /// Segments answered by the network (`queried`), without it (`skipped`) and by
    /// ray tracing (`traced`) so far.
    pub fn counts(&self) -> QueryCounts {
        self.counters.snapshot()
    }

    /// Zero the counters.
    pub fn reset_counts(&self) {
        self.counters.reset()
    }
}

impl Visibility for HybridVisibility {
    fn name(&self) -> &str {
        "hybrid"
    }

    fn routing(&self) -> Option<QueryCounts> {
        Some(self.counts())
    }

    fn reset_routing(&self) {
        self.reset_counts()
    }

    fn occluded(&self, segments: &[Ray], occluded: &mut [bool]) {
        assert_eq!(segments.len(), occluded.len(), "one answer per segment");
        occluded.fill(false);
        let mut batch = prepare_batch(segments, self.r_min, self.r_max);
        let mut logits = vec![0.0f32; batch.network_index.len()];
        if !logits.is_empty() {
            self.classifier.logits(&batch.inputs, &mut logits);
        }
        let mut queried = 0u64;
        for (&index, &z) in batch.network_index.iter().zip(&logits) {
            // Trusted: for the τ hybrid |σ(z) − ½| ≥ τ ⇔ |z| ≥ logit(½ + τ). NaN
            // logits are traced.
            match self.thresholds.answer(z) {
                Some(answer) => {
                    occluded[index] = answer;
                    queried += 1;
                }
                None => batch.trace_index.push(index),
            }
        }
        trace_subset(self.tracer.as_ref(), segments, &batch.trace_index, occluded);
        self.counters.add(QueryCounts {
            queried,
            skipped: batch.skipped,
            traced: batch.trace_index.len() as u64,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{Geometry, Sphere};
    use crate::visibility::neural::classifiers::{Constant, SphereOracle};
    use crate::visibility::neural::sigmoid;
    use glam::Vec3;

    fn setup() -> (Arc<dyn Visibility>, Vec<Ray>) {
        let geometry = Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            }],
            ..Geometry::default()
        };
        let tracer: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
        let light = Vec3::new(-1.5, 1.0, 2.0);
        let segments = (0..900)
            .map(|i| {
                let x = Vec3::new(
                    (i % 30) as f32 / 29.0 * 5.0 - 2.5,
                    (i / 30) as f32 / 29.0 * 5.0 - 2.5,
                    -1.0,
                );
                let d = light - x;
                Ray::with_t_max(x, d.normalize(), d.length())
            })
            .collect();
        (tracer, segments)
    }

    #[test]
    fn threshold_matches_the_sigmoid_definition() {
        for tau in [0.0f32, 0.1, 0.25, 0.4, 0.49] {
            let z = logit_threshold(tau);
            assert!((sigmoid(z) - 0.5 - tau).abs() < 1e-5, "τ = {tau}");
        }
        assert_eq!(logit_threshold(0.5), f32::INFINITY);
    }

    #[test]
    fn confidence_outside_the_interval_is_an_input_error() {
        for tau in [-0.01f32, 0.51, f32::NAN, f32::INFINITY] {
            let error = validate_confidence(tau).unwrap_err();
            assert_eq!(error.exit_code(), 2, "τ = {tau}");
        }
        assert!(validate_confidence(0.0).is_ok() && validate_confidence(0.5).is_ok());
    }

    #[test]
    fn full_confidence_traces_every_query_and_matches_ray_tracing() {
        let (tracer, segments) = setup();
        // A wrong classifier: at τ = 0.5 none of its answers may be used.
        let hybrid =
            HybridVisibility::new(Arc::new(Constant(100.0)), tracer.clone(), 1.0, 7.0, 0.5)
                .unwrap();
        let mut answers = vec![false; segments.len()];
        let mut truth = vec![false; segments.len()];
        hybrid.occluded(&segments, &mut answers);
        tracer.occluded(&segments, &mut truth);
        assert_eq!(answers, truth);
        let counts = hybrid.counts();
        assert_eq!(counts.queried, 0);
        assert!(counts.traced > 0);
    }

    #[test]
    fn zero_confidence_is_the_pure_network() {
        let (tracer, segments) = setup();
        let hybrid =
            HybridVisibility::new(Arc::new(Constant(100.0)), tracer, 1.0, 7.0, 0.0).unwrap();
        let mut answers = vec![false; segments.len()];
        hybrid.occluded(&segments, &mut answers);
        let counts = hybrid.counts();
        assert_eq!(counts.traced, 0);
        assert_eq!(
            answers.iter().filter(|&&o| o).count() as u64,
            counts.queried
        );
    }

    #[test]
    fn traced_fraction_grows_with_confidence() {
        let (tracer, segments) = setup();
        let oracle = Arc::new(SphereOracle {
            center: Vec3::ZERO,
            radius: 0.5,
            sharpness: 4.0,
        });
        let mut previous = -1.0;
        for tau in [0.0f32, 0.2, 0.4, 0.5] {
            let hybrid =
                HybridVisibility::new(oracle.clone(), tracer.clone(), 1.0, 7.0, tau).unwrap();
            let mut answers = vec![false; segments.len()];
            hybrid.occluded(&segments, &mut answers);
            let fraction = hybrid.counts().traced_fraction();
            assert!(fraction >= previous, "τ = {tau}: {fraction} < {previous}");
            previous = fraction;
        }
        assert!(previous > 0.0);
    }

    #[test]
    fn symmetric_thresholds_keep_the_tau_rule() {
        // The τ hybrid's rule, written out: keep z > 0 where |z| ≥ logit(½ + τ).
        for tau in [0.0f32, 0.02, 0.1, 0.3, 0.45, 0.5] {
            let t = logit_threshold(tau);
            let thresholds = symmetric_thresholds(tau);
            for z in [
                -1e9f32,
                -5.0,
                -t,
                -0.3,
                -0.0,
                0.0,
                0.3,
                t,
                5.0,
                1e9,
                f32::NAN,
            ] {
                let rule = (z.abs() >= t).then_some(z > 0.0);
                assert_eq!(thresholds.answer(z), rule, "τ = {tau}, z = {z}");
            }
        }
    }
}
