//! Embree's closest-hit paths side by side on the camera rays the renderer traces:
//! every camera ray of a scene (one sample at each pixel centre, `SPP` jittered
//! samples per pixel, in 8×8 tile order) whose line passes through the occluder's
//! bounding sphere. Single rays (`rtcIntersect1`), 16-ray packets and one coherent
//! stream per batch of 1024, one thread, rounds alternated, best and median.
//!
//! Run: `cargo run --release --example closest_hit_paths -- [SCENE]` (default
//! `scenes/bunny_soft.toml`). Rates are in millions of rays per second.

use rayvis::accel::embree::Embree;
use rayvis::accel::{Hit, Intersector};
use rayvis::geometry::Ray;
use rayvis::render::camera::PinholeCamera;
use rayvis::render::EffectPlan;
use rayvis::scene::{Scene, SceneOverrides};
use std::path::Path;
use std::time::Instant;

const ROUNDS: usize = 9;
const SPP: u32 = 4;
const BATCH: usize = 1024;

/// Camera rays through the bounding sphere of radius `radius`, in tile order.
fn traced_camera_rays(scene: &Scene, radius: f32) -> Vec<Ray> {
    let camera = PinholeCamera::new(&scene.camera).expect("camera");
    let (width, height) = (camera.width(), camera.height());
    let mut rays = Vec::new();
    for tile_y in (0..height).step_by(8) {
        for tile_x in (0..width).step_by(8) {
            for y in tile_y..(tile_y + 8).min(height) {
                for x in tile_x..(tile_x + 8).min(width) {
                    for s in 0..SPP {
                        let (u, v) = ((s as f32 + 0.5) / SPP as f32, 0.5);
                        let ray = camera.ray(x, y, u, v);
                        let t = (-ray.origin.dot(ray.direction)).max(0.0);
                        if ray.at(t).length_squared() <= radius * radius {
                            rays.push(ray);
                        }
                    }
                }
            }
        }
    }
    rays
}

fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "scenes/bunny_soft.toml".into());
    let scene = Scene::load(Path::new(&path), &SceneOverrides::default()).expect("scene");
    let plan = EffectPlan::for_scene(&scene);
    let rays = traced_camera_rays(&scene, plan.bounding_radius);
    let embree = Embree::build(&scene.geometry).expect("Embree");
    let mut hits = vec![None::<Hit>; rays.len()];
    type Query = fn(&Embree, &[Ray], &mut [Option<Hit>]);
    let paths: [(&str, Query); 3] = [
        ("single", |e, r, h| {
            for (ray, hit) in r.iter().zip(h.iter_mut()) {
                *hit = e.intersect(ray);
            }
        }),
        ("packet16", |e, r, h| e.intersect_packets(r, h)),
        ("stream", |e, r, h| e.intersect_stream(r, h)),
    ];
    let mut rates = vec![Vec::new(); paths.len()];
    for _ in 0..ROUNDS {
        for (index, (_, run)) in paths.iter().enumerate() {
            let started = Instant::now();
            for (chunk, answers) in rays.chunks(BATCH).zip(hits.chunks_mut(BATCH)) {
                run(&embree, chunk, answers);
            }
            std::hint::black_box(&hits);
            rates[index].push(rays.len() as f64 / started.elapsed().as_secs_f64() / 1e6);
        }
    }
    println!(
        "{path}: {} camera rays through the bounding sphere (of {} at {SPP} spp)",
        rays.len(),
        scene.camera.width as u64 * scene.camera.height as u64 * SPP as u64
    );
    for ((name, _), mut values) in paths.iter().zip(rates) {
        values.sort_by(f64::total_cmp);
        println!(
            "  {name:>9}: best {:.2} M rays/s, median {:.2}",
            values[ROUNDS - 1],
            values[ROUNDS / 2]
        );
    }
}
