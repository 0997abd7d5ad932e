//! The renderer against closed forms: a point light over a Lambertian plane
//! (f32-exact), a sphere light above the horizon equal to a point light of
//! intensity πR²L (within noise that shrinks as 1/√spp), the hard shadow of the
//! analytic sphere (an exact conic, pixel for pixel away from its boundary), and
//! the cone sampler (χ² of its directions, Σ 1/pdf against the solid angle).

mod render_support;

use glam::{DVec3, Vec3};
use rayvis::render::camera::PinholeCamera;
use rayvis::render::{relative_rmse, RenderOptions};
use rayvis::sampling::rng::{stream, uniform_f32, Domain};
use rayvis::sampling::warps::SphereCone;
use render_support::*;
use std::f64::consts::PI;

#[test]
fn point_light_over_the_plane_is_rho_over_pi_i_cos_over_r_squared() {
    let light_position = Vec3::new(0.7, -0.4, 2.0);
    let intensity = 12.0;
    let scene = plane_scene(vec![point(light_position, intensity)], 40, 30);
    let seed = 17;
    let output = render_brute(&scene, &options(1, seed));
    let camera = PinholeCamera::new(&scene.camera).unwrap();
    let rho = scene.albedo.receiver.as_dvec3();
    let l = light_position.as_dvec3();
    let mut worst = 0.0f64;
    for y in 0..30u32 {
        for x in 0..40u32 {
            // The same camera sample the renderer drew (first two numbers of the pixel's stream).
            let mut rng = stream(seed, Domain::Render, (y * 40 + x) as u64);
            let (u, v) = (uniform_f32(&mut rng), uniform_f32(&mut rng));
            let ray = camera.ray(x, y, u, v);
            // Plane z = −1, in f64.
            let (o, d) = (ray.origin.as_dvec3(), ray.direction.as_dvec3());
            let t = (-1.0 - o.z) / d.z;
            let hit = o + t * d;
            let to_light = l - hit;
            let r2 = to_light.length_squared();
            let cos = to_light.z / r2.sqrt();
            let expected = rho / PI * (intensity as f64 * cos / r2);
            let got = output.rgb[(y * 40 + x) as usize];
            for c in 0..3 {
                let relative = (got[c] as f64 - expected[c]).abs() / expected[c];
                worst = worst.max(relative);
            }
        }
    }
    // A few f32 roundings along the way: well under 1e-5 relative.
    assert!(worst < 1e-5, "worst relative error {worst}");
    assert_eq!(output.stats.shadow_rays, 0, "no occluder: nothing traced");
}

#[test]
fn sphere_light_above_the_horizon_equals_a_point_light_of_intensity_pi_r2_l() {
    let center = Vec3::new(0.5, 0.3, 2.0);
    let radius = 0.5;
    let intensity = 10.0f32;
    let radiance = intensity / (std::f32::consts::PI * radius * radius);
    let point_scene = plane_scene(vec![point(center, intensity)], 32, 24);
    let sphere_scene = plane_scene(vec![sphere_light(center, radius, radiance)], 32, 24);
    let mut errors = Vec::new();
    for spp in [4, 64] {
        // Same seed: the same camera samples, so the point-light image is the exact
        // expectation of the sphere-light estimate and only light noise remains.
        // The light is in view: hidden, so that every pixel shows the ground.
        let hidden = RenderOptions {
            hide_lights: true,
            ..options(spp, 3)
        };
        let reference = render_brute(&point_scene, &hidden);
        let estimate = render_brute(&sphere_scene, &hidden);
        assert_eq!(
            estimate.stats.cone_light_samples,
            estimate.stats.camera_rays
        );
        errors.push(relative_rmse(&estimate.rgb, &reference.rgb));
    }
    // Noise ∝ 1/√spp: 16× the samples → 4× less error (allow 2.5×).
    assert!(errors[1] < errors[0] / 2.5, "{errors:?}");
    assert!(errors[1] < 0.02, "{errors:?}");
}

/// The exact hard shadow of the unit sphere at the origin from a point light `l`:
/// the plane point `x` is in shadow when the segment x→l passes within 1 of the
/// origin, i.e. `x` is inside the cone of apex `l` tangent to the sphere, on the
/// far side: ((x − l)·(−l))² ≥ |x − l|² (|l|² − 1) and (x − l)·(−l) > 0.
fn in_exact_shadow(x: DVec3, l: DVec3) -> bool {
    let axial = (x - l).dot(-l);
    axial > 0.0 && axial * axial >= (x - l).length_squared() * (l.length_squared() - 1.0)
}

/// Does the camera ray through raster `(px, py)` hit the unit sphere (f64)?
fn camera_sees_sphere(o: DVec3, d: DVec3) -> bool {
    let b = o.dot(d);
    let c = o.length_squared() - 1.0;
    b * b - c >= 0.0 && -b > 0.0
}

#[test]
fn hard_shadow_of_the_sphere_is_the_exact_conic_pixel_for_pixel() {
    let light = Vec3::new(0.8, 0.5, 3.0);
    let (width, height) = (96u32, 72u32);
    let scene = sphere_scene(vec![point(light, 10.0)], width, height);
    let output = render_brute(&scene, &options(4, 5));
    let mask = output.visibility_mask.as_ref().unwrap();
    let camera = PinholeCamera::new(&scene.camera).unwrap();
    let l = light.as_dvec3();
    let (mut inside, mut outside, mut boundary) = (0, 0, 0);
    for y in 0..height {
        for x in 0..width {
            // Classify the pixel on a 9×9 grid of its points, corners included.
            let mut shadowed = 0;
            let mut sees_sphere = false;
            let n = 9;
            for j in 0..n {
                for i in 0..n {
                    let ray =
                        camera.ray(x, y, i as f32 / (n - 1) as f32, j as f32 / (n - 1) as f32);
                    let (o, d) = (ray.origin.as_dvec3(), ray.direction.as_dvec3().normalize());
                    sees_sphere |= camera_sees_sphere(o, d);
                    let hit = o + ((-1.0 - o.z) / d.z) * d;
                    shadowed += in_exact_shadow(hit, l) as u32;
                }
            }
            if sees_sphere {
                continue;
            }
            let m = mask[(y * width + x) as usize];
            if shadowed == n * n {
                inside += 1;
                assert_eq!(m, 0.0, "pixel ({x}, {y}) is inside the shadow");
            } else if shadowed == 0 {
                outside += 1;
                assert_eq!(m, 1.0, "pixel ({x}, {y}) is outside the shadow");
            } else {
                boundary += 1;
            }
        }
    }
    // The test means something only if both regions are well populated.
    assert!(
        inside > 100 && outside > 1000,
        "{inside} {outside} {boundary}"
    );
    assert!(boundary < inside, "{inside} {outside} {boundary}");
}

#[test]
fn contact_shadow_under_the_sphere_does_not_leak_light() {
    // Light straight above: the contact point (0, 0, −1) and its neighbourhood are dark.
    let scene = sphere_scene(vec![point(Vec3::new(0.0, 0.0, 3.0), 10.0)], 64, 48);
    let mut scene = scene;
    // Camera low and close to see under the sphere's rim.
    scene.camera.eye = Vec3::new(0.0, -3.0, -0.6);
    scene.camera.target = Vec3::new(0.0, 0.0, -1.0);
    let output = render_brute(&scene, &options(4, 1));
    let camera = PinholeCamera::new(&scene.camera).unwrap();
    let mask = output.visibility_mask.as_ref().unwrap();
    let mut checked = 0;
    for y in 0..48u32 {
        for x in 0..64u32 {
            let ray = camera.ray(x, y, 0.5, 0.5);
            let (o, d) = (ray.origin.as_dvec3(), ray.direction.as_dvec3());
            if d.z >= 0.0 || camera_sees_sphere(o, d.normalize()) {
                continue;
            }
            let hit = o + ((-1.0 - o.z) / d.z) * d;
            // Within 0.5 of the contact point: deep inside the shadow (radius ≈ 1).
            if hit.truncate().length() < 0.5 {
                checked += 1;
                assert_eq!(mask[(y * 64 + x) as usize], 0.0, "light leaks at {hit}");
                assert_eq!(output.rgb[(y * 64 + x) as usize], [0.0; 3]);
            }
        }
    }
    assert!(checked > 20, "{checked}");
}

/// An orthonormal basis around `axis` built independently of `geometry::Frame`.
fn basis(axis: DVec3) -> (DVec3, DVec3) {
    let helper = if axis.x.abs() < 0.9 {
        DVec3::X
    } else {
        DVec3::Y
    };
    let t = axis.cross(helper).normalize();
    (t, axis.cross(t))
}

#[test]
fn cone_sampler_passes_chi_square_and_its_pdf_integrates_to_the_solid_angle() {
    for (point_z, radius) in [(3.0f32, 0.5f32), (1.2, 1.0), (3.0, 1e-4)] {
        let center = Vec3::new(0.2, -0.1, 0.0);
        let from = Vec3::new(0.2, -0.1, point_z);
        let cone = SphereCone::new(from, center, radius).unwrap();
        // Closed-form solid angle in f64.
        let d = (point_z as f64).abs();
        let r = radius as f64;
        // 2π(1 − cos θ_max), with 1 − cos θ_max = sin²/(1 + cos) (no cancellation).
        let omega_stable = 2.0 * PI * (r * r / (d * d)) / (1.0 + (1.0 - r * r / (d * d)).sqrt());
        let n = 200_000usize;
        let mut rng = stream(99, Domain::Render, radius.to_bits() as u64);
        let mut bins = [[0u32; 10]; 10];
        let mut sum_inverse_pdf = 0.0f64;
        let axis = cone.axis.as_dvec3();
        let (t, b) = basis(axis);
        for _ in 0..n {
            let dir = cone
                .sample(uniform_f32(&mut rng), uniform_f32(&mut rng))
                .as_dvec3();
            sum_inverse_pdf += 1.0 / cone.pdf() as f64;
            // Uniform in the cone ⇔ (1 − cos θ)/(1 − cos θ_max) and φ uniform.
            let cos = dir.dot(axis).min(1.0);
            let sin2 = dir.cross(axis).length_squared();
            let one_minus_cos = sin2 / (1.0 + cos);
            let s = (one_minus_cos / (omega_stable / (2.0 * PI))).min(0.999_999);
            let phi = dir.dot(b).atan2(dir.dot(t)) + PI;
            let phi_bin = ((phi / (2.0 * PI) * 10.0) as usize).min(9);
            bins[(s * 10.0) as usize][phi_bin] += 1;
        }
        let relative = (sum_inverse_pdf / n as f64 - omega_stable).abs() / omega_stable;
        assert!(relative < 1e-4, "R={radius}: Σ1/pdf/N vs Ω: {relative}");
        let expected = n as f64 / 100.0;
        let chi2: f64 = bins
            .iter()
            .flatten()
            .map(|&c| (c as f64 - expected).powi(2) / expected)
            .sum();
        // 99 degrees of freedom: P(χ² > 148) ≈ 1e-3.
        assert!(chi2 < 148.0, "R={radius}: χ² = {chi2}");
    }
}

#[test]
fn monte_carlo_solid_angle_by_uniform_sphere_sampling_matches_the_cone() {
    // Independent estimate: fraction of uniform directions that hit the sphere × 4π.
    let cone = SphereCone::new(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO, 1.0).unwrap();
    let mut rng = stream(5, Domain::Render, 0);
    let n = 400_000;
    let mut hits = 0u32;
    for _ in 0..n {
        let d =
            rayvis::sampling::warps::uniform_sphere(uniform_f32(&mut rng), uniform_f32(&mut rng));
        // Ray from (0,0,2) along d hits the unit sphere.
        let o = Vec3::new(0.0, 0.0, 2.0);
        let b = o.dot(d);
        if b < 0.0 && b * b - (o.length_squared() - 1.0) >= 0.0 {
            hits += 1;
        }
    }
    let estimate = 4.0 * PI * hits as f64 / n as f64;
    let p = hits as f64 / n as f64;
    let sigma = 4.0 * PI * (p * (1.0 - p) / n as f64).sqrt();
    assert!((estimate - cone.solid_angle() as f64).abs() < 5.0 * sigma);
}
