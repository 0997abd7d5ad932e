//! Statistical and edge-case tests of Algorithm 1 (thesis §4.1.3) and the naive
//! sampler against their closed-form laws: χ² of cone and sphere directions, the
//! radial histogram under both laws, positions at exactly R_min (90° cone), very
//! large R_max (tiny cones that must not collapse), α = 0.
//!
//! χ² thresholds are the 0.999 quantiles of the χ² law for the bins' degrees of
//! freedom, so a correct sampler fails with probability ~1e-3 per test; the seeds
//! are fixed, so the suite is deterministic.

use glam::Vec3;
use rayvis::dataset::generate_rays;
use rayvis::dataset::job::{apply_sampling_overrides, SamplingOverrides};
use rayvis::geometry::{Frame, Ray};
use rayvis::sampling::algorithm1::{ray_from_uniforms, sample_direction, sample_radius};
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use rayvis::scene::{DirectionSampler, Geometry, RadialLaw, SamplingParams};

fn params(radial: RadialLaw, sampler: DirectionSampler, r_max: f32) -> SamplingParams {
    SamplingParams {
        alpha: 0.15,
        r_min: 1.0,
        r_max,
        radial,
        sampler,
    }
}

fn rays(p: &SamplingParams, n: usize, seed: u64) -> Vec<Ray> {
    let mut out = vec![Ray::new(Vec3::ZERO, Vec3::Z); n];
    generate_rays(p, seed, Domain::Dataset, 0, &mut out);
    out
}

/// χ² statistic of observed counts against expected probabilities.
fn chi_square(counts: &[u64], probabilities: &[f64]) -> f64 {
    let n: u64 = counts.iter().sum();
    counts
        .iter()
        .zip(probabilities)
        .map(|(&c, &p)| {
            let e = p * n as f64;
            (c as f64 - e).powi(2) / e
        })
        .sum()
}

/// 0.999 quantile of χ² with `dof` degrees of freedom (Wilson–Hilferty).
fn chi_square_999(dof: usize) -> f64 {
    let k = dof as f64;
    let z = 3.090_232; // standard normal 0.999 quantile
    k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3)
}

/// Bin `(cos-fraction, azimuth)` of directions in the cone around `axis`.
fn cone_bins(
    directions: &[Vec3],
    axis: Vec3,
    one_minus_cos_max: f64,
    bins_t: usize,
    bins_phi: usize,
) -> Vec<u64> {
    let frame = Frame::from_z(axis);
    let mut counts = vec![0u64; bins_t * bins_phi];
    for d in directions {
        let local = frame.to_local(*d);
        // 1 − cos θ from sin²θ / (1 + cos θ): exact for small angles.
        let sin2 = (local.x as f64).powi(2) + (local.y as f64).powi(2);
        let one_minus_cos = sin2 / (1.0 + local.z as f64);
        let t = (one_minus_cos / one_minus_cos_max).clamp(0.0, 1.0 - 1e-12);
        let phi = (local.y as f64)
            .atan2(local.x as f64)
            .rem_euclid(std::f64::consts::TAU);
        let bt = (t * bins_t as f64) as usize;
        let bp = ((phi / std::f64::consts::TAU * bins_phi as f64) as usize).min(bins_phi - 1);
        counts[bt * bins_phi + bp] += 1;
    }
    counts
}

#[test]
fn cone_directions_pass_chi_square_against_the_uniform_cone() {
    let p = params(RadialLaw::Uniform, DirectionSampler::Cone, 7.0);
    let position = Vec3::new(0.6, -1.2, 1.4); // |p| = 2 → sin θ_max = 1/2
    let distance = position.length() as f64;
    let one_minus_cos_max = 1.0 - (1.0 - 1.0 / (distance * distance)).sqrt();
    let mut rng = stream(17, Domain::Evaluation, 0);
    let directions: Vec<Vec3> = (0..200_000)
        .map(|_| sample_direction(&p, position, uniform_f32(&mut rng), uniform_f32(&mut rng)))
        .collect();
    let counts = cone_bins(&directions, -position.normalize(), one_minus_cos_max, 10, 8);
    let chi2 = chi_square(&counts, &vec![1.0 / 80.0; 80]);
    assert!(chi2 < chi_square_999(79), "χ² = {chi2}");
}

#[test]
fn naive_directions_pass_chi_square_against_the_uniform_sphere() {
    let p = params(RadialLaw::Uniform, DirectionSampler::Naive, 7.0);
    let all = rays(&p, 200_000, 3);
    // Equal-area bins: z uniform in [−1, 1] for a uniform sphere, φ uniform.
    let directions: Vec<Vec3> = all.iter().map(|r| r.direction).collect();
    let counts = cone_bins(&directions, Vec3::Z, 2.0, 10, 8);
    let chi2 = chi_square(&counts, &vec![1.0 / 80.0; 80]);
    assert!(chi2 < chi_square_999(79), "χ² = {chi2}");
}

#[test]
fn positions_are_isotropic() {
    let p = params(RadialLaw::Uniform, DirectionSampler::Cone, 7.0);
    let units: Vec<Vec3> = rays(&p, 100_000, 4)
        .iter()
        .map(|r| r.origin.normalize())
        .collect();
    let counts = cone_bins(&units, Vec3::new(0.3, 0.4, -0.866).normalize(), 2.0, 8, 8);
    let chi2 = chi_square(&counts, &vec![1.0 / 64.0; 64]);
    assert!(chi2 < chi_square_999(63), "χ² = {chi2}");
}

fn radial_chi_square(law: RadialLaw, cdf: impl Fn(f64) -> f64) -> f64 {
    let p = params(law, DirectionSampler::Cone, 7.0);
    let bins = 24;
    let mut counts = vec![0u64; bins];
    for ray in rays(&p, 200_000, 5) {
        let r = ray.origin.length() as f64;
        let b = (((r - 1.0) / 6.0) * bins as f64) as usize;
        counts[b.min(bins - 1)] += 1;
    }
    let probabilities: Vec<f64> = (0..bins)
        .map(|i| {
            let lo = 1.0 + 6.0 * i as f64 / bins as f64;
            let hi = 1.0 + 6.0 * (i + 1) as f64 / bins as f64;
            cdf(hi) - cdf(lo)
        })
        .collect();
    chi_square(&counts, &probabilities)
}

#[test]
fn radial_histogram_follows_the_uniform_law() {
    let chi2 = radial_chi_square(RadialLaw::Uniform, |r| (r - 1.0) / 6.0);
    assert!(chi2 < chi_square_999(23), "χ² = {chi2}");
}

#[test]
fn radial_histogram_follows_the_volume_law() {
    let chi2 = radial_chi_square(RadialLaw::Volume, |r| (r.powi(3) - 1.0) / (343.0 - 1.0));
    assert!(chi2 < chi_square_999(23), "χ² = {chi2}");
}

#[test]
fn radius_endpoints_are_exact() {
    for law in [RadialLaw::Uniform, RadialLaw::Volume] {
        let p = params(law, DirectionSampler::Cone, 7.0);
        assert_eq!(sample_radius(&p, 0.0), 1.0, "{law:?}");
        let top = sample_radius(&p, 1.0 - f32::EPSILON / 2.0);
        assert!((top - 7.0).abs() < 1e-5, "{law:?}: {top}");
    }
}

#[test]
fn at_exactly_r_min_the_cone_is_the_hemisphere_toward_the_centre() {
    let p = params(RadialLaw::Uniform, DirectionSampler::Cone, 7.0);
    let mut rng = stream(8, Domain::Evaluation, 1);
    let mut cosines = Vec::new();
    for _ in 0..100_000 {
        // ξ_R = 0 gives |p| = R_min exactly.
        let u = [
            0.0,
            uniform_f32(&mut rng),
            uniform_f32(&mut rng),
            uniform_f32(&mut rng),
            uniform_f32(&mut rng),
        ];
        let ray = ray_from_uniforms(&p, u);
        assert!((ray.origin.length() - 1.0).abs() < 1e-6);
        assert!(ray.direction.is_finite());
        let cos = ray.direction.dot(-ray.origin.normalize());
        assert!(cos >= -1e-6, "direction leaves the hemisphere: {cos}");
        cosines.push(cos as f64);
    }
    // cos θ uniform on [0, 1]: mean 1/2, variance 1/12.
    let n = cosines.len() as f64;
    let mean = cosines.iter().sum::<f64>() / n;
    let variance = cosines.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / n;
    assert!(
        (mean - 0.5).abs() < 5.0 * (1.0f64 / 12.0 / n).sqrt(),
        "{mean}"
    );
    assert!((variance - 1.0 / 12.0).abs() < 2e-3, "{variance}");
    // u₁ → 1 reaches the rim: a direction perpendicular to the axis.
    let rim = ray_from_uniforms(&p, [0.0, 0.3, 0.7, 1.0, 0.2]);
    assert!(rim.direction.dot(rim.origin).abs() < 1e-6);
}

#[test]
fn huge_r_max_gives_tiny_cones_that_keep_their_law() {
    let p = params(RadialLaw::Uniform, DirectionSampler::Cone, 1.0e4);
    let all = rays(&p, 100_000, 6);
    let bins = 10;
    let mut counts = vec![0u64; bins];
    for ray in &all {
        let distance = ray.origin.length() as f64;
        let axis = -ray.origin.normalize();
        // sin θ from the cross product (accurate for tiny angles), over sin θ_max.
        let sin_theta = ray.direction.cross(axis).length() as f64;
        let s = sin_theta * distance / 1.0;
        assert!(s <= 1.0 + 1e-2, "outside the cone: {s}");
        // (θ/θ_max)² is uniform for a uniform small cone.
        let t = (s * s).min(1.0 - 1e-12);
        counts[(t * bins as f64) as usize] += 1;
    }
    let collapsed = all
        .iter()
        .filter(|r| r.direction == -r.origin.normalize())
        .count();
    assert!(
        collapsed < 100,
        "{collapsed} directions collapsed onto the axis"
    );
    let chi2 = chi_square(&counts, &vec![1.0 / bins as f64; bins]);
    assert!(chi2 < chi_square_999(bins - 1), "χ² = {chi2}: {counts:?}");
}

#[test]
fn alpha_zero_renormalises_the_box_onto_the_unit_sphere() {
    // A box already normalised for α = 0.15: half-diagonal 1/1.15.
    let h = 1.0 / 1.15 / 3f32.sqrt();
    let mut geometry = Geometry::default();
    for i in 0..8 {
        geometry.positions.push(Vec3::new(
            if i & 1 == 0 { -h } else { h },
            if i & 2 == 0 { -h } else { h },
            if i & 4 == 0 { -h } else { h },
        ));
    }
    let mut p = params(RadialLaw::Uniform, DirectionSampler::Cone, 7.0);
    let overrides = SamplingOverrides {
        alpha: Some(0.0),
        ..Default::default()
    };
    apply_sampling_overrides(&mut p, &mut geometry, &overrides).unwrap();
    assert_eq!(p.alpha, 0.0);
    assert_eq!(p.r_min, 1.0);
    for v in &geometry.positions {
        assert!((v.length() - 1.0).abs() < 1e-6, "{v}");
    }
    for bad in [-0.1, 1.0, f32::NAN] {
        let overrides = SamplingOverrides {
            alpha: Some(bad),
            ..Default::default()
        };
        let error = apply_sampling_overrides(&mut p, &mut geometry, &overrides).unwrap_err();
        assert_eq!(error.exit_code(), 2);
    }
}
