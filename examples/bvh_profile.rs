//! Single-ray occlusion of the BVH against Embree's `rtcOccluded1` on the same
//! seeded Algorithm-1 rays, one thread, for profiling the BVH's traversal.
//!
//! `cargo run --release --example bvh_profile -- SCENE [RAYS] [ROUNDS] [bvh|embree|both]`
//! prints each round's rays per second and the BVH-over-Embree time ratio, in wall
//! time and in this thread's CPU time (the figure to trust on a loaded machine;
//! rounds alternate the two back ends so that load changes hit both alike). With
//! `bvh` or `embree` only that back end runs: the form to use under `perf record`
//! or `valgrind --tool=callgrind`.

use rayvis::accel::bvh::Bvh;
use rayvis::accel::embree::{Embree, QueryPath};
use rayvis::crosscheck::algorithm1_rays;
use rayvis::scene::{Scene, SceneOverrides};
use rayvis::visibility::Visibility;
use std::time::Instant;

/// CPU seconds this thread has run (unlike wall time, not inflated while other
/// processes hold the core).
fn thread_cpu_seconds() -> f64 {
    let mut now = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `now` is a valid timespec for the call to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut now) };
    now.tv_sec as f64 + now.tv_nsec as f64 * 1e-9
}

/// Wall and thread-CPU seconds for one pass over `rays` in batches of 4096, and
/// the occluded count.
#[inline(never)]
fn pass(backend: &dyn Visibility, rays: &[rayvis::geometry::Ray]) -> (f64, f64, usize) {
    let mut answers = vec![false; 4096];
    let mut occluded = 0;
    let started = Instant::now();
    let cpu = thread_cpu_seconds();
    for chunk in rays.chunks(4096) {
        backend.occluded(chunk, &mut answers[..chunk.len()]);
        occluded += answers[..chunk.len()].iter().filter(|&&a| a).count();
    }
    (
        started.elapsed().as_secs_f64(),
        thread_cpu_seconds() - cpu,
        occluded,
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene_path = args.get(1).map_or("scenes/bunny.toml", |s| s.as_str());
    let count: usize = args.get(2).map_or(1_000_000, |s| s.parse().expect("RAYS"));
    let rounds: usize = args.get(3).map_or(5, |s| s.parse().expect("ROUNDS"));
    let which = args.get(4).map_or("both", |s| s.as_str());
    let scene = Scene::load(std::path::Path::new(scene_path), &SceneOverrides::default())
        .expect("scene loads");
    let rays = algorithm1_rays(&scene.sampling, 7, count);
    let started = Instant::now();
    let bvh = Bvh::build(&scene.geometry).expect("bvh builds");
    let bvh_build = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let embree = Embree::build(&scene.geometry)
        .expect("embree builds")
        .with_query_path(QueryPath::Single);
    let embree_build = started.elapsed().as_secs_f64();
    println!(
        "build: bvh {bvh_build:.3} s ({:?}), embree {embree_build:.3} s",
        bvh.summary()
    );
    let (nodes, packets) = bvh.occlusion_work(&rays[..rays.len().min(100_000)]);
    println!("per ray: {nodes:.2} nodes visited, {packets:.2} packets tested");
    let (mut best_bvh, mut best_embree) = (f64::INFINITY, f64::INFINITY);
    for round in 0..rounds {
        let skip = (0.0, 0.0, 0);
        let (bvh_seconds, bvh_cpu, bvh_hits) = if which != "embree" {
            pass(&bvh, &rays)
        } else {
            skip
        };
        let (embree_seconds, embree_cpu, embree_hits) = if which != "bvh" {
            pass(&embree, &rays)
        } else {
            skip
        };
        let rate = |seconds: f64| count as f64 / seconds.max(1e-12) / 1e6;
        println!(
            "round {round}: bvh {:.2} M rays/s ({bvh_hits} occluded), embree {:.2} M rays/s ({embree_hits}); bvh/embree wall time {:.3}, thread CPU time {:.3}",
            rate(bvh_seconds),
            rate(embree_seconds),
            bvh_seconds / embree_seconds.max(1e-12),
            bvh_cpu / embree_cpu.max(1e-12)
        );
        best_bvh = best_bvh.min(bvh_cpu);
        best_embree = best_embree.min(embree_cpu);
    }
    println!(
        "best of {rounds} rounds, thread CPU time: bvh {:.2} M rays/s, embree {:.2} M rays/s, bvh/embree {:.3}",
        count as f64 / best_bvh.max(1e-12) / 1e6,
        count as f64 / best_embree.max(1e-12) / 1e6,
        best_bvh / best_embree.max(1e-12)
    );
}
