//! Per-ray accuracy on fresh Algorithm-1 rays, split into the silhouette band and
//! the rest, with the confusion matrix and the class distribution (thesis Fig. 6.1,
//! 6.2).
//!
//! Conventions. The rays are rows of [`generate_rows`] in the
//! [`Domain::Evaluation`] stream (never seen in training, which uses `Dataset` and
//! `Validation`), labelled by the ground-truth back end. A ray is in the
//! *silhouette band* when turning its direction by the angle `band_angle` toward
//! any of [`BAND_PROBES`] evenly spaced directions around it changes its
//! ground-truth label: it passes within about `band_angle · distance` of the
//! object's silhouette, where the hard cases are. The network answers the ray
//! itself (`(p, ω)` as sampled), `occluded ⇔ z > 0`.
//!
//! The band is measured at the main `band_angle` and at every width of
//! `band_widths` (each its own band, the same rays); the rays are also split by
//! radius band `|p| ∈ [r_min + k, r_min + k + 1)` (the last band closed at
//! `r_max`), each with its silhouette band at the main angle.
//!
//! The hybrid at each confidence τ is measured on the same rays: where its
//! thresholds ([`symmetric_thresholds`]) trust the logit it answers as the
//! network does, elsewhere it ray traces with the ground truth and so answers
//! the label.

use crate::dataset::generate_rows;
use crate::geometry::{Frame, Ray};
use crate::metrics::Confusion;
use crate::sampling::rng::Domain;
use crate::scene::SamplingParams;
use crate::visibility::hybrid::symmetric_thresholds;
use crate::visibility::neural::RayClassifier;
use crate::visibility::Visibility;
use glam::Vec3;
use rayon::prelude::*;

/// Probe directions around a ray for the silhouette-band test.
pub const BAND_PROBES: usize = 8;

/// Rays per parallel work item.
const CHUNK: usize = 8192;

/// Per-ray results.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct PerRayAccuracy {
    /// Rays evaluated.
    pub rays: u64,
    /// Probe angle of the silhouette band, radians.
    pub band_angle: f32,
    /// Rays in the silhouette band.
    pub band_rays: u64,
    /// Confusion over every ray.
    pub confusion: Confusion,
    /// Confusion over silhouette-band rays.
    pub band: Confusion,
    /// Confusion over the other rays.
    pub other: Confusion,
    /// The band at each width of `band_widths`.
    pub widths: Vec<BandAccuracy>,
    /// The rays by radius band, each with its silhouette band at `band_angle`.
    pub by_radius: Vec<RadiusBand>,
    /// The hybrid's silhouette bands at each confidence τ given.
    pub hybrid: Vec<HybridBands>,
}

/// The hybrid at one τ on the same rays: its confusion in the silhouette band
/// at the main angle and at each width of `band_widths`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct HybridBands {
    /// Confidence τ.
    pub confidence: f32,
    /// Per probe angle (the main one first, then `band_widths`): (angle, band confusion).
    pub bands: Vec<(f32, Confusion)>,
}

/// The silhouette band at one probe angle.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct BandAccuracy {
    /// Probe angle, radians.
    pub angle: f32,
    /// Confusion over the band's rays.
    pub band: Confusion,
    /// Confusion over the other rays.
    pub other: Confusion,
}

/// The rays whose start lies in one radius band.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct RadiusBand {
    /// Inner radius (inclusive).
    pub from: f32,
    /// Outer radius (exclusive, but the last band holds `r_max`).
    pub to: f32,
    /// Confusion over every ray of the band.
    pub all: Confusion,
    /// Confusion over its silhouette-band rays (main angle).
    pub band: Confusion,
}

/// The sums of one chunk of rays (merged in chunk order).
#[derive(Clone, Debug, Default)]
struct Tally {
    /// Per angle (main first): (band, other).
    angles: Vec<(Confusion, Confusion)>,
    /// Per radius band: (all, band at the main angle).
    radii: Vec<(Confusion, Confusion)>,
    /// Per hybrid τ, per angle: the hybrid's band confusion.
    hybrid: Vec<Vec<Confusion>>,
}

impl Tally {
    fn merged(mut self, other: &Tally) -> Tally {
        if self.angles.is_empty() {
            return other.clone();
        }
        let add = |a: &mut (Confusion, Confusion), b: &(Confusion, Confusion)| {
            *a = (a.0.merged(b.0), a.1.merged(b.1));
        };
        self.angles
            .iter_mut()
            .zip(&other.angles)
            .for_each(|(a, b)| add(a, b));
        self.radii
            .iter_mut()
            .zip(&other.radii)
            .for_each(|(a, b)| add(a, b));
        for (mine, theirs) in self.hybrid.iter_mut().zip(&other.hybrid) {
            for (a, b) in mine.iter_mut().zip(theirs) {
                *a = a.merged(*b);
            }
        }
        self
    }
}

/// Number of unit radius bands between `r_min` and `r_max` (at least one).
fn radius_bands(r_min: f32, r_max: f32) -> usize {
    ((r_max - r_min).ceil() as usize).max(1)
}

/// Evaluate `classifier` on `count` Algorithm-1 rays labelled by `truth`, with the
/// silhouette band at `band_angle` and at each of `band_widths` (radians), and the
/// hybrid's bands at each of `confidences`.
pub fn per_ray_accuracy(
    params: &SamplingParams,
    truth: &dyn Visibility,
    classifier: &dyn RayClassifier,
    (seed, count): (u64, usize),
    (band_angle, band_widths): (f32, &[f32]),
    confidences: &[f32],
) -> PerRayAccuracy {
    let angles: Vec<f32> = std::iter::once(band_angle)
        .chain(band_widths.iter().copied())
        .collect();
    // Fixed chunks of rows, so the rows (keyed by index) and the sums do not
    // depend on the thread count.
    let chunks: Vec<(usize, usize)> = (0..count)
        .step_by(CHUNK)
        .map(|start| (start, CHUNK.min(count - start)))
        .collect();
    let parts: Vec<Tally> = chunks
        .par_iter()
        .map(|&(start, len)| {
            let mut x = vec![0.0f32; len * Ray::ROW];
            let mut y = vec![0u8; len];
            generate_rows(
                params,
                truth,
                seed,
                Domain::Evaluation,
                start as u64,
                &mut x,
                &mut y,
            );
            // The network's answers (z > 0: occluded), then each ray's regions.
            let mut logits = vec![0.0f32; len];
            classifier.logits(&x, &mut logits);
            let (rows, labels) = (&x, &y);
            tally(
                truth,
                (rows, labels, &logits),
                (&angles, confidences),
                (params.r_min, params.r_max),
            )
        })
        .collect();
    // Merge in chunk order.
    let total = parts.iter().fold(Tally::default(), |a, b| a.merged(b));
    let mut result = summarise(count, &angles, &total, (params.r_min, params.r_max));
    result.hybrid = confidences
        .iter()
        .zip(&total.hybrid)
        .map(|(&confidence, bands)| HybridBands {
            confidence,
            bands: angles.iter().copied().zip(bands.iter().copied()).collect(),
        })
        .collect();
    result
}

/// The sums over rows `x` (labels `y`, logits) for each probe angle, each
/// radius band of `[r_min, r_max]` and each hybrid confidence.
fn tally(
    truth: &dyn Visibility,
    (x, y, logits): (&[f32], &[u8], &[f32]),
    (angles, confidences): (&[f32], &[f32]),
    (r_min, r_max): (f32, f32),
) -> Tally {
    let bands = radius_bands(r_min, r_max);
    let mut tally = Tally {
        angles: vec![Default::default(); angles.len()],
        radii: vec![Default::default(); bands],
        hybrid: vec![vec![Confusion::default(); angles.len()]; confidences.len()],
    };
    let thresholds: Vec<_> = confidences
        .iter()
        .map(|&t| symmetric_thresholds(t))
        .collect();
    let in_band: Vec<Vec<bool>> = angles
        .iter()
        .map(|&angle| silhouette_band(truth, x, y, angle))
        .collect();
    for (i, row) in x.chunks_exact(Ray::ROW).enumerate() {
        let (occluded, predicted) = (y[i] == 1, logits[i] > 0.0);
        for (k, band) in in_band.iter().enumerate() {
            let (inside, outside) = &mut tally.angles[k];
            let target = if band[i] { inside } else { outside };
            target.add(occluded, predicted);
        }
        // Radius band of |p|: unit steps from r_min, r_max in the last one.
        let radius = (row[0] * row[0] + row[1] * row[1] + row[2] * row[2]).sqrt();
        let index = ((radius - r_min).max(0.0) as usize).min(bands - 1);
        tally.radii[index].0.add(occluded, predicted);
        if in_band[0][i] {
            tally.radii[index].1.add(occluded, predicted);
        }
        // The hybrid: the network where trusted, the traced label elsewhere.
        for (hybrid, threshold) in tally.hybrid.iter_mut().zip(&thresholds) {
            let answer = threshold.answer(logits[i]).unwrap_or(occluded);
            for (k, band) in in_band.iter().enumerate() {
                if band[i] {
                    hybrid[k].add(occluded, answer);
                }
            }
        }
    }
    tally
}

/// The results of `count` rays from their merged sums.
fn summarise(
    count: usize,
    angles: &[f32],
    total: &Tally,
    (r_min, r_max): (f32, f32),
) -> PerRayAccuracy {
    let (band, other) = total.angles.first().copied().unwrap_or_default();
    let widths = angles[1..]
        .iter()
        .zip(&total.angles[1..])
        .map(|(&angle, &(band, other))| BandAccuracy { angle, band, other })
        .collect();
    let by_radius = total
        .radii
        .iter()
        .enumerate()
        .map(|(k, &(all, band))| RadiusBand {
            from: r_min + k as f32,
            to: (r_min + k as f32 + 1.0).min(r_max),
            all,
            band,
        })
        .collect();
    PerRayAccuracy {
        rays: count as u64,
        band_angle: angles[0],
        band_rays: band.total(),
        confusion: band.merged(other),
        band,
        other,
        widths,
        by_radius,
        hybrid: Vec::new(),
    }
}

/// For each row `(p, ω)` of `x` with label `y`: does a probe turned by `angle`
/// change the ground-truth label?
pub fn silhouette_band(truth: &dyn Visibility, x: &[f32], y: &[u8], angle: f32) -> Vec<bool> {
    // Probe k: ω turned by `angle` toward azimuth 2πk/K in ω's own frame.
    let (sin, cos) = angle.sin_cos();
    let mut probes = Vec::with_capacity(y.len() * BAND_PROBES);
    for row in x.chunks_exact(Ray::ROW) {
        let p = Vec3::new(row[0], row[1], row[2]);
        let omega = Vec3::new(row[3], row[4], row[5]);
        let frame = Frame::from_z(omega);
        for k in 0..BAND_PROBES {
            let phi = std::f32::consts::TAU * k as f32 / BAND_PROBES as f32;
            let local = Vec3::new(sin * phi.cos(), sin * phi.sin(), cos);
            probes.push(Ray::new(p, frame.to_world(local).normalize()));
        }
    }
    // One batch of every probe; a ray is in the band when any probe's label
    // differs from its own.
    let mut answers = vec![false; probes.len()];
    truth.occluded(&probes, &mut answers);
    y.iter()
        .zip(answers.chunks_exact(BAND_PROBES))
        .map(|(&label, probe)| probe.iter().any(|&a| a != (label == 1)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::brute::BruteForce;
    use crate::scene::{DirectionSampler, Geometry, RadialLaw, Sphere};
    use crate::visibility::neural::classifiers::{Constant, SphereOracle};

    fn params() -> SamplingParams {
        SamplingParams {
            alpha: 0.15,
            r_min: 1.0,
            r_max: 7.0,
            radial: RadialLaw::Uniform,
            sampler: DirectionSampler::Cone,
        }
    }

    fn sphere() -> BruteForce {
        BruteForce::new(&Geometry {
            spheres: vec![Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            }],
            ..Geometry::default()
        })
    }

    #[test]
    fn band_holds_the_rays_near_the_sphere_silhouette() {
        // Rays from (0, 0, 3) toward −z, offset sideways by b: the silhouette is at
        // b = r = 0.5; a probe of angle α moves the ray by about 3α at the sphere.
        let truth = sphere();
        let offsets = [0.0f32, 0.3, 0.49, 0.51, 0.7];
        let mut x = Vec::new();
        let mut y = Vec::new();
        for &b in &offsets {
            let omega = (Vec3::new(b, 0.0, 0.0) - Vec3::new(0.0, 0.0, 3.0)).normalize();
            x.extend_from_slice(&[0.0, 0.0, 3.0, omega.x, omega.y, omega.z]);
            y.push((b < 0.5) as u8);
        }
        let band = silhouette_band(&truth, &x, &y, 0.01);
        assert_eq!(band, vec![false, false, true, true, false]);
    }

    #[test]
    fn an_exact_oracle_is_right_everywhere_and_a_constant_is_not() {
        let truth = sphere();
        let oracle = SphereOracle {
            center: Vec3::ZERO,
            radius: 0.5,
            sharpness: 100.0,
        };
        let result = per_ray_accuracy(&params(), &truth, &oracle, (3, 5000), (0.01, &[]), &[]);
        assert_eq!(result.rays, 5000);
        assert_eq!(result.confusion.total(), 5000);
        assert!(
            result.confusion.accuracy() > 0.999,
            "{:?}",
            result.confusion
        );
        assert!(result.band_rays > 0 && result.band_rays < 5000);
        let visible = per_ray_accuracy(
            &params(),
            &truth,
            &Constant(-1.0),
            (3, 5000),
            (0.01, &[0.003, 0.03]),
            &[0.0, 0.5],
        );
        // The hybrid trusts "always visible" at τ = 0 and traces every ray at
        // τ = 0.5: its band is all wrong on the occluded rays, then all right.
        let at = |k: usize| visible.hybrid[k].bands[0].1;
        assert_eq!(at(0), visible.band);
        assert_eq!(at(1).accuracy(), 1.0);
        assert_eq!(at(1).total(), visible.band.total());
        assert_eq!(visible.hybrid[1].bands.len(), 3);
        // "Always visible": every occluded ray is a false negative, no false positive.
        assert_eq!(visible.confusion.false_negative_rate(), 1.0);
        assert_eq!(visible.confusion.false_positive_rate(), 0.0);
        let share = visible.confusion.class_distribution()[1];
        assert!((visible.confusion.accuracy() - (1.0 - share)).abs() < 1e-12);
    }

    /// Rows from (0, 0, 3) aimed at (b, 0, 0): the line's distance to the centre
    /// is 3b/√(9 + b²), so the sphere of radius ½ is grazed at b* = 1.5/√8.75.
    fn rows_at(offsets: &[f32]) -> (Vec<f32>, Vec<u8>) {
        let mut x = Vec::new();
        let mut y = Vec::new();
        for &b in offsets {
            let omega = (Vec3::new(b, 0.0, 0.0) - Vec3::new(0.0, 0.0, 3.0)).normalize();
            x.extend_from_slice(&[0.0, 0.0, 3.0, omega.x, omega.y, omega.z]);
            let distance = 3.0 * b / (9.0 + b * b).sqrt();
            y.push((distance < 0.5) as u8);
        }
        (x, y)
    }

    #[test]
    fn band_widths_follow_the_closed_form_distance_to_the_silhouette() {
        // Turning ω by α moves the line by about 3α at the centre, and the line's
        // distance changes with b at 27/(9 + b²)^1.5 ≈ 0.975: the band is
        // |b − b*| ≲ 3.08 α, i.e. 0.0092, 0.031 and 0.092 for the three widths.
        let truth = sphere();
        let grazing = 1.5 / 8.75f32.sqrt();
        let offsets = [-0.004, 0.02, -0.06, -0.2, 0.15].map(|d| grazing + d);
        let (x, y) = rows_at(&offsets);
        let expected = [
            (0.003, [true, false, false, false, false]),
            (0.01, [true, true, false, false, false]),
            (0.03, [true, true, true, false, false]),
        ];
        for (angle, band) in expected {
            assert_eq!(silhouette_band(&truth, &x, &y, angle), band, "α = {angle}");
        }
    }

    #[test]
    fn tally_counts_each_width_and_radius_band_by_hand() {
        // The rows above start at |p| = 3 (radius band [3, 4)); "always occluded"
        // logits are right exactly on the rows with y = 1 (b < b*: the first, the
        // third and the fourth).
        let truth = sphere();
        let grazing = 1.5 / 8.75f32.sqrt();
        let (x, y) = rows_at(&[-0.004, 0.02, -0.06, -0.2, 0.15].map(|d| grazing + d));
        assert_eq!(y, vec![1, 0, 1, 1, 0]);
        let logits = [5.0f32; 5];
        let angles = [0.01, 0.003, 0.03];
        let tally = tally(&truth, (&x, &y, &logits), (&angles, &[]), (1.0, 7.0));
        let result = summarise(5, &angles, &tally, (1.0, 7.0));
        // Main band (0.01): rows 1, 2 → one right of two; elsewhere rows 3, 4, 5 → 2/3.
        assert_eq!(result.band.accuracy(), 0.5);
        assert_eq!(result.other.accuracy(), 2.0 / 3.0);
        // 0.003: row 1 only (right); 0.03: rows 1–3 (two right of three).
        assert_eq!(result.widths[0].band.accuracy(), 1.0);
        assert_eq!(result.widths[1].band.accuracy(), 2.0 / 3.0);
        // Six unit radius bands; every row in [3, 4), two of them in its band.
        assert_eq!(result.by_radius.len(), 6);
        assert_eq!(
            (result.by_radius[2].from, result.by_radius[2].to),
            (3.0, 4.0)
        );
        assert_eq!(result.by_radius[2].all.total(), 5);
        assert_eq!(result.by_radius[2].band.total(), 2);
        assert_eq!(result.by_radius[0].all.total(), 0);
        assert_eq!(result.by_radius[5].to, 7.0);
    }

    #[test]
    fn the_hybrid_traces_the_unconfident_rays_of_the_band() {
        // The rows above (labels 1, 0, 1, 1, 0); the logit 0.5 of the two visible
        // rows is wrong. τ = 0.4 (|z| < ln 9 traced) traces them: every band
        // right. τ = 0.1 (|z| < ln 1.5 ≈ 0.405 traced) trusts them: in the main
        // band (rows 1, 2) one of two is right, in the 0.03 band (rows 1–3) two
        // of three, in the 0.003 band (row 1) one of one.
        let truth = sphere();
        let grazing = 1.5 / 8.75f32.sqrt();
        let (x, y) = rows_at(&[-0.004, 0.02, -0.06, -0.2, 0.15].map(|d| grazing + d));
        let logits = [5.0f32, 0.5, 5.0, 5.0, 0.5];
        let angles = [0.01, 0.003, 0.03];
        let tally = tally(
            &truth,
            (&x, &y, &logits),
            (&angles, &[0.4, 0.1]),
            (1.0, 7.0),
        );
        let accuracy = |tau: usize, angle: usize| tally.hybrid[tau][angle].accuracy();
        assert_eq!([accuracy(0, 0), accuracy(0, 1), accuracy(0, 2)], [1.0; 3]);
        assert_eq!(accuracy(1, 0), 0.5);
        assert_eq!(accuracy(1, 1), 1.0);
        assert_eq!(accuracy(1, 2), 2.0 / 3.0);
    }
}
