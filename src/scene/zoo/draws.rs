//! The zoo's random draws: one keyed stream per shape,
//! `rng::stream(seed, Domain::Zoo, kind)`, read in a fixed order, so that a
//! shape is a function of its kind and seed alone (no thread, clock or other
//! stream enters it) and no training, evaluation or preset stream can coincide
//! with a zoo stream (the domain differs).

use crate::support::rng::{stream, Domain, Pcg32};
use glam::DVec3;
use rand::RngCore;

/// The draws of one zoo shape, in the order its generator asks for them.
pub struct Draws {
    rng: Pcg32,
}

impl Draws {
    /// The stream of the shape of kind number `kind` and seed `seed`.
    pub fn new(seed: u64, kind: u64) -> Draws {
        Draws {
            rng: stream(seed, Domain::Zoo, kind),
        }
    }

    /// A uniform number in [0, 1) from the top 53 bits of one 64-bit draw.
    pub fn unit(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A uniform number in [`low`, `high`).
    pub fn between(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.unit()
    }

    /// A uniform integer in [`low`, `high`] (inclusive; `low ≤ high`).
    pub fn count(&mut self, low: u32, high: u32) -> u32 {
        let span = (high - low) as u64 + 1;
        // `span` ≪ 2³²: the modulo bias is below 2⁻³² and the stream stays one draw.
        low + (self.rng.next_u64() % span) as u32
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// A uniform direction on the unit sphere (Archimedes: z uniform in [−1, 1],
    /// the azimuth uniform).
    pub fn direction(&mut self) -> DVec3 {
        let z = self.between(-1.0, 1.0);
        let phi = self.between(0.0, std::f64::consts::TAU);
        let ring = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(ring * phi.cos(), ring * phi.sin(), z)
    }

    /// A uniform unit vector perpendicular to the unit vector `axis`.
    pub fn perpendicular(&mut self, axis: DVec3) -> DVec3 {
        let u = axis.any_orthonormal_vector();
        let v = axis.cross(u);
        let phi = self.between(0.0, std::f64::consts::TAU);
        u * phi.cos() + v * phi.sin()
    }
}
