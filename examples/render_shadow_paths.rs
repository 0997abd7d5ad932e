//! The renderer's camera samples per second with Embree answering the shadow
//! segments through each of its batch paths (single rays, 8- and 16-ray packets,
//! one stream per batch), in one process, rounds alternated, best and median; the
//! best of many rounds is what a loaded machine can still measure.
//!
//! Run: `cargo run --release --example render_shadow_paths -- [SCENE] [SPP] [ROUNDS]`
//! (defaults `scenes/bunny_soft.toml`, 16, 9); 2 threads; lights hidden.

use rayvis::accel::embree::{Embree, QueryPath};
use rayvis::render::{render, RenderOptions, ShadowBackends};
use rayvis::scene::{Scene, SceneOverrides};
use std::path::Path;

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .unwrap_or_else(|| "scenes/bunny_soft.toml".into());
    let spp: u32 = args.next().map_or(16, |s| s.parse().expect("SPP"));
    let rounds: usize = args.next().map_or(9, |s| s.parse().expect("ROUNDS"));
    let overrides = SceneOverrides {
        light_radius: Some(0.5),
        ..SceneOverrides::default()
    };
    let scene = Scene::load(Path::new(&path), &overrides).expect("scene");
    let tracer = Embree::build(&scene.geometry).expect("Embree");
    let paths = [
        QueryPath::Single,
        QueryPath::Packet8,
        QueryPath::Packet16,
        QueryPath::Stream,
    ];
    let shadows: Vec<Embree> = paths
        .iter()
        .map(|&p| {
            Embree::build(&scene.geometry)
                .expect("Embree")
                .with_query_path(p)
        })
        .collect();
    let options = RenderOptions {
        spp,
        threads: Some(2),
        hide_lights: true,
        ..RenderOptions::default()
    };
    let mut rates = vec![Vec::new(); paths.len()];
    for _ in 0..rounds {
        for (index, shadow) in shadows.iter().enumerate() {
            let output =
                render(&scene, &tracer, &ShadowBackends::same(shadow), &options).expect("render");
            rates[index].push(output.stats.camera_rays as f64 / output.stats.seconds / 1e6);
        }
    }
    println!("{path}, soft light R = 0.5, {spp} spp, 2 threads: M camera samples/s");
    for (path, mut values) in paths.iter().zip(rates) {
        values.sort_by(f64::total_cmp);
        println!(
            "  {:>9}: best {:.2}, median {:.2}",
            format!("{path:?}"),
            values[rounds - 1],
            values[rounds / 2]
        );
    }
}
