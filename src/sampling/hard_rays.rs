//! Hard rays: training rays near the object's silhouette, where a learned
//! classifier makes its errors (the thesis suggests oversampling them, §6.2), and
//! the silhouette band that measures those errors.
//!
//! **The sampling law.** With hard-ray fraction `h` and band angle `β`, training
//! row `i` is a *hard row* when `⌊(i + 1)h⌋ > ⌊ih⌋` (exactly `h` of the rows,
//! evenly spread, so every batch holds its share); every other row is Algorithm
//! 1's, unchanged. A hard row draws from its own stream `(seed, HardRays, i)`:
//!
//! 1. an Algorithm-1 ray `(p, ω)` (5 uniforms, [`sample_ray`]) and an axis
//!    `a ⟂ ω` at a uniform azimuth (1 uniform); let `ω(θ) = cos θ·ω + sin θ·a`,
//!    the direction turned by `θ` toward `a` from the same `p`;
//! 2. trace `ω(0)` and `ω(Δ)`, `Δ = 8β`; when their labels agree, go back to 1
//!    (at most [`MAX_ATTEMPTS`] times; a row that never succeeds keeps its last
//!    Algorithm-1 ray and label);
//! 3. bisect `[0, Δ]` three times, keeping the half whose ends' labels differ,
//!    down to a bracket of width `β` around the label change;
//! 4. the row is `(p, ω(θ))` with `θ` uniform within `±β` of the bracket's
//!    midpoint (1 uniform), labelled by tracing it.
//!
//! So a hard ray passes within about `2β·|p|` of the silhouette, on either side
//! with about equal odds. Its direction can leave Algorithm 1's cone by up to
//! `Δ + β`, which only matters for rays that then miss the bounding sphere (they
//! are labelled by tracing like any other). Everything is keyed by row index, so
//! the rows are the same bits on any number of threads; the traces of a batch of
//! hard rows are made together, round by round.
//!
//! **The silhouette band** ([`in_band`]): a ray is in the band of angle `β` when
//! turning its direction by `β` toward any of [`BAND_PROBES`] evenly spaced
//! azimuths (in the frame [`Frame::from_z`] of `ω`) changes its traced label — the
//! definition the evaluation uses, so that band accuracies agree. Validation and
//! every reported accuracy stay on Algorithm 1's own rays.

use crate::geometry::{Frame, Ray};
use crate::sampling::algorithm1::sample_ray;
use crate::sampling::rng::{stream, uniform_f32, Domain, Pcg32};
use crate::scene::SamplingParams;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Candidate pairs a hard row draws before it gives up (step 2 of the law).
pub const MAX_ATTEMPTS: usize = 64;
/// Bisections of the arc (step 3): `Δ = 2^BISECTIONS · β`.
const BISECTIONS: usize = 3;
/// Probe directions around a ray for the silhouette-band test.
pub const BAND_PROBES: usize = 8;

/// Hard-ray oversampling settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HardRays {
    /// Fraction `h` of training rows that are hard rows, in [0, 1).
    pub fraction: f32,
    /// Band angle `β` in radians.
    pub band_angle: f32,
}

impl HardRays {
    /// Check the settings (an input error naming the field otherwise).
    pub fn validate(&self) -> crate::Result<()> {
        if !(0.0..1.0).contains(&self.fraction) {
            return Err(crate::Error::input(format!(
                "hard rays: `fraction` must be in [0, 1), got {}",
                self.fraction
            )));
        }
        if !(self.band_angle > 0.0 && self.band_angle <= 0.1) {
            return Err(crate::Error::input(format!(
                "hard rays: `band_angle` must be in (0, 0.1] rad, got {}",
                self.band_angle
            )));
        }
        Ok(())
    }

    /// Whether training row `index` is a hard row (the law's first line).
    pub fn is_hard_row(&self, index: u64) -> bool {
        let h = self.fraction as f64;
        ((index + 1) as f64 * h).floor() > (index as f64 * h).floor()
    }
}

/// Answers occlusion for a batch of unbounded rays: `trace(rays, occluded)`.
pub type Trace<'a> = dyn Fn(&[Ray], &mut [bool]) + Sync + 'a;

/// One hard row in the making.
struct Pending {
    rng: Pcg32,
    p: Vec3,
    omega: Vec3,
    axis: Vec3,
    /// The bracket `[low, high]` of angles whose labels differ, and `low`'s label.
    low: f32,
    high: f32,
    low_label: bool,
    /// A ray to fall back on, and its label.
    fallback: (Ray, bool),
}

impl Pending {
    fn turned(&self, theta: f32) -> Ray {
        let (sin, cos) = theta.sin_cos();
        Ray::new(self.p, (cos * self.omega + sin * self.axis).normalize())
    }

    /// Step 1: a fresh Algorithm-1 ray and axis from the row's stream.
    fn draw(&mut self, params: &SamplingParams) {
        let ray = sample_ray(params, &mut self.rng);
        let azimuth = std::f32::consts::TAU * uniform_f32(&mut self.rng);
        let frame = Frame::from_z(ray.direction);
        self.p = ray.origin;
        self.omega = ray.direction;
        self.axis = azimuth.cos() * frame.x + azimuth.sin() * frame.y;
    }
}

/// The hard rows `indices` (global row indices, each a hard row of `settings`):
/// their rays into `x` (`6` floats per row, in `indices`' order) and labels into
/// `y`, by the law of the module docs, tracing with `trace`.
pub fn hard_rows(
    params: &SamplingParams,
    settings: &HardRays,
    seed: u64,
    indices: &[u64],
    trace: &Trace<'_>,
    x: &mut [f32],
    y: &mut [u8],
) {
    let delta = settings.band_angle * (1 << BISECTIONS) as f32;
    let mut rows: Vec<Pending> = indices
        .iter()
        .map(|&index| Pending {
            rng: stream(seed, Domain::HardRays, index),
            p: Vec3::ZERO,
            omega: Vec3::Z,
            axis: Vec3::X,
            low: 0.0,
            high: delta,
            low_label: false,
            fallback: (Ray::new(Vec3::ZERO, Vec3::Z), false),
        })
        .collect();
    let found = find_straddling_arcs(params, delta, trace, &mut rows);
    bisect_arcs(&found, trace, &mut rows);
    // Step 4: a ray within ±β of the bracket's midpoint, traced.
    let finals: Vec<Ray> = found
        .iter()
        .map(|&r| {
            let row = &mut rows[r];
            let offset = (2.0 * uniform_f32(&mut row.rng) - 1.0) * settings.band_angle;
            row.turned(0.5 * (row.low + row.high) + offset)
        })
        .collect();
    let mut labels = vec![false; finals.len()];
    trace(&finals, &mut labels);
    for (r, row) in rows.iter().enumerate() {
        row_out(r, row.fallback, x, y);
    }
    for ((&r, ray), &label) in found.iter().zip(&finals).zip(&labels) {
        row_out(r, (*ray, label), x, y);
    }
}

/// Steps 1–2, in rounds over the rows still without a straddling pair (at most
/// [`MAX_ATTEMPTS`]): the rows whose arc of `delta` changes label, in row order.
fn find_straddling_arcs(
    params: &SamplingParams,
    delta: f32,
    trace: &Trace<'_>,
    rows: &mut [Pending],
) -> Vec<usize> {
    let mut pending: Vec<usize> = (0..rows.len()).collect();
    for _ in 0..MAX_ATTEMPTS {
        if pending.is_empty() {
            break;
        }
        let mut rays = Vec::with_capacity(2 * pending.len());
        for &row in &pending {
            rows[row].draw(params);
            rays.push(rows[row].turned(0.0));
            rays.push(rows[row].turned(delta));
        }
        let mut labels = vec![false; rays.len()];
        trace(&rays, &mut labels);
        let mut still = Vec::new();
        for (slot, &row) in pending.iter().enumerate() {
            let (near, far) = (labels[2 * slot], labels[2 * slot + 1]);
            rows[row].fallback = (rays[2 * slot], near);
            rows[row].low_label = near;
            if near == far {
                still.push(row);
            }
        }
        pending = still;
    }
    let mut failed = vec![false; rows.len()];
    pending.iter().for_each(|&r| failed[r] = true);
    (0..rows.len()).filter(|&r| !failed[r]).collect()
}

/// Step 3: bisect every straddling pair's arc together, [`BISECTIONS`] times,
/// keeping the label change inside `[low, high]`.
fn bisect_arcs(found: &[usize], trace: &Trace<'_>, rows: &mut [Pending]) {
    for _ in 0..BISECTIONS {
        let rays: Vec<Ray> = found
            .iter()
            .map(|&r| rows[r].turned(0.5 * (rows[r].low + rows[r].high)))
            .collect();
        let mut labels = vec![false; rays.len()];
        trace(&rays, &mut labels);
        for (&r, &label) in found.iter().zip(&labels) {
            let row = &mut rows[r];
            let middle = 0.5 * (row.low + row.high);
            if label == row.low_label {
                row.low = middle;
            } else {
                row.high = middle;
            }
        }
    }
}

/// Write ray `(ray, label)` as row `r` of `x`, `y`.
fn row_out(r: usize, (ray, label): (Ray, bool), x: &mut [f32], y: &mut [u8]) {
    let (p, omega) = (ray.origin, ray.direction);
    x[6 * r..6 * r + 6].copy_from_slice(&[p.x, p.y, p.z, omega.x, omega.y, omega.z]);
    y[r] = u8::from(label);
}

/// For each row `(p, ω)` of `x` (`n × 6`) with label `y`: is it in the
/// silhouette band of angle `angle` (see the module docs)?
pub fn in_band(trace: &Trace<'_>, x: &[f32], y: &[u8], angle: f32) -> Vec<bool> {
    let (sin, cos) = angle.sin_cos();
    let mut probes = Vec::with_capacity(y.len() * BAND_PROBES);
    for row in x.chunks_exact(6) {
        let p = Vec3::new(row[0], row[1], row[2]);
        let omega = Vec3::new(row[3], row[4], row[5]);
        let frame = Frame::from_z(omega);
        for k in 0..BAND_PROBES {
            let phi = std::f32::consts::TAU * k as f32 / BAND_PROBES as f32;
            let local = Vec3::new(sin * phi.cos(), sin * phi.sin(), cos);
            probes.push(Ray::new(p, frame.to_world(local).normalize()));
        }
    }
    let mut answers = vec![false; probes.len()];
    trace(&probes, &mut answers);
    y.iter()
        .zip(answers.chunks_exact(BAND_PROBES))
        .map(|(&label, probe)| probe.iter().any(|&a| a != (label == 1)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{DirectionSampler, RadialLaw};

    /// Exact occlusion by a sphere of radius `radius` at the origin.
    fn sphere(radius: f32) -> impl Fn(&[Ray], &mut [bool]) + Sync {
        move |rays: &[Ray], out: &mut [bool]| {
            for (ray, answer) in rays.iter().zip(out.iter_mut()) {
                let d = ray.direction.normalize();
                let along = -ray.origin.dot(d);
                let closest = (ray.origin + along * d).length();
                *answer = along > 0.0 && closest < radius;
            }
        }
    }

    fn params() -> SamplingParams {
        SamplingParams {
            r_min: 1.0,
            r_max: 7.0,
            alpha: 0.15,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        }
    }

    #[test]
    fn the_hard_row_fraction_is_exact_and_spread() {
        let settings = HardRays {
            fraction: 0.25,
            band_angle: 0.01,
        };
        let hard: Vec<u64> = (0..1000).filter(|&i| settings.is_hard_row(i)).collect();
        assert_eq!(hard.len(), 250);
        // Every run of four rows holds exactly one.
        for window in (0..1000u64).step_by(4) {
            assert_eq!(
                hard.iter()
                    .filter(|&&i| (window..window + 4).contains(&i))
                    .count(),
                1
            );
        }
    }

    #[test]
    fn hard_rays_pass_near_the_silhouette_with_balanced_labels() {
        let radius = 0.6;
        let trace = sphere(radius);
        let settings = HardRays {
            fraction: 0.5,
            band_angle: 0.01,
        };
        let indices: Vec<u64> = (0..2000).collect();
        let (mut x, mut y) = (vec![0.0; 6 * 2000], vec![0u8; 2000]);
        hard_rows(&params(), &settings, 3, &indices, &trace, &mut x, &mut y);
        let mut near = 0;
        for row in x.chunks_exact(6) {
            let p = Vec3::from_slice(&row[..3]);
            let d = Vec3::from_slice(&row[3..]);
            let closest = (p - p.dot(d) * d).length();
            // Within about 2β·|p| of the silhouette (the sphere's outline).
            if (closest - radius).abs() <= 2.5 * settings.band_angle * p.length() {
                near += 1;
            }
        }
        assert!(near >= 1990, "{near} of 2000 rows near the silhouette");
        let occluded = y.iter().filter(|&&l| l == 1).count();
        assert!(
            (800..1200).contains(&occluded),
            "{occluded} occluded of 2000"
        );
        // Keyed by row: any subset gives the same rows.
        let (mut x2, mut y2) = (vec![0.0; 6 * 10], vec![0u8; 10]);
        hard_rows(
            &params(),
            &settings,
            3,
            &indices[500..510],
            &trace,
            &mut x2,
            &mut y2,
        );
        assert_eq!(&x2[..], &x[6 * 500..6 * 510]);
        assert_eq!(&y2[..], &y[500..510]);
    }

    #[test]
    fn the_band_holds_the_rays_that_graze_the_sphere() {
        let radius = 0.6;
        let trace = sphere(radius);
        let rows: Vec<(Vec3, Vec3)> = vec![
            (Vec3::new(0.0, 0.0, 4.0), -Vec3::Z), // dead centre: far from the outline
            (Vec3::new(0.59, 0.0, 4.0), -Vec3::Z), // 0.01 inside the outline
            (Vec3::new(0.62, 0.0, 4.0), -Vec3::Z), // 0.02 outside
            (Vec3::new(2.0, 0.0, 4.0), -Vec3::Z), // far outside
        ];
        let x: Vec<f32> = rows
            .iter()
            .flat_map(|(p, d)| [p.x, p.y, p.z, d.x, d.y, d.z])
            .collect();
        let mut y = vec![0u8; 4];
        let mut labels = vec![false; 4];
        let rays: Vec<Ray> = rows.iter().map(|&(p, d)| Ray::new(p, d)).collect();
        trace(&rays, &mut labels);
        for (label, l) in y.iter_mut().zip(&labels) {
            *label = u8::from(*l);
        }
        // β = 0.01 rad turns a ray by about 0.04 at the sphere, 4 units away.
        assert_eq!(
            in_band(&trace, &x, &y, 0.01),
            vec![false, true, true, false]
        );
    }
}
