//! The dataset matches what the renderer asks: rays written by `rayvis sample`'s
//! pipeline for the bunny (labels from Embree) are read back from the file and
//! traced again through the BVH and through a fresh Embree scene; both give the
//! written labels.

use glam::Vec3;
use rayvis::accel::{build_backend, Backend};
use rayvis::dataset::job::{run_sample_job, SampleJob};
use rayvis::dataset::npz::read_npz;
use rayvis::dataset::write::Shard;
use rayvis::geometry::Ray;
use rayvis::scene::{Scene, SceneOverrides};
use rayvis::support::threads::with_threads;
use std::path::Path;

#[test]
fn written_labels_agree_with_bvh_and_embree() {
    let scene = Scene::load(Path::new("scenes/bunny.toml"), &SceneOverrides::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bunny.npz");
    let job = SampleJob {
        scene_name: scene.name.clone(),
        scene_hash: scene.content_hash.clone(),
        params: scene.sampling,
        total_samples: 40_000,
        seed: 99,
        shard: Shard::WHOLE,
        backend: Backend::Embree,
        measure_raw: false,
        out: out.clone(),
    };
    with_threads(2, || run_sample_job(&job, &scene.geometry, &|_| {}))
        .unwrap()
        .unwrap();
    let data = read_npz(&out).unwrap();
    assert_eq!(data.meta["scene_content_hash"], scene.content_hash.as_str());
    let rays: Vec<Ray> = data
        .x
        .chunks_exact(6)
        .map(|r| Ray::new(Vec3::from_slice(&r[..3]), Vec3::from_slice(&r[3..])))
        .collect();
    let occluded = data.y.iter().filter(|&&v| v == 1).count() as f64 / rays.len() as f64;
    // About 19 % of Algorithm-1 rays hit the bunny (ARCHITECTURE.md).
    assert!(
        (0.1..0.3).contains(&occluded),
        "occluded fraction {occluded}"
    );
    for backend in [Backend::Bvh, Backend::Embree] {
        let tracer = build_backend(backend, &scene.geometry).unwrap();
        let mut answers = vec![false; rays.len()];
        tracer.occluded(&rays, &mut answers);
        let disagreements = answers
            .iter()
            .zip(&data.y)
            .filter(|(a, &y)| **a as u8 != y)
            .count();
        assert_eq!(
            disagreements, 0,
            "{backend:?} disagrees on {disagreements} rays"
        );
    }
}
