//! Box projection of the analytic sphere (thesis §4.3.3, Fig. 5.3): with ray-traced
//! visibility every wall shows a circle of the closed-form radius
//! `ρ = (s + w) r / √(s² − r²)` at every light depth; an exact sphere oracle as the
//! "network" gives the same umbra; constant classifiers give the chord sets.

use glam::Vec3;
use rayvis::accel::brute::BruteForce;
use rayvis::eval::box_projection::{
    box_projection, sphere_shadow_radius, BoxProjectionSettings, Wall,
};
use rayvis::scene::{Geometry, Sphere};
use rayvis::visibility::neural::classifiers::{Constant, SphereOracle};
use rayvis::visibility::neural::NeuralVisibility;
use rayvis::visibility::Visibility;
use std::sync::Arc;

const RADIUS: f32 = 0.5;

fn sphere_geometry() -> Geometry {
    Geometry {
        spheres: vec![Sphere {
            center: Vec3::ZERO,
            radius: RADIUS,
        }],
        ..Geometry::default()
    }
}

fn settings() -> BoxProjectionSettings {
    BoxProjectionSettings {
        half_size: 2.5,
        resolution: 64,
        depths: vec![1.0, 2.0, 3.0],
    }
}

/// Distance of pixel `(i, j)`'s centre from the wall's centre.
fn radial_distance(wall: Wall, settings: &BoxProjectionSettings, i: u32, j: u32) -> f32 {
    let (axis, _) = wall.axis_and_side();
    let mut p = wall.point(settings.half_size, settings.resolution, i, j);
    p[axis] = 0.0;
    p.length()
}

#[test]
fn ray_traced_sphere_casts_a_circle_of_the_closed_form_radius_on_every_wall() {
    let geometry = sphere_geometry();
    let tracer = BruteForce::new(&geometry);
    let settings = settings();
    let projections = box_projection(&geometry.bounds(), &settings, &tracer, None);
    assert_eq!(projections.len(), 18);
    let n = settings.resolution;
    for projection in &projections {
        // Light at s = r + δ from the centre, the wall at w = 2.5 beyond it.
        let s = RADIUS + projection.depth;
        assert!((projection.light.length() - s).abs() < 1e-6);
        let rho = sphere_shadow_radius(RADIUS, s, settings.half_size);
        let mut inside = 0usize;
        for j in 0..n {
            for i in 0..n {
                let d = radial_distance(projection.wall, &settings, i, j);
                let occluded = projection.traced[(j * n + i) as usize];
                // Pixel centres decide; leave a hair of slack at the boundary only.
                if (d - rho).abs() > 1e-3 {
                    assert_eq!(
                        occluded,
                        d < rho,
                        "{:?} δ = {}: pixel ({i}, {j}) at {d} vs ρ = {rho}",
                        projection.wall,
                        projection.depth
                    );
                }
                inside += occluded as usize;
            }
        }
        // The pixel count approximates the disc's area π ρ² within its perimeter.
        let pixel = 2.0 * settings.half_size / n as f32;
        let area = inside as f32 * pixel * pixel;
        let expected = std::f32::consts::PI * rho * rho;
        assert!(
            (area - expected).abs() < 2.0 * std::f32::consts::PI * rho * pixel,
            "{area} vs {expected}"
        );
    }
}

#[test]
fn exact_oracle_network_reproduces_the_traced_umbra_and_raw_output_is_a_probability() {
    let geometry = sphere_geometry();
    let tracer: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
    let oracle = Arc::new(SphereOracle {
        center: Vec3::ZERO,
        radius: RADIUS,
        sharpness: 40.0,
    });
    let neural = NeuralVisibility::new(oracle, tracer.clone(), 1.0, 7.0);
    let projections = box_projection(
        &geometry.bounds(),
        &settings(),
        tracer.as_ref(),
        Some(&neural),
    );
    for projection in &projections {
        let learned = projection.learned.as_ref().unwrap();
        let raw = projection.raw.as_ref().unwrap();
        assert_eq!(learned, &projection.traced, "{:?}", projection.wall);
        for (&p, &t) in raw.iter().zip(&projection.traced) {
            assert!((0.0..=1.0).contains(&p));
            if t {
                assert!(p > 0.5);
            }
        }
    }
}

#[test]
fn constant_networks_give_no_shadow_or_the_bounding_sphere_chord_set() {
    let geometry = sphere_geometry();
    let tracer: Arc<dyn Visibility> = Arc::new(BruteForce::new(&geometry));
    let settings = settings();
    let visible = NeuralVisibility::new(Arc::new(Constant(-5.0)), tracer.clone(), 1.0, 7.0);
    let occluded = NeuralVisibility::new(Arc::new(Constant(5.0)), tracer.clone(), 1.0, 7.0);
    let none = box_projection(
        &geometry.bounds(),
        &settings,
        tracer.as_ref(),
        Some(&visible),
    );
    let all = box_projection(
        &geometry.bounds(),
        &settings,
        tracer.as_ref(),
        Some(&occluded),
    );
    for (a, b) in none.iter().zip(&all) {
        assert!(a.learned.as_ref().unwrap().iter().all(|&o| !o));
        // "Always occluded": exactly the segments whose line crosses the bounding
        // sphere of radius 1 — the bounding sphere's own shadow, ρ for r = 1.
        let rho = sphere_shadow_radius(1.0, b.light.length(), settings.half_size);
        let n = settings.resolution;
        for j in 0..n {
            for i in 0..n {
                let d = radial_distance(b.wall, &settings, i, j);
                if (d - rho).abs() > 1e-3 {
                    assert_eq!(b.learned.as_ref().unwrap()[(j * n + i) as usize], d < rho);
                }
            }
        }
    }
}
