//! The exact mode's calibration record: where a model's logit is trusted, and
//! the evidence for it.
//!
//! Contract. [`LogitThresholds`] say where a network's answer is kept: visible
//! where `z ≤ visible_at_most`, else occluded where `z ≥ occluded_at_least`,
//! else (and for NaN) the segment is ray traced. A calibration
//! ([`ExactCalibration`]) puts them where the network made no error on its
//! calibration rays — a seeded stream of fresh Algorithm-1 rays of its own
//! (`Domain::Calibration`), never the evaluation's lights or renders —:
//! `visible_at_most` just below the lowest logit of an occluded calibration ray,
//! `occluded_at_least` just above the highest logit of a visible one. It records
//! the scene it was made on, and how the thresholds did on a second, held-out
//! stream. It is stored in the model file (metadata key `exact_calibration`).

use serde::{Deserialize, Serialize};

/// Where the network's logit `z` is trusted: visible at or below
/// `visible_at_most`, else occluded at or above `occluded_at_least`; traced
/// between them (and for NaN).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LogitThresholds {
    /// Largest logit answered "visible" by the network.
    pub visible_at_most: f32,
    /// Smallest logit answered "occluded" by the network.
    pub occluded_at_least: f32,
}

impl LogitThresholds {
    /// The network's answer for logit `z`: `Some(occluded)` where trusted,
    /// `None` where the segment must be traced.
    #[inline]
    pub fn answer(&self, z: f32) -> Option<bool> {
        if z <= self.visible_at_most {
            Some(false)
        } else if z >= self.occluded_at_least {
            Some(true)
        } else {
            None
        }
    }
}

/// A model's calibration for the exact mode (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExactCalibration {
    /// Where the network is trusted.
    pub thresholds: LogitThresholds,
    /// Content hash of the scene whose ray tracer labelled the rays.
    pub scene_hash: String,
    /// Seed of the calibration and held-out streams.
    pub seed: u64,
    /// Calibration rays (every one answered correctly where trusted).
    pub calibration_rays: u64,
    /// Fraction of the network's calibration rays left to tracing.
    pub calibration_traced_fraction: f64,
    /// Rays of the held-out stream.
    pub held_out_rays: u64,
    /// Held-out rays the trusted network answered wrongly.
    pub held_out_errors: u64,
    /// Fraction of the held-out rays left to tracing.
    pub held_out_traced_fraction: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_answer_below_above_and_trace_between_and_nan() {
        let t = LogitThresholds {
            visible_at_most: -2.0,
            occluded_at_least: 0.5,
        };
        assert_eq!(t.answer(-3.0), Some(false));
        assert_eq!(t.answer(-2.0), Some(false));
        assert_eq!(t.answer(-1.0), None);
        assert_eq!(t.answer(0.49), None);
        assert_eq!(t.answer(0.5), Some(true));
        assert_eq!(t.answer(f32::INFINITY), Some(true));
        assert_eq!(t.answer(f32::NAN), None);
    }
}
